//! Checks that steady-state stepping (incl. Jacobians, LU, event location and
//! restarts) performs no heap allocation. Separate test binary because it
//! installs a counting global allocator.

mod common;
use common::allocs;

use dct::solver::{Advance, Integrator, Method, OdeSystem, Settings};

/// Bouncing ball with a stiff damper state, non-autonomous forcing and two events.
struct Ball;
impl OdeSystem for Ball {
    fn dim(&self) -> usize {
        3
    }
    fn rhs(&mut self, t: f64, x: &[f64], d: &mut [f64]) {
        d[0] = x[1];
        d[1] = -9.81 + 0.1 * t.sin();
        d[2] = -1e4 * (x[2] - x[0]);
    }
    fn num_events(&self) -> usize {
        2
    }
    fn events(&mut self, _t: f64, x: &[f64], g: &mut [f64]) {
        g[0] = x[0];
        g[1] = x[0] - 5.0;
    }
}

#[test]
fn no_allocation_in_steady_state() {
    for method in [
        Method::Rosenbrock,
        Method::RosenbrockFixed { h: 1e-4 },
        Method::Rk4 { h: 1e-5 },
    ] {
        let settings = Settings {
            method,
            rtol: 1e-6,
            atol: vec![1e-8, 1e-8, 1e-8],
            h_max: 1e-3,
            ..Settings::default()
        };
        let mut it = Integrator::new(settings, 3).unwrap();
        let mut sys = Ball;
        let (mut t, mut x) = (0.0, [10.0, 0.0, 10.0]);
        let mut events = 0;
        let mut k = 0u32;
        let mut run = |it: &mut Integrator, t: &mut f64, x: &mut [f64; 3], until: f64| {
            while *t < until {
                k += 1;
                let t_end = f64::from(k) * 1e-3; // 1 ms communication steps
                loop {
                    match it.advance(&mut sys, t, x, t_end).unwrap() {
                        Advance::Reached => break,
                        Advance::Event(ev) => {
                            events += 1;
                            if ev.fired(0) {
                                x[0] = 0.0;
                                x[1] *= -0.8;
                            }
                        }
                    }
                }
            }
        };
        run(&mut it, &mut t, &mut x, 0.01); // warm-up
        let before = allocs();
        run(&mut it, &mut t, &mut x, 4.0);
        let n = allocs() - before;
        assert!(events >= 3, "{method:?}: {events} events");
        assert_eq!(n, 0, "{method:?}: {n} allocations");
        println!(
            "{method:?}: {events} events, {:?}, 0 allocations",
            it.stats()
        );
    }
}

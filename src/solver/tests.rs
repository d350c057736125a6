//! Physics-style tests with known answers. Run with `--nocapture` to see the
//! measured figures.

use super::*;
use std::f64::consts::{FRAC_PI_2, PI};

/// Closure-based test system.
struct Sys<F, G> {
    n: usize,
    ne: usize,
    f: F,
    g: G,
    autonomous: bool,
}

type NoEvents = fn(f64, &[f64], &mut [f64]);

fn sys<F>(n: usize, f: F) -> Sys<F, NoEvents>
where
    F: FnMut(f64, &[f64], &mut [f64]),
{
    fn none(_: f64, _: &[f64], _: &mut [f64]) {}
    Sys {
        n,
        ne: 0,
        f,
        g: none,
        autonomous: false,
    }
}

fn sys_ev<F, G>(n: usize, ne: usize, f: F, g: G) -> Sys<F, G>
where
    F: FnMut(f64, &[f64], &mut [f64]),
    G: FnMut(f64, &[f64], &mut [f64]),
{
    Sys {
        n,
        ne,
        f,
        g,
        autonomous: false,
    }
}

impl<F, G> OdeSystem for Sys<F, G>
where
    F: FnMut(f64, &[f64], &mut [f64]),
    G: FnMut(f64, &[f64], &mut [f64]),
{
    fn dim(&self) -> usize {
        self.n
    }
    fn rhs(&mut self, t: f64, x: &[f64], dxdt: &mut [f64]) {
        (self.f)(t, x, dxdt)
    }
    fn num_events(&self) -> usize {
        self.ne
    }
    fn events(&mut self, t: f64, x: &[f64], g: &mut [f64]) {
        (self.g)(t, x, g)
    }
    fn is_autonomous(&self) -> bool {
        self.autonomous
    }
}

fn settings(method: Method, rtol: f64, atol: f64) -> Settings {
    Settings {
        method,
        rtol,
        atol: vec![atol],
        ..Settings::default()
    }
}

/// Integrate to `t_end`, stepping over events (which must not occur here).
fn run_to<S: OdeSystem>(it: &mut Integrator, s: &mut S, t: &mut f64, x: &mut [f64], t_end: f64) {
    loop {
        match it.advance(s, t, x, t_end).unwrap() {
            Advance::Reached => break,
            Advance::Event(_) => {}
        }
    }
    assert_eq!(*t, t_end);
}

fn fe(v: &[f64], p: usize) -> String {
    let parts: Vec<String> = v.iter().map(|x| format!("{x:.p$e}")).collect();
    format!("[{}]", parts.join(", "))
}

fn observed_orders(errs: &[f64]) -> Vec<f64> {
    errs.windows(2).map(|w| (w[0] / w[1]).log2()).collect()
}

// ---------------------------------------------------------------- problems

/// y' = -2 t y^2, y(0) = 1  =>  y = 1/(1+t^2)  (non-autonomous, nonlinear)
fn scalar_f(t: f64, y: &[f64], d: &mut [f64]) {
    d[0] = -2.0 * t * y[0] * y[0];
}
fn scalar_exact(t: f64) -> f64 {
    1.0 / (1.0 + t * t)
}

/// Planar limit cycle: x' = -y + x(1-r^2), y' = x + y(1-r^2);
/// r(t) = 1/sqrt(1 + (1/r0^2 - 1) e^{-2t}), phase = phase0 + t.
fn cycle_f(_t: f64, u: &[f64], d: &mut [f64]) {
    let r2 = u[0] * u[0] + u[1] * u[1];
    d[0] = -u[1] + u[0] * (1.0 - r2);
    d[1] = u[0] + u[1] * (1.0 - r2);
}
fn cycle_exact(t: f64) -> [f64; 2] {
    // r0 = 0.5, phase0 = 0
    let r = 1.0 / (1.0 + 3.0 * (-2.0 * t).exp()).sqrt();
    [r * t.cos(), r * t.sin()]
}

fn robertson_f(_t: f64, y: &[f64], d: &mut [f64]) {
    d[0] = -0.04 * y[0] + 1e4 * y[1] * y[2];
    d[2] = 3e7 * y[1] * y[1];
    d[1] = -d[0] - d[2];
}

#[allow(clippy::excessive_precision)] // digits as published
const ROBERTSON_T40: [f64; 3] = [
    0.715_827_068_719_394_1,
    9.185_534_764_557_338e-6,
    0.284_163_745_745_841_3,
];

/// Van der Pol, Hairer's scaled form: y1' = y2, eps y2' = (1-y1^2) y2 - y1,
/// eps = 1e-6 (equivalent to mu = 1000 with t = mu*tau, y2 = mu*dy1/dt).
const VDP_EPS: f64 = 1e-6;
fn vdp_f(_t: f64, y: &[f64], d: &mut [f64]) {
    d[0] = y[1];
    d[1] = ((1.0 - y[0] * y[0]) * y[1] - y[0]) / VDP_EPS;
}
/// y(2) for y(0) = (2, -0.66) (the initial value of Hairer's RADAU5 driver):
/// own reference from ROS34PW2 at rtol = atol = 1e-12 (286332 steps; runs with
/// W reused 1/5/10/1000 steps agree to 3e-13), confirmed independently by
/// Richardson-extrapolated explicit RK4 in `vdp_reference_by_rk4`.
const VDP_T2: [f64; 2] = [1.706_167_437_542_04, -0.892_810_016_552_954];

// ---------------------------------------------------------------- order

fn fixed_errors(method: fn(f64) -> Method, jac_age: u32, hs: &[f64]) -> Vec<f64> {
    hs.iter()
        .map(|&h| {
            let mut s = settings(method(h), 1e-6, 1e-9);
            s.max_jac_age = jac_age;
            let mut it = Integrator::new(s, 1).unwrap();
            let mut p = sys(1, scalar_f);
            let (mut t, mut x) = (0.0, [1.0]);
            run_to(&mut it, &mut p, &mut t, &mut x, 2.0);
            (x[0] - scalar_exact(2.0)).abs()
        })
        .collect()
}

fn fixed_errors_cycle(method: fn(f64) -> Method, jac_age: u32, hs: &[f64]) -> Vec<f64> {
    hs.iter()
        .map(|&h| {
            let mut s = settings(method(h), 1e-6, 1e-9);
            s.max_jac_age = jac_age;
            let mut it = Integrator::new(s, 2).unwrap();
            let mut p = sys(2, cycle_f);
            p.autonomous = true;
            let (mut t, mut x) = (0.0, [0.5, 0.0]);
            run_to(&mut it, &mut p, &mut t, &mut x, 3.0);
            let e = cycle_exact(3.0);
            (x[0] - e[0]).hypot(x[1] - e[1])
        })
        .collect()
}

#[test]
fn rosenbrock_fixed_step_convergence_order_3() {
    let hs = [0.2, 0.1, 0.05, 0.025, 0.0125];
    // the cycle's leading h^3 error term is small: asymptotic regime at smaller h
    let hs_c = [0.025, 0.0125, 0.00625, 0.003125, 0.0015625];
    let ros = |h| Method::RosenbrockFixed { h };
    for (name, errs) in [
        ("scalar, W fresh each step", fixed_errors(ros, 1, &hs)),
        // frozen W for the whole run (W-method property): still order 3
        ("scalar, W frozen at t0", fixed_errors(ros, u32::MAX, &hs)),
        (
            "cycle, W fresh each step",
            fixed_errors_cycle(ros, 1, &hs_c),
        ),
    ] {
        let p = observed_orders(&errs);
        println!(
            "ROS34PW2 {name}: errors {errs_s} orders {p:.3?}",
            errs_s = fe(&errs, 3)
        );
        for &q in &p[p.len() - 2..] {
            assert!((q - 3.0).abs() < 0.3, "{name}: observed order {q}");
        }
    }
    // With W reused for 10 steps the h^3 term of this problem is so small that
    // the observed order approaches 3 from above only near the rounding floor;
    // it must never be below 3.
    let errs = fixed_errors_cycle(ros, 10, &hs_c);
    let p = observed_orders(&errs);
    println!(
        "ROS34PW2 cycle, W reused 10 steps: errors {} orders {p:.3?}",
        fe(&errs, 3)
    );
    assert!(p.iter().all(|&q| q > 2.7));
}

#[test]
fn rk4_convergence_order_4() {
    let hs = [0.2, 0.1, 0.05, 0.025, 0.0125];
    let rk = |h| Method::Rk4 { h };
    for (name, errs) in [
        ("scalar", fixed_errors(rk, 1, &hs)),
        ("cycle", fixed_errors_cycle(rk, 1, &hs)),
    ] {
        let p = observed_orders(&errs);
        println!(
            "RK4 {name}: errors {errs_s} orders {p:.3?}",
            errs_s = fe(&errs, 3)
        );
        for &q in &p[p.len() - 2..] {
            assert!((q - 4.0).abs() < 0.3, "{name}: observed order {q}");
        }
    }
}

#[test]
fn local_error_and_embedded_estimator_orders() {
    // one step from t0 = 0.5 on the scalar problem: local error of the order-3
    // solution ~ h^4, embedded estimate (order 2 vs 3) ~ h^3.
    let t0 = 0.5;
    let x0 = [scalar_exact(t0)];
    let hs = [0.08, 0.04, 0.02, 0.01];
    let mut loc = vec![];
    let mut est = vec![];
    for &h in &hs {
        let mut it = Integrator::new(settings(Method::Rosenbrock, 1e-6, 1e-9), 1).unwrap();
        let mut p = sys(1, scalar_f);
        let mut f0 = [0.0];
        scalar_f(t0, &x0, &mut f0);
        let mut st = Stats::default();
        it.ros
            .compute_jacobian(&mut p, t0, &x0, &f0, &[1.0], &mut st)
            .unwrap();
        let (mut out, mut err) = ([0.0], [0.0]);
        it.ros
            .step(&mut p, t0, h, &x0, &f0, &mut out, &mut err, &mut st)
            .unwrap();
        loc.push((out[0] - scalar_exact(t0 + h)).abs());
        est.push(err[0].abs());
    }
    let pl = observed_orders(&loc);
    let pe = observed_orders(&est);
    println!(
        "local error {loc_s} orders {pl:.3?}; estimate {est_s} orders {pe:.3?}",
        loc_s = fe(&loc, 3),
        est_s = fe(&est, 3)
    );
    assert!((pl[pl.len() - 1] - 4.0).abs() < 0.3);
    assert!((pe[pe.len() - 1] - 3.0).abs() < 0.3);
    // the estimate is a sensible error bound at small h
    assert!(est[3] > loc[3]);
}

// ---------------------------------------------------------------- sparsity

/// A stiff nonlinear chain `x_i' = k (x_{i-1} − 2 x_i + x_{i+1}) − x_i³ + sin(x_0)·[i = n−1]`
/// (the last row also reads x_0) with its structural pattern declared or not.
struct Chain {
    n: usize,
    declare: bool,
}

impl OdeSystem for Chain {
    fn dim(&self) -> usize {
        self.n
    }
    fn rhs(&mut self, _t: f64, x: &[f64], f: &mut [f64]) {
        let n = self.n;
        for i in 0..n {
            let left = if i > 0 { x[i - 1] } else { 0.0 };
            let right = if i + 1 < n { x[i + 1] } else { 0.0 };
            f[i] = 1e3 * (left - 2.0 * x[i] + right) - x[i] * x[i] * x[i];
        }
        f[n - 1] += x[0].sin();
    }
    fn sparsity(&mut self, pattern: &mut Sparsity) -> bool {
        for i in 0..self.n {
            for j in i.saturating_sub(1)..(i + 2).min(self.n) {
                pattern.insert(i, j);
            }
        }
        pattern.insert(self.n - 1, 0);
        self.declare
    }
    fn is_autonomous(&self) -> bool {
        true
    }
}

#[test]
fn grouped_jacobian_is_the_column_by_column_one_bit_for_bit() {
    let n = 70;
    let x0: Vec<f64> = (0..n).map(|i| (0.37 * i as f64).sin()).collect();
    let mut jac = vec![];
    let mut calls = vec![];
    for declare in [false, true] {
        let mut c = Chain { n, declare };
        let mut f0 = vec![0.0; n];
        c.rhs(0.0, &x0, &mut f0);
        let mut it = Integrator::new(settings(Method::Rosenbrock, 1e-6, 1e-9), n).unwrap();
        let mut st = Stats::default();
        it.ros
            .compute_jacobian(&mut c, 0.0, &x0, &f0, &vec![1e-3; n], &mut st)
            .unwrap();
        jac.push(it.ros.jacobian_bits());
        calls.push(st.rhs_evals);
    }
    assert_eq!(jac[0], jac[1]);
    // the tridiagonal pattern with the corner entry (n−1, 0) colours into at most four
    // groups: four right-hand sides instead of 70
    assert_eq!(calls[0], n as u64);
    assert!(calls[1] <= 4, "{} groups", calls[1]);
    // the trajectories too
    let mut ends = vec![];
    for declare in [false, true] {
        let mut c = Chain { n, declare };
        let mut it = Integrator::new(settings(Method::Rosenbrock, 1e-6, 1e-9), n).unwrap();
        let (mut t, mut x) = (0.0, x0.clone());
        run_to(&mut it, &mut c, &mut t, &mut x, 0.5);
        ends.push(x.iter().map(|v| v.to_bits()).collect::<Vec<_>>());
    }
    assert_eq!(ends[0], ends[1]);
}

// ---------------------------------------------------------------- stability

#[test]
fn l_stability_one_huge_step() {
    let lambda = -1e8;
    let mut s = settings(Method::RosenbrockFixed { h: 1.0 }, 1e-6, 1e-9);
    s.max_jac_age = 1;
    let mut it = Integrator::new(s, 1).unwrap();
    let mut p = sys(1, move |_, y: &[f64], d: &mut [f64]| d[0] = lambda * y[0]);
    p.autonomous = true;
    let (mut t, mut x) = (0.0, [1.0]);
    assert_eq!(
        it.advance(&mut p, &mut t, &mut x, 1.0).unwrap(),
        Advance::Reached
    );
    println!("y' = -1e8 y, h = 1: |y1| = {:.3e}", x[0].abs());
    assert!(x[0].abs() < 1e-6, "R(-1e8) = {}", x[0]);
    assert_eq!(it.stats().accepted_steps, 1);
}

#[test]
fn robertson_t40() {
    let mut s = settings(Method::Rosenbrock, 1e-6, 1e-10);
    s.atol = vec![1e-10, 1e-14, 1e-10];
    let mut it = Integrator::new(s, 3).unwrap();
    let mut p = sys(3, robertson_f);
    p.autonomous = true;
    let (mut t, mut x) = (0.0, [1.0, 0.0, 0.0]);
    run_to(&mut it, &mut p, &mut t, &mut x, 40.0);
    let st = *it.stats();
    let rel: Vec<f64> = (0..3)
        .map(|i| ((x[i] - ROBERTSON_T40[i]) / ROBERTSON_T40[i]).abs())
        .collect();
    println!(
        "Robertson t=40 rtol 1e-6: x {x:?} rel.err {rel_s} stats {st:?}",
        rel_s = fe(&rel, 2)
    );
    for (i, r) in rel.iter().enumerate() {
        assert!(*r < 1e-5, "component {i}: rel err {r:e}");
    }
    // Explicit RK4 needs h < 2.8/|lambda_max| with |lambda_max| ~ 1e4 here,
    // i.e. > 40 / 2.8e-4 ~ 1.4e5 steps; the L-stable method needs a few hundred.
    assert!(st.accepted_steps < 1000, "{st:?}");
    // ... and RK4 with 40000 steps (h = 1e-3) is unstable: it blows up.
    let mut it = Integrator::new(settings(Method::Rk4 { h: 1e-3 }, 1e-6, 1e-9), 3).unwrap();
    let (mut t, mut x) = (0.0, [1.0, 0.0, 0.0]);
    let r = it.advance(&mut p, &mut t, &mut x, 40.0);
    println!("Robertson RK4 h=1e-3: {r:?}");
    assert!(matches!(r, Err(SolverError::NonFinite { .. })));
}

/// Independent check of the Robertson reference values with explicit RK4 at a
/// tiny step (the literature values of Hairer & Wanner's test set).
#[test]
fn robertson_reference_by_rk4() {
    let mut ends = vec![];
    for h in [4e-5, 2e-5] {
        let mut s = settings(Method::Rk4 { h }, 1e-6, 1e-9);
        s.max_steps = u64::MAX;
        let mut it = Integrator::new(s, 3).unwrap();
        let mut p = sys(3, robertson_f);
        let (mut t, mut x) = (0.0, [1.0, 0.0, 0.0]);
        run_to(&mut it, &mut p, &mut t, &mut x, 40.0);
        ends.push(x);
    }
    for i in 0..3 {
        let rel = ((ends[1][i] - ROBERTSON_T40[i]) / ROBERTSON_T40[i]).abs();
        let self_conv = ((ends[1][i] - ends[0][i]) / ROBERTSON_T40[i]).abs();
        println!("Robertson RK4 h=2e-5 comp {i}: {:.16e} rel.dev from reference {rel:.1e} (h vs h/2: {self_conv:.1e})", ends[1][i]);
        assert!(rel < 1e-9 && self_conv < 1e-9);
    }
}

#[test]
fn van_der_pol_stiff() {
    let mut s = settings(Method::Rosenbrock, 1e-6, 1e-6);
    s.h_max = 1.0;
    let mut it = Integrator::new(s, 2).unwrap();
    let mut p = sys(2, vdp_f);
    p.autonomous = true;
    let (mut t, mut x) = (0.0, [2.0, -0.66]);
    run_to(&mut it, &mut p, &mut t, &mut x, 2.0);
    let st = *it.stats();
    let err = [(x[0] - VDP_T2[0]).abs(), (x[1] - VDP_T2[1]).abs()];
    println!(
        "VdP eps=1e-6 t=2 rtol=atol=1e-6: x {x:?} abs.err {err_s} stats {st:?}",
        err_s = fe(&err, 2)
    );
    assert!(err[0] < 1e-4 && err[1] < 1e-4, "{err:?}");
    // explicit methods: |lambda| ~ 3/eps = 3e6 => h < ~1e-6 => > 2e6 steps
    assert!(st.accepted_steps < 5000, "{st:?}");
    // RK4 with 2e5 steps (h = 1e-5) is unstable: it blows up.
    let mut it = Integrator::new(settings(Method::Rk4 { h: 1e-5 }, 1e-6, 1e-9), 2).unwrap();
    let (mut t, mut x) = (0.0, [2.0, -0.66]);
    let r = it.advance(&mut p, &mut t, &mut x, 2.0);
    println!("VdP RK4 h=1e-5: {r:?}");
    assert!(matches!(r, Err(SolverError::NonFinite { .. })));
}

/// Recomputes the Van der Pol reference with an independent explicit method
/// (RK4, 4e7 steps); slow-ish, so only in release builds.
#[test]
#[cfg_attr(debug_assertions, ignore)]
fn vdp_reference_by_rk4() {
    let mut ends = vec![];
    let hs = [5e-8, 2.5e-8];
    for h in hs {
        let mut s = settings(Method::Rk4 { h }, 1e-6, 1e-9);
        s.max_steps = u64::MAX;
        let mut it = Integrator::new(s, 2).unwrap();
        let mut p = sys(2, vdp_f);
        let (mut t, mut x) = (0.0, [2.0, -0.66]);
        run_to(&mut it, &mut p, &mut t, &mut x, 2.0);
        ends.push(x);
    }
    for i in 0..2 {
        // RK4 error ~ h^4: Richardson extrapolation removes the leading term
        let rich = ends[1][i] + (ends[1][i] - ends[0][i]) / 15.0;
        let d = (ends[1][i] - VDP_T2[i]).abs();
        let dr = (rich - VDP_T2[i]).abs();
        println!(
            "VdP RK4 comp {i}: h={:e}: {:.13} h={:e}: {:.13} extrapolated {rich:.13}; |dev from ref| {d:.1e}, extrapolated {dr:.1e}",
            hs[0], ends[0][i], hs[1], ends[1][i]
        );
        assert!(d < 1e-7 && dr < 1e-9);
    }
}

#[test]
fn analytic_jacobian_is_used() {
    struct Rob;
    impl OdeSystem for Rob {
        fn dim(&self) -> usize {
            3
        }
        fn rhs(&mut self, t: f64, x: &[f64], d: &mut [f64]) {
            robertson_f(t, x, d)
        }
        fn jacobian(&mut self, _t: f64, y: &[f64], j: &mut [f64]) -> bool {
            j.copy_from_slice(&[
                -0.04,
                1e4 * y[2],
                1e4 * y[1],
                0.04,
                -1e4 * y[2] - 6e7 * y[1],
                -1e4 * y[1],
                0.0,
                6e7 * y[1],
                0.0,
            ]);
            true
        }
        fn is_autonomous(&self) -> bool {
            true
        }
    }
    let mut s = settings(Method::Rosenbrock, 1e-6, 1e-10);
    s.atol = vec![1e-10, 1e-14, 1e-10];
    let mut it = Integrator::new(s, 3).unwrap();
    let (mut t, mut x) = (0.0, [1.0, 0.0, 0.0]);
    run_to(&mut it, &mut Rob, &mut t, &mut x, 40.0);
    let st = *it.stats();
    println!("Robertson, analytic Jacobian: {x:?} {st:?}");
    // per Jacobian no RHS calls: rhs = 3 per step attempt + 1 per accepted step start
    assert!(st.rhs_evals <= 3 * (st.accepted_steps + st.rejected_steps) + st.accepted_steps + 2);
    for i in 0..3 {
        assert!(((x[i] - ROBERTSON_T40[i]) / ROBERTSON_T40[i]).abs() < 1e-5);
    }
}

#[test]
fn error_proportional_to_tolerance() {
    // maximum global error over 40 sample points on [0, 10]
    let max_err = |rtol: f64, jac_age: u32| {
        let mut s = settings(Method::Rosenbrock, rtol, rtol * 1e-2);
        s.max_jac_age = jac_age;
        let mut it = Integrator::new(s, 2).unwrap();
        let mut p = sys(2, cycle_f);
        let (mut t, mut x) = (0.0, [0.5, 0.0]);
        let mut err = 0.0f64;
        for k in 1..=40 {
            let ts = 0.25 * f64::from(k);
            run_to(&mut it, &mut p, &mut t, &mut x, ts);
            let e = cycle_exact(ts);
            err = err.max((x[0] - e[0]).hypot(x[1] - e[1]));
        }
        println!(
            "cycle [0,10] rtol {rtol:e}, W age {jac_age}: max global error {err:.3e}, {} steps",
            it.stats().accepted_steps
        );
        assert!(err < 10.0 * rtol);
        err
    };
    // W fresh every step (classical Rosenbrock): clean proportionality
    let e: Vec<f64> = [1e-4, 1e-6, 1e-8].iter().map(|&r| max_err(r, 1)).collect();
    assert!(e[0] / e[1] >= 30.0 && e[1] / e[2] >= 30.0, "{e:?}");
    // default W reuse: the error constant depends on the staleness of W, so
    // only the trend over 4 decades is asserted (>= 30^2)
    let d = Settings::default().max_jac_age;
    let e: Vec<f64> = [1e-4, 1e-6, 1e-8].iter().map(|&r| max_err(r, d)).collect();
    assert!(e[0] / e[2] >= 900.0 && e[0] > e[1] && e[1] > e[2], "{e:?}");
}

// ---------------------------------------------------------------- events

fn oscillator(t: f64, u: &[f64], d: &mut [f64]) {
    let _ = t;
    d[0] = u[1];
    d[1] = -u[0];
}

#[test]
fn oscillator_first_zero_at_half_pi() {
    for (name, s) in [
        (
            "Rosenbrock rtol 1e-11",
            settings(Method::Rosenbrock, 1e-11, 1e-13),
        ),
        (
            "RosenbrockFixed h=1e-3",
            settings(Method::RosenbrockFixed { h: 1e-3 }, 1e-6, 1e-9),
        ),
        ("Rk4 h=1e-2", settings(Method::Rk4 { h: 1e-2 }, 1e-6, 1e-9)),
    ] {
        let mut it = Integrator::new(s, 2).unwrap();
        let mut p = sys_ev(2, 1, oscillator, |_, u: &[f64], g: &mut [f64]| g[0] = u[0]);
        let (mut t, mut x) = (0.0, [1.0, 0.0]);
        let r = it.advance(&mut p, &mut t, &mut x, 10.0).unwrap();
        let Advance::Event(ev) = r else {
            panic!("{name}: no event")
        };
        assert_eq!(ev.fired, 1);
        assert_eq!(ev.direction(0), Some(Direction::Falling));
        println!(
            "{name}: t_event - pi/2 = {:.2e}, x = {:.2e}, v + 1 = {:.2e}, {:?}",
            t - FRAC_PI_2,
            x[0],
            x[1] + 1.0,
            it.stats()
        );
        assert!((t - FRAC_PI_2).abs() < 1e-9, "{name}: {}", t - FRAC_PI_2);
        assert!(
            x[0] <= 0.0 && x[0] > -2e-9,
            "{name}: caller must see the new sign"
        );
        assert!((x[1] + 1.0).abs() < 1e-9);
        // next: rising zero at 3pi/2
        let r = it.advance(&mut p, &mut t, &mut x, 10.0).unwrap();
        assert_eq!(
            r.event().map(|e| e.direction(0)),
            Some(Some(Direction::Rising))
        );
        assert!((t - 1.5 * PI).abs() < 1e-8, "{name}: {}", t - 1.5 * PI);
    }
}

trait EventOf {
    fn event(&self) -> Option<EventInfo>;
}
impl EventOf for Advance {
    fn event(&self) -> Option<EventInfo> {
        match self {
            Advance::Event(e) => Some(*e),
            Advance::Reached => None,
        }
    }
}

#[test]
fn bouncing_ball_restart() {
    const G: f64 = 9.81;
    const E: f64 = 0.8;
    let (h0, n_bounces) = (10.0, 6);
    // closed form: first impact at sqrt(2 h0/g); launch speed u_k = e^k g t1,
    // flight time between impacts 2 u_k / g.
    let mut expected = vec![(2.0 * h0 / G).sqrt()];
    let mut u = G * expected[0] * E;
    for _ in 1..n_bounces {
        let last = expected[expected.len() - 1];
        expected.push(last + 2.0 * u / G);
        u *= E;
    }
    let t_final = expected[n_bounces - 1] + 0.1;
    for (name, s) in [
        ("Rosenbrock", settings(Method::Rosenbrock, 1e-8, 1e-10)),
        ("Rk4 h=1e-2", settings(Method::Rk4 { h: 1e-2 }, 1e-6, 1e-9)),
    ] {
        let mut it = Integrator::new(s, 2).unwrap();
        let mut p = sys_ev(
            2,
            1,
            |_, u: &[f64], d: &mut [f64]| {
                d[0] = u[1];
                d[1] = -G;
            },
            |_, u: &[f64], g: &mut [f64]| g[0] = u[0],
        );
        let (mut t, mut x) = (0.0, [h0, 0.0]);
        let mut times = vec![];
        loop {
            match it.advance(&mut p, &mut t, &mut x, t_final).unwrap() {
                Advance::Reached => break,
                Advance::Event(ev) => {
                    assert_eq!(ev.direction(0), Some(Direction::Falling));
                    assert!(x[0] <= 0.0);
                    times.push(t);
                    // impact: state jump, height exactly 0 (g(t0) == 0 must not re-fire)
                    x[0] = 0.0;
                    x[1] *= -E;
                }
            }
        }
        let errs: Vec<f64> = times
            .iter()
            .zip(&expected)
            .map(|(a, b)| (a - b).abs())
            .collect();
        println!(
            "ball {name}: {} impacts, |t - closed form| = {errs_s}",
            times.len(),
            errs_s = fe(&errs, 1)
        );
        assert_eq!(times.len(), n_bounces);
        for e in errs {
            assert!(e < 1e-8, "{name}: {e:e}");
        }
    }
}

#[test]
fn event_exactly_at_t_end() {
    let mut it = Integrator::new(settings(Method::Rosenbrock, 1e-6, 1e-9), 1).unwrap();
    let mut p = sys_ev(
        1,
        1,
        |_, _: &[f64], d: &mut [f64]| d[0] = 1.0,
        |t, _: &[f64], g: &mut [f64]| g[0] = t - 0.5,
    );
    let (mut t, mut x) = (0.0, [0.0]);
    let r = it.advance(&mut p, &mut t, &mut x, 0.5).unwrap();
    assert_eq!(r.event().map(|e| e.fired), Some(1));
    assert_eq!(t, 0.5);
    assert_eq!(r.event().unwrap().direction(0), Some(Direction::Rising));
    let n_rhs = it.stats().rhs_evals;
    assert_eq!(
        it.advance(&mut p, &mut t, &mut x, 0.5).unwrap(),
        Advance::Reached
    );
    assert_eq!(it.stats().rhs_evals, n_rhs);
    // g(t0) == 0: no re-fire
    assert_eq!(
        it.advance(&mut p, &mut t, &mut x, 1.0).unwrap(),
        Advance::Reached
    );
    assert_eq!(t, 1.0);
    assert!((x[0] - 1.0).abs() < 1e-12);

    // a crossing a hair before t_end is located, t stays <= t_end
    let tc = 0.5 - 1e-11;
    let mut p = sys_ev(
        1,
        1,
        |_, _: &[f64], d: &mut [f64]| d[0] = 1.0,
        move |t, _: &[f64], g: &mut [f64]| g[0] = t - tc,
    );
    let (mut t, mut x) = (0.0, [0.0]);
    let r = it.advance(&mut p, &mut t, &mut x, 0.5).unwrap();
    assert!(r.event().is_some());
    assert!(t >= tc && t <= 0.5 && t - tc <= 1e-9, "{t}");
}

#[test]
fn zero_at_start_does_not_refire() {
    for m in [
        Method::Rosenbrock,
        Method::Rk4 { h: 1e-3 },
        Method::RosenbrockFixed { h: 1e-2 },
    ] {
        let mut it = Integrator::new(settings(m, 1e-8, 1e-10), 2).unwrap();
        let mut p = sys_ev(2, 1, oscillator, |_, u: &[f64], g: &mut [f64]| g[0] = u[0]);
        let (mut t, mut x) = (0.0, [0.0, 1.0]); // x = sin t, g(0) == 0
        assert_eq!(
            it.advance(&mut p, &mut t, &mut x, 3.0).unwrap(),
            Advance::Reached
        );
        let r = it.advance(&mut p, &mut t, &mut x, 4.0).unwrap();
        assert_eq!(r.event().unwrap().direction(0), Some(Direction::Falling));
        assert!((t - PI).abs() < 1e-6, "{m:?}: {t}");
    }
}

#[test]
fn several_events_in_one_step_earliest_reported() {
    // RK4 h = 0.05: the step [1.55, 1.60] contains pi/2 (g1 = x falling,
    // g2 = -x rising) and acos(-0.01) = 1.58080 (g0 = x + 0.01 falling).
    let mut it = Integrator::new(settings(Method::Rk4 { h: 0.05 }, 1e-6, 1e-9), 2).unwrap();
    let mut p = sys_ev(2, 3, oscillator, |_, u: &[f64], g: &mut [f64]| {
        g[0] = u[0] + 0.01;
        g[1] = u[0];
        g[2] = -u[0];
    });
    let (mut t, mut x) = (0.0, [1.0, 0.0]);
    let ev = it
        .advance(&mut p, &mut t, &mut x, 3.0)
        .unwrap()
        .event()
        .unwrap();
    println!(
        "first: t - pi/2 = {:.2e}, fired {:b}",
        t - FRAC_PI_2,
        ev.fired
    );
    assert_eq!(ev.fired, 0b110);
    assert_eq!(ev.direction(1), Some(Direction::Falling));
    assert_eq!(ev.direction(2), Some(Direction::Rising));
    assert_eq!(
        ev.iter().collect::<Vec<_>>(),
        vec![(1, Direction::Falling), (2, Direction::Rising)]
    );
    assert!((t - FRAC_PI_2).abs() < 1e-6);
    let t1 = t;
    let ev = it
        .advance(&mut p, &mut t, &mut x, 3.0)
        .unwrap()
        .event()
        .unwrap();
    println!(
        "second: t - acos(-0.01) = {:.2e}, fired {:b}",
        t - (-0.01f64).acos(),
        ev.fired
    );
    assert_eq!(ev.fired, 0b001);
    assert!(t > t1 && (t - (-0.01f64).acos()).abs() < 1e-6);
    assert_eq!(
        it.advance(&mut p, &mut t, &mut x, 3.0).unwrap(),
        Advance::Reached
    );
}

// ---------------------------------------------------------------- landing

#[test]
fn landing_exactly_on_t_end() {
    // single advance to 0.3 with h_max = 0.1: never longer steps than h_max
    let mut s = settings(Method::Rosenbrock, 1e-6, 1e-9);
    s.h_max = 0.1;
    let mut it = Integrator::new(s.clone(), 2).unwrap();
    let mut step_ends = vec![0.0];
    {
        let ends = &mut step_ends;
        // an event function that never fires records every step end
        let mut p = sys_ev(2, 1, oscillator, |t, _: &[f64], g: &mut [f64]| {
            ends.push(t);
            g[0] = 1.0;
        });
        let (mut t, mut x) = (0.0, [1.0, 0.0]);
        assert_eq!(
            it.advance(&mut p, &mut t, &mut x, 0.3).unwrap(),
            Advance::Reached
        );
        assert_eq!(t, 0.3);
    }
    let max_h = step_ends[1..]
        .windows(2)
        .map(|w| w[1] - w[0])
        .fold(0.0, f64::max);
    println!("t_end = 0.3, h_max = 0.1: step ends {step_ends:?}");
    assert!(max_h <= 0.1 * (1.0 + 1e-8));

    // 1e5 communication steps of 1 ms
    let mut it = Integrator::new(s, 2).unwrap();
    let mut p = sys(2, oscillator);
    let (mut t, mut x) = (0.0, [1.0, 0.0]);
    for k in 0..100_000u32 {
        let t_end = f64::from(k + 1) * 1e-3;
        assert_eq!(
            it.advance(&mut p, &mut t, &mut x, t_end).unwrap(),
            Advance::Reached
        );
        assert_eq!(t.to_bits(), t_end.to_bits(), "chunk {k}");
    }
    let st = *it.stats();
    println!(
        "1e5 chunks of 1e-3 to t = 100: x - cos(100) = {:.1e}, {st:?}",
        x[0] - 100f64.cos()
    );
    assert!(
        st.accepted_steps <= 100_000 + 100,
        "step estimate not carried over"
    );
    assert!((x[0] - 100f64.cos()).abs() < 1e-4);
}

// ---------------------------------------------------------------- state

#[test]
fn save_restore_bit_identical() {
    for m in [
        Method::Rosenbrock,
        Method::RosenbrockFixed { h: 1e-4 },
        Method::Rk4 { h: 2e-7 },
    ] {
        let s = settings(m, 1e-6, 1e-6);
        let chunks = |it: &mut Integrator, t: &mut f64, x: &mut [f64], t_to: f64| {
            let mut p = sys(2, vdp_f);
            while *t < t_to {
                let te = (*t + 1e-3).min(t_to);
                run_to(it, &mut p, t, x, te);
            }
        };
        let mut a = Integrator::new(s.clone(), 2).unwrap();
        let (mut t, mut x) = (0.0, [2.0, -0.66]);
        chunks(&mut a, &mut t, &mut x, 0.05);
        let mut saved = vec![];
        a.save(&mut saved);
        let (t1, x1) = (t, x);
        chunks(&mut a, &mut t, &mut x, 0.1);

        let mut b = Integrator::new(s, 2).unwrap();
        b.restore(&saved).unwrap();
        let (mut tb, mut xb) = (t1, x1);
        chunks(&mut b, &mut tb, &mut xb, 0.1);
        assert_eq!(t.to_bits(), tb.to_bits());
        assert_eq!(x[0].to_bits(), xb[0].to_bits(), "{m:?}");
        assert_eq!(x[1].to_bits(), xb[1].to_bits(), "{m:?}");
        assert_eq!(a.state(), b.state());
        assert_eq!(saved.len(), IntegratorState::SAVED_LEN);
    }
    assert_eq!(
        IntegratorState::load(&[1.0; 3]),
        Err(SolverError::InvalidState)
    );
}

// ---------------------------------------------------------------- errors

#[test]
fn non_finite_rhs_is_an_error() {
    for m in [
        Method::Rosenbrock,
        Method::RosenbrockFixed { h: 1e-2 },
        Method::Rk4 { h: 1e-2 },
    ] {
        let mut it = Integrator::new(settings(m, 1e-6, 1e-9), 1).unwrap();
        let mut p = sys(1, |t, y: &[f64], d: &mut [f64]| {
            d[0] = if t > 0.5 { f64::NAN } else { -y[0] };
        });
        let (mut t, mut x) = (0.0, [1.0]);
        let r = it.advance(&mut p, &mut t, &mut x, 1.0);
        println!("{m:?}: {r:?} (t = {t})");
        assert!(
            matches!(r, Err(SolverError::NonFinite { .. })),
            "{m:?}: {r:?}"
        );
        assert!(t <= 0.5 && x[0].is_finite());
        // overflowing RHS
        let mut p = sys(1, |_, y: &[f64], d: &mut [f64]| d[0] = y[0] * 1e300 * 1e300);
        let (mut t, mut x) = (0.0, [1.0]);
        assert!(matches!(
            it.advance(&mut p, &mut t, &mut x, 1.0),
            Err(SolverError::NonFinite { .. })
        ));
        // non-finite state
        let mut p = sys(1, |_, y: &[f64], d: &mut [f64]| d[0] = -y[0]);
        let (mut t, mut x) = (0.0, [f64::NAN]);
        assert!(matches!(
            it.advance(&mut p, &mut t, &mut x, 1.0),
            Err(SolverError::NonFinite { .. })
        ));
        // non-finite event function
        let mut p = sys_ev(
            1,
            1,
            |_, y: &[f64], d: &mut [f64]| d[0] = -y[0],
            |t, _: &[f64], g: &mut [f64]| {
                g[0] = if t > 0.3 { f64::INFINITY } else { 1.0 };
            },
        );
        let (mut t, mut x) = (0.0, [1.0]);
        assert!(matches!(
            it.advance(&mut p, &mut t, &mut x, 1.0),
            Err(SolverError::NonFinite { .. })
        ));
    }
}

#[test]
fn invalid_input_is_an_error() {
    let mut it = Integrator::new(Settings::default(), 1).unwrap();
    let mut p = sys(1, |_, y: &[f64], d: &mut [f64]| d[0] = -y[0]);
    let (mut t, mut x) = (1.0, [1.0]);
    assert!(matches!(
        it.advance(&mut p, &mut t, &mut x, 0.5),
        Err(SolverError::InvalidTime { .. })
    ));
    let mut x2 = [1.0, 2.0];
    assert!(matches!(
        it.advance(&mut p, &mut t, &mut x2, 2.0),
        Err(SolverError::DimensionMismatch { .. })
    ));
    let s = Settings {
        atol: vec![1e-6, 1e-6],
        ..Settings::default()
    };
    let mut it = Integrator::new(s, 2).unwrap();
    assert!(matches!(
        it.advance(&mut p, &mut t, &mut x, 2.0),
        Err(SolverError::InvalidSettings(_))
    ));
    let bad = Settings {
        h_max: -1.0,
        ..Settings::default()
    };
    assert!(Integrator::new(bad, 1).is_err());
    let e = SolverError::StepSizeTooSmall { t: 1.0, h: 1e-20 };
    assert!(e.to_string().contains("step size too small"));
}

#[test]
fn step_size_too_small_is_reported() {
    // y' = y^2 blows up at t = 1
    let mut s = settings(Method::Rosenbrock, 1e-6, 1e-9);
    s.h_min = 1e-10;
    let mut it = Integrator::new(s, 1).unwrap();
    let mut p = sys(1, |_, y: &[f64], d: &mut [f64]| d[0] = y[0] * y[0]);
    let (mut t, mut x) = (0.0, [1.0]);
    let r = it.advance(&mut p, &mut t, &mut x, 2.0);
    println!("blow-up: {r:?} at t = {t}");
    let Err(SolverError::StepSizeTooSmall { h, .. }) = r else {
        panic!("{r:?}")
    };
    assert!((1e-11..1e-10).contains(&h));
    assert!((t - 1.0).abs() < 1e-3);
}

#[test]
fn dimension_change_reallocates() {
    let mut it = Integrator::new(settings(Method::Rosenbrock, 1e-8, 1e-10), 1).unwrap();
    let mut p1 = sys(1, |_, y: &[f64], d: &mut [f64]| d[0] = -y[0]);
    let (mut t, mut x) = (0.0, [1.0]);
    run_to(&mut it, &mut p1, &mut t, &mut x, 1.0);
    assert!((x[0] - (-1f64).exp()).abs() < 1e-7);
    let mut p2 = sys(2, oscillator);
    let mut x2 = [1.0, 0.0];
    run_to(&mut it, &mut p2, &mut t, &mut x2, 2.0);
    assert!((x2[0] - 1f64.cos()).abs() < 1e-7);
}

/// Reproduces the Van der Pol reference: ROS34PW2 at rtol = atol = 1e-12,
/// with W fresh every step and with W reused, must agree with `VDP_T2`.
#[test]
#[cfg_attr(debug_assertions, ignore)]
fn vdp_reference_by_tight_rosenbrock() {
    for age in [1u32, 10] {
        let mut s = settings(Method::Rosenbrock, 1e-12, 1e-12);
        s.max_jac_age = age;
        s.max_steps = u64::MAX;
        let mut it = Integrator::new(s, 2).unwrap();
        let mut p = sys(2, vdp_f);
        p.autonomous = true;
        let (mut t, mut x) = (0.0, [2.0, -0.66]);
        run_to(&mut it, &mut p, &mut t, &mut x, 2.0);
        let d = [(x[0] - VDP_T2[0]).abs(), (x[1] - VDP_T2[1]).abs()];
        println!(
            "VdP rtol 1e-12, W age {age}: {:.15} {:.15} dev {} {:?}",
            x[0],
            x[1],
            fe(&d, 1),
            it.stats()
        );
        assert!(d[0] < 1e-11 && d[1] < 1e-11);
    }
}

/// Robertson kinetics plus a quadrature state q' = y1 that feeds back nowhere.
struct WithQuadrature {
    hint: bool,
}

impl OdeSystem for WithQuadrature {
    fn dim(&self) -> usize {
        4
    }
    fn rhs(&mut self, t: f64, x: &[f64], d: &mut [f64]) {
        robertson_f(t, &x[..3], &mut d[..3]);
        d[3] = x[0];
    }
    fn is_autonomous(&self) -> bool {
        true
    }
    fn is_quadrature(&self, j: usize) -> bool {
        self.hint && j == 3
    }
}

#[test]
fn quadrature_hint_saves_rhs_calls_and_changes_nothing() {
    let run = |hint: bool| {
        let mut it = Integrator::new(settings(Method::Rosenbrock, 1e-6, 1e-10), 4).unwrap();
        let mut s = WithQuadrature { hint };
        let (mut t, mut x) = (0.0, [1.0, 0.0, 0.0, 0.0]);
        run_to(&mut it, &mut s, &mut t, &mut x, 40.0);
        (x, *it.stats())
    };
    let (x_plain, st_plain) = run(false);
    let (x_hint, st_hint) = run(true);
    // the differenced column is exactly zero, so the hint changes no bit of the result
    assert_eq!(x_plain, x_hint);
    assert_eq!(st_plain.accepted_steps, st_hint.accepted_steps);
    assert_eq!(st_plain.rhs_evals - st_hint.rhs_evals, st_plain.jac_evals);
}

#[test]
fn kept_jacobian_saves_work_and_restores_bit_identically() {
    // Van der Pol (mu = 10) in 1 ms chunks, as a co-simulation step loop drives it
    let f = |_t: f64, y: &[f64], d: &mut [f64]| {
        d[0] = y[1];
        d[1] = 10.0 * (1.0 - y[0] * y[0]) * y[1] - y[0];
    };
    let chunked = |keep: bool, t_end: f64, from: Option<(f64, [f64; 2], Integrator)>| {
        let mut st = settings(Method::Rosenbrock, 1e-6, 1e-9);
        st.keep_jacobian = keep;
        st.h_max = 1e-3;
        let (mut t, mut x, mut it) =
            from.unwrap_or((0.0, [2.0, 0.0], Integrator::new(st, 2).unwrap()));
        let mut s = sys(2, f);
        while t < t_end - 1e-12 {
            let target = (t + 1e-3).min(t_end);
            run_to(&mut it, &mut s, &mut t, &mut x, target);
        }
        (t, x, it)
    };
    let (_, x_fresh, it_fresh) = chunked(false, 2.0, None);
    let (_, x_kept, it_kept) = chunked(true, 2.0, None);
    // same accuracy, far fewer Jacobians
    assert!(
        (x_kept[0] - x_fresh[0]).abs() < 1e-5,
        "{x_kept:?} vs {x_fresh:?}"
    );
    assert!(it_kept.stats().jac_evals * 5 < it_fresh.stats().jac_evals);
    // save at t = 1 (state + Jacobian), continue; restore into a fresh integrator
    let (t1, x1, it1) = chunked(true, 1.0, None);
    let mut saved = Vec::new();
    it1.save(&mut saved);
    let mut jac = Vec::new();
    it1.save_jacobian(&mut jac);
    let (_, x_a, _) = chunked(true, 2.0, Some((t1, x1, it1)));
    let mut st = settings(Method::Rosenbrock, 1e-6, 1e-9);
    st.keep_jacobian = true;
    st.h_max = 1e-3;
    let mut fresh = Integrator::new(st, 2).unwrap();
    fresh.restore(&saved).unwrap();
    fresh.restore_jacobian(&jac).unwrap();
    let (_, x_b, _) = chunked(true, 2.0, Some((t1, x1, fresh)));
    assert_eq!(x_a, x_b);
    // a corrupted cache is refused
    let mut bad = jac.clone();
    bad[0] = 0.5;
    let mut other = Integrator::new(settings(Method::Rosenbrock, 1e-6, 1e-9), 2).unwrap();
    assert!(other.restore_jacobian(&bad).is_err());
    assert!(other.restore_jacobian(&jac[..jac.len() - 1]).is_err());
}

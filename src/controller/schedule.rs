//! Shift schedule: pedal vs vehicle speed with hysteresis (estimation-and-control §4.8),
//! run every 10 ms.
//!   v_up(g, p) = n_up(p) · r_w / R_g                       (upshift g → g+1)
//!   v_dn(g, p) = min(n_dn(p) · r_w / R_g, v_up(g−1, p) − max(3 km/h, 15 % v_up(g−1, p)))
//!                                                          (downshift g → g−1, at the speed
//!                                                          T_DN_ANTICIPATE ahead when decelerating)
//! n_up, n_dn [rad/s] interpolated linearly between the pedal breakpoints; requests need
//! 100 ms of persistence, at least 0.5 s between shift completions; upshifts inhibited
//! below 1000 rpm after the shift, downshifts above 6300 rpm; kickdown (pedal ≥ 0.95 and
//! pedal rate ≥ 2 /s) goes to the lowest gear with ≤ 6000 rpm after the shift.

use super::filters::{Debounce, LowPass};
use super::model::Gear;
use super::params::{Params, PEDAL_BREAKS, RPM};
use crate::persist_fields;

pub const PERIOD: f64 = 0.01;

fn interp(table: &[f64; 7], pedal: f64) -> f64 {
    let x = pedal.clamp(0.0, 1.0);
    for k in 1..PEDAL_BREAKS.len() {
        if x <= PEDAL_BREAKS[k] {
            let (x0, x1) = (PEDAL_BREAKS[k - 1], PEDAL_BREAKS[k]);
            let a = (x - x0) / (x1 - x0);
            return table[k - 1] * (1.0 - a) + table[k] * a;
        }
    }
    table[6]
}

/// Upshift speed g → g+1 [m/s].
#[must_use]
pub fn v_up(p: &Params, g: Gear, pedal: f64) -> f64 {
    let r = p.driveline.ratio(g);
    if !(1..=5).contains(&g) || r <= 0.0 {
        return f64::INFINITY;
    }
    interp(&p.n_up, pedal) * p.driveline.r_w / r
}

/// Downshift speed g → g−1 [m/s].
#[must_use]
pub fn v_dn(p: &Params, g: Gear, pedal: f64) -> f64 {
    if !(2..=6).contains(&g) {
        return f64::NEG_INFINITY;
    }
    let r = p.driveline.ratio(g);
    let v = interp(&p.n_dn, pedal) * p.driveline.r_w / r;
    let up_below = v_up(p, g - 1, pedal);
    let hyst = (3.0 / 3.6f64).max(0.15 * up_below);
    v.min(up_below - hyst)
}

#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Schedule {
    pub pedal_f: LowPass,
    pub pedal_prev: f64,
    pub up: Debounce,
    pub dn: Debounce,
    pub kickdown: bool,
    pub t_since_shift: f64,
    pub target: Gear,
    pub started: bool,
}
persist_fields!(Schedule {
    pedal_f,
    pedal_prev,
    up,
    dn,
    kickdown,
    t_since_shift,
    target,
    started
});

pub struct ScheduleInputs {
    pub pedal: f64,
    /// Output speed ω_w [rad/s].
    pub w_out: f64,
    pub gear: Gear,
    /// A shift is running (requests are held).
    pub shifting: bool,
    /// Observed output acceleration dω_w/dt [rad/s²] (the downshift anticipation).
    pub dw_out: f64,
}

/// Downshift anticipation under deceleration [s] [R]: a downshift is requested when the
/// vehicle will be at its line this long from now (v + min(a, 0)·t), the time a preselection
/// on the just-released shaft and a fill take. Braking at 2.6 m/s² after a coast 4-3, the 3-2
/// requested at its line came with 3rd at idle: the fall-back to launch control took over.
pub const T_DN_ANTICIPATE: f64 = 0.3;

impl Schedule {
    /// Called once per shift completion.
    pub fn shift_completed(&mut self) {
        self.t_since_shift = 0.0;
        self.up = Debounce::default();
        self.dn = Debounce::default();
        self.kickdown = false;
    }

    /// One 10 ms update; returns the requested gear (= `gear` when no shift is wanted).
    pub fn update(&mut self, p: &Params, u: &ScheduleInputs) -> Gear {
        if !self.started {
            self.pedal_f.y = u.pedal;
            self.pedal_prev = u.pedal;
            self.t_since_shift = 1.0;
            self.started = true;
        }
        let pedal = self.pedal_f.update(u.pedal, 0.2, PERIOD);
        let rate = (u.pedal - self.pedal_prev) / PERIOD;
        self.pedal_prev = u.pedal;
        self.t_since_shift += PERIOD;
        let g = u.gear;
        self.target = g;
        if !(1..=6).contains(&g) {
            self.kickdown = false;
            return g;
        }
        let v = u.w_out * p.driveline.r_w;
        let n_after = |gn: Gear| p.driveline.ratio(gn) * u.w_out;
        if u.pedal >= 0.95 && rate >= 2.0 {
            self.kickdown = true;
        }
        if u.pedal < 0.9 {
            self.kickdown = false;
        }
        if u.shifting {
            return g;
        }
        if self.kickdown {
            let lowest = (1..g).find(|&gn| n_after(gn) <= 6000.0 * RPM);
            if let Some(gn) = lowest {
                return self.request(gn);
            }
            self.kickdown = false;
        }
        let want_up = v > v_up(p, g, pedal) && g < 6 && n_after(g + 1) >= 1000.0 * RPM;
        let v_ahead = v + (u.dw_out * p.driveline.r_w).min(0.0) * T_DN_ANTICIPATE;
        let want_dn = v_ahead < v_dn(p, g, pedal) && g > 1 && n_after(g - 1) <= 6300.0 * RPM;
        let up = self.up.update(want_up, PERIOD, 0.1);
        let dn = self.dn.update(want_dn, PERIOD, 0.1);
        // anti-hunting, except for an upshift with the engine at or above the full-pedal
        // upshift speed: it cannot hunt back (no downshift line is within reach after it), and
        // held it ran into the 6300 rpm limiter (E12: the 2-3 after the 5-2 kickdown started
        // at the limiter, whose throttle cut took the off-going clutch's hold with it, and the
        // flare reached the 6500 rpm overspeed)
        let at_limit = up && n_after(g) >= interp(&p.n_up, 1.0);
        if self.t_since_shift < 0.5 - 1e-9 && !at_limit {
            return g;
        }
        if up {
            self.request(g + 1)
        } else if dn {
            self.request(g - 1)
        } else {
            g
        }
    }

    fn request(&mut self, g: Gear) -> Gear {
        self.target = g;
        g
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn generated_table_reproduces_the_spec_example() {
        // estimation-and-control §4.8 example table, km/h (pedal 0, 0.3, 1.0 rows), printed to 0.1
        let p = Params::default();
        let rows = [
            (
                0.0,
                [13.3, 22.5, 35.4, 51.1, 65.2],
                [10.3, 19.1, 30.1, 43.4, 54.2],
            ),
            (
                0.3,
                [19.1, 32.3, 51.0, 73.4, 93.8],
                [16.1, 27.5, 43.1, 55.0, 66.5],
            ),
            (
                1.0,
                [49.9, 84.3, 132.9, 191.6, 244.6],
                [42.4, 71.6, 113.0, 146.8, 177.5],
            ),
        ];
        for (pedal, ups, dns) in rows {
            for g in 1..=5 {
                let v = v_up(&p, g, pedal) * 3.6;
                assert!(
                    (v - ups[(g - 1) as usize]).abs() < 0.1,
                    "up {g} at {pedal}: {v}"
                );
                let vd = v_dn(&p, g + 1, pedal) * 3.6;
                assert!(
                    (vd - dns[(g - 1) as usize]).abs() < 0.1,
                    "dn {} at {pedal}: {vd}",
                    g + 1
                );
            }
        }
    }

    fn run(s: &mut Schedule, p: &Params, pedal: f64, kmh: f64, gear: Gear, n: usize) -> Gear {
        let w_out = kmh / 3.6 / p.driveline.r_w;
        let mut out = gear;
        for _ in 0..n {
            out = s.update(
                p,
                &ScheduleInputs {
                    pedal,
                    w_out,
                    gear,
                    shifting: false,
                    dw_out: 0.0,
                },
            );
        }
        out
    }

    #[test]
    fn requests_need_persistence_and_respect_hysteresis() {
        let p = Params::default();
        let mut s = Schedule::default();
        // 30 % pedal, 20 km/h in 1st: above 19.1 → upshift after 100 ms
        assert_eq!(run(&mut s, &p, 0.3, 20.0, 1, 5), 1);
        assert_eq!(run(&mut s, &p, 0.3, 20.0, 1, 6), 2);
        // in 2nd at 17 km/h (between dn 16.1 and up 19.1): hold
        let mut s = Schedule::default();
        assert_eq!(run(&mut s, &p, 0.3, 17.0, 2, 50), 2);
        assert_eq!(run(&mut s, &p, 0.3, 15.5, 2, 11), 1);
        // anti-hunting: right after a completion nothing is requested for 0.5 s
        s.shift_completed();
        assert_eq!(run(&mut s, &p, 0.3, 15.5, 2, 40), 2);
        assert_eq!(run(&mut s, &p, 0.3, 15.5, 2, 15), 1);
    }

    #[test]
    fn an_upshift_at_the_full_pedal_speed_is_not_held_by_the_anti_hunting() {
        let p = Params::default();
        // in 2nd at full pedal: 88 km/h is 6270 rpm (above the 6000 rpm upshift speed);
        // right after a completion the 2-3 comes after its 100 ms persistence
        let mut s = Schedule::default();
        run(&mut s, &p, 1.0, 60.0, 2, 20);
        s.shift_completed();
        assert_eq!(run(&mut s, &p, 1.0, 88.0, 2, 9), 2);
        assert_eq!(run(&mut s, &p, 1.0, 88.0, 2, 1), 3);
        // below it the 0.5 s hold stays (30 % pedal, 2nd above the 32.3 km/h line)
        let mut s = Schedule::default();
        run(&mut s, &p, 0.3, 20.0, 2, 20);
        s.shift_completed();
        assert_eq!(run(&mut s, &p, 0.3, 34.0, 2, 40), 2);
        assert_eq!(run(&mut s, &p, 0.3, 34.0, 2, 15), 3);
    }

    #[test]
    fn kickdown_goes_to_the_lowest_gear_below_6000_rpm() {
        let p = Params::default();
        let mut s = Schedule::default();
        run(&mut s, &p, 0.3, 80.0, 5, 100);
        // step to full pedal at 80 km/h in 5th: 2nd gives 80/3.6/0.31·8.319 = 596 rad/s
        // = 5693 rpm, 1st above 6000 rpm → target 2
        let g = run(&mut s, &p, 1.0, 80.0, 5, 1);
        assert_eq!(g, 2);
    }

    #[test]
    fn a_decelerating_vehicle_downshifts_at_its_line_t_anticipate_ahead() {
        let p = Params::default();
        // pedal released in 3rd, 0.5 km/h above the 3-2 line (19.1 km/h): steady, no request;
        // braking at 2.6 m/s² (2.8 km/h in T_DN_ANTICIPATE) the 3-2 comes after its 100 ms
        // persistence (the 10th update)
        let v_line = v_dn(&p, 3, 0.0) * 3.6;
        let kmh = v_line + 0.5;
        let w_out = kmh / 3.6 / p.driveline.r_w;
        let step = |s: &mut Schedule, a: f64| {
            s.update(
                &p,
                &ScheduleInputs {
                    pedal: 0.0,
                    w_out,
                    gear: 3,
                    shifting: false,
                    dw_out: a / p.driveline.r_w,
                },
            )
        };
        let mut s = Schedule::default();
        assert!((0..50).all(|_| step(&mut s, 0.0) == 3));
        // a mild deceleration does not reach it (0.4 m/s²: 0.43 km/h ahead)
        let mut s = Schedule::default();
        assert!((0..50).all(|_| step(&mut s, -0.4) == 3));
        let mut s = Schedule::default();
        let got: Vec<Gear> = (0..12).map(|_| step(&mut s, -2.6)).collect();
        assert_eq!(got[9..], [2, 2, 2], "{got:?}");
        assert!(got[..9].iter().all(|&g| g == 3), "{got:?}");
        // accelerating: nothing earlier than at the line
        let mut s = Schedule::default();
        assert!((0..50).all(|_| step(&mut s, 2.0) == 3));
    }
}

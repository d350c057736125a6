//! Launch from rest, creep and hold (estimation-and-control §4.10): slip-controlled
//! engagement of the launch clutch K1 (1st or R), replacing the torque converter.
//!   hold  (brake ≥ 0.1, pedal < 0.05): K1 at the kiss point
//!   creep (brake < 0.1, pedal < 0.05): T_K1* ramps to T_creep in 0.5 s
//!   slip  (pedal ≥ 0.05): ω_e* → n_launch(p) = n_0 + n_slope p on the quintic over 0.3 s,
//!         T_K1* = T̂_e − J_e dω_e*/dt + PI(ω_e − ω_e*)
//!   close (slip ω_e − ω_1 < Δω_close, or earlier where the slip closes fast): Δω* from Δω_c
//!         to 0 over t_close on the quintic that starts at the slip's own rate, ω_e* = ω_1 + Δω*,
//!         dω_e*/dt = dω̂_1/dt + dΔω*/dt; then LOCK as in §4.3
//!   hill hold: + K_rb max(0, −dir·ω_w) (dir = +1 in D, −1 in R)

use super::filters::quintic_down;
use super::params::{Params, BAR};
use crate::persist_enum;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LaunchMode {
    #[default]
    Hold,
    Creep,
    Slip,
    Close,
}
persist_enum!(LaunchMode {
    LaunchMode::Hold,
    LaunchMode::Creep,
    LaunchMode::Slip,
    LaunchMode::Close
});

/// Rise of the launch clutch torque's rise-rate limit [N·m/s²] [R]: `dt_launch` (500 N·m/s)
/// in 0.15 s, about half a period of 1st gear's shuffle mode.
pub const LAUNCH_DDT: f64 = 3333.0;

/// Lead of the launch clutch's pressure command over its measured pressure beyond which the
/// torque's rise pauses while the measured pressure still rises faster than
/// [`LAUNCH_P_RISE`] [Pa, Pa/s] [R].
pub const LAUNCH_DP_LEAD: f64 = 0.15 * BAR;
pub const LAUNCH_P_RISE: f64 = 1.0 * BAR;
/// Longest such pause in one launch [s] [R] (the film's catch-up takes 30-50 ms).
pub const LAUNCH_PAUSE_MAX: f64 = 0.06;

/// n_launch(p) [rad/s].
#[must_use]
pub fn launch_speed(p: &Params, pedal: f64) -> f64 {
    p.n_launch0 + p.n_launch_slope * pedal.clamp(0.0, 1.0)
}

/// Creep torque target after `t` s of creep, starting from `t_start`.
#[must_use]
pub fn creep_torque(p: &Params, t_start: f64, t: f64) -> f64 {
    (t_start + p.t_creep * t / 0.5).min(p.t_creep).max(0.0)
}

/// Hill-hold torque addition.
#[must_use]
pub fn rollback_torque(p: &Params, w_out: f64, dir: f64) -> f64 {
    p.k_rb * (-dir * w_out).max(0.0)
}

/// Engine speed reference while slipping: (ω_e*, dω_e*/dt).
#[must_use]
pub fn slip_reference(p: &Params, w_e0: f64, pedal: f64, t: f64) -> (f64, f64) {
    let target = launch_speed(p, pedal);
    let (q, dq) = quintic_down(t / p.t_launch_ramp);
    (
        target + (w_e0 - target) * q,
        (w_e0 - target) * dq / p.t_launch_ramp,
    )
}

/// Largest initial slip rate (as a share of slip0 / t_close) from which the close's quintic
/// reaches zero slip without passing it: p'(s) = (1 − s)²(−30s² + v(1 + 2s − 15s²)) ≤ 0 on
/// [0, 1] needs −v ≤ 2.5.
pub const CLOSE_RATE_MAX: f64 = 2.5;

/// Slip at which the close starts, for the slip rate `rate` now [rad/s, rad/s²]: Δω_close, or
/// more where the slip closes fast (the quintic from that rate needs room:
/// [`CLOSE_RATE_MAX`]).
#[must_use]
pub fn close_start(p: &Params, rate: f64) -> f64 {
    p.dw_close.max(-rate.min(0.0) * p.t_close / CLOSE_RATE_MAX)
}

/// Slip reference while closing: (Δω*, dΔω*/dt), the quintic from `slip0` with the initial
/// slip rate `rate0` (≤ 0; clamped to [`CLOSE_RATE_MAX`]) and zero acceleration, to zero slip,
/// rate and acceleration at `t_close`. Starting at the slip's own rate keeps the engine's
/// acceleration continuous into the close (from a flat start the reference asked the engine at
/// once for the hub's acceleration: a launch's clutch torque fell 40 N.m in 25 ms, -71 m/s³).
#[must_use]
pub fn close_reference(p: &Params, slip0: f64, rate0: f64, t: f64) -> (f64, f64) {
    let tau = t / p.t_close;
    let (q, dq) = quintic_down(tau);
    let v = if slip0 > 0.0 {
        (rate0 * p.t_close / slip0).clamp(-CLOSE_RATE_MAX, 0.0)
    } else {
        0.0
    };
    let s = tau.clamp(0.0, 1.0);
    let (s2, s3) = (s * s, s * s * s);
    // H1(s) = s − 6s³ + 8s⁴ − 3s⁵ (unit initial slope), H1' = (1 − s)²(1 + 2s − 15s²)
    let h1 = s - 6.0 * s3 + 8.0 * s2 * s2 - 3.0 * s3 * s2;
    let dh1 = if (0.0..=1.0).contains(&tau) {
        (1.0 - s) * (1.0 - s) * (1.0 + 2.0 * s - 15.0 * s2)
    } else {
        0.0
    };
    (slip0 * (q + v * h1), slip0 * (dq + v * dh1) / p.t_close)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::controller::params::RPM;

    #[test]
    fn launch_references() {
        let p = Params::default();
        // §4.10: 1600 rpm at 30 % pedal
        assert!((launch_speed(&p, 0.3) - 1600.0 * RPM).abs() < 1e-9);
        let (w0, d0) = slip_reference(&p, 750.0 * RPM, 0.3, 0.0);
        assert!((w0 - 750.0 * RPM).abs() < 1e-9 && d0 == 0.0);
        let (w1, d1) = slip_reference(&p, 750.0 * RPM, 0.3, 0.3);
        assert!((w1 - 1600.0 * RPM).abs() < 1e-9 && d1.abs() < 1e-12);
        // half-way through the quintic close: half the slip, the quintic's peak rate 15/8
        let (s, ds) = close_reference(&p, 30.0, 0.0, 0.5 * p.t_close);
        assert!((s - 15.0).abs() < 1e-9 && (ds + 1.875 * 30.0 / p.t_close).abs() < 1e-9);
        // from the slip's own rate: that rate at the start, then down to zero slip, rate and
        // acceleration without passing zero, at the largest rate the quintic allows too
        for rate0 in [-100.0, -30.0 * CLOSE_RATE_MAX / p.t_close, -1.0e4] {
            let (s0, ds0) = close_reference(&p, 30.0, rate0, 0.0);
            let v = rate0.max(-30.0 * CLOSE_RATE_MAX / p.t_close);
            assert!(
                (s0 - 30.0).abs() < 1e-12 && (ds0 - v).abs() < 1e-9,
                "{ds0} {v}"
            );
            let (s1, ds1) = close_reference(&p, 30.0, rate0, p.t_close);
            assert!(s1.abs() < 1e-9 && ds1.abs() < 1e-9);
            let mut prev = 30.0;
            for k in 1..=400 {
                let (sk, _) = close_reference(&p, 30.0, rate0, p.t_close * f64::from(k) / 400.0);
                assert!(sk <= prev + 1e-12 && sk >= -1e-9, "{rate0} {k} {sk}");
                prev = sk;
            }
        }
        // the close starts at Δω_close, or where the slip closes too fast for it, earlier
        assert_eq!(close_start(&p, 0.0), p.dw_close);
        assert!((close_start(&p, -500.0) - 500.0 * p.t_close / CLOSE_RATE_MAX).abs() < 1e-9);
        assert_eq!(creep_torque(&p, 0.0, 0.25), 10.0);
        assert_eq!(creep_torque(&p, 0.0, 2.0), 20.0);
        assert_eq!(rollback_torque(&p, -0.01, 1.0), 5.0);
        assert_eq!(rollback_torque(&p, 0.01, 1.0), 0.0);
        assert_eq!(rollback_torque(&p, 0.01, -1.0), 5.0);
    }
}

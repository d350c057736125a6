//! Launch from rest, creep and hold (estimation-and-control §4.10): slip-controlled
//! engagement of the launch clutch K1 (1st or R), replacing the torque converter.
//!   hold  (brake ≥ 0.1, pedal < 0.05): K1 at the kiss point
//!   creep (brake < 0.1, pedal < 0.05): T_K1* ramps to T_creep in 0.5 s
//!   slip  (pedal ≥ 0.05): ω_e* → n_launch(p) = n_0 + n_slope p on the quintic over 0.3 s,
//!         T_K1* = T̂_e − J_e dω_e*/dt + PI(ω_e − ω_e*)
//!   close (slip ω_e − ω_1 < Δω_close): Δω* = Δω_c q((t − t_c)/t_close), ω_e* = ω_1 + Δω*,
//!         dω_e*/dt = dω̂_1/dt + dΔω*/dt; then LOCK as in §4.3
//!   hill hold: + K_rb max(0, −dir·ω_w) (dir = +1 in D, −1 in R)

use super::filters::quintic_down;
use super::params::Params;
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

/// Slip reference while closing: (Δω*, dΔω*/dt).
#[must_use]
pub fn close_reference(p: &Params, slip0: f64, t: f64) -> (f64, f64) {
    let (q, dq) = quintic_down(t / p.t_close);
    (slip0 * q, slip0 * dq / p.t_close)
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
        let (s, ds) = close_reference(&p, 30.0, 0.5 * p.t_close);
        assert!((s - 15.0).abs() < 1e-9 && (ds + 1.875 * 30.0 / p.t_close).abs() < 1e-9);
        assert_eq!(creep_torque(&p, 0.0, 0.25), 10.0);
        assert_eq!(creep_torque(&p, 0.0, 2.0), 20.0);
        assert_eq!(rollback_torque(&p, -0.01, 1.0), 5.0);
        assert_eq!(rollback_torque(&p, 0.01, 1.0), 0.0);
        assert_eq!(rollback_torque(&p, 0.01, -1.0), 5.0);
    }
}

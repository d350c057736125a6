//! Karnopp stick–slip element (plant-model §4.5, Karnopp 1985), the pattern shared by
//! the wheel brakes, the engine's no-reverse limit and (with the constraint solver of
//! §4.3) the clutches.
//!
//! A friction element between a body of speed `w` (relative to its counterpart) and
//! ground transmits, when slipping, its kinetic torque `capacity * sgn(w)`; inside the
//! band `|w| < band` it transmits whatever torque keeps the body at rest — the *hold*
//! torque, which cancels the other torques `t_other` on the body and adds a
//! Baumgarte term `inertia * w / tau` that pulls the residual band speed to zero —
//! provided that torque does not exceed the static capacity (break-away otherwise).
//!
//! Sign convention: the returned torque *opposes* motion, i.e. the body equation is
//! `inertia * dw/dt = t_other - t_friction`.
//!
//! The mode (stuck or slipping) is latched by the caller between events: the rhs of
//! the ODE stays smooth within a mode and the integrator locates the switching
//! surfaces through [`stick_event_functions`].

/// Whether the element is held (stuck) or slipping.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    Slip,
    Stuck,
}

/// Friction torque (opposing motion) of an element in mode `mode`.
///
/// * `w` – relative speed of the body, `band` – Karnopp band half-width,
/// * `t_other` – sum of all other torques on the body,
/// * `capacity` – static = kinetic capacity magnitude (≥ 0),
/// * `inertia`, `tau` – body inertia and Baumgarte time constant.
#[must_use]
pub fn friction_torque(
    mode: Mode,
    w: f64,
    t_other: f64,
    capacity: f64,
    inertia: f64,
    tau: f64,
) -> f64 {
    let cap = capacity.max(0.0);
    match mode {
        Mode::Stuck => (t_other + inertia * w / tau).clamp(-cap, cap),
        Mode::Slip => {
            if w > 0.0 {
                cap
            } else if w < 0.0 {
                -cap
            } else {
                // At exactly zero speed a slipping element opposes the drive.
                t_other.clamp(-cap, cap)
            }
        }
    }
}

/// The mode the element should be in for the given state: stuck iff inside the band
/// and the hold torque does not exceed the capacity.
#[must_use]
pub fn mode_for(w: f64, band: f64, t_other: f64, capacity: f64, inertia: f64, tau: f64) -> Mode {
    let hold = t_other + inertia * w / tau;
    if w.abs() < band && hold.abs() <= capacity.max(0.0) {
        Mode::Stuck
    } else {
        Mode::Slip
    }
}

/// Two switching functions whose sign changes mark a possible mode change:
/// `|w| - band` (band entry/exit) and `capacity - |hold|` (break-away / re-stick).
#[must_use]
pub fn stick_event_functions(
    w: f64,
    band: f64,
    t_other: f64,
    capacity: f64,
    inertia: f64,
    tau: f64,
) -> [f64; 2] {
    let hold = t_other + inertia * w / tau;
    [w.abs() - band, capacity.max(0.0) - hold.abs()]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stuck_element_cancels_other_torque_and_pulls_speed_to_zero() {
        // J dw/dt = t_other - T_f  with T_f = t_other + J w / tau  =>  dw/dt = -w / tau.
        let (j, tau, w, t_other) = (2.0, 0.01, 0.003, 35.0);
        let tf = friction_torque(Mode::Stuck, w, t_other, 1000.0, j, tau);
        let dw = (t_other - tf) / j;
        assert!((dw + w / tau).abs() < 1e-12, "dw = {dw}");
    }

    #[test]
    fn stuck_torque_is_limited_to_capacity() {
        let tf = friction_torque(Mode::Stuck, 0.0, 500.0, 120.0, 1.0, 0.01);
        assert_eq!(tf, 120.0);
        assert_eq!(mode_for(0.0, 0.1, 500.0, 120.0, 1.0, 0.01), Mode::Slip);
        assert_eq!(mode_for(0.0, 0.1, 100.0, 120.0, 1.0, 0.01), Mode::Stuck);
        assert_eq!(mode_for(0.2, 0.1, 0.0, 120.0, 1.0, 0.01), Mode::Slip);
    }

    #[test]
    fn slipping_element_opposes_motion_with_capacity() {
        assert_eq!(
            friction_torque(Mode::Slip, 3.0, -50.0, 80.0, 1.0, 0.01),
            80.0
        );
        assert_eq!(
            friction_torque(Mode::Slip, -3.0, 50.0, 80.0, 1.0, 0.01),
            -80.0
        );
        assert_eq!(
            friction_torque(Mode::Slip, 0.0, 50.0, 80.0, 1.0, 0.01),
            50.0
        );
    }

    #[test]
    fn event_functions_change_sign_at_band_and_breakaway() {
        let [g_band, g_cap] = stick_event_functions(0.05, 0.1, 90.0, 100.0, 1.0, 0.01);
        assert!(g_band < 0.0 && g_cap > 0.0);
        let [g_band, g_cap] = stick_event_functions(0.15, 0.1, 110.0, 100.0, 1.0, 0.01);
        assert!(g_band > 0.0 && g_cap < 0.0);
    }
}

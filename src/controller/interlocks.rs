//! Saturations, rate limits and safety interlocks (estimation-and-control §4.9).
//!   L1  0 ≤ P_cmd,k ≤ P_max;  P_line ∈ [P_line,min, P_line,max], ≥ max(P_1, P_2, p_sync) + 1.5 bar
//!   L2  |dP_cmd,k/dt| ≤ 150 bar/s except the fill pulse and the release to standby
//!   L3  throttle ∈ [0, 1.449] rad, ≤ 600 °/s; retard ∈ [0, 30°]; spark ∈ [−20, 50] deg
//!   I1  outside the torque phase, with gears on both shafts, min(P_1, P_2) ≤ P_kp
//!   I2  both clutches locked with different gears engaged (moving) → drop the non-target
//!   I3  forks move only on an open shaft (in `preselection`); no apply on a shaft in neutral
//!   I5  ω_e < 650 rpm with a clutch loaded → both clutches to standby
//!   I6  |p_meas − P_cmd| > 3 bar for longer than 100 + 200 ms → SAFE
//!   I7  phase timeouts (in the sequencer) → ABORT
//!   I8  an estimate not finite or outside bounds → rejected, last good set kept, θ_nom after
//!       5 rejections (`adaptation` / `estimation::publish`)
//!   plus a sensor range check: a sensor at or beyond its declared range (the FMI layer
//!   clamps out-of-range inputs onto it) → SENSOR and the limp home of `plausibility` (which
//!   also checks the sensors' plausibility inside their range), not finite → SAFE.
//! `ctl_fault` latches the bits below.

use super::filters::{rate_limit, Debounce};
use super::params::{Params, BAR, RPM};

pub const TIEUP_CMD: i32 = 1;
pub const TIEUP_DETECT: i32 = 2;
pub const SYNC_INTERLOCK: i32 = 4;
pub const OVERSPEED: i32 = 8;
pub const STALL: i32 = 16;
pub const PRESSURE: i32 = 32;
pub const TIMEOUT: i32 = 64;
pub const FORK_TIMEOUT: i32 = 128;
pub const SENSOR: i32 = 256;
/// I5: the engine speed below which an applied clutch is a stall risk [rad/s].
pub const STALL_SPEED: f64 = 650.0 * RPM;
/// I8: an estimate that is not finite or outside the §3.7 bounds was rejected.
pub const ESTIMATOR: i32 = 512;

/// L1 + L2 for one clutch setpoint. The fill profile (`fill`: the pulse, its end onto the
/// hold, the hold and the squeeze) and a release to standby are not rate-limited (§4.9 L2);
/// at 150 bar/s the fall from a 6 bar pulse onto the hold took 38 ms, a pulse 20 ms longer
/// than planned that landed the piston at the pulse pressure.
#[must_use]
pub fn limit_clutch(p: &Params, prev: f64, target: f64, standby: f64, fill: bool) -> f64 {
    let t = target.clamp(0.0, p.p_max);
    if fill || t <= standby {
        t
    } else {
        rate_limit(prev, t, p.dp_rate, p.h)
    }
}

/// L1 line-pressure setpoint.
#[must_use]
pub fn line_setpoint(p: &Params, p1: f64, p2: f64, sync: f64) -> f64 {
    (p1.max(p2).max(sync) + 1.5 * BAR).clamp(p.p_line_min, p.p_line_max)
}

/// Synchronizer supply pressure [Pa] of [`line_setpoint`]: `p_sync` for the forks where a
/// shift or a launch waits for the gear (`urgent`), [`P_SYNC_SHIFT`] for a preselection inside
/// a running shift (a power-on downshift that started with its gear still to engage),
/// [`P_SYNC_COMFORT`] for one that nothing waits for, 0 with the forks idle.
#[must_use]
pub fn sync_pressure(p: &Params, forks_busy: bool, in_shift: bool, urgent: bool) -> f64 {
    match (forks_busy, in_shift, urgent) {
        (false, _, _) => 0.0,
        (true, true, _) => P_SYNC_SHIFT.min(p.p_sync),
        (true, false, true) => p.p_sync,
        (true, false, false) => P_SYNC_COMFORT.min(p.p_sync),
    }
}

/// Synchronizer supply pressure of a preselection that no shift waits for [Pa] [R]: the
/// cone's torque reacts on the output through the gear's ratio; braking to a stop with both
/// clutches open, 1st's synchronisation at 16.5 bar of line pressure (58 N·m on the cone, 85
/// rad/s in 60 ms, ~800 N·m at the wheels) shook the car with ±22 m/s³.
pub const P_SYNC_COMFORT: f64 = 6.0 * BAR;

/// Synchronizer supply pressure of a preselection while coasting [Pa] [R]: the line falls
/// to its minimum (the locked clutch holds the coast torque only, see
/// `feedforward::coast_hold_pressure`); at the comfort pressure a coast 4-3 requested during
/// 3rd's synchronisation had the cone's 20 N.m at 3rd's idler end inside its window, 13 m/s3.
pub const P_SYNC_COAST: f64 = 3.5 * BAR;

/// Synchronizer supply pressure of a preselection inside a shift [Pa] [R]: the cone's torque
/// reacts on the output shaft (a 6-3 kickdown's 3rd-gear synchronisation at 16.5 bar of line
/// pressure: -0.45 m/s² in 25 ms, a jerk of 20 m/s³); at 7.5 bar of line it takes about half
/// the force, and twice the time, still inside the engine's run-up.
pub const P_SYNC_SHIFT: f64 = 6.0 * BAR;

/// I1: true when both clutches would hold capacity outside the torque phase.
#[must_use]
pub fn tie_up_command(
    p_set: [f64; 2],
    p_kp: [f64; 2],
    both_engaged: bool,
    in_torque_phase: bool,
) -> bool {
    both_engaged && !in_torque_phase && p_set[0] > p_kp[0] && p_set[1] > p_kp[1]
}

/// I5: engine below 650 rpm with a loaded clutch.
#[must_use]
pub fn stall_risk(w_e: f64, p_set: [f64; 2], p_kp: [f64; 2]) -> bool {
    w_e < STALL_SPEED && (p_set[0] > p_kp[0] + 0.2 * BAR || p_set[1] > p_kp[1] + 0.2 * BAR)
}

/// I6 per clutch: tracking error beyond 3 bar for longer than 0.3 s.
pub fn pressure_fault(timer: &mut Debounce, p_cmd: f64, p_meas: f64, h: f64) -> bool {
    timer.update((p_meas - p_cmd).abs() > 3.0 * BAR, h, 0.3)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clutch_limits() {
        let p = Params::default();
        // L2: 150 bar/s → 0.15 bar per 1 ms tick
        let v = limit_clutch(&p, 2.0 * BAR, 8.0 * BAR, 1.2 * BAR, false);
        assert!((v - 2.15 * BAR).abs() < 1e-6);
        // fill pulse rises at once and ends onto the hold at once; release to standby at once
        assert_eq!(
            limit_clutch(&p, 1.0 * BAR, 3.0 * BAR, 1.2 * BAR, true),
            3.0 * BAR
        );
        assert_eq!(
            limit_clutch(&p, 7.5 * BAR, 1.8 * BAR, 1.2 * BAR, true),
            1.8 * BAR
        );
        assert_eq!(
            limit_clutch(&p, 6.0 * BAR, 1.0 * BAR, 1.2 * BAR, false),
            1.0 * BAR
        );
        // L1 clamp
        assert_eq!(
            limit_clutch(&p, 10.0 * BAR, 30.0 * BAR, 1.2 * BAR, true),
            10.0 * BAR
        );
        assert_eq!(line_setpoint(&p, 6.0 * BAR, 1.0 * BAR, 0.0), 7.5 * BAR);
        assert_eq!(line_setpoint(&p, 0.0, 0.0, 0.0), 5.0 * BAR);
        assert_eq!(
            line_setpoint(&p, 6.0 * BAR, 0.0, sync_pressure(&p, true, false, true)),
            16.5 * BAR
        );
        assert_eq!(sync_pressure(&p, false, true, true), 0.0);
        assert_eq!(
            line_setpoint(&p, 3.0 * BAR, 0.0, sync_pressure(&p, true, true, true)),
            7.5 * BAR
        );
        // a preselection nothing waits for: the comfort pressure
        assert_eq!(
            line_setpoint(&p, 3.0 * BAR, 0.0, sync_pressure(&p, true, false, false)),
            7.5 * BAR
        );
        // coasting (the locked clutch at its coast hold): the line at its minimum
        assert_eq!(
            line_setpoint(&p, 3.0 * BAR, 0.0, P_SYNC_COAST),
            p.p_line_min
        );
    }

    #[test]
    fn interlock_predicates() {
        let kp = [1.53 * BAR, 0.95 * BAR];
        assert!(tie_up_command([5.0 * BAR, 2.0 * BAR], kp, true, false));
        assert!(!tie_up_command([5.0 * BAR, 2.0 * BAR], kp, true, true));
        assert!(!tie_up_command([5.0 * BAR, 0.95 * BAR], kp, true, false));
        assert!(stall_risk(600.0 * RPM, [5.0 * BAR, 0.0], kp));
        assert!(!stall_risk(700.0 * RPM, [5.0 * BAR, 0.0], kp));
        let mut t = Debounce::default();
        let mut fired_at = None;
        for k in 0..500 {
            if pressure_fault(&mut t, 8.0 * BAR, 4.0 * BAR, 1e-3) && fired_at.is_none() {
                fired_at = Some(k);
            }
        }
        assert_eq!(fired_at, Some(299));
    }
}

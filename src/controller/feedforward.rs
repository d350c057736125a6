//! Feedforward: inversion of the simplified model of §2 with the static friction model
//! (estimation-and-control §4.3, §4.5). Pure functions of measured/estimated signals
//! and a friction parameter set θ (the adaptation seam: pass θ̂ instead of θ_nom).
//!
//!   T_in = T̂_e − J_e dω̂_e/dt                                  (drum torque to the clutches)
//!   fill:    P_on = P_kp + ΔP_fill for t_fill,pulse, then P_kp + 0.15 bar until the sensor
//!            shows the kiss point (≥ P_kp + 0.1 bar) and t ≥ t_fill.
//!            [R] change: the spec's kiss hold P_kp − 0.1 bar cannot complete the stroke: the
//!            piston needs (F_rs(x_kiss) + F_seal)/A_p ≈ P_kp + 0.05 bar to reach the kiss
//!            point (K2's P_kp − 0.1 bar is even below its spring preload). During the stroke
//!            the chamber reads the spring balance ≤ P_kp + 0.05 bar, so a reading above
//!            P_kp + 0.1 bar means the piston is at the pack
//!   torque:  σ = 3τ² − 2τ³ (or linear), T_on* = T_on0 + σ(τ + t_lead/t_tp)(T_in − T_on0),
//!            C_off* = max((1 − σ) T_in k_m, 0) (the spec's form), T_on0 the on-coming torque
//!            at the torque-phase start (kiss-point film shear and squeeze) from the static
//!            model at the measured pressure. [R] note: C_off* = (1 − σ)(T_in − T_on0) k_m,
//!            used before, trusted that T_on0: at the fill end the squeeze film still holds the
//!            on-coming torque well below it (2-3 at 30 %: 11 against 45 N·m), the off-going
//!            capacity stepped down by k_m T_on0 and slipped ~30 ms into the phase (flare
//!            0.9 rpm, 0.3-1.3 rad/s)
//!            P_on = P_of(T_on*, |Δω_on|), P_off = P_of_lock(C_off*) (P_kp − 0.2 bar at σ = 1)
//!   inertia: Δ = ω_e − R_b ω_w,  Δ*(t) = Δ_end + (Δ_0 − Δ_end) q(τ),  q = 1 − 10τ³ + 15τ⁴ − 6τ⁵
//!            ω_e* = R_b ω_w + Δ*,  dω_e*/dt = R_b dω̂_w/dt + (Δ_0 − Δ_end) q'(τ)/t_ip
//!            T_c* = T̂_e − J_e dω_e*/dt                         (2.7): torque of the clutch
//!            that controls the engine speed; capacity C = max(sgn(Δω_c) T_c*, 0)
//!            power-on upshift: ΔT_red,ff = max(−J_e dω_e*/dt, 0)
//!   lock:    P_hold = min(P_max, P_of_lock(k_res T_e,max)), ramp over t_lock_ramp
//!            (coasting while a preselection's ring blocks: P_of_lock(k_res max(|T_in|,
//!            60 N·m)), [`coast_hold_pressure`], so the line can fall)

use super::filters::{quintic_down, smoothstep};
use super::model::{ClutchGeom, FrictionParams};
use super::params::{Params, BAR};

/// T_in: torque the drum delivers to the clutches.
#[must_use]
pub fn drum_torque(t_e: f64, j_e: f64, dw_e: f64) -> f64 {
    t_e - j_e * dw_e
}

/// Fill command of the on-coming clutch at time `t` since fill start.
#[must_use]
pub fn fill_pressure(p: &Params, c: &ClutchGeom, t: f64) -> f64 {
    if t < c.t_pulse {
        c.p_kp + p.dp_fill
    } else {
        c.p_kp + p.dp_fill_hold
    }
}

/// Fill complete (the piston on the pack): minimum time elapsed, the pulse over for 10 ms and
/// the sensor `dp_land` over the kiss point, on its way to the hold (which is higher, so
/// that the proportional valve stays open while the piston strokes). (Not the kiss point plus
/// 0.1 bar: a stroking piston reads its spring balance plus the drag of the open pack's
/// squeeze film, on the physical hydraulics 0.2-0.3 bar over the kiss point at the stroke's
/// flow, and the coast 5-4 started its inertia phase 0.1 s before the landing.)
#[must_use]
pub fn fill_done(p: &Params, c: &ClutchGeom, t: f64, p_meas: f64) -> bool {
    t >= p.t_fill.max(c.t_pulse + 0.01) - 1e-9 && p_meas >= c.p_kp + p.dp_land
}

/// Standby pressure (clutch open, piston released): P_kp − 0.3 bar.
#[must_use]
pub fn standby(c: &ClutchGeom) -> f64 {
    (c.p_kp - 0.3 * BAR).max(0.0)
}

/// Standby pressures of both clutches at drum speed `w_e`: 0.3 bar below the kiss point at
/// that speed ([`ClutchGeom::at_speed`]; the centrifugal force lowers it).
#[must_use]
pub fn standby_at(p: &Params, w_e: f64) -> [f64; 2] {
    [
        standby(&p.clutch[0].at_speed(w_e)),
        standby(&p.clutch[1].at_speed(w_e)),
    ]
}

/// Kiss points of both clutches at drum speed `w_e` ([`ClutchGeom::at_speed`]).
#[must_use]
pub fn kiss_points_at(p: &Params, w_e: f64) -> [f64; 2] {
    [
        p.clutch[0].at_speed(w_e).p_kp,
        p.clutch[1].at_speed(w_e).p_kp,
    ]
}

/// Pressure that holds a locked clutch against `k_res` times the torque `t` [Pa], at most
/// `p_max`.
fn hold_for(p: &Params, c: &ClutchGeom, th: &FrictionParams, t: f64) -> f64 {
    c.pressure_for_locked(th, p.k_res * t).min(p.p_max)
}

/// Hold pressure of a locked clutch.
#[must_use]
pub fn hold_pressure(p: &Params, c: &ClutchGeom, th: &FrictionParams) -> f64 {
    hold_for(p, c, th, p.t_e_max)
}

/// Torque a coasting locked clutch holds at least [N·m] [R]: the engine's drag at fuel cut
/// is 20-40 N·m; the margin covers a tip-in until the hold has risen (150 bar/s).
const T_COAST_HOLD: f64 = 60.0;

/// Hold pressure of a locked clutch while coasting [Pa]: k_res times the drum torque `t_in`,
/// at least [`T_COAST_HOLD`], so the line pressure (and with it a preselection's cone force)
/// can fall to the coast synchronisation's.
#[must_use]
pub fn coast_hold_pressure(p: &Params, c: &ClutchGeom, th: &FrictionParams, t_in: f64) -> f64 {
    hold_for(p, c, th, t_in.abs().max(T_COAST_HOLD))
}

/// Torque-phase commands: (P_on, P_off, T_on*, C_off*).
#[must_use]
#[allow(clippy::too_many_arguments)]
pub fn torque_phase(
    p: &Params,
    on: (&ClutchGeom, &FrictionParams),
    off: (&ClutchGeom, &FrictionParams),
    (sigma_on, sigma): (f64, f64),
    (t_in, t_on0): (f64, f64),
    slip_on: f64,
    hold_off: Option<f64>,
) -> (f64, f64, f64, f64) {
    let t_in = t_in.max(0.0);
    // the hand-over starts from what the on-coming clutch already carries
    let t0 = t_on0.clamp(0.0, t_in);
    let t_on = t0 + sigma_on * (t_in - t0);
    let p_on = on.0.pressure_for(on.1, t_on, slip_on);
    let c_off = match hold_off {
        Some(c) => c,
        None => ((1.0 - sigma) * t_in * p.k_m).max(0.0),
    };
    let p_off = if hold_off.is_none() && sigma >= OFF_DRAIN_SIGMA {
        // the off-going clutch drains for the last few per cent of the hand-over: its film,
        // squeezed from the lock, has to open before the inertia phase makes it slip, or its
        // drag pulls the output (-15 N.m at the 2-3's phase start, a jerk of 11-12 m/s3)
        0.0
    } else if (sigma >= 1.0 && hold_off.is_none()) || hold_off == Some(0.0) {
        off.0.p_kp - 0.2 * BAR
    } else {
        off.0.pressure_for_locked(off.1, c_off)
    };
    (p_on, p_off.max(0.0), t_on, c_off)
}

/// Share of a power-on upshift's hand-over from which the off-going clutch drains [-] [R].
pub const OFF_DRAIN_SIGMA: f64 = 0.95;

/// σ of the torque phase at normalised time τ: 0 = the spec's σ = 3τ² − 2τ³, 1 = linear.
/// [R] option: the axle torque falls monotonically through the torque phase, so the
/// jerk there is ∝ dσ/dτ; the linear ramp has the smallest peak (1 instead of 1.5 ΔT/t_tp);
/// its corners are rounded by the pressure lag of the actuator.
#[must_use]
pub fn torque_ramp(shape: i32, tau: f64) -> f64 {
    if shape == 1 {
        tau.clamp(0.0, 1.0)
    } else {
        smoothstep(tau)
    }
}

/// Inertia-phase engine-speed reference.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpeedRef {
    /// Slip reference Δ* = ω_e* − R_b ω_w [rad/s].
    pub slip: f64,
    pub w_e: f64,
    pub dw_e: f64,
}

impl SpeedRef {
    /// The reference with its speed taken on the measured on-coming shaft `w_sh` instead of
    /// the output observer's R_b ω̂_w as the slip reference falls below `s_blend` (linearly,
    /// fully at Δ* = 0) [R]: at the lock the slip loop tracks the clutch's own slip. (R_b ω̂_w
    /// lags an accelerating vehicle: on the hill start's grade it sat 1.4 rad/s below the
    /// shaft, the loop read the engine that far above its reference with the slip on it and
    /// closed the last rad/s at 110 rad/s².)
    #[must_use]
    pub fn on_shaft(self, w_sh: f64, s_blend: f64) -> Self {
        if s_blend.is_nan() || s_blend <= 0.0 || !w_sh.is_finite() {
            return self;
        }
        let base = self.w_e - self.slip;
        let beta = (1.0 - self.slip.abs() / s_blend).clamp(0.0, 1.0);
        SpeedRef {
            w_e: base + beta * (w_sh - base) + self.slip,
            ..self
        }
    }
}

/// Speed-change profile 1 − q(τ) of the inertia phase, (F, dF/dτ). `ramp` = 0: the spec's
/// quintic 10τ³ − 15τ⁴ + 6τ⁵ (peak slope 1.875). `ramp` r ∈ (0, 0.5): a plateau of the
/// slope with smoothstep ramps of width r at both ends (peak slope 1/(1 − r), zero slope
/// and curvature at both ends) [R]: it spreads the engine deceleration evenly over the
/// phase, so the spark authority covers it and the clutch torque stays flat.
#[must_use]
pub fn speed_profile(tau: f64, ramp: f64) -> (f64, f64) {
    if ramp <= 0.0 || ramp >= 0.5 {
        let (q, dq) = quintic_down(tau);
        return (1.0 - q, -dq);
    }
    let t = tau.clamp(0.0, 1.0);
    let r = ramp;
    let k = 1.0 / (1.0 - r);
    // ∫₀ˣ smoothstep = x³ − x⁴/2
    let big_s = |x: f64| x * x * x - 0.5 * x * x * x * x;
    let rise = |x: f64| (r * big_s(x / r) * k, smoothstep(x / r) * k);
    if t < r {
        rise(t)
    } else if t > 1.0 - r {
        let (f, df) = rise(1.0 - t);
        (1.0 - f, df)
    } else {
        ((0.5 * r + t - r) * k, k)
    }
}

/// Quintic Hermite basis with zero curvature at both ends: H1(τ) = τ − 6τ³ + 8τ⁴ − 3τ⁵
/// (H1(0) = H1(1) = 0, H1'(0) = 1, H1'(1) = 0, H1'' = 0 at both ends) and H1'.
#[must_use]
pub fn hermite_slope(tau: f64) -> (f64, f64) {
    if !(0.0..=1.0).contains(&tau) {
        return (0.0, 0.0);
    }
    let t2 = tau * tau;
    (
        tau - t2 * tau * (6.0 - 8.0 * tau + 3.0 * t2),
        1.0 - t2 * (18.0 - 32.0 * tau + 15.0 * t2),
    )
}

/// Quintic engine-speed reference (§4.3) at `t` since phase start. [R] extension: the slip
/// reference also starts with the slip rate `v0` the phase inherits (the old gear still
/// locked: v0 = (R_a − R_b) dω_w/dt), Δ* = Δ_end + (Δ_0 − Δ_end) q(τ) + v0 t_ip H1(τ), so
/// that the engine-speed reference, and with it the clutch torque (2.7), has no step in
/// acceleration at the phase entry; v0 = 0 gives the spec's quintic.
#[must_use]
#[allow(clippy::too_many_arguments)]
pub fn speed_ref(
    (delta0, v0): (f64, f64),
    delta_end: f64,
    (t, t_ip, ramp): (f64, f64, f64),
    r_b: f64,
    w_out: f64,
    dw_out: f64,
) -> SpeedRef {
    let tau = if t_ip > 0.0 { t / t_ip } else { 1.0 };
    let (f, df) = speed_profile(tau, ramp);
    let (q, dq) = (1.0 - f, -df);
    let (hs, dhs) = hermite_slope(tau);
    let slip = delta_end + (delta0 - delta_end) * q + v0 * t_ip * hs;
    let dslip = if t_ip > 0.0 {
        (delta0 - delta_end) * dq / t_ip + v0 * dhs
    } else {
        0.0
    };
    SpeedRef {
        slip,
        w_e: r_b * w_out + slip,
        dw_e: r_b * dw_out + dslip,
    }
}

/// Lock-up tail of the power-on upshift slip reference [R]: the inertia-phase profile ends
/// at Δ_c = v_c t_tail with the slip rate −v_c (the term v_c t_ip H1(1 − τ) adds that end
/// slope with zero curvature at both ends and nothing at the phase start), then the slip
/// closes along Δ* = Δ_c − v_c (t − t_ip) to 0. The clutch locks at the approach rate v_c
/// (§6.4: ≤ 100 rad/s²) instead of at whatever rate the tracking error collapses with
/// when the plant's clutch sticks. `r` is `speed_ref` with Δ_end = Δ_c at min(t, t_ip).
#[must_use]
pub fn with_lock_tail(r: SpeedRef, t: f64, t_ip: f64, (v_c, t_tail): (f64, f64)) -> SpeedRef {
    if v_c <= 0.0 || t_tail <= 0.0 || t_ip <= 0.0 {
        return r;
    }
    let w_out_term = r.w_e - r.slip;
    let (slip, d_extra) = if t <= t_ip {
        let (h, dh) = hermite_slope(1.0 - t / t_ip);
        (r.slip + v_c * t_ip * h, -v_c * dh)
    } else {
        let s = v_c * t_tail - v_c * (t - t_ip);
        if s > 0.0 {
            (s, -v_c)
        } else {
            (0.0, 0.0)
        }
    };
    SpeedRef {
        slip,
        w_e: w_out_term + slip,
        dw_e: r.dw_e + d_extra,
    }
}

/// Torque the speed-controlling clutch must transmit (drum → hub) for `dw_ref` (2.7),
/// and its capacity for the slip direction `dir` (+1 drum leads, −1 hub leads).
#[must_use]
pub fn controlling_torque(t_e: f64, j_e: f64, dw_ref: f64, fb: f64, dir: f64) -> (f64, f64) {
    let t = t_e - j_e * dw_ref + fb;
    (t, (dir * t).max(0.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn near_the_lock_the_reference_moves_onto_the_measured_shaft() {
        // R_b ω̂_w 1.4 rad/s below the shaft (an accelerating vehicle): far from the lock the
        // reference stays on the observer, at Δ* = 0 it is on the shaft, linearly between;
        // the slip reference and the rate are kept
        let r = SpeedRef {
            slip: 20.0,
            w_e: 300.0 + 20.0,
            dw_e: -150.0,
        };
        let w_sh = 301.4;
        assert_eq!(r.on_shaft(w_sh, 5.0), r);
        let near = SpeedRef {
            slip: 2.5,
            w_e: 302.5,
            ..r
        };
        let m = near.on_shaft(w_sh, 5.0);
        assert!((m.w_e - (300.0 + 0.5 * 1.4 + 2.5)).abs() < 1e-12, "{m:?}");
        assert_eq!((m.slip, m.dw_e), (near.slip, near.dw_e));
        let at = SpeedRef {
            slip: 0.0,
            w_e: 300.0,
            ..r
        };
        assert!((at.on_shaft(w_sh, 5.0).w_e - w_sh).abs() < 1e-12);
        // off: no blend width or no shaft speed
        assert_eq!(near.on_shaft(w_sh, 0.0), near);
        assert_eq!(near.on_shaft(f64::NAN, 5.0), near);
    }

    fn k1() -> (ClutchGeom, FrictionParams) {
        let p = Params::default();
        (p.clutch[0], p.theta_nom[0])
    }

    #[test]
    fn torque_phase_hands_over_the_drum_torque() {
        let p = Params::default();
        let (c, th) = k1();
        let t_in = 120.0;
        // start: off holds k_m T_in locked, on carries nothing (kiss point)
        let (p_on, p_off, t_on, c_off) = torque_phase(
            &p,
            (&c, &th),
            (&c, &th),
            (0.0, 0.0),
            (t_in, 0.0),
            90.0,
            None,
        );
        assert_eq!(t_on, 0.0);
        assert!((p_on - c.p_kp).abs() < 1e-9);
        assert!((c_off - 1.15 * t_in).abs() < 1e-12);
        assert!((c.capacity_locked(&th, p_off) - 1.15 * t_in).abs() < 1e-9);
        // middle: half each, torques sum to T_in (k_m margin on off)
        let s = torque_ramp(0, 0.5);
        assert_eq!(torque_ramp(1, 0.25), 0.25);
        let (p_on, _, t_on, c_off) =
            torque_phase(&p, (&c, &th), (&c, &th), (s, s), (t_in, 0.0), 90.0, None);
        assert!((t_on - 60.0).abs() < 1e-12 && (c_off - 0.5 * 1.15 * t_in).abs() < 1e-12);
        assert!((c.capacity(&th, p_on, 90.0) - 60.0).abs() < 1e-9);
        // an on-coming clutch that carries T_on0 = 30 N·m at the start (by the static model):
        // its ramp starts there, the off-going capacity keeps the margin on the whole T_in
        let (_, _, t_on, c_off) =
            torque_phase(&p, (&c, &th), (&c, &th), (s, s), (t_in, 30.0), 90.0, None);
        assert!((t_on - (30.0 + 0.5 * 90.0)).abs() < 1e-12, "{t_on}");
        assert!((c_off - 0.5 * 1.15 * t_in).abs() < 1e-12, "{c_off}");
        // the last OFF_DRAIN_SIGMA of the hand-over: the off-going clutch drains (0 bar)
        let (_, p_off, _, c_off) = torque_phase(
            &p,
            (&c, &th),
            (&c, &th),
            (0.9, 0.9),
            (t_in, 0.0),
            90.0,
            None,
        );
        assert!((p_off - c.pressure_for_locked(&th, c_off)).abs() < 1e-9 && p_off > c.p_kp);
        for sigma in [OFF_DRAIN_SIGMA, 1.0] {
            let (_, p_off, t_on, _) = torque_phase(
                &p,
                (&c, &th),
                (&c, &th),
                (sigma, sigma),
                (t_in, 0.0),
                90.0,
                None,
            );
            assert_eq!(p_off, 0.0, "{sigma}");
            assert!(sigma < 1.0 || (t_on - t_in).abs() < 1e-12);
        }
        // a held off-going clutch (flare, tie-up guard) keeps its hold, or P_kp − 0.2 bar at 0
        let (_, p_off, _, _) = torque_phase(
            &p,
            (&c, &th),
            (&c, &th),
            (1.0, 1.0),
            (t_in, 0.0),
            90.0,
            Some(0.0),
        );
        assert!((p_off - (c.p_kp - 0.2 * BAR)).abs() < 1e-9);
    }

    #[test]
    fn inertia_reference_starts_on_the_measured_slip_and_ends_on_the_new_gear() {
        // E1 operating point: 241 → 143 rad/s, Δω_0 ≈ 98 rad/s, R_2 = 8.319
        let (r_b, w_out) = (8.319, 143.0 / 8.319);
        let r0 = speed_ref((98.0, 0.0), 0.0, (0.0, 0.35, 0.0), r_b, w_out, 0.0);
        assert!((r0.w_e - 241.0).abs() < 1e-9 && r0.dw_e == 0.0);
        let r1 = speed_ref((98.0, 0.0), 0.0, (0.35, 0.35, 0.0), r_b, w_out, 0.0);
        assert!((r1.w_e - 143.0).abs() < 1e-9 && r1.dw_e.abs() < 1e-12);
        // peak deceleration 15/8 Δω_0/t_ip at mid-phase
        let rm = speed_ref((98.0, 0.0), 0.0, (0.175, 0.35, 0.0), r_b, w_out, 0.0);
        assert!((rm.dw_e + 1.875 * 98.0 / 0.35).abs() < 1e-9);
        // with an inherited slip rate v0: starts with that slope, ends as before
        let v0 = 60.0;
        let a = speed_ref((98.0, v0), 0.0, (0.0, 0.35, 0.0), r_b, w_out, 0.0);
        assert!((a.dw_e - v0).abs() < 1e-12 && (a.w_e - 241.0).abs() < 1e-9);
        let b = speed_ref((98.0, v0), 0.0, (0.35, 0.35, 0.0), r_b, w_out, 0.0);
        assert!((b.w_e - 143.0).abs() < 1e-9 && b.dw_e.abs() < 1e-12);
        // H1'' = 0 at both ends (finite differences)
        let e = 1e-4;
        let d2 = |x: f64| (hermite_slope(x + e).1 - hermite_slope(x - e).1) / (2.0 * e);
        assert!(d2(e).abs() < 1e-2 && d2(1.0 - e).abs() < 1e-2);
        // plateau profile: F(0) = 0, F(1) = 1, slope 1/(1 − r) in the middle, 0 at the ends,
        // continuous at the ramp joints
        for r in [0.1, 0.2, 0.3] {
            assert_eq!(speed_profile(0.0, r), (0.0, 0.0));
            let (f1, d1) = speed_profile(1.0, r);
            assert!((f1 - 1.0).abs() < 1e-12 && d1.abs() < 1e-12);
            assert!((speed_profile(0.5, r).0 - 0.5).abs() < 1e-12);
            assert!((speed_profile(0.5, r).1 - 1.0 / (1.0 - r)).abs() < 1e-12);
            let (a, b) = (speed_profile(r - 1e-9, r), speed_profile(r + 1e-9, r));
            assert!((a.0 - b.0).abs() < 1e-8 && (a.1 - b.1).abs() < 1e-6);
            // slope integrates to F (trapezoidal rule)
            let n = 20_000;
            let mut acc = 0.0;
            for k in 0..n {
                let (x0, x1) = (k as f64 / n as f64, (k + 1) as f64 / n as f64);
                acc += 0.5 * (speed_profile(x0, r).1 + speed_profile(x1, r).1) / n as f64;
            }
            assert!((acc - 1.0).abs() < 1e-6, "{acc}");
        }
        // (2.7): J_e ω̇_e = T_e − T_on  ⇒  T_on = T_e − J_e ω̇_e*
        let (t, cap) = controlling_torque(100.0, 0.2, rm.dw_e, 0.0, 1.0);
        assert!((t - (100.0 + 0.2 * 525.0)).abs() < 1e-9 && cap == t);
        // a hub-leading clutch (coast downshift) needs negative torque to pull the engine up
        let (t, cap) = controlling_torque(-20.0, 0.2, 200.0, 0.0, -1.0);
        assert!((t + 60.0).abs() < 1e-12 && (cap - 60.0).abs() < 1e-12);
    }

    #[test]
    fn fill_and_hold() {
        let p = Params::default();
        let (c, th) = k1();
        // the pulse, then the hold over the landing pressure (the valve stays open)
        assert_eq!(fill_pressure(&p, &c, 0.0), c.p_kp + p.dp_fill);
        assert_eq!(fill_pressure(&p, &c, c.t_pulse), c.p_kp + p.dp_fill_hold);
        assert!(p.dp_fill_hold > p.dp_land);
        // the stroke reads the spring balance (≤ P_kp + F_seal/A_p = P_kp + 0.05 bar for K1)
        // plus the film drag: not landed below dp_land, nor during the pulse and 10 ms after
        let after = c.t_pulse + 0.011;
        assert!(!fill_done(&p, &c, after, c.p_kp + 0.05 * BAR));
        assert!(!fill_done(&p, &c, after, c.p_kp + p.dp_land - 0.01 * BAR));
        assert!(fill_done(&p, &c, after, c.p_kp + p.dp_land + 0.01 * BAR));
        assert!(!fill_done(&p, &c, c.t_pulse, c.p_kp + p.dp_fill));
        // P_hold holds 1.3 × 180 N·m at μ_s
        let ph = hold_pressure(&p, &c, &th);
        assert!((c.capacity_locked(&th, ph) - 234.0).abs() < 1e-9);
        assert!(ph < p.p_max);
        assert!((standby(&c) - 1.23 * BAR).abs() < 1e-9);
    }
}

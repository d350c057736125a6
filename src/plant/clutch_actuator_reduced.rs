//! Reduced clutch fill / pressure model — spec §6.2 "Reduced option (`hyd_level = 0`)",
//! driven by a pressure command `p_c,cmd` [Pa gauge] and the line pressure `p_L` [Pa gauge],
//! for one clutch (parameters of the piston from [`ClutchParams`]).
//!
//! Two phases ([`ReducedPhase`], a discrete state latched by the integrator):
//! * **Fill** (`x_p < x_kiss`): the chamber pressure is the spring-balance pressure
//!   `p_fill(x_p) = (F_rs(x_p) + F_seal − F_cf)/A_p` and the piston is flow-limited,
//!   `A_p·ẋ_p = +C_d·A_max·sqrt(2·max(0, p_L − p_fill)/ρ)` if `p_c,cmd > p_fill`, else
//!   `−C_d·A_max·sqrt(2·p_drain/ρ)` (drain) with `p_drain = (F_rs(x_p) − F_seal − F_cf)/A_p`:
//!   the spring pushes the oil out against the seal friction, and a draining chamber reports
//!   p_drain, below the kiss-point pressure (the spec's reduced model has `+F_seal` in both
//!   directions, physically wrong for the drain; the physical level has the minus).
//!   `F_cf(ω_e)` is the centrifugal apply-chamber force of the clutch model
//!   ([`ReducedInputs::f_cf`]; the spec's reduced model leaves it out, so its Fill reading was
//!   F_cf/A_p above the pressure at which the clutch model's own force balance holds the same
//!   piston, 0.16 bar for K1 at 3000 rpm). ρ = ρ(T_oil).
//! * **Closed** (after the kiss point): `p̈_c + 2ζ_c·ω_c·ṗ_c + ω_c²·p_c = ω_c²·min(p_c,cmd, p_L)`.
//!   With `clutch_level = 1` the piston follows the film/asperity force balance of the clutch
//!   model with this p_c ([`ReducedDerivatives::d_x_p`] = `None`); with `clutch_level = 0`
//!   the piston rests at x_kiss (`Some(0)`).
//!
//! **States**: the clutch's `x_p` (owned by [`super::clutch::ClutchState`]) plus
//! [`ReducedState`] `{p_c, v_c = ṗ_c, phase}`. In Fill, `ṗ_c = (k_rs/A_p)·ẋ_p` keeps the state
//! p_c equal to p_fill(x_p) (a linear invariant) and `v̇_c = 0`; both are re-initialised by
//! [`handover`] at every phase change: `p_c := p_fill(x_p)`, `v_c := (k_rs/A_p)·ẋ_p,fill`, so
//! entering Closed at the kiss point p_c and ṗ_c are continuous (C¹ pressure).
//!
//! **Switching function** ([`switching_function`]; the integrator registers it and calls
//! [`phase_for`] + [`handover`] at a sign change):
//! * Fill: `x_p − x_kiss` (≥ 0 → Closed);
//! * Closed, level 1: `x_p − x_kiss` (< 0 → Fill; the output p_c then jumps from the
//!   second-order state to p_fill(x_kiss) — the reduced model has no chamber state for a
//!   retracting piston);
//! * Closed, level 0: `max(p_c, p_target) − p_fill(x_kiss)` (< 0 → Fill, i.e. pressure and its
//!   target both below the kiss pressure: the spring pushes the piston back; p_c is continuous).
//!
//! Assumptions / additions to the spec:
//! * **Command band** `dp_band` [Pa] (default 2 kPa, [E]): the valve opening is
//!   `y = clamp((p_c,cmd − p_fill)/dp_band, −1, 1)` and the flow `y·C_d·A_max·sqrt(…)` with the
//!   fill or the drain root for y > 0 / y < 0. This removes the chattering of the spec's
//!   bang-bang law when `p_c,cmd` lies between p_fill(0) and p_fill(x_kiss) (the piston then
//!   settles where p_fill(x_p) = p_c,cmd, time constant ≈ 6 ms for K1 at 15 bar).
//!   `dp_band = 0` restores the spec law exactly (drain when `p_c,cmd ≤ p_fill`).
//! * Released stop: the drain rate is scaled by [`stop_cushion`] (to zero over the last
//!   [`X_STOP_CUSHION`] = 1 µm of travel), so the piston comes to rest on the stop without an
//!   event; a released piston resting on its stop with a drain command reports
//!   `p_c = clamp(p_target, p_min, p_fill(0))` instead of p_fill(0) ≈ 1.4 bar (a drained
//!   chamber reads ≈ 0 bar), blended from p_drain over the cushion.
//! * Target `p_target = max(min(p_c,cmd, p_L), p_min)` and the reported Closed-phase p_c are
//!   floored at the cavitation floor p_min (spec §1).

use super::clutch::{return_spring_force, ClutchLevel, ClutchParams};
use super::deps::Deps;
use super::fluid::{density, FluidParams};
use super::hydraulic_laws::{C_D_SPOOL_EDGE, P_MIN_CAVITATION};
use super::plant_support::{
    clamp, is_positive, require_finite, require_non_negative, require_positive, ParamError,
};
use std::f64::consts::PI;

/// Parameters of the reduced actuator; `Default` = spec §6.2 values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReducedActuatorParams {
    /// Full valve opening A_max = w·x_s,max [m²] (spec [D]: 3.0e-6).
    pub a_max: f64,
    /// Discharge coefficient C_d [-] (spool edge, 0.70).
    pub c_d: f64,
    /// Closed-chamber pressure bandwidth ω_c [rad/s] (2π·25).
    pub w_c: f64,
    /// Closed-chamber damping ζ_c [-] (0.8).
    pub zeta_c: f64,
    /// Proportional command band dp_band [Pa] (2 kPa; 0 = spec bang-bang law).
    pub dp_band: f64,
    /// Cavitation floor p_min [Pa gauge] (−0.9 bar).
    pub p_min: f64,
}

impl Default for ReducedActuatorParams {
    fn default() -> Self {
        Self {
            a_max: 3.0e-6,
            c_d: C_D_SPOOL_EDGE,
            w_c: 2.0 * PI * 25.0,
            zeta_c: 0.8,
            dp_band: 2.0e3,
            p_min: P_MIN_CAVITATION,
        }
    }
}

impl ReducedActuatorParams {
    /// Checks: A_max, C_d ≥ 0; ω_c, ζ_c > 0; dp_band ≥ 0; p_min finite.
    pub fn validate(&self) -> Result<(), ParamError> {
        require_non_negative("a_max", self.a_max)?;
        require_non_negative("c_d", self.c_d)?;
        require_positive("w_c", self.w_c)?;
        require_positive("zeta_c", self.zeta_c)?;
        require_non_negative("dp_band", self.dp_band)?;
        require_finite("p_min", self.p_min)
    }
}

/// Phase of the reduced actuator (discrete state).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ReducedPhase {
    /// Before the kiss point: flow-limited stroke at p_fill(x_p).
    #[default]
    Fill,
    /// After the kiss point: second-order pressure response.
    Closed,
}

impl ReducedPhase {
    /// Phase for an initial piston position: Fill below x_kiss, Closed at or beyond it.
    #[must_use]
    pub fn initial(cp: &ClutchParams, x_p: f64) -> Self {
        if x_p >= cp.x_kiss {
            Self::Closed
        } else {
            Self::Fill
        }
    }
}

/// Continuous states of the reduced actuator (plus the latched phase).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReducedState {
    /// Clutch pressure state p_c [Pa gauge].
    pub p_c: f64,
    /// Its rate v_c = ṗ_c [Pa/s].
    pub v_c: f64,
    /// Latched phase.
    pub phase: ReducedPhase,
}

/// Inputs of the reduced actuator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReducedInputs {
    /// Pressure command p_c,cmd [Pa gauge].
    pub p_cmd: f64,
    /// Line pressure p_L [Pa gauge].
    pub p_l: f64,
    /// Oil temperature for ρ [K].
    pub t_oil: f64,
    /// Centrifugal apply-chamber force F_cf(ω_e) of the clutch [N] (`clutch::centrifugal_force`):
    /// the rotating oil's pressure head helps the moving piston in the Fill phase as it does in
    /// the clutch model's force balance.
    pub f_cf: f64,
}

/// Derivatives of the reduced actuator.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ReducedDerivatives {
    /// dp_c/dt [Pa/s].
    pub d_p_c: f64,
    /// dv_c/dt [Pa/s²].
    pub d_v_c: f64,
    /// dx_p/dt imposed by the actuator [m/s]; `None` = use the clutch model's piston rate
    /// (Closed phase with `clutch_level = 1`).
    pub d_x_p: Option<f64>,
}

/// Outputs of the reduced actuator.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ReducedOutputs {
    /// Clutch apply pressure to feed the clutch model [Pa gauge].
    pub p_c: f64,
    /// Spring-balance fill pressure p_fill(x_p) [Pa].
    pub p_fill: f64,
    /// Closed-phase target max(min(p_c,cmd, p_L), p_min) [Pa].
    pub p_target: f64,
    /// Fill/drain flow A_p·ẋ_p in the Fill phase (0 in Closed) [m³/s].
    pub fill_flow: f64,
    /// Phase switching function (see module doc).
    pub switching: f64,
}

/// Fill pressure p_fill(x_p) = (F_rs(x_p) + F_seal − F_cf)/A_p [Pa] with the centrifugal
/// apply-chamber force `f_cf` [N].
#[must_use]
pub fn fill_pressure(cp: &ClutchParams, x_p: f64, f_cf: f64) -> f64 {
    (return_spring_force(cp, x_p) + cp.f_seal - f_cf) / cp.a_p
}

/// Chamber pressure of the moving piston in the Fill phase at the valve opening `y`
/// ([`fill_opening`]): `(F_rs(x_p) + y·F_seal − F_cf)/A_p`. Stroking (y = 1) the seal friction
/// adds to the spring (p_fill); draining (y = −1) the spring pushes the oil out against the
/// seal friction, so the chamber is at `(F_rs − F_seal − F_cf)/A_p`, below the kiss-point
/// pressure. (The spec's reduced model used `(F_rs + F_seal)/A_p` in both directions: a
/// retracting piston then read above P_kp, which no physical chamber does; the physical level
/// has the minus. It also leaves out the centrifugal force `f_cf`, which the clutch model's
/// force balance beyond the kiss point has: the Fill-phase reading was F_cf/A_p above the
/// pressure at which the same piston balances (0.16 bar for K1 at 3000 rpm), and a draining
/// piston read as one held at its kiss point.)
#[must_use]
pub fn moving_pressure(cp: &ClutchParams, x_p: f64, y: f64, f_cf: f64) -> f64 {
    ((return_spring_force(cp, x_p) + y.clamp(-1.0, 1.0) * cp.f_seal - f_cf) / cp.a_p).max(0.0)
}

/// Closed-phase target max(min(p_c,cmd, p_L), p_min) [Pa].
#[must_use]
pub fn pressure_target(ap: &ReducedActuatorParams, p_cmd: f64, p_l: f64) -> f64 {
    p_cmd.min(p_l).max(ap.p_min)
}

/// Valve opening y ∈ [−1, 1] of the Fill phase (see the module doc).
#[must_use]
pub fn fill_opening(ap: &ReducedActuatorParams, p_cmd: f64, p_fill: f64) -> f64 {
    if is_positive(ap.dp_band) {
        clamp((p_cmd - p_fill) / ap.dp_band, -1.0, 1.0)
    } else if p_cmd > p_fill {
        1.0
    } else {
        -1.0
    }
}

/// Fill-phase piston rate ẋ_p [m/s] (positive = stroking), no drain below x_p = 0.
#[must_use]
pub fn fill_rate(
    ap: &ReducedActuatorParams,
    cp: &ClutchParams,
    x_p: f64,
    p_cmd: f64,
    p_l: f64,
    rho: f64,
    f_cf: f64,
) -> f64 {
    if !is_positive(rho) || !is_positive(cp.a_p) {
        return 0.0;
    }
    let p_fill = fill_pressure(cp, x_p, f_cf);
    let y = fill_opening(ap, p_cmd, p_fill);
    let dp = if y > 0.0 {
        (p_l - p_fill).max(0.0)
    } else {
        moving_pressure(cp, x_p, -1.0, f_cf)
    };
    let rate = y * ap.c_d * ap.a_max * (2.0 * dp / rho).sqrt() / cp.a_p;
    if rate < 0.0 {
        rate * stop_cushion(x_p)
    } else {
        rate
    }
}

/// Travel over which a draining piston comes to rest on its released stop [m].
pub const X_STOP_CUSHION: f64 = 1e-6;

/// Drain-rate factor `clamp(x_p/X_STOP_CUSHION, 0, 1)`: the drain slows to rest on the
/// released stop over the last micrometre (time constant X_STOP_CUSHION/|ẋ_p| ≈ 0.2 ms) instead
/// of stopping there discontinuously. [R: with the stop as a discontinuity the integrator had
/// to locate x_p = 0 by an event, and a piston held by the command band at an equilibrium
/// x* ≈ 0 (a standby command equal to p_fill(0), which the centrifugal force lowers as the
/// engine revs) crossed x_p = 0 back and forth at one instant: 10000 events, fmi2DoStep error.]
#[must_use]
pub fn stop_cushion(x_p: f64) -> f64 {
    clamp(x_p / X_STOP_CUSHION, 0.0, 1.0)
}

/// Phase switching function (sign convention in the module doc).
#[must_use]
pub fn switching_function(
    ap: &ReducedActuatorParams,
    cp: &ClutchParams,
    level: ClutchLevel,
    x_p: f64,
    s: &ReducedState,
    u: &ReducedInputs,
) -> f64 {
    match (s.phase, level) {
        (ReducedPhase::Fill, _) | (ReducedPhase::Closed, ClutchLevel::Film) => x_p - cp.x_kiss,
        (ReducedPhase::Closed, ClutchLevel::Simplified) => {
            s.p_c.max(pressure_target(ap, u.p_cmd, u.p_l)) - fill_pressure(cp, cp.x_kiss, u.f_cf)
        }
    }
}

/// The phase the switching function asks for: Fill → Closed when `x_p ≥ x_kiss` and the
/// piston is still stroking (fill rate > 0); Closed → Fill when [`switching_function`] < 0.
/// Call it at a located sign change, then apply [`handover`].
#[must_use]
pub fn phase_for(
    ap: &ReducedActuatorParams,
    cp: &ClutchParams,
    fluid: &FluidParams,
    level: ClutchLevel,
    x_p: f64,
    s: &ReducedState,
    u: &ReducedInputs,
) -> ReducedPhase {
    match s.phase {
        ReducedPhase::Fill => {
            let rate = fill_rate(ap, cp, x_p, u.p_cmd, u.p_l, density(fluid, u.t_oil), u.f_cf);
            if x_p >= cp.x_kiss && rate > 0.0 {
                ReducedPhase::Closed
            } else {
                ReducedPhase::Fill
            }
        }
        ReducedPhase::Closed => {
            if switching_function(ap, cp, level, x_p, s, u) < 0.0 {
                ReducedPhase::Fill
            } else {
                ReducedPhase::Closed
            }
        }
    }
}

/// Result of [`handover`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Handover {
    /// Re-initialised actuator state (phase = the new phase).
    pub state: ReducedState,
    /// Projected piston travel: `max(x_p, x_kiss)` entering Closed, `min(x_p, x_kiss)`
    /// entering Fill (removes the event-location tolerance so the new phase does not
    /// immediately switch back).
    pub x_p: f64,
}

/// State after a phase change to `new_phase` at piston travel `x_p`: `x_p` projected onto the
/// new phase's side of x_kiss, `p_c = p_fill(x_p)`, `v_c = (k_rs/A_p)·ẋ_p,fill` (continuous
/// p_c and ṗ_c at the kiss point).
#[must_use]
pub fn handover(
    ap: &ReducedActuatorParams,
    cp: &ClutchParams,
    fluid: &FluidParams,
    new_phase: ReducedPhase,
    x_p: f64,
    u: &ReducedInputs,
) -> Handover {
    let x = match new_phase {
        ReducedPhase::Closed => x_p.max(cp.x_kiss),
        ReducedPhase::Fill => x_p.min(cp.x_kiss),
    };
    let rate = fill_rate(ap, cp, x, u.p_cmd, u.p_l, density(fluid, u.t_oil), u.f_cf);
    Handover {
        state: ReducedState {
            p_c: fill_pressure(cp, x, u.f_cf),
            v_c: cp.k_rs / cp.a_p * rate,
            phase: new_phase,
        },
        x_p: x,
    }
}

/// Consistent initial state for piston travel `x_p` (phase from [`ReducedPhase::initial`];
/// in Closed the pressure starts at `p_c0` at rest).
#[must_use]
pub fn initial_state(
    ap: &ReducedActuatorParams,
    cp: &ClutchParams,
    fluid: &FluidParams,
    x_p: f64,
    p_c0: f64,
    u: &ReducedInputs,
) -> ReducedState {
    match ReducedPhase::initial(cp, x_p) {
        ReducedPhase::Fill => handover(ap, cp, fluid, ReducedPhase::Fill, x_p, u).state,
        ReducedPhase::Closed => ReducedState {
            p_c: p_c0,
            v_c: 0.0,
            phase: ReducedPhase::Closed,
        },
    }
}

/// Right-hand side and outputs of the reduced actuator (pure, allocation-free).
#[must_use]
pub fn evaluate(
    ap: &ReducedActuatorParams,
    cp: &ClutchParams,
    fluid: &FluidParams,
    level: ClutchLevel,
    x_p: f64,
    s: &ReducedState,
    u: &ReducedInputs,
) -> (ReducedDerivatives, ReducedOutputs) {
    let p_fill = fill_pressure(cp, x_p, u.f_cf);
    let p_target = pressure_target(ap, u.p_cmd, u.p_l);
    let switching = switching_function(ap, cp, level, x_p, s, u);
    match s.phase {
        ReducedPhase::Fill => {
            let rate = fill_rate(ap, cp, x_p, u.p_cmd, u.p_l, density(fluid, u.t_oil), u.f_cf);
            let y = fill_opening(ap, u.p_cmd, p_fill);
            // draining onto the stop, the reading goes over to the drained chamber's (the
            // command, between p_min and p_fill) as the piston comes to rest
            let p_c = if y <= 0.0 {
                let rest = clamp(p_target, ap.p_min, p_fill);
                rest + (moving_pressure(cp, x_p, y, u.f_cf) - rest) * stop_cushion(x_p)
            } else {
                p_fill
            };
            (
                ReducedDerivatives {
                    d_p_c: cp.k_rs / cp.a_p * rate,
                    d_v_c: 0.0,
                    d_x_p: Some(rate),
                },
                ReducedOutputs {
                    p_c,
                    p_fill,
                    p_target,
                    fill_flow: cp.a_p * rate,
                    switching,
                },
            )
        }
        ReducedPhase::Closed => {
            let w = ap.w_c;
            let d_v_c = w * w * (p_target - s.p_c) - 2.0 * ap.zeta_c * w * s.v_c;
            let d_x_p = match level {
                ClutchLevel::Film => None,
                ClutchLevel::Simplified => Some(0.0),
            };
            (
                ReducedDerivatives {
                    d_p_c: s.v_c,
                    d_v_c,
                    d_x_p,
                },
                ReducedOutputs {
                    p_c: s.p_c.max(ap.p_min),
                    p_fill,
                    p_target,
                    fill_flow: 0.0,
                    switching,
                },
            )
        }
    }
}

/// The states the results of [`evaluate`] read (see [`crate::plant::deps`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ReducedDeps {
    pub d_p_c: Deps,
    pub d_v_c: Deps,
    /// The imposed piston rate (`None` where `evaluate` leaves it to the clutch model).
    pub d_x_p: Option<Deps>,
    /// The apply pressure the clutch sees.
    pub p_c: Deps,
}

/// [`ReducedDeps`] of [`evaluate`] in `phase` given those of x_p, the pressure states
/// (p_c, v_c), the line pressure, the oil temperature and the centrifugal force (keep in
/// step with `evaluate`).
#[must_use]
pub fn evaluate_deps(
    level: ClutchLevel,
    phase: ReducedPhase,
    x_p: Deps,
    s: [Deps; 2],
    p_l: Deps,
    t_oil: Deps,
    f_cf: Deps,
) -> ReducedDeps {
    let [p_c, v_c] = s;
    match phase {
        ReducedPhase::Fill => {
            // rate(x_p, p_cmd, p_l, ρ(T_oil), F_cf); p_c from p_fill(x_p, F_cf), the target(p_l)
            let rate = x_p | p_l | t_oil | f_cf;
            ReducedDeps {
                d_p_c: rate,
                d_v_c: Deps::NONE,
                d_x_p: Some(rate),
                p_c: x_p | p_l | f_cf,
            }
        }
        ReducedPhase::Closed => ReducedDeps {
            d_p_c: v_c,
            d_v_c: p_l | p_c | v_c,
            d_x_p: match level {
                ClutchLevel::Film => None,
                ClutchLevel::Simplified => Some(Deps::NONE),
            },
            p_c,
        },
    }
}

#[cfg(test)]
mod tests {
    use super::super::asperity::AsperityTables;
    use super::super::clutch::{
        evaluate as clutch_evaluate, static_torque, ClutchInputs, ClutchState, PistonStop,
        TorqueSource,
    };
    use super::*;
    use crate::plant::plant_support::test_util::{rel, rk4};

    const BAR: f64 = 1e5;
    const T80: f64 = 353.15;

    fn u(p_cmd: f64, p_l: f64) -> ReducedInputs {
        ReducedInputs {
            p_cmd,
            p_l,
            t_oil: T80,
            f_cf: 0.0,
        }
    }

    #[test]
    fn defaults_validate() {
        let ap = ReducedActuatorParams::default();
        assert!(ap.validate().is_ok());
        assert_eq!((ap.a_max, ap.c_d, ap.zeta_c), (3.0e-6, 0.7, 0.8));
        assert!((ap.w_c - 2.0 * PI * 25.0).abs() < 1e-12);
        let bad = ReducedActuatorParams { w_c: 0.0, ..ap };
        assert_eq!(bad.validate().err().map(|e| e.parameter), Some("w_c"));
    }

    /// Integrates the Fill-phase stroke from `x0` until `x_p` crosses `x_end` (upward if
    /// `up`), returning the crossing time by linear interpolation.
    fn stroke_time(cp: &ClutchParams, inp: &ReducedInputs, x0: f64, x_end: f64, up: bool) -> f64 {
        let ap = ReducedActuatorParams::default();
        let fluid = FluidParams::default();
        let s = ReducedState {
            p_c: 0.0,
            v_c: 0.0,
            phase: ReducedPhase::Fill,
        };
        let f = |x: &[f64; 1]| {
            let (d, _) = evaluate(&ap, cp, &fluid, ClutchLevel::Film, x[0], &s, inp);
            [d.d_x_p.unwrap_or(f64::NAN)]
        };
        let dt = 1e-6;
        let mut x = [x0];
        let mut t = 0.0;
        for _ in 0..2_000_000 {
            let next = rk4(&f, &x, dt);
            let crossed = if up {
                next[0] >= x_end
            } else {
                next[0] <= x_end
            };
            if crossed {
                return t + dt * (x_end - x[0]) / (next[0] - x[0]);
            }
            x = next;
            t += dt;
        }
        f64::INFINITY
    }

    #[test]
    fn fill_time_matches_flow_limited_closed_form() {
        // A_p ẋ = K' sqrt(a − b x): t = 2(√a − √(a − b x_kiss))/(b K), K = C_d A_max / A_p.
        let fluid = FluidParams::default();
        let rho = density(&fluid, T80);
        for (cp, spec_ms) in [(ClutchParams::k1(), 59.85), (ClutchParams::k2(), 68.44)] {
            let p_l = 15.0 * BAR;
            let k = 0.7 * 3.0e-6 / cp.a_p;
            let a = 2.0 * (p_l - (cp.f_rs0 + cp.f_seal) / cp.a_p) / rho;
            let b = 2.0 * cp.k_rs / (cp.a_p * rho);
            let closed = 2.0 * (a.sqrt() - (a - b * cp.x_kiss).sqrt()) / (b * k);
            let t = stroke_time(&cp, &u(10.0 * BAR, p_l), 0.0, cp.x_kiss, true);
            eprintln!(
                "fill time n_s = {}: {:.4} ms (closed form {:.4} ms)",
                cp.n_s,
                t * 1e3,
                closed * 1e3
            );
            assert!(rel(t, closed) < 1e-6, "{t} vs {closed}");
            assert!((t * 1e3 - spec_ms).abs() < 0.01);
        }
        // Fill-phase pressure of K1 ≈ 1.38 … 1.58 bar (spec §6.2: ≈ 1.4–1.9 bar).
        let k1 = ClutchParams::k1();
        assert!((fill_pressure(&k1, 0.0, 0.0) / BAR - 1.3833).abs() < 1e-3);
        assert!((fill_pressure(&k1, k1.x_kiss, 0.0) / BAR - 1.5833).abs() < 1e-3);
    }

    #[test]
    fn drain_time_matches_closed_form() {
        // A_p ẋ = −K' sqrt(c + d x) down to the stop cushion x_c:
        // t = 2(√(c + d x_kiss) − √(c + d x_c))/(d K); inside it the drain slows to rest.
        let fluid = FluidParams::default();
        let rho = density(&fluid, T80);
        let ap = ReducedActuatorParams::default();
        let x_c = X_STOP_CUSHION;
        for cp in [ClutchParams::k1(), ClutchParams::k2()] {
            let k = 0.7 * 3.0e-6 / cp.a_p;
            let c = 2.0 * (cp.f_rs0 - cp.f_seal) / (cp.a_p * rho);
            let d = 2.0 * cp.k_rs / (cp.a_p * rho);
            let closed = 2.0 * ((c + d * cp.x_kiss).sqrt() - (c + d * x_c).sqrt()) / (d * k);
            let t = stroke_time(&cp, &u(0.0, 15.0 * BAR), cp.x_kiss, x_c, false);
            assert!(rel(t, closed) < 1e-5, "{t} vs {closed}");
            // half-way into the cushion: half the drain rate, the reading half-way from the
            // drain pressure to the drained chamber's 0 bar
            let s_half = ReducedState {
                p_c: 0.0,
                v_c: 0.0,
                phase: ReducedPhase::Fill,
            };
            let (dh, oh) = evaluate(
                &ap,
                &cp,
                &fluid,
                ClutchLevel::Film,
                0.5 * x_c,
                &s_half,
                &u(0.0, 15e5),
            );
            let full = -k * (2.0 * moving_pressure(&cp, 0.5 * x_c, -1.0, 0.0) / rho).sqrt();
            assert!(rel(dh.d_x_p.unwrap_or(0.0), 0.5 * full) < 1e-12);
            assert!(rel(oh.p_c, 0.5 * moving_pressure(&cp, 0.5 * x_c, -1.0, 0.0)) < 1e-12);
            // Resting on the released stop: no drain below 0, drained pressure reported.
            let s = ReducedState {
                p_c: fill_pressure(&cp, 0.0, 0.0),
                v_c: 0.0,
                phase: ReducedPhase::Fill,
            };
            let (dd, o) = evaluate(&ap, &cp, &fluid, ClutchLevel::Film, 0.0, &s, &u(0.0, 15e5));
            assert_eq!(dd.d_x_p, Some(0.0));
            assert_eq!(o.p_c, 0.0);
            let (_, o) = evaluate(&ap, &cp, &fluid, ClutchLevel::Film, 0.0, &s, &u(1e5, 15e5));
            assert!(o.p_c == 1e5 || cp.n_s == 10); // K1: 1 bar held; K2: 1 bar > p_fill(0)
        }
    }

    #[test]
    fn closed_phase_second_order_response() {
        let ap = ReducedActuatorParams::default();
        let fluid = FluidParams::default();
        let cp = ClutchParams::k1();
        for (p_cmd, p_l, settle) in [
            (6.0 * BAR, 15.0 * BAR, 6.0 * BAR),
            (20.0 * BAR, 15.0 * BAR, 15.0 * BAR),
        ] {
            let inp = u(p_cmd, p_l);
            let h = handover(&ap, &cp, &fluid, ReducedPhase::Closed, cp.x_kiss, &inp);
            let (p0, v0) = (h.state.p_c, h.state.v_c);
            assert!(v0 > 0.0);
            let f = |x: &[f64; 2]| {
                let s = ReducedState {
                    p_c: x[0],
                    v_c: x[1],
                    phase: ReducedPhase::Closed,
                };
                let (d, _) = evaluate(
                    &ap,
                    &cp,
                    &fluid,
                    ClutchLevel::Simplified,
                    cp.x_kiss,
                    &s,
                    &inp,
                );
                assert_eq!(d.d_x_p, Some(0.0));
                [d.d_p_c, d.d_v_c]
            };
            // Analytic underdamped response with initial (p0, v0).
            let (w, z) = (ap.w_c, ap.zeta_c);
            let wd = w * (1.0 - z * z).sqrt();
            let a0 = p0 - settle;
            let b0 = (v0 + z * w * a0) / wd;
            let exact =
                |t: f64| settle + (-z * w * t).exp() * (a0 * (wd * t).cos() + b0 * (wd * t).sin());
            let dt = 1e-5;
            let mut x = [p0, v0];
            let mut t = 0.0;
            for _ in 0..30_000 {
                x = rk4(&f, &x, dt);
                t += dt;
                assert!(
                    (x[0] - exact(t)).abs() < 1e-7 * (settle - p0).abs(),
                    "t = {t}"
                );
            }
            assert!((x[0] - settle).abs() < 1e-6 * settle, "settled at {}", x[0]);
            assert!(x[1].abs() < 1e-3);
        }
    }

    #[test]
    fn handover_continuity_and_phase_logic() {
        let ap = ReducedActuatorParams::default();
        let fluid = FluidParams::default();
        let cp = ClutchParams::k1();
        let inp = u(6.0 * BAR, 15.0 * BAR);
        let eps = 1e-9;
        let x_before = cp.x_kiss - eps;
        let fill = handover(&ap, &cp, &fluid, ReducedPhase::Fill, x_before, &inp).state;
        assert_eq!(fill.p_c, fill_pressure(&cp, x_before, 0.0));
        for level in [ClutchLevel::Film, ClutchLevel::Simplified] {
            let (d_fill, o_fill) = evaluate(&ap, &cp, &fluid, level, x_before, &fill, &inp);
            assert_eq!(
                phase_for(&ap, &cp, &fluid, level, x_before, &fill, &inp),
                ReducedPhase::Fill
            );
            assert!(o_fill.switching < 0.0);
            // Event located slightly beyond the kiss point: Closed, x_p projected.
            let x_event = cp.x_kiss + 1e-12;
            assert_eq!(
                phase_for(&ap, &cp, &fluid, level, x_event, &fill, &inp),
                ReducedPhase::Closed
            );
            let h = handover(&ap, &cp, &fluid, ReducedPhase::Closed, x_event, &inp);
            let (d_cl, o_cl) = evaluate(&ap, &cp, &fluid, level, h.x_p, &h.state, &inp);
            // p_c and ṗ_c continuous.
            assert!((o_cl.p_c - o_fill.p_c).abs() < 2.0 * cp.k_rs / cp.a_p * eps);
            assert!(rel(d_cl.d_p_c, d_fill.d_p_c) < 1e-6);
            // No immediate switch back.
            assert_eq!(
                phase_for(&ap, &cp, &fluid, level, h.x_p, &h.state, &inp),
                ReducedPhase::Closed
            );
        }
        // Level 0: Closed → Fill when pressure and target are below the kiss pressure.
        let low = u(0.5 * BAR, 15.0 * BAR);
        let p_k = fill_pressure(&cp, cp.x_kiss, 0.0);
        let closed = ReducedState {
            p_c: p_k - 1.0,
            v_c: -1e5,
            phase: ReducedPhase::Closed,
        };
        let lvl0 = ClutchLevel::Simplified;
        assert!(switching_function(&ap, &cp, lvl0, cp.x_kiss, &closed, &low) < 0.0);
        assert_eq!(
            phase_for(&ap, &cp, &fluid, lvl0, cp.x_kiss, &closed, &low),
            ReducedPhase::Fill
        );
        let h = handover(&ap, &cp, &fluid, ReducedPhase::Fill, cp.x_kiss, &low);
        assert!((h.state.p_c - p_k).abs() < 1e-9); // continuous
        let (d, _) = evaluate(&ap, &cp, &fluid, lvl0, h.x_p, &h.state, &low);
        assert!(d.d_x_p.unwrap_or(0.0) < 0.0); // draining
        assert_eq!(
            phase_for(&ap, &cp, &fluid, lvl0, h.x_p, &h.state, &low),
            ReducedPhase::Fill
        );
        // …but not while the target is above it (transient dip).
        assert!(switching_function(&ap, &cp, lvl0, cp.x_kiss, &closed, &inp) > 0.0);
        // Level 1: Closed → Fill when the film model retracts the piston below x_kiss.
        let lvl1 = ClutchLevel::Film;
        assert_eq!(
            phase_for(&ap, &cp, &fluid, lvl1, cp.x_kiss - 1e-9, &closed, &low),
            ReducedPhase::Fill
        );
        assert_eq!(
            phase_for(&ap, &cp, &fluid, lvl1, cp.x_kiss + 1e-4, &closed, &low),
            ReducedPhase::Closed
        );
        let (d, _) = evaluate(&ap, &cp, &fluid, lvl1, cp.x_kiss + 1e-4, &closed, &low);
        assert_eq!(d.d_x_p, None);
        // Initial states.
        let s0 = initial_state(&ap, &cp, &fluid, 0.0, 0.0, &inp);
        assert_eq!(s0.phase, ReducedPhase::Fill);
        assert_eq!(s0.p_c, fill_pressure(&cp, 0.0, 0.0));
        let s1 = initial_state(&ap, &cp, &fluid, 1.5e-3, 6.0 * BAR, &inp);
        assert_eq!(
            (s1.phase, s1.p_c, s1.v_c),
            (ReducedPhase::Closed, 6.0 * BAR, 0.0)
        );
    }

    #[test]
    fn command_band_equilibrium_and_bang_bang_option() {
        let ap = ReducedActuatorParams::default();
        let fluid = FluidParams::default();
        let rho = density(&fluid, T80);
        let cp = ClutchParams::k1();
        // A hold command inside the fill band: piston settles where p_fill(x) = p_cmd.
        let p_cmd = 1.5 * BAR;
        let x_star = (p_cmd * cp.a_p - cp.f_rs0 - cp.f_seal) / cp.k_rs;
        let f = |x: &[f64; 1]| [fill_rate(&ap, &cp, x[0], p_cmd, 15.0 * BAR, rho, 0.0)];
        let mut x = [0.0];
        for _ in 0..50_000 {
            x = rk4(&f, &x, 1e-5);
        }
        assert!((x[0] - x_star).abs() < 1e-9, "{} vs {x_star}", x[0]);
        assert!(x[0] < cp.x_kiss);
        // Spec bang-bang law with dp_band = 0.
        let bb = ReducedActuatorParams { dp_band: 0.0, ..ap };
        let pf = fill_pressure(&cp, 0.5e-3, 0.0);
        assert_eq!(fill_opening(&bb, pf + 1.0, pf), 1.0);
        assert_eq!(fill_opening(&bb, pf, pf), -1.0);
        let full = 0.7 * 3.0e-6 * (2.0 * (15.0 * BAR - pf) / rho).sqrt() / cp.a_p;
        assert!(
            rel(
                fill_rate(&bb, &cp, 0.5e-3, pf + 1.0, 15.0 * BAR, rho, 0.0),
                full
            ) < 1e-12
        );
        // the drain is driven by the spring against the seal friction
        let pd = (return_spring_force(&cp, 0.5e-3) - cp.f_seal) / cp.a_p;
        assert!((moving_pressure(&cp, 0.5e-3, -1.0, 0.0) - pd).abs() < 1e-9 && pd < pf);
        let drain = -0.7 * 3.0e-6 * (2.0 * pd / rho).sqrt() / cp.a_p;
        assert!(
            rel(
                fill_rate(&bb, &cp, 0.5e-3, 0.0, 15.0 * BAR, rho, 0.0),
                drain
            ) < 1e-12
        );
        // No flow when the line pressure cannot lift the piston.
        assert_eq!(
            fill_rate(&ap, &cp, 0.5e-3, 10.0 * BAR, 1.0 * BAR, rho, 0.0),
            0.0
        );
        // With the drum turning, the chamber of the moving piston balances the centrifugal
        // apply force too: the clutch model's net apply force at the Fill-phase reading is
        // ±F_seal at any F_cf (at 3000 rpm K1's F_cf = 95 N, 0.16 bar of reading).
        let f_cf = super::super::clutch::centrifugal_force(&cp, 314.16, rho);
        assert!((f_cf - 95.0).abs() < 5.0, "{f_cf}");
        for x in [0.0, 0.5e-3, cp.x_kiss] {
            let net = |p_c: f64| super::super::clutch::applied_force(&cp, p_c, f_cf, x);
            assert!((net(fill_pressure(&cp, x, f_cf)) - cp.f_seal).abs() < 1e-9);
            assert!((net(moving_pressure(&cp, x, -1.0, f_cf)) + cp.f_seal).abs() < 1e-9);
        }
        let slow = fill_rate(&bb, &cp, 0.5e-3, 0.0, 15.0 * BAR, rho, f_cf);
        let pd_cf = pd - f_cf / cp.a_p;
        assert!(rel(slow, -0.7 * 3.0e-6 * (2.0 * pd_cf / rho).sqrt() / cp.a_p) < 1e-12);
    }

    #[test]
    fn full_chain_fill_kiss_film_level_1() {
        // p_c,cmd step 0 → 6 bar at p_L = 15 bar from a released K1: fill (≈ 60 ms), kiss,
        // pressure rise, film squeeze; settles at the film balance (F_app − F_a = F_seal).
        let ap = ReducedActuatorParams::default();
        let fluid = FluidParams::default();
        let tables = AsperityTables::new();
        let cp = ClutchParams::k1();
        let inp = u(6.0 * BAR, 15.0 * BAR);
        let mut rs = initial_state(&ap, &cp, &fluid, 0.0, 0.0, &inp);
        let clutch_in = |p_c: f64| ClutchInputs {
            p_c,
            w_e: 0.0,
            w_s: -50.0,
            t_oil: T80,
            q_cool: 0.0,
            torque: TorqueSource::Kinetic,
            stop: PistonStop::Auto,
        };
        let mut x = [0.0, rs.p_c, rs.v_c];
        let dt = 1e-5;
        let mut t = 0.0;
        let mut t_kiss = f64::NAN;
        for _ in 0..50_000 {
            let phase = rs.phase;
            let f = |y: &[f64; 3]| {
                let s = ReducedState {
                    p_c: y[1],
                    v_c: y[2],
                    phase,
                };
                let (d, o) = evaluate(&ap, &cp, &fluid, ClutchLevel::Film, y[0], &s, &inp);
                let cs = ClutchState {
                    x_p: y[0],
                    t_s: T80,
                    t_pk: T80,
                };
                let dx = match d.d_x_p {
                    Some(v) => v,
                    None => {
                        clutch_evaluate(&cp, &tables, &fluid, &cs, &clutch_in(o.p_c))
                            .0
                            .d_x_p
                    }
                };
                [dx, d.d_p_c, d.d_v_c]
            };
            x = rk4(&f, &x, dt);
            t += dt;
            rs.p_c = x[1];
            rs.v_c = x[2];
            let next = phase_for(&ap, &cp, &fluid, ClutchLevel::Film, x[0], &rs, &inp);
            if next != rs.phase {
                let h = handover(&ap, &cp, &fluid, next, x[0], &inp);
                rs = h.state;
                x = [h.x_p, rs.p_c, rs.v_c];
                if next == ReducedPhase::Closed {
                    t_kiss = t;
                }
            }
        }
        assert_eq!(rs.phase, ReducedPhase::Closed);
        assert!((t_kiss * 1e3 - 59.8).abs() < 0.1, "kiss at {t_kiss}");
        assert!(rel(x[1], 6.0 * BAR) < 1e-6);
        let cs = ClutchState {
            x_p: x[0],
            t_s: T80,
            t_pk: T80,
        };
        let (_, o) = clutch_evaluate(&cp, &tables, &fluid, &cs, &clutch_in(x[1]));
        // The 1.5 % pressure overshoot (ζ_c = 0.8) pushes the piston past the seal-limited
        // point; it then rests inside the seal dead band |F_app − F_a| ≤ F_seal.
        assert!(
            (o.f_app - o.f_a).abs() <= cp.f_seal && o.x_p_rate == 0.0,
            "{} {}",
            o.f_app,
            o.f_a
        );
        let st = static_torque(&cp, &tables, &fluid, 6.0 * BAR, 0.0, 50.0, T80);
        assert!(rel(o.t_c, st.t_c) < 0.015, "{} vs {}", o.t_c, st.t_c);
    }

    #[test]
    fn extreme_finite_inputs_give_finite_outputs() {
        let ap = ReducedActuatorParams::default();
        let fluid = FluidParams::default();
        for cp in [ClutchParams::k1(), ClutchParams::k2()] {
            for x_p in [-1.0, 0.0, 1e-3, 1.2e-3, 1.0] {
                for p_cmd in [-1e9, 0.0, 6e5, 1e9] {
                    for p_l in [-1e9, 0.0, 15e5, 1e9] {
                        for t_oil in [0.0, 353.0, 1e4] {
                            for phase in [ReducedPhase::Fill, ReducedPhase::Closed] {
                                for level in [ClutchLevel::Film, ClutchLevel::Simplified] {
                                    let s = ReducedState {
                                        p_c: p_cmd,
                                        v_c: -p_l,
                                        phase,
                                    };
                                    let inp = ReducedInputs {
                                        p_cmd,
                                        p_l,
                                        t_oil,
                                        f_cf: 0.0,
                                    };
                                    let (d, o) = evaluate(&ap, &cp, &fluid, level, x_p, &s, &inp);
                                    let all = [
                                        d.d_p_c,
                                        d.d_v_c,
                                        d.d_x_p.unwrap_or(0.0),
                                        o.p_c,
                                        o.p_fill,
                                        o.p_target,
                                        o.fill_flow,
                                        o.switching,
                                    ];
                                    assert!(all.iter().all(|v| v.is_finite()), "{all:?}");
                                    let h = handover(&ap, &cp, &fluid, phase, x_p, &inp);
                                    assert!(h.state.p_c.is_finite() && h.state.v_c.is_finite());
                                    let _ = phase_for(&ap, &cp, &fluid, level, x_p, &s, &inp);
                                }
                            }
                        }
                    }
                }
            }
        }
    }
}

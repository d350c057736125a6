//! Shift forks SF13, SF24, SF5N, SF6R — spec §6.3 (fork equation, detent, end stops,
//! synchronizer reactions, reduced option `syn_level = 0` with the valve routing), composed
//! with the per-side synchronizer phase machine of §4.4 (`synchronizer.rs`).
//!
//! Fork equation (x_f [m] positive toward the `+` gear / chamber A):
//! `m_f·ẍ_f = F_act + F_det(x_f) − b_f·ẋ_f − F_C·tanh(ẋ_f/v_ε) − F_syn(phase) − F_stop`,
//! `F_det(x) = −F_d·sin(2πx/s4)` for |x| ≤ s4, 0 beyond (wells at 0 and ±s4, hills at ±s4/2).
//! * F_act [N]: `A_g·(p_A − p_B)` with the hydraulic actuators ([`chamber_force`],
//!   `syn_level = 1`), or the lagged force command F_f of the reduced option
//!   (`syn_level = 0`): `τ_F·Ḟ_f = F_cmd − F_f` ([`force_lag_rate`]), F_cmd ∈ [−F_max, F_max]
//!   from `syn_F_cmd_*` (`syn_cmd_mode = 1`) or from the valves (`syn_cmd_mode = 0`): each
//!   energised N88–N91, routed by the N92 state ([`ValveRouting`]), gives
//!   `±min(A_g·p_L, F_max)` on its fork toward its chamber's side, summed per fork.
//! * `F_free = F_act + F_det − b_f·ẋ − F_C·tanh(ẋ/v_ε)` ([`free_force`]) is what the phase
//!   machine and the stops see; F_syn, F_stop are reactions ([`fork_reaction`]).
//!
//! **Continuous states per fork** ([`ForkState`]): x_f [m], ẋ_f [m/s], and F_f [N] (lagged
//! force, `syn_level = 0` only; with `syn_level = 1` the chamber pressures of §6.3 replace it).
//! **Discrete state per fork** ([`ForkMode`]): the side of the current engagement, the side
//! [`Phase`] (signed spec phase: +n toward the `+` gear, −n toward the `−` gear, 0 neutral),
//! the end-stop hold flag and the latched chamfer-clash flag.
//!
//! End stops ±x_stop and every other stop use the hard-stop logic (H5): on arrival the
//! fork is placed exactly at the stop with ẋ = 0 (plastic impact, energy reported); it is
//! held (ẋ = 0, ẍ = 0, reaction = F_free) while the net force pushes into the stop and
//! released when it reverses. The integrator registers [`fork_switching`] (4 functions per
//! fork), calls [`fork_transition`] after every located event (and at every restart; it is
//! idempotent) and writes the returned reset into the state.
//!
//! Assumptions added to the spec:
//! * The end stop is held only if the force still pushes into it after the impact; a fork
//!   arriving without push stops there and is free.
//! * While held against the end stop the stop takes the whole force (F_syn = 0 unless the
//!   side phase itself is a hold).
//! * In `syn_cmd_mode = 0`, p_L < 0 gives no force (the magnitude is clamped to
//!   [0, F_max]); the per-fork sum is clamped to ±F_max. A NaN direct command counts as 0.
//! * F_det is continuous at |x| = s4 (value 0) with a slope kink: no event needed.

use super::deps::Deps;
use super::gears::{Fork, ForkGears, Gear, GearCone, GearTable, Side};
use super::plant_support::{
    clamp, is_positive, require_non_negative, require_positive, saturate, smooth_sign, ParamError,
};
use super::synchronizer::{
    approach_gap, side_reaction, side_step, side_switching, Phase, SideKinematics, SyncParams,
    N_SIDE_SWITCHING,
};
use std::f64::consts::PI;

/// Fork and reduced-actuator parameters; `Default` = spec §6.3 ([E]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForkParams {
    /// Fork + rod + piston + sleeve mass m_f [kg].
    pub m_f: f64,
    /// Viscous friction b_f [N·s/m].
    pub b_f: f64,
    /// Coulomb friction F_C [N].
    pub f_c: f64,
    /// Coulomb smoothing speed v_ε [m/s].
    pub v_eps: f64,
    /// Detent peak force F_d [N].
    pub f_d: f64,
    /// End stop x_stop [m] (stops at ±x_stop).
    pub x_stop: f64,
    /// Reduced option: maximum fork force F_max [N].
    pub f_max: f64,
    /// Reduced option: force lag τ_F [s].
    pub tau_f: f64,
    /// Gear-actuator piston area per side A_g [m²].
    pub a_g: f64,
}

impl Default for ForkParams {
    fn default() -> Self {
        Self {
            m_f: 0.60,
            b_f: 60.0,
            f_c: 20.0,
            v_eps: 1.0e-3,
            f_d: 60.0,
            x_stop: 8.5e-3,
            f_max: 450.0,
            tau_f: 0.02,
            a_g: 3.0e-4,
        }
    }
}

impl ForkParams {
    /// Parameter checks of the fork alone.
    pub fn validate(&self) -> Result<(), ParamError> {
        require_positive("m_f", self.m_f)?;
        require_non_negative("b_f", self.b_f)?;
        require_non_negative("F_C", self.f_c)?;
        require_positive("v_eps", self.v_eps)?;
        require_non_negative("F_d", self.f_d)?;
        require_positive("x_stop", self.x_stop)?;
        require_non_negative("F_max", self.f_max)?;
        require_positive("tau_F", self.tau_f)?;
        require_positive("A_g", self.a_g)
    }

    /// [`ForkParams::validate`], [`SyncParams::validate`] and the cross condition
    /// `x_stop > s4 − ε_s` (the engaged position must be reachable).
    pub fn validate_with(&self, sp: &SyncParams) -> Result<(), ParamError> {
        self.validate()?;
        sp.validate()?;
        if self.x_stop > sp.s_engage() {
            Ok(())
        } else {
            Err(ParamError {
                parameter: "x_stop",
                requirement: "must be > s4 - eps_s",
            })
        }
    }
}

/// +1 for x ≥ 0, −1 otherwise.
#[inline]
fn sign_of(x: f64) -> f64 {
    if x >= 0.0 {
        1.0
    } else {
        -1.0
    }
}

/// Continuous states of one fork.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ForkState {
    /// Fork position x_f [m] (+ toward the `+` gear).
    pub x: f64,
    /// Fork velocity ẋ_f [m/s].
    pub v: f64,
    /// Lagged actuator force F_f [N] (`syn_level = 0` only).
    pub f_lag: f64,
}

/// Time derivatives of [`ForkState`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ForkDerivatives {
    pub dx: f64,
    pub dv: f64,
    pub df_lag: f64,
}

/// Detent force `F_det(x) = −F_d·sin(2πx/s4)` for |x| ≤ s4, 0 beyond [N].
#[must_use]
pub fn detent_force(fp: &ForkParams, s4: f64, x: f64) -> f64 {
    if !is_positive(s4) || !x.is_finite() || x.abs() > s4 {
        return 0.0;
    }
    -fp.f_d * (2.0 * PI * x / s4).sin()
}

/// Net fork force without synchronizer and stop reactions
/// `F_free = F_act + F_det(x) − b_f·ẋ − F_C·tanh(ẋ/v_ε)` [N].
#[must_use]
pub fn free_force(fp: &ForkParams, s4: f64, x: f64, v: f64, f_act: f64) -> f64 {
    let v = saturate(v);
    saturate(
        saturate(f_act) + detent_force(fp, s4, x)
            - saturate(fp.b_f * v)
            - fp.f_c * smooth_sign(v, fp.v_eps),
    )
}

/// Hydraulic actuator force `A_g·(p_A − p_B)` [N] (`syn_level = 1`).
#[must_use]
pub fn chamber_force(fp: &ForkParams, p_a: f64, p_b: f64) -> f64 {
    saturate(fp.a_g * (saturate(p_a) - saturate(p_b)))
}

/// Discrete state of one fork.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ForkMode {
    /// Side of the current engagement (meaningless in `Neutral`).
    pub side: Side,
    /// Phase of that side.
    pub phase: Phase,
    /// Held against the end stop at `sign(x)·x_stop`.
    pub end_stop: bool,
    /// A chamfer clash happened in the current engagement (cleared in P0).
    pub clash: bool,
}

impl ForkMode {
    /// Neutral, free.
    pub const NEUTRAL: ForkMode = ForkMode {
        side: Side::Plus,
        phase: Phase::Neutral,
        end_stop: false,
        clash: false,
    };

    /// Signed spec phase: +n toward the `+` gear, −n toward the `−` gear, 0 neutral
    /// (FMU output `syn_phase_<fork>`).
    #[must_use]
    pub fn signed_phase(&self) -> i32 {
        match self.side {
            Side::Plus => self.phase.number(),
            Side::Minus => -self.phase.number(),
        }
    }

    /// The fork is held (ẋ = 0, ẍ = 0).
    #[must_use]
    pub fn held(&self) -> bool {
        self.end_stop || self.phase.is_held()
    }

    /// Dog clash at s3 in progress.
    #[must_use]
    pub fn dog_clash(&self) -> bool {
        self.phase == Phase::DogClash
    }

    /// Chamfer clash of this engagement or dog clash in progress (FMU `syn_clash`).
    #[must_use]
    pub fn clash_flag(&self) -> bool {
        self.clash || self.dog_clash()
    }

    /// The gear whose dog constraint is active, if any.
    #[must_use]
    pub fn locked_gear(&self, gears: &ForkGears) -> Option<Gear> {
        if self.phase.dog_locked() {
            gears.on(self.side).map(|g| g.gear)
        } else {
            None
        }
    }

    /// The gear that receives the cone torque (P1), if any.
    #[must_use]
    pub fn synchronising_gear(&self, gears: &ForkGears) -> Option<Gear> {
        if self.phase == Phase::Synchronising {
            gears.on(self.side).map(|g| g.gear)
        } else {
            None
        }
    }

    /// Mode implied by the position alone (initialisation: `init_mode` 0 → x = 0, 1 → the
    /// engaged fork at ±s4): side = sign of x, phase from the travel, no holds.
    #[must_use]
    pub fn from_position(sp: &SyncParams, gears: &ForkGears, x: f64) -> ForkMode {
        let side = if x >= 0.0 { Side::Plus } else { Side::Minus };
        let phase = if gears.on(side).is_some() {
            Phase::from_travel(sp, side.sign() * x)
        } else {
            Phase::Neutral
        };
        ForkMode {
            side,
            phase,
            ..ForkMode::NEUTRAL
        }
    }
}

/// What the phase machine needs from the rest of the plant, per fork and evaluation.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ForkSyncInputs {
    /// Fork position x_f [m].
    pub x: f64,
    /// Fork velocity ẋ_f [m/s].
    pub v: f64,
    /// Actuator force F_act [N] (F_f or A_g(p_A − p_B)).
    pub f_act: f64,
    /// Slip Δω of the gear on the `+` side and on the `−` side ([`Side::index`] order;
    /// 0 where there is no gear) [rad/s].
    pub dw: [f64; 2],
    /// Dog torque T_syn,j of the locked gear of this fork (constraint torque `−i_k·λ`);
    /// 0 when no dog is locked [N·m].
    pub t_dog: f64,
}

/// Side, sign and side kinematics used for this mode.
fn side_view(
    mode: &ForkMode,
    gears: &ForkGears,
    x: f64,
    v: f64,
    f_free: f64,
    u: &ForkSyncInputs,
) -> (Side, Option<GearCone>, SideKinematics) {
    let side = if mode.phase == Phase::Neutral {
        if x >= 0.0 {
            Side::Plus
        } else {
            Side::Minus
        }
    } else {
        mode.side
    };
    let sg = side.sign();
    let k = SideKinematics {
        s: sg * x,
        v: sg * v,
        f: sg * f_free,
        dw: saturate(u.dw[side.index()]),
        t_dog: saturate(u.t_dog),
    };
    (side, gears.on(side), k)
}

/// Number of switching functions per fork.
pub const N_FORK_SWITCHING: usize = 4;

/// Switching functions of one fork (unused slots 1.0). Slots 0–2: in `Neutral` the
/// approach functions of s1 on the `+` side (slot 0, if a `+` gear) and on the `−` side
/// (slot 1, if a `−` gear), `A = (s1 − σx) + w·max(0, −σF_free)` ([`approach_gap`]);
/// otherwise the side functions of [`side_switching`] for the current side. Slot 3: end
/// stop, `(x_stop − |x|) + w·max(0, −e·F_free)` (e = sign x) when free, the force into the
/// stop `e·F_free` while held. A sign change of any slot means: call [`fork_transition`].
#[must_use]
pub fn fork_switching(
    sp: &SyncParams,
    fp: &ForkParams,
    gears: &ForkGears,
    mode: &ForkMode,
    u: &ForkSyncInputs,
) -> [f64; N_FORK_SWITCHING] {
    let (x, v) = (saturate(u.x), saturate(u.v));
    let f_free = free_force(fp, sp.s4, x, v, u.f_act);
    let mut g = [1.0; N_FORK_SWITCHING];
    if mode.phase == Phase::Neutral {
        for side in [Side::Plus, Side::Minus] {
            if gears.on(side).is_some() {
                let sg = side.sign();
                g[side.index()] = approach_gap(sg * x, sp.s1, sg * f_free);
            }
        }
    } else {
        let (_, gc, k) = side_view(mode, gears, x, v, f_free, u);
        let gs = side_switching(sp, gc.as_ref().map(|c| &c.cone), mode.phase, &k);
        g[..N_SIDE_SWITCHING].copy_from_slice(&gs);
    }
    let e = sign_of(x);
    g[3] = if mode.end_stop {
        // (held while the pull out is under the Coulomb friction: see fork_transition)
        e * f_free + fp.f_c
    } else {
        approach_gap(e * x, fp.x_stop, e * f_free)
    };
    g.map(saturate)
}

/// Position/velocity to write into the fork state [m, m/s].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForkReset {
    pub x: f64,
    pub v: f64,
}

/// Result of [`fork_transition`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForkTransition {
    /// New discrete state.
    pub mode: ForkMode,
    /// State jump to apply (fork stopped at a stop), `None` = unchanged.
    pub reset: Option<ForkReset>,
    /// Dog of this gear locked by this transition: add the constraint row and apply the
    /// impulsive (momentum-conserving) projection of §4.3 now.
    pub dog_lock: Option<Gear>,
    /// Dog of this gear released: remove the constraint row, g_s → N.
    pub dog_unlock: Option<Gear>,
    /// A chamfer clash occurred in this call.
    pub chamfer_clash: bool,
    /// A dog clash started in this call.
    pub dog_clash: bool,
    /// Fork kinetic energy removed by the resets ½·m_f·ẋ² [J].
    pub impact_energy: f64,
    /// Bit n set: spec phase n was visited in this call (start, intermediate, end).
    pub visited: u8,
    /// Anything changed (mode or state).
    pub changed: bool,
}

/// Transitions of a fork cascade at most this many times per call.
const MAX_CASCADE: usize = 16;

/// Applies every due transition of the phase machine and the end stops to a fixed point.
/// Pure and idempotent: calling it again on the returned mode and reset state changes
/// nothing. Call after every located event of [`fork_switching`] (and whenever inputs jump,
/// e.g. at the start of a communication step).
#[must_use]
pub fn fork_transition(
    sp: &SyncParams,
    fp: &ForkParams,
    gears: &ForkGears,
    mode: &ForkMode,
    u: &ForkSyncInputs,
) -> ForkTransition {
    let start = *mode;
    let mut m = *mode;
    let (mut x, mut v) = (saturate(u.x), saturate(u.v));
    let mut out = ForkTransition {
        mode: m,
        reset: None,
        dog_lock: None,
        dog_unlock: None,
        chamfer_clash: false,
        dog_clash: false,
        impact_energy: 0.0,
        visited: m.phase.bit(),
        changed: false,
    };
    let mut reset = false;
    for _ in 0..MAX_CASCADE {
        let f_free = free_force(fp, sp.s4, x, v, u.f_act);
        let (side, gc, k) = side_view(&m, gears, x, v, f_free, u);
        if let Some(st) = side_step(sp, gc.as_ref().map(|c| &c.cone), m.phase, &k) {
            out.changed = true;
            if st.passed_p1 {
                out.visited |= Phase::Synchronising.bit();
            }
            out.chamfer_clash |= st.clash;
            out.dog_clash |= st.dog_clash;
            m.side = side;
            m.phase = st.phase;
            m.clash = (m.clash || st.clash) && st.phase != Phase::Neutral;
            out.visited |= m.phase.bit();
            if let Some(r) = st.reset {
                out.impact_energy = saturate(out.impact_energy + 0.5 * fp.m_f * v * v);
                x = side.sign() * r.s;
                v = side.sign() * r.v;
                reset = true;
            }
            continue;
        }
        // end stops (H5)
        let e = sign_of(x);
        let (xe, ve, fe) = (e * x, e * v, e * f_free);
        if m.end_stop {
            // a fork at rest on its end stop leaves it only when pulled out by more than the
            // Coulomb friction F_C, which holds it there (at rest the smoothed friction of
            // free_force is 0): released at a net force of exactly 0, as the chambers vented
            // with the detent's pull 0 beyond s4, the stop was left and re-reached at every
            // sign change of a force of 1e-10 N, 10,000 mode switches in one step
            if fe <= -fp.f_c {
                m.end_stop = false;
                out.changed = true;
                continue;
            }
        } else if xe >= fp.x_stop && (ve > 0.0 || (ve == 0.0 && fe > 0.0)) {
            out.impact_energy = saturate(out.impact_energy + 0.5 * fp.m_f * v * v);
            x = e * fp.x_stop;
            v = 0.0;
            reset = true;
            out.changed = true;
            m.end_stop = e * free_force(fp, sp.s4, x, v, u.f_act) > 0.0;
            continue;
        }
        break;
    }
    if reset {
        out.reset = Some(ForkReset { x, v });
    }
    let (before, after) = (start.locked_gear(gears), m.locked_gear(gears));
    if before != after {
        out.dog_unlock = before;
        out.dog_lock = after;
    }
    out.mode = m;
    out
}

/// Reactions and synchronizer outputs of one fork at one evaluation.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ForkReaction {
    /// F_free (see [`free_force`]) [N].
    pub f_free: f64,
    /// Synchronizer reaction F_syn in +x (the fork equation has `− F_syn`) [N].
    pub f_syn: f64,
    /// End-stop reaction in +x (enters as `− F_stop`) [N].
    pub f_stop: f64,
    /// Fork held: ẋ = 0, ẍ = 0.
    pub held: bool,
    /// Axial cone force F_ax [N] (P1).
    pub f_ax: f64,
    /// Cone torque T_syn on the idler of `cone_gear` [N·m] (apply with `syn_loads`).
    pub t_syn: f64,
    /// Gear receiving `t_syn` (the cone in P1, the dog chamfers in a dog clash).
    pub cone_gear: Option<Gear>,
    /// Gear whose dog constraint is active.
    pub dog_locked: Option<Gear>,
}

/// Synchronizer and end-stop reactions of one fork (pure; depends on the mode latched by
/// [`fork_transition`], never switches it).
#[must_use]
pub fn fork_reaction(
    sp: &SyncParams,
    fp: &ForkParams,
    gears: &ForkGears,
    mode: &ForkMode,
    u: &ForkSyncInputs,
) -> ForkReaction {
    let (x, v) = (saturate(u.x), saturate(u.v));
    let f_free = free_force(fp, sp.s4, x, v, u.f_act);
    let (side, gc, k) = side_view(mode, gears, x, v, f_free, u);
    let sr = side_reaction(sp, gc.as_ref().map(|c| &c.cone), mode.phase, &k);
    let gear = gc.map(|c| c.gear);
    let mut r = ForkReaction {
        f_free,
        f_syn: side.sign() * sr.f_res,
        f_stop: 0.0,
        held: sr.held,
        f_ax: sr.f_ax,
        t_syn: sr.t_syn,
        cone_gear: cone_gear(gears, mode),
        dog_locked: if sr.dog_locked { gear } else { None },
    };
    if mode.end_stop && !sr.held {
        r.f_syn = 0.0;
        r.f_stop = f_free;
        r.held = true;
    }
    r
}

/// The gear whose synchronizer cone the fork presses in `mode` (Synchronising or DogClash,
/// on the mode's side): [`ForkReaction::cone_gear`].
#[must_use]
pub fn cone_gear(gears: &ForkGears, mode: &ForkMode) -> Option<Gear> {
    if matches!(mode.phase, Phase::Synchronising | Phase::DogClash) {
        gears.on(mode.side).map(|c| c.gear)
    } else {
        None
    }
}

/// Fork derivatives `ẋ = v`, `v̇ = (F_free − F_syn − F_stop)/m_f` (both 0 while held) and
/// the reduced-actuator lag `Ḟ_f = (F_cmd − F_f)/τ_F` ([`force_lag_rate`]; ignore it with
/// `syn_level = 1`). `r` must come from [`fork_reaction`] at the same state.
#[must_use]
pub fn fork_derivatives(
    fp: &ForkParams,
    state: &ForkState,
    f_cmd: f64,
    r: &ForkReaction,
) -> ForkDerivatives {
    let df_lag = force_lag_rate(fp, state.f_lag, f_cmd);
    if r.held {
        return ForkDerivatives {
            df_lag,
            ..ForkDerivatives::default()
        };
    }
    ForkDerivatives {
        dx: saturate(state.v),
        dv: saturate((r.f_free - r.f_syn - r.f_stop) / fp.m_f),
        df_lag,
    }
}

/// The states [`fork_derivatives`] reads: the rates of (x, v, F_f) given those of v, F_f,
/// the force command and the reaction (see `crate::plant::deps`; every field of
/// [`fork_reaction`] reads every one of its inputs).
#[must_use]
pub fn derivatives_deps(v: Deps, f_lag: Deps, f_cmd: Deps, reaction: Deps) -> [Deps; 3] {
    // held (a field of the reaction) stops both
    [v | reaction, reaction, f_lag | f_cmd]
}

// ---------------------------------------------------------------------------------------
// Reduced actuator (syn_level = 0)
// ---------------------------------------------------------------------------------------

/// Source of the fork force command in the reduced option (`syn_cmd_mode`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SynCmdMode {
    /// 0: valve inputs N88–N91 and N92 through the routing table (default).
    #[default]
    Valves,
    /// 1: direct force inputs `syn_F_cmd_*`.
    Force,
}

impl SynCmdMode {
    /// Maps the FMU integer parameter (0, 1); `None` otherwise.
    #[must_use]
    pub fn from_index(index: i32) -> Option<Self> {
        match index {
            0 => Some(Self::Valves),
            1 => Some(Self::Force),
            _ => None,
        }
    }
}

/// On/off valve commands (`hyd_u_N88` … `hyd_u_N92`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ValveCommands {
    pub n88: bool,
    pub n89: bool,
    pub n90: bool,
    pub n91: bool,
    /// Multiplexer pilot: false = position A, true = position B.
    pub n92: bool,
}

/// A gear-actuator chamber: fork and the side it pushes toward (chamber A = `+`,
/// chamber B = `−`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChamberTarget {
    pub fork: Fork,
    pub side: Side,
}

/// Routing table `table[valve][mux]`: valve 0…3 = N88…N91, mux 0 = position A (N92 off),
/// 1 = position B (N92 on). `Default` = spec §6.3 (assumed, configurable).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ValveRouting {
    pub table: [[ChamberTarget; 2]; 4],
}

impl Default for ValveRouting {
    fn default() -> Self {
        let t = |fork, side| ChamberTarget { fork, side };
        Self {
            table: [
                [t(Fork::SF13, Side::Plus), t(Fork::SF5N, Side::Plus)],
                [t(Fork::SF13, Side::Minus), t(Fork::SF5N, Side::Minus)],
                [t(Fork::SF24, Side::Plus), t(Fork::SF6R, Side::Plus)],
                [t(Fork::SF24, Side::Minus), t(Fork::SF6R, Side::Minus)],
            ],
        }
    }
}

/// Clamps a force command to ±F_max (NaN → 0).
fn clamp_force(fp: &ForkParams, f: f64) -> f64 {
    if f.is_nan() {
        0.0
    } else {
        clamp(f, -fp.f_max, fp.f_max)
    }
}

/// Fork force commands from the valves (`syn_cmd_mode = 0`), in [`Fork::index`] order:
/// each energised valve adds `±min(A_g·p_L, F_max)` (≥ 0) to its routed fork, toward its
/// chamber's side; sums clamped to ±F_max.
#[must_use]
pub fn valve_force_commands(
    fp: &ForkParams,
    routing: &ValveRouting,
    valves: &ValveCommands,
    p_line: f64,
) -> [f64; 4] {
    let magnitude = clamp(saturate(fp.a_g * saturate(p_line)), 0.0, fp.f_max);
    let mux = usize::from(valves.n92);
    let mut f = [0.0; 4];
    for (on, row) in [valves.n88, valves.n89, valves.n90, valves.n91]
        .into_iter()
        .zip(&routing.table)
    {
        if on {
            let target = row[mux];
            f[target.fork.index()] += target.side.sign() * magnitude;
        }
    }
    f.map(|v| clamp_force(fp, v))
}

/// Fork force commands F_cmd per fork for the reduced option: valves or the direct inputs
/// `direct` (clamped to ±F_max).
#[must_use]
pub fn force_commands(
    fp: &ForkParams,
    routing: &ValveRouting,
    mode: SynCmdMode,
    valves: &ValveCommands,
    p_line: f64,
    direct: [f64; 4],
) -> [f64; 4] {
    match mode {
        SynCmdMode::Valves => valve_force_commands(fp, routing, valves, p_line),
        SynCmdMode::Force => direct.map(|v| clamp_force(fp, v)),
    }
}

/// Lag of the reduced actuator `Ḟ_f = (clamp(F_cmd, ±F_max) − F_f)/τ_F` [N/s].
#[must_use]
pub fn force_lag_rate(fp: &ForkParams, f_lag: f64, f_cmd: f64) -> f64 {
    saturate((clamp_force(fp, f_cmd) - saturate(f_lag)) / fp.tau_f)
}

// ---------------------------------------------------------------------------------------
// Engaged gears and tie-up
// ---------------------------------------------------------------------------------------

/// Dog locks of the whole gearbox.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct EngagedGears {
    /// Locked gear per fork ([`Fork::index`] order).
    pub per_fork: [Option<Gear>; 4],
    /// Engaged gear per input shaft (the first found in fork order) — `dct_gear_1/2`.
    pub per_shaft: [Option<Gear>; 2],
    /// More than one dog locked on the input shaft (tie-up fault; all constraints stay).
    pub tie_up: [bool; 2],
}

/// Collects the dog locks of the four forks (`modes` in [`Fork::index`] order).
#[must_use]
pub fn engaged_gears(table: &GearTable, modes: &[ForkMode; 4]) -> EngagedGears {
    let mut e = EngagedGears::default();
    for (fork, mode) in Fork::ALL.into_iter().zip(modes) {
        let Some(gear) = mode.locked_gear(&table.fork_gears(fork)) else {
            continue;
        };
        e.per_fork[fork.index()] = Some(gear);
        let s = gear.layout().input_shaft.index();
        if e.per_shaft[s].is_some() {
            e.tie_up[s] = true;
        } else {
            e.per_shaft[s] = Some(gear);
        }
    }
    e
}

#[cfg(test)]
mod tests {
    use super::super::gears::{gear_at, InputShaft};
    use super::super::plant_support::solve_bracketed;
    use super::super::synchronizer::{cone_power, cone_torque_per_force, gear_slip, syn_loads};
    use super::*;

    // -----------------------------------------------------------------------------------
    // A small event-locating RK4 harness: one fork, its input shaft (inertia j_shaft, or a
    // prescribed constant acceleration when j_shaft = 0), a constant carrier speed w_d.
    // State y = [x, v, F_f, ω_s, E_cone].
    // -----------------------------------------------------------------------------------

    #[derive(Clone)]
    struct Sim {
        sp: SyncParams,
        fp: ForkParams,
        table: GearTable,
        fork: Fork,
        gears: ForkGears,
        j_shaft: f64,
        w_s_rate: f64,
        w_d: f64,
        f_cmd: f64,
        lag: bool,
        t_dog: f64,
        h: f64,
        t: f64,
        y: [f64; 5],
        mode: ForkMode,
        /// (time, signed phase, phase) after every change, starting with the initial one
        trace: Vec<(f64, i32, Phase)>,
        events: usize,
        visited: u8,
        impact: f64,
        lock_loss: f64,
        locked_at: Option<f64>,
        unlocks: Vec<Gear>,
        locks: Vec<Gear>,
    }

    impl Sim {
        fn new(fork: Fork) -> Self {
            let table = GearTable::default();
            Sim {
                sp: SyncParams::default(),
                fp: ForkParams::default(),
                gears: table.fork_gears(fork),
                table,
                fork,
                j_shaft: 0.0,
                w_s_rate: 0.0,
                w_d: 0.0,
                f_cmd: 0.0,
                lag: false,
                t_dog: 0.0,
                h: 1e-5,
                t: 0.0,
                y: [0.0; 5],
                mode: ForkMode::NEUTRAL,
                trace: vec![(0.0, 0, Phase::Neutral)],
                events: 0,
                visited: 1,
                impact: 0.0,
                lock_loss: 0.0,
                locked_at: None,
                unlocks: Vec::new(),
                locks: Vec::new(),
            }
        }

        fn shaft_index(&self) -> usize {
            match self.fork {
                Fork::SF13 | Fork::SF5N => InputShaft::One.index(),
                _ => InputShaft::Two.index(),
            }
        }

        fn slip(&self, side: Side, w_s: f64) -> f64 {
            let mut w = [0.0; 2];
            w[self.shaft_index()] = w_s;
            self.gears
                .on(side)
                .map_or(0.0, |g| gear_slip(&self.table, g.gear, w, self.w_d))
        }

        fn inputs(&self, y: &[f64; 5], mode: &ForkMode) -> ForkSyncInputs {
            let locked = mode.locked_gear(&self.gears).is_some();
            ForkSyncInputs {
                x: y[0],
                v: y[1],
                f_act: if self.lag { y[2] } else { self.f_cmd },
                dw: [self.slip(Side::Plus, y[3]), self.slip(Side::Minus, y[3])],
                t_dog: if locked { self.t_dog } else { 0.0 },
            }
        }

        fn rhs(&self, y: &[f64; 5], mode: &ForkMode) -> [f64; 5] {
            let u = self.inputs(y, mode);
            let r = fork_reaction(&self.sp, &self.fp, &self.gears, mode, &u);
            let state = ForkState {
                x: y[0],
                v: y[1],
                f_lag: y[2],
            };
            let d = fork_derivatives(&self.fp, &state, self.f_cmd, &r);
            let df = if self.lag { d.df_lag } else { 0.0 };
            let locked = r.dog_locked.is_some();
            let (mut dws, mut de) = (0.0, 0.0);
            if locked {
                // shaft locked to the (constant) carrier speed
            } else if self.j_shaft > 0.0 {
                if let Some(g) = r.cone_gear {
                    dws = syn_loads(&self.table, g, r.t_syn).t_shaft / self.j_shaft;
                    let side = mode.side;
                    de = cone_power(r.t_syn, self.slip(side, y[3]));
                }
            } else {
                dws = self.w_s_rate;
            }
            [d.dx, d.dv, df, dws, de]
        }

        fn rk4(&self, y: &[f64; 5], h: f64) -> [f64; 5] {
            let add = |a: &[f64; 5], b: &[f64; 5], c: f64| {
                let mut r = *a;
                for i in 0..5 {
                    r[i] += c * b[i];
                }
                r
            };
            let k1 = self.rhs(y, &self.mode);
            let k2 = self.rhs(&add(y, &k1, 0.5 * h), &self.mode);
            let k3 = self.rhs(&add(y, &k2, 0.5 * h), &self.mode);
            let k4 = self.rhs(&add(y, &k3, h), &self.mode);
            let mut r = *y;
            for i in 0..5 {
                r[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
            r
        }

        fn g(&self, y: &[f64; 5]) -> [f64; N_FORK_SWITCHING] {
            let u = self.inputs(y, &self.mode);
            fork_switching(&self.sp, &self.fp, &self.gears, &self.mode, &u)
        }

        fn crossed(s0: &[f64; N_FORK_SWITCHING], g: &[f64; N_FORK_SWITCHING]) -> bool {
            s0.iter()
                .zip(g)
                .any(|(a, b)| (*a > 0.0 && *b <= 0.0) || (*a < 0.0 && *b >= 0.0))
        }

        /// Sets the initial mode (and the trace start).
        fn set_mode(&mut self, mode: ForkMode) {
            self.mode = mode;
            self.trace = vec![(self.t, mode.signed_phase(), mode.phase)];
            self.visited = mode.phase.bit();
        }

        /// Calls the transition function and applies its results.
        fn transition(&mut self) {
            let u = self.inputs(&self.y, &self.mode);
            let tr = fork_transition(&self.sp, &self.fp, &self.gears, &self.mode, &u);
            self.visited |= tr.visited;
            if let Some(r) = tr.reset {
                self.y[0] = r.x;
                self.y[1] = r.v;
            }
            self.impact += tr.impact_energy;
            if let Some(g) = tr.dog_unlock {
                self.unlocks.push(g);
            }
            if let Some(g) = tr.dog_lock {
                // impulsive projection with an infinitely heavy output: ω_s = R_k ω_d
                let w_new = self.table.overall_ratio(g) * self.w_d;
                let j = self.j_shaft;
                self.lock_loss += 0.5 * j * (self.y[3] - w_new) * (self.y[3] - w_new);
                self.y[3] = w_new;
                self.locks.push(g);
                self.locked_at.get_or_insert(self.t);
            }
            if tr.mode.signed_phase() != self.mode.signed_phase()
                || tr.mode.phase != self.mode.phase
            {
                self.trace
                    .push((self.t, tr.mode.signed_phase(), tr.mode.phase));
            }
            self.mode = tr.mode;
        }

        /// Integrates to `t_end`, locating every switching-function crossing.
        fn run(&mut self, t_end: f64) {
            self.transition();
            while self.t < t_end - 1e-15 {
                let h = self.h.min(t_end - self.t);
                let g0 = self.g(&self.y);
                let y1 = self.rk4(&self.y, h);
                if Self::crossed(&g0, &self.g(&y1)) {
                    let (mut lo, mut hi) = (0.0, h);
                    for _ in 0..60 {
                        let mid = 0.5 * (lo + hi);
                        if Self::crossed(&g0, &self.g(&self.rk4(&self.y, mid))) {
                            hi = mid;
                        } else {
                            lo = mid;
                        }
                    }
                    self.y = self.rk4(&self.y, hi);
                    self.t += hi;
                    self.events += 1;
                    assert!(self.events < 10_000, "chattering at t = {}", self.t);
                    self.transition();
                } else {
                    self.y = y1;
                    self.t += h;
                }
            }
        }

        /// First time the signed phase became `phase`.
        fn time_of(&self, phase: i32) -> Option<f64> {
            self.trace
                .iter()
                .find(|(_, p, _)| *p == phase)
                .map(|(t, _, _)| *t)
        }

        /// First time the side phase became `phase`.
        fn time_of_phase(&self, phase: Phase) -> Option<f64> {
            self.trace
                .iter()
                .find(|(_, _, p)| *p == phase)
                .map(|(t, _, _)| *t)
        }

        /// Signed phase sequence without repetitions.
        fn phases(&self) -> Vec<i32> {
            let mut v: Vec<i32> = self.trace.iter().map(|(_, p, _)| *p).collect();
            v.dedup();
            v
        }
    }

    /// Distance covered from rest under `m v̇ = F(1 − e^{−t/τ_F}) + G − b v` (τ_F = 0: step).
    fn bound_distance(fp: &ForkParams, f: f64, g: f64, tau_f: f64, t: f64) -> f64 {
        let a = fp.b_f / fp.m_f;
        let base = (f + g) / fp.b_f * (t - (1.0 - (-a * t).exp()) / a);
        if tau_f <= 0.0 {
            return base;
        }
        let c = 1.0 / tau_f;
        base - f / fp.m_f / (a - c) * ((1.0 - (-c * t).exp()) / c - (1.0 - (-a * t).exp()) / a)
    }

    /// Time at which the bound distance reaches `s`.
    fn bound_time(fp: &ForkParams, f: f64, g: f64, tau_f: f64, s: f64) -> f64 {
        let r = solve_bracketed(
            |t| bound_distance(fp, f, g, tau_f, t) - s,
            0.0,
            1.0,
            1e-12,
            200,
        );
        assert!(r.converged, "{r:?}");
        r.x
    }

    // -----------------------------------------------------------------------------------

    #[test]
    fn default_parameters_are_valid() {
        let fp = ForkParams::default();
        assert_eq!(fp.validate_with(&SyncParams::default()), Ok(()));
        let bad = ForkParams {
            x_stop: 7.0e-3,
            ..fp
        };
        assert_eq!(
            bad.validate_with(&SyncParams::default())
                .map_err(|e| e.parameter),
            Err("x_stop")
        );
        let bad = ForkParams { m_f: 0.0, ..fp };
        assert_eq!(bad.validate().map_err(|e| e.parameter), Err("m_f"));
    }

    #[test]
    fn detent_sign_wells_and_hills() {
        let fp = ForkParams::default();
        let s4 = SyncParams::default().s4;
        for x in [0.0, s4, -s4, 0.5 * s4, -0.5 * s4] {
            assert!(detent_force(&fp, s4, x).abs() < 1e-12, "{x}");
        }
        // restoring toward 0 inside ±s4/2, toward ±s4 beyond
        assert!(detent_force(&fp, s4, 1e-3) < 0.0);
        assert!(detent_force(&fp, s4, -1e-3) > 0.0);
        assert!(detent_force(&fp, s4, 6e-3) > 0.0);
        assert!(detent_force(&fp, s4, -6e-3) < 0.0);
        // peak F_d at ±s4/4 and ±3s4/4
        assert!((detent_force(&fp, s4, 0.25 * s4) + 60.0).abs() < 1e-9);
        assert!((detent_force(&fp, s4, 0.75 * s4) - 60.0).abs() < 1e-9);
        // zero beyond s4
        assert_eq!(detent_force(&fp, s4, 8.2e-3), 0.0);
        assert_eq!(detent_force(&fp, s4, -8.5e-3), 0.0);
        // stable wells: dF/dx < 0 at 0 and ±s4 (from inside), unstable hills at ±s4/2
        let slope =
            |x: f64| (detent_force(&fp, s4, x + 1e-7) - detent_force(&fp, s4, x - 1e-7)) / 2e-7;
        assert!(slope(0.0) < 0.0);
        assert!(slope(0.5 * s4) > 0.0);
        assert!(detent_force(&fp, s4, s4 - 1e-6) > 0.0);
        assert!(detent_force(&fp, s4, -s4 + 1e-6) < 0.0);
        // F_det(s1) = −F_d sin(3π/4) = −42.43 N
        assert!((detent_force(&fp, s4, 3e-3) + 60.0 * (0.75 * PI).sin()).abs() < 1e-9);
    }

    #[test]
    fn free_force_closed_form() {
        let fp = ForkParams::default();
        let s4 = 8e-3;
        let f = free_force(&fp, s4, 1e-3, 0.05, 300.0);
        let expect = 300.0 - 60.0 * (2.0 * PI / 8.0).sin() - 60.0 * 0.05 - 20.0 * 50f64.tanh();
        assert!((f - expect).abs() < 1e-9);
        assert!((chamber_force(&fp, 15e5, 0.0) - 450.0).abs() < 1e-9);
    }

    #[test]
    fn valve_routing_per_valve_and_multiplexer_position() {
        let fp = ForkParams::default();
        let routing = ValveRouting::default();
        let p_l = 15e5; // A_g p_L = 450 N = F_max
        let expect = [
            // (valve, N92, fork, sign)
            (0, false, Fork::SF13, 1.0),
            (0, true, Fork::SF5N, 1.0),
            (1, false, Fork::SF13, -1.0),
            (1, true, Fork::SF5N, -1.0),
            (2, false, Fork::SF24, 1.0),
            (2, true, Fork::SF6R, 1.0),
            (3, false, Fork::SF24, -1.0),
            (3, true, Fork::SF6R, -1.0),
        ];
        for (valve, n92, fork, sign) in expect {
            let v = ValveCommands {
                n88: valve == 0,
                n89: valve == 1,
                n90: valve == 2,
                n91: valve == 3,
                n92,
            };
            let f = valve_force_commands(&fp, &routing, &v, p_l);
            for other in Fork::ALL {
                let want = if other == fork { sign * 450.0 } else { 0.0 };
                assert!(
                    (f[other.index()] - want).abs() < 1e-9,
                    "{valve} {n92} {other:?}"
                );
            }
        }
        // the sign is the gear side: N88 / mux A engages 1st (+), N89 3rd (−)
        assert_eq!(gear_at(Fork::SF13, Side::Plus), Some(Gear::First));
        // two valves on one fork sum: opposing chambers cancel
        let both = ValveCommands {
            n88: true,
            n89: true,
            ..ValveCommands::default()
        };
        assert_eq!(valve_force_commands(&fp, &routing, &both, p_l), [0.0; 4]);
        // two valves on two forks
        let two = ValveCommands {
            n88: true,
            n91: true,
            n92: true,
            ..ValveCommands::default()
        };
        let f = valve_force_commands(&fp, &routing, &two, p_l);
        assert!(f[..2] == [0.0; 2] && (f[2] - 450.0).abs() < 1e-9 && (f[3] + 450.0).abs() < 1e-9);
        // magnitude min(A_g p_L, F_max), no force for p_L ≤ 0
        let one = ValveCommands {
            n90: true,
            ..ValveCommands::default()
        };
        assert!((valve_force_commands(&fp, &routing, &one, 10e5)[1] - 300.0).abs() < 1e-9);
        assert_eq!(valve_force_commands(&fp, &routing, &one, 30e5)[1], fp.f_max);
        assert_eq!(valve_force_commands(&fp, &routing, &one, -0.9e5)[1], 0.0);
        assert_eq!(
            valve_force_commands(&fp, &routing, &ValveCommands::default(), p_l),
            [0.0; 4]
        );
        // direct mode: clamped to ±F_max, valves ignored
        let f = force_commands(
            &fp,
            &routing,
            SynCmdMode::Force,
            &one,
            p_l,
            [1000.0, -1000.0, 100.0, f64::NAN],
        );
        assert_eq!(f, [450.0, -450.0, 100.0, 0.0]);
        let f = force_commands(&fp, &routing, SynCmdMode::Valves, &one, 30e5, [100.0; 4]);
        assert_eq!(f, [0.0, 450.0, 0.0, 0.0]);
        assert_eq!(SynCmdMode::from_index(1), Some(SynCmdMode::Force));
        assert_eq!(SynCmdMode::from_index(2), None);
        // first-order lag
        assert!((force_lag_rate(&fp, 100.0, 450.0) - 350.0 / 0.02).abs() < 1e-9);
    }

    #[test]
    fn check_19_engagement_at_standstill_step_force() {
        // SF13 toward 1st, shaft 1 and vehicle at rest (Δω = 0), 450 N step.
        let mut sim = Sim::new(Fork::SF13);
        sim.f_cmd = 450.0;
        sim.run(0.1);
        assert_eq!(sim.phases(), vec![0, 2, 3, 4], "{:?}", sim.trace);
        assert_eq!(sim.visited, 0b1_1111, "P0..P4 all visited");
        // P1 passed in zero time (synchronous): P2 starts exactly at s1 arrival
        let t4 = sim.time_of(4).unwrap_or(f64::NAN);
        let (fp, sp) = (sim.fp, sim.sp);
        let g_lo = -(fp.f_d + fp.f_c + sp.f_idx);
        let g_hi = fp.f_d + fp.f_c;
        let t_min = bound_time(&fp, 450.0, g_hi, 0.0, sp.s_engage());
        let t_max = bound_time(&fp, 450.0, g_lo, 0.0, sp.s_engage());
        println!(
            "#19 step 450 N: P4 at {:.2} ms (bounds {:.2}..{:.2} ms)",
            t4 * 1e3,
            t_min * 1e3,
            t_max * 1e3
        );
        assert!(t_min <= t4 && t4 <= t_max, "{t4} not in [{t_min}, {t_max}]");
        // at the end stop, held, engaged
        assert!(sim.mode.end_stop && sim.mode.phase == Phase::Engaged);
        assert_eq!(sim.y[0], fp.x_stop);
        assert_eq!(sim.y[1], 0.0);
        // force removed: stays engaged
        sim.f_cmd = 0.0;
        sim.run(0.6);
        assert_eq!(sim.mode.signed_phase(), 4);
        assert!(sim.y[0] >= sp.s_engage() && sim.y[0] <= fp.x_stop);
        assert_eq!(sim.locks, vec![Gear::First]);
        assert!(sim.unlocks.is_empty());
    }

    #[test]
    fn check_19_engagement_at_standstill_reduced_actuator_from_valves() {
        // syn_level 0, syn_cmd_mode 0: p_L = 15 bar, multiplexer A, N88 on.
        let mut sim = Sim::new(Fork::SF13);
        let valves = ValveCommands {
            n88: true,
            ..ValveCommands::default()
        };
        let cmd = valve_force_commands(&sim.fp, &ValveRouting::default(), &valves, 15e5);
        assert!(
            (cmd[0] - 450.0).abs() < 1e-9 && cmd[1..] == [0.0; 3],
            "{cmd:?}"
        );
        sim.f_cmd = cmd[0];
        sim.lag = true;
        sim.run(0.15);
        assert_eq!(sim.phases(), vec![0, 2, 3, 4], "{:?}", sim.trace);
        assert_eq!(sim.visited, 0b1_1111);
        let t4 = sim.time_of(4).unwrap_or(f64::NAN);
        let (fp, sp) = (sim.fp, sim.sp);
        let t_min = bound_time(&fp, 450.0, fp.f_d + fp.f_c, fp.tau_f, sp.s_engage());
        let t_max = bound_time(
            &fp,
            450.0,
            -(fp.f_d + fp.f_c + sp.f_idx),
            fp.tau_f,
            sp.s_engage(),
        );
        println!(
            "#19 lagged 450 N: P1/P2 at {:.2} ms, P3 at {:.2} ms, P4 at {:.2} ms (bounds {:.2}..{:.2} ms)",
            sim.time_of(2).unwrap_or(f64::NAN) * 1e3,
            sim.time_of(3).unwrap_or(f64::NAN) * 1e3,
            t4 * 1e3,
            t_min * 1e3,
            t_max * 1e3
        );
        assert!(t_min <= t4 && t4 <= t_max, "{t4} not in [{t_min}, {t_max}]");
        // N88 off: the lagged force decays, the fork stays engaged
        sim.f_cmd = 0.0;
        sim.run(0.8);
        assert_eq!(sim.mode.signed_phase(), 4);
        assert!(sim.y[0] >= sp.s_engage());
    }

    #[test]
    fn detent_pulls_an_engaged_fork_into_the_well_without_force() {
        let mut sim = Sim::new(Fork::SF24);
        sim.y[0] = 7.0e-3;
        let m = ForkMode::from_position(&sim.sp, &sim.gears, 7.0e-3);
        assert_eq!(m.phase, Phase::DogContact);
        // inside the P4 hysteresis band: engaged, as after a partial pull-out
        sim.set_mode(ForkMode {
            phase: Phase::Engaged,
            ..m
        });
        sim.run(0.5);
        assert_eq!(sim.mode.signed_phase(), 4);
        assert!(
            sim.y[0] >= sim.sp.s4 - 1e-4 && sim.y[0] <= sim.fp.x_stop,
            "{}",
            sim.y[0]
        );
        // and a neutral fork released at 1.5 mm returns to the neutral well
        let mut sim = Sim::new(Fork::SF24);
        sim.y[0] = 1.5e-3;
        sim.run(0.5);
        assert_eq!(sim.mode.signed_phase(), 0);
        assert!(sim.y[0].abs() < 0.5e-3, "{}", sim.y[0]);
    }

    fn sync_sim(f_act: f64) -> Sim {
        sync_sim_h(f_act, 1e-5)
    }

    fn sync_sim_h(f_act: f64, h: f64) -> Sim {
        // §10 #20: 1st engaged at 3000 rpm (constant output), shaft 2 at engine speed,
        // preselect 2nd with a constant fork force.
        let mut sim = Sim::new(Fork::SF24);
        let w_e = 3000.0 * PI / 30.0;
        sim.w_d = w_e / sim.table.overall_ratio(Gear::First);
        sim.j_shaft = 0.008;
        sim.y[3] = w_e;
        sim.f_cmd = f_act;
        sim.h = h;
        sim.run(0.12);
        sim
    }

    #[test]
    fn check_20_simulated_synchronisation() {
        let sp = SyncParams::default();
        let fp = ForkParams::default();
        // F_ax = 400 N at s1: F_act = 400 − F_det(s1)
        let f_act = 400.0 - detent_force(&fp, sp.s4, sp.s1);
        let sim = sync_sim(f_act);
        assert_eq!(sim.phases(), vec![0, 1, 2, 3, 4], "{:?}", sim.trace);
        let t1 = sim.time_of(1).unwrap_or(f64::NAN);
        let t2 = sim.time_of(2).unwrap_or(f64::NAN);
        let t_sync = t2 - t1;
        let t = GearTable::default();
        let i2 = t.ratio(Gear::Second);
        let j_ref = 0.008 * i2 * i2;
        let k = cone_torque_per_force(&sp, &t.cone(Gear::Second));
        let dw0 = 62.504;
        // spec closed form (to zero slip) and the exact one (to Δω_ok)
        let closed_spec = j_ref * dw0 / (k * 400.0);
        let closed_ok = j_ref * (dw0 - sp.dw_ok) / (k * 400.0);
        println!(
            "#20: P1 at {:.3} ms, t_sync {:.3} ms (spec form {:.3}, to Δω_ok {:.3}), P4 at {:.3} ms, E_cone {:.3} J, lock loss {:.4} J, impacts {:.4} J",
            t1 * 1e3,
            t_sync * 1e3,
            closed_spec * 1e3,
            closed_ok * 1e3,
            sim.time_of(4).unwrap_or(f64::NAN) * 1e3,
            sim.y[4],
            sim.lock_loss,
            sim.impact
        );
        assert!((t_sync / 0.044 - 1.0).abs() < 0.05, "t_sync = {t_sync}");
        assert!(
            (t_sync / closed_ok - 1.0).abs() < 2e-3,
            "{t_sync} vs {closed_ok}"
        );
        // cone energy ½ J i² (Δω0² − Δω_ok²) ≈ 66 J
        let e_expect = 0.5 * j_ref * (dw0 * dw0 - sp.dw_ok * sp.dw_ok);
        assert!((sim.y[4] / e_expect - 1.0).abs() < 5e-3, "{}", sim.y[4]);
        assert!((sim.y[4] - 66.0).abs() < 1.0);
        // engaged with the residual slip below Δω_dog at the lock
        assert_eq!(sim.mode.signed_phase(), 4);
        assert_eq!(sim.locks, vec![Gear::Second]);
        let dw_at_lock = (2.0 * sim.lock_loss / j_ref).sqrt();
        assert!(dw_at_lock <= sp.dw_dog && dw_at_lock > 0.4, "{dw_at_lock}");
        // the 450 N actuator of §6.3 gives F_ax = 450 + F_det(s1) = 407.6 N
        let sim = sync_sim(450.0);
        let ts = sim.time_of(2).unwrap_or(f64::NAN) - sim.time_of(1).unwrap_or(f64::NAN);
        println!("#20 with F_act = 450 N: t_sync {:.3} ms", ts * 1e3);
        let closed = j_ref * (dw0 - sp.dw_ok) / (k * (450.0 + detent_force(&fp, sp.s4, sp.s1)));
        assert!((ts / closed - 1.0).abs() < 2e-3);
    }

    #[test]
    fn explicit_rk4_at_50_us_reproduces_the_fine_solution() {
        // spec §8 reduced option: fixed-step RK4 at 20–50 µs
        let fine = sync_sim_h(450.0, 1e-5);
        let coarse = sync_sim_h(450.0, 5e-5);
        assert_eq!(coarse.phases(), fine.phases());
        for ph in 1..=4 {
            let (a, b) = (
                fine.time_of(ph).unwrap_or(f64::NAN),
                coarse.time_of(ph).unwrap_or(f64::NAN),
            );
            println!(
                "h = 50 µs: phase {ph} at {:.4} ms (fine {:.4} ms)",
                b * 1e3,
                a * 1e3
            );
            assert!((a - b).abs() < 2e-5, "phase {ph}: {b} vs {a}");
        }
        assert!((coarse.y[4] / fine.y[4] - 1.0).abs() < 1e-3);
        let mut lag = Sim::new(Fork::SF13);
        lag.lag = true;
        lag.f_cmd = 450.0;
        lag.h = 5e-5;
        lag.run(0.05);
        let mut lag_fine = Sim::new(Fork::SF13);
        lag_fine.lag = true;
        lag_fine.f_cmd = 450.0;
        lag_fine.run(0.05);
        let (a, b) = (
            lag_fine.time_of(4).unwrap_or(f64::NAN),
            lag.time_of(4).unwrap_or(f64::NAN),
        );
        println!(
            "h = 50 µs: #19 lagged P4 at {:.4} ms (fine {:.4} ms)",
            b * 1e3,
            a * 1e3
        );
        assert!((a - b).abs() < 2e-5);
    }

    #[test]
    fn dog_clash_holds_at_s3_until_the_slip_falls() {
        // steep chamfer: the ring cannot block (clash), the sleeve reaches the dogs with
        // Δω = 10 rad/s falling at 100 rad/s² (prescribed shaft deceleration).
        let mut sim = Sim::new(Fork::SF13);
        sim.sp.phi_ch = 10_f64.to_radians();
        assert!(!super::super::synchronizer::chamfer_blocks(
            &sim.sp,
            &sim.table.cone(Gear::Third)
        ));
        sim.f_cmd = -450.0; // toward 3rd
        let i3 = sim.table.ratio(Gear::Third);
        sim.y[3] = 10.0 * i3;
        sim.w_s_rate = -100.0 * i3;
        sim.run(0.03);
        assert_eq!(sim.mode.signed_phase(), -3);
        assert!(sim.mode.dog_clash() && sim.mode.clash && sim.mode.clash_flag());
        assert_eq!(sim.y[0], -sim.sp.s3);
        assert_eq!(sim.y[1], 0.0);
        let t_clash = sim.time_of_phase(Phase::DogClash).unwrap_or(f64::NAN);
        sim.run(0.2);
        // released when |Δω| = Δω_dog: t = (10 − 3)/100 = 70 ms
        let t_release = sim.time_of_phase(Phase::DogContact).unwrap_or(f64::NAN);
        let t4 = sim.time_of(-4).unwrap_or(f64::NAN);
        println!(
            "dog clash from {:.3} ms, released {:.4} ms, P4 at {:.3} ms",
            t_clash * 1e3,
            t_release * 1e3,
            t4 * 1e3
        );
        assert!((t_release - 0.070).abs() < 1e-6, "{t_release}");
        assert!(t4 > t_release && t4 < 0.080, "{t4}");
        assert_eq!(sim.locks, vec![Gear::Third]);
        assert_eq!(sim.mode.signed_phase(), -4);
    }

    #[test]
    fn end_stop_holds_a_fork_at_rest_until_pulled_out_by_more_than_its_friction() {
        // engaged in 1st at the end stop, the chambers vented: a net force of ±1e-10 N (the
        // vented chambers' residue; the detent is 0 beyond s4) keeps the fork held on its stop,
        // no mode switch; pulled out by F_C + 5 N it leaves
        let mut sim = Sim::new(Fork::SF13);
        sim.y[0] = sim.fp.x_stop;
        sim.set_mode(ForkMode {
            end_stop: true,
            ..ForkMode::from_position(&sim.sp, &sim.gears, sim.fp.x_stop)
        });
        for k in 0..200 {
            sim.f_cmd = if k % 2 == 0 { 1e-10 } else { -1e-10 };
            let t = sim.t;
            sim.run(t + 1e-3);
            assert!(
                sim.mode.end_stop && sim.y[0] == sim.fp.x_stop,
                "{k}: {:?}",
                sim.mode
            );
        }
        assert_eq!(sim.events, 0);
        sim.f_cmd = -(sim.fp.f_c - 5.0);
        let t = sim.t;
        sim.run(t + 0.01);
        assert!(sim.mode.end_stop, "held under F_C");
        sim.f_cmd = -(sim.fp.f_c + 5.0);
        let t = sim.t;
        sim.run(t + 0.01);
        assert!(!sim.mode.end_stop && sim.y[0] < sim.fp.x_stop, "pulled out");
    }

    #[test]
    fn disengagement_and_shift_to_the_other_side() {
        // engaged in 1st at the end stop, then −450 N (lagged): out of 1st, into 3rd
        let mut sim = Sim::new(Fork::SF13);
        sim.lag = true;
        sim.y[0] = sim.fp.x_stop;
        sim.y[2] = 450.0;
        sim.set_mode(ForkMode {
            end_stop: true,
            ..ForkMode::from_position(&sim.sp, &sim.gears, sim.fp.x_stop)
        });
        assert_eq!(sim.mode.signed_phase(), 4);
        sim.f_cmd = -450.0;
        sim.run(0.2);
        println!("disengage 1st → 3rd: {:?}", sim.trace);
        assert_eq!(sim.unlocks, vec![Gear::First]);
        assert_eq!(sim.locks, vec![Gear::Third]);
        assert_eq!(sim.phases(), vec![4, 2, 0, -2, -3, -4]);
        // end-stop release when the lagged force crosses zero: t = τ_F ln 2
        assert!(sim.time_of(2).unwrap_or(0.0) > sim.fp.tau_f * 2f64.ln());
        assert!(sim.mode.end_stop && sim.y[0] == -sim.fp.x_stop);
    }

    #[test]
    fn loaded_dog_is_not_pulled_out() {
        let mut sim = Sim::new(Fork::SF13);
        sim.lag = true;
        sim.t_dog = 300.0; // F_dog = 667 N > F_max
        sim.y[0] = sim.fp.x_stop;
        sim.y[2] = 450.0;
        sim.set_mode(ForkMode {
            end_stop: true,
            ..ForkMode::from_position(&sim.sp, &sim.gears, sim.fp.x_stop)
        });
        sim.f_cmd = -450.0;
        sim.run(0.3);
        assert_eq!(sim.mode.phase, Phase::EngagedStuck);
        assert_eq!(sim.y[0], sim.fp.x_stop);
        assert!(sim.unlocks.is_empty());
        // torque released: it comes out
        sim.t_dog = 10.0;
        sim.run(0.5);
        assert_eq!(sim.unlocks, vec![Gear::First]);
    }

    #[test]
    fn neutral_only_side_of_sf5n_goes_to_the_end_stop() {
        let mut sim = Sim::new(Fork::SF5N);
        sim.f_cmd = -450.0;
        sim.run(0.1);
        assert_eq!(sim.phases(), vec![0]);
        assert!(sim.mode.end_stop);
        assert_eq!(sim.y[0], -sim.fp.x_stop);
        assert!(sim.impact > 0.0);
        // and 5th on the + side
        sim.f_cmd = 450.0;
        sim.run(0.3);
        assert_eq!(sim.mode.signed_phase(), 4);
        assert_eq!(sim.locks, vec![Gear::Fifth]);
    }

    #[test]
    fn fork_resting_on_a_stop_is_caught_when_the_force_turns_into_it() {
        // at −x_stop, released (force pulling away by 1 mN), then the lagged force turns
        // into the stop within microseconds: the end-stop function must fire (no penetration)
        let mut sim = Sim::new(Fork::SF5N);
        sim.lag = true;
        sim.y[0] = -sim.fp.x_stop;
        sim.y[2] = 1e-3;
        sim.f_cmd = -450.0;
        let u = sim.inputs(&sim.y, &sim.mode);
        let g = fork_switching(&sim.sp, &sim.fp, &sim.gears, &sim.mode, &u);
        assert!(g[3] > 0.0, "{g:?}");
        sim.run(1e-3);
        assert!(sim.mode.end_stop);
        assert_eq!(sim.y[0], -sim.fp.x_stop);
        assert!(sim.events >= 1);
        // same at the ring: resting at s1 in P0 after a release, the push returns
        let mut sim = Sim::new(Fork::SF24);
        sim.lag = true;
        sim.j_shaft = 0.008;
        sim.y[0] = sim.sp.s1;
        sim.y[3] = 100.0; // Δω = 48.8 rad/s on 2nd
        sim.y[2] = -detent_force(&sim.fp, sim.sp.s4, sim.sp.s1) - 1e-3;
        sim.f_cmd = 450.0;
        sim.run(1e-3);
        assert_eq!(sim.mode.phase, Phase::Synchronising);
        assert_eq!(sim.y[0], sim.sp.s1);
    }

    #[test]
    fn transition_is_idempotent_and_resets_are_exact() {
        let sp = SyncParams::default();
        let fp = ForkParams::default();
        let gears = GearTable::default().fork_gears(Fork::SF24);
        let u = ForkSyncInputs {
            x: 3.0002e-3,
            v: 0.4,
            f_act: 450.0,
            dw: [30.0, 5.0],
            t_dog: 0.0,
        };
        let tr = fork_transition(&sp, &fp, &gears, &ForkMode::NEUTRAL, &u);
        assert_eq!(tr.mode.signed_phase(), 1);
        assert_eq!(tr.reset, Some(ForkReset { x: sp.s1, v: 0.0 }));
        assert!((tr.impact_energy - 0.5 * 0.6 * 0.16).abs() < 1e-12);
        let u2 = ForkSyncInputs {
            x: sp.s1,
            v: 0.0,
            ..u
        };
        let again = fork_transition(&sp, &fp, &gears, &tr.mode, &u2);
        assert!(!again.changed && again.reset.is_none());
        // held: switching functions positive, reaction cancels the force, cone torque on 2nd
        let g = fork_switching(&sp, &fp, &gears, &tr.mode, &u2);
        assert!(g.iter().all(|v| *v > 0.0), "{g:?}");
        let r = fork_reaction(&sp, &fp, &gears, &tr.mode, &u2);
        assert!(r.held && r.f_syn == r.f_free && r.cone_gear == Some(Gear::Second));
        assert!((r.f_ax - (450.0 + detent_force(&fp, sp.s4, sp.s1))).abs() < 1e-9);
        let st = ForkState {
            x: sp.s1,
            v: 0.0,
            f_lag: 450.0,
        };
        assert_eq!(
            fork_derivatives(&fp, &st, 450.0, &r),
            ForkDerivatives::default()
        );
        // a late call far past s1 (missed event) still ends in a consistent mode
        let late = ForkSyncInputs {
            x: 7.9e-3,
            v: 1.0,
            dw: [0.1, 0.0],
            ..u
        };
        let tr = fork_transition(&sp, &fp, &gears, &ForkMode::NEUTRAL, &late);
        assert_eq!(tr.mode.signed_phase(), 4);
        assert_eq!(tr.dog_lock, Some(Gear::Second));
        assert_eq!(tr.visited, 0b1_1111);
        // minus side
        let minus = ForkSyncInputs {
            x: -3.0001e-3,
            v: -0.4,
            f_act: -450.0,
            dw: [30.0, 5.0],
            t_dog: 0.0,
        };
        let tr = fork_transition(&sp, &fp, &gears, &ForkMode::NEUTRAL, &minus);
        assert_eq!(tr.mode.signed_phase(), -1);
        assert_eq!(tr.reset, Some(ForkReset { x: -sp.s1, v: 0.0 }));
        let held = ForkSyncInputs {
            x: -sp.s1,
            v: 0.0,
            ..minus
        };
        let r = fork_reaction(&sp, &fp, &gears, &tr.mode, &held);
        assert!(r.cone_gear == Some(Gear::Fourth) && r.f_ax > 400.0 && r.t_syn > 0.0);
        assert!(r.f_syn < 0.0);
    }

    #[test]
    fn check_25_tie_up_detection() {
        let table = GearTable::default();
        let engaged = |side| ForkMode {
            side,
            phase: Phase::Engaged,
            ..ForkMode::NEUTRAL
        };
        let n = ForkMode::NEUTRAL;
        let e = engaged_gears(&table, &[engaged(Side::Plus), n, engaged(Side::Plus), n]);
        assert_eq!(
            e.per_fork,
            [Some(Gear::First), None, Some(Gear::Fifth), None]
        );
        assert_eq!(e.tie_up, [true, false]);
        let e = engaged_gears(&table, &[engaged(Side::Minus), engaged(Side::Plus), n, n]);
        assert_eq!(e.per_shaft, [Some(Gear::Third), Some(Gear::Second)]);
        assert_eq!(e.tie_up, [false, false]);
        let e = engaged_gears(&table, &[n, n, n, engaged(Side::Minus)]);
        assert_eq!(e.per_shaft, [Some(Gear::Reverse), None]);
        let e = engaged_gears(&table, &[n, engaged(Side::Minus), n, engaged(Side::Plus)]);
        assert_eq!(e.tie_up, [false, true]);
        // the neutral-only side of SF5N never locks a gear
        let e = engaged_gears(&table, &[n, n, engaged(Side::Minus), n]);
        assert_eq!(e, EngagedGears::default());
    }

    #[test]
    fn extreme_finite_inputs_give_finite_results() {
        let sp = SyncParams::default();
        let fp = ForkParams::default();
        let table = GearTable::default();
        let vals = [0.0, 3e-3, -6e-3, 1e300, -1e300, f64::MAX, -f64::MAX];
        let phases = [
            Phase::Neutral,
            Phase::Synchronising,
            Phase::Indexing,
            Phase::FreeFlight,
            Phase::DogContact,
            Phase::DogClash,
            Phase::Engaged,
            Phase::EngagedStuck,
        ];
        for fork in Fork::ALL {
            let gears = table.fork_gears(fork);
            for &a in &vals {
                for &b in &vals {
                    for ph in phases {
                        for side in [Side::Plus, Side::Minus] {
                            for end_stop in [false, true] {
                                let mode = ForkMode {
                                    side,
                                    phase: ph,
                                    end_stop,
                                    clash: false,
                                };
                                let u = ForkSyncInputs {
                                    x: a,
                                    v: b,
                                    f_act: -b,
                                    dw: [b, a],
                                    t_dog: a,
                                };
                                let r = fork_reaction(&sp, &fp, &gears, &mode, &u);
                                let st = ForkState {
                                    x: a,
                                    v: b,
                                    f_lag: a,
                                };
                                let d = fork_derivatives(&fp, &st, b, &r);
                                assert!(
                                    [
                                        r.f_free, r.f_syn, r.f_stop, r.f_ax, r.t_syn, d.dx, d.dv,
                                        d.df_lag
                                    ]
                                    .iter()
                                    .all(|v| v.is_finite()),
                                    "{fork:?} {mode:?} {u:?} {r:?}"
                                );
                                let g = fork_switching(&sp, &fp, &gears, &mode, &u);
                                assert!(g.iter().all(|v| v.is_finite()));
                                let tr = fork_transition(&sp, &fp, &gears, &mode, &u);
                                assert!(tr.impact_energy.is_finite());
                                if let Some(rs) = tr.reset {
                                    assert!(rs.x.is_finite() && rs.v.is_finite());
                                }
                            }
                        }
                    }
                    assert!(force_lag_rate(&fp, a, b).is_finite());
                    let v = ValveCommands {
                        n88: true,
                        n89: false,
                        n90: true,
                        n91: true,
                        n92: a > 0.0,
                    };
                    assert!(valve_force_commands(&fp, &ValveRouting::default(), &v, a)
                        .iter()
                        .all(|f| f.is_finite()));
                }
            }
        }
    }
}

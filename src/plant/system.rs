//! The plant's ODE system: state layout, latched discrete modes, the right-hand side,
//! the switching functions and the outputs — composed from the component modules.
//!
//! Bodies (plant-model §4.3, §5.2): engine + clutch drum (ω_e), input shafts (ω_1, ω_2),
//! differential carrier (ω_d) — coupled by the lock constraints of [`constraints`]
//! (stuck clutches, engaged dogs, the engine's no-reverse hold) — then the half-shaft
//! twist θ_hs, driven wheels (ω_w) and vehicle body (v, κ, x). Engine states of §3; the
//! two wet clutches of §4.6 (piston travel, surface and pack temperatures); the sump
//! temperature of §4.6; the energy integrals of §9.2 as quadrature states.
//!
//! Hydraulics (§6) at two fidelity levels, both driven by the same valve currents and
//! on/off valve states: `hyd_level = 1` / `syn_level = 1` the physical circuit of
//! [`hydraulics`] (line node and regulator spool, N217, N215/N216 with the clutch chambers,
//! N92 and the multiplexer, N88–N91 with their dead time, the actuator chambers on the
//! forks); level 0 the reduced clutch actuation of §6.2 (pressure state with its rate,
//! fill phase), the quasi-static line pressure with the behavioural N217 pilot and the
//! lagged fork force of §6.3. The states of the level not in use stay frozen
//! ([`frozen_free`]); the N218 cooling flow is common.
//!
//! Karnopp elements (§4.5) with latched modes: both clutches and the engine's no-reverse
//! limit through the constraint solver's selection, the front brake on ω_w and the rear
//! brake on v (in the rigid vehicle both brakes act as one hold on the lumped carrier).
//! Modes only change at located events, so the right-hand side is smooth inside every
//! integrator step. Gear engagement is a discrete state per fork (synchronizer phases and
//! dog locks, [`fork`]).

// Per-clutch and per-shaft quantities are parallel arrays indexed by c = 0, 1.
#![allow(clippy::needless_range_loop)]

use super::asperity::AsperityTables;
use super::clutch::{
    self, ClutchDerivatives, ClutchInputs, ClutchLevel, ClutchOutputs, ClutchState, PistonStop,
    TorqueSource,
};
use super::clutch_actuator_reduced::{self as actuator, ReducedInputs, ReducedPhase, ReducedState};
use super::constraints::{self, Row, RowSet, NB};
use super::engine::{self, EngineDerivatives, EngineInputs, EngineOutputs, EngineState};
use super::fluid;
use super::fork::{self, EngagedGears, ForkMode, ForkState, ForkSyncInputs, ValveCommands};
use super::gears::{Fork, Gear};
use super::hydraulics::{
    self, ClutchValveInputs, ClutchValveState, LineInputs, LineState, SynHydInputs, SynHydState,
};
use super::karnopp::{self, Mode};
use super::line_pressure::{self, LinePressureInputs, LinePressureSolution, PilotState};
use super::params::PlantParams;
use super::plant_support;
use super::synchronizer;
use super::vehicle;
use crate::solver::{OdeSystem, Sparsity};
use std::cell::RefCell;

mod sparsity;

/// Indices into the continuous state vector.
pub mod sx {
    pub const THROTTLE: usize = 0;
    pub const P_MAN: usize = 1;
    pub const FUEL_FILM: usize = 2;
    pub const T_IG_LAG: usize = 3;
    pub const W_E: usize = 4;
    pub const W_D: usize = 5;
    pub const THETA_HS: usize = 6;
    pub const W_W: usize = 7;
    pub const V: usize = 8;
    pub const KAPPA: usize = 9;
    pub const X_V: usize = 10;
    /// Vehicle acceleration seen by the load transfer (first-order lag, breaks the
    /// algebraic loop of §5.2 independently of the communication step).
    pub const A_X_LAG: usize = 11;
    pub const T_OIL: usize = 12;
    pub const I_N217: usize = 13;
    pub const P_PIL: usize = 14;
    pub const DP_PIL: usize = 15;
    pub const E_FUEL: usize = 16;
    pub const E_ENG_OUT: usize = 17;
    pub const E_PUMP: usize = 18;
    pub const E_MESH_SPIN: usize = 19;
    pub const E_HS_DAMP: usize = 20;
    pub const E_TYRE_SLIP: usize = 21;
    pub const E_BRAKE: usize = 22;
    pub const E_AERO: usize = 23;
    pub const E_ROLL: usize = 24;
    pub const E_GRADE: usize = 25;
    /// Input shaft speeds ω_1, ω_2.
    pub const W_S: [usize; 2] = [26, 27];
    /// Per clutch c: piston travel, surface and pack temperature, apply pressure and its rate.
    pub const XP: [usize; 2] = [28, 33];
    pub const TS: [usize; 2] = [29, 34];
    pub const TPK: [usize; 2] = [30, 35];
    pub const PC: [usize; 2] = [31, 36];
    pub const VC: [usize; 2] = [32, 37];
    pub const Q_COOL: usize = 38;
    pub const E_CLUTCH: [usize; 2] = [39, 40];
    pub const E_SYNC: usize = 41;
    /// Per shift fork (SF13, SF24, SF5N, SF6R): position, velocity, lagged actuator force.
    pub const X_F: [usize; 4] = [42, 43, 44, 45];
    pub const V_F: [usize; 4] = [46, 47, 48, 49];
    pub const F_F: [usize; 4] = [50, 51, 52, 53];
    // ---- physical hydraulics (hyd_level = 1; frozen at hyd_level = 0) ----
    /// Line pressure, regulator spool position and velocity.
    pub const P_L: usize = 54;
    pub const X_R: usize = 55;
    pub const V_R: usize = 56;
    /// Physical N217 spool position and velocity (n217_model = 1).
    pub const X_217: usize = 57;
    pub const V_217: usize = 58;
    /// Per clutch valve N215/N216: solenoid current, spool position and velocity (the
    /// chamber pressure is `PC`).
    pub const I_V: [usize; 2] = [59, 60];
    pub const X_S: [usize; 2] = [61, 62];
    pub const V_S: [usize; 2] = [63, 64];
    // ---- physical gear actuation (syn_level = 1; frozen at syn_level = 0) ----
    /// N92 pilot pressure, multiplexer spool position and velocity.
    pub const P_92: usize = 65;
    pub const X_M: usize = 66;
    pub const V_M: usize = 67;
    /// Openings of N88, N89, N90, N91, N92.
    pub const Y: [usize; 5] = [68, 69, 70, 71, 72];
    /// Actuator chamber pressures per fork.
    pub const P_A: [usize; 4] = [73, 74, 75, 76];
    pub const P_B: [usize; 4] = [77, 78, 79, 80];
    /// Volumes pumped, dumped, drawn by consumers, leaked (quadratures, hyd_level = 1).
    pub const V_PUMP: usize = 81;
    pub const V_DUMP: usize = 82;
    pub const V_CONS: usize = 83;
    pub const V_LEAK: usize = 84;
    pub const N: usize = 85;
}

/// Absolute tolerances per state class (plant-model §8).
pub fn absolute_tolerances(p: &PlantParams) -> Vec<f64> {
    let mut atol = vec![0.0; sx::N];
    atol[sx::THROTTLE] = 1e-6;
    atol[sx::P_MAN] = 10.0;
    atol[sx::FUEL_FILM] = 1e-9;
    // the lagged torque [N·m], or the Crossley–Cook engine's air charge [g]
    atol[sx::T_IG_LAG] = match p.engine.model {
        engine::EngineModel::MeanValue => 1e-3,
        engine::EngineModel::CrossleyCook => 1e-6,
    };
    atol[sx::W_E] = 1e-4;
    atol[sx::W_D] = 1e-4;
    atol[sx::THETA_HS] = 1e-7;
    atol[sx::W_W] = 1e-4;
    atol[sx::V] = 1e-5;
    atol[sx::KAPPA] = 1e-7;
    atol[sx::X_V] = 1e-3;
    atol[sx::A_X_LAG] = 1e-4;
    atol[sx::T_OIL] = 1e-3;
    atol[sx::I_N217] = 1e-5;
    atol[sx::P_PIL] = 10.0;
    atol[sx::DP_PIL] = 1e4;
    atol[sx::E_FUEL..=sx::E_GRADE].fill(1e-2);
    for c in 0..2 {
        atol[sx::W_S[c]] = 1e-4;
        atol[sx::XP[c]] = 1e-9;
        atol[sx::TS[c]] = 1e-3;
        atol[sx::TPK[c]] = 1e-3;
        atol[sx::PC[c]] = 10.0;
        atol[sx::VC[c]] = 1e4;
        atol[sx::E_CLUTCH[c]] = 1e-2;
    }
    for k in 0..4 {
        atol[sx::X_F[k]] = 1e-8;
        atol[sx::V_F[k]] = 1e-6;
        atol[sx::F_F[k]] = 1e-3;
    }
    atol[sx::Q_COOL] = 1e-8;
    atol[sx::E_SYNC] = 1e-2;
    for k in [sx::P_L, sx::P_92] {
        atol[k] = 10.0;
    }
    for k in [sx::X_R, sx::X_217, sx::X_M] {
        atol[k] = 1e-9;
    }
    for k in [sx::V_R, sx::V_217, sx::V_M] {
        atol[k] = 1e-5;
    }
    for c in 0..2 {
        atol[sx::I_V[c]] = 1e-5;
        atol[sx::X_S[c]] = 1e-9;
        atol[sx::V_S[c]] = 1e-5;
    }
    for k in sx::Y {
        atol[k] = 1e-5;
    }
    for f in 0..4 {
        atol[sx::P_A[f]] = 10.0;
        atol[sx::P_B[f]] = 10.0;
    }
    for k in [sx::V_PUMP, sx::V_DUMP, sx::V_CONS, sx::V_LEAK] {
        atol[k] = 1e-9;
    }
    atol
}

/// Karnopp band of the engine's no-reverse limit [rad/s].
pub const ENGINE_STOP_BAND: f64 = 0.1;
/// Time constant of the load-transfer acceleration lag [s].
pub const TAU_AX: f64 = 0.02;
/// Inertia that stands for a prescribed speed (test harness) [kg·m²].
const PRESCRIBED_INERTIA: f64 = 1e12;

/// Inputs held constant over a communication step (zero-order hold).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantInputs {
    pub throttle_cmd: f64,
    pub spark_adv_deg: f64,
    pub lambda_cmd: f64,
    pub fuel_cmd: f64,
    pub fuel_cut: bool,
    pub i_n217: f64,
    /// Clutch valve currents N215, N216 and pressure commands of K1, K2.
    pub i_clutch: [f64; 2],
    pub p_clutch_cmd: [f64; 2],
    pub safety_open: [bool; 2],
    pub i_n218: f64,
    pub grade: f64,
    pub brake_torque_cmd: f64,
    pub mu_scale: f64,
    pub wind_speed: f64,
    pub p_amb: f64,
    pub t_amb: f64,
    pub t_coolant: f64,
    pub tst_w_e: f64,
    pub tst_w_s: [f64; 2],
    /// Clutch torques at the previous communication point (mesh losses, §4.3).
    pub t_clutch_prev: [f64; 2],
    /// Gear-actuator valves N88–N92 and the direct fork force commands.
    pub valves: ValveCommands,
    pub fork_force_cmd: [f64; 4],
    /// Test harness: extra consumer flow on the line node (hyd_level = 1) [m³/s].
    pub q_test: f64,
}

/// Pressure command of clutch `c` from the inputs (plant-model §6.2 reduced option).
pub(crate) fn clutch_command(p: &PlantParams, u: &PlantInputs, c: usize) -> f64 {
    if !u.safety_open[c] {
        0.0
    } else if p.valves.pressure_commands {
        u.p_clutch_cmd[c]
    } else {
        p.valves.pressure_for_current(u.i_clutch[c])
    }
}

/// Latched state of one clutch's Karnopp element.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ClutchMode {
    pub stuck: bool,
    /// Torque sign of a clutch that broke away inside its band (−1, 0, +1).
    pub break_sign: i8,
}

/// Discrete modes, latched between events.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Modes {
    /// Combustion on (cleared at stall, never set again: no starter).
    pub running: bool,
    pub engine_stop: Mode,
    pub front_brake: Mode,
    pub rear_brake: Mode,
    pub clutch: [ClutchMode; 2],
    pub actuator: [ReducedPhase; 2],
    /// Synchronizer phase machine and end-stop state of each fork (Fork::index order).
    pub forks: [ForkMode; 4],
    /// The on/off valve commands N88, N89, N90, N91, N92 after their dead time
    /// (syn_level = 1; latched by `do_step` at the delayed switching times).
    pub onoff: [bool; 5],
}

impl Modes {
    pub const INITIAL: Modes = Modes {
        running: true,
        engine_stop: Mode::Slip,
        front_brake: Mode::Slip,
        rear_brake: Mode::Slip,
        clutch: [ClutchMode {
            stuck: false,
            break_sign: 0,
        }; 2],
        actuator: [ReducedPhase::Fill; 2],
        forks: [ForkMode::NEUTRAL; 4],
        onoff: [false; 5],
    };

    /// The dogs locked by the forks (a gear per fork; two on one shaft is a tie-up).
    pub fn engaged(&self, gears: &super::gears::GearTable) -> EngagedGears {
        fork::engaged_gears(gears, &self.forks)
    }
}

/// Everything computed at one evaluation (derivatives and outputs).
#[derive(Debug, Clone, Copy, Default)]
pub struct Eval {
    pub eng: EngineOutputs,
    pub spark_used: f64,
    pub w_e: f64,
    pub dw_e: f64,
    pub dw_s: [f64; 2],
    pub t_e: f64,
    pub t_pump: f64,
    pub p_line: f64,
    pub q_pump: f64,
    pub q_dump: f64,
    pub q_cool: f64,
    pub p_c: [f64; 2],
    pub q_leak: f64,
    pub q_consumers: f64,
    pub x_reg: f64,
    /// Multiplexer routing weight and the actuator force on each fork.
    pub xi: f64,
    pub x_mux: f64,
    pub act_force: [f64; 4],
    /// Clutch valve solenoid currents (the clamped commands with hyd_level = 0).
    pub i_valve: [f64; 2],
    pub clutch: [ClutchOutputs; 2],
    pub t_clutch: [f64; 2],
    pub clutch_power: [f64; 2],
    pub dw_d: f64,
    pub dw_w: f64,
    pub dv: f64,
    pub t_hs: f64,
    pub t_out: f64,
    pub t_spin_d: f64,
    pub f_x: f64,
    pub f_z_front: f64,
    pub f_aero: f64,
    pub f_roll: f64,
    pub f_grade: f64,
    pub t_brake_front: f64,
    pub f_brake_rear: f64,
    pub wheel_t_other: f64,
    pub body_f_other: f64,
    pub front_capacity: f64,
    pub rear_capacity: f64,
    /// Reactions of the rows in force (for the break-away switching functions).
    pub lambda_clutch: [f64; 2],
    pub lambda_engine: f64,
    pub lambda_brake: f64,
    /// Static limit of the engine's no-reverse hold.
    pub eng_t_static: f64,
    /// Actuator phase switching functions.
    pub actuator_switching: [f64; 2],
    /// Synchronizer slip and idler torque of gears 1..6, R (Gear::index order).
    pub syn_dw: [f64; 7],
    pub syn_t: [f64; 7],
    /// Fork switching functions and the inputs they were computed from.
    /// The inputs of the fork reactions (their switching functions follow from these).
    pub fork_inputs: [ForkSyncInputs; 4],
    pub engaged: EngagedGears,
}

/// The plant ODE for one communication step: parameters, held inputs, latched modes.
pub struct PlantSystem<'a> {
    pub p: &'a PlantParams,
    pub u: &'a PlantInputs,
    pub tables: &'a AsperityTables,
    pub modes: Modes,
    /// Chattering guard per clutch (set by `do_step` for the rest of a communication step
    /// when the clutch's Karnopp band events repeat without progress): the clutch is held
    /// slipping and its band and break-away events are masked.
    pub chatter_guard: [bool; 2],
    memo: Memo,
    /// The last two engine evaluations by the bits of their state inputs (the Jacobian's
    /// probes of the states it does not read reuse the one at the unperturbed state; the
    /// held inputs `u` are the system's).
    engine_memo: RefCell<Recent<7, (EngineDerivatives, EngineOutputs)>>,
    /// The same for the line pressure and the clutches, which read no input: kept across
    /// communication steps by the caller (see [`StateMemos`]).
    state_memos: StateMemos,
}

/// The sub-memos of the results that depend on states and parameters only, not on the
/// held inputs: the last two quasi-static line-pressure solutions (hyd_level = 0) by the
/// bits of (ω_e, p_pil, ρ) and the last two evaluations of each clutch by the bits of its
/// inputs. A communication step's first evaluation is at the previous step's end state, so
/// a `do_step` that hands them on (`PlantSystem::with_state_memos`) finds these there. Valid
/// for one parameter set: drop them when a parameter changes.
pub struct StateMemos {
    line: RefCell<Recent<3, LinePressureSolution>>,
    clutch: [RefCell<Recent<8, (ClutchDerivatives, ClutchOutputs)>>; 2],
}

impl Default for StateMemos {
    fn default() -> Self {
        StateMemos {
            line: RefCell::new(Recent::EMPTY),
            clutch: [RefCell::new(Recent::EMPTY), RefCell::new(Recent::EMPTY)],
        }
    }
}

/// The last two results of a pure function by the bits of its `K` inputs (the least
/// recently used one is replaced): a result looked up here is the same bits as a fresh one.
#[derive(Clone, Copy)]
struct Recent<const K: usize, V> {
    slots: [Option<([u64; K], V)>; 2],
    /// The slot used last.
    last: usize,
}

impl<const K: usize, V: Copy> Recent<K, V> {
    const EMPTY: Self = Recent {
        slots: [None, None],
        last: 0,
    };

    fn get_or(&mut self, key: [u64; K], f: impl FnOnce() -> V) -> V {
        for k in [self.last, 1 - self.last] {
            // by reference: a miss copies nothing out of the slot
            if let Some((kk, v)) = &self.slots[k] {
                if *kk == key {
                    self.last = k;
                    return *v;
                }
            }
        }
        self.last = 1 - self.last;
        // the result written into its slot (no temporary to copy from)
        self.slots[self.last].insert((key, f())).1
    }
}

/// One full evaluation: the state's bits and the modes it was made for, and its results.
#[derive(Clone, Copy)]
struct MemoEntry {
    x: [f64; sx::N],
    modes: Modes,
    eval: Eval,
    base: MechanicsBase,
    dx: [f64; sx::N],
}

/// The last two full evaluations of a [`PlantSystem`]. The evaluation is a pure function
/// of the state and the modes for the system's fixed parameters and inputs, so an
/// evaluation at the same state bits and modes (the switching functions at a step's end
/// and the right-hand side that starts the next step, the transitions' evaluations at an
/// unchanged state, the outputs at the communication point) is taken from here: the
/// results are the same bits, computed once.
#[derive(Clone, Copy)]
struct Memo {
    entries: [Option<MemoEntry>; 2],
    /// The entry the next miss overwrites.
    next: usize,
}

impl Memo {
    const EMPTY: Memo = Memo {
        entries: [None, None],
        next: 0,
    };

    fn find(&self, x: &[f64], modes: &Modes) -> Option<&MemoEntry> {
        self.entries.iter().flatten().find(|m| {
            m.modes == *modes && m.x.iter().zip(x).all(|(a, b)| a.to_bits() == b.to_bits())
        })
    }
}

/// Index of clutch `c`'s Karnopp band switching function (its break-away one follows).
#[must_use]
pub fn clutch_band_event(c: usize) -> usize {
    8 + 5 * c
}

/// Whether state `j` is in use at the fidelity levels of `p` (the others stay frozen).
pub fn frozen_free(p: &PlantParams, j: usize) -> bool {
    let full_line = (sx::P_L..=sx::V_S[1]).contains(&j);
    let full_syn = (sx::P_92..=sx::P_B[3]).contains(&j);
    if full_line {
        return p.hyd_full && (p.hyd.n217_physical || !(sx::X_217..=sx::V_217).contains(&j));
    }
    if full_syn {
        return p.syn_full;
    }
    if sx::VC.contains(&j) {
        return !p.hyd_full;
    }
    if j == sx::DP_PIL {
        return !(p.hyd_full && p.hyd.n217_physical);
    }
    if sx::F_F.contains(&j) {
        return !p.syn_full;
    }
    true
}

/// Number of switching functions.
pub const N_EVENTS: usize = 18 + 4 * fork::N_FORK_SWITCHING;

/// Positions of the rows in a [`RowSet`]: clutch 1, clutch 2, engine hold, rigid brake
/// hold (`slot`), and the dog of each fork (`dog`).
struct RowSlots {
    slot: [Option<usize>; 4],
    dog: [Option<usize>; 4],
}

/// The inputs of the constraint solve before the Karnopp elements are resolved.
#[derive(Clone, Copy)]
struct MechanicsBase {
    m: [f64; NB],
    f: [f64; NB],
    u: [f64; NB],
    /// Kinetic torque of each clutch if it slips (T_v + T_a, or the capacity with the
    /// break-away sign inside the band).
    t_kinetic: [f64; 2],
    cap: [f64; 2],
    /// Rigid vehicle: brake capacity on the lumped carrier.
    brake_cap: f64,
}

impl<'a> PlantSystem<'a> {
    /// The system for parameters `p`, inputs `u` held over a communication step, the
    /// asperity tables and the latched modes (no chattering guard).
    #[must_use]
    pub fn new(
        p: &'a PlantParams,
        u: &'a PlantInputs,
        tables: &'a AsperityTables,
        modes: Modes,
    ) -> Self {
        Self::with_state_memos(p, u, tables, modes, StateMemos::default())
    }

    /// [`PlantSystem::new`] with the state-only sub-memos of an earlier system for the same
    /// parameters (their results are the same bits as fresh ones).
    #[must_use]
    pub fn with_state_memos(
        p: &'a PlantParams,
        u: &'a PlantInputs,
        tables: &'a AsperityTables,
        modes: Modes,
        state_memos: StateMemos,
    ) -> Self {
        PlantSystem {
            p,
            u,
            tables,
            modes,
            chatter_guard: [false; 2],
            memo: Memo::EMPTY,
            engine_memo: RefCell::new(Recent::EMPTY),
            state_memos,
        }
    }

    /// The state-only sub-memos, for the next communication step's system.
    #[must_use]
    pub fn into_state_memos(self) -> StateMemos {
        self.state_memos
    }

    /// [`engine::evaluate`] with the held inputs, through `engine_memo`.
    fn engine_cached(
        &self,
        st: &EngineState,
        spark: f64,
        running: bool,
        w_e: f64,
    ) -> (EngineDerivatives, EngineOutputs) {
        let key = [
            st.throttle_angle.to_bits(),
            st.p_man.to_bits(),
            st.m_fuel_film.to_bits(),
            st.t_ig_lag.to_bits(),
            spark.to_bits(),
            w_e.to_bits(),
            u64::from(running),
        ];
        let u = self.u;
        self.engine_memo.borrow_mut().get_or(key, || {
            engine::evaluate(
                &self.p.engine,
                st,
                &EngineInputs {
                    throttle_cmd: u.throttle_cmd,
                    spark_adv_deg: spark,
                    lambda_cmd: u.lambda_cmd,
                    fuel_cmd: u.fuel_cmd,
                    fuel_mode: self.p.fuel_mode,
                    fuel_cut: u.fuel_cut,
                    running,
                    w_e,
                    p_amb: u.p_amb,
                    t_amb: u.t_amb,
                },
            )
        })
    }

    /// [`clutch::evaluate_level`] of clutch `c` through its state memo (its one caller
    /// always asks for the kinetic torque with the automatic piston stop).
    fn clutch_cached(
        &self,
        c: usize,
        cs: &ClutchState,
        cin: &ClutchInputs,
    ) -> (ClutchDerivatives, ClutchOutputs) {
        let key = [
            cs.x_p.to_bits(),
            cs.t_s.to_bits(),
            cs.t_pk.to_bits(),
            cin.p_c.to_bits(),
            cin.w_e.to_bits(),
            cin.w_s.to_bits(),
            cin.t_oil.to_bits(),
            cin.q_cool.to_bits(),
        ];
        let p = self.p;
        self.state_memos.clutch[c].borrow_mut().get_or(key, || {
            clutch::evaluate_level(self.level(), &p.clutches[c], self.tables, &p.fluid, cs, cin)
        })
    }

    /// [`line_pressure::solve_line_pressure`] without consumers, through its state memo.
    fn reduced_line_pressure(&self, w_e: f64, p_pil: f64, rho: f64) -> LinePressureSolution {
        let key = [w_e.to_bits(), p_pil.to_bits(), rho.to_bits()];
        self.state_memos.line.borrow_mut().get_or(key, || {
            line_pressure::solve_line_pressure(
                &self.p.line,
                &LinePressureInputs {
                    w_e,
                    p_pil,
                    consumer_flow: 0.0,
                    rho,
                },
            )
        })
    }

    fn level(&self) -> ClutchLevel {
        self.p.clutch_level
    }

    /// Engine (drum) speed at state `x`; the prescribed one in the test mode.
    fn engine_speed(&self, x: &[f64]) -> f64 {
        if self.p.prescribe_speeds {
            self.u.tst_w_e
        } else {
            x[sx::W_E]
        }
    }

    /// Inputs of clutch `c`'s reduced actuation at drum speed `w_e`, line pressure `p_l`, oil
    /// temperature `t_oil` and oil density `rho` (for the centrifugal apply force).
    fn reduced_inputs(&self, c: usize, w_e: f64, p_l: f64, t_oil: f64, rho: f64) -> ReducedInputs {
        ReducedInputs {
            p_cmd: clutch_command(self.p, self.u, c),
            p_l,
            t_oil,
            f_cf: clutch::centrifugal_force(&self.p.clutches[c], w_e, rho),
        }
    }

    /// Evaluates the whole plant at state `x`; writes the derivatives into `dx`.
    pub fn evaluate(&self, x: &[f64], dx: &mut [f64]) -> Eval {
        let (e, _) = self.evaluate_with(x, dx, self.modes);
        e
    }

    /// [`PlantSystem::evaluate`] through the memo of the last evaluations (same results).
    pub fn evaluate_cached(&mut self, x: &[f64], dx: &mut [f64]) -> Eval {
        let (e, _) = self.evaluate_memo(x, dx, self.modes);
        e
    }

    /// `evaluate_with` unless the memo holds the evaluation at these state bits and modes.
    fn evaluate_memo(&mut self, x: &[f64], dx: &mut [f64], modes: Modes) -> (Eval, MechanicsBase) {
        if let Some(m) = self.memo.find(x, &modes) {
            dx[..sx::N].copy_from_slice(&m.dx);
            return (m.eval, m.base);
        }
        let (eval, base) = self.evaluate_with(x, dx, modes);
        let mut entry = MemoEntry {
            x: [0.0; sx::N],
            modes,
            eval,
            base,
            dx: [0.0; sx::N],
        };
        entry.x.copy_from_slice(&x[..sx::N]);
        entry.dx.copy_from_slice(&dx[..sx::N]);
        let k = self.memo.next;
        self.memo.entries[k] = Some(entry);
        self.memo.next = 1 - k;
        (eval, base)
    }

    fn clutch_rows(&self, modes: &Modes, base: &MechanicsBase, rows: &mut RowSet) -> RowSlots {
        // slots: clutch 1, clutch 2, engine hold, rigid brake hold; dogs per fork
        let mut slot = [None; 4];
        let mut dog = [None; 4];
        for c in 0..2 {
            if modes.clutch[c].stuck {
                slot[c] = rows.push(Row::clutch(constraints::S1 + c, base.cap[c]));
            }
        }
        for (k, g) in modes
            .engaged(&self.p.gearbox.gears)
            .per_fork
            .iter()
            .enumerate()
        {
            if let Some(g) = g {
                dog[k] = rows.push(Row::dog(
                    constraints::S1 + g.layout().input_shaft.index(),
                    self.p.gearbox.gears.overall_ratio(*g),
                ));
            }
        }
        if modes.engine_stop == Mode::Stuck {
            slot[2] = rows.push(Row::ratchet(constraints::E, 0.0));
        }
        if self.p.rigid_vehicle && modes.front_brake == Mode::Stuck {
            let mut g = [0.0; NB];
            g[constraints::D] = 1.0;
            slot[3] = rows.push(Row {
                g,
                limit: constraints::Limit::Symmetric(base.brake_cap),
            });
        }
        RowSlots { slot, dog }
    }

    /// The full evaluation for given modes; also returns the mechanics base for the
    /// Karnopp selection.
    fn evaluate_with(&self, x: &[f64], dx: &mut [f64], modes: Modes) -> (Eval, MechanicsBase) {
        let p = self.p;
        let u = self.u;
        let mut e = Eval::default();
        // states of a fidelity level not in use stay frozen
        dx[..sx::N].fill(0.0);

        // ---- engine (§3) ----
        let w_e = self.engine_speed(x);
        let eng_state = EngineState {
            throttle_angle: x[sx::THROTTLE],
            p_man: x[sx::P_MAN],
            m_fuel_film: x[sx::FUEL_FILM],
            t_ig_lag: x[sx::T_IG_LAG],
        };
        let spark = if p.spark_from_mbt {
            engine::sigma_mbt_deg(&p.engine, w_e, x[sx::P_MAN], u.p_amb) - p.spark_reserve_deg
        } else {
            u.spark_adv_deg
        };
        let (ed, eo) = self.engine_cached(&eng_state, spark, modes.running, w_e);
        dx[sx::THROTTLE] = ed.d_throttle_angle;
        dx[sx::P_MAN] = ed.d_p_man;
        dx[sx::FUEL_FILM] = ed.d_m_fuel_film;
        dx[sx::T_IG_LAG] = ed.d_t_ig_lag;

        // ---- pump, line pressure, N217 pilot, N218 cooling (§6.1) ----
        // Reduced (hyd_level = 0): quasi-static regulator, the clutch fill flows neglected in
        // the line balance. Physical (hyd_level = 1): the line node and the regulator spool
        // are states; their rates follow below, once the consumer flows are known.
        let t_oil = x[sx::T_OIL];
        let rho = fluid::density(&p.fluid, t_oil);
        let (p_line, q_pump, q_dump, t_pump, x_reg) = if p.hyd_full {
            let p_l = x[sx::P_L];
            (
                p_l,
                line_pressure::pump_flow(&p.line.pump, w_e, p_l),
                line_pressure::dump_flow(&p.line.regulator, x[sx::X_R], p_l, rho),
                line_pressure::pump_torque(&p.line.pump, w_e, p_l),
                x[sx::X_R],
            )
        } else {
            let line = self.reduced_line_pressure(w_e, x[sx::P_PIL], rho);
            let pd = line_pressure::pilot_derivatives(
                &p.line.pilot,
                &PilotState {
                    current: x[sx::I_N217],
                    p_pil: x[sx::P_PIL],
                    dp_pil: x[sx::DP_PIL],
                },
                u.i_n217,
                line.p_line,
            );
            dx[sx::I_N217] = pd.d_current;
            dx[sx::P_PIL] = pd.d_p_pil;
            dx[sx::DP_PIL] = pd.dd_p_pil;
            (
                line.p_line,
                line.q_pump,
                line.q_dump,
                line.pump_torque,
                line.x_r,
            )
        };
        let q_cool = x[sx::Q_COOL].max(0.0);
        let q_cool_cmd = p.valves.cooling_flow_command(u.i_n218);
        dx[sx::Q_COOL] = (q_cool_cmd.min(q_dump.max(0.0)) - x[sx::Q_COOL]) / p.valves.tau_cool;
        let mut q_consumers = u.q_test;

        // ---- clutch actuation and clutches (§6.2, §4.6) ----
        let w_s = [
            if p.prescribe_speeds {
                u.tst_w_s[0]
            } else {
                x[sx::W_S[0]]
            },
            if p.prescribe_speeds {
                u.tst_w_s[1]
            } else {
                x[sx::W_S[1]]
            },
        ];
        let mut clutch_out = [ClutchOutputs::default(); 2];
        let mut t_kinetic = [0.0; 2];
        let mut cap = [0.0; 2];
        for c in 0..2 {
            let cp = &p.clutches[c];
            // the reduced clutch actuation (hyd_level = 0); the physical valve follows below
            let reduced = (!p.hyd_full).then(|| {
                let act_in = self.reduced_inputs(c, w_e, p_line, t_oil, rho);
                let act_state = ReducedState {
                    p_c: x[sx::PC[c]],
                    v_c: x[sx::VC[c]],
                    phase: modes.actuator[c],
                };
                actuator::evaluate(
                    &p.valves.actuator,
                    cp,
                    &p.fluid,
                    self.level(),
                    x[sx::XP[c]],
                    &act_state,
                    &act_in,
                )
            });
            let cs = ClutchState {
                x_p: x[sx::XP[c]],
                t_s: x[sx::TS[c]],
                t_pk: x[sx::TPK[c]],
            };
            let p_c = reduced.map_or(x[sx::PC[c]], |(_, ao)| ao.p_c);
            let cin = ClutchInputs {
                p_c,
                w_e,
                w_s: w_s[c],
                t_oil,
                q_cool: 0.5 * q_cool,
                torque: TorqueSource::Kinetic,
                stop: PistonStop::Auto,
            };
            let (cd, co) = self.clutch_cached(c, &cs, &cin);
            if p.hyd_full {
                let open = u.safety_open[c];
                let r = hydraulics::clutch_valve_rates(
                    &p.hyd.circuit,
                    &p.hyd.valve,
                    &ClutchValveState {
                        i: x[sx::I_V[c]],
                        x_s: x[sx::X_S[c]],
                        v_s: x[sx::V_S[c]],
                        p_c,
                    },
                    &ClutchValveInputs {
                        i_cmd: u.i_clutch[c],
                        p_supply: if open { p_line } else { 0.0 },
                        rho,
                        a_p: cp.a_p,
                        x_p: x[sx::XP[c]],
                        dx_p: cd.d_x_p,
                        v_c0: cp.v_c0,
                    },
                );
                dx[sx::XP[c]] = cd.d_x_p;
                dx[sx::I_V[c]] = r.d.i;
                dx[sx::X_S[c]] = r.d.x_s;
                dx[sx::V_S[c]] = r.d.v_s;
                dx[sx::PC[c]] = r.d.p_c;
                if open {
                    q_consumers += r.q_in;
                }
                e.actuator_switching[c] = 1.0;
            } else if let Some((ad, ao)) = reduced {
                dx[sx::XP[c]] = ad.d_x_p.unwrap_or(cd.d_x_p);
                dx[sx::PC[c]] = ad.d_p_c;
                dx[sx::VC[c]] = ad.d_v_c;
                e.actuator_switching[c] = ao.switching;
            }
            e.p_c[c] = p_c;
            e.i_valve[c] = if p.hyd_full {
                x[sx::I_V[c]]
            } else {
                plant_support::clamp(u.i_clutch[c], 0.0, p.hyd.valve.i_max)
            };
            cap[c] = co.t_c_max;
            let in_band = co.slip.abs() < cp.dv_c;
            t_kinetic[c] = if in_band && modes.clutch[c].break_sign != 0 {
                f64::from(modes.clutch[c].break_sign) * co.t_c_max + co.t_v
            } else {
                co.t_kinetic
            };
            clutch_out[c] = co;
        }

        // ---- rotating bodies and lock constraints (§4.3) ----
        let gb = &p.gearbox;
        let dp = &p.driveline;
        let vp = &p.vehicle;
        let spin = |w: f64, c0: f64, c1: f64| {
            if p.verification {
                0.0
            } else {
                c0 * w.tanh() + c1 * w
            }
        };
        let t_spin_s = [
            spin(w_s[0], gb.c_s0, gb.c_s1),
            spin(w_s[1], gb.c_s0, gb.c_s1),
        ];
        let engaged = modes.engaged(&gb.gears);
        let t_mesh_s: [f64; 2] = std::array::from_fn(|s| {
            if engaged.per_shaft[s].is_some() {
                (1.0 - gb.eta_mesh) * u.t_clutch_prev[s].abs() * w_s[s].tanh()
            } else {
                0.0
            }
        });
        let (w_d, theta, w_w, v, kappa) = (
            x[sx::W_D],
            x[sx::THETA_HS],
            x[sx::W_W],
            x[sx::V],
            x[sx::KAPPA],
        );
        let t_spin_d = spin(w_d, dp.c_d0, dp.c_d1);
        let f_aero = vehicle::aero_drag(vp, vp.rho_air, v, u.wind_speed);
        let f_roll = vehicle::rolling_resistance(vp, u.grade, v);
        let f_grade = vehicle::grade_force(vp, u.grade);
        let brakes = vehicle::brake_split(vp, u.brake_torque_cmd);
        let m_v = vehicle::effective_body_mass(vp);
        let loads = vehicle::axle_loads(vp, u.grade, x[sx::A_X_LAG]);
        let t_hs_compliant = dp.k_hs * theta + dp.c_hs * (w_d - w_w);
        let j_rigid = dp.j_d + dp.j_w + m_v * vp.r_w * vp.r_w;

        let mut base = MechanicsBase {
            m: [
                if p.prescribe_speeds {
                    PRESCRIBED_INERTIA
                } else {
                    dp.j_e
                },
                if p.prescribe_speeds {
                    PRESCRIBED_INERTIA
                } else {
                    gb.j_s[0]
                },
                if p.prescribe_speeds {
                    PRESCRIBED_INERTIA
                } else {
                    gb.j_s[1]
                },
                if p.rigid_vehicle { j_rigid } else { dp.j_d },
            ],
            f: [
                eo.t_e - t_pump,
                -t_spin_s[0] - t_mesh_s[0],
                -t_spin_s[1] - t_mesh_s[1],
                if p.rigid_vehicle {
                    -t_spin_d - vp.r_w * (f_aero + f_roll + f_grade)
                } else {
                    -t_hs_compliant - t_spin_d
                },
            ],
            u: [w_e, w_s[0], w_s[1], w_d],
            t_kinetic,
            cap,
            brake_cap: brakes.front_torque + vp.r_w * brakes.rear_force,
        };
        if p.prescribe_speeds {
            base.f[constraints::E] = 0.0;
            base.f[constraints::S1] = 0.0;
            base.f[constraints::S2] = 0.0;
        }
        let mut f = base.f;
        let mut t_clutch = [0.0; 2];
        for c in 0..2 {
            if !modes.clutch[c].stuck {
                t_clutch[c] = t_kinetic[c];
                if !p.prescribe_speeds {
                    f[constraints::E] -= t_kinetic[c];
                    f[constraints::S1 + c] += t_kinetic[c];
                }
            }
        }
        // ---- synchronizers and forks (§4.4, §6.3 reduced actuation) ----
        let syn_dw: [f64; 7] =
            std::array::from_fn(|k| synchronizer::gear_slip(&gb.gears, Gear::ALL[k], w_s, w_d));
        let f_cmd_raw = fork::force_commands(
            &p.fork,
            &p.routing,
            p.syn_cmd_mode,
            &u.valves,
            p_line,
            u.fork_force_cmd,
        );
        let f_act: [f64; 4] = std::array::from_fn(|k| {
            if p.syn_full {
                p.hyd.syn.a_g * (x[sx::P_A[k]] - x[sx::P_B[k]])
            } else {
                x[sx::F_F[k]]
            }
        });
        let mut fork_in = [ForkSyncInputs::default(); 4];
        let mut fork_rc = [None; 4];
        let mut syn_t = [0.0; 7];
        let mut p_cone = 0.0;
        for (k, fk) in Fork::ALL.into_iter().enumerate() {
            let fg = gb.gears.fork_gears(fk);
            let dw_of =
                |side: Option<super::gears::GearCone>| side.map_or(0.0, |c| syn_dw[c.gear.index()]);
            fork_in[k] = ForkSyncInputs {
                x: x[sx::X_F[k]],
                v: x[sx::V_F[k]],
                f_act: f_act[k],
                dw: [dw_of(fg.plus), dw_of(fg.minus)],
                t_dog: 0.0,
            };
            let rc = fork::fork_reaction(&p.sync, &p.fork, &fg, &modes.forks[k], &fork_in[k]);
            fork_rc[k] = Some(rc);
            if let Some(g) = rc.cone_gear {
                let loads = synchronizer::syn_loads(&gb.gears, g, rc.t_syn);
                f[constraints::S1 + g.layout().input_shaft.index()] += loads.t_shaft;
                f[constraints::D] += loads.t_diff;
                syn_t[g.index()] = rc.t_syn;
                p_cone += synchronizer::cone_power(rc.t_syn, syn_dw[g.index()]);
            }
        }
        if p.rigid_vehicle && modes.front_brake != Mode::Stuck {
            // slipping brake on the lumped carrier
            let t_b = karnopp::friction_torque(Mode::Slip, w_d, 0.0, base.brake_cap, 1.0, 1.0);
            f[constraints::D] -= t_b;
            e.lambda_brake = -t_b;
        }
        let mut rows = RowSet::default();
        let slots = self.clutch_rows(&modes, &base, &mut rows);
        let slot = slots.slot;
        let sol = constraints::solve(&base.m, &f, &base.u, rows.as_slice(), 1.0 / gb.tau_b);
        let lam = |k: Option<usize>| k.and_then(|k| sol.lambda.get(k).copied()).unwrap_or(0.0);
        for c in 0..2 {
            if modes.clutch[c].stuck {
                t_clutch[c] = -lam(slot[c]);
                e.lambda_clutch[c] = lam(slot[c]);
            }
        }
        e.lambda_engine = lam(slot[2]);
        if p.rigid_vehicle && modes.front_brake == Mode::Stuck {
            e.lambda_brake = lam(slot[3]);
        }
        // dog torques (T_syn = −i_k λ) and the constraint power of their residuals
        let mut p_dog_residual = 0.0;
        for (k, g) in engaged.per_fork.iter().enumerate() {
            let (Some(g), Some(kr)) = (g, slots.dog[k]) else {
                continue;
            };
            let l = lam(Some(kr));
            syn_t[g.index()] = -gb.gears.ratio(*g) * l;
            if let Some(row) = rows.as_slice().get(kr) {
                let gu: f64 = (0..NB).map(|j| row.g[j] * base.u[j]).sum();
                p_dog_residual -= l * gu;
            }
        }
        let t_out: f64 = Gear::ALL
            .iter()
            .map(|g| gb.gears.final_drive(*g) * syn_t[g.index()])
            .sum();
        // fork dynamics with the dog torques (dog friction resists pulling out)
        for (k, fk) in Fork::ALL.into_iter().enumerate() {
            let fg = gb.gears.fork_gears(fk);
            // the reaction of the first pass holds unless a locked dog's torque enters
            let rc = match (modes.forks[k].locked_gear(&fg), fork_rc[k]) {
                (None, Some(rc)) => rc,
                (locked, _) => {
                    if let Some(g) = locked {
                        fork_in[k].t_dog = syn_t[g.index()];
                    }
                    fork::fork_reaction(&p.sync, &p.fork, &fg, &modes.forks[k], &fork_in[k])
                }
            };
            let f_cmd = if u.safety_open[fk.input_shaft_index()] {
                f_cmd_raw[k]
            } else {
                0.0
            };
            let st = ForkState {
                x: x[sx::X_F[k]],
                v: x[sx::V_F[k]],
                f_lag: f_act[k],
            };
            let d = fork::fork_derivatives(&p.fork, &st, f_cmd, &rc);
            dx[sx::X_F[k]] = d.dx;
            dx[sx::V_F[k]] = d.dv;
            dx[sx::F_F[k]] = if p.syn_full { 0.0 } else { d.df_lag };
        }
        // ---- gear actuation: N92, multiplexer, N88–N91, actuator chambers (§6.3) ----
        e.xi = if u.valves.n92 { 1.0 } else { 0.0 };
        e.x_mux = e.xi * p.hyd.syn.x_m_max;
        if p.syn_full {
            let st = SynHydState {
                p_92: x[sx::P_92],
                x_m: x[sx::X_M],
                v_m: x[sx::V_M],
                y: sx::Y.map(|k| x[k]),
                p_a: sx::P_A.map(|k| x[k]),
                p_b: sx::P_B.map(|k| x[k]),
            };
            let supply_open = Fork::ALL.map(|fk| u.safety_open[fk.input_shaft_index()]);
            let (d, o) = hydraulics::syn_rates(
                &p.hyd.circuit,
                &p.hyd.syn,
                &p.hyd_routing,
                &st,
                &SynHydInputs {
                    p_l: p_line,
                    rho,
                    u: modes.onoff,
                    supply_open,
                    x_f: sx::X_F.map(|k| x[k]),
                    v_f: sx::V_F.map(|k| x[k]),
                    x_stop: p.fork.x_stop,
                },
            );
            dx[sx::P_92] = d.p_92;
            dx[sx::X_M] = d.x_m;
            dx[sx::V_M] = d.v_m;
            for k in 0..5 {
                dx[sx::Y[k]] = d.y[k];
            }
            for f in 0..4 {
                dx[sx::P_A[f]] = d.p_a[f];
                dx[sx::P_B[f]] = d.p_b[f];
            }
            q_consumers += o.q_act + o.q_92;
            e.xi = o.xi;
            e.x_mux = x[sx::X_M];
        }
        e.act_force = f_act;
        // ---- line node, regulator spool and N217 (§6.1, hyd_level = 1) ----
        let mut q_leak = p.line.regulator.k_leak_line * p_line;
        if p.hyd_full {
            let (d, o) = hydraulics::line_rates(
                &p.hyd,
                &p.line,
                &LineState {
                    p_l: p_line,
                    x_r: x[sx::X_R],
                    v_r: x[sx::V_R],
                    i_217: x[sx::I_N217],
                    p_pil: x[sx::P_PIL],
                    dp_pil: x[sx::DP_PIL],
                    x_217: x[sx::X_217],
                    v_217: x[sx::V_217],
                },
                &LineInputs {
                    w_e,
                    rho,
                    i_217_cmd: u.i_n217,
                    q_consumers,
                },
            );
            dx[sx::P_L] = d.p_l;
            dx[sx::X_R] = d.x_r;
            dx[sx::V_R] = d.v_r;
            dx[sx::I_N217] = d.i_217;
            dx[sx::P_PIL] = d.p_pil;
            dx[sx::DP_PIL] = d.dp_pil;
            dx[sx::X_217] = d.x_217;
            dx[sx::V_217] = d.v_217;
            q_consumers += o.q_pilot;
            q_leak = o.q_leak;
            dx[sx::V_PUMP] = o.q_pump;
            dx[sx::V_DUMP] = o.q_dump;
            dx[sx::V_CONS] = q_consumers;
            dx[sx::V_LEAK] = o.q_leak;
        }
        e.q_leak = q_leak;
        e.q_consumers = q_consumers;
        e.x_reg = x_reg;
        e.fork_inputs = fork_in;
        e.syn_dw = syn_dw;
        e.syn_t = syn_t;
        e.engaged = engaged;
        let dw_e = if p.prescribe_speeds {
            0.0
        } else {
            sol.accel[constraints::E]
        };
        let dw_s = if p.prescribe_speeds {
            [0.0, 0.0]
        } else {
            [sol.accel[constraints::S1], sol.accel[constraints::S2]]
        };
        dx[sx::W_E] = dw_e;
        dx[sx::W_S[0]] = dw_s[0];
        dx[sx::W_S[1]] = dw_s[1];
        let dw_d_mech = sol.accel[constraints::D];
        // the engine's brake torque includes its no-reverse hold (engine friction)
        let t_e = eo.t_e + e.lambda_engine;

        // clutch thermal nodes with the transmitted torque
        let mut heat_to_oil = 0.0;
        for c in 0..2 {
            let cp = &p.clutches[c];
            let slip = clutch_out[c].slip;
            let th = clutch::thermal_rates(
                cp,
                x[sx::TS[c]],
                x[sx::TPK[c]],
                t_oil,
                0.5 * q_cool,
                t_clutch[c],
                slip,
            );
            dx[sx::TS[c]] = th.d_t_s;
            dx[sx::TPK[c]] = th.d_t_pk;
            heat_to_oil += th.heat_to_oil;
            e.clutch_power[c] = th.power;
            dx[sx::E_CLUTCH[c]] = t_clutch[c] * slip;
        }

        // ---- half-shafts, wheels, body (§4.3, §5.2) ----
        let (dw_d, dtheta, dw_w, dv, dkappa);
        let (t_hs, f_x, t_bf, f_br);
        if p.rigid_vehicle {
            let acc = dw_d_mech;
            let cap_all = base.brake_cap;
            let t_b = -e.lambda_brake;
            let share = if cap_all > 0.0 {
                brakes.front_torque / cap_all
            } else {
                1.0
            };
            t_bf = t_b * share;
            f_br = t_b * (1.0 - share) / vp.r_w;
            dw_d = acc;
            dw_w = acc;
            dtheta = 0.0;
            dv = vp.r_w * acc;
            dkappa = 0.0;
            // torque through the (rigid) half-shafts: carrier balance
            t_hs = t_out - (dp.j_d * acc + t_spin_d);
            f_x = m_v * dv + f_aero + f_roll + f_grade + f_br;
            e.front_capacity = cap_all;
        } else {
            t_hs = t_hs_compliant;
            f_x = vehicle::tyre_force(vp, u.mu_scale, loads.front, kappa, w_w, v);
            let wheel_other = t_hs - vp.r_w * f_x;
            t_bf = karnopp::friction_torque(
                modes.front_brake,
                w_w,
                wheel_other,
                brakes.front_torque,
                dp.j_w,
                gb.tau_b,
            );
            let body_other = f_x - f_aero - f_roll - f_grade;
            f_br = karnopp::friction_torque(
                modes.rear_brake,
                v,
                body_other,
                brakes.rear_force,
                m_v,
                gb.tau_b,
            );
            dw_d = dw_d_mech;
            dtheta = w_d - w_w;
            dw_w = (wheel_other - t_bf) / dp.j_w;
            dv = (body_other - f_br) / m_v;
            dkappa = vehicle::slip_rate(vp, w_w, v, kappa);
            e.wheel_t_other = wheel_other;
            e.body_f_other = body_other;
            e.front_capacity = brakes.front_torque;
            e.rear_capacity = brakes.rear_force;
        }
        dx[sx::W_D] = dw_d;
        dx[sx::THETA_HS] = dtheta;
        dx[sx::W_W] = dw_w;
        dx[sx::V] = dv;
        dx[sx::KAPPA] = dkappa;
        dx[sx::X_V] = v;
        dx[sx::A_X_LAG] = (dv - x[sx::A_X_LAG]) / TAU_AX;

        // ---- sump temperature (§4.6): spin and mesh losses, all pump work, clutch heat ----
        let p_spin = t_spin_d * w_d
            + (0..2)
                .map(|s| (t_spin_s[s] + t_mesh_s[s]) * w_s[s])
                .sum::<f64>();
        let p_pump = t_pump * w_e;
        dx[sx::T_OIL] =
            (p_spin + p_pump + heat_to_oil - p.sump.g_hx * (t_oil - u.t_coolant)) / p.sump.c_oil;

        // ---- energy bookkeeping (§9.2) ----
        let slip_v = w_w * vp.r_w - v;
        dx[sx::E_FUEL] = p.engine.q_lhv * eo.mdot_f_cyl;
        dx[sx::E_ENG_OUT] = t_e * w_e;
        dx[sx::E_PUMP] = p_pump;
        dx[sx::E_MESH_SPIN] = p_spin;
        dx[sx::E_HS_DAMP] = if p.rigid_vehicle {
            0.0
        } else {
            dp.c_hs * (w_d - w_w) * (w_d - w_w)
        };
        dx[sx::E_TYRE_SLIP] = if p.rigid_vehicle { 0.0 } else { f_x * slip_v };
        dx[sx::E_BRAKE] = if p.rigid_vehicle {
            -e.lambda_brake * w_d
        } else {
            t_bf * w_w + f_br * v
        };
        dx[sx::E_AERO] = f_aero * v;
        dx[sx::E_ROLL] = f_roll * v;
        dx[sx::E_GRADE] = f_grade * v;
        dx[sx::E_SYNC] = p_dog_residual + p_cone;

        e.eng = eo;
        e.spark_used = spark;
        e.w_e = w_e;
        e.dw_e = dw_e;
        e.dw_s = dw_s;
        e.t_e = t_e;
        e.t_pump = t_pump;
        e.p_line = p_line;
        e.q_pump = q_pump;
        e.q_dump = q_dump;
        e.q_cool = q_cool;
        e.clutch = clutch_out;
        e.t_clutch = t_clutch;
        e.dw_d = dw_d;
        e.dw_w = dw_w;
        e.dv = dv;
        e.t_hs = t_hs;
        e.t_out = t_out;
        e.t_spin_d = t_spin_d;
        e.f_x = f_x;
        e.f_z_front = loads.front;
        e.f_aero = f_aero;
        e.f_roll = f_roll;
        e.f_grade = f_grade;
        e.t_brake_front = t_bf;
        e.f_brake_rear = f_br;
        e.eng_t_static = engine::friction_breakaway_torque(&p.engine, x[sx::P_MAN]);
        (e, base)
    }

    /// Applies the discrete transitions the state calls for (at the start of every
    /// integration interval and after every located event): actuator phases (with their
    /// handover, which may move x_p and reset the pressure state), stall, and the
    /// Karnopp selection of the clutches, the engine hold and the brakes. Returns whether
    /// any mode or state changed (the right-hand side then jumped: the caller drops the
    /// solver's kept Jacobian).
    pub fn transition(&mut self, x: &mut [f64]) -> bool {
        let modes_before = self.modes;
        let mut x_before = [0.0; sx::N];
        x_before.copy_from_slice(&x[..sx::N]);
        self.transition_inner(x);
        self.modes != modes_before || x[..sx::N] != x_before[..]
    }

    fn transition_inner(&mut self, x: &mut [f64]) {
        let p = self.p;
        let mut scratch = [0.0; sx::N];
        // shift forks: phase machine and end stops, then the plastic impact of new dogs
        for _ in 0..4 {
            let (e0, _) = self.evaluate_memo(x, &mut scratch, self.modes);
            let mut locked_new = false;
            for (k, fk) in Fork::ALL.into_iter().enumerate() {
                let fg = p.gearbox.gears.fork_gears(fk);
                let tr = fork::fork_transition(
                    &p.sync,
                    &p.fork,
                    &fg,
                    &self.modes.forks[k],
                    &e0.fork_inputs[k],
                );
                if let Some(r) = tr.reset {
                    x[sx::X_F[k]] = r.x;
                    x[sx::V_F[k]] = r.v;
                }
                self.modes.forks[k] = tr.mode;
                locked_new |= tr.dog_lock.is_some();
            }
            if !locked_new {
                break;
            }
            self.project_onto_locks(x);
        }
        // actuator phases (reduced clutch actuation only)
        if !p.hyd_full {
            let (e0, _) = self.evaluate_memo(x, &mut scratch, self.modes);
            let (w_e, t_oil) = (self.engine_speed(x), x[sx::T_OIL]);
            let rho = fluid::density(&p.fluid, t_oil);
            for c in 0..2 {
                let cp = &p.clutches[c];
                let ain = self.reduced_inputs(c, w_e, e0.p_line, t_oil, rho);
                let st = ReducedState {
                    p_c: x[sx::PC[c]],
                    v_c: x[sx::VC[c]],
                    phase: self.modes.actuator[c],
                };
                let new_phase = actuator::phase_for(
                    &p.valves.actuator,
                    cp,
                    &p.fluid,
                    self.level(),
                    x[sx::XP[c]],
                    &st,
                    &ain,
                );
                if new_phase != self.modes.actuator[c] {
                    let h = actuator::handover(
                        &p.valves.actuator,
                        cp,
                        &p.fluid,
                        new_phase,
                        x[sx::XP[c]],
                        &ain,
                    );
                    x[sx::XP[c]] = h.x_p;
                    x[sx::PC[c]] = h.state.p_c;
                    x[sx::VC[c]] = h.state.v_c;
                    self.modes.actuator[c] = new_phase;
                }
            }
        }
        let w_e = self.engine_speed(x);
        self.modes.running = self.modes.running && (p.prescribe_speeds || w_e >= p.engine.w_stall);

        // Karnopp selection: candidates are every element inside its band
        let mut cand = self.modes;
        for c in 0..2 {
            let slip = w_e - x[sx::W_S[c]];
            cand.clutch[c] = ClutchMode {
                stuck: !p.prescribe_speeds
                    && !self.chatter_guard[c]
                    && slip.abs() < p.clutches[c].dv_c,
                break_sign: 0,
            };
        }
        cand.engine_stop = if !p.prescribe_speeds && w_e < ENGINE_STOP_BAND {
            Mode::Stuck
        } else {
            Mode::Slip
        };
        if p.rigid_vehicle {
            cand.front_brake = if x[sx::W_D].abs() < p.vehicle.w_k_b {
                Mode::Stuck
            } else {
                Mode::Slip
            };
        }
        let (e, base) = self.evaluate_memo(x, &mut scratch, cand);
        let mut f = base.f;
        for c in 0..2 {
            if !cand.clutch[c].stuck && !p.prescribe_speeds {
                f[constraints::E] -= base.t_kinetic[c];
                f[constraints::S1 + c] += base.t_kinetic[c];
            }
        }
        if p.rigid_vehicle && cand.front_brake != Mode::Stuck {
            f[constraints::D] -=
                karnopp::friction_torque(Mode::Slip, x[sx::W_D], 0.0, base.brake_cap, 1.0, 1.0);
        }
        let mut rows = RowSet::default();
        let slot = self.clutch_rows(&cand, &base, &mut rows).slot;
        // the engine hold's static limit (the ratchet row was built with 0 above)
        if let Some(k) = slot[2] {
            if let Some(r) = rows.get_mut(k) {
                r.limit = constraints::Limit::Ratchet(e.eng_t_static);
            }
        }
        let sel = constraints::select(&base.m, &f, &base.u, rows.as_slice(), 1.0 / p.gearbox.tau_b);
        let locked =
            |k: Option<usize>| k.is_some_and(|k| sel.locked.get(k).copied().unwrap_or(false));
        for c in 0..2 {
            if cand.clutch[c].stuck {
                let stuck = locked(slot[c]);
                let sign = slot[c]
                    .and_then(|k| sel.release_sign.get(k).copied())
                    .unwrap_or(0.0);
                // released: the clutch torque is −λ, so its sign is −sign(λ)
                let break_sign = if stuck || sign == 0.0 {
                    0
                } else if sign > 0.0 {
                    -1
                } else {
                    1
                };
                self.modes.clutch[c] = ClutchMode { stuck, break_sign };
            } else if self.chatter_guard[c] {
                // held slipping: inside the band with the torque at its capacity in the
                // direction of the slip (the break-away torque), outside it kinetic
                let slip = w_e - x[sx::W_S[c]];
                let keep = self.modes.clutch[c].break_sign;
                let sign = if slip > 0.0 {
                    1
                } else if slip < 0.0 {
                    -1
                } else {
                    keep
                };
                self.modes.clutch[c] = ClutchMode {
                    stuck: false,
                    break_sign: sign,
                };
            } else {
                self.modes.clutch[c] = ClutchMode {
                    stuck: false,
                    break_sign: 0,
                };
            }
        }
        self.modes.engine_stop = if locked(slot[2]) {
            Mode::Stuck
        } else {
            Mode::Slip
        };
        if p.rigid_vehicle {
            self.modes.front_brake = if locked(slot[3]) {
                Mode::Stuck
            } else {
                Mode::Slip
            };
            self.modes.rear_brake = Mode::Slip;
        } else {
            let (ew, _) = self.evaluate_memo(x, &mut scratch, self.modes);
            self.modes.front_brake = karnopp::mode_for(
                x[sx::W_W],
                p.vehicle.w_k_b,
                ew.wheel_t_other,
                ew.front_capacity,
                p.driveline.j_w,
                p.gearbox.tau_b,
            );
            self.modes.rear_brake = karnopp::mode_for(
                x[sx::V],
                p.vehicle.v_k_b,
                ew.body_f_other,
                ew.rear_capacity,
                vehicle::effective_body_mass(&p.vehicle),
                p.gearbox.tau_b,
            );
        }
    }

    /// Plastic impact onto the current lock set (§4.3): velocities of the constrained
    /// bodies projected conserving momentum, the lost energy booked to E_sync.
    fn project_onto_locks(&mut self, x: &mut [f64]) {
        let mut scratch = [0.0; sx::N];
        let (_, base) = self.evaluate_memo(x, &mut scratch, self.modes);
        let mut rows = RowSet::default();
        let _ = self.clutch_rows(&self.modes, &base, &mut rows);
        let (u_plus, de) = constraints::project(&base.m, &base.u, rows.as_slice());
        if !self.p.prescribe_speeds {
            x[sx::W_E] = u_plus[constraints::E];
            x[sx::W_S[0]] = u_plus[constraints::S1];
            x[sx::W_S[1]] = u_plus[constraints::S2];
        }
        x[sx::W_D] = u_plus[constraints::D];
        if self.p.rigid_vehicle {
            x[sx::W_W] = u_plus[constraints::D];
            x[sx::V] = self.p.vehicle.r_w * u_plus[constraints::D];
        }
        x[sx::E_SYNC] += de.max(0.0);
    }

    fn switching(&mut self, x: &[f64], g: &mut [f64]) {
        let mut scratch = [0.0; sx::N];
        let (e, _) = self.evaluate_memo(x, &mut scratch, self.modes);
        let p = self.p;
        g.fill(1.0);
        if self.modes.running && !p.prescribe_speeds {
            g[0] = e.w_e - p.engine.w_stall;
        }
        if !p.prescribe_speeds {
            g[1] = e.w_e - ENGINE_STOP_BAND;
            if self.modes.engine_stop == Mode::Stuck {
                // ratchet: holds while λ ≥ −T_static
                g[2] = e.lambda_engine + e.eng_t_static;
            }
        }
        if p.rigid_vehicle {
            g[3] = x[sx::W_D].abs() - p.vehicle.w_k_b;
            if self.modes.front_brake == Mode::Stuck {
                g[4] = e.front_capacity - e.lambda_brake.abs();
            }
        } else {
            let [a, b] = karnopp::stick_event_functions(
                x[sx::W_W],
                p.vehicle.w_k_b,
                e.wheel_t_other,
                e.front_capacity,
                p.driveline.j_w,
                p.gearbox.tau_b,
            );
            g[3] = a;
            g[4] = b;
            let [a, b] = karnopp::stick_event_functions(
                x[sx::V],
                p.vehicle.v_k_b,
                e.body_f_other,
                e.rear_capacity,
                vehicle::effective_body_mass(&p.vehicle),
                p.gearbox.tau_b,
            );
            g[5] = a;
            g[6] = b;
        }
        // lean misfire switches the burned fuel off (§3.3)
        if self.modes.running {
            g[7] = p.engine.lambda_max - e.eng.lambda;
        }
        for c in 0..2 {
            let k = clutch_band_event(c);
            let co = &e.clutch[c];
            if !self.chatter_guard[c] {
                g[k] = co.switching.slip_band;
                if self.modes.clutch[c].stuck {
                    g[k + 1] = co.t_c_max - e.lambda_clutch[c].abs();
                }
            }
            g[k + 2] = e.actuator_switching[c];
            // the reduced actuation's Fill phase brings the piston to rest on its stop by its
            // own rate law (clutch_actuator_reduced::stop_cushion): no stop event there
            if p.hyd_full || self.modes.actuator[c] != ReducedPhase::Fill {
                g[k + 3] = co.switching.lower_stop;
            }
            g[k + 4] = co.switching.upper_stop;
        }
        for (k, fk) in Fork::ALL.into_iter().enumerate() {
            let base = 18 + fork::N_FORK_SWITCHING * k;
            let fg = p.gearbox.gears.fork_gears(fk);
            g[base..base + fork::N_FORK_SWITCHING].copy_from_slice(&fork::fork_switching(
                &p.sync,
                &p.fork,
                &fg,
                &self.modes.forks[k],
                &e.fork_inputs[k],
            ));
        }
    }
}

impl OdeSystem for PlantSystem<'_> {
    fn dim(&self) -> usize {
        sx::N
    }

    fn rhs(&mut self, _t: f64, x: &[f64], dxdt: &mut [f64]) {
        self.evaluate_cached(x, dxdt);
    }

    fn rhs_probe(&mut self, _t: f64, x: &[f64], dxdt: &mut [f64]) {
        self.evaluate(x, dxdt);
    }

    fn num_events(&self) -> usize {
        N_EVENTS
    }

    fn events(&mut self, _t: f64, x: &[f64], g: &mut [f64]) {
        self.switching(x, g);
    }

    fn is_autonomous(&self) -> bool {
        true
    }

    /// The states each derivative reads at the current modes ([`PlantSystem::structure`]).
    fn sparsity(&mut self, pattern: &mut Sparsity) -> bool {
        for (i, row) in self.structure().iter().enumerate() {
            for j in row.iter() {
                pattern.insert(i, j);
            }
        }
        true
    }

    /// Quadratures (distance, energies, oil volumes) feed back nowhere; neither do the
    /// states of a fidelity level not in use, which stay frozen: the solver skips their
    /// Jacobian columns.
    fn is_quadrature(&self, j: usize) -> bool {
        let p = self.p;
        j == sx::X_V
            || (sx::E_FUEL..=sx::E_GRADE).contains(&j)
            || sx::E_CLUTCH.contains(&j)
            || j == sx::E_SYNC
            || (sx::V_PUMP..=sx::V_LEAK).contains(&j)
            || !frozen_free(p, j)
    }
}

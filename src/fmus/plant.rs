//! The FMI binding of DctPlant: implements the FMI layer's `Model` trait for the plant of
//! `crate::plant`. It reads the variable store into typed parameters ([`super::plant_params`])
//! and inputs ([`PlantInputs`]), runs the plant ODE through the integration layer over each
//! communication step (events, mode transitions, the on/off valves' dead time) and writes
//! the outputs back. The physics (`src/plant/`) never sees a value reference.

use super::plant_vars::{b, i, r, VARIABLES};
use crate::fmi2::model::{
    InstantiateContext, Model, ModelError, ModelLog, StateReader, StateWriter, StepEnd, VarStore,
};
use crate::fmi2::vars::{Causality, VarType};
use crate::plant::asperity::AsperityTables;
use crate::plant::clutch_actuator_reduced::ReducedPhase;
use crate::plant::engine::EngineModel;
use crate::plant::initial::initial_state;
use crate::plant::karnopp::Mode;
use crate::plant::params::{PlantParams, SolverChoice};
use crate::plant::system::{
    self, sx, ClutchMode, Eval, Modes, PlantInputs, PlantSystem, StateMemos,
};
use crate::plant::valve_delay::ValveDelay;
use crate::plant::{fork, gears, synchronizer, vehicle};
use crate::solver::{Advance, Integrator, IntegratorState, Method, Settings, Stats};

/// Events located within one communication step beyond which the step fails
/// (a chattering mode switch would otherwise never end).
const MAX_EVENTS_PER_STEP: u32 = 10_000;
/// Band events of one clutch within one communication step beyond which it counts as
/// chattering (see `do_step`).
const CHATTER_EVENTS: u32 = 200;
/// A communication step longer than this is integrated in chunks of this length, so
/// that the integrator's per-call step limit never caps the communication step.
const MAX_ADVANCE_INTERVAL: f64 = 10.0;

/// The integrating part of an initialised plant.
struct Running {
    x: Vec<f64>,
    modes: Modes,
    /// Built from the fixed parameters at initialisation, or lazily at the first step
    /// after an FMU state was restored into a fresh instance.
    integrator: Option<Integrator>,
    /// Persistent integrator state and kept Jacobian while `integrator` is not built yet.
    integrator_state: IntegratorState,
    jacobian: Vec<f64>,
    /// Integrator status output: 0 ok, 2 failed.
    status: i32,
    /// Clutch torques at the last communication point (mesh losses, §4.3).
    t_clutch_prev: [f64; 2],
    /// Pending dead-time changes of the on/off valves N88–N92 (syn_level = 1).
    valve_delay: ValveDelay,
    /// The plant system's state-only sub-memos, handed from step to step (a cache of pure
    /// functions of the states for the parameters of `memo_params`: not part of the FMU
    /// state, the same results without it).
    state_memos: StateMemos,
    /// The parameter set (`ParamCache::generation`) the memos are for.
    memo_params: u64,
}

impl Running {
    fn integrator_state(&self) -> IntegratorState {
        self.integrator
            .as_ref()
            .map_or(self.integrator_state, |it| *it.state())
    }

    fn jacobian(&self) -> Vec<f64> {
        match &self.integrator {
            Some(it) => {
                let mut out = Vec::new();
                it.save_jacobian(&mut out);
                out
            }
            None => self.jacobian.clone(),
        }
    }
}

pub struct Plant {
    run: Option<Running>,
    /// Greenwood–Williamson tables (plant-model §8), the process's shared node set.
    tables: AsperityTables,
    /// The parameters of the last step, read again only when one changed.
    params: ParamCache,
}

/// Where the plant's parameters sit in the variable store (every variable of causality
/// parameter: all [`PlantParams::from_store`] reads), in table order. Per instance, not a
/// static: heap memory held by a static leaks at every dlclose of the library.
fn parameter_slots() -> Vec<(VarType, usize)> {
    VARIABLES
        .iter()
        .filter(|d| d.causality == Causality::Parameter)
        .map(|d| (d.ty, d.index))
        .collect()
}

/// The bits of parameter slot `(ty, k)` in `v` (what an absent entry reads as is irrelevant:
/// the key only has to tell two stores apart where `from_store` could).
fn slot_bits(v: &VarStore, (ty, k): (VarType, usize)) -> u64 {
    match ty {
        VarType::Real => v.real.get(k).map_or(u64::MAX, |x| x.to_bits()),
        VarType::Integer => v.int.get(k).map_or(u64::MAX, |x| u64::from(*x as u32)),
        VarType::Boolean => v.boolean.get(k).map_or(u64::MAX, |x| u64::from(*x)),
    }
}

/// [`PlantParams::from_store`] of the last step with the bits of the parameters it read:
/// `from_store` is a pure function of them, so while they are unchanged (the usual case:
/// a tunable parameter set between steps changes them) the cached result is the same.
struct ParamCache {
    slots: Vec<(VarType, usize)>,
    key: Vec<u64>,
    params: Option<PlantParams>,
    /// Counts the parameter sets read (one more at each miss).
    generation: u64,
}

impl ParamCache {
    fn new() -> Self {
        ParamCache {
            slots: parameter_slots(),
            key: Vec::new(),
            params: None,
            generation: 0,
        }
    }

    /// The parameters in `v` and the generation of their set.
    fn get(&mut self, v: &VarStore) -> Result<(&PlantParams, u64), String> {
        let slots = &self.slots;
        let hit = self.params.is_some()
            && self.key.len() == slots.len()
            && slots
                .iter()
                .zip(&self.key)
                .all(|(s, k)| slot_bits(v, *s) == *k);
        if !hit {
            self.params = None;
            let p = PlantParams::from_store(v)?;
            self.key.clear();
            self.key.extend(slots.iter().map(|s| slot_bits(v, *s)));
            self.params = Some(p);
            self.generation += 1;
        }
        self.params
            .as_ref()
            .map(|p| (p, self.generation))
            .ok_or_else(|| "parameters unavailable".to_string())
    }
}

impl Plant {
    /// A plant instance before initialisation (what [`create`] returns, unboxed).
    #[must_use]
    pub fn new() -> Self {
        Plant {
            run: None,
            tables: AsperityTables::shared(),
            params: ParamCache::new(),
        }
    }

    /// The integrator's counters since initialisation (right-hand sides, Jacobians, LU
    /// factorisations, steps, events); `None` before initialisation. For benchmarks.
    #[must_use]
    pub fn solver_stats(&self) -> Option<Stats> {
        self.run.as_ref().map(|run| run.integrator_state().stats)
    }
}

impl Default for Plant {
    fn default() -> Self {
        Self::new()
    }
}

/// Creates a plant instance (registered in `crate::fmus`).
pub fn create(_ctx: &InstantiateContext) -> Result<Box<dyn Model>, String> {
    Ok(Box::new(Plant::new()))
}

fn read_inputs(v: &VarStore, t_clutch_prev: [f64; 2]) -> PlantInputs {
    let re = |k: usize| v.real.get(k).copied().unwrap_or(0.0);
    let bo = |k: usize| v.boolean.get(k).copied().unwrap_or(false);
    PlantInputs {
        i_clutch: [re(r::hyd_i_N215), re(r::hyd_i_N216)],
        p_clutch_cmd: [re(r::hyd_p_c1_cmd), re(r::hyd_p_c2_cmd)],
        safety_open: [bo(b::hyd_safety1_open), bo(b::hyd_safety2_open)],
        i_n218: re(r::hyd_i_N218),
        tst_w_s: [re(r::tst_w_1), re(r::tst_w_2)],
        t_clutch_prev,
        valves: fork::ValveCommands {
            n88: bo(b::hyd_u_N88),
            n89: bo(b::hyd_u_N89),
            n90: bo(b::hyd_u_N90),
            n91: bo(b::hyd_u_N91),
            n92: bo(b::hyd_u_N92),
        },
        fork_force_cmd: [
            re(r::syn_F_cmd_SF13),
            re(r::syn_F_cmd_SF24),
            re(r::syn_F_cmd_SF5N),
            re(r::syn_F_cmd_SF6R),
        ],
        throttle_cmd: re(r::eng_throttle_cmd),
        spark_adv_deg: re(r::eng_spark_adv),
        lambda_cmd: re(r::eng_lambda_cmd),
        fuel_cmd: re(r::eng_fuel_cmd),
        fuel_cut: v.boolean.get(b::eng_fuel_cut).copied().unwrap_or(false),
        i_n217: re(r::hyd_i_N217),
        grade: re(r::veh_grade),
        brake_torque_cmd: re(r::veh_brake_torque_cmd),
        mu_scale: re(r::veh_mu_scale),
        wind_speed: re(r::veh_wind_speed),
        p_amb: re(r::env_p_amb),
        t_amb: re(r::env_T_amb),
        t_coolant: re(r::env_T_coolant),
        tst_w_e: re(r::tst_w_e),
        q_test: re(r::tst_Q_line),
    }
}

fn integrator_settings(p: &PlantParams) -> Settings {
    let method = match p.solver {
        SolverChoice::Implicit => Method::Rosenbrock,
        SolverChoice::ExplicitRk4 => Method::Rk4 { h: p.h_fixed },
    };
    Settings {
        method,
        rtol: p.rtol,
        atol: system::absolute_tolerances(p),
        h_max: p.h_max,
        h_min: 1e-12,
        event_tol: 1e-9,
        // a chunk of MAX_ADVANCE_INTERVAL at the smallest allowed h_max / h_fixed (1e-7 s)
        max_steps: 100_000_000,
        // the W-method keeps its Jacobian across communication steps; it is dropped at
        // every mode change or state jump (`PlantSystem::transition`) and saved with the
        // FMU state. Refreshed every 3 steps: at 10 the 1-2 shift's peak half-shaft
        // torque was 1 percent off its converged value, at 3 it is within 0.05 percent.
        keep_jacobian: true,
        max_jac_age: 3,
        // the fixed-step mode (HIL): events switch at the end of the RK4 step they fall in,
        // so no event can make a communication step cost more than its steps
        locate_events: p.solver != SolverChoice::ExplicitRk4,
        ..Settings::default()
    }
}

/// Every synchronizer phase, in the order of its code in the saved FMU state.
const PHASES: [synchronizer::Phase; 8] = [
    synchronizer::Phase::Neutral,
    synchronizer::Phase::Synchronising,
    synchronizer::Phase::Indexing,
    synchronizer::Phase::FreeFlight,
    synchronizer::Phase::DogContact,
    synchronizer::Phase::DogClash,
    synchronizer::Phase::Engaged,
    synchronizer::Phase::EngagedStuck,
];

fn phase_code(phase: synchronizer::Phase) -> i32 {
    PHASES
        .iter()
        .position(|p| *p == phase)
        .and_then(|k| i32::try_from(k).ok())
        .unwrap_or(0)
}

fn write_outputs(v: &mut VarStore, p: &PlantParams, x: &[f64], e: &Eval, run: &Running) {
    let real = &mut v.real;
    let mut set = |k: usize, value: f64| {
        if let Some(slot) = real.get_mut(k) {
            *slot = value;
        }
    };
    let eo = &e.eng;
    set(r::eng_speed, e.w_e);
    set(r::eng_speed_rpm, e.w_e * 30.0 / std::f64::consts::PI);
    set(r::eng_accel, e.dw_e);
    set(r::eng_torque_brake, e.t_e);
    set(r::eng_torque_ind, eo.t_ind);
    set(r::eng_torque_fricpump, eo.t_fp);
    set(r::eng_p_man, x[sx::P_MAN]);
    set(r::eng_mdot_air_th, eo.mdot_th);
    set(r::eng_mdot_air_cyl, eo.mdot_cyl);
    set(r::eng_mdot_fuel_inj, eo.mdot_fi);
    set(r::eng_mdot_fuel_cyl, eo.mdot_f_cyl);
    set(r::eng_lambda, eo.lambda);
    set(r::eng_throttle, eo.throttle_angle);
    set(r::eng_spark_eff, eo.spark_efficiency);
    set(r::eng_spark_mbt, eo.sigma_mbt_deg);
    set(r::eng_m_fuel_film, x[sx::FUEL_FILM]);
    set(r::eng_spark_used, e.spark_used);
    set(
        r::eng_air_charge,
        if p.engine.model == EngineModel::CrossleyCook {
            x[sx::T_IG_LAG] * 1e-3
        } else {
            0.0
        },
    );

    set(r::dct_w_in1, x[sx::W_S[0]]);
    set(r::dct_w_in2, x[sx::W_S[1]]);
    set(r::dct_dw_in1, e.dw_s[0]);
    set(r::dct_dw_in2, e.dw_s[1]);
    set(r::dct_T_out, e.t_out);
    set(r::hyd_p_c1, e.p_c[0]);
    set(r::hyd_p_c2, e.p_c[1]);
    set(r::hyd_Q_cool, e.q_cool);
    set(r::hyd_Q_dump, e.q_dump);
    set(r::E_clutch1, x[sx::E_CLUTCH[0]]);
    set(r::E_clutch2, x[sx::E_CLUTCH[1]]);
    set(r::E_sync, x[sx::E_SYNC]);
    let clutch_vars = [
        [
            r::clu1_T,
            r::clu1_T_visc,
            r::clu1_T_cont,
            r::clu1_T_max,
            r::clu1_slip,
            r::clu1_h,
            r::clu1_F_a,
            r::clu1_x_p,
            r::clu1_P,
            r::clu1_E,
            r::clu1_T_surf,
            r::clu1_T_pack,
            r::clu1_mu_a,
        ],
        [
            r::clu2_T,
            r::clu2_T_visc,
            r::clu2_T_cont,
            r::clu2_T_max,
            r::clu2_slip,
            r::clu2_h,
            r::clu2_F_a,
            r::clu2_x_p,
            r::clu2_P,
            r::clu2_E,
            r::clu2_T_surf,
            r::clu2_T_pack,
            r::clu2_mu_a,
        ],
    ];
    for c in 0..2 {
        let co = &e.clutch[c];
        // the contact part carries what the constraint adds when stuck
        let t_cont = e.t_clutch[c] - co.t_v;
        let values = [
            e.t_clutch[c],
            co.t_v,
            t_cont,
            co.t_c_max,
            co.slip,
            co.h,
            co.f_a,
            x[sx::XP[c]],
            e.clutch_power[c],
            x[sx::E_CLUTCH[c]],
            x[sx::TS[c]],
            x[sx::TPK[c]],
            co.mu_a,
        ];
        for (k, value) in clutch_vars[c].iter().zip(values) {
            set(*k, value);
        }
    }
    let syn_vars = [
        (r::syn_dw_g1, r::syn_T_g1),
        (r::syn_dw_g2, r::syn_T_g2),
        (r::syn_dw_g3, r::syn_T_g3),
        (r::syn_dw_g4, r::syn_T_g4),
        (r::syn_dw_g5, r::syn_T_g5),
        (r::syn_dw_g6, r::syn_T_g6),
        (r::syn_dw_gR, r::syn_T_gR),
    ];
    for (k, (dw, t)) in syn_vars.into_iter().enumerate() {
        set(dw, e.syn_dw[k]);
        set(t, e.syn_t[k]);
    }
    for (k, var) in [r::act_x_SF13, r::act_x_SF24, r::act_x_SF5N, r::act_x_SF6R]
        .into_iter()
        .enumerate()
    {
        set(var, x[sx::X_F[k]]);
    }
    set(r::dct_w_diff, x[sx::W_D]);
    set(r::dct_w_wheel, x[sx::W_W]);
    set(r::dct_dw_diff, e.dw_d);
    set(r::dct_T_halfshaft, e.t_hs);

    set(r::hyd_p_line, e.p_line);
    set(r::hyd_T_pump, e.t_pump);
    set(r::hyd_Q_pump, e.q_pump);
    set(r::hyd_p_pilot, x[sx::P_PIL]);
    set(r::hyd_i_act_N217, x[sx::I_N217]);
    set(r::hyd_i_act_N215, e.i_valve[0]);
    set(r::hyd_i_act_N216, e.i_valve[1]);
    let full = |k: usize, on: bool| if on { x[k] } else { 0.0 };
    set(r::hyd_p_92, full(sx::P_92, p.syn_full));
    set(r::hyd_x_reg, e.x_reg);
    set(r::hyd_x_N215, full(sx::X_S[0], p.hyd_full));
    set(r::hyd_x_N216, full(sx::X_S[1], p.hyd_full));
    set(r::hyd_x_mux, e.x_mux);
    set(r::hyd_mux_xi, e.xi);
    set(r::hyd_Q_leak, e.q_leak);
    set(r::hyd_Q_consumers, e.q_consumers);
    set(r::hyd_V_pump, x[sx::V_PUMP]);
    set(r::hyd_V_dump, x[sx::V_DUMP]);
    set(r::hyd_V_consumers, x[sx::V_CONS]);
    set(r::hyd_V_leak, x[sx::V_LEAK]);
    let act = [
        (r::act_pA_SF13, r::act_pB_SF13, r::act_F_SF13),
        (r::act_pA_SF24, r::act_pB_SF24, r::act_F_SF24),
        (r::act_pA_SF5N, r::act_pB_SF5N, r::act_F_SF5N),
        (r::act_pA_SF6R, r::act_pB_SF6R, r::act_F_SF6R),
    ];
    for (k, (pa, pb, f)) in act.into_iter().enumerate() {
        set(pa, full(sx::P_A[k], p.syn_full));
        set(pb, full(sx::P_B[k], p.syn_full));
        set(f, e.act_force[k]);
    }

    set(r::veh_v, x[sx::V]);
    set(r::veh_a, e.dv);
    set(r::veh_x, x[sx::X_V]);
    set(r::veh_kappa, x[sx::KAPPA]);
    set(r::veh_F_x, e.f_x);
    set(r::veh_F_z_front, e.f_z_front);
    set(r::veh_F_aero, e.f_aero);
    set(r::veh_F_roll, e.f_roll);
    set(r::veh_F_grade, e.f_grade);
    set(r::veh_T_brake_front, e.t_brake_front);
    set(r::veh_F_brake_rear, e.f_brake_rear);
    set(r::oil_T, x[sx::T_OIL]);

    set(r::E_fuel, x[sx::E_FUEL]);
    set(r::E_eng_out, x[sx::E_ENG_OUT]);
    set(r::E_pump, x[sx::E_PUMP]);
    set(r::E_mesh_spin, x[sx::E_MESH_SPIN]);
    set(r::E_hs_damp, x[sx::E_HS_DAMP]);
    set(r::E_tyre_slip, x[sx::E_TYRE_SLIP]);
    set(r::E_brake, x[sx::E_BRAKE]);
    set(r::E_aero, x[sx::E_AERO]);
    set(r::E_roll, x[sx::E_ROLL]);
    set(r::E_grade, x[sx::E_GRADE]);
    let d = &p.driveline;
    let m_v = vehicle::effective_body_mass(&p.vehicle);
    let js = &p.gearbox.j_s;
    let stored = 0.5 * d.j_e * e.w_e * e.w_e
        + 0.5 * js[0] * x[sx::W_S[0]] * x[sx::W_S[0]]
        + 0.5 * js[1] * x[sx::W_S[1]] * x[sx::W_S[1]]
        + 0.5 * d.j_d * x[sx::W_D] * x[sx::W_D]
        + 0.5 * d.k_hs * x[sx::THETA_HS] * x[sx::THETA_HS]
        + 0.5 * d.j_w * x[sx::W_W] * x[sx::W_W]
        + 0.5 * m_v * x[sx::V] * x[sx::V];
    set(r::E_mech_stored, stored);

    let stats = run.integrator_state().stats;
    let clamp_i32 = |n: u64| i32::try_from(n).unwrap_or(i32::MAX);
    let ints = &mut v.int;
    let mut set_i = |k: usize, value: i32| {
        if let Some(slot) = ints.get_mut(k) {
            *slot = value;
        }
    };
    let engaged = run.modes.engaged(&p.gearbox.gears);
    set_i(
        i::dct_gear_1,
        engaged.per_shaft[0].map_or(0, gears::Gear::number),
    );
    set_i(
        i::dct_gear_2,
        engaged.per_shaft[1].map_or(0, gears::Gear::number),
    );
    for (k, var) in [
        i::syn_phase_SF13,
        i::syn_phase_SF24,
        i::syn_phase_SF5N,
        i::syn_phase_SF6R,
    ]
    .into_iter()
    .enumerate()
    {
        set_i(var, run.modes.forks[k].signed_phase());
    }
    set_i(i::sol_steps, clamp_i32(stats.accepted_steps));
    set_i(i::sol_rejected, clamp_i32(stats.rejected_steps));
    set_i(i::sol_events, clamp_i32(stats.events));
    set_i(i::sol_status, run.status);
    let bools = &mut v.boolean;
    let mut set_b = |k: usize, value: bool| {
        if let Some(slot) = bools.get_mut(k) {
            *slot = value;
        }
    };
    set_b(b::eng_running, run.modes.running);
    set_b(b::clu1_stuck, run.modes.clutch[0].stuck);
    set_b(b::clu2_stuck, run.modes.clutch[1].stuck);
    set_b(b::dct_tieup_fault, engaged.tie_up[0] || engaged.tie_up[1]);
    set_b(
        b::syn_clash,
        run.modes.forks.iter().any(fork::ForkMode::clash_flag),
    );
}

/// Writes the outputs at the communication point from `sys` (the system of the step, whose
/// memo usually holds this evaluation already), with the run's modes and no chattering
/// guard.
fn refresh_outputs(v: &mut VarStore, sys: &mut PlantSystem<'_>, run: &mut Running) {
    sys.modes = run.modes;
    sys.chatter_guard = [false; 2];
    let mut dx = [0.0; sx::N];
    let e = sys.evaluate_cached(&run.x, &mut dx);
    run.t_clutch_prev = e.t_clutch;
    write_outputs(v, sys.p, &run.x, &e, run);
}

impl Model for Plant {
    fn initialize(
        &mut self,
        vars: &mut VarStore,
        _t0: f64,
        _log: &mut ModelLog,
    ) -> Result<(), ModelError> {
        let p = PlantParams::from_store(vars).map_err(ModelError)?;
        if p.solver == SolverChoice::ExplicitRk4 {
            // the fixed-step mode (HIL): no table node computed on first use in a step
            self.tables.fill_all();
        }
        let u = read_inputs(vars, [0.0; 2]);
        let (x, modes) = initial_state(&p, &u, &self.tables).map_err(ModelError)?;
        let integrator = Integrator::new(integrator_settings(&p), sx::N)
            .map_err(|e| ModelError(format!("solver settings: {e}")))?;
        let run = Running {
            x,
            modes,
            integrator: Some(integrator),
            integrator_state: IntegratorState::default(),
            jacobian: Vec::new(),
            status: 0,
            t_clutch_prev: [0.0; 2],
            valve_delay: ValveDelay::default(),
            state_memos: StateMemos::default(),
            // no parameter set of the cache yet: the first step starts with fresh memos
            memo_params: u64::MAX,
        };
        let mut run = run;
        refresh_outputs(
            vars,
            &mut PlantSystem::new(&p, &u, &self.tables, run.modes),
            &mut run,
        );
        self.run = Some(run);
        Ok(())
    }

    fn do_step(
        &mut self,
        vars: &mut VarStore,
        t: f64,
        h: f64,
        log: &mut ModelLog,
    ) -> Result<StepEnd, ModelError> {
        #[cfg(feature = "panic-trigger")]
        if vars.int.get(i::dbg_panic_trigger) == Some(&42) {
            panic!("dbg_panic_trigger = 42: deliberate panic (test build only)");
        }
        let run = self
            .run
            .as_mut()
            .ok_or_else(|| ModelError("doStep before initialisation".into()))?;
        let (p, generation) = self.params.get(vars).map_err(ModelError)?;
        if run.memo_params != generation {
            run.state_memos = StateMemos::default();
            run.memo_params = generation;
        }
        let u = read_inputs(vars, run.t_clutch_prev);
        if p.prescribe_speeds {
            run.x[sx::W_E] = u.tst_w_e;
            run.x[sx::W_S[0]] = u.tst_w_s[0];
            run.x[sx::W_S[1]] = u.tst_w_s[1];
        }
        if run.integrator.is_none() {
            let mut it = Integrator::new(integrator_settings(p), sx::N)
                .map_err(|e| ModelError(format!("solver settings: {e}")))?;
            it.set_state(run.integrator_state);
            if !run.jacobian.is_empty() {
                it.restore_jacobian(&run.jacobian)
                    .map_err(|e| ModelError(format!("restored solver Jacobian: {e}")))?;
            }
            run.integrator = Some(it);
        }
        let Some(integrator) = run.integrator.as_mut() else {
            return Err(ModelError("integrator unavailable".into()));
        };
        let t_end = t + h;
        let mut tt = t;
        let tables = &self.tables;
        let mut sys = PlantSystem::with_state_memos(
            p,
            &u,
            tables,
            run.modes,
            std::mem::take(&mut run.state_memos),
        );
        // on/off valves: the commands read now act after their dead time (H7)
        let delay = &mut run.valve_delay;
        if p.syn_full {
            let v = &u.valves;
            delay.schedule(
                t,
                p.hyd.syn.t_d,
                [v.n88, v.n89, v.n90, v.n91, v.n92],
                &mut sys.modes.onoff,
            );
        }
        if sys.transition(&mut run.x) {
            integrator.invalidate_jacobian();
        }
        let mut events = 0u32;
        let mut band_events = [0u32; 2];
        loop {
            let t_target = t_end
                .min(tt + MAX_ADVANCE_INTERVAL)
                .min(delay.next_due().unwrap_or(f64::INFINITY));
            match integrator.advance(&mut sys, &mut tt, &mut run.x, t_target) {
                Ok(Advance::Reached) => {
                    let switched = delay.apply_due(tt, &mut sys.modes.onoff);
                    if tt >= t_end {
                        break;
                    }
                    if sys.transition(&mut run.x) || switched {
                        integrator.invalidate_jacobian();
                    }
                }
                Ok(Advance::Event(info)) => {
                    events += 1;
                    // stick-slip chattering at a clutch's Karnopp band (the band events
                    // repeat without progress): hold that clutch slipping for the rest of
                    // the step; the next step starts with the normal selection again
                    for (c, count) in band_events.iter_mut().enumerate() {
                        let k = system::clutch_band_event(c);
                        if info.fired(k) || info.fired(k + 1) {
                            *count += 1;
                            if *count == CHATTER_EVENTS && !sys.chatter_guard[c] {
                                sys.chatter_guard[c] = true;
                                log.event(format!(
                                    "t = {tt}: K{} stick-slip chattering at its Karnopp band; \
                                     held slipping until the end of the step",
                                    c + 1
                                ));
                            }
                        }
                    }
                    let before = sys.modes;
                    if sys.transition(&mut run.x) {
                        integrator.invalidate_jacobian();
                    }
                    if sys.modes.running != before.running && !sys.modes.running {
                        log.event(format!(
                            "t = {tt}: engine stalled (speed below eng_w_stall)"
                        ));
                    }
                    if events > MAX_EVENTS_PER_STEP {
                        run.status = 2;
                        return Err(ModelError(format!(
                            "more than {MAX_EVENTS_PER_STEP} mode switches in the step from \
                             t = {t} (chattering; last events {:#x})",
                            info.fired
                        )));
                    }
                }
                Err(e) => {
                    run.status = 2;
                    return Err(ModelError(format!(
                        "integration failed in the step from t = {t} to {t_end}: {e}"
                    )));
                }
            }
        }
        run.modes = sys.modes;
        refresh_outputs(vars, &mut sys, run);
        run.state_memos = sys.into_state_memos();
        Ok(StepEnd::Continue)
    }

    fn reset(&mut self) {
        self.run = None;
    }

    fn save_state(&self, w: &mut StateWriter) {
        match &self.run {
            None => w.bool(false),
            Some(run) => {
                w.bool(true);
                w.f64s(&run.x);
                let m = &run.modes;
                w.bool(m.running);
                for k in [m.engine_stop, m.front_brake, m.rear_brake] {
                    w.bool(k == Mode::Stuck);
                }
                for c in 0..2 {
                    w.bool(m.clutch[c].stuck);
                    w.i32(i32::from(m.clutch[c].break_sign));
                    w.bool(m.actuator[c] == ReducedPhase::Closed);
                }
                for f in &m.forks {
                    w.bool(f.side == gears::Side::Minus);
                    w.i32(phase_code(f.phase));
                    w.bool(f.end_stop);
                    w.bool(f.clash);
                }
                w.i32(run.status);
                w.f64s(&run.t_clutch_prev);
                let mut integ = Vec::with_capacity(IntegratorState::SAVED_LEN);
                run.integrator_state().save(&mut integ);
                w.f64s(&integ);
                w.f64s(&run.jacobian());
                for on in m.onoff {
                    w.bool(on);
                }
                w.f64s(&run.valve_delay.to_f64s());
            }
        }
    }

    fn load_state(&mut self, rd: &mut StateReader<'_>) -> Result<(), String> {
        if !rd.bool()? {
            self.run = None;
            return Ok(());
        }
        let x = rd.f64s_exact(sx::N)?;
        let mut modes = Modes::INITIAL;
        modes.running = rd.bool()?;
        let stuck = |b: bool| if b { Mode::Stuck } else { Mode::Slip };
        modes.engine_stop = stuck(rd.bool()?);
        modes.front_brake = stuck(rd.bool()?);
        modes.rear_brake = stuck(rd.bool()?);
        for c in 0..2 {
            let is_stuck = rd.bool()?;
            let sign = rd.i32()?;
            let break_sign = i8::try_from(sign.clamp(-1, 1)).unwrap_or(0);
            if sign != i32::from(break_sign) {
                return Err(format!("invalid clutch break-away sign {sign} in state"));
            }
            modes.clutch[c] = ClutchMode {
                stuck: is_stuck,
                break_sign,
            };
            modes.actuator[c] = if rd.bool()? {
                ReducedPhase::Closed
            } else {
                ReducedPhase::Fill
            };
        }
        for f in &mut modes.forks {
            let side = if rd.bool()? {
                gears::Side::Minus
            } else {
                gears::Side::Plus
            };
            let code = rd.i32()?;
            let phase = usize::try_from(code)
                .ok()
                .and_then(|k| PHASES.get(k).copied())
                .ok_or_else(|| format!("invalid synchronizer phase code {code} in state"))?;
            *f = fork::ForkMode {
                side,
                phase,
                end_stop: rd.bool()?,
                clash: rd.bool()?,
            };
        }
        let status = rd.i32()?;
        let t_prev = rd.f64s_exact(2)?;
        let integ = rd.f64s_exact(IntegratorState::SAVED_LEN)?;
        let state = IntegratorState::load(&integ).map_err(|e| e.to_string())?;
        // RK4 keeps no Jacobian (4 bookkeeping values), ROS34PW2 an N x N one
        let jacobian = rd.f64s_one_of(&[4, 4 + sx::N * sx::N + sx::N])?;
        for on in &mut modes.onoff {
            *on = rd.bool()?;
        }
        let valve_delay = ValveDelay::from_f64s(&rd.f64s_one_of(&ValveDelay::saved_lengths())?)?;
        // The integrator is rebuilt from the (restored) fixed parameters at the next step.
        self.run = Some(Running {
            x,
            modes,
            integrator: None,
            integrator_state: state,
            jacobian,
            status,
            t_clutch_prev: [t_prev[0], t_prev[1]],
            valve_delay,
            state_memos: StateMemos::default(),
            memo_params: u64::MAX,
        });
        Ok(())
    }
}

#[cfg(test)]
mod tests;

#[cfg(test)]
mod sparsity_tests;

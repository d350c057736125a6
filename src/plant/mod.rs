//! DctPlant: the powertrain plant of plant-model.md as an FMI model.
//!
//! Component modules are pure functions of (parameters, state, inputs); [`system`]
//! composes them into one ODE with latched discrete modes and switching functions;
//! this module runs that ODE through the integration layer over each communication
//! step and maps it to the variable store.

pub mod asperity;
pub mod clutch;
pub mod clutch_actuator_reduced;
pub mod constraints;
pub mod engine;
pub mod fluid;
pub mod fork;
pub mod gears;
pub mod hydraulic_laws;
pub mod karnopp;
pub mod line_pressure;
pub mod params;
pub mod plant_support;
pub mod synchronizer;
pub mod system;
pub mod vehicle;

use crate::fmi2::model::{
    InstantiateContext, Model, ModelError, ModelLog, StateReader, StateWriter, StepEnd, VarStore,
};
use crate::models::plant_vars::{b, i, r};
use crate::solver::{Advance, Integrator, IntegratorState, Method, Settings};
use karnopp::Mode;
use line_pressure::LinePressureInputs;
use params::{PlantParams, SolverChoice};
use system::{sx, Eval, Modes, PlantInputs, PlantSystem};

/// Events located within one communication step beyond which the step fails
/// (a chattering mode switch would otherwise never end).
const MAX_EVENTS_PER_STEP: u32 = 10_000;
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
    /// Persistent integrator state while `integrator` is not built yet.
    integrator_state: IntegratorState,
    /// Integrator status output: 0 ok, 2 failed.
    status: i32,
}

impl Running {
    fn integrator_state(&self) -> IntegratorState {
        self.integrator
            .as_ref()
            .map_or(self.integrator_state, |it| *it.state())
    }
}

pub struct Plant {
    run: Option<Running>,
}

/// Creates a plant instance (registered in `crate::models`).
pub fn create(_ctx: &InstantiateContext) -> Result<Box<dyn Model>, String> {
    Ok(Box::new(Plant { run: None }))
}

fn read_inputs(v: &VarStore) -> PlantInputs {
    let re = |k: usize| v.real.get(k).copied().unwrap_or(0.0);
    PlantInputs {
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
        atol: system::absolute_tolerances(),
        h_max: p.h_max,
        h_min: 1e-12,
        event_tol: 1e-9,
        // a chunk of MAX_ADVANCE_INTERVAL at the smallest allowed h_max / h_fixed (1e-7 s)
        max_steps: 100_000_000,
        ..Settings::default()
    }
}

/// Initial continuous state for `init_mode` 0 (standstill idle) and 1 (moving, gearbox
/// in neutral) of plant-model §8.
fn initial_state(p: &PlantParams, u: &PlantInputs) -> Result<(Vec<f64>, Modes), String> {
    if p.init_mode == 1 && p.init_gear != 0 {
        return Err(format!(
            "init_mode = 1 with init_gear = {} needs the DCT mechanics, which this plant \
             version does not have yet; use init_gear = 0 (neutral)",
            p.init_gear
        ));
    }
    let mut x = vec![0.0; sx::N];
    let w_e = if p.prescribe_speeds {
        u.tst_w_e
    } else {
        p.init_w_idle
    };
    let alpha = plant_support::clamp(u.throttle_cmd, 0.0, p.engine.alpha_max());
    x[sx::THROTTLE] = alpha;
    x[sx::W_E] = w_e;
    x[sx::P_MAN] = engine::steady_manifold_pressure(&p.engine, alpha, w_e, u.p_amb, u.t_amb);
    x[sx::T_OIL] = p.init_t_oil;

    // N217 current and pilot at their static equilibria; the pilot is limited by p_L
    let i_n217 = plant_support::clamp(u.i_n217, 0.0, p.line.pilot.i_max);
    x[sx::I_N217] = i_n217;
    let mut p_pil = line_pressure::pilot_pressure_setpoint(&p.line.pilot, i_n217);
    let rho = fluid::density(&p.fluid, p.init_t_oil);
    for _ in 0..3 {
        let line = line_pressure::solve_line_pressure(
            &p.line,
            &LinePressureInputs {
                w_e,
                p_pil,
                consumer_flow: 0.0,
                rho,
            },
        );
        p_pil = p_pil.min(line.p_line.max(0.0));
    }
    x[sx::P_PIL] = p_pil;

    if p.init_mode == 1 {
        let v0 = p.init_speed;
        let w = v0 / p.vehicle.r_w;
        x[sx::V] = v0;
        x[sx::W_W] = w;
        x[sx::W_D] = w;
        if !p.rigid_vehicle {
            let t_spin = if p.verification {
                0.0
            } else {
                p.driveline.c_d0 * w.tanh() + p.driveline.c_d1 * w
            };
            x[sx::THETA_HS] = -t_spin / p.driveline.k_hs;
        }
    }

    let mut modes = Modes::INITIAL;
    modes.running = p.prescribe_speeds || w_e >= p.engine.w_stall;
    // fuel film and lagged torque at their equilibria for the start conditions, and the
    // acceleration lag at the start acceleration (two passes: each settles the next)
    let mut dx = vec![0.0; sx::N];
    for _ in 0..3 {
        let sys = PlantSystem { p, u, modes };
        let e = sys.evaluate(&x, &mut dx);
        x[sx::FUEL_FILM] = p.engine.x_wall * e.eng.mdot_fi * e.eng.tau_f;
        x[sx::T_IG_LAG] = e.eng.t_ig_target;
        x[sx::A_X_LAG] = e.dv;
    }
    let sys = PlantSystem { p, u, modes };
    let modes = sys.modes_for(&x);
    if x.iter().any(|v| !v.is_finite()) {
        return Err("the initial state is not finite for these parameters".into());
    }
    Ok((x, modes))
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

    set(r::dct_w_diff, x[sx::W_D]);
    set(r::dct_w_wheel, x[sx::W_W]);
    set(r::dct_dw_diff, e.dw_d);
    set(r::dct_T_halfshaft, e.t_hs);

    set(r::hyd_p_line, e.p_line);
    set(r::hyd_T_pump, e.t_pump);
    set(r::hyd_Q_pump, e.q_pump);
    set(r::hyd_p_pilot, x[sx::P_PIL]);
    set(r::hyd_i_act_N217, x[sx::I_N217]);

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
    let stored = 0.5 * d.j_e * e.w_e * e.w_e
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
    set_i(i::dct_gear_1, 0);
    set_i(i::dct_gear_2, 0);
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
    set_b(b::dct_tieup_fault, false);
}

fn refresh_outputs(v: &mut VarStore, p: &PlantParams, u: &PlantInputs, run: &Running) {
    let sys = PlantSystem {
        p,
        u,
        modes: run.modes,
    };
    let mut dx = [0.0; sx::N];
    let e = sys.evaluate(&run.x, &mut dx);
    write_outputs(v, p, &run.x, &e, run);
}

impl Model for Plant {
    fn initialize(
        &mut self,
        vars: &mut VarStore,
        _t0: f64,
        _log: &mut ModelLog,
    ) -> Result<(), ModelError> {
        let p = PlantParams::from_store(vars).map_err(ModelError)?;
        let u = read_inputs(vars);
        let (x, modes) = initial_state(&p, &u).map_err(ModelError)?;
        let integrator = Integrator::new(integrator_settings(&p), sx::N)
            .map_err(|e| ModelError(format!("solver settings: {e}")))?;
        let run = Running {
            x,
            modes,
            integrator: Some(integrator),
            integrator_state: IntegratorState::default(),
            status: 0,
        };
        refresh_outputs(vars, &p, &u, &run);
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
        let p = PlantParams::from_store(vars).map_err(ModelError)?;
        let u = read_inputs(vars);
        if p.prescribe_speeds {
            run.x[sx::W_E] = u.tst_w_e;
        }
        if run.integrator.is_none() {
            let mut it = Integrator::new(integrator_settings(&p), sx::N)
                .map_err(|e| ModelError(format!("solver settings: {e}")))?;
            it.set_state(run.integrator_state);
            run.integrator = Some(it);
        }
        let Some(integrator) = run.integrator.as_mut() else {
            return Err(ModelError("integrator unavailable".into()));
        };
        let t_end = t + h;
        let mut tt = t;
        let mut t_chunk = t_end.min(t + MAX_ADVANCE_INTERVAL);
        let mut sys = PlantSystem {
            p: &p,
            u: &u,
            modes: run.modes,
        };
        sys.modes = sys.modes_for(&run.x);
        let mut events = 0u32;
        loop {
            match integrator.advance(&mut sys, &mut tt, &mut run.x, t_chunk) {
                Ok(Advance::Reached) if t_chunk >= t_end => break,
                Ok(Advance::Reached) => {
                    t_chunk = t_end.min(tt + MAX_ADVANCE_INTERVAL);
                    sys.modes = sys.modes_for(&run.x);
                }
                Ok(Advance::Event(info)) => {
                    events += 1;
                    let before = sys.modes;
                    sys.modes = sys.modes_for(&run.x);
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
        refresh_outputs(vars, &p, &u, run);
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
                w.bool(run.modes.running);
                for m in [
                    run.modes.engine_stop,
                    run.modes.front_brake,
                    run.modes.rear_brake,
                ] {
                    w.bool(m == Mode::Stuck);
                }
                w.i32(run.status);
                let mut integ = Vec::with_capacity(IntegratorState::SAVED_LEN);
                run.integrator_state().save(&mut integ);
                w.f64s(&integ);
            }
        }
    }

    fn load_state(&mut self, rd: &mut StateReader<'_>) -> Result<(), String> {
        if !rd.bool()? {
            self.run = None;
            return Ok(());
        }
        let x = rd.f64s_exact(sx::N)?;
        let running = rd.bool()?;
        let mut stuck = [Mode::Slip; 3];
        for m in &mut stuck {
            if rd.bool()? {
                *m = Mode::Stuck;
            }
        }
        let status = rd.i32()?;
        let integ = rd.f64s_exact(IntegratorState::SAVED_LEN)?;
        let state = IntegratorState::load(&integ).map_err(|e| e.to_string())?;
        // The integrator is rebuilt from the (restored) fixed parameters at the next step.
        self.run = Some(Running {
            x,
            modes: Modes {
                running,
                engine_stop: stuck[0],
                front_brake: stuck[1],
                rear_brake: stuck[2],
            },
            integrator: None,
            integrator_state: state,
            status,
        });
        Ok(())
    }
}

#[cfg(test)]
mod tests;

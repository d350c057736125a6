//! The plant's ODE system: state layout, latched discrete modes, the right-hand side,
//! the switching functions and the outputs — composed from the component modules.
//!
//! Bodies (plant-model §4.3 with the gearbox in neutral, §5.2): engine + clutch drum
//! (ω_e), differential carrier (ω_d), half-shaft twist θ_hs, driven wheels (ω_w),
//! vehicle body (v, κ, x). Engine states of §3, the reduced line-pressure model of §6.1
//! (N217 current and pilot, quasi-static regulator), the sump temperature of §4.6, and
//! the energy integrals of §9.2 as quadrature states.
//!
//! Karnopp elements (§4.5 pattern) with latched modes: the front brake on ω_w, the rear
//! brake on v, and the engine's no-reverse limit on ω_e (static limit = friction and
//! pumping torque at zero speed plus the accessory torque). Modes only change at located
//! events, so the right-hand side is smooth inside every integrator step.

use super::engine::{self, EngineInputs, EngineOutputs, EngineState};
use super::fluid;
use super::karnopp::{self, Mode};
use super::line_pressure::{self, LinePressureInputs, PilotState};
use super::params::PlantParams;
use super::vehicle;
use crate::solver::OdeSystem;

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
    pub const N: usize = 26;
}

/// Absolute tolerances per state class (plant-model §8).
pub fn absolute_tolerances() -> Vec<f64> {
    let mut atol = vec![0.0; sx::N];
    atol[sx::THROTTLE] = 1e-6;
    atol[sx::P_MAN] = 10.0;
    atol[sx::FUEL_FILM] = 1e-9;
    atol[sx::T_IG_LAG] = 1e-3;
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
    atol
}

/// Karnopp band of the engine's no-reverse limit [rad/s].
pub const ENGINE_STOP_BAND: f64 = 0.1;
/// Baumgarte time constant of the Karnopp holds (plant-model §4.5, τ_B) [s].
pub const TAU_BAUMGARTE: f64 = 0.01;
/// Time constant of the load-transfer acceleration lag [s].
pub const TAU_AX: f64 = 0.02;

/// Inputs held constant over a communication step (zero-order hold).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantInputs {
    pub throttle_cmd: f64,
    pub spark_adv_deg: f64,
    pub lambda_cmd: f64,
    pub fuel_cmd: f64,
    pub fuel_cut: bool,
    pub i_n217: f64,
    pub grade: f64,
    pub brake_torque_cmd: f64,
    pub mu_scale: f64,
    pub wind_speed: f64,
    pub p_amb: f64,
    pub t_amb: f64,
    pub t_coolant: f64,
    pub tst_w_e: f64,
}

/// Discrete modes, latched between events.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Modes {
    /// Combustion on (cleared at stall, never set again: no starter).
    pub running: bool,
    pub engine_stop: Mode,
    pub front_brake: Mode,
    pub rear_brake: Mode,
}

impl Modes {
    pub const INITIAL: Modes = Modes {
        running: true,
        engine_stop: Mode::Slip,
        front_brake: Mode::Slip,
        rear_brake: Mode::Slip,
    };
}

/// Everything computed at one evaluation (derivatives and outputs).
#[derive(Debug, Clone, Copy, Default)]
pub struct Eval {
    pub eng: EngineOutputs,
    pub spark_used: f64,
    pub w_e: f64,
    pub dw_e: f64,
    pub t_e: f64,
    pub t_pump: f64,
    pub p_line: f64,
    pub q_pump: f64,
    pub dw_d: f64,
    pub dw_w: f64,
    pub dv: f64,
    pub t_hs: f64,
    pub t_spin_d: f64,
    pub f_x: f64,
    pub f_z_front: f64,
    pub f_aero: f64,
    pub f_roll: f64,
    pub f_grade: f64,
    pub t_brake_front: f64,
    pub f_brake_rear: f64,
    /// Driving torque on the engine body other than friction (for the no-reverse limit).
    pub eng_t_active: f64,
    /// Static limit of the engine's no-reverse hold.
    pub eng_t_static: f64,
    pub wheel_t_other: f64,
    pub body_f_other: f64,
    pub front_capacity: f64,
    pub rear_capacity: f64,
    pub rigid_inertia: f64,
    pub rigid_t_other: f64,
}

/// The plant ODE for one communication step: parameters, held inputs, latched modes.
pub struct PlantSystem<'a> {
    pub p: &'a PlantParams,
    pub u: &'a PlantInputs,
    pub modes: Modes,
}

/// Number of switching functions.
pub const N_EVENTS: usize = 9;

impl PlantSystem<'_> {
    /// Engine speed in effect (prescribed by the test harness or the state).
    fn engine_speed(&self, x: &[f64]) -> f64 {
        if self.p.prescribe_speeds {
            self.u.tst_w_e
        } else {
            x[sx::W_E]
        }
    }

    /// Evaluates the whole plant at state `x`; writes the derivatives into `dx`.
    pub fn evaluate(&self, x: &[f64], dx: &mut [f64]) -> Eval {
        let p = self.p;
        let u = self.u;
        let mut e = Eval::default();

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
        let (ed, eo) = engine::evaluate(
            &p.engine,
            &eng_state,
            &EngineInputs {
                throttle_cmd: u.throttle_cmd,
                spark_adv_deg: spark,
                lambda_cmd: u.lambda_cmd,
                fuel_cmd: u.fuel_cmd,
                fuel_mode: p.fuel_mode,
                fuel_cut: u.fuel_cut,
                running: self.modes.running,
                w_e,
                p_amb: u.p_amb,
                t_amb: u.t_amb,
            },
        );
        dx[sx::THROTTLE] = ed.d_throttle_angle;
        dx[sx::P_MAN] = ed.d_p_man;
        dx[sx::FUEL_FILM] = ed.d_m_fuel_film;
        dx[sx::T_IG_LAG] = ed.d_t_ig_lag;

        // ---- pump and line pressure (§6.1, reduced) ----
        let t_oil = x[sx::T_OIL];
        let rho = fluid::density(&p.fluid, t_oil);
        let line = line_pressure::solve_line_pressure(
            &p.line,
            &LinePressureInputs {
                w_e,
                p_pil: x[sx::P_PIL],
                consumer_flow: 0.0,
                rho,
            },
        );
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
        let t_pump = line.pump_torque;

        // ---- engine body with the no-reverse limit (§3.4, §4.5) ----
        let j_e = p.driveline.j_e;
        let t_friction_smooth = eo.t_fp + eo.t_acc;
        let t_active = eo.t_ind - t_pump;
        let t_static = engine::friction_breakaway_torque(&p.engine, x[sx::P_MAN]);
        let (dw_e, t_e) = if p.prescribe_speeds {
            (0.0, eo.t_e)
        } else if self.modes.engine_stop == Mode::Stuck {
            // held at rest: the friction supplies what keeps the crank still
            let t_hold = t_active + j_e * w_e / TAU_BAUMGARTE;
            let dw = (t_active - t_hold) / j_e;
            (dw, eo.t_ind - t_hold)
        } else {
            ((eo.t_ind - t_friction_smooth - t_pump) / j_e, eo.t_e)
        };
        dx[sx::W_E] = dw_e;

        // ---- driveline and vehicle (§4.3 in neutral, §5.2) ----
        let vp = &p.vehicle;
        let dp = &p.driveline;
        let (w_d, theta, w_w, v, kappa) = (
            x[sx::W_D],
            x[sx::THETA_HS],
            x[sx::W_W],
            x[sx::V],
            x[sx::KAPPA],
        );
        let t_spin_d = if p.verification {
            0.0
        } else {
            dp.c_d0 * w_d.tanh() + dp.c_d1 * w_d
        };
        let f_aero = vehicle::aero_drag(vp, vp.rho_air, v, u.wind_speed);
        let f_roll = vehicle::rolling_resistance(vp, u.grade, v);
        let f_grade = vehicle::grade_force(vp, u.grade);
        let brakes = vehicle::brake_split(vp, u.brake_torque_cmd);
        let m_v = vehicle::effective_body_mass(vp);
        let loads = vehicle::axle_loads(vp, u.grade, x[sx::A_X_LAG]);

        let (dw_d, dtheta, dw_w, dv, dkappa);
        let (t_hs, f_x, t_bf, f_br);
        if p.rigid_vehicle {
            // one rigid body on ω_w: differential, wheels and vehicle (§5.3)
            let j_tot = dp.j_d + dp.j_w + m_v * vp.r_w * vp.r_w;
            let t_other = -t_spin_d - vp.r_w * (f_aero + f_roll + f_grade);
            let cap = brakes.front_torque + vp.r_w * brakes.rear_force;
            let t_b = karnopp::friction_torque(
                self.modes.front_brake,
                w_w,
                t_other,
                cap,
                j_tot,
                TAU_BAUMGARTE,
            );
            let acc = (t_other - t_b) / j_tot;
            let share = if cap > 0.0 {
                brakes.front_torque / cap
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
            // torque through the (rigid) half-shafts: differential balance in neutral
            t_hs = -(dp.j_d * acc + t_spin_d);
            f_x = m_v * dv + f_aero + f_roll + f_grade + f_br;
            e.rigid_inertia = j_tot;
            e.rigid_t_other = t_other;
            e.front_capacity = cap;
        } else {
            t_hs = dp.k_hs * theta + dp.c_hs * (w_d - w_w);
            f_x = vehicle::tyre_force(vp, u.mu_scale, loads.front, kappa, w_w, v);
            let wheel_other = t_hs - vp.r_w * f_x;
            t_bf = karnopp::friction_torque(
                self.modes.front_brake,
                w_w,
                wheel_other,
                brakes.front_torque,
                dp.j_w,
                TAU_BAUMGARTE,
            );
            let body_other = f_x - f_aero - f_roll - f_grade;
            f_br = karnopp::friction_torque(
                self.modes.rear_brake,
                v,
                body_other,
                brakes.rear_force,
                m_v,
                TAU_BAUMGARTE,
            );
            dw_d = (-t_hs - t_spin_d) / dp.j_d;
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

        // ---- sump temperature (§4.6): spin losses and all pump work end up as heat ----
        let p_spin = t_spin_d * w_d;
        let p_pump = t_pump * w_e;
        dx[sx::T_OIL] = (p_spin + p_pump - p.sump.g_hx * (t_oil - u.t_coolant)) / p.sump.c_oil;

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
        dx[sx::E_BRAKE] = t_bf * w_w + f_br * v;
        dx[sx::E_AERO] = f_aero * v;
        dx[sx::E_ROLL] = f_roll * v;
        dx[sx::E_GRADE] = f_grade * v;

        e.eng = eo;
        e.spark_used = spark;
        e.w_e = w_e;
        e.dw_e = dw_e;
        e.t_e = t_e;
        e.t_pump = t_pump;
        e.p_line = line.p_line;
        e.q_pump = line.q_pump;
        e.dw_d = dw_d;
        e.dw_w = dw_w;
        e.dv = dv;
        e.t_hs = t_hs;
        e.t_spin_d = t_spin_d;
        e.f_x = f_x;
        e.f_z_front = loads.front;
        e.f_aero = f_aero;
        e.f_roll = f_roll;
        e.f_grade = f_grade;
        e.t_brake_front = t_bf;
        e.f_brake_rear = f_br;
        e.eng_t_active = t_active;
        e.eng_t_static = t_static;
        e
    }

    /// The modes the state calls for (evaluated at the start of every integration
    /// interval and after every located event).
    pub fn modes_for(&self, x: &[f64]) -> Modes {
        let mut scratch = [0.0; sx::N];
        let e = self.evaluate(x, &mut scratch);
        let p = self.p;
        let w_e = e.w_e;
        let running = self.modes.running && (p.prescribe_speeds || w_e >= p.engine.w_stall);
        let engine_stop = if !p.prescribe_speeds
            && w_e < ENGINE_STOP_BAND
            && e.eng_t_active + p.driveline.j_e * w_e / TAU_BAUMGARTE <= e.eng_t_static
        {
            Mode::Stuck
        } else {
            Mode::Slip
        };
        let (front_brake, rear_brake) = if p.rigid_vehicle {
            (
                karnopp::mode_for(
                    x[sx::W_W],
                    p.vehicle.w_k_b,
                    e.rigid_t_other,
                    e.front_capacity,
                    e.rigid_inertia,
                    TAU_BAUMGARTE,
                ),
                Mode::Slip,
            )
        } else {
            (
                karnopp::mode_for(
                    x[sx::W_W],
                    p.vehicle.w_k_b,
                    e.wheel_t_other,
                    e.front_capacity,
                    p.driveline.j_w,
                    TAU_BAUMGARTE,
                ),
                karnopp::mode_for(
                    x[sx::V],
                    p.vehicle.v_k_b,
                    e.body_f_other,
                    e.rear_capacity,
                    vehicle::effective_body_mass(&p.vehicle),
                    TAU_BAUMGARTE,
                ),
            )
        };
        Modes {
            running,
            engine_stop,
            front_brake,
            rear_brake,
        }
    }

    fn switching(&self, x: &[f64], g: &mut [f64]) {
        let mut scratch = [0.0; sx::N];
        let e = self.evaluate(x, &mut scratch);
        let p = self.p;
        g.fill(1.0);
        if self.modes.running && !p.prescribe_speeds {
            g[0] = e.w_e - p.engine.w_stall;
        }
        if !p.prescribe_speeds {
            g[1] = e.w_e - ENGINE_STOP_BAND;
            g[2] = e.eng_t_static - (e.eng_t_active + p.driveline.j_e * e.w_e / TAU_BAUMGARTE);
        }
        let (w_other, inertia) = if p.rigid_vehicle {
            (e.rigid_t_other, e.rigid_inertia)
        } else {
            (e.wheel_t_other, p.driveline.j_w)
        };
        let [a, b] = karnopp::stick_event_functions(
            x[sx::W_W],
            p.vehicle.w_k_b,
            w_other,
            e.front_capacity,
            inertia,
            TAU_BAUMGARTE,
        );
        g[3] = a;
        g[4] = b;
        if !p.rigid_vehicle {
            let [a, b] = karnopp::stick_event_functions(
                x[sx::V],
                p.vehicle.v_k_b,
                e.body_f_other,
                e.rear_capacity,
                vehicle::effective_body_mass(&p.vehicle),
                TAU_BAUMGARTE,
            );
            g[5] = a;
            g[6] = b;
        }
        // lean misfire switches the burned fuel off (§3.3)
        if self.modes.running {
            g[7] = p.engine.lambda_max - e.eng.lambda;
        }
        // regulator leaves / reaches regulation: kinks only, no event needed; slot kept
        // for the dump edge reaching its stop (derivative discontinuity of p_L)
        g[8] = 1.0;
    }
}

impl OdeSystem for PlantSystem<'_> {
    fn dim(&self) -> usize {
        sx::N
    }

    fn rhs(&mut self, _t: f64, x: &[f64], dxdt: &mut [f64]) {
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

    fn is_quadrature(&self, j: usize) -> bool {
        j == sx::X_V || (sx::E_FUEL..=sx::E_GRADE).contains(&j)
    }
}

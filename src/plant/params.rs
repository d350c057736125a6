//! The plant's parameter set, read from the FMI variable store (plant-model §3.5, §4.2,
//! §5.4, §6.1, §4.6 fluid, §9.3 switches). Fixed parameters only change before
//! initialisation; tunable ones are re-read at every communication step.

use super::engine::{EngineParams, FuelMode};
use super::fluid::FluidParams;
use super::line_pressure::LinePressureParams;
use super::vehicle::{RoadSurface, VehicleParams};
use crate::fmi2::model::VarStore;
use crate::models::plant_vars::{b, i, r};

/// Rotational parameters of the driveline in neutral (§4.2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DrivelineParams {
    /// Engine-side inertia J_e (crank, DMF, clutch drum, pump rotor) [kg·m²].
    pub j_e: f64,
    /// Differential and reflected output shafts J_d [kg·m²].
    pub j_d: f64,
    /// Driven wheels J_w [kg·m²].
    pub j_w: f64,
    /// Half-shaft stiffness k_hs [N·m/rad] and damping c_hs [N·m·s/rad].
    pub k_hs: f64,
    pub c_hs: f64,
    /// Differential spin loss c_d0 tanh(w_d/1) + c_d1 w_d (zero in the verification profile).
    pub c_d0: f64,
    pub c_d1: f64,
}

/// Sump thermal node (§4.6).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SumpParams {
    pub c_oil: f64,
    pub g_hx: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SolverChoice {
    /// L-stable implicit Rosenbrock with error control.
    Implicit,
    /// Fixed-step explicit RK4.
    ExplicitRk4,
}

/// Everything the plant equations need.
#[derive(Debug, Clone, PartialEq)]
pub struct PlantParams {
    pub engine: EngineParams,
    pub vehicle: VehicleParams,
    pub driveline: DrivelineParams,
    pub line: LinePressureParams,
    pub fluid: FluidParams,
    pub sump: SumpParams,
    /// `profile` = 1: verification (no spin losses).
    pub verification: bool,
    /// `vehicle_level` = 0: rigid tyre and half-shafts (§5.3).
    pub rigid_vehicle: bool,
    pub fuel_mode: FuelMode,
    pub spark_from_mbt: bool,
    pub spark_reserve_deg: f64,
    pub prescribe_speeds: bool,
    pub init_mode: i32,
    pub init_gear: i32,
    pub init_preselect: i32,
    pub init_speed: f64,
    pub init_t_oil: f64,
    pub init_w_idle: f64,
    pub solver: SolverChoice,
    pub rtol: f64,
    pub h_max: f64,
    pub h_fixed: f64,
}

fn enum_value(
    name: &str,
    value: i32,
    allowed: std::ops::RangeInclusive<i32>,
) -> Result<i32, String> {
    if allowed.contains(&value) {
        Ok(value)
    } else {
        Err(format!("{name} = {value} is not one of {allowed:?}"))
    }
}

impl PlantParams {
    /// Reads and checks the parameter set (ranges were checked when the host set them;
    /// this checks combinations and model-level validity).
    pub fn from_store(v: &VarStore) -> Result<Self, String> {
        let re = |k: usize| v.real.get(k).copied().unwrap_or(f64::NAN);
        let int = |k: usize| v.int.get(k).copied().unwrap_or(i32::MIN);
        let boolean = |k: usize| v.boolean.get(k).copied().unwrap_or(false);

        let mut engine = EngineParams {
            v_d: re(r::eng_V_d),
            r_c: re(r::eng_r_c),
            v_m: re(r::eng_V_m),
            d_th: re(r::eng_D_th),
            alpha_0: re(r::eng_alpha_0),
            a_leak: re(r::eng_A_leak),
            c_d_th: re(r::eng_C_d_th),
            tau_th: re(r::eng_tau_th),
            alpha_rate_max: re(r::eng_alpha_rate_max),
            kappa: re(r::eng_kappa),
            r_gas: re(r::eng_R),
            t_m: re(r::eng_T_m),
            p_ex: re(r::eng_p_ex),
            a0: re(r::eng_a0),
            a1: re(r::eng_a1),
            a2: re(r::eng_a2),
            afr_s: re(r::eng_AFR_s),
            q_lhv: re(r::eng_Q_LHV),
            eta_ig: re(r::eng_eta_ig),
            c_sigma: re(r::eng_c_sigma),
            lambda_max: re(r::eng_lambda_max),
            x_wall: re(r::eng_X),
            tau_f0: re(r::eng_tau_f0),
            tau_f_slope: re(r::eng_tau_f_slope),
            tau_f_min: re(r::eng_tau_f_min),
            dtheta_ip: re(r::eng_dtheta_ip),
            w_stall: re(r::eng_w_stall),
            t_acc: re(r::eng_T_acc),
            eps_pi: re(r::eng_eps_Pi),
            fmep0: re(r::eng_fmep0),
            fmep1: re(r::eng_fmep1),
            fmep2: re(r::eng_fmep2),
            w_eps: re(r::eng_w_eps),
            ..EngineParams::default()
        };
        engine.throttle_actuator = true;
        engine.validate().map_err(|e| e.to_string())?;

        let road_surface = RoadSurface::from_index(int(i::road_surface))
            .ok_or_else(|| format!("road_surface = {} is not 0..3", int(i::road_surface)))?;
        let vehicle = VehicleParams {
            mass: re(r::veh_m),
            r_w: re(r::veh_r_w),
            c_d: re(r::veh_C_d),
            a_f: re(r::veh_A_f),
            rho_air: re(r::veh_rho_air),
            c_rr: re(r::veh_C_rr),
            v_rr: re(r::veh_v_rr),
            wheelbase: re(r::veh_L),
            l_f: re(r::veh_l_f),
            h_cg: re(r::veh_h_cg),
            sigma_kappa: re(r::veh_sigma_kappa),
            c_low: re(r::veh_c_low),
            v_low: re(r::veh_v_low),
            beta_b: re(r::veh_beta_b),
            t_b_max: re(r::veh_T_b_max),
            g: re(r::veh_g),
            j_nd: re(r::dct_J_nd),
            j_w: re(r::dct_J_w),
            w_k_b: re(r::veh_w_K_b),
            v_k_b: re(r::veh_v_K_b),
            road_surface,
        };
        vehicle.validate().map_err(|e| e.to_string())?;

        let driveline = DrivelineParams {
            j_e: re(r::dct_J_e),
            j_d: re(r::dct_J_d),
            j_w: re(r::dct_J_w),
            k_hs: re(r::dct_k_hs),
            c_hs: re(r::dct_c_hs),
            c_d0: re(r::dct_c_d0),
            c_d1: re(r::dct_c_d1),
        };

        let mut line = LinePressureParams::default();
        line.pump.d_p = re(r::hyd_D_p);
        line.pump.k_pl = re(r::hyd_K_pl);
        line.pump.eta_hm = re(r::hyd_eta_hm);
        line.pump.t_p0 = re(r::hyd_T_p0);
        line.regulator.f_r0 = re(r::hyd_F_r0);
        line.regulator.k_r = re(r::hyd_k_r);
        line.regulator.a_fb = re(r::hyd_A_fb_r);
        line.regulator.a_pil = re(r::hyd_A_pil_r);
        line.regulator.w_r = re(r::hyd_w_r);
        line.regulator.x_lap = re(r::hyd_x_lap_r);
        line.regulator.x_r_max = re(r::hyd_x_r_max);
        line.regulator.k_ffc = re(r::hyd_k_ffc);
        line.regulator.c_d = re(r::hyd_C_d_spool);
        line.pilot.p_pil_max = re(r::hyd_p_pil_max);
        line.pilot.i_0 = re(r::hyd_i0_N217);
        line.pilot.di_span = re(r::hyd_di_N217);
        line.pilot.w_n = re(r::hyd_wn_N217);
        line.pilot.zeta = re(r::hyd_zeta_N217);
        line.pilot.tau_i = re(r::hyd_tau_i);
        line.validate().map_err(|e| e.to_string())?;
        if line.regulator.x_lap >= line.regulator.x_r_max {
            return Err(format!(
                "hyd_x_lap_r = {} must be below hyd_x_r_max = {}",
                line.regulator.x_lap, line.regulator.x_r_max
            ));
        }

        let fluid = FluidParams {
            a_walther: re(r::oil_A_W),
            b_walther: re(r::oil_B_W),
            rho15: re(r::oil_rho_15),
            alpha_rho: re(r::oil_alpha_rho),
            ..FluidParams::default()
        };
        fluid.validate().map_err(|e| e.to_string())?;

        if re(r::veh_l_f) >= re(r::veh_L) {
            return Err(format!(
                "veh_l_f = {} must be shorter than the wheelbase veh_L = {}",
                re(r::veh_l_f),
                re(r::veh_L)
            ));
        }

        let profile = enum_value("profile", int(i::profile), 0..=1)?;
        let vehicle_level = enum_value("vehicle_level", int(i::vehicle_level), 0..=1)?;
        let fuel_mode = FuelMode::from_index(int(i::eng_fuel_mode))
            .ok_or_else(|| format!("eng_fuel_mode = {} is not 0 or 1", int(i::eng_fuel_mode)))?;
        let spark_mode = enum_value("eng_spark_mode", int(i::eng_spark_mode), 0..=1)?;
        let solver = match enum_value("solver", int(i::solver), 0..=1)? {
            0 => SolverChoice::Implicit,
            _ => SolverChoice::ExplicitRk4,
        };

        Ok(Self {
            engine,
            vehicle,
            driveline,
            line,
            fluid,
            sump: SumpParams {
                c_oil: re(r::oil_C_oil),
                g_hx: re(r::oil_G_hx),
            },
            verification: profile == 1,
            rigid_vehicle: vehicle_level == 0,
            fuel_mode,
            spark_from_mbt: spark_mode == 1,
            spark_reserve_deg: re(r::eng_spark_reserve),
            prescribe_speeds: boolean(b::mech_prescribe_speeds),
            init_mode: enum_value("init_mode", int(i::init_mode), 0..=1)?,
            init_gear: int(i::init_gear),
            init_preselect: int(i::init_preselect),
            init_speed: re(r::init_speed),
            init_t_oil: re(r::init_T_oil),
            init_w_idle: re(r::init_w_idle),
            solver,
            rtol: re(r::solver_rtol),
            h_max: re(r::solver_h_max),
            h_fixed: re(r::solver_h_fixed),
        })
    }
}

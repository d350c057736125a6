//! Reads DctPlant's parameter set ([`PlantParams`]) from the FMI variable store and checks
//! it: ranges were checked when the host set the values; this checks combinations and
//! model-level validity and answers with a message naming the parameters.

use super::plant_vars::{b, i, r};
use crate::fmi2::model::VarStore;
use crate::plant::clutch::{ClutchLevel, ClutchParams, FrictionSet, StribeckParams};
use crate::plant::clutch_actuator_reduced::ReducedActuatorParams;
use crate::plant::engine::{EngineModel, EngineParams, FuelMode};
use crate::plant::fluid::FluidParams;
use crate::plant::fork::{ForkParams, SynCmdMode, ValveRouting};
use crate::plant::gears::{Gear, GearTable, Side};
use crate::plant::hydraulics::{
    CircuitParams, ClutchValveFullParams, HydraulicsParams, LineDynamicsParams, N217PhysicalParams,
    Routing, SynHydParams,
};
use crate::plant::line_pressure::LinePressureParams;
use crate::plant::params::{
    ClutchValveParams, DrivelineParams, GearboxParams, PlantParams, SolverChoice, SumpParams,
};
use crate::plant::synchronizer::SyncParams;
use crate::plant::vehicle::{RoadSurface, VehicleParams};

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
        engine.model = match enum_value("eng_model", int(i::eng_model), 0..=1)? {
            0 => EngineModel::MeanValue,
            _ => EngineModel::CrossleyCook,
        };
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
        let gears = GearTable {
            i_k: [
                re(r::dct_i_1),
                re(r::dct_i_2),
                re(r::dct_i_3),
                re(r::dct_i_4),
                re(r::dct_i_5),
                re(r::dct_i_6),
                re(r::dct_i_R),
            ],
            i_f_a: re(r::dct_i_fA),
            i_f_b: re(r::dct_i_fB),
            ..GearTable::default()
        };
        gears.validate().map_err(|e| e.to_string())?;
        let gearbox = GearboxParams {
            gears,
            j_s: [re(r::dct_J_1), re(r::dct_J_2)],
            eta_mesh: if profile == 1 {
                1.0
            } else {
                re(r::dct_eta_mesh)
            },
            c_s0: re(r::dct_c_s0),
            c_s1: re(r::dct_c_s1),
            tau_b: re(r::dct_tau_B),
        };
        let set_index = int(i::clutch_friction_set);
        let set = FrictionSet::from_index(set_index)
            .ok_or_else(|| format!("clutch_friction_set = {set_index} is not 0, 1 or 2"))?;
        let re_dyn = |k: usize| re(k);
        let int_dyn = |k: usize| int(k);
        let clutches = [
            clutch_params_1(&re_dyn, &int_dyn).with_friction(set, &custom_stribeck_1(&re_dyn)),
            clutch_params_2(&re_dyn, &int_dyn).with_friction(set, &custom_stribeck_2(&re_dyn)),
        ];
        for (c, cp) in clutches.iter().enumerate() {
            cp.validate()
                .map_err(|e| format!("clutch K{}: {e}", c + 1))?;
        }
        let clutch_level = ClutchLevel::from_index(int(i::clutch_level))
            .ok_or_else(|| format!("clutch_level = {} is not 0 or 1", int(i::clutch_level)))?;
        let hyd_full = enum_value("hyd_level", int(i::hyd_level), 0..=1)? == 1;
        let actuator = ReducedActuatorParams {
            a_max: re(r::hyd_A_max),
            w_c: re(r::hyd_w_c),
            zeta_c: re(r::hyd_zeta_c),
            ..ReducedActuatorParams::default()
        };
        actuator.validate().map_err(|e| e.to_string())?;
        let valves = ClutchValveParams {
            actuator,
            k_f: re(r::hyd_K_F),
            i_0: re(r::hyd_i0_N215),
            f_s0: re(r::hyd_F_s0),
            a_fb: re(r::hyd_A_fb),
            pressure_commands: {
                let mode = enum_value("clutch_cmd_mode", int(i::clutch_cmd_mode), 0..=1)?;
                if mode == 1 && hyd_full {
                    return Err(
                        "clutch_cmd_mode = 1 (pressure commands) needs hyd_level = 0; \
                                the physical valves take the currents hyd_i_N215/N216"
                            .into(),
                    );
                }
                mode == 1
            },
            q_cool_max: re(r::hyd_Q_cool_max),
            tau_cool: re(r::hyd_tau_cool),
        };
        let syn_full = enum_value("syn_level", int(i::syn_level), 0..=1)? == 1;
        let syn_cmd_mode = SynCmdMode::from_index(int(i::syn_cmd_mode))
            .ok_or_else(|| format!("syn_cmd_mode = {} is not 0 or 1", int(i::syn_cmd_mode)))?;
        if syn_full && syn_cmd_mode == SynCmdMode::Force {
            return Err(
                "syn_cmd_mode = 1 (fork force commands) needs syn_level = 0; \
                        the physical actuators take the valves hyd_u_N88..N92"
                    .into(),
            );
        }
        let sync = SyncParams {
            alpha_c: re(r::syn_alpha_c),
            mu_c: re(r::syn_mu_c),
            phi_ch: re(r::syn_phi_ch),
            mu_ch: re(r::syn_mu_ch),
            dw_ok: re(r::syn_dw_ok),
            dw_dog: re(r::syn_dw_dog),
            dw_eps: re(r::syn_dw_eps),
            s1: re(r::syn_s1),
            s2: re(r::syn_s2),
            s3: re(r::syn_s3),
            s4: re(r::syn_s4),
            f_idx: re(r::syn_F_idx),
            r_dog: re(r::syn_R_dog),
            mu_dog: re(r::syn_mu_dog),
            eps_s: re(r::syn_eps_s),
            ..SyncParams::default()
        };
        sync.validate().map_err(|e| e.to_string())?;
        let fork = ForkParams {
            m_f: re(r::act_m_f),
            b_f: re(r::act_b_f),
            f_c: re(r::act_F_C),
            v_eps: re(r::act_v_eps),
            f_d: re(r::act_F_d),
            x_stop: re(r::act_x_stop),
            f_max: re(r::act_F_max),
            tau_f: re(r::act_tau_F),
            a_g: re(r::act_A_g),
        };
        fork.validate_with(&sync).map_err(|e| e.to_string())?;
        let gear_param = |name: &str, k: i32| -> Result<Option<Gear>, String> {
            if k == 0 {
                Ok(None)
            } else {
                Gear::from_number(k)
                    .map(Some)
                    .ok_or_else(|| format!("{name} = {k} is not a gear (0, 1..6, -1)"))
            }
        };
        let init_gear = gear_param("init_gear", int(i::init_gear))?;
        let init_preselect = gear_param("init_preselect", int(i::init_preselect))?;
        if let (Some(g), Some(p)) = (init_gear, init_preselect) {
            if g.layout().input_shaft == p.layout().input_shaft {
                return Err(format!(
                    "init_preselect = {} is on the same input shaft as init_gear = {}",
                    p.number(),
                    g.number()
                ));
            }
        }
        let vehicle_level = enum_value("vehicle_level", int(i::vehicle_level), 0..=1)?;
        let fuel_mode = FuelMode::from_index(int(i::eng_fuel_mode))
            .ok_or_else(|| format!("eng_fuel_mode = {} is not 0 or 1", int(i::eng_fuel_mode)))?;
        let spark_mode = enum_value("eng_spark_mode", int(i::eng_spark_mode), 0..=1)?;
        let solver = match enum_value("solver", int(i::solver), 0..=1)? {
            0 => SolverChoice::Implicit,
            _ => SolverChoice::ExplicitRk4,
        };
        if solver == SolverChoice::ExplicitRk4 && (hyd_full || syn_full) {
            return Err(
                "solver = 1 (explicit RK4) cannot carry the physical hydraulics: \
                        set hyd_level = 0 and syn_level = 0, or use solver = 0"
                    .into(),
            );
        }
        line.regulator.k_leak_line = re(r::hyd_K_lL);
        let hyd = HydraulicsParams {
            circuit: CircuitParams {
                beta: re(r::hyd_beta_eff),
                c_d: line.regulator.c_d,
                dp_tr: re(r::hyd_dp_tr),
                k_ffc: line.regulator.k_ffc,
                ..CircuitParams::default()
            },
            line_dyn: LineDynamicsParams {
                m_r: re(r::hyd_m_r),
                b_r: re(r::hyd_b_r),
                v_l: re(r::hyd_V_L),
            },
            n217_physical: enum_value("n217_model", int(i::n217_model), 0..=1)? == 1,
            n217: N217PhysicalParams {
                m: re(r::hyd_m_N217),
                b: re(r::hyd_b_N217),
                k: re(r::hyd_k_N217),
                f_s0: re(r::hyd_F_s0_N217),
                a_fb: re(r::hyd_A_fb_N217),
                k_f: re(r::hyd_K_F_N217),
                i_0: line.pilot.i_0,
                w: re(r::hyd_w_N217),
                x_lap: re(r::hyd_x_lap_N217),
                x_max: re(r::hyd_x_max_N217),
                v_pil: re(r::hyd_V_pil),
                a_bleed: re(r::hyd_A_bleed_N217),
            },
            valve: ClutchValveFullParams {
                m_s: re(r::hyd_m_s),
                b_s: re(r::hyd_b_s),
                k_s: re(r::hyd_k_s),
                f_s0: valves.f_s0,
                a_fb: valves.a_fb,
                w: re(r::hyd_w),
                x_lap: re(r::hyd_x_lap),
                x_max: re(r::hyd_x_s_max),
                k_f: valves.k_f,
                i_0: valves.i_0,
                i_max: re(r::hyd_i_max),
                tau_i: line.pilot.tau_i,
                k_lc: re(r::hyd_K_lc),
            },
            syn: SynHydParams {
                a_s: re(r::hyd_A_s),
                a_e: re(r::hyd_A_e),
                a_s92: re(r::hyd_A_s_N92),
                a_e92: re(r::hyd_A_e_N92),
                t_d: re(r::hyd_t_d),
                tau_y: re(r::hyd_tau_y),
                m_m: re(r::hyd_m_m),
                b_m: re(r::hyd_b_m),
                k_m: re(r::hyd_k_m),
                f_m0: re(r::hyd_F_m0),
                a_m: re(r::hyd_A_m),
                x_m_max: re(r::hyd_x_m_max),
                x_m1: re(r::hyd_x_m1),
                x_m2: re(r::hyd_x_m2),
                a_mux: re(r::hyd_A_mux),
                v_92: re(r::hyd_V_92),
                a_g: fork.a_g,
                v_a0: re(r::act_V_A0),
                v_b0: re(r::act_V_B0),
                k_lp: re(r::act_K_lp),
            },
        };
        hyd.validate().map_err(|e| e.to_string())?;
        let routing = ValveRouting::default();
        let hyd_routing: Routing = routing
            .table
            .map(|row| row.map(|t| (t.fork.index(), if t.side == Side::Plus { 1 } else { -1 })));

        Ok(Self {
            engine,
            vehicle,
            driveline,
            gearbox,
            clutches,
            clutch_level,
            valves,
            sync,
            fork,
            routing,
            syn_cmd_mode,
            line,
            hyd_full,
            syn_full,
            hyd,
            hyd_routing,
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
            init_gear,
            init_preselect,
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

fn clutch_params_1(re: &dyn Fn(usize) -> f64, int: &dyn Fn(usize) -> i32) -> ClutchParams {
    ClutchParams {
        r_i: re(r::clu1_r_i),
        r_o: re(r::clu1_r_o),
        a_p: re(r::clu1_A_p),
        r_pi: re(r::clu1_r_pi),
        r_po: re(r::clu1_r_po),
        r_0: re(r::clu1_r_0),
        k_bal: re(r::clu1_k_bal),
        f_rs0: re(r::clu1_F_rs0),
        k_rs: re(r::clu1_k_rs),
        x_kiss: re(r::clu1_x_kiss),
        h_kiss: re(r::clu1_h_kiss),
        b_p: re(r::clu1_b_p),
        f_seal: re(r::clu1_F_seal),
        v_c0: re(r::clu1_V_c0),
        sigma: re(r::clu1_sigma),
        e_prime: re(r::clu1_E_prime),
        eta_s: re(r::clu1_eta_s),
        beta_s: re(r::clu1_beta_s),
        phi_perm: re(r::clu1_Phi),
        d_l: re(r::clu1_d_l),
        k_g: re(r::clu1_k_g),
        f_g: re(r::clu1_f_g),
        delta_sh: re(r::clu1_delta_sh),
        phi_f: re(r::clu1_phi_f),
        w_ae: re(r::clu1_w_ae),
        n_ae: re(r::clu1_n_ae),
        phi_0: re(r::clu1_phi_0),
        q_flood: re(r::clu1_Q_flood),
        c_s: re(r::clu1_C_s),
        r_s: re(r::clu1_R_s),
        c_pk: re(r::clu1_C_pk),
        g_0: re(r::clu1_G_0),
        g_q: re(r::clu1_g_q),
        dv_c: re(r::clu1_dV_c),
        n_s: u32::try_from(int(i::clu1_N_s)).unwrap_or(0),
        ..ClutchParams::k1()
    }
}

fn custom_stribeck_1(re: &dyn Fn(usize) -> f64) -> StribeckParams {
    StribeckParams {
        mu_s: re(r::clu1_mu_s),
        mu_k: re(r::clu1_mu_k),
        w_st: re(r::clu1_w_st),
        delta_st: re(r::clu1_delta_st),
        c_v: re(r::clu1_c_v),
        k_t: re(r::clu1_k_T),
        t_ref: re(r::clu1_T_ref),
    }
}

fn clutch_params_2(re: &dyn Fn(usize) -> f64, int: &dyn Fn(usize) -> i32) -> ClutchParams {
    ClutchParams {
        r_i: re(r::clu2_r_i),
        r_o: re(r::clu2_r_o),
        a_p: re(r::clu2_A_p),
        r_pi: re(r::clu2_r_pi),
        r_po: re(r::clu2_r_po),
        r_0: re(r::clu2_r_0),
        k_bal: re(r::clu2_k_bal),
        f_rs0: re(r::clu2_F_rs0),
        k_rs: re(r::clu2_k_rs),
        x_kiss: re(r::clu2_x_kiss),
        h_kiss: re(r::clu2_h_kiss),
        b_p: re(r::clu2_b_p),
        f_seal: re(r::clu2_F_seal),
        v_c0: re(r::clu2_V_c0),
        sigma: re(r::clu2_sigma),
        e_prime: re(r::clu2_E_prime),
        eta_s: re(r::clu2_eta_s),
        beta_s: re(r::clu2_beta_s),
        phi_perm: re(r::clu2_Phi),
        d_l: re(r::clu2_d_l),
        k_g: re(r::clu2_k_g),
        f_g: re(r::clu2_f_g),
        delta_sh: re(r::clu2_delta_sh),
        phi_f: re(r::clu2_phi_f),
        w_ae: re(r::clu2_w_ae),
        n_ae: re(r::clu2_n_ae),
        phi_0: re(r::clu2_phi_0),
        q_flood: re(r::clu2_Q_flood),
        c_s: re(r::clu2_C_s),
        r_s: re(r::clu2_R_s),
        c_pk: re(r::clu2_C_pk),
        g_0: re(r::clu2_G_0),
        g_q: re(r::clu2_g_q),
        dv_c: re(r::clu2_dV_c),
        n_s: u32::try_from(int(i::clu2_N_s)).unwrap_or(0),
        ..ClutchParams::k2()
    }
}

fn custom_stribeck_2(re: &dyn Fn(usize) -> f64) -> StribeckParams {
    StribeckParams {
        mu_s: re(r::clu2_mu_s),
        mu_k: re(r::clu2_mu_k),
        w_st: re(r::clu2_w_st),
        delta_st: re(r::clu2_delta_st),
        c_v: re(r::clu2_c_v),
        k_t: re(r::clu2_k_T),
        t_ref: re(r::clu2_T_ref),
    }
}

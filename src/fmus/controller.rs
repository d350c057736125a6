//! The FMI binding of the controller: implements the FMI layer's `Model` trait for
//! [`crate::controller::Controller`], reading sensors, driver inputs and parameters from the
//! variable store (parameters at every step, so tunables act at once) and writing the
//! commands and diagnostics back. The controller itself (`src/controller/`) never sees the
//! FMI layer.
//!
//! Inputs: the FMI layer refuses a NaN/Inf input (fmi2Error) and clamps an out-of-range one
//! onto its declared limit with one warning per variable. A sensor sitting at or beyond its
//! declared range is therefore treated as a range fault: the controller goes SAFE (both
//! clutch currents 0, fork valves off, throttle at idle).

use super::controller_vars::{b, i, r, VARIABLES};
use crate::controller::adaptation::Adaptation;
use crate::controller::model::{ClutchGeom, FrictionParams};
use crate::controller::params::Params;
use crate::controller::{Controller, Driver, Sensors};
use crate::fmi2::model::{
    InstantiateContext, Model, ModelError, ModelLog, StateReader, StateWriter, StepEnd, VarStore,
};
use crate::fmi2::vars::Causality;

/// Creates a controller instance (registered in `crate::fmus`).
pub fn create(_ctx: &InstantiateContext) -> Result<Box<dyn Model>, String> {
    Ok(Box::new(ControllerFmu::default()))
}

#[derive(Default)]
struct ControllerFmu {
    ctl: Controller,
    /// The online friction estimator (`ctl_est_mode = 1`).
    adapt: Option<Adaptation>,
    /// A restored estimator state, applied at the next step to an estimator built from the
    /// parameters then in force (like the plant's integrator after a restore).
    pending_est: Option<Vec<f64>>,
    /// The `est_*` values last written (saved with the state, so a restored instance
    /// reports them until its estimator has stepped again).
    est_view: [EstView; 2],
    /// The estimator's configuration from the parameters at initialisation (control period,
    /// engine inertia, θ_nom of both clutches), saved with the state so that a restored
    /// estimator is the same one whatever the parameters are at the restore.
    est_cfg: [f64; EST_CFG_LEN],
    t0: f64,
    initialized: bool,
    /// Sensor range fault already logged in this run.
    logged_range: bool,
}

fn re(v: &VarStore, k: usize) -> f64 {
    v.real.get(k).copied().unwrap_or(0.0)
}

fn int(v: &VarStore, k: usize) -> i32 {
    v.int.get(k).copied().unwrap_or(0)
}

fn params_from_store(v: &VarStore) -> Result<Params, String> {
    let mut p = Params::default();
    let d = &mut p.driveline;
    d.j_e = re(v, r::ctl_J_e);
    d.j_1 = re(v, r::ctl_J_1);
    d.j_2 = re(v, r::ctl_J_2);
    d.j_v = re(v, r::ctl_J_v);
    d.ratios = [
        re(v, r::ctl_R_g_1),
        re(v, r::ctl_R_g_2),
        re(v, r::ctl_R_g_3),
        re(v, r::ctl_R_g_4),
        re(v, r::ctl_R_g_5),
        re(v, r::ctl_R_g_6),
        re(v, r::ctl_R_g_R),
    ];
    d.r_w = re(v, r::ctl_r_w);
    d.m = re(v, r::ctl_m_veh);
    d.c_rr = re(v, r::ctl_C_rr);
    d.c_d = 1.0;
    d.a_f = re(v, r::ctl_CdA);
    let clutch = |nf, rm, ap, kp, cf| ClutchGeom {
        n_f: re(v, nf),
        r_m: re(v, rm),
        a_p: re(v, ap),
        p_kp: re(v, kp),
        c_cf: re(v, cf),
        t_pulse: re(v, r::ctl_t_fill_pulse),
    };
    p.clutch = [
        clutch(
            r::ctl_n_f_K1,
            r::ctl_R_m_K1,
            r::ctl_A_p_K1,
            r::ctl_P_kp_K1,
            r::ctl_c_cf_K1,
        ),
        clutch(
            r::ctl_n_f_K2,
            r::ctl_R_m_K2,
            r::ctl_A_p_K2,
            r::ctl_P_kp_K2,
            r::ctl_c_cf_K2,
        ),
    ];
    let theta = |k: [usize; 6]| FrictionParams {
        mu_s: re(v, k[0]),
        mu_k: re(v, k[1]),
        w_st: re(v, k[2]),
        delta: re(v, k[3]),
        mu_v: re(v, k[4]),
        b_v: re(v, k[5]),
    };
    p.theta_nom = [
        theta([
            r::ctl_mu_s_K1,
            r::ctl_mu_k_K1,
            r::ctl_w_st_K1,
            r::ctl_delta_K1,
            r::ctl_mu_v_K1,
            r::ctl_b_v_K1,
        ]),
        theta([
            r::ctl_mu_s_K2,
            r::ctl_mu_k_K2,
            r::ctl_w_st_K2,
            r::ctl_delta_K2,
            r::ctl_mu_v_K2,
            r::ctl_b_v_K2,
        ]),
    ];
    let e = &mut p.engine;
    e.v_d = re(v, r::ctl_eng_V_d);
    e.eta_ig = re(v, r::ctl_eng_eta_ig);
    e.c_sigma = re(v, r::ctl_eng_c_sigma);
    e.t_acc = re(v, r::ctl_eng_T_acc);
    e.t_m = re(v, r::ctl_eng_T_m);
    p.t_e_max = re(v, r::ctl_T_e_max);
    p.valve_gain = re(v, r::ctl_valve_gain);
    p.valve_i0 = re(v, r::ctl_valve_i0);
    p.ki_press = re(v, r::ctl_Ki_press);
    p.dp_corr_max = re(v, r::ctl_dp_corr_max);
    p.i_cool_base = re(v, r::ctl_i_cool_base);
    p.t_cool_on = re(v, r::ctl_T_cool_on);
    p.p_sync = re(v, r::ctl_p_sync);
    p.x_engaged = re(v, r::ctl_x_engaged);
    p.x_neutral = re(v, r::ctl_x_neutral);
    p.x_release = re(v, r::ctl_x_release);
    p.t_fork_timeout = re(v, r::ctl_t_fork_timeout);
    p.t_fill = re(v, r::ctl_t_fill);
    p.dp_fill = re(v, r::ctl_dp_fill);
    p.t_tp = re(v, r::ctl_t_tp);
    p.t_ip = re(v, r::ctl_t_ip);
    p.ip_ramp = re(v, r::ctl_ip_ramp);
    p.ip_axle_law = v.boolean.get(b::ctl_ip_axle_law).copied().unwrap_or(false);
    p.adapt_enable = v.boolean.get(b::ctl_adapt_enable).copied().unwrap_or(true);
    p.fill_adapt.enable = v.boolean.get(b::ctl_fill_adapt).copied().unwrap_or(true);
    p.est_online = match int(v, i::ctl_est_mode) {
        0 => false,
        1 => true,
        m => return Err(format!("ctl_est_mode = {m} is not 0 or 1")),
    };
    p.t_ip_max = re(v, r::ctl_t_ip_max);
    p.t_ip_stretch = re(v, r::ctl_t_ip_stretch);
    p.k_m = re(v, r::ctl_k_m);
    p.k_hold = re(v, r::ctl_k_hold);
    p.k_res = re(v, r::ctl_k_res);
    p.t_lock_ramp = re(v, r::ctl_t_lock_ramp);
    p.lock_rate = re(v, r::ctl_lock_rate);
    p.t_lock_tail = re(v, r::ctl_t_lock_tail);
    p.k_lock_rate = re(v, r::ctl_k_lock_rate);
    p.k_lock_spark = re(v, r::ctl_k_lock_spark);
    p.tp_shape = int(v, i::ctl_tp_shape);
    p.test_p_inject = re(v, r::ctl_test_p_inject);
    p.test_est_nan = v.boolean.get(b::ctl_test_est_nan).copied().unwrap_or(false);
    p.t_standby = re(v, r::ctl_t_standby);
    p.t_on_lead = re(v, r::ctl_t_on_lead);
    p.t_off_shift = re(v, r::ctl_t_off_shift);
    p.t_squeeze = re(v, r::ctl_t_squeeze);
    p.dp_squeeze = re(v, r::ctl_dp_squeeze);
    p.dp_squeeze_dn = re(v, r::ctl_dp_squeeze_dn);
    p.dp_squeeze_off = re(v, r::ctl_dp_squeeze_off);
    p.t_squeeze_off = re(v, r::ctl_t_squeeze_off);
    p.dp_fill_hold = re(v, r::ctl_dp_fill_hold);
    p.dp_land = re(v, r::ctl_dp_land);
    p.j_tp = re(v, r::ctl_j_tp);
    p.t_tp_min = re(v, r::ctl_t_tp_min);
    p.kp_slip = re(v, r::ctl_Kp_slip);
    p.ki_slip = re(v, r::ctl_Ki_slip);
    p.kp_sp = re(v, r::ctl_Kp_sp);
    p.kp_th = re(v, r::ctl_Kp_th);
    p.ki_th = re(v, r::ctl_Ki_th);
    p.dw_flare = re(v, r::ctl_dw_flare);
    p.k_damp = re(v, r::ctl_K_damp);
    p.kp_idle = re(v, r::ctl_Kp_idle);
    p.ki_idle = re(v, r::ctl_Ki_idle);
    p.fb_enable = v.boolean.get(b::ctl_fb_enable).copied().unwrap_or(true);
    if !p.fb_enable {
        // open-loop shift profiles (E2): the shift feedback loops off (§4.4)
        p.kp_slip = 0.0;
        p.ki_slip = 0.0;
        p.kp_sp = 0.0;
        p.kp_th = 0.0;
        p.ki_th = 0.0;
        p.k_damp = 0.0;
        p.k_lock_rate = 0.0;
        p.k_lock_spark = 0.0;
    }
    p.alpha_idle = re(v, r::ctl_alpha_idle);
    p.spark_reserve_idle = re(v, r::ctl_spark_reserve);
    p.w_idle = re(v, r::ctl_n_idle);
    p.t_creep = re(v, r::ctl_T_creep);
    p.n_launch0 = re(v, r::ctl_n_launch0);
    p.n_launch_slope = re(v, r::ctl_n_launch_slope);
    p.dw_close = re(v, r::ctl_dw_close);
    p.t_close = re(v, r::ctl_t_close);
    p.k_rb = re(v, r::ctl_K_rb);
    p.n_up = [
        re(v, r::ctl_n_up_0),
        re(v, r::ctl_n_up_10),
        re(v, r::ctl_n_up_20),
        re(v, r::ctl_n_up_30),
        re(v, r::ctl_n_up_50),
        re(v, r::ctl_n_up_75),
        re(v, r::ctl_n_up_100),
    ];
    p.n_dn = [
        re(v, r::ctl_n_dn_0),
        re(v, r::ctl_n_dn_10),
        re(v, r::ctl_n_dn_20),
        re(v, r::ctl_n_dn_30),
        re(v, r::ctl_n_dn_50),
        re(v, r::ctl_n_dn_75),
        re(v, r::ctl_n_dn_100),
    ];
    p.p_max = re(v, r::ctl_P_max);
    p.dp_rate = re(v, r::ctl_dP_max);
    p.p_line_min = re(v, r::ctl_P_line_min);
    p.p_line_max = re(v, r::ctl_P_line_max);
    p.f_svf = re(v, r::ctl_f_svf);
    p.zeta_svf = re(v, r::ctl_zeta_svf);
    p.validate()?;
    Ok(p)
}

const SENSOR_VARS: [usize; 13] = [
    r::eng_speed,
    r::dct_w_in1,
    r::dct_w_in2,
    r::dct_w_diff,
    r::hyd_p_c1,
    r::hyd_p_c2,
    r::hyd_p_line,
    r::eng_p_man,
    r::act_x_SF13,
    r::act_x_SF24,
    r::act_x_SF5N,
    r::act_x_SF6R,
    r::oil_T,
];

/// Sensor inputs at or beyond their declared range (names, for the log).
fn sensors_at_range_limit(v: &VarStore) -> Vec<&'static str> {
    let mut out = Vec::new();
    for def in VARIABLES.iter() {
        if def.causality != Causality::Input || !SENSOR_VARS.contains(&def.index) {
            continue;
        }
        if def.ty != crate::fmi2::vars::VarType::Real {
            continue;
        }
        let x = re(v, def.index);
        let low = def.min.is_some_and(|m| x <= m);
        let high = def.max.is_some_and(|m| x >= m);
        if low || high || !x.is_finite() {
            out.push(def.name);
        }
    }
    out
}

fn read_sensors(v: &VarStore, range_fault: bool) -> Sensors {
    Sensors {
        w_e: re(v, r::eng_speed),
        w_in: [re(v, r::dct_w_in1), re(v, r::dct_w_in2)],
        w_out: re(v, r::dct_w_diff),
        p_c: [re(v, r::hyd_p_c1), re(v, r::hyd_p_c2)],
        p_line: re(v, r::hyd_p_line),
        p_man: re(v, r::eng_p_man),
        x_fork: [
            re(v, r::act_x_SF13),
            re(v, r::act_x_SF24),
            re(v, r::act_x_SF5N),
            re(v, r::act_x_SF6R),
        ],
        oil_t: re(v, r::oil_T),
        range_fault,
    }
}

fn read_driver(v: &VarStore) -> Driver {
    Driver {
        pedal: re(v, r::drv_pedal),
        brake: re(v, r::drv_brake),
        selector: int(v, i::drv_selector),
        tip: int(v, i::drv_tip),
        shift_force: int(v, i::drv_shift_force),
    }
}

const EST_CFG_LEN: usize = 2 + 2 * 6;

fn est_cfg_of(p: &Params) -> [f64; EST_CFG_LEN] {
    let mut c = [0.0; EST_CFG_LEN];
    c[0] = p.h;
    c[1] = p.driveline.j_e;
    for (k, th) in p.theta_nom.iter().enumerate() {
        c[2 + 6 * k..8 + 6 * k]
            .copy_from_slice(&[th.mu_s, th.mu_k, th.w_st, th.delta, th.mu_v, th.b_v]);
    }
    c
}

/// `p` with the estimator configuration `c` (see [`est_cfg_of`]).
fn with_est_cfg(p: &Params, c: &[f64; EST_CFG_LEN]) -> Params {
    let mut q = p.clone();
    q.h = c[0];
    q.driveline.j_e = c[1];
    for k in 0..2 {
        let v = &c[2 + 6 * k..8 + 6 * k];
        q.theta_nom[k] = FrictionParams {
            mu_s: v[0],
            mu_k: v[1],
            w_st: v[2],
            delta: v[3],
            mu_v: v[4],
            b_v: v[5],
        };
    }
    q
}

/// The `est_*` values of one clutch (§5.3): the published μ_s, μ_k, μ_v (§4.6, at the
/// estimated surface temperature), reconstructed torque, surface temperature, valid (0/1, the
/// last window's acceptance), updates, status (§4.6), completed windows, the last window's
/// reduced model (bit 0 μ_s, bit 1 μ_v tied to μ_k, §3.6).
type EstView = [f64; 10];
const EST_VIEW_LEN: usize = 10;

/// The estimator's latest values, or the nominal set until it has run.
fn estimator_view(p: &Params, a: Option<&Adaptation>) -> [EstView; 2] {
    std::array::from_fn(|k| match a.and_then(|a| a.outputs().map(|o| (a, o))) {
        Some((a, o)) => {
            let e = &o.clutch[k];
            let pb = a.published(k);
            let th = pb.theta_now;
            [
                th.mu_s,
                th.mu_k,
                th.mu_v,
                e.torque,
                e.t_surf,
                f64::from(u8::from(e.valid)),
                e.updates as f64,
                f64::from(pb.status as u8),
                e.windows as f64,
                f64::from(u8::from(e.reduced[0]) + 2 * u8::from(e.reduced[1])),
            ]
        }
        None => {
            let th = &p.theta_nom[k];
            [th.mu_s, th.mu_k, th.mu_v, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
        }
    })
}

/// Value references of one clutch's `est_*` outputs: the reals of [`EstView`] 0..5, then
/// `est_valid`, `est_updates`, `ctl_adapt_active`, `est_windows`, `est_reduced`.
struct EstVars {
    reals: [usize; 5],
    valid: usize,
    updates: usize,
    active: usize,
    windows: usize,
    reduced: usize,
}

const EST_VARS: [EstVars; 2] = [
    EstVars {
        reals: [
            r::est_mu_s_K1,
            r::est_mu_k_K1,
            r::est_mu_v_K1,
            r::est_T_cl1,
            r::est_T_surf_K1,
        ],
        valid: b::est_valid_K1,
        updates: i::est_updates_K1,
        active: b::ctl_adapt_active_K1,
        windows: i::est_windows_K1,
        reduced: i::est_reduced_K1,
    },
    EstVars {
        reals: [
            r::est_mu_s_K2,
            r::est_mu_k_K2,
            r::est_mu_v_K2,
            r::est_T_cl2,
            r::est_T_surf_K2,
        ],
        valid: b::est_valid_K2,
        updates: i::est_updates_K2,
        active: b::ctl_adapt_active_K2,
        windows: i::est_windows_K2,
        reduced: i::est_reduced_K2,
    },
];

/// Stores `x` into slot `k` (an index from the generated tables; out of range is ignored).
fn put<T>(slots: &mut [T], k: usize, x: T) {
    if let Some(slot) = slots.get_mut(k) {
        *slot = x;
    }
}

/// A real output: non-finite values are written as 0.
fn finite_or_zero(x: f64) -> f64 {
    if x.is_finite() {
        x
    } else {
        0.0
    }
}

/// A count as an Integer output (saturated at i32::MAX).
fn count_i32(x: f64) -> i32 {
    if x >= f64::from(i32::MAX) {
        i32::MAX
    } else {
        x.max(0.0) as i32
    }
}

/// Writes the `est_*` outputs and `ctl_adapt_active_K*`.
fn write_estimator_outputs(v: &mut VarStore, view: &[EstView; 2], c: &Controller) {
    put(
        &mut v.int,
        i::est_status,
        count_i32(view[0][7].max(view[1][7])),
    );
    for (k, (e, vars)) in view.iter().zip(&EST_VARS).enumerate() {
        put(&mut v.int, vars.windows, count_i32(e[8]));
        put(&mut v.int, vars.reduced, count_i32(e[9]));
        for (&idx, &x) in vars.reals.iter().zip(e.iter()) {
            put(&mut v.real, idx, finite_or_zero(x));
        }
        put(&mut v.boolean, vars.valid, e[5] != 0.0);
        put(&mut v.boolean, vars.active, c.theta_adapt[k].is_some());
        // a count below 2^31 in practice; saturated otherwise
        let updates = if e[6] >= f64::from(i32::MAX) {
            i32::MAX
        } else {
            e[6] as i32
        };
        put(&mut v.int, vars.updates, updates);
    }
}

fn write_outputs(v: &mut VarStore, c: &Controller) {
    let o = &c.out;
    let dg = &c.diag;
    let reals = [
        (r::eng_throttle_cmd, o.throttle),
        (r::eng_spark_adv, o.spark_adv),
        (r::hyd_i_N215, o.i_clutch[0]),
        (r::hyd_i_N216, o.i_clutch[1]),
        (r::hyd_i_N217, o.i_line),
        (r::hyd_i_N218, o.i_cool),
        (r::ctl_slip_ref, dg.slip_ref),
        (r::ctl_w_eng_ref, dg.w_eng_ref),
        (r::ctl_T_ax_ref, dg.t_ax_ref),
        (r::ctl_T_ff_K1, dg.t_ff[0]),
        (r::ctl_T_ff_K2, dg.t_ff[1]),
        (r::ctl_p_ff_K1, dg.p_ff[0]),
        (r::ctl_p_ff_K2, dg.p_ff[1]),
        (r::ctl_p_fb_K1, dg.p_fb[0]),
        (r::ctl_p_fb_K2, dg.p_fb[1]),
        (r::ctl_p_cmd_K1, dg.p_cmd[0]),
        (r::ctl_p_cmd_K2, dg.p_cmd[1]),
        (r::ctl_p_cmd_line, dg.p_cmd_line),
        (r::ctl_T_e_est, dg.t_e_est),
        (r::ctl_T_red, dg.t_red),
        (r::ctl_v_veh, dg.v_veh),
        (r::est_acc_eng, dg.acc_eng),
        (r::est_acc_in1, dg.acc_in[0]),
        (r::est_acc_in2, dg.acc_in[1]),
        (r::est_acc_out, dg.acc_out),
        (r::ctl_P_kp_hat_K1, dg.kp_hat[0]),
        (r::ctl_P_kp_hat_K2, dg.kp_hat[1]),
        (r::ctl_t_pulse_K1, dg.t_pulse[0]),
        (r::ctl_t_pulse_K2, dg.t_pulse[1]),
        (r::ctl_valve_gain_K1, dg.valve_gain[0]),
        (r::ctl_valve_gain_K2, dg.valve_gain[1]),
    ];
    for (k, x) in reals {
        put(&mut v.real, k, finite_or_zero(x));
    }
    let ints = [
        (i::ctl_gear_cur, dg.gear_cur),
        (i::ctl_gear_tgt, dg.gear_tgt),
        (i::ctl_gear_presel, dg.gear_presel),
        (i::ctl_phase, dg.phase),
        (i::ctl_shift_id, dg.shift_id),
        (i::ctl_gear_sh1, dg.gear_sh[0]),
        (i::ctl_gear_sh2, dg.gear_sh[1]),
        (i::ctl_fault, dg.fault),
        (
            i::ctl_fill_learned_K1,
            count_i32(f64::from(dg.fill_learned[0])),
        ),
        (
            i::ctl_fill_learned_K2,
            count_i32(f64::from(dg.fill_learned[1])),
        ),
        (
            i::ctl_fill_rejected_K1,
            count_i32(f64::from(dg.fill_rejected[0])),
        ),
        (
            i::ctl_fill_rejected_K2,
            count_i32(f64::from(dg.fill_rejected[1])),
        ),
    ];
    for (k, x) in ints {
        put(&mut v.int, k, x);
    }
    let bools = [
        (b::hyd_u_N88, o.valves[0]),
        (b::hyd_u_N89, o.valves[1]),
        (b::hyd_u_N90, o.valves[2]),
        (b::hyd_u_N91, o.valves[3]),
        (b::hyd_u_N92, o.mux),
    ];
    for (k, x) in bools {
        put(&mut v.boolean, k, x);
    }
}

impl ControllerFmu {
    fn check_range(&mut self, vars: &VarStore, log: &mut ModelLog) -> bool {
        let bad = sensors_at_range_limit(vars);
        if !bad.is_empty() && !self.logged_range {
            // the FMI layer already warned once when it clamped the value (VAR-05); the
            // controller's reaction is an event line
            self.logged_range = true;
            log.event(format!(
                "sensor input(s) {} at or beyond the declared range: sensor range fault, \
                 controller in SAFE (both clutches open)",
                bad.join(", ")
            ));
        }
        !bad.is_empty()
    }
}

impl Model for ControllerFmu {
    fn setup_experiment(&mut self, _tol: Option<f64>, start_time: f64, _stop: Option<f64>) {
        self.t0 = start_time;
    }

    fn initialize(
        &mut self,
        vars: &mut VarStore,
        t0: f64,
        log: &mut ModelLog,
    ) -> Result<(), ModelError> {
        let p = params_from_store(vars).map_err(ModelError)?;
        self.t0 = t0;
        self.logged_range = false;
        let fault = self.check_range(vars, log);
        self.ctl.initialize(&p, &read_sensors(vars, fault));
        self.adapt = if p.est_online {
            Some(Adaptation::new(&p).map_err(ModelError)?)
        } else {
            None
        };
        self.pending_est = None;
        self.est_cfg = est_cfg_of(&p);
        self.est_view = estimator_view(&p, self.adapt.as_ref());
        self.initialized = true;
        write_outputs(vars, &self.ctl);
        write_estimator_outputs(vars, &self.est_view, &self.ctl);
        Ok(())
    }

    fn do_step(
        &mut self,
        vars: &mut VarStore,
        t: f64,
        h: f64,
        log: &mut ModelLog,
    ) -> Result<StepEnd, ModelError> {
        if !self.initialized {
            return Err(ModelError("doStep before initialisation".into()));
        }
        let p = params_from_store(vars).map_err(ModelError)?;
        let fault = self.check_range(vars, log);
        let s = read_sensors(vars, fault);
        let d = read_driver(vars);
        if let Some(est) = self.pending_est.take() {
            let q = with_est_cfg(&p, &self.est_cfg);
            self.adapt = if p.est_online && !est.is_empty() {
                let mut a = Adaptation::new(&q).map_err(ModelError)?;
                a.load(&est).map_err(ModelError)?;
                Some(a)
            } else if p.est_online {
                Some(Adaptation::new(&q).map_err(ModelError)?)
            } else {
                None
            };
        }
        let n = self.ctl.ticks_due(&p, self.t0, t + h);
        for _ in 0..n {
            if let Some(a) = self.adapt.as_mut() {
                let kiss = self.ctl.fill.kiss_points(&p, s.oil_t);
                self.ctl.theta_adapt = a.tick(&p, &s, self.ctl.out.spark_adv, kiss, p.adapt_enable);
                self.ctl.t_surf = a
                    .outputs()
                    .map_or([f64::NAN; 2], |o| [o.clutch[0].t_surf, o.clutch[1].t_surf]);
                if a.i8_rejected() {
                    self.ctl.fault |= crate::controller::interlocks::ESTIMATOR;
                }
            }
            self.ctl.tick(&p, &s, &d);
        }
        if self.adapt.as_ref().is_some_and(|a| a.outputs().is_some()) || !p.est_online {
            self.est_view = estimator_view(&p, self.adapt.as_ref());
        }
        write_outputs(vars, &self.ctl);
        write_estimator_outputs(vars, &self.est_view, &self.ctl);
        Ok(StepEnd::Continue)
    }

    fn reset(&mut self) {
        *self = ControllerFmu::default();
    }

    fn save_state(&self, w: &mut StateWriter) {
        w.bool(self.initialized);
        w.f64(self.t0);
        w.bool(self.logged_range);
        w.f64s(&self.ctl.save());
        let mut est = Vec::new();
        if let Some(pending) = &self.pending_est {
            est.clone_from(pending);
        } else if let Some(a) = &self.adapt {
            // a state the estimator cannot write is saved without it (restarts it at θ_nom)
            if a.save(&mut est).is_err() {
                est.clear();
            }
        }
        w.f64s(&est);
        w.f64s(self.est_view.as_flattened());
        w.f64s(&self.est_cfg);
    }

    fn load_state(&mut self, rd: &mut StateReader<'_>) -> Result<(), String> {
        let initialized = rd.bool()?;
        let t0 = rd.f64()?;
        let logged = rd.bool()?;
        let n = rd.u64()?;
        let n = usize::try_from(n).map_err(|_| "controller state too long".to_string())?;
        if n > rd.remaining() / 8 {
            return Err(format!("controller state of {n} values is truncated"));
        }
        let data: Vec<f64> = (0..n).map(|_| rd.f64()).collect::<Result<_, _>>()?;
        let mut ctl = self.ctl.clone();
        ctl.load(&data)?;
        let est = rd.f64s_one_of(&[0, Adaptation::STATE_LEN])?;
        let view = rd.f64s_exact(2 * EST_VIEW_LEN)?;
        let cfg = rd.f64s_exact(EST_CFG_LEN)?;
        let mut est_cfg = [0.0; EST_CFG_LEN];
        est_cfg.copy_from_slice(&cfg);
        // checked now (a state it cannot take is refused here), applied at the next step
        if !est.is_empty() {
            let mut probe = Adaptation::new(&with_est_cfg(&Params::default(), &est_cfg))?;
            probe.load(&est)?;
        }
        // the adapted set is recomputed from the restored estimator before its next use
        ctl.theta_adapt = [None; 2];
        self.adapt = None;
        self.pending_est = Some(est);
        self.est_cfg = est_cfg;
        self.est_view =
            std::array::from_fn(|k| std::array::from_fn(|j| view[EST_VIEW_LEN * k + j]));
        self.ctl = ctl;
        self.initialized = initialized;
        self.t0 = t0;
        self.logged_range = logged;
        Ok(())
    }
}

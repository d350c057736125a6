//! Controller parameters (estimation-and-control §5.5): nominal plant copies for the
//! simplified model, calibration, feedforward, feedback, launch, schedule and limits.
//! Defaults reproduce the reference vehicle of plant-model.md; the FMU exposes every field
//! as a `ctl_*` parameter (modelDescription/DctController.vars), the FMI binding fills the
//! struct from the variable store at every step.

use super::engine_model::EngineModel;
use super::fill_adapt::FillAdaptParams;
use super::model::{ClutchGeom, Driveline, FrictionParams};

/// Pedal breakpoints of the schedule tables `n_up`, `n_dn` (§4.8).
pub const PEDAL_BREAKS: [f64; 7] = [0.0, 0.1, 0.2, 0.3, 0.5, 0.75, 1.0];

pub const BAR: f64 = 1e5;

/// The plant's healthy contact friction (plant-model §4.6: μ_s 0.100, μ_k 0.125, ω_st 8 rad/s,
/// δ 1, c_v 5e-5 s/rad at T_ref = 353 K) at the friction-surface temperature of the 30 %
/// upshifts (365–380 K): × (1 + k_T (T_s − T_ref)) = × 0.983 with k_T = −1e-3 1/K.
pub const THETA_SHIFT: FrictionParams = FrictionParams {
    mu_s: 0.098,
    mu_k: 0.123,
    w_st: 8.0,
    delta: 1.0,
    mu_v: 4.9e-5,
    b_v: 0.0,
};
pub const RPM: f64 = std::f64::consts::PI / 30.0;

/// Nominal fill pulse of both clutches [s] (`ctl_t_fill_pulse`; the start of the learned
/// tables of [`super::fill_adapt`]).
pub const T_FILL_PULSE: f64 = 0.08;

/// Calibration of the fork position servo (preselection.rs, [`super::preselection::ForkServo`]):
/// the gear actuator's nominal detent and friction (plant-model §6.3 values), the approach
/// speed profile, the velocity loop and the clutch-release confirmation before a fork moves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForkServoParams {
    /// Approach speed limit [m/s].
    pub v_max: f64,
    /// Braking deceleration of the speed profile `v_ref = √(2·a_dec·|e|)` [m/s²].
    pub a_dec: f64,
    /// Velocity loop: proportional gain [1/(m/s)] (duty per speed error), integral gain
    /// [1/m], integral limit [-], lead on the acceleration estimate [s].
    pub k_v: f64,
    pub k_i: f64,
    pub i_max: f64,
    pub t_lead: f64,
    /// Time constant of the speed and acceleration estimates from the position sensor [s].
    pub t_v: f64,
    /// Feedforward: detent peak force [N] and period [m] (`F_det = −F_d·sin(2πx/s)` for
    /// |x| ≤ s), Coulomb friction [N], piston area [m²] (available force `A_g·p_line`).
    pub f_det: f64,
    pub s_det: f64,
    pub f_coulomb: f64,
    pub a_g: f64,
    /// Counter-pushing only for a fork faster than its speed profile by this much [m/s].
    pub v_brake: f64,
    /// Fork speed below which a fork inside the neutral band counts as settled [m/s].
    pub v_settled: f64,
    /// The clutch of the shaft must read open (setpoint and sensor, I3) for this long before
    /// a fork moves [s].
    pub t_released: f64,
    /// Sensor side of I3 during a fork move: a reading at or above P_kp inhibits the fork
    /// (valves off) and is a violation once it persists for this long [s].
    pub t_i3: f64,
}

impl Default for ForkServoParams {
    fn default() -> Self {
        ForkServoParams {
            v_max: 0.1,
            a_dec: 20.0,
            k_v: 1.0,
            k_i: 40.0,
            i_max: 0.5,
            t_lead: 0.02,
            t_v: 0.004,
            f_det: 60.0,
            s_det: 8.0e-3,
            f_coulomb: 20.0,
            a_g: 3.0e-4,
            v_brake: 0.05,
            v_settled: 0.05,
            t_released: 0.02,
            t_i3: 0.1,
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct Params {
    pub driveline: Driveline,
    pub clutch: [ClutchGeom; 2],
    /// θ_nom per clutch (static friction model, §4.5); the seam for adaptation (§4.6).
    pub theta_nom: [FrictionParams; 2],
    /// Adaptation (§4.6): the feedforward takes a clutch's online estimate once valid.
    pub adapt_enable: bool,
    /// The online estimator runs (`ctl_est_mode = 1`).
    pub est_online: bool,
    pub engine: EngineModel,
    // calibration (§5.2)
    pub valve_gain: f64,
    pub valve_i0: f64,
    pub valve_i_max: f64,
    pub line_p0: f64,
    pub line_gain: f64,
    pub line_p_pil_max: f64,
    pub line_i0: f64,
    pub line_di: f64,
    pub ki_press: f64,
    pub dp_corr_max: f64,
    pub i_cool_base: f64,
    pub i_cool_slip: f64,
    /// Oil temperature from which N218 cools with `i_cool_base` while no clutch slips; below
    /// it N218 is closed then (cooling on demand, [`super::cooling_command`]) [K].
    pub t_cool_on: f64,
    // forks (§4.7)
    pub x_engaged: f64,
    pub x_neutral: f64,
    pub x_release: f64,
    pub t_confirm: f64,
    pub t_fork_timeout: f64,
    pub t_mux: f64,
    pub p_sync: f64,
    /// Closed-loop fork position servo of the neutral moves (calibration of the gear
    /// actuators; not exposed as FMU parameters).
    pub fork_servo: ForkServoParams,
    // feedforward (§4.3)
    pub t_fill: f64,
    pub dp_fill: f64,
    /// Fill hold above P_kp after the pulse, until the kiss point is confirmed [Pa].
    pub dp_fill_hold: f64,
    /// The landing on the pack is confirmed at this pressure above P_kp [Pa] ([`super::feedforward::fill_done`]).
    pub dp_land: f64,
    pub t_fill_max: f64,
    /// Fill and kiss-point adaptation (§4.11).
    pub fill_adapt: FillAdaptParams,
    pub t_tp: f64,
    /// Design jerk of a power-on upshift's torque phase [m/s³] and the shortest torque phase
    /// [s] ([`super::sequencer::torque_phase_duration`]; `t_tp` is then the longest).
    pub j_tp: f64,
    pub t_tp_min: f64,
    pub t_ip: f64,
    /// Inertia-phase speed profile: 0 the spec's quintic, r ∈ (0, 0.5) plateau of the
    /// deceleration with ramps of width r [R].
    pub ip_ramp: f64,
    /// Power-on upshift inertia phase: axle-torque law (on-coming torque blends to the
    /// driver's torque, spark takes the inertia torque) instead of (2.7) with T̂_e.
    pub ip_axle_law: bool,
    pub t_ip_max: f64,
    /// Longest planned inertia phase of a power-on upshift [s] [R]: §4.3 lets the phase
    /// stretch where the inertia torque exceeds the spark authority (the clutch takes the
    /// rest, which overshoots the axle torque); the plan is the duration at which 90 % of the
    /// authority covers the profile's peak, within [`Self::t_ip`, `Self::t_ip_stretch`]. The
    /// 1-2 at 30 % pedal would need 0.41 s; 0.37 s takes its overshoot O from 0.153 to 0.138
    /// (t_shift 0.74 s); a longer plan raises its lock-up slip rate (the clutch's share of the
    /// inertia torque, falling with the deceleration, is what eases the engine onto the
    /// shaft's acceleration at the lock): 0.36 / 0.37 / 0.38 / 0.40 s give O 0.153 / 0.138 /
    /// 0.124 / 0.098 and 9 / 61 / 84 / 102 rad/s².
    pub t_ip_stretch: f64,
    pub k_m: f64,
    pub k_hold: f64,
    pub k_res: f64,
    pub gamma_tp: f64,
    /// Torque-phase ramp: 0 σ = 3τ² − 2τ³ (spec), 1 linear.
    pub tp_shape: i32,
    /// E13 (a) test hook: a faulty setpoint generator asks this pressure of both clutches
    /// outside the torque phase (0 = off) [Pa], ahead of the interlocks (I1 must act).
    pub test_p_inject: f64,
    /// E13 (c) test hook: the online estimator's sets at window ends are NaN (I8 must act).
    pub test_est_nan: bool,
    /// Time the clutch that is not driving stays at standby after a shift or launch before
    /// it drains to 0 [s] (at standby its squeezed film drags tens of N·m at a high slip).
    pub t_standby: f64,
    /// Lead of the on-coming ramp over the off-going release in the torque phase [s] [R].
    pub t_on_lead: f64,
    /// Shift of the off-going release in the power-on upshift torque phase [s]: > 0 late
    /// (the torque phase lasts until the release ends), < 0 early (E2 (e)); 0 nominal.
    pub t_off_shift: f64,
    /// Shift feedback on (§4.4): slip and engine-speed loops, active damping, the torque-phase
    /// flare reaction and tie-up guard. false: open-loop feedforward profiles (E2); the
    /// pressure loops and the interlocks stay.
    pub fb_enable: bool,
    /// Film squeeze at the end of the fill: duration [s] and pressure above P_kp [Pa] [R].
    pub t_squeeze: f64,
    pub dp_squeeze: f64,
    /// The squeeze pressure above P_kp of a power-on downshift [Pa] [R]: its on-coming clutch
    /// has to carry the engine at the synchronisation without a torque ramp before it (0.4 bar
    /// let the engine flare 118 rpm over the new gear in the 3-2 kickdown, 0.7 bar 16 rpm).
    pub dp_squeeze_dn: f64,
    /// The squeeze pressure above P_kp [Pa] and its duration [s] of a power-off downshift [R]:
    /// its on-coming clutch pulls the engine up from the fill on, so its film closes gently.
    pub dp_squeeze_off: f64,
    pub t_squeeze_off: f64,
    pub dw_lock: f64,
    pub t_lock_ramp: f64,
    /// Power-on upshift lock-up tail: slip approach rate v_c [rad/s²] and duration [s] [R];
    /// the inertia phase ends after the tail.
    pub lock_rate: f64,
    pub t_lock_tail: f64,
    /// Slip-rate feedback in the lock-up tail, `ΔT = k_r J_e (dΔω/dt + v_c)` [R]: the slip
    /// error there is a fraction of a rad/s, too small for the slip PI to correct a
    /// torque-model error of a few N·m, which closes the slip faster than the tail's rate.
    pub k_lock_rate: f64,
    /// Spark share of the lock-up approach [R]: within [`super::sequencer::LOCK_APPROACH_SLIP`]
    /// of the lock a power-on upshift's spark retard gives back `k J_e` per rad/s² that the
    /// engine decelerates faster than its reference, `ΔT_red = k J_e min(0, ω̇_e − ω̇_e*)`: an
    /// engine lagging its reference (a full-pedal upshift whose spark and throttle cannot
    /// take the inertia torque at the plan) otherwise caught up at the lock and stuck the
    /// clutch at 130-145 rad/s² (§6.4: ≤ 100); the clutch, behind its valve, closes the
    /// last rad/s too late, the spark acts at once.
    pub k_lock_spark: f64,
    pub dw_m: f64,
    pub t_pwr_on: f64,
    pub t_e_max: f64,
    // feedback (§4.4)
    pub kp_slip: f64,
    pub ki_slip: f64,
    pub kp_sp: f64,
    pub kp_th: f64,
    pub ki_th: f64,
    pub dw_flare: f64,
    /// Active shuffle damping on the output axis [N·m·s/rad] [R].
    pub k_damp: f64,
    pub kp_idle: f64,
    pub ki_idle: f64,
    // engine interface
    pub alpha_idle: f64,
    pub alpha_wot: f64,
    pub spark_reserve_idle: f64,
    pub spark_retard_max: f64,
    // launch (§4.10)
    pub w_idle: f64,
    pub t_creep: f64,
    pub n_launch0: f64,
    pub n_launch_slope: f64,
    pub t_launch_ramp: f64,
    pub dw_close: f64,
    pub t_close: f64,
    pub k_rb: f64,
    /// Rise-rate limit of the launch clutch torque [N·m/s] (keeps the driveline's shuffle
    /// mode from being excited) [R].
    pub dt_launch: f64,
    // schedule (§4.8), engine speeds [rad/s] at PEDAL_BREAKS
    pub n_up: [f64; 7],
    pub n_dn: [f64; 7],
    // limits (§4.9)
    pub p_max: f64,
    pub dp_rate: f64,
    pub p_line_min: f64,
    pub p_line_max: f64,
    /// Controller period h [s].
    pub h: f64,
    pub f_svf: f64,
    pub zeta_svf: f64,
}

impl Default for Params {
    fn default() -> Self {
        let rpm = |n: [f64; 7]| n.map(|x| x * RPM);
        Params {
            driveline: Driveline::default(),
            clutch: [
                ClutchGeom {
                    n_f: 8.0,
                    r_m: 0.0983,
                    a_p: 6.0e-3,
                    p_kp: 1.53 * BAR,
                    // (1 − 0.96) π 823.7 kg/m³ (80 °C) × 9.069e-6 m⁴ (plant-model §4.6
                    // geometry, k_bal 0.96 as in the plant)
                    c_cf: 9.387e-4,
                    t_pulse: T_FILL_PULSE,
                },
                ClutchGeom {
                    n_f: 10.0,
                    r_m: 0.0759,
                    a_p: 6.0e-3,
                    p_kp: 0.95 * BAR,
                    // (1 − 0.96) π 823.7 kg/m³ × 5.287e-6 m⁴
                    c_cf: 5.473e-4,
                    t_pulse: T_FILL_PULSE,
                },
            ],
            // θ_nom: the plant's nominal contact friction (plant-model §4.6 healthy set:
            // μ_s 0.100, μ_k 0.125, ω_st 8 rad/s, δ 1, c_v 5e-5 s/rad) and its film shear
            // torque as b_v |Δω| (T_v of the engaged pack at 7-10 µm film and 80-100 °C
            // surface: ≈ 0.17 N·m·s/rad for K1, 0.11 for K2, read from the plant's clu*_T_visc
            // in the 30 % upshifts). The earlier set lumped the shear torque into the slope
            // (μ_v 2.1e-4 / 1.4e-4 from the effective μ at 6 bar), which overstates it at low
            // pressure, understates it at the torque-phase start and disagrees with the
            // estimator's μ_v (contact slope; its film model carries the shear torque)
            adapt_enable: true,
            est_online: true,
            theta_nom: [
                FrictionParams {
                    b_v: 0.17,
                    ..THETA_SHIFT
                },
                FrictionParams {
                    b_v: 0.11,
                    ..THETA_SHIFT
                },
            ],
            engine: EngineModel::default(),
            valve_gain: 12.5 * BAR,
            valve_i0: 0.15,
            valve_i_max: 1.2,
            line_p0: 3.1 * BAR,
            line_gain: 3.4,
            line_p_pil_max: 5.0 * BAR,
            line_i0: 0.1,
            line_di: 0.8,
            ki_press: 4.0,
            dp_corr_max: 1.0 * BAR,
            i_cool_base: 0.3,
            i_cool_slip: 0.9,
            t_cool_on: 333.15,
            x_engaged: 7.0e-3,
            // neutral: half the travel to the cone's contact (s_1 = 3 mm). At 1 mm the fork
            // servo's settling point decided the next preselection's start: SF13 settled at
            // -0.70 mm under libcosim and at -1.34 mm (creeping in 30 ms later) under ecospy,
            // whose inputs arrive a step later, and 5th's move started 30 ms apart
            x_neutral: 1.5e-3,
            x_release: 5.0e-3,
            t_confirm: 0.02,
            t_fork_timeout: 0.5,
            t_mux: 0.03,
            p_sync: 15.0 * BAR,
            fork_servo: ForkServoParams::default(),
            t_fill: 0.06,
            dp_fill: 6.0 * BAR,
            dp_fill_hold: 1.0 * BAR,
            dp_land: 0.35 * BAR,
            t_fill_max: 0.3,
            fill_adapt: FillAdaptParams::default(),
            // the longest torque phase; with j_tp the 1-2 at 30 % pedal takes ≈0.20 s, the
            // small steps 3-4 … 5-6 0.15 s. j_tp 8.5 m/s³ (8 before): the hill start's 1-2,
            // the heaviest power-on 1-2 of the scenarios, took 0.231 s of torque phase and
            // 0.800-0.802 s in all on the physical hydraulics, whose fill lands 25 ms later
            // than the reduced level's (§6.4: t_shift <= 0.8 s); at 8.5 it takes 0.217 s and
            // 0.784 s (0.791 with the lock-up approach's tail), jerk 7.8 m/s³ (6.9; reduced 8.6, 7.5; the reference drive's 1-2 8.3 /
            // 7.3 reduced / physical, 7.3 / 6.5); at 9 the reduced hill 1-2 reaches 9.6
            t_tp: 0.24,
            j_tp: 8.5,
            // the shortest torque phase (the 2-3 and above): at 0.15 s the physical hill
            // start's 2-3, once the fill adaptation read K1's kiss point 0.05 bar over the
            // nominal, had j_peak 10.8-11.4 m/s³ (see `t_on_lead`); 0.16 s: 9.0
            t_tp_min: 0.16,
            t_ip: 0.36,
            ip_ramp: 0.3,
            ip_axle_law: true,
            t_ip_max: 1.5,
            t_ip_stretch: 0.37,
            k_m: 1.15,
            k_hold: 1.3,
            k_res: 1.3,
            gamma_tp: 0.0,
            tp_shape: 1,
            test_p_inject: 0.0,
            test_est_nan: false,
            t_standby: 0.0,
            // (0.01 s tied the clutches up at the hand-over's end on the physical hydraulics:
            // the on-coming clutch took more than the drum torque while the off-going one,
            // its chamber draining 10-15 ms behind the command and its film squeezed, still
            // held; it broke loose at -7.8 N·m in the inertia phase's first 8 ms, a jerk of
            // +11 m/s³ through 2nd's ratio on the hill start's 2-3. 0.0025 s: the off-going
            // clutch lets go first, flare 3-6 rpm)
            t_on_lead: 0.005,
            t_off_shift: 0.0,
            fb_enable: true,
            t_squeeze: 0.04,
            dp_squeeze: 0.6 * BAR,
            dp_squeeze_dn: 0.7 * BAR,
            // (0.3 bar before: the physical coast 5-4's film closed under it at -29 N·m in
            // 20 ms, 9.7-10.4 m/s³ against the coast band's 10; at 0.2 bar 8.8)
            dp_squeeze_off: 0.2 * BAR,
            t_squeeze_off: 0.06,
            dw_lock: 2.0,
            t_lock_ramp: 0.15,
            // the tail closes its last 0.5 rad/s at 15 rad/s² in 33 ms (1 rad/s over 67 ms
            // before the approach's spark share and on-shaft reference, which make the tail
            // real: with 1 rad/s the physical 1-2's t_shift passed 0.8 s; at 30 rad/s² the
            // adaptive arm's 2-3 at μ × 0.8 locked at 29 rad/s² against the non-adaptive
            // arm's creeping 23, a worsening the §6.4 A/B rule does not allow)
            lock_rate: 15.0,
            t_lock_tail: 1.0 / 30.0,
            k_lock_rate: 1.0,
            k_lock_spark: 1.0,
            dw_m: 2.0,
            t_pwr_on: 10.0,
            t_e_max: 180.0,
            kp_slip: 4.0,
            ki_slip: 16.0,
            kp_sp: 1.0,
            kp_th: 0.002,
            ki_th: 0.01,
            dw_flare: 3.0,
            k_damp: 50.0,
            kp_idle: 0.0015,
            ki_idle: 0.002,
            alpha_idle: 0.026,
            alpha_wot: 1.449,
            spark_reserve_idle: 10.0,
            spark_retard_max: 30.0,
            w_idle: 750.0 * RPM,
            t_creep: 20.0,
            n_launch0: 1000.0 * RPM,
            n_launch_slope: 2000.0 * RPM,
            t_launch_ramp: 0.3,
            // 22 rad/s: the launch lock-up slip rate 80 rad/s² (30: 102 with the driveline's
            // shuffle near the lock)
            dw_close: 22.0,
            // 0.4 s: the lock-up slip rate 83 rad/s² (0.3 s: 110 once the plant's fill reading
            // had the centrifugal force and the standby followed the kiss point at speed)
            t_close: 0.4,
            k_rb: 500.0,
            dt_launch: 500.0,
            n_up: rpm([1600.0, 1800.0, 2000.0, 2300.0, 3000.0, 4200.0, 6000.0]),
            n_dn: rpm([1100.0, 1150.0, 1250.0, 1350.0, 1700.0, 2400.0, 3600.0]),
            p_max: 10.0 * BAR,
            dp_rate: 150.0 * BAR,
            p_line_min: 5.0 * BAR,
            p_line_max: 20.0 * BAR,
            h: 1e-3,
            f_svf: 25.0,
            zeta_svf: 0.8,
        }
    }
}

impl Params {
    /// Consistency checks the per-variable ranges cannot express.
    pub fn validate(&self) -> Result<(), String> {
        if self.p_line_min >= self.p_line_max {
            return Err("ctl_P_line_min must be below ctl_P_line_max".into());
        }
        for (k, c) in self.clutch.iter().enumerate() {
            if c.p_kp >= self.p_max {
                return Err(format!(
                    "K{} kiss-point pressure must be below ctl_P_max",
                    k + 1
                ));
            }
        }
        if self.alpha_idle >= self.alpha_wot {
            return Err("ctl_alpha_idle must be below ctl_alpha_wot".into());
        }
        for w in self.n_up.windows(2).chain(self.n_dn.windows(2)) {
            if w[1] < w[0] {
                return Err("schedule engine speeds must not fall with the pedal".into());
            }
        }
        if self.n_dn.iter().zip(&self.n_up).any(|(d, u)| d >= u) {
            return Err("every ctl_n_dn must be below its ctl_n_up".into());
        }
        if self.x_neutral >= self.x_engaged || self.x_release >= self.x_engaged {
            return Err(
                "fork bands: neutral and release bands must lie inside the engaged band".into(),
            );
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_consistent_and_inconsistent_sets_are_refused() {
        let p = Params::default();
        assert_eq!(p.validate(), Ok(()));
        // §4.8 engine-speed targets, rpm
        assert!((p.n_up[3] / RPM - 2300.0).abs() < 1e-9 && (p.n_dn[3] / RPM - 1350.0).abs() < 1e-9);
        let bad = Params {
            p_line_min: 25.0 * BAR,
            ..Params::default()
        };
        assert!(bad.validate().is_err());
        let mut bad = Params::default();
        bad.n_dn[2] = bad.n_up[2] + 1.0;
        assert!(bad.validate().is_err());
    }
}

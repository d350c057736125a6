//! Mean-value SI engine — spec §3 (Hendricks/Guzzella–Onder structure, 2.0 L NA 4-cylinder).
//!
//! States ([`EngineState`]): throttle-plate angle α [rad] (from the closed position), manifold
//! pressure p_m [Pa abs], port fuel-film mass m_ff [kg], lagged gross torque T_ig,lag [N·m].
//! Engine speed ω_e [rad/s] is an input (state of the mechanical model, §4).
//!
//! Equations (§3.3), n = ω_e·60/(2π·1000) [krpm]:
//! * throttle actuator `α̇ = clamp((clamp(α_cmd, 0, α_max) − α)/τ_th, ±α̇_max)`, α_max = π/2 − α_0;
//! * throttle area `A_th = πD²/4·[1 − cos(α_0 + α)/cos α_0] + A_leak` (α clamped to [0, α_max]);
//! * throttle flow `ṁ_th = C_d·A_th·p_up/sqrt(R·T_up)·Ψ(Π)` with choked branch, linear
//!   regularisation on `1 − ε_Π < Π < 1`, and reverse flow for p_m > p_amb (upstream p_m at T_m,
//!   Π = p_amb/p_m, negative sign);
//! * manifold `ṗ_m = (R·T_m/V_m)(ṁ_th − ṁ_cyl)` (× κ in the optional adiabatic variant);
//! * speed-density `ṁ_cyl = η_v·p_m·V_d·ω_e/(4π·R·T_m)`, `η_v = η_ω(n)·η_p(p_m)`,
//!   `η_ω = a0 + a1·n + a2·n²`, `η_p = (r_c − (p_ex/p_m)^(1/κ))/(r_c − 1)`; 0 for ω_e ≤ 0;
//! * fuel: mode 0 `ṁ_fi = ṁ_cyl/(λ_cmd·AFR_s)`, mode 1 external; zero when cut or not running;
//! * wall wetting `ṁ_ff = X·ṁ_fi − m_ff/τ_f`, `ṁ_f,cyl = (1−X)·ṁ_fi + m_ff/τ_f`,
//!   `τ_f = max(τ_f,min, τ_f0 − slope·n)`;
//! * burned fuel `ṁ_b = min(ṁ_f,cyl, ṁ_cyl/AFR_s)` if λ ≤ λ_max else 0;
//! * lagged torque `Ṫ_ig,lag = (η_ig·Q_LHV·ṁ_b/max(ω_e, ω_stall) − T_ig,lag)/τ_ip`,
//!   `τ_ip = Δθ_ip/max(ω_e, ω_stall)`;
//! * spark (instantaneous) `T_ind = η_σ·T_ig,lag`, `η_σ = max(0, 1 − c_σ(σ − σ_MBT)²)`,
//!   `σ_MBT = clamp(20 + 4n − 10·p_m/p_amb, 10, 45)` deg (σ in deg BTDC, as in the spec);
//! * friction + pumping `T_fp = V_d/(4π)·[fmep(n) + (p_ex − p_m)]·tanh(ω_e/ω_ε)`,
//!   `fmep = fmep0 + fmep1·n + fmep2·n²` [Pa];
//! * brake torque `T_e = T_ind − T_fp − T_acc`.
//!
//! Assumptions / guards added to the spec (inactive at every operating point of §3.7/§10):
//! * η_ω and η_p are clamped at ≥ 0 (η_p < 0 only for p_m < p_ex/r_c^κ ≈ 3.9 kPa; this also
//!   keeps ṁ_cyl monotone in p_m and avoids NaN at p_m ≤ 0); fmep uses |n|.
//! * T_acc is applied as `T_acc·tanh(ω_e/ω_ε)` so that a stopped engine is not driven
//!   backwards by a constant accessory torque (= T_acc for ω_e ≥ 5 rad/s to 1e-4);
//!   [`friction_breakaway_torque`] gives the static limit T_fp(ω→0) + T_acc for the integrator's
//!   no-reverse (Karnopp) logic (§3.4, §4.5).
//! * λ is reported finite: capped at `lambda_out_max` (no fuel → cap). The misfire test
//!   `ṁ_cyl > λ_max·AFR_s·ṁ_f,cyl` uses no division. ṁ_b is clamped ≥ 0 (a slightly negative
//!   film mass from the integrator never produces negative torque); ṁ_f,cyl itself is not
//!   clamped so that the fuel-mass balance stays exact.
//! * Not running (`running = false`, stall flag of §3.4): ṁ_fi = 0, ṁ_b = 0, T_ind = 0; the film
//!   keeps evaporating.
//! * `throttle_actuator = false`: the plate follows the clamped command instantly (α̇ = 0; the
//!   state α is then unused).
//! * λ_cmd is floored at `lambda_cmd_min` in fuel mode 0 (no division by zero).

use super::deps::Deps;
use super::plant_support::{
    clamp, is_positive, require_finite, require_in_range, require_non_negative, require_positive,
    smooth_sign, solve_bracketed, ParamError,
};
use std::f64::consts::PI;

/// Standard ambient pressure (spec §9.1 start value) [Pa].
pub const P_AMB_STANDARD: f64 = 101_325.0;
/// Standard ambient temperature (spec §9.1 start value) [K].
pub const T_AMB_STANDARD: f64 = 298.0;

/// Ambient conditions [Pa abs, K].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ambient {
    /// Ambient pressure p_amb [Pa].
    pub p_amb: f64,
    /// Ambient temperature T_amb [K].
    pub t_amb: f64,
}

impl Default for Ambient {
    fn default() -> Self {
        Self {
            p_amb: P_AMB_STANDARD,
            t_amb: T_AMB_STANDARD,
        }
    }
}

/// Fuel-command interpretation (spec §3.3 "Fuel injection").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FuelMode {
    /// Mode 0: internal feed-forward `ṁ_fi = ṁ_cyl/(λ_cmd·AFR_s)` (no wall-wetting compensation).
    #[default]
    LambdaTarget,
    /// Mode 1: `ṁ_fi = fuel_cmd` (external, clamped ≥ 0).
    External,
}

impl FuelMode {
    /// Maps the FMU integer parameter (0, 1) to a mode; `None` for other values.
    #[must_use]
    pub fn from_index(index: i32) -> Option<Self> {
        match index {
            0 => Some(Self::LambdaTarget),
            1 => Some(Self::External),
            _ => None,
        }
    }
}

/// Engine parameters; `Default` = spec §3.5 ([E]/[L] values).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EngineParams {
    /// Displacement V_d [m³].
    pub v_d: f64,
    /// Compression ratio r_c [-].
    pub r_c: f64,
    /// Intake manifold + plenum volume V_m [m³].
    pub v_m: f64,
    /// Throttle bore D_th [m].
    pub d_th: f64,
    /// Closed-plate angle α_0 [rad].
    pub alpha_0: f64,
    /// Leakage/bypass area at closed throttle A_leak [m²].
    pub a_leak: f64,
    /// Throttle discharge coefficient C_d,th [-].
    pub c_d_th: f64,
    /// Throttle actuator lag τ_th [s].
    pub tau_th: f64,
    /// Throttle actuator rate limit α̇_max [rad/s].
    pub alpha_rate_max: f64,
    /// Air isentropic exponent κ [-].
    pub kappa: f64,
    /// Gas constant of air R [J/(kg·K)].
    pub r_gas: f64,
    /// Manifold gas temperature T_m [K].
    pub t_m: f64,
    /// Exhaust back-pressure p_ex [Pa abs].
    pub p_ex: f64,
    /// Volumetric efficiency, constant term a0 [-].
    pub a0: f64,
    /// Volumetric efficiency, linear term a1 [1/krpm].
    pub a1: f64,
    /// Volumetric efficiency, quadratic term a2 [1/krpm²].
    pub a2: f64,
    /// Stoichiometric air/fuel ratio AFR_s [-].
    pub afr_s: f64,
    /// Fuel lower heating value Q_LHV [J/kg].
    pub q_lhv: f64,
    /// Gross indicated efficiency at MBT, λ ≈ 1, η_ig [-].
    pub eta_ig: f64,
    /// Spark-retard loss coefficient c_σ [1/deg²].
    pub c_sigma: f64,
    /// Lean misfire limit λ_max [-].
    pub lambda_max: f64,
    /// Wall-wetting fraction X [-].
    pub x_wall: f64,
    /// Film time constant at n = 0, τ_f0 [s].
    pub tau_f0: f64,
    /// Film time-constant slope [s/krpm].
    pub tau_f_slope: f64,
    /// Film time-constant floor τ_f,min [s].
    pub tau_f_min: f64,
    /// Induction-to-power crank angle Δθ_ip [rad].
    pub dtheta_ip: f64,
    /// Stall speed ω_stall [rad/s] (also the floor of all divide-by-speed terms).
    pub w_stall: f64,
    /// Accessory torque T_acc [N·m].
    pub t_acc: f64,
    /// Ψ regularisation width ε_Π [-].
    pub eps_pi: f64,
    /// fmep constant term [Pa].
    pub fmep0: f64,
    /// fmep linear term [Pa/krpm].
    pub fmep1: f64,
    /// fmep quadratic term [Pa/krpm²].
    pub fmep2: f64,
    /// Smooth-sign speed of friction/pumping and accessory torques ω_ε [rad/s].
    pub w_eps: f64,
    /// σ_MBT constant term [deg].
    pub sigma_mbt0: f64,
    /// σ_MBT speed slope [deg/krpm].
    pub sigma_mbt_speed: f64,
    /// σ_MBT load slope [deg per unit p_m/p_amb].
    pub sigma_mbt_load: f64,
    /// σ_MBT lower clamp [deg].
    pub sigma_mbt_min: f64,
    /// σ_MBT upper clamp [deg].
    pub sigma_mbt_max: f64,
    /// Electronic-throttle actuator model on (spec default) or off (plate = command).
    pub throttle_actuator: bool,
    /// Adiabatic manifold variant (ṗ_m multiplied by κ); spec default isothermal (`false`).
    pub manifold_adiabatic: bool,
    /// Floor of λ_cmd in fuel mode 0 [-].
    pub lambda_cmd_min: f64,
    /// Cap of the reported λ (no fuel → this value) [-].
    pub lambda_out_max: f64,
    /// Torque/air model: the mean-value engine of §3.3, or the Crossley–Cook regression of
    /// §3.6 (`eng_model = 1`).
    pub model: EngineModel,
}

/// The engine's torque and air model (`eng_model`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum EngineModel {
    /// 0: the mean-value engine of §3.3.
    #[default]
    MeanValue,
    /// 1: the Crossley–Cook (1991) regression engine of §3.6, scaled to V_d.
    CrossleyCook,
}

impl Default for EngineParams {
    fn default() -> Self {
        Self {
            v_d: 1.984e-3,
            r_c: 10.5,
            v_m: 3.0e-3,
            d_th: 0.056,
            alpha_0: 7.0_f64.to_radians(),
            a_leak: 2.0e-6,
            c_d_th: 0.80,
            tau_th: 0.030,
            alpha_rate_max: 15.0,
            kappa: 1.4,
            r_gas: 287.0,
            t_m: 305.0,
            p_ex: 1.05e5,
            a0: 0.84,
            a1: 0.062,
            a2: -0.0066,
            afr_s: 14.7,
            q_lhv: 43.0e6,
            eta_ig: 0.41,
            c_sigma: 4.5e-4,
            lambda_max: 1.6,
            x_wall: 0.30,
            tau_f0: 0.35,
            tau_f_slope: 0.05,
            tau_f_min: 0.05,
            dtheta_ip: 2.0 * PI,
            w_stall: 40.0,
            t_acc: 5.0,
            eps_pi: 0.01,
            fmep0: 0.55e5,
            fmep1: 0.06e5,
            fmep2: 0.025e5,
            w_eps: 1.0,
            sigma_mbt0: 20.0,
            sigma_mbt_speed: 4.0,
            sigma_mbt_load: 10.0,
            sigma_mbt_min: 10.0,
            sigma_mbt_max: 45.0,
            throttle_actuator: true,
            manifold_adiabatic: false,
            lambda_cmd_min: 0.5,
            lambda_out_max: 10.0,
            model: EngineModel::MeanValue,
        }
    }
}

impl EngineParams {
    /// Parameter checks (every divisor positive, fractions in range, κ > 1, r_c > 1, …).
    pub fn validate(&self) -> Result<(), ParamError> {
        require_positive("v_d", self.v_d)?;
        require_in_range("r_c", self.r_c, 1.0 + 1e-9, 100.0, "must be in (1, 100]")?;
        require_positive("v_m", self.v_m)?;
        require_positive("d_th", self.d_th)?;
        require_in_range(
            "alpha_0",
            self.alpha_0,
            0.0,
            0.5 * PI - 1e-6,
            "must be in [0, π/2)",
        )?;
        require_non_negative("a_leak", self.a_leak)?;
        require_positive("c_d_th", self.c_d_th)?;
        require_positive("tau_th", self.tau_th)?;
        require_positive("alpha_rate_max", self.alpha_rate_max)?;
        require_in_range("kappa", self.kappa, 1.0 + 1e-6, 2.0, "must be in (1, 2]")?;
        require_positive("r_gas", self.r_gas)?;
        require_positive("t_m", self.t_m)?;
        require_positive("p_ex", self.p_ex)?;
        require_finite("a0", self.a0)?;
        require_finite("a1", self.a1)?;
        require_finite("a2", self.a2)?;
        require_positive("afr_s", self.afr_s)?;
        require_positive("q_lhv", self.q_lhv)?;
        require_in_range("eta_ig", self.eta_ig, 0.0, 1.0, "must be in [0, 1]")?;
        require_non_negative("c_sigma", self.c_sigma)?;
        require_positive("lambda_max", self.lambda_max)?;
        require_in_range("x_wall", self.x_wall, 0.0, 1.0, "must be in [0, 1]")?;
        require_finite("tau_f0", self.tau_f0)?;
        require_finite("tau_f_slope", self.tau_f_slope)?;
        require_positive("tau_f_min", self.tau_f_min)?;
        require_positive("dtheta_ip", self.dtheta_ip)?;
        require_positive("w_stall", self.w_stall)?;
        require_finite("t_acc", self.t_acc)?;
        require_in_range("eps_pi", self.eps_pi, 0.0, 0.4, "must be in [0, 0.4]")?;
        require_finite("fmep0", self.fmep0)?;
        require_finite("fmep1", self.fmep1)?;
        require_finite("fmep2", self.fmep2)?;
        require_positive("w_eps", self.w_eps)?;
        require_finite("sigma_mbt0", self.sigma_mbt0)?;
        require_finite("sigma_mbt_speed", self.sigma_mbt_speed)?;
        require_finite("sigma_mbt_load", self.sigma_mbt_load)?;
        require_finite("sigma_mbt_min", self.sigma_mbt_min)?;
        require_in_range(
            "sigma_mbt_max",
            self.sigma_mbt_max,
            self.sigma_mbt_min,
            f64::MAX,
            "must be >= sigma_mbt_min",
        )?;
        require_positive("lambda_cmd_min", self.lambda_cmd_min)?;
        require_positive("lambda_out_max", self.lambda_out_max)
    }

    /// Maximum plate opening α_max = π/2 − α_0 [rad].
    #[must_use]
    pub fn alpha_max(&self) -> f64 {
        0.5 * PI - self.alpha_0
    }
}

/// Engine states (spec §2.2, §3.2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EngineState {
    /// Throttle-plate angle α from the closed position [rad].
    pub throttle_angle: f64,
    /// Manifold pressure p_m [Pa abs].
    pub p_man: f64,
    /// Port fuel-film mass m_ff [kg].
    pub m_fuel_film: f64,
    /// Lagged gross (fuel) torque T_ig,lag [N·m].
    pub t_ig_lag: f64,
}

/// Engine inputs for one right-hand-side evaluation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EngineInputs {
    /// Throttle command α_cmd [rad] (from closed).
    pub throttle_cmd: f64,
    /// Spark advance actually used σ [deg BTDC].
    pub spark_adv_deg: f64,
    /// λ target (fuel mode 0) [-].
    pub lambda_cmd: f64,
    /// Injected fuel command (fuel mode 1) [kg/s].
    pub fuel_cmd: f64,
    /// Fuel mode.
    pub fuel_mode: FuelMode,
    /// Fuel cut-off request.
    pub fuel_cut: bool,
    /// Engine-running flag (cleared at stall, §3.4).
    pub running: bool,
    /// Engine speed ω_e [rad/s].
    pub w_e: f64,
    /// Ambient pressure p_amb [Pa abs].
    pub p_amb: f64,
    /// Ambient temperature T_amb [K].
    pub t_amb: f64,
}

/// Time derivatives of [`EngineState`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EngineDerivatives {
    /// dα/dt [rad/s].
    pub d_throttle_angle: f64,
    /// dp_m/dt [Pa/s].
    pub d_p_man: f64,
    /// dm_ff/dt [kg/s].
    pub d_m_fuel_film: f64,
    /// dT_ig,lag/dt [N·m/s].
    pub d_t_ig_lag: f64,
}

/// Algebraic outputs of the engine at one evaluation.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EngineOutputs {
    /// Engine speed n [krpm].
    pub speed_krpm: f64,
    /// Plate angle used for the throttle area [rad].
    pub throttle_angle: f64,
    /// Throttle open area A_th [m²].
    pub throttle_area: f64,
    /// Pressure ratio Π = p_m/p_amb [-].
    pub pressure_ratio: f64,
    /// Throttle air flow ṁ_th [kg/s] (negative = reverse flow).
    pub mdot_th: f64,
    /// Cylinder air flow ṁ_cyl [kg/s].
    pub mdot_cyl: f64,
    /// Volumetric efficiency η_v [-].
    pub eta_v: f64,
    /// Injected fuel flow ṁ_fi [kg/s].
    pub mdot_fi: f64,
    /// Cylinder fuel flow ṁ_f,cyl [kg/s].
    pub mdot_f_cyl: f64,
    /// Film evaporation time constant τ_f [s].
    pub tau_f: f64,
    /// In-cylinder λ (capped at `lambda_out_max`) [-].
    pub lambda: f64,
    /// Lean misfire (λ > λ_max).
    pub misfire: bool,
    /// Burned-fuel rate ṁ_b [kg/s].
    pub mdot_burned: f64,
    /// Target of the gross-torque lag η_ig·Q_LHV·ṁ_b/max(ω_e, ω_stall) [N·m].
    pub t_ig_target: f64,
    /// Induction-to-power time constant τ_ip [s].
    pub tau_ip: f64,
    /// MBT spark advance σ_MBT [deg].
    pub sigma_mbt_deg: f64,
    /// Spark efficiency η_σ [-].
    pub spark_efficiency: f64,
    /// Indicated torque T_ind [N·m].
    pub t_ind: f64,
    /// Friction + pumping torque T_fp [N·m].
    pub t_fp: f64,
    /// Accessory torque as applied [N·m].
    pub t_acc: f64,
    /// Brake torque T_e = T_ind − T_fp − T_acc [N·m].
    pub t_e: f64,
}

/// Engine speed in krpm: n = ω_e·60/(2π·1000).
#[must_use]
pub fn speed_krpm(w_e: f64) -> f64 {
    w_e * 60.0 / (2.0 * PI * 1000.0)
}

/// Throttle actuator rate `clamp((clamp(α_cmd, 0, α_max) − α)/τ_th, −α̇_max, α̇_max)` [rad/s].
#[must_use]
pub fn throttle_rate(p: &EngineParams, alpha: f64, alpha_cmd: f64) -> f64 {
    let target = clamp(alpha_cmd, 0.0, p.alpha_max());
    let rate = (target - alpha) / p.tau_th.max(1e-9);
    clamp(rate, -p.alpha_rate_max, p.alpha_rate_max)
}

/// Throttle open area `πD²/4·[1 − cos(α_0 + α)/cos α_0] + A_leak` [m²], α clamped to
/// `[0, α_max]`.
#[must_use]
pub fn throttle_area(p: &EngineParams, alpha: f64) -> f64 {
    let a = clamp(alpha, 0.0, p.alpha_max());
    let bore = 0.25 * PI * p.d_th * p.d_th;
    bore * (1.0 - (p.alpha_0 + a).cos() / p.alpha_0.cos()) + p.a_leak
}

/// Inverse of [`throttle_area`]: the plate angle [rad] giving `area`, or `None` if `area` is
/// below A_leak or above the fully open area.
#[must_use]
pub fn throttle_angle_for_area(p: &EngineParams, area: f64) -> Option<f64> {
    let bore = 0.25 * PI * p.d_th * p.d_th;
    if !is_positive(bore) {
        return None;
    }
    let fraction = (area - p.a_leak) / bore;
    if !(0.0..=1.0).contains(&fraction) {
        return None;
    }
    let c = clamp(p.alpha_0.cos() * (1.0 - fraction), -1.0, 1.0);
    Some(clamp(c.acos() - p.alpha_0, 0.0, p.alpha_max()))
}

/// Critical pressure ratio Π_cr = (2/(κ+1))^(κ/(κ−1)) [-] (0.5283 for κ = 1.4).
#[must_use]
pub fn critical_pressure_ratio(kappa: f64) -> f64 {
    (2.0 / (kappa + 1.0)).powf(kappa / (kappa - 1.0))
}

/// Choked flow function Ψ_cr = sqrt(κ·(2/(κ+1))^((κ+1)/(κ−1))) [-] (0.6847 for κ = 1.4).
#[must_use]
pub fn psi_critical(kappa: f64) -> f64 {
    (kappa * (2.0 / (kappa + 1.0)).powf((kappa + 1.0) / (kappa - 1.0))).sqrt()
}

fn psi_subcritical(pi: f64, kappa: f64) -> f64 {
    let arg = pi.powf(2.0 / kappa) - pi.powf((kappa + 1.0) / kappa);
    (2.0 * kappa / (kappa - 1.0) * arg.max(0.0)).sqrt()
}

/// Compressible orifice flow function Ψ(Π) for downstream/upstream pressure ratio Π:
/// Ψ_cr for Π ≤ Π_cr (also Π < 0), the isentropic branch up to 1 − ε_Π, the straight line
/// from Ψ(1 − ε_Π) to 0 on (1 − ε_Π, 1), and 0 for Π ≥ 1.
#[must_use]
pub fn flow_function(pi: f64, kappa: f64, eps_pi: f64) -> f64 {
    let pi_cr = critical_pressure_ratio(kappa);
    let branch = |x: f64| {
        if x <= pi_cr {
            psi_critical(kappa)
        } else {
            psi_subcritical(x, kappa)
        }
    };
    if pi >= 1.0 {
        0.0
    } else if eps_pi > 0.0 && pi > 1.0 - eps_pi {
        branch(1.0 - eps_pi) * (1.0 - pi) / eps_pi
    } else {
        branch(pi)
    }
}

/// Throttle mass flow [kg/s], positive into the manifold. Forward (p_m ≤ p_amb): upstream
/// ambient (p_amb, T_amb), Π = p_m/p_amb. Reverse (p_m > p_amb): upstream manifold
/// (p_m, T_m), Π = p_amb/p_m, negative sign.
#[must_use]
pub fn throttle_mass_flow(p: &EngineParams, alpha: f64, p_m: f64, p_amb: f64, t_amb: f64) -> f64 {
    let area = throttle_area(p, alpha);
    let (p_up, t_up, p_down, sign) = if p_m <= p_amb {
        (p_amb, t_amb, p_m, 1.0)
    } else {
        (p_m, p.t_m, p_amb, -1.0)
    };
    if !is_positive(p_up) || !is_positive(t_up) {
        return 0.0;
    }
    let psi = flow_function(p_down / p_up, p.kappa, p.eps_pi);
    sign * p.c_d_th * area * p_up / (p.r_gas * t_up).sqrt() * psi
}

/// Volumetric efficiency η_v = η_ω(n)·η_p(p_m) [-] (each factor clamped ≥ 0).
#[must_use]
pub fn volumetric_efficiency(p: &EngineParams, w_e: f64, p_m: f64) -> f64 {
    let n = speed_krpm(w_e).abs();
    let eta_speed = (p.a0 + p.a1 * n + p.a2 * n * n).max(0.0);
    let eta_pressure = if is_positive(p_m) {
        ((p.r_c - (p.p_ex / p_m).powf(1.0 / p.kappa)) / (p.r_c - 1.0)).max(0.0)
    } else {
        0.0
    };
    eta_speed * eta_pressure
}

/// Speed-density cylinder air flow ṁ_cyl = η_v·p_m·V_d·ω_e/(4π·R·T_m) [kg/s]; 0 for ω_e ≤ 0.
#[must_use]
pub fn cylinder_air_flow(p: &EngineParams, w_e: f64, p_m: f64) -> f64 {
    if !is_positive(w_e) || !is_positive(p_m) {
        return 0.0;
    }
    volumetric_efficiency(p, w_e, p_m) * p_m * p.v_d * w_e / (4.0 * PI * p.r_gas * p.t_m)
}

/// Manifold filling ṗ_m = (R·T_m/V_m)(ṁ_th − ṁ_cyl) [Pa/s] (× κ if adiabatic).
#[must_use]
pub fn manifold_pressure_rate(p: &EngineParams, mdot_th: f64, mdot_cyl: f64) -> f64 {
    let gain = p.r_gas * p.t_m / p.v_m;
    let gain = if p.manifold_adiabatic {
        gain * p.kappa
    } else {
        gain
    };
    gain * (mdot_th - mdot_cyl)
}

/// Film evaporation time constant τ_f = max(τ_f,min, τ_f0 − slope·n) [s].
#[must_use]
pub fn fuel_film_time_constant(p: &EngineParams, w_e: f64) -> f64 {
    (p.tau_f0 - p.tau_f_slope * speed_krpm(w_e)).max(p.tau_f_min)
}

/// Injected fuel flow ṁ_fi [kg/s] for the given mode; 0 when `fuel_cut` or not `running`.
#[must_use]
pub fn injected_fuel_flow(
    p: &EngineParams,
    mode: FuelMode,
    lambda_cmd: f64,
    fuel_cmd: f64,
    mdot_cyl: f64,
    fuel_cut: bool,
    running: bool,
) -> f64 {
    if fuel_cut || !running {
        return 0.0;
    }
    match mode {
        FuelMode::LambdaTarget => mdot_cyl.max(0.0) / (lambda_cmd.max(p.lambda_cmd_min) * p.afr_s),
        FuelMode::External => fuel_cmd.max(0.0),
    }
}

/// Wall-wetting balance of one evaluation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WallWetting {
    /// dm_ff/dt = X·ṁ_fi − m_ff/τ_f [kg/s].
    pub d_m_fuel_film: f64,
    /// ṁ_f,cyl = (1 − X)·ṁ_fi + m_ff/τ_f [kg/s].
    pub mdot_f_cyl: f64,
}

/// Aquino/Hendricks wall wetting (spec §3.3): film rate and cylinder fuel flow.
#[must_use]
pub fn wall_wetting(p: &EngineParams, mdot_fi: f64, m_fuel_film: f64, tau_f: f64) -> WallWetting {
    let evaporation = m_fuel_film / tau_f.max(1e-9);
    WallWetting {
        d_m_fuel_film: p.x_wall * mdot_fi - evaporation,
        mdot_f_cyl: (1.0 - p.x_wall) * mdot_fi + evaporation,
    }
}

/// Burned-fuel rate and misfire flag: `ṁ_b = min(ṁ_f,cyl, ṁ_cyl/AFR_s)` (≥ 0) unless
/// λ > λ_max (tested as `ṁ_cyl > λ_max·AFR_s·ṁ_f,cyl`, valid for zero fuel).
#[must_use]
pub fn burned_fuel_rate(p: &EngineParams, mdot_cyl: f64, mdot_f_cyl: f64) -> (f64, bool) {
    let misfire = mdot_cyl > p.lambda_max * p.afr_s * mdot_f_cyl;
    if misfire {
        (0.0, true)
    } else {
        (mdot_f_cyl.min(mdot_cyl / p.afr_s).max(0.0), false)
    }
}

/// In-cylinder λ = ṁ_cyl/(AFR_s·ṁ_f,cyl), capped at `lambda_out_max` (zero fuel → cap).
#[must_use]
pub fn lambda_of(p: &EngineParams, mdot_cyl: f64, mdot_f_cyl: f64) -> f64 {
    let fuel_air = p.afr_s * mdot_f_cyl;
    if fuel_air * p.lambda_out_max <= mdot_cyl.max(0.0) {
        p.lambda_out_max
    } else {
        (mdot_cyl.max(0.0) / fuel_air).max(0.0)
    }
}

/// Target of the gross-torque lag η_ig·Q_LHV·ṁ_b/max(ω_e, ω_stall) [N·m].
#[must_use]
pub fn gross_torque_target(p: &EngineParams, mdot_burned: f64, w_e: f64) -> f64 {
    p.eta_ig * p.q_lhv * mdot_burned / w_e.max(p.w_stall).max(1e-6)
}

/// Induction-to-power lag τ_ip = Δθ_ip/max(ω_e, ω_stall) [s].
#[must_use]
pub fn induction_to_power_time_constant(p: &EngineParams, w_e: f64) -> f64 {
    p.dtheta_ip / w_e.max(p.w_stall).max(1e-6)
}

/// MBT spark advance `clamp(20 + 4n − 10·p_m/p_amb, 10, 45)` [deg].
#[must_use]
pub fn sigma_mbt_deg(p: &EngineParams, w_e: f64, p_m: f64, p_amb: f64) -> f64 {
    let load = p_m / p_amb.max(1.0);
    clamp(
        p.sigma_mbt0 + p.sigma_mbt_speed * speed_krpm(w_e) - p.sigma_mbt_load * load,
        p.sigma_mbt_min,
        p.sigma_mbt_max,
    )
}

/// Spark efficiency η_σ = max(0, 1 − c_σ(σ − σ_MBT)²) [-] (angles in deg).
#[must_use]
pub fn spark_efficiency(p: &EngineParams, spark_deg: f64, sigma_mbt_deg: f64) -> f64 {
    let d = spark_deg - sigma_mbt_deg;
    (1.0 - p.c_sigma * d * d).max(0.0)
}

/// Friction mean effective pressure fmep(n) = fmep0 + fmep1·|n| + fmep2·n² [Pa], n in krpm.
#[must_use]
pub fn fmep(p: &EngineParams, n_krpm: f64) -> f64 {
    let n = n_krpm.abs();
    p.fmep0 + p.fmep1 * n + p.fmep2 * n * n
}

/// Friction + pumping torque `V_d/(4π)·[fmep(n) + (p_ex − p_m)]·tanh(ω_e/ω_ε)` [N·m].
#[must_use]
pub fn friction_pumping_torque(p: &EngineParams, w_e: f64, p_m: f64) -> f64 {
    p.v_d / (4.0 * PI) * (fmep(p, speed_krpm(w_e)) + (p.p_ex - p_m)) * smooth_sign(w_e, p.w_eps)
}

/// Static resistance of the stopped engine (ω_e → 0): `V_d/(4π)·[fmep(0) + p_ex − p_m] + T_acc`,
/// floored at 0 [N·m]; the limit for the no-reverse hold of §3.4/§4.5.
#[must_use]
pub fn friction_breakaway_torque(p: &EngineParams, p_m: f64) -> f64 {
    (p.v_d / (4.0 * PI) * (p.fmep0 + p.p_ex - p_m) + p.t_acc).max(0.0)
}

/// The fuel path of §3.3 for the cylinder air flow `mdot_cyl`: injection, wall wetting, λ and
/// the burned fuel (0 when not running).
struct FuelPath {
    mdot_fi: f64,
    tau_f: f64,
    film: WallWetting,
    lambda: f64,
    misfire: bool,
    mdot_burned: f64,
}

fn fuel_path(p: &EngineParams, s: &EngineState, u: &EngineInputs, mdot_cyl: f64) -> FuelPath {
    let mdot_fi = injected_fuel_flow(
        p,
        u.fuel_mode,
        u.lambda_cmd,
        u.fuel_cmd,
        mdot_cyl,
        u.fuel_cut,
        u.running,
    );
    let tau_f = fuel_film_time_constant(p, u.w_e);
    let film = wall_wetting(p, mdot_fi, s.m_fuel_film, tau_f);
    let (burned, misfire) = burned_fuel_rate(p, mdot_cyl, film.mdot_f_cyl);
    FuelPath {
        mdot_fi,
        tau_f,
        film,
        lambda: lambda_of(p, mdot_cyl, film.mdot_f_cyl),
        misfire,
        mdot_burned: if u.running { burned } else { 0.0 },
    }
}

/// Right-hand side and outputs of the engine (spec §3.3): pure, allocation-free.
#[must_use]
pub fn evaluate(
    p: &EngineParams,
    s: &EngineState,
    u: &EngineInputs,
) -> (EngineDerivatives, EngineOutputs) {
    let w_e = u.w_e;
    let n = speed_krpm(w_e);

    // Throttle plate and air path.
    let (alpha, d_alpha) = if p.throttle_actuator {
        (
            clamp(s.throttle_angle, 0.0, p.alpha_max()),
            throttle_rate(p, s.throttle_angle, u.throttle_cmd),
        )
    } else {
        (clamp(u.throttle_cmd, 0.0, p.alpha_max()), 0.0)
    };
    if p.model == EngineModel::CrossleyCook {
        return crossley_cook::evaluate(p, s, u, alpha, d_alpha);
    }
    let area = throttle_area(p, alpha);
    let mdot_th = throttle_mass_flow(p, alpha, s.p_man, u.p_amb, u.t_amb);
    let eta_v = volumetric_efficiency(p, w_e, s.p_man);
    let mdot_cyl = cylinder_air_flow(p, w_e, s.p_man);
    let d_p_man = manifold_pressure_rate(p, mdot_th, mdot_cyl);

    let FuelPath {
        mdot_fi,
        tau_f,
        film,
        lambda,
        misfire,
        mdot_burned,
    } = fuel_path(p, s, u, mdot_cyl);

    // Torque.
    let t_ig_target = gross_torque_target(p, mdot_burned, w_e);
    let tau_ip = induction_to_power_time_constant(p, w_e);
    let d_t_ig_lag = (t_ig_target - s.t_ig_lag) / tau_ip;
    let sigma_mbt = sigma_mbt_deg(p, w_e, s.p_man, u.p_amb);
    let eta_sigma = spark_efficiency(p, u.spark_adv_deg, sigma_mbt);
    let t_ind = if u.running {
        eta_sigma * s.t_ig_lag
    } else {
        0.0
    };
    let t_fp = friction_pumping_torque(p, w_e, s.p_man);
    let t_acc = p.t_acc * smooth_sign(w_e, p.w_eps);
    let t_e = t_ind - t_fp - t_acc;

    (
        EngineDerivatives {
            d_throttle_angle: d_alpha,
            d_p_man,
            d_m_fuel_film: film.d_m_fuel_film,
            d_t_ig_lag,
        },
        EngineOutputs {
            speed_krpm: n,
            throttle_angle: alpha,
            throttle_area: area,
            pressure_ratio: s.p_man / u.p_amb.max(1.0),
            mdot_th,
            mdot_cyl,
            eta_v,
            mdot_fi,
            mdot_f_cyl: film.mdot_f_cyl,
            tau_f,
            lambda,
            misfire,
            mdot_burned,
            t_ig_target,
            tau_ip,
            sigma_mbt_deg: sigma_mbt,
            spark_efficiency: eta_sigma,
            t_ind,
            t_fp,
            t_acc,
            t_e,
        },
    )
}

/// The states each result of [`evaluate`] reads (see [`crate::plant::deps`]), given those of
/// its state fields, of ω_e and of the spark advance (keep in step with `evaluate`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EngineDeps {
    pub d_throttle_angle: Deps,
    pub d_p_man: Deps,
    pub d_m_fuel_film: Deps,
    pub d_t_ig_lag: Deps,
    /// Brake torque T_e.
    pub t_e: Deps,
    /// Burned-fuel mass flow ṁ_f,cyl (the fuel-energy integral).
    pub mdot_f_cyl: Deps,
}

/// [`EngineDeps`] of [`evaluate`] for state-field dependencies `s` (θ, p_m, m_ff, T_ig,lag).
#[must_use]
pub fn evaluate_deps(p: &EngineParams, s: [Deps; 4], w_e: Deps, spark: Deps) -> EngineDeps {
    let [throttle, p_man, film_mass, t_ig_lag] = s;
    // the plate: the lagged state, or the command
    let alpha = throttle.when(p.throttle_actuator);
    // ṁ_cyl(ω_e, p_m), ṁ_fi(ṁ_cyl), τ_f(ω_e), the film and the burned fuel
    let mdot_cyl = w_e | p_man;
    let film = mdot_cyl | film_mass;
    EngineDeps {
        d_throttle_angle: alpha,
        d_p_man: alpha | mdot_cyl,
        d_m_fuel_film: film,
        d_t_ig_lag: film | t_ig_lag,
        // η_σ(spark, σ_MBT(ω_e, p_m))·T_ig,lag − T_fp(ω_e, p_m) − T_acc(ω_e); Crossley–Cook:
        // the regression of (m_a, AFR(ṁ_cyl, ṁ_f,cyl), σ, ω_e), zero unless fuel burns
        t_e: spark
            | t_ig_lag
            | match p.model {
                EngineModel::MeanValue => mdot_cyl,
                EngineModel::CrossleyCook => film,
            },
        mdot_f_cyl: film,
    }
}

/// The Crossley–Cook (1991) regression engine of §3.6 (`eng_model = 1`), as published in the
/// Modelica Standard Library's ThrottleControl example for a 1.6 L four-cylinder engine (its
/// units: throttle θ [deg], manifold pressure P_m [bar], speed N [rad/s], air flows [g/s],
/// the air charge per intake event m_a [g], spark σ [deg], torque [N·m]).
///
/// * throttle flow ṁ_ai = f(θ) g(P_m), f = 2.821 − 0.05231 θ + 0.10299 θ² − 0.00063 θ³,
///   g = 1 for P_m ≤ P_amb/2, else (2/P_amb)·sqrt(P_m P_amb − P_m²), and 0 above P_amb (the
///   formula has no reverse flow: the root would be imaginary);
/// * pumping ṁ_ao = −0.366 + 0.08979 N P_m − 0.0337 N P_m² + 0.0001 N² P_m, floored at 0
///   (the regression gives −0.366 g/s, air leaving the cylinders into the manifold, at rest);
/// * manifold Ṗ_m = 0.41328 (ṁ_ai − ṁ_ao) [bar/s];
/// * torque T = −181.3 + 379.36 m_a + 21.91 AFR − 0.85 AFR² + 0.26 σ − 0.0028 σ² + 0.027 N
///   − 0.000107 N² + 0.00048 N σ + 2.55 σ m_a − 0.05 σ² m_a (a brake torque: friction and
///   pumping are in the regression), with m_a the charge ṁ_ao·π/N of one 180° intake event,
///   integrated over 180° and delayed by a further 180° — here a first-order lag of the
///   charge with the mean delay of that window, τ = 270°/N (N ≥ ω_stall), on the state
///   `t_ig_lag`, which holds m_a [g] in this model.
///
/// Scaled to the displacement V_d with s = V_d/1.6 L (§3.6): air flows and torque × s, the
/// regressions evaluated for the 1.6 L engine (m_a, P_m its own), and the manifold gain
/// 0.41328/s (a manifold scaled with the displacement keeps the regression's pressure
/// dynamics). The fuel path (injection, wall wetting, λ, misfire) is the mean-value engine's
/// with ṁ_cyl = ṁ_ao; AFR = ṁ_cyl/ṁ_f,cyl; no torque when no fuel burns (stall, fuel cut,
/// misfire). The accessory torque T_acc is subtracted as in §3.3.
pub mod crossley_cook {
    use super::*;

    /// Displacement the regressions were made for [m³].
    pub const DISPLACEMENT: f64 = 1.6e-3;
    /// Manifold gain [bar/g].
    pub const MANIFOLD_GAIN: f64 = 0.41328;

    /// Throttle air flow ṁ_ai [g/s] of the 1.6 L engine.
    #[must_use]
    pub fn throttle_flow(theta_deg: f64, p_m_bar: f64, p_amb_bar: f64) -> f64 {
        let t = theta_deg;
        let f = 2.821 - 0.05231 * t + 0.10299 * t * t - 0.00063 * t * t * t;
        let g = if p_m_bar <= 0.5 * p_amb_bar {
            1.0
        } else if p_m_bar >= p_amb_bar {
            0.0
        } else {
            2.0 / p_amb_bar * (p_m_bar * p_amb_bar - p_m_bar * p_m_bar).sqrt()
        };
        f * g
    }

    /// Cylinder (pumping) air flow ṁ_ao [g/s] of the 1.6 L engine, ≥ 0.
    #[must_use]
    pub fn pumping_flow(n: f64, p_m_bar: f64) -> f64 {
        (-0.366 + 0.08979 * n * p_m_bar - 0.0337 * n * p_m_bar * p_m_bar + 0.0001 * n * n * p_m_bar)
            .max(0.0)
    }

    /// Brake torque of the 1.6 L engine [N·m] at charge `m_a` [g], `afr`, spark `sigma`
    /// [deg] and speed `n` [rad/s].
    #[must_use]
    pub fn torque(m_a: f64, afr: f64, sigma: f64, n: f64) -> f64 {
        -181.3 + 379.36 * m_a + 21.91 * afr - 0.85 * afr * afr + 0.26 * sigma
            - 0.0028 * sigma * sigma
            + 0.027 * n
            - 0.000107 * n * n
            + 0.00048 * n * sigma
            + 2.55 * sigma * m_a
            - 0.05 * sigma * sigma * m_a
    }

    /// [`super::evaluate`] for `eng_model = 1` (plate `alpha` and its rate from the throttle
    /// actuator).
    pub(super) fn evaluate(
        p: &EngineParams,
        s: &EngineState,
        u: &EngineInputs,
        alpha: f64,
        d_alpha: f64,
    ) -> (EngineDerivatives, EngineOutputs) {
        let w_e = u.w_e;
        let scale = p.v_d / DISPLACEMENT;
        let (p_m, p_amb) = (s.p_man * 1e-5, u.p_amb * 1e-5);
        let n_pump = w_e.max(0.0);
        let mdot_ai = throttle_flow(alpha.to_degrees(), p_m, p_amb);
        let mdot_ao = pumping_flow(n_pump, p_m);
        let d_p_man = MANIFOLD_GAIN * (mdot_ai - mdot_ao) * 1e5;
        // per intake event (180°), its window's mean delay 270°
        let n = w_e.max(p.w_stall);
        let charge = mdot_ao * PI / n;
        let tau = 1.5 * PI / n;
        let (mdot_th, mdot_cyl) = (scale * mdot_ai * 1e-3, scale * mdot_ao * 1e-3);
        let FuelPath {
            mdot_fi,
            tau_f,
            film,
            lambda,
            misfire,
            mdot_burned,
        } = fuel_path(p, s, u, mdot_cyl);
        let t_ind = if mdot_burned > 0.0 {
            let afr = mdot_cyl / film.mdot_f_cyl;
            scale * torque(s.t_ig_lag, afr, u.spark_adv_deg, w_e)
        } else {
            0.0
        };
        let t_acc = p.t_acc * smooth_sign(w_e, p.w_eps);
        (
            EngineDerivatives {
                d_throttle_angle: d_alpha,
                d_p_man,
                d_m_fuel_film: film.d_m_fuel_film,
                d_t_ig_lag: (charge - s.t_ig_lag) / tau,
            },
            EngineOutputs {
                speed_krpm: speed_krpm(w_e),
                throttle_angle: alpha,
                throttle_area: throttle_area(p, alpha),
                pressure_ratio: s.p_man / u.p_amb.max(1.0),
                mdot_th,
                mdot_cyl,
                eta_v: 0.0,
                mdot_fi,
                mdot_f_cyl: film.mdot_f_cyl,
                tau_f,
                lambda,
                misfire,
                mdot_burned,
                t_ig_target: charge,
                tau_ip: tau,
                sigma_mbt_deg: sigma_mbt_deg(p, w_e, s.p_man, u.p_amb),
                spark_efficiency: 1.0,
                t_ind,
                t_fp: 0.0,
                t_acc,
                t_e: t_ind - t_acc,
            },
        )
    }
}

/// Steady manifold pressure [Pa abs] for a fixed plate angle and speed: the root of
/// `ṁ_th(p_m) − ṁ_cyl(p_m)` on `[0, p_amb]` (monotone decreasing, so unique). Returns p_amb
/// for ω_e ≤ 0 (no cylinder flow) and 0 if the throttle passes no air at all.
#[must_use]
pub fn steady_manifold_pressure(
    p: &EngineParams,
    throttle_angle: f64,
    w_e: f64,
    p_amb: f64,
    t_amb: f64,
) -> f64 {
    if !is_positive(p_amb) {
        return 0.0;
    }
    let residual = |pm: f64| {
        throttle_mass_flow(p, throttle_angle, pm, p_amb, t_amb) - cylinder_air_flow(p, w_e, pm)
    };
    let r0 = residual(0.0);
    if r0 <= 0.0 {
        return 0.0;
    }
    if residual(p_amb) >= 0.0 {
        return p_amb;
    }
    solve_bracketed(residual, 0.0, p_amb, 1e-9 * p_amb, 200).x
}

/// A settled engine operating point (all lags settled: throttle at its angle, film mass at
/// equilibrium, T_ig,lag at its target), with the full evaluation at that point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SteadyOperatingPoint {
    /// Settled state (feed it to [`evaluate`] with `inputs` to reproduce `outputs`; all four
    /// derivatives are zero whenever the throttle can hold the manifold pressure).
    pub state: EngineState,
    /// Inputs used (fuel mode 0 with the given λ, spark = σ_MBT − retard).
    pub inputs: EngineInputs,
    /// Outputs at the settled state.
    pub outputs: EngineOutputs,
}

/// Plate angle [rad] whose steady throttle flow equals the cylinder flow at manifold pressure
/// `p_man` and speed `w_e` (closed-form inverse of A_th). `None` if no angle does: `p_man ≥
/// p_amb`, ω_e ≤ 0, the leakage alone already passes more air (`p_man` too low), or even the
/// fully open plate passes too little (`p_man` too close to ambient for this speed).
#[must_use]
pub fn throttle_for_steady_flow(
    p: &EngineParams,
    p_man: f64,
    w_e: f64,
    ambient: Ambient,
) -> Option<f64> {
    let area = steady_flow_area(p, p_man, w_e, ambient)?;
    throttle_angle_for_area(p, area)
}

fn steady_flow_area(p: &EngineParams, p_man: f64, w_e: f64, ambient: Ambient) -> Option<f64> {
    if !is_positive(ambient.p_amb) || !is_positive(ambient.t_amb) || p_man >= ambient.p_amb {
        return None;
    }
    let mdot_cyl = cylinder_air_flow(p, w_e, p_man);
    let psi = flow_function(p_man / ambient.p_amb, p.kappa, p.eps_pi);
    let flow_per_area = p.c_d_th * ambient.p_amb / (p.r_gas * ambient.t_amb).sqrt() * psi;
    if !is_positive(mdot_cyl) || !is_positive(flow_per_area) {
        return None;
    }
    Some(mdot_cyl / flow_per_area)
}

/// Settled operating point at speed `w_e` and **given** manifold pressure `p_man`, with
/// λ target `lambda` (fuel mode 0) and spark `σ_MBT − spark_retard_deg`. Running if
/// ω_e ≥ ω_stall. The state's throttle angle is [`throttle_for_steady_flow`] (then ṗ_m = 0);
/// if no angle reaches `p_man` it is α_max when more air is needed and 0 when less (ṗ_m ≠ 0
/// then; torque outputs are unaffected by the throttle).
#[must_use]
pub fn steady_operating_point(
    p: &EngineParams,
    w_e: f64,
    p_man: f64,
    spark_retard_deg: f64,
    lambda: f64,
    ambient: Ambient,
) -> SteadyOperatingPoint {
    let alpha = match steady_flow_area(p, p_man, w_e, ambient) {
        Some(area) => match throttle_angle_for_area(p, area) {
            Some(a) => a,
            None if area > p.a_leak => p.alpha_max(),
            None => 0.0,
        },
        None => 0.0,
    };
    settle(p, alpha, w_e, p_man, spark_retard_deg, lambda, ambient)
}

/// Settled operating point for a fixed **throttle angle** (manifold pressure from
/// [`steady_manifold_pressure`]); the initial state for `init_mode` 0/1 of spec §8.
#[must_use]
pub fn steady_state(
    p: &EngineParams,
    throttle_angle: f64,
    w_e: f64,
    spark_retard_deg: f64,
    lambda: f64,
    ambient: Ambient,
) -> SteadyOperatingPoint {
    let alpha = clamp(throttle_angle, 0.0, p.alpha_max());
    let p_man = steady_manifold_pressure(p, alpha, w_e, ambient.p_amb, ambient.t_amb);
    settle(p, alpha, w_e, p_man, spark_retard_deg, lambda, ambient)
}

fn settle(
    p: &EngineParams,
    alpha: f64,
    w_e: f64,
    p_man: f64,
    spark_retard_deg: f64,
    lambda: f64,
    ambient: Ambient,
) -> SteadyOperatingPoint {
    let sigma = sigma_mbt_deg(p, w_e, p_man, ambient.p_amb) - spark_retard_deg;
    let inputs = EngineInputs {
        throttle_cmd: alpha,
        spark_adv_deg: sigma,
        lambda_cmd: lambda,
        fuel_cmd: 0.0,
        fuel_mode: FuelMode::LambdaTarget,
        fuel_cut: false,
        running: w_e >= p.w_stall,
        w_e,
        p_amb: ambient.p_amb,
        t_amb: ambient.t_amb,
    };
    let mut state = EngineState {
        throttle_angle: alpha,
        p_man,
        m_fuel_film: 0.0,
        t_ig_lag: 0.0,
    };
    // Pass 1: injected fuel and τ_f → settled film (ṁ_f,cyl = ṁ_fi).
    let (_, first) = evaluate(p, &state, &inputs);
    state.m_fuel_film = p.x_wall * first.mdot_fi * first.tau_f;
    // Pass 2: burned fuel with the settled film → settled lag state.
    let (_, second) = evaluate(p, &state, &inputs);
    state.t_ig_lag = second.t_ig_target;
    let (_, outputs) = evaluate(p, &state, &inputs);
    SteadyOperatingPoint {
        state,
        inputs,
        outputs,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::plant_support::test_util::rel;

    const BAR: f64 = 1e5;

    fn rpm(n: f64) -> f64 {
        n * 2.0 * PI / 60.0
    }

    fn inputs(w_e: f64) -> EngineInputs {
        EngineInputs {
            throttle_cmd: 0.1,
            spark_adv_deg: 20.0,
            lambda_cmd: 1.0,
            fuel_cmd: 0.0,
            fuel_mode: FuelMode::LambdaTarget,
            fuel_cut: false,
            running: true,
            w_e,
            p_amb: P_AMB_STANDARD,
            t_amb: T_AMB_STANDARD,
        }
    }

    /// §10 #27: the Crossley–Cook engine's torque is the regression of §3.6 (typed anew
    /// here from the spec) at the state's air charge, the in-cylinder AFR, the spark advance
    /// and the speed, scaled by V_d/1.6 L, to 1e-9 relative; the manifold rate is the
    /// regression's flow balance.
    #[test]
    fn crossley_cook_torque_is_the_published_regression_check27() {
        let p = EngineParams {
            model: EngineModel::CrossleyCook,
            ..EngineParams::default()
        };
        let scale = 1.984 / 1.6;
        let regression = |m: f64, afr: f64, sg: f64, n: f64| {
            -181.3 + 379.36 * m + 21.91 * afr - 0.85 * afr.powi(2) + 0.26 * sg - 0.0028 * sg.powi(2)
                + 0.027 * n
                - 0.000107 * n.powi(2)
                + 0.00048 * n * sg
                + 2.55 * sg * m
                - 0.05 * sg.powi(2) * m
        };
        let mut checked = 0;
        for (rpm_e, pm_bar, m_a, sigma, lambda) in [
            (800.0, 0.35, 0.08, 15.0, 1.0),
            (2000.0, 0.6, 0.25, 25.0, 0.9),
            (3500.0, 0.95, 0.42, 32.0, 1.1),
            (5500.0, 0.8, 0.35, 40.0, 1.0),
        ] {
            let w = rpm(rpm_e);
            let s = EngineState {
                throttle_angle: 20f64.to_radians(),
                p_man: pm_bar * BAR,
                m_fuel_film: 1e-6,
                t_ig_lag: m_a,
            };
            let u = EngineInputs {
                spark_adv_deg: sigma,
                lambda_cmd: lambda,
                ..inputs(w)
            };
            let (d, o) = evaluate(&p, &s, &u);
            let afr = o.mdot_cyl / o.mdot_f_cyl;
            let t_ref = scale * regression(m_a, afr, sigma, w);
            assert!(
                (o.t_ind / t_ref - 1.0).abs() < 1e-9,
                "{rpm_e} rpm: {} vs {t_ref}",
                o.t_ind
            );
            assert_eq!(o.t_e, o.t_ind - o.t_acc);
            // Ṗ_m = 0.41328 (ṁ_ai − ṁ_ao) [bar/s] of the 1.6 L engine (flows in g/s), with
            // g(P_m) at this P_amb
            let theta: f64 = 20.0;
            let f = 2.821 - 0.05231 * theta + 0.10299 * theta.powi(2) - 0.00063 * theta.powi(3);
            let p_amb = u.p_amb / BAR;
            let g = if pm_bar <= 0.5 * p_amb {
                1.0
            } else {
                2.0 / p_amb * (pm_bar * p_amb - pm_bar * pm_bar).sqrt()
            };
            let pumping = -0.366 + 0.08979 * w * pm_bar - 0.0337 * w * pm_bar * pm_bar
                + 0.0001 * w * w * pm_bar;
            let dp_ref = 0.41328 * (f * g - pumping) * BAR;
            assert!(
                (d.d_p_man / dp_ref - 1.0).abs() < 1e-9,
                "{} vs {dp_ref}",
                d.d_p_man
            );
            assert!(
                (o.mdot_cyl / (scale * pumping * 1e-3) - 1.0).abs() < 1e-12,
                "cylinder air"
            );
            checked += 1;
        }
        assert_eq!(checked, 4);
    }

    #[test]
    fn defaults_are_valid() {
        assert!(EngineParams::default().validate().is_ok());
        let bad = EngineParams {
            kappa: 1.0,
            ..EngineParams::default()
        };
        assert_eq!(bad.validate().map_err(|e| e.parameter), Err("kappa"));
    }

    #[test]
    fn throttle_area_closed_form() {
        let p = EngineParams::default();
        assert!((throttle_area(&p, 0.0) - 2.0e-6).abs() < 1e-18);
        let full = 0.25 * PI * 0.056 * 0.056 + 2.0e-6;
        assert!(rel(throttle_area(&p, p.alpha_max()), full) < 1e-12);
        assert!(rel(throttle_area(&p, 10.0), full) < 1e-12); // clamped
        assert_eq!(throttle_area(&p, -1.0), throttle_area(&p, 0.0));
        let a = 10f64.to_radians();
        let expect = 0.25
            * PI
            * 0.056f64.powi(2)
            * (1.0 - (17f64.to_radians()).cos() / (7f64.to_radians()).cos())
            + 2.0e-6;
        assert!(rel(throttle_area(&p, a), expect) < 1e-12);
        // Inverse.
        for deg in [0.5, 1.5, 6.0, 30.0, 80.0] {
            let a = f64::to_radians(deg);
            let back = throttle_angle_for_area(&p, throttle_area(&p, a)).unwrap_or(f64::NAN);
            assert!((back - a).abs() < 1e-10, "{deg}: {back}");
        }
        assert!(throttle_angle_for_area(&p, 1e-7).is_none());
        assert!(throttle_angle_for_area(&p, 1.0).is_none());
    }

    #[test]
    fn flow_function_critical_values_and_regularisation() {
        let k = 1.4;
        assert!((critical_pressure_ratio(k) - 0.5283).abs() < 5e-5);
        assert!((psi_critical(k) - 0.6847).abs() < 5e-5);
        // Continuity at Π_cr.
        let pc = critical_pressure_ratio(k);
        assert!((flow_function(pc + 1e-12, k, 0.01) - psi_critical(k)).abs() < 1e-6);
        assert_eq!(flow_function(0.2, k, 0.01), psi_critical(k));
        assert_eq!(flow_function(-1.0, k, 0.01), psi_critical(k));
        // Subcritical closed form at Π = 0.8.
        let pi: f64 = 0.8;
        let expect = (7.0 * (pi.powf(2.0 / 1.4) - pi.powf(2.4 / 1.4))).sqrt();
        assert!((flow_function(pi, k, 0.01) - expect).abs() < 1e-14);
        // Regularised line: Ψ(0.995) = Ψ(0.99)/2, Ψ(1) = 0, continuous at 0.99.
        let psi99 = flow_function(0.99, k, 0.01);
        assert!((flow_function(0.995, k, 0.01) - 0.5 * psi99).abs() < 1e-12);
        assert!((flow_function(0.99 + 1e-12, k, 0.01) - psi99).abs() < 1e-9);
        assert_eq!(flow_function(1.0, k, 0.01), 0.0);
        assert_eq!(flow_function(1.3, k, 0.01), 0.0);
        // Without the regularisation the slope at Π → 1 is unbounded.
        assert!(flow_function(0.9999, k, 0.0) > 10.0 * flow_function(0.9999, k, 0.01));
    }

    #[test]
    fn throttle_flow_forward_choked_and_reverse() {
        let p = EngineParams::default();
        let a = 0.3;
        let (pa, ta) = (P_AMB_STANDARD, T_AMB_STANDARD);
        let choked = throttle_mass_flow(&p, a, 0.3 * pa, pa, ta);
        let expect = 0.8 * throttle_area(&p, a) * pa / (287.0 * ta).sqrt() * psi_critical(1.4);
        assert!(rel(choked, expect) < 1e-12);
        assert_eq!(throttle_mass_flow(&p, a, pa, pa, ta), 0.0);
        // Reverse flow: upstream is the manifold at T_m.
        let pm = 1.3 * pa;
        let rev = throttle_mass_flow(&p, a, pm, pa, ta);
        let expect = -0.8 * throttle_area(&p, a) * pm / (287.0 * 305.0f64).sqrt()
            * flow_function(pa / pm, 1.4, 0.01);
        assert!(rev < 0.0 && rel(rev, expect) < 1e-12);
        // Continuous through Π = 1.
        let eps = 1e-3;
        assert!(throttle_mass_flow(&p, a, pa * (1.0 - 1e-9), pa, ta).abs() < eps * choked);
        assert!(throttle_mass_flow(&p, a, pa * (1.0 + 1e-9), pa, ta).abs() < eps * choked);
    }

    #[test]
    fn cylinder_flow_closed_form_and_guards() {
        let p = EngineParams::default();
        let w = rpm(2000.0);
        let pm = 0.5 * BAR;
        let n = 2.0;
        let eta_w = 0.84 + 0.062 * n - 0.0066 * n * n;
        let eta_p = (10.5 - (1.05e5 / pm).powf(1.0 / 1.4)) / 9.5;
        let expect = eta_w * eta_p * pm * 1.984e-3 * w / (4.0 * PI * 287.0 * 305.0);
        assert!(rel(cylinder_air_flow(&p, w, pm), expect) < 1e-12);
        assert_eq!(cylinder_air_flow(&p, 0.0, pm), 0.0);
        assert_eq!(cylinder_air_flow(&p, -10.0, pm), 0.0);
        assert_eq!(cylinder_air_flow(&p, w, 0.0), 0.0);
        assert_eq!(cylinder_air_flow(&p, w, -5.0), 0.0);
        assert_eq!(cylinder_air_flow(&p, w, 3000.0), 0.0); // η_p clamp below ≈ 3.9 kPa
    }

    #[test]
    fn wot_reference_table_section_3_7() {
        // §3.7 / §10 #3: p_m = 0.97 bar, λ = 1, MBT, T_acc included.
        let p = EngineParams::default();
        let table = [
            (1000.0, 16.3, 170.4, 17.8),
            (2000.0, 34.1, 177.1, 37.1),
            (3000.0, 52.8, 180.2, 56.6),
            (3500.0, 62.2, 180.5, 66.1),
            (4000.0, 71.6, 179.8, 75.3),
            (5000.0, 89.7, 175.9, 92.1),
            (6000.0, 106.5, 168.4, 105.8),
            (6500.0, 114.1, 163.3, 111.1),
        ];
        for (n, mdot_gs, t_e, p_kw) in table {
            let w = rpm(n);
            let op = steady_operating_point(&p, w, 0.97 * BAR, 0.0, 1.0, Ambient::default());
            let o = op.outputs;
            assert!(
                rel(o.mdot_cyl * 1e3, mdot_gs) < 0.01,
                "{n}: {}",
                o.mdot_cyl * 1e3
            );
            assert!(rel(o.t_e, t_e) < 0.01, "{n}: {}", o.t_e);
            assert!(
                rel(o.t_e * w * 1e-3, p_kw) < 0.01,
                "{n}: {}",
                o.t_e * w * 1e-3
            );
            // Much tighter than the tolerance: the table rounds to the last digit.
            assert!((o.t_e - t_e).abs() < 0.051, "{n}: {}", o.t_e);
            assert_eq!(o.spark_efficiency, 1.0);
            assert!((o.lambda - 1.0).abs() < 1e-12);
            // Settled: all derivatives are zero (0.97 bar needs a part-open plate: the model's
            // own full-open throttle gives ≈ 1.00–1.01 bar, see `true_wot_exceeds_table`).
            let (d, _) = evaluate(&p, &op.state, &op.inputs);
            assert!(d.d_m_fuel_film.abs() < 1e-15);
            assert!(d.d_t_ig_lag.abs() < 1e-9);
            assert!(d.d_p_man.abs() < 1e-6, "{n}: {}", d.d_p_man);
            assert!(op.state.throttle_angle < p.alpha_max());
        }
    }

    #[test]
    fn true_wot_exceeds_table() {
        // Spec §3.7 fixes p_m = 0.97 bar; the spec's own throttle (D_th = 56 mm, fully open)
        // loses only 0.2–1.5 kPa, so a free-running WOT steady state gives ≈ 5 % more torque
        // than the table (documented discrepancy; §10 #3 must impose p_m = 0.97 bar).
        let p = EngineParams::default();
        for (n, t_table) in [(1000.0, 170.4), (3000.0, 180.2), (6500.0, 163.3)] {
            let op = steady_state(&p, p.alpha_max(), rpm(n), 0.0, 1.0, Ambient::default());
            assert!(op.state.p_man > 0.99 * BAR && op.state.p_man < P_AMB_STANDARD);
            let excess = op.outputs.t_e / t_table - 1.0;
            assert!(excess > 0.03 && excess < 0.07, "{n}: {}", op.outputs.t_e);
            let (d, _) = evaluate(&p, &op.state, &op.inputs);
            assert!(d.d_p_man.abs() < 1.0, "{n}: {}", d.d_p_man);
        }
        // The part-load plate angle that gives 0.97 bar, e.g. at 3000 rpm.
        let a = throttle_for_steady_flow(&p, 0.97 * BAR, rpm(3000.0), Ambient::default());
        assert!(a.is_some_and(|a| a < p.alpha_max()));
        // Unreachable pressures.
        assert!(
            throttle_for_steady_flow(&p, P_AMB_STANDARD, rpm(3000.0), Ambient::default()).is_none()
        );
        assert!(throttle_for_steady_flow(&p, 0.5 * BAR, 0.0, Ambient::default()).is_none());
        assert!(throttle_for_steady_flow(&p, 0.01 * BAR, rpm(750.0), Ambient::default()).is_none());
    }

    /// Manifold pressure for idle torque balance T_ind − T_fp = external load.
    fn idle_balance(p: &EngineParams, w: f64, load: f64, retard: f64) -> SteadyOperatingPoint {
        let g = |pm: f64| {
            let o = steady_operating_point(p, w, pm, retard, 1.0, Ambient::default()).outputs;
            o.t_ind - o.t_fp - load
        };
        let root = solve_bracketed(g, 0.1 * BAR, 0.9 * BAR, 1e-6, 200);
        steady_operating_point(p, w, root.x, retard, 1.0, Ambient::default())
    }

    #[test]
    fn idle_point_section_3_7() {
        // 750 rpm, 7 N·m external load (T_acc + T_pump), 10° below MBT.
        let p = EngineParams::default();
        let w = rpm(750.0);
        let op = idle_balance(&p, w, 7.0, 10.0);
        let o = op.outputs;
        let pm = op.state.p_man;
        assert!(rel(pm / BAR, 0.21) < 0.05, "p_m = {}", pm / BAR);
        assert!(rel(o.mdot_cyl * 1e3, 2.05) < 0.01, "{}", o.mdot_cyl * 1e3);
        assert!(rel(o.t_fp, 22.9) < 0.01, "{}", o.t_fp);
        assert!((o.spark_efficiency - (1.0 - 4.5e-4 * 100.0)).abs() < 1e-12);
        // Throttle for the flow balance (closed-form inverse of A_th), ≈ 1.5°.
        let psi = flow_function(pm / P_AMB_STANDARD, 1.4, 0.01);
        let area = o.mdot_cyl * (287.0 * T_AMB_STANDARD).sqrt() / (0.8 * P_AMB_STANDARD * psi);
        let alpha = throttle_angle_for_area(&p, area).unwrap_or(f64::NAN);
        assert!(
            rel(alpha.to_degrees(), 1.5) < 0.01,
            "{}",
            alpha.to_degrees()
        );
        assert_eq!(op.state.throttle_angle, alpha);
        let by_helper = throttle_for_steady_flow(&p, pm, w, Ambient::default()).unwrap_or(f64::NAN);
        assert_eq!(by_helper, alpha);
        let (d, _) = evaluate(&p, &op.state, &op.inputs);
        assert!(d.d_p_man.abs() < 1e-6, "{}", d.d_p_man);
        // And the steady manifold solve at that throttle returns the same p_m.
        let pm_back = steady_manifold_pressure(&p, alpha, w, P_AMB_STANDARD, T_AMB_STANDARD);
        assert!(rel(pm_back, pm) < 1e-6);
        // Brake torque = 7 − T_acc = 2 N·m (the pump's share).
        assert!((o.t_e - 2.0).abs() < 1e-4);
    }

    fn tau_lin_total(p: &EngineParams, alpha: f64, w: f64, pm: f64) -> f64 {
        let h = 1.0;
        let f = |x: f64| {
            throttle_mass_flow(p, alpha, x, P_AMB_STANDARD, T_AMB_STANDARD)
                - cylinder_air_flow(p, w, x)
        };
        let d = (f(pm + h) - f(pm - h)) / (2.0 * h);
        -1.0 / (p.r_gas * p.t_m / p.v_m * d)
    }

    fn tau_lin_cyl(p: &EngineParams, w: f64, pm: f64) -> f64 {
        let h = 1.0;
        let d = (cylinder_air_flow(p, w, pm + h) - cylinder_air_flow(p, w, pm - h)) / (2.0 * h);
        1.0 / (p.r_gas * p.t_m / p.v_m * d)
    }

    #[test]
    fn manifold_check_10_steady_pressures_and_time_constant() {
        let p = EngineParams::default();
        let w = rpm(2000.0);
        let a6 = 6f64.to_radians();
        let pm6 = steady_manifold_pressure(&p, a6, w, P_AMB_STANDARD, T_AMB_STANDARD);
        let pm3 =
            steady_manifold_pressure(&p, 3f64.to_radians(), w, P_AMB_STANDARD, T_AMB_STANDARD);
        assert!(rel(pm6 / BAR, 0.298) < 0.005, "{}", pm6 / BAR);
        assert!(rel(pm3 / BAR, 0.161) < 0.005, "{}", pm3 / BAR);
        // Choked at 6° and 6.3° (Π < Π_cr), so the throttle adds nothing to ∂/∂p_m.
        let pm63 =
            steady_manifold_pressure(&p, 6.3f64.to_radians(), w, P_AMB_STANDARD, T_AMB_STANDARD);
        assert!(pm63 / P_AMB_STANDARD < critical_pressure_ratio(1.4));
        let tau = tau_lin_total(&p, a6, w, pm6);
        assert!(rel(tau, 0.094) < 0.10, "tau = {tau}");
        assert!(rel(tau, 0.094) < 0.01, "tau = {tau}");
        // The cruder estimate 4πV_m/(η_v V_d ω_e) = 114 ms.
        let crude = 4.0 * PI * p.v_m / (volumetric_efficiency(&p, w, pm6) * p.v_d * w);
        assert!(rel(crude, 0.114) < 0.01, "{crude}");
    }

    #[test]
    fn manifold_time_constants_section_3_7() {
        let p = EngineParams::default();
        let idle = idle_balance(&p, rpm(750.0), 7.0, 10.0);
        for (w, pm, tau_ref, crude_ref) in [
            (rpm(750.0), idle.state.p_man, 0.271, 0.354),
            (rpm(2000.0), 0.5 * BAR, 0.092, 0.104),
            (rpm(3000.0), 0.5 * BAR, 0.059, 0.068),
        ] {
            let tau = tau_lin_cyl(&p, w, pm);
            assert!(rel(tau, tau_ref) < 0.01, "{w}: {tau}");
            let crude = 4.0 * PI * p.v_m / (volumetric_efficiency(&p, w, pm) * p.v_d * w);
            assert!(rel(crude, crude_ref) < 0.01, "{w}: {crude}");
        }
    }

    #[test]
    fn steady_manifold_pressure_robust() {
        let p = EngineParams::default();
        for alpha in [-1.0, 0.0, 1e-3, 0.05, 0.3, 1.0, p.alpha_max(), 3.0] {
            for w in [-100.0, 0.0, 1.0, rpm(750.0), rpm(6500.0), 1e5] {
                let pm = steady_manifold_pressure(&p, alpha, w, P_AMB_STANDARD, T_AMB_STANDARD);
                assert!(pm.is_finite() && (0.0..=P_AMB_STANDARD).contains(&pm));
                if w > 0.0 && pm > 0.0 && pm < P_AMB_STANDARD {
                    let r = throttle_mass_flow(&p, alpha, pm, P_AMB_STANDARD, T_AMB_STANDARD)
                        - cylinder_air_flow(&p, w, pm);
                    assert!(r.abs() < 1e-9, "{alpha} {w}: {r}");
                }
            }
        }
        assert_eq!(
            steady_manifold_pressure(&p, 0.2, 0.0, P_AMB_STANDARD, 298.0),
            P_AMB_STANDARD
        );
        // WOT: close to ambient (≈ 0.97–0.99 bar depending on speed).
        let pm = steady_manifold_pressure(&p, p.alpha_max(), rpm(3000.0), P_AMB_STANDARD, 298.0);
        assert!(pm > 0.95 * P_AMB_STANDARD && pm < P_AMB_STANDARD);
        // Closed throttle and no leakage: nothing flows in.
        let sealed = EngineParams { a_leak: 0.0, ..p };
        let pm = steady_manifold_pressure(&sealed, 0.0, rpm(2000.0), P_AMB_STANDARD, 298.0);
        assert!(pm < 4e3, "{pm}");
    }

    #[test]
    fn spark_step_check_12() {
        let p = EngineParams::default();
        let op = steady_operating_point(&p, rpm(2000.0), 0.5 * BAR, 0.0, 1.0, Ambient::default());
        let mbt = op.outputs.sigma_mbt_deg;
        let expect = 20.0 + 4.0 * 2.0 - 10.0 * 0.5 * BAR / P_AMB_STANDARD;
        assert!((mbt - expect).abs() < 1e-12);
        let mut u = op.inputs;
        u.spark_adv_deg = mbt - 20.0;
        let (_, retarded) = evaluate(&p, &op.state, &u);
        let cut = 1.0 - retarded.t_ind / op.outputs.t_ind;
        assert!((cut - 0.18).abs() < 1e-12, "{cut}");
        // Instantaneous: same state, the lag target is unchanged.
        assert_eq!(retarded.t_ig_target, op.outputs.t_ig_target);
        // σ_MBT clamps.
        assert_eq!(sigma_mbt_deg(&p, 0.0, P_AMB_STANDARD, P_AMB_STANDARD), 10.0);
        assert_eq!(
            sigma_mbt_deg(&p, rpm(9000.0), 0.2 * BAR, P_AMB_STANDARD),
            45.0
        );
        assert_eq!(spark_efficiency(&p, mbt + 60.0, mbt), 0.0);
    }

    #[test]
    fn wall_wetting_check_11() {
        let p = EngineParams::default();
        let w = rpm(2000.0);
        let pm = 0.5 * BAR;
        let mut u = inputs(w);
        u.fuel_mode = FuelMode::External;
        let air = cylinder_air_flow(&p, w, pm);
        let fuel0 = air / p.afr_s;
        u.fuel_cmd = fuel0;
        let tau_f = fuel_film_time_constant(&p, w);
        assert!((tau_f - 0.25).abs() < 1e-12);
        let mut s = EngineState {
            throttle_angle: 0.1,
            p_man: pm,
            m_fuel_film: p.x_wall * fuel0 * tau_f,
            t_ig_lag: 0.0,
        };
        let (d0, o0) = evaluate(&p, &s, &u);
        assert!(rel(o0.mdot_f_cyl, fuel0) < 1e-12); // steady cylinder fuel = injected
        assert!(d0.d_m_fuel_film.abs() < 1e-18);
        assert!((o0.lambda - 1.0).abs() < 1e-12);
        // +10 % step: instantaneous jump (1 − X)·10 % = 7 %.
        u.fuel_cmd = 1.1 * fuel0;
        let (_, o1) = evaluate(&p, &s, &u);
        assert!(((o1.mdot_f_cyl / fuel0 - 1.0) - 0.07).abs() < 1e-12);
        assert!(o1.lambda < 1.0 && o1.lambda > 1.0 / 1.1);
        // Integrate (RK4, fixed air): approach 10 % with τ_f; fuel mass conserved.
        let h = 1e-3;
        let mut injected = 0.0;
        let mut to_cylinder = 0.0;
        let m0 = s.m_fuel_film;
        let base = s;
        let film_rate = |m: f64| {
            let (d, o) = evaluate(
                &p,
                &EngineState {
                    m_fuel_film: m,
                    ..base
                },
                &u,
            );
            (d.d_m_fuel_film, o.mdot_f_cyl, o.mdot_fi)
        };
        for step in 1..=1000 {
            let m = s.m_fuel_film;
            let k1 = film_rate(m);
            let k2 = film_rate(m + 0.5 * h * k1.0);
            let k3 = film_rate(m + 0.5 * h * k2.0);
            let k4 = film_rate(m + h * k3.0);
            s.m_fuel_film += h / 6.0 * (k1.0 + 2.0 * k2.0 + 2.0 * k3.0 + k4.0);
            to_cylinder += h / 6.0 * (k1.1 + 2.0 * k2.1 + 2.0 * k3.1 + k4.1);
            injected += h / 6.0 * (k1.2 + 2.0 * k2.2 + 2.0 * k3.2 + k4.2);
            let t = f64::from(step) * h;
            let (_, o) = evaluate(&p, &s, &u);
            let expect = 0.1 * (1.0 - p.x_wall * (-t / tau_f).exp());
            assert!(
                ((o.mdot_f_cyl / fuel0 - 1.0) - expect).abs() < 1e-9,
                "t = {t}"
            );
        }
        let dm = s.m_fuel_film - m0;
        assert!(((injected - to_cylinder) - dm).abs() <= 1e-9 * injected);
    }

    #[test]
    fn fuel_modes_cut_and_not_running() {
        let p = EngineParams::default();
        let air = 0.03;
        assert!(
            rel(
                injected_fuel_flow(&p, FuelMode::LambdaTarget, 1.2, 0.0, air, false, true),
                air / (1.2 * 14.7)
            ) < 1e-14
        );
        assert_eq!(
            injected_fuel_flow(&p, FuelMode::External, 1.0, 2e-3, air, false, true),
            2e-3
        );
        assert_eq!(
            injected_fuel_flow(&p, FuelMode::External, 1.0, -2e-3, air, false, true),
            0.0
        );
        assert_eq!(
            injected_fuel_flow(&p, FuelMode::LambdaTarget, 1.0, 0.0, air, true, true),
            0.0
        );
        assert_eq!(
            injected_fuel_flow(&p, FuelMode::External, 1.0, 2e-3, air, false, false),
            0.0
        );
        // λ_cmd = 0 does not divide by zero.
        assert!(
            injected_fuel_flow(&p, FuelMode::LambdaTarget, 0.0, 0.0, air, false, true).is_finite()
        );
        assert_eq!(FuelMode::from_index(1), Some(FuelMode::External));
        assert_eq!(FuelMode::from_index(2), None);

        // Fuel cut on a running engine: misfire, no torque target, λ finite (capped).
        let op = steady_operating_point(&p, rpm(2000.0), 0.5 * BAR, 0.0, 1.0, Ambient::default());
        let mut u = op.inputs;
        u.fuel_cut = true;
        let s = EngineState {
            m_fuel_film: 0.0,
            ..op.state
        };
        let (d, o) = evaluate(&p, &s, &u);
        assert_eq!(o.mdot_fi, 0.0);
        assert!(o.misfire);
        assert_eq!(o.mdot_burned, 0.0);
        assert_eq!(o.lambda, p.lambda_out_max);
        assert!(d.d_t_ig_lag < 0.0);
        // Not running: T_ind = 0 even with a non-zero lag state.
        u.fuel_cut = false;
        u.running = false;
        let (_, o) = evaluate(&p, &op.state, &u);
        assert_eq!(o.t_ind, 0.0);
        assert_eq!(o.mdot_fi, 0.0);
        assert_eq!(o.mdot_burned, 0.0);
    }

    #[test]
    fn burned_fuel_rich_lean_and_misfire() {
        let p = EngineParams::default();
        let air = 0.0147;
        // Rich: air-limited.
        let (b, m) = burned_fuel_rate(&p, air, 2e-3);
        assert!(!m && rel(b, 1e-3) < 1e-12);
        // Lean but below λ_max: fuel-limited.
        let (b, m) = burned_fuel_rate(&p, air, 0.7e-3);
        assert!(!m && rel(b, 0.7e-3) < 1e-12);
        // Beyond λ_max = 1.6: misfire.
        let (b, m) = burned_fuel_rate(&p, air, 1e-3 / 1.7);
        assert!(m && b == 0.0);
        // Zero fuel, zero air: no NaN.
        let (b, m) = burned_fuel_rate(&p, 0.0, 0.0);
        assert!(!m && b == 0.0);
        assert_eq!(lambda_of(&p, 0.0, 0.0), p.lambda_out_max);
        assert!((lambda_of(&p, air, 1e-3) - 1.0).abs() < 1e-12);
        // Negative film (integrator overshoot): no negative burned fuel.
        let (b, _) = burned_fuel_rate(&p, 0.0, -1e-6);
        assert_eq!(b, 0.0);
    }

    #[test]
    fn torque_lag_and_friction_closed_forms() {
        let p = EngineParams::default();
        let w = rpm(3000.0);
        assert!(rel(induction_to_power_time_constant(&p, w), 2.0 * PI / w) < 1e-14);
        assert!(rel(induction_to_power_time_constant(&p, 1.0), 2.0 * PI / 40.0) < 1e-14);
        assert!(rel(gross_torque_target(&p, 1e-3, w), 0.41 * 43e6 * 1e-3 / w) < 1e-14);
        assert!(
            rel(
                gross_torque_target(&p, 1e-3, 0.0),
                0.41 * 43e6 * 1e-3 / 40.0
            ) < 1e-14
        );
        let n = 3.0;
        let expect =
            1.984e-3 / (4.0 * PI) * ((0.55 + 0.06 * n + 0.025 * n * n) * 1e5 + 1.05e5 - 0.4e5);
        assert!(rel(friction_pumping_torque(&p, w, 0.4e5), expect) < 1e-12);
        assert_eq!(friction_pumping_torque(&p, 0.0, 0.4e5), 0.0);
        assert!(friction_pumping_torque(&p, -w, 0.4e5) < 0.0);
        let brk = friction_breakaway_torque(&p, 0.4e5);
        assert!(rel(brk, 1.984e-3 / (4.0 * PI) * (0.55e5 + 1.05e5 - 0.4e5) + 5.0) < 1e-12);
        // Film time constant floor.
        assert!((fuel_film_time_constant(&p, rpm(7000.0)) - 0.05).abs() < 1e-12);
        assert!((fuel_film_time_constant(&p, 0.0) - 0.35).abs() < 1e-12);
    }

    #[test]
    fn throttle_actuator_rate_limit_and_clamp() {
        let p = EngineParams::default();
        assert!((throttle_rate(&p, 0.0, 0.3) - 10.0).abs() < 1e-12); // 0.3/0.03
        assert_eq!(throttle_rate(&p, 0.0, 1.0), 15.0); // rate-limited
        assert_eq!(throttle_rate(&p, 1.0, -1.0), -15.0);
        // Command above α_max is clamped.
        let r = throttle_rate(&p, p.alpha_max(), 5.0);
        assert!(r.abs() < 1e-12);
        // Actuator off: the plate follows the command.
        let q = EngineParams {
            throttle_actuator: false,
            ..p
        };
        let s = EngineState {
            throttle_angle: 0.0,
            p_man: 0.5 * BAR,
            m_fuel_film: 0.0,
            t_ig_lag: 0.0,
        };
        let mut u = inputs(rpm(2000.0));
        u.throttle_cmd = 0.2;
        let (d, o) = evaluate(&q, &s, &u);
        assert_eq!(d.d_throttle_angle, 0.0);
        assert_eq!(o.throttle_angle, 0.2);
        // Adiabatic variant multiplies by κ.
        let adi = EngineParams {
            manifold_adiabatic: true,
            ..p
        };
        let (d_iso, _) = evaluate(&p, &s, &u);
        let (d_adi, _) = evaluate(&adi, &s, &u);
        assert!(rel(d_adi.d_p_man, 1.4 * d_iso.d_p_man) < 1e-12);
    }

    #[test]
    fn evaluate_is_finite_for_extreme_finite_inputs() {
        let p = EngineParams::default();
        for w in [-1e4, -1.0, 0.0, 1e-9, 40.0, 1e4, 1e8] {
            for pm in [-1e5, 0.0, 1.0, 5e4, 2e5, 1e9] {
                for film in [-1.0, 0.0, 1e-3] {
                    for fuel_mode in [FuelMode::LambdaTarget, FuelMode::External] {
                        let s = EngineState {
                            throttle_angle: 0.5,
                            p_man: pm,
                            m_fuel_film: film,
                            t_ig_lag: 100.0,
                        };
                        let mut u = inputs(w);
                        u.fuel_mode = fuel_mode;
                        u.fuel_cmd = 1e-2;
                        u.lambda_cmd = 0.0;
                        u.p_amb = 0.0;
                        let (d, o) = evaluate(&p, &s, &u);
                        let all = [
                            d.d_throttle_angle,
                            d.d_p_man,
                            d.d_m_fuel_film,
                            d.d_t_ig_lag,
                            o.mdot_th,
                            o.mdot_cyl,
                            o.mdot_f_cyl,
                            o.lambda,
                            o.t_ind,
                            o.t_fp,
                            o.t_e,
                            o.sigma_mbt_deg,
                            o.pressure_ratio,
                        ];
                        assert!(all.iter().all(|v| v.is_finite()), "w={w} pm={pm}: {all:?}");
                    }
                }
            }
        }
    }
}

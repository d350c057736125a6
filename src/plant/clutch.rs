//! Wet multi-plate clutch with fluid film, asperity contact and a simplified thermal model —
//! spec §4.6 (thesis §3.3.4; Berger/Sadeghi/Krousgrill lumped film model with
//! Greenwood–Williamson contact and Patir–Cheng flow factor, Deur-type scaling), the static
//! capacity for the Karnopp logic of §4.5, and the simplified option `clutch_level = 0`.
//!
//! One clutch (K1 or K2, [`ClutchParams::k1`] / [`ClutchParams::k2`]).
//! **States** ([`ClutchState`]): piston travel `x_p` [m] from the released stop
//! (`0 ≤ x_p ≤ x_p,max`), surface temperature `T_s` [K], pack temperature `T_pk` [K].
//! **Inputs** ([`ClutchInputs`]): apply pressure `p_c` [Pa gauge], drum (engine-side) speed
//! `ω_e` and input-shaft speed `ω_s` [rad/s], sump oil temperature `T_oil` [K], cooling flow to
//! this pack `Q_cool,c` [m³/s], the transmitted torque source (kinetic, or the constraint torque
//! of the Karnopp solver when stuck) and the latched piston-stop mode.
//!
//! Equations (§4.6), `N_s` interfaces, slip `ω_sl = ω_e − ω_s`:
//! * geometry `A_n = π(r_o² − r_i²)`, `r_eff = ⅔(r_o³ − r_i³)/(r_o² − r_i²)`, `R_4 = r_o⁴ − r_i⁴`,
//!   `G_a = R_4 − (r_o² − r_i²)²/ln(r_o/r_i)`;
//! * kinematics `h = h_open − x_p/N_s`, `h_open = h_kiss + x_kiss/N_s`,
//!   `x_p,max = x_kiss + N_s(h_kiss + 2σ)`;
//! * asperity load `F_a = A_n·K_GW·F_{3/2}(h/σ)`, `K_GW = 4/3·E'·η_s·√β_s·σ^{3/2}`
//!   ([`AsperityTables`]); contact-area ratio `A_r/A_n = π·η_s·β_s·σ·F_1(H)`;
//! * squeeze film `c_sq = 3π·μ_f·G_a / (2·k_g·[φ_x(H)·h³ + 12·Φ·d_l])`,
//!   `φ_x = 1 − 0.9·e^{−0.56·max(H, 0.5)}`;
//! * centrifugal apply force `F_cf = (1 − k_bal)·π·ρ·ω_e²·[¼(r_po⁴ − r_pi⁴) − ½r_0²(r_po² − r_pi²)]`;
//! * applied force `F_app = p_c·A_p + F_cf − F_rs(x_p)`, `F_rs = F_rs0 + k_rs·x_p`;
//! * massless piston `ẋ_p = dz(F_app − F_a, F_seal)/(b_p + c_sq/N_s)`,
//!   `dz(y, F) = sgn(y)·max(|y| − F, 0)`, no motion into a stop;
//! * viscous torque `T_v = N_s(1 − f_g)·φ_f·π·μ_f·R_4·ω_sl/(2(h + δ_sh))·f_ae`, aeration
//!   `f_ae = 1 − w_o(1 − φ·min[1, (ω_ae/|ω_sl|)^{n_ae}])`, `w_o = clamp((h − h_kiss)/(h_open − h_kiss), 0, 1)`
//!   with the open pack's wetted share φ(Q_cool,c) ([`wetted_share`], an addition to the spec:
//!   φ = 1 with the gaps flooded at the base cooling flow, see [`PHI_DRY`]);
//! * contact torque `T_a = N_s·μ_a(ω_sl, T_s)·r_eff·F_a·sgn(ω_sl)`; static capacity
//!   `T_c,max = N_s·μ_a(0, T_s)·r_eff·F_a`;
//! * Stribeck `μ_a = [μ_k + (μ_s − μ_k)e^{−(|ω|/ω_st)^{δ_st}} + c_v|ω|]·[1 + k_T(T − T_ref)] ≥ 0.01`;
//! * thermal `C_s·Ṫ_s = P_c − (T_s − T_pk)/R_s`, `C_pk·Ṫ_pk = (T_s − T_pk)/R_s − G_cool(T_pk − T_oil)`,
//!   `G_cool = G_0 + g_q·Q_cool,c`, `P_c = |T_c·ω_sl|`; the heat flow into the sump
//!   `G_cool(T_pk − T_oil)` is an output (the sump node belongs to the integrator owner);
//! * μ_f(T_s) and μ_a(T_s) both use the surface temperature; ρ for F_cf uses T_oil.
//!
//! Units: SI (m, m², Pa, N, N·m, rad/s, K, W, J/K, W/K, Pa·s).
//!
//! **Karnopp (§4.5)** is *not* implemented here: the integrator owner decides stick/slip.
//! This module gives the static capacity `T_c,max`, the kinetic torque `T_v + T_a` (with
//! the **exact** sign function by default, `sgn(0) = 0`; `sgn_eps > 0` selects
//! `tanh(ω_sl/sgn_eps)`), and thermal rates for whatever torque is actually transmitted
//! ([`TorqueSource::Constraint`] when stuck).
//!
//! Assumptions / guards added to the spec (none is active at the operating points of §4.6/§10):
//! * Film flow uses `max(h, 0)³` (no flow through a negative mean separation; C² at h = 0);
//!   the denominator of c_sq is floored at [`SQUEEZE_DENOM_MIN`] (1e-27 m³) so that Φ = 0 and
//!   h → 0 give a very large but finite c_sq.
//! * The shear gap of `T_v` is `max(h, 0) + δ_sh`, floored at [`SHEAR_GAP_MIN`] (1 nm); for
//!   `h < 0` the spec formula would shrink the gap below δ_sh and reverse sign at h = −δ_sh
//!   (reachable only above ≈ 50 bar). Kink at h = 0 (T_v only, not the piston ODE).
//! * `Q_cool,c` is floored at 0 in `G_cool`.
//! * Asperity table continuations (H > 4 → 0, H < −3 linear) as documented in
//!   [`super::asperity`].
//!
//! **Smoothness (for the Rosenbrock integrator with finite-difference Jacobian).**
//! The piston rate is continuous in (x_p, p_c, T_s) except at the stops. Kinks (continuous,
//! derivative jumps): the seal dead zone `|F_app − F_a| = F_seal`; the asperity table nodes
//! (every ΔH = 0.005, i.e. Δx_p = N_s·σ·ΔH ≈ 0.34 µm for K1) and its end `H = 4`; φ_x at
//! `H = 0.5`. Discontinuity: the stop clamp (in [`PistonStop::Auto`] the rate jumps to 0 when
//! x_p crosses a stop with the force pushing into it — register `x_p` and `x_p,max − x_p`, or
//! latch [`PistonStop::Lower`]/[`PistonStop::Upper`], whose rates `max(r, 0)`/`min(r, 0)` are
//! continuous). In the torque: sgn(ω_sl) (use only outside the Karnopp band), the aeration
//! gate kinks at `h = h_kiss` and `|ω_sl| = ω_ae`. All switching quantities are returned in
//! [`ClutchSwitching`]. **Stiffness**: after the kiss point the pack stiffness
//! `∂F_a/∂x_p` is 1e6 (1.6 bar) … 4e7 (3.7 bar) … 1.2e8 (10 bar) N/m for K1 (1e7 … 1e8 for
//! K2) against a damping `b_p + c_sq/N_s ≈ 1.1e5` (K1) / 5.9e4 (K2) N·s/m, i.e. piston time
//! constants of ≈ 90 ms near the kiss point down to 0.35 ms at 20 bar
//! ([`ClutchOutputs::piston_eigenvalue`] gives the value at the current state).
//!
//! **Simplified option** (`clutch_level = 0`, [`evaluate_simplified`]): no film; `F_a =
//! max(0, F_app)` once `x_p ≥ x_kiss` (0 before), `T_v` = the open-drag formula at `h = h_open`,
//! same Stribeck and thermal model. Its piston rate (used only with the physical hydraulics,
//! `hyd_level = 1`) is `dz(F_app, F_seal)/b_p` with stops 0 and x_kiss; with the reduced
//! actuator (`hyd_level = 0`) the actuator of [`super::clutch_actuator_reduced`] moves x_p.

use super::asperity::AsperityTables;
use super::deps::Deps;
use super::fluid::{density, dynamic_viscosity, FluidParams};
use super::plant_support::{
    clamp, is_positive, require_finite, require_in_range, require_non_negative, require_positive,
    smooth_sign, solve_bracketed, ParamError,
};
use std::f64::consts::PI;

/// Floor of the contact friction coefficient μ_a (spec §4.6).
pub const MU_A_FLOOR: f64 = 0.01;
/// Floor of the squeeze-film flow denominator `φ_x·h³ + 12·Φ·d_l` [m³].
pub const SQUEEZE_DENOM_MIN: f64 = 1.0e-27;
/// Floor of the viscous shear gap `max(h, 0) + δ_sh` [m].
pub const SHEAR_GAP_MIN: f64 = 1.0e-9;
/// Cutoff `H ≥ 4` above which the asperity load is zero (table end, spec §4.6).
pub const H_CONTACT_END: f64 = super::asperity::H_MAX;

/// Clutch model level (structural parameter `clutch_level`, spec §9.3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ClutchLevel {
    /// `clutch_level = 1`: film + asperity model ([`evaluate`]).
    #[default]
    Film,
    /// `clutch_level = 0`: simplified model ([`evaluate_simplified`]).
    Simplified,
}

impl ClutchLevel {
    /// Maps the FMU integer parameter (1 film, 0 simplified); `None` otherwise.
    #[must_use]
    pub fn from_index(index: i32) -> Option<Self> {
        match index {
            1 => Some(Self::Film),
            0 => Some(Self::Simplified),
            _ => None,
        }
    }
}

/// Stribeck contact-friction parameters (spec §4.6; tunable at run time).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StribeckParams {
    /// Static contact friction μ_s [-] (μ_a at zero slip and T = T_ref).
    pub mu_s: f64,
    /// Kinetic contact friction μ_k [-].
    pub mu_k: f64,
    /// Stribeck speed ω_st [rad/s].
    pub w_st: f64,
    /// Stribeck exponent δ_st [-].
    pub delta_st: f64,
    /// Viscous slope c_v [s/rad].
    pub c_v: f64,
    /// Temperature coefficient k_T [1/K].
    pub k_t: f64,
    /// Reference temperature T_ref [K].
    pub t_ref: f64,
}

impl Default for StribeckParams {
    fn default() -> Self {
        Self::healthy()
    }
}

impl StribeckParams {
    /// Healthy fluid: μ_s = 0.100 < μ_k = 0.125 (positive μ–ω slope), ω_st = 8 rad/s,
    /// δ_st = 1, c_v = 5e-5 s/rad, k_T = −1e-3 1/K, T_ref = 353 K.
    #[must_use]
    pub fn healthy() -> Self {
        Self {
            mu_s: 0.100,
            mu_k: 0.125,
            w_st: 8.0,
            delta_st: 1.0,
            c_v: 5.0e-5,
            k_t: -1.0e-3,
            t_ref: 353.0,
        }
    }

    /// Aged fluid: μ_s = 0.135 > μ_k = 0.115 (negative slope → shudder); rest as healthy.
    #[must_use]
    pub fn aged() -> Self {
        Self {
            mu_s: 0.135,
            mu_k: 0.115,
            ..Self::healthy()
        }
    }

    /// Checks: μ_s, μ_k, c_v ≥ 0; ω_st, δ_st, T_ref > 0; k_T finite.
    pub fn validate(&self) -> Result<(), ParamError> {
        require_non_negative("mu_s", self.mu_s)?;
        require_non_negative("mu_k", self.mu_k)?;
        require_positive("w_st", self.w_st)?;
        require_positive("delta_st", self.delta_st)?;
        require_non_negative("c_v", self.c_v)?;
        require_finite("k_t", self.k_t)?;
        require_positive("t_ref", self.t_ref)
    }
}

/// Stribeck parameter set selection (structural parameter `clutch_friction_set`, spec §9.3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FrictionSet {
    /// 0: [`StribeckParams::healthy`].
    #[default]
    Healthy,
    /// 1: [`StribeckParams::aged`].
    Aged,
    /// 2: the tunable values supplied by the caller.
    Custom,
}

impl FrictionSet {
    /// Maps the FMU integer parameter (0, 1, 2); `None` otherwise.
    #[must_use]
    pub fn from_index(index: i32) -> Option<Self> {
        match index {
            0 => Some(Self::Healthy),
            1 => Some(Self::Aged),
            2 => Some(Self::Custom),
            _ => None,
        }
    }

    /// The parameter set to use; `custom` is returned for [`FrictionSet::Custom`].
    #[must_use]
    pub fn stribeck(self, custom: &StribeckParams) -> StribeckParams {
        match self {
            Self::Healthy => StribeckParams::healthy(),
            Self::Aged => StribeckParams::aged(),
            Self::Custom => *custom,
        }
    }
}

/// Parameters of one clutch; `Default` = K1 of the spec §4.6 table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClutchParams {
    /// Inner friction-face radius r_i [m].
    pub r_i: f64,
    /// Outer friction-face radius r_o [m].
    pub r_o: f64,
    /// Active interfaces N_s (= 2 × lined discs) [-].
    pub n_s: u32,
    /// Piston area A_p [m²].
    pub a_p: f64,
    /// Piston annulus inner radius r_pi (centrifugal force only) [m].
    pub r_pi: f64,
    /// Piston annulus outer radius r_po (centrifugal force only) [m].
    pub r_po: f64,
    /// Apply-chamber oil inlet (free-surface) radius r_0 [m].
    pub r_0: f64,
    /// Centrifugal compensation k_bal (1 = full balance chamber) [-]. Default 0.96, not the
    /// spec's 0.9: with 0.9 the residual apply force passes the return-spring preload at
    /// 5490 rpm (K1) / 5730 rpm (K2), so a released clutch closed to its kiss point by itself
    /// above about 6100 rpm and dragged 15-40 N·m; with 0.96 it does so only above 9600 rpm
    /// (at the 6500 rpm overspeed limit the residual is 54 % of the K1, 51 % of the K2
    /// preload).
    pub k_bal: f64,
    /// Return-spring preload F_rs0 [N].
    pub f_rs0: f64,
    /// Return-spring rate k_rs [N/m].
    pub k_rs: f64,
    /// Piston travel to the kiss point x_kiss [m].
    pub x_kiss: f64,
    /// Per-interface separation at the kiss point h_kiss [m].
    pub h_kiss: f64,
    /// Piston viscous (seal) damping b_p [N·s/m].
    pub b_p: f64,
    /// Seal Coulomb friction F_seal [N].
    pub f_seal: f64,
    /// Piston mass m_p [kg] (optional mass model only; not used by this module).
    pub m_p: f64,
    /// Apply-chamber + passage volume at x_p = 0, V_c0 [m³] (used by the hydraulics).
    pub v_c0: f64,
    /// Combined RMS roughness σ [m].
    pub sigma: f64,
    /// Composite elastic modulus E' [Pa].
    pub e_prime: f64,
    /// Asperity summit density η_s [1/m²].
    pub eta_s: f64,
    /// Asperity tip radius β_s [m].
    pub beta_s: f64,
    /// Lining permeability Φ [m²].
    pub phi_perm: f64,
    /// Lining thickness d_l [m].
    pub d_l: f64,
    /// Film-equation scaling k_g (grooves, ≥ 1) [-].
    pub k_g: f64,
    /// Grooved area fraction f_g [-].
    pub f_g: f64,
    /// Extra effective shear gap δ_sh [m].
    pub delta_sh: f64,
    /// Shear flow factor φ_f [-].
    pub phi_f: f64,
    /// Aeration onset speed ω_ae [rad/s].
    pub w_ae: f64,
    /// Aeration exponent n_ae [-].
    pub n_ae: f64,
    /// Wetted share φ_0 of an open pack's shear gaps without cooling flow [-] (1 = always
    /// flooded, the spec's open drag); see [`wetted_share`].
    pub phi_0: f64,
    /// Cooling flow to the pack Q_flood at and above which an open pack's gaps run full
    /// [m³/s] (0 = always flooded).
    pub q_flood: f64,
    /// Active Stribeck contact-friction parameters (build with [`FrictionSet::stribeck`]).
    pub stribeck: StribeckParams,
    /// Surface-layer heat capacity C_s [J/K].
    pub c_s: f64,
    /// Surface → pack thermal resistance R_s [K/W].
    pub r_s: f64,
    /// Pack heat capacity C_pk [J/K].
    pub c_pk: f64,
    /// Pack → oil conductance G_0 [W/K].
    pub g_0: f64,
    /// Cooling-flow gain g_q [W·s/(K·m³)].
    pub g_q: f64,
    /// Karnopp band ΔV_c [rad/s] (used by the integrator owner; reported in switching).
    pub dv_c: f64,
    /// Smoothing speed of sgn(ω_sl) in the kinetic contact torque [rad/s]; 0 = exact sign
    /// (default; the kinetic torque is used only outside the Karnopp band).
    pub sgn_eps: f64,
}

/// Default wetted share φ_0 of an open pack's gaps without cooling flow (see
/// [`wetted_share`]); not in the spec, whose open-drag figures (§4.6 table, §10 #6: K1 2.6 /
/// 8.3 N·m at 100 rad/s, 80 / 40 °C) are the flooded Couette film at h_open, which the
/// default pack has at the controller's base cooling flow.
///
/// Why a flow-dependent share: with the film flooded the open K1 drags 12 N·m at 20 °C and
/// idle slip (64 rad/s; the viscosity is 7× that at 80 °C), 42 N·m reflected to the 1st-gear
/// idler, against the synchronizer's index torque of 13.6 N·m at the gear actuator's full
/// 600 N (20 bar): no synchronizer could unblock there (spec §4.4: the ring indexes only when
/// T_idx exceeds what the cone must hold), and in this model the shaft spun up again between
/// the ring and the dog (Δω 6–14 rad/s at s3 against Δω_dog 3), so no car launched below
/// about 27 °C. Open-clutch drag rises with the supply flow until the gaps run full (the
/// drag-versus-flow curves of open wet clutches; without flow the gaps drain by centrifugal
/// pumping and only a residual film shears), and a TCU cuts the cooling flow where no heat has
/// to go (cold oil, no slipping clutch). 0.25 (a residual film over the inner ~30 % of the
/// radial band) gives K1 3.0 N·m at 20 °C and idle slip without flow (10.4 N·m at the 1st-gear
/// idler, within the index torque: `open_drag_at_20_c_without_flow_lets_the_synchronizer_index`).
pub const PHI_DRY: f64 = 0.25;

/// Default per-pack cooling flow that floods an open pack's gaps, 2 L/min (see
/// [`wetted_share`]): below the 2.5 L/min a pack gets at the controller's base N218 current
/// (0.3 A: 5 L/min shared by the two packs), so with base cooling the drag is the spec's.
pub const Q_FLOOD: f64 = 2.0e-3 / 60.0;

/// Wetted share of an open pack's gaps at the pack's cooling flow `q_cool` [m³/s]:
/// φ = φ_0 + (1 − φ_0)·clamp(Q_cool/Q_flood, 0, 1) (1 when Q_flood = 0). An assumption
/// added to the spec's §4.6 drag (see [`PHI_DRY`]).
#[must_use]
pub fn wetted_share(p: &ClutchParams, q_cool: f64) -> f64 {
    if !is_positive(p.q_flood) || q_cool >= p.q_flood {
        1.0
    } else {
        p.phi_0 + (1.0 - p.phi_0) * clamp(q_cool / p.q_flood, 0.0, 1.0)
    }
}

impl Default for ClutchParams {
    fn default() -> Self {
        Self::k1()
    }
}

impl ClutchParams {
    /// K1 (outer clutch, odd gears), spec §4.6 table, healthy friction.
    #[must_use]
    pub fn k1() -> Self {
        Self {
            r_i: 0.088,
            r_o: 0.108,
            n_s: 8,
            a_p: 6.0e-3,
            r_pi: 0.1010,
            r_po: 0.110,
            r_0: 0.040,
            k_bal: 0.96,
            f_rs0: 800.0,
            k_rs: 1.0e5,
            x_kiss: 1.2e-3,
            h_kiss: 50e-6,
            b_p: 300.0,
            f_seal: 30.0,
            m_p: 0.60,
            v_c0: 30e-6,
            sigma: 8.41e-6,
            e_prime: 2.7e7,
            eta_s: 7e7,
            beta_s: 8e-4,
            phi_perm: 4e-12,
            d_l: 1.0e-3,
            k_g: 1.0,
            f_g: 0.35,
            delta_sh: 10e-6,
            phi_f: 1.0,
            w_ae: 100.0,
            n_ae: 1.0,
            phi_0: PHI_DRY,
            q_flood: Q_FLOOD,
            stribeck: StribeckParams::healthy(),
            c_s: 100.0,
            r_s: 2.0e-3,
            c_pk: 1000.0,
            g_0: 20.0,
            g_q: 3.0e5,
            dv_c: 0.1,
            sgn_eps: 0.0,
        }
    }

    /// K2 (inner clutch, even gears), spec §4.6 table, healthy friction.
    #[must_use]
    pub fn k2() -> Self {
        Self {
            r_i: 0.066,
            r_o: 0.085,
            n_s: 10,
            r_pi: 0.0787,
            r_po: 0.090,
            f_rs0: 500.0,
            k_rs: 5.0e4,
            x_kiss: 1.4e-3,
            f_seal: 25.0,
            m_p: 0.45,
            v_c0: 25e-6,
            c_s: 90.0,
            r_s: 2.5e-3,
            c_pk: 900.0,
            ..Self::k1()
        }
    }

    /// `self` with the Stribeck set `set` (`custom` = the tunable values for
    /// [`FrictionSet::Custom`]).
    #[must_use]
    pub fn with_friction(mut self, set: FrictionSet, custom: &StribeckParams) -> Self {
        self.stribeck = set.stribeck(custom);
        self
    }

    /// Parameter checks (radii ordered, divisors positive, fractions in range, k_g ≥ 1, …).
    pub fn validate(&self) -> Result<(), ParamError> {
        require_positive("r_i", self.r_i)?;
        require_finite("r_o", self.r_o)?;
        if self.r_o <= self.r_i {
            return Err(ParamError {
                parameter: "r_o",
                requirement: "must be > r_i",
            });
        }
        if self.n_s == 0 {
            return Err(ParamError {
                parameter: "n_s",
                requirement: "must be >= 1",
            });
        }
        require_positive("a_p", self.a_p)?;
        require_non_negative("r_pi", self.r_pi)?;
        require_in_range("r_po", self.r_po, self.r_pi, f64::MAX, "must be >= r_pi")?;
        require_non_negative("r_0", self.r_0)?;
        require_in_range("k_bal", self.k_bal, 0.0, 1.0, "must be in [0, 1]")?;
        require_finite("f_rs0", self.f_rs0)?;
        require_non_negative("k_rs", self.k_rs)?;
        require_positive("x_kiss", self.x_kiss)?;
        require_positive("h_kiss", self.h_kiss)?;
        require_positive("b_p", self.b_p)?;
        require_non_negative("f_seal", self.f_seal)?;
        require_non_negative("m_p", self.m_p)?;
        require_positive("v_c0", self.v_c0)?;
        require_positive("sigma", self.sigma)?;
        require_non_negative("e_prime", self.e_prime)?;
        require_non_negative("eta_s", self.eta_s)?;
        require_non_negative("beta_s", self.beta_s)?;
        require_non_negative("phi_perm", self.phi_perm)?;
        require_non_negative("d_l", self.d_l)?;
        require_in_range("k_g", self.k_g, 1.0, f64::MAX, "must be >= 1")?;
        require_in_range("f_g", self.f_g, 0.0, 1.0, "must be in [0, 1]")?;
        require_non_negative("delta_sh", self.delta_sh)?;
        require_non_negative("phi_f", self.phi_f)?;
        require_non_negative("w_ae", self.w_ae)?;
        require_non_negative("n_ae", self.n_ae)?;
        require_in_range("phi_0", self.phi_0, 0.0, 1.0, "must be in [0, 1]")?;
        require_non_negative("q_flood", self.q_flood)?;
        self.stribeck.validate()?;
        require_positive("c_s", self.c_s)?;
        require_positive("r_s", self.r_s)?;
        require_positive("c_pk", self.c_pk)?;
        require_non_negative("g_0", self.g_0)?;
        require_non_negative("g_q", self.g_q)?;
        require_positive("dv_c", self.dv_c)?;
        require_non_negative("sgn_eps", self.sgn_eps)?;
        if !is_positive(self.g_a()) || !self.g_a().is_finite() {
            return Err(ParamError {
                parameter: "r_o",
                requirement: "geometry must give G_a > 0 (r_o/r_i too close to 1)",
            });
        }
        Ok(())
    }

    /// N_s as f64.
    #[must_use]
    pub fn n_s_f64(&self) -> f64 {
        f64::from(self.n_s)
    }

    /// Nominal friction area per face A_n = π(r_o² − r_i²) [m²].
    #[must_use]
    pub fn a_n(&self) -> f64 {
        PI * (self.r_o * self.r_o - self.r_i * self.r_i)
    }

    /// Effective friction radius r_eff = ⅔(r_o³ − r_i³)/(r_o² − r_i²) [m].
    #[must_use]
    pub fn r_eff(&self) -> f64 {
        let d2 = self.r_o * self.r_o - self.r_i * self.r_i;
        let d3 = self.r_o.powi(3) - self.r_i.powi(3);
        2.0 / 3.0 * d3 / d2
    }

    /// R_4 = r_o⁴ − r_i⁴ [m⁴].
    #[must_use]
    pub fn r4(&self) -> f64 {
        self.r_o.powi(4) - self.r_i.powi(4)
    }

    /// Squeeze-film geometry factor G_a = R_4 − (r_o² − r_i²)²/ln(r_o/r_i) [m⁴].
    #[must_use]
    pub fn g_a(&self) -> f64 {
        let d2 = self.r_o * self.r_o - self.r_i * self.r_i;
        self.r4() - d2 * d2 / (self.r_o / self.r_i).ln()
    }

    /// Separation of an open pack h_open = h_kiss + x_kiss/N_s [m].
    #[must_use]
    pub fn h_open(&self) -> f64 {
        self.h_kiss + self.x_kiss / self.n_s_f64()
    }

    /// Upper piston stop x_p,max = x_kiss + N_s(h_kiss + 2σ) [m] (h = −2σ there).
    #[must_use]
    pub fn x_p_max(&self) -> f64 {
        self.x_kiss + self.n_s_f64() * (self.h_kiss + 2.0 * self.sigma)
    }

    /// Kiss-point pressure (F_rs0 + k_rs·x_kiss)/A_p [Pa] (spec [D]: 1.53 / 0.95 bar).
    #[must_use]
    pub fn kiss_pressure(&self) -> f64 {
        (self.f_rs0 + self.k_rs * self.x_kiss) / self.a_p
    }

    /// Fill volume A_p·x_kiss [m³] (spec [D]: 7.2 / 8.4 cm³).
    #[must_use]
    pub fn fill_volume(&self) -> f64 {
        self.a_p * self.x_kiss
    }

    /// Greenwood–Williamson constant K_GW = 4/3·E'·η_s·√β_s·σ^{3/2} [Pa].
    #[must_use]
    pub fn k_gw(&self) -> f64 {
        4.0 / 3.0 * self.e_prime * self.eta_s * self.beta_s.sqrt() * self.sigma * self.sigma.sqrt()
    }

    /// Contact-force scale A_n·K_GW [N] (F_a = this × F_{3/2}(H)).
    #[must_use]
    pub fn contact_force_scale(&self) -> f64 {
        self.a_n() * self.k_gw()
    }

    /// Static torque gain N_s·μ·r_eff·A_p [N·m/Pa] for a given μ (spec [D] at μ = 0.12:
    /// 56.6 / 54.6 N·m/bar).
    #[must_use]
    pub fn static_torque_gain(&self, mu: f64) -> f64 {
        self.n_s_f64() * mu * self.r_eff() * self.a_p
    }

    /// Centrifugal-force geometry `¼(r_po⁴ − r_pi⁴) − ½r_0²(r_po² − r_pi²)` [m⁴].
    #[must_use]
    pub fn centrifugal_geometry(&self) -> f64 {
        0.25 * (self.r_po.powi(4) - self.r_pi.powi(4))
            - 0.5 * self.r_0 * self.r_0 * (self.r_po * self.r_po - self.r_pi * self.r_pi)
    }
}

/// Per-clutch states (spec §2.2, §4.6).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClutchState {
    /// Piston travel from the released stop x_p [m].
    pub x_p: f64,
    /// Friction-surface temperature T_s [K].
    pub t_s: f64,
    /// Pack temperature T_pk [K].
    pub t_pk: f64,
}

/// Which torque the clutch actually transmits (for P_c and the reported T_c).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum TorqueSource {
    /// Slipping: T_c = T_v + T_a (kinetic torque of this module).
    #[default]
    Kinetic,
    /// Stuck (Karnopp): the constraint torque [N·m] from the integrator's solver.
    Constraint(f64),
}

/// Piston stop handling (spec §4.6 "clamped at the stops", (H5) hard-stop logic).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PistonStop {
    /// State-based clamp: at/below the lower stop `max(r, 0)`, at/above the upper stop
    /// `min(r, 0)`, else `r` (discontinuous in x_p at a stop when pushed into it).
    #[default]
    Auto,
    /// Latched free: `r` (no clamp; the integrator watches `lower_stop`/`upper_stop`).
    Free,
    /// Latched at the released stop: `max(r, 0)` (continuous; leaves when r > 0).
    Lower,
    /// Latched at the upper stop: `min(r, 0)` (continuous; leaves when r < 0).
    Upper,
}

/// Inputs of one clutch evaluation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClutchInputs {
    /// Apply pressure p_c [Pa gauge].
    pub p_c: f64,
    /// Drum (engine-side) speed ω_e [rad/s].
    pub w_e: f64,
    /// Input-shaft speed ω_s [rad/s].
    pub w_s: f64,
    /// Sump oil temperature T_oil [K].
    pub t_oil: f64,
    /// Cooling flow to this pack Q_cool,c [m³/s] (spec: Q_cool/2).
    pub q_cool: f64,
    /// Transmitted-torque source (kinetic when slipping, constraint torque when stuck).
    pub torque: TorqueSource,
    /// Latched piston-stop mode.
    pub stop: PistonStop,
}

/// Time derivatives of [`ClutchState`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ClutchDerivatives {
    /// dx_p/dt [m/s].
    pub d_x_p: f64,
    /// dT_s/dt [K/s].
    pub d_t_s: f64,
    /// dT_pk/dt [K/s].
    pub d_t_pk: f64,
}

/// Switching/kink functions of one evaluation (a sign change marks a mode change or kink).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ClutchSwitching {
    /// `x_p` — released stop (discontinuity of the rate in [`PistonStop::Auto`]/`Free`).
    pub lower_stop: f64,
    /// `x_p,max − x_p` (level 1) or `x_kiss − x_p` (level 0) — upper stop.
    pub upper_stop: f64,
    /// Raw (unclamped) piston rate r [m/s]: leaving a latched stop when it changes sign.
    pub raw_rate: f64,
    /// `|F_app − F_a| − F_seal` [N] — seal dead-zone kink.
    pub seal_dead_zone: f64,
    /// `x_p − x_kiss` [m] — kiss point (F_a jumps here in level 0; phase change of the reduced
    /// actuator; no discontinuity in level 1).
    pub kiss: f64,
    /// `H − 4` [-] — end of the asperity support (kink of F_a, level 1).
    pub contact_edge: f64,
    /// `|ω_sl| − ΔV_c` [rad/s] — Karnopp band.
    pub slip_band: f64,
    /// `T_c,max − |T_c|` [N·m] — break-away (meaningful when stuck).
    pub breakaway: f64,
    /// `h − h_kiss` [m] — aeration gate w_o kink (T_v only).
    pub aeration_gate: f64,
    /// `|ω_sl| − ω_ae` [rad/s] — aeration speed kink (T_v only).
    pub aeration_speed: f64,
}

/// Algebraic outputs of one clutch evaluation.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ClutchOutputs {
    /// Slip ω_sl = ω_e − ω_s [rad/s].
    pub slip: f64,
    /// Film separation h [m] (level 0: h_open).
    pub h: f64,
    /// Dimensionless separation H = h/σ [-].
    pub big_h: f64,
    /// Asperity (contact) force F_a [N].
    pub f_a: f64,
    /// Applied force F_app [N].
    pub f_app: f64,
    /// Centrifugal apply force F_cf [N].
    pub f_cf: f64,
    /// Return-spring force F_rs [N].
    pub f_rs: f64,
    /// Squeeze-film coefficient c_sq [N·s/m] (level 0: 0).
    pub c_sq: f64,
    /// Fluid dynamic viscosity at T_s, μ_f [Pa·s].
    pub mu_f: f64,
    /// Contact friction μ_a(ω_sl, T_s) [-].
    pub mu_a: f64,
    /// Static contact friction μ_a(0, T_s) [-].
    pub mu_a_static: f64,
    /// Viscous torque T_v [N·m].
    pub t_v: f64,
    /// Kinetic contact torque T_a [N·m].
    pub t_a: f64,
    /// Kinetic torque T_v + T_a [N·m].
    pub t_kinetic: f64,
    /// Transmitted torque T_c (kinetic or the constraint torque) [N·m].
    pub t_c: f64,
    /// Static capacity T_c,max = N_s·μ_a(0, T_s)·r_eff·F_a [N·m].
    pub t_c_max: f64,
    /// Piston rate ẋ_p (as in the derivatives) [m/s].
    pub x_p_rate: f64,
    /// Hydraulic consumer flow A_p·ẋ_p [m³/s].
    pub volume_rate: f64,
    /// Friction power into the surface node P_c = |T_c·ω_sl| [W].
    pub power: f64,
    /// Pack → oil conductance G_cool [W/K].
    pub g_cool: f64,
    /// Heat flow into the sump G_cool·(T_pk − T_oil) [W].
    pub heat_to_oil: f64,
    /// Real-contact-area ratio A_r/A_n [-].
    pub contact_area_ratio: f64,
    /// Pack stiffness ∂F_a/∂x_p [N/m] (≥ 0).
    pub pack_stiffness: f64,
    /// Diagonal Jacobian estimate −(∂F_a/∂x_p + k_rs)/(b_p + c_sq/N_s) [1/s] (≤ 0).
    pub piston_eigenvalue: f64,
    /// Switching / kink functions.
    pub switching: ClutchSwitching,
}

/// Film separation h = h_open − x_p/N_s [m].
#[must_use]
pub fn film_separation(p: &ClutchParams, x_p: f64) -> f64 {
    p.h_open() - x_p / p.n_s_f64()
}

/// Piston travel for a film separation, x_p = N_s(h_open − h) [m] (inverse of
/// [`film_separation`]).
#[must_use]
pub fn travel_for_separation(p: &ClutchParams, h: f64) -> f64 {
    p.n_s_f64() * (p.h_open() - h)
}

/// Dimensionless separation H = h/σ.
#[must_use]
pub fn dimensionless_separation(p: &ClutchParams, h: f64) -> f64 {
    h / p.sigma
}

/// Asperity force F_a(h) = A_n·K_GW·F_{3/2}(h/σ) [N].
#[must_use]
pub fn asperity_force(p: &ClutchParams, tables: &AsperityTables, h: f64) -> f64 {
    p.contact_force_scale() * tables.f_three_halves(dimensionless_separation(p, h))
}

/// Pack stiffness ∂F_a/∂x_p = −A_n·K_GW·F'_{3/2}(H)/(σ·N_s) [N/m] of the interpolant.
#[must_use]
pub fn asperity_stiffness(p: &ClutchParams, tables: &AsperityTables, h: f64) -> f64 {
    let slope = tables.f_three_halves_slope(dimensionless_separation(p, h));
    -p.contact_force_scale() * slope / (p.sigma * p.n_s_f64())
}

/// Real-contact-area ratio A_r/A_n = π·η_s·β_s·σ·F_1(H) [-].
#[must_use]
pub fn contact_area_ratio(p: &ClutchParams, tables: &AsperityTables, h: f64) -> f64 {
    PI * p.eta_s * p.beta_s * p.sigma * tables.f_one(dimensionless_separation(p, h))
}

/// Patir–Cheng pressure-flow factor φ_x(H) = 1 − 0.9·e^{−0.56·max(H, 0.5)}.
#[must_use]
pub fn pressure_flow_factor(big_h: f64) -> f64 {
    1.0 - 0.9 * (-0.56 * big_h.max(0.5)).exp()
}

/// Squeeze-film coefficient c_sq = 3π·μ_f·G_a/(2·k_g·[φ_x·max(h,0)³ + 12·Φ·d_l]) [N·s/m]
/// (F_h = c_sq·(−ḣ); denominator floored at [`SQUEEZE_DENOM_MIN`]).
#[must_use]
pub fn squeeze_coefficient(p: &ClutchParams, h: f64, mu_f: f64) -> f64 {
    let hp = h.max(0.0);
    let flow = pressure_flow_factor(dimensionless_separation(p, h)) * hp * hp * hp
        + 12.0 * p.phi_perm * p.d_l;
    let denom = 2.0 * p.k_g * flow.max(SQUEEZE_DENOM_MIN);
    3.0 * PI * mu_f * p.g_a() / denom
}

/// Centrifugal apply force F_cf = (1 − k_bal)·π·ρ·ω_e²·[¼(r_po⁴ − r_pi⁴) − ½r_0²(r_po² − r_pi²)]
/// [N] for drum speed `w_e` [rad/s] and oil density `rho` [kg/m³].
#[must_use]
pub fn centrifugal_force(p: &ClutchParams, w_e: f64, rho: f64) -> f64 {
    (1.0 - p.k_bal) * PI * rho * w_e * w_e * p.centrifugal_geometry()
}

/// Return-spring force F_rs = F_rs0 + k_rs·x_p [N].
#[must_use]
pub fn return_spring_force(p: &ClutchParams, x_p: f64) -> f64 {
    p.f_rs0 + p.k_rs * x_p
}

/// Applied force F_app = p_c·A_p + F_cf − F_rs(x_p) [N].
#[must_use]
pub fn applied_force(p: &ClutchParams, p_c: f64, f_cf: f64, x_p: f64) -> f64 {
    p_c * p.a_p + f_cf - return_spring_force(p, x_p)
}

/// Dead zone dz(y, F) = sgn(y)·max(|y| − F, 0) (continuous, kinked at |y| = F).
#[must_use]
pub fn dead_zone(y: f64, f: f64) -> f64 {
    let f = f.max(0.0);
    if y > f {
        y - f
    } else if y < -f {
        y + f
    } else {
        0.0
    }
}

/// Applies the stop rule to the raw rate `r` for stops `lo`, `hi`.
#[must_use]
pub fn apply_stop(r: f64, x: f64, lo: f64, hi: f64, stop: PistonStop) -> f64 {
    match stop {
        PistonStop::Free => r,
        PistonStop::Lower => r.max(0.0),
        PistonStop::Upper => r.min(0.0),
        PistonStop::Auto => {
            let into_lower = x <= lo && r < 0.0;
            let into_upper = x >= hi && r > 0.0;
            if into_lower || into_upper {
                0.0
            } else {
                r
            }
        }
    }
}

/// Raw (unclamped) massless-piston rate `dz(F_app − F_a, F_seal)/(b_p + c_sq/N_s)` [m/s].
#[must_use]
pub fn piston_rate_unclamped(p: &ClutchParams, f_app: f64, f_a: f64, c_sq: f64) -> f64 {
    let damping = p.b_p + c_sq / p.n_s_f64();
    if !is_positive(damping) {
        return 0.0;
    }
    dead_zone(f_app - f_a, p.f_seal) / damping
}

/// Massless-piston rate with the stop rule (stops 0 and x_p,max) [m/s].
#[must_use]
pub fn piston_rate(
    p: &ClutchParams,
    f_app: f64,
    f_a: f64,
    c_sq: f64,
    x_p: f64,
    stop: PistonStop,
) -> f64 {
    let r = piston_rate_unclamped(p, f_app, f_a, c_sq);
    apply_stop(r, x_p, 0.0, p.x_p_max(), stop)
}

/// Aeration factor f_ae = 1 − w_o·(1 − φ·min[1, (ω_ae/|ω_sl|)^{n_ae}]),
/// w_o = clamp((h − h_kiss)/(h_open − h_kiss), 0, 1), with the open pack's wetted share `wet`
/// = φ ([`wetted_share`]; 1 = the spec's flooded film).
#[must_use]
pub fn aeration_factor(p: &ClutchParams, h: f64, slip: f64, wet: f64) -> f64 {
    let span = p.h_open() - p.h_kiss;
    let w_o = if is_positive(span) {
        clamp((h - p.h_kiss) / span, 0.0, 1.0)
    } else if h > p.h_kiss {
        1.0
    } else {
        0.0
    };
    let w = slip.abs();
    let w_ae = p.w_ae.max(0.0);
    let ratio = if w <= w_ae {
        1.0
    } else {
        (w_ae / w).powf(p.n_ae).min(1.0)
    };
    1.0 - w_o * (1.0 - wet * ratio)
}

/// Viscous (shear) torque T_v = N_s(1 − f_g)·φ_f·π·μ_f·R_4·ω_sl/(2(h + δ_sh))·f_ae [N·m]
/// (shear gap `max(h, 0) + δ_sh`, floored at [`SHEAR_GAP_MIN`]; `wet` the open pack's wetted
/// share, see [`aeration_factor`]).
#[must_use]
pub fn viscous_torque(p: &ClutchParams, h: f64, slip: f64, mu_f: f64, wet: f64) -> f64 {
    let gap = (h.max(0.0) + p.delta_sh).max(SHEAR_GAP_MIN);
    p.n_s_f64() * (1.0 - p.f_g) * p.phi_f * PI * mu_f * p.r4() * slip / (2.0 * gap)
        * aeration_factor(p, h, slip, wet)
}

/// Stribeck contact friction μ_a(ω, T) ≥ [`MU_A_FLOOR`] [-].
#[must_use]
pub fn friction_coefficient(s: &StribeckParams, w: f64, t: f64) -> f64 {
    let w = w.abs();
    let r = w / s.w_st.max(f64::MIN_POSITIVE);
    // the common exponents without a pow() call (pow(r, 1) = r exactly)
    let x = if s.delta_st == 1.0 {
        r
    } else if s.delta_st == 2.0 {
        r * r
    } else {
        r.powf(s.delta_st)
    };
    let base = s.mu_k + (s.mu_s - s.mu_k) * (-x).exp() + s.c_v * w;
    let mu = base * (1.0 + s.k_t * (t - s.t_ref));
    mu.max(MU_A_FLOOR)
}

/// Kinetic contact torque T_a = N_s·μ_a·r_eff·F_a·sgn(ω_sl) [N·m] (sgn exact for
/// `sgn_eps = 0`, else tanh(ω_sl/sgn_eps)).
#[must_use]
pub fn contact_torque(p: &ClutchParams, mu_a: f64, f_a: f64, slip: f64) -> f64 {
    p.n_s_f64() * mu_a * p.r_eff() * f_a * smooth_sign(slip, p.sgn_eps)
}

/// Static capacity T_c,max = N_s·μ_a(0, T_s)·r_eff·F_a [N·m] (≥ 0 for F_a ≥ 0).
#[must_use]
pub fn static_capacity(p: &ClutchParams, f_a: f64, t_s: f64) -> f64 {
    p.n_s_f64() * friction_coefficient(&p.stribeck, 0.0, t_s) * p.r_eff() * f_a
}

/// Thermal rates of the surface and pack nodes.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ThermalRates {
    /// dT_s/dt [K/s].
    pub d_t_s: f64,
    /// dT_pk/dt [K/s].
    pub d_t_pk: f64,
    /// Friction power P_c = |T_c·ω_sl| [W].
    pub power: f64,
    /// G_cool = G_0 + g_q·max(Q_cool,c, 0) [W/K].
    pub g_cool: f64,
    /// Heat flow into the oil G_cool·(T_pk − T_oil) [W].
    pub heat_to_oil: f64,
}

/// Simplified thermal model (spec §4.6) for the transmitted torque `t_c` at slip `slip`.
#[must_use]
pub fn thermal_rates(
    p: &ClutchParams,
    t_s: f64,
    t_pk: f64,
    t_oil: f64,
    q_cool: f64,
    t_c: f64,
    slip: f64,
) -> ThermalRates {
    let power = (t_c * slip).abs();
    let q_sp = (t_s - t_pk) / p.r_s;
    let g_cool = p.g_0 + p.g_q * q_cool.max(0.0);
    let heat_to_oil = g_cool * (t_pk - t_oil);
    ThermalRates {
        d_t_s: (power - q_sp) / p.c_s,
        d_t_pk: (q_sp - heat_to_oil) / p.c_pk,
        power,
        g_cool,
        heat_to_oil,
    }
}

/// Open-clutch drag (p_c = 0, piston at 0, h = h_open) at slip `slip`, temperature `t` and
/// the pack's cooling flow `q_cool` [N·m] (`q_cool ≥ q_flood`: the spec's flooded drag).
#[must_use]
pub fn open_drag(p: &ClutchParams, fluid: &FluidParams, slip: f64, t: f64, q_cool: f64) -> f64 {
    viscous_torque(
        p,
        p.h_open(),
        slip,
        dynamic_viscosity(fluid, t),
        wetted_share(p, q_cool),
    )
}

/// Where the film equilibrium lies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EquilibriumKind {
    /// F_app(0) ≤ 0: piston on the released stop, clutch open.
    ReleasedStop,
    /// Interior root F_a(h) = F_app(x_p) (includes hovering before the kiss point, where
    /// F_a = F_app = 0 at the spring balance).
    Film,
    /// F_a(x_p,max) < F_app: piston on the upper stop.
    UpperStop,
}

/// Film equilibrium (steady piston, seal friction ignored: F_a(h) = F_app(x_p)).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FilmEquilibrium {
    /// Piston travel x_p,eq [m].
    pub x_p: f64,
    /// Separation h_eq [m].
    pub h: f64,
    /// H_eq = h_eq/σ [-].
    pub big_h: f64,
    /// Applied force at x_p,eq [N].
    pub f_app: f64,
    /// Asperity force at x_p,eq [N].
    pub f_a: f64,
    /// Location.
    pub kind: EquilibriumKind,
}

/// Film equilibrium for apply pressure `p_c` [Pa] and centrifugal force `f_cf` [N] by a
/// bracketed solve on [0, x_p,max] (F_a − F_app is increasing in x_p for k_rs ≥ 0; unique).
#[must_use]
pub fn film_equilibrium(
    p: &ClutchParams,
    tables: &AsperityTables,
    p_c: f64,
    f_cf: f64,
) -> FilmEquilibrium {
    let residual =
        |x: f64| asperity_force(p, tables, film_separation(p, x)) - applied_force(p, p_c, f_cf, x);
    let x_max = p.x_p_max();
    let (x, kind) = if residual(0.0) >= 0.0 || !is_positive(x_max) {
        (0.0, EquilibriumKind::ReleasedStop)
    } else if residual(x_max) <= 0.0 {
        (x_max, EquilibriumKind::UpperStop)
    } else {
        let root = solve_bracketed(residual, 0.0, x_max, 1e-13 * x_max, 300);
        (root.x, EquilibriumKind::Film)
    };
    let h = film_separation(p, x);
    FilmEquilibrium {
        x_p: x,
        h,
        big_h: dimensionless_separation(p, h),
        f_app: applied_force(p, p_c, f_cf, x),
        f_a: asperity_force(p, tables, h),
        kind,
    }
}

/// Static (steady-slip, settled-film) clutch torque, spec §4.6 "Static model".
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StaticTorque {
    /// Film equilibrium used.
    pub equilibrium: FilmEquilibrium,
    /// μ_a(ω_sl, T) [-].
    pub mu_a: f64,
    /// Contact part N_s·μ_a·r_eff·F_a,eq·sgn(ω_sl) [N·m] (F_a,eq = F_app at an interior
    /// equilibrium).
    pub t_a: f64,
    /// Viscous part T_v(h_eq) [N·m].
    pub t_v: f64,
    /// T_c,static = t_a + t_v [N·m].
    pub t_c: f64,
    /// Static capacity N_s·μ_a(0, T)·r_eff·F_a,eq [N·m].
    pub t_c_max: f64,
    /// Effective friction T_c/(N_s·r_eff·F_app) [-] (0 if F_app ≤ 0).
    pub mu_eff: f64,
}

fn static_from_forces(
    p: &ClutchParams,
    equilibrium: FilmEquilibrium,
    slip: f64,
    t: f64,
    t_v: f64,
) -> StaticTorque {
    let mu_a = friction_coefficient(&p.stribeck, slip, t);
    let t_a = contact_torque(p, mu_a, equilibrium.f_a, slip);
    let t_c = t_a + t_v;
    let denom = p.n_s_f64() * p.r_eff() * equilibrium.f_app;
    StaticTorque {
        equilibrium,
        mu_a,
        t_a,
        t_v,
        t_c,
        t_c_max: static_capacity(p, equilibrium.f_a, t),
        mu_eff: if is_positive(denom) { t_c / denom } else { 0.0 },
    }
}

/// Static torque T_c,static(p_c, ω_sl, T) of the film model at drum speed `w_e` (centrifugal
/// force with ρ(T)); surface and oil at temperature `t`, gaps flooded (cooling flow ≥ Q_flood).
#[must_use]
pub fn static_torque(
    p: &ClutchParams,
    tables: &AsperityTables,
    fluid: &FluidParams,
    p_c: f64,
    w_e: f64,
    slip: f64,
    t: f64,
) -> StaticTorque {
    let f_cf = centrifugal_force(p, w_e, density(fluid, t));
    let eq = film_equilibrium(p, tables, p_c, f_cf);
    let t_v = viscous_torque(p, eq.h, slip, dynamic_viscosity(fluid, t), 1.0);
    static_from_forces(p, eq, slip, t, t_v)
}

/// Static torque of the simplified model (`clutch_level = 0`, piston filled to x_kiss):
/// F_a = max(0, F_app(x_kiss)), T_v = open drag (flooded).
#[must_use]
pub fn static_torque_simplified(
    p: &ClutchParams,
    fluid: &FluidParams,
    p_c: f64,
    w_e: f64,
    slip: f64,
    t: f64,
) -> StaticTorque {
    let f_cf = centrifugal_force(p, w_e, density(fluid, t));
    let f_app = applied_force(p, p_c, f_cf, p.x_kiss);
    let h = p.h_open();
    let eq = FilmEquilibrium {
        x_p: p.x_kiss,
        h,
        big_h: dimensionless_separation(p, h),
        f_app,
        f_a: f_app.max(0.0),
        kind: EquilibriumKind::Film,
    };
    let t_v = open_drag(p, fluid, slip, t, p.q_flood);
    static_from_forces(p, eq, slip, t, t_v)
}

/// Forces and torques shared by both levels.
struct Common {
    slip: f64,
    mu_f: f64,
    /// open-pack wetted share at the cooling flow ([`wetted_share`])
    wet: f64,
    f_cf: f64,
    f_rs: f64,
    f_app: f64,
}

fn common(p: &ClutchParams, fluid: &FluidParams, s: &ClutchState, u: &ClutchInputs) -> Common {
    let f_cf = centrifugal_force(p, u.w_e, density(fluid, u.t_oil));
    Common {
        slip: u.w_e - u.w_s,
        mu_f: dynamic_viscosity(fluid, s.t_s),
        wet: wetted_share(p, u.q_cool),
        f_cf,
        f_rs: return_spring_force(p, s.x_p),
        f_app: applied_force(p, u.p_c, f_cf, s.x_p),
    }
}

/// Film-level values handed to the shared output assembly.
struct Film {
    h: f64,
    f_a: f64,
    c_sq: f64,
    t_v: f64,
    raw_rate: f64,
    d_x_p: f64,
    upper_stop: f64,
    area_ratio: f64,
    stiffness: f64,
    eigenvalue: f64,
}

fn assemble(
    p: &ClutchParams,
    s: &ClutchState,
    u: &ClutchInputs,
    c: &Common,
    f: &Film,
) -> (ClutchDerivatives, ClutchOutputs) {
    let mu_a = friction_coefficient(&p.stribeck, c.slip, s.t_s);
    let mu_a_static = friction_coefficient(&p.stribeck, 0.0, s.t_s);
    let t_a = contact_torque(p, mu_a, f.f_a, c.slip);
    let t_kinetic = f.t_v + t_a;
    let t_c_max = p.n_s_f64() * mu_a_static * p.r_eff() * f.f_a;
    let t_c = match u.torque {
        TorqueSource::Kinetic => t_kinetic,
        TorqueSource::Constraint(t) => t,
    };
    let th = thermal_rates(p, s.t_s, s.t_pk, u.t_oil, u.q_cool, t_c, c.slip);
    let big_h = dimensionless_separation(p, f.h);
    let switching = ClutchSwitching {
        lower_stop: s.x_p,
        upper_stop: f.upper_stop,
        raw_rate: f.raw_rate,
        seal_dead_zone: (c.f_app - f.f_a).abs() - p.f_seal,
        kiss: s.x_p - p.x_kiss,
        contact_edge: big_h - H_CONTACT_END,
        slip_band: c.slip.abs() - p.dv_c,
        breakaway: t_c_max - t_c.abs(),
        aeration_gate: f.h - p.h_kiss,
        aeration_speed: c.slip.abs() - p.w_ae,
    };
    (
        ClutchDerivatives {
            d_x_p: f.d_x_p,
            d_t_s: th.d_t_s,
            d_t_pk: th.d_t_pk,
        },
        ClutchOutputs {
            slip: c.slip,
            h: f.h,
            big_h,
            f_a: f.f_a,
            f_app: c.f_app,
            f_cf: c.f_cf,
            f_rs: c.f_rs,
            c_sq: f.c_sq,
            mu_f: c.mu_f,
            mu_a,
            mu_a_static,
            t_v: f.t_v,
            t_a,
            t_kinetic,
            t_c,
            t_c_max,
            x_p_rate: f.d_x_p,
            volume_rate: p.a_p * f.d_x_p,
            power: th.power,
            g_cool: th.g_cool,
            heat_to_oil: th.heat_to_oil,
            contact_area_ratio: f.area_ratio,
            pack_stiffness: f.stiffness,
            piston_eigenvalue: f.eigenvalue,
            switching,
        },
    )
}

/// Right-hand side and outputs of the film model (`clutch_level = 1`): pure, allocation-free.
#[must_use]
pub fn evaluate(
    p: &ClutchParams,
    tables: &AsperityTables,
    fluid: &FluidParams,
    s: &ClutchState,
    u: &ClutchInputs,
) -> (ClutchDerivatives, ClutchOutputs) {
    let c = common(p, fluid, s, u);
    let h = film_separation(p, s.x_p);
    let f_a = asperity_force(p, tables, h);
    let c_sq = squeeze_coefficient(p, h, c.mu_f);
    let raw_rate = piston_rate_unclamped(p, c.f_app, f_a, c_sq);
    let x_max = p.x_p_max();
    let d_x_p = apply_stop(raw_rate, s.x_p, 0.0, x_max, u.stop);
    let stiffness = asperity_stiffness(p, tables, h);
    let damping = p.b_p + c_sq / p.n_s_f64();
    let eigenvalue = if is_positive(damping) {
        -(stiffness + p.k_rs) / damping
    } else {
        0.0
    };
    let film = Film {
        h,
        f_a,
        c_sq,
        t_v: viscous_torque(p, h, c.slip, c.mu_f, c.wet),
        raw_rate,
        d_x_p,
        upper_stop: x_max - s.x_p,
        area_ratio: contact_area_ratio(p, tables, h),
        stiffness,
        eigenvalue,
    };
    assemble(p, s, u, &c, &film)
}

/// Right-hand side and outputs of the simplified model (`clutch_level = 0`): no film;
/// F_a = max(0, F_app) for x_p ≥ x_kiss (else 0), T_v = open-drag formula at h_open; piston
/// rate `dz(F_app, F_seal)/b_p` with stops 0 and x_kiss (ignore it when the reduced actuator
/// drives x_p).
#[must_use]
pub fn evaluate_simplified(
    p: &ClutchParams,
    fluid: &FluidParams,
    s: &ClutchState,
    u: &ClutchInputs,
) -> (ClutchDerivatives, ClutchOutputs) {
    let c = common(p, fluid, s, u);
    let h = p.h_open();
    let f_a = if s.x_p >= p.x_kiss {
        c.f_app.max(0.0)
    } else {
        0.0
    };
    let raw_rate = if is_positive(p.b_p) {
        dead_zone(c.f_app, p.f_seal) / p.b_p
    } else {
        0.0
    };
    let d_x_p = apply_stop(raw_rate, s.x_p, 0.0, p.x_kiss, u.stop);
    let eigenvalue = if is_positive(p.b_p) {
        -p.k_rs / p.b_p
    } else {
        0.0
    };
    let film = Film {
        h,
        f_a,
        c_sq: 0.0,
        t_v: viscous_torque(p, h, c.slip, c.mu_f, c.wet),
        raw_rate,
        d_x_p,
        upper_stop: p.x_kiss - s.x_p,
        area_ratio: 0.0,
        stiffness: 0.0,
        eigenvalue,
    };
    assemble(p, s, u, &c, &film)
}

/// Evaluates the selected level ([`evaluate`] or [`evaluate_simplified`]).
#[must_use]
pub fn evaluate_level(
    level: ClutchLevel,
    p: &ClutchParams,
    tables: &AsperityTables,
    fluid: &FluidParams,
    s: &ClutchState,
    u: &ClutchInputs,
) -> (ClutchDerivatives, ClutchOutputs) {
    match level {
        ClutchLevel::Film => evaluate(p, tables, fluid, s, u),
        ClutchLevel::Simplified => evaluate_simplified(p, fluid, s, u),
    }
}

/// The states the results of [`evaluate_level`] read (see [`crate::plant::deps`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ClutchDeps {
    /// The piston rate ẋ_p.
    pub d_x_p: Deps,
    /// ω_sl = ω_e − ω_s.
    pub slip: Deps,
    /// T_kinetic, T_v and T_c,max.
    pub torque: Deps,
}

/// [`ClutchDeps`] of [`evaluate_level`] given those of its inputs (keep in step with
/// `evaluate`, `evaluate_simplified` and `assemble`).
#[must_use]
pub fn evaluate_deps(
    level: ClutchLevel,
    s: [Deps; 2],
    p_c: Deps,
    w_e: Deps,
    w_s: Deps,
    t_oil: Deps,
    q_cool: Deps,
) -> ClutchDeps {
    let [x_p, t_s] = s;
    let slip = w_e | w_s;
    // μ_f(T_s), F_cf(ω_e, ρ(T_oil)), F_app(p_c, F_cf, x_p)
    let f_app = p_c | w_e | t_oil | x_p;
    let (f_a, d_x_p, t_v) = match level {
        // h(x_p), F_a(h), c_sq(h, μ_f), T_v(h, ω_sl, μ_f, φ(Q_cool))
        ClutchLevel::Film => (x_p, f_app | x_p | t_s, x_p | slip | t_s | q_cool),
        // F_a = max(0, F_app) past the kiss point; T_v at h_open
        ClutchLevel::Simplified => (f_app, f_app, slip | t_s | q_cool),
    };
    // μ_a(ω_sl, T_s), T_a(μ_a, F_a, ω_sl), T_c,max(μ_a,static(T_s), F_a)
    ClutchDeps {
        d_x_p,
        slip,
        torque: t_v | slip | t_s | f_a,
    }
}

/// The states [`thermal_rates`] reads: (dT_s/dt, dT_pk/dt, heat to the oil), given those of
/// its arguments.
#[must_use]
pub fn thermal_deps(
    t_s: Deps,
    t_pk: Deps,
    t_oil: Deps,
    q_cool: Deps,
    t_c: Deps,
    slip: Deps,
) -> [Deps; 3] {
    let heat_to_oil = q_cool | t_pk | t_oil;
    [
        t_c | slip | t_s | t_pk,
        t_s | t_pk | heat_to_oil,
        heat_to_oil,
    ]
}

/// Initial state with the piston at the film equilibrium for `p_c` (e.g. `init_mode = 1`,
/// clutch stuck at the start pressure), both temperatures at `t`.
#[must_use]
pub fn initial_state_at_equilibrium(
    p: &ClutchParams,
    tables: &AsperityTables,
    fluid: &FluidParams,
    p_c: f64,
    w_e: f64,
    t: f64,
) -> ClutchState {
    let f_cf = centrifugal_force(p, w_e, density(fluid, t));
    ClutchState {
        x_p: film_equilibrium(p, tables, p_c, f_cf).x_p,
        t_s: t,
        t_pk: t,
    }
}

#[cfg(test)]
mod tests {
    use super::super::asperity::gw_integral;
    use super::*;
    use crate::plant::plant_support::test_util::{rel, rk4};

    const C: f64 = 273.15;
    const BAR: f64 = 1e5;
    const T80: f64 = 80.0 + C;
    const T40: f64 = 40.0 + C;

    fn tables() -> AsperityTables {
        AsperityTables::new()
    }

    fn inputs(p_c: f64, w_e: f64, w_s: f64, t_oil: f64) -> ClutchInputs {
        ClutchInputs {
            p_c,
            w_e,
            w_s,
            t_oil,
            q_cool: 0.0,
            torque: TorqueSource::Kinetic,
            stop: PistonStop::Auto,
        }
    }

    #[test]
    fn defaults_and_friction_sets_validate() {
        assert!(ClutchParams::k1().validate().is_ok());
        assert!(ClutchParams::k2().validate().is_ok());
        assert_eq!(ClutchParams::default(), ClutchParams::k1());
        assert!(StribeckParams::healthy().validate().is_ok());
        assert!(StribeckParams::aged().validate().is_ok());
        let aged = StribeckParams::aged();
        assert_eq!((aged.mu_s, aged.mu_k), (0.135, 0.115));
        assert_eq!((aged.w_st, aged.delta_st, aged.c_v), (8.0, 1.0, 5e-5));
        assert_eq!((aged.k_t, aged.t_ref), (-1e-3, 353.0));
        let custom = StribeckParams {
            mu_s: 0.11,
            ..StribeckParams::healthy()
        };
        let p = ClutchParams::k2().with_friction(FrictionSet::Custom, &custom);
        assert_eq!(p.stribeck, custom);
        let p = p.with_friction(FrictionSet::Aged, &custom);
        assert_eq!(p.stribeck, StribeckParams::aged());
        assert_eq!(FrictionSet::from_index(0), Some(FrictionSet::Healthy));
        assert_eq!(FrictionSet::from_index(2), Some(FrictionSet::Custom));
        assert_eq!(FrictionSet::from_index(3), None);
        assert_eq!(ClutchLevel::from_index(0), Some(ClutchLevel::Simplified));
        assert_eq!(ClutchLevel::from_index(1), Some(ClutchLevel::Film));
        assert_eq!(ClutchLevel::from_index(-1), None);
    }

    #[test]
    fn validate_rejects_bad_parameters() {
        let bad: [(&str, ClutchParams); 8] = [
            (
                "r_o",
                ClutchParams {
                    r_o: 0.08,
                    ..ClutchParams::k1()
                },
            ),
            (
                "n_s",
                ClutchParams {
                    n_s: 0,
                    ..ClutchParams::k1()
                },
            ),
            (
                "k_g",
                ClutchParams {
                    k_g: 0.5,
                    ..ClutchParams::k1()
                },
            ),
            (
                "f_g",
                ClutchParams {
                    f_g: 1.5,
                    ..ClutchParams::k1()
                },
            ),
            (
                "sigma",
                ClutchParams {
                    sigma: 0.0,
                    ..ClutchParams::k1()
                },
            ),
            (
                "k_bal",
                ClutchParams {
                    k_bal: f64::NAN,
                    ..ClutchParams::k1()
                },
            ),
            (
                "b_p",
                ClutchParams {
                    b_p: 0.0,
                    ..ClutchParams::k1()
                },
            ),
            (
                "w_st",
                ClutchParams {
                    stribeck: StribeckParams {
                        w_st: 0.0,
                        ..StribeckParams::healthy()
                    },
                    ..ClutchParams::k1()
                },
            ),
        ];
        for (name, p) in bad {
            let err = p.validate().err();
            assert_eq!(err.map(|e| e.parameter), Some(name));
        }
    }

    #[test]
    fn derived_geometry_table() {
        // Spec §4.6 [D] table.
        let k1 = ClutchParams::k1();
        let k2 = ClutchParams::k2();
        assert!(rel(k1.a_n(), 1.232e-2) < 5e-4, "{}", k1.a_n());
        assert!(rel(k1.r_eff(), 0.0983) < 6e-4, "{}", k1.r_eff());
        assert!(rel(k1.g_a(), 1.046e-6) < 5e-4, "{}", k1.g_a());
        assert!(rel(k1.r4(), 7.608e-5) < 1e-4, "{}", k1.r4());
        assert!(rel(k2.a_n(), 9.01e-3) < 6e-4, "{}", k2.a_n());
        assert!(rel(k2.r_eff(), 0.0759) < 7e-4, "{}", k2.r_eff());
        assert!(rel(k2.g_a(), 6.91e-7) < 8e-4, "{}", k2.g_a());
        assert!(rel(k2.r4(), 3.323e-5) < 2e-4, "{}", k2.r4());
        assert!((k1.kiss_pressure() / BAR - 1.53).abs() < 0.005);
        assert!((k2.kiss_pressure() / BAR - 0.95).abs() < 0.005);
        assert!((k1.fill_volume() * 1e6 - 7.2).abs() < 1e-9);
        assert!((k2.fill_volume() * 1e6 - 8.4).abs() < 1e-9);
        assert!((k1.static_torque_gain(0.12) * BAR - 56.6).abs() < 0.05);
        assert!((k2.static_torque_gain(0.12) * BAR - 54.6).abs() < 0.06);
        // Kinematics.
        assert!(rel(k1.h_open(), 200e-6) < 1e-12);
        assert!(rel(k2.h_open(), 190e-6) < 1e-12);
        assert!(rel(k1.x_p_max(), 1.2e-3 + 8.0 * (50e-6 + 2.0 * 8.41e-6)) < 1e-12);
        assert!((film_separation(&k1, k1.x_kiss) - k1.h_kiss).abs() < 1e-18);
        assert!((film_separation(&k1, k1.x_p_max()) + 2.0 * k1.sigma).abs() < 1e-18);
        assert!((travel_for_separation(&k2, film_separation(&k2, 1.5e-3)) - 1.5e-3).abs() < 1e-15);
        // K_GW closed form.
        let kgw = 4.0 / 3.0 * 2.7e7 * 7e7 * 8e-4_f64.sqrt() * 8.41e-6_f64.powf(1.5);
        assert!(rel(k1.k_gw(), kgw) < 1e-14);
    }

    fn static_at(
        p: &ClutchParams,
        t: &AsperityTables,
        p_c: f64,
        slip: f64,
        temp: f64,
    ) -> StaticTorque {
        // k_bal effect neglected in the [D] table: drum at rest, shaft at −slip.
        static_torque(p, t, &FluidParams::default(), p_c, 0.0, slip, temp)
    }

    #[test]
    fn contact_torque_at_10_bar_and_equilibrium_films() {
        let t = tables();
        // (params, spec torque at 10 bar μ = 0.12, [(bar, H, h µm)]).
        let cases = [
            (
                ClutchParams::k1(),
                476.0,
                [(5.0, 0.88, 7.4), (10.0, 0.39, 3.3)],
            ),
            (
                ClutchParams::k2(),
                492.0,
                [(5.0, 0.63, 5.3), (10.0, 0.15, 1.3)],
            ),
        ];
        for (p, torque, films) in cases {
            let s = static_at(&p, &t, 10.0 * BAR, 50.0, T80);
            assert_eq!(s.equilibrium.kind, EquilibriumKind::Film);
            let contact = p.n_s_f64() * 0.12 * p.r_eff() * s.equilibrium.f_app;
            assert!((contact - torque).abs() < 0.6, "{contact} vs {torque}");
            for (bar, big_h, h_um) in films {
                let e = static_at(&p, &t, bar * BAR, 50.0, T80).equilibrium;
                assert!(
                    (e.big_h - big_h).abs() <= 0.0051,
                    "{bar} bar: H = {}",
                    e.big_h
                );
                assert!((e.h * 1e6 - h_um).abs() <= 0.051, "{bar} bar: h = {}", e.h);
                assert!(rel(e.f_a, e.f_app) < 1e-9);
            }
        }
    }

    #[test]
    fn open_drag_at_20_c_without_flow_lets_the_synchronizer_index() {
        // Spec §4.4: a ring indexes (the sleeve passes it) only while the chamfers' index
        // torque exceeds what the cone has to hold the synchronised idler against; at
        // standstill that is the open clutch's drag on its input shaft reflected by i_j.
        // At 20 °C oil and idle slip (64 rad/s), with the gear actuator's force at the
        // line's 20 bar on A_g = 3.0e-4 m², every gear's drag without cooling flow stays
        // below its index torque; flooded (the spec's drag, at the base cooling flow) 1st's
        // is three times it.
        use crate::plant::gears::{Gear, GearTable};
        use crate::plant::synchronizer::{index_torque, SyncParams};
        let (fluid, gears, sync) = (
            FluidParams::default(),
            GearTable::default(),
            SyncParams::default(),
        );
        let f_ax = 20.0 * BAR * 3.0e-4;
        for (gear, p) in [
            (Gear::First, ClutchParams::k1()),
            (Gear::Third, ClutchParams::k1()),
            (Gear::Second, ClutchParams::k2()),
            (Gear::Reverse, ClutchParams::k2()),
        ] {
            let drag = |q: f64| open_drag(&p, &fluid, 64.0, 20.0 + C, q) * gears.ratio(gear).abs();
            let t_idx = index_torque(&sync, &gears.cone(gear), f_ax);
            assert!(
                drag(0.0) < 0.8 * t_idx,
                "{gear:?}: drag {} N.m vs T_idx {t_idx}",
                drag(0.0)
            );
            if gear == Gear::First {
                assert!(
                    drag(p.q_flood) > 3.0 * t_idx,
                    "{} vs {t_idx}",
                    drag(p.q_flood)
                );
            }
        }
    }

    #[test]
    fn wetted_share_rises_with_the_cooling_flow() {
        let p = ClutchParams::k1();
        assert_eq!(wetted_share(&p, 0.0), PHI_DRY);
        assert_eq!(wetted_share(&p, -1e-5), PHI_DRY);
        assert!((wetted_share(&p, 0.5 * Q_FLOOD) - 0.5 * (1.0 + PHI_DRY)).abs() < 1e-15);
        assert_eq!(wetted_share(&p, Q_FLOOD), 1.0);
        assert_eq!(wetted_share(&p, 10.0 * Q_FLOOD), 1.0);
        // Q_flood = 0: always flooded, whatever the flow
        let always = ClutchParams { q_flood: 0.0, ..p };
        assert_eq!(wetted_share(&always, 0.0), 1.0);
        assert_eq!(wetted_share(&always, -1e-5), 1.0);
        // (below the base cooling flow per pack, 0.3 A on N218: the FMU-level
        // test_open_clutch_drag_falls_with_the_cooling_flow)
        let fluid = FluidParams::default();
        let flooded = open_drag(&p, &fluid, 100.0, T80, Q_FLOOD);
        assert!(rel(open_drag(&p, &fluid, 100.0, T80, 0.0), PHI_DRY * flooded) < 1e-12);
    }

    #[test]
    fn open_drag_check_6() {
        // §10 #6: p_c = 0, slip 100 rad/s: K1 2.6 / 8.3 N·m, K2 1.5 / 4.7 N·m at 80 / 40 °C
        // (±2 %), the flooded film ([D]): the pack at its cooling flow Q_flood or more.
        let fluid = FluidParams::default();
        let t = tables();
        for (p, d80, d40) in [
            (ClutchParams::k1(), 2.6, 8.3),
            (ClutchParams::k2(), 1.5, 4.7),
        ] {
            let q = p.q_flood;
            let a = open_drag(&p, &fluid, 100.0, T80, q);
            let b = open_drag(&p, &fluid, 100.0, T40, q);
            assert!(rel(a, d80) < 0.02, "{a} vs {d80}");
            assert!(rel(b, d40) < 0.02, "{b} vs {d40}");
            // The full model at p_c = 0, piston at 0 gives the same drag, no contact.
            let s = ClutchState {
                x_p: 0.0,
                t_s: T80,
                t_pk: T80,
            };
            let u = ClutchInputs {
                q_cool: q,
                ..inputs(0.0, 100.0, 0.0, T80)
            };
            let (d, o) = evaluate(&p, &t, &fluid, &s, &u);
            assert!(rel(o.t_c, a) < 1e-12 && o.f_a == 0.0 && o.t_a == 0.0);
            assert_eq!(d.d_x_p, 0.0); // spring holds the piston on its stop
                                      // Static model agrees.
            let st = static_at(&p, &t, 0.0, 100.0, T80);
            assert_eq!(st.equilibrium.kind, EquilibriumKind::ReleasedStop);
            assert!(rel(st.t_c, a) < 1e-12);
            // Odd in slip.
            assert!((open_drag(&p, &fluid, -100.0, T80, q) + a).abs() < 1e-12);
        }
    }

    #[test]
    fn effective_mu_at_6_bar() {
        // [D]: 0.135 / 0.146 / 0.188 (K1), 0.132 / 0.139 / 0.167 (K2) at 50 / 100 / 300 rad/s.
        let t = tables();
        let cases = [
            (ClutchParams::k1(), [0.135, 0.146, 0.188]),
            (ClutchParams::k2(), [0.132, 0.139, 0.167]),
        ];
        for (p, mus) in cases {
            for (w, mu) in [50.0, 100.0, 300.0].into_iter().zip(mus) {
                let s = static_at(&p, &t, 6.0 * BAR, w, T80);
                assert!(
                    (s.mu_eff - mu).abs() < 6e-4,
                    "ω = {w}: {} vs {mu}",
                    s.mu_eff
                );
                assert!(s.t_v > 0.0 && s.t_a > 0.0);
            }
        }
    }

    #[test]
    fn stribeck_properties() {
        let h = StribeckParams::healthy();
        let a = StribeckParams::aged();
        let t = h.t_ref;
        // μ_a(0, T_ref) = μ_s.
        assert!((friction_coefficient(&h, 0.0, t) - 0.100).abs() < 1e-15);
        assert!((friction_coefficient(&a, 0.0, t) - 0.135).abs() < 1e-15);
        // Slope at small slip: healthy positive, aged negative (S15).
        let slope = |s: &StribeckParams, w: f64| {
            (friction_coefficient(s, w + 1e-4, t) - friction_coefficient(s, w - 1e-4, t)) / 2e-4
        };
        for w in [0.5, 2.0, 5.0, 10.0] {
            assert!(slope(&h, w) > 0.0, "healthy {w}");
            assert!(slope(&a, w) < 0.0, "aged {w}");
        }
        // Closed form at 8 rad/s (δ = 1): μ_k + (μ_s − μ_k)/e + c_v·8.
        let expect = 0.125 + (0.100 - 0.125) * (-1.0f64).exp() + 5e-5 * 8.0;
        assert!((friction_coefficient(&h, -8.0, t) - expect).abs() < 1e-15);
        // Temperature coefficient: +10 K → × (1 − 0.01).
        for w in [0.0, 20.0] {
            let r = friction_coefficient(&h, w, t + 10.0) / friction_coefficient(&h, w, t);
            assert!((r - 0.99).abs() < 1e-12);
        }
        // Floor 0.01.
        assert_eq!(friction_coefficient(&h, 0.0, t + 5000.0), MU_A_FLOOR);
        let zero = StribeckParams {
            mu_s: 0.0,
            mu_k: 0.0,
            c_v: 0.0,
            ..h
        };
        assert_eq!(friction_coefficient(&zero, 3.0, t), MU_A_FLOOR);
    }

    #[test]
    fn squeeze_coefficient_formula() {
        let p = ClutchParams::k1();
        let mu = 8.7e-3;
        for big_h in [-1.0, 0.0, 0.3, 0.5, 1.0, 3.0, 5.95, 20.0] {
            let h: f64 = big_h * p.sigma;
            let phi_x = 1.0 - 0.9 * (-0.56 * f64::max(big_h, 0.5)).exp();
            let film = if h > 0.0 { phi_x * h.powi(3) } else { 0.0 };
            let expect =
                3.0 * PI * mu * 1.046_062_941e-6 / (2.0 * 1.0 * (film + 12.0 * 4e-12 * 1e-3));
            let c = squeeze_coefficient(&p, h, mu);
            assert!(rel(c, expect) < 1e-8, "H = {big_h}: {c} vs {expect}");
            // k_g scales inversely.
            let p4 = ClutchParams { k_g: 4.0, ..p };
            assert!(rel(squeeze_coefficient(&p4, h, mu), 0.25 * c) < 1e-14);
        }
        // φ_x limits.
        assert!((pressure_flow_factor(0.0) - (1.0 - 0.9 * (-0.28f64).exp())).abs() < 1e-15);
        assert!((pressure_flow_factor(50.0) - 1.0).abs() < 1e-12);
        // Impermeable lining, touching film: huge but finite.
        let imp = ClutchParams { phi_perm: 0.0, ..p };
        let c = squeeze_coefficient(&imp, -1e-6, mu);
        assert!(c.is_finite() && c > 1e15);
    }

    #[test]
    fn centrifugal_force_closed_form() {
        let p = ClutchParams::k1();
        let rho = 823.665;
        let w = 600.0;
        let geo = 0.25 * (0.110f64.powi(4) - 0.101f64.powi(4))
            - 0.5 * 0.04 * 0.04 * (0.110 * 0.110 - 0.101 * 0.101);
        let expect = (1.0 - 0.96) * PI * rho * w * w * geo;
        assert!(rel(centrifugal_force(&p, w, rho), expect) < 1e-12);
        assert!(rel(centrifugal_force(&p, -w, rho), expect) < 1e-12);
        let full = ClutchParams { k_bal: 1.0, ..p };
        assert_eq!(centrifugal_force(&full, w, rho), 0.0);
        // Enters F_app.
        let f_app = applied_force(&p, 5.0 * BAR, expect, 1.3e-3);
        assert!((f_app - (5.0 * BAR * 6e-3 + expect - 800.0 - 130.0)).abs() < 1e-9);
    }

    #[test]
    fn piston_rate_dead_zone_and_stops() {
        let p = ClutchParams::k1();
        let c_sq = 3.0e4 * 8.0;
        let damping = 300.0 + 3.0e4;
        // Dead zone.
        assert_eq!(dead_zone(20.0, 30.0), 0.0);
        assert_eq!(dead_zone(-20.0, 30.0), 0.0);
        assert_eq!(dead_zone(50.0, 30.0), 20.0);
        assert_eq!(dead_zone(-50.0, 30.0), -20.0);
        let r = piston_rate(&p, 1030.0, 0.0, c_sq, 1e-3, PistonStop::Auto);
        assert!((r - 1000.0 / damping).abs() < 1e-15);
        assert_eq!(
            piston_rate(&p, 20.0, 0.0, c_sq, 1e-3, PistonStop::Auto),
            0.0
        );
        // Stops (Auto): no motion into a stop, motion away allowed.
        let xm = p.x_p_max();
        assert_eq!(
            piston_rate(&p, -500.0, 0.0, c_sq, 0.0, PistonStop::Auto),
            0.0
        );
        assert!(piston_rate(&p, 500.0, 0.0, c_sq, 0.0, PistonStop::Auto) > 0.0);
        assert_eq!(piston_rate(&p, 500.0, 0.0, c_sq, xm, PistonStop::Auto), 0.0);
        assert!(piston_rate(&p, -500.0, 0.0, c_sq, xm, PistonStop::Auto) < 0.0);
        assert!(piston_rate(&p, -500.0, 0.0, c_sq, -1e-9, PistonStop::Free) < 0.0);
        // Latched modes.
        assert_eq!(
            piston_rate(&p, -500.0, 0.0, c_sq, 5e-4, PistonStop::Lower),
            0.0
        );
        assert!(piston_rate(&p, 500.0, 0.0, c_sq, 5e-4, PistonStop::Lower) > 0.0);
        assert_eq!(
            piston_rate(&p, 500.0, 0.0, c_sq, 5e-4, PistonStop::Upper),
            0.0
        );
        assert!(piston_rate(&p, -500.0, 0.0, c_sq, 5e-4, PistonStop::Upper) < 0.0);
    }

    #[test]
    fn asperity_stiffness_matches_finite_difference() {
        let t = tables();
        for p in [ClutchParams::k1(), ClutchParams::k2()] {
            for big_h in [-1.5, 0.0, 0.39, 1.1, 2.67] {
                // Mid-segment point so that the secant equals the interpolant's slope.
                let h = (big_h + 0.0013) * p.sigma;
                let x = travel_for_separation(&p, h);
                let dx = 1e-4 * p.sigma;
                let fd = (asperity_force(&p, &t, film_separation(&p, x + dx))
                    - asperity_force(&p, &t, film_separation(&p, x - dx)))
                    / (2.0 * dx);
                let k = asperity_stiffness(&p, &t, h);
                assert!(rel(k, fd) < 1e-6, "H = {big_h}: {k} vs {fd}");
                // And the analytic derivative A_n K_GW·1.5·F_{1/2}(H)/(σ N_s).
                // (at the segment midpoint, where the secant slope is second-order exact).
                let exact = p.contact_force_scale() * 1.5 * gw_integral(0.5, big_h + 0.0025)
                    / (p.sigma * p.n_s_f64());
                assert!(rel(k, exact) < 1e-5, "H = {big_h}: {k} vs exact {exact}");
            }
        }
    }

    #[test]
    fn contact_area_ratio_formula() {
        let t = tables();
        let p = ClutchParams::k1();
        let h = 0.75 * p.sigma;
        let expect = PI * 7e7 * 8e-4 * 8.41e-6 * gw_integral(1.0, 0.75);
        assert!(rel(contact_area_ratio(&p, &t, h), expect) < 1e-4);
        assert_eq!(contact_area_ratio(&p, &t, p.h_kiss), 0.0);
    }

    /// Integrates the piston ODE at constant inputs from `x0` for `t_end` (RK4, fixed step).
    fn settle_piston(
        p: &ClutchParams,
        t: &AsperityTables,
        u: &ClutchInputs,
        x0: f64,
        t_end: f64,
    ) -> ClutchState {
        let fluid = FluidParams::default();
        let f = |x: &[f64; 1]| {
            let s = ClutchState {
                x_p: x[0],
                t_s: T80,
                t_pk: T80,
            };
            [evaluate(p, t, &fluid, &s, u).0.d_x_p]
        };
        let dt = 1e-5;
        let mut x = [x0];
        let steps = (t_end / dt).round() as usize;
        for _ in 0..steps {
            x = rk4(&f, &x, dt);
        }
        ClutchState {
            x_p: x[0],
            t_s: T80,
            t_pk: T80,
        }
    }

    #[test]
    fn check_5_static_clutch_torque_by_integration() {
        // §10 #5: constant p_c and slip; at steady state F_a = F_app (1e-3) and
        // T_c = N_s·μ_a·r_eff·F_app + T_v(h_eq) (1e-3). Holds with F_seal = 0; with the
        // default seal friction the piston stops F_seal short of the balance (reported).
        let t = tables();
        let fluid = FluidParams::default();
        for base in [ClutchParams::k1(), ClutchParams::k2()] {
            for bar in [5.0, 10.0] {
                for (w_e, w_s) in [(150.0, 50.0), (0.0, 100.0)] {
                    let u = inputs(bar * BAR, w_e, w_s, T80);
                    let p = ClutchParams {
                        f_seal: 0.0,
                        ..base
                    };
                    let s = settle_piston(&p, &t, &u, p.x_kiss, 0.3);
                    let (d, o) = evaluate(&p, &t, &fluid, &s, &u);
                    assert!(d.d_x_p.abs() < 1e-9, "not settled: {}", d.d_x_p);
                    assert!(rel(o.f_a, o.f_app) < 1e-3, "{} vs {}", o.f_a, o.f_app);
                    let mu = friction_coefficient(&p.stribeck, o.slip, T80);
                    let expect = p.n_s_f64() * mu * p.r_eff() * o.f_app * o.slip.signum()
                        + viscous_torque(&p, o.h, o.slip, o.mu_f, 1.0);
                    assert!(rel(o.t_c, expect) < 1e-3, "{} vs {expect}", o.t_c);
                    eprintln!(
                        "#5 n_s = {}, {bar} bar, slip {}: F_a/F_app − 1 = {:.1e}, T_c/expect − 1 = {:.1e}",
                        p.n_s,
                        o.slip,
                        o.f_a / o.f_app - 1.0,
                        o.t_c / expect - 1.0
                    );
                    // Same as the static model (with the centrifugal force of ω_e).
                    let st = static_torque(&p, &t, &fluid, bar * BAR, w_e, o.slip, T80);
                    assert!(rel(o.t_c, st.t_c) < 1e-6);
                    assert!((s.x_p - st.equilibrium.x_p).abs() < 1e-12);
                    // Default seal friction: converges to F_app − F_a = F_seal from below.
                    let sd = settle_piston(&base, &t, &u, base.x_kiss, 0.3);
                    let (_, od) = evaluate(&base, &t, &fluid, &sd, &u);
                    let gap = od.f_app - od.f_a;
                    assert!((gap - base.f_seal).abs() < 1e-3 * base.f_seal, "gap {gap}");
                    eprintln!(
                        "#5 default F_seal: F_app − F_a = {gap:.3} N = {:.2} % of F_app",
                        100.0 * gap / od.f_app
                    );
                }
            }
        }
    }

    #[test]
    fn check_13_14_static_capacity() {
        // T_c,max = N_s·μ_s·r_eff·F_a at T_ref (break-away criterion of §10 #14); at 6 bar it
        // exceeds the 119.7 N·m stuck torque of the §10 #13 launch, so lock-up holds.
        let t = tables();
        let fluid = FluidParams::default();
        for p in [ClutchParams::k1(), ClutchParams::k2()] {
            let tref = p.stribeck.t_ref;
            let s = initial_state_at_equilibrium(&p, &t, &fluid, 6.0 * BAR, 0.0, tref);
            let mut u = inputs(6.0 * BAR, 200.0, 200.02, tref);
            u.torque = TorqueSource::Constraint(119.7);
            let (_, o) = evaluate(&p, &t, &fluid, &s, &u);
            let expect = p.n_s_f64() * p.stribeck.mu_s * p.r_eff() * o.f_a;
            assert!(rel(o.t_c_max, expect) < 1e-14);
            assert!(rel(static_capacity(&p, o.f_a, tref), expect) < 1e-14);
            assert!(o.t_c_max > 119.7, "{}", o.t_c_max);
            assert!(o.switching.breakaway > 0.0 && o.switching.slip_band < 0.0);
            assert_eq!(o.t_c, 119.7);
            // Viscous part vanishes with the slip; the kinetic torque just outside the band
            // is close to the capacity (healthy: μ rises slightly with slip).
            let mut u2 = u;
            u2.torque = TorqueSource::Kinetic;
            u2.w_s = u.w_e - p.dv_c;
            let (_, o2) = evaluate(&p, &t, &fluid, &s, &u2);
            assert!(o2.t_kinetic > o.t_c_max && o2.t_kinetic < 1.01 * o.t_c_max);
        }
    }

    #[test]
    fn check_15_adiabatic_clutch_heat() {
        // G_0 = g_q = 0: (C_s + C_pk)·ΔT = ∫P_c dt. Slip ramp 100 → 0 rad/s at 150 N·m over
        // 0.8533 s = 6.4 kJ (≈ 5.8 K for K1); 26 kJ launch (≈ 24 K).
        for (base, energy, dt_spec) in [
            (ClutchParams::k1(), 6.4e3, 5.8),
            (ClutchParams::k1(), 26.0e3, 24.0),
            (ClutchParams::k2(), 6.4e3, 6.46),
        ] {
            let p = ClutchParams {
                g_0: 0.0,
                g_q: 0.0,
                ..base
            };
            let torque = 150.0;
            let t_slip = 2.0 * energy / (torque * 100.0);
            let slip_at = |time: f64| 100.0 * (1.0 - time / t_slip).max(0.0);
            let dt = 1e-4;
            // States [T_s, T_pk, time, E].
            let f = |x: &[f64; 4]| {
                let w = slip_at(x[2]);
                let th = thermal_rates(&p, x[0], x[1], T80, 1e-4, torque, w);
                [th.d_t_s, th.d_t_pk, 1.0, th.power]
            };
            let mut x = [T80, T80, 0.0, 0.0];
            let steps = ((t_slip + 6.0) / dt).round() as usize;
            for _ in 0..steps {
                x = rk4(&f, &x, dt);
                let stored = p.c_s * (x[0] - T80) + p.c_pk * (x[1] - T80);
                assert!((stored - x[3]).abs() < 1e-6 * energy.max(x[3]));
            }
            assert!(rel(x[3], energy) < 1e-3, "E = {}", x[3]);
            let rise = x[1] - T80;
            assert!((x[0] - x[1]).abs() < 1e-6, "not settled");
            assert!(rel((p.c_s + p.c_pk) * rise, x[3]) < 1e-6);
            assert!((rise - dt_spec).abs() < 0.5, "ΔT = {rise} vs ≈ {dt_spec}");
        }
    }

    #[test]
    fn thermal_steady_state_with_cooling() {
        let p = ClutchParams::k2();
        let power = 2000.0;
        let q = 1.0e-4;
        let g = p.g_0 + p.g_q * q;
        let t_pk = T80 + power / g;
        let t_s = t_pk + power * p.r_s;
        let th = thermal_rates(&p, t_s, t_pk, T80, q, 20.0, 100.0);
        assert!(th.d_t_s.abs() < 1e-12 && th.d_t_pk.abs() < 1e-12);
        assert!((th.heat_to_oil - power).abs() < 1e-9);
        assert!((th.g_cool - g).abs() < 1e-12);
        // Negative cooling flow treated as zero.
        assert_eq!(
            thermal_rates(&p, T80, T80, T80, -1.0, 0.0, 0.0).g_cool,
            p.g_0
        );
        // P_c = |T_c ω_sl| for either sign.
        assert_eq!(
            thermal_rates(&p, T80, T80, T80, 0.0, -3.0, 0.05).power,
            0.15000000000000002
        );
    }

    /// Time for the contact torque to reach 90 % of its static value after a pressure step
    /// from the kiss point.
    fn torque_rise_time(p: &ClutchParams, t: &AsperityTables, bar: f64) -> f64 {
        let fluid = FluidParams::default();
        let u = inputs(bar * BAR, 0.0, -50.0, T80);
        let target = static_at(p, t, bar * BAR, 50.0, T80).t_a;
        let f = |x: &[f64; 1]| {
            let s = ClutchState {
                x_p: x[0],
                t_s: T80,
                t_pk: T80,
            };
            [evaluate(p, t, &fluid, &s, &u).0.d_x_p]
        };
        let dt = 2e-6;
        let mut x = [p.x_kiss];
        let mut time = 0.0;
        while time < 1.0 {
            let s = ClutchState {
                x_p: x[0],
                t_s: T80,
                t_pk: T80,
            };
            let o = evaluate(p, t, &fluid, &s, &u).1;
            if o.t_a >= 0.9 * target {
                return time;
            }
            x = rk4(&f, &x, dt);
            time += dt;
        }
        f64::INFINITY
    }

    #[test]
    fn squeeze_film_delays_torque_rise_and_grooves_speed_it_up() {
        let t = tables();
        for base in [ClutchParams::k1(), ClutchParams::k2()] {
            let mut last = f64::INFINITY;
            for k_g in [1.0, 2.0, 4.0] {
                let p = ClutchParams { k_g, ..base };
                let t90 = torque_rise_time(&p, &t, 6.0);
                eprintln!("n_s = {}, k_g = {k_g}: t90 = {:.3} ms", p.n_s, t90 * 1e3);
                assert!(t90.is_finite() && t90 > 1e-4, "t90 = {t90}");
                assert!(t90 < last, "t90 must decrease with k_g");
                last = t90;
            }
            // Without the film resistance (tiny viscosity, no lining flow resistance) the rise
            // is much faster: the delay is the squeeze film's.
            let fast = ClutchParams { k_g: 1e6, ..base };
            assert!(torque_rise_time(&fast, &t, 6.0) < 0.2 * torque_rise_time(&base, &t, 6.0));
        }
    }

    #[test]
    fn kinetic_torque_sign_and_constraint_heat() {
        let t = tables();
        let fluid = FluidParams::default();
        let p = ClutchParams::k1();
        let s = initial_state_at_equilibrium(&p, &t, &fluid, 5.0 * BAR, 0.0, T80);
        for slip in [-80.0, -0.2, 0.2, 80.0] {
            let (_, o) = evaluate(&p, &t, &fluid, &s, &inputs(5.0 * BAR, slip, 0.0, T80));
            assert_eq!(o.t_a.signum(), slip.signum());
            assert_eq!(o.t_v.signum(), slip.signum());
            assert!((o.power - o.t_c * slip).abs() < 1e-9 * o.power);
            assert!((o.t_kinetic - o.t_a - o.t_v).abs() < 1e-12);
        }
        // Exact sign: zero at zero slip.
        let (_, o) = evaluate(&p, &t, &fluid, &s, &inputs(5.0 * BAR, 10.0, 10.0, T80));
        assert_eq!(o.t_a, 0.0);
        assert_eq!(o.t_kinetic, 0.0);
        // Smoothed sign option.
        let ps = ClutchParams { sgn_eps: 0.05, ..p };
        let (_, o) = evaluate(&ps, &t, &fluid, &s, &inputs(5.0 * BAR, 0.05, 0.0, T80));
        let mu = friction_coefficient(&p.stribeck, 0.05, T80);
        assert!(rel(o.t_a, p.n_s_f64() * mu * p.r_eff() * o.f_a * 1f64.tanh()) < 1e-12);
        // Stuck: constraint torque heats with |T_c ω_sl|.
        let mut u = inputs(5.0 * BAR, 100.0, 100.05, T80);
        u.torque = TorqueSource::Constraint(-150.0);
        let (d, o) = evaluate(&p, &t, &fluid, &s, &u);
        assert_eq!(o.t_c, -150.0);
        assert!((o.power - 7.5).abs() < 1e-9);
        assert!((d.d_t_s - 7.5 / p.c_s).abs() < 1e-12);
        assert!((o.volume_rate - p.a_p * d.d_x_p).abs() < 1e-18);
    }

    #[test]
    fn simplified_level_0() {
        let t = tables();
        let fluid = FluidParams::default();
        let p = ClutchParams::k2();
        // the gaps flooded (cooling flow Q_flood), as the static model assumes
        let u = ClutchInputs {
            q_cool: p.q_flood,
            ..inputs(6.0 * BAR, 0.0, -100.0, T80)
        };
        // Before the kiss point: no contact, piston strokes against the spring at 1/b_p.
        let s = ClutchState {
            x_p: 0.5e-3,
            t_s: T80,
            t_pk: T80,
        };
        let (d, o) = evaluate_simplified(&p, &fluid, &s, &u);
        assert_eq!(o.f_a, 0.0);
        let f_app = 6.0 * BAR * p.a_p - (p.f_rs0 + p.k_rs * 0.5e-3);
        assert!((d.d_x_p - (f_app - p.f_seal) / p.b_p).abs() < 1e-12);
        // At the kiss point: F_a = max(0, F_app), piston held at x_kiss.
        let s = ClutchState {
            x_p: p.x_kiss,
            t_s: T80,
            t_pk: T80,
        };
        let (d, o) = evaluate_simplified(&p, &fluid, &s, &u);
        let f_app = 6.0 * BAR * p.a_p - (p.f_rs0 + p.k_rs * p.x_kiss);
        assert!((o.f_a - f_app).abs() < 1e-9 && o.f_a == o.f_app);
        assert_eq!(d.d_x_p, 0.0);
        assert!((o.t_v - open_drag(&p, &fluid, 100.0, T80, u.q_cool)).abs() < 1e-12);
        assert_eq!(o.h, p.h_open());
        let mu = friction_coefficient(&p.stribeck, 100.0, T80);
        assert!(rel(o.t_a, p.n_s_f64() * mu * p.r_eff() * f_app) < 1e-12);
        assert!(rel(o.t_c_max, static_capacity(&p, f_app, T80)) < 1e-12);
        // Static model of level 0 agrees.
        let st = static_torque_simplified(&p, &fluid, 6.0 * BAR, 0.0, 100.0, T80);
        assert!(rel(st.t_c, o.t_c) < 1e-12);
        // Below the spring force: no contact even at x_kiss; piston retracts.
        let (d, o) = evaluate_simplified(&p, &fluid, &s, &inputs(0.5 * BAR, 0.0, -100.0, T80));
        assert_eq!(o.f_a, 0.0);
        assert!(d.d_x_p < 0.0);
        // Same outputs through the level switch; differs from the film model.
        let (_, o1) = evaluate_level(ClutchLevel::Simplified, &p, &t, &fluid, &s, &u);
        let (_, o2) = evaluate_simplified(&p, &fluid, &s, &u);
        assert_eq!(o1, o2);
        let (_, o3) = evaluate_level(ClutchLevel::Film, &p, &t, &fluid, &s, &u);
        assert_eq!(o3.f_a, 0.0); // film model: contact only after squeezing the film
    }

    #[test]
    fn static_model_regions() {
        let t = tables();
        let p = ClutchParams::k1();
        // Released: F_app(0) ≤ 0.
        let e = film_equilibrium(&p, &t, 1.0 * BAR, 0.0);
        assert_eq!((e.kind, e.x_p), (EquilibriumKind::ReleasedStop, 0.0));
        // Hovering before the kiss point: spring balance with F_a = 0.
        let e = film_equilibrium(&p, &t, 1.5 * BAR, 0.0);
        assert_eq!(e.kind, EquilibriumKind::Film);
        assert!((e.x_p - (1.5 * BAR * p.a_p - p.f_rs0) / p.k_rs).abs() < 1e-12);
        assert_eq!(e.f_a, 0.0);
        // Upper stop at an absurd pressure.
        let e = film_equilibrium(&p, &t, 1e4 * BAR, 0.0);
        assert_eq!(e.kind, EquilibriumKind::UpperStop);
        assert!((e.x_p - p.x_p_max()).abs() < 1e-15);
        // Monotone in pressure.
        let mut last = 0.0;
        for bar in [2.0, 4.0, 8.0, 16.0, 20.0] {
            let e = film_equilibrium(&p, &t, bar * BAR, 0.0);
            assert!(e.x_p > last);
            assert!(rel(e.f_a, e.f_app) < 1e-9);
            last = e.x_p;
        }
    }

    #[test]
    fn centrifugal_self_apply_at_high_drum_speed() {
        // With k_bal = 0.96 and r_0 = 0.04 m the centrifugal force alone strokes an unpressurised
        // piston to the kiss point above ω_e = sqrt((F_rs0 + k_rs·x_kiss + F_seal)/c):
        // ≈ 1006 rad/s (9610 rpm) for K1 and ≈ 1043 rad/s (9960 rpm) for K2 at 80 °C, far
        // above the 6500 rpm overspeed limit (with the spec's 0.9: 6080 / 6300 rpm, so a
        // released clutch closed by itself in a kickdown); at 6500 rpm the residual force is
        // at most 55 % of the return-spring preload.
        let t = tables();
        let rho = density(&FluidParams::default(), T80);
        let w_max = 6500.0 * PI / 30.0;
        for (p, w_kiss) in [(ClutchParams::k1(), 1006.1), (ClutchParams::k2(), 1042.8)] {
            let c = centrifugal_force(&p, 1.0, rho);
            let w = ((p.f_rs0 + p.k_rs * p.x_kiss + p.f_seal) / c).sqrt();
            assert!((w - w_kiss).abs() < 1.0, "{w}");
            assert!(centrifugal_force(&p, w_max, rho) < 0.55 * p.f_rs0);
            let below = film_equilibrium(&p, &t, 0.0, centrifugal_force(&p, 0.95 * w, rho));
            assert!(below.x_p < p.x_kiss && below.f_a == 0.0);
            let above = film_equilibrium(&p, &t, 0.0, centrifugal_force(&p, 1.07 * w, rho));
            assert!(above.x_p > p.x_kiss && above.f_a > 0.0);
        }
    }

    #[test]
    fn stiffness_and_time_constants() {
        // Pack stiffness and piston eigenvalue at the film equilibrium (values for the
        // integrator owner; K1 ≈ 4e7 N/m at 3.7 bar).
        let t = tables();
        let fluid = FluidParams::default();
        for p in [ClutchParams::k1(), ClutchParams::k2()] {
            for bar in [1.6, 2.0, 3.7, 6.0, 10.0, 20.0] {
                let s = initial_state_at_equilibrium(&p, &t, &fluid, bar * BAR, 0.0, T80);
                let (_, o) = evaluate(&p, &t, &fluid, &s, &inputs(bar * BAR, 0.0, -50.0, T80));
                eprintln!(
                    "N_s = {:2}, {bar:4.1} bar: H = {:6.3}, dF_a/dx_p = {:9.3e} N/m, \
                     b_p + c_sq/N_s = {:9.3e} N·s/m, tau = {:7.3} ms",
                    p.n_s,
                    o.big_h,
                    o.pack_stiffness,
                    p.b_p + o.c_sq / p.n_s_f64(),
                    -1e3 / o.piston_eigenvalue
                );
                assert!(o.piston_eigenvalue < 0.0);
                assert!(-1.0 / o.piston_eigenvalue > 2e-4 && -1.0 / o.piston_eigenvalue < 0.2);
            }
            let s = initial_state_at_equilibrium(&p, &t, &fluid, 3.7 * BAR, 0.0, T80);
            let (_, o) = evaluate(&p, &t, &fluid, &s, &inputs(3.7 * BAR, 0.0, -50.0, T80));
            assert!(
                o.pack_stiffness > 3e7 && o.pack_stiffness < 5e7,
                "{}",
                o.pack_stiffness
            );
        }
    }

    #[test]
    fn switching_functions() {
        let t = tables();
        let fluid = FluidParams::default();
        let p = ClutchParams::k1();
        let s = ClutchState {
            x_p: p.x_kiss,
            t_s: T80,
            t_pk: T80,
        };
        let (_, o) = evaluate(&p, &t, &fluid, &s, &inputs(3.0 * BAR, 120.0, 0.0, T80));
        let w = o.switching;
        assert_eq!(w.lower_stop, p.x_kiss);
        assert!((w.upper_stop - (p.x_p_max() - p.x_kiss)).abs() < 1e-18);
        assert!(w.kiss.abs() < 1e-18);
        assert!((w.contact_edge - (p.h_kiss / p.sigma - 4.0)).abs() < 1e-12);
        assert!((w.slip_band - (120.0 - 0.1)).abs() < 1e-12);
        assert!((w.aeration_speed - 20.0).abs() < 1e-12);
        assert!(w.aeration_gate.abs() < 1e-18);
        assert!((w.seal_dead_zone - ((o.f_app - o.f_a).abs() - p.f_seal)).abs() < 1e-12);
        assert_eq!(w.raw_rate, o.x_p_rate);
        let (_, o0) = evaluate_simplified(&p, &fluid, &s, &inputs(3.0 * BAR, 120.0, 0.0, T80));
        assert_eq!(o0.switching.upper_stop, 0.0);
    }

    #[test]
    fn aeration_factor_limits() {
        let p = ClutchParams::k1();
        let f = |h: f64, w: f64, wet: f64| aeration_factor(&p, h, w, wet);
        // Open pack (w_o = 1), flooded: (ω_ae/|ω|)^n_ae above ω_ae, 1 below; wetted share φ
        // times that.
        assert!((f(p.h_open(), 400.0, 1.0) - 0.25).abs() < 1e-15);
        assert_eq!(f(p.h_open(), 50.0, 1.0), 1.0);
        assert_eq!(f(p.h_open(), 0.0, 1.0), 1.0);
        assert!((f(p.h_open(), 400.0, PHI_DRY) - PHI_DRY * 0.25).abs() < 1e-15);
        assert_eq!(f(p.h_open(), 50.0, PHI_DRY), PHI_DRY);
        // Engaged (h ≤ h_kiss): no aeration, flooded.
        assert_eq!(f(p.h_kiss, 400.0, 1.0), 1.0);
        assert_eq!(f(p.h_kiss, 400.0, PHI_DRY), 1.0);
        // Halfway: linear in w_o.
        let h = 0.5 * (p.h_kiss + p.h_open());
        assert!((f(h, 400.0, 1.0) - (1.0 - 0.5 * 0.75)).abs() < 1e-12);
        assert!((f(h, 400.0, PHI_DRY) - (1.0 - 0.5 * (1.0 - PHI_DRY * 0.25))).abs() < 1e-12);
    }

    #[test]
    fn extreme_finite_inputs_give_finite_outputs() {
        let t = tables();
        let fluid = FluidParams::default();
        let xs = [-1.0, -1e-3, 0.0, 1.2e-3, 1.6e-3, 1e-2, 1.0];
        let ps = [-1e9, -0.9e5, 0.0, 1e6, 1e9];
        let ws = [-1e6, -100.0, 0.0, 0.05, 1e6];
        let temps = [0.0, 233.0, 353.15, 1e4];
        let stops = [
            PistonStop::Auto,
            PistonStop::Free,
            PistonStop::Lower,
            PistonStop::Upper,
        ];
        for p in [ClutchParams::k1(), ClutchParams::k2()] {
            for &x_p in &xs {
                for &p_c in &ps {
                    for &w_e in &ws {
                        for &w_s in &[-1e6, 0.0, 1e6] {
                            for &temp in &temps {
                                for (i, &stop) in stops.iter().enumerate() {
                                    let s = ClutchState {
                                        x_p,
                                        t_s: temp,
                                        t_pk: 1e4 - temp,
                                    };
                                    let u = ClutchInputs {
                                        p_c,
                                        w_e,
                                        w_s,
                                        t_oil: temp,
                                        q_cool: [-1.0, 0.0, 1e-4, 1.0][i],
                                        torque: if i % 2 == 0 {
                                            TorqueSource::Kinetic
                                        } else {
                                            TorqueSource::Constraint(-1e6)
                                        },
                                        stop,
                                    };
                                    for level in [ClutchLevel::Film, ClutchLevel::Simplified] {
                                        let (d, o) = evaluate_level(level, &p, &t, &fluid, &s, &u);
                                        let all = [
                                            d.d_x_p,
                                            d.d_t_s,
                                            d.d_t_pk,
                                            o.h,
                                            o.f_a,
                                            o.f_app,
                                            o.c_sq,
                                            o.t_v,
                                            o.t_a,
                                            o.t_c,
                                            o.t_c_max,
                                            o.power,
                                            o.heat_to_oil,
                                            o.pack_stiffness,
                                            o.piston_eigenvalue,
                                            o.contact_area_ratio,
                                            o.mu_a,
                                            o.switching.breakaway,
                                            o.switching.seal_dead_zone,
                                        ];
                                        assert!(
                                            all.iter().all(|v| v.is_finite()),
                                            "x={x_p} p={p_c} w={w_e}/{w_s} T={temp}: {all:?}"
                                        );
                                    }
                                }
                            }
                        }
                    }
                }
            }
            for &p_c in &ps {
                for &temp in &temps {
                    let st = static_torque(&p, &t, &fluid, p_c, 1e3, 1e3, temp);
                    assert!(st.t_c.is_finite() && st.equilibrium.x_p.is_finite());
                    let st = static_torque_simplified(&p, &fluid, p_c, 1e3, -1e3, temp);
                    assert!(st.t_c.is_finite());
                }
            }
        }
    }

    #[test]
    fn degenerate_parameters_do_not_panic() {
        // Host-set parameters can be anything finite; validation rejects these, but the
        // functions must still return (values may be non-finite).
        let t = tables();
        let fluid = FluidParams::default();
        let zero = ClutchParams {
            r_i: 0.0,
            r_o: 0.0,
            n_s: 0,
            a_p: 0.0,
            x_kiss: 0.0,
            h_kiss: 0.0,
            b_p: 0.0,
            sigma: 0.0,
            k_g: 0.0,
            c_s: 0.0,
            c_pk: 0.0,
            r_s: 0.0,
            stribeck: StribeckParams {
                w_st: 0.0,
                delta_st: -1.0,
                ..StribeckParams::healthy()
            },
            ..ClutchParams::k1()
        };
        let negative = ClutchParams {
            r_i: 0.2,
            r_o: -0.1,
            k_rs: -1e9,
            sigma: -1e-6,
            w_ae: -5.0,
            n_ae: -2.0,
            ..ClutchParams::k2()
        };
        for p in [zero, negative] {
            assert!(p.validate().is_err());
            let s = ClutchState {
                x_p: 1e-3,
                t_s: T80,
                t_pk: T80,
            };
            let u = inputs(5.0 * BAR, 100.0, 0.0, T80);
            let _ = evaluate(&p, &t, &fluid, &s, &u);
            let _ = evaluate_simplified(&p, &fluid, &s, &u);
            let _ = static_torque(&p, &t, &fluid, 5.0 * BAR, 100.0, 10.0, T80);
            let _ = film_equilibrium(&p, &t, 5.0 * BAR, 0.0);
        }
    }
}

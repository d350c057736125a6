//! Reduced (quasi-static) line-pressure system — spec §6.1: pump, main-pressure regulating
//! spool, behavioural N217 pilot solenoid. Kept later as `hyd_level = 0`.
//!
//! Symbols and units (hydraulic pressures gauge, Pa; flows m³/s):
//! * Pump: `Q_p = max(0, D_p·ω_e/2π − K_pl·p_L)`, `T_pump = D_p·p_L/(2π·η_hm) + T_p0·tanh(ω_e/ω_ε)`
//!   (ω_ε = 1 rad/s). D_p in m³/rev.
//! * Regulator (quasi-static spool, mass and damping neglected):
//!   `p_L·A_fb = F_r0 + k_r·x_r + A_pil·p_pil + F_ff(x_r, p_L)`, stops `0 ≤ x_r ≤ x_r,max`,
//!   dump edge `A_dump = w_r·max(0, x_r − x_lap)`, `Q_dump = (H2)(A_dump, p_L − p_lube)`,
//!   `F_ff = (H4)` with `x_open = x_r − x_lap`, Δp = p_L − p_lube (taken ≥ 0).
//! * Line flow balance (the H1 node of §6.1 in steady state):
//!   `Q_p(p_L) = Q_dump + Q_consumers + K_lL·p_L`, where `K_lL` is the lumped line leakage
//!   (default 3e-12 m³/(s·Pa) from the §6.1 table; set 0 for the bare "surplus" balance).
//! * N217 behavioural pilot: `p_pil,ss(i) = p_pil,max·clamp(1 − (i − i_0)/Δi, 0, 1)`,
//!   `p̈_pil + 2ζω_n·ṗ_pil + ω_n²·p_pil = ω_n²·min(p_pil,ss(i), p_L)`, current lag (H6)
//!   `τ_i·di/dt = clamp(i_cmd, 0, i_max) − i`. `i` is the lagged current (a state).
//!
//! Solution method: for a given p_L the force balance gives x_r in closed form (piecewise
//! linear: spring only inside the overlap, spring + flow-force stiffness once open), and the
//! flow residual `Q_dump + Q_cons + K_lL·p_L − Q_p` is then monotone increasing in p_L, so a
//! bracketed root on `[p_min, p_hi]` is unique and always found.
//! Regimes: *regulating* (x_lap < x_r < x_r,max); *spool closed* (x_r ≤ x_lap, no dump: the
//! pump cannot supply more than consumers + leakage, so p_L is set by the leakage balance
//! `p_L = (D_p·ω_e/2π − Q_cons)/(K_pl + K_lL)`, and x_r is whatever the force balance gives
//! inside the overlap, 0 if p_L·A_fb < F_r0 + A_pil·p_pil); *spool at stop* (dump edge
//! saturated, p_L rises above the regulated value); *supply limited* (even at the cavitation
//! floor p_min the pump cannot deliver the consumer flow: p_L = p_min and the missing flow
//! is reported as `flow_deficit`).

use super::deps::Deps;
use super::hydraulic_laws::{
    flow_force_coefficient, orifice_flow, orifice_flow_pressure_gain, solenoid_current_rate,
    C_V_JET, DP_TRANSITION, JET_ANGLE, P_MIN_CAVITATION,
};
use super::plant_support::{
    clamp, require_in_range, require_non_negative, require_positive, ParamError,
};
use std::f64::consts::PI;

/// Engine-driven fixed-displacement pump (spec §6.1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PumpParams {
    /// Displacement D_p [m³/rev].
    pub d_p: f64,
    /// Leakage coefficient K_pl [m³/(s·Pa)].
    pub k_pl: f64,
    /// Hydromechanical efficiency η_hm [-].
    pub eta_hm: f64,
    /// Drag torque T_p0 [N·m].
    pub t_p0: f64,
    /// Speed scale of the drag-torque smooth sign [rad/s] (spec: 1).
    pub w_drag_eps: f64,
}

impl Default for PumpParams {
    fn default() -> Self {
        Self {
            d_p: 16e-6,
            k_pl: 3e-12,
            eta_hm: 0.85,
            t_p0: 0.5,
            w_drag_eps: 1.0,
        }
    }
}

impl PumpParams {
    /// Parameter checks.
    pub fn validate(&self) -> Result<(), ParamError> {
        require_non_negative("d_p", self.d_p)?;
        require_non_negative("k_pl", self.k_pl)?;
        require_in_range("eta_hm", self.eta_hm, 1e-6, 1.0, "must be in (0, 1]")?;
        require_non_negative("t_p0", self.t_p0)?;
        require_positive("w_drag_eps", self.w_drag_eps)
    }
}

/// Pump delivery `Q_p = max(0, D_p·ω_e/2π − K_pl·p_L)` [m³/s].
#[must_use]
pub fn pump_flow(p: &PumpParams, w_e: f64, p_line: f64) -> f64 {
    (p.d_p * w_e / (2.0 * PI) - p.k_pl * p_line).max(0.0)
}

/// Pump torque on the engine body `D_p·p_L/(2π·η_hm) + T_p0·tanh(ω_e/ω_ε)` [N·m].
#[must_use]
pub fn pump_torque(p: &PumpParams, w_e: f64, p_line: f64) -> f64 {
    p.d_p * p_line / (2.0 * PI * p.eta_hm.max(1e-6))
        + p.t_p0 * super::plant_support::smooth_sign(w_e, p.w_drag_eps)
}

/// Behavioural N217 pilot-pressure solenoid (spec §6.1, falling characteristic).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PilotSolenoidParams {
    /// Maximum pilot pressure p_pil,max [Pa] (at zero current: fail-safe maximum line pressure).
    pub p_pil_max: f64,
    /// Current offset i_0 [A].
    pub i_0: f64,
    /// Current span Δi [A].
    pub di_span: f64,
    /// Natural frequency ω_n [rad/s].
    pub w_n: f64,
    /// Damping ratio ζ [-].
    pub zeta: f64,
    /// Current lag τ_i [s].
    pub tau_i: f64,
    /// Driver current limit i_max [A].
    pub i_max: f64,
}

impl Default for PilotSolenoidParams {
    fn default() -> Self {
        Self {
            p_pil_max: 5.0e5,
            i_0: 0.10,
            di_span: 0.80,
            w_n: 2.0 * PI * 30.0,
            zeta: 0.7,
            tau_i: 5e-3,
            i_max: 1.0,
        }
    }
}

impl PilotSolenoidParams {
    /// Parameter checks.
    pub fn validate(&self) -> Result<(), ParamError> {
        require_non_negative("p_pil_max", self.p_pil_max)?;
        require_non_negative("i_0", self.i_0)?;
        require_positive("di_span", self.di_span)?;
        require_positive("w_n", self.w_n)?;
        require_positive("zeta", self.zeta)?;
        require_positive("tau_i", self.tau_i)?;
        require_positive("i_max", self.i_max)
    }
}

/// States of the behavioural N217 (spec §2.2: p_pil, ṗ_pil; plus the solenoid current).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PilotState {
    /// Lagged solenoid current i [A].
    pub current: f64,
    /// Pilot pressure p_pil [Pa].
    pub p_pil: f64,
    /// Pilot-pressure rate ṗ_pil [Pa/s].
    pub dp_pil: f64,
}

/// Time derivatives of [`PilotState`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PilotDerivatives {
    /// di/dt [A/s].
    pub d_current: f64,
    /// dp_pil/dt [Pa/s] (= `PilotState::dp_pil`).
    pub d_p_pil: f64,
    /// d²p_pil/dt² [Pa/s²].
    pub dd_p_pil: f64,
}

/// Steady pilot pressure `p_pil,max·clamp(1 − (i − i_0)/Δi, 0, 1)` [Pa] for current `i` [A].
#[must_use]
pub fn pilot_pressure_setpoint(p: &PilotSolenoidParams, i: f64) -> f64 {
    let fraction = if p.di_span > 0.0 {
        clamp(1.0 - (i - p.i_0) / p.di_span, 0.0, 1.0)
    } else if i <= p.i_0 {
        1.0
    } else {
        0.0
    };
    p.p_pil_max * fraction
}

/// Derivatives of the behavioural N217: current lag and the second-order pilot response
/// towards `min(p_pil,ss(i), p_L)` (the pilot valve is fed from the line).
#[must_use]
pub fn pilot_derivatives(
    p: &PilotSolenoidParams,
    s: &PilotState,
    i_cmd: f64,
    p_line: f64,
) -> PilotDerivatives {
    let target = pilot_pressure_setpoint(p, s.current).min(p_line);
    let wn2 = p.w_n * p.w_n;
    PilotDerivatives {
        d_current: solenoid_current_rate(p.tau_i, p.i_max, i_cmd, s.current),
        d_p_pil: s.dp_pil,
        dd_p_pil: wn2 * (target - s.p_pil) - 2.0 * p.zeta * p.w_n * s.dp_pil,
    }
}

/// The states [`pilot_derivatives`] reads: the rates of (i, p_pil, ṗ_pil) given those of
/// the [`PilotState`] fields and of the line pressure (see `crate::plant::deps`).
#[must_use]
pub fn pilot_deps(s: [Deps; 3], p_line: Deps) -> [Deps; 3] {
    let [current, p_pil, dp_pil] = s;
    [current, dp_pil, current | p_line | p_pil | dp_pil]
}

/// Main-pressure regulating spool (spec §6.1 table).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RegulatorParams {
    /// Spring preload F_r0 [N].
    pub f_r0: f64,
    /// Spring rate k_r [N/m].
    pub k_r: f64,
    /// Feedback area A_fb,r [m²].
    pub a_fb: f64,
    /// Pilot area A_pil,r [m²].
    pub a_pil: f64,
    /// Dump-edge area gradient w_r [m].
    pub w_r: f64,
    /// Dump-edge overlap x_lap,r [m].
    pub x_lap: f64,
    /// Spool stroke x_r,max [m].
    pub x_r_max: f64,
    /// Edge discharge coefficient C_d [-].
    pub c_d: f64,
    /// Jet velocity coefficient C_v [-] (H4).
    pub c_v: f64,
    /// Jet angle θ_j [rad] (H4, 69°).
    pub jet_angle: f64,
    /// Flow-force compensation factor k_ffc [-] (1 = uncompensated).
    pub k_ffc: f64,
    /// Orifice transition pressure Δp_tr [Pa] (H2).
    pub dp_tr: f64,
    /// Dump (lube) back-pressure p_lube [Pa gauge].
    pub p_lube: f64,
    /// Lumped line leakage K_lL [m³/(s·Pa)].
    pub k_leak_line: f64,
    /// Cavitation floor p_min [Pa gauge].
    pub p_min: f64,
}

impl Default for RegulatorParams {
    fn default() -> Self {
        Self {
            f_r0: 30.0,
            k_r: 3000.0,
            a_fb: 1.0e-4,
            a_pil: 3.4e-4,
            w_r: 6e-3,
            x_lap: 0.3e-3,
            x_r_max: 3e-3,
            c_d: 0.70,
            c_v: C_V_JET,
            jet_angle: JET_ANGLE,
            k_ffc: 0.5,
            dp_tr: DP_TRANSITION,
            p_lube: 0.0,
            k_leak_line: 3e-12,
            p_min: P_MIN_CAVITATION,
        }
    }
}

impl RegulatorParams {
    /// Parameter checks.
    pub fn validate(&self) -> Result<(), ParamError> {
        require_non_negative("f_r0", self.f_r0)?;
        require_positive("k_r", self.k_r)?;
        require_positive("a_fb", self.a_fb)?;
        require_non_negative("a_pil", self.a_pil)?;
        require_non_negative("w_r", self.w_r)?;
        require_non_negative("x_lap", self.x_lap)?;
        require_positive("x_r_max", self.x_r_max)?;
        require_positive("c_d", self.c_d)?;
        require_non_negative("c_v", self.c_v)?;
        require_in_range(
            "jet_angle",
            self.jet_angle,
            0.0,
            0.5 * PI,
            "must be in [0, π/2]",
        )?;
        require_non_negative("k_ffc", self.k_ffc)?;
        require_positive("dp_tr", self.dp_tr)?;
        require_in_range("p_lube", self.p_lube, -1e9, 1e9, "must be finite")?;
        require_non_negative("k_leak_line", self.k_leak_line)?;
        require_in_range(
            "p_min",
            self.p_min,
            -1e6,
            0.0,
            "must be in [-1e6, 0] Pa gauge",
        )
    }

    /// Flow-force stiffness factor `k_ffc·2·C_d·C_v·cos θ_j·w_r` [m]: F_ff = factor·x_open·Δp.
    #[must_use]
    pub fn flow_force_factor(&self) -> f64 {
        self.k_ffc * flow_force_coefficient(self.c_d, self.c_v, self.jet_angle, self.w_r)
    }
}

/// Line pressure at which the dump edge starts to open (x_r = x_lap, no flow force):
/// `(F_r0 + k_r·x_lap + A_pil·p_pil)/A_fb` [Pa].
#[must_use]
pub fn cracking_pressure(p: &RegulatorParams, p_pil: f64) -> f64 {
    (p.f_r0 + p.k_r * p.x_lap + p.a_pil * p_pil) / p.a_fb.max(f64::MIN_POSITIVE)
}

/// Steady flow force (H4) on the dump edge [N] at spool position `x_r`, line pressure `p_line`.
#[must_use]
pub fn regulator_flow_force(p: &RegulatorParams, x_r: f64, p_line: f64) -> f64 {
    p.flow_force_factor() * (x_r - p.x_lap).max(0.0) * (p_line - p.p_lube).max(0.0)
}

/// Net opening force on the spool [N]:
/// `p_L·A_fb − F_r0 − k_r·x_r − A_pil·p_pil − F_ff(x_r, p_L)` (zero in quasi-static equilibrium
/// between the stops; the dynamic model adds `−b_r·ẋ_r` and divides by m_r).
#[must_use]
pub fn regulator_net_force(p: &RegulatorParams, x_r: f64, p_line: f64, p_pil: f64) -> f64 {
    p_line * p.a_fb - p.f_r0 - p.k_r * x_r - p.a_pil * p_pil - regulator_flow_force(p, x_r, p_line)
}

/// Quasi-static spool position [m] from the force balance, clamped to `[0, x_r,max]`.
#[must_use]
pub fn regulator_spool_position(p: &RegulatorParams, p_line: f64, p_pil: f64) -> f64 {
    let net0 = p_line * p.a_fb - p.f_r0 - p.a_pil * p_pil;
    if net0 <= 0.0 {
        return 0.0;
    }
    let x_spring_only = net0 / p.k_r;
    let x = if x_spring_only <= p.x_lap {
        x_spring_only
    } else {
        // net0 = k_r·x + c·(x − x_lap)·Δp  →  x = (net0 + c·Δp·x_lap)/(k_r + c·Δp)
        let c_dp = p.flow_force_factor() * (p_line - p.p_lube).max(0.0);
        (net0 + c_dp * p.x_lap) / (p.k_r + c_dp)
    };
    clamp(x, 0.0, p.x_r_max)
}

/// Dump-edge open area `w_r·max(0, x_r − x_lap)` [m²].
#[must_use]
pub fn dump_area(p: &RegulatorParams, x_r: f64) -> f64 {
    p.w_r * (x_r - p.x_lap).max(0.0)
}

/// Dump flow (H2) through the regulator edge [m³/s].
#[must_use]
pub fn dump_flow(p: &RegulatorParams, x_r: f64, p_line: f64, rho: f64) -> f64 {
    orifice_flow(p.c_d, dump_area(p, x_r), p_line - p.p_lube, rho, p.dp_tr)
}

/// Complete reduced line-pressure parameter set.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LinePressureParams {
    /// Pump.
    pub pump: PumpParams,
    /// Main-pressure regulating spool.
    pub regulator: RegulatorParams,
    /// Behavioural N217 pilot solenoid.
    pub pilot: PilotSolenoidParams,
}

impl LinePressureParams {
    /// Parameter checks of all parts.
    pub fn validate(&self) -> Result<(), ParamError> {
        self.pump.validate()?;
        self.regulator.validate()?;
        self.pilot.validate()
    }
}

/// Inputs of the quasi-static line-pressure solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinePressureInputs {
    /// Engine (pump) speed ω_e [rad/s].
    pub w_e: f64,
    /// Pilot pressure p_pil [Pa] (state of the N217 model).
    pub p_pil: f64,
    /// Sum of consumer flows drawn from the line (clutch valves, actuators, N92) [m³/s].
    pub consumer_flow: f64,
    /// Oil density ρ at T_oil [kg/m³].
    pub rho: f64,
}

/// Operating regime of the regulator at the solution.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RegulatorRegime {
    /// Dump edge open between the stops: p_L regulated.
    Regulating,
    /// Spool inside the overlap, no dump flow: p_L from the pump leakage balance.
    SpoolClosed,
    /// Spool on its stroke stop: dump edge saturated, p_L above the regulated value.
    SpoolAtStop,
    /// Pump cannot supply the consumers even at p_min: p_L = p_min, see `flow_deficit`.
    SupplyLimited,
}

/// Result of [`solve_line_pressure`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinePressureSolution {
    /// Line pressure p_L [Pa gauge].
    pub p_line: f64,
    /// Regulator spool position x_r [m].
    pub x_r: f64,
    /// Pump delivery Q_p [m³/s].
    pub q_pump: f64,
    /// Dump flow Q_dump [m³/s] (feeds cooling N218 and lube).
    pub q_dump: f64,
    /// Line leakage K_lL·p_L [m³/s].
    pub q_leak: f64,
    /// Consumer flow that could not be delivered (only in `SupplyLimited`) [m³/s].
    pub flow_deficit: f64,
    /// Steady flow force on the dump edge [N].
    pub flow_force: f64,
    /// Pump torque on the engine body [N·m].
    pub pump_torque: f64,
    /// Throttling loss of the dump edge `Q_dump·(p_L − p_lube)` [W].
    pub dump_power: f64,
    /// Regime at the solution.
    pub regime: RegulatorRegime,
    /// `false` only if the root finder hit its iteration limit (result still finite).
    pub converged: bool,
}

/// Flow residual `Q_dump + Q_cons + K_lL·p_L − Q_p` [m³/s] at line pressure `p_line` with the
/// spool in quasi-static equilibrium (monotone increasing in `p_line`).
#[must_use]
pub fn line_flow_residual(p: &LinePressureParams, u: &LinePressureInputs, p_line: f64) -> f64 {
    let x_r = regulator_spool_position(&p.regulator, p_line, u.p_pil);
    residual_at(p, u, p_line, x_r)
}

/// [`line_flow_residual`] with the spool at `x_r` (its quasi-static position at `p_line`).
fn residual_at(p: &LinePressureParams, u: &LinePressureInputs, p_line: f64, x_r: f64) -> f64 {
    dump_flow(&p.regulator, x_r, p_line, u.rho) + u.consumer_flow + p.regulator.k_leak_line * p_line
        - pump_flow(&p.pump, u.w_e, p_line)
}

/// [`line_flow_residual`] and its derivative ∂r/∂p_L at `p_line` (at a kink of the
/// piecewise expressions, the derivative of the branch they take there): the dump edge's
/// flow gain through the spool's opening and the pressure drop, the line leakage and the
/// pump's leakage.
fn line_flow_residual_and_slope(
    p: &LinePressureParams,
    u: &LinePressureInputs,
    p_line: f64,
) -> (f64, f64) {
    let reg = &p.regulator;
    let x_r = regulator_spool_position(reg, p_line, u.p_pil);
    let residual = residual_at(p, u, p_line, x_r);
    // ∂x_r/∂p_L where the dump edge is open between the stops, and its opening branch's at
    // the edge itself (the cracking pressure, where the solve starts) (x_r from the force
    // balance k_r·x + c·(x − x_lap)·Δp = net0: (A_fb − c·(x − x_lap)·[Δp > 0])/(k_r + c·Δp))
    let dp = p_line - reg.p_lube;
    let dx = if x_r >= reg.x_lap && x_r < reg.x_r_max {
        let c = reg.flow_force_factor();
        let (c_dp, dc_dp) = if dp > 0.0 { (c * dp, c) } else { (0.0, 0.0) };
        (reg.a_fb - dc_dp * (x_r - reg.x_lap)) / (reg.k_r + c_dp)
    } else {
        0.0
    };
    // (H2) through the opening's rate and through the pressure drop
    let dump_gain = orifice_flow(reg.c_d, reg.w_r * dx, dp, u.rho, reg.dp_tr)
        + orifice_flow_pressure_gain(reg.c_d, dump_area(reg, x_r), dp, u.rho, reg.dp_tr);
    let pump_gain = if pump_flow(&p.pump, u.w_e, p_line) > 0.0 {
        p.pump.k_pl
    } else {
        0.0
    };
    (residual, dump_gain + reg.k_leak_line + pump_gain)
}

/// Quasi-static line pressure and spool position for the given pilot pressure, pump speed,
/// consumer flow and oil density (see the module documentation for the regimes).
///
/// The root of the monotone flow residual by Newton's method from the cracking pressure,
/// safeguarded by the bracket of the points seen on either side of the root (a step that
/// leaves it takes the bracket's secant point, else bisects it, or doubles the pressure
/// while no point above the root is known), until the residual is at its rounding floor
/// (8 ε times the pump's geometric flow plus the consumers') or the step or the bracket is
/// below `1e-9 Pa + 1e-13 p_L`.
#[must_use]
pub fn solve_line_pressure(p: &LinePressureParams, u: &LinePressureInputs) -> LinePressureSolution {
    let reg = &p.regulator;
    let p_lo = reg.p_min;
    // the root lies a little above the cracking pressure (spring droop and flow force)
    let mut x = cracking_pressure(reg, u.p_pil).max(p_lo + 1e5);
    let (mut r, mut slope) = line_flow_residual_and_slope(p, u, x);
    // the points below (residual ra < 0) and above (rb ≥ 0) the root seen so far
    let mut supply_limited = None;
    let (mut a, mut ra, mut b, mut rb) = if r >= 0.0 {
        let r_lo = line_flow_residual(p, u, p_lo);
        if r_lo >= 0.0 {
            supply_limited = Some(r_lo);
        }
        (p_lo, r_lo, x, r)
    } else {
        (x, r, f64::INFINITY, f64::NAN)
    };
    let (p_line, converged, deficit) = if let Some(r_lo) = supply_limited {
        (p_lo, true, r_lo)
    } else {
        // the residual's rounding floor: a difference of flows of the pump's size
        let floor =
            8.0 * f64::EPSILON * ((p.pump.d_p * u.w_e / (2.0 * PI)).abs() + u.consumer_flow.abs());
        let tol = |x: f64| 1e-9 + 1e-13 * x.abs();
        let mut converged = false;
        for _ in 0..200 {
            let newton = x - r / slope;
            // at the root: the residual at its rounding floor, the bracket or Newton's
            // correction below the tolerance (a correction under half a unit in the last
            // place would round back onto x)
            if r.abs() <= floor || b - a <= tol(x) {
                converged = true;
                break;
            }
            if slope > 0.0 && (newton - x).abs() <= tol(x) {
                // the last correction taken without another evaluation (its error is of the
                // order of its square)
                if newton >= a && newton <= b {
                    x = newton;
                }
                converged = true;
                break;
            }
            let secant = (a * rb - b * ra) / (rb - ra);
            x = if slope > 0.0 && newton > a && newton < b {
                newton
            } else if secant > a && secant < b {
                // Newton's point outside the bracket (across a kink of the residual): the
                // bracket's secant point
                secant
            } else if b.is_finite() {
                0.5 * (a + b)
            } else {
                // no point above the root yet: the residual grows without bound in p_L
                // (pump leakage, line leakage, dump flow)
                2.0 * a.max(1e5)
            };
            (r, slope) = line_flow_residual_and_slope(p, u, x);
            if r < 0.0 {
                (a, ra) = (x, r);
            } else {
                (b, rb) = (x, r);
            }
        }
        (x, converged, 0.0)
    };
    let x_r = regulator_spool_position(reg, p_line, u.p_pil);
    let q_pump = pump_flow(&p.pump, u.w_e, p_line);
    let q_dump = dump_flow(reg, x_r, p_line, u.rho);
    let regime = if deficit > 0.0 {
        RegulatorRegime::SupplyLimited
    } else if x_r >= reg.x_r_max {
        RegulatorRegime::SpoolAtStop
    } else if x_r <= reg.x_lap {
        RegulatorRegime::SpoolClosed
    } else {
        RegulatorRegime::Regulating
    };
    LinePressureSolution {
        p_line,
        x_r,
        q_pump,
        q_dump,
        q_leak: reg.k_leak_line * p_line,
        flow_deficit: deficit,
        flow_force: regulator_flow_force(reg, x_r, p_line),
        pump_torque: pump_torque(&p.pump, u.w_e, p_line),
        dump_power: q_dump * (p_line - reg.p_lube),
        regime,
        converged,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const BAR: f64 = 1e5;
    const RHO_80C: f64 = 823.665;
    const L_PER_MIN: f64 = 1e-3 / 60.0;

    fn rpm(n: f64) -> f64 {
        n * 2.0 * PI / 60.0
    }

    fn inputs(n_rpm: f64, p_pil: f64, q_cons: f64) -> LinePressureInputs {
        LinePressureInputs {
            w_e: rpm(n_rpm),
            p_pil,
            consumer_flow: q_cons,
            rho: RHO_80C,
        }
    }

    #[test]
    fn pump_flow_at_idle_and_6000_rpm() {
        let p = PumpParams::default();
        // Geometric delivery: 16 cm³/rev × 750 rpm = 12.0 L/min; 6000 rpm: 96 L/min.
        let q_idle_0 = pump_flow(&p, rpm(750.0), 0.0) / L_PER_MIN;
        assert!((q_idle_0 - 12.0).abs() < 1e-9);
        // At 12 bar line pressure the leakage takes 0.216 L/min.
        let q_idle = pump_flow(&p, rpm(750.0), 12.0 * BAR) / L_PER_MIN;
        assert!((q_idle - (12.0 - 3e-12 * 12.0 * BAR / L_PER_MIN)).abs() < 1e-9);
        // Spec "≈ 11 L/min at idle": 11.78 L/min here (≈ 7 % above the spec's rounded figure).
        assert!((q_idle - 11.0).abs() / 11.0 < 0.08, "{q_idle}");
        let q_6000 = pump_flow(&p, rpm(6000.0), 12.0 * BAR) / L_PER_MIN;
        assert!((q_6000 - 100.0).abs() / 100.0 < 0.05, "{q_6000}");
        assert_eq!(pump_flow(&p, -10.0, 0.0), 0.0);
    }

    #[test]
    fn pump_torque_closed_form() {
        let p = PumpParams::default();
        let t = pump_torque(&p, rpm(2000.0), 12.0 * BAR);
        let expect = 16e-6 * 12.0 * BAR / (2.0 * PI * 0.85) + 0.5 * (rpm(2000.0)).tanh();
        assert!((t - expect).abs() < 1e-12);
        assert_eq!(pump_torque(&p, 0.0, 0.0), 0.0);
    }

    #[test]
    fn pilot_setpoint_characteristic() {
        let p = PilotSolenoidParams::default();
        assert_eq!(pilot_pressure_setpoint(&p, 0.0), 5e5);
        assert_eq!(pilot_pressure_setpoint(&p, 0.1), 5e5);
        assert!((pilot_pressure_setpoint(&p, 0.5) - 2.5e5).abs() < 1e-6);
        assert_eq!(pilot_pressure_setpoint(&p, 0.9), 0.0);
        assert_eq!(pilot_pressure_setpoint(&p, 1.2), 0.0);
    }

    fn settle_pilot(i_cmd: f64, p_line: f64, t_end: f64) -> PilotState {
        let p = PilotSolenoidParams::default();
        let mut s = PilotState::default();
        let h = 1e-4;
        let steps = (t_end / h).round() as usize;
        let add = |s: &PilotState, d: &PilotDerivatives, k: f64| PilotState {
            current: s.current + k * d.d_current,
            p_pil: s.p_pil + k * d.d_p_pil,
            dp_pil: s.dp_pil + k * d.dd_p_pil,
        };
        for _ in 0..steps {
            let k1 = pilot_derivatives(&p, &s, i_cmd, p_line);
            let k2 = pilot_derivatives(&p, &add(&s, &k1, 0.5 * h), i_cmd, p_line);
            let k3 = pilot_derivatives(&p, &add(&s, &k2, 0.5 * h), i_cmd, p_line);
            let k4 = pilot_derivatives(&p, &add(&s, &k3, h), i_cmd, p_line);
            s = PilotState {
                current: s.current
                    + h / 6.0
                        * (k1.d_current + 2.0 * k2.d_current + 2.0 * k3.d_current + k4.d_current),
                p_pil: s.p_pil
                    + h / 6.0 * (k1.d_p_pil + 2.0 * k2.d_p_pil + 2.0 * k3.d_p_pil + k4.d_p_pil),
                dp_pil: s.dp_pil
                    + h / 6.0 * (k1.dd_p_pil + 2.0 * k2.dd_p_pil + 2.0 * k3.dd_p_pil + k4.dd_p_pil),
            };
        }
        s
    }

    #[test]
    fn pilot_ode_settles_to_min_of_setpoint_and_line() {
        // p_ss(0.5 A) = 2.5 bar < p_L = 12 bar → 2.5 bar.
        let s = settle_pilot(0.5, 12.0 * BAR, 0.5);
        assert!((s.current - 0.5).abs() < 1e-9);
        assert!((s.p_pil - 2.5 * BAR).abs() < 1e-3 * BAR, "{}", s.p_pil);
        assert!(s.dp_pil.abs() < 1.0);
        // p_ss(0 A) = 5 bar > p_L = 2 bar → limited to the line: 2 bar.
        let s = settle_pilot(0.0, 2.0 * BAR, 0.5);
        assert!((s.p_pil - 2.0 * BAR).abs() < 1e-3 * BAR, "{}", s.p_pil);
    }

    #[test]
    fn steady_characteristic_cracking_pressure_and_droop() {
        let r = RegulatorParams::default();
        // p_L ≈ 3.1 bar + 3.4·p_pil at the crack point (x_r = x_lap): 3.09 bar + 3.4 p_pil.
        for p_pil_bar in [0.0, 1.0, 2.5, 5.0] {
            let pc = cracking_pressure(&r, p_pil_bar * BAR) / BAR;
            let lin = 3.1 + 3.4 * p_pil_bar;
            assert!((pc - lin).abs() < 0.011, "{pc} vs {lin}");
        }
        // Gain and spring droop.
        assert!((r.a_pil / r.a_fb - 3.4).abs() < 1e-12);
        assert!((r.k_r / r.a_fb / BAR * 1e-3 - 0.3).abs() < 1e-12); // bar per mm
                                                                    // At low flow (idle) the solved characteristic has slope ≈ 3.4 and the identity holds.
        let p = LinePressureParams::default();
        let lo = solve_line_pressure(&p, &inputs(750.0, 1.0 * BAR, 0.0));
        let hi = solve_line_pressure(&p, &inputs(750.0, 4.0 * BAR, 0.0));
        let slope = (hi.p_line - lo.p_line) / (3.0 * BAR);
        assert!((slope - 3.4).abs() / 3.4 < 0.03, "slope {slope}");
        for s in [lo, hi] {
            assert_eq!(s.regime, RegulatorRegime::Regulating);
            // p_L − (3.0 bar + 0.3 bar/mm·x_r + 3.4·p_pil) = F_ff/A_fb (≥ 0, < 0.2 bar at idle)
            let ff_bar = s.flow_force / r.a_fb / BAR;
            assert!(ff_bar > 0.0 && ff_bar < 0.2, "{ff_bar}");
        }
    }

    #[test]
    fn check_7_line_pressure_at_half_amp_2000_rpm() {
        let p = LinePressureParams::default();
        let p_pil = pilot_pressure_setpoint(&p.pilot, 0.5);
        let s = solve_line_pressure(&p, &inputs(2000.0, p_pil, 0.0));
        assert!(s.converged);
        assert_eq!(s.regime, RegulatorRegime::Regulating);
        let pl_bar = s.p_line / BAR;
        assert!((11.5..=13.0).contains(&pl_bar), "p_L = {pl_bar} bar");
        let r = &p.regulator;
        let pl_force = (r.f_r0 + r.k_r * s.x_r + r.a_pil * p_pil + s.flow_force) / r.a_fb;
        assert!((pl_force - s.p_line).abs() / s.p_line < 5e-3);
        // Much tighter in fact: quasi-static equilibrium.
        assert!((pl_force - s.p_line).abs() / s.p_line < 1e-9);
        // Flow balance closes.
        let bal = s.q_pump - s.q_dump - s.q_leak;
        assert!(bal.abs() < 1e-9 * s.q_pump, "{bal}");
    }

    #[test]
    fn check_17_steady_at_4_bar_pilot() {
        let p = LinePressureParams::default();
        let s = solve_line_pressure(&p, &inputs(2000.0, 4.0 * BAR, 0.0));
        assert_eq!(s.regime, RegulatorRegime::Regulating);
        assert!(
            (s.p_line / BAR - 17.7).abs() / 17.7 < 0.01,
            "{}",
            s.p_line / BAR
        );
    }

    #[test]
    fn supply_limited_and_closed_spool_regimes() {
        let p = LinePressureParams::default();
        let q_geo = 16e-6 * rpm(750.0) / (2.0 * PI);
        // Consumers take almost all the pump flow: spool closed, leakage balance.
        let q_cons = q_geo - 1.0e-6;
        let s = solve_line_pressure(&p, &inputs(750.0, 2.5 * BAR, q_cons));
        assert_eq!(s.regime, RegulatorRegime::SpoolClosed);
        let p_bal = (q_geo - q_cons) / (3e-12 + 3e-12);
        assert!(
            (s.p_line - p_bal).abs() < 1e-6 * p_bal,
            "{} vs {p_bal}",
            s.p_line
        );
        assert_eq!(s.q_dump, 0.0);
        // Consumers above the pump capacity: p_min and a deficit.
        let s = solve_line_pressure(&p, &inputs(750.0, 2.5 * BAR, 2.0 * q_geo));
        assert_eq!(s.regime, RegulatorRegime::SupplyLimited);
        assert_eq!(s.p_line, p.regulator.p_min);
        assert_eq!(s.x_r, 0.0);
        assert!(s.flow_deficit > 0.9 * q_geo);
    }

    #[test]
    fn dump_edge_saturates_at_high_pump_flow() {
        // Spec inconsistency documented: the dump edge (w_r·(x_r,max − x_lap) = 16.2 mm²) passes
        // only ≈ 33 L/min at 10 bar, so with 96 L/min at 6000 rpm the spool sits on its stop.
        let p = LinePressureParams::default();
        let s = solve_line_pressure(&p, &inputs(6000.0, 2.5 * BAR, 0.0));
        assert_eq!(s.regime, RegulatorRegime::SpoolAtStop);
        assert!(s.p_line > 50.0 * BAR);
        let bal = s.q_pump - s.q_dump - s.q_leak;
        assert!(bal.abs() < 1e-9 * s.q_pump);
        let s = solve_line_pressure(&p, &inputs(2000.0, 0.0, 0.0));
        assert_eq!(s.regime, RegulatorRegime::SpoolAtStop);
    }

    /// The root by plain bisection of the flow residual on a bracket found independently of
    /// the solver (to the last representable bit).
    fn bisected_root(p: &LinePressureParams, u: &LinePressureInputs) -> f64 {
        let (mut a, mut b) = (p.regulator.p_min, 1e6);
        while line_flow_residual(p, u, b) < 0.0 {
            a = b;
            b *= 2.0;
        }
        loop {
            let m = 0.5 * (a + b);
            if m <= a || m >= b {
                return m;
            }
            if line_flow_residual(p, u, m) < 0.0 {
                a = m;
            } else {
                b = m;
            }
        }
    }

    #[test]
    fn newton_root_is_the_bisected_root_in_every_regime() {
        let p = LinePressureParams::default();
        let q_geo = |n: f64| p.pump.d_p * rpm(n) / (2.0 * PI);
        let mut regimes = Vec::new();
        for n in [600.0, 750.0, 2000.0, 4000.0, 6000.0] {
            for p_pil in [0.0, 1.0 * BAR, 2.5 * BAR, 4.0 * BAR, 4.8 * BAR] {
                for share in [0.0, 0.3, 0.9, 0.999_999] {
                    let u = inputs(n, p_pil, share * q_geo(n));
                    let s = solve_line_pressure(&p, &u);
                    assert!(s.converged, "{n} rpm, {p_pil} Pa, {share}");
                    let root = bisected_root(&p, &u);
                    // the root is known to the residual's rounding (flows of q_geo) over
                    // its slope: ill-conditioned where only the leakages set it
                    let (_, slope) = line_flow_residual_and_slope(&p, &u, root);
                    let conditioning = 8.0 * f64::EPSILON * q_geo(n) / slope;
                    assert!(
                        (s.p_line - root).abs() <= 1e-9 + 4e-15 * root + conditioning,
                        "{n} rpm, {p_pil} Pa, {share}: {} vs {root}",
                        s.p_line
                    );
                    regimes.push(s.regime);
                }
            }
        }
        for regime in [
            RegulatorRegime::Regulating,
            RegulatorRegime::SpoolClosed,
            RegulatorRegime::SpoolAtStop,
        ] {
            assert!(regimes.contains(&regime), "{regime:?} not exercised");
        }
    }

    #[test]
    fn residual_slope_is_the_central_difference() {
        let p = LinePressureParams::default();
        for (n, p_pil) in [(750.0, 1.0 * BAR), (2000.0, 2.5 * BAR), (6000.0, 2.5 * BAR)] {
            let u = inputs(n, p_pil, 0.0);
            let root = solve_line_pressure(&p, &u).p_line;
            for pl in [0.5 * root, 0.98 * root, root, 1.02 * root, 2.0 * root] {
                let (_, slope) = line_flow_residual_and_slope(&p, &u, pl);
                let h = 1e-4 * pl;
                let fd = (line_flow_residual(&p, &u, pl + h) - line_flow_residual(&p, &u, pl - h))
                    / (2.0 * h);
                assert!(
                    (slope - fd).abs() <= 1e-5 * fd.abs() + 1e-20,
                    "{n} rpm at {pl} Pa: {slope} vs {fd}"
                );
            }
        }
    }

    #[test]
    fn robust_for_extreme_finite_inputs() {
        let p = LinePressureParams::default();
        for w in [-1e3, 0.0, 1e-9, 50.0, 1e4, 1e7] {
            for p_pil in [-1e6, 0.0, 5e5, 1e8] {
                for q in [-1e-2, 0.0, 1e-4, 1.0] {
                    for rho in [1e-3, 820.0, 1e5] {
                        let s = solve_line_pressure(
                            &p,
                            &LinePressureInputs {
                                w_e: w,
                                p_pil,
                                consumer_flow: q,
                                rho,
                            },
                        );
                        assert!(s.p_line.is_finite() && s.x_r.is_finite());
                        assert!(s.q_dump.is_finite() && s.pump_torque.is_finite());
                        assert!(s.p_line >= p.regulator.p_min);
                        assert!((0.0..=p.regulator.x_r_max).contains(&s.x_r));
                    }
                }
            }
        }
        assert!(p.validate().is_ok());
    }
}

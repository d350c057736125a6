//! Physical hydraulic actuation — plant-model §6.0–§6.3 (`hyd_level = 1`, `syn_level = 1`):
//! the valve-body circuit from the pump to the clutch chambers and the gear-actuator
//! chambers, built from the element laws of [`super::hydraulic_laws`] (H1–H7).
//!
//! Circuit and symbols (SI, hydraulic pressures gauge):
//! * **Line node** (H1): `V_L/β·ṗ_L = Q_p − Q_dump − Σ Q_in,c − Q_act − Q_92 − Q_pil − K_lL·p_L − Q_tst`,
//!   pump `Q_p`, `T_pump` of [`super::line_pressure`]; cavitation floor `p ≥ p_min` on every node.
//! * **Regulator** (main-pressure spool): `m_r·ẍ_r = p_L·A_fb − F_r0 − k_r·x_r − A_pil·p_pil − F_ff − b_r·ẋ_r + F_stop`,
//!   stops `0 ≤ x_r ≤ x_r,max`, dump edge `Q_dump = (H2)(w_r·max(0, x_r − x_lap))`.
//! * **N217**: behavioural pilot of [`super::line_pressure`], or the physical direct-acting
//!   pressure-reducing valve `m·ẍ = F_s0 − F_m(i) − A_fb·p_pil − k·x − b·ẋ ∓ F_ff + F_stop`
//!   on a pilot volume `V_pil` with a bleed orifice to the sump (the damping the spec asks
//!   for; checked with (H8) in the tests), consumer `A_pil·ẋ_r`.
//! * **N215/N216** (direct-acting proportional pressure-reducing valves, rising characteristic):
//!   current lag (H6), `m_s·ẍ_s = F_m(i) − F_s0 − k_s·x_s − A_fb·p_c − b_s·ẋ_s − F_ff,sup + F_ff,ex + F_stop`,
//!   supply edge `p_sup → p_c` for `x_s > x_lap`, exhaust edge `p_c → sump` for `x_s < −x_lap`,
//!   clutch node `ṗ_c = β/(V_c0 + A_p·x_p)·(Q_in − Q_ex − A_p·ẋ_p − K_lc·p_c)` with the piston
//!   rate of the clutch model (§4.6). `p_sup = p_L` behind an open sub-gearbox safety valve,
//!   the sump (vented) behind a closed one.
//! * **N88–N92** on/off valves (H7): `τ_y·ẏ = u(t − t_d) − y` (the dead time is applied by
//!   the caller, which latches the delayed commands), supply area `A_s·y`, exhaust `A_e·(1 − y)`.
//! * **Multiplexer**: pilot `ṗ_92 = β/V_92·(Q_92,in − Q_92,ex − A_m·ẋ_m)`,
//!   `m_m·ẍ_m = p_92·A_m − F_m0 − k_m·x_m − b_m·ẋ_m + F_stop`, `0 ≤ x_m ≤ x_m,max`, routing weight
//!   `ξ = clamp((x_m − x_m1)/(x_m2 − x_m1), 0, 1)`: a valve reaches its position-A chamber
//!   through `A_mux·(1 − ξ)` and its position-B chamber through `A_mux·ξ`, in series with the
//!   valve's own opening (H3); the chamber that is not selected vents through the
//!   complementary area.
//! * **Gear actuators** (double acting, chamber A pushes toward the fork's + gear):
//!   `ṗ_A = β/(V_A0 + A_g(x_f + x_stop))·(Q_A − A_g·ẋ_f − K_lp(p_A − p_B))`,
//!   `ṗ_B = β/(V_B0 + A_g(x_stop − x_f))·(Q_B + A_g·ẋ_f + K_lp(p_A − p_B))`, actuator force
//!   `A_g·(p_A − p_B)` on the fork of [`super::fork`].
//!
//! End stops of the spools (H5) use the penalty alternative of the spec
//! (`k_stop = 1e6 N/m`, `c_stop = 200 N·s/m`, pushing only), which the spec allows with
//! implicit integration: the full hydraulics needs the Rosenbrock solver. The dead time of
//! the on/off valves is handled in [`super::mod`] (`do_step` splits the interval at the
//! delayed switching times).
//!
//! All functions are pure and allocation-free.

use super::deps::Deps;
use super::hydraulic_laws::{
    exhaust_edge_area, flow_force_coefficient, orifice_flow, series_area, solenoid_current_rate,
    supply_edge_area, C_D_FIXED_ORIFICE, C_V_JET, DP_TRANSITION, JET_ANGLE, P_MIN_CAVITATION,
};
use super::line_pressure::{self, LinePressureParams, PilotState};
use super::plant_support::{clamp, require_non_negative, require_positive, ParamError};

/// Penalty end-stop stiffness and damping (H5 alternative) [N/m], [N·s/m].
pub const K_STOP: f64 = 1.0e6;
pub const C_STOP: f64 = 200.0;

/// Force of the penalty end stops `[lo, hi]` on a spool at `x` moving at `v` [N]: pushes back
/// only (never pulls), zero between the stops.
#[must_use]
pub fn stop_force(x: f64, v: f64, lo: f64, hi: f64) -> f64 {
    if x < lo {
        (K_STOP * (lo - x) - C_STOP * v).max(0.0)
    } else if x > hi {
        -(K_STOP * (x - hi) + C_STOP * v).max(0.0)
    } else {
        0.0
    }
}

/// Rate of a hydraulic node `β/V·ΣQ`, held at the cavitation floor (no further fall below
/// `p_min`).
#[must_use]
pub fn node_rate(beta: f64, volume: f64, net_flow: f64, p: f64, p_min: f64) -> f64 {
    let r = beta / volume.max(1e-12) * net_flow;
    if p <= p_min && r < 0.0 {
        0.0
    } else {
        r
    }
}

/// (H8) Stability margin of a single-stage pressure-regulating spool: the ratio
/// `(b·C_h + m·K_c)(k·C_h + b·K_c) / (m·C_h·(k·K_c + A_fb·K_q))`; the loop is stable iff > 1.
#[must_use]
pub fn h8_margin(m: f64, b: f64, k: f64, c_h: f64, k_q: f64, k_c: f64, a_fb: f64) -> f64 {
    let lhs = (b * c_h + m * k_c) * (k * c_h + b * k_c);
    let rhs = m * c_h * (k * k_c + a_fb * k_q);
    if rhs > 0.0 {
        lhs / rhs
    } else {
        f64::INFINITY
    }
}

/// Common fluid-circuit constants (§6.0).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CircuitParams {
    /// Effective bulk modulus β_eff [Pa].
    pub beta: f64,
    /// Discharge coefficient of spool edges and valve seats C_d [-].
    pub c_d: f64,
    /// Laminar–turbulent transition Δp_tr [Pa].
    pub dp_tr: f64,
    /// Cavitation floor p_min [Pa gauge].
    pub p_min: f64,
    /// Flow-force compensation k_ffc [-].
    pub k_ffc: f64,
}

impl Default for CircuitParams {
    fn default() -> Self {
        Self {
            beta: 8.0e8,
            c_d: 0.70,
            dp_tr: DP_TRANSITION,
            p_min: P_MIN_CAVITATION,
            k_ffc: 0.5,
        }
    }
}

impl CircuitParams {
    /// Flow-force factor `k_ffc·2·C_d·C_v·cos θ_j·w` [m] of an edge of area gradient `w`.
    #[must_use]
    pub fn flow_force_factor(&self, w: f64) -> f64 {
        self.k_ffc * flow_force_coefficient(self.c_d, C_V_JET, JET_ANGLE, w)
    }
}

/// Main-pressure regulator spool dynamics (the areas, spring and edge of
/// [`line_pressure::RegulatorParams`]) and the line volume.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LineDynamicsParams {
    /// Spool mass m_r [kg] and damping b_r [N·s/m].
    pub m_r: f64,
    pub b_r: f64,
    /// Line volume V_L [m³].
    pub v_l: f64,
}

impl Default for LineDynamicsParams {
    fn default() -> Self {
        Self {
            m_r: 0.020,
            // spec §6.1: 120 N·s/m; with the widened dump edge that violates (H8), and 250
            // still leaves the 220 Hz loop mode at ζ ≈ 0.01 at idle with a consumer
            b_r: 1000.0,
            v_l: 2.0e-4,
        }
    }
}

/// Physical N217 (direct-acting pressure-reducing pilot valve), own estimates [E].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct N217PhysicalParams {
    pub m: f64,
    pub b: f64,
    pub k: f64,
    /// Spring preload F_s0 [N] (opens the supply edge: 0 A gives the largest pilot pressure).
    pub f_s0: f64,
    /// Feedback area A_fb [m²], solenoid force gain K_F [N/A] and offset i_0 [A].
    pub a_fb: f64,
    pub k_f: f64,
    pub i_0: f64,
    /// Metering-edge gradient w [m], lap x_lap [m], stroke ±x_max [m].
    pub w: f64,
    pub x_lap: f64,
    pub x_max: f64,
    /// Pilot volume V_pil [m³] and bleed-orifice area to the sump [m²].
    pub v_pil: f64,
    pub a_bleed: f64,
}

impl Default for N217PhysicalParams {
    fn default() -> Self {
        Self {
            m: 0.005,
            b: 20.0,
            k: 500.0,
            f_s0: 2.0,
            a_fb: 4.0e-6,
            k_f: 2.5,
            i_0: 0.10,
            w: 2.0e-3,
            x_lap: 10e-6,
            x_max: 0.5e-3,
            v_pil: 5.0e-6,
            a_bleed: 0.3e-6,
        }
    }
}

/// N215 / N216 clutch pressure control valves (§6.2 table).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClutchValveFullParams {
    pub m_s: f64,
    pub b_s: f64,
    pub k_s: f64,
    pub f_s0: f64,
    pub a_fb: f64,
    pub w: f64,
    pub x_lap: f64,
    pub x_max: f64,
    /// Solenoid force gain K_F [N/A], offset i_0 [A], largest current i_max [A], lag τ_i [s].
    pub k_f: f64,
    pub i_0: f64,
    pub i_max: f64,
    pub tau_i: f64,
    /// Clutch-circuit leakage K_lc [m³/(s·Pa)].
    pub k_lc: f64,
}

impl Default for ClutchValveFullParams {
    fn default() -> Self {
        Self {
            // spec §6.2: 0.010 kg, 15 N·s/m; against the film-damped pack of §4.6 that pair
            // hunts at the hold point (0.1 bar), see the issue notes
            m_s: 0.002,
            b_s: 30.0,
            k_s: 1000.0,
            f_s0: 0.5,
            a_fb: 8.0e-6,
            w: 5e-3,
            x_lap: 10e-6,
            x_max: 0.6e-3,
            k_f: 10.0,
            i_0: 0.10,
            i_max: 1.2,
            tau_i: 5e-3,
            k_lc: 2e-12,
        }
    }
}

/// On/off solenoid valves N88–N92 (H7) and the multiplexer (§6.3 table).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SynHydParams {
    /// Supply / exhaust area of N88–N91 and of N92 [m²].
    pub a_s: f64,
    pub a_e: f64,
    pub a_s92: f64,
    pub a_e92: f64,
    /// Dead time t_d [s] (applied by the caller) and opening lag τ_y [s].
    pub t_d: f64,
    pub tau_y: f64,
    /// Multiplexer spool.
    pub m_m: f64,
    pub b_m: f64,
    pub k_m: f64,
    pub f_m0: f64,
    pub a_m: f64,
    pub x_m_max: f64,
    pub x_m1: f64,
    pub x_m2: f64,
    pub a_mux: f64,
    pub v_92: f64,
    /// Gear actuators: piston area per side A_g [m²], dead volumes [m³], leakage A↔B.
    pub a_g: f64,
    pub v_a0: f64,
    pub v_b0: f64,
    pub k_lp: f64,
}

impl Default for SynHydParams {
    fn default() -> Self {
        Self {
            a_s: 1.5e-6,
            a_e: 1.5e-6,
            a_s92: 0.8e-6,
            a_e92: 0.8e-6,
            t_d: 3e-3,
            tau_y: 4e-3,
            m_m: 0.010,
            b_m: 10.0,
            k_m: 5000.0,
            f_m0: 25.0,
            a_m: 1.0e-4,
            x_m_max: 4e-3,
            x_m1: 1.5e-3,
            x_m2: 2.5e-3,
            a_mux: 3.0e-6,
            v_92: 1.0e-6,
            a_g: 3.0e-4,
            v_a0: 4e-6,
            v_b0: 4e-6,
            k_lp: 1e-13,
        }
    }
}

/// Everything the physical circuit needs.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct HydraulicsParams {
    pub circuit: CircuitParams,
    pub line_dyn: LineDynamicsParams,
    /// Physical N217 instead of the behavioural pilot (`n217_model = 1`).
    pub n217_physical: bool,
    pub n217: N217PhysicalParams,
    pub valve: ClutchValveFullParams,
    pub syn: SynHydParams,
}

impl HydraulicsParams {
    /// Parameter checks.
    pub fn validate(&self) -> Result<(), ParamError> {
        let c = &self.circuit;
        require_positive("beta_eff", c.beta)?;
        require_positive("C_d", c.c_d)?;
        require_positive("dp_tr", c.dp_tr)?;
        let l = &self.line_dyn;
        require_positive("m_r", l.m_r)?;
        require_non_negative("b_r", l.b_r)?;
        require_positive("V_L", l.v_l)?;
        let n = &self.n217;
        require_positive("m_N217", n.m)?;
        require_non_negative("b_N217", n.b)?;
        require_positive("A_fb_N217", n.a_fb)?;
        require_positive("x_max_N217", n.x_max)?;
        require_positive("V_pil", n.v_pil)?;
        let v = &self.valve;
        require_positive("m_s", v.m_s)?;
        require_non_negative("b_s", v.b_s)?;
        require_positive("A_fb", v.a_fb)?;
        require_positive("x_s_max", v.x_max)?;
        require_positive("tau_i", v.tau_i)?;
        let s = &self.syn;
        require_positive("tau_y", s.tau_y)?;
        require_non_negative("t_d", s.t_d)?;
        require_positive("m_m", s.m_m)?;
        require_positive("A_m", s.a_m)?;
        require_positive("V_92", s.v_92)?;
        require_positive("V_A0", s.v_a0)?;
        require_positive("V_B0", s.v_b0)?;
        if !(s.x_m1 < s.x_m2 && s.x_m2 <= s.x_m_max) {
            return Err(ParamError {
                parameter: "x_m1",
                requirement: "must satisfy x_m1 < x_m2 <= x_m_max",
            });
        }
        Ok(())
    }
}

/// States of the line-pressure system (line node, regulator spool, N217 pilot).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LineState {
    pub p_l: f64,
    pub x_r: f64,
    pub v_r: f64,
    /// N217 current (after its driver lag) and pilot pressure.
    pub i_217: f64,
    pub p_pil: f64,
    /// Behavioural pilot: ṗ_pil. Physical pilot: unused.
    pub dp_pil: f64,
    /// Physical pilot spool position and velocity.
    pub x_217: f64,
    pub v_217: f64,
}

/// Derivatives of [`LineState`] (same fields).
pub type LineRates = LineState;

/// Line-system results.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LineOutputs {
    pub q_pump: f64,
    pub t_pump: f64,
    pub q_dump: f64,
    pub q_leak: f64,
    /// Flow drawn by the physical N217 from the line [m³/s].
    pub q_pilot: f64,
}

/// One clutch valve and its chamber.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ClutchValveState {
    pub i: f64,
    pub x_s: f64,
    pub v_s: f64,
    pub p_c: f64,
}

/// Inputs of one clutch valve and chamber.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ClutchValveInputs {
    pub i_cmd: f64,
    /// Supply pressure (p_L, or 0 behind a closed safety valve) [Pa].
    pub p_supply: f64,
    pub rho: f64,
    /// Piston area, travel and rate, chamber dead volume.
    pub a_p: f64,
    pub x_p: f64,
    pub dx_p: f64,
    pub v_c0: f64,
}

/// Derivatives and flows of one clutch valve.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ClutchValveRates {
    pub d: ClutchValveState,
    /// Supply flow from the line (signed) and exhaust flow to the sump [m³/s].
    pub q_in: f64,
    pub q_ex: f64,
    pub q_leak: f64,
}

/// Flows and flow force of a three-way pressure-reducing spool (the N215/N216 clutch valves,
/// the physical N217): supply edge `p_supply → p_out` open for `x > x_lap`, exhaust edge
/// `p_out → sump` open for `x < −x_lap` (H3, H2), each edge's flow force (H4) tending to
/// close it.
#[derive(Debug, Clone, Copy, PartialEq)]
struct ReducingEdges {
    q_in: f64,
    q_ex: f64,
    /// Net flow force on the spool, positive toward the supply side [N].
    f_ff: f64,
}

fn reducing_edges(
    cp: &CircuitParams,
    w: f64,
    x_lap: f64,
    x: f64,
    p_supply: f64,
    p_out: f64,
    rho: f64,
) -> ReducingEdges {
    let dp_sup = p_supply - p_out;
    let q_in = orifice_flow(cp.c_d, supply_edge_area(w, x, x_lap), dp_sup, rho, cp.dp_tr);
    let q_ex = orifice_flow(cp.c_d, exhaust_edge_area(w, x, x_lap), p_out, rho, cp.dp_tr);
    let fff = cp.flow_force_factor(w);
    let f_ff_sup = fff * (x - x_lap).max(0.0) * dp_sup.abs();
    let f_ff_ex = fff * (-x - x_lap).max(0.0) * p_out.abs();
    ReducingEdges {
        q_in,
        q_ex,
        f_ff: f_ff_ex - f_ff_sup,
    }
}

/// Clutch valve N215/N216 with its clutch chamber.
#[must_use]
pub fn clutch_valve_rates(
    cp: &CircuitParams,
    vp: &ClutchValveFullParams,
    s: &ClutchValveState,
    u: &ClutchValveInputs,
) -> ClutchValveRates {
    let ReducingEdges { q_in, q_ex, f_ff } =
        reducing_edges(cp, vp.w, vp.x_lap, s.x_s, u.p_supply, s.p_c, u.rho);
    let q_leak = vp.k_lc * s.p_c;
    let f_m = vp.k_f * (s.i - vp.i_0).max(0.0);
    let f_net = f_m - vp.f_s0 - vp.k_s * s.x_s - vp.a_fb * s.p_c - vp.b_s * s.v_s
        + f_ff
        + stop_force(s.x_s, s.v_s, -vp.x_max, vp.x_max);
    let volume = u.v_c0 + u.a_p * u.x_p.max(0.0);
    let net = q_in - q_ex - u.a_p * u.dx_p - q_leak;
    ClutchValveRates {
        d: ClutchValveState {
            i: solenoid_current_rate(vp.tau_i, vp.i_max, u.i_cmd, s.i),
            x_s: s.v_s,
            v_s: f_net / vp.m_s,
            p_c: node_rate(cp.beta, volume, net, s.p_c, cp.p_min),
        },
        q_in,
        q_ex,
        q_leak,
    }
}

/// Static pressure of a clutch valve at current `i` with the spool centred (x_s = 0):
/// `(K_F(i − i_0) − F_s0)/A_fb`, ≥ 0 (the characteristic of §6.2 [D]).
#[must_use]
pub fn clutch_valve_static_pressure(vp: &ClutchValveFullParams, i: f64) -> f64 {
    ((vp.k_f * (i - vp.i_0).max(0.0) - vp.f_s0) / vp.a_fb).max(0.0)
}

/// Inputs of the line-pressure system.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LineInputs {
    pub w_e: f64,
    pub rho: f64,
    pub i_217_cmd: f64,
    /// Every other draw on the line node (clutch-valve supplies, actuators, N92, test
    /// consumer) [m³/s].
    pub q_consumers: f64,
}

/// Line node, regulator spool and N217 pilot.
#[must_use]
pub fn line_rates(
    hp: &HydraulicsParams,
    lp: &LinePressureParams,
    s: &LineState,
    u: &LineInputs,
) -> (LineRates, LineOutputs) {
    let cp = &hp.circuit;
    let reg = &lp.regulator;
    let q_pump = line_pressure::pump_flow(&lp.pump, u.w_e, s.p_l);
    let t_pump = line_pressure::pump_torque(&lp.pump, u.w_e, s.p_l);
    let q_dump = line_pressure::dump_flow(reg, s.x_r, s.p_l, u.rho);
    let q_leak = reg.k_leak_line * s.p_l;
    let f_r = line_pressure::regulator_net_force(reg, s.x_r, s.p_l, s.p_pil)
        - hp.line_dyn.b_r * s.v_r
        + stop_force(s.x_r, s.v_r, 0.0, reg.x_r_max);
    let mut d = LineRates {
        x_r: s.v_r,
        v_r: f_r / hp.line_dyn.m_r,
        ..LineRates::default()
    };
    let mut q_pilot = 0.0;
    if hp.n217_physical {
        let n = &hp.n217;
        let ReducingEdges {
            q_in: q_s,
            q_ex: q_e,
            f_ff,
        } = reducing_edges(cp, n.w, n.x_lap, s.x_217, s.p_l, s.p_pil, u.rho);
        let q_b = orifice_flow(C_D_FIXED_ORIFICE, n.a_bleed, s.p_pil, u.rho, cp.dp_tr);
        let f_m = n.k_f * (s.i_217 - n.i_0).max(0.0);
        let f = n.f_s0 - f_m - n.a_fb * s.p_pil - n.k * s.x_217 - n.b * s.v_217
            + f_ff
            + stop_force(s.x_217, s.v_217, -n.x_max, n.x_max);
        d.i_217 = solenoid_current_rate(lp.pilot.tau_i, lp.pilot.i_max, u.i_217_cmd, s.i_217);
        d.x_217 = s.v_217;
        d.v_217 = f / n.m;
        let net = q_s - q_e - q_b - reg.a_pil * s.v_r;
        d.p_pil = node_rate(cp.beta, n.v_pil, net, s.p_pil, cp.p_min);
        q_pilot = q_s;
    } else {
        let pd = line_pressure::pilot_derivatives(
            &lp.pilot,
            &PilotState {
                current: s.i_217,
                p_pil: s.p_pil,
                dp_pil: s.dp_pil,
            },
            u.i_217_cmd,
            s.p_l,
        );
        d.i_217 = pd.d_current;
        d.p_pil = pd.d_p_pil;
        d.dp_pil = pd.dd_p_pil;
    }
    let net = q_pump - q_dump - q_leak - q_pilot - u.q_consumers;
    d.p_l = node_rate(cp.beta, hp.line_dyn.v_l, net, s.p_l, cp.p_min);
    (
        d,
        LineOutputs {
            q_pump,
            t_pump,
            q_dump,
            q_leak,
            q_pilot,
        },
    )
}

/// Static pilot pressure of the physical N217 at current `i` (spool at its null, x = 0):
/// `(F_s0 − K_F·max(0, i − i_0))/A_fb`, ≥ 0.
#[must_use]
pub fn n217_static_pressure(n: &N217PhysicalParams, i: f64) -> f64 {
    ((n.f_s0 - n.k_f * (i - n.i_0).max(0.0)) / n.a_fb).max(0.0)
}

/// Gear-actuation states: N92 pilot and multiplexer spool, valve openings, chambers.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SynHydState {
    pub p_92: f64,
    pub x_m: f64,
    pub v_m: f64,
    /// Openings of N88, N89, N90, N91, N92.
    pub y: [f64; 5],
    /// Chamber pressures per fork (Fork::index order).
    pub p_a: [f64; 4],
    pub p_b: [f64; 4],
}

/// Derivatives of [`SynHydState`] (same fields).
pub type SynHydRates = SynHydState;

/// Inputs of the gear actuation.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SynHydInputs {
    pub p_l: f64,
    pub rho: f64,
    /// Delayed commands u(t − t_d) of N88, N89, N90, N91, N92.
    pub u: [bool; 5],
    /// Supply open per fork (its sub-gearbox safety valve).
    pub supply_open: [bool; 4],
    /// Fork positions and velocities, end stop ±x_stop.
    pub x_f: [f64; 4],
    pub v_f: [f64; 4],
    pub x_stop: f64,
}

/// Outputs of the gear actuation.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SynHydOutputs {
    pub xi: f64,
    /// Actuator force A_g(p_A − p_B) per fork [N].
    pub force: [f64; 4],
    /// Flow drawn from the line by N88–N91 and by N92 [m³/s].
    pub q_act: f64,
    pub q_92: f64,
}

/// Routing: `chamber[valve][mux position]` = (fork index, side +1 for chamber A / −1 for B).
pub type Routing = [[(usize, i8); 2]; 4];

/// N92 pilot and multiplexer, N88–N91, the eight actuator chambers.
#[must_use]
pub fn syn_rates(
    cp: &CircuitParams,
    sp: &SynHydParams,
    routing: &Routing,
    s: &SynHydState,
    u: &SynHydInputs,
) -> (SynHydRates, SynHydOutputs) {
    let mut d = SynHydRates::default();
    let cd = cp.c_d;
    let tr = cp.dp_tr;
    for k in 0..5 {
        let target = if u.u[k] { 1.0 } else { 0.0 };
        d.y[k] = (target - s.y[k]) / sp.tau_y;
    }
    // N92 and the multiplexer
    let y92 = clamp(s.y[4], 0.0, 1.0);
    let q92_in = orifice_flow(cd, sp.a_s92 * y92, u.p_l - s.p_92, u.rho, tr);
    let q92_ex = orifice_flow(cd, sp.a_e92 * (1.0 - y92), s.p_92, u.rho, tr);
    d.p_92 = node_rate(
        cp.beta,
        sp.v_92,
        q92_in - q92_ex - sp.a_m * s.v_m,
        s.p_92,
        cp.p_min,
    );
    let f_m = s.p_92 * sp.a_m - sp.f_m0 - sp.k_m * s.x_m - sp.b_m * s.v_m
        + stop_force(s.x_m, s.v_m, 0.0, sp.x_m_max);
    d.x_m = s.v_m;
    d.v_m = f_m / sp.m_m;
    let xi = clamp((s.x_m - sp.x_m1) / (sp.x_m2 - sp.x_m1), 0.0, 1.0);
    // chamber flows
    let mut q_a = [0.0; 4];
    let mut q_b = [0.0; 4];
    let mut served_a = [false; 4];
    let mut served_b = [false; 4];
    let mut q_act = 0.0;
    for (v, row) in routing.iter().enumerate() {
        let y = clamp(s.y[v], 0.0, 1.0);
        for (pos, &(fork, side)) in row.iter().enumerate() {
            let w_sel = if pos == 0 { 1.0 - xi } else { xi };
            let a_path = sp.a_mux * w_sel;
            let a_vent = sp.a_mux * (1.0 - w_sel);
            let p_ch = if side > 0 { s.p_a[fork] } else { s.p_b[fork] };
            let p_sup = if u.supply_open[fork] { u.p_l } else { 0.0 };
            let q_s = orifice_flow(cd, series_area(sp.a_s * y, a_path), p_sup - p_ch, u.rho, tr);
            let q_e = orifice_flow(cd, series_area(sp.a_e * (1.0 - y), a_path), p_ch, u.rho, tr);
            let q_v = orifice_flow(cd, a_vent, p_ch, u.rho, tr);
            if u.supply_open[fork] {
                q_act += q_s;
            }
            let q = q_s - q_e - q_v;
            if side > 0 {
                q_a[fork] += q;
                served_a[fork] = true;
            } else {
                q_b[fork] += q;
                served_b[fork] = true;
            }
        }
    }
    let mut force = [0.0; 4];
    for f in 0..4 {
        // a chamber no valve reaches is open to the sump
        if !served_a[f] {
            q_a[f] -= orifice_flow(cd, sp.a_mux, s.p_a[f], u.rho, tr);
        }
        if !served_b[f] {
            q_b[f] -= orifice_flow(cd, sp.a_mux, s.p_b[f], u.rho, tr);
        }
        let x = clamp(u.x_f[f], -u.x_stop, u.x_stop);
        let leak = sp.k_lp * (s.p_a[f] - s.p_b[f]);
        let v_a = sp.v_a0 + sp.a_g * (x + u.x_stop);
        let v_b = sp.v_b0 + sp.a_g * (u.x_stop - x);
        d.p_a[f] = node_rate(
            cp.beta,
            v_a,
            q_a[f] - sp.a_g * u.v_f[f] - leak,
            s.p_a[f],
            cp.p_min,
        );
        d.p_b[f] = node_rate(
            cp.beta,
            v_b,
            q_b[f] + sp.a_g * u.v_f[f] + leak,
            s.p_b[f],
            cp.p_min,
        );
        force[f] = sp.a_g * (s.p_a[f] - s.p_b[f]);
    }
    (
        d,
        SynHydOutputs {
            xi,
            force,
            q_act,
            q_92: q92_in,
        },
    )
}

// ---- structural dependencies (see `crate::plant::deps`; keep in step with the rates) ----

/// The states [`clutch_valve_rates`] reads: the rates of (i, x_s, v_s, p_c) and the supply
/// flow q_in, given those of the valve states (i, x_s, v_s, p_c), the supply pressure, the
/// oil density, x_p and ẋ_p.
#[must_use]
pub fn clutch_valve_deps(
    s: [Deps; 4],
    p_supply: Deps,
    rho: Deps,
    x_p: Deps,
    dx_p: Deps,
) -> ([Deps; 4], Deps) {
    let [i, x_s, v_s, p_c] = s;
    let edges = x_s | p_supply | p_c | rho;
    let f_net = i | x_s | p_c | v_s | edges;
    ([i, v_s, f_net, x_p | edges | dx_p | p_c], edges)
}

/// The states [`line_rates`] reads.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LineDeps {
    /// Rates of (p_L, x_r, v_r, i_217, p_pil, ṗ_pil, x_217, v_217).
    pub rates: [Deps; 8],
    /// Pump flow and torque (ω_e, p_L).
    pub pump: Deps,
    pub q_dump: Deps,
    pub q_leak: Deps,
    pub q_pilot: Deps,
}

/// [`LineDeps`] of [`line_rates`] given those of the [`LineState`] fields (in their order),
/// of ω_e, the oil density and the consumers' flow.
#[must_use]
pub fn line_deps(
    hp: &HydraulicsParams,
    s: [Deps; 8],
    w_e: Deps,
    rho: Deps,
    q_consumers: Deps,
) -> LineDeps {
    let [p_l, x_r, v_r, i_217, p_pil, dp_pil, x_217, v_217] = s;
    let pump = w_e | p_l;
    let q_dump = x_r | p_l | rho;
    let f_r = x_r | p_l | p_pil | v_r;
    let mut d = [Deps::NONE; 8];
    d[1] = v_r;
    d[2] = f_r;
    let mut q_pilot = Deps::NONE;
    if hp.n217_physical {
        let edges = x_217 | p_l | p_pil | rho;
        d[3] = i_217;
        d[6] = v_217;
        d[7] = i_217 | p_pil | x_217 | v_217 | edges;
        d[4] = edges | p_pil | rho | v_r;
        q_pilot = edges;
    } else {
        d[3] = i_217;
        d[4] = dp_pil;
        d[5] = i_217 | p_l | p_pil | dp_pil;
    }
    d[0] = pump | q_dump | p_l | q_pilot | q_consumers;
    LineDeps {
        rates: d,
        pump,
        q_dump,
        q_leak: p_l,
        q_pilot,
    }
}

/// The states [`syn_rates`] reads.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SynHydDeps {
    /// Those of the rates (the [`SynHydState`] fields).
    pub rates: SynHydDepsState,
    /// q_act + q_92 (the draw on the line node).
    pub q_line: Deps,
}

/// [`SynHydDeps`] of [`syn_rates`]: `s` the dependencies of the [`SynHydState`] fields,
/// `p_l`, `rho`, the fork positions and velocities those of the inputs.
#[must_use]
pub fn syn_deps(
    routing: &Routing,
    s: &SynHydDepsState,
    p_l: Deps,
    rho: Deps,
    supply_open: [bool; 4],
    x_f: [Deps; 4],
    v_f: [Deps; 4],
) -> SynHydDeps {
    let q_92 = s.y[4] | p_l | s.p_92 | rho;
    let mut d = SynHydDepsState {
        p_92: q_92 | s.v_m,
        x_m: s.v_m,
        v_m: s.p_92 | s.x_m | s.v_m,
        y: s.y,
        ..SynHydDepsState::default()
    };
    // each routed chamber: its valve's opening, the multiplexer (ξ(x_m)), the supply, itself
    let mut q_a = [Deps::NONE; 4];
    let mut q_b = [Deps::NONE; 4];
    let mut q_act = Deps::NONE;
    for (v, row) in routing.iter().enumerate() {
        for &(fork, side) in row {
            let p_ch = if side > 0 { s.p_a[fork] } else { s.p_b[fork] };
            let q = s.y[v] | s.x_m | p_l.when(supply_open[fork]) | p_ch | rho;
            if supply_open[fork] {
                q_act |= q;
            }
            if side > 0 {
                q_a[fork] |= q;
            } else {
                q_b[fork] |= q;
            }
        }
    }
    for f in 0..4 {
        // the sump vent of an unserved chamber, the leak, the volume (x_f) and its rate (v_f)
        let common = s.p_a[f] | s.p_b[f] | rho | x_f[f] | v_f[f];
        d.p_a[f] = q_a[f] | common;
        d.p_b[f] = q_b[f] | common;
    }
    SynHydDeps {
        rates: d,
        q_line: q_act | q_92,
    }
}

/// The dependencies of the [`SynHydState`] fields.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SynHydDepsState {
    pub p_92: Deps,
    pub x_m: Deps,
    pub v_m: Deps,
    pub y: [Deps; 5],
    pub p_a: [Deps; 4],
    pub p_b: [Deps; 4],
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::plant_support::test_util::{rel, rk4};

    const RHO: f64 = 850.0;

    fn integrate<const N: usize>(
        x: &mut [f64; N],
        h: f64,
        steps: usize,
        f: impl Fn(&[f64; N]) -> [f64; N],
    ) {
        for _ in 0..steps {
            *x = rk4(&f, x, h);
        }
    }

    #[test]
    fn stops_push_back_only() {
        assert_eq!(stop_force(0.5, 10.0, 0.0, 1.0), 0.0);
        assert!((stop_force(-1e-6, 0.0, 0.0, 1.0) - 1.0).abs() < 1e-12);
        assert!((stop_force(1.0 + 2e-6, 0.0, 0.0, 1.0) + 2.0).abs() < 1e-9);
        // leaving the stop fast: no pull
        assert_eq!(stop_force(-1e-6, 1.0, 0.0, 1.0), 0.0);
    }

    #[test]
    fn h8_numbers_of_the_spec() {
        // §10 #16: clutch valve at the 3.7 bar hold point, LHS/RHS ≈ 1.6; b_s = 6 below 1
        let c_h = 3e-5 / 8e8 + 0.006f64.powi(2) / 6e7;
        let m = h8_margin(0.010, 15.0, 2350.0, c_h, 0.18, 2e-12, 8e-6);
        assert!((1.4..1.8).contains(&m), "{m}");
        assert!(h8_margin(0.010, 6.0, 2350.0, c_h, 0.18, 2e-12, 8e-6) < 1.0);
        // §10 #17 with the spec's 6 mm edge: ≈ 4
        let m = h8_margin(0.020, 120.0, 3000.0, 2e-4 / 8e8, 0.27, 1.4e-10, 1e-4);
        assert!((3.5..4.8).contains(&m), "{m}");
    }

    #[test]
    fn regulator_default_satisfies_h8_with_the_wide_dump_edge() {
        // hyd_w_r = 35.5 mm (the 6 mm of the table saturates above ≈ 2400 rpm): the flow
        // gain is six times larger, so b_r = 120 N·s/m is no longer enough; the default is.
        let lp = line_pressure::LinePressureParams::default();
        let w_r = 0.0355;
        let dp = 17.7e5;
        let k_q = 0.7 * w_r * (2.0 * dp / RHO).sqrt();
        let c_h = 2e-4 / 8e8;
        // K_c from the dump flow at 2000 rpm (≈ pump flow): Q/(2Δp)
        let q = lp.pump.d_p * 2000.0 / 60.0;
        let k_c = q / (2.0 * dp);
        let k_eff = 3000.0 + 0.5 * flow_force_coefficient(0.7, C_V_JET, JET_ANGLE, w_r) * dp;
        let d = LineDynamicsParams::default();
        assert!(h8_margin(d.m_r, 120.0, k_eff, c_h, k_q, k_c, 1e-4) < 1.0);
        let m = h8_margin(d.m_r, d.b_r, k_eff, c_h, k_q, k_c, 1e-4);
        assert!(m > 1.5, "{m}");
        // idle (750 rpm, less dump flow, smaller K_c) still stable
        let k_c_idle = lp.pump.d_p * 750.0 / 60.0 / (2.0 * 12e5);
        assert!(h8_margin(d.m_r, d.b_r, k_eff, c_h, k_q, k_c_idle, 1e-4) > 1.2);
    }

    #[test]
    fn physical_n217_satisfies_h8() {
        let n = N217PhysicalParams::default();
        let dp_sup = 10e5;
        let p_pil = 3e5;
        let k_q = 0.7 * n.w * (2.0 * dp_sup / RHO).sqrt();
        let q_b = orifice_flow(C_D_FIXED_ORIFICE, n.a_bleed, p_pil, RHO, DP_TRANSITION);
        let k_c = q_b / (2.0 * p_pil);
        let c_h = n.v_pil / 8e8;
        let m = h8_margin(n.m, n.b, n.k, c_h, k_q, k_c, n.a_fb);
        assert!(m > 2.0, "{m}");
    }

    #[test]
    fn clutch_valve_static_characteristic() {
        let vp = ClutchValveFullParams::default();
        // §6.2 [D]: 4.4 bar at 0.5 A, 7.5 at 0.75 A, 10.6 at 1.0 A, 0 below ≈ 0.15 A
        assert!(rel(clutch_valve_static_pressure(&vp, 0.5), 4.375e5) < 1e-12);
        assert!(rel(clutch_valve_static_pressure(&vp, 0.75), 7.5e5) < 1e-12);
        assert!(rel(clutch_valve_static_pressure(&vp, 1.0), 10.625e5) < 1e-12);
        assert_eq!(clutch_valve_static_pressure(&vp, 0.14), 0.0);
    }

    /// Engaged pack behind a massless piston: `A_p·p_c = k_load·x + b_eff·ẋ` (stiffness
    /// ∂F_a/∂x_p ≈ 6e7 N/m and squeeze-film + seal damping ≈ 1e6 N·s/m at the 3.7 bar hold point of
    /// §10 #16). Returns mean and peak-to-peak pressure over 20 ms after 50 ms.
    fn engaged_chamber(vp: &ClutchValveFullParams, i: f64) -> (f64, f64) {
        let cp = CircuitParams::default();
        let (a_p, k_load, b_eff) = (0.006, 6e7, 1e6);
        let f = |x: &[f64; 5]| {
            let dx_p = (a_p * x[3] - k_load * x[4]) / b_eff;
            let u = ClutchValveInputs {
                i_cmd: i,
                p_supply: 15e5,
                rho: RHO,
                a_p,
                x_p: 0.0012 + x[4],
                dx_p,
                v_c0: 3e-5,
            };
            let r = clutch_valve_rates(
                &cp,
                vp,
                &ClutchValveState {
                    i: x[0],
                    x_s: x[1],
                    v_s: x[2],
                    p_c: x[3],
                },
                &u,
            );
            [r.d.i, r.d.x_s, r.d.v_s, r.d.p_c, dx_p]
        };
        // from the end of the fill (≈ 1.9 bar, spool centred)
        let p0 = 1.9e5;
        let mut x = [i, 0.0, 0.0, p0, a_p * p0 / k_load];
        integrate(&mut x, 2e-8, 2_500_000, f);
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for _ in 0..1_000_000 {
            x = rk4(&f, &x, 2e-8);
            lo = lo.min(x[3]);
            hi = hi.max(x[3]);
        }
        (0.5 * (lo + hi), hi - lo)
    }

    #[test]
    fn clutch_valve_settles_on_the_characteristic_against_an_engaged_pack() {
        let vp = ClutchValveFullParams::default();
        for &i in &[0.45, 0.5, 0.75, 1.0] {
            let (p, ripple) = engaged_chamber(&vp, i);
            let p_static = clutch_valve_static_pressure(&vp, i);
            // the spool rests just past the supply lap (the leakage flow): its spring and
            // flow force lower the pressure by ≈ 1 %, within the ±2 % of §10 #8
            assert!(rel(p, p_static) < 0.02, "i = {i}: {p} vs {p_static}");
            assert!(ripple < 0.05e5, "i = {i}: ripple {ripple} Pa");
        }
    }

    #[test]
    fn clutch_valve_limit_cycles_with_little_spool_damping() {
        // (H8) sensitivity: b_s = 4 N·s/m must oscillate (the loop is modelled, not faked)
        let vp = ClutchValveFullParams {
            b_s: 4.0,
            ..ClutchValveFullParams::default()
        };
        let (_, ripple) = engaged_chamber(&vp, 0.45);
        assert!(ripple > 0.2e5, "ripple {ripple} Pa");
    }

    #[test]
    fn routing_vents_the_unselected_chamber() {
        let cp = CircuitParams::default();
        let sp = SynHydParams::default();
        let routing: Routing = [
            [(0, 1), (2, 1)],
            [(0, -1), (2, -1)],
            [(1, 1), (3, 1)],
            [(1, -1), (3, -1)],
        ];
        // N88 fully open, multiplexer in A: SF13 chamber A fills, SF5N chamber A does not
        let s = SynHydState {
            y: [1.0, 0.0, 0.0, 0.0, 0.0],
            ..SynHydState::default()
        };
        let u = SynHydInputs {
            p_l: 15e5,
            rho: RHO,
            u: [true, false, false, false, false],
            supply_open: [true; 4],
            x_stop: 8.5e-3,
            ..SynHydInputs::default()
        };
        let (d, o) = syn_rates(&cp, &sp, &routing, &s, &u);
        assert!(d.p_a[0] > 0.0);
        assert_eq!(d.p_a[2], 0.0);
        assert!(o.q_act > 0.0);
        // the flow is limited by the valve seat in series with the multiplexer port
        let a = series_area(sp.a_s, sp.a_mux);
        let q = orifice_flow(cp.c_d, a, 15e5, RHO, cp.dp_tr);
        assert!(rel(o.q_act, q) < 1e-12);
        // a closed safety valve vents the supply instead
        let u2 = SynHydInputs {
            supply_open: [false; 4],
            ..u
        };
        let s2 = SynHydState {
            p_a: [5e5, 0.0, 0.0, 0.0],
            ..s
        };
        let (d2, o2) = syn_rates(&cp, &sp, &routing, &s2, &u2);
        assert!(d2.p_a[0] < 0.0);
        assert_eq!(o2.q_act, 0.0);
    }
}

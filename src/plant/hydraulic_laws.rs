//! Common hydraulic element laws — spec §6.0 (H2) orifice, (H3) metering edge, (H4) steady
//! flow force, (H6) proportional solenoid, and the cavitation floor of spec §1.
//!
//! Units: pressures Pa (hydraulic pressures are gauge, relative to the sump), flows m³/s,
//! areas m², lengths m, forces N, currents A, density kg/m³.
//!
//! * (H2) `Q = C_d·A·sqrt(2/ρ)·Δp·(Δp² + Δp_tr²)^(-1/4)`: signed (flow in the direction of
//!   falling pressure), turbulent for |Δp| ≫ Δp_tr, laminar-like (linear) for |Δp| ≪ Δp_tr.
//! * (H3) supply edge `A = w·max(0, x − x_lap)`, exhaust edge `A = w·max(0, −x − x_lap)`,
//!   series areas `A_eq = (A1⁻² + A2⁻²)^(-1/2)`.
//! * (H4) `F_ff = k_ffc·2·C_d·C_v·cos θ_j·w·x_open·Δp` (θ_j = 69°, C_v = 0.98), tending to close
//!   the edge.
//! * (H6) `τ_i·di/dt = clamp(i_cmd, 0, i_max) − i`, `F_m = K_F·max(0, i − i_0)`; optional
//!   voltage-driven coil `L·di/dt = u − R·i`.
//!
//! All functions are pure, allocation-free and return finite values for finite arguments
//! (non-positive areas, densities or time constants give zero flow / zero rate, never NaN).

use super::plant_support::{clamp, is_positive};

/// Default metering-edge discharge coefficient for spool edges (spec §6.0).
pub const C_D_SPOOL_EDGE: f64 = 0.70;
/// Default discharge coefficient for fixed orifices (spec §6.0).
pub const C_D_FIXED_ORIFICE: f64 = 0.65;
/// Velocity coefficient of the jet C_v (H4).
pub const C_V_JET: f64 = 0.98;
/// Jet angle θ_j of a sharp spool edge (H4) [rad] (69°).
pub const JET_ANGLE: f64 = 69.0 * std::f64::consts::PI / 180.0;
/// Laminar–turbulent transition pressure Δp_tr (H2) [Pa].
pub const DP_TRANSITION: f64 = 2.0e3;
/// Vapour/air-release floor p_min (spec §1) [Pa gauge].
pub const P_MIN_CAVITATION: f64 = -0.9e5;

/// (H2) Orifice flow [m³/s] for discharge coefficient `c_d`, open area `area` [m²], pressure
/// drop `dp` = upstream − downstream [Pa], density `rho` [kg/m³] and transition pressure
/// `dp_tr` [Pa]. Signed like `dp`.
#[must_use]
pub fn orifice_flow(c_d: f64, area: f64, dp: f64, rho: f64, dp_tr: f64) -> f64 {
    if !is_positive(area) || !is_positive(rho) || dp == 0.0 {
        return 0.0;
    }
    let quartic_root = (dp * dp + dp_tr * dp_tr).sqrt().sqrt();
    c_d * area * (2.0 / rho).sqrt() * dp / quartic_root
}

/// Partial derivative ∂Q/∂Δp of (H2) [m³/(s·Pa)] (the flow–pressure coefficient K_c of an
/// open edge). Finite for all finite arguments with `dp_tr > 0`.
#[must_use]
pub fn orifice_flow_pressure_gain(c_d: f64, area: f64, dp: f64, rho: f64, dp_tr: f64) -> f64 {
    if !is_positive(area) || !is_positive(rho) {
        return 0.0;
    }
    let s = dp * dp + dp_tr * dp_tr;
    if s <= 0.0 {
        return 0.0;
    }
    // d/ddp [dp · s^(-1/4)] = s^(-1/4) − dp²/2 · s^(-5/4) = s^(-5/4)·(dp²/2 + dp_tr²);
    // s^(5/4) as s·√√s (no pow: the quasi-static line pressure's Newton slope calls this)
    c_d * area * (2.0 / rho).sqrt() * (0.5 * dp * dp + dp_tr * dp_tr) / (s * s.sqrt().sqrt())
}

/// (H3) Open area of a supply edge [m²]: `w·max(0, x − x_lap)`.
#[must_use]
pub fn supply_edge_area(w: f64, x: f64, x_lap: f64) -> f64 {
    w * (x - x_lap).max(0.0)
}

/// (H3) Open area of an exhaust edge [m²]: `w·max(0, −x − x_lap)`.
#[must_use]
pub fn exhaust_edge_area(w: f64, x: f64, x_lap: f64) -> f64 {
    w * (-x - x_lap).max(0.0)
}

/// (H3) Equivalent area of two restrictions in series `(A1⁻² + A2⁻²)^(-1/2)` [m²]
/// (0 if either is closed).
#[must_use]
pub fn series_area(a1: f64, a2: f64) -> f64 {
    if !is_positive(a1) || !is_positive(a2) {
        return 0.0;
    }
    a1 * a2 / (a1 * a1 + a2 * a2).sqrt()
}

/// (H4) Steady flow force [N] on an open metering edge, tending to close it:
/// `k_ffc·2·C_d·C_v·cos θ_j·w·x_open·Δp`. `x_open` is clamped at 0.
#[must_use]
pub fn flow_force(
    k_ffc: f64,
    c_d: f64,
    c_v: f64,
    jet_angle: f64,
    w: f64,
    x_open: f64,
    dp: f64,
) -> f64 {
    k_ffc * flow_force_coefficient(c_d, c_v, jet_angle, w) * x_open.max(0.0) * dp
}

/// cos θ_j of the default jet angle (69°), precomputed (checked in the tests).
pub const COS_JET_ANGLE: f64 = 0.358_367_949_545_300_4;

/// The geometric factor `2·C_d·C_v·cos θ_j·w` [m] of (H4) (multiply by `k_ffc·x_open·Δp`).
#[must_use]
pub fn flow_force_coefficient(c_d: f64, c_v: f64, jet_angle: f64, w: f64) -> f64 {
    let cos = if jet_angle == JET_ANGLE {
        COS_JET_ANGLE
    } else {
        jet_angle.cos()
    };
    2.0 * c_d * c_v * cos * w
}

/// Clamp of a hydraulic pressure at the cavitation floor `p_min` (spec §1).
#[must_use]
pub fn cavitation_floor(p: f64, p_min: f64) -> f64 {
    p.max(p_min)
}

/// (H6) Proportional solenoid with current-controlled driver.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProportionalSolenoid {
    /// Current-loop lag τ_i [s].
    pub tau_i: f64,
    /// Driver current limit i_max [A].
    pub i_max: f64,
    /// Force gain K_F [N/A] (flat force–stroke characteristic).
    pub k_force: f64,
    /// Current offset i_0 below which the force is zero [A].
    pub i_0: f64,
}

impl ProportionalSolenoid {
    /// `di/dt = (clamp(i_cmd, 0, i_max) − i)/τ_i` [A/s]; `τ_i <= 0` gives 0 (treat the current as
    /// algebraic, `i = clamp(i_cmd)`, in that case).
    #[must_use]
    pub fn current_rate(&self, i_cmd: f64, i: f64) -> f64 {
        solenoid_current_rate(self.tau_i, self.i_max, i_cmd, i)
    }

    /// Magnetic force `K_F·max(0, i − i_0)` [N].
    #[must_use]
    pub fn force(&self, i: f64) -> f64 {
        self.k_force * (i - self.i_0).max(0.0)
    }
}

/// (H6) Current-controlled driver: `(clamp(i_cmd, 0, i_max) − i)/τ_i` [A/s] (0 if `τ_i <= 0`).
#[must_use]
pub fn solenoid_current_rate(tau_i: f64, i_max: f64, i_cmd: f64, i: f64) -> f64 {
    if !is_positive(tau_i) {
        return 0.0;
    }
    (clamp(i_cmd, 0.0, i_max) - i) / tau_i
}

/// (H6, optional) Voltage-driven coil: `di/dt = (u − R·i)/L` [A/s] (0 if `L <= 0`).
#[must_use]
pub fn solenoid_current_rate_voltage(inductance: f64, resistance: f64, u: f64, i: f64) -> f64 {
    if !is_positive(inductance) {
        return 0.0;
    }
    (u - resistance * i) / inductance
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn precomputed_jet_cosine() {
        assert_eq!(COS_JET_ANGLE, JET_ANGLE.cos());
    }

    const RHO: f64 = 850.0;

    #[test]
    fn orifice_turbulent_and_laminar_limits() {
        let a = 1e-6;
        // Turbulent: Δp ≫ Δp_tr → C_d A sqrt(2Δp/ρ).
        let dp = 1e6;
        let q = orifice_flow(0.7, a, dp, RHO, DP_TRANSITION);
        let q_turb = 0.7 * a * (2.0 * dp / RHO).sqrt();
        assert!((q / q_turb - 1.0).abs() < 1e-5, "{q} vs {q_turb}");
        // Laminar-like: Δp ≪ Δp_tr → C_d A sqrt(2/ρ) Δp / sqrt(Δp_tr).
        let dp = 1.0;
        let q = orifice_flow(0.7, a, dp, RHO, DP_TRANSITION);
        let q_lin = 0.7 * a * (2.0 / RHO).sqrt() * dp / DP_TRANSITION.sqrt();
        assert!((q / q_lin - 1.0).abs() < 1e-6);
        // Odd symmetry, zero cases.
        assert_eq!(
            orifice_flow(0.7, a, -5e5, RHO, DP_TRANSITION),
            -orifice_flow(0.7, a, 5e5, RHO, DP_TRANSITION)
        );
        assert_eq!(orifice_flow(0.7, a, 0.0, RHO, 0.0), 0.0);
        assert_eq!(orifice_flow(0.7, 0.0, 1e5, RHO, DP_TRANSITION), 0.0);
        assert_eq!(orifice_flow(0.7, a, 1e5, 0.0, DP_TRANSITION), 0.0);
    }

    #[test]
    fn orifice_gain_matches_finite_difference() {
        for dp in [-3e5_f64, -1e3, 0.0, 500.0, 2e3, 1e5, 2e6] {
            let h = 1e-3 * (dp.abs() + 10.0);
            let fd = (orifice_flow(0.7, 2e-6, dp + h, RHO, DP_TRANSITION)
                - orifice_flow(0.7, 2e-6, dp - h, RHO, DP_TRANSITION))
                / (2.0 * h);
            let g = orifice_flow_pressure_gain(0.7, 2e-6, dp, RHO, DP_TRANSITION);
            assert!((g - fd).abs() <= 1e-5 * g.abs(), "dp={dp}: {g} vs {fd}");
        }
    }

    #[test]
    fn metering_edges_and_series() {
        assert_eq!(supply_edge_area(6e-3, 1e-3, 0.3e-3), 6e-3 * 0.7e-3);
        assert_eq!(supply_edge_area(6e-3, 0.2e-3, 0.3e-3), 0.0);
        assert_eq!(exhaust_edge_area(6e-3, -1e-3, 0.3e-3), 6e-3 * 0.7e-3);
        assert_eq!(exhaust_edge_area(6e-3, 1e-3, 0.3e-3), 0.0);
        let a = series_area(3e-6, 4e-6);
        assert!((a - 1.0 / (1.0 / 9e-12 + 1.0 / 16e-12f64).sqrt()).abs() < 1e-18);
        assert_eq!(series_area(0.0, 4e-6), 0.0);
        // Equal areas: A/sqrt(2).
        assert!((series_area(2e-6, 2e-6) - 2e-6 / 2f64.sqrt()).abs() < 1e-20);
    }

    #[test]
    fn flow_force_closed_form() {
        let f = flow_force(0.5, 0.7, C_V_JET, JET_ANGLE, 6e-3, 1e-3, 1e6);
        let expect = 0.5 * 2.0 * 0.7 * 0.98 * (69f64).to_radians().cos() * 6e-3 * 1e-3 * 1e6;
        assert!((f - expect).abs() < 1e-9 * expect);
        assert_eq!(
            flow_force(0.5, 0.7, C_V_JET, JET_ANGLE, 6e-3, -1e-3, 1e6),
            0.0
        );
    }

    #[test]
    fn solenoid_lag_and_force() {
        let s = ProportionalSolenoid {
            tau_i: 5e-3,
            i_max: 1.2,
            k_force: 2.5,
            i_0: 0.1,
        };
        assert!((s.current_rate(0.5, 0.0) - 100.0).abs() < 1e-12);
        assert!((s.current_rate(3.0, 1.2)).abs() < 1e-12); // saturated at i_max
        assert!((s.current_rate(-1.0, 0.0)).abs() < 1e-12); // no negative current
        assert_eq!(s.force(0.05), 0.0);
        assert!((s.force(0.5) - 1.0).abs() < 1e-12);
        assert_eq!(solenoid_current_rate(0.0, 1.0, 1.0, 0.0), 0.0);
        assert!((solenoid_current_rate_voltage(0.01, 5.0, 12.0, 1.0) - 700.0).abs() < 1e-9);
        assert_eq!(cavitation_floor(-2e5, P_MIN_CAVITATION), P_MIN_CAVITATION);
    }
}

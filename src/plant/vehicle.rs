//! Longitudinal vehicle and tyre — spec §5.2 (tyre–road interaction), §5.3 (rigid simplified
//! vehicle for feed-forward control), §5.4 (parameters), and the closed-form neutral
//! coast-down reference of §10 #9.
//!
//! Symbols and units: v [m/s] vehicle speed (forward positive), κ [-] transient longitudinal
//! slip, x_v [m] distance, ω_w [rad/s] driven-wheel speed (a state of §4), θ [rad] road grade
//! (uphill positive), forces N, torques N·m, masses kg, inertias kg·m².
//! * Axle loads (quasi-static; `plant::system` passes a_x through a 20 ms lag):
//!   `F_z,f = [m·g·(l_r·cos θ − h_cg·sin θ) − m·a_x·h_cg]/L`, `F_z,r = m·g·cos θ − F_z,f`.
//! * Slip relaxation `σ_κ·κ̇ = (ω_w·r_w − v) − |v|·κ`.
//! * Tyre `F_x = μ·D·F_z,f·sin(C·atan(B·κ − E·(B·κ − atan(B·κ)))) + c_low·(ω_w·r_w − v)·max(0, 1 − |v|/v_low)`.
//! * Body `m_v·v̇ = F_x − F_aero − F_rr − m·g·sin θ − F_b,r`, `m_v = m + J_nd/r_w²`, `ẋ_v = v`;
//!   `F_aero = ½·ρ·C_d·A_f·(v − v_wind)·|v − v_wind|` (v_wind = wind velocity along the direction
//!   of travel, i.e. positive = tail wind, as the §5.2 formula implies),
//!   `F_rr = C_rr·m·g·cos θ·tanh(v/v_rr)`.
//! * Brakes: capacities `T_b,f = β_b·T_b,cmd` on ω_w and `F_b,r = (1 − β_b)·T_b,cmd/r_w` on v;
//!   each is a Karnopp element (bands ω_K,b, v_K,b) composed in `plant::system` with the
//!   latched-mode element of `plant::karnopp`.
//! * Rigid model (§5.3): `J_v,eq·ω̇_w = T_axle − r_w·(F_0 + c_a·r_w²·ω_w² + m·g·sin θ) − T_b`,
//!   `J_v,eq = m·r_w² + J_w + J_nd`, `F_0 = C_rr·m·g`, `c_a = ½·ρ·C_d·A_f` (made odd in ω_w:
//!   `F_0·tanh(r_w·ω_w/v_rr)` and `ω_w·|ω_w|`).
//!
//! Assumptions: F_z,f is floored at 0 for the tyre (wheel lift gives no force); T_b,cmd is
//! clamped to [0, T_b,max]; no division by v anywhere (relaxation-length slip model).

use super::plant_support::{
    clamp, is_positive, require_in_range, require_non_negative, require_positive, ParamError,
};

/// Pacejka Magic Formula coefficients (pure longitudinal slip).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MagicFormula {
    /// Stiffness factor B [-].
    pub b: f64,
    /// Shape factor C [-].
    pub c: f64,
    /// Peak factor D [-] (peak friction coefficient).
    pub d: f64,
    /// Curvature factor E [-].
    pub e: f64,
}

/// Road surface selection (FMU parameter `road_surface`, index 0…3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum RoadSurface {
    /// Dry asphalt (10, 1.9, 1.0, 0.97).
    #[default]
    DryAsphalt,
    /// Wet asphalt (12, 2.3, 0.82, 1.0).
    WetAsphalt,
    /// Snow (5, 2.0, 0.3, 1.0).
    Snow,
    /// Ice (4, 2.0, 0.1, 1.0).
    Ice,
}

impl RoadSurface {
    /// Index 0 = dry, 1 = wet, 2 = snow, 3 = ice; `None` otherwise.
    #[must_use]
    pub fn from_index(index: i32) -> Option<Self> {
        match index {
            0 => Some(Self::DryAsphalt),
            1 => Some(Self::WetAsphalt),
            2 => Some(Self::Snow),
            3 => Some(Self::Ice),
            _ => None,
        }
    }

    /// Magic Formula coefficients of this surface (spec §5.4, [L:PAC12]).
    #[must_use]
    pub fn coefficients(self) -> MagicFormula {
        let (b, c, d, e) = match self {
            Self::DryAsphalt => (10.0, 1.9, 1.0, 0.97),
            Self::WetAsphalt => (12.0, 2.3, 0.82, 1.0),
            Self::Snow => (5.0, 2.0, 0.3, 1.0),
            Self::Ice => (4.0, 2.0, 0.1, 1.0),
        };
        MagicFormula { b, c, d, e }
    }
}

/// Vehicle parameters; `Default` = spec §5.4 (plus J_w of §4.2 for the rigid model).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleParams {
    /// Vehicle test mass m [kg].
    pub mass: f64,
    /// Dynamic rolling radius r_w [m].
    pub r_w: f64,
    /// Drag coefficient C_d [-].
    pub c_d: f64,
    /// Frontal area A_f [m²].
    pub a_f: f64,
    /// Default air density ρ_air [kg/m³] (see [`air_density`] for the ambient-based value).
    pub rho_air: f64,
    /// Rolling-resistance coefficient C_rr [-].
    pub c_rr: f64,
    /// Rolling-resistance sign smoothing v_rr [m/s].
    pub v_rr: f64,
    /// Wheelbase L [m].
    pub wheelbase: f64,
    /// CG-to-front-axle distance l_f [m].
    pub l_f: f64,
    /// CG height h_cg [m].
    pub h_cg: f64,
    /// Longitudinal relaxation length σ_κ [m].
    pub sigma_kappa: f64,
    /// Low-speed tyre damper c_low [N·s/m].
    pub c_low: f64,
    /// Damper fade-out speed v_low [m/s].
    pub v_low: f64,
    /// Front brake share β_b [-].
    pub beta_b: f64,
    /// Maximum total brake torque T_b,max [N·m].
    pub t_b_max: f64,
    /// Gravity g [m/s²].
    pub g: f64,
    /// Non-driven wheels' inertia J_nd (lumped into the body mass) [kg·m²].
    pub j_nd: f64,
    /// Driven wheels' inertia J_w (§4.2; used by the rigid model and coast-down) [kg·m²].
    pub j_w: f64,
    /// Front-brake Karnopp band ω_K,b [rad/s].
    pub w_k_b: f64,
    /// Rear-brake Karnopp band v_K,b [m/s].
    pub v_k_b: f64,
    /// Road surface (selects the Magic Formula coefficients).
    pub road_surface: RoadSurface,
}

impl Default for VehicleParams {
    fn default() -> Self {
        Self {
            mass: 1500.0,
            r_w: 0.31,
            c_d: 0.32,
            a_f: 2.22,
            rho_air: 1.20,
            c_rr: 0.011,
            v_rr: 0.05,
            wheelbase: 2.578,
            l_f: 1.00,
            h_cg: 0.55,
            sigma_kappa: 0.20,
            c_low: 3.6e4,
            v_low: 1.0,
            beta_b: 0.65,
            t_b_max: 4000.0,
            g: 9.81,
            j_nd: 2.4,
            j_w: 2.6,
            w_k_b: 0.05,
            v_k_b: 0.02,
            road_surface: RoadSurface::DryAsphalt,
        }
    }
}

impl VehicleParams {
    /// Parameter checks.
    pub fn validate(&self) -> Result<(), ParamError> {
        require_positive("mass", self.mass)?;
        require_positive("r_w", self.r_w)?;
        require_non_negative("c_d", self.c_d)?;
        require_non_negative("a_f", self.a_f)?;
        require_non_negative("rho_air", self.rho_air)?;
        require_non_negative("c_rr", self.c_rr)?;
        require_positive("v_rr", self.v_rr)?;
        require_positive("wheelbase", self.wheelbase)?;
        require_in_range(
            "l_f",
            self.l_f,
            0.0,
            self.wheelbase,
            "must be in [0, wheelbase]",
        )?;
        require_non_negative("h_cg", self.h_cg)?;
        require_positive("sigma_kappa", self.sigma_kappa)?;
        require_non_negative("c_low", self.c_low)?;
        require_positive("v_low", self.v_low)?;
        require_in_range("beta_b", self.beta_b, 0.0, 1.0, "must be in [0, 1]")?;
        require_non_negative("t_b_max", self.t_b_max)?;
        require_non_negative("g", self.g)?;
        require_non_negative("j_nd", self.j_nd)?;
        require_non_negative("j_w", self.j_w)?;
        require_non_negative("w_k_b", self.w_k_b)?;
        require_non_negative("v_k_b", self.v_k_b)
    }

    /// Magic Formula coefficients of the selected surface.
    #[must_use]
    pub fn magic_formula(&self) -> MagicFormula {
        self.road_surface.coefficients()
    }

    /// Aerodynamic constant c_a = ½·ρ_air·C_d·A_f [kg/m] with the default density.
    #[must_use]
    pub fn aero_constant(&self) -> f64 {
        0.5 * self.rho_air * self.c_d * self.a_f
    }

    /// Rolling-resistance force on a flat road F_0 = C_rr·m·g [N].
    #[must_use]
    pub fn rolling_force_flat(&self) -> f64 {
        self.c_rr * self.mass * self.g
    }
}

/// Axle loads [N].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxleLoads {
    /// Front (driven) axle load F_z,f [N].
    pub front: f64,
    /// Rear axle load F_z,r [N].
    pub rear: f64,
}

/// Quasi-static axle loads for grade `grade` [rad] and longitudinal acceleration `a_x` [m/s²].
#[must_use]
pub fn axle_loads(p: &VehicleParams, grade: f64, a_x: f64) -> AxleLoads {
    let l_r = p.wheelbase - p.l_f;
    let weight = p.mass * p.g;
    let front =
        (weight * (l_r * grade.cos() - p.h_cg * grade.sin()) - p.mass * a_x * p.h_cg) / p.wheelbase;
    AxleLoads {
        front,
        rear: weight * grade.cos() - front,
    }
}

/// Slip velocity ω_w·r_w − v [m/s].
#[must_use]
pub fn slip_velocity(p: &VehicleParams, w_w: f64, v: f64) -> f64 {
    w_w * p.r_w - v
}

/// Transient slip rate κ̇ = [(ω_w·r_w − v) − |v|·κ]/σ_κ [1/s].
#[must_use]
pub fn slip_rate(p: &VehicleParams, w_w: f64, v: f64, kappa: f64) -> f64 {
    (slip_velocity(p, w_w, v) - v.abs() * kappa) / p.sigma_kappa
}

/// Magic Formula force `μ·D·F_z·sin(C·atan(B·κ − E·(B·κ − atan(B·κ))))` [N] (F_z floored at 0).
#[must_use]
pub fn magic_formula_force(mf: &MagicFormula, mu_scale: f64, f_z: f64, kappa: f64) -> f64 {
    let bk = mf.b * kappa;
    mu_scale * mf.d * f_z.max(0.0) * (mf.c * (bk - mf.e * (bk - bk.atan())).atan()).sin()
}

/// Longitudinal slip stiffness at κ = 0, C_κ = B·C·D·F_z [N].
#[must_use]
pub fn slip_stiffness(mf: &MagicFormula, f_z: f64) -> f64 {
    mf.b * mf.c * mf.d * f_z
}

/// Low-speed tyre damper `c_low·(ω_w·r_w − v)·max(0, 1 − |v|/v_low)` [N].
#[must_use]
pub fn low_speed_damper_force(p: &VehicleParams, w_w: f64, v: f64) -> f64 {
    let fade = (1.0 - v.abs() / p.v_low).max(0.0);
    p.c_low * slip_velocity(p, w_w, v) * fade
}

/// Driven-axle tyre force F_x [N]: Magic Formula on the front axle load plus low-speed damper.
#[must_use]
pub fn tyre_force(
    p: &VehicleParams,
    mu_scale: f64,
    f_z_front: f64,
    kappa: f64,
    w_w: f64,
    v: f64,
) -> f64 {
    magic_formula_force(&p.magic_formula(), mu_scale, f_z_front, kappa)
        + low_speed_damper_force(p, w_w, v)
}

/// Air density from ambient conditions p/(287·T) [kg/m³] (0 for non-positive inputs).
#[must_use]
pub fn air_density(p_amb: f64, t_amb: f64) -> f64 {
    if is_positive(p_amb) && is_positive(t_amb) {
        p_amb / (287.0 * t_amb)
    } else {
        0.0
    }
}

/// Aerodynamic drag `½·ρ·C_d·A_f·(v − v_wind)·|v − v_wind|` [N] (v_wind along the travel
/// direction).
#[must_use]
pub fn aero_drag(p: &VehicleParams, rho_air: f64, v: f64, v_wind: f64) -> f64 {
    let v_rel = v - v_wind;
    0.5 * rho_air * p.c_d * p.a_f * v_rel * v_rel.abs()
}

/// Rolling resistance `C_rr·m·g·cos θ·tanh(v/v_rr)` [N].
#[must_use]
pub fn rolling_resistance(p: &VehicleParams, grade: f64, v: f64) -> f64 {
    p.c_rr * p.mass * p.g * grade.cos() * super::plant_support::smooth_sign(v, p.v_rr)
}

/// Grade force `m·g·sin θ` [N] (opposes forward motion uphill).
#[must_use]
pub fn grade_force(p: &VehicleParams, grade: f64) -> f64 {
    p.mass * p.g * grade.sin()
}

/// Effective body mass m_v = m + J_nd/r_w² [kg].
#[must_use]
pub fn effective_body_mass(p: &VehicleParams) -> f64 {
    p.mass + p.j_nd / (p.r_w * p.r_w)
}

/// Brake split of the (clamped) total brake request.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BrakeSplit {
    /// Front brake torque capacity T_b,f = β_b·T_b,cmd [N·m] (on ω_w).
    pub front_torque: f64,
    /// Rear brake force capacity F_b,r = (1 − β_b)·T_b,cmd/r_w [N] (on v).
    pub rear_force: f64,
}

/// Splits `t_b_cmd` (clamped to [0, T_b,max]) into the front torque and rear force capacities.
#[must_use]
pub fn brake_split(p: &VehicleParams, t_b_cmd: f64) -> BrakeSplit {
    let t = clamp(t_b_cmd, 0.0, p.t_b_max);
    BrakeSplit {
        front_torque: p.beta_b * t,
        rear_force: (1.0 - p.beta_b) * t / p.r_w,
    }
}

/// §5.3 rigid equivalent inertia at the wheel J_v,eq = m·r_w² + J_w + J_nd [kg·m²].
#[must_use]
pub fn rigid_equivalent_inertia(p: &VehicleParams) -> f64 {
    p.mass * p.r_w * p.r_w + p.j_w + p.j_nd
}

/// §5.3 road-load torque at the wheel `r_w·(F_0·tanh(r_w·ω_w/v_rr) + c_a·r_w²·ω_w·|ω_w| + m·g·sin θ)`
/// [N·m] with the default air density.
#[must_use]
pub fn rigid_road_load_torque(p: &VehicleParams, w_w: f64, grade: f64) -> f64 {
    let v = p.r_w * w_w;
    let f0 = p.rolling_force_flat() * super::plant_support::smooth_sign(v, p.v_rr);
    p.r_w * (f0 + p.aero_constant() * v * v.abs() + grade_force(p, grade))
}

/// §5.3 rigid-vehicle wheel acceleration `(T_axle − road load − T_b)/J_v,eq` [rad/s²]
/// (`t_brake` signed, as applied).
#[must_use]
pub fn rigid_wheel_acceleration(
    p: &VehicleParams,
    t_axle: f64,
    w_w: f64,
    grade: f64,
    t_brake: f64,
) -> f64 {
    (t_axle - rigid_road_load_torque(p, w_w, grade) - t_brake) / rigid_equivalent_inertia(p)
}

/// Refers a wheel-side inertia and load torque to the input shaft of a gear with overall ratio
/// `ratio` = R_k: returns `(J/R_k², T/R_k)`; `(0, 0)` for a zero ratio.
#[must_use]
pub fn refer_to_input_shaft(inertia: f64, load_torque: f64, ratio: f64) -> (f64, f64) {
    if ratio == 0.0 {
        (0.0, 0.0)
    } else {
        (inertia / (ratio * ratio), load_torque / ratio)
    }
}

/// Closed-form coast-down of a rigid vehicle with constant rolling force F_0 and quadratic
/// drag c_a·v² (spec §10 #9):
/// `v(t) = sqrt(F0/c_a)·tan(atan(v0·sqrt(c_a/F0)) − t·sqrt(F0·c_a)/m_eff)` until standstill.
/// Reference implementation for the FMU tests (forward speeds; a negative v0 is mirrored).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CoastDown {
    /// Effective translational mass m_eff [kg].
    pub m_eff: f64,
    /// Constant rolling force F_0 [N].
    pub f0: f64,
    /// Aerodynamic constant c_a [kg/m].
    pub c_a: f64,
}

impl CoastDown {
    /// Neutral coast-down of §10 #9: `m_eff = m + (J_nd + J_w + J_d)/r_w²` with the differential
    /// inertia `j_d` [kg·m²] (0.15 in §4.2), `F_0 = C_rr·m·g`, `c_a = ½·ρ_air·C_d·A_f`.
    #[must_use]
    pub fn neutral(p: &VehicleParams, j_d: f64) -> Self {
        Self {
            m_eff: p.mass + (p.j_nd + p.j_w + j_d) / (p.r_w * p.r_w),
            f0: p.rolling_force_flat(),
            c_a: p.aero_constant(),
        }
    }

    /// Speed after coasting for `t` [s] from `v0` [m/s]; 0 once stopped.
    #[must_use]
    pub fn speed(&self, v0: f64, t: f64) -> f64 {
        if v0 < 0.0 {
            return -self.speed(-v0, t);
        }
        let t = t.max(0.0);
        if !is_positive(self.m_eff) {
            return 0.0;
        }
        match (is_positive(self.f0), is_positive(self.c_a)) {
            (true, true) => {
                let scale = (self.f0 / self.c_a).sqrt();
                let arg = (v0 / scale).atan() - t * (self.f0 * self.c_a).sqrt() / self.m_eff;
                if arg <= 0.0 {
                    0.0
                } else {
                    scale * arg.tan()
                }
            }
            (true, false) => (v0 - self.f0 * t / self.m_eff).max(0.0),
            (false, true) => v0 / (1.0 + self.c_a * v0 * t / self.m_eff),
            (false, false) => v0,
        }
    }

    /// Time to coast from `v0` down to `v1` (0 ≤ v1 ≤ v0) [s]:
    /// `m_eff/sqrt(F0·c_a)·[atan(v0·sqrt(c_a/F0)) − atan(v1·sqrt(c_a/F0))]`.
    /// Infinite if the target cannot be reached (no rolling force, v1 = 0).
    #[must_use]
    pub fn time_between(&self, v0: f64, v1: f64) -> f64 {
        let (v0, v1) = (v0.abs(), v1.abs().min(v0.abs()));
        match (is_positive(self.f0), is_positive(self.c_a)) {
            (true, true) => {
                let k = (self.c_a / self.f0).sqrt();
                self.m_eff / (self.f0 * self.c_a).sqrt() * ((v0 * k).atan() - (v1 * k).atan())
            }
            (true, false) => self.m_eff * (v0 - v1) / self.f0,
            (false, true) if v1 > 0.0 => self.m_eff / self.c_a * (1.0 / v1 - 1.0 / v0),
            _ if v0 == v1 => 0.0,
            _ => f64::INFINITY,
        }
    }

    /// Distance covered coasting from `v0` down to `v1` [m]:
    /// `m_eff/(2·c_a)·ln((F0 + c_a·v0²)/(F0 + c_a·v1²))`.
    #[must_use]
    pub fn distance_between(&self, v0: f64, v1: f64) -> f64 {
        let (v0, v1) = (v0.abs(), v1.abs().min(v0.abs()));
        match (is_positive(self.f0), is_positive(self.c_a)) {
            (true, true) => {
                self.m_eff / (2.0 * self.c_a)
                    * ((self.f0 + self.c_a * v0 * v0) / (self.f0 + self.c_a * v1 * v1)).ln()
            }
            (true, false) => self.m_eff * (v0 * v0 - v1 * v1) / (2.0 * self.f0),
            (false, true) if v1 > 0.0 => self.m_eff / self.c_a * (v0 / v1).ln(),
            _ if v0 == v1 => 0.0,
            _ => f64::INFINITY,
        }
    }

    /// Distance covered after `t` seconds from `v0` [m] (via the speed reached).
    #[must_use]
    pub fn distance(&self, v0: f64, t: f64) -> f64 {
        let v1 = self.speed(v0.abs(), t);
        self.distance_between(v0.abs(), v1) * if v0 < 0.0 { -1.0 } else { 1.0 }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::plant_support::solve_bracketed;
    use crate::plant::plant_support::test_util::rel;

    const KMH: f64 = 1.0 / 3.6;

    #[test]
    fn derived_values_section_5_4() {
        let p = VehicleParams::default();
        assert!(p.validate().is_ok());
        assert!(rel(effective_body_mass(&p), 1525.0) < 1e-4);
        let loads = axle_loads(&p, 0.0, 0.0);
        assert!(rel(loads.front, 9007.0) < 1e-4, "{}", loads.front);
        assert!((loads.front / (p.mass * p.g) - 0.61).abs() < 0.005);
        assert!(rel(loads.front + loads.rear, p.mass * p.g) < 1e-14);
        let ck = slip_stiffness(&p.magic_formula(), loads.front);
        assert!(rel(ck, 1.71e5) < 0.005, "{ck}");
        let v = 100.0 * KMH;
        let aero = aero_drag(&p, p.rho_air, v, 0.0);
        let roll = rolling_resistance(&p, 0.0, v);
        assert!(rel(aero, 328.9) < 1e-3, "{aero}");
        assert!(rel(roll, 161.9) < 1e-3, "{roll}");
        assert!(rel(aero + roll, 490.8) < 1e-3);
        assert!(rel((aero + roll) * v, 13.6e3) < 0.005);
    }

    #[test]
    fn axle_load_transfer_closed_form() {
        let p = VehicleParams::default();
        let th = 0.1;
        let ax = 2.0;
        let l = axle_loads(&p, th, ax);
        let expect =
            (1500.0 * 9.81 * (1.578 * th.cos() - 0.55 * th.sin()) - 1500.0 * ax * 0.55) / 2.578;
        assert!(rel(l.front, expect) < 1e-14);
        assert!(rel(l.rear, 1500.0 * 9.81 * th.cos() - expect) < 1e-14);
        // Braking (a_x < 0) loads the front.
        assert!(axle_loads(&p, 0.0, -5.0).front > axle_loads(&p, 0.0, 0.0).front);
    }

    #[test]
    fn cruise_check_2_slip_and_axle_torque() {
        let p = VehicleParams::default();
        let v = 100.0 * KMH;
        let road_load = aero_drag(&p, p.rho_air, v, 0.0) + rolling_resistance(&p, 0.0, v);
        let fz = axle_loads(&p, 0.0, 0.0).front;
        let mf = p.magic_formula();
        let r = solve_bracketed(
            |k| magic_formula_force(&mf, 1.0, fz, k) - road_load,
            0.0,
            0.05,
            1e-14,
            200,
        );
        assert!(r.converged);
        let kappa = r.x;
        assert!((kappa - 0.0029).abs() < 0.00005, "kappa = {kappa}");
        // Steady state: ω_w·r_w = v·(1 + κ) → κ̇ = 0, and the tyre force carries the road load.
        let w_w = v * (1.0 + kappa) / p.r_w;
        assert!(slip_rate(&p, w_w, v, kappa).abs() < 1e-12);
        let f_x = tyre_force(&p, 1.0, fz, kappa, w_w, v);
        assert!(rel(f_x, 490.8) < 1e-3);
        assert!(rel(f_x * p.r_w, 152.1) < 1e-3, "{}", f_x * p.r_w);
        assert_eq!(low_speed_damper_force(&p, w_w, v), 0.0);
        // Engine speed in 6th (R_6 = 0.756·3.136, §4.1): 212.4·(1 + κ) ≈ 213.0 rad/s ≈ 2034 rpm.
        let r6 = 0.756 * 3.136;
        let w_e = r6 * w_w;
        assert!(rel(w_e, 213.0) < 1e-3, "{w_e}");
        assert!(rel(w_e * 60.0 / (2.0 * std::f64::consts::PI), 2034.0) < 1e-3);
    }

    #[test]
    fn magic_formula_and_damper_closed_forms() {
        let p = VehicleParams::default();
        let mf = p.magic_formula();
        let k: f64 = 0.08;
        let bk = 10.0 * k;
        let expect = 0.9 * 1.0 * 5000.0 * (1.9 * (bk - 0.97 * (bk - bk.atan())).atan()).sin();
        assert!(rel(magic_formula_force(&mf, 0.9, 5000.0, k), expect) < 1e-14);
        assert_eq!(magic_formula_force(&mf, 1.0, -100.0, k), 0.0); // wheel lift
        assert!(magic_formula_force(&mf, 1.0, 5000.0, -k) < 0.0); // odd
                                                                  // Damper: full at standstill, half at v_low/2, none above v_low.
        assert!((low_speed_damper_force(&p, 1.0, 0.0) - 3.6e4 * 0.31).abs() < 1e-9);
        assert!((low_speed_damper_force(&p, 0.0, 0.5) - 3.6e4 * (-0.5) * 0.5).abs() < 1e-9);
        assert_eq!(low_speed_damper_force(&p, 10.0, 2.0), 0.0);
        let f = tyre_force(&p, 1.0, 5000.0, k, 1.0, 0.2);
        assert!(
            rel(
                f,
                magic_formula_force(&mf, 1.0, 5000.0, k) + low_speed_damper_force(&p, 1.0, 0.2)
            ) < 1e-14
        );
        // Surfaces.
        assert_eq!(RoadSurface::from_index(3), Some(RoadSurface::Ice));
        assert_eq!(RoadSurface::from_index(4), None);
        let wet = RoadSurface::WetAsphalt.coefficients();
        assert_eq!((wet.b, wet.c, wet.d, wet.e), (12.0, 2.3, 0.82, 1.0));
        let snow = RoadSurface::Snow.coefficients();
        assert_eq!((snow.b, snow.c, snow.d, snow.e), (5.0, 2.0, 0.3, 1.0));
        let ice = RoadSurface::Ice.coefficients();
        assert_eq!((ice.b, ice.c, ice.d, ice.e), (4.0, 2.0, 0.1, 1.0));
        let dry = RoadSurface::default().coefficients();
        assert_eq!((dry.b, dry.c, dry.d, dry.e), (10.0, 1.9, 1.0, 0.97));
    }

    #[test]
    fn slip_relaxation_and_road_loads() {
        let p = VehicleParams::default();
        assert!((slip_rate(&p, 100.0, 30.0, 0.01) - ((31.0 - 30.0) - 0.3) / 0.2).abs() < 1e-12);
        assert!((slip_rate(&p, 0.0, -10.0, 0.1) - (10.0 - 1.0) / 0.2).abs() < 1e-12);
        // Wind: tail wind equal to v → no drag; head wind (negative) increases it.
        assert_eq!(aero_drag(&p, 1.2, 20.0, 20.0), 0.0);
        assert!(aero_drag(&p, 1.2, 20.0, -5.0) > aero_drag(&p, 1.2, 20.0, 0.0));
        assert!(aero_drag(&p, 1.2, -20.0, 0.0) < 0.0);
        assert_eq!(rolling_resistance(&p, 0.0, 0.0), 0.0);
        assert!(
            rel(
                rolling_resistance(&p, 0.2, 10.0),
                0.011 * 1500.0 * 9.81 * 0.2f64.cos()
            ) < 1e-12
        );
        assert!(rel(grade_force(&p, 0.1), 1500.0 * 9.81 * 0.1f64.sin()) < 1e-14);
        assert!(rel(air_density(101_325.0, 298.0), 1.1848) < 1e-3);
        assert_eq!(air_density(0.0, 298.0), 0.0);
    }

    #[test]
    fn brake_split_and_karnopp_helper() {
        let p = VehicleParams::default();
        let b = brake_split(&p, 2000.0);
        assert!((b.front_torque - 1300.0).abs() < 1e-12);
        assert!((b.rear_force - 700.0 / 0.31).abs() < 1e-9);
        assert_eq!(brake_split(&p, 1e6).front_torque, 0.65 * 4000.0);
        assert_eq!(brake_split(&p, -5.0).rear_force, 0.0);
    }

    #[test]
    fn rigid_model_section_5_3() {
        let p = VehicleParams::default();
        let j = rigid_equivalent_inertia(&p);
        assert!(rel(j, 1500.0 * 0.31 * 0.31 + 2.6 + 2.4) < 1e-14);
        let w = 100.0 * KMH / 0.31;
        let load = rigid_road_load_torque(&p, w, 0.0);
        assert!(rel(load, 0.31 * 490.75) < 1e-3, "{load}");
        let acc = rigid_wheel_acceleration(&p, load, w, 0.0, 0.0);
        assert!(acc.abs() < 1e-12);
        assert!(rigid_wheel_acceleration(&p, 0.0, w, 0.0, 100.0) < 0.0);
        let (jr, tr) = refer_to_input_shaft(j, load, 14.049);
        assert!(rel(jr, j / 14.049f64.powi(2)) < 1e-14);
        assert!(rel(tr, load / 14.049) < 1e-14);
        assert_eq!(refer_to_input_shaft(j, load, 0.0), (0.0, 0.0));
    }

    #[test]
    fn coast_down_check_9() {
        let p = VehicleParams::default();
        let cd = CoastDown::neutral(&p, 0.15);
        assert!((cd.m_eff - 1553.6).abs() < 0.05, "{}", cd.m_eff);
        assert!(rel(cd.f0, 161.9) < 1e-3);
        assert!(rel(cd.c_a, 0.4262) < 1e-3);
        let v0 = 100.0 * KMH;
        for (t, v_kmh) in [(10.0, 89.42), (20.0, 80.20), (30.0, 72.04)] {
            let v = cd.speed(v0, t) / KMH;
            assert!(rel(v, v_kmh) < 1e-4, "t={t}: {v}");
        }
        let t = cd.time_between(v0, 50.0 * KMH);
        let x = cd.distance_between(v0, 50.0 * KMH);
        assert!(rel(t, 63.56) < 1e-4, "{t}");
        assert!(rel(x, 1273.0) < 5e-4, "{x}");
        // Consistency: speed(t) hits 50 km/h; distance(t) equals the closed form.
        assert!(rel(cd.speed(v0, t), 50.0 * KMH) < 1e-9);
        assert!(rel(cd.distance(v0, t), x) < 1e-9);
        // Check the ODE m_eff·v̇ = −(F0 + c_a v²) by finite differences.
        let h = 1e-3;
        let vt = cd.speed(v0, 5.0);
        let dvdt = (cd.speed(v0, 5.0 + h) - cd.speed(v0, 5.0 - h)) / (2.0 * h);
        assert!(rel(cd.m_eff * dvdt, -(cd.f0 + cd.c_a * vt * vt)) < 1e-6);
        // Stops and stays stopped; mirrored for reverse.
        let t_stop = cd.time_between(v0, 0.0);
        assert_eq!(cd.speed(v0, t_stop + 1.0), 0.0);
        assert!(rel(cd.speed(-v0, 10.0), -cd.speed(v0, 10.0)) < 1e-15);
        // Degenerate constants stay finite.
        let no_aero = CoastDown { c_a: 0.0, ..cd };
        assert!(rel(no_aero.speed(10.0, 5.0), 10.0 - cd.f0 * 5.0 / cd.m_eff) < 1e-12);
        assert!(
            rel(
                no_aero.distance_between(10.0, 0.0),
                cd.m_eff * 100.0 / (2.0 * cd.f0)
            ) < 1e-12
        );
        let no_roll = CoastDown { f0: 0.0, ..cd };
        assert!(no_roll.time_between(10.0, 0.0).is_infinite());
        assert!(no_roll.speed(10.0, 100.0) > 0.0);
    }

    #[test]
    fn force_laws_are_finite_for_extreme_finite_inputs() {
        let p = VehicleParams::default();
        for v in [-100.0, -0.01, 0.0, 0.01, 50.0, 1e4] {
            for w in [-1e3, 0.0, 100.0, 1e5] {
                for kappa in [-1e3, -1.0, 0.0, 0.5, 1e3] {
                    let fz = axle_loads(&p, 0.3, -50.0).front;
                    let f = tyre_force(&p, 1.2, fz, kappa, w, v);
                    let k = slip_rate(&p, w, v, kappa);
                    let a = aero_drag(&p, 1.3, v, -30.0) + rolling_resistance(&p, 0.3, v);
                    assert!(f.is_finite() && k.is_finite() && a.is_finite());
                }
            }
        }
    }
}

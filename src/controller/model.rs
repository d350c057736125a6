//! The controller's own simplified powertrain model (estimation-and-control §2) and the
//! static clutch friction model of the feedforward (§2.2 (2.3)–(2.4), §4.3, §4.5).
//! A model a TCU could run: rigid shafts and tyres, nominal parameter copies (§5.5).
//!
//! Symbols: ω_e drum speed, ω_k hub speed of clutch k, ω_w output (differential) speed,
//! R_g overall ratio of gear g (final drive included), Δω_k = ω_e − ω_k,
//! T_k = sgn(Δω) [n_f R_m μ(|Δω|) A_p (P − P_kp)⁺ + b_v |Δω|]                 (2.3)
//! μ(s) = μ_k + (μ_s − μ_k) exp(−(s/ω_st)^δ) + μ_v s                          (2.4)
//! J_w* = J_v + R_a² J_1 + R_b² J_2                                            (2.2)
//! T_L = r_w (m g (f_r cos θ + sin θ) + ½ ρ C_d A v²)

/// Gear numbers as on the interface: 1…6, −1 reverse, 0 neutral.
pub type Gear = i32;
pub const REVERSE: Gear = -1;

/// Input shaft (0 = shaft 1 / K1, 1 = shaft 2 / K2) of a gear; `None` for neutral.
#[must_use]
pub fn shaft_of(g: Gear) -> Option<usize> {
    match g {
        1 | 3 | 5 | REVERSE => Some(0),
        2 | 4 | 6 => Some(1),
        _ => None,
    }
}

/// Friction parameter set θ_f of one clutch (§2.2): the interface between the
/// feedforward and a future estimator/adaptation (§4.6).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrictionParams {
    pub mu_s: f64,
    pub mu_k: f64,
    pub w_st: f64,
    pub delta: f64,
    pub mu_v: f64,
    pub b_v: f64,
}

impl Default for FrictionParams {
    /// Healthy plant set (plant-model §4.6): μ_s 0.100, μ_k 0.125, ω_st 8 rad/s, δ 1,
    /// c_v 5e-5 s/rad; no separate viscous torque term.
    fn default() -> Self {
        FrictionParams {
            mu_s: 0.100,
            mu_k: 0.125,
            w_st: 8.0,
            delta: 1.0,
            mu_v: 5e-5,
            b_v: 0.0,
        }
    }
}

/// Friction-surface temperature at which a set's shear coefficient `b_v` holds [K].
pub const B_V_T_REF: f64 = 373.15;

/// The film's shear torque at surface temperature `t_s` [K] relative to [`B_V_T_REF`]: the
/// oil's dynamic viscosity ratio μ_oil(t_s)/μ_oil(T_ref) (plant-model §4.6 oil, Walther). The
/// plant's engaged-pack shear torque per rad/s of slip scales so: T_visc/|Δω| over the
/// slipping engagements of `closed_loop.ab_scenario(4)`, divided by this ratio at the plant's
/// surface temperature, is 0.182-0.184 N·m·s/rad on K1 and 0.108-0.109 on K2 at 20, 80 and
/// 110 °C oil (surface 302-422 K: the raw T_visc/|Δω| 0.60 / 0.16 / 0.10 on K1), the film
/// thickness barely moving (6-16 µm). A non-finite `t_s` gives 1.
#[must_use]
pub fn shear_factor(t_s: f64) -> f64 {
    if !t_s.is_finite() {
        return 1.0;
    }
    let (mu, _) = crate::estimation::friction_model::oil_viscosity(t_s);
    let (mu_ref, _) = crate::estimation::friction_model::oil_viscosity(B_V_T_REF);
    let f = mu / mu_ref;
    if f.is_finite() && f > 0.0 {
        f
    } else {
        1.0
    }
}

impl FrictionParams {
    /// The set at friction-surface temperature `t_s` [K]: the shear coefficient `b_v`
    /// (given at [`B_V_T_REF`]) times [`shear_factor`]; the contact friction as it is (its
    /// temperature factor is the estimator's, in the published set).
    #[must_use]
    pub fn at_surface(&self, t_s: f64) -> Self {
        FrictionParams {
            b_v: self.b_v * shear_factor(t_s),
            ..*self
        }
    }

    /// μ(s), s = |Δω| (2.4); never below 0.01 (keeps the inverse finite).
    #[must_use]
    pub fn mu(&self, slip: f64) -> f64 {
        let s = slip.abs();
        let e = if self.w_st > 0.0 {
            (-(s / self.w_st).powf(self.delta)).exp()
        } else {
            0.0
        };
        (self.mu_k + (self.mu_s - self.mu_k) * e + self.mu_v * s).max(0.01)
    }
}

/// Geometry and kiss point of one clutch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClutchGeom {
    /// Friction surfaces (plant N_s).
    pub n_f: f64,
    /// Mean friction radius [m].
    pub r_m: f64,
    /// Piston area [m²].
    pub a_p: f64,
    /// Kiss-point pressure [Pa].
    pub p_kp: f64,
    /// Centrifugal apply-force coefficient c_cf [N·s²/rad²]: the oil in the apply chamber
    /// rotating with the drum adds F_cf = c_cf ω_e² to the piston force (plant-model §4.6,
    /// c_cf = (1 − k_bal) π ρ [¼(r_po⁴ − r_pi⁴) − ½ r_0² (r_po² − r_pi²)]).
    pub c_cf: f64,
    /// Fill pulse length of this clutch [s] (nominal `ctl_t_fill_pulse`, then learned:
    /// [`super::fill_adapt`]).
    pub t_pulse: f64,
}

impl ClutchGeom {
    /// The clutch at drum speed `w_e`: the centrifugal force lowers the pressure at which
    /// the pack starts to carry torque to P_kp − c_cf ω_e²/A_p (≈ 0.13 bar for K1 and
    /// 0.08 bar for K2 at 2750 rpm). Used by the torque model, the standby
    /// ([`super::feedforward::standby_at`]) and a power-on downshift's touch confirmation;
    /// the upshift fill (P_kp + hold, confirmed at P_kp + 0.1 bar) keeps P_kp.
    #[must_use]
    pub fn at_speed(&self, w_e: f64) -> ClutchGeom {
        let dp = if self.a_p > 0.0 {
            self.c_cf * w_e * w_e / self.a_p
        } else {
            0.0
        };
        ClutchGeom {
            p_kp: (self.p_kp - dp).max(0.0),
            ..*self
        }
    }

    /// Slipping torque magnitude at pressure `p` and slip `s` (2.3).
    #[must_use]
    pub fn capacity(&self, th: &FrictionParams, p: f64, s: f64) -> f64 {
        self.n_f * self.r_m * th.mu(s) * self.a_p * (p - self.p_kp).max(0.0) + th.b_v * s.abs()
    }

    /// Static (locked) capacity at pressure `p`.
    #[must_use]
    pub fn capacity_locked(&self, th: &FrictionParams, p: f64) -> f64 {
        self.n_f * self.r_m * th.mu_s.max(0.01) * self.a_p * (p - self.p_kp).max(0.0)
    }

    /// P_of(T, s, θ): pressure for a slipping torque magnitude `t` (inverse of (2.3)).
    #[must_use]
    pub fn pressure_for(&self, th: &FrictionParams, t: f64, s: f64) -> f64 {
        self.pressure_at_mu(th, t, s, th.mu(s))
    }

    /// The inverse of (2.3) at slip `s` with the contact friction coefficient `mu`.
    fn pressure_at_mu(&self, th: &FrictionParams, t: f64, s: f64, mu: f64) -> f64 {
        let contact = (t - th.b_v * s.abs()).max(0.0);
        self.p_kp + contact / (self.n_f * self.r_m * self.a_p * mu)
    }

    /// [`ClutchGeom::pressure_for`] of a clutch closing its slip to the lock: within the last
    /// `s_hold` of slip μ is taken no higher than μ(s_hold). Unchanged for a positive slope
    /// (the healthy set, μ rising with slip); on a negative one (the aged set, μ_s > μ_k) the
    /// inverse followed μ's rise toward μ_s and lowered the pressure as the slip closed, so
    /// the clutch stuck with no margin for the engine's torque that the spark gives back at
    /// the lock: on the physical 1-2 the feedforward fell 2 % at the stick, the chamber 6 %,
    /// and the clutch stuck and broke loose four times in 100 ms (22 m/s³).
    #[must_use]
    pub fn pressure_for_closing(&self, th: &FrictionParams, t: f64, s: f64, s_hold: f64) -> f64 {
        self.pressure_at_mu(th, t, s, th.mu(s).min(th.mu(s.abs().max(s_hold))))
    }

    /// P_of_lock(T, θ): pressure at which the locked clutch holds `t`.
    #[must_use]
    pub fn pressure_for_locked(&self, th: &FrictionParams, t: f64) -> f64 {
        self.p_kp + t.max(0.0) / (self.n_f * self.r_m * self.a_p * th.mu_s.max(0.01))
    }

    /// Pressure change per torque change at slip `s` (loop-gain normalisation of §4.4 (a)).
    #[must_use]
    pub fn pressure_per_torque(&self, th: &FrictionParams, s: f64) -> f64 {
        1.0 / (self.n_f * self.r_m * self.a_p * th.mu(s))
    }
}

/// Nominal driveline and vehicle (plant-model §4.1, §4.2, §5.4).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Driveline {
    pub j_e: f64,
    pub j_1: f64,
    pub j_2: f64,
    pub j_v: f64,
    /// Overall ratios R_1 … R_6, R_R.
    pub ratios: [f64; 7],
    pub r_w: f64,
    pub m: f64,
    pub c_rr: f64,
    pub c_d: f64,
    pub a_f: f64,
    pub rho_air: f64,
    pub g: f64,
}

impl Default for Driveline {
    fn default() -> Self {
        Driveline {
            j_e: 0.20,
            j_1: 0.010,
            j_2: 0.008,
            j_v: 149.3,
            ratios: [14.049, 8.319, 5.275, 3.660, 2.866, 2.371, -12.503],
            r_w: 0.31,
            m: 1500.0,
            c_rr: 0.011,
            c_d: 0.32,
            a_f: 2.22,
            rho_air: 1.20,
            g: 9.81,
        }
    }
}

impl Driveline {
    /// R_g; 0 for neutral or an invalid gear.
    #[must_use]
    pub fn ratio(&self, g: Gear) -> f64 {
        match g {
            1..=6 => self.ratios.get((g - 1) as usize).copied().unwrap_or(0.0),
            REVERSE => self.ratios[6],
            _ => 0.0,
        }
    }

    /// J_w* with gear `a` on shaft 1 and `b` on shaft 2 (0 = neutral drops the term).
    #[must_use]
    pub fn j_w_star(&self, gear_sh1: Gear, gear_sh2: Gear) -> f64 {
        let r1 = self.ratio(gear_sh1);
        let r2 = self.ratio(gear_sh2);
        self.j_v + r1 * r1 * self.j_1 + r2 * r2 * self.j_2
    }

    /// Road load T_L at the ω_w axis on a level road at vehicle speed `v` [m/s].
    #[must_use]
    pub fn road_load(&self, v: f64) -> f64 {
        let roll = self.m * self.g * self.c_rr * (v / 0.05).tanh();
        let aero = 0.5 * self.rho_air * self.c_d * self.a_f * v * v.abs();
        self.r_w * (roll + aero)
    }

    /// Engine speed in gear `g` at output speed `w_w`.
    #[must_use]
    pub fn engine_speed_in(&self, g: Gear, w_w: f64) -> f64 {
        self.ratio(g) * w_w
    }

    /// Vehicle speed [m/s] at output speed `w_w` (rigid tyre).
    #[must_use]
    pub fn vehicle_speed(&self, w_w: f64) -> f64 {
        self.r_w * w_w
    }

    /// Steady axle torque of the locked gear `g`: (2.2) in phase 0 with the engine
    /// accelerating with the vehicle, T_ax = R_g (T_e − J_e R_g ω̇_w).
    #[must_use]
    pub fn locked_output_accel(&self, g: Gear, t_e: f64, v: f64, j_w_star: f64) -> f64 {
        let r = self.ratio(g);
        (r * t_e - self.road_load(v)) / (self.j_e * r * r + j_w_star)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shear_torque_follows_the_oil_viscosity_at_the_surface() {
        // 1 at the reference temperature, falls with temperature as the Walther viscosity:
        // the plant's T_visc/|Δω| over ab_scenario(4) is 0.60 / 0.16 / 0.10 N·m·s/rad on K1 at
        // 20 / 80 / 110 °C oil, 0.182-0.184 after this factor at its surface temperature
        assert_eq!(shear_factor(B_V_T_REF), 1.0);
        assert_eq!(shear_factor(f64::NAN), 1.0);
        let (mu_330, _) = crate::estimation::friction_model::oil_viscosity(330.0);
        let (mu_ref, _) = crate::estimation::friction_model::oil_viscosity(B_V_T_REF);
        assert!((shear_factor(330.0) - mu_330 / mu_ref).abs() < 1e-15);
        assert!(shear_factor(330.0) > 2.5 && shear_factor(410.0) < 0.6);
        let mut t_prev = f64::INFINITY;
        for t in (300..=430).step_by(10) {
            let f = shear_factor(f64::from(t));
            assert!(f < t_prev && f > 0.0, "{t}");
            t_prev = f;
        }
        let th = FrictionParams {
            b_v: 0.11,
            ..FrictionParams::default()
        };
        let hot = th.at_surface(400.0);
        assert!((hot.b_v - 0.11 * shear_factor(400.0)).abs() < 1e-15);
        assert_eq!((hot.mu_s, hot.mu_k, hot.mu_v), (th.mu_s, th.mu_k, th.mu_v));
    }

    #[test]
    fn stribeck_limits_and_slope() {
        let th = FrictionParams::default();
        assert!((th.mu(0.0) - th.mu_s).abs() < 1e-15);
        // far above ω_st the exponential is gone: μ_k + μ_v s
        assert!((th.mu(300.0) - (th.mu_k + th.mu_v * 300.0)).abs() < 1e-12);
        // healthy set: positive slope everywhere
        assert!(th.mu(5.0) > th.mu(1.0) && th.mu(50.0) > th.mu(5.0));
    }

    #[test]
    fn pressure_inverses_round_trip_the_static_model() {
        let c = ClutchGeom {
            n_f: 8.0,
            r_m: 0.0983,
            a_p: 6.0e-3,
            p_kp: 1.53e5,
            c_cf: 2.347e-3,
            t_pulse: 0.06,
        };
        let th = FrictionParams {
            b_v: 0.05,
            ..FrictionParams::default()
        };
        for (t, s) in [(10.0, 100.0), (150.0, 30.0), (200.0, 2.0)] {
            let p = c.pressure_for(&th, t, s);
            assert!((c.capacity(&th, p, s) - t).abs() < 1e-9 * t);
        }
        let p = c.pressure_for_locked(&th, 120.0);
        assert!((c.capacity_locked(&th, p) - 120.0).abs() < 1e-9);
        // plant-model §4.6 derived value: static gain N_s μ r_eff A_p = 56.6 N·m/bar at μ 0.12
        let gain: f64 = 8.0 * 0.12 * 0.0983 * 6.0e-3 * 1e5;
        assert!((gain - 56.6).abs() < 0.05, "{gain}");
        assert_eq!(c.pressure_for(&th, -5.0, 10.0), c.p_kp);
    }

    #[test]
    fn a_clutch_closing_its_slip_counts_on_no_static_rise() {
        let c = ClutchGeom {
            n_f: 6.0,
            r_m: 0.0835,
            a_p: 6.0e-3,
            p_kp: 0.95e5,
            c_cf: 0.0,
            t_pulse: 0.08,
        };
        // healthy set (μ rises with slip): the closing inverse is the slipping one
        let healthy = FrictionParams {
            b_v: 0.1,
            ..FrictionParams::default()
        };
        for s in [0.0, 1.0, 4.9, 5.0, 20.0, 200.0] {
            let a = c.pressure_for_closing(&healthy, 150.0, s, 5.0);
            assert_eq!(a, c.pressure_for(&healthy, 150.0, s), "{s}");
        }
        // aged set (plant-model §4.6: μ_s 0.135 > μ_k 0.115): within the last 5 rad/s the
        // pressure stays at μ(5)'s instead of falling along the rise toward μ_s
        let aged = FrictionParams {
            mu_s: 0.135,
            mu_k: 0.115,
            ..healthy
        };
        let mu5 = aged.mu(5.0);
        for s in [0.0, 0.5, 2.0, 4.99] {
            let a = c.pressure_for_closing(&aged, 150.0, s, 5.0);
            let contact = 150.0 - aged.b_v * s;
            let want = c.p_kp + contact / (c.n_f * c.r_m * c.a_p * mu5);
            assert!((a - want).abs() < 1e-9 * want, "{s}: {a} vs {want}");
            assert!(a > c.pressure_for(&aged, 150.0, s), "{s}");
        }
        for s in [5.0, 20.0, 200.0] {
            let a = c.pressure_for_closing(&aged, 150.0, s, 5.0);
            assert_eq!(a, c.pressure_for(&aged, 150.0, s), "{s}");
        }
    }

    #[test]
    fn driveline_values_from_the_spec() {
        let d = Driveline::default();
        // plant-model §4.1: 4514 rpm in 3rd at 100 km/h
        let w_w = (100.0 / 3.6) / d.r_w;
        let n3 = d.engine_speed_in(3, w_w) * 30.0 / std::f64::consts::PI;
        assert!((n3 - 4514.0).abs() < 2.0, "{n3}");
        assert_eq!(shaft_of(1), Some(0));
        assert_eq!(shaft_of(REVERSE), Some(0));
        assert_eq!(shaft_of(6), Some(1));
        assert_eq!(shaft_of(0), None);
        let j = d.j_w_star(1, 2);
        assert!((j - (149.3 + 14.049f64.powi(2) * 0.01 + 8.319f64.powi(2) * 0.008)).abs() < 1e-9);
        // road load at 100 km/h: r_w (m g f_r + ½ ρ C_d A v²)
        let v: f64 = 100.0 / 3.6;
        let expect = 0.31 * (1500.0 * 9.81 * 0.011 + 0.5 * 1.2 * 0.32 * 2.22 * v * v);
        assert!((d.road_load(v) - expect).abs() < 1e-6 * expect);
    }
}

//! Clutch torque reconstruction (the regression output `y`) — estimation-and-control.md §3.3,
//! with the controller's own engine torque estimate `T̂_e` (§3.2).
//!
//! * `T̂_e` from the **nominal** mean-value engine model of plant-model §3.3 driven by the
//!   measured manifold pressure `p_m`, engine speed `ω_e` and the commanded spark advance σ:
//!   speed-density air flow `ṁ_cyl = η_v p_m V_d ω_e/(4π R T_m)`, `η_v = η_ω(n)·η_p(p_m)`;
//!   λ = 1 fuel feed-forward `ṁ_fi = ṁ_cyl/AFR_s` through the wall-wetting film
//!   (`ṁ_ff = X ṁ_fi − m_ff/τ_f`, `ṁ_f,cyl = (1−X)ṁ_fi + m_ff/τ_f`); burned fuel
//!   `ṁ_b = min(ṁ_f,cyl, ṁ_cyl/AFR_s)`; lagged gross torque
//!   `Ṫ_ig = (η_ig Q_LHV ṁ_b/ω_e − T_ig)/τ_ip`, `τ_ip = Δθ_ip/ω_e`; spark efficiency
//!   `η_σ = 1 − c_σ(σ − σ_MBT)²`; friction/pumping `T_fp = V_d/(4π)[fmep(n) + p_ex − p_m]`;
//!   `T̂_e = η_σ T_ig − T_fp − T_acc`. Oil-pump load (plant-model §6.1)
//!   `T_pump = D_p p_L/(2π η_hm) + T_p0 tanh(ω_e)` from the line-pressure sensor.
//! * Drum side `y_in = T̂_e − T_pump − J_e ω̂̇_e − T̂_c,j` (the open clutch j's drag, signed).
//! * Hub side `y_out = J_k ω̂̇_k + [(J_v + R_j² J_j) ω̂̇_w + T̂_L − R_j T̂_c,j]/R_k`.
//! * Fused `y = w_in y_in + (1 − w_in) y_out`.
//!
//! All constants are nominal copies of plant-spec values (controller parameters, §5.5).

/// Nominal engine-model constants (plant-model §3.5) for `T̂_e`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EngineNominal {
    pub v_d: f64,
    pub r_c: f64,
    pub r_gas: f64,
    pub t_m: f64,
    pub p_ex: f64,
    pub a0: f64,
    pub a1: f64,
    pub a2: f64,
    pub afr_s: f64,
    pub q_lhv: f64,
    pub eta_ig: f64,
    pub c_sigma: f64,
    pub x_wall: f64,
    pub dtheta_ip: f64,
    pub w_stall: f64,
    pub t_acc: f64,
    pub kappa: f64,
    pub p_amb: f64,
    /// pump displacement [m³/rev], efficiency, drag [N·m] (plant-model §6.1)
    pub d_p: f64,
    pub eta_hm: f64,
    pub t_p0: f64,
}

impl Default for EngineNominal {
    fn default() -> Self {
        EngineNominal {
            v_d: 1.984e-3,
            r_c: 10.5,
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
            x_wall: 0.30,
            dtheta_ip: 2.0 * std::f64::consts::PI,
            w_stall: 40.0,
            t_acc: 5.0,
            kappa: 1.4,
            p_amb: 101_325.0,
            d_p: 16e-6,
            eta_hm: 0.85,
            t_p0: 0.5,
        }
    }
}

impl EngineNominal {
    /// Cylinder air mass flow [kg/s] (speed-density).
    pub fn air_flow(&self, p_m: f64, w_e: f64) -> f64 {
        if w_e <= 0.0 || p_m <= 0.0 {
            return 0.0;
        }
        let n = w_e * 60.0 / (2.0 * std::f64::consts::PI * 1000.0);
        let eta_w = self.a0 + self.a1 * n + self.a2 * n * n;
        let eta_p = (self.r_c - (self.p_ex / p_m).powf(1.0 / self.kappa)) / (self.r_c - 1.0);
        (eta_w * eta_p).max(0.0) * p_m * self.v_d * w_e
            / (4.0 * std::f64::consts::PI * self.r_gas * self.t_m)
    }
    /// Spark efficiency η_σ at advance `sigma` [deg].
    pub fn spark_eff(&self, sigma: f64, p_m: f64, w_e: f64) -> f64 {
        let n = w_e * 60.0 / (2.0 * std::f64::consts::PI * 1000.0);
        let s_mbt = (20.0 + 4.0 * n - 10.0 * p_m / self.p_amb).clamp(10.0, 45.0);
        (1.0 - self.c_sigma * (sigma - s_mbt).powi(2)).max(0.0)
    }
    /// Friction + pumping torque [N·m].
    pub fn friction_pumping(&self, p_m: f64, w_e: f64) -> f64 {
        let n = w_e * 60.0 / (2.0 * std::f64::consts::PI * 1000.0);
        let fmep = (0.55 + 0.06 * n + 0.025 * n * n) * 1e5;
        self.v_d / (4.0 * std::f64::consts::PI) * (fmep + self.p_ex - p_m) * (w_e / 1e-3).tanh()
    }
    /// Oil-pump torque [N·m] from the line pressure `p_l` [Pa].
    pub fn pump_torque(&self, p_l: f64, w_e: f64) -> f64 {
        self.d_p * p_l / (2.0 * std::f64::consts::PI * self.eta_hm) + self.t_p0 * w_e.tanh()
    }
}

/// Causal `T̂_e` estimator (wall-wetting film and induction lag as states). Allocation-free.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EngineTorqueEstimator {
    pub nominal: EngineNominal,
    m_ff: f64,
    t_lag: f64,
    initialized: bool,
}

impl EngineTorqueEstimator {
    pub fn new(nominal: EngineNominal) -> Self {
        EngineTorqueEstimator {
            nominal,
            m_ff: 0.0,
            t_lag: 0.0,
            initialized: false,
        }
    }

    /// Brake torque estimate at this sample, then advances the lags by `h` [s]
    /// (exact exponential steps for the two first-order lags, inputs held over `h`).
    pub fn update(&mut self, p_m: f64, w_e: f64, spark_deg: f64, h: f64) -> f64 {
        let e = &self.nominal;
        let n = w_e * 60.0 / (2.0 * std::f64::consts::PI * 1000.0);
        let m_cyl = e.air_flow(p_m, w_e);
        let m_fi = m_cyl / e.afr_s;
        let tau_f = (0.35 - 0.05 * n).max(0.05);
        let m_ff_ss = e.x_wall * m_fi * tau_f;
        let wm = w_e.max(e.w_stall);
        if !self.initialized {
            self.m_ff = m_ff_ss;
        }
        let m_fc = (1.0 - e.x_wall) * m_fi + self.m_ff / tau_f;
        let m_b = m_fc.min(m_cyl / e.afr_s);
        let t_target = if w_e > e.w_stall {
            e.eta_ig * e.q_lhv * m_b / wm
        } else {
            0.0
        };
        if !self.initialized {
            self.t_lag = t_target;
            self.initialized = true;
        }
        let t_e =
            e.spark_eff(spark_deg, p_m, w_e) * self.t_lag - e.friction_pumping(p_m, w_e) - e.t_acc;
        self.m_ff = m_ff_ss + (self.m_ff - m_ff_ss) * (-h / tau_f).exp();
        let tau_ip = e.dtheta_ip / wm;
        self.t_lag = t_target + (self.t_lag - t_target) * (-h / tau_ip).exp();
        t_e
    }

    /// `(m_ff, T_ig,lag, initialized)` for serialization.
    pub fn state(&self) -> [f64; 3] {
        [
            self.m_ff,
            self.t_lag,
            if self.initialized { 1.0 } else { 0.0 },
        ]
    }
    pub fn set_state(&mut self, s: [f64; 3]) {
        self.m_ff = s[0];
        self.t_lag = s[1];
        self.initialized = s[2] != 0.0;
    }
}

/// Nominal driveline constants for the reconstruction (§2.1, §3.3, plant-model §4.2/§5.4).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DrivelineNominal {
    pub j_e: f64,
    pub j_1: f64,
    pub j_2: f64,
    pub j_v: f64,
    pub r_w: f64,
    /// test mass for the rolling resistance (plant-model §5.4 `m`) [kg]
    pub mass: f64,
    pub c_rr: f64,
    pub v_rr: f64,
    pub rho_cd_a: f64,
    /// overall ratios 1..6 and R (`R_g`)
    pub ratios: [f64; 7],
}

impl Default for DrivelineNominal {
    fn default() -> Self {
        DrivelineNominal {
            j_e: 0.20,
            j_1: 0.010,
            j_2: 0.008,
            j_v: 149.3,
            r_w: 0.31,
            mass: 1500.0,
            c_rr: 0.011,
            v_rr: 0.05,
            rho_cd_a: 1.20 * 0.32 * 2.22,
            ratios: [14.049, 8.319, 5.275, 3.660, 2.866, 2.371, -12.503],
        }
    }
}

impl DrivelineNominal {
    /// Road load at the `ω_w` axis, level road [N·m].
    pub fn road_load(&self, w_w: f64) -> f64 {
        let v = self.r_w * w_w;
        self.r_w
            * (self.mass * 9.81 * self.c_rr * (v / self.v_rr).tanh()
                + 0.5 * self.rho_cd_a * v * v.abs())
    }
    /// Ratio `R_g` of gear `g` (1..6, −1 = R); `None` for neutral/unknown.
    pub fn ratio(&self, gear: i32) -> Option<f64> {
        match gear {
            1..=6 => Some(self.ratios[(gear - 1) as usize]),
            -1 => Some(self.ratios[6]),
            _ => None,
        }
    }
}

/// Drum-side reconstruction `y_in = T̂_e − T_pump − J_e ω̇_e − T̂_c,j`.
#[inline]
pub fn y_drum(t_e: f64, t_pump: f64, j_e: f64, dw_e: f64, t_other: f64) -> f64 {
    t_e - t_pump - j_e * dw_e - t_other
}

/// Hub-side reconstruction
/// `y_out = J_k ω̇_k + [(J_v + R_j² J_j) ω̇_w + T_L − R_j T̂_c,j]/R_k` (`r_j = 0` if shaft j is neutral).
#[allow(clippy::too_many_arguments)]
#[inline]
pub fn y_hub(
    j_k: f64,
    dw_k: f64,
    r_k: f64,
    j_v: f64,
    r_j: f64,
    j_j: f64,
    dw_w: f64,
    t_load: f64,
    t_other: f64,
) -> f64 {
    j_k * dw_k + ((j_v + r_j * r_j * j_j) * dw_w + t_load - r_j * t_other) / r_k
}

/// Fusion `y = w_in y_in + (1 − w_in) y_out`.
#[inline]
pub fn y_fused(w_in: f64, y_in: f64, y_out: f64) -> f64 {
    w_in * y_in + (1.0 - w_in) * y_out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steady_engine_torque_matches_closed_form() {
        // Constant p_m and ω: the lags settle; T̂_e = η_σ η_ig Q ṁ_cyl/(AFR ω) − T_fp − T_acc.
        let e = EngineNominal::default();
        let mut est = EngineTorqueEstimator::new(e);
        let (p_m, w, s) = (0.8e5, 250.0, 20.0);
        let mut t = 0.0;
        for _ in 0..5000 {
            t = est.update(p_m, w, s, 1e-3);
        }
        let n = w * 60.0 / (2.0 * std::f64::consts::PI * 1000.0);
        let eta_v =
            (0.84 + 0.062 * n - 0.0066 * n * n) * (10.5 - (1.05e5f64 / p_m).powf(1.0 / 1.4)) / 9.5;
        let m_cyl = eta_v * p_m * 1.984e-3 * w / (4.0 * std::f64::consts::PI * 287.0 * 305.0);
        let s_mbt = (20.0 + 4.0 * n - 10.0 * p_m / 101325.0).clamp(10.0, 45.0);
        let eta_s = 1.0 - 4.5e-4 * (s - s_mbt).powi(2);
        let fmep = (0.55 + 0.06 * n + 0.025 * n * n) * 1e5;
        let t_fp = 1.984e-3 / (4.0 * std::f64::consts::PI) * (fmep + 1.05e5 - p_m);
        let want = eta_s * 0.41 * 43e6 * m_cyl / 14.7 / w - t_fp - 5.0;
        assert!(
            (t - want).abs() < 1e-9 * want.abs().max(1.0),
            "{t} vs {want}"
        );
    }

    #[test]
    fn wall_wetting_lean_dip_after_pressure_step() {
        // A p_m step: the film fills first, so the burned fuel (and torque) lags the air:
        // immediately after the step T_target ∝ (1 − X) of the new fuel demand + old film.
        let e = EngineNominal::default();
        let mut est = EngineTorqueEstimator::new(e);
        for _ in 0..5000 {
            est.update(0.5e5, 200.0, 20.0, 1e-3);
        }
        let t_ss_new = {
            let mut s2 = EngineTorqueEstimator::new(e);
            let mut t = 0.0;
            for _ in 0..8000 {
                t = s2.update(0.9e5, 200.0, 20.0, 1e-3);
            }
            t
        };
        let mut t_after = 0.0;
        for _ in 0..100 {
            t_after = est.update(0.9e5, 200.0, 20.0, 1e-3);
        }
        assert!(t_after < t_ss_new - 5.0, "{t_after} vs {t_ss_new}");
        for _ in 0..8000 {
            t_after = est.update(0.9e5, 200.0, 20.0, 1e-3);
        }
        assert!((t_after - t_ss_new).abs() < 1e-6);
    }

    #[test]
    fn drum_and_hub_balances() {
        // Synthetic rigid driveline: clutch torque T_c through gear R_k into J_v with load.
        let d = DrivelineNominal::default();
        let (t_c, t_e, t_p) = (150.0, 180.0, 4.0);
        let dw_e = (t_e - t_p - t_c) / d.j_e;
        assert!((y_drum(t_e, t_p, d.j_e, dw_e, 0.0) - t_c).abs() < 1e-12);
        let r = d.ratios[0];
        let w_w = 5.0;
        let tl = d.road_load(w_w);
        // (J_v + R² J_1) ω̇_w = R T_c − T_L
        let dw_w = (r * t_c - tl) / (d.j_v + r * r * d.j_1);
        let y = y_hub(d.j_1, r * dw_w, r, d.j_v, 0.0, 0.0, dw_w, tl, 0.0);
        assert!((y - t_c).abs() < 1e-9, "{y}");
        assert!((y_fused(0.7, 10.0, 20.0) - 13.0).abs() < 1e-12);
        // road load at 100 km/h: 490.8 N (plant-model §5.4 derived) × r_w
        let w100 = 100.0 / 3.6 / d.r_w;
        assert!((d.road_load(w100) / d.r_w - 490.8).abs() < 0.5);
        assert_eq!(d.ratio(0), None);
        assert_eq!(d.ratio(-1), Some(-12.503));
    }
}

//! The controller's engine torque estimate T̂_e and spark-retard map (estimation-and-control
//! §4.4 (b), §5.1 `eng_p_man`), a nominal copy of the mean-value engine of plant-model §3.3
//! evaluated in steady state from the measured manifold pressure p_m and speed ω_e:
//!   η_v = (a0 + a1 n + a2 n²) (r_c − (p_ex/p_m)^{1/κ})/(r_c − 1),   n in krpm
//!   T_ig = η_ig Q_LHV η_v p_m V_d / (4π R T_m AFR_s)        (ṁ_cyl/ω_e of speed-density)
//!   T_ind = η_σ T_ig,  η_σ = 1 − c_σ Δσ²  (Δσ retard below MBT)
//!   T_fp = V_d/(4π) [fmep(n) + p_ex − p_m],  fmep = fmep0 + fmep1 n + fmep2 n²
//!   T̂_e = T_ind − T_fp − T_acc − T_pump,  T_pump = D_p p_L/(2π η_hm) + T_p0
//!   σ_MBT = clamp(20 + 4n − 10 p_m/p_amb, 10, 45) deg
//! The induction-to-power delay is the plant's first-order lag over Δθ_ip = 2π of crank
//! angle, τ_ip = Δθ_ip/ω_e, applied to T_ig ([`EngineModel::lag_indicated`]); the wall film
//! is ignored.
//!
//! The throttle (for a power-on upshift's torque intervention, the steady state only): the
//! plate angle that holds a manifold pressure p_m at ω_e, from the plant's nominal throttle
//!   ṁ_th = C_d A_th(α) p_amb/sqrt(R T_amb) Ψ(p_m/p_amb) = ṁ_cyl = T_ig ω_e AFR_s/(η_ig Q_LHV),
//!   A_th = πD²/4 [1 − cos(α_0 + α)/cos α_0] + A_leak.

use std::f64::consts::PI;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EngineModel {
    pub v_d: f64,
    pub r_c: f64,
    pub t_m: f64,
    pub p_ex: f64,
    pub a0: f64,
    pub a1: f64,
    pub a2: f64,
    pub eta_ig: f64,
    pub q_lhv: f64,
    pub afr_s: f64,
    pub r_gas: f64,
    pub kappa: f64,
    pub c_sigma: f64,
    pub fmep0: f64,
    pub fmep1: f64,
    pub fmep2: f64,
    pub t_acc: f64,
    pub p_amb: f64,
    pub pump_d: f64,
    pub pump_eta: f64,
    pub pump_t0: f64,
    /// Throttle bore D [m], closed-plate angle α_0 [rad], leak area [m²], discharge
    /// coefficient [-], ambient temperature [K] (plant-model §3.3's nominal throttle).
    pub d_th: f64,
    pub alpha_0: f64,
    pub a_leak: f64,
    pub c_d_th: f64,
    pub t_amb: f64,
}

impl Default for EngineModel {
    fn default() -> Self {
        EngineModel {
            v_d: 1.984e-3,
            r_c: 10.5,
            t_m: 305.0,
            p_ex: 1.05e5,
            a0: 0.84,
            a1: 0.062,
            a2: -0.0066,
            eta_ig: 0.41,
            q_lhv: 43.0e6,
            afr_s: 14.7,
            r_gas: 287.0,
            kappa: 1.4,
            c_sigma: 4.5e-4,
            fmep0: 0.55e5,
            fmep1: 0.06e5,
            fmep2: 0.025e5,
            t_acc: 5.0,
            p_amb: 101_325.0,
            pump_d: 16e-6,
            pump_eta: 0.85,
            pump_t0: 0.5,
            d_th: 0.056,
            alpha_0: 7.0_f64.to_radians(),
            a_leak: 2.0e-6,
            c_d_th: 0.80,
            t_amb: 298.0,
        }
    }
}

fn krpm(w: f64) -> f64 {
    w * 60.0 / (2.0 * PI * 1000.0)
}

impl EngineModel {
    /// Gross indicated torque at MBT, T_ig(p_m, ω_e) [N·m].
    #[must_use]
    pub fn indicated_mbt(&self, p_m: f64, w: f64) -> f64 {
        if p_m <= 0.0 || w <= 0.0 {
            return 0.0;
        }
        let n = krpm(w);
        let eta_w = self.a0 + self.a1 * n + self.a2 * n * n;
        let eta_p =
            ((self.r_c - (self.p_ex / p_m).powf(1.0 / self.kappa)) / (self.r_c - 1.0)).max(0.0);
        self.eta_ig * self.q_lhv * eta_w * eta_p * p_m * self.v_d
            / (4.0 * PI * self.r_gas * self.t_m * self.afr_s)
    }

    /// Friction and pumping torque T_fp [N·m].
    #[must_use]
    pub fn friction_pumping(&self, p_m: f64, w: f64) -> f64 {
        let n = krpm(w.max(0.0));
        let fmep = self.fmep0 + self.fmep1 * n + self.fmep2 * n * n;
        self.v_d / (4.0 * PI) * (fmep + self.p_ex - p_m)
    }

    /// Oil-pump torque at line pressure `p_line` [N·m].
    #[must_use]
    pub fn pump_torque(&self, p_line: f64) -> f64 {
        self.pump_d * p_line.max(0.0) / (2.0 * PI * self.pump_eta) + self.pump_t0
    }

    /// Spark efficiency at a retard `retard_deg` below MBT.
    #[must_use]
    pub fn spark_efficiency(&self, retard_deg: f64) -> f64 {
        (1.0 - self.c_sigma * retard_deg * retard_deg).max(0.0)
    }

    /// T̂_e: net torque at the crank (after accessories and the oil pump).
    #[must_use]
    pub fn torque(&self, p_m: f64, w: f64, retard_deg: f64, p_line: f64) -> f64 {
        self.torque_from(self.indicated_mbt(p_m, w), p_m, w, retard_deg, p_line)
    }

    /// T̂_e from a (lagged) gross indicated torque `t_ig`.
    #[must_use]
    pub fn torque_from(&self, t_ig: f64, p_m: f64, w: f64, retard_deg: f64, p_line: f64) -> f64 {
        self.spark_efficiency(retard_deg) * t_ig
            - self.friction_pumping(p_m, w)
            - self.t_acc
            - self.pump_torque(p_line)
    }

    /// One step `h` of the induction-to-power lag T_ig,lag' = (T_ig − T_ig,lag)/τ_ip,
    /// τ_ip = 2π/max(ω_e, 40 rad/s), exact for a held input.
    #[must_use]
    pub fn lag_indicated(&self, t_lag: f64, p_m: f64, w: f64, h: f64) -> f64 {
        let tau = 2.0 * PI / w.max(40.0);
        t_lag + (1.0 - (-h / tau).exp()) * (self.indicated_mbt(p_m, w) - t_lag)
    }

    /// σ_MBT(n, p_m) [deg BTDC], the controller's nominal MBT table.
    #[must_use]
    pub fn sigma_mbt(&self, p_m: f64, w: f64) -> f64 {
        (20.0 + 4.0 * krpm(w) - 10.0 * p_m / self.p_amb).clamp(10.0, 45.0)
    }

    /// Retard [deg] that removes `dt` of indicated torque (η = 1 − dt/T_ig), limited
    /// to `max_deg`.
    #[must_use]
    pub fn retard_for(&self, dt: f64, p_m: f64, w: f64, max_deg: f64) -> f64 {
        let t_ig = self.indicated_mbt(p_m, w);
        if dt <= 0.0 || t_ig <= 1.0 || self.c_sigma <= 0.0 {
            return 0.0;
        }
        let loss = (dt / t_ig).min(1.0);
        (loss / self.c_sigma).sqrt().min(max_deg)
    }

    /// The manifold pressure [Pa] at which T̂_e at MBT is `t` at ω_e = `w` (bisection on
    /// [`Self::torque`] without retard, which rises with p_m), within [0.1 bar, `p_max`].
    #[must_use]
    pub fn p_man_for_torque(&self, t: f64, w: f64, p_line: f64, p_max: f64) -> f64 {
        let (mut lo, mut hi) = (0.1e5_f64.min(p_max), p_max);
        if self.torque(hi, w, 0.0, p_line) <= t {
            return hi;
        }
        if self.torque(lo, w, 0.0, p_line) >= t {
            return lo;
        }
        for _ in 0..40 {
            let mid = 0.5 * (lo + hi);
            if self.torque(mid, w, 0.0, p_line) < t {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        0.5 * (lo + hi)
    }

    /// The throttle angle [rad] that holds the manifold at `p_m` at ω_e = `w` in steady state
    /// (throttle flow = cylinder flow), within [0, `alpha_max`]; `alpha_max` where p_m is at
    /// ambient or above (no opening holds it there).
    #[must_use]
    pub fn throttle_for(&self, p_m: f64, w: f64, alpha_max: f64) -> f64 {
        let k = self.kappa;
        let pi = p_m / self.p_amb;
        let pi_cr = (2.0 / (k + 1.0)).powf(k / (k - 1.0));
        let psi = if pi >= 0.999 {
            return alpha_max;
        } else if pi <= pi_cr {
            (k * (2.0 / (k + 1.0)).powf((k + 1.0) / (k - 1.0))).sqrt()
        } else {
            (2.0 * k / (k - 1.0) * (pi.powf(2.0 / k) - pi.powf((k + 1.0) / k)).max(0.0)).sqrt()
        };
        let m_cyl = self.indicated_mbt(p_m, w) * w * self.afr_s / (self.eta_ig * self.q_lhv);
        let per_area = self.c_d_th * self.p_amb / (self.r_gas * self.t_amb).sqrt() * psi;
        let bore = 0.25 * PI * self.d_th * self.d_th;
        let fraction = (m_cyl / per_area.max(1e-12) - self.a_leak) / bore;
        if fraction >= 1.0 {
            return alpha_max;
        }
        let c = (self.alpha_0.cos() * (1.0 - fraction.max(0.0))).clamp(-1.0, 1.0);
        (c.acos() - self.alpha_0).clamp(0.0, alpha_max)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rpm(n: f64) -> f64 {
        n * PI / 30.0
    }

    #[test]
    fn wot_torque_matches_the_plant_reference_table() {
        // plant-model §3.7: p_m 0.97 bar at WOT, MBT, T_acc included, pump not included
        let e = EngineModel::default();
        for (n, t_ref) in [
            (1000.0, 170.4),
            (2000.0, 177.1),
            (3000.0, 180.2),
            (6000.0, 168.4),
        ] {
            let t = e.torque(0.97e5, rpm(n), 0.0, 0.0) + e.pump_t0;
            assert!((t - t_ref).abs() < 0.2, "{n} rpm: {t} vs {t_ref}");
        }
    }

    #[test]
    fn idle_friction_and_spark_model() {
        let e = EngineModel::default();
        // plant-model §3.7: friction + pumping ≈ 22.9 N·m at 750 rpm, 0.21 bar
        assert!((e.friction_pumping(0.21e5, rpm(750.0)) - 22.9).abs() < 0.1);
        // ≈ 4.5 % at 10°, 18 % at 20° from MBT
        assert!((e.spark_efficiency(10.0) - 0.955).abs() < 1e-12);
        assert!((e.spark_efficiency(20.0) - 0.82).abs() < 1e-12);
        // retard inverse
        let (pm, w) = (0.6e5, rpm(2500.0));
        let t_ig = e.indicated_mbt(pm, w);
        let d = e.retard_for(0.1 * t_ig, pm, w, 30.0);
        assert!((1.0 - e.spark_efficiency(d) - 0.1).abs() < 1e-12);
        assert_eq!(e.retard_for(0.9 * t_ig, pm, w, 30.0), 30.0);
        // induction lag: one time constant 2π/ω_e after a step, 1 − 1/e of the way
        let w = rpm(1500.0);
        let tau = 2.0 * PI / w;
        let n = (tau / 1e-5).round() as usize;
        let mut lag = 0.0;
        for _ in 0..n {
            lag = e.lag_indicated(lag, 0.9e5, w, 1e-5);
        }
        let full = e.indicated_mbt(0.9e5, w);
        assert!(
            (lag / full - (1.0 - (-1.0f64).exp())).abs() < 2e-3,
            "{}",
            lag / full
        );
        // MBT table at 2000 rpm, 0.5 bar: 20 + 8 − 10·0.5/1.01325
        assert!((e.sigma_mbt(0.5 * 101_325.0, rpm(2000.0)) - 23.0).abs() < 1e-9);
    }
}

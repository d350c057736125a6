//! Feedback loops (estimation-and-control §4.4): clutch slip PI on the slipping clutch,
//! engine-speed loop through spark (reductions only) and throttle (both ways), and the
//! idle-speed PI of §4.10.
//!   e = y − y*,  u = K_p e + I,  İ = K_i e + (u_sat − u)/T_t,   T_t = √(K_p/K_i)
//! (back-calculation anti-windup; the integrator also stops when the caller freezes it).
//! Slip loop: ΔT_fb = PI(ω_e − ω_e*) [N·m of clutch torque]; ΔP_fb = ΔT_fb / (n_f R_m A_p μ̂)
//! in the sequencer (loop gain invariant to the friction level).
//! Spark: ΔT_spark = K_p,sp (ω_e − ω_e*) + ΔT_red,ff, limited to [0, T_red,max].

use crate::persist_fields;

/// PI controller with saturation and back-calculation anti-windup.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Pi {
    pub integ: f64,
}
persist_fields!(Pi { integ });

impl Pi {
    /// Output for error `e`, limited to [lo, hi]. `freeze` stops the integrator.
    #[allow(clippy::too_many_arguments)]
    pub fn update(
        &mut self,
        kp: f64,
        ki: f64,
        e: f64,
        lo: f64,
        hi: f64,
        h: f64,
        freeze: bool,
    ) -> f64 {
        let u = kp * e + self.integ;
        let u_sat = u.clamp(lo, hi);
        if !freeze && ki > 0.0 {
            let tt = if kp > 0.0 { (kp / ki).sqrt() } else { 1.0 };
            self.integ += h * (ki * e + (u_sat - u) / tt);
        }
        u_sat
    }

    pub fn reset(&mut self) {
        self.integ = 0.0;
    }
}

/// Spark torque reduction request [N·m] (≥ 0, ≤ `max`).
#[must_use]
pub fn spark_reduction(kp_sp: f64, w_e: f64, w_ref: f64, t_red_ff: f64, max: f64) -> f64 {
    (kp_sp * (w_e - w_ref) + t_red_ff).clamp(0.0, max.max(0.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pi_closes_on_an_integrator_plant_with_the_spec_tuning() {
        // slip dynamics ≈ integrator 1/J_e (§4.4 (a)); K_p = J_e ω_c, K_i = K_p ω_c/5
        let (j_e, wc): (f64, f64) = (0.2, 20.0);
        let (kp, ki) = (j_e * wc, j_e * wc * wc / 5.0);
        assert!((kp - 4.0).abs() < 1e-12 && (ki - 16.0).abs() < 1e-12);
        let mut pi = Pi::default();
        let (h, mut y, target, dist) = (1e-3, 0.0, 10.0, 30.0);
        for _ in 0..3000 {
            // plant: J ẏ = dist − u  (u = clutch torque pulling the slip down)
            let u = pi.update(kp, ki, y - target, -1e4, 1e4, h, false);
            y += h * (dist - u) / j_e;
        }
        assert!((y - target).abs() < 1e-3, "{y}");
        assert!((pi.integ - dist).abs() < 1e-2);
    }

    #[test]
    fn anti_windup_bounds_the_integrator() {
        let mut pi = Pi::default();
        for _ in 0..10_000 {
            pi.update(4.0, 16.0, 100.0, 0.0, 50.0, 1e-3, false);
        }
        // back-calculation: steady state where K_i e = (u − u_sat)/T_t
        let tt = (4.0f64 / 16.0).sqrt();
        let expect = 50.0 - 4.0 * 100.0 + 16.0 * 100.0 * tt;
        assert!((pi.integ - expect).abs() < 1e-6, "{}", pi.integ);
        let before = pi.integ;
        pi.update(4.0, 16.0, 1.0, 0.0, 50.0, 1e-3, true);
        assert_eq!(pi.integ, before);
        assert_eq!(spark_reduction(1.0, 200.0, 190.0, 5.0, 12.0), 12.0);
        assert_eq!(spark_reduction(1.0, 180.0, 190.0, 5.0, 12.0), 0.0);
    }
}

//! Accuracy quantification — estimation-and-control.md §3.10.
//!
//! * parameter error `e_p = (p̂ − p_true)/p_true · 100 %` (absolute error for μ_v);
//! * curve error `e_μ = RMS_s(μ̂(s) − μ_true(s))/mean_s μ_true(s)` on 100 log-spaced points of
//!   `[s_min,obs, s_max,obs]`;
//! * slope-sign agreement `sgn(dμ̂/ds) = sgn(dμ_true/ds)` at 5, 20, 50 rad/s where
//!   `|dμ_true/ds| > 1e-4 s/rad`;
//! * torque-reconstruction NRMSE `RMS(y − T_true)/RMS(T_true)`.

use super::stribeck::log_space;

/// Relative parameter error in percent.
pub fn rel_error_pct(estimate: f64, truth: f64) -> f64 {
    (estimate - truth) / truth * 100.0
}

/// Curve error `e_μ` (fraction, not %) over `[s_lo, s_hi]` with `n` log-spaced points.
pub fn curve_error(
    mu_hat: impl Fn(f64) -> f64,
    mu_true: impl Fn(f64) -> f64,
    s_lo: f64,
    s_hi: f64,
    n: usize,
) -> f64 {
    let s = log_space(s_lo, s_hi, n);
    let m = s.len() as f64;
    let rms = (s
        .iter()
        .map(|&x| (mu_hat(x) - mu_true(x)).powi(2))
        .sum::<f64>()
        / m)
        .sqrt();
    let mean = s.iter().map(|&x| mu_true(x)).sum::<f64>() / m;
    rms / mean
}

/// Slope-sign agreement at the points `s_pts`; points where `|dμ_true/ds| ≤ tol` are skipped.
/// Returns `(agreeing, compared)`.
pub fn slope_sign_agreement(
    dmu_hat: impl Fn(f64) -> f64,
    dmu_true: impl Fn(f64) -> f64,
    s_pts: &[f64],
    tol: f64,
) -> (usize, usize) {
    let mut agree = 0;
    let mut n = 0;
    for &s in s_pts {
        let dt = dmu_true(s);
        if dt.abs() > tol {
            n += 1;
            if dmu_hat(s).signum() == dt.signum() {
                agree += 1;
            }
        }
    }
    (agree, n)
}

/// `RMS(y − t)/RMS(t)`.
pub fn nrmse(y: &[f64], t: &[f64]) -> f64 {
    let n = y.len().min(t.len()) as f64;
    let e = (y.iter().zip(t).map(|(a, b)| (a - b).powi(2)).sum::<f64>() / n).sqrt();
    let r = (t.iter().map(|b| b * b).sum::<f64>() / n).sqrt();
    e / r
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimation::stribeck::StribeckParams;

    #[test]
    fn closed_forms() {
        assert!((rel_error_pct(0.102, 0.1) - 2.0).abs() < 1e-12);
        // constant offset c on a constant curve m: e_μ = c/m
        assert!((curve_error(|_| 0.103, |_| 0.1, 1.0, 100.0, 100) - 0.03).abs() < 1e-12);
        // NRMSE of y = 1.05 t is 0.05
        let t: Vec<f64> = (1..100).map(|i| i as f64).collect();
        let y: Vec<f64> = t.iter().map(|v| 1.05 * v).collect();
        assert!((nrmse(&y, &t) - 0.05).abs() < 1e-12);
    }

    #[test]
    fn slope_signs_of_healthy_vs_aged() {
        let h = StribeckParams::healthy();
        let a = StribeckParams {
            mu_s: 0.135,
            mu_k: 0.115,
            ..h
        };
        let pts = [5.0, 20.0, 50.0];
        // healthy at 50 rad/s: dμ/ds ≈ 5.6e-5 (below the 1e-4 tolerance, skipped)
        assert_eq!(
            slope_sign_agreement(|s| h.dmu_ds(s), |s| h.dmu_ds(s), &pts, 1e-4),
            (2, 2)
        );
        // aged: at 50 rad/s dμ/ds = −0.02/8·e^{−6.25} + 5e-5 ≈ 4.5e-5 (< tol, skipped)
        let (agree, n) = slope_sign_agreement(|s| h.dmu_ds(s), |s| a.dmu_ds(s), &pts, 1e-4);
        assert_eq!(agree, 0);
        assert_eq!(n, 2);
    }
}

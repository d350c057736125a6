//! Offline batch least squares — estimation-and-control.md §3.6/§3.7.
//!
//! `y = Φ θ + e`. Columns are scaled to unit RMS (`Φ_s = Φ D⁻¹`, `D = diag(rms_j)`), the
//! scaled problem is solved by QR (Householder, nalgebra), and `θ = D⁻¹ θ_s`.
//! Quality: residual RMS `σ̂ = √(|r|²/(N − p))`, 1-σ standard errors from `σ̂² (ΦᵀΦ)⁻¹`,
//! the condition number `κ = λ_max/λ_min` of the scaled information matrix `Φ_sᵀΦ_s/N`
//! and its smallest eigenvalue `λ_min` (§3.9 item 2).

use nalgebra::{DMatrix, DVector, SymmetricEigen};

use super::EstimError;

/// Result of a scaled least-squares solve.
#[derive(Debug, Clone, PartialEq)]
pub struct LsResult {
    /// parameters in the original units
    pub theta: DVector<f64>,
    /// 1-σ standard errors (original units)
    pub std_err: DVector<f64>,
    /// residual RMS `√(|r|²/N)`
    pub resid_rms: f64,
    /// `σ̂ = √(|r|²/(N − p))`
    pub sigma: f64,
    /// condition number of `Φ_sᵀΦ_s/N`
    pub cond: f64,
    /// smallest eigenvalue of `Φ_sᵀΦ_s/N`
    pub lambda_min: f64,
    /// column RMS scale factors
    pub scales: DVector<f64>,
    /// number of samples
    pub n: usize,
    /// residual sum of squares
    pub rss: f64,
}

/// Eigen-extremes `(λ_min, λ_max)` of the scaled information matrix `Φ_sᵀΦ_s/N`.
pub fn scaled_information_extremes(
    phi: &DMatrix<f64>,
) -> Result<(f64, f64, DVector<f64>), EstimError> {
    let (n, p) = phi.shape();
    if n == 0 || p == 0 {
        return Err(EstimError::TooFewSamples {
            needed: 1,
            got: n,
            what: "least squares".into(),
        });
    }
    let scales = DVector::from_fn(p, |j, _| (phi.column(j).norm_squared() / n as f64).sqrt());
    if scales.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
        return Err(EstimError::Singular(
            "a regressor column is identically zero".into(),
        ));
    }
    let mut ps = phi.clone();
    for j in 0..p {
        let s = scales[j];
        ps.column_mut(j).iter_mut().for_each(|v| *v /= s);
    }
    let info = ps.transpose() * &ps / n as f64;
    let eig = SymmetricEigen::new(info);
    let lmin = eig.eigenvalues.min();
    let lmax = eig.eigenvalues.max();
    Ok((lmin, lmax, scales))
}

/// Solves `min |Φθ − y|` with unit-RMS column scaling. Needs `N > p`.
pub fn solve(phi: &DMatrix<f64>, y: &DVector<f64>) -> Result<LsResult, EstimError> {
    let (n, p) = phi.shape();
    if y.len() != n {
        return Err(EstimError::Config(format!(
            "regressor rows {n} != outputs {}",
            y.len()
        )));
    }
    if n <= p {
        return Err(EstimError::TooFewSamples {
            needed: p + 1,
            got: n,
            what: "least squares".into(),
        });
    }
    let (lmin, lmax, scales) = scaled_information_extremes(phi)?;
    if lmin.is_nan() || lmin <= 1e-14 * lmax {
        return Err(EstimError::Singular(format!(
            "information matrix is rank deficient (λ_min/λ_max = {:e})",
            lmin / lmax
        )));
    }
    let mut ps = phi.clone();
    for j in 0..p {
        let s = scales[j];
        ps.column_mut(j).iter_mut().for_each(|v| *v /= s);
    }
    let qr = ps.clone().qr();
    let qty = qr.q().transpose() * y;
    let r = qr.r();
    let theta_s = r
        .solve_upper_triangular(&qty)
        .ok_or_else(|| EstimError::Singular("QR back substitution".into()))?;
    let resid = y - &ps * &theta_s;
    let rss = resid.norm_squared();
    let sigma2 = rss / (n - p) as f64;
    // (Φ_sᵀΦ_s)⁻¹ = R⁻¹R⁻ᵀ
    let rinv = r
        .clone()
        .try_inverse()
        .ok_or_else(|| EstimError::Singular("R not invertible".into()))?;
    let cov_s = &rinv * rinv.transpose();
    let theta = DVector::from_fn(p, |j, _| theta_s[j] / scales[j]);
    let std_err = DVector::from_fn(p, |j, _| {
        (sigma2 * cov_s[(j, j)]).max(0.0).sqrt() / scales[j]
    });
    Ok(LsResult {
        theta,
        std_err,
        resid_rms: (rss / n as f64).sqrt(),
        sigma: sigma2.sqrt(),
        cond: lmax / lmin,
        lambda_min: lmin,
        scales,
        n,
        rss,
    })
}

/// The columns of `phi` listed in `keep` (the reduced model drops columns).
/// Variance inflation of a mean or regression coefficient by the serial correlation of the
/// residuals `r`: `1 + 2 Σ_k ρ(k)`, summed over the initial positive sequence of the sample
/// autocorrelation `ρ` (Geyer's truncation); at least 1. White residuals give 1; residuals of
/// smoothed noise (a window of `N` samples) about `N`.
pub fn variance_inflation(r: &[f64]) -> f64 {
    let n = r.len();
    if n < 3 {
        return 1.0;
    }
    let mean = r.iter().sum::<f64>() / n as f64;
    let c0: f64 = r.iter().map(|v| (v - mean).powi(2)).sum();
    if c0 <= 0.0 {
        return 1.0;
    }
    let mut vif = 1.0;
    for k in 1..n / 2 {
        let ck: f64 = (0..n - k).map(|i| (r[i] - mean) * (r[i + k] - mean)).sum();
        let rho = ck / c0;
        if rho <= 0.0 {
            break;
        }
        vif += 2.0 * rho;
    }
    vif.max(1.0)
}

pub fn select_columns(phi: &DMatrix<f64>, keep: &[usize]) -> DMatrix<f64> {
    DMatrix::from_fn(phi.nrows(), keep.len(), |i, j| phi[(i, keep[j])])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimation::test_util::Gauss;

    #[test]
    fn variance_inflation_of_white_and_smoothed_noise() {
        // white noise: 1; a moving average of N white samples: ρ(k) = 1 − k/N, so
        // 1 + 2 Σ_{k<N} (1 − k/N) = N
        let mut g = Gauss::new(11);
        let white: Vec<f64> = (0..100_000).map(|_| g.next()).collect();
        let v1 = variance_inflation(&white);
        assert!((v1 - 1.0).abs() < 0.05, "{v1}");
        let n = 21;
        let ma: Vec<f64> = white
            .windows(n)
            .map(|w| w.iter().sum::<f64>() / n as f64)
            .collect();
        let v21 = variance_inflation(&ma);
        assert!((v21 / n as f64 - 1.0).abs() < 0.1, "{v21}");
        assert_eq!(variance_inflation(&[1.0, 1.0, 1.0]), 1.0);
    }

    #[test]
    fn exact_recovery_on_clean_data() {
        // y = 2 x1 − 3e-4 x2 + 5e3 x3 with very different column scales
        let n = 200;
        let phi = DMatrix::from_fn(n, 3, |i, j| {
            let t = i as f64 / n as f64;
            match j {
                0 => 1.0 + t,
                1 => 1e3 * (3.0 * t).sin(),
                _ => 1e-4 * t * t,
            }
        });
        let truth = DVector::from_vec(vec![2.0, -3e-4, 5e3]);
        let y = &phi * &truth;
        let r = solve(&phi, &y).unwrap();
        for j in 0..3 {
            assert!(
                (r.theta[j] / truth[j] - 1.0).abs() < 1e-9,
                "{j}: {}",
                r.theta[j]
            );
        }
        assert!(r.resid_rms < 1e-9);
    }

    #[test]
    fn noisy_standard_errors_match_monte_carlo() {
        // Line fit y = a + b t + noise σ: closed-form se(b) = σ/√(Σ(t − t̄)²).
        let n = 500;
        let sigma = 0.2;
        let t: Vec<f64> = (0..n).map(|i| i as f64 / n as f64).collect();
        let phi = DMatrix::from_fn(n, 2, |i, j| if j == 0 { 1.0 } else { t[i] });
        let tm = t.iter().sum::<f64>() / n as f64;
        let sxx: f64 = t.iter().map(|v| (v - tm).powi(2)).sum();
        let se_b = sigma / sxx.sqrt();
        let mut g = Gauss::new(11);
        let mut bs = Vec::new();
        let mut ses = Vec::new();
        for _ in 0..200 {
            let y = DVector::from_fn(n, |i, _| 1.0 + 2.0 * t[i] + sigma * g.next());
            let r = solve(&phi, &y).unwrap();
            bs.push(r.theta[1]);
            ses.push(r.std_err[1]);
        }
        let mb = bs.iter().sum::<f64>() / 200.0;
        let sd = (bs.iter().map(|b| (b - mb).powi(2)).sum::<f64>() / 199.0).sqrt();
        let mse = ses.iter().sum::<f64>() / 200.0;
        assert!((mb - 2.0).abs() < 4.0 * se_b / (200f64).sqrt());
        assert!((sd / se_b - 1.0).abs() < 0.15, "MC sd {sd} vs {se_b}");
        assert!((mse / se_b - 1.0).abs() < 0.05, "reported {mse} vs {se_b}");
    }

    #[test]
    fn condition_number_of_scaled_information_closed_form() {
        // Two unit-RMS columns with correlation ρ: eigenvalues 1 ± ρ, κ = (1+ρ)/(1−ρ).
        let n = 1000;
        let rho: f64 = 0.9;
        let phi = DMatrix::from_fn(n, 2, |i, j| {
            let a = (i as f64 * 0.37).sin() * 2f64.sqrt();
            let b = (i as f64 * 0.37).cos() * 2f64.sqrt();
            if j == 0 {
                a
            } else {
                rho * a + (1.0 - rho * rho).sqrt() * b
            }
        });
        let (lmin, lmax, _) = scaled_information_extremes(&phi).unwrap();
        let k = lmax / lmin;
        let want = (1.0 + rho) / (1.0 - rho);
        assert!((k / want - 1.0).abs() < 0.02, "{k} vs {want}");
    }

    #[test]
    fn rejects_degenerate_problems() {
        let phi = DMatrix::from_fn(10, 2, |i, _| i as f64); // identical columns
        let y = DVector::from_fn(10, |i, _| i as f64);
        assert!(matches!(solve(&phi, &y), Err(EstimError::Singular(_))));
        let phi = DMatrix::from_fn(2, 2, |i, j| (i + j) as f64);
        assert!(matches!(
            solve(&phi, &DVector::zeros(2)),
            Err(EstimError::TooFewSamples { .. })
        ));
        let z = DMatrix::zeros(10, 1);
        assert!(solve(&z, &DVector::zeros(10)).is_err());
    }
}

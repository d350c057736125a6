//! Persistence of excitation and identifiability — estimation-and-control.md §3.9.
//!
//! An estimate is accepted only if all hold on its samples:
//! 1. slip coverage: ≥ `min_bins` (3) of `n_bins` (5) log-spaced bins of `[s_min, s_max]`
//!    (`[1, 200]` rad/s) hold ≥ `min_per_bin` (20) samples, and `s_max,obs/s_min,obs ≥ 10`;
//! 2. `λ_min(Φ_sᵀΦ_s/N) ≥ α_PE` (1e-3) and `κ ≤ κ_max` (1e4) on the scaled regressors;
//! 3. `std(F_c)/mean(F_c) ≥ 0.05` if μ_v and b_v are both separated (else reduced model);
//! 4. residual RMS ≤ 5 % of mean |y|.

use super::stribeck::{log_space, FrictionSample};

/// Thresholds of §3.9.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PeConfig {
    pub s_min: f64,
    pub s_max: f64,
    pub n_bins: usize,
    pub min_per_bin: usize,
    pub min_bins: usize,
    pub min_ratio: f64,
    pub alpha_pe: f64,
    pub kappa_max: f64,
    pub f_var_min: f64,
    pub resid_max_rel: f64,
}

impl Default for PeConfig {
    fn default() -> Self {
        PeConfig {
            s_min: 1.0,
            s_max: 200.0,
            n_bins: 5,
            min_per_bin: 20,
            min_bins: 3,
            min_ratio: 10.0,
            alpha_pe: 1e-3,
            kappa_max: 1e4,
            f_var_min: 0.05,
            resid_max_rel: 0.05,
        }
    }
}

impl PeConfig {
    /// Item 1 for the §3.6 reduced model with the shape held and μ_s, μ_v tied to μ_k where
    /// the data do not determine them: the level μ_k needs one slip bin with `min_per_bin`
    /// samples, not a sweep (μ_v is tied where the slip range is short); items 2-4 unchanged.
    #[must_use]
    pub fn for_reduced(&self) -> Self {
        PeConfig {
            min_bins: 1,
            min_ratio: 1.0,
            ..*self
        }
    }
}

/// Slip-coverage part of the check (usable before any fit).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Coverage {
    /// bin edges (`n_bins + 1`)
    pub edges: Vec<f64>,
    /// samples per bin
    pub counts: Vec<usize>,
    pub s_min_obs: f64,
    pub s_max_obs: f64,
    /// `std(F)/mean(F)`
    pub f_variation: f64,
}

impl Coverage {
    pub fn of(samples: &[FrictionSample], cfg: &PeConfig) -> Self {
        let edges = log_space(cfg.s_min, cfg.s_max, cfg.n_bins + 1);
        let mut counts = vec![0; cfg.n_bins];
        let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
        for x in samples {
            lo = lo.min(x.s);
            hi = hi.max(x.s);
            for b in 0..cfg.n_bins {
                let last = b + 1 == cfg.n_bins;
                if x.s >= edges[b] && (x.s < edges[b + 1] || (last && x.s <= edges[b + 1])) {
                    counts[b] += 1;
                }
            }
        }
        let n = samples.len().max(1) as f64;
        let mf = samples.iter().map(|x| x.f).sum::<f64>() / n;
        let sf = (samples.iter().map(|x| (x.f - mf).powi(2)).sum::<f64>() / n).sqrt();
        Coverage {
            edges,
            counts,
            s_min_obs: lo,
            s_max_obs: hi,
            f_variation: if mf > 0.0 { sf / mf } else { 0.0 },
        }
    }
    /// Bins with at least `min_per_bin` samples.
    pub fn filled_bins(&self, cfg: &PeConfig) -> usize {
        self.counts
            .iter()
            .filter(|&&c| c >= cfg.min_per_bin)
            .count()
    }
    /// Item 1 failures (empty when the coverage passes).
    pub fn failures(&self, cfg: &PeConfig) -> Vec<String> {
        let mut f = Vec::new();
        let filled = self.filled_bins(cfg);
        if filled < cfg.min_bins {
            f.push(format!(
                "slip coverage: {filled} of {} slip bins in [{}, {}] rad/s hold >= {} samples (need {}); counts {:?}",
                cfg.n_bins, cfg.s_min, cfg.s_max, cfg.min_per_bin, cfg.min_bins, self.counts
            ));
        }
        let ratio = if self.s_min_obs > 0.0 {
            self.s_max_obs / self.s_min_obs
        } else {
            0.0
        };
        if ratio.is_nan() || ratio < cfg.min_ratio {
            f.push(format!(
                "slip range {:.3}..{:.3} rad/s spans a ratio {ratio:.2} < {}",
                self.s_min_obs, self.s_max_obs, cfg.min_ratio
            ));
        }
        f
    }
}

/// Full acceptance report.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PeReport {
    pub coverage: Coverage,
    pub lambda_min: f64,
    pub cond: f64,
    pub resid_rel: f64,
    /// reasons for rejection (empty = accepted)
    pub failures: Vec<String>,
}

impl PeReport {
    pub fn accepted(&self) -> bool {
        self.failures.is_empty()
    }
}

/// Evaluates items 1–4 given the fit's conditioning and residual; `reduced` tells whether the
/// fit already dropped μ_v (then item 3 does not apply).
pub fn check(
    samples: &[FrictionSample],
    lambda_min: f64,
    cond: f64,
    resid_rms: f64,
    reduced: bool,
    cfg: &PeConfig,
) -> PeReport {
    let coverage = Coverage::of(samples, cfg);
    let mut failures = coverage.failures(cfg);
    if lambda_min.is_nan() || lambda_min < cfg.alpha_pe {
        failures.push(format!(
            "λ_min of the scaled information matrix {lambda_min:.3e} < α_PE = {:.1e}",
            cfg.alpha_pe
        ));
    }
    if cond.is_nan() || cond > cfg.kappa_max {
        failures.push(format!(
            "condition number {cond:.3e} > κ_max = {:.1e}",
            cfg.kappa_max
        ));
    }
    if !reduced && coverage.f_variation < cfg.f_var_min {
        failures.push(format!(
            "contact force variation {:.3} < {} with μ_v and b_v both estimated",
            coverage.f_variation, cfg.f_var_min
        ));
    }
    let n = samples.len().max(1) as f64;
    let mean_y = samples.iter().map(|x| x.y.abs()).sum::<f64>() / n;
    let resid_rel = if mean_y > 0.0 {
        resid_rms / mean_y
    } else {
        f64::INFINITY
    };
    if resid_rel.is_nan() || resid_rel > cfg.resid_max_rel {
        failures.push(format!(
            "residual RMS {:.1} % of mean |y| > {:.1} %",
            resid_rel * 100.0,
            cfg.resid_max_rel * 100.0
        ));
    }
    PeReport {
        coverage,
        lambda_min,
        cond,
        resid_rel,
        failures,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn samples(s: impl Iterator<Item = f64>, f: impl Fn(f64) -> f64) -> Vec<FrictionSample> {
        s.map(|s| FrictionSample {
            s,
            f: f(s),
            g: 0.3,
            y: 100.0,
            a: 0.0,
        })
        .collect()
    }

    #[test]
    fn full_sweep_passes_coverage() {
        // 1000 samples log-uniform over 1..100 rad/s; bins of 1..200 have the log width
        // ln(200)/5: the first four hold 1000·ln(200)/(5 ln 100) ≈ 230 each, the last
        // (69.3..200) only 1000·ln(100/69.3)/ln(100) ≈ 80.
        let x = samples((0..1000).map(|i| 100f64.powf(i as f64 / 999.0)), |s| {
            1000.0 + 10.0 * s
        });
        let c = Coverage::of(&x, &PeConfig::default());
        assert_eq!(c.filled_bins(&PeConfig::default()), 5);
        let first = 1000.0 * 200f64.ln() / (5.0 * 100f64.ln());
        let last = 1000.0 * (100.0 / 200f64.powf(0.8)).ln() / 100f64.ln();
        for b in 0..4 {
            assert!((c.counts[b] as f64 - first).abs() <= 2.0, "{:?}", c.counts);
        }
        assert!((c.counts[4] as f64 - last).abs() <= 2.0, "{:?}", c.counts);
        assert!(c.failures(&PeConfig::default()).is_empty());
        let r = check(&x, 0.01, 100.0, 1.0, false, &PeConfig::default());
        assert!(r.accepted(), "{:?}", r.failures);
    }

    #[test]
    fn refuses_poor_data() {
        let cfg = PeConfig::default();
        // narrow slip (40..60 rad/s): one bin, ratio 1.5
        let x = samples((0..500).map(|i| 40.0 + 20.0 * i as f64 / 499.0), |_| 1000.0);
        let r = check(&x, 0.01, 100.0, 1.0, true, &cfg);
        assert!(!r.accepted());
        assert_eq!(r.failures.len(), 2, "{:?}", r.failures);
        // good coverage but poor conditioning / λ_min / residual / F variation
        let x = samples((0..1000).map(|i| 100f64.powf(i as f64 / 999.0)), |_| 1000.0);
        let r = check(&x, 1e-5, 1e5, 10.0, false, &cfg);
        assert_eq!(r.failures.len(), 4, "{:?}", r.failures);
        // too few samples per bin
        let x = samples((0..40).map(|i| 100f64.powf(i as f64 / 39.0)), |s| {
            1000.0 + 10.0 * s
        });
        assert!(!Coverage::of(&x, &cfg).failures(&cfg).is_empty());
    }
}

//! Stribeck friction curve and its separable fit — estimation-and-control.md (2.4), §3.6,
//! §3.7 step 3.
//!
//! `μ(s) = μ_k + (μ_s − μ_k) e^{−(s/ω_st)^δ} + μ_v s`, `s = |Δω|`.
//! Sample model (contact regime): `y_i = F_i μ(s_i) + κ_v g_i s_i`, with `F_i = n_f R_m F_c,i`
//! and `g_i` the viscous gain of the film model (so `b_v = κ_v g`, N·m·s/rad).
//! For fixed `(ω_st, δ)` this is linear:
//! `φ_i = [F_i(1 − E_i), F_i E_i, F_i s_i, g_i s_i]`, `θ = [μ_k, μ_s, μ_v, κ_v]`.
//! Fit: a grid `ω_st ∈ [0.5, 50]` (24 log-spaced points) × `δ ∈ {1, 2}`, scaled LS per grid
//! point, then bounded Levenberg–Marquardt on all parameters from the grid minimum
//! (`0.02 ≤ μ_k, μ_s ≤ 0.3`, `0.1 ≤ ω_st ≤ 100`, `0.5 ≤ δ ≤ 3`, `|μ_v| ≤ 1e-3 s/rad`).
//! Reduced model (§3.6): when the scaled information matrix has `κ > κ_max`, `μ_v` is held at 0.
//! Held parameters ([`FitConfig::hold_shape`], [`FitConfig::ties`]): the shape `(ω_st, δ)` held
//! at given values (the grid is that one point, the fit is linear in the rest), and μ_s or μ_v
//! tied to μ_k at given ratios (`μ_s = r_s μ_k`: the μ_k column becomes `F(1 − E) + r_s F E`),
//! for data that do not determine them (no low-slip samples, a narrow slip range).
//! Optionally ([`FitConfig::extra_linear`]) one more linear term `c a_i` is fitted jointly
//! (the offline estimator's engine-inertia correction, `a_i` the sign-corrected engine
//! acceleration, `c = ΔJ_e`).
//! Deterministic: no random restarts.

use nalgebra::{DMatrix, DVector};

use super::batch::{self, LsResult};
use super::EstimError;

/// Friction parameter set `θ_f` (2.4) plus the viscous multiplier of §3.5.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StribeckParams {
    pub mu_s: f64,
    pub mu_k: f64,
    /// Stribeck speed [rad/s]
    pub w_st: f64,
    pub delta: f64,
    /// viscous friction slope [s/rad]
    pub mu_v: f64,
    /// viscous-torque multiplier `κ_v` (1 = nominal film model)
    pub kappa_v: f64,
}

impl StribeckParams {
    /// Friction coefficient at slip speed magnitude `s` [rad/s].
    #[inline]
    pub fn mu(&self, s: f64) -> f64 {
        let s = s.abs();
        self.mu_k
            + (self.mu_s - self.mu_k) * (-(s / self.w_st).powf(self.delta)).exp()
            + self.mu_v * s
    }
    /// `dμ/ds`.
    pub fn dmu_ds(&self, s: f64) -> f64 {
        let s = s.abs().max(1e-12);
        let x = (s / self.w_st).powf(self.delta);
        -(self.mu_s - self.mu_k) * (-x).exp() * self.delta * x / s + self.mu_v
    }
    /// The plant's healthy set (plant-model §4.6), the nominal `θ_nom`.
    pub fn healthy() -> Self {
        StribeckParams {
            mu_s: 0.100,
            mu_k: 0.125,
            w_st: 8.0,
            delta: 1.0,
            mu_v: 5e-5,
            kappa_v: 1.0,
        }
    }
    /// As an array `[μ_k, μ_s, μ_v, κ_v, ω_st, δ]` (the LM ordering).
    pub fn to_array(&self) -> [f64; 6] {
        [
            self.mu_k,
            self.mu_s,
            self.mu_v,
            self.kappa_v,
            self.w_st,
            self.delta,
        ]
    }
    pub fn from_array(a: [f64; 6]) -> Self {
        StribeckParams {
            mu_k: a[0],
            mu_s: a[1],
            mu_v: a[2],
            kappa_v: a[3],
            w_st: a[4],
            delta: a[5],
        }
    }
}

/// One contact-regime sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrictionSample {
    /// slip magnitude `s = |Δω|` [rad/s]
    pub s: f64,
    /// normal-force lever `F = n_f R_m F_c` [N·m]
    pub f: f64,
    /// viscous gain `g` [N·m·s/rad]
    pub g: f64,
    /// torque magnitude (sign-corrected `y`) [N·m]
    pub y: f64,
    /// extra linear regressor of [`FitConfig::extra_linear`] (0 where unused)
    pub a: f64,
}

/// Regressor `φ = [F(1 − E), F E, F s, g s]` for fixed shape `(ω_st, δ)`.
#[inline]
pub fn regressor(x: &FrictionSample, w_st: f64, delta: f64) -> [f64; 4] {
    let e = (-(x.s / w_st).powf(delta)).exp();
    [x.f * (1.0 - e), x.f * e, x.f * x.s, x.g * x.s]
}

/// Parameters tied to μ_k (§3.6 reduced model): `μ_s = r_s μ_k`, `μ_v = r_v μ_k` where set.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Ties {
    pub mu_s: Option<f64>,
    pub mu_v: Option<f64>,
}

impl Ties {
    /// `φ` with the tied columns folded into the μ_k column (the tied columns themselves
    /// are then not regressors).
    #[inline]
    pub fn fold(&self, mut phi: [f64; 4]) -> [f64; 4] {
        phi[0] += self.mu_s.map_or(0.0, |r| r * phi[1]) + self.mu_v.map_or(0.0, |r| r * phi[2]);
        phi
    }
    /// The tied values from μ_k: `p[1] = r_s p[0]`, `p[2] = r_v p[0]` (LM ordering).
    fn apply(&self, p: &mut [f64]) {
        if let Some(r) = self.mu_s {
            p[1] = r * p[0];
        }
        if let Some(r) = self.mu_v {
            p[2] = r * p[0];
        }
    }
    /// The ratios of `t` (to its μ_k) for the parameters tied in `self`.
    #[must_use]
    pub fn ratios_of(tie_s: bool, tie_v: bool, t: &StribeckParams) -> Self {
        Ties {
            mu_s: tie_s.then(|| t.mu_s / t.mu_k),
            mu_v: tie_v.then(|| t.mu_v / t.mu_k),
        }
    }
}

/// Fit configuration (§3.6, §3.7).
#[derive(Debug, Clone, PartialEq)]
pub struct FitConfig {
    pub w_st_grid: Vec<f64>,
    pub deltas: Vec<f64>,
    pub kappa_max: f64,
    /// `Some(κ_v)`: hold the viscous multiplier (from the viscous pass); `None`: estimate it.
    pub kappa_v_fixed: Option<f64>,
    pub lm_max_iter: usize,
    /// use the reduced model (μ_v held at 0) regardless of the conditioning
    pub force_reduced: bool,
    /// hold δ at the grid's best value (set by [`fit`] itself when the free δ ends on a
    /// bound: the data do not determine the shape exponent, §3.9)
    pub hold_delta: bool,
    /// also fit the coefficient `c` of the samples' extra regressor `a` (unbounded):
    /// `y = F μ(s) + κ_v g s + c a`
    pub extra_linear: bool,
    /// hold `(ω_st, δ)` at these values (the grid is this one point; neither is estimated)
    pub hold_shape: Option<(f64, f64)>,
    /// μ_s / μ_v tied to μ_k (not estimated)
    pub ties: Ties,
    /// errors in the extra regressor: `(σ_a², c_0)` when `a` carries zero-mean noise `n_a` of
    /// variance `σ_a²` that also enters `y` as `−c_0 n_a` (an acceleration estimated from a
    /// noisy speed, `y` built with the nominal inertia `c_0`). Least squares would bias `c`
    /// towards `−c_0 σ_a² / var(a)`; the fit minimises the corrected cost
    /// `Σ r² − n σ_a² (c_0 + c)²` instead, whose stationary point is unbiased (corrected least
    /// squares for known noise variance)
    pub extra_eiv: Option<(f64, f64)>,
}

impl Default for FitConfig {
    fn default() -> Self {
        FitConfig {
            w_st_grid: log_space(0.5, 50.0, 24),
            deltas: vec![1.0, 2.0],
            kappa_max: 1e4,
            kappa_v_fixed: None,
            lm_max_iter: 200,
            force_reduced: false,
            hold_delta: false,
            extra_linear: false,
            extra_eiv: None,
            hold_shape: None,
            ties: Ties::default(),
        }
    }
}

/// `n` log-spaced points from `a` to `b` inclusive.
pub fn log_space(a: f64, b: f64, n: usize) -> Vec<f64> {
    if n < 2 {
        return vec![a];
    }
    (0..n)
        .map(|i| a * (b / a).powf(i as f64 / (n - 1) as f64))
        .collect()
}

/// Bounds `[lo, hi]` for `[μ_k, μ_s, μ_v, κ_v, ω_st, δ]` (§3.7 step 3; κ_v ours).
pub const LOWER: [f64; 6] = [0.02, 0.02, -1e-3, 0.0, 0.1, 0.5];
pub const UPPER: [f64; 6] = [0.3, 0.3, 1e-3, 10.0, 100.0, 3.0];

/// Names of the parameters in the LM ordering.
pub const NAMES: [&str; 6] = ["mu_k", "mu_s", "mu_v", "kappa_v", "w_st", "delta"];

impl FitResult {
    /// The fitted sample model `F μ(s) + κ_v g s + c a` (the extra term where fitted).
    pub fn predict(&self, x: &FrictionSample) -> f64 {
        let a = self.params.to_array();
        let c = self.extra.map_or(0.0, |e| e.0);
        model(&[a[0], a[1], a[2], a[3], a[4], a[5], c], x)
    }
    /// Active (estimated) or tied parameters that ended on a bound of [`LOWER`]/[`UPPER`]: the
    /// data did not determine them.
    pub fn at_bounds(&self) -> Vec<&'static str> {
        let a = self.params.to_array();
        let tied = [false, self.ties.mu_s.is_some(), self.ties.mu_v.is_some()];
        (0..6)
            .filter(|&i| {
                (self.active[i] || tied.get(i) == Some(&true))
                    && (a[i] <= LOWER[i] || a[i] >= UPPER[i])
            })
            .map(|i| NAMES[i])
            .collect()
    }
}

/// Result of the separable fit.
#[derive(Debug, Clone, PartialEq)]
pub struct FitResult {
    pub params: StribeckParams,
    /// 1-σ standard errors `[μ_k, μ_s, μ_v, κ_v, ω_st, δ]` (NaN where held or unidentifiable)
    pub std_err: [f64; 6],
    /// `μ_v` held at 0 (reduced model)
    pub reduced: bool,
    /// LS at the grid minimum (scaled conditioning, residual)
    pub grid_ls: LsResult,
    /// grid minimum `(ω_st, δ)`
    pub grid_best: (f64, f64),
    /// residual RMS after LM [N·m]
    pub resid_rms: f64,
    pub n: usize,
    pub lm_iterations: usize,
    /// which of `[μ_k, μ_s, μ_v, κ_v, ω_st, δ]` were estimated
    pub active: [bool; 6],
    /// `(c, 1-σ)` of the extra linear term when [`FitConfig::extra_linear`]
    pub extra: Option<(f64, f64)>,
    /// the ties of the fit ([`FitConfig::ties`])
    pub ties: Ties,
}

/// Regressor matrix at a fixed shape: the columns `cols` of [`regressor`] (tied columns folded
/// into the μ_k column by `ties`), and with `extra` the samples' extra regressor `a` as the
/// last column.
pub fn design_matrix(
    samples: &[FrictionSample],
    w_st: f64,
    delta: f64,
    cols: &[usize],
    extra: bool,
    ties: &Ties,
) -> DMatrix<f64> {
    let m = cols.len();
    DMatrix::from_fn(samples.len(), m + extra as usize, |i, j| {
        if j < m {
            ties.fold(regressor(&samples[i], w_st, delta))[cols[j]]
        } else {
            samples[i].a
        }
    })
}

/// The free linear columns of `cfg`: `[μ_k, μ_s, μ_v, κ_v]` without the tied ones and κ_v
/// where it is held.
pub fn free_columns(cfg: &FitConfig) -> Vec<usize> {
    (0..4)
        .filter(|&c| match c {
            1 => cfg.ties.mu_s.is_none(),
            2 => cfg.ties.mu_v.is_none(),
            3 => cfg.kappa_v_fixed.is_none(),
            _ => true,
        })
        .collect()
}

/// Linear LS at a fixed shape ([`design_matrix`]).
fn linear_at(
    samples: &[FrictionSample],
    w_st: f64,
    delta: f64,
    cols: &[usize],
    kv_fixed: Option<f64>,
    extra: bool,
    ties: &Ties,
) -> Result<LsResult, EstimError> {
    let n = samples.len();
    let phi = design_matrix(samples, w_st, delta, cols, extra, ties);
    let y = DVector::from_fn(n, |i, _| {
        let x = &samples[i];
        x.y - kv_fixed.map_or(0.0, |k| k * x.g * x.s)
    });
    batch::solve(&phi, &y)
}

/// Parameters of the LM: `[μ_k, μ_s, μ_v, κ_v, ω_st, δ, c]` (`c` of the extra term).
type P7 = [f64; 7];

fn stribeck_part(p: &P7) -> StribeckParams {
    StribeckParams::from_array([p[0], p[1], p[2], p[3], p[4], p[5]])
}

fn model(p: &P7, x: &FrictionSample) -> f64 {
    x.f * stribeck_part(p).mu(x.s) + p[3] * x.g * x.s + p[6] * x.a
}

fn jac_row(p: &P7, x: &FrictionSample) -> P7 {
    let (w, d) = (p[4], p[5]);
    let q = (x.s / w).powf(d);
    let e = (-q).exp();
    let dmu = p[1] - p[0];
    let de_dw = e * d * q / w;
    let de_dd = if x.s > 0.0 {
        -e * q * (x.s / w).ln()
    } else {
        0.0
    };
    [
        x.f * (1.0 - e),
        x.f * e,
        x.f * x.s,
        x.g * x.s,
        x.f * dmu * de_dw,
        x.f * dmu * de_dd,
        x.a,
    ]
}

fn cost(p: &P7, samples: &[FrictionSample]) -> f64 {
    samples.iter().map(|x| (x.y - model(p, x)).powi(2)).sum()
}

/// Separable (grid + LM) Stribeck fit to contact-regime samples.
pub fn fit(samples: &[FrictionSample], cfg: &FitConfig) -> Result<FitResult, EstimError> {
    let n = samples.len();
    if n < 20 {
        return Err(EstimError::TooFewSamples {
            needed: 20,
            got: n,
            what: "Stribeck fit (contact samples)".into(),
        });
    }
    if cfg.w_st_grid.is_empty() || cfg.deltas.is_empty() {
        return Err(EstimError::Config("empty Stribeck grid".into()));
    }
    let kv = cfg.kappa_v_fixed;
    let ties = cfg.ties;
    let full = free_columns(cfg);
    let reduced_cols: Vec<usize> = full.iter().copied().filter(|&c| c != 2).collect();
    let (w_grid, d_grid) = match cfg.hold_shape {
        Some((w, d)) => (vec![w], vec![d]),
        None => (cfg.w_st_grid.clone(), cfg.deltas.clone()),
    };
    let grid_search = |cols: &[usize]| -> Result<(LsResult, f64, f64), EstimError> {
        let mut best: Option<(LsResult, f64, f64)> = None;
        let mut last_err = None;
        for &d in &d_grid {
            for &w in &w_grid {
                match linear_at(samples, w, d, cols, kv, cfg.extra_linear, &ties) {
                    Ok(r) => {
                        if best.as_ref().map_or(true, |b| r.rss < b.0.rss) {
                            best = Some((r, w, d));
                        }
                    }
                    Err(e) => last_err = Some(e),
                }
            }
        }
        best.ok_or_else(|| {
            last_err.unwrap_or_else(|| EstimError::Singular("no grid point solvable".into()))
        })
    };
    // (a tied μ_v is not "reduced": it is not dropped but moves with μ_k)
    let mut reduced = cfg.force_reduced && ties.mu_v.is_none();
    let (ls, w0, d0) = match (reduced, grid_search(&full)) {
        (false, Ok(b)) if b.0.cond <= cfg.kappa_max => b,
        // μ_v tied: there is no column to drop
        (_, r) if ties.mu_v.is_some() => r?,
        _ => {
            reduced = true;
            grid_search(&reduced_cols)?
        }
    };
    if (reduced || ties.mu_v.is_some()) && ls.cond > cfg.kappa_max {
        return Err(EstimError::Excitation(format!(
            "reduced Stribeck model still ill-conditioned (κ = {:.3e} > κ_max = {:.1e})",
            ls.cond, cfg.kappa_max
        )));
    }
    // initial parameter vector from the grid LS
    let cols = if reduced { &reduced_cols } else { &full };
    let mut p: P7 = [0.0, 0.0, 0.0, kv.unwrap_or(0.0), w0, d0, 0.0];
    for (j, &c) in cols.iter().enumerate() {
        p[c] = ls.theta[j];
    }
    if cfg.extra_linear {
        p[6] = ls.theta[cols.len()];
    }
    let mut active = [true; 7];
    active[6] = cfg.extra_linear;
    if reduced {
        active[2] = false;
        p[2] = 0.0;
    }
    if kv.is_some() {
        active[3] = false;
    }
    if cfg.hold_delta || cfg.hold_shape.is_some() {
        active[5] = false;
    }
    if cfg.hold_shape.is_some() {
        active[4] = false;
    }
    active[1] &= ties.mu_s.is_none();
    active[2] &= ties.mu_v.is_none();
    for i in 0..6 {
        p[i] = p[i].clamp(LOWER[i], UPPER[i]);
    }
    ties.apply(&mut p);
    // bounded Levenberg–Marquardt (Marquardt diagonal scaling, projection onto the box; the
    // extra coefficient is unbounded)
    let bound = |i: usize, v: f64| {
        if i < 6 {
            v.clamp(LOWER[i], UPPER[i])
        } else {
            v
        }
    };
    let idx: Vec<usize> = (0..7).filter(|&i| active[i]).collect();
    let a = idx.len();
    // the errors-in-variables correction of the extra term: n σ_a² and c_0
    let eiv = match (cfg.extra_linear, cfg.extra_eiv) {
        (true, Some((var_a, c_0))) => Some((n as f64 * var_a, c_0)),
        _ => None,
    };
    let cost_c = |p: &P7| cost(p, samples) - eiv.map_or(0.0, |(nv, c_0)| nv * (c_0 + p[6]).powi(2));
    // Gauss–Newton normal equations (JᵀJ, Jᵀr) of the corrected cost
    let normal = |p: &P7| {
        let mut jtj = DMatrix::<f64>::zeros(a, a);
        let mut jtr = DVector::<f64>::zeros(a);
        for x in samples {
            let mut jr = jac_row(p, x);
            // a tied parameter moves with μ_k
            jr[0] += ties.mu_s.map_or(0.0, |r| r * jr[1]) + ties.mu_v.map_or(0.0, |r| r * jr[2]);
            let r = x.y - model(p, x);
            for (u, &iu) in idx.iter().enumerate() {
                jtr[u] += jr[iu] * r;
                for (v, &iv) in idx.iter().enumerate() {
                    jtj[(u, v)] += jr[iu] * jr[iv];
                }
            }
        }
        if let Some((nv, c_0)) = eiv {
            let u = a - 1; // the extra coefficient is the last active parameter
            jtj[(u, u)] -= nv;
            jtr[u] += nv * (c_0 + p[6]);
        }
        (jtj, jtr)
    };
    if let Some((nv, _)) = eiv {
        let saa: f64 = samples.iter().map(|x| x.a * x.a).sum();
        if saa <= 2.0 * nv {
            return Err(EstimError::Excitation(format!(
                "the extra regressor is dominated by its noise (Σa² = {saa:.3e}, n σ_a² = {nv:.3e})"
            )));
        }
    }
    let mut c0 = cost_c(&p);
    let mut lambda = 1e-3;
    let mut iters = 0;
    for it in 0..cfg.lm_max_iter {
        iters = it + 1;
        let (jtj, jtr) = normal(&p);
        let mut improved = false;
        for _ in 0..30 {
            let mut m = jtj.clone();
            for u in 0..a {
                m[(u, u)] += lambda * jtj[(u, u)].max(1e-300);
            }
            let Some(step) = m.cholesky().map(|c| c.solve(&jtr)) else {
                lambda *= 10.0;
                continue;
            };
            let mut pn = p;
            for (u, &iu) in idx.iter().enumerate() {
                pn[iu] = bound(iu, p[iu] + step[u]);
            }
            ties.apply(&mut pn);
            let c1 = cost_c(&pn);
            if c1 < c0 {
                let rel = (c0 - c1) / c0.max(1e-300);
                p = pn;
                c0 = c1;
                lambda = (lambda / 3.0).max(1e-12);
                improved = rel > 1e-13;
                break;
            }
            lambda *= 4.0;
        }
        if !improved {
            break;
        }
    }
    // μ_v on its bound: the data do not separate μ_v from μ_k/b_v (the bound, not the data,
    // fixes it) -> the reduced model of §3.6
    if !reduced && active[2] && (p[2] <= LOWER[2] || p[2] >= UPPER[2]) {
        let cfg_r = FitConfig {
            force_reduced: true,
            ..cfg.clone()
        };
        return fit(samples, &cfg_r);
    }
    // δ on its bound: the shape exponent is not determined by the data (§3.9: poorly excited
    // shape parameters are reported, the curve criterion decides) -> hold it at the grid's
    // δ ∈ {1, 2} and refit the rest
    if active[5] && (p[5] <= LOWER[5] || p[5] >= UPPER[5]) {
        let cfg_d = FitConfig {
            hold_delta: true,
            ..cfg.clone()
        };
        return fit(samples, &cfg_d);
    }
    // standard errors at the solution: σ̂² (JᵀJ)⁻¹ over the active parameters (σ̂² from the
    // raw residual, which carries the regressor noise too)
    let (jtj, _) = normal(&p);
    let rss = cost(&p, samples);
    let dof = (n.saturating_sub(a)).max(1) as f64;
    let sigma2 = rss / dof;
    let mut se7 = [f64::NAN; 7];
    let dscale = DVector::from_fn(a, |u, _| jtj[(u, u)].sqrt().max(1e-300));
    let scaled = DMatrix::from_fn(a, a, |u, v| jtj[(u, v)] / (dscale[u] * dscale[v]));
    if let Some(inv) = scaled.try_inverse() {
        for (u, &iu) in idx.iter().enumerate() {
            let var = sigma2 * inv[(u, u)] / (dscale[u] * dscale[u]);
            se7[iu] = if var >= 0.0 { var.sqrt() } else { f64::NAN };
        }
    }
    let mut std_err = [f64::NAN; 6];
    std_err.copy_from_slice(&se7[..6]);
    Ok(FitResult {
        params: stribeck_part(&p),
        std_err,
        reduced,
        grid_ls: ls,
        grid_best: (w0, d0),
        resid_rms: (rss / n as f64).sqrt(),
        n,
        lm_iterations: iters,
        active: [
            active[0], active[1], active[2], active[3], active[4], active[5],
        ],
        extra: cfg.extra_linear.then_some((p[6], se7[6])),
        ties,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimation::test_util::Gauss;

    /// Synthetic contact samples: an upshift-like sweep s: 100 → 1 rad/s with a pressure
    /// ramp (F varies independently of s) and a film-like viscous gain.
    fn synth(truth: &StribeckParams, noise: f64, seed: u64) -> Vec<FrictionSample> {
        let mut g = Gauss::new(seed);
        let n = 1200;
        (0..n)
            .map(|i| {
                let u = i as f64 / (n - 1) as f64;
                let s = 100.0 * (1.0 - u).powi(2) + 0.8;
                let f = 0.7865 * (800.0 + 1500.0 * u + 300.0 * (17.0 * u).sin());
                let gv = 0.3 + 0.1 * u;
                let y0 = f * truth.mu(s) + truth.kappa_v * gv * s;
                FrictionSample {
                    s,
                    f,
                    g: gv,
                    y: y0 + noise * g.next(),
                    a: 0.0,
                }
            })
            .collect()
    }

    #[test]
    fn mu_closed_form_and_slope() {
        let p = StribeckParams::healthy();
        assert!((p.mu(0.0) - 0.100).abs() < 1e-15);
        assert!((p.mu(8.0) - (0.125 - 0.025 * (-1f64).exp() + 5e-5 * 8.0)).abs() < 1e-15);
        let ds = 1e-5;
        for s in [2.0, 5.0, 20.0, 50.0] {
            let num = (p.mu(s + ds) - p.mu(s - ds)) / (2.0 * ds);
            assert!((p.dmu_ds(s) - num).abs() < 1e-8);
        }
    }

    #[test]
    fn delta_on_its_bound_is_held_at_the_grid_value() {
        // a shape steeper than the δ box allows (δ = 4 > 3): the free exponent ends on its
        // bound, so the fit holds δ at the grid's best value and refits the rest (§3.9:
        // reported, not refused); the curve still follows the data
        let truth = StribeckParams {
            mu_s: 0.10,
            mu_k: 0.125,
            w_st: 8.0,
            delta: 4.0,
            mu_v: 5e-5,
            kappa_v: 1.0,
        };
        let samples = synth(&truth, 0.0, 1);
        let r = fit(&samples, &FitConfig::default()).unwrap();
        assert!(!r.active[5] && r.std_err[5].is_nan(), "{r:?}");
        assert!(r.params.delta == 1.0 || r.params.delta == 2.0, "{r:?}");
        assert!(r.at_bounds().is_empty(), "{r:?}");
        let e = samples
            .iter()
            .map(|x| (r.params.mu(x.s) - truth.mu(x.s)) / truth.mu(x.s))
            .fold(0.0_f64, |a, v| a.max(v.abs()));
        assert!(e < 0.05, "{e}");
    }

    #[test]
    fn recovers_known_parameters_clean() {
        let truth = StribeckParams {
            mu_s: 0.10,
            mu_k: 0.125,
            w_st: 8.0,
            delta: 1.0,
            mu_v: 5e-5,
            kappa_v: 1.0,
        };
        let r = fit(&synth(&truth, 0.0, 1), &FitConfig::default()).unwrap();
        let p = r.params;
        assert!(!r.reduced);
        assert!((p.mu_k / truth.mu_k - 1.0).abs() < 1e-4, "{p:?}");
        assert!((p.mu_s / truth.mu_s - 1.0).abs() < 1e-3, "{p:?}");
        assert!((p.w_st / truth.w_st - 1.0).abs() < 1e-2, "{p:?}");
        assert!((p.mu_v - truth.mu_v).abs() < 1e-7, "{p:?}");
        assert!((p.kappa_v - 1.0).abs() < 1e-3, "{p:?}");
        assert!(r.resid_rms < 1e-6);
    }

    #[test]
    fn recovers_negative_slope_delta_two_noisy() {
        // aged-fluid-like set, δ = 2; torque noise 2 N·m (≈1 %)
        let truth = StribeckParams {
            mu_s: 0.135,
            mu_k: 0.115,
            w_st: 12.0,
            delta: 2.0,
            mu_v: 2e-5,
            kappa_v: 0.8,
        };
        let r = fit(&synth(&truth, 2.0, 5), &FitConfig::default()).unwrap();
        let p = r.params;
        assert!((p.mu_k / truth.mu_k - 1.0).abs() < 0.02, "{p:?}");
        assert!((p.mu_s / truth.mu_s - 1.0).abs() < 0.05, "{p:?}");
        assert!((p.w_st / truth.w_st - 1.0).abs() < 0.3, "{p:?}");
        // the standard errors cover the true values at 4σ
        assert!(
            (p.mu_k - truth.mu_k).abs() < 4.0 * r.std_err[0],
            "{:?}",
            r.std_err
        );
        assert!(
            (p.mu_s - truth.mu_s).abs() < 4.0 * r.std_err[1],
            "{:?}",
            r.std_err
        );
        for s in [5.0, 20.0, 50.0] {
            assert_eq!(p.dmu_ds(s).signum(), truth.dmu_ds(s).signum());
        }
    }

    #[test]
    fn extra_linear_term_is_fitted_jointly() {
        // an inertia-like error: y carries c·a with a an acceleration that is positive in the
        // first half (a launch) and negative in the second (an upshift), c = 0.02 kg·m²
        let truth = StribeckParams::healthy();
        let mut x = synth(&truth, 0.5, 3);
        let n = x.len();
        for (i, xi) in x.iter_mut().enumerate() {
            xi.a = if i < n / 2 {
                150.0 + 50.0 * (i as f64 * 0.05).sin()
            } else {
                -400.0 - 80.0 * (i as f64 * 0.03).cos()
            };
            xi.y += 0.02 * xi.a;
        }
        // ignored: the term biases the friction fit
        let plain = fit(&x, &FitConfig::default()).unwrap();
        assert!(plain.extra.is_none());
        let e_plain = (plain.params.mu_k / truth.mu_k - 1.0).abs();
        assert!(e_plain > 0.02, "{:?}", plain.params);
        // fitted: c recovered within its 4σ, the friction within the clean tolerances
        let cfg = FitConfig {
            extra_linear: true,
            ..FitConfig::default()
        };
        let r = fit(&x, &cfg).unwrap();
        let (c, se) = r.extra.unwrap();
        assert!(se > 0.0 && (c - 0.02).abs() < 4.0 * se, "c {c} ± {se}");
        assert!((c - 0.02).abs() < 1e-3, "c {c}");
        assert!(
            (r.params.mu_k / truth.mu_k - 1.0).abs() < 0.005,
            "{:?}",
            r.params
        );
        assert!(
            (r.params.mu_s / truth.mu_s - 1.0).abs() < 0.02,
            "{:?}",
            r.params
        );
        // without the term in the data, c ≈ 0 and the friction is unchanged
        let clean = synth(&truth, 0.5, 3);
        let mut clean_a = clean.clone();
        for (xi, xa) in clean_a.iter_mut().zip(&x) {
            xi.a = xa.a;
        }
        let r0 = fit(&clean_a, &cfg).unwrap();
        let r1 = fit(&clean, &FitConfig::default()).unwrap();
        assert!(r0.extra.unwrap().0.abs() < 4.0 * r0.extra.unwrap().1);
        assert!((r0.params.mu_k / r1.params.mu_k - 1.0).abs() < 1e-3);
    }

    #[test]
    fn held_shape_and_tied_parameters() {
        // §3.6 reduced model: aged samples above 25 rad/s only (E ≤ e⁻³ everywhere)
        let truth = StribeckParams {
            mu_s: 0.135,
            mu_k: 0.115,
            ..StribeckParams::healthy()
        };
        let x: Vec<FrictionSample> = synth(&truth, 0.0, 1)
            .into_iter()
            .filter(|x| x.s > 25.0)
            .collect();
        // shape held and ties at the true values: exact, and only μ_k, κ_v estimated
        let cfg = FitConfig {
            hold_shape: Some((truth.w_st, truth.delta)),
            ties: Ties::ratios_of(true, true, &truth),
            ..FitConfig::default()
        };
        let r = fit(&x, &cfg).unwrap();
        let (p, t) = (r.params.to_array(), truth.to_array());
        for i in 0..6 {
            assert!(
                (p[i] - t[i]).abs() <= 1e-9 * t[i].abs(),
                "{i}: {:?}",
                r.params
            );
        }
        assert_eq!(r.active, [true, false, false, true, false, false]);
        assert!(!r.reduced && r.at_bounds().is_empty());
        for i in [1, 2, 4, 5] {
            assert!(r.std_err[i].is_nan(), "{:?}", r.std_err);
        }
        // ties at the healthy ratios (the prior): they hold exactly, and the curve still
        // follows the data over the observed slip range
        let nom = StribeckParams::healthy();
        let cfg = FitConfig {
            hold_shape: Some((nom.w_st, nom.delta)),
            ties: Ties::ratios_of(true, true, &nom),
            ..FitConfig::default()
        };
        let r = fit(&x, &cfg).unwrap();
        let q = r.params;
        assert!((q.mu_s / q.mu_k - 0.8).abs() < 1e-12 && (q.mu_v / q.mu_k - 4e-4).abs() < 1e-15);
        assert_eq!((q.w_st, q.delta), (8.0, 1.0));
        let e = x
            .iter()
            .map(|x| ((q.mu(x.s) - truth.mu(x.s)) / truth.mu(x.s)).abs())
            .fold(0.0_f64, f64::max);
        assert!(e < 0.01, "{e}: {q:?}");
        // μ_s tied, μ_v free with the shape held: μ_v from the data
        let cfg = FitConfig {
            hold_shape: Some((nom.w_st, nom.delta)),
            ties: Ties::ratios_of(true, false, &nom),
            ..FitConfig::default()
        };
        let r = fit(&x, &cfg).unwrap();
        assert!(r.active[2] && r.std_err[2] > 0.0, "{r:?}");
        assert!((r.params.mu_v - truth.mu_v).abs() < 1e-5, "{:?}", r.params);
    }

    #[test]
    fn deterministic() {
        let truth = StribeckParams::healthy();
        let x = synth(&truth, 1.0, 9);
        let a = fit(&x, &FitConfig::default()).unwrap();
        let b = fit(&x, &FitConfig::default()).unwrap();
        assert_eq!(a.params, b.params);
    }

    #[test]
    fn reduced_model_when_f_tied_to_s() {
        // F ∝ s-independent constant and g constant: F·s and g·s collinear ⇒ reduced.
        let truth = StribeckParams::healthy();
        let x: Vec<FrictionSample> = (0..500)
            .map(|i| {
                let s = 1.0 + 99.0 * i as f64 / 499.0;
                let (f, gv) = (1000.0, 0.3);
                FrictionSample {
                    s,
                    f,
                    g: gv,
                    y: f * truth.mu(s) + gv * s,
                    a: 0.0,
                }
            })
            .collect();
        let r = fit(&x, &FitConfig::default()).unwrap();
        assert!(r.reduced);
        assert_eq!(r.params.mu_v, 0.0);
        assert!(r.std_err[2].is_nan());
    }

    #[test]
    fn bound_checks() {
        let truth = StribeckParams::healthy();
        let r = fit(&synth(&truth, 0.0, 1), &FitConfig::default()).unwrap();
        assert!(r.at_bounds().is_empty());
        let mut r2 = r.clone();
        r2.params.w_st = UPPER[4];
        assert_eq!(r2.at_bounds(), vec!["w_st"]);
        // forced reduced model: μ_v = 0 and inactive
        let cfg = FitConfig {
            force_reduced: true,
            ..FitConfig::default()
        };
        let r3 = fit(&synth(&truth, 0.0, 1), &cfg).unwrap();
        assert!(r3.reduced && r3.params.mu_v == 0.0 && !r3.active[2]);
    }

    #[test]
    fn too_few_samples_is_an_error() {
        let x = synth(&StribeckParams::healthy(), 0.0, 1);
        assert!(matches!(
            fit(&x[..10], &FitConfig::default()),
            Err(EstimError::TooFewSamples { .. })
        ));
    }
}

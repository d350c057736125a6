//! Online recursive least squares with exponential forgetting — estimation-and-control.md §3.8.
//!
//! In scaled units (`θ = θ_s ⊙ c`, `φ_s = φ ⊙ c`, `c` = nominal magnitudes, so
//! `P_0 = σ_0² I` means "σ_0 relative to nominal"):
//! ```text
//! K = P φ/(λ + φᵀ P φ)
//! θ ← θ + K (y − φᵀθ)
//! P ← [(I − Kφᵀ) P (I − Kφᵀ)ᵀ + λ K Kᵀ]/λ        (Joseph form of (P − Kφᵀ P)/λ)
//! ```
//! Safeguards: no update (and no forgetting) outside valid windows — the caller simply does not
//! call [`Rls::update`]; `trace(P) ≤ P_max,tr` (P rescaled); P symmetrized each step; reset of P
//! to P_0 when the normalized innovation `|e|/σ̂ > 4` for more than 30 consecutive samples
//! (`σ̂²` an exponentially weighted mean of accepted innovations). Allocation-free, fixed size.

use nalgebra::{SMatrix, SVector};

use super::EstimError;

/// RLS configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RlsConfig {
    /// forgetting factor λ ∈ [0.98, 1]
    pub lambda: f64,
    /// initial relative standard deviation σ_0 (P_0 = σ_0² I in scaled units)
    pub sigma0: f64,
    /// bound on trace(P) (scaled units)
    pub trace_max: f64,
    /// normalized-innovation threshold for the jump detector
    pub jump_threshold: f64,
    /// consecutive samples above the threshold that trigger a reset
    pub jump_count: u32,
    /// initial innovation standard deviation σ̂ (units of y)
    pub sigma_y0: f64,
}

impl Default for RlsConfig {
    fn default() -> Self {
        RlsConfig {
            lambda: 0.999,
            sigma0: 0.3,
            trace_max: 10.0,
            jump_threshold: 4.0,
            jump_count: 30,
            sigma_y0: 5.0,
        }
    }
}

/// What one update did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RlsStep {
    /// a-priori innovation `y − φᵀθ`
    pub innovation: f64,
    /// `|e|/σ̂`
    pub normalized: f64,
    /// P was reset to P_0 by the jump detector in this step
    pub reset: bool,
}

/// Fixed-size RLS estimator for `N` parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct Rls<const N: usize> {
    cfg: RlsConfig,
    scale: SVector<f64, N>,
    theta_s: SVector<f64, N>,
    p: SMatrix<f64, N, N>,
    sigma2: f64,
    above: u32,
    updates: u64,
}

impl<const N: usize> Rls<N> {
    /// Starts at `theta0` (nominal) with parameter scales `scale` (> 0, typically |θ_nom|).
    pub fn new(theta0: [f64; N], scale: [f64; N], cfg: RlsConfig) -> Result<Self, EstimError> {
        if !(cfg.lambda >= 0.98 && cfg.lambda <= 1.0) {
            return Err(EstimError::Config(format!(
                "forgetting factor λ = {} outside [0.98, 1]",
                cfg.lambda
            )));
        }
        if !(cfg.sigma0 > 0.0 && cfg.trace_max > 0.0 && cfg.sigma_y0 > 0.0) {
            return Err(EstimError::Config(
                "RLS needs σ_0, trace_max, σ_y0 > 0".into(),
            ));
        }
        if scale.iter().any(|c| !(c.is_finite() && *c > 0.0))
            || theta0.iter().any(|t| !t.is_finite())
        {
            return Err(EstimError::Config(
                "RLS scales must be finite and > 0, θ_0 finite".into(),
            ));
        }
        let scale = SVector::from(scale);
        let theta_s = SVector::from(theta0).component_div(&scale);
        Ok(Rls {
            cfg,
            scale,
            theta_s,
            p: SMatrix::identity() * cfg.sigma0 * cfg.sigma0,
            sigma2: cfg.sigma_y0 * cfg.sigma_y0,
            above: 0,
            updates: 0,
        })
    }

    /// One sample `(φ, y)` inside a valid window. Non-finite input is ignored (returns `None`).
    pub fn update(&mut self, phi: &[f64; N], y: f64) -> Option<RlsStep> {
        if !y.is_finite() || phi.iter().any(|v| !v.is_finite()) {
            return None;
        }
        let lam = self.cfg.lambda;
        let phis = SVector::<f64, N>::from(*phi).component_mul(&self.scale);
        let e = y - phis.dot(&self.theta_s);
        let normalized = e.abs() / self.sigma2.sqrt();
        let pphi = self.p * phis;
        let denom = lam + phis.dot(&pphi);
        let k = pphi / denom;
        self.theta_s += k * e;
        let a = SMatrix::<f64, N, N>::identity() - k * phis.transpose();
        let mut p = (a * self.p * a.transpose() + k * k.transpose() * lam) / lam;
        p = (p + p.transpose()) * 0.5;
        let tr = p.trace();
        if tr > self.cfg.trace_max {
            p *= self.cfg.trace_max / tr;
        }
        self.p = p;
        self.updates += 1;
        // jump detector
        let mut reset = false;
        if normalized > self.cfg.jump_threshold {
            self.above += 1;
            if self.above > self.cfg.jump_count {
                self.p = SMatrix::identity() * self.cfg.sigma0 * self.cfg.sigma0;
                self.above = 0;
                self.sigma2 = self
                    .sigma2
                    .max(e * e / (self.cfg.jump_threshold * self.cfg.jump_threshold));
                reset = true;
            }
        } else {
            self.above = 0;
            let w = 1.0 - lam.min(0.999);
            self.sigma2 = (1.0 - w) * self.sigma2 + w * e * e;
            self.sigma2 = self.sigma2.max(1e-12);
        }
        Some(RlsStep {
            innovation: e,
            normalized,
            reset,
        })
    }

    /// Current estimate in original units.
    pub fn theta(&self) -> [f64; N] {
        self.theta_s.component_mul(&self.scale).into()
    }
    /// Covariance `P` in original units (`diag(c) P_s diag(c)`), diagonal only.
    pub fn variance(&self) -> [f64; N] {
        let mut v = [0.0; N];
        for (i, vi) in v.iter_mut().enumerate() {
            *vi = self.p[(i, i)] * self.scale[i] * self.scale[i];
        }
        v
    }
    /// trace of P in scaled units.
    pub fn trace(&self) -> f64 {
        self.p.trace()
    }
    /// Number of accepted updates.
    pub fn updates(&self) -> u64 {
        self.updates
    }
    /// Resets P to P_0 (keeps θ).
    pub fn reset_covariance(&mut self) {
        self.p = SMatrix::identity() * self.cfg.sigma0 * self.cfg.sigma0;
    }
    /// Length of the serialized state ([`Rls::save`]).
    pub const STATE_LEN: usize = N + N * N + 3;

    /// Writes the mutable state (θ_s, P, σ̂², jump counter, update count) into `out`
    /// (`out.len() >= STATE_LEN`); no allocation.
    pub fn save(&self, out: &mut [f64]) -> Result<(), EstimError> {
        if out.len() < Self::STATE_LEN {
            return Err(EstimError::Config(format!(
                "RLS state needs {} values",
                Self::STATE_LEN
            )));
        }
        out[..N].copy_from_slice(self.theta_s.as_slice());
        out[N..N + N * N].copy_from_slice(self.p.as_slice());
        out[N + N * N] = self.sigma2;
        out[N + N * N + 1] = self.above as f64;
        out[N + N * N + 2] = self.updates as f64;
        Ok(())
    }

    /// Restores a state written by [`Rls::save`] (configuration and scales are kept).
    pub fn restore(&mut self, s: &[f64]) -> Result<(), EstimError> {
        if s.len() < Self::STATE_LEN || s[..Self::STATE_LEN].iter().any(|v| !v.is_finite()) {
            return Err(EstimError::Config("invalid RLS state".into()));
        }
        self.theta_s.as_mut_slice().copy_from_slice(&s[..N]);
        self.p.as_mut_slice().copy_from_slice(&s[N..N + N * N]);
        self.sigma2 = s[N + N * N];
        self.above = s[N + N * N + 1] as u32;
        self.updates = s[N + N * N + 2] as u64;
        Ok(())
    }

    /// Overwrites θ (original units), e.g. after a batch refit.
    pub fn set_theta(&mut self, theta: [f64; N]) {
        self.theta_s = SVector::from(theta).component_div(&self.scale);
    }

    /// A constrained companion of the current estimate (§3.6 reduced model), starting at
    /// θ with the linear constraints `cᵀ (θ − θ_now) = 0` on its moves; `c` holds up to two
    /// constraint directions in original units (zero columns: unused).
    pub fn companion(&self, c: SMatrix<f64, N, 2>) -> Constrained<N> {
        // original → scaled: cᵀ Δθ = cᵀ (Δθ_s ⊙ scale) = (c ⊙ scale)ᵀ Δθ_s
        let mut cs = c;
        for j in 0..2 {
            for i in 0..N {
                cs[(i, j)] *= self.scale[i];
            }
            let n = cs.column(j).norm();
            if n > 0.0 {
                cs.set_column(j, &(cs.column(j) / n));
            }
        }
        Constrained {
            c: cs,
            theta_s: self.theta_s,
        }
    }

    /// Updates the companion `alt` with the sample `(φ, y)`, **before** [`Rls::update`] takes
    /// the same sample: the gain is that of the current P conditioned on the constraints,
    /// `P_c = P − P C (Cᵀ P C)⁻¹ Cᵀ P`, `K = P_c φ/(λ + φᵀ P_c φ)`, so `Cᵀ K = 0` and the
    /// companion moves only along the allowed directions. With P itself updated by the full
    /// information (`update`), this is exactly the recursive least squares of the constrained
    /// problem (prior `(θ_0, P_0)` restricted to the constraint plane: the α-space covariance
    /// `(Tᵀ P⁻¹ T)⁻¹` for a basis T of it maps to `P_c`). Returns the companion's a-priori
    /// innovation (None: non-finite input, nothing changed).
    pub fn update_companion(
        &self,
        alt: &mut Constrained<N>,
        phi: &[f64; N],
        y: f64,
    ) -> Option<f64> {
        if !y.is_finite() || phi.iter().any(|v| !v.is_finite()) {
            return None;
        }
        let phis = SVector::<f64, N>::from(*phi).component_mul(&self.scale);
        let e = y - phis.dot(&alt.theta_s);
        let pc = self.p * alt.c;
        let mut m = alt.c.transpose() * pc;
        for j in 0..2 {
            if alt.c.column(j).norm() == 0.0 {
                m[(j, j)] = 1.0;
            }
        }
        let m_inv = m.try_inverse()?;
        let u = pc.transpose() * phis;
        let pphi = self.p * phis - pc * (m_inv * u);
        let denom = self.cfg.lambda + phis.dot(&pphi);
        if denom.is_nan() || denom <= 0.0 {
            return None;
        }
        alt.theta_s += pphi * (e / denom);
        Some(e)
    }

    /// Adopts a companion's estimate (at a window end).
    pub fn adopt(&mut self, alt: &Constrained<N>) {
        self.theta_s = alt.theta_s;
    }

    /// Current estimate of a companion in original units.
    pub fn theta_of(&self, alt: &Constrained<N>) -> [f64; N] {
        alt.theta_s.component_mul(&self.scale).into()
    }
}

/// An estimate restricted to a constraint plane, run alongside an [`Rls`] through a window
/// (scaled units; `c` has unit-norm constraint columns, zero columns unused).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Constrained<const N: usize> {
    pub c: SMatrix<f64, N, 2>,
    pub theta_s: SVector<f64, N>,
}

impl<const N: usize> Constrained<N> {
    /// Length of the serialized state.
    pub const STATE_LEN: usize = 3 * N;

    /// No constraint, θ_s = 0 (a placeholder until [`Rls::companion`] arms it).
    #[must_use]
    pub fn zeros() -> Self {
        Constrained {
            c: SMatrix::zeros(),
            theta_s: SVector::zeros(),
        }
    }

    /// Writes (C, θ_s) into `out` (`len ≥ STATE_LEN`).
    pub fn save(&self, out: &mut [f64]) {
        out[..2 * N].copy_from_slice(self.c.as_slice());
        out[2 * N..3 * N].copy_from_slice(self.theta_s.as_slice());
    }

    /// Restores what [`Constrained::save`] wrote.
    pub fn restore(&mut self, s: &[f64]) -> Result<(), EstimError> {
        if s.len() < Self::STATE_LEN || s[..Self::STATE_LEN].iter().any(|v| !v.is_finite()) {
            return Err(EstimError::Config("invalid constrained RLS state".into()));
        }
        self.c.as_mut_slice().copy_from_slice(&s[..2 * N]);
        self.theta_s
            .as_mut_slice()
            .copy_from_slice(&s[2 * N..3 * N]);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimation::test_util::Gauss;
    use nalgebra::{DMatrix, DVector};

    fn regs(i: usize) -> [f64; 3] {
        let t = i as f64 * 1e-3;
        [
            1000.0 * (1.0 + 0.5 * (7.0 * t).sin()),
            800.0 * (1.0 - (-t).exp()),
            30.0 * (3.0 * t).cos() + 40.0,
        ]
    }

    #[test]
    fn lambda_one_equals_regularized_batch_closed_form() {
        // With λ = 1, RLS is exactly θ = (ΦᵀΦ + P0⁻¹)⁻¹(Φᵀy + P0⁻¹θ0) (scaled units) — E9b.
        let truth = [0.125, 0.1, 0.3];
        let theta0 = [0.1, 0.12, 0.5];
        let scale = [0.1, 0.1, 0.5];
        let cfg = RlsConfig {
            lambda: 1.0,
            jump_threshold: 1e9,
            ..RlsConfig::default()
        };
        let mut r = Rls::new(theta0, scale, cfg).unwrap();
        let mut g = Gauss::new(3);
        let n = 3000;
        let mut phi = DMatrix::zeros(n, 3);
        let mut y = DVector::zeros(n);
        for i in 0..n {
            let p = regs(i);
            let yi = p.iter().zip(&truth).map(|(a, b)| a * b).sum::<f64>() + 2.0 * g.next();
            r.update(&p, yi);
            for j in 0..3 {
                phi[(i, j)] = p[j] * scale[j];
            }
            y[i] = yi;
        }
        let p0inv = DMatrix::<f64>::identity(3, 3) / (0.3 * 0.3);
        let th0 = DVector::from_fn(3, |j, _| theta0[j] / scale[j]);
        let a = phi.transpose() * &phi + &p0inv;
        let b = phi.transpose() * &y + &p0inv * th0;
        let ts = a.lu().solve(&b).unwrap();
        let th = r.theta();
        for j in 0..3 {
            let want = ts[j] * scale[j];
            assert!(
                ((th[j] - want) / want).abs() < 1e-6,
                "{j}: {} vs {want}",
                th[j]
            );
        }
    }

    #[test]
    fn companions_are_the_constrained_least_squares_window_by_window() {
        // λ = 1: window 1 through a companion tying θ_1 to θ_0 (θ_1 = r θ_0, r its ratio at
        // the window start) and holding θ_2, adopted at its end; window 2 free. Equal to the
        // sequential constrained LS in information form: window 1 the KKT solution of
        // min |θ − θ0|²_{P0⁻¹} + |y1 − Φ1 θ|² with Cᵀ(θ − θ0) = 0, then
        // (R1 + Φ2ᵀΦ2) θ2 = R1 θ1 + Φ2ᵀ y2 with the full information R1 = P0⁻¹ + Φ1ᵀΦ1.
        let truth = [0.125, 0.1, 0.3];
        let theta0 = [0.11, 0.12, 0.4];
        let scale = [0.1, 0.1, 0.5];
        let cfg = RlsConfig {
            lambda: 1.0,
            jump_threshold: 1e300,
            trace_max: 1e12,
            ..RlsConfig::default()
        };
        let mut r = Rls::new(theta0, scale, cfg).unwrap();
        let ratio = theta0[1] / theta0[0];
        let mut c = SMatrix::<f64, 3, 2>::zeros();
        c[(0, 0)] = -ratio;
        c[(1, 0)] = 1.0;
        c[(2, 1)] = 1.0;
        let mut alt = r.companion(c);
        let mut g = Gauss::new(5);
        let sample = |i: usize, g: &mut Gauss| {
            let p = regs(i);
            (
                p,
                p.iter().zip(&truth).map(|(a, b)| a * b).sum::<f64>() + 2.0 * g.next(),
            )
        };
        let (n1, n2) = (400, 600);
        let mut phi1 = DMatrix::zeros(n1, 3);
        let mut y1 = DVector::zeros(n1);
        for i in 0..n1 {
            let (p, y) = sample(i, &mut g);
            r.update_companion(&mut alt, &p, y).unwrap();
            r.update(&p, y).unwrap();
            for j in 0..3 {
                phi1[(i, j)] = p[j] * scale[j];
            }
            y1[i] = y;
        }
        let th_alt = r.theta_of(&alt);
        // on the constraint plane
        assert!((th_alt[1] - ratio * th_alt[0]).abs() < 1e-12 && th_alt[2] == theta0[2]);
        r.adopt(&alt);
        let mut phi2 = DMatrix::zeros(n2, 3);
        let mut y2 = DVector::zeros(n2);
        for i in 0..n2 {
            let (p, y) = sample(n1 + i, &mut g);
            r.update(&p, y).unwrap();
            for j in 0..3 {
                phi2[(i, j)] = p[j] * scale[j];
            }
            y2[i] = y;
        }
        // the reference, scaled units
        let th0 = DVector::from_fn(3, |j, _| theta0[j] / scale[j]);
        let p0inv = DMatrix::<f64>::identity(3, 3) / (0.3 * 0.3);
        let cs = DMatrix::from_fn(3, 2, |i, j| c[(i, j)] * scale[i]);
        let a = phi1.transpose() * &phi1 + &p0inv;
        let b = phi1.transpose() * &y1 + &p0inv * &th0;
        let mut kkt = DMatrix::zeros(5, 5);
        kkt.view_mut((0, 0), (3, 3)).copy_from(&a);
        kkt.view_mut((0, 3), (3, 2)).copy_from(&cs);
        kkt.view_mut((3, 0), (2, 3)).copy_from(&cs.transpose());
        let mut rhs = DVector::zeros(5);
        rhs.rows_mut(0, 3).copy_from(&b);
        rhs.rows_mut(3, 2).copy_from(&(cs.transpose() * &th0));
        let th1 = kkt.lu().solve(&rhs).unwrap().rows(0, 3).into_owned();
        for j in 0..3 {
            let want = th1[j] * scale[j];
            assert!(
                ((th_alt[j] - want) / want).abs() < 1e-9,
                "window 1, {j}: {th_alt:?} vs {want}"
            );
        }
        let r1 = a;
        let th2 = (&r1 + phi2.transpose() * &phi2)
            .lu()
            .solve(&(&r1 * th1 + phi2.transpose() * &y2))
            .unwrap();
        let th = r.theta();
        for j in 0..3 {
            let want = th2[j] * scale[j];
            assert!(
                ((th[j] - want) / want).abs() < 1e-9,
                "window 2, {j}: {th:?} vs {want}"
            );
        }
        // the tie held θ_1/θ_0 through window 1 while the free estimate of window 2 moved it
        assert!((th[1] / th[0] - ratio).abs() > 1e-3);
        assert!(r
            .update_companion(&mut alt, &[f64::NAN, 0.0, 0.0], 1.0)
            .is_none());
        let mut buf = [0.0; Constrained::<3>::STATE_LEN];
        alt.save(&mut buf);
        let mut back = Constrained::zeros();
        back.restore(&buf).unwrap();
        assert_eq!(back, alt);
        assert!(back.restore(&[f64::NAN; 9]).is_err());
    }

    #[test]
    fn converges_clean_and_tracks_a_step_with_forgetting() {
        let t1 = [0.125, 0.1, 0.3];
        let t2 = [0.1, 0.08, 0.3]; // μ × 0.8
        let mut r = Rls::new([0.11, 0.11, 0.4], [0.1, 0.1, 0.3], RlsConfig::default()).unwrap();
        for i in 0..3000 {
            let p = regs(i);
            r.update(&p, p.iter().zip(&t1).map(|(a, b)| a * b).sum());
        }
        let th = r.theta();
        for j in 0..3 {
            assert!((th[j] / t1[j] - 1.0).abs() < 1e-3, "{j}: {:?}", th);
        }
        for i in 3000..9000 {
            let p = regs(i);
            r.update(&p, p.iter().zip(&t2).map(|(a, b)| a * b).sum());
        }
        let th = r.theta();
        for j in 0..3 {
            assert!((th[j] / t2[j] - 1.0).abs() < 1e-2, "{j}: {:?}", th);
        }
        assert!(r.trace() <= RlsConfig::default().trace_max + 1e-12);
    }

    #[test]
    fn jump_detector_resets_covariance() {
        let cfg = RlsConfig {
            lambda: 1.0,
            sigma_y0: 1.0,
            ..RlsConfig::default()
        };
        let mut r = Rls::new([0.125, 0.1, 0.3], [0.1, 0.1, 0.3], cfg).unwrap();
        let mut g = Gauss::new(1);
        for i in 0..5000 {
            let p = regs(i);
            r.update(&p, p[0] * 0.125 + p[1] * 0.1 + p[2] * 0.3 + g.next());
        }
        let tr_before = r.trace();
        assert!(tr_before < 1e-3);
        let mut resets = 0;
        for i in 5000..5100 {
            let p = regs(i);
            let s = r
                .update(&p, p[0] * 0.08 + p[1] * 0.07 + p[2] * 0.3)
                .unwrap();
            if s.reset {
                resets += 1;
            }
        }
        assert!(resets >= 1, "no reset");
        // the reset lets the estimate move to the new values quickly
        for i in 5100..6000 {
            let p = regs(i);
            r.update(&p, p[0] * 0.08 + p[1] * 0.07 + p[2] * 0.3);
        }
        let th = r.theta();
        assert!((th[0] / 0.08 - 1.0).abs() < 0.02, "{th:?}");
    }

    #[test]
    fn save_restore_continues_identically() {
        let mut a = Rls::new([0.1, 0.1, 0.3], [0.1, 0.1, 0.3], RlsConfig::default()).unwrap();
        for i in 0..500 {
            let p = regs(i);
            a.update(
                &p,
                p[0] * 0.12 + p[1] * 0.09 + p[2] * 0.3 + (i as f64).sin(),
            );
        }
        let mut buf = [0.0; Rls::<3>::STATE_LEN];
        a.save(&mut buf).unwrap();
        let mut b = Rls::new([0.0, 0.0, 0.0], [0.1, 0.1, 0.3], RlsConfig::default()).unwrap();
        b.restore(&buf).unwrap();
        for i in 500..600 {
            let p = regs(i);
            let y = p[0] * 0.12 + p[1] * 0.09 + p[2] * 0.3;
            assert_eq!(a.update(&p, y), b.update(&p, y));
        }
        assert_eq!(a.theta(), b.theta());
        assert!(b.restore(&[f64::NAN; 15]).is_err());
        assert!(b.save(&mut [0.0; 3]).is_err());
    }

    #[test]
    fn no_excitation_no_windup_and_bad_input_ignored() {
        let mut r = Rls::new(
            [0.1, 0.1, 0.1],
            [0.1, 0.1, 0.1],
            RlsConfig {
                lambda: 0.98,
                ..Default::default()
            },
        )
        .unwrap();
        // a constant regressor direction: forgetting inflates P along the unexcited
        // directions, the trace bound holds it.
        for _ in 0..100_000 {
            r.update(&[1000.0, 0.0, 0.0], 100.0);
        }
        assert!(r.trace() <= 10.0 + 1e-9);
        assert!(r.theta().iter().all(|v| v.is_finite()));
        assert!(r.update(&[f64::NAN, 0.0, 0.0], 1.0).is_none());
        assert!(r.update(&[1.0, 0.0, 0.0], f64::INFINITY).is_none());
        assert!(Rls::new(
            [0.1; 3],
            [0.1; 3],
            RlsConfig {
                lambda: 0.9,
                ..Default::default()
            }
        )
        .is_err());
        assert!(Rls::new([0.1; 3], [0.0, 0.1, 0.1], RlsConfig::default()).is_err());
    }
}

//! One step of the Rosenbrock-W method ROS34PW2 plus the Jacobian / iteration
//! matrix bookkeeping (W-method reuse).

use nalgebra::DMatrix;

use super::linalg::{DenseLu, Singular};
use super::sparsity::{Groups, Sparsity};
use super::tableau::{Tableau, STAGES};
use super::{OdeSystem, SolverError, Stats};

/// Relative step-size difference below which the factorisation is reused.
pub(crate) const LU_REUSE_RTOL: f64 = 1e-6;

/// The perturbed value `x_j + Δ` of a finite-difference column: `Δ = sqrt(eps) * max(|x_j|,
/// typ_j)`, or a few ulps where that is below the resolution of `x_j`.
fn perturbed(xj: f64, typ: f64) -> f64 {
    let xp = xj + f64::EPSILON.sqrt() * xj.abs().max(typ);
    if xp == xj {
        xj + (xj.abs() * f64::EPSILON * 16.0).max(f64::MIN_POSITIVE * 1e10)
    } else {
        xp
    }
}

/// Why a trial step could not be completed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum StepFail {
    /// A stage RHS value or the result was NaN/inf.
    NonFinite,
    /// `I/(h gamma) - W` could not be factored.
    Singular,
}

impl From<Singular> for StepFail {
    fn from(_: Singular) -> Self {
        StepFail::Singular
    }
}

/// Work space and Jacobian cache of the Rosenbrock method.
#[derive(Clone, Debug)]
pub(crate) struct RosWork {
    tab: Tableau,
    n: usize,
    /// W = df/dx (approximation), column-major.
    jac: DMatrix<f64>,
    /// Row-major buffer handed to `OdeSystem::jacobian`.
    jac_rm: Vec<f64>,
    /// The system's structural pattern (`OdeSystem::sparsity`), its column groups and each
    /// differenced column's `1/Δx_j`.
    pattern: Sparsity,
    groups: Groups,
    inv_dx: Vec<f64>,
    /// W was written by [`RosWork::differences_grouped`]: it is zero outside the pattern's
    /// entries in the groups' columns (those are all the scans below need to visit).
    grouped: bool,
    /// Per state: is its column in `active`?
    is_active: Vec<bool>,
    /// df/dt (finite difference; zero for autonomous systems).
    dfdt: Vec<f64>,
    lu: DenseLu,
    /// `h` of the current factorisation (NaN: none).
    lu_h: f64,
    /// Indices of the columns of W that are not identically zero, ascending, and their
    /// count. The others (quadratures, states frozen at this fidelity) are eliminated
    /// exactly: with `W_{·q} = 0` the system `(I/(hγ) − W) u = f` splits into the block of
    /// the active states and `u_q = hγ (f_q + Σ_a W_qa u_a)`.
    active: Vec<usize>,
    n_active: usize,
    /// Position of each state in `active` (`usize::MAX`: eliminated).
    active_pos: Vec<usize>,
    /// The other columns (`n − n_active` of them), ascending.
    eliminated: Vec<usize>,
    /// The non-zero entries `W_qa` of the eliminated rows q in the active columns, column
    /// by column in the order of `active` (column k's entries at
    /// `elim_start[k]..elim_start[k + 1]`, rows ascending): the back-substitution of the
    /// eliminated rows touches only these (capacity `n²`, so no allocation).
    elim_row: Vec<usize>,
    elim_w: Vec<f64>,
    elim_start: Vec<usize>,
    /// Gather/scatter buffer of the active block.
    fa: Vec<f64>,
    /// Stage increments U_1..U_s, `STAGES * n`.
    u: Vec<f64>,
    y: Vec<f64>,
    f: Vec<f64>,
    /// Is `jac` usable at all?
    pub jac_valid: bool,
    /// Accepted steps since `jac` was evaluated.
    pub jac_age: u32,
    /// Was `jac` evaluated at the start of the current step?
    pub jac_fresh: bool,
}

impl RosWork {
    pub(crate) fn new(n: usize) -> Self {
        RosWork {
            tab: Tableau::ros34pw2(),
            n,
            jac: DMatrix::zeros(n, n),
            jac_rm: vec![0.0; n * n],
            pattern: Sparsity::new(n),
            groups: Groups::new(n),
            inv_dx: vec![0.0; n],
            grouped: false,
            is_active: vec![false; n],
            dfdt: vec![0.0; n],
            lu: DenseLu::new(n),
            lu_h: f64::NAN,
            active: (0..n).collect(),
            n_active: n,
            active_pos: (0..n).collect(),
            eliminated: vec![0; n],
            elim_row: Vec::with_capacity(n * n),
            elim_w: Vec::with_capacity(n * n),
            elim_start: vec![0; n + 1],
            fa: vec![0.0; n],
            u: vec![0.0; STAGES * n],
            y: vec![0.0; n],
            f: vec![0.0; n],
            jac_valid: false,
            jac_age: 0,
            jac_fresh: false,
        }
    }

    pub(crate) fn dim(&self) -> usize {
        self.n
    }

    /// Number of `f64` written by [`RosWork::save`].
    pub(crate) fn saved_len(&self) -> usize {
        4 + self.n * self.n + self.n
    }

    /// Appends the Jacobian cache (validity, age, freshness, the `h` of the
    /// factorisation, W column-major, df/dt): with it a restored integrator continues
    /// bit-identically when the Jacobian is kept across `advance` calls.
    pub(crate) fn save(&self, out: &mut Vec<f64>) {
        out.push(f64::from(u8::from(self.jac_valid)));
        out.push(f64::from(self.jac_age));
        out.push(f64::from(u8::from(self.jac_fresh)));
        out.push(self.lu_h);
        out.extend_from_slice(self.jac.as_slice());
        out.extend_from_slice(&self.dfdt);
    }

    /// Restores what [`RosWork::save`] wrote and re-factors at the saved `h` (the
    /// factorisation is a pure function of W and h, so it comes out bit-identical).
    pub(crate) fn restore(&mut self, data: &[f64]) -> Result<(), SolverError> {
        let n = self.n;
        if data.len() != self.saved_len() {
            return Err(SolverError::InvalidState);
        }
        let flag = |v: f64| -> Result<bool, SolverError> {
            match v {
                0.0 => Ok(false),
                1.0 => Ok(true),
                _ => Err(SolverError::InvalidState),
            }
        };
        let valid = flag(data[0])?;
        let age = data[1];
        if !(age >= 0.0 && age <= f64::from(u32::MAX) && age.fract() == 0.0) {
            return Err(SolverError::InvalidState);
        }
        let fresh = flag(data[2])?;
        let lu_h = data[3];
        let body = &data[4..];
        if body.iter().any(|v| !v.is_finite()) || !(lu_h.is_nan() || lu_h > 0.0) {
            return Err(SolverError::InvalidState);
        }
        self.jac.as_mut_slice().copy_from_slice(&body[..n * n]);
        self.grouped = false;
        self.dfdt.copy_from_slice(&body[n * n..]);
        self.find_active();
        self.jac_valid = valid;
        self.jac_age = age as u32;
        self.jac_fresh = fresh;
        self.lu_h = f64::NAN;
        if valid && lu_h > 0.0 {
            let mut scratch = Stats::default();
            self.ensure_lu(lu_h, &mut scratch)
                .map_err(|_| SolverError::InvalidState)?;
        }
        Ok(())
    }

    /// W's entries as bits, column-major (tests).
    #[cfg(test)]
    pub(crate) fn jacobian_bits(&self) -> Vec<u64> {
        self.jac.as_slice().iter().map(|v| v.to_bits()).collect()
    }

    /// Drop the Jacobian and the factorisation (restart).
    pub(crate) fn invalidate(&mut self) {
        self.jac_valid = false;
        self.jac_fresh = false;
        self.jac_age = 0;
        self.lu_h = f64::NAN;
    }

    /// Evaluate W = df/dx at (t, x0) — analytically if the system offers it,
    /// else by forward differences with the perturbation
    /// `sqrt(eps) * max(|x_j|, typ_j)` — and df/dt by a forward difference.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn compute_jacobian<S: OdeSystem + ?Sized>(
        &mut self,
        sys: &mut S,
        t: f64,
        x0: &[f64],
        f0: &[f64],
        typ: &[f64],
        stats: &mut Stats,
    ) -> Result<(), SolverError> {
        let n = self.n;
        let sqrt_eps = f64::EPSILON.sqrt();
        stats.jac_evals += 1;
        let mut finite = true;
        if sys.jacobian(t, x0, &mut self.jac_rm) {
            self.grouped = false;
            for i in 0..n {
                for j in 0..n {
                    self.jac[(i, j)] = self.jac_rm[i * n + j];
                }
            }
        } else {
            self.pattern.clear();
            if sys.sparsity(&mut self.pattern) {
                finite = self.differences_grouped(sys, t, x0, f0, typ, stats);
            } else {
                self.differences(sys, t, x0, f0, typ, stats);
            }
        }
        if sys.is_autonomous() {
            self.dfdt.fill(0.0);
        } else {
            let dt0 = sqrt_eps * t.abs().max(1.0);
            let dt = (t + dt0) - t;
            sys.rhs(t + dt, x0, &mut self.f);
            stats.rhs_evals += 1;
            let inv = 1.0 / dt;
            for ((d, fi), f0i) in self.dfdt.iter_mut().zip(&self.f).zip(f0) {
                *d = (fi - f0i) * inv;
            }
        }
        // (grouped: only the differenced entries can be non-finite; they were checked)
        if !self.grouped {
            finite = self.jac.as_slice().iter().all(|v| v.is_finite());
        }
        if !finite || self.dfdt.iter().any(|v| !v.is_finite()) {
            self.jac_valid = false;
            return Err(SolverError::NonFinite { t });
        }
        self.find_active();
        self.jac_valid = true;
        self.jac_fresh = true;
        self.jac_age = 0;
        self.lu_h = f64::NAN;
        Ok(())
    }

    /// W by forward differences, column by column.
    fn differences<S: OdeSystem + ?Sized>(
        &mut self,
        sys: &mut S,
        t: f64,
        x0: &[f64],
        f0: &[f64],
        typ: &[f64],
        stats: &mut Stats,
    ) {
        let n = self.n;
        self.grouped = false;
        self.y.copy_from_slice(x0);
        for j in 0..n {
            if sys.is_quadrature(j) {
                self.jac.as_mut_slice()[j * n..(j + 1) * n].fill(0.0);
                continue;
            }
            let xj = x0[j];
            let xp = perturbed(xj, typ[j]);
            let d = xp - xj;
            self.y[j] = xp;
            sys.rhs_probe(t, &self.y, &mut self.f);
            stats.rhs_evals += 1;
            self.y[j] = xj;
            let inv = 1.0 / d;
            let col = &mut self.jac.as_mut_slice()[j * n..(j + 1) * n];
            for (c, (fi, f0i)) in col.iter_mut().zip(self.f.iter().zip(f0)) {
                *c = (fi - f0i) * inv;
            }
        }
    }

    /// W by forward differences of the Curtis–Powell–Reid column groups of `self.pattern`
    /// (the columns of a group share no row, see `sparsity.rs`): the same entries as
    /// [`RosWork::differences`], one right-hand side per group. Returns whether they are all
    /// finite.
    fn differences_grouped<S: OdeSystem + ?Sized>(
        &mut self,
        sys: &mut S,
        t: f64,
        x0: &[f64],
        f0: &[f64],
        typ: &[f64],
        stats: &mut Stats,
    ) -> bool {
        let n = self.n;
        // zero W: the entries the last grouped difference wrote, else all of it
        if self.grouped {
            let w = self.jac.as_mut_slice();
            for &j in &self.groups.cols {
                for i in self.groups.pattern().rows(j) {
                    w[j * n + i] = 0.0;
                }
            }
        } else {
            self.jac.as_mut_slice().fill(0.0);
        }
        self.groups.update(&self.pattern, |j| !sys.is_quadrature(j));
        self.grouped = true;
        let mut finite = true;
        self.y.copy_from_slice(x0);
        for g in 0..self.groups.count {
            for &j in self.groups.group(g) {
                let xp = perturbed(x0[j], typ[j]);
                self.y[j] = xp;
                self.inv_dx[j] = 1.0 / (xp - x0[j]);
            }
            sys.rhs_probe(t, &self.y, &mut self.f);
            stats.rhs_evals += 1;
            for &j in self.groups.group(g) {
                self.y[j] = x0[j];
                let inv = self.inv_dx[j];
                let col = &mut self.jac.as_mut_slice()[j * n..(j + 1) * n];
                for i in self.pattern.rows(j) {
                    col[i] = (self.f[i] - f0[i]) * inv;
                    finite &= col[i].is_finite();
                }
            }
        }
        finite
    }

    /// The columns of W that are not identically zero, and the non-zero entries of the
    /// eliminated rows in them.
    /// Where W came from grouped differences only the pattern's entries are visited (the
    /// others are zero): the same lists.
    fn find_active(&mut self) {
        let n = self.n;
        let (mut m, mut e) = (0, 0);
        let w = self.jac.as_slice();
        let grouped = self.grouped;
        let pattern = self.groups.pattern();
        for j in 0..n {
            let col = &w[j * n..(j + 1) * n];
            let nonzero = if grouped {
                self.groups.differenced(j) && pattern.rows(j).any(|i| col[i] != 0.0)
            } else {
                col.iter().any(|v| *v != 0.0)
            };
            self.is_active[j] = nonzero;
            if nonzero {
                self.active[m] = j;
                self.active_pos[j] = m;
                m += 1;
            } else {
                self.eliminated[e] = j;
                self.active_pos[j] = usize::MAX;
                e += 1;
            }
        }
        self.n_active = m;
        self.elim_row.clear();
        self.elim_w.clear();
        for (k, &j) in self.active[..m].iter().enumerate() {
            self.elim_start[k] = self.elim_row.len();
            let col = &w[j * n..(j + 1) * n];
            if grouped {
                for q in pattern.rows(j) {
                    if !self.is_active[q] && col[q] != 0.0 {
                        self.elim_row.push(q);
                        self.elim_w.push(col[q]);
                    }
                }
            } else {
                for &q in &self.eliminated[..e] {
                    if col[q] != 0.0 {
                        self.elim_row.push(q);
                        self.elim_w.push(col[q]);
                    }
                }
            }
        }
        self.elim_start[m] = self.elim_row.len();
    }

    /// Factor `I/(h gamma) - W` unless it is already factored for this `h`
    /// up to a relative [`LU_REUSE_RTOL`]: using `I/(h' gamma) - W` in a step
    /// of size `h` is the same W-method with
    /// `W' = W + (1/(h' gamma) - 1/(h gamma)) I`, so the order is unaffected.
    /// This avoids re-factoring for steps that differ from `h` only by the
    /// rounding of `t` (fixed-step grid, landing on `t_end`).
    fn ensure_lu(&mut self, h: f64, stats: &mut Stats) -> Result<(), Singular> {
        if (h - self.lu_h).abs() <= LU_REUSE_RTOL * self.lu_h {
            return Ok(());
        }
        self.lu_h = f64::NAN;
        let m = self.n_active;
        let diag = 1.0 / (h * self.tab.gamma);
        self.lu.set_dim(m);
        let mut known_nz = false;
        {
            let n = self.n;
            let w = self.jac.as_slice();
            if self.grouped {
                // W from grouped differences is zero outside the pattern: scatter the
                // pattern's entries of the active rows into a zeroed block, the block of
                // the gather below (`0 - w`: +0 wherever W is zero, in both). Up to 64
                // active states the same pass records each column's non-zero rows (among
                // the pattern's and the diagonal) for the factorisation, which then skips
                // its scan of m² entries.
                let sets = m <= 64;
                let mut finite = true;
                let (a, nz) = self.lu.zeroed_block_and_nz_mut();
                let pattern = self.groups.pattern();
                for (jj, &j) in self.active[..m].iter().enumerate() {
                    let col = &w[j * n..(j + 1) * n];
                    let out = &mut a[jj * m..(jj + 1) * m];
                    let mut set = 0u64;
                    for i in pattern.rows(j) {
                        let ii = self.active_pos[i];
                        if let Some(o) = out.get_mut(ii) {
                            *o = 0.0 - col[i];
                            if sets && ii != jj {
                                finite &= o.is_finite();
                                set |= u64::from(*o != 0.0) << ii;
                            }
                        }
                    }
                    out[jj] += diag;
                    if sets {
                        finite &= out[jj].is_finite();
                        nz[jj] = set | u64::from(out[jj] != 0.0) << jj;
                    }
                }
                known_nz = sets && finite;
            } else {
                let a = self.lu.block_mut();
                for (jj, &j) in self.active[..m].iter().enumerate() {
                    let col = &w[j * n..(j + 1) * n];
                    let out = &mut a[jj * m..(jj + 1) * m];
                    for (o, &i) in out.iter_mut().zip(&self.active[..m]) {
                        *o = 0.0 - col[i];
                    }
                    out[jj] += diag;
                }
            }
        }
        stats.lu_factorizations += 1;
        if known_nz {
            self.lu.factor_known_nz()?;
        } else {
            self.lu.factor()?;
        }
        self.lu_h = h;
        Ok(())
    }

    /// Solves `(I/(hγ) − W) u = f` in place (the factorisation must be current for `h`).
    fn solve_stage(&mut self, h: f64) {
        let m = self.n_active;
        let n = self.n;
        if m == n {
            self.lu.solve(&mut self.f);
            return;
        }
        for (k, &j) in self.active[..m].iter().enumerate() {
            self.fa[k] = self.f[j];
        }
        self.lu.solve(&mut self.fa[..m]);
        // eliminated rows: u_q = hγ (f_q + Σ_a W_qa u_a) (W_qq' = 0 for eliminated q'),
        // accumulated column by column over the non-zero W_qa (see `find_active`)
        let elim = &self.eliminated[..n - m];
        for k in 0..m {
            let ua = self.fa[k];
            if ua == 0.0 {
                continue;
            }
            let (lo, hi) = (self.elim_start[k], self.elim_start[k + 1]);
            for (&q, &wq) in self.elim_row[lo..hi].iter().zip(&self.elim_w[lo..hi]) {
                self.f[q] += wq * ua;
            }
        }
        let hg = h * self.tab.gamma;
        for &q in elim {
            self.f[q] *= hg;
        }
        for (k, &j) in self.active[..m].iter().enumerate() {
            self.f[j] = self.fa[k];
        }
    }

    /// One step of size `h` from `(t, x0)` with `f0 = f(t, x0)`; writes the
    /// order-3 solution to `out` and the embedded error estimate to `err`.
    /// The Jacobian must be valid.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn step<S: OdeSystem + ?Sized>(
        &mut self,
        sys: &mut S,
        t: f64,
        h: f64,
        x0: &[f64],
        f0: &[f64],
        out: &mut [f64],
        err: &mut [f64],
        stats: &mut Stats,
    ) -> Result<(), StepFail> {
        debug_assert_eq!(self.lu.capacity(), self.n);
        self.ensure_lu(h, stats)?;
        let n = self.n;
        let inv_h = 1.0 / h;
        for i in 0..STAGES {
            let done = &self.u[..i * n];
            if i == 0 {
                self.f.copy_from_slice(f0);
            } else {
                self.y.copy_from_slice(x0);
                for j in 0..i {
                    let a = self.tab.a[i][j];
                    if a != 0.0 {
                        let uj = &done[j * n..(j + 1) * n];
                        for (yk, uk) in self.y.iter_mut().zip(uj) {
                            *yk += a * uk;
                        }
                    }
                }
                sys.rhs(t + self.tab.alpha_sum[i] * h, &self.y, &mut self.f);
                stats.rhs_evals += 1;
                if self.f.iter().any(|v| !v.is_finite()) {
                    return Err(StepFail::NonFinite);
                }
            }
            for j in 0..i {
                let c = self.tab.c[i][j] * inv_h;
                let uj = &done[j * n..(j + 1) * n];
                for (fk, uk) in self.f.iter_mut().zip(uj) {
                    *fk += c * uk;
                }
            }
            let gh = self.tab.gamma_sum[i] * h;
            if gh != 0.0 {
                for (fk, dk) in self.f.iter_mut().zip(&self.dfdt) {
                    *fk += gh * dk;
                }
            }
            self.solve_stage(h);
            let rest = &mut self.u[i * n..];
            rest[..n].copy_from_slice(&self.f);
        }
        out.copy_from_slice(x0);
        err.fill(0.0);
        for i in 0..STAGES {
            let m = self.tab.m[i];
            let e = self.tab.e[i];
            let ui = &self.u[i * n..(i + 1) * n];
            for k in 0..n {
                out[k] += m * ui[k];
                err[k] += e * ui[k];
            }
        }
        if out.iter().any(|v| !v.is_finite()) {
            return Err(StepFail::NonFinite);
        }
        Ok(())
    }
}

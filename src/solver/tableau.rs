//! Coefficients of the Rosenbrock-W method ROS34PW2 and their transformation
//! to the form that avoids matrix-vector products with the Jacobian.
//!
//! Source: J. Rang, L. Angermann, "New Rosenbrock W-methods of order 3 for
//! partial differential algebraic equations of index 1", BIT Numer. Math. 45
//! (2005) 761-787, Table for ROS34PW2. The 17-digit values below are the ones
//! published there (identical in PETSc's `TSROSWRA34PW2` and in MATLODE's
//! `Coefficients_ROS34PW2`); the order conditions, stiff accuracy and
//! `R(inf) = 0` are re-checked by the unit tests of this module.
//!
//! Method in the original (Hairer-Wanner) notation, `s = 4` stages:
//!
//! ```text
//! (I - h*gamma*W) k_i = h f(t + alpha_i h, y + sum_{j<i} alpha_ij k_j)
//!                       + h W sum_{j<i} gamma_ij k_j + gamma_i h^2 f_t
//! y1 = y + sum_i b_i k_i,        y1_hat = y + sum_i bhat_i k_i
//! ```
//!
//! with `W` any approximation of the Jacobian (W-method). With
//! `U_i = sum_{j<=i} gamma_ij k_j` this becomes the implemented form
//!
//! ```text
//! (I/(h gamma) - W) U_i = f(t + alpha_i h, y + sum_{j<i} a_ij U_j)
//!                         + sum_{j<i} (c_ij / h) U_j + gamma_i h f_t
//! y1 = y + sum_i m_i U_i,   err = sum_i (m_i - mhat_i) U_i
//! ```
//!
//! where `A = alpha Gamma^-1`, `C = diag(1/gamma) - Gamma^-1`,
//! `m = b Gamma^-1`, `mhat = bhat Gamma^-1`. The transformed coefficients are
//! computed once, deterministically, from the published ones.

/// Number of stages.
pub(crate) const STAGES: usize = 4;

/// Published ROS34PW2 coefficients (original form).
pub(crate) struct Published {
    pub gamma_diag: f64,
    /// Lower triangular `Gamma` including the diagonal, row-major.
    pub gamma: [[f64; STAGES]; STAGES],
    /// Strictly lower triangular `alpha`, row-major.
    pub alpha: [[f64; STAGES]; STAGES],
    pub b: [f64; STAGES],
    pub bhat: [f64; STAGES],
}

// The digits are kept exactly as published (17 significant digits).
#[allow(clippy::excessive_precision)]
pub(crate) const ROS34PW2: Published = {
    const G: f64 = 4.358_665_215_084_590_0e-1;
    Published {
        gamma_diag: G,
        gamma: [
            [G, 0.0, 0.0, 0.0],
            [-8.717_330_430_169_180_1e-1, G, 0.0, 0.0],
            [
                -9.033_805_701_304_408_2e-1,
                5.418_067_238_809_532_6e-2,
                G,
                0.0,
            ],
            [
                2.421_238_070_609_534_6e-1,
                -1.223_250_583_904_514_7e0,
                5.452_602_553_351_021_4e-1,
                G,
            ],
        ],
        alpha: [
            [0.0, 0.0, 0.0, 0.0],
            [8.717_330_430_169_180_1e-1, 0.0, 0.0, 0.0],
            [
                8.445_706_001_536_942_3e-1,
                -1.129_906_423_648_418_5e-1,
                0.0,
                0.0,
            ],
            [0.0, 0.0, 1.0, 0.0],
        ],
        b: [
            2.421_238_070_609_534_6e-1,
            -1.223_250_583_904_514_7e0,
            1.545_260_255_335_102_0e0,
            4.358_665_215_084_590_0e-1,
        ],
        bhat: [
            3.781_090_314_581_936_9e-1,
            -9.604_229_221_242_317_8e-2,
            5.0e-1,
            2.179_332_607_542_295_0e-1,
        ],
    }
};

/// Transformed coefficients used by the implementation.
#[derive(Clone, Debug)]
pub(crate) struct Tableau {
    /// Diagonal `gamma`.
    pub gamma: f64,
    /// `A = alpha Gamma^-1`, strictly lower triangular.
    pub a: [[f64; STAGES]; STAGES],
    /// `C = diag(1/gamma) - Gamma^-1`, strictly lower triangular.
    pub c: [[f64; STAGES]; STAGES],
    /// Stage time fractions `alpha_i = sum_j alpha_ij`.
    pub alpha_sum: [f64; STAGES],
    /// `gamma_i = sum_{j<=i} gamma_ij` (coefficient of `h f_t`).
    pub gamma_sum: [f64; STAGES],
    /// Solution weights `m = b Gamma^-1`.
    pub m: [f64; STAGES],
    /// Error weights `m - mhat`.
    pub e: [f64; STAGES],
}

/// Inverse of a lower-triangular matrix with non-zero diagonal.
fn lower_inverse(g: &[[f64; STAGES]; STAGES]) -> [[f64; STAGES]; STAGES] {
    let mut inv = [[0.0; STAGES]; STAGES];
    for col in 0..STAGES {
        // Solve g * x = e_col by forward substitution.
        for i in 0..STAGES {
            let mut s = if i == col { 1.0 } else { 0.0 };
            for (k, inv_row) in inv.iter().enumerate().take(i) {
                s -= g[i][k] * inv_row[col];
            }
            inv[i][col] = s / g[i][i];
        }
    }
    inv
}

impl Tableau {
    pub(crate) fn ros34pw2() -> Self {
        let p = &ROS34PW2;
        let ginv = lower_inverse(&p.gamma);
        let mut a = [[0.0; STAGES]; STAGES];
        let mut c = [[0.0; STAGES]; STAGES];
        let mut alpha_sum = [0.0; STAGES];
        let mut gamma_sum = [0.0; STAGES];
        let mut m = [0.0; STAGES];
        let mut e = [0.0; STAGES];
        for i in 0..STAGES {
            for j in 0..i {
                // alpha_ik is zero for k >= i, ginv_kj for k < j
                a[i][j] = (j..i).map(|k| p.alpha[i][k] * ginv[k][j]).sum();
                c[i][j] = -ginv[i][j];
            }
            alpha_sum[i] = p.alpha[i].iter().sum();
            gamma_sum[i] = p.gamma[i].iter().sum();
        }
        for j in 0..STAGES {
            let sm: f64 = (j..STAGES).map(|i| p.b[i] * ginv[i][j]).sum();
            let sh: f64 = (j..STAGES).map(|i| p.bhat[i] * ginv[i][j]).sum();
            m[j] = sm;
            e[j] = sm - sh;
        }
        Tableau {
            gamma: p.gamma_diag,
            a,
            c,
            alpha_sum,
            gamma_sum,
            m,
            e,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dot(a: &[f64; STAGES], b: &[f64; STAGES]) -> f64 {
        a.iter().zip(b).map(|(x, y)| x * y).sum()
    }
    fn matvec(m: &[[f64; STAGES]; STAGES], v: &[f64; STAGES]) -> [f64; STAGES] {
        let mut r = [0.0; STAGES];
        for i in 0..STAGES {
            r[i] = dot(&m[i], v);
        }
        r
    }

    /// W-method order conditions up to order 3 (Hairer-Wanner IV.7 / Rang-Angermann):
    /// they must hold for an *arbitrary* matrix W, hence the f'- and W-terms are
    /// separate conditions. Returns the residuals.
    fn w_conditions(w: &[f64; STAGES]) -> Vec<(&'static str, f64)> {
        let p = &ROS34PW2;
        let al: [f64; STAGES] = std::array::from_fn(|i| p.alpha[i].iter().sum());
        let ga: [f64; STAGES] = std::array::from_fn(|i| p.gamma[i].iter().sum());
        let al2: [f64; STAGES] = std::array::from_fn(|i| al[i] * al[i]);
        vec![
            ("sum b = 1", w.iter().sum::<f64>() - 1.0),
            ("b.alpha = 1/2", dot(w, &al) - 0.5),
            ("b.gamma = 0", dot(w, &ga)),
            ("b.alpha^2 = 1/3", dot(w, &al2) - 1.0 / 3.0),
            (
                "b.A.alpha = 1/6",
                dot(w, &matvec(&p.alpha, &al)) - 1.0 / 6.0,
            ),
            ("b.A.gamma = 0", dot(w, &matvec(&p.alpha, &ga))),
            ("b.G.alpha = 0", dot(w, &matvec(&p.gamma, &al))),
            ("b.G.gamma = 0", dot(w, &matvec(&p.gamma, &ga))),
        ]
    }

    #[test]
    fn main_method_satisfies_w_order_3_conditions() {
        for (name, r) in w_conditions(&ROS34PW2.b) {
            assert!(r.abs() < 1e-14, "{name}: residual {r:e}");
        }
        // ... but not the (bushy-tree) order-4 condition: order is exactly 3.
        let p = &ROS34PW2;
        let al: [f64; STAGES] = std::array::from_fn(|i| p.alpha[i].iter().sum());
        let al3: [f64; STAGES] = std::array::from_fn(|i| al[i].powi(3));
        assert!((dot(&p.b, &al3) - 0.25).abs() > 1e-3);
    }

    #[test]
    fn embedded_method_is_w_order_2() {
        let res = w_conditions(&ROS34PW2.bhat);
        for (name, r) in &res[..3] {
            assert!(r.abs() < 1e-14, "{name}: residual {r:e}");
        }
        // and not order 3
        assert!(res[3..].iter().any(|(_, r)| r.abs() > 1e-3));
    }

    #[test]
    fn stiffly_accurate() {
        // b_i = alpha_4i + gamma_4i
        let p = &ROS34PW2;
        for i in 0..STAGES {
            assert!((p.b[i] - p.alpha[3][i] - p.gamma[3][i]).abs() < 1e-15);
        }
        // hence m = (a_41, a_42, a_43, 1) in transformed variables: y1 = Y4 + U4
        let t = Tableau::ros34pw2();
        for j in 0..3 {
            assert!((t.m[j] - t.a[3][j]).abs() < 1e-14);
        }
        assert!((t.m[3] - 1.0).abs() < 1e-14);
        assert!((t.alpha_sum[3] - 1.0).abs() < 1e-15);
        assert!(t.gamma_sum[3].abs() < 1e-14);
    }

    /// Stability function R(z) = 1 + z b^T (I - z B)^-1 1 with B = alpha + Gamma.
    fn stab(w: &[f64; STAGES], zr: f64, zi: f64) -> (f64, f64) {
        let p = &ROS34PW2;
        // complex forward substitution (I - z B) v = 1
        let mut vr = [0.0; STAGES];
        let mut vi = [0.0; STAGES];
        for i in 0..STAGES {
            let (mut sr, mut si) = (1.0, 0.0);
            for j in 0..i {
                let bij = p.alpha[i][j] + p.gamma[i][j];
                // + z*bij*v_j
                sr += bij * (zr * vr[j] - zi * vi[j]);
                si += bij * (zr * vi[j] + zi * vr[j]);
            }
            let bii = p.gamma[i][i];
            let (dr, di) = (1.0 - zr * bii, -zi * bii);
            let den = dr * dr + di * di;
            vr[i] = (sr * dr + si * di) / den;
            vi[i] = (si * dr - sr * di) / den;
        }
        let (br, bi) = (dot(w, &vr), dot(w, &vi));
        (1.0 + zr * br - zi * bi, zr * bi + zi * br)
    }

    #[test]
    fn l_stable_stability_function() {
        // R(-inf) -> 0 (L-stability), checked at |z| = 1e12
        let (r, i) = stab(&ROS34PW2.b, -1e12, 0.0);
        assert!(r.hypot(i) < 1e-10, "R(-1e12) = {r}");
        // embedded method: R_hat(inf) = 0.48 (value quoted by Rang & Angermann / PETSc)
        let (r, _) = stab(&ROS34PW2.bhat, -1e12, 0.0);
        assert!((r.abs() - 0.48).abs() < 0.01, "R_hat(inf) = {r}");
        // A-stability: |R| <= 1 on the imaginary axis and in the left half-plane
        let mut y = 1e-3;
        while y < 1e6 {
            let (r, i) = stab(&ROS34PW2.b, 0.0, y);
            assert!(r.hypot(i) <= 1.0 + 1e-12, "|R(i*{y})| = {}", r.hypot(i));
            for x in [-0.1, -1.0, -10.0, -1e3] {
                let (r, i) = stab(&ROS34PW2.b, x * y, y);
                assert!(r.hypot(i) <= 1.0 + 1e-12);
            }
            y *= 1.1;
        }
    }

    #[test]
    fn transformation_reproduces_published_weights() {
        // b = m Gamma (inverse transformation), alpha = A Gamma
        let p = &ROS34PW2;
        let t = Tableau::ros34pw2();
        for i in 0..STAGES {
            let bi: f64 = (0..STAGES).map(|k| t.m[k] * p.gamma[k][i]).sum();
            assert!((bi - p.b[i]).abs() < 1e-14);
            for j in 0..i {
                let aij: f64 = (0..STAGES).map(|k| t.a[i][k] * p.gamma[k][j]).sum();
                assert!((aij - p.alpha[i][j]).abs() < 1e-14);
            }
        }
    }
}

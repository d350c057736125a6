//! Dense LU factorisation with partial pivoting, in place, without allocation.
//!
//! Storage is a `nalgebra::DMatrix<f64>` (column-major). nalgebra's own
//! `LU::new` consumes its matrix and allocates a new permutation sequence on
//! every factorisation, which would violate the "no heap allocation in
//! steady-state stepping" rule (the iteration matrix is re-factored whenever
//! `h` changes), so the elimination is done here on preallocated storage. The
//! algorithm is the same right-looking Doolittle elimination with row pivoting
//! on the largest modulus (first one on ties) that nalgebra uses; a unit test
//! cross-checks the solutions against `nalgebra::LU`.

use nalgebra::DMatrix;

/// The matrix is singular (zero or non-finite pivot).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Singular;

#[derive(Clone, Debug)]
pub(crate) struct DenseLu {
    /// On input the matrix, after `factor` its L (unit, strictly lower) and U factors.
    /// Column-major; only the leading `dim × dim` block (stored contiguously with leading
    /// dimension `dim`, see [`DenseLu::set_dim`]) is used.
    pub a: DMatrix<f64>,
    piv: Vec<usize>,
    dim: usize,
}

impl DenseLu {
    pub(crate) fn new(n: usize) -> Self {
        DenseLu {
            a: DMatrix::zeros(n, n),
            piv: vec![0; n],
            dim: n,
        }
    }

    /// Largest dimension the storage holds.
    pub(crate) fn capacity(&self) -> usize {
        self.piv.len()
    }

    /// Work on an `m × m` matrix (`m ≤ capacity`), stored column-major in the first `m²`
    /// entries of `a`'s storage (leading dimension `m`). No allocation.
    pub(crate) fn set_dim(&mut self, m: usize) {
        self.dim = m.min(self.piv.len());
    }

    /// The storage of the `dim × dim` matrix, column-major with leading dimension `dim`.
    pub(crate) fn block_mut(&mut self) -> &mut [f64] {
        let m = self.dim;
        &mut self.a.as_mut_slice()[..m * m]
    }

    /// Factor the matrix in place.
    pub(crate) fn factor(&mut self) -> Result<(), Singular> {
        let n = self.dim;
        let a = &mut self.a.as_mut_slice()[..n * n]; // column-major: a[i + j*n]
        if a.iter().any(|v| !v.is_finite()) {
            return Err(Singular);
        }
        for k in 0..n {
            // pivot search in column k
            let mut p = k;
            let mut best = a[k + k * n].abs();
            for i in (k + 1)..n {
                let v = a[i + k * n].abs();
                if v > best {
                    best = v;
                    p = i;
                }
            }
            if best == 0.0 || !best.is_finite() {
                return Err(Singular);
            }
            self.piv[k] = p;
            if p != k {
                for j in 0..n {
                    a.swap(k + j * n, p + j * n);
                }
            }
            let inv = 1.0 / a[k + k * n];
            // column k below the pivot (L), then the columns right of it
            let (left, right) = a.split_at_mut((k + 1) * n);
            let lk = &mut left[k * n + k + 1..];
            for l in lk.iter_mut() {
                *l *= inv;
            }
            for col in right.chunks_exact_mut(n) {
                let akj = col[k];
                if akj != 0.0 {
                    for (c, l) in col[k + 1..].iter_mut().zip(lk.iter()) {
                        *c -= l * akj;
                    }
                }
            }
        }
        Ok(())
    }

    /// Solve `A x = b` in place using the factors (call `factor` first); `b` has `dim`
    /// entries.
    pub(crate) fn solve(&self, b: &mut [f64]) {
        let n = self.dim;
        let a = &self.a.as_slice()[..n * n];
        for k in 0..n {
            let p = self.piv[k];
            if p != k {
                b.swap(k, p);
            }
        }
        if n == 0 {
            return;
        }
        // forward: L y = b (unit diagonal), column oriented
        for (j, col) in a.chunks_exact(n).enumerate() {
            let (head, tail) = b[..n].split_at_mut(j + 1);
            let bj = head[j];
            if bj != 0.0 {
                for (bi, l) in tail.iter_mut().zip(&col[j + 1..]) {
                    *bi -= l * bj;
                }
            }
        }
        // backward: U x = y
        for (j, col) in a.chunks_exact(n).enumerate().rev() {
            let (head, tail) = b[..n].split_at_mut(j);
            tail[0] /= col[j];
            let bj = tail[0];
            if bj != 0.0 {
                for (bi, u) in head.iter_mut().zip(&col[..j]) {
                    *bi -= u * bj;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_nalgebra_lu() {
        // deterministic pseudo-random matrices (LCG), incl. ones needing pivoting
        let mut seed: u64 = 0x1234_5678_9abc_def1;
        let mut rnd = move || {
            seed = seed
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            ((seed >> 11) as f64) / ((1u64 << 53) as f64) - 0.5
        };
        for n in [1usize, 2, 3, 7, 15, 60] {
            let mut lu = DenseLu::new(n);
            let m = DMatrix::from_fn(n, n, |i, j| if i == j { 1e-3 } else { rnd() });
            let b: Vec<f64> = (0..n).map(|_| rnd()).collect();
            lu.a.copy_from(&m);
            lu.factor().unwrap();
            let mut x = b.clone();
            lu.solve(&mut x);
            let reference = m
                .clone()
                .lu()
                .solve(&nalgebra::DVector::from_vec(b.clone()))
                .unwrap();
            let r = &m * nalgebra::DVector::from_vec(x.clone())
                - nalgebra::DVector::from_vec(b.clone());
            assert!(r.amax() < 1e-10, "n={n} residual {}", r.amax());
            for i in 0..n {
                assert!((x[i] - reference[i]).abs() <= 1e-9 * (1.0 + reference[i].abs()));
            }
        }
    }

    #[test]
    fn singular_detected() {
        let mut lu = DenseLu::new(2);
        lu.a.copy_from(&DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 4.0]));
        assert_eq!(lu.factor(), Err(Singular));
        let mut lu = DenseLu::new(2);
        lu.a.copy_from(&DMatrix::from_row_slice(2, 2, &[f64::NAN, 2.0, 2.0, 4.0]));
        assert_eq!(lu.factor(), Err(Singular));
    }
}

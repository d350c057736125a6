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
    a: DMatrix<f64>,
    piv: Vec<usize>,
    dim: usize,
    /// Per column (`dim <= 64`): a superset of the rows whose entry is non-zero (see
    /// [`DenseLu::factor`]).
    nz: Vec<u64>,
    /// After `factor` (`dim <= 64`): the entries in `nz` of L (below the diagonal) and of
    /// U (above it), column by column (column j's at `start[j]..start[j + 1]`), for the
    /// solves; and U's diagonal.
    l: Compressed,
    u: Compressed,
    diag: Vec<f64>,
    /// Were they gathered by the last `factor`?
    sparse: bool,
    /// `Some(m)` while the block's first m² entries are exact zeros outside the column sets
    /// `nz[..m]` (after a sparse elimination of an m × m block): the next block is then
    /// cleared by zeroing those sets' entries instead of all m².
    clean: Option<usize>,
}

/// Column-compressed entries (capacity `n²`, so no allocation after construction).
#[derive(Clone, Debug)]
struct Compressed {
    row: Vec<usize>,
    val: Vec<f64>,
    start: Vec<usize>,
}

impl Compressed {
    fn new(n: usize) -> Self {
        Compressed {
            row: Vec::with_capacity(n * n),
            val: Vec::with_capacity(n * n),
            start: vec![0; n + 1],
        }
    }

    fn clear(&mut self) {
        self.row.clear();
        self.val.clear();
    }

    fn column(&self, j: usize) -> (&[usize], &[f64]) {
        let (lo, hi) = (self.start[j], self.start[j + 1]);
        (&self.row[lo..hi], &self.val[lo..hi])
    }
}

/// The rows in bit set `m`, ascending.
#[inline]
fn bits(mut m: u64) -> impl Iterator<Item = usize> {
    std::iter::from_fn(move || {
        if m == 0 {
            None
        } else {
            let i = m.trailing_zeros() as usize;
            m &= m - 1;
            Some(i)
        }
    })
}

/// The rows `k + 1..` as a bit set.
#[inline]
fn above(k: usize) -> u64 {
    if k >= 63 {
        0
    } else {
        !0u64 << (k + 1)
    }
}

/// The rows `..k` as a bit set.
#[inline]
fn below(k: usize) -> u64 {
    if k >= 64 {
        !0
    } else {
        (1u64 << k) - 1
    }
}

/// The pivot row of column `col` at elimination step `k`: the largest modulus among row `k`
/// and the candidate `rows` below it (ascending; the first one on ties).
#[inline]
fn pivot(col: &[f64], k: usize, rows: impl Iterator<Item = usize>) -> Result<usize, Singular> {
    let mut p = k;
    let mut best = col[k].abs();
    for i in rows {
        let v = col[i].abs();
        if v > best {
            best = v;
            p = i;
        }
    }
    if best == 0.0 || !best.is_finite() {
        return Err(Singular);
    }
    Ok(p)
}

impl DenseLu {
    pub(crate) fn new(n: usize) -> Self {
        DenseLu {
            a: DMatrix::zeros(n, n),
            piv: vec![0; n],
            dim: n,
            nz: vec![0; n],
            l: Compressed::new(n),
            u: Compressed::new(n),
            diag: vec![0.0; n],
            sparse: false,
            clean: None,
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
        self.clean = None;
        &mut self.a.as_mut_slice()[..m * m]
    }

    /// Factor the matrix in place.
    ///
    /// Up to 64 rows the elimination visits only the entries that can be non-zero (a bit
    /// set per column, `nz`, kept through the row swaps and the updates): an entry outside
    /// them is an exact zero, and the dense elimination's update `a_ij - l_ik a_kj` by an
    /// exact zero `l_ik` leaves `a_ij` as it is, so every factor entry has the bits of the
    /// dense elimination's but possibly for the sign of a zero (`-0 - (-0) = +0`). Pivots
    /// are searched among the same candidates in the same order (an exact zero never beats
    /// the running maximum), so the permutation is the same. The non-zero entries of L and
    /// U are then gathered for [`DenseLu::solve`].
    pub(crate) fn factor(&mut self) -> Result<(), Singular> {
        self.sparse = self.dim <= 64;
        if self.sparse {
            return self.factor_sparse();
        }
        self.factor_dense()
    }

    fn factor_sparse(&mut self) -> Result<(), Singular> {
        let n = self.dim;
        let a = &self.a.as_slice()[..n * n]; // column-major: a[i + j*n]
        let mut finite = true;
        for (col, m) in a.chunks_exact(n.max(1)).zip(self.nz[..n].iter_mut()) {
            let mut bitset = 0u64;
            for (i, v) in col.iter().enumerate() {
                finite &= v.is_finite();
                bitset |= u64::from(*v != 0.0) << i;
            }
            *m = bitset;
        }
        if !finite {
            return Err(Singular);
        }
        self.eliminate_sparse()
    }

    /// [`DenseLu::factor`] of a block whose non-zero entries the caller knows: `nz[j]` (from
    /// [`DenseLu::block_and_nz_mut`]) holds, for each column `j`, exactly the rows whose entry is
    /// non-zero, and every entry is finite. The same factors as `factor` (which finds the
    /// same sets by scanning all `dim²` entries) without the scan. `dim <= 64` only.
    pub(crate) fn factor_known_nz(&mut self) -> Result<(), Singular> {
        debug_assert!(self.dim <= 64);
        debug_assert!({
            let n = self.dim;
            let a = &self.a.as_slice()[..n * n];
            a.chunks_exact(n.max(1)).zip(&self.nz[..n]).all(|(col, m)| {
                col.iter()
                    .enumerate()
                    .all(|(i, v)| v.is_finite() && (*v != 0.0) == (m >> i & 1 == 1))
            })
        });
        self.sparse = true;
        self.eliminate_sparse()
    }

    /// The block ([`DenseLu::block_mut`]) and the column bit sets of
    /// [`DenseLu::factor_known_nz`] (`dim` of them).
    pub(crate) fn block_and_nz_mut(&mut self) -> (&mut [f64], &mut [u64]) {
        let m = self.dim;
        self.clean = None;
        (&mut self.a.as_mut_slice()[..m * m], &mut self.nz[..m])
    }

    /// [`DenseLu::block_and_nz_mut`] with the block set to zero (after a sparse elimination
    /// of a block of this size only the entries of its column sets are written: the rest
    /// are zeros already).
    pub(crate) fn zeroed_block_and_nz_mut(&mut self) -> (&mut [f64], &mut [u64]) {
        let m = self.dim;
        let clean = self.clean == Some(m);
        let (a, nz) = self.block_and_nz_mut();
        if clean {
            for (col, &set) in a.chunks_exact_mut(m.max(1)).zip(nz.iter()) {
                for i in bits(set) {
                    col[i] = 0.0;
                }
            }
            debug_assert!(a.iter().all(|v| *v == 0.0));
        } else {
            a.fill(0.0);
        }
        (a, nz)
    }

    /// The elimination of [`DenseLu::factor`] on the block, its bit sets `nz` set.
    fn eliminate_sparse(&mut self) -> Result<(), Singular> {
        let n = self.dim;
        // entries outside the column sets are exact zeros on entry (the sets were read from
        // the block, or recorded by its writer) and stay so: a swap moves a set's bits with
        // its values, an update adds the pivot column's set
        self.clean = Some(n);
        if n == 0 {
            self.l.start[0] = 0;
            self.u.start[0] = 0;
            return Ok(());
        }
        let a = &mut self.a.as_mut_slice()[..n * n]; // column-major: a[i + j*n]
        let nz = &mut self.nz[..n];
        for k in 0..n {
            let p = pivot(&a[k * n..(k + 1) * n], k, bits(nz[k] & above(k)))?;
            self.piv[k] = p;
            if p != k {
                let (bk, bp) = (1u64 << k, 1u64 << p);
                for (j, m) in nz.iter_mut().enumerate() {
                    // a column with neither row in its set holds exact zeros in both
                    if *m & (bk | bp) == 0 {
                        continue;
                    }
                    a.swap(k + j * n, p + j * n);
                    if (*m & bk == 0) != (*m & bp == 0) {
                        *m ^= bk | bp;
                    }
                }
            }
            let inv = 1.0 / a[k + k * n];
            let lk = nz[k] & above(k);
            if lk == 0 {
                continue;
            }
            for i in bits(lk) {
                a[i + k * n] *= inv;
            }
            for j in k + 1..n {
                // row k of a column whose set lacks it is an exact zero
                if nz[j] & (1u64 << k) == 0 {
                    continue;
                }
                let akj = a[k + j * n];
                if akj != 0.0 {
                    for i in bits(lk) {
                        let l = a[i + k * n];
                        a[i + j * n] -= l * akj;
                    }
                    nz[j] |= lk;
                }
            }
        }
        self.l.clear();
        self.u.clear();
        for (j, col) in a.chunks_exact(n).enumerate() {
            self.l.start[j] = self.l.row.len();
            self.u.start[j] = self.u.row.len();
            for i in bits(nz[j] & below(j)) {
                self.u.row.push(i);
                self.u.val.push(col[i]);
            }
            for i in bits(nz[j] & above(j)) {
                self.l.row.push(i);
                self.l.val.push(col[i]);
            }
            self.diag[j] = col[j];
        }
        self.l.start[n] = self.l.row.len();
        self.u.start[n] = self.u.row.len();
        Ok(())
    }

    fn factor_dense(&mut self) -> Result<(), Singular> {
        let n = self.dim;
        self.clean = None;
        let a = &mut self.a.as_mut_slice()[..n * n]; // column-major: a[i + j*n]
        if a.iter().any(|v| !v.is_finite()) {
            return Err(Singular);
        }
        for k in 0..n {
            let p = pivot(&a[k * n..(k + 1) * n], k, (k + 1)..n)?;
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
        if self.sparse {
            self.solve_sparse(b);
        } else {
            self.solve_dense(b);
        }
    }

    /// The dense solve over the entries in `nz` only: the same operations in the same
    /// order on every entry of `b`, but for the terms `l * b_j` with an exact zero `l`,
    /// which leave the entry as it is (up to the sign of a zero entry).
    fn solve_sparse(&self, b: &mut [f64]) {
        let n = self.dim;
        let b = &mut b[..n];
        for k in 0..n {
            let p = self.piv[k];
            if p != k {
                b.swap(k, p);
            }
        }
        for j in 0..n {
            let bj = b[j];
            if bj != 0.0 {
                let (rows, vals) = self.l.column(j);
                for (&i, &l) in rows.iter().zip(vals) {
                    b[i] -= l * bj;
                }
            }
        }
        for j in (0..n).rev() {
            b[j] /= self.diag[j];
            let bj = b[j];
            if bj != 0.0 {
                let (rows, vals) = self.u.column(j);
                for (&i, &u) in rows.iter().zip(vals) {
                    b[i] -= u * bj;
                }
            }
        }
    }

    fn solve_dense(&self, b: &mut [f64]) {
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

    /// Deterministic pseudo-random numbers in [0, 1) (64-bit LCG, the top 53 bits).
    fn lcg(mut seed: u64) -> impl FnMut() -> f64 {
        move || {
            seed = seed
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            ((seed >> 11) as f64) / ((1u64 << 53) as f64)
        }
    }

    #[test]
    fn matches_nalgebra_lu() {
        // deterministic pseudo-random matrices (LCG), incl. ones needing pivoting
        let mut unit = lcg(0x1234_5678_9abc_def1);
        let mut rnd = move || unit() - 0.5;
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
    fn sparse_elimination_is_the_dense_one() {
        // sparse matrices (about 8 % of the entries besides the diagonal, some rows needing
        // pivots): the bit-set elimination and solve give the dense ones' permutation,
        // factor and solution bits (`==`: but for the sign of a zero)
        let mut rnd = lcg(0x0bad_cafe_1234_5678);
        for n in [1usize, 2, 5, 36, 58, 64] {
            for _ in 0..4 {
                let m = DMatrix::from_fn(n, n, |i, j| {
                    let r = rnd();
                    if i == j {
                        if r < 0.2 {
                            0.0
                        } else {
                            1.0 + r
                        }
                    } else if r < 0.08 {
                        rnd() - 0.5
                    } else {
                        0.0
                    }
                });
                let b: Vec<f64> = (0..n).map(|_| rnd() - 0.5).collect();
                let mut sparse = DenseLu::new(n);
                let mut dense = DenseLu::new(n);
                sparse.a.copy_from(&m);
                dense.a.copy_from(&m);
                let rs = sparse.factor();
                let rd = dense.factor_dense();
                assert_eq!(rs, rd, "n={n}");
                if rs.is_err() {
                    continue;
                }
                assert!(sparse.sparse);
                assert_eq!(sparse.piv, dense.piv, "n={n}");
                for (x, y) in sparse.a.iter().zip(dense.a.iter()) {
                    assert!(x == y, "n={n}: {x} vs {y}");
                }
                let (mut xs, mut xd) = (b.clone(), b.clone());
                sparse.solve_sparse(&mut xs);
                dense.solve_dense(&mut xd);
                for (x, y) in xs.iter().zip(&xd) {
                    assert!(x == y, "n={n}: {x} vs {y}");
                }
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

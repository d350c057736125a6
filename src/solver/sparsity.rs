//! Structural sparsity of the Jacobian and its Curtis–Powell–Reid column groups.
//!
//! A. R. Curtis, M. J. D. Powell, J. K. Reid, "On the estimation of sparse Jacobian
//! matrices", J. Inst. Maths Applics 13 (1974) 117-119: columns of `df/dx` that share no
//! row can be differenced with one right-hand side, perturbing all of them at once; each
//! row of the result then reads one perturbed state only. Given a pattern that holds every
//! state each `f_i` reads (the system's declaration, [`super::OdeSystem::sparsity`]), the
//! grouped difference of entry `(i, j)` evaluates `f_i` at the same arguments as the
//! column-by-column one, so it is the same number, bit for bit, for a deterministic `f`.
//! The groups come from a greedy colouring in largest-first order (columns with more rows
//! first, ties by index), deterministic and allocation-free once sized.

/// The structural sparsity pattern of `df/dx` of an `n`-state system: entry `(i, j)` is
/// set where `f_i` may read `x_j`. Column-wise bit sets.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Sparsity {
    n: usize,
    words: usize,
    bits: Vec<u64>,
}

impl Sparsity {
    /// An empty pattern for `n` states.
    #[must_use]
    pub fn new(n: usize) -> Self {
        let words = n.div_ceil(64);
        Sparsity {
            n,
            words,
            bits: vec![0; words * n],
        }
    }

    #[must_use]
    pub fn dim(&self) -> usize {
        self.n
    }

    /// Removes every entry.
    pub fn clear(&mut self) {
        self.bits.fill(0);
    }

    /// Sets entry `(i, j)`: `f_i` reads `x_j` (ignored outside the matrix).
    pub fn insert(&mut self, i: usize, j: usize) {
        if i < self.n && j < self.n {
            self.bits[j * self.words + i / 64] |= 1u64 << (i % 64);
        }
    }

    #[must_use]
    pub fn contains(&self, i: usize, j: usize) -> bool {
        i < self.n && j < self.n && self.bits[j * self.words + i / 64] >> (i % 64) & 1 == 1
    }

    fn column(&self, j: usize) -> &[u64] {
        &self.bits[j * self.words..(j + 1) * self.words]
    }

    /// Number of entries in column `j`.
    #[must_use]
    pub fn column_count(&self, j: usize) -> usize {
        self.column(j).iter().map(|w| w.count_ones() as usize).sum()
    }

    /// The rows of column `j`, ascending.
    pub fn rows(&self, j: usize) -> impl Iterator<Item = usize> + '_ {
        self.column(j).iter().enumerate().flat_map(|(k, &w)| {
            let mut bits = w;
            std::iter::from_fn(move || {
                if bits == 0 {
                    return None;
                }
                let b = bits.trailing_zeros() as usize;
                bits &= bits - 1;
                Some(64 * k + b)
            })
        })
    }
}

/// Column groups of a pattern: the columns of group `g` are
/// `cols[start[g]..start[g + 1]]`, ascending within a group.
#[derive(Clone, Debug)]
pub(crate) struct Groups {
    /// The pattern the groups were made for (valid if `made`).
    pattern: Sparsity,
    made: bool,
    pub cols: Vec<usize>,
    pub start: Vec<usize>,
    pub count: usize,
    /// Work space: the columns in colouring order, each column's colour, each colour's rows.
    order: Vec<usize>,
    colour: Vec<usize>,
    union: Vec<u64>,
}

impl Groups {
    pub(crate) fn new(n: usize) -> Self {
        let pattern = Sparsity::new(n);
        let words = pattern.words;
        Groups {
            pattern,
            made: false,
            cols: Vec::with_capacity(n),
            start: vec![0; n + 1],
            count: 0,
            order: Vec::with_capacity(n),
            colour: vec![0; n],
            union: vec![0; words * n],
        }
    }

    /// Makes the groups of the columns `j` of `pattern` with `differenced(j)` (the others
    /// are left out) unless they were made for this pattern already. Columns with an empty
    /// pattern are left out too (they are exactly zero).
    pub(crate) fn update(&mut self, pattern: &Sparsity, differenced: impl Fn(usize) -> bool) {
        if self.made && self.pattern == *pattern {
            return;
        }
        let n = pattern.n;
        let words = pattern.words;
        self.order.clear();
        self.order
            .extend((0..n).filter(|&j| differenced(j) && pattern.column_count(j) > 0));
        // largest first, ties by index (an unstable sort does not allocate)
        self.order
            .sort_unstable_by_key(|&j| (std::cmp::Reverse(pattern.column_count(j)), j));
        self.colour.fill(usize::MAX);
        self.union.fill(0);
        let mut colours = 0;
        for &j in &self.order {
            let col = pattern.column(j);
            let c = (0..colours)
                .find(|&c| {
                    self.union[c * words..(c + 1) * words]
                        .iter()
                        .zip(col)
                        .all(|(u, w)| u & w == 0)
                })
                .unwrap_or(colours);
            colours = colours.max(c + 1);
            for (u, w) in self.union[c * words..(c + 1) * words].iter_mut().zip(col) {
                *u |= w;
            }
            self.colour[j] = c;
        }
        // columns by colour, ascending within each
        self.cols.clear();
        for c in 0..colours {
            self.start[c] = self.cols.len();
            let colour = &self.colour;
            self.cols.extend((0..n).filter(|&j| colour[j] == c));
        }
        self.start[colours] = self.cols.len();
        self.count = colours;
        self.pattern.clone_from(pattern);
        self.made = true;
    }

    /// The pattern the groups were made for.
    pub(crate) fn pattern(&self) -> &Sparsity {
        &self.pattern
    }

    /// Is column `j` in a group (differenced, with a non-empty pattern)?
    pub(crate) fn differenced(&self, j: usize) -> bool {
        self.made && self.colour[j] != usize::MAX
    }

    pub(crate) fn group(&self, g: usize) -> &[usize] {
        &self.cols[self.start[g]..self.start[g + 1]]
    }
}

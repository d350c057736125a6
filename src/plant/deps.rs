//! Structural dependencies: the set of continuous states a computed quantity reads, for the
//! sparsity pattern of the plant's Jacobian (`PlantSystem::sparsity`).
//!
//! A quantity's [`Deps`] holds state `j` whenever its evaluation reads `x_j` — as a value or
//! through a branch — directly or through another quantity; a quantity that depends on
//! parameters, held inputs and latched modes only has [`Deps::NONE`]. The components declare
//! the dependencies of their results next to their equations (`*_deps` functions, given the
//! dependencies of their inputs) where the results read different subsets of the inputs;
//! where every result reads every input the system takes the union. The declarations must be
//! supersets: a right-hand side that reads a state its declaration leaves out makes the
//! grouped finite-difference Jacobian wrong (checked against a dense one in the plant's tests).

use std::ops::{BitOr, BitOrAssign};

/// A set of state indices (at most 128 states).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Deps(u128);

impl Deps {
    /// Reads no state.
    pub const NONE: Deps = Deps(0);

    /// Reads state `j` only.
    #[must_use]
    pub const fn state(j: usize) -> Deps {
        assert!(j < 128, "Deps holds at most 128 states");
        Deps(1u128 << j)
    }

    /// `self` if `cond`, else [`Deps::NONE`] (a read that happens in one branch only).
    #[must_use]
    pub fn when(self, cond: bool) -> Deps {
        if cond {
            self
        } else {
            Deps::NONE
        }
    }

    #[must_use]
    pub fn contains(self, j: usize) -> bool {
        j < 128 && self.0 >> j & 1 == 1
    }

    /// The states, ascending.
    pub fn iter(self) -> impl Iterator<Item = usize> {
        let mut bits = self.0;
        std::iter::from_fn(move || {
            if bits == 0 {
                return None;
            }
            let j = bits.trailing_zeros() as usize;
            bits &= bits - 1;
            Some(j)
        })
    }

    #[must_use]
    pub fn count(self) -> u32 {
        self.0.count_ones()
    }
}

impl BitOr for Deps {
    type Output = Deps;
    fn bitor(self, rhs: Deps) -> Deps {
        Deps(self.0 | rhs.0)
    }
}

impl BitOrAssign for Deps {
    fn bitor_assign(&mut self, rhs: Deps) {
        self.0 |= rhs.0;
    }
}

/// The union of several sets.
#[must_use]
pub fn all<const K: usize>(sets: [Deps; K]) -> Deps {
    sets.into_iter().fold(Deps::NONE, |a, b| a | b)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn set_operations() {
        let a = Deps::state(3) | Deps::state(100);
        assert!(a.contains(3) && a.contains(100) && !a.contains(4) && !a.contains(200));
        assert_eq!(a.iter().collect::<Vec<_>>(), vec![3, 100]);
        assert_eq!(a.count(), 2);
        assert_eq!(a.when(false), Deps::NONE);
        assert_eq!(all([Deps::state(1), Deps::NONE, Deps::state(2)]).count(), 2);
    }
}

//! Controller state serialization (part of the FMU state, design.md "Determinism").
//!
//! The controller does not depend on the FMI layer, so it serializes into a plain
//! `Vec<f64>`: every field is stored as an `f64` (integers and booleans exactly, since
//! |n| < 2^53), and restored in the same order. [`persist_fields!`] writes the two
//! directions for a struct from one field list so that they cannot drift apart.

/// Reads back what [`Persist::save`] wrote; every read fails cleanly on truncation.
pub struct Cursor<'a> {
    data: &'a [f64],
    pos: usize,
}

impl<'a> Cursor<'a> {
    pub fn new(data: &'a [f64]) -> Self {
        Cursor { data, pos: 0 }
    }

    pub fn take(&mut self) -> Result<f64, String> {
        let v = self
            .data
            .get(self.pos)
            .copied()
            .ok_or_else(|| format!("controller state truncated at value {}", self.pos))?;
        self.pos += 1;
        Ok(v)
    }

    pub fn remaining(&self) -> usize {
        self.data.len().saturating_sub(self.pos)
    }
}

/// A value that is part of the controller state.
pub trait Persist: Sized {
    fn save(&self, out: &mut Vec<f64>);
    fn load(&mut self, c: &mut Cursor<'_>) -> Result<(), String>;
}

impl Persist for f64 {
    fn save(&self, out: &mut Vec<f64>) {
        out.push(*self);
    }
    fn load(&mut self, c: &mut Cursor<'_>) -> Result<(), String> {
        *self = c.take()?;
        Ok(())
    }
}

impl Persist for bool {
    fn save(&self, out: &mut Vec<f64>) {
        out.push(if *self { 1.0 } else { 0.0 });
    }
    fn load(&mut self, c: &mut Cursor<'_>) -> Result<(), String> {
        let v = c.take()?;
        *self = if v == 1.0 {
            true
        } else if v == 0.0 {
            false
        } else {
            return Err(format!("invalid boolean {v} in controller state"));
        };
        Ok(())
    }
}

fn integer(v: f64, lo: f64, hi: f64) -> Result<f64, String> {
    if v.fract() == 0.0 && v >= lo && v <= hi {
        Ok(v)
    } else {
        Err(format!("invalid integer {v} in controller state"))
    }
}

impl Persist for i32 {
    fn save(&self, out: &mut Vec<f64>) {
        out.push(f64::from(*self));
    }
    fn load(&mut self, c: &mut Cursor<'_>) -> Result<(), String> {
        let v = integer(c.take()?, f64::from(i32::MIN), f64::from(i32::MAX))?;
        *self = v as i32;
        Ok(())
    }
}

impl Persist for u32 {
    fn save(&self, out: &mut Vec<f64>) {
        out.push(f64::from(*self));
    }
    fn load(&mut self, c: &mut Cursor<'_>) -> Result<(), String> {
        let v = integer(c.take()?, 0.0, f64::from(u32::MAX))?;
        *self = v as u32;
        Ok(())
    }
}

impl Persist for u64 {
    fn save(&self, out: &mut Vec<f64>) {
        out.push(*self as f64);
    }
    fn load(&mut self, c: &mut Cursor<'_>) -> Result<(), String> {
        let v = integer(c.take()?, 0.0, 9.007_199_254_740_992e15)?;
        *self = v as u64;
        Ok(())
    }
}

impl<T: Persist, const N: usize> Persist for [T; N] {
    fn save(&self, out: &mut Vec<f64>) {
        for x in self {
            x.save(out);
        }
    }
    fn load(&mut self, c: &mut Cursor<'_>) -> Result<(), String> {
        for x in self.iter_mut() {
            x.load(c)?;
        }
        Ok(())
    }
}

/// Implements [`Persist`] for a struct from the list of its fields (all `Persist`). The list
/// is exhaustive: a field neither listed nor named after `skip` (recomputed, not state) is a
/// compile error, so that no state is silently lost from the FMU state.
#[macro_export]
macro_rules! persist_fields {
    ($ty:ident { $($f:ident),* $(,)? }) => {
        $crate::persist_fields!($ty { $($f),* } skip {});
    };
    ($ty:ident { $($f:ident),* $(,)? } skip { $($s:ident),* $(,)? }) => {
        impl $crate::controller::persist::Persist for $ty {
            fn save(&self, out: &mut Vec<f64>) {
                let $ty { $($f,)* $($s: _,)* } = self;
                $( $crate::controller::persist::Persist::save($f, out); )*
            }
            fn load(
                &mut self,
                c: &mut $crate::controller::persist::Cursor<'_>,
            ) -> Result<(), String> {
                $( $crate::controller::persist::Persist::load(&mut self.$f, c)?; )*
                Ok(())
            }
        }
    };
}

/// Implements [`Persist`] for a fieldless enum through a table of its variants.
#[macro_export]
macro_rules! persist_enum {
    ($ty:ty { $($v:path),* $(,)? }) => {
        impl $crate::controller::persist::Persist for $ty {
            fn save(&self, out: &mut Vec<f64>) {
                let table = [$($v),*];
                let k = table.iter().position(|x| x == self).unwrap_or(0);
                out.push(k as f64);
            }
            fn load(
                &mut self,
                c: &mut $crate::controller::persist::Cursor<'_>,
            ) -> Result<(), String> {
                let table = [$($v),*];
                let v = c.take()?;
                let k = if v.fract() == 0.0 && v >= 0.0 { v as usize } else { usize::MAX };
                *self = *table.get(k).ok_or_else(|| {
                    format!("invalid {} code {v} in controller state", stringify!($ty))
                })?;
                Ok(())
            }
        }
    };
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, Default, PartialEq)]
    struct S {
        a: f64,
        b: bool,
        n: i32,
        k: [u64; 2],
    }
    crate::persist_fields!(S { a, b, n, k });

    #[test]
    fn round_trip_is_bit_identical_and_truncation_fails() {
        let s = S {
            a: 0.1 + 0.2,
            b: true,
            n: -7,
            k: [3, 1 << 40],
        };
        let mut buf = Vec::new();
        s.save(&mut buf);
        let mut r = S::default();
        r.load(&mut Cursor::new(&buf)).unwrap();
        assert_eq!(r, s);
        assert_eq!(r.a.to_bits(), s.a.to_bits());
        let mut r2 = S::default();
        assert!(r2.load(&mut Cursor::new(&buf[..3])).is_err());
        let mut bad = buf.clone();
        bad[1] = 0.5;
        assert!(S::default().load(&mut Cursor::new(&bad)).is_err());
    }
}

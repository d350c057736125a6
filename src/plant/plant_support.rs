//! Shared helpers for the plant components (no spec section of its own).
//!
//! * [`ParamError`]: the typed error every `*Params::validate` returns.
//! * [`clamp`]: a clamp that never panics (unlike `f64::clamp`, which panics when
//!   `lo > hi` — possible here when bounds come from host-set parameters).
//! * [`smooth_sign`]: the spec's `sgn_ε(x) = tanh(x / x_ε)` (spec §1), with `x_ε <= 0` meaning
//!   the hard sign.
//! * [`solve_bracketed`]: a bracketed scalar root finder (Illinois regula falsi with a bisection
//!   safeguard). No allocation; terminates after a bounded number of iterations for any input.

use std::fmt;

/// A parameter set failed validation: which parameter, and why.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ParamError {
    /// Name of the offending field (the spec symbol, Rust spelling).
    pub parameter: &'static str,
    /// Human-readable requirement that was violated.
    pub requirement: &'static str,
}

impl fmt::Display for ParamError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "invalid parameter `{}`: {}",
            self.parameter, self.requirement
        )
    }
}

impl std::error::Error for ParamError {}

/// `Ok` if `value` is finite and `> 0`.
pub fn require_positive(parameter: &'static str, value: f64) -> Result<(), ParamError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(ParamError {
            parameter,
            requirement: "must be finite and > 0",
        })
    }
}

/// `Ok` if `value` is finite and `>= 0`.
pub fn require_non_negative(parameter: &'static str, value: f64) -> Result<(), ParamError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(ParamError {
            parameter,
            requirement: "must be finite and >= 0",
        })
    }
}

/// `Ok` if `value` is finite.
pub fn require_finite(parameter: &'static str, value: f64) -> Result<(), ParamError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(ParamError {
            parameter,
            requirement: "must be finite",
        })
    }
}

/// `Ok` if `lo <= value <= hi` (and finite).
pub fn require_in_range(
    parameter: &'static str,
    value: f64,
    lo: f64,
    hi: f64,
    requirement: &'static str,
) -> Result<(), ParamError> {
    if value.is_finite() && value >= lo && value <= hi {
        Ok(())
    } else {
        Err(ParamError {
            parameter,
            requirement,
        })
    }
}

/// `max(lo, min(x, hi))` evaluated as `x.max(lo).min(hi)`: never panics; if `lo > hi` the
/// result is `hi`.
#[inline]
#[must_use]
pub fn clamp(x: f64, lo: f64, hi: f64) -> f64 {
    x.max(lo).min(hi)
}

/// `x > 0` (false for NaN); reads better than `!(x > 0.0)`, which clippy rejects.
#[inline]
#[must_use]
pub fn is_positive(x: f64) -> bool {
    x > 0.0
}

/// Smooth sign `tanh(x / eps)` (spec §1). For `eps <= 0` the hard sign with `sgn(0) = 0`.
#[inline]
#[must_use]
pub fn smooth_sign(x: f64, eps: f64) -> f64 {
    if eps > 0.0 {
        (x / eps).tanh()
    } else if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// Result of [`solve_bracketed`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RootResult {
    /// Best estimate of the root.
    pub x: f64,
    /// Residual `f(x)`.
    pub residual: f64,
    /// Function evaluations used (including the two end points).
    pub evaluations: u32,
    /// `true` if the bracket shrank below the tolerance or an exact zero was hit; `false` if
    /// the end points did not bracket a sign change (then `x` is the end point with the
    /// smaller `|f|`) or the iteration limit was reached.
    pub converged: bool,
}

/// Root of a continuous scalar function on `[lo, hi]` by the Illinois variant of regula falsi,
/// with a bisection step whenever the bracket has not at least halved over two iterations.
///
/// `x_tol` is the absolute tolerance on the bracket width; at most `max_iter` iterations.
/// Never panics; a NaN residual is treated as positive (the bracket still shrinks).
pub fn solve_bracketed<F: FnMut(f64) -> f64>(
    mut f: F,
    lo: f64,
    hi: f64,
    x_tol: f64,
    max_iter: u32,
) -> RootResult {
    let (mut a, mut b) = if lo <= hi { (lo, hi) } else { (hi, lo) };
    let mut fa = f(a);
    let mut fb = f(b);
    let mut evaluations = 2;
    if fa == 0.0 {
        return RootResult {
            x: a,
            residual: fa,
            evaluations,
            converged: true,
        };
    }
    if fb == 0.0 {
        return RootResult {
            x: b,
            residual: fb,
            evaluations,
            converged: true,
        };
    }
    let positive = |v: f64| v >= 0.0 || v.is_nan();
    if positive(fa) == positive(fb) {
        let (x, residual) = if fa.abs() <= fb.abs() {
            (a, fa)
        } else {
            (b, fb)
        };
        return RootResult {
            x,
            residual,
            evaluations,
            converged: false,
        };
    }
    // `side` remembers which end was retained last time (Illinois halving).
    let mut side = 0_i8;
    let mut width_prev2 = f64::INFINITY;
    let mut width_prev1 = f64::INFINITY;
    let mut best = if fa.abs() <= fb.abs() {
        (a, fa)
    } else {
        (b, fb)
    };
    for _ in 0..max_iter {
        if (b - a) <= x_tol {
            return RootResult {
                x: best.0,
                residual: best.1,
                evaluations,
                converged: true,
            };
        }
        let width = b - a;
        let bisect = width > 0.5 * width_prev2;
        let mut x = if bisect || !(fa - fb).is_finite() || fa == fb {
            0.5 * (a + b)
        } else {
            (a * fb - b * fa) / (fb - fa)
        };
        if !(x > a && x < b) {
            x = 0.5 * (a + b);
        }
        let fx = f(x);
        evaluations += 1;
        if fx.abs() < best.1.abs() || best.1.is_nan() {
            best = (x, fx);
        }
        if fx == 0.0 {
            return RootResult {
                x,
                residual: fx,
                evaluations,
                converged: true,
            };
        }
        if positive(fx) == positive(fa) {
            a = x;
            fa = fx;
            if side == -1 && !bisect {
                fb *= 0.5;
            }
            side = -1;
        } else {
            b = x;
            fb = fx;
            if side == 1 && !bisect {
                fa *= 0.5;
            }
            side = 1;
        }
        width_prev2 = width_prev1;
        width_prev1 = width;
    }
    RootResult {
        x: best.0,
        residual: best.1,
        evaluations,
        converged: (b - a) <= x_tol,
    }
}

/// Saturates to ±f64::MAX (NaN → 0): keeps every output finite.
#[inline]
#[must_use]
pub fn saturate(x: f64) -> f64 {
    if x.is_nan() {
        0.0
    } else {
        clamp(x, -f64::MAX, f64::MAX)
    }
}

/// Helpers shared by the component unit tests: a relative error and a classical RK4
/// step of an autonomous system (a reference integrator independent of `solver`).
#[cfg(test)]
pub(crate) mod test_util {
    /// |a − b| / |b|.
    pub(crate) fn rel(a: f64, b: f64) -> f64 {
        (a - b).abs() / b.abs()
    }

    fn axpy<const N: usize>(x: &[f64; N], k: &[f64; N], a: f64) -> [f64; N] {
        let mut out = *x;
        for (o, ki) in out.iter_mut().zip(k.iter()) {
            *o += a * ki;
        }
        out
    }

    /// Classical RK4 step of an autonomous system.
    pub(crate) fn rk4<const N: usize, F: Fn(&[f64; N]) -> [f64; N]>(
        f: &F,
        x: &[f64; N],
        dt: f64,
    ) -> [f64; N] {
        let k1 = f(x);
        let k2 = f(&axpy(x, &k1, 0.5 * dt));
        let k3 = f(&axpy(x, &k2, 0.5 * dt));
        let k4 = f(&axpy(x, &k3, dt));
        let mut out = *x;
        for (i, o) in out.iter_mut().enumerate() {
            *o += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clamp_never_panics_and_matches_std_for_ordered_bounds() {
        assert_eq!(clamp(2.0, 0.0, 1.0), 1.0);
        assert_eq!(clamp(-2.0, 0.0, 1.0), 0.0);
        assert_eq!(clamp(0.5, 0.0, 1.0), 0.5);
        // Inverted bounds: no panic, result is `hi`.
        assert_eq!(clamp(0.5, 1.0, 0.0), 0.0);
    }

    #[test]
    fn saturate_keeps_values_finite() {
        assert_eq!(saturate(f64::NAN), 0.0);
        assert_eq!(saturate(f64::INFINITY), f64::MAX);
        assert_eq!(saturate(f64::NEG_INFINITY), -f64::MAX);
        assert_eq!(saturate(-3.5), -3.5);
    }

    #[test]
    fn smooth_sign_limits() {
        assert!((smooth_sign(10.0, 1.0) - 1.0).abs() < 1e-8);
        assert!((smooth_sign(-10.0, 1.0) + 1.0).abs() < 1e-8);
        assert_eq!(smooth_sign(0.0, 1.0), 0.0);
        assert_eq!(smooth_sign(0.0, 0.0), 0.0);
        assert_eq!(smooth_sign(-3.0, 0.0), -1.0);
    }

    #[test]
    fn root_finder_on_polynomial_and_step_like_functions() {
        let r = solve_bracketed(|x| x * x * x - 2.0, 0.0, 2.0, 1e-14, 200);
        assert!(r.converged);
        assert!((r.x - 2f64.cbrt()).abs() < 1e-12, "{r:?}");
        // Very flat then steep: Illinois alone would be slow, the safeguard bisects.
        let r = solve_bracketed(|x| (20.0 * (x - 0.7)).tanh().powi(3), 0.0, 1.0, 1e-12, 200);
        assert!(r.converged);
        assert!((r.x - 0.7).abs() < 1e-6, "{r:?}");
        assert!(r.evaluations < 200);
        // Not bracketed.
        let r = solve_bracketed(|x| x * x + 1.0, -1.0, 2.0, 1e-12, 50);
        assert!(!r.converged);
    }
}

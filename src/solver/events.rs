//! Zero-crossing helpers: sign bookkeeping, a vector Illinois root finder that
//! brackets the earliest crossing from the right, and the cubic Hermite
//! interpolant used as dense output.

/// Sign of an event function value: +1, -1, or 0 (exactly zero).
#[inline]
pub(crate) fn sgn(v: f64) -> i8 {
    if v > 0.0 {
        1
    } else if v < 0.0 {
        -1
    } else {
        0
    }
}

/// Has a component whose reference sign is `s` crossed when its value is `g`?
/// Reaching exactly zero counts as crossed (so the caller sees `g == 0` or the
/// new sign); a reference sign of 0 means "not yet determined" and never fires.
#[inline]
pub(crate) fn crossed(s: i8, g: f64) -> bool {
    match s {
        1 => g <= 0.0,
        -1 => g >= 0.0,
        _ => false,
    }
}

/// Bit mask of crossed components.
pub(crate) fn crossed_mask(sign: &[i8], g: &[f64]) -> u64 {
    let mut m = 0u64;
    for (i, (&s, &v)) in sign.iter().zip(g).enumerate() {
        if crossed(s, v) {
            m |= 1u64 << i;
        }
    }
    m
}

/// Bit mask of the components among `fired` whose reference sign was negative
/// (i.e. that crossed in the rising direction).
pub(crate) fn rising_mask(sign: &[i8], fired: u64) -> u64 {
    let mut m = 0u64;
    for (i, &s) in sign.iter().enumerate() {
        if fired & (1u64 << i) != 0 && s < 0 {
            m |= 1u64 << i;
        }
    }
    m
}

/// Maximum iterations of one root search (bisection alone would need ~60 to
/// reduce any f64 interval to its resolution).
const MAX_ITER: u32 = 200;

/// Bracketing root finder for a vector of event functions. Invariant: no
/// component has crossed at `tl`, at least one has crossed at `tr`. Secant
/// points are taken per crossed component; the earliest one is used (Illinois
/// weighting against stagnation, forced bisection if the bracket does not
/// halve in two iterations).
#[derive(Clone, Debug)]
pub(crate) struct RootFinder {
    pub tl: f64,
    pub tr: f64,
    tol: f64,
    wl: f64,
    wr: f64,
    last_side: i8,
    slow: u8,
    prev_width: f64,
    iter: u32,
}

impl RootFinder {
    pub(crate) fn new(tl: f64, tr: f64, tol: f64) -> Self {
        // never ask for less than the f64 resolution around t
        let tol = tol.max(8.0 * f64::EPSILON * tl.abs().max(tr.abs()));
        RootFinder {
            tl,
            tr,
            tol,
            wl: 1.0,
            wr: 1.0,
            last_side: 0,
            slow: 0,
            prev_width: tr - tl,
            iter: 0,
        }
    }

    /// Next trial time, or `None` when the bracket is narrower than the tolerance.
    pub(crate) fn next(&mut self, sign: &[i8], gl: &[f64], gr: &[f64]) -> Option<f64> {
        let w = self.tr - self.tl;
        if w <= self.tol || self.iter >= MAX_ITER {
            return None;
        }
        self.iter += 1;
        let theta = if self.slow >= 2 {
            self.slow = 0;
            0.5
        } else {
            let mut th = 1.0f64;
            for i in 0..sign.len() {
                if crossed(sign[i], gr[i]) {
                    let l = self.wl * gl[i];
                    let r = self.wr * gr[i];
                    let d = l - r;
                    if d != 0.0 {
                        let t = l / d;
                        if t.is_finite() && t < th {
                            th = t;
                        }
                    }
                }
            }
            th
        };
        let d = 0.5 * self.tol;
        let tm = (self.tl + theta * w).max(self.tl + d).min(self.tr - d);
        if tm > self.tl && tm < self.tr {
            Some(tm)
        } else {
            None
        }
    }

    fn after_update(&mut self, side: i8) {
        if side == self.last_side {
            // the same end moved twice: down-weight the end that stayed
            if side > 0 {
                self.wl *= 0.5;
            } else {
                self.wr *= 0.5;
            }
        } else {
            self.wl = 1.0;
            self.wr = 1.0;
        }
        self.last_side = side;
        let w = self.tr - self.tl;
        if w > 0.5 * self.prev_width {
            self.slow += 1;
        } else {
            self.slow = 0;
        }
        self.prev_width = w;
    }

    /// Nothing crossed at `tm`: the root is in `(tm, tr]`.
    pub(crate) fn set_left(&mut self, tm: f64) {
        self.tl = tm;
        self.after_update(-1);
    }

    /// Something crossed at `tm`: the earliest root is in `(tl, tm]`.
    pub(crate) fn set_right(&mut self, tm: f64) {
        self.tr = tm;
        self.after_update(1);
    }
}

/// Cubic Hermite interpolation on `[t0, t0 + h]` at fraction `theta`.
pub(crate) fn hermite(
    theta: f64,
    h: f64,
    x0: &[f64],
    f0: &[f64],
    x1: &[f64],
    f1: &[f64],
    out: &mut [f64],
) {
    let s = 1.0 - theta;
    let h00 = (1.0 + 2.0 * theta) * s * s;
    let h10 = theta * s * s * h;
    let h01 = theta * theta * (3.0 - 2.0 * theta);
    let h11 = -theta * theta * s * h;
    for i in 0..out.len() {
        out[i] = h00 * x0[i] + h10 * f0[i] + h01 * x1[i] + h11 * f1[i];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn solve(g: impl Fn(f64, &mut [f64]), sign: &[i8], t0: f64, t1: f64, tol: f64) -> (f64, f64) {
        let n = sign.len();
        let mut gl = vec![0.0; n];
        let mut gr = vec![0.0; n];
        let mut gm = vec![0.0; n];
        g(t0, &mut gl);
        g(t1, &mut gr);
        let mut rf = RootFinder::new(t0, t1, tol);
        while let Some(tm) = rf.next(sign, &gl, &gr) {
            g(tm, &mut gm);
            if crossed_mask(sign, &gm) != 0 {
                std::mem::swap(&mut gr, &mut gm);
                rf.set_right(tm);
            } else {
                std::mem::swap(&mut gl, &mut gm);
                rf.set_left(tm);
            }
        }
        (rf.tl, rf.tr)
    }

    #[test]
    fn finds_earliest_root_bracketed_from_right() {
        // three components, roots at 0.3 (falling), 0.7 (rising), cos root at pi/2/3
        let g = |t: f64, o: &mut [f64]| {
            o[0] = 0.3 - t;
            o[1] = (t - 0.7) * (1.0 + t * t);
            o[2] = (3.0 * t).cos();
        };
        let sign = [1i8, -1, 1];
        let (tl, tr) = solve(g, &sign, 0.0, 1.0, 1e-12);
        let root = std::f64::consts::FRAC_PI_2 / 3.0; // 0.5236 > 0.3
        assert!(tr - tl <= 1e-12);
        assert!(
            tl < 0.3 && tr >= 0.3 && (tr - 0.3).abs() < 1e-12,
            "{tl} {tr}"
        );
        assert!(root > tr);
        // strongly curved function: Illinois + bisection safeguard keep it fast
        let g2 = |t: f64, o: &mut [f64]| o[0] = (t - 1e-3).signum() * (t - 1e-3).abs().powf(0.1);
        let (tl, tr) = solve(g2, &[-1], 0.0, 1.0, 1e-12);
        assert!(tl < 1e-3 && tr >= 1e-3 && tr - tl <= 1e-12);
    }

    #[test]
    fn hermite_is_exact_for_cubics() {
        let p = |t: f64| 1.0 - 2.0 * t + 0.5 * t * t - 0.25 * t * t * t;
        let dp = |t: f64| -2.0 + t - 0.75 * t * t;
        let (t0, h) = (0.3, 0.7);
        let mut out = [0.0];
        for k in 0..=10 {
            let th = k as f64 / 10.0;
            hermite(
                th,
                h,
                &[p(t0)],
                &[dp(t0)],
                &[p(t0 + h)],
                &[dp(t0 + h)],
                &mut out,
            );
            assert!((out[0] - p(t0 + th * h)).abs() < 1e-14);
        }
    }
}

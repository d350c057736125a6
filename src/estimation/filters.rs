//! Filtering and derivative estimation — estimation-and-control.md §3.4.
//!
//! * [`Svf2`]: the online (causal) second-order state-variable filter
//!   `ẍ_f = ω_f²(u − x_f) − 2ζω_f ẋ_f`, outputs `x_f` (filtered) and `ẋ_f` (derivative),
//!   discretized exactly for a zero-order-hold input at the period `h`
//!   (`[x; ẋ]_{k+1} = A_d [x; ẋ]_k + B_d u_k`, `A_d = e^{Ah}`, `B_d = ∫₀ʰ e^{Aτ}dτ·B`).
//!   Defaults `f_f = 25 Hz`, `ζ = 0.8`, `h = 1 ms`. Allocation-free `update`, state
//!   readable/settable as two `f64` (for FMU state serialization).
//! * [`savgol`]: offline zero-phase Savitzky–Golay smoothing and first derivative (default
//!   window 31 samples, cubic); the ends use the asymmetric least-squares fit (order ≤ 2,
//!   [`END_ORDER`]) of the first/last full window evaluated at the end sample.
//! * [`noise_sigma`]: white-noise level of a sampled signal from its second differences.
//! * [`butter2_filtfilt`] + [`central_difference`]: the other offline option (2nd-order
//!   Butterworth, forward–backward, so zero phase and squared magnitude).

use nalgebra::{DMatrix, Matrix3};

use super::EstimError;

/// Causal second-order state-variable filter with an exact ZOH discretization (§3.4).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Svf2 {
    ad: [[f64; 2]; 2],
    bd: [f64; 2],
    /// `[x_f, ẋ_f]`
    x: [f64; 2],
}

impl Svf2 {
    /// Default cut-off of §3.4 [Hz].
    pub const F_DEFAULT: f64 = 25.0;
    /// Default damping of §3.4.
    pub const ZETA_DEFAULT: f64 = 0.8;

    /// A filter with natural frequency `f_hz` [Hz], damping `zeta` and period `h` [s].
    pub fn new(f_hz: f64, zeta: f64, h: f64) -> Result<Self, EstimError> {
        if !(f_hz.is_finite()
            && f_hz > 0.0
            && zeta.is_finite()
            && zeta > 0.0
            && h.is_finite()
            && h > 0.0)
        {
            return Err(EstimError::Config(format!(
                "SVF needs f > 0, zeta > 0, h > 0 (got f = {f_hz}, zeta = {zeta}, h = {h})"
            )));
        }
        let w = 2.0 * std::f64::consts::PI * f_hz;
        // Augmented [[A, B], [0, 0]]·h; its exponential holds A_d and B_d.
        let m = Matrix3::new(0.0, 1.0, 0.0, -w * w, -2.0 * zeta * w, w * w, 0.0, 0.0, 0.0) * h;
        let e = m.exp();
        Ok(Svf2 {
            ad: [[e[(0, 0)], e[(0, 1)]], [e[(1, 0)], e[(1, 1)]]],
            bd: [e[(0, 2)], e[(1, 2)]],
            x: [0.0, 0.0],
        })
    }

    /// The §3.4 default filter at the period `h`.
    pub fn with_defaults(h: f64) -> Result<Self, EstimError> {
        Self::new(Self::F_DEFAULT, Self::ZETA_DEFAULT, h)
    }

    /// Sets the steady state for a constant input `u` (`x_f = u`, `ẋ_f = 0`).
    pub fn reset(&mut self, u: f64) {
        self.x = [u, 0.0];
    }

    /// One period with input `u` held; returns the new `(x_f, ẋ_f)`. No allocation.
    #[inline]
    pub fn update(&mut self, u: f64) -> (f64, f64) {
        let [x0, x1] = self.x;
        self.x = [
            self.ad[0][0] * x0 + self.ad[0][1] * x1 + self.bd[0] * u,
            self.ad[1][0] * x0 + self.ad[1][1] * x1 + self.bd[1] * u,
        ];
        (self.x[0], self.x[1])
    }

    /// Filtered value `x_f`.
    pub fn value(&self) -> f64 {
        self.x[0]
    }
    /// Derivative estimate `ẋ_f`.
    pub fn derivative(&self) -> f64 {
        self.x[1]
    }
    /// The two state values, for serialization.
    pub fn state(&self) -> [f64; 2] {
        self.x
    }
    /// Restores a state from [`Svf2::state`].
    pub fn set_state(&mut self, s: [f64; 2]) {
        self.x = s;
    }
}

/// Least-squares polynomial weights: for sample offsets `k` (in samples) and polynomial
/// order `order`, returns the weights giving the fitted value and first derivative (per
/// sample) at offset `at`.
fn poly_weights(
    offsets: &[f64],
    order: usize,
    at: f64,
) -> Result<(Vec<f64>, Vec<f64>), EstimError> {
    let n = offsets.len();
    let p = order + 1;
    let a = DMatrix::from_fn(n, p, |i, j| (offsets[i] - at).powi(j as i32));
    let ata = a.transpose() * &a;
    let inv = ata
        .try_inverse()
        .ok_or_else(|| EstimError::Singular("Savitzky-Golay normal equations".into()))?;
    let pinv = inv * a.transpose(); // p × n; row j gives coefficient j at `at`
    let w0 = (0..n).map(|i| pinv[(0, i)]).collect();
    let w1 = if p > 1 {
        (0..n).map(|i| pinv[(1, i)]).collect()
    } else {
        vec![0.0; n]
    };
    Ok((w0, w1))
}

/// Polynomial order cap for the asymmetric end fits: the end-point derivative of a cubic fit
/// has several times the noise gain of the centre point, and the ends of a slip segment (the
/// lock-up) carry the low-slip samples that identify μ_s; a quadratic halves that gain.
pub const END_ORDER: usize = 2;

/// Zero-phase Savitzky–Golay smoothing and first derivative of uniformly sampled `x`
/// (period `h` [s]); `window` odd, `order < window`. Returns `(smoothed, derivative)`.
pub fn savgol(
    x: &[f64],
    h: f64,
    window: usize,
    order: usize,
) -> Result<(Vec<f64>, Vec<f64>), EstimError> {
    if window % 2 == 0 || window < 3 || order >= window || h.is_nan() || h <= 0.0 {
        return Err(EstimError::Config(format!(
            "Savitzky-Golay needs an odd window >= 3 > order and h > 0 (window {window}, order {order}, h {h})"
        )));
    }
    let n = x.len();
    if n < window {
        return Err(EstimError::TooFewSamples {
            needed: window,
            got: n,
            what: "Savitzky-Golay window".into(),
        });
    }
    let half = window / 2;
    let mut s = vec![0.0; n];
    let mut d = vec![0.0; n];
    let offs: Vec<f64> = (0..window).map(|k| k as f64).collect();
    let (w0, w1) = poly_weights(&offs, order, half as f64)?;
    for i in half..n - half {
        let seg = &x[i - half..=i + half];
        s[i] = seg.iter().zip(&w0).map(|(a, b)| a * b).sum();
        d[i] = seg.iter().zip(&w1).map(|(a, b)| a * b).sum::<f64>() / h;
    }
    for i in (0..half).chain(n - half..n) {
        let start = if i < half { 0 } else { n - window };
        let (w0, w1) = poly_weights(&offs, order.min(END_ORDER), (i - start) as f64)?;
        let seg = &x[start..start + window];
        s[i] = seg.iter().zip(&w0).map(|(a, b)| a * b).sum();
        d[i] = seg.iter().zip(&w1).map(|(a, b)| a * b).sum::<f64>() / h;
    }
    Ok((s, d))
}

/// White-noise standard deviation of `x` from its second differences
/// (`var(x_{i+1} − 2x_i + x_{i−1}) = 6σ²` for white noise), robust (median absolute
/// deviation). Smooth signals sampled fast contribute `ẍ h²`, negligible at 1 kHz.
pub fn noise_sigma(x: &[f64]) -> f64 {
    if x.len() < 3 {
        return 0.0;
    }
    let mut d: Vec<f64> = x
        .windows(3)
        .map(|w| (w[2] - 2.0 * w[1] + w[0]).abs())
        .collect();
    d.sort_by(|a, b| a.total_cmp(b));
    let med = d[d.len() / 2];
    1.4826 * med / 6f64.sqrt()
}

/// Savitzky–Golay smoothing only (the same window applied to the non-differentiated
/// signals, so that all regression columns see the same filter, §3.4).
pub fn savgol_smooth(x: &[f64], window: usize, order: usize) -> Result<Vec<f64>, EstimError> {
    Ok(savgol(x, 1.0, window, order)?.0)
}

/// Coefficients `(b0, b1, b2, a1, a2)` of the 2nd-order Butterworth low pass at `fc` [Hz] for
/// the sample rate `fs` [Hz] (bilinear transform with pre-warping).
pub fn butter2_coeffs(fc: f64, fs: f64) -> Result<[f64; 5], EstimError> {
    if !(fc > 0.0 && fs > 2.0 * fc) {
        return Err(EstimError::Config(format!(
            "Butterworth needs 0 < fc < fs/2 (fc {fc}, fs {fs})"
        )));
    }
    let k = (std::f64::consts::PI * fc / fs).tan();
    let s2 = std::f64::consts::SQRT_2;
    let norm = 1.0 / (1.0 + s2 * k + k * k);
    let b0 = k * k * norm;
    Ok([
        b0,
        2.0 * b0,
        b0,
        2.0 * (k * k - 1.0) * norm,
        (1.0 - s2 * k + k * k) * norm,
    ])
}

fn biquad_pass(x: &[f64], c: &[f64; 5]) -> Vec<f64> {
    let [b0, b1, b2, a1, a2] = *c;
    let mut y = Vec::with_capacity(x.len());
    let x0 = x.first().copied().unwrap_or(0.0);
    // steady state for a constant input x0 (unity DC gain)
    let (mut x1, mut x2, mut y1, mut y2) = (x0, x0, x0, x0);
    for &xi in x {
        let yi = b0 * xi + b1 * x1 + b2 * x2 - a1 * y1 - a2 * y2;
        x2 = x1;
        x1 = xi;
        y2 = y1;
        y1 = yi;
        y.push(yi);
    }
    y
}

/// Zero-phase forward–backward 2nd-order Butterworth (odd-reflection padding at both ends).
pub fn butter2_filtfilt(x: &[f64], fc: f64, fs: f64) -> Result<Vec<f64>, EstimError> {
    let c = butter2_coeffs(fc, fs)?;
    let n = x.len();
    if n < 3 {
        return Err(EstimError::TooFewSamples {
            needed: 3,
            got: n,
            what: "Butterworth filter".into(),
        });
    }
    let pad = (3.0 * fs / fc).ceil() as usize;
    let pad = pad.min(n - 1);
    let mut ext = Vec::with_capacity(n + 2 * pad);
    for k in (1..=pad).rev() {
        ext.push(2.0 * x[0] - x[k]);
    }
    ext.extend_from_slice(x);
    for k in 1..=pad {
        ext.push(2.0 * x[n - 1] - x[n - 1 - k]);
    }
    let f = biquad_pass(&ext, &c);
    let mut r: Vec<f64> = f.into_iter().rev().collect();
    r = biquad_pass(&r, &c);
    r.reverse();
    Ok(r[pad..pad + n].to_vec())
}

/// Central differences `(x[i+1] − x[i−1])/(t[i+1] − t[i−1])`, one-sided at the ends.
pub fn central_difference(t: &[f64], x: &[f64]) -> Result<Vec<f64>, EstimError> {
    let n = x.len();
    if n < 2 || t.len() != n {
        return Err(EstimError::TooFewSamples {
            needed: 2,
            got: n.min(t.len()),
            what: "central difference".into(),
        });
    }
    let mut d = vec![0.0; n];
    d[0] = (x[1] - x[0]) / (t[1] - t[0]);
    d[n - 1] = (x[n - 1] - x[n - 2]) / (t[n - 1] - t[n - 2]);
    for i in 1..n - 1 {
        d[i] = (x[i + 1] - x[i - 1]) / (t[i + 1] - t[i - 1]);
    }
    Ok(d)
}

/// Offline derivative method (§3.4): Savitzky–Golay (default) or Butterworth + central differences.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum OfflineDerivative {
    /// Window (odd, samples) and polynomial order.
    SavitzkyGolay { window: usize, order: usize },
    /// Cut-off [Hz] of the forward–backward Butterworth.
    Butterworth { fc: f64 },
}

impl Default for OfflineDerivative {
    fn default() -> Self {
        OfflineDerivative::SavitzkyGolay {
            window: 31,
            order: 3,
        }
    }
}

impl OfflineDerivative {
    /// `(smoothed, derivative)` of `x` sampled at period `h`.
    pub fn apply(&self, x: &[f64], h: f64) -> Result<(Vec<f64>, Vec<f64>), EstimError> {
        match *self {
            OfflineDerivative::SavitzkyGolay { window, order } => savgol(x, h, window, order),
            OfflineDerivative::Butterworth { fc } => {
                let s = butter2_filtfilt(x, fc, 1.0 / h)?;
                let t: Vec<f64> = (0..x.len()).map(|i| i as f64 * h).collect();
                let d = central_difference(&t, &s)?;
                Ok((s, d))
            }
        }
    }
    /// The same smoothing without derivative (for the non-differentiated columns).
    pub fn smooth(&self, x: &[f64], h: f64) -> Result<Vec<f64>, EstimError> {
        Ok(self.apply(x, h)?.0)
    }
    /// White-noise gain of the derivative: the standard deviation of the derivative per unit
    /// standard deviation of white noise on the input [1/s] (the 2-norm of the filter's
    /// impulse response, taken away from the record's ends).
    pub fn derivative_noise_gain(&self, h: f64) -> Result<f64, EstimError> {
        let n = 4001;
        let mut x = vec![0.0; n];
        x[n / 2] = 1.0;
        let (_, d) = self.apply(&x, h)?;
        Ok(d.iter().map(|v| v * v).sum::<f64>().sqrt())
    }
}

/// Solves a small dense least-squares problem `min |A c − b|` (helper for tests).
#[cfg(test)]
fn lstsq(a: DMatrix<f64>, b: nalgebra::DVector<f64>) -> nalgebra::DVector<f64> {
    a.svd(true, true).solve(&b, 1e-12).unwrap()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimation::test_util::Gauss;

    #[test]
    fn derivative_noise_gain_is_the_std_of_the_derivative_of_white_noise() {
        // cubic SG, N = 51, h = 1 ms: the closed form sqrt(sum c_k^2) of the first-derivative
        // coefficients; and the sample std of the derivative of a long white sequence
        let d = OfflineDerivative::SavitzkyGolay {
            window: 51,
            order: 3,
        };
        let g = d.derivative_noise_gain(1e-3).unwrap();
        let m = 25i32;
        let a = DMatrix::from_fn(51, 4, |i, j| ((i as i32 - m) as f64 * 1e-3).powi(j as i32));
        let pinv = (a.transpose() * &a).try_inverse().unwrap() * a.transpose();
        let closed = pinv.row(1).iter().map(|c| c * c).sum::<f64>().sqrt();
        assert!((g / closed - 1.0).abs() < 1e-9, "{g} vs {closed}");
        let mut rng = Gauss::new(4);
        let x: Vec<f64> = (0..200_000).map(|_| rng.next()).collect();
        let (_, dx) = d.apply(&x, 1e-3).unwrap();
        let inner = &dx[100..dx.len() - 100];
        let sd = (inner.iter().map(|v| v * v).sum::<f64>() / inner.len() as f64).sqrt();
        assert!((sd / g - 1.0).abs() < 0.01, "{sd} vs {g}");
    }

    #[test]
    fn svf_dc_gain_and_ramp_derivative() {
        // Ramp u = a t: the SVF (type-1 derivative) settles to ẋ_f = a and x_f = a(t − 2ζ/ω).
        let h = 1e-3;
        let mut f = Svf2::with_defaults(h).unwrap();
        let a = 37.0;
        f.reset(0.0);
        let w = 2.0 * std::f64::consts::PI * 25.0;
        let mut last = (0.0, 0.0);
        for k in 0..2000 {
            last = f.update(a * k as f64 * h);
        }
        let t_last_input = 1999.0 * h;
        // the staircase (ZOH) input adds a sawtooth whose filtered ripple at the sample
        // instants is O(ω h) of the slope: bound it rather than match it
        assert!((last.1 - a).abs() < 5e-3 * a, "derivative {}", last.1);
        // ZOH: the state at step k+1 has seen the input of step k held for h; lag 2ζ/ω + h/2.
        let lag = 2.0 * 0.8 / w - h / 2.0;
        let want = a * (t_last_input - lag);
        assert!(
            (last.0 - want).abs() < 0.2 * a * h,
            "{} vs {}",
            last.0,
            want
        );
        // Constant input: unity DC gain
        f.reset(0.0);
        for _ in 0..3000 {
            last = f.update(5.0);
        }
        assert!((last.0 - 5.0).abs() < 1e-9 && last.1.abs() < 1e-9);
    }

    #[test]
    fn svf_exact_zoh_matches_closed_form_step_response() {
        // Underdamped step response: x(t) = 1 − e^{−ζωt}(cos ω_d t + ζ/√(1−ζ²) sin ω_d t)
        let (f_hz, zeta, h): (f64, f64, f64) = (10.0, 0.3, 2e-3);
        let w = 2.0 * std::f64::consts::PI * f_hz;
        let wd = w * (1.0 - zeta * zeta).sqrt();
        let mut f = Svf2::new(f_hz, zeta, h).unwrap();
        for k in 1..=200 {
            let (x, v) = f.update(1.0);
            let t = k as f64 * h;
            let e = (-zeta * w * t).exp();
            let xt =
                1.0 - e * ((wd * t).cos() + zeta / (1.0 - zeta * zeta).sqrt() * (wd * t).sin());
            let vt = e * w * w / wd * (wd * t).sin();
            assert!((x - xt).abs() < 1e-10, "k {k}: {x} vs {xt}");
            assert!((v - vt).abs() < 1e-7 * w, "k {k}: {v} vs {vt}");
        }
    }

    #[test]
    fn svf_state_roundtrip_continues_identically() {
        let mut a = Svf2::with_defaults(1e-3).unwrap();
        for k in 0..50 {
            a.update((k as f64 * 0.1).sin());
        }
        let mut b = Svf2::with_defaults(1e-3).unwrap();
        b.set_state(a.state());
        for k in 50..100 {
            let u = (k as f64 * 0.1).sin();
            assert_eq!(a.update(u), b.update(u));
        }
    }

    #[test]
    fn svf_rejects_bad_config() {
        assert!(Svf2::new(0.0, 0.8, 1e-3).is_err());
        assert!(Svf2::new(25.0, f64::NAN, 1e-3).is_err());
        assert!(Svf2::new(25.0, 0.8, -1.0).is_err());
    }

    #[test]
    fn savgol_ends_exact_on_quadratic() {
        let h = 1e-3;
        let x: Vec<f64> = (0..100)
            .map(|k| 1.0 - 2.0 * k as f64 * h + 30.0 * (k as f64 * h).powi(2))
            .collect();
        let (s, d) = savgol(&x, h, 31, 3).unwrap();
        for k in 0..100 {
            let t = k as f64 * h;
            assert!(
                (s[k] - x[k]).abs() < 1e-9 && (d[k] - (-2.0 + 60.0 * t)).abs() < 1e-6,
                "k {k}"
            );
        }
    }

    #[test]
    fn noise_sigma_of_white_noise_on_a_smooth_signal() {
        let mut g = Gauss::new(4);
        let x: Vec<f64> = (0..20000)
            .map(|k| 100.0 + 50.0 * (k as f64 * 1e-3).sin() + 0.5 * g.next())
            .collect();
        let s = noise_sigma(&x);
        assert!((s / 0.5 - 1.0).abs() < 0.05, "{s}");
        let clean: Vec<f64> = (0..2000).map(|k| 50.0 * (k as f64 * 1e-3).sin()).collect();
        assert!(noise_sigma(&clean) < 1e-3);
    }

    #[test]
    fn savgol_exact_on_cubic_in_the_interior() {
        let h = 1e-3;
        let x: Vec<f64> = (0..200)
            .map(|k| {
                let t = k as f64 * h;
                2.0 + 3.0 * t - 40.0 * t * t + 100.0 * t * t * t
            })
            .collect();
        let (s, d) = savgol(&x, h, 31, 3).unwrap();
        for k in 15..185 {
            let t = k as f64 * h;
            let dt = 3.0 - 80.0 * t + 300.0 * t * t;
            assert!((s[k] - x[k]).abs() < 1e-9, "k {k}");
            assert!((d[k] - dt).abs() < 1e-6, "k {k}: {} vs {dt}", d[k]);
        }
    }

    #[test]
    fn savgol_noise_reduction_on_derivative() {
        // White noise σ on x: the interior derivative noise is σ·|w1|/h (closed form from the weights).
        let h = 1e-3;
        let sigma = 0.5;
        let mut g = Gauss::new(7);
        let x: Vec<f64> = (0..20000).map(|_| sigma * g.next()).collect();
        let (_, d) = savgol(&x, h, 31, 3).unwrap();
        let offs: Vec<f64> = (0..31).map(|k| k as f64).collect();
        let (_, w1) = poly_weights(&offs, 3, 15.0).unwrap();
        let want = sigma * w1.iter().map(|w| w * w).sum::<f64>().sqrt() / h;
        let rms = (d[100..19900].iter().map(|v| v * v).sum::<f64>() / 19800.0).sqrt();
        assert!((rms / want - 1.0).abs() < 0.05, "{rms} vs {want}");
    }

    #[test]
    fn savgol_weights_are_least_squares_solution() {
        // The weight rows equal the LS polynomial coefficients for unit impulses.
        let offs: Vec<f64> = (0..7).map(|k| k as f64).collect();
        let (w0, w1) = poly_weights(&offs, 2, 3.0).unwrap();
        for j in 0..7 {
            let a = DMatrix::from_fn(7, 3, |i, p| (offs[i] - 3.0).powi(p as i32));
            let mut b = nalgebra::DVector::zeros(7);
            b[j] = 1.0;
            let c = lstsq(a, b);
            assert!((c[0] - w0[j]).abs() < 1e-12 && (c[1] - w1[j]).abs() < 1e-12);
        }
        // Classic 7-point quadratic smoothing weights (−2, 3, 6, 7, 6, 3, −2)/21.
        let classic = [-2.0, 3.0, 6.0, 7.0, 6.0, 3.0, -2.0];
        for j in 0..7 {
            assert!((w0[j] - classic[j] / 21.0).abs() < 1e-12);
        }
    }

    #[test]
    fn butterworth_gain_at_cutoff_and_zero_phase() {
        // Forward-backward: magnitude |H|² = 1/2 at fc; zero phase (peak not shifted).
        let fs = 1000.0;
        let fc = 25.0;
        let n = 4000;
        let x: Vec<f64> = (0..n)
            .map(|k| (2.0 * std::f64::consts::PI * fc * k as f64 / fs).sin())
            .collect();
        let y = butter2_filtfilt(&x, fc, fs).unwrap();
        let (mut num, mut den) = (0.0, 0.0);
        for k in 1000..3000 {
            num += y[k] * x[k];
            den += x[k] * x[k];
        }
        assert!((num / den - 0.5).abs() < 0.01, "gain {}", num / den);
        // in phase: correlation with the quadrature signal ≈ 0
        let q: f64 = (1000..3000)
            .map(|k| y[k] * (2.0 * std::f64::consts::PI * fc * k as f64 / fs).cos())
            .sum();
        assert!(q.abs() / den < 0.01);
        // Linear input is passed exactly (odd reflection padding)
        let r: Vec<f64> = (0..500).map(|k| 1.0 + 0.01 * k as f64).collect();
        let yr = butter2_filtfilt(&r, fc, fs).unwrap();
        for k in 0..500 {
            assert!((yr[k] - r[k]).abs() < 1e-6, "k {k}: {}", yr[k] - r[k]);
        }
        let d = central_difference(&(0..500).map(|k| k as f64 * 1e-3).collect::<Vec<_>>(), &yr)
            .unwrap();
        assert!(d.iter().all(|v| (v - 10.0).abs() < 1e-3));
    }

    #[test]
    fn errors_on_short_or_bad_input() {
        assert!(savgol(&[1.0; 10], 1e-3, 31, 3).is_err());
        assert!(savgol(&[1.0; 100], 1e-3, 30, 3).is_err());
        assert!(butter2_coeffs(600.0, 1000.0).is_err());
    }
}

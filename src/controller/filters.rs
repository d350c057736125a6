//! Signal conditioning: speeds and their accelerations (estimation-and-control §3.4,
//! online causal part), first-order filters, rate limits, debounce timers and the
//! reference shapes of §4.3.
//!
//! State-variable filter (SVF), per measured speed u:
//!   ẍ_f = ω_f² (u − x_f) − 2 ζ ω_f ẋ_f,   outputs x_f (filtered) and ẋ_f (derivative)
//! discretized exactly for a zero-order-hold input at the controller period h
//! (Φ = e^{A h}, Γ = ∫₀ʰ e^{A s} ds B, computed once from the 3×3 augmented exponential).
//! Defaults f_f = 25 Hz, ζ = 0.8, h = 1 ms.
//!
//! Note for the lead: `src/estimation/` will own the project's derivative filters; this
//! SVF is the controller's copy until the two are unified (same equation, same defaults).

use crate::persist_fields;

/// 3×3 matrix exponential by scaling and squaring with a Taylor series (exact to
/// rounding for the small, well-conditioned matrices used here).
fn expm3(a: [[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let norm = a
        .iter()
        .map(|r| r.iter().map(|x| x.abs()).sum::<f64>())
        .fold(0.0, f64::max);
    let mut s = 0u32;
    let mut scale = 1.0;
    while norm * scale > 0.25 && s < 60 {
        scale *= 0.5;
        s += 1;
    }
    let m: [[f64; 3]; 3] = a.map(|r| r.map(|x| x * scale));
    let mul = |x: &[[f64; 3]; 3], y: &[[f64; 3]; 3]| {
        let mut z = [[0.0; 3]; 3];
        for (i, zr) in z.iter_mut().enumerate() {
            for (j, zij) in zr.iter_mut().enumerate() {
                *zij = (0..3).map(|k| x[i][k] * y[k][j]).sum();
            }
        }
        z
    };
    let mut result = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    let mut term = result;
    for k in 1..=18 {
        term = mul(&term, &m).map(|r| r.map(|x| x / f64::from(k)));
        for i in 0..3 {
            for j in 0..3 {
                result[i][j] += term[i][j];
            }
        }
    }
    for _ in 0..s {
        result = mul(&result, &result);
    }
    result
}

/// Discrete coefficients of the SVF: x[k+1] = Φ x[k] + Γ u[k], x = (x_f, ẋ_f).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SvfCoeffs {
    pub phi: [[f64; 2]; 2],
    pub gamma: [f64; 2],
}

impl SvfCoeffs {
    pub fn new(f_hz: f64, zeta: f64, h: f64) -> Self {
        let w = 2.0 * std::f64::consts::PI * f_hz;
        let a = [
            [0.0, h, 0.0],
            [-w * w * h, -2.0 * zeta * w * h, w * w * h],
            [0.0, 0.0, 0.0],
        ];
        let e = expm3(a);
        SvfCoeffs {
            phi: [[e[0][0], e[0][1]], [e[1][0], e[1][1]]],
            gamma: [e[0][2], e[1][2]],
        }
    }
}

/// One SVF channel: filtered value and its derivative.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Svf {
    pub x: f64,
    pub dx: f64,
}
persist_fields!(Svf { x, dx });

impl Svf {
    /// Starts at rest on `u` (no initial transient).
    pub fn reset_to(&mut self, u: f64) {
        self.x = u;
        self.dx = 0.0;
    }

    pub fn update(&mut self, c: &SvfCoeffs, u: f64) {
        let x = c.phi[0][0] * self.x + c.phi[0][1] * self.dx + c.gamma[0] * u;
        let dx = c.phi[1][0] * self.x + c.phi[1][1] * self.dx + c.gamma[1] * u;
        self.x = x;
        self.dx = dx;
    }
}

/// Output-speed observer for the references: the simplified model (2.2) predicts the
/// output acceleration a_m from the estimated clutch torques, a disturbance state d absorbs
/// what the model leaves out (brakes, grade, road-load error), and a low-gain correction on
/// the measured speed keeps it honest:
///   ω̂' = a_m + d̂ + 2ζω_o (ω_w − ω̂),   d̂' = ω_o² (ω_w − ω̂)
/// With ω_o ≈ 5 rad/s the driveline's shuffle mode (≈ 75–120 rad/s) is attenuated ≈ 20×,
/// unlike any derivative of the measured speed (explicit Euler at h; ω_o h ≪ 1).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct OutputObserver {
    pub w: f64,
    pub d: f64,
}
persist_fields!(OutputObserver { w, d });

impl OutputObserver {
    pub fn update(&mut self, a_model: f64, w_meas: f64, w_o: f64, h: f64) {
        let e = w_meas - self.w;
        self.w += h * (a_model + self.d + 2.0 * 0.7 * w_o * e);
        self.d += h * w_o * w_o * e;
    }

    /// Estimated acceleration a_m + d̂.
    #[must_use]
    pub fn accel(&self, a_model: f64) -> f64 {
        a_model + self.d
    }
}

/// First-order low-pass y' = (u − y)/τ, exact for a held input.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LowPass {
    pub y: f64,
}
persist_fields!(LowPass { y });

impl LowPass {
    pub fn update(&mut self, u: f64, tau: f64, h: f64) -> f64 {
        let a = if tau > 0.0 {
            1.0 - (-h / tau).exp()
        } else {
            1.0
        };
        self.y += a * (u - self.y);
        self.y
    }
}

/// Moves `prev` toward `target` by at most `rate · h`.
#[must_use]
pub fn rate_limit(prev: f64, target: f64, rate: f64, h: f64) -> f64 {
    let d = rate * h;
    target.clamp(prev - d, prev + d)
}

/// Counts how long a condition has held without interruption.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Debounce {
    pub t: f64,
}
persist_fields!(Debounce { t });

impl Debounce {
    /// Returns true once `cond` has held for at least `duration`.
    pub fn update(&mut self, cond: bool, h: f64, duration: f64) -> bool {
        if cond {
            self.t += h;
        } else {
            self.t = 0.0;
        }
        cond && self.t >= duration - 1e-9
    }
}

/// σ(τ) = 3τ² − 2τ³ on [0, 1] (torque-phase ramp, §4.3).
#[must_use]
pub fn smoothstep(tau: f64) -> f64 {
    let t = tau.clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// Quintic 1 − 10τ³ + 15τ⁴ − 6τ⁵ on [0, 1] and its τ-derivative (§4.3): from 1 to 0
/// with zero slope and curvature at both ends.
#[must_use]
pub fn quintic_down(tau: f64) -> (f64, f64) {
    let t = tau.clamp(0.0, 1.0);
    let t2 = t * t;
    let v = 1.0 - t2 * t * (10.0 - 15.0 * t + 6.0 * t2);
    let dv = if (0.0..=1.0).contains(&tau) {
        -30.0 * t2 * (1.0 - t) * (1.0 - t)
    } else {
        0.0
    };
    (v, dv)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn svf_discretization_matches_closed_form_step_response() {
        // underdamped step response of ω²/(s² + 2ζωs + ω²):
        // x(t) = 1 − e^{−ζωt} (cos ω_d t + ζω/ω_d sin ω_d t)
        let (f, zeta, h) = (25.0, 0.8, 1e-3);
        let c = SvfCoeffs::new(f, zeta, h);
        let mut s = Svf::default();
        let w = 2.0 * std::f64::consts::PI * f;
        let wd = w * (1.0 - zeta * zeta).sqrt();
        for k in 1..=40 {
            s.update(&c, 1.0);
            let t = k as f64 * h;
            let x = 1.0 - (-zeta * w * t).exp() * ((wd * t).cos() + zeta * w / wd * (wd * t).sin());
            let dx = (-zeta * w * t).exp() * (w * w / wd) * (wd * t).sin();
            assert!((s.x - x).abs() < 1e-12, "k {k}: {} vs {x}", s.x);
            assert!((s.dx - dx).abs() < 1e-9 * w, "k {k}: {} vs {dx}", s.dx);
        }
    }

    #[test]
    fn svf_derivative_of_a_ramp_converges_to_its_slope() {
        let c = SvfCoeffs::new(25.0, 0.8, 1e-3);
        let mut s = Svf::default();
        let slope = 150.0;
        for k in 0..400 {
            s.update(&c, slope * k as f64 * 1e-3);
        }
        // sampled after a held (staircase) input: within 0.5 % of the slope
        assert!((s.dx - slope).abs() < 5e-3 * slope, "{}", s.dx);
        // lag of a 2nd-order filter on a ramp: 2ζ/ω (plus up to one sample of hold)
        let lag = 2.0 * 0.8 / (2.0 * std::f64::consts::PI * 25.0);
        let expect = slope * (399.0e-3 - lag);
        assert!((s.x - expect).abs() < slope * 1e-3, "{} vs {expect}", s.x);
    }

    #[test]
    fn observer_tracks_a_wrong_model_and_rejects_the_shuffle_mode() {
        // true output: ramp 20 rad/s² plus a 12 Hz shuffle of ±3 rad/s; model says 15
        let mut o = OutputObserver::default();
        let (h, w_o) = (1e-3, 5.0);
        let mut worst: f64 = 0.0;
        let (mut acc_sum, mut n) = (0.0, 0.0);
        for k in 0..4000 {
            let t = k as f64 * h;
            let w_true = 20.0 * t;
            let w_meas = w_true + 3.0 * (2.0 * std::f64::consts::PI * 12.0 * t).sin();
            o.update(15.0, w_meas, w_o, h);
            if t >= 3.0 {
                worst = worst.max((o.w - w_true).abs());
                acc_sum += o.accel(15.0);
                n += 1.0;
            }
        }
        // the 5 rad/s² model error is absorbed by d̂ (mean over whole shuffle periods); the
        // shuffle reaches ω̂ through |(2ζω_o s + ω_o²)/(s² + 2ζω_o s + ω_o²)| ≈ 0.094 at 12 Hz
        assert!((acc_sum / n - 20.0).abs() < 0.1, "{}", acc_sum / n);
        assert!(worst < 0.35, "{worst}");
    }

    #[test]
    fn lowpass_is_exact_for_a_held_input() {
        let mut f = LowPass::default();
        for _ in 0..200 {
            f.update(1.0, 0.2, 1e-3);
        }
        assert!((f.y - (1.0 - (-1.0f64).exp())).abs() < 1e-12);
    }

    #[test]
    fn ramps_have_their_boundary_values() {
        assert_eq!(smoothstep(0.0), 0.0);
        assert_eq!(smoothstep(1.0), 1.0);
        assert!((smoothstep(0.5) - 0.5).abs() < 1e-15);
        let (v0, d0) = quintic_down(0.0);
        let (v1, d1) = quintic_down(1.0);
        assert_eq!((v0, d0, v1, d1), (1.0, 0.0, 0.0, 0.0));
        // peak slope 15/8 at τ = 1/2
        assert!((quintic_down(0.5).1 + 1.875).abs() < 1e-12);
        assert_eq!(rate_limit(0.0, 10.0, 150.0, 1e-3), 0.15);
        let mut d = Debounce::default();
        assert!(!d.update(true, 0.01, 0.1));
        for _ in 0..9 {
            d.update(true, 0.01, 0.1);
        }
        assert!(d.update(true, 0.01, 0.1));
        assert!(!d.update(false, 0.01, 0.1));
    }
}

//! Publication of the online friction estimate to the feedforward — estimation-and-control
//! §4.6 (adaptation policy, default `adapt_mode = shift`) with the bounds of §3.7.
//!
//! The online estimator ([`super::online`]) updates its RLS estimate at every accepted sample
//! and runs the §3.9 acceptance at the end of each engagement window (the end of the slip
//! phase of a shift or launch). A [`Publisher`] per clutch turns those window ends into the
//! set the feedforward uses:
//! - **when:** only at a window end (shift to shift); between window ends the published set is
//!   held, so a shift never sees its friction set change during its torque and inertia phases;
//! - **accepted windows only** (§3.9 acceptance of the estimator, and every parameter inside
//!   the physical bounds of §3.7): otherwise the last good set is kept;
//! - **rate limit:** the change per publication is limited to ±10 % of the previous published
//!   value per parameter (±25 % for ω_st); for μ_v, whose value may be ≈ 0 or change sign, the
//!   relative limit applies to `max(|μ_v|, μ_k / s_ref)`, i.e. μ_v may move the curve at the
//!   reference slip `s_ref` (100 rad/s, the top of an upshift's inertia-phase sweep, §3.9) by
//!   at most ±10 % of μ_k per update. **Initial learn** (`initial_unlimited`, default on): the
//!   first publication after θ_nom (nothing published yet, or after a fallback) is not
//!   rate-limited, because θ_nom is a calibration value rather than an estimate the limit
//!   protects; from then on every update is limited. (A deliberate reading of §4.6: with the
//!   limit from θ_nom too, a plant 20 % off nominal needs three accepted windows before the
//!   feedforward is within 1 % of it.) The limited set lies in the box
//!   spanned by the previous published set and the candidate, both inside the bounds, so it is
//!   inside the bounds too;
//! - **slope sign:** a flip of the Stribeck slope sign (sgn(μ_k − μ_s), 0 inside a dead band
//!   of `slope_deadband · μ_k`) is published only when two consecutive accepted windows agree
//!   on the new sign; the first such window is held;
//! - **degradation:** after `reject_limit` (5) consecutive rejected windows the status becomes
//!   [`Status::Degraded`] and, if `fallback_nominal`, the feedforward falls back to θ_nom. The
//!   next accepted window leaves the degraded state (rate-limited from θ_nom).
//!
//! The published set is at the estimator's reference temperature (like `theta_ref` of
//! [`super::online::ClutchEstimate`]); the caller applies the current temperature factor.

use super::stribeck::{StribeckParams, LOWER, UPPER};

/// Policy constants (§4.6 defaults).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PublishConfig {
    /// largest relative change per publication (μ_k, μ_s, μ_v, κ_v, δ)
    pub step_rel: f64,
    /// largest relative change per publication of ω_st
    pub step_rel_w_st: f64,
    /// reference slip of the μ_v step [rad/s]: the μ_v step is `step_rel · max(|μ_v|, μ_k / s_ref)`
    pub s_ref: f64,
    /// relative dead band of the slope sign (|μ_k − μ_s| below it · μ_k: flat)
    pub slope_deadband: f64,
    /// consecutive rejected windows that set [`Status::Degraded`]
    pub reject_limit: u32,
    /// on [`Status::Degraded`] the feedforward falls back to θ_nom
    pub fallback_nominal: bool,
    /// the first publication from θ_nom is not rate-limited (initial learn)
    pub initial_unlimited: bool,
}

impl Default for PublishConfig {
    fn default() -> Self {
        PublishConfig {
            step_rel: 0.10,
            step_rel_w_st: 0.25,
            s_ref: 100.0,
            slope_deadband: 0.01,
            reject_limit: 5,
            fallback_nominal: true,
            initial_unlimited: true,
        }
    }
}

/// `est_status` values.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    /// nothing published yet: the feedforward uses θ_nom
    Nominal = 0,
    /// a published estimate is in use
    Adapted = 1,
    /// `reject_limit` consecutive windows rejected
    Degraded = 2,
}

/// What a window end did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// a new set was published (possibly rate-limited)
    Published,
    /// accepted, but a slope-sign flip waits for the confirming window
    FlipHeld,
    /// rejected: the last good set is kept
    Rejected,
    /// rejected for the `reject_limit`-th consecutive time: degraded
    Degraded,
}

/// Sign of the Stribeck slope (μ_k − μ_s) with a dead band: +1 rising, −1 falling, 0 flat.
#[must_use]
pub fn slope_sign(t: &StribeckParams, deadband: f64) -> i8 {
    let d = t.mu_k - t.mu_s;
    if d.abs() <= deadband * t.mu_k.abs() {
        0
    } else if d > 0.0 {
        1
    } else {
        -1
    }
}

/// All six parameters finite and inside the §3.7 bounds.
#[must_use]
pub fn in_bounds(t: &StribeckParams) -> bool {
    let a = t.to_array();
    (0..6).all(|i| a[i].is_finite() && a[i] >= LOWER[i] && a[i] <= UPPER[i])
}

/// The publication state of one clutch (plain data; [`Publisher::save`] / [`Publisher::restore`]
/// for FMU states).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Publisher {
    cfg: PublishConfig,
    nominal: StribeckParams,
    published: Option<StribeckParams>,
    /// the sign of an accepted window whose flip is held (0: none)
    flip_pending: i8,
    rejections: u32,
    status: Status,
    publications: u64,
}

impl Publisher {
    #[must_use]
    pub fn new(nominal: StribeckParams, cfg: PublishConfig) -> Self {
        Publisher {
            cfg,
            nominal,
            published: None,
            flip_pending: 0,
            rejections: 0,
            status: Status::Nominal,
            publications: 0,
        }
    }

    /// The set the feedforward uses: the published one, or θ_nom (none published yet, or
    /// degraded with fallback).
    #[must_use]
    pub fn active(&self) -> StribeckParams {
        self.published.unwrap_or(self.nominal)
    }

    /// A published estimate is in use (false: θ_nom).
    #[must_use]
    pub fn adapted(&self) -> bool {
        self.published.is_some()
    }

    #[must_use]
    pub fn status(&self) -> Status {
        self.status
    }

    #[must_use]
    pub fn publications(&self) -> u64 {
        self.publications
    }

    /// `candidate` limited to the per-update change from the active set (unlimited for the
    /// initial learn, see the module notes).
    #[must_use]
    pub fn rate_limited(&self, candidate: &StribeckParams) -> StribeckParams {
        if self.cfg.initial_unlimited && self.published.is_none() {
            return *candidate;
        }
        let prev = self.active();
        let lim = |old: f64, new: f64, rel: f64, floor: f64| {
            let d = rel * old.abs().max(floor);
            new.clamp(old - d, old + d)
        };
        let c = &self.cfg;
        StribeckParams {
            mu_s: lim(prev.mu_s, candidate.mu_s, c.step_rel, 0.0),
            mu_k: lim(prev.mu_k, candidate.mu_k, c.step_rel, 0.0),
            w_st: lim(prev.w_st, candidate.w_st, c.step_rel_w_st, 0.0),
            delta: lim(prev.delta, candidate.delta, c.step_rel, 0.0),
            mu_v: lim(
                prev.mu_v,
                candidate.mu_v,
                c.step_rel,
                prev.mu_k.abs() / c.s_ref,
            ),
            kappa_v: lim(prev.kappa_v, candidate.kappa_v, c.step_rel, 0.0),
        }
    }

    /// One window end: `candidate` is the estimator's set after the window, `accepted` its
    /// §3.9 acceptance.
    pub fn window_end(&mut self, candidate: &StribeckParams, accepted: bool) -> Outcome {
        if !accepted || !in_bounds(candidate) {
            self.flip_pending = 0;
            self.rejections = self.rejections.saturating_add(1);
            if self.rejections >= self.cfg.reject_limit {
                let first = self.status != Status::Degraded;
                self.status = Status::Degraded;
                if self.cfg.fallback_nominal {
                    self.published = None;
                }
                return if first {
                    Outcome::Degraded
                } else {
                    Outcome::Rejected
                };
            }
            return Outcome::Rejected;
        }
        self.rejections = 0;
        let next = self.rate_limited(candidate);
        let db = self.cfg.slope_deadband;
        let (old, new) = (slope_sign(&self.active(), db), slope_sign(&next, db));
        if old != 0 && new != 0 && old != new && self.flip_pending != new {
            self.flip_pending = new;
            if self.status == Status::Degraded {
                self.status = if self.adapted() {
                    Status::Adapted
                } else {
                    Status::Nominal
                };
            }
            return Outcome::FlipHeld;
        }
        self.flip_pending = 0;
        self.published = Some(next);
        self.status = Status::Adapted;
        self.publications += 1;
        Outcome::Published
    }

    /// Number of `f64` in a serialized publisher.
    pub const STATE_LEN: usize = 1 + 6 + 4;

    /// Serializes the run-time state (not the configuration or θ_nom).
    pub fn save(&self, out: &mut [f64]) {
        out[0] = f64::from(u8::from(self.published.is_some()));
        out[1..7].copy_from_slice(&self.published.unwrap_or(self.nominal).to_array());
        out[7] = f64::from(self.flip_pending);
        out[8] = f64::from(self.rejections);
        out[9] = self.status as i32 as f64;
        out[10] = self.publications as f64;
    }

    /// Restores [`Publisher::save`].
    pub fn restore(&mut self, s: &[f64]) {
        self.published =
            (s[0] != 0.0).then(|| StribeckParams::from_array([s[1], s[2], s[3], s[4], s[5], s[6]]));
        self.flip_pending = s[7].clamp(-1.0, 1.0) as i8;
        self.rejections = s[8].max(0.0) as u32;
        self.status = match s[9] as i32 {
            1 => Status::Adapted,
            2 => Status::Degraded,
            _ => Status::Nominal,
        };
        self.publications = s[10].max(0.0) as u64;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn nom() -> StribeckParams {
        StribeckParams::healthy()
    }

    /// the §4.6 limit applied from θ_nom too
    fn limited() -> PublishConfig {
        PublishConfig {
            initial_unlimited: false,
            ..PublishConfig::default()
        }
    }

    fn scaled(t: &StribeckParams, f: f64) -> StribeckParams {
        StribeckParams {
            mu_s: t.mu_s * f,
            mu_k: t.mu_k * f,
            mu_v: t.mu_v * f,
            ..*t
        }
    }

    #[test]
    fn nominal_until_the_first_accepted_window() {
        let mut p = Publisher::new(nom(), PublishConfig::default());
        assert_eq!(p.active(), nom());
        assert_eq!(p.status(), Status::Nominal);
        assert_eq!(
            p.window_end(&scaled(&nom(), 0.95), false),
            Outcome::Rejected
        );
        assert_eq!(p.active(), nom());
        assert!(!p.adapted());
        assert_eq!(
            p.window_end(&scaled(&nom(), 0.95), true),
            Outcome::Published
        );
        assert!(p.adapted());
        assert_eq!(p.status(), Status::Adapted);
        assert!((p.active().mu_k - 0.95 * nom().mu_k).abs() < 1e-15);
    }

    #[test]
    fn rate_limit_ten_percent_per_update() {
        let mut p = Publisher::new(nom(), limited());
        let target = scaled(&nom(), 0.8);
        let mut mk = vec![];
        for _ in 0..4 {
            assert_eq!(p.window_end(&target, true), Outcome::Published);
            mk.push(p.active().mu_k / nom().mu_k);
        }
        let want = [0.9, 0.81, 0.8, 0.8];
        for (a, b) in mk.iter().zip(want) {
            assert!((a - b).abs() < 1e-12, "{mk:?}");
        }
        // initial learn: the first publication takes the estimate, the next ones are limited
        let mut p = Publisher::new(nom(), PublishConfig::default());
        p.window_end(&target, true);
        assert_eq!(p.active(), target);
        p.window_end(&scaled(&nom(), 0.5), true);
        assert!((p.active().mu_k / nom().mu_k - 0.72).abs() < 1e-12);
        // μ_v: ±10 % of μ_k / s_ref, here 1.25e-5 s/rad per update
        let mut p = Publisher::new(nom(), limited());
        let c = StribeckParams {
            mu_v: -1e-3,
            ..nom()
        };
        p.window_end(&c, true);
        assert!((p.active().mu_v - (5e-5 - 0.1 * 0.125 / 100.0)).abs() < 1e-15);
        // ω_st: ±25 %
        let mut p = Publisher::new(nom(), limited());
        let c = StribeckParams {
            w_st: nom().w_st * 3.0,
            ..nom()
        };
        p.window_end(&c, true);
        assert!((p.active().w_st / nom().w_st - 1.25).abs() < 1e-12);
    }

    #[test]
    fn out_of_bounds_is_never_published() {
        let mut p = Publisher::new(nom(), limited());
        let bad = StribeckParams {
            mu_k: 0.31,
            ..nom()
        };
        assert_eq!(p.window_end(&bad, true), Outcome::Rejected);
        assert_eq!(p.active(), nom());
        let nan = StribeckParams {
            mu_v: f64::NAN,
            ..nom()
        };
        assert_eq!(p.window_end(&nan, true), Outcome::Rejected);
        assert!(!p.adapted());
        // a candidate near a bound: the published set stays inside
        let edge = StribeckParams {
            mu_k: 0.3,
            mu_s: 0.3,
            ..nom()
        };
        for _ in 0..20 {
            p.window_end(&edge, true);
            assert!(in_bounds(&p.active()));
        }
        assert!((p.active().mu_k - 0.3).abs() < 1e-12);
    }

    #[test]
    fn slope_flip_needs_two_consecutive_windows() {
        // nominal μ_k > μ_s (rising); the candidate falls (μ_s = 1.15 μ_k), as in E8
        let n = nom();
        let falling = StribeckParams {
            mu_s: 1.15 * n.mu_k,
            ..n
        };
        let mut p = Publisher::new(n, limited());
        assert_eq!(slope_sign(&n, 0.01), 1);
        let mut outcomes = vec![];
        for _ in 0..8 {
            outcomes.push(p.window_end(&falling, true));
            assert!(in_bounds(&p.active()));
        }
        // μ_s rises by ≤ 10 % per update: 0.100 → 0.110 → 0.121 (still rising) → 0.133 (flip)
        let first_flip = outcomes.iter().position(|&o| o == Outcome::FlipHeld);
        let k = first_flip.expect("flip held once");
        assert_eq!(outcomes[k + 1], Outcome::Published, "{outcomes:?}");
        assert_eq!(
            outcomes.iter().filter(|&&o| o == Outcome::FlipHeld).count(),
            1
        );
        assert_eq!(slope_sign(&p.active(), 0.01), -1);
        assert!(
            (p.active().mu_s - falling.mu_s).abs() < 1e-12,
            "{:?}",
            p.active()
        );

        // the flip guard also holds the initial learn
        let mut p = Publisher::new(n, PublishConfig::default());
        assert_eq!(p.window_end(&falling, true), Outcome::FlipHeld);
        assert!(!p.adapted());
        assert_eq!(p.window_end(&falling, true), Outcome::Published);
        assert_eq!(p.active(), falling);

        // a single window with the other sign is held; a rejection in between resets it
        let mut p = Publisher::new(falling, limited());
        p.window_end(&falling, true);
        let rising = StribeckParams {
            mu_s: 0.98 * n.mu_k,
            mu_k: 1.1 * n.mu_k,
            ..n
        };
        let limited = p.rate_limited(&rising);
        assert_eq!(slope_sign(&limited, 0.01), 1);
        assert_eq!(p.window_end(&rising, true), Outcome::FlipHeld);
        assert_eq!(p.active(), falling);
        assert_eq!(p.window_end(&rising, false), Outcome::Rejected);
        assert_eq!(p.window_end(&rising, true), Outcome::FlipHeld);
        assert_eq!(p.window_end(&rising, true), Outcome::Published);
        assert_eq!(slope_sign(&p.active(), 0.01), 1);
    }

    #[test]
    fn degraded_after_five_rejections_then_recovers() {
        let mut p = Publisher::new(nom(), PublishConfig::default());
        p.window_end(&scaled(&nom(), 0.92), true);
        assert!(p.adapted());
        for i in 0..4 {
            assert_eq!(p.window_end(&nom(), false), Outcome::Rejected, "{i}");
            assert!(p.adapted(), "the last good set is held");
        }
        assert_eq!(p.window_end(&nom(), false), Outcome::Degraded);
        assert_eq!(p.status(), Status::Degraded);
        assert_eq!(p.active(), nom(), "fallback to θ_nom");
        assert_eq!(p.window_end(&nom(), false), Outcome::Rejected);
        assert_eq!(
            p.window_end(&scaled(&nom(), 0.92), true),
            Outcome::Published
        );
        assert_eq!(p.status(), Status::Adapted);
        // without fallback the last good set stays in use
        let cfg = PublishConfig {
            fallback_nominal: false,
            ..PublishConfig::default()
        };
        let mut p = Publisher::new(nom(), cfg);
        p.window_end(&scaled(&nom(), 0.92), true);
        for _ in 0..5 {
            p.window_end(&nom(), false);
        }
        assert_eq!(p.status(), Status::Degraded);
        assert!((p.active().mu_k - 0.92 * nom().mu_k).abs() < 1e-15);
    }

    #[test]
    fn state_round_trip() {
        let mut p = Publisher::new(nom(), PublishConfig::default());
        p.window_end(&scaled(&nom(), 0.9), true);
        p.window_end(&nom(), false);
        let mut buf = [0.0; Publisher::STATE_LEN];
        p.save(&mut buf);
        let mut q = Publisher::new(nom(), PublishConfig::default());
        q.restore(&buf);
        assert_eq!(p, q);
    }
}

//! Online friction estimation and the adaptation of the feedforward — estimation-and-control
//! §3.8 (the run-time estimator of [`crate::estimation::online`]) and §4.6: at the end of each
//! engagement window (the end of a shift's slip phase) the estimate is published to the
//! feedforward if that window's §3.9 acceptance holds (`est_valid`), rate-limited and with the
//! slope-flip and degradation guards of [`crate::estimation::publish`]; between window ends,
//! and after rejected windows, the last published set is held. Until a set is published the
//! feedforward and the static friction model use θ_nom; `ctl_adapt_enable = false` keeps
//! θ_nom throughout (the non-adaptive arm of the A/B experiments) while the estimator and the
//! publication still run.
//!
//! The estimator sees only what the controller sees: the measured speeds and pressures,
//! the manifold pressure (its own engine torque estimate) and its own spark command. It
//! holds the Stribeck shape (ω_st, δ) of θ_nom and estimates the levels (μ_s, μ_k, μ_v) at
//! its estimated surface temperature; the feedforward takes them as they are now.

use super::model::FrictionParams;
use super::params::Params;
use super::Sensors;
use crate::estimation::online::{OnlineConfig, OnlineEstimator, OnlineInputs, OnlineOutputs};
use crate::estimation::publish::{in_bounds, PublishConfig, Publisher, Status};
use crate::estimation::stribeck::StribeckParams;

/// The controller's friction set in the estimator's terms (κ_v = 1: nominal film model).
#[must_use]
pub fn to_stribeck(f: &FrictionParams) -> StribeckParams {
    StribeckParams {
        mu_s: f.mu_s,
        mu_k: f.mu_k,
        w_st: f.w_st,
        delta: f.delta,
        mu_v: f.mu_v,
        kappa_v: 1.0,
    }
}

/// The estimator's set in the controller's terms (the controller's separate viscous term
/// b_v stays at its nominal value).
#[must_use]
pub fn to_friction(s: &StribeckParams, nominal: &FrictionParams) -> FrictionParams {
    FrictionParams {
        mu_s: s.mu_s,
        mu_k: s.mu_k,
        w_st: s.w_st,
        delta: s.delta,
        mu_v: s.mu_v,
        b_v: nominal.b_v,
    }
}

/// The published set of one clutch as the feedforward sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Published {
    /// the active set at the current estimated surface temperature (θ_nom if not adapted)
    pub theta_now: StribeckParams,
    /// a published estimate is in use
    pub adapted: bool,
    pub status: Status,
    /// publications so far
    pub publications: u64,
}

/// The online estimator, the §4.6 publication per clutch and the latest outputs.
#[derive(Debug, Clone)]
pub struct Adaptation {
    est: OnlineEstimator,
    out: Option<OnlineOutputs>,
    publ: [Publisher; 2],
    /// estimator window count at the last publication decision, per clutch
    seen: [u64; 2],
    /// I8 (§4.9) in this tick: a window the §3.9 tests accepted ended with a set that is not
    /// finite or outside the §3.7 bounds (rejected, the last good set kept)
    i8_now: bool,
}

impl Adaptation {
    /// Builds the estimator for the controller's period, nominal friction and engine inertia.
    pub fn new(p: &Params) -> Result<Self, String> {
        let cfg = OnlineConfig {
            h: p.h,
            theta_nom: [to_stribeck(&p.theta_nom[0]), to_stribeck(&p.theta_nom[1])],
            j_e: p.driveline.j_e,
            ..OnlineConfig::default()
        };
        let est = OnlineEstimator::new(cfg).map_err(|e| format!("online estimator: {e}"))?;
        let publ =
            std::array::from_fn(|k| Publisher::new(cfg.theta_nom[k], PublishConfig::default()));
        Ok(Adaptation {
            est,
            out: None,
            publ,
            seen: [0; 2],
            i8_now: false,
        })
    }

    /// One control period: feeds the sensors and the last spark command to the estimator,
    /// whose film model takes the kiss points `kiss` the feedforward inverts with
    /// ([`OnlineEstimator::set_kiss_points`]: the learned ones); returns the friction set the
    /// feedforward uses per clutch (`None`: θ_nom).
    pub fn tick(
        &mut self,
        p: &Params,
        s: &Sensors,
        spark_adv: f64,
        kiss: [f64; 2],
        enabled: bool,
    ) -> [Option<FrictionParams>; 2] {
        self.est.set_kiss_points(kiss);
        let out = self.est.step(&OnlineInputs {
            eng_speed: s.w_e,
            dct_w_in1: s.w_in[0],
            dct_w_in2: s.w_in[1],
            hyd_p_c1: s.p_c[0],
            hyd_p_c2: s.p_c[1],
            hyd_p_line: s.p_line,
            eng_p_man: s.p_man,
            oil_t: s.oil_t,
            eng_spark_adv: spark_adv,
        });
        self.out = Some(out);
        self.i8_now = false;
        for k in 0..2 {
            let c = &out.clutch[k];
            if c.windows != self.seen[k] {
                self.seen[k] = c.windows;
                // E13 (c) test hook: the estimator hands a NaN set to the publication
                let candidate = if p.test_est_nan {
                    StribeckParams {
                        mu_k: f64::NAN,
                        ..c.theta_ref
                    }
                } else {
                    c.theta_ref
                };
                self.i8_now |= c.valid && !in_bounds(&candidate);
                self.publ[k].window_end(&candidate, c.valid);
            }
        }
        std::array::from_fn(|k| {
            let pb = self.published(k);
            (enabled && pb.adapted).then(|| to_friction(&pb.theta_now, &p.theta_nom[k]))
        })
    }

    /// The published set of clutch `k` (0 = K1) at the estimator's current surface
    /// temperature (before the first tick: at the reference temperature).
    #[must_use]
    pub fn published(&self, k: usize) -> Published {
        let pb = &self.publ[k];
        let th = pb.active();
        let f = self.out.as_ref().map_or(1.0, |o| o.clutch[k].temp_factor);
        Published {
            theta_now: StribeckParams {
                mu_s: th.mu_s * f,
                mu_k: th.mu_k * f,
                mu_v: th.mu_v * f,
                ..th
            },
            adapted: pb.adapted(),
            status: pb.status(),
            publications: pb.publications(),
        }
    }

    /// I8 acted in the last tick (an accepted window's set was not finite or out of bounds,
    /// so it was rejected and the last good set kept; `ctl_fault` bit ESTIMATOR).
    #[must_use]
    pub fn i8_rejected(&self) -> bool {
        self.i8_now
    }

    /// The latest estimator outputs (none before the first tick).
    #[must_use]
    pub fn outputs(&self) -> Option<&OnlineOutputs> {
        self.out.as_ref()
    }

    /// Number of values [`Adaptation::save`] writes.
    pub const STATE_LEN: usize = OnlineEstimator::STATE_LEN + 2 * (Publisher::STATE_LEN + 1);

    /// Serializes the estimator and the publication (the outputs are recomputed at the next
    /// tick).
    pub fn save(&self, out: &mut Vec<f64>) -> Result<(), String> {
        let start = out.len();
        out.resize(start + Self::STATE_LEN, 0.0);
        let n = OnlineEstimator::STATE_LEN;
        self.est
            .save(&mut out[start..start + n])
            .map_err(|e| format!("online estimator state: {e}"))?;
        let mut i = start + n;
        for k in 0..2 {
            self.publ[k].save(&mut out[i..i + Publisher::STATE_LEN]);
            i += Publisher::STATE_LEN;
            out[i] = self.seen[k] as f64;
            i += 1;
        }
        Ok(())
    }

    /// Restores [`Adaptation::save`].
    pub fn load(&mut self, data: &[f64]) -> Result<(), String> {
        if data.len() != Self::STATE_LEN {
            return Err(format!(
                "online estimator state has {} values, expected {}",
                data.len(),
                Self::STATE_LEN
            ));
        }
        let n = OnlineEstimator::STATE_LEN;
        self.est
            .restore(&data[..n])
            .map_err(|e| format!("online estimator state: {e}"))?;
        let mut i = n;
        for k in 0..2 {
            self.publ[k].restore(&data[i..i + Publisher::STATE_LEN]);
            i += Publisher::STATE_LEN;
            self.seen[k] = data[i].max(0.0) as u64;
            i += 1;
        }
        self.out = None;
        self.i8_now = false;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn conversions_round_trip() {
        let p = Params::default();
        let f = p.theta_nom[0];
        assert_eq!(to_friction(&to_stribeck(&f), &f), f);
    }

    #[test]
    fn nominal_until_valid_and_state_round_trip() {
        let p = Params::default();
        let mut a = Adaptation::new(&p).expect("estimator");
        let s = Sensors {
            w_e: 80.0,
            w_in: [0.0, 0.0],
            w_out: 0.0,
            p_c: [0.0, 0.0],
            p_line: 12e5,
            p_man: 0.3e5,
            x_fork: [0.0; 4],
            oil_t: 353.0,
            range_fault: false,
        };
        // no engagement: no excitation, the feedforward keeps θ_nom
        for _ in 0..200 {
            assert_eq!(
                a.tick(&p, &s, 20.0, [p.clutch[0].p_kp, p.clutch[1].p_kp], true),
                [None, None]
            );
        }
        let mut buf = Vec::new();
        a.save(&mut buf).expect("save");
        assert_eq!(buf.len(), Adaptation::STATE_LEN);
        let mut b = Adaptation::new(&p).expect("estimator");
        b.load(&buf).expect("load");
        let mut buf2 = Vec::new();
        b.save(&mut buf2).expect("save");
        assert_eq!(buf, buf2);
        assert!(b.load(&buf[1..]).is_err());
    }
}

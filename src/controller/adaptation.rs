//! Online friction estimation and the adaptation of the feedforward — estimation-and-control
//! §3.8 (the run-time estimator of [`crate::estimation::online`]) and §4.6: once a clutch's
//! estimate is accepted (`est_valid`, the excitation and conditioning tests of §3.9), the
//! feedforward and the static friction model use it instead of the nominal set θ_nom;
//! `ctl_adapt_enable = false` keeps θ_nom (the non-adaptive arm of the A/B experiments).
//!
//! The estimator sees only what the controller sees: the measured speeds and pressures,
//! the manifold pressure (its own engine torque estimate) and its own spark command. It
//! holds the Stribeck shape (ω_st, δ) of θ_nom and estimates the levels (μ_s, μ_k, μ_v) at
//! its estimated surface temperature; the feedforward takes them as they are now.

use super::model::FrictionParams;
use super::params::Params;
use super::Sensors;
use crate::estimation::online::{OnlineConfig, OnlineEstimator, OnlineInputs, OnlineOutputs};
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

/// The online estimator with the latest outputs.
#[derive(Debug, Clone)]
pub struct Adaptation {
    est: OnlineEstimator,
    out: Option<OnlineOutputs>,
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
        Ok(Adaptation { est, out: None })
    }

    /// One control period: feeds the sensors and the last spark command to the estimator;
    /// returns the friction set the feedforward uses per clutch (`None`: θ_nom).
    pub fn tick(
        &mut self,
        p: &Params,
        s: &Sensors,
        spark_adv: f64,
        enabled: bool,
    ) -> [Option<FrictionParams>; 2] {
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
        std::array::from_fn(|k| {
            let c = &out.clutch[k];
            (enabled && c.valid).then(|| to_friction(&c.theta_now(), &p.theta_nom[k]))
        })
    }

    /// The latest estimator outputs (none before the first tick).
    #[must_use]
    pub fn outputs(&self) -> Option<&OnlineOutputs> {
        self.out.as_ref()
    }

    /// Number of values [`Adaptation::save`] writes.
    pub const STATE_LEN: usize = OnlineEstimator::STATE_LEN;

    /// Serializes the estimator (the outputs are recomputed at the next tick).
    pub fn save(&self, out: &mut Vec<f64>) -> Result<(), String> {
        let start = out.len();
        out.resize(start + Self::STATE_LEN, 0.0);
        self.est
            .save(&mut out[start..])
            .map_err(|e| format!("online estimator state: {e}"))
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
        self.est
            .restore(data)
            .map_err(|e| format!("online estimator state: {e}"))?;
        self.out = None;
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
            assert_eq!(a.tick(&p, &s, 20.0, true), [None, None]);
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

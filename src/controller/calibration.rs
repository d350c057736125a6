//! Pressure → current calibration maps and the closed pressure loops on the measured
//! pressures (estimation-and-control §5.2, plant-model §6.1–§6.2).
//!   N215/N216 (rising): i = i0 + p/g, g = 12.5 bar/A, i0 = 0.15 A; 0 A for p ≤ 0
//!   N217 (falling):     p_L = p_0 + k p_pil,  p_pil = p_pil,max (1 − (i − i_0)/Δi)
//!                       ⇒ i = i_0 + Δi (1 − (p_L − p_0)/(k p_pil,max))
//!   N218 (cooling):     Q/Q_max = clamp((i − 0.1 A)/0.8 A, 0, 1)
//! Pressure loop: an integral correction Δp = K_i ∫(p_cmd − p_meas) dt added to the
//! setpoint before the map, limited to ±Δp_max; it integrates and acts only while the loop
//! is active (clutch filled and applied, error below 1 bar) and is kept, unused, otherwise.
//! Valve-gain adaptation (§4.11, the valve of a unit off its nominal characteristic): while
//! the loop is active and settled above 2 bar, the correction is moved into a learned gain
//! factor γ of the map (`p_map = (p_set + Δp)/γ`, γ → p_set/(p_set + Δp) at
//! [`GAIN_RATE`], the current unchanged by the move), so a gain error of the valve is
//! corrected at every pressure, the fill's open-loop pulse and hold included.

use super::params::{Params, BAR};
use crate::persist_fields;

/// N215/N216 current for a clutch pressure setpoint.
#[must_use]
pub fn clutch_current(p: &Params, p_set: f64) -> f64 {
    if p_set <= 0.0 {
        0.0
    } else {
        (p.valve_i0 + p_set / p.valve_gain).clamp(0.0, p.valve_i_max)
    }
}

/// N217 current for a line-pressure setpoint.
#[must_use]
pub fn line_current(p: &Params, p_line: f64) -> f64 {
    let frac = (p_line - p.line_p0) / (p.line_gain * p.line_p_pil_max);
    (p.line_i0 + p.line_di * (1.0 - frac)).clamp(0.0, 1.0)
}

/// N218 current for a cooling-flow fraction 0…1.
#[must_use]
pub fn cooling_current(frac: f64) -> f64 {
    (0.1 + 0.8 * frac.clamp(0.0, 1.0)).clamp(0.0, 1.0)
}

/// Rate at which the pressure loop's correction moves into the learned valve gain [1/s].
pub const GAIN_RATE: f64 = 2.0;
/// Bounds of the learned valve gain factor [-].
pub const GAIN_RANGE: (f64, f64) = (0.7, 1.3);

/// Integral pressure correction of one pressure channel and its learned valve gain.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PressureLoop {
    pub corr: f64,
    /// Learned gain factor γ of the valve characteristic [-] (1: nominal).
    pub gain: f64,
}
persist_fields!(PressureLoop { corr, gain });

impl Default for PressureLoop {
    fn default() -> Self {
        PressureLoop {
            corr: 0.0,
            gain: 1.0,
        }
    }
}

impl PressureLoop {
    /// Updates with setpoint and measurement; `active` false freezes the integrator.
    /// Returns the corrected setpoint.
    pub fn update(&mut self, p: &Params, p_set: f64, p_meas: f64, active: bool) -> f64 {
        if !active {
            return p_set;
        }
        let e = p_set - p_meas;
        if e.abs() < 1.0 * BAR {
            self.corr = (self.corr + p.ki_press * e * p.h).clamp(-p.dp_corr_max, p.dp_corr_max);
        }
        p_set + self.corr
    }

    /// [`Self::update`] of a clutch channel with the valve-gain adaptation: returns the
    /// setpoint to map, `(p_set + Δp)/γ` (`p_set/γ` while inactive).
    pub fn update_clutch(&mut self, p: &Params, p_set: f64, p_meas: f64, active: bool) -> f64 {
        let gain = if self.gain > 0.0 { self.gain } else { 1.0 };
        if !active {
            return p_set / gain;
        }
        let map = self.update(p, p_set, p_meas, true) / gain;
        let e = p_set - p_meas;
        if e.abs() < 0.1 * BAR && p_set > 2.0 * BAR && p_set + self.corr > 0.0 {
            let target = p_set / (p_set + self.corr);
            let g =
                (gain * (1.0 + GAIN_RATE * p.h * (target - 1.0))).clamp(GAIN_RANGE.0, GAIN_RANGE.1);
            self.gain = g;
            // the same current: (p_set + corr')/g = (p_set + corr)/gain
            self.corr = map * g - p_set;
        }
        map
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clutch_map_inverts_the_plant_static_characteristic() {
        let p = Params::default();
        // plant-model §6.2: 4.4 bar at 0.5 A, 10.6 bar at 1.0 A (12.5 bar/A × (i − 0.15 A))
        for (i, bar) in [(0.5, 4.375), (1.0, 10.625)] {
            assert!((clutch_current(&p, bar * BAR) - i).abs() < 1e-12);
        }
        assert_eq!(clutch_current(&p, 0.0), 0.0);
        assert_eq!(clutch_current(&p, 50.0 * BAR), 1.2);
    }

    #[test]
    fn line_map_inverts_the_regulator_characteristic() {
        let p = Params::default();
        for p_l in [8.0 * BAR, 12.0 * BAR, 18.0 * BAR] {
            let i = line_current(&p, p_l);
            let p_pil = 5.0 * BAR * (1.0 - (i - 0.1) / 0.8);
            assert!((3.1 * BAR + 3.4 * p_pil - p_l).abs() < 1e-6);
        }
        assert!((cooling_current(0.5) - 0.5).abs() < 1e-15);
    }

    #[test]
    fn pressure_loop_removes_a_static_gain_error() {
        // plant delivers 90 % of the map's pressure: the loop converges to zero error
        let p = Params::default();
        let mut lp = PressureLoop::default();
        let set = 5.0 * BAR;
        let mut meas = 0.9 * set;
        for _ in 0..5000 {
            let cmd = lp.update_clutch(&p, set, meas, true);
            meas = 0.9 * cmd;
        }
        assert!((meas - set).abs() < 1e-3 * BAR, "{meas}");
        // the gain error has moved into the learned gain: γ = 0.9, no correction left
        assert!(
            (lp.gain - 0.9).abs() < 1e-3 && lp.corr.abs() < 1e-3 * BAR,
            "{lp:?}"
        );
        // inactive: the correction kept but not applied, the learned gain applied
        let c = lp.corr;
        assert!((lp.update_clutch(&p, set, 0.0, false) - set / lp.gain).abs() < 1e-9);
        assert_eq!(lp.corr, c);
    }
}

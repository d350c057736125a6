//! Pressure → current calibration maps and the closed pressure loops on the measured
//! pressures (estimation-and-control §5.2, plant-model §6.1–§6.2).
//!   N215/N216 (rising): i = i0 + p/g, g = 12.5 bar/A, i0 = 0.15 A; 0 A for p ≤ 0
//!   N217 (falling):     p_L = p_0 + k p_pil,  p_pil = p_pil,max (1 − (i − i_0)/Δi)
//!                       ⇒ i = i_0 + Δi (1 − (p_L − p_0)/(k p_pil,max))
//!   N218 (cooling):     Q/Q_max = clamp((i − 0.1 A)/0.8 A, 0, 1)
//! Pressure loop: an integral correction Δp = K_i ∫(p_cmd − p_meas) dt added to the
//! setpoint before the map, limited to ±Δp_max; it integrates and acts only while the loop
//! is active (clutch filled and applied, error below 1 bar) and is kept, unused, otherwise.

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

/// Integral pressure correction of one pressure channel.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PressureLoop {
    pub corr: f64,
}
persist_fields!(PressureLoop { corr });

impl PressureLoop {
    /// Updates with setpoint and measurement; `active` false freezes the integrator.
    /// Returns the corrected setpoint.
    pub fn update(&mut self, p: &Params, p_set: f64, p_meas: f64, active: bool) -> f64 {
        let e = p_set - p_meas;
        if !active {
            return p_set;
        }
        if e.abs() < 1.0 * BAR {
            self.corr = (self.corr + p.ki_press * e * p.h).clamp(-p.dp_corr_max, p.dp_corr_max);
        }
        p_set + self.corr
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
            let cmd = lp.update(&p, set, meas, true);
            meas = 0.9 * cmd;
        }
        assert!((meas - set).abs() < 1e-3 * BAR, "{meas}");
        // inactive: kept but not applied
        let c = lp.corr;
        assert_eq!(lp.update(&p, set, 0.0, false), set);
        assert_eq!(lp.corr, c);
    }
}

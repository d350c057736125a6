//! Fill and kiss-point adaptation (estimation-and-control §4.11): per clutch, the controller
//! learns where the piston meets the pack (the kiss-point pressure P̂_kp) and how long the
//! fill pulse has to be (t̂_pulse) from every fill that starts with the clutch released, each
//! as a table over the oil temperature (nodes [`T_NODES`], linear between, held outside).
//!
//! What a fill shows on the clutch pressure sensor (both hydraulic levels of the plant, any
//! unit): while the piston strokes, the valve is open and the chamber reads the piston's force
//! balance `(F_rs(x_p) + F_seal − F_cf)/A_p` (+ the squeeze-film drag of the open pack), a
//! plateau that rises only with the return spring; when the piston lands on the pack the
//! chamber turns stiff and the pressure leaves the plateau toward the command at a rate many
//! times the stroke's. That knee is the torque onset: its pressure (corrected by the
//! centrifugal force `c_cf ω_e²/A_p` to the static value) is the measured kiss point, its time
//! after the fill command says whether the fill pulse was too short (a knee late after the
//! pulse: under-fill) or too long (a knee while the pulse still runs: over-fill, the pressure
//! then rises toward the pulse pressure and the clutch takes torque early).
//!
//! Update per accepted engagement, on the two table nodes around the oil temperature with
//! their interpolation weights: `x ← x + clamp(g·(x_meas − x), ±step)` with the forgetting
//! gain `g` ([`FillAdaptParams::gain`]), steps ≤ `dp_kp_step` on P̂_kp and ≤ `fill_step` (relative)
//! on t̂_pulse; the target of the pulse is a knee `t_land` after the pulse end (the last part of
//! the stroke at the hold pressure). Rejection as I8 does for the friction set: a measured kiss
//! point outside the physical bounds, or an innovation beyond `n_sigma` standard deviations of
//! the innovations so far (floored), is rejected and the table kept, unless the previous
//! engagement was an outlier on the same side (then it is a change of the unit, not noise, and
//! both are learned with the bounded step); a fill without a knee (timed out, or aborted) is
//! an under-fill: the pulse lengthens by one step. `n_fallback` rejections in a row reset the
//! clutch's tables to the nominal calibration.
//!
//! Where the landing shows no knee at the kiss point (the physical chamber: the piston runs
//! on into the open pack's squeeze film and the pressure creeps toward the hold, `film_damped`)
//! the kiss point is read on the stroke's plateau instead: early in the stroke the chamber
//! holds the return spring's preload and the seal's friction over the piston area, less the
//! centrifugal pressure, and the kiss point lies the spring's rise over the stroke above it
//! ([`FillAdaptParams::dp_plateau`]); the pulse is kept. The plateau also gives the kiss point
//! of an under-fill (whose pulse lengthens) and of a knee inside the pulse (whose pulse
//! shortens): the former has no knee to read, the latter's is on the way to the pulse
//! pressure. (On the physical chamber with the preload +15 % the hold did not reach the pack
//! and the first K1 fill taught nothing, the next two "knees" inside the pulse, the squeeze
//! film's rise at the pulse's flow, read 1.93 bar for a kiss point of 1.78, were rejected as
//! an outlier and then taken: K1 learned 3 of 5 fills and 1.67 bar; with valve gain −10 % the
//! same in-pulse readings taught K1 1.67 bar for an unchanged 1.58. The plateau read 1.78 and
//! 1.58.)
//!
//! The learned values replace the nominal ones everywhere the controller uses them (fill pulse,
//! hold, kiss confirmation, standby, the torque model's P_kp): [`FillAdapt::apply`].

use super::params::{Params, BAR};
use crate::persist_fields;

/// Oil-temperature nodes of the learned tables [K] (20 / 50 / 80 / 110 °C).
pub const T_NODES: [f64; 4] = [293.15, 323.15, 353.15, 383.15];

/// Calibration of the adaptation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FillAdaptParams {
    /// Learning on (`ctl_fill_adapt`); off, the nominal calibration is used and kept.
    pub enable: bool,
    /// Fraction of the measured error taken per engagement (forgetting gain) [-].
    pub gain: f64,
    /// Largest change of P̂_kp per engagement [Pa].
    pub dp_kp_step: f64,
    /// Largest relative change of t̂_pulse per engagement [-].
    pub fill_step: f64,
    /// Target: the knee this long after the end of the pulse [s].
    pub t_land: f64,
    /// Physical bounds of the learned kiss point [Pa] and pulse [s].
    pub kp_min: f64,
    pub kp_max: f64,
    pub t_pulse_min: f64,
    pub t_pulse_max: f64,
    /// Knee: pressure rise rate over [`KNEE_WINDOW`] ticks that marks the landing [Pa/s]
    /// (above the 7-9 bar/s of a physical stroke's end, where the open pack's squeeze film
    /// drags the piston: a knee read there moved the pulse on every fill).
    pub r_knee: f64,
    /// Outlier band in standard deviations of the innovations, and its floors (P̂_kp [Pa],
    /// t̂_pulse relative [-]).
    pub n_sigma: f64,
    pub sigma_kp_min: f64,
    pub sigma_fill_min: f64,
    /// Rejections in a row that reset the clutch to the nominal calibration.
    pub n_fallback: u32,
    /// The nominal unit's kiss point over its stroke plateau [Pa] per clutch: the kiss point
    /// minus the chamber pressure read early in the stroke ([`PLATEAU_SPAN`]) plus the
    /// centrifugal pressure c_cf ω_e²/A_p at that moment, i.e. the return spring's rise from
    /// there to the pack, k_rs (x_kiss − x)/A_p (K1 100 kN/m over 1.2 mm, K2 50 kN/m over
    /// 1.4 mm, 60 cm²: at most 0.20 / 0.117 bar; the moving piston's seal friction is in
    /// both readings). Read on the nominal plant: the kiss points the reduced level's knees
    /// give (1.58 / 0.99 bar) over the physical level's plateau readings (1.418 / 0.899 bar,
    /// where the plateau begins 12 ms into the pulse; on the reduced level, whose chamber fills
    /// its dead volume by 6 ms, they read 0.011 bar lower).
    pub dp_plateau: [f64; 2],
}

impl Default for FillAdaptParams {
    fn default() -> Self {
        FillAdaptParams {
            enable: true,
            gain: 0.7,
            dp_kp_step: 0.05 * BAR,
            fill_step: 0.10,
            t_land: 0.015,
            kp_min: 0.3 * BAR,
            kp_max: 3.0 * BAR,
            t_pulse_min: 0.01,
            t_pulse_max: 0.25,
            r_knee: 25.0 * BAR,
            n_sigma: 3.0,
            sigma_kp_min: 0.05 * BAR,
            sigma_fill_min: 0.15,
            n_fallback: 5,
            dp_plateau: [0.165 * BAR, 0.091 * BAR],
        }
    }
}

/// Innovation standard deviations before any engagement: the unit-to-unit spread of the kiss
/// point (return-spring preload ±15 %: ±0.14 bar on K2, ±0.2 bar on K1, plus the seal
/// friction's 0.05 bar the nominal P_kp leaves out) [Pa] and of the pulse (relative) [-].
pub const SIGMA_KP0: f64 = 0.12 * BAR;
pub const SIGMA_PULSE0: f64 = 0.3;

/// Ticks over which the knee's rise rate is taken (and the plateau value read before it).
pub const KNEE_WINDOW: usize = 4;

/// The pulse-end blanking: the command's fall onto the hold moves the chamber pressure by
/// itself for this long after the pulse [s].
pub const PULSE_BLANK: f64 = 0.01;

/// A knee that follows a creep: the chamber pressure rose by more than this from the pulse
/// end's [Pa] ...
pub const DP_CREEP: f64 = 0.1 * BAR;
/// ... at more than this mean rate [Pa/s] (the stroke's spring rise is 1.2-1.8 bar/s).
pub const R_CREEP: f64 = 3.0 * BAR;

/// A film-damped landing: the knee came after the pulse end's blanking, and the pressure
/// crept up to it from the pulse end, at more than the stroke's spring rise. The physical
/// chamber shows this (plant-model §4.6, the open pack's squeeze film in the piston's force
/// balance): past the kiss point's gap the piston runs on into the film, which resists it
/// as h⁻³, and the pressure creeps at 5-9 bar/s toward the hold; the knee at the end (at
/// 110 °C oil, 20-50 bar/s) is the asperity contact 35-60 ms later, its pressure the kiss
/// point plus the squeeze film's force (K2 1.33-1.37 bar where its static kiss point is 0.99).
/// Learned, that moved P̂_kp up by 0.05 bar and the pulse by +10 % per fill, and the longer
/// pulse landed the piston harder (the chamber at 3 bar against a 1.7 bar hold). Such a fill
/// reads its kiss point on the stroke plateau instead ([`PLATEAU_SPAN`]) and keeps the pulse.
fn film_damped(o: &FillObs, dp_cf: f64) -> bool {
    let t_end = o.t_pulse + PULSE_BLANK;
    let dt = o.t_knee - t_end;
    let rise = o.kp_meas - dp_cf - o.p_end;
    o.p_end >= 0.0 && dt > 0.0 && rise > DP_CREEP && rise > R_CREEP * dt
}

/// How long the stroke plateau is read from its start [s]: the chamber has filled its dead
/// volume (a jump 4-16 ms into the pulse, later with a slower valve) and the piston has
/// just started to move, so the pressure is the return spring's preload and the seal's
/// friction over the piston area, less the centrifugal pressure (the plateau rises 1.2-1.8
/// bar/s with the spring after that). Read only within the pulse's first PLATEAU_LATEST.
pub const PLATEAU_SPAN: f64 = 0.009;
const PLATEAU_LATEST: f64 = 0.04;
/// Samples of the plateau needed for a kiss point read from it.
const PLATEAU_MIN: u32 = 5;

/// How long the observation goes on after the sequencer confirmed the landing, for a knee
/// not seen yet [s].
pub const KNEE_TAIL: f64 = 0.02;

/// Interpolation of a table over [`T_NODES`] at `t`: (lower node, weight of the upper one).
#[must_use]
pub fn node_weights(t: f64) -> (usize, f64) {
    let n = T_NODES.len();
    if t.is_nan() || t <= T_NODES[0] {
        return (0, 0.0);
    }
    if t >= T_NODES[n - 1] {
        return (n - 2, 1.0);
    }
    let i = T_NODES.windows(2).position(|w| t < w[1]).unwrap_or(n - 2);
    (i, (t - T_NODES[i]) / (T_NODES[i + 1] - T_NODES[i]))
}

/// Value of a table at oil temperature `t`.
#[must_use]
pub fn table_at(v: &[f64; 4], t: f64) -> f64 {
    let (i, w) = node_weights(t);
    v[i] * (1.0 - w) + v[i + 1] * w
}

/// Moves a table's value at `t` by `dx`: the two nodes around `t` in proportion to their
/// interpolation weights (the least change of the nodes that moves the value by `dx`).
fn table_move(v: &mut [f64; 4], t: f64, dx: f64) {
    let (i, w) = node_weights(t);
    let norm = (1.0 - w) * (1.0 - w) + w * w;
    v[i] += dx * (1.0 - w) / norm;
    v[i + 1] += dx * w / norm;
}

/// What the sequencer and the limits did to one clutch in this tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FillTick {
    /// The fill pulse runs.
    pub pulse: bool,
    /// The clutch is filling (pulse or hold, until the sequencer confirms the kiss point).
    pub filling: bool,
    /// The sequencer gave up on this fill (timeout, abort).
    pub failed: bool,
    /// Measured clutch pressure [Pa].
    pub p_meas: f64,
    /// Drum speed [rad/s] and oil temperature [K].
    pub w_e: f64,
    pub oil_t: f64,
}

/// The running observation of one fill.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct FillObs {
    active: bool,
    /// Time since the pulse began [s].
    t: f64,
    /// The pulse this fill was given [s] and the kiss point (static) it assumed [Pa].
    t_pulse: f64,
    kp: f64,
    /// Oil temperature at the start [K].
    oil_t: f64,
    /// The plateau has been reached (the chamber's initial jump is over).
    plateau: bool,
    /// Last pressures, newest at [0] [Pa].
    hist: [f64; KNEE_WINDOW + 1],
    /// Knee time [s] and the static kiss point read at it [Pa] (< 0 before).
    t_knee: f64,
    kp_meas: f64,
    /// Time since the fill ended without a knee seen yet [s] (KNEE_TAIL).
    t_tail: f64,
    /// The last tick on the plateau (the window's rate below half the knee's) before the
    /// knee, and the pressure then [s, Pa]: where a rise that the pulse-end blanking hid began.
    t_flat: f64,
    p_flat: f64,
    /// The pressure at the end of the pulse-end blanking [Pa] (< 0 before): where a creep
    /// toward a late knee starts from.
    p_end: f64,
    /// Start of the plateau [s], and sum and count of its static pressures (measured plus
    /// centrifugal) over its first [`PLATEAU_SPAN`] [Pa].
    t_plat0: f64,
    p_plat_sum: f64,
    n_plat: u32,
}
persist_fields!(FillObs {
    active,
    t,
    t_pulse,
    kp,
    oil_t,
    plateau,
    hist,
    t_knee,
    kp_meas,
    t_tail,
    t_flat,
    p_flat,
    p_end,
    t_plat0,
    p_plat_sum,
    n_plat
});

/// Learned state of one clutch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClutchFill {
    /// Kiss-point offset from the nominal P_kp per temperature node [Pa].
    pub dkp: [f64; 4],
    /// Fill-pulse factor on the nominal pulse per node [-].
    pub kpulse: [f64; 4],
    /// Engagements learned from, rejected in a row, rejected in all, nominal resets.
    pub accepted: u32,
    pub rejected_run: u32,
    pub rejected: u32,
    pub resets: u32,
    /// Innovation variances of the kiss point [Pa²] and of the pulse (relative) [-], and
    /// the sign of the last outlier (0 none).
    pub var_kp: f64,
    pub var_pulse: f64,
    pub outlier: i32,
    /// Last measured static kiss point [Pa] and knee time [s] (diagnostics; 0 none yet).
    pub kp_last: f64,
    pub t_knee_last: f64,
    obs: FillObs,
}
persist_fields!(ClutchFill {
    dkp,
    kpulse,
    accepted,
    rejected_run,
    rejected,
    resets,
    var_kp,
    var_pulse,
    outlier,
    kp_last,
    t_knee_last,
    obs
});

impl Default for ClutchFill {
    /// The nominal calibration, nothing learned.
    fn default() -> Self {
        ClutchFill {
            dkp: [0.0; 4],
            kpulse: [1.0; 4],
            accepted: 0,
            rejected_run: 0,
            rejected: 0,
            resets: 0,
            var_kp: SIGMA_KP0 * SIGMA_KP0,
            var_pulse: SIGMA_PULSE0 * SIGMA_PULSE0,
            outlier: 0,
            kp_last: 0.0,
            t_knee_last: 0.0,
            obs: FillObs::default(),
        }
    }
}

impl ClutchFill {
    fn reset_nominal(&mut self) {
        *self = ClutchFill {
            accepted: self.accepted,
            rejected: self.rejected,
            resets: self.resets + 1,
            ..ClutchFill::default()
        };
    }
}

/// Fill and kiss-point adaptation of both clutches.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FillAdapt {
    pub clutch: [ClutchFill; 2],
}
persist_fields!(FillAdapt { clutch });

/// Outcome of an engagement's learning step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Learned {
    Accepted,
    Rejected,
    /// No knee: the fill timed out or was aborted; the pulse lengthened.
    UnderFill,
}

impl FillAdapt {
    /// Learned static kiss point of clutch `k` at oil temperature `t` [Pa].
    #[must_use]
    pub fn kiss_point(&self, p: &Params, k: usize, t: f64) -> f64 {
        (p.clutch[k].p_kp + table_at(&self.clutch[k].dkp, t))
            .clamp(p.fill_adapt.kp_min, p.fill_adapt.kp_max)
    }

    /// Learned fill pulse of clutch `k` at oil temperature `t` [s].
    #[must_use]
    pub fn pulse(&self, p: &Params, k: usize, t: f64) -> f64 {
        (p.clutch[k].t_pulse * table_at(&self.clutch[k].kpulse, t))
            .clamp(p.fill_adapt.t_pulse_min, p.fill_adapt.t_pulse_max)
    }

    /// The parameters with the learned kiss points and fill pulses at oil temperature `t` (the
    /// nominal ones while learning is off).
    #[must_use]
    pub fn apply(&self, p: &Params, t: f64) -> Params {
        let mut q = p.clone();
        if p.fill_adapt.enable {
            for k in 0..2 {
                q.clutch[k].p_kp = self.kiss_point(p, k, t);
                q.clutch[k].t_pulse = self.pulse(p, k, t);
            }
        }
        q
    }

    /// The kiss points of both clutches that [`FillAdapt::apply`] gives at oil temperature `t`
    /// [Pa].
    #[must_use]
    pub fn kiss_points(&self, p: &Params, t: f64) -> [f64; 2] {
        std::array::from_fn(|k| {
            if p.fill_adapt.enable {
                self.kiss_point(p, k, t)
            } else {
                p.clutch[k].p_kp
            }
        })
    }

    /// Observes clutch `k` in one tick (`p` the nominal parameters); returns the learning step
    /// taken when a fill ended in this tick.
    pub fn observe(&mut self, p: &Params, k: usize, u: &FillTick) -> Option<Learned> {
        let ap = &p.fill_adapt;
        if !ap.enable {
            self.clutch[k].obs.active = false;
            return None;
        }
        let kp_static = self.kiss_point(p, k, u.oil_t);
        let pulse = self.pulse(p, k, u.oil_t);
        let geom = &p.clutch[k];
        let dp_cf = if geom.a_p > 0.0 {
            geom.c_cf * u.w_e * u.w_e / geom.a_p
        } else {
            0.0
        };
        let c = &mut self.clutch[k];
        let o = &mut c.obs;
        if !o.active {
            // a fill from a released clutch: the pulse starts with the piston retracted (the
            // chamber below the kiss point at speed by more than the stroke's spring rise)
            if u.pulse && u.filling && u.p_meas < kp_static - dp_cf - 0.2 * BAR {
                *o = FillObs {
                    active: true,
                    t: 0.0,
                    t_pulse: pulse,
                    kp: kp_static,
                    oil_t: u.oil_t,
                    plateau: false,
                    hist: [u.p_meas; KNEE_WINDOW + 1],
                    t_knee: -1.0,
                    kp_meas: 0.0,
                    t_tail: 0.0,
                    t_flat: 0.0,
                    p_flat: u.p_meas,
                    p_end: -1.0,
                    t_plat0: 0.0,
                    p_plat_sum: 0.0,
                    n_plat: 0,
                };
            }
            return None;
        }
        o.t += p.h;
        o.hist.rotate_right(1);
        o.hist[0] = u.p_meas;
        let rate = (o.hist[0] - o.hist[KNEE_WINDOW]) / (KNEE_WINDOW as f64 * p.h);
        if o.p_end < 0.0 && o.t >= o.t_pulse + PULSE_BLANK - 1e-9 {
            o.p_end = u.p_meas;
        }
        if o.plateau
            && u.pulse
            && o.t < PLATEAU_LATEST
            && o.t - o.t_plat0 < PLATEAU_SPAN - 1e-9
            && rate.abs() < 0.5 * ap.r_knee
        {
            o.p_plat_sum += u.p_meas + dp_cf;
            o.n_plat += 1;
        }
        if o.t_knee < 0.0 {
            if !o.plateau {
                // the chamber's dead volume fills first (a jump to the stroke pressure)
                o.plateau = o.t > 0.005 && rate.abs() < 0.5 * ap.r_knee && u.p_meas > 0.1 * BAR;
                o.t_plat0 = o.t;
            } else if rate > ap.r_knee && !(o.t_pulse..o.t_pulse + PULSE_BLANK).contains(&o.t) {
                // (not in the 10 ms after the pulse: the command's fall onto the hold moves
                // the chamber pressure by itself)
                if o.t - o.t_flat > (KNEE_WINDOW as f64 + 0.5) * p.h {
                    // the rise began more than a window ago (under the blanking, or slower
                    // than the knee's rate at first): a landing at the pulse's end (an
                    // over-fill by a few ms) is read where the plateau ended, not on the rise
                    // toward the pulse pressure (read 10 ms late, the 20 °C oil's K1 "kiss
                    // point" was 0.27 bar high and rejected, the next one taken as a
                    // confirmed change of the unit)
                    o.t_knee = o.t_flat;
                    o.kp_meas = o.p_flat + dp_cf;
                } else {
                    o.t_knee = o.t - 0.5 * KNEE_WINDOW as f64 * p.h;
                    o.kp_meas = o.hist[KNEE_WINDOW] + dp_cf;
                }
            } else if rate < 0.5 * ap.r_knee {
                o.t_flat = o.t;
                o.p_flat = o.hist[0];
            }
        }
        if u.filling && !u.failed {
            return None;
        }
        // the fill ended (kiss confirmed by the sequencer): a knee not seen yet may still
        // show in the next KNEE_TAIL, the squeeze's rise on the landed pack (a kiss point
        // well above P̂ has the landing confirmed at P̂ + dp_land within 2 ms of the knee,
        // before the window's rate can pass r_knee)
        if o.t_knee < 0.0 && !u.failed && o.t_tail < KNEE_TAIL - 1e-9 {
            o.t_tail += p.h;
            return None;
        }
        // the fill ended (kiss confirmed by the sequencer, or given up): learn
        o.active = false;
        let obs = *o;
        // (an under-fill with a stroke plateau lengthens the pulse and learns the kiss point)
        let plateau = !u.failed && obs.n_plat >= PLATEAU_MIN;
        let under = obs.t_knee < 0.0 && (u.failed || obs.t - obs.t_tail > obs.t_pulse + 0.1);
        if under {
            let f = table_at(&c.kpulse, obs.oil_t);
            table_move(&mut c.kpulse, obs.oil_t, ap.fill_step * f);
            if !plateau {
                return Some(Learned::UnderFill);
            }
        }
        if obs.t_knee >= 0.0 {
            c.t_knee_last = obs.t_knee;
            c.kp_last = obs.kp_meas;
        }
        // the kiss point and the pulse from the knee; where the landing shows none that is
        // the kiss point (film-damped, or none at all), the kiss point from the stroke's
        // plateau and the pulse kept; a knee inside the pulse gives the pulse, the plateau the
        // kiss point
        let plat_kp = obs.p_plat_sum / f64::from(obs.n_plat.max(1)) + ap.dp_plateau[k];
        let (kp_meas, e_pulse) = if obs.t_knee >= 0.0 && !film_damped(&obs, dp_cf) {
            let t_want = (obs.t_knee - ap.t_land).clamp(ap.t_pulse_min, ap.t_pulse_max);
            let e_pulse = (t_want - obs.t_pulse) / obs.t_pulse.max(1e-6);
            let in_pulse = obs.t_knee < obs.t_pulse && plateau;
            (if in_pulse { plat_kp } else { obs.kp_meas }, e_pulse)
        } else if !plateau {
            return None;
        } else {
            (plat_kp, 0.0)
        };
        c.kp_last = kp_meas;
        // innovations
        let e_kp = kp_meas - obs.kp;
        let s_kp = c.var_kp.sqrt().max(ap.sigma_kp_min);
        let s_pulse = c.var_pulse.sqrt().max(ap.sigma_fill_min);
        let outside = !(ap.kp_min..=ap.kp_max).contains(&kp_meas);
        let side = if e_kp.abs() > ap.n_sigma * s_kp {
            e_kp.signum() as i32
        } else if e_pulse.abs() > ap.n_sigma * s_pulse {
            2 * e_pulse.signum() as i32
        } else {
            0
        };
        let confirmed = side != 0 && side == c.outlier;
        if outside || (side != 0 && !confirmed) {
            c.outlier = if outside { 0 } else { side };
            c.rejected += 1;
            c.rejected_run += 1;
            if c.rejected_run >= ap.n_fallback {
                c.reset_nominal();
            }
            return Some(Learned::Rejected);
        }
        c.outlier = 0;
        c.rejected_run = 0;
        c.accepted += 1;
        let dkp = (ap.gain * e_kp).clamp(-ap.dp_kp_step, ap.dp_kp_step);
        table_move(&mut c.dkp, obs.oil_t, dkp);
        let f = table_at(&c.kpulse, obs.oil_t);
        table_move(
            &mut c.kpulse,
            obs.oil_t,
            (ap.gain * e_pulse).clamp(-ap.fill_step, ap.fill_step) * f,
        );
        // innovation variances (EWMA), for the outlier band of the next engagements
        c.var_kp = 0.7 * c.var_kp + 0.3 * e_kp * e_kp;
        c.var_pulse = 0.7 * c.var_pulse + 0.3 * e_pulse * e_pulse;
        Some(Learned::Accepted)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tables_interpolate_and_hold_outside() {
        let v = [1.0, 2.0, 4.0, 8.0];
        assert_eq!(table_at(&v, 250.0), 1.0);
        assert_eq!(table_at(&v, 400.0), 8.0);
        assert!((table_at(&v, 338.15) - 3.0).abs() < 1e-12);
        let mut w = [0.0; 4];
        table_move(&mut w, 338.15, 1.0);
        assert!(
            (w[1] - 1.0).abs() < 1e-9 && (w[2] - 1.0).abs() < 1e-9,
            "{w:?}"
        );
        assert!((table_at(&w, 338.15) - 1.0).abs() < 1e-12);
        let mut w = [0.0; 4];
        table_move(&mut w, 333.15, 0.3);
        assert!((table_at(&w, 333.15) - 0.3).abs() < 1e-12);
        // the nearer node moves more
        assert!(w[0] == 0.0 && w[3] == 0.0 && w[1] > w[2] && w[2] > 0.0);
    }

    /// A fill on a synthetic clutch: the piston strokes `volume` at `q_pulse` during the pulse
    /// and at `q_hold` after it, the chamber reading its spring balance (from the stroke's
    /// start 3 ms in, the nominal unit's plateau offset `dp_plateau` under `kp_true`, rising
    /// linearly to `kp_true` at the landing); landed, the pressure rises at 30 bar/s to the
    /// command. The fill ends (as the sequencer's landing confirmation) `dp_land` over the
    /// kiss point the controller assumes, 10 ms after the pulse at the earliest. Returns the
    /// knee time.
    fn fill(
        a: &mut FillAdapt,
        p: &Params,
        k: usize,
        oil_t: f64,
        kp_true: f64,
        (volume, q_pulse, q_hold): (f64, f64, f64),
    ) -> (Option<Learned>, f64) {
        let pulse = a.pulse(p, k, oil_t);
        let kp_hat = a.kiss_point(p, k, oil_t);
        let t_land = if volume <= q_pulse * pulse {
            volume / q_pulse
        } else {
            pulse + (volume - q_pulse * pulse) / q_hold
        };
        let mut p_c = 0.0;
        for n in 0..400 {
            let t = n as f64 * p.h;
            let in_pulse = t < pulse;
            let cmd = kp_hat + if in_pulse { p.dp_fill } else { p.dp_fill_hold };
            p_c = if t < 0.003 {
                0.0
            } else if t < t_land {
                kp_true - p.fill_adapt.dp_plateau[k] * (t_land - t) / (t_land - 0.003)
            } else {
                (p_c + 30.0 * BAR * p.h).min(cmd)
            };
            let landed = t >= pulse + 0.01 && p_c >= kp_hat + p.dp_land;
            let u = FillTick {
                pulse: in_pulse,
                filling: !landed,
                failed: false,
                p_meas: p_c,
                w_e: 0.0,
                oil_t,
            };
            if let Some(l) = a.observe(p, k, &u) {
                return (Some(l), t_land);
            }
        }
        (None, t_land)
    }

    #[test]
    fn kiss_point_and_pulse_converge_within_five_engagements() {
        let p = Params::default();
        let t = 353.15;
        // return spring +15 % (K1: 800 N preload of 920 N at the kiss point, +0.2 bar), a
        // stroke at half the pulse's flow after it, 8 cm³ to the pack
        for (kp_true, q) in [
            (p.clutch[0].p_kp + 0.2 * BAR, (8.0e-6, 8.5e-5, 4.2e-5)),
            (p.clutch[0].p_kp - 0.2 * BAR, (8.0e-6, 8.5e-5, 8.5e-5)),
            (p.clutch[0].p_kp, (6.0e-6, 8.5e-5, 3.0e-5)),
        ] {
            let mut a = FillAdapt::default();
            let mut last = (0.0, 0.0);
            for _ in 0..5 {
                let (l, t_land) = fill(&mut a, &p, 0, t, kp_true, q);
                assert_eq!(l, Some(Learned::Accepted));
                last = (a.clutch[0].t_knee_last, t_land);
            }
            let kp_err = a.kiss_point(&p, 0, t) - kp_true;
            assert!(kp_err.abs() < 0.03 * BAR, "kiss point off by {kp_err} Pa");
            // the knee lands t_land after the pulse (within 5 ms)
            let pulse = a.pulse(&p, 0, t);
            let e = last.0 - (pulse + p.fill_adapt.t_land);
            assert!(e.abs() < 0.006, "knee {} vs pulse {pulse}: {e}", last.0);
            // the other clutch and the other temperatures far away are untouched
            assert_eq!(a.kiss_point(&p, 1, t), p.clutch[1].p_kp);
            assert_eq!(a.pulse(&p, 0, 293.15), p.clutch[0].t_pulse);
        }
    }

    #[test]
    fn a_landing_at_the_pulse_end_is_read_where_the_plateau_ends() {
        // the piston lands 2 ms before the pulse ends: the rise toward the pulse pressure
        // passes the knee's rate inside the pulse-end blanking; read at its end (10 ms late)
        // the knee was 0.27 bar over the kiss point; its time is where the plateau ended (the
        // pulse shortens), and as a knee inside the pulse its kiss point is the plateau's
        let p = Params::default();
        let t = 353.15;
        let mut a = FillAdapt::default();
        let kp_true = p.clutch[0].p_kp;
        let pulse = a.pulse(&p, 0, t);
        let q = 8.5e-5;
        let (l, t_land) = fill(&mut a, &p, 0, t, kp_true, (q * (pulse - 0.002), q, q));
        assert_eq!(l, Some(Learned::Accepted));
        let c = &a.clutch[0];
        // (w_e = 0: no centrifugal correction)
        assert!(
            (c.kp_last - kp_true).abs() < 0.07 * BAR,
            "knee {} bar",
            c.kp_last / BAR
        );
        assert!(
            (c.t_knee_last - t_land).abs() < 0.003,
            "{} vs {t_land}",
            c.t_knee_last
        );
        // an over-fill: the pulse shortens
        assert!(a.pulse(&p, 0, t) < pulse);
    }

    /// A physical-chamber fill of K2 whose static kiss point is `kp_true`: the stroke's
    /// plateau (rising 1.5 bar/s, reading `kp_true` less the nominal unit's plateau offset in
    /// the middle of [`PLATEAU_SPAN`]) through the pulse, then from the pulse end a rise at
    /// `creep` [Pa/s] for 55 ms (the squeeze film), then the contact's knee at 40 bar/s to
    /// the hold; ends as the sequencer's confirmation does. Returns what the adaptation did
    /// when the fill ended.
    fn film_fill(
        a: &mut FillAdapt,
        p: &Params,
        oil_t: f64,
        kp_true: f64,
        creep: f64,
    ) -> Option<Learned> {
        let pulse = a.pulse(p, 1, oil_t);
        let kp_hat = a.kiss_point(p, 1, oil_t);
        let p0 = plateau_origin(p, kp_true, 1.5 * BAR);
        let t_knee = pulse + 0.055;
        let p_knee = p0 + 1.5 * BAR * pulse + creep * (t_knee - pulse);
        let p_of = |t: f64| {
            if t < 0.003 {
                0.0
            } else if t < pulse {
                p0 + 1.5 * BAR * t
            } else if t < t_knee {
                p0 + 1.5 * BAR * pulse + creep * (t - pulse)
            } else {
                (p_knee + 40.0 * BAR * (t - t_knee)).min(kp_hat + p.dp_fill_hold)
            }
        };
        k2_fill(a, p, oil_t, p_of, (t_knee, p_knee))
    }

    /// The pressure at t = 0 of a synthetic K2 stroke rising at `slope` [Pa/s] whose plateau
    /// reading (its mean over [`PLATEAU_SPAN`]) plus the nominal plateau offset is `kp_true`.
    fn plateau_origin(p: &Params, kp_true: f64, slope: f64) -> f64 {
        // (the plateau starts 6 ms in: the jump at 3 ms, then the rate window's 4 ms)
        let t_mid = 0.006 + 0.5 * (PLATEAU_SPAN - 0.001);
        kp_true - p.fill_adapt.dp_plateau[1] - slope * t_mid
    }

    /// Runs a K2 fill whose chamber reads `p_of(t)`, the pulse as the adaptation has it; the
    /// sequencer confirms the landing `dp_land` over `p_knee` after `t_knee`. Returns what
    /// the adaptation did when the fill ended.
    fn k2_fill(
        a: &mut FillAdapt,
        p: &Params,
        oil_t: f64,
        p_of: impl Fn(f64) -> f64,
        (t_knee, p_knee): (f64, f64),
    ) -> Option<Learned> {
        let pulse = a.pulse(p, 1, oil_t);
        for n in 0..600 {
            let t = n as f64 * p.h;
            let p_c = p_of(t);
            let u = FillTick {
                pulse: t < pulse,
                filling: !(t > t_knee && p_c >= p_knee + p.dp_land),
                failed: false,
                p_meas: p_c,
                w_e: 0.0,
                oil_t,
            };
            let l = a.observe(p, 1, &u);
            if !a.clutch[1].obs.active && n > 10 {
                return l;
            }
        }
        panic!("the fill never ended");
    }

    #[test]
    fn a_knee_after_the_squeeze_film_s_creep_gives_way_to_the_stroke_plateau() {
        // the physical chamber at 110 °C with the return spring's preload +15 % (K2 +0.125
        // bar): 0.37 bar of creep at 7 bar/s from the pulse end, then the contact's knee 55 ms
        // after the pulse, its pressure the kiss point plus the film's squeeze force and its
        // lateness the film's, not the pulse's; the kiss point is read on the stroke plateau
        // and the pulse kept
        let p = Params::default();
        let t = 383.15;
        let kp_true = p.clutch[1].p_kp + 0.125 * BAR;
        let mut a = FillAdapt::default();
        for _ in 0..5 {
            assert_eq!(
                film_fill(&mut a, &p, t, kp_true, 7.0 * BAR),
                Some(Learned::Accepted)
            );
        }
        let err = a.kiss_point(&p, 1, t) - kp_true;
        assert!(
            err.abs() < 0.01 * BAR,
            "kiss point off by {} bar",
            err / BAR
        );
        assert_eq!(a.pulse(&p, 1, t), p.clutch[1].t_pulse);
        // (the knee was seen, 55 ms after the pulse)
        assert!(a.clutch[1].t_knee_last > p.clutch[1].t_pulse + 0.05);
        // the same knee after the stroke's own spring rise (no creep) is a late landing: an
        // under-fill, learned (the pulse lengthens)
        let mut b = FillAdapt::default();
        assert!(film_fill(&mut b, &p, t, p.clutch[1].p_kp, 1.5 * BAR).is_some());
        assert!(b.pulse(&p, 1, t) > p.clutch[1].t_pulse);
    }

    /// A K2 fill whose chamber shows the stroke plateau (the spring's rise at `slope` [Pa/s]
    /// from a plateau that reads `kp_true`) up to `t_knee`, then rises at `rate` [Pa/s]
    /// toward the command; the sequencer confirms the landing `dp_land` over the knee.
    fn plateau_fill(
        a: &mut FillAdapt,
        p: &Params,
        oil_t: f64,
        kp_true: f64,
        (slope, t_knee, rate): (f64, f64, f64),
    ) -> Option<Learned> {
        let pulse = a.pulse(p, 1, oil_t);
        let kp_hat = a.kiss_point(p, 1, oil_t);
        let p0 = plateau_origin(p, kp_true, slope);
        let p_knee = p0 + slope * t_knee;
        let p_of = |t: f64| {
            let cmd = kp_hat + if t < pulse { p.dp_fill } else { p.dp_fill_hold };
            if t < 0.003 {
                0.0
            } else if t < t_knee {
                p0 + slope * t
            } else {
                (p_knee + rate * (t - t_knee)).min(cmd.max(p_knee))
            }
        };
        k2_fill(a, p, oil_t, p_of, (t_knee, p_knee))
    }

    #[test]
    fn the_stroke_plateau_gives_the_kiss_point_of_an_under_fill_and_of_an_in_pulse_landing() {
        // a kiss point 0.125 bar over P̂ (preload +15 %): the hold does not reach the pack, the
        // chamber creeps at 5 bar/s with no knee and the landing comes late: an under-fill
        // (the pulse lengthens) whose plateau still reads the kiss point (on the physical
        // level's first fills the kiss point was not learned at all)
        let p = Params::default();
        let t = 353.15;
        let kp_true = p.clutch[1].p_kp + 0.125 * BAR;
        let mut a = FillAdapt::default();
        let late = a.pulse(&p, 1, t) + 0.15;
        assert_eq!(
            plateau_fill(&mut a, &p, t, kp_true, (1.5 * BAR, late, 5.0 * BAR)),
            Some(Learned::Accepted)
        );
        assert!(a.pulse(&p, 1, t) > p.clutch[1].t_pulse);
        assert!((a.clutch[1].kp_last - kp_true).abs() < 0.01 * BAR);
        assert!(a.kiss_point(&p, 1, t) > p.clutch[1].p_kp + 0.5 * p.fill_adapt.dp_kp_step);
        // a landing inside the pulse (an over-fill): its knee is on the way to the pulse
        // pressure, 0.3 bar over the pack here; the kiss point is the plateau's, the pulse
        // the knee's (shorter)
        let mut b = FillAdapt::default();
        let early = b.pulse(&p, 1, t) - 0.02;
        assert_eq!(
            plateau_fill(&mut b, &p, t, kp_true, (8.0 * BAR, early, 40.0 * BAR)),
            Some(Learned::Accepted)
        );
        assert!(b.clutch[1].t_knee_last < p.clutch[1].t_pulse);
        // (the synthetic plateau's 8 bar/s read over its 9 ms: 0.012 bar over; the knee, 0.3)
        assert!(
            (b.clutch[1].kp_last - kp_true).abs() < 0.02 * BAR,
            "{} vs {} bar, knee at {}",
            b.clutch[1].kp_last / BAR,
            kp_true / BAR,
            b.clutch[1].t_knee_last
        );
        assert!(b.pulse(&p, 1, t) < p.clutch[1].t_pulse);
    }

    #[test]
    fn implausible_fills_are_rejected_and_the_tables_kept() {
        let p = Params::default();
        let t = 353.15;
        let mut a = FillAdapt::default();
        // a knee below the physical bounds (0.2 bar: a sensor offset)
        let (l, _) = fill(&mut a, &p, 1, t, 0.2 * BAR, (8.0e-6, 8.5e-5, 8.5e-5));
        assert_eq!(l, Some(Learned::Rejected));
        assert_eq!(a.kiss_point(&p, 1, t), p.clutch[1].p_kp);
        assert_eq!(a.clutch[1].rejected, 1);
        // a single outlier beyond 3 sigma after a converged history is rejected; the same
        // outlier again is a change of the unit and learned with the bounded step
        let mut b = FillAdapt::default();
        let kp = p.clutch[1].p_kp;
        for _ in 0..5 {
            let _ = fill(&mut b, &p, 1, t, kp, (8.0e-6, 8.5e-5, 8.5e-5));
        }
        let before = b.kiss_point(&p, 1, t);
        let (l, _) = fill(&mut b, &p, 1, t, kp + 0.3 * BAR, (8.0e-6, 8.5e-5, 8.5e-5));
        assert_eq!(l, Some(Learned::Rejected));
        assert_eq!(b.kiss_point(&p, 1, t), before);
        let (l, _) = fill(&mut b, &p, 1, t, kp + 0.3 * BAR, (8.0e-6, 8.5e-5, 8.5e-5));
        assert_eq!(l, Some(Learned::Accepted));
        let step = b.kiss_point(&p, 1, t) - before;
        assert!((step - p.fill_adapt.dp_kp_step).abs() < 1.0, "{step}");
        // five rejections in a row fall back to the nominal calibration
        let mut c = b;
        for _ in 0..5 {
            let _ = fill(&mut c, &p, 1, t, 0.2 * BAR, (8.0e-6, 8.5e-5, 8.5e-5));
        }
        assert_eq!(c.kiss_point(&p, 1, t), p.clutch[1].p_kp);
        assert_eq!(c.clutch[1].resets, 1);
    }

    #[test]
    fn state_round_trips_bit_exactly() {
        use crate::controller::persist::{Cursor, Persist};
        let p = Params::default();
        let mut a = FillAdapt::default();
        for _ in 0..3 {
            let _ = fill(
                &mut a,
                &p,
                0,
                330.0,
                p.clutch[0].p_kp + 0.1 * BAR,
                (8e-6, 8.5e-5, 5e-5),
            );
        }
        let mut buf = Vec::new();
        a.save(&mut buf);
        let mut b = FillAdapt::default();
        b.load(&mut Cursor::new(&buf)).expect("load");
        assert_eq!(a, b);
        let mut buf2 = Vec::new();
        b.save(&mut buf2);
        assert_eq!(
            buf.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
            buf2.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
        );
    }
}

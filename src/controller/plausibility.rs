//! Model-based sensor plausibility and the limp-home reaction (issue 18 item 6, extending
//! estimation-and-control §4.9's range check and E13).
//!
//! The range / non-finite check of [`super::Controller::tick`] catches a sensor outside its
//! declared range; the checks here catch a wrong value inside it, each with a debounce that
//! keeps the detection within 100 ms (the thresholds are several times the largest value the
//! whole test suite's normal driving gives, measured on both hydraulic levels):
//! - **step**: a change in one 1 ms sample that the measured quantity cannot make
//!   ([`STEP_MAX`]: an offset of 10 % of the range, a drop to 0 from a live value);
//! - **noise**: the variance of the second difference (a residual that removes the signal's
//!   own slope), low-passed over [`TAU_NOISE`], above [`NOISE_MAX`]² for [`T_NOISE`];
//! - **frozen**: a value that repeats (within [`FROZEN_EPS`]) for [`T_FROZEN`] while the
//!   quantity is excited: a turning shaft of a moving vehicle for the speeds, a moving
//!   command for the clutch and line pressures, a moving throttle or engine speed for the
//!   manifold pressure (the plant has no sensor noise, so a live signal never repeats);
//! - **ratio**: an input shaft with a gear engaged (fork sensor, forks idle) turns at
//!   R_g · ω_out ([`RATIO_TOL`] for [`T_CONSIST`]);
//! - **lock**: in DRIVE the driving clutch is locked, ω_e = ω_in ([`RATIO_TOL`], [`T_CONSIST`]),
//!   where its capacity at the measured pressure is over twice the engine's torque;
//! - **supply**: a clutch pressure cannot exceed the line pressure feeding its valve
//!   ([`SUPPLY_TOL`] for [`T_CONSIST`]);
//! - **forks**: the fork sensors show two gears engaged on one shaft (the interlocked
//!   selector cannot; TIEUP_DETECT flags it too) for [`T_CONSIST`].
//!
//! Not detectable here (the campaign says so per case): a stuck oil temperature (it moves
//! < 0.1 K/s), a stuck fork position sensor (a fork that does not follow its valves is the
//! fork manager's FORK_TIMEOUT, E13 d: a jammed fork reads the same), a stuck value while the
//! quantity is not excited (a sensor stuck at the right value is harmless until it moves).
//!
//! Reaction, also to a sensor on its range limit (a production TCU's limp home; the range
//! check's reaction was SAFE, the clutches open, at any speed):
//! the SENSOR bit, no new shift, the forks' valves off, the gear that carries the torque held
//! (DRIVE: the gear; the fill, an abort and a kickdown's run-up: the old gear; an upshift's
//! torque and inertia phases, a coast downshift's inertia phase, any hand-over and lock: the
//! new gear) on its clutch at `p_max` open loop (no pressure loop on
//! a sensor that may be the faulty one), the other clutch released; throttle from the pedal,
//! spark at MBT. The engine speed for the rev limit and the stall guard is the median of
//! ω_e, ω_in and R_g ω_out of the held gear (two out of three: one faulty speed sensor does
//! not move it). Below 800 rpm in the held gear (a stop) and at a fault during a launch or an
//! engagement from neutral (no gear carries the torque yet; the launch slip control needs the
//! speeds) the controller goes SAFE (clutches open, at launch speed). I6 keeps watching the
//! clutch pressures (a pressure sensor's offset over 3 bar still ends in SAFE, E13 b); on the
//! held clutch it is masked while its own sensor is the suspect and the speeds show the
//! clutch locked (the pressure is there: the sensor reads wrong), on a frozen sensor always.

use super::calibration::{clutch_current, line_current};
use super::filters::{rate_limit, Debounce};
use super::interlocks;
use super::model::{shaft_of, Gear};
use super::params::{Params, BAR, RPM};
use super::preselection::gears_from_positions;
use super::sequencer::{Kind, Phase};
use super::{Controller, Driver, Sensors};
use crate::persist_fields;

/// Number of sensor inputs checked.
pub const N: usize = 13;
/// Their interface names (interface.md), in the order of [`values`].
pub const NAMES: [&str; N] = [
    "eng_speed",
    "dct_w_in1",
    "dct_w_in2",
    "dct_w_diff",
    "hyd_p_c1",
    "hyd_p_c2",
    "hyd_p_line",
    "eng_p_man",
    "act_x_SF13",
    "act_x_SF24",
    "act_x_SF5N",
    "act_x_SF6R",
    "oil_T",
];
const W_E: usize = 0;
/// ω_in of shaft k is sensor `W_IN + k`, p_c of clutch k `P_C + k`.
const W_IN: usize = 1;
const W_OUT: usize = 3;
const P_C: usize = 4;
const P_LINE: usize = 6;
const P_MAN: usize = 7;
/// The oil temperature's index in [`NAMES`].
pub const OIL_T: usize = 12;

/// The checked sensors as one array (order of [`NAMES`]).
#[must_use]
pub fn values(s: &Sensors) -> [f64; N] {
    [
        s.w_e,
        s.w_in[0],
        s.w_in[1],
        s.w_out,
        s.p_c[0],
        s.p_c[1],
        s.p_line,
        s.p_man,
        s.x_fork[0],
        s.x_fork[1],
        s.x_fork[2],
        s.x_fork[3],
        s.oil_t,
    ]
}

const MM: f64 = 1e-3;
const KPA: f64 = 1e3;

/// Largest plausible change in one 1 ms sample. Normal driving (reference drive, launches,
/// kickdown, both hydraulic levels) gives at most: ω_e 0.8 rad/s, ω_in 8.7 (a dog's plastic
/// impact), ω_out 1.3, p_c 1.4 bar (a fill pulse), p_line 1.5 bar, p_man 1.3 kPa, forks
/// 2.3 mm, oil 0.5 mK. The limits leave 1.4–25× of that, under the 10 % range offsets
/// (160, 300, 300, 60 rad/s, 3.1, 3.1, 5.1 bar, 30 kPa, 4 mm, 30 K).
pub const STEP_MAX: [f64; N] = [
    20.0,
    30.0,
    30.0,
    6.0,
    2.5 * BAR,
    2.5 * BAR,
    3.5 * BAR,
    6.0 * KPA,
    3.2 * MM,
    3.2 * MM,
    3.2 * MM,
    3.2 * MM,
    1.0,
];
/// RMS limit of the second difference x[k] − 2x[k−1] + x[k−2] (white noise of σ gives
/// √6 σ). Normal driving gives at most ω_e 0.16, ω_in 2.7, ω_out 0.37 rad/s, p_c 0.44 bar,
/// p_line 0.58 bar, p_man 31 Pa, forks 0.54 mm, oil 6 µK; 10× the nominal noise (speeds
/// 5 rad/s, pressures 0.5 bar (E4 ×10), p_man 5 kPa, forks 1 mm, oil 1 K) gives 12 rad/s,
/// 1.2 bar, 12 kPa, 2.4 mm, 2.4 K. (The pressures' margin is the thinnest: 1.4–1.8× either
/// way; at 0.9 / 1.1 bar a 10× noise on the line took up to 90 ms.)
pub const NOISE_MAX: [f64; N] = [
    3.0,
    6.0,
    6.0,
    2.0,
    0.8 * BAR,
    0.8 * BAR,
    0.85 * BAR,
    1.0 * KPA,
    1.1 * MM,
    1.1 * MM,
    1.1 * MM,
    1.1 * MM,
    0.05,
];
/// Time constant of the second difference's variance [s] and the time it must stay above
/// its limit [s].
pub const TAU_NOISE: f64 = 0.02;
pub const T_NOISE: f64 = 0.005;
/// Repeat tolerance of the frozen check per sensor (rad/s, Pa, m, K).
pub const FROZEN_EPS: [f64; N] = [
    1e-9, 1e-9, 1e-9, 1e-9, 1e-3, 1e-3, 1e-3, 1e-3, 1e-12, 1e-12, 1e-12, 1e-12, 1e-12,
];
/// A value repeated while excited for this long is stuck [s] (the repeats before the
/// excitation do not count).
pub const T_FROZEN: f64 = 0.03;
/// Excitation of the frozen check: the vehicle moving (observer output speed) [rad/s], a
/// shaft turning [rad/s], a command moved since the value froze [Pa], the throttle [rad] or
/// the engine speed [rad/s] moved.
pub const W_OUT_MOVING: f64 = 3.0;
pub const W_TURNING: f64 = 20.0;
pub const DP_EXCITE: f64 = 1.0 * BAR;
pub const DP_LINE_EXCITE: f64 = 1.5 * BAR;
pub const DALPHA_EXCITE: f64 = 0.05;
pub const DW_EXCITE: f64 = 20.0;
/// Speed consistency tolerance: |residual| > RATIO_TOL.0 + RATIO_TOL.1 |ω_in| [rad/s]
/// (normal driving: 0 with the forks idle; in DRIVE ω_e − ω_in = 0).
pub const RATIO_TOL: (f64, f64) = (4.0, 0.03);
/// The lock check needs the clutch's capacity over LOCK_CAP_FACTOR × |T̂_e| + LOCK_CAP_MARGIN.
pub const LOCK_CAP_FACTOR: f64 = 2.0;
pub const LOCK_CAP_MARGIN: f64 = 50.0;
/// Clutch pressure over the line pressure tolerance [Pa].
pub const SUPPLY_TOL: f64 = 1.5 * BAR;
/// Debounce of the consistency checks [s].
pub const T_CONSIST: f64 = 0.02;
/// The checks arm this many periods after the start (a power-up's sensor settling; a test
/// rig that sets its inputs after the first step, test_controller's launch at rest, jumps
/// them from their start values); the range check covers the time before.
pub const ARM_PERIODS: u32 = 100;
/// Limp: the stall guard's engine speed [rad/s], the rev limit [rad/s].
pub const LIMP_STALL: f64 = 800.0 * RPM;
pub const LIMP_REV_LIMIT: f64 = 6000.0 * RPM;
/// The check that fired first (for the unit tests and the diagnostics).
pub const CHECK_STEP: i32 = 1;
pub const CHECK_NOISE: i32 = 2;
pub const CHECK_FROZEN: i32 = 3;
pub const CHECK_RATIO: i32 = 4;
pub const CHECK_LOCK: i32 = 5;
pub const CHECK_SUPPLY: i32 = 6;
/// A sensor on its declared range limit (the range check of §4.9, with this limp home).
pub const CHECK_RANGE: i32 = 7;
pub const CHECK_FORKS: i32 = 8;

/// Plausibility state (FMU state).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Plausibility {
    /// Samples seen (the checks need two before).
    pub n: u32,
    pub prev: [f64; N],
    pub prev2: [f64; N],
    /// Low-passed squared second difference per sensor, and its debounce.
    pub var: [f64; N],
    pub noise_db: [Debounce; N],
    /// Time a value has repeated [s], and the excitation references at its start.
    pub frozen_t: [f64; N],
    /// The sensor's value has changed since the start (a value constant from the start is
    /// not taken as frozen: the checks arm on a live signal).
    pub live: [bool; N],
    pub ref_cmd: [f64; 3],
    pub ref_alpha: f64,
    pub ref_w_e: f64,
    pub ratio_db: [Debounce; 2],
    pub lock_db: [Debounce; 2],
    pub supply_db: [Debounce; 2],
    pub forks_db: Debounce,
    /// Suspect sensors (bit i: [`NAMES`]`[i]`), the first check that fired, and the limp
    /// state: the gear held (0: none), its shaft.
    pub suspect: u32,
    /// Sensors found frozen (no information left in them).
    pub frozen: u32,
    pub check: i32,
    pub limp: bool,
    pub gear: Gear,
    pub shaft: i32,
}
persist_fields!(Plausibility {
    n,
    prev,
    prev2,
    var,
    noise_db,
    frozen_t,
    live,
    ref_cmd,
    ref_alpha,
    ref_w_e,
    ratio_db,
    lock_db,
    supply_db,
    forks_db,
    suspect,
    frozen,
    check,
    limp,
    gear,
    shaft
});

/// What the checks need of the controller besides the sensors (last period's values).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CheckCtx {
    /// Clutch and line pressure setpoints [Pa], throttle command [rad].
    pub p_cmd: [f64; 2],
    pub p_line_cmd: f64,
    pub throttle: f64,
    /// Output speed observer [rad/s].
    pub w_out_f: f64,
    /// The forks' manager is moving a fork (on shaft `fork_shaft`).
    pub forks_busy: bool,
    pub fork_shaft: i32,
    /// DRIVE for at least 50 ms with the gear on shaft `drive_shaft` (−1: not in DRIVE).
    pub drive_shaft: i32,
    /// Each clutch's capacity of the static model at its measured pressure and slip [N·m],
    /// and the engine torque estimate T̂_e [N·m] (last period).
    pub cap: [f64; 2],
    pub t_e: f64,
}

impl Plausibility {
    fn flag(&mut self, check: i32, sensors: &[usize]) {
        if self.check == 0 {
            self.check = check;
        }
        for &i in sensors {
            self.suspect |= 1 << i;
        }
    }

    /// One 1 ms period of the checks on `s`; true when a sensor is implausible (latched in
    /// `suspect`).
    pub fn check(&mut self, p: &Params, s: &Sensors, c: &CheckCtx) -> bool {
        let h = p.h;
        let x = values(s);
        let (engaged, double) = gears_from_positions(p, &s.x_fork);
        if self.n >= ARM_PERIODS {
            let a = (-h / TAU_NOISE).exp();
            for i in 0..N {
                // step
                if (x[i] - self.prev[i]).abs() > STEP_MAX[i] {
                    self.flag(CHECK_STEP, &[i]);
                }
                // noise: variance of the second difference
                let d2 = x[i] - 2.0 * self.prev[i] + self.prev2[i];
                self.var[i] = a * self.var[i] + (1.0 - a) * d2 * d2;
                if self.noise_db[i].update(self.var[i] > NOISE_MAX[i] * NOISE_MAX[i], h, T_NOISE) {
                    self.flag(CHECK_NOISE, &[i]);
                }
            }
            // frozen, where the quantity is excited
            let moving = c.w_out_f.abs() > W_OUT_MOVING;
            let cmd = [c.p_cmd[0], c.p_cmd[1], c.p_line_cmd];
            for i in 0..N {
                if (x[i] - self.prev[i]).abs() > FROZEN_EPS[i] {
                    // a change: the references of the excitation are the values now
                    self.frozen_t[i] = 0.0;
                    self.live[i] = true;
                    match i {
                        4 | 5 => self.ref_cmd[i - 4] = cmd[i - 4],
                        P_LINE => self.ref_cmd[2] = cmd[2],
                        P_MAN => {
                            self.ref_alpha = c.throttle;
                            self.ref_w_e = s.w_e;
                        }
                        _ => {}
                    }
                    continue;
                }
                if !self.live[i] {
                    continue;
                }
                let excited = match i {
                    W_E | 1 | 2 => moving && x[i].abs() > W_TURNING,
                    W_OUT => moving,
                    4 | 5 => {
                        // (over the kiss point, and on a filled clutch: below it the pressure
                        // is the stroke's, a vented clutch reads 0 through a fill's stroke)
                        let k = i - 4;
                        (cmd[k] - self.ref_cmd[k]).abs() > DP_EXCITE
                            && cmd[k].max(self.ref_cmd[k]) > p.clutch[k].p_kp + DP_EXCITE
                            && x[i] > p.clutch[k].p_kp
                    }
                    P_LINE => {
                        (cmd[2] - self.ref_cmd[2]).abs() > DP_LINE_EXCITE && x[i] > p.p_line_min
                    }
                    P_MAN => {
                        (c.throttle - self.ref_alpha).abs() > DALPHA_EXCITE
                            || (s.w_e - self.ref_w_e).abs() > DW_EXCITE
                    }
                    // forks (a jammed fork reads the same: FORK_TIMEOUT's), oil temperature
                    _ => false,
                };
                // (the time counts while excited: a value that repeated for long, then saw its
                // command move, has T_FROZEN to answer)
                if excited {
                    self.frozen_t[i] += h;
                }
                if self.frozen_t[i] >= T_FROZEN - 1e-9 {
                    self.frozen |= 1 << i;
                    self.flag(CHECK_FROZEN, &[i]);
                }
            }
            // speed consistency through the engaged gears' ratios (forks idle on the shaft),
            // with the vehicle moving and the shaft turning (a speed sensor's minimum speed)
            for (k, &g) in engaged.iter().enumerate() {
                let idle = !c.forks_busy || c.fork_shaft != k as i32;
                let r = p.driveline.ratio(g);
                let turning = s.w_in[k].abs().max((r * s.w_out).abs()) > W_TURNING;
                let bad = g != 0
                    && idle
                    && moving
                    && turning
                    && (s.w_in[k] - r * s.w_out).abs()
                        > RATIO_TOL.0 + RATIO_TOL.1 * s.w_in[k].abs();
                if self.ratio_db[k].update(bad, h, T_CONSIST) {
                    self.flag(CHECK_RATIO, &[W_IN + k, W_OUT, 8, 9, 10, 11]);
                }
            }
            // the driving clutch locked in DRIVE where it must be: its capacity at the measured
            // pressure twice the engine's torque and more (a clutch short of capacity slips for
            // real: E2's μ × 0.8 open loop slips 17 rad/s in DRIVE)
            for k in 0..2 {
                let bad = c.drive_shaft == k as i32
                    && moving
                    && c.cap[k] > LOCK_CAP_FACTOR * c.t_e.abs() + LOCK_CAP_MARGIN
                    && (s.w_e - s.w_in[k]).abs() > RATIO_TOL.0 + RATIO_TOL.1 * s.w_e.abs();
                if self.lock_db[k].update(bad, h, T_CONSIST) {
                    self.flag(CHECK_LOCK, &[W_E, W_IN + k]);
                }
            }
            // a clutch pressure above the line feeding its valve
            for k in 0..2 {
                let bad = s.p_c[k] > s.p_line + SUPPLY_TOL;
                if self.supply_db[k].update(bad, h, T_CONSIST) {
                    self.flag(CHECK_SUPPLY, &[P_C + k, P_LINE]);
                }
            }
            // two gears on one shaft by the fork sensors
            if self.forks_db.update(double, h, T_CONSIST) {
                self.flag(CHECK_FORKS, &[8, 9, 10, 11]);
            }
        }
        self.prev2 = if self.n == 0 { x } else { self.prev };
        self.prev = x;
        self.n = self.n.saturating_add(1);
        self.check != 0
    }

    /// Whether sensor `i` is a suspect.
    #[must_use]
    pub fn suspects(&self, i: usize) -> bool {
        self.suspect & (1 << i) != 0
    }
}

/// Median of three (two out of three voter).
#[must_use]
pub fn median3(a: f64, b: f64, c: f64) -> f64 {
    a.max(b).min(a.min(b).max(c))
}

/// The gear the limp holds when a sensor fault comes in `phase` of a shift `from → to` of
/// `kind` (`gear` the DRIVE gear): the one carrying the torque; 0 when none does yet (a
/// launch, an engagement from neutral, neutral, SAFE).
#[must_use]
pub fn held_gear(phase: Phase, kind: Kind, gear: Gear, from: Gear, to: Gear) -> Gear {
    let up = matches!(kind, Kind::UpOn | Kind::UpOff);
    let g = match phase {
        Phase::Drive => gear,
        Phase::Fill | Phase::Abort => from,
        Phase::Torque | Phase::Lock => to,
        // (a power-on downshift's run-up slips the old gear's clutch: back to it; a coast
        // downshift's on-coming clutch pulls the engine up from under the old gear's speed,
        // at the stall line: on to the new gear)
        Phase::Inertia => {
            if up || kind == Kind::DownOff {
                to
            } else {
                from
            }
        }
        Phase::Launch | Phase::Neutral | Phase::Safe => 0,
    };
    if from == 0 && phase.shifting() || kind == Kind::Launch && phase.shifting() {
        0
    } else {
        g
    }
}

impl Controller {
    /// The plausibility checks of this period and, once one fired, the limp reaction; true
    /// when the limp (or its SAFE) has set this period's outputs.
    pub(super) fn plausibility_tick(
        &mut self,
        p: &Params,
        s: &Sensors,
        d: &Driver,
        theta: &[super::model::FrictionParams; 2],
    ) -> bool {
        if !self.plaus.limp {
            let drive_shaft = if self.seq.phase == Phase::Drive && self.seq.t_phase > 0.05 {
                shaft_of(self.seq.gear).map_or(-1, |k| k as i32)
            } else {
                -1
            };
            let cap = [0, 1].map(|k| p.clutch[k].capacity(&theta[k], s.p_c[k], s.w_e - s.w_in[k]));
            let ctx = CheckCtx {
                cap,
                t_e: self.diag.t_e_est,
                p_cmd: self.p_cmd,
                p_line_cmd: self.diag.p_cmd_line,
                throttle: self.out.throttle,
                w_out_f: self.obs.w,
                forks_busy: self.forks.busy(),
                fork_shaft: self.forks.shaft,
                drive_shaft,
            };
            let implausible = self.plaus.check(p, s, &ctx);
            if s.range_fault {
                // a sensor on its declared range limit (the FMI layer clamped it there)
                self.plaus.flag(CHECK_RANGE, &[]);
            } else if !implausible {
                return false;
            }
            self.enter_limp();
        }
        self.limp_tick(p, s, d);
        true
    }

    fn enter_limp(&mut self) {
        self.fault |= interlocks::SENSOR;
        self.forks.cancel();
        let seq = &self.seq;
        let g = held_gear(seq.phase, seq.kind, seq.gear, seq.from, seq.to);
        self.plaus.limp = true;
        match shaft_of(g) {
            Some(k) if g != 0 => {
                self.plaus.gear = g;
                self.plaus.shaft = k as i32;
                self.seq.gear = g;
                self.seq.phase = Phase::Drive;
                self.seq.t_phase = 0.0;
            }
            _ => {
                self.plaus.gear = 0;
                self.plaus.shaft = -1;
                if self.seq.phase != Phase::Safe {
                    self.seq.to_safe();
                }
            }
        }
    }

    fn limp_tick(&mut self, p: &Params, s: &Sensors, d: &Driver) {
        let h = p.h;
        self.seq.t_phase += h;
        let held = usize::try_from(self.plaus.shaft).ok().filter(|&k| k < 2);
        let Some(k) = held.filter(|_| self.seq.phase != Phase::Safe) else {
            if self.seq.phase != Phase::Safe {
                self.seq.to_safe();
            }
            self.safe_outputs(p);
            if d.selector == 0 && self.seq.t_phase > 0.5 {
                self.seq.t_phase = 0.5;
            }
            return;
        };
        let g = self.plaus.gear;
        let w_vote = median3(s.w_e, s.w_in[k], p.driveline.ratio(g) * s.w_out);
        if w_vote < LIMP_STALL || d.selector == 0 {
            // a stop in the held gear (or N selected): the clutches open
            self.plaus.shaft = -1;
            self.seq.to_safe();
            self.safe_outputs(p);
            return;
        }
        // the held clutch to p_max at the L2 rate, the other released
        let mut p_cmd = [0.0; 2];
        p_cmd[k] = interlocks::limit_clutch(p, self.p_cmd[k], p.p_max, 0.0, false);
        self.p_cmd = p_cmd;
        // I6 on both clutches; masked on the held one while its own sensor is the suspect and
        // the speeds show it locked (the pressure is there), and on a clutch whose sensor is
        // frozen (it tells nothing; an offset sensor still tracks: I6 → SAFE, E13 b)
        for j in 0..2 {
            let locked = (w_vote - s.w_in[j]).abs() < RATIO_TOL.0;
            let frozen = self.plaus.frozen & (1 << (P_C + j)) != 0;
            if self.plaus.suspects(P_C + j) && (j == k && locked || frozen) {
                self.i6[j] = Debounce::default();
                continue;
            }
            if interlocks::pressure_fault(&mut self.i6[j], self.p_cmd[j], s.p_c[j], h) {
                self.fault |= interlocks::PRESSURE;
                self.plaus.shaft = -1;
                self.seq.to_safe();
                self.safe_outputs(p);
                return;
            }
        }
        let pedal = d.pedal.clamp(0.0, 1.0);
        let alpha = if w_vote > LIMP_REV_LIMIT {
            p.alpha_idle
        } else {
            p.alpha_idle + pedal * (p.alpha_wot - p.alpha_idle)
        };
        let throttle = rate_limit(
            self.out.throttle,
            alpha.clamp(0.0, p.alpha_wot),
            600.0 * std::f64::consts::PI / 180.0,
            h,
        );
        self.retard = 0.0;
        let p_line = interlocks::line_setpoint(p, p_cmd[0], p_cmd[1], 0.0);
        self.out.throttle = throttle;
        self.out.spark_adv = p.engine.sigma_mbt(s.p_man, w_vote).clamp(-20.0, 50.0);
        self.out.i_clutch = [0, 1].map(|j| {
            if p_cmd[j] > 0.0 {
                clutch_current(p, p_cmd[j])
            } else {
                0.0
            }
        });
        self.out.i_line = line_current(p, p_line);
        self.out.i_cool = p.i_cool_base;
        self.out.valves = [false; 4];
        self.out.mux = false;
        let v = p.driveline.vehicle_speed(w_vote / p.driveline.ratio(g));
        self.diag.phase = Phase::Drive.code();
        self.diag.gear_cur = g;
        self.diag.gear_tgt = g;
        self.diag.p_cmd = p_cmd;
        self.diag.p_cmd_line = p_line;
        self.diag.fault = self.fault;
        self.diag.v_veh = v;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sensors() -> Sensors {
        // 2nd gear at ≈ 40 km/h: shaft 2 in 2nd, shaft 1 with 3rd preselected
        let w_out = 35.0;
        Sensors {
            w_e: 8.319 * w_out,
            w_in: [5.275 * w_out, 8.319 * w_out],
            w_out,
            p_c: [0.0, 8.0 * BAR],
            p_line: 10.0 * BAR,
            p_man: 0.6e5,
            x_fork: [-8e-3, 8e-3, 0.0, 0.0],
            oil_t: 353.0,
            range_fault: false,
        }
    }

    fn ctx() -> CheckCtx {
        CheckCtx {
            p_cmd: [0.0, 8.0 * BAR],
            p_line_cmd: 10.0 * BAR,
            throttle: 0.3,
            w_out_f: 35.0,
            forks_busy: false,
            fork_shaft: -1,
            drive_shaft: 1,
            cap: [0.0, 500.0],
            t_e: 100.0,
        }
    }

    /// Runs `n` periods of an accelerating vehicle (a = 20 rad/s² at the engine) with `fault`
    /// applied to the sensors from period `k0`; the period of the first detection and its
    /// check.
    fn detect(n: usize, k0: usize, fault: impl Fn(usize, &mut Sensors)) -> Option<(usize, i32)> {
        let p = Params::default();
        let mut pl = Plausibility::default();
        let mut s0 = sensors();
        for k in 0..n {
            let dw = 20.0 * 1e-3 / 8.319;
            s0.w_out += dw;
            s0.w_e = 8.319 * s0.w_out;
            s0.w_in = [5.275 * s0.w_out, 8.319 * s0.w_out];
            s0.p_man += 5.0;
            s0.oil_t += 1e-4;
            s0.p_c[1] = 8.0 * BAR + 1e3 * (k as f64 * 0.01).sin();
            s0.p_line = 10.0 * BAR + 1e3 * (k as f64 * 0.013).sin();
            s0.x_fork[0] = -8e-3 - 1e-6 * (k as f64 * 0.01).sin();
            s0.x_fork[1] = 8e-3 + 1e-6 * (k as f64 * 0.01).sin();
            let mut s = s0;
            if k >= k0 {
                fault(k - k0, &mut s);
            }
            if pl.check(&p, &s, &ctx()) {
                return Some((k, pl.check));
            }
        }
        None
    }

    #[test]
    fn normal_driving_is_plausible() {
        assert_eq!(detect(2000, usize::MAX, |_, _| {}), None);
    }

    #[test]
    fn a_step_of_ten_percent_of_the_range_is_caught_in_its_sample() {
        // +160 rad/s on the engine speed, −3.1 bar on K2, +4 mm on SF24, +30 K oil
        for (i, dx) in [(0, 160.0), (5, -3.1 * BAR), (9, 4e-3), (12, 30.0)] {
            let r = detect(500, 100, move |_, s: &mut Sensors| {
                let mut v = values(s);
                v[i] += dx;
                set(s, &v);
            });
            assert_eq!(r, Some((100, CHECK_STEP)), "{}", NAMES[i]);
        }
    }

    #[test]
    fn the_checks_arm_after_the_start() {
        // a test rig's inputs set after the first step jump from their start values: before
        // ARM_PERIODS no check acts, after it the same jump is a step fault
        // (SF5N by 4 mm: short of an engaged 5th, no speed check sees it)
        let early = detect(500, 1, |_, s: &mut Sensors| s.x_fork[2] += 4e-3);
        assert_eq!(early, None);
        let late = detect(500, ARM_PERIODS as usize + 5, |_, s: &mut Sensors| {
            s.x_fork[2] += 4e-3;
        });
        assert_eq!(late, Some((ARM_PERIODS as usize + 5, CHECK_STEP)));
    }

    #[test]
    fn a_step_below_the_limit_is_not_a_step_fault() {
        // 2 bar on K2 (under the 2.5 bar limit, above the 1.4 bar of a fill): no step fault
        // (the line still covers it: no supply fault either)
        let r = detect(500, 100, |_, s: &mut Sensors| s.p_c[1] += 2.0 * BAR);
        assert_eq!(r, None);
    }

    #[test]
    fn ten_times_the_nominal_noise_is_caught_within_25_ms() {
        // a deterministic ±σ√3 uniform-like sequence (LCG) of σ = 5 rad/s on ω_in1
        let r = detect(500, 100, |k, s: &mut Sensors| s.w_in[0] += 5.0 * lcg(k));
        let (k, check) = r.expect("not detected");
        assert!(k - 100 <= 25, "{k}");
        assert!(check == CHECK_NOISE || check == CHECK_STEP, "{check}");
        // nominal noise (σ = 0.5 rad/s) is not
        assert_eq!(
            detect(2000, 100, |k, s: &mut Sensors| s.w_in[0] += 0.5 * lcg(k)),
            None
        );
        // 10× the pressure noise (0.5 bar) on K2
        let r = detect(500, 100, |k, s: &mut Sensors| {
            s.p_c[1] += 0.5 * BAR * lcg(k)
        });
        assert!(r.is_some_and(|(k, _)| k - 100 <= 40), "{r:?}");
        assert_eq!(
            detect(2000, 100, |k, s: &mut Sensors| s.p_c[1] +=
                0.05 * BAR * lcg(k)),
            None
        );
    }

    #[test]
    fn a_frozen_speed_is_caught_after_30_ms_when_the_shaft_turns() {
        let p = Params::default();
        let mut pl = Plausibility::default();
        let mut s = sensors();
        // values constant from the start are not taken as frozen (not live yet)
        assert!((0..100).all(|_| !pl.check(&p, &s, &ctx())));
        // live, then all of them frozen at period 103: the speeds (turning, moving) go
        let mut fired = None;
        for k in 100..300 {
            if k < 103 {
                s.w_out += 1e-3;
                s.w_e = 8.319 * s.w_out;
                s.w_in = [5.275 * s.w_out, 8.319 * s.w_out];
            }
            if pl.check(&p, &s, &ctx()) && fired.is_none() {
                fired = Some(k);
            }
        }
        assert!(fired.is_some_and(|k| (132..=134).contains(&k)), "{fired:?}");
        assert_eq!(pl.check, CHECK_FROZEN);
        for i in [W_E, 1, 2, W_OUT] {
            assert!(pl.suspects(i), "{}", NAMES[i]);
        }
        // a vehicle at rest (observer below 3 rad/s): a repeating speed is no fault
        let mut pl = Plausibility::default();
        let mut s = sensors();
        s.w_out = 0.0;
        s.w_in = [0.0, 0.0];
        s.w_e = 80.0;
        let c = CheckCtx {
            w_out_f: 0.0,
            drive_shaft: -1,
            ..ctx()
        };
        assert!((0..500).all(|k| {
            s.w_e = if k < 3 { 80.0 + k as f64 } else { 83.0 };
            !pl.check(&p, &s, &c)
        }));
    }

    #[test]
    fn a_frozen_pressure_needs_its_command_to_move() {
        let p = Params::default();
        let mut pl = Plausibility::default();
        let mut s = sensors();
        s.w_e += 1.0; // (the speeds are not the subject: keep them moving below)
        let mut c = ctx();
        let mut fired = None;
        for k in 0..300 {
            s.w_out += 1e-3;
            s.w_e = 8.319 * s.w_out;
            s.w_in = [5.275 * s.w_out, 8.319 * s.w_out];
            s.p_man += 1.0;
            // K2 reads 8 bar, live until period 103; its command falls from 8 bar at
            // 150 bar/s from period 150
            if k >= 150 {
                c.p_cmd[1] = (8.0 * BAR - 150.0 * BAR * 1e-3 * (k - 150) as f64).max(0.0);
            }
            s.p_line = 10.0 * BAR + k as f64;
            s.p_c[1] = 8.0 * BAR + k.min(103) as f64;
            if pl.check(&p, &s, &c) {
                fired = Some(k);
                break;
            }
        }
        // excited once the command left by 1 bar (7 ms after 150), then 30 ms to answer
        assert_eq!(fired, Some(186));
        assert!(pl.suspects(5) && pl.check == CHECK_FROZEN);
    }

    #[test]
    fn a_shaft_off_its_gears_ratio_or_an_unlocked_drive_clutch_is_caught_in_20_ms() {
        // ω_in1 drifts low by 0.2 rad/s per ms (no step fault) to 3 % + 6 rad/s: past the
        // tolerance (4 rad/s + 3 % of ≈ 185 rad/s) after ≈ 47 ms, caught 20 ms later
        let r = detect(500, 100, |k, s: &mut Sensors| {
            s.w_in[0] -= (0.2 * k as f64).min(6.0 + 0.03 * s.w_in[0]);
        });
        let (k, check) = r.expect("not detected");
        assert_eq!(check, CHECK_RATIO);
        assert!((64..=70).contains(&(k - 100)), "{k}");
        // the engine reads 10 rad/s over the locked K2's shaft: lock check (its capacity
        // 500 N.m, five times T̂_e) ...
        let r = detect(500, 100, |k, s: &mut Sensors| {
            s.w_e += (0.5 * k as f64).min(20.0)
        });
        assert_eq!(r.map(|x| x.1), Some(CHECK_LOCK));
        // ... but not where the clutch is short of capacity (it may slip for real)
        let p = Params::default();
        let mut pl = Plausibility::default();
        let c = CheckCtx {
            cap: [0.0, 240.0],
            ..ctx()
        };
        let mut s = sensors();
        for k in 0..500 {
            s.w_out += 1e-3;
            s.w_in = [5.275 * s.w_out, 8.319 * s.w_out];
            s.w_e = 8.319 * s.w_out + (0.5 * k as f64).min(20.0);
            s.p_man += 1.0;
            s.oil_t += 1e-4;
            s.p_c[1] = 8.0 * BAR + (k as f64 * 0.01).sin();
            assert!(!pl.check(&p, &s, &c), "{k}");
        }
        // K2 over the line by 2 bar: supply check after 20 ms
        let r = detect(500, 100, |k, s: &mut Sensors| {
            s.p_c[1] += (0.1 * BAR * k as f64).min(4.0 * BAR);
        });
        assert_eq!(r.map(|x| x.1), Some(CHECK_SUPPLY));
        // SF6R reads 6th engaged (on shaft 2, beside SF24's 2nd), reached at 1 mm per ms
        let r = detect(500, 100, |k, s: &mut Sensors| {
            s.x_fork[3] = (1e-3 * (k + 1) as f64).min(8e-3);
        });
        assert_eq!(r, Some((100 + 6 + 19, CHECK_FORKS)));
    }

    #[test]
    fn the_voter_and_the_held_gear() {
        assert_eq!(median3(1.0, 300.0, 301.0), 300.0);
        assert_eq!(median3(300.0, 0.0, 301.0), 300.0);
        assert_eq!(median3(301.0, 300.0, 1e4), 301.0);
        assert_eq!(held_gear(Phase::Drive, Kind::UpOn, 3, 2, 3), 3);
        assert_eq!(held_gear(Phase::Fill, Kind::UpOn, 2, 2, 3), 2);
        assert_eq!(held_gear(Phase::Torque, Kind::UpOn, 2, 2, 3), 3);
        assert_eq!(held_gear(Phase::Inertia, Kind::UpOn, 2, 2, 3), 3);
        assert_eq!(held_gear(Phase::Inertia, Kind::DownOn, 3, 3, 2), 3);
        assert_eq!(held_gear(Phase::Inertia, Kind::DownOff, 4, 4, 3), 3);
        assert_eq!(held_gear(Phase::Torque, Kind::DownOff, 4, 4, 3), 3);
        assert_eq!(held_gear(Phase::Lock, Kind::Launch, 1, 0, 1), 0);
        assert_eq!(held_gear(Phase::Launch, Kind::UpOn, 1, 0, 1), 0);
    }

    #[test]
    fn the_limp_holds_the_drive_gear_on_its_clutch_and_opens_at_a_stop() {
        // DRIVE in 2nd at ≈ 40 km/h (the sequencer state set directly), the checks armed
        let p = Params::default();
        let mut c = Controller::new();
        let mut s = sensors();
        c.initialize(&p, &s);
        c.seq.phase = Phase::Drive;
        c.seq.gear = 2;
        c.seq.t_phase = 1.0;
        c.p_cmd = [0.0, 8.0 * BAR];
        c.obs.w = s.w_out;
        let d = Driver {
            pedal: 0.3,
            selector: 1,
            ..Driver::default()
        };
        c.plaus.n = ARM_PERIODS;
        c.plaus.prev = values(&s);
        c.plaus.prev2 = values(&s);
        // the engine speed sensor drops to 0
        s.w_e = 0.0;
        c.tick(&p, &s, &d);
        assert_ne!(c.fault & interlocks::SENSOR, 0);
        assert_eq!(c.plaus.check, CHECK_STEP);
        assert!(c.plaus.suspects(W_E));
        // 2nd held on K2 (its current rising toward p_max), K1 released, valves off
        for _ in 0..100 {
            c.tick(&p, &s, &d);
        }
        assert_eq!((c.diag.gear_cur, c.diag.phase), (2, Phase::Drive.code()));
        assert_eq!(c.p_cmd, [0.0, p.p_max]);
        assert_eq!(c.out.i_clutch[0], 0.0);
        assert!(c.out.i_clutch[1] >= clutch_current(&p, p.p_max) - 1e-12);
        assert_eq!((c.out.valves, c.out.mux), ([false; 4], false));
        // the voter ignores the dead engine sensor: no stall guard at 40 km/h ...
        assert_ne!(c.seq.phase, Phase::Safe);
        // ... and opens the clutches when the car slows to 700 rpm in 2nd
        let w_out = 700.0 * RPM / 8.319;
        s.w_out = w_out;
        s.w_in = [5.275 * w_out, 8.319 * w_out];
        c.tick(&p, &s, &d);
        assert_eq!(c.seq.phase, Phase::Safe);
        assert_eq!(c.out.i_clutch, [0.0, 0.0]);
        assert_eq!(c.diag.phase, Phase::Safe.code());
    }

    #[test]
    fn a_fault_during_a_launch_opens_the_clutches() {
        let p = Params::default();
        let mut c = Controller::new();
        let mut s = sensors();
        s.w_out = 2.0;
        c.initialize(&p, &s);
        c.seq.phase = Phase::Launch;
        c.plaus.n = ARM_PERIODS;
        c.plaus.prev = values(&s);
        c.plaus.prev2 = values(&s);
        s.p_c[1] += 3.1 * BAR;
        c.tick(
            &p,
            &s,
            &Driver {
                pedal: 0.3,
                selector: 1,
                ..Driver::default()
            },
        );
        assert_ne!(c.fault & interlocks::SENSOR, 0);
        assert_eq!(c.seq.phase, Phase::Safe);
        assert_eq!(c.out.i_clutch, [0.0, 0.0]);
    }

    #[test]
    fn the_state_round_trips() {
        let p = Params::default();
        let mut pl = Plausibility::default();
        let _ = pl.check(&p, &sensors(), &ctx());
        let _ = pl.check(&p, &sensors(), &ctx());
        let mut out = Vec::new();
        crate::controller::persist::Persist::save(&pl, &mut out);
        let mut back = Plausibility::default();
        let mut cur = crate::controller::persist::Cursor::new(&out);
        crate::controller::persist::Persist::load(&mut back, &mut cur).unwrap();
        assert_eq!(back, pl);
    }

    fn lcg(k: usize) -> f64 {
        // uniform on [−√3, √3] (σ = 1), deterministic
        let mut x: u64 = 0x9E37_79B9_7F4A_7C15 ^ (k as u64).wrapping_mul(6_364_136_223_846_793_005);
        x ^= x >> 33;
        x = x.wrapping_mul(0xff51_afd7_ed55_8ccd);
        x ^= x >> 33;
        ((x >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0) * 3f64.sqrt()
    }

    fn set(s: &mut Sensors, v: &[f64; N]) {
        s.w_e = v[0];
        s.w_in = [v[1], v[2]];
        s.w_out = v[3];
        s.p_c = [v[4], v[5]];
        s.p_line = v[6];
        s.p_man = v[7];
        s.x_fork = [v[8], v[9], v[10], v[11]];
        s.oil_t = v[12];
    }
}

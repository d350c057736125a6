//! Gear preselection on the open shaft and the fork/valve sequencing that executes it
//! (estimation-and-control §4.7, plant-model §4.1 gear table, §6.3 routing table).
//!
//! Forks (index): 0 SF13 (+1st / −3rd), 1 SF24 (+2nd / −4th), 2 SF5N (+5th / − neutral
//! stop), 3 SF6R (+6th / −R). Valves: N92 off (A) routes N88→SF13+, N89→SF13−, N90→SF24+,
//! N91→SF24−; N92 on (B) routes N88→SF5N+, N89→SF5N−, N90→SF6R+, N91→SF6R−. N92 is switched
//! only with N88–N91 all off. A gear counts as engaged when its fork is beyond the engaged
//! band `x_engaged` toward its side; a fork is neutral inside ±`x_neutral`.
//!
//!   p_next = g+1 if (v ≥ v_mid(g) and dv/dt ≥ −0.2 m/s² and pedal ≥ 0.05) or g = 1,
//!            g−1 otherwise (g = 6 ⇒ 5),   v_mid = ½ (v_dn(g→g−1) + v_up(g→g+1))
//! A change of the wanted preselection must persist 300 ms; 200 ms dwell between fork
//! actions on a shaft; a move not confirmed within 500 ms is retried once, then shifts to
//! that gear are inhibited (fault FORK_TIMEOUT).

use super::filters::Debounce;
use super::model::{shaft_of, Gear, REVERSE};
use super::params::{ForkServoParams, Params};
use super::schedule::{v_dn, v_up};
use crate::{persist_enum, persist_fields};

/// Which shafts are open for a fork move: (commanded open, reads open) per clutch. A clutch
/// counts as commanded open at least 0.2 bar below its kiss point at the drum speed `w_e`
/// (the standby is 0.3 bar below it; the 0.1 bar between covers that kiss point's change
/// with the engine speed over a period, ~0.01 bar per rad/s), and as reading open below
/// that kiss point. (With the static P_kp, a command or a reading up to `c_cf ω_e²/A_p`
/// above the kiss point counted as open — 0.6 bar for K1 at 6000 rpm: a pack carrying
/// torque under a moving fork.)
#[must_use]
pub fn shaft_open(p: &Params, w_e: f64, p_cmd: [f64; 2], p_c: [f64; 2]) -> ([bool; 2], [bool; 2]) {
    let kp = super::feedforward::kiss_points_at(p, w_e);
    let bar = super::params::BAR;
    (
        [0, 1].map(|k| p_cmd[k] <= (kp[k] - 0.2 * bar).max(0.0)),
        [0, 1].map(|k| p_c[k] < kp[k]),
    )
}

/// (fork, side) of a gear; side +1 / −1.
#[must_use]
pub fn fork_of(g: Gear) -> Option<(usize, f64)> {
    match g {
        1 => Some((0, 1.0)),
        3 => Some((0, -1.0)),
        2 => Some((1, 1.0)),
        4 => Some((1, -1.0)),
        5 => Some((2, 1.0)),
        6 => Some((3, 1.0)),
        REVERSE => Some((3, -1.0)),
        _ => None,
    }
}

/// Gear selected by fork `f` toward `side`, if any (SF5N − is a neutral stop).
fn gear_of(f: usize, side: f64) -> Gear {
    match (f, side > 0.0) {
        (0, true) => 1,
        (0, false) => 3,
        (1, true) => 2,
        (1, false) => 4,
        (2, true) => 5,
        (3, true) => 6,
        (3, false) => REVERSE,
        _ => 0,
    }
}

/// Forks that can carry a gear of shaft `s` (SF6R serves both: 6th on 2, R on 1).
fn forks_of_shaft(s: usize) -> &'static [usize] {
    if s == 0 {
        &[0, 2, 3]
    } else {
        &[1, 3]
    }
}

/// Engaged gear per shaft from the fork positions, and whether a shaft shows two
/// engaged gears (impossible state).
#[must_use]
pub fn gears_from_positions(p: &Params, x: &[f64; 4]) -> ([Gear; 2], bool) {
    let mut out = [0; 2];
    let mut double = false;
    for (f, &xf) in x.iter().enumerate() {
        let side = if xf >= 0.0 { 1.0 } else { -1.0 };
        if side * xf >= p.x_engaged {
            let g = gear_of(f, side);
            if let Some(s) = shaft_of(g) {
                if out[s] != 0 {
                    double = true;
                } else {
                    out[s] = g;
                }
            }
        }
    }
    (out, double)
}

/// Valve index (0 N88 … 3 N91) and multiplexer state pushing fork `f` toward `side`.
fn valve_for(f: usize, side: f64) -> (usize, bool) {
    let base = if f == 0 || f == 2 { 0 } else { 2 };
    let k = if side > 0.0 { base } else { base + 1 };
    (k, f >= 2)
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ForkStep {
    #[default]
    Idle,
    MuxWait,
    Moving,
    Settling,
    /// Waiting for the shaft's clutch to read drained before the first fork action.
    Release,
}
persist_enum!(ForkStep {
    ForkStep::Idle,
    ForkStep::MuxWait,
    ForkStep::Moving,
    ForkStep::Settling,
    ForkStep::Release
});

/// Fork travel at which an engagement's push ends [m] [R]: 0.1 mm short of the detent's well
/// (the plant's s4 = 8 mm; its dogs lock from s4 − ε_s = 7.8 mm).
const X_HOME: f64 = 7.9e-3;

/// Closed-loop position servo of one fork on its travel sensor, driving the two on/off
/// valves of the fork (push / counter-push on the same multiplexer position):
/// * speed and acceleration estimated from the sampled position (first-order filters);
/// * approach speed profile `v_ref = sign(e)·min(v_max, √(2·a_dec·(|e| − ½w)))` toward the
///   target inside a window of half-width w;
/// * velocity loop with a lead on the acceleration estimate (the actuator force lags) and a
///   feedforward of the nominal detent and Coulomb friction over the available force
///   `A_g·p_line`: duty `u = k_v·(v_ref − v̂ − t_lead·â) + I + u_ff ∈ [−1, 1]`; the integral
///   (anti-windup, dropped whenever the fork runs ahead of its profile) supplies the push of
///   a slow actuator (the flow-limited physical one, ≈ 0.13 m/s) and covers detent/friction
///   mismatch;
/// * counter-push demands count only for a fork faster than its profile by more than
///   `v_brake`: then it is braked by the opposite chamber before it reaches the opposite
///   gear's ring (the reduced actuator's 20 ms force lag and the detent's pull-in drive the
///   fork to ≈ 0.5–1.3 m/s past the detent hill otherwise);
/// * a first-order ΣΔ modulator, unipolar per sign of the demand, turns u into push (+1),
///   off (0) or counter-push (−1) pulses at the 1 ms period;
/// * inside the window the valves are off (the detent holds the fork); the servo resumes if
///   the fork leaves twice the window.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ForkServo {
    pub x_prev: f64,
    pub v: f64,
    pub a: f64,
    pub i: f64,
    pub acc: f64,
    pub out: f64,
    pub hold: bool,
    pub started: bool,
}
persist_fields!(ForkServo {
    x_prev,
    v,
    a,
    i,
    acc,
    out,
    hold,
    started
});

impl ForkServo {
    /// Updates the speed/acceleration estimates from the position `x` [m].
    pub fn observe(&mut self, sp: &ForkServoParams, h: f64, x: f64) {
        if !self.started {
            *self = ForkServo {
                x_prev: x,
                started: true,
                ..ForkServo::default()
            };
            return;
        }
        let al = h / (sp.t_v + h);
        let v_raw = (x - self.x_prev) / h;
        self.x_prev = x;
        let v_new = self.v + al * (v_raw - self.v);
        self.a += al * ((v_new - self.v) / h - self.a);
        self.v = v_new;
    }

    /// Valve demand toward `target` [m] with the window half-width `win` [m]: +1 push in +x,
    /// −1 push in −x, 0 off. `p_line` [Pa] sets the available force.
    pub fn command(
        &mut self,
        sp: &ForkServoParams,
        h: f64,
        x: f64,
        target: f64,
        win: f64,
        p_line: f64,
    ) -> f64 {
        let e = target - x;
        if self.hold && e.abs() > 2.0 * win {
            self.hold = false;
        }
        if !self.hold && e.abs() < win {
            self.hold = true;
        }
        if self.hold {
            self.i = 0.0;
            self.acc = 0.0;
            self.out = 0.0;
            return 0.0;
        }
        let mag = (e.abs() - 0.5 * win).max(0.0);
        let v_ref = (2.0 * sp.a_dec * mag).sqrt().min(sp.v_max).copysign(e);
        let ev = v_ref - (self.v + sp.t_lead * self.a);
        let f_det = if x.abs() <= sp.s_det {
            -sp.f_det * (2.0 * std::f64::consts::PI * x / sp.s_det).sin()
        } else {
            0.0
        };
        let f_avail = (sp.a_g * p_line).max(sp.a_g * 1.0e5);
        let u_ff = (sp.f_coulomb.copysign(v_ref) - f_det) / f_avail;
        // the integral supplies the push a slow actuator needs (the physical one is
        // flow-limited; friction and detent mismatch); it is dropped as soon as the fork
        // runs ahead of its profile, so that it never adds to an overspeed
        let dir = e.signum();
        if dir * ev < 0.0 && dir * self.i > 0.0 {
            self.i = 0.0;
        }
        let u = sp.k_v * ev + self.i + u_ff;
        let windup = (u >= 1.0 && ev > 0.0) || (u <= -1.0 && ev < 0.0);
        if !windup {
            self.i = (self.i + sp.k_i * ev * h).clamp(-sp.i_max, sp.i_max);
        }
        // counter-pushing (braking) only for a fork that runs faster than its profile by
        // more than v_brake: a slow actuator (the flow-limited physical one) is not held
        // back by alternating chambers
        let u = if dir * u < 0.0 && dir * self.v - v_ref.abs() < sp.v_brake {
            0.0
        } else {
            u
        };
        let u = u.clamp(-1.0, 1.0);
        // unipolar per sign of the demand: a small push demand gives push pulses and pauses,
        // never alternating push / counter-push pulses (the residue is dropped when the
        // demand changes sign)
        if u * self.acc < 0.0 {
            self.acc = 0.0;
        }
        self.acc += u - self.out;
        self.out = if u > 0.0 && self.acc >= 0.5 {
            1.0
        } else if u < 0.0 && self.acc <= -0.5 {
            -1.0
        } else {
            0.0
        };
        self.out
    }
}

/// Result flags of one fork-manager tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ForkEvents {
    pub interlock: bool,
    pub timeout: bool,
}

/// Executes one "engage gear g" (or "neutral on shaft s") request through the valves.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ForkManager {
    pub step: ForkStep,
    /// Gear to engage (0 with `neutral_shaft` ≥ 0: clear the shaft).
    pub target: Gear,
    pub shaft: i32,
    pub fork: i32,
    /// Direction of the current move (+1 / −1) and whether it is a neutralisation.
    pub dir: f64,
    pub neutralising: bool,
    pub t_step: f64,
    pub t_move: f64,
    pub retries: u32,
    pub mux: bool,
    pub valves: [bool; 4],
    pub confirm: Debounce,
    /// Shifts into gear k (1…6, index 0 = R) inhibited after a failed preselection.
    pub inhibit: [bool; 7],
    /// Position servo of the neutral moves and the clutch-release confirmation.
    pub servo: ForkServo,
    pub released: Debounce,
    /// Time the running move has been inhibited by the sensor side of I3 [s].
    pub t_pause: f64,
}
persist_fields!(ForkManager {
    step,
    target,
    shaft,
    fork,
    dir,
    neutralising,
    t_step,
    t_move,
    retries,
    mux,
    valves,
    confirm,
    inhibit,
    servo,
    released,
    t_pause
});

fn inhibit_index(g: Gear) -> usize {
    if g == REVERSE {
        0
    } else {
        g.clamp(0, 6) as usize
    }
}

impl ForkManager {
    #[must_use]
    pub fn busy(&self) -> bool {
        self.step != ForkStep::Idle
    }

    #[must_use]
    pub fn inhibited(&self, g: Gear) -> bool {
        self.inhibit.get(inhibit_index(g)).copied().unwrap_or(false)
    }

    /// Starts engaging `g` on its shaft (no-op while busy).
    pub fn request(&mut self, g: Gear) {
        let Some(s) = shaft_of(g) else { return };
        if self.busy() || self.inhibited(g) {
            return;
        }
        self.target = g;
        self.shaft = s as i32;
        self.retries = 0;
        self.start_move_planning();
    }

    fn start_move_planning(&mut self) {
        self.step = ForkStep::Release;
        self.fork = -1;
        self.t_move = 0.0;
        self.t_step = 0.0;
        self.confirm = Debounce::default();
        self.released = Debounce::default();
        self.servo = ForkServo::default();
        self.t_pause = 0.0;
    }

    fn stop(&mut self) {
        self.step = ForkStep::Idle;
        self.valves = [false; 4];
        self.fork = -1;
    }

    /// Aborts the running request (valves off).
    pub fn cancel(&mut self) {
        self.stop();
    }

    /// Decides the next move: (fork, direction, neutralising), or None when done.
    fn plan(&self, p: &Params, x: &[f64; 4]) -> Option<(usize, f64, bool)> {
        let (tf, tside) = fork_of(self.target)?;
        let s = usize::try_from(self.shaft).ok()?;
        // another fork of this shaft holding a gear of this shaft: neutral first
        for &f in forks_of_shaft(s) {
            if f == tf {
                continue;
            }
            let side = if x[f] >= 0.0 { 1.0 } else { -1.0 };
            let g = gear_of(f, side);
            let out_of_neutral = if f == 2 {
                x[f] > p.x_neutral
            } else {
                x[f].abs() > p.x_neutral
            };
            if out_of_neutral && shaft_of(g) == Some(s) {
                return Some((f, -side, true));
            }
        }
        // (pushed home: past x_engaged, where the gear counts as engaged, the detent's pull
        // near its well is under the fork's Coulomb friction; released at 7 mm on 7.5 bar of
        // line the fork crept to the dogs' lock at 7.8 mm in 0.15 s, with the shaft free)
        if tside * x[tf] >= X_HOME.max(p.x_engaged) {
            return None;
        }
        Some((tf, tside, false))
    }

    /// One controller period. Interlock I3 for shaft s: `cmd_open[s]` (the clutch setpoint
    /// of shaft s at most P_kp − 0.3 bar) and `sensor_open[s]` (its pressure sensor below
    /// P_kp); `p_line` [Pa] the measured line pressure.
    pub fn tick(
        &mut self,
        p: &Params,
        x: &[f64; 4],
        cmd_open: [bool; 2],
        sensor_open: [bool; 2],
        p_line: f64,
    ) -> ForkEvents {
        let mut ev = ForkEvents::default();
        if self.step == ForkStep::Idle {
            self.valves = [false; 4];
            return ev;
        }
        let s = usize::try_from(self.shaft).unwrap_or(0).min(1);
        let sp = p.fork_servo;
        if self.step == ForkStep::Release {
            // §4.7: confirm the clutch open (setpoint and sensor) before a fork moves
            self.valves = [false; 4];
            self.t_move += p.h;
            let open = cmd_open[s] && sensor_open[s];
            if self.released.update(open, p.h, sp.t_released) {
                self.step = ForkStep::Moving;
                self.t_move = 0.0;
                self.t_step = 0.0;
                return ev;
            }
            if self.t_move > p.t_fork_timeout {
                self.on_timeout(&mut ev);
            }
            return ev;
        }
        // the push home of a gear already engaged (past x_engaged: its dogs mesh) needs no
        // open clutch: the shift or the launch may fill it meanwhile
        let homing = !self.neutralising
            && fork_of(self.target).is_some_and(|(tf, tside)| tside * x[tf] >= p.x_engaged);
        if !cmd_open[s] && !homing {
            ev.interlock = true;
            self.stop();
            return ev;
        }
        if !sensor_open[s] && !homing {
            // I3 on the sensor: the fork is inhibited (valves off) while the clutch reads
            // P_kp or more; only a reading that persists for t_i3 is a violation (a debounce
            // against momentary readings of a chamber without capacity; it was introduced
            // when the reduced plant's retracting piston read (F_rs + F_seal)/A_p, above
            // P_kp, for the whole drain: both hydraulic levels now read below P_kp there)
            self.valves = [false; 4];
            self.t_pause += p.h;
            self.servo = ForkServo::default();
            if self.t_pause > sp.t_i3 {
                ev.interlock = true;
                self.stop();
            }
            return ev;
        }
        self.t_pause = 0.0;
        self.t_move += p.h;
        self.t_step += p.h;
        if self.t_move > p.t_fork_timeout {
            self.on_timeout(&mut ev);
            return ev;
        }
        if self.step == ForkStep::Settling {
            self.valves = [false; 4];
            let f = usize::try_from(self.fork).unwrap_or(0).min(3);
            let settled = if f == 2 {
                x[f] < p.x_neutral
            } else {
                x[f].abs() < p.x_neutral
            };
            if self.confirm.update(settled, p.h, p.t_confirm) {
                self.step = ForkStep::Moving;
                self.fork = -1;
                self.confirm = Debounce::default();
            }
            return ev;
        }
        let Some((f, dir, neutralising)) = self.plan(p, x) else {
            self.stop();
            return ev;
        };
        let (k, mux) = valve_for(f, dir);
        if mux != self.mux {
            // N92 switches only with N88–N91 off, then the routing needs t_mux
            self.valves = [false; 4];
            self.mux = mux;
            self.step = ForkStep::MuxWait;
            self.t_step = 0.0;
            return ev;
        }
        if self.step == ForkStep::MuxWait {
            self.valves = [false; 4];
            if self.t_step >= p.t_mux - 1e-9 {
                self.step = ForkStep::Moving;
            }
            return ev;
        }
        if self.fork != f as i32 || self.neutralising != neutralising {
            // a new move: its own confirmation time (§4.7: each confirmation 500 ms)
            self.fork = f as i32;
            self.dir = dir;
            self.neutralising = neutralising;
            self.confirm = Debounce::default();
            self.servo = ForkServo::default();
            self.t_move = 0.0;
        }
        self.servo.observe(&sp, p.h, x[f]);
        let mut valves = [false; 4];
        if neutralising && f == 2 {
            // SF5N: push to its neutral stop, then settle there
            if x[f] > -p.x_engaged {
                valves[k] = true;
            } else {
                self.step = ForkStep::Settling;
                self.confirm = Debounce::default();
            }
        } else if neutralising {
            // closed-loop move to the neutral detent; neutral is declared after the fork has
            // stayed inside the neutral band, slow, with the valves off, for t_confirm
            let u = self.servo.command(&sp, p.h, x[f], 0.0, p.x_neutral, p_line);
            let settled = self.servo.hold && self.servo.v.abs() < sp.v_settled;
            if self.confirm.update(settled, p.h, p.t_confirm) {
                self.step = ForkStep::Moving;
                self.fork = -1;
                self.confirm = Debounce::default();
            } else if u != 0.0 {
                valves[valve_for(f, u.signum()).0] = true;
            }
        } else {
            let engaged = dir * x[f] >= p.x_engaged;
            if self.confirm.update(engaged, p.h, p.t_confirm) {
                valves = [false; 4];
            } else {
                valves[k] = true;
            }
        }
        self.valves = valves;
        ev
    }

    /// A confirmation not reached in time: retry the request once, then inhibit the gear.
    fn on_timeout(&mut self, ev: &mut ForkEvents) {
        self.retries += 1;
        if self.retries > 1 {
            if let Some(slot) = self.inhibit.get_mut(inhibit_index(self.target)) {
                *slot = true;
            }
            ev.timeout = true;
            self.stop();
        } else {
            let r = self.retries;
            self.start_move_planning();
            self.retries = r;
            self.valves = [false; 4];
        }
    }
}

/// In gear `g` the schedule's upshift line at this pedal is already passed: the upshift is
/// pending (its request follows after the schedule's debounce and anti-hunting times), so
/// its preselection is not a §4.7 guess and skips the 300 ms persistence.
#[must_use]
pub fn upshift_pending(p: &Params, g: Gear, v: f64, pedal: f64) -> bool {
    (1..=5).contains(&g) && v > v_up(p, g, pedal)
}

/// In gear `g` with the pedal pressed the upshift is pending ([`upshift_pending`]) or, accelerating at `dv`
/// [m/s²], its line at this pedal is less than [`T_UPSHIFT_SOON`] ahead: its preselection is
/// no §4.7 guess and skips the 300 ms persistence (after a full-pedal 6-3 kickdown at
/// 5900 rpm 4th waited 0.3 s for it, and the 3-4 then 0.27 s for 4th). (Not every
/// preselection of the next gear up: right after a part-pedal 1-2 the 3rd's synchronisation
/// fell into the window the 1-2's post-shift torque is measured in.)
#[must_use]
pub fn upshift_soon(p: &Params, g: Gear, v: f64, dv: f64, pedal: f64) -> bool {
    pedal >= 0.05
        && (upshift_pending(p, g, v, pedal)
            || (1..=5).contains(&g) && dv > 0.1 && v_up(p, g, pedal) - v < T_UPSHIFT_SOON * dv)
}

/// The horizon of [`upshift_soon`] [s] [R].
pub const T_UPSHIFT_SOON: f64 = 0.3;

/// Wanted preselection on the open shaft after a completed shift into `g` (§4.7); above the
/// schedule's upshift line at this pedal ([`upshift_pending`]) always the next gear up.
#[must_use]
pub fn next_preselection(p: &Params, g: Gear, v: f64, dv: f64, pedal: f64) -> Gear {
    match g {
        REVERSE => 2,
        0 => 1,
        1 => 2,
        6 => 5,
        // the schedule already calls for the upshift at this pedal: keep (or get) the next
        // gear up, not the §4.7 guess below (a tip-out above the upshift line preselected
        // 1st under the pending 2-3 and delayed it by 0.8 s)
        _ if upshift_pending(p, g, v, pedal) => g + 1,
        _ => {
            let v_mid = 0.5 * (v_dn(p, g, pedal) + v_up(p, g, pedal));
            // (not the gear below where, not decelerating, that gear's own upshift line at
            // this pedal is passed: after a full-pedal 2-3, 2nd at 6200 rpm could only shift
            // up again, and the 3-4 at the pedal's lift found 4th still to preselect)
            let below_useless = dv >= -0.2 && v > v_up(p, g - 1, pedal);
            if (v >= v_mid && dv >= -0.2 && pedal >= 0.05) || below_useless {
                g + 1
            } else {
                g - 1
            }
        }
    }
}

/// The 300 ms persistence and 200 ms dwell of §4.7 for the open shaft.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Preselector {
    pub wanted: Gear,
    pub persist: Debounce,
    pub t_since_action: [f64; 2],
}
persist_fields!(Preselector {
    wanted,
    persist,
    t_since_action
});

impl Preselector {
    /// Returns the gear to request now, if any. `engaged` is the gear on that shaft.
    pub fn update(&mut self, p: &Params, want: Gear, engaged: Gear, urgent: bool) -> Option<Gear> {
        for t in &mut self.t_since_action {
            *t += p.h;
        }
        if want != self.wanted {
            self.wanted = want;
            self.persist = Debounce::default();
        }
        let held = self.persist.update(true, p.h, 0.3);
        let s = shaft_of(want)?;
        if want == engaged {
            return None;
        }
        if (held || urgent) && self.t_since_action[s] >= 0.2 - 1e-9 {
            self.t_since_action[s] = 0.0;
            return Some(want);
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gears_from_fork_positions() {
        let p = Params::default();
        let (g, d) = gears_from_positions(&p, &[8e-3, 8e-3, -8.5e-3, 0.0]);
        assert_eq!((g, d), ([1, 2], false));
        let (g, _) = gears_from_positions(&p, &[-8e-3, 0.0, 0.0, 8e-3]);
        assert_eq!(g, [3, 6]);
        let (g, _) = gears_from_positions(&p, &[0.0, 0.0, 0.0, -8e-3]);
        assert_eq!(g, [REVERSE, 0]);
        let (_, d) = gears_from_positions(&p, &[8e-3, 0.0, 8e-3, 0.0]);
        assert!(d, "1st and 5th together on shaft 1");
    }

    #[test]
    fn a_shaft_is_open_below_the_kiss_point_at_drum_speed() {
        use crate::controller::feedforward::standby_at;
        use crate::controller::params::{BAR, RPM};
        let p = Params::default();
        for rpm in [750.0, 3000.0, 6000.0] {
            let w = rpm * RPM;
            let kp = [0, 1].map(|k| p.clutch[k].at_speed(w).p_kp);
            // the standby command (0.3 bar below the kiss point at speed) and a chamber read
            // just below that kiss point: open
            let sb = standby_at(&p, w);
            let below = [kp[0] - 0.01 * BAR, kp[1] - 0.01 * BAR];
            assert_eq!(
                shaft_open(&p, w, sb, below),
                ([true; 2], [true; 2]),
                "{rpm}"
            );
            // the command one period of engine acceleration (5 rad/s) later: still open
            let sb_later = standby_at(&p, w + 5.0);
            assert_eq!(
                shaft_open(&p, w + 5.0, sb, below).0,
                [true; 2],
                "{sb_later:?}"
            );
            // the pack at its kiss point at speed, or commanded to it: not open
            assert_eq!(shaft_open(&p, w, kp, kp), ([false; 2], [false; 2]), "{rpm}");
        }
        // at 6000 rpm K1's kiss point is 0.6 bar below the static one: the static standby
        // (P_kp − 0.3 bar) and a reading 0.1 bar below P_kp are inside the pack
        let w = 6000.0 * RPM;
        let k1 = p.clutch[0];
        assert!(k1.p_kp - k1.at_speed(w).p_kp > 0.5 * BAR);
        let (cmd, read) = shaft_open(
            &p,
            w,
            [k1.p_kp - 0.3 * BAR, 0.0],
            [k1.p_kp - 0.1 * BAR, 0.0],
        );
        assert_eq!((cmd[0], read[0]), (false, false));
        assert_eq!((cmd[1], read[1]), (true, true));
    }

    #[test]
    fn routing_table_of_plant_model_6_3() {
        assert_eq!(valve_for(0, 1.0), (0, false)); // N88 → 1st
        assert_eq!(valve_for(0, -1.0), (1, false)); // N89 → 3rd
        assert_eq!(valve_for(1, 1.0), (2, false)); // N90 → 2nd
        assert_eq!(valve_for(1, -1.0), (3, false)); // N91 → 4th
        assert_eq!(valve_for(2, 1.0), (0, true)); // N88 → 5th
        assert_eq!(valve_for(2, -1.0), (1, true)); // N89 → SF5N neutral stop
        assert_eq!(valve_for(3, 1.0), (2, true)); // N90 → 6th
        assert_eq!(valve_for(3, -1.0), (3, true)); // N91 → R
    }

    /// A fork that follows its valve force with a first-order lag and ideal detents
    /// (enough to check the sequencing, not the plant's fork dynamics).
    fn simulate(fm: &mut ForkManager, p: &Params, x: &mut [f64; 4], open: bool, n: usize) {
        for _ in 0..n {
            fm.tick(p, x, [open, open], [open, open], 15e5);
            let mux = fm.mux;
            for (f, xf) in x.iter_mut().enumerate() {
                let mut dir = 0.0;
                for side in [1.0, -1.0] {
                    let (k, m) = valve_for(f, side);
                    if fm.valves[k] && m == mux {
                        dir += side;
                    }
                }
                let lim = if f == 2 {
                    (-8.5e-3, 8e-3)
                } else {
                    (-8e-3, 8e-3)
                };
                if dir != 0.0 {
                    *xf = (*xf + dir * 0.1e-3).clamp(lim.0, lim.1);
                } else if xf.abs() < 6e-3 {
                    *xf *= 0.8; // detent pulls to neutral
                }
            }
        }
    }

    #[test]
    fn engages_through_neutral_and_switches_the_multiplexer_with_valves_off() {
        let p = Params::default();
        let mut fm = ForkManager::default();
        // 3rd engaged on shaft 1, request 5th: SF13 to neutral, then N92 on, SF5N to 5th
        let mut x = [-8e-3, 8e-3, -8.5e-3, 0.0];
        fm.request(5);
        let mut saw_mux_switch_with_valves_on = false;
        let mut prev_mux = fm.mux;
        for _ in 0..400 {
            simulate(&mut fm, &p, &mut x, true, 1);
            if fm.mux != prev_mux && fm.valves.iter().any(|v| *v) {
                saw_mux_switch_with_valves_on = true;
            }
            prev_mux = fm.mux;
        }
        assert!(!saw_mux_switch_with_valves_on);
        let (g, d) = gears_from_positions(&p, &x);
        assert_eq!(g[0], 5, "{x:?}");
        assert!(!d);
        assert!(!fm.busy());
    }

    #[test]
    fn closed_shaft_refuses_and_a_blocked_fork_is_inhibited_after_one_retry() {
        let p = Params::default();
        let mut fm = ForkManager::default();
        let x = [0.0; 4];
        fm.request(1);
        // a shaft whose clutch does not read drained: the fork waits (no move, no fault)
        for _ in 0..100 {
            let ev = fm.tick(&p, &x, [false, true], [false, true], 15e5);
            assert!(!ev.interlock && !ev.timeout && fm.valves == [false; 4]);
        }
        // drained: the move starts; the clutch closing under a moving fork trips I3
        for _ in 0..40 {
            fm.tick(&p, &x, [true, true], [true, true], 15e5);
        }
        assert_eq!(fm.step, ForkStep::Moving);
        assert!(fm.valves.iter().any(|v| *v));
        let ev = fm.tick(&p, &x, [false, true], [false, true], 15e5);
        assert!(ev.interlock && !fm.busy());
        // fork that never moves: timeout, retry, inhibit
        fm.request(1);
        let mut timeouts = 0;
        for _ in 0..1200 {
            if fm.tick(&p, &x, [true, true], [true, true], 15e5).timeout {
                timeouts += 1;
            }
        }
        assert_eq!(timeouts, 1);
        assert!(fm.inhibited(1));
        assert!(!fm.busy());
        fm.request(1);
        assert!(!fm.busy(), "inhibited gear is not requested again");
    }

    /// Neutral move of one fork from a gear (x0) with the servo at 1 ms against a fork model
    /// of plant-model §6.3: 0.6 kg, 60 N·s/m, 20 N Coulomb, 60 N detent with 8 mm period,
    /// end stops at ±8.5 mm, a synchronizer ring blocking at 3 mm on the far side. `lag`:
    /// the reduced actuator (450 N per valve behind a 20 ms lag); otherwise a flow-limited
    /// actuator (the fork speed follows the valve at ≤ 0.13 m/s with a 5 ms lag). Returns
    /// (time to the neutral confirmation or None, furthest travel past neutral [m]).
    fn neutral_move(x0: f64, lag: bool) -> (Option<f64>, f64) {
        let p = Params::default();
        let sp = p.fork_servo;
        let (m, b, fc, fd, s4, xs, s1) = (0.6, 60.0, 20.0, 60.0, 8e-3, 8.5e-3, 3e-3);
        let (mut x, mut v, mut f) = (x0, 0.0_f64, 0.0_f64);
        let mut servo = ForkServo::default();
        let mut confirm = Debounce::default();
        let mut u = 0.0;
        let mut past = 0.0_f64;
        let dt = 1e-5;
        for k in 0..600 {
            servo.observe(&sp, p.h, x);
            let cmd = servo.command(&sp, p.h, x, 0.0, p.x_neutral, 15e5);
            let settled = servo.hold && servo.v.abs() < sp.v_settled;
            if confirm.update(settled, p.h, p.t_confirm) {
                return (Some(k as f64 * p.h), past);
            }
            for _ in 0..100 {
                if lag {
                    f += dt * (u * 450.0 - f) / 0.02;
                    let det = if x.abs() <= s4 {
                        -fd * (2.0 * std::f64::consts::PI * x / s4).sin()
                    } else {
                        0.0
                    };
                    let ff = f + det - b * v - fc * (v / 1e-3).tanh();
                    v += dt * ff / m;
                } else {
                    v += dt * (u * 0.13 - v) / 0.005;
                }
                x += v * dt;
                if x.abs() >= xs {
                    x = xs.copysign(x);
                    v = 0.0;
                }
                if -x0.signum() * x >= s1 {
                    x = -s1 * x0.signum();
                    v = 0.0;
                }
                past = past.max(-x0.signum() * x);
            }
            u = cmd;
        }
        (None, past)
    }

    #[test]
    fn servo_neutralises_without_reaching_the_opposite_ring() {
        for x0 in [-8.5e-3, 8.5e-3, -8.0e-3] {
            // reduced actuator: within 150 ms, inside the neutral band (the old push-and-
            // release left this fork on the opposite ring at 3 mm)
            let (t, past) = neutral_move(x0, true);
            assert!(t.is_some_and(|t| t < 0.15), "{x0}: {t:?}");
            assert!(past < 1.0e-3, "{x0}: {past}");
            // flow-limited actuator: within 250 ms
            let (t, past) = neutral_move(x0, false);
            assert!(t.is_some_and(|t| t < 0.25), "{x0}: {t:?}");
            assert!(past < 1.0e-3, "{x0}: {past}");
        }
    }

    #[test]
    fn sensor_reading_of_a_retracting_piston_pauses_the_fork_and_a_persistent_one_trips_i3() {
        let p = Params::default();
        let mut fm = ForkManager::default();
        let x = [0.0; 4];
        fm.request(1);
        for _ in 0..40 {
            fm.tick(&p, &x, [true, true], [true, true], 15e5);
        }
        assert_eq!(fm.step, ForkStep::Moving);
        // 60 ms of a sensor reading at or above P_kp: valves off, no fault, then it resumes
        for _ in 0..60 {
            let ev = fm.tick(&p, &x, [true, true], [false, true], 15e5);
            assert!(!ev.interlock && fm.valves == [false; 4] && fm.busy());
        }
        fm.tick(&p, &x, [true, true], [true, true], 15e5);
        assert!(fm.valves.iter().any(|v| *v));
        // a reading that persists beyond t_i3 is an I3 violation
        let mut tripped = false;
        for _ in 0..150 {
            tripped |= fm.tick(&p, &x, [true, true], [false, true], 15e5).interlock;
        }
        assert!(tripped && !fm.busy());
    }

    #[test]
    fn preselection_rule_and_persistence() {
        let p = Params::default();
        assert_eq!(next_preselection(&p, 1, 0.0, 0.0, 0.0), 2);
        assert_eq!(next_preselection(&p, 6, 30.0, 0.0, 0.3), 5);
        // 2nd at 30 % pedal, 30 km/h accelerating: above v_mid → 3rd
        assert_eq!(next_preselection(&p, 2, 30.0 / 3.6, 1.0, 0.3), 3);
        // decelerating hard → 1st
        assert_eq!(next_preselection(&p, 2, 30.0 / 3.6, -1.0, 0.3), 1);
        // above the 2-3 line at 30 % (32.3 km/h) the next gear up, even decelerating: the
        // upshift is pending (no persistence for its preselection)
        assert_eq!(next_preselection(&p, 2, 40.0 / 3.6, -1.0, 0.3), 3);
        // in 3rd at full pedal just over the 2-3 line: 4th (2nd would only shift up again),
        // where under it, below the mid speed, the guess is 2nd
        let v23 = v_up(&p, 2, 1.0);
        assert_eq!(next_preselection(&p, 3, v23 + 0.5, 1.0, 1.0), 4);
        assert!(v23 - 0.5 < 0.5 * (v_dn(&p, 3, 1.0) + v_up(&p, 3, 1.0)));
        assert_eq!(next_preselection(&p, 3, v23 - 0.5, 1.0, 1.0), 2);
        assert!(
            upshift_pending(&p, 2, 40.0 / 3.6, 0.3) && !upshift_pending(&p, 2, 30.0 / 3.6, 0.3)
        );
        assert!(
            !upshift_pending(&p, 6, 250.0 / 3.6, 0.0),
            "no upshift from 6th"
        );
        // the upshift line less than T_UPSHIFT_SOON ahead at this acceleration: soon
        let v34 = v_up(&p, 3, 1.0);
        let dv = 2.0;
        assert!(upshift_soon(
            &p,
            3,
            v34 - 0.9 * T_UPSHIFT_SOON * dv,
            dv,
            1.0
        ));
        assert!(!upshift_soon(
            &p,
            3,
            v34 - 1.1 * T_UPSHIFT_SOON * dv,
            dv,
            1.0
        ));
        assert!(
            !upshift_soon(&p, 3, v34 - 0.1, 0.0, 1.0),
            "not accelerating"
        );
        assert!(upshift_soon(&p, 3, v34 + 0.1, -1.0, 1.0), "pending");
        assert!(!upshift_soon(&p, 3, v34 + 0.1, -1.0, 0.0), "pedal released");
        assert!(
            !upshift_soon(&p, 6, 250.0 / 3.6, dv, 1.0),
            "no upshift from 6th"
        );
        let mut ps = Preselector {
            t_since_action: [1.0; 2],
            ..Preselector::default()
        };
        let mut got = None;
        let mut n = 0;
        while got.is_none() && n < 1000 {
            got = ps.update(&p, 3, 1, false);
            n += 1;
        }
        assert_eq!(got, Some(3));
        assert!((n as f64 * p.h - 0.3).abs() < 1.5e-3, "{n}");
    }
}

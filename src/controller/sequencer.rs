//! Shift sequencer (estimation-and-control §4.2, §1.2 phase orders, §4.3 laws, §4.10
//! launch): one state machine, 1 ms period, producing the clutch pressure setpoints,
//! the engine torque reduction and the references.
//!
//! Phases (`ctl_phase`): 0 DRIVE, 1 FILL, 2 TORQUE, 3 INERTIA, 4 LOCK, 5 ABORT, 6 SAFE,
//! 7 LAUNCH, 8 NEUTRAL (+10 while a preselection runs, added by the caller).
//! Active shuffle damping [R]: the clutch that slips (launch, inertia phase) adds
//! ΔT = −(c_d/R_g)(ω_w − ω̂_w), ω̂_w the observer's smooth output speed, i.e. a damper of
//! c_d [N·m·s/rad] on the output across the driveline's shuffle mode.
//! Fill: pulse, kiss-point hold until the sensor confirms the kiss point, then `t_squeeze`
//! at P_kp + ΔP_squeeze so that the squeeze film of the wet clutch is in contact when the
//! hand-over starts [R: without it the on-coming torque lags its command by ≈ 50 ms and
//! then catches up steeply, which excites the driveline's shuffle mode].
//! Orders: power-on upshift FILL → TORQUE → INERTIA → LOCK; power-off upshift and power-off
//! downshift FILL → INERTIA (on-coming clutch controls the engine speed) → LOCK; power-on
//! downshift INERTIA (off-going clutch slips, on-coming fills meanwhile) → TORQUE → LOCK.

use super::feedback::{spark_reduction, Pi};
use super::feedforward::{
    coast_hold_pressure, controlling_torque, drum_torque, fill_done, fill_pressure, hold_pressure,
    speed_ref, standby_at, torque_phase, torque_ramp, with_lock_tail, SpeedRef,
};
use super::filters::Debounce;
use super::interlocks::STALL_SPEED;
use super::launch::{self, LaunchMode};
use super::model::{shaft_of, Gear, REVERSE};
use super::params::{Params, BAR, RPM};
use super::schedule::v_up;
use crate::{persist_enum, persist_fields};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Phase {
    Drive,
    Fill,
    Torque,
    Inertia,
    Lock,
    Abort,
    Safe,
    Launch,
    #[default]
    Neutral,
}
persist_enum!(Phase {
    Phase::Drive,
    Phase::Fill,
    Phase::Torque,
    Phase::Inertia,
    Phase::Lock,
    Phase::Abort,
    Phase::Safe,
    Phase::Launch,
    Phase::Neutral
});

impl Phase {
    #[must_use]
    pub fn code(self) -> i32 {
        match self {
            Phase::Drive => 0,
            Phase::Fill => 1,
            Phase::Torque => 2,
            Phase::Inertia => 3,
            Phase::Lock => 4,
            Phase::Abort => 5,
            Phase::Safe => 6,
            Phase::Launch => 7,
            Phase::Neutral => 8,
        }
    }

    #[must_use]
    pub fn shifting(self) -> bool {
        matches!(
            self,
            Phase::Fill | Phase::Torque | Phase::Inertia | Phase::Lock | Phase::Abort
        )
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Kind {
    #[default]
    UpOn,
    UpOff,
    DownOn,
    DownOff,
    /// Lock-up at the end of a launch.
    Launch,
}
persist_enum!(Kind {
    Kind::UpOn,
    Kind::UpOff,
    Kind::DownOn,
    Kind::DownOff,
    Kind::Launch
});

/// Signals of one tick, conditioned by the caller.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Ctx {
    pub w_e: f64,
    pub dw_e: f64,
    pub w_sh: [f64; 2],
    pub dw_sh: [f64; 2],
    pub w_out: f64,
    /// Observed output speed and acceleration (references; free of the driveline shuffle
    /// mode, see `filters::OutputObserver`).
    pub w_out_f: f64,
    pub dw_out: f64,
    pub p_meas: [f64; 2],
    /// T̂_e with the commanded retard, and at MBT (driver demand).
    pub t_e: f64,
    pub t_drv: f64,
    /// T̂_e at MBT without a running throttle intervention ([`SeqOut::t_th_cut`]): the
    /// driver's torque at the manifold pressure held from before it; `t_drv` otherwise.
    pub t_drv_free: f64,
    /// Largest torque the spark can remove now [N·m], and at the driver's manifold pressure
    /// (`t_red_max` but under a throttle intervention, which lowers it with T_ig).
    pub t_red_max: f64,
    pub t_red_max_free: f64,
    pub pedal: f64,
    pub brake: f64,
    pub selector: i32,
    /// Gears engaged per shaft (from the fork positions).
    pub engaged: [Gear; 2],
    /// Coasting (no driver torque) while a preselection synchronises: the locked clutch
    /// holds the coast torque ([`coast_hold_pressure`]), not the engine's full torque.
    pub coast_hold: bool,
}

/// What the sequencer commands this tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SeqOut {
    pub p_set: [f64; 2],
    /// Clutch with a running fill pulse (no L2 limit on its rise).
    pub fill_pulse: [bool; 2],
    /// Clutch stroking to its kiss point (fill pulse or kiss hold; exempt from I1).
    pub filling: [bool; 2],
    pub t_red: f64,
    /// Throttle addition of the rev-match / blip loop [rad].
    pub d_alpha: f64,
    /// Power-on upshift's torque intervention by the throttle: the engine's MBT torque is to
    /// be this much under the driver's [N·m] (0: none; the caller closes the throttle to the
    /// angle that holds the manifold there, [`super::engine_model::EngineModel::throttle_for`]).
    pub t_th_cut: f64,
    /// The torque phase of a power-on upshift whose inertia phase will need the throttle:
    /// the plate closes to where it starts to throttle the engine (no torque lost yet).
    pub th_prepare: bool,
    pub slip_ref: f64,
    pub w_e_ref: f64,
    pub t_ax_ref: f64,
    pub t_ff: [f64; 2],
    pub p_ff: [f64; 2],
    pub p_fb: [f64; 2],
    /// The clutch that must carry torque now (I1 keeps the other one open), if any.
    pub scheduled: Option<usize>,
    pub slipping: bool,
    pub timeout: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Sequencer {
    pub phase: Phase,
    pub kind: Kind,
    pub gear: Gear,
    pub from: Gear,
    pub to: Gear,
    pub t_phase: f64,
    pub t_shift: f64,
    pub t_fill: f64,
    /// Time since the kiss point was detected (< 0 before).
    pub t_kiss: f64,
    pub filling: bool,
    pub filled: bool,
    /// The on-coming clutch was at its standby pressure when the shift started (piston at
    /// the kiss point's doorstep): its fill needs no pulse.
    pub prefilled: bool,
    pub tau: f64,
    pub hold_off: f64,
    pub holding_off: bool,
    /// Tie-up detected in this torque phase: the off-going clutch is released.
    pub tied: bool,
    pub delta0: f64,
    pub slip_rate0: f64,
    /// On-coming torque at the end of the torque phase (T_in then).
    pub t_on_end: f64,
    /// On-coming torque at the torque-phase start (the squeezed film and the shear torque at
    /// the kiss point, from the measured pressure): the ramp starts there, not at 0.
    pub t_on0: f64,
    /// Share of the engine's inertia torque the spark takes in a power-on upshift's inertia
    /// phase (axle-torque law): 1 if the retard authority covers the profile's peak, else
    /// the ratio, the clutch takes the rest in feedforward.
    pub spark_share: f64,
    /// The throttle's authority in this power-on upshift's inertia phase [N·m] (0 where the
    /// spark alone covers the profile at `Params::t_ip`).
    pub t_th_auth: f64,
    /// The throttle takes a large part of the inertia torque in this inertia phase: the
    /// slip loop's integrator holds (the engine's speed error there is the manifold's lag).
    pub th_major: bool,
    /// planned inertia-phase duration of the current shift [s]: `Params::t_ip`, stretched on
    /// a power-on upshift up to `Params::t_ip_stretch`
    pub t_ip: f64,
    pub delta_end: f64,
    pub c_off0: f64,
    pub p_lock0: f64,
    pub t_red0: f64,
    pub t_red: f64,
    pub launch_mode: LaunchMode,
    pub t_launch: f64,
    pub w_e0: f64,
    pub slip0: f64,
    pub creep0: f64,
    pub creep_t: f64,
    pub lock_db: Debounce,
    /// the on-coming clutch has stuck (|Δω| < `STUCK_SLIP`) in the lock-up tail
    pub stick_db: Debounce,
    pub shift_id: i32,
    pub abort_on: bool,
    pub pi_slip: Pi,
    pub pi_th: Pi,
    pub p_prev: [f64; 2],
    /// Launch clutch torque command of the previous tick (rate limit, model acceleration).
    pub t_launch_prev: f64,
    /// Rise rate of the launch clutch torque command in the previous tick [N·m/s] (the rate
    /// limit's own rise: [`launch::LAUNCH_DDT`]).
    pub launch_rate: f64,
    /// The launch clutch's measured pressure in the previous tick [Pa], and the time its
    /// torque's rise has paused for the chamber to catch up in this launch [s].
    pub launch_p_meas: f64,
    pub launch_pause: f64,
    /// Torque-phase duration of the current shift [s] ([`torque_phase_duration`]).
    pub t_tp: f64,
    /// Drum torque T̂_e − J_e dω̂_e/dt when a power-off downshift's on-coming clutch landed
    /// [N·m]: its touch (the torque onset) is a fall of the drum torque from there.
    pub t_in_touch: f64,
    /// Soft release of the clutch that drove before a fall-back to launch control: its shaft
    /// + 1 (0 none), the time since [s] and the capacity it started from [N·m].
    pub release_shaft: i32,
    pub release_t: f64,
    pub release_cap0: f64,
    /// The launch clutch has landed on its pack since the last kiss-point hold.
    pub launch_landed: bool,
    /// A power-on downshift's engine has passed the new gear's speed: its on-coming clutch
    /// squeezes (latched for the shift).
    pub dn_squeeze: bool,
    /// A tip-out during the fill turned this power-on upshift into a coast upshift.
    pub tipped_out: bool,
    /// Throttle addition when the lock-up ramp started [rad] (a coast upshift's engine-torque
    /// intervention, ramped out over the lock-up ramp).
    pub d_alpha0: f64,
}
persist_fields!(Sequencer {
    phase,
    kind,
    gear,
    from,
    to,
    t_phase,
    t_shift,
    t_fill,
    t_kiss,
    filling,
    filled,
    prefilled,
    tau,
    hold_off,
    holding_off,
    tied,
    t_on0,
    spark_share,
    t_th_auth,
    th_major,
    t_ip,
    delta0,
    delta_end,
    c_off0,
    p_lock0,
    t_red0,
    t_red,
    launch_mode,
    t_launch,
    w_e0,
    slip0,
    creep0,
    creep_t,
    lock_db,
    stick_db,
    shift_id,
    abort_on,
    pi_slip,
    pi_th,
    p_prev,
    slip_rate0,
    t_on_end,
    t_launch_prev,
    launch_rate,
    launch_p_meas,
    launch_pause,
    t_tp,
    t_in_touch,
    release_shaft,
    release_t,
    release_cap0,
    launch_landed,
    dn_squeeze,
    tipped_out,
    d_alpha0
});

/// Slip below which the on-coming clutch counts as stuck in the lock-up tail [rad/s] [R]
/// (the lock-up ramp may start at once: there is no slip left for it to close).
const STUCK_SLIP: f64 = 0.2;

/// Slip [rad/s] within which an upshift approaches its lock on the clutch's own slip: the
/// speed reference moves onto the measured on-coming shaft ([`SpeedRef::on_shaft`]) and a
/// power-on upshift's spark takes its share of the approach (`Params::k_lock_spark`).
pub const LOCK_APPROACH_SLIP: f64 = 5.0;

/// How long after its lock-up tail an upshift's slip may stay within
/// [`LOCK_APPROACH_SLIP`] of the lock before the lock-up ramp closes it [s].
const LOCK_HANG: f64 = 0.05;
/// A launch's fill starts once the engine runs this far above the stall interlock's speed
/// (I5, 650 rpm) [rad/s] [R].
const LAUNCH_FILL_MARGIN: f64 = 50.0 * RPM;

/// Touch of a power-off downshift's on-coming clutch [R]: after the landing its pressure rises
/// from P_kp + dp_squeeze_off at this rate [Pa/s] until the drum torque has fallen by
/// [`T_TOUCH`] [N·m] (the clutch pulls the engine), at most to P_kp + [`DP_TOUCH_MAX`] [Pa].
const R_TOUCH: f64 = 2.0 * BAR;
const T_TOUCH: f64 = 6.0;
const DP_TOUCH_MAX: f64 = 1.0 * BAR;

/// A power-on downshift's on-coming clutch waits for the engine at its kiss point, at most
/// this much over the kiss point at drum speed [Pa] [R] (under it the return spring retracted
/// the reduced plant's piston).
const TOUCH_OVER_AT_SPEED: f64 = 0.3 * BAR;

/// A power-on downshift's on-coming clutch squeezes its film once its slip is above this
/// [rad/s] (the engine past the new gear's speed) [R].
const DN_SQUEEZE_SLIP: f64 = 0.5;

/// Share of the largest engine torque a power-on downshift's inertia-phase plan may spend on
/// the engine's acceleration [-] [R].
const DN_ENGINE_SHARE: f64 = 0.85;

/// T_off,min of a power-on downshift's run-up: the off-going clutch's least torque as a share
/// of the driver's torque (§4.3 "T_off,min", default 20 %) [-] [R].
const DN_OFF_MIN: f64 = 0.15;

/// Share of a coast upshift's peak engine deceleration that the inertia-phase plan asks of the
/// engine's own drag [-] [R] (the on-coming clutch adds the rest, and the throttle brings the
/// engine's deceleration back to the lock-up tail's approach rate).
const UP_OFF_DRAG_SHARE: f64 = 0.85;

/// Longest planned inertia phase of a coast upshift [s] [R] (below `t_ip_max`, 1.5 s, the
/// phase's timeout, with room for the lock-up tail).
const UP_OFF_T_IP_MAX: f64 = 0.8;

/// A coast upshift's engine-torque intervention [R]: speed-loop gain [1/s], the torque left
/// to the clutch [N·m], the throttle's integral gain on the torque shortfall [rad/(N·m·s)]
/// (k K_α τ ≈ 0.5 for a damping of 0.7 with the throttle's torque gain K_α ≈ 300 N.m/rad
/// near the closed plate at 3500 rpm and the manifold's lag τ ≈ 60 ms; at 0.08 the loop
/// rang, +50 N.m at a 4-5's lock), the preview of the torque demand [s] and the largest
/// throttle addition [rad].
const UP_OFF_KW: f64 = 5.0;
const UP_OFF_T_CLUTCH: f64 = 3.0;
const UP_OFF_KT: f64 = 0.03;
const UP_OFF_LEAD: f64 = 0.08;
const UP_OFF_ALPHA_MAX: f64 = 0.5;

/// Power-on upshift's throttle intervention [R]: its authority as a share of the driver's
/// torque, the preview of the inertia torque it takes (the plate's 600 °/s and 30 ms, the
/// manifold's filling, ~35 ms at 6000 rpm) [s], and the share of the spark's authority left
/// to the spark (which closes the speed loop).
const UP_ON_TH_SHARE: f64 = 0.7;
const UP_ON_TH_LEAD: f64 = 0.08;
const UP_ON_TH_REOPEN: f64 = 0.11;
/// ... and for a major cut ([`TH_MAJOR`]) [s] (the full-pedal 3-4: 90 ms gave O 0.10 and a
/// lock-up slip rate of 106 rad/s² on the reduced level, 100 ms O 0.14 and 7 / 19 rad/s²,
/// 110 ms O 0.18).
const UP_ON_TH_REOPEN_MAJOR: f64 = 0.10;
const UP_ON_SPARK_KEEP: f64 = 0.7;
/// The spark's shortfall, as a share of the peak inertia torque, over which the throttle's
/// part is large (`Sequencer::th_major`) [R] (the full-pedal 3-4 at 5800 rpm: 0.51; the
/// part-pedal 1-2: 0.23, whose slip loop needs its integrator on the physical level).
const TH_MAJOR: f64 = 0.35;

/// A coast shift's fill hold lies this much over the landing confirmation [Pa] [R]; its
/// fill may take COAST_FILL_EXTRA [s] longer than `t_fill_max` (no shift time is at stake).
/// (0.35 bar until the physical level learned its kiss points from the stroke plateau: K2's
/// at 0.99 bar instead of the nominal 0.95, the physical coast 5-4's landing overshot to 1.58
/// bar and its film took −32 N·m for 20 ms, 11.9 m/s³; 9.9 at 0.25, 8.7 at 0.2.)
const COAST_HOLD_DP: f64 = 0.2 * BAR;
const COAST_FILL_EXTRA: f64 = 0.2;

/// The engaged shaft `s` of `gear` would pull the engine below idle: at idle speed with the
/// pedal released (5 rad/s over it in 1st and reverse, where launch control takes over), or
/// 10 % under it whatever the pedal.
fn below_idle(p: &Params, c: &Ctx, gear: Gear, s: usize) -> bool {
    let margin = if gear == 1 || gear == REVERSE {
        5.0
    } else {
        0.0
    };
    c.w_sh[s] < p.w_idle + margin && c.pedal < 0.05 || c.w_sh[s] < p.w_idle * 0.9
}

/// A coast downshift into `gear` is worth its clutch-to-clutch hand-over only when the new
/// gear then drives for a while: with the pedal released and the car decelerating, its shaft
/// (R ω_out, falling at R ω̇_out) must stay above idle, where the drive falls back to launch
/// control, for at least [`T_NEW_GEAR_MIN`] after the command. Braking towards a stop in 3rd
/// at 20 km/h (2.6 m/s²), the 3-2 locked 0.6 s after its command and the fall-back opened
/// K2 again 0.25 s later: a shift for nothing, whose on-coming clutch pulled the idling engine
/// up by 150 rpm (a jerk of 31 m/s³ on the physical hydraulics). Without it the car stays in
/// 3rd until that shaft reaches idle and the launch control takes over, as a DCT's TCU opens
/// the clutch when braking to a stop.
#[must_use]
pub fn coast_downshift_worthwhile(p: &Params, c: &Ctx, gear: Gear) -> bool {
    let r = p.driveline.ratio(gear).abs();
    let w_new = r * c.w_out;
    let fall = -r * c.dw_out;
    c.pedal >= 0.05 || fall <= 0.0 || w_new - p.w_idle > fall * T_NEW_GEAR_MIN
}

/// Least time a coast downshift's new gear stays above idle after the command [s] [R]: the
/// hand-over takes 0.5-0.65 s, then the gear drives for 0.6 s at least (the 3-2 above had
/// 1.02 s by this rule at its command; it decelerates faster under the pulled-up engine).
const T_NEW_GEAR_MIN: f64 = 1.2;

/// Duration of the soft release of the driving clutch at a fall-back to launch control [s].
const T_SOFT_RELEASE: f64 = 0.15;

/// The squeeze is complete when the on-coming clutch's sensor reads this share of its
/// squeeze pressure above the kiss point [-] [R] (a chamber still squeezing the film reads
/// 0.15-0.2 bar over the kiss point at a squeeze command 0.4 bar over it; a regulated one may
/// sit 0.1 bar below its command with the pressure loop's correction of another level).
const SQUEEZE_SHARE: f64 = 0.6;

fn other(s: usize) -> usize {
    1 - s.min(1)
}

impl Sequencer {
    /// A power-on upshift between two gears (not an engagement from neutral): the shift
    /// with the lock-up tail, the stretchable inertia phase and the axle-torque law.
    fn power_on_upshift(&self) -> bool {
        self.kind == Kind::UpOn && self.from != 0
    }

    /// A coast (power-off) upshift between two gears (not an engagement from neutral).
    fn coast_upshift(&self) -> bool {
        self.kind == Kind::UpOff && self.from != 0
    }

    /// A gear-to-gear upshift, power-on or coast: its inertia phase ends in the lock-up tail.
    fn upshift(&self) -> bool {
        self.power_on_upshift() || self.coast_upshift()
    }

    /// The inertia phase's speed profile (`Params::ip_ramp`): a power-on downshift runs the
    /// spec's quintic, whose continuous jerk lets the off-going clutch take the engine's
    /// torque smoothly as the run-up ends (with the plateau profile it rose 175 N.m in 50 ms
    /// at the end of a 6-3 kickdown, 40 m/s3 on the axle through 6th).
    /// Peak over mean of the inertia phase's profile |dΔ*/dt| [-].
    fn k_peak(&self, p: &Params) -> f64 {
        let ramp = self.ip_ramp(p);
        if ramp > 0.0 && ramp < 0.5 {
            1.0 / (1.0 - ramp)
        } else {
            1.875
        }
    }

    /// The share of the spark's retard authority an inertia phase's plan counts on: 90 % of
    /// it now (the clutch takes the rest, in proportion to the profile) [N·m].
    fn spark_authority(c: &Ctx) -> f64 {
        0.9 * c.t_red_max.max(0.0)
    }

    /// The throttle's authority in a power-on upshift's inertia phase that runs the slip
    /// `dd` [rad/s] off [N·m]: none where 90 % of the spark's retard authority covers the
    /// profile's peak inertia torque at `Params::t_ip` (the spark alone is faster and
    /// exact), else [`UP_ON_TH_SHARE`] of the driver's torque (a full-pedal 3-4 at 5800 rpm:
    /// 190 rad/s on J_e 0.195 kg.m² in 0.36 s asks 130 N.m at the peak, the spark has 77:
    /// the clutch took the rest, an overshoot O of 0.4, or the phase 0.55 s).
    fn throttle_authority(&self, p: &Params, c: &Ctx, dd: f64) -> f64 {
        // (closed loop only: the spark's speed loop closes what the plate and the manifold
        // lag; in the open-loop experiments (E2, `fb_enable` off) the nominal 1-2's jerk
        // doubled with it)
        if !(self.power_on_upshift() && p.ip_axle_law && p.fb_enable) {
            return 0.0;
        }
        let r_b = p.driveline.ratio(self.to);
        let peak =
            p.driveline.j_e * (dd.abs() * self.k_peak(p) / p.t_ip.max(1e-3) - r_b * c.dw_out);
        if peak <= Self::spark_authority(c) {
            0.0
        } else {
            UP_ON_TH_SHARE * c.t_drv_free.max(0.0)
        }
    }

    fn ip_ramp(&self, p: &Params) -> f64 {
        if self.kind == Kind::DownOn {
            0.0
        } else {
            p.ip_ramp
        }
    }

    /// The inertia phase's engine-speed reference at phase time `t` (an upshift's ends in
    /// the lock-up tail).
    fn speed_reference(&self, p: &Params, t: f64, r_b: f64, c: &Ctx) -> SpeedRef {
        let r = speed_ref(
            (self.delta0, self.slip_rate0),
            self.delta_end,
            (t.min(self.t_ip), self.t_ip, self.ip_ramp(p)),
            r_b,
            c.w_out_f,
            c.dw_out,
        );
        if self.upshift() {
            with_lock_tail(r, t, self.t_ip, (p.lock_rate, p.t_lock_tail))
        } else {
            r
        }
    }

    fn enter(&mut self, phase: Phase) {
        if phase != Phase::Launch {
            self.release_shaft = 0;
        } else if self.phase != Phase::Launch {
            self.launch_landed = false;
        }
        self.phase = phase;
        self.t_phase = 0.0;
        self.lock_db = Debounce::default();
        self.stick_db = Debounce::default();
    }

    /// Enters SAFE (both clutches open) until the selector goes to N.
    pub fn to_safe(&mut self) {
        self.enter(Phase::Safe);
        self.filling = false;
        self.t_red = 0.0;
    }

    /// Starts a shift `from → to` (the target must be engaged on the other shaft).
    pub fn start_shift(&mut self, p: &Params, c: &Ctx, to: Gear) {
        let from = self.gear;
        let up = p.driveline.ratio(to).abs() < p.driveline.ratio(from).abs();
        let power_on = c.t_e > p.t_pwr_on;
        self.kind = match (up, power_on) {
            (true, true) => Kind::UpOn,
            (true, false) => Kind::UpOff,
            (false, true) => Kind::DownOn,
            (false, false) => Kind::DownOff,
        };
        self.from = from;
        self.to = to;
        self.shift_id += 1;
        self.t_shift = 0.0;
        self.t_fill = 0.0;
        self.t_kiss = -1.0;
        self.filling = true;
        self.filled = false;
        let on = shaft_of(to).unwrap_or(1);
        self.prefilled = c.p_meas[on] >= standby_at(p, c.w_e)[on] - 0.1 * BAR;
        self.tau = 0.0;
        self.holding_off = false;
        self.tied = false;
        self.dn_squeeze = false;
        self.tipped_out = false;
        self.pi_slip.reset();
        self.pi_th.reset();
        if self.coast_upshift() {
            // the release of the engine's drag runs with the fill ([`coast_release_duration`])
            self.c_off0 = drum_torque(c.t_e, p.driveline.j_e, c.dw_e).abs();
            self.t_tp = coast_release_duration(p, from, self.c_off0);
        }
        if self.kind == Kind::DownOn {
            self.begin_inertia(p, c);
        } else {
            self.enter(Phase::Fill);
        }
    }

    /// Engages gear `g` from neutral while moving: FILL → INERTIA (the clutch brings the
    /// engine to the gear's speed, up or down) → LOCK, with the other clutch open.
    pub fn start_engagement(&mut self, p: &Params, c: &Ctx, g: Gear) {
        self.gear = 0;
        self.start_shift(p, c, g);
        self.kind = if c.w_e > p.driveline.ratio(g) * c.w_out {
            Kind::UpOff
        } else {
            Kind::DownOff
        };
        self.enter(Phase::Fill);
    }

    fn begin_inertia(&mut self, p: &Params, c: &Ctx) {
        let r_b = p.driveline.ratio(self.to);
        self.delta0 = c.w_e - r_b * c.w_out_f;
        self.t_on_end = drum_torque(c.t_e, p.driveline.j_e, c.dw_e).max(0.0);
        // the old gear is still locked: the slip to the new gear grows at (R_a − R_b) ω̇_w;
        // after a coast upshift's release the engine already runs down on its drag, and a
        // coast downshift's (its off-going clutch open since the fill) is already pulled up
        // by the touched on-coming clutch
        self.slip_rate0 = if self.coast_upshift() || self.kind == Kind::DownOff && self.from != 0 {
            c.dw_e - r_b * c.dw_out
        } else {
            (p.driveline.ratio(self.from) - r_b) * c.dw_out
        };
        self.delta_end = if self.kind == Kind::DownOn {
            p.dw_m
        } else if self.upshift() {
            // the lock-up tail starts at Δ_c = v_c t_tail
            p.lock_rate * p.t_lock_tail
        } else {
            0.0
        };
        // spark share of the inertia torque: the peak of J_e |dω_e*/dt| over the profile
        // against 90 % of the retard authority now (the clutch takes the rest, in proportion
        // to the profile: smooth, and the slip loop's integrator does not wind up against
        // a saturated spark)
        let k_peak = self.k_peak(p);
        // planned duration (§4.3: the phase may stretch where the inertia torque exceeds the
        // spark authority): the duration at which 90 % of the retard authority (and the
        // throttle's, where the spark's falls short) covers the peak
        // J_e (Δ k_peak / t − R_b dω_w/dt), within [t_ip, t_ip_stretch]
        self.t_th_auth = self.throttle_authority(p, c, self.delta0 - self.delta_end);
        let authority = Self::spark_authority(c) + self.t_th_auth;
        let cover = authority / p.driveline.j_e + r_b * c.dw_out;
        let t_cover = if cover > 1e-9 {
            (self.delta0 - self.delta_end).abs() * k_peak / cover
        } else {
            f64::INFINITY
        };
        self.t_ip = if self.power_on_upshift() {
            t_cover.clamp(p.t_ip, p.t_ip_stretch.max(p.t_ip))
        } else if self.coast_upshift() {
            // a coast upshift's engine runs down on its own drag, the on-coming clutch adds
            // the rest: the plan's peak deceleration J_e Δ k_peak / t asks the drag for
            // UP_OFF_DRAG_SHARE of it (the clutch's torque, which drives the car while the
            // engine's drag brakes it after the lock, stays small: the axle torque's swing
            // at the lock is the clutch's torque plus the drag), within UP_OFF_T_IP_MAX (a
            // coast 2-3 at 5350 rpm, 180 rad/s on 40 N.m of drag, planned 1.5 s, ran into the
            // phase's timeout t_ip_max with its lock-up tail: there the clutch adds more)
            // ... and ends (with the tail and the lock-up ramp) before the new gear's shaft,
            // decelerating with the vehicle, reaches idle (a lift-foot 2-3 while braking to a
            // stop, planned 0.8 s, ran 3rd's shaft below idle: the engine stalled)
            let drag = (-c.t_e).max(1.0);
            let need = p.driveline.j_e * (self.delta0 - self.delta_end).abs() * k_peak
                / (UP_OFF_DRAG_SHARE * drag);
            let on = shaft_of(self.to).unwrap_or(0);
            let t_idle = if c.dw_sh[on] < 0.0 {
                (c.w_sh[on] - 1.1 * p.w_idle) / -c.dw_sh[on] - p.t_lock_tail - p.t_lock_ramp
            } else {
                f64::INFINITY
            };
            need.min(t_idle).clamp(p.t_ip, UP_OFF_T_IP_MAX.max(p.t_ip))
        } else if self.kind == Kind::DownOn {
            // a power-on downshift's engine runs up on its own torque: the plan is what the
            // engine can follow with the off-going clutch slipping, its peak acceleration
            // J_e·Δ·k_peak/t within DN_ENGINE_SHARE of the largest engine torque (a 6-3
            // kickdown at 128 km/h, 340 rad/s in the 0.36 s plan, lagged its reference by
            // 0.1 s with the off-going clutch open and flared 185 rpm over the new gear)
            let need = p.driveline.j_e * (self.delta_end - self.delta0).abs() * k_peak
                / (DN_ENGINE_SHARE * p.t_e_max).max(1.0);
            need.clamp(p.t_ip, p.t_ip_max)
        } else {
            p.t_ip
        };
        let peak = p.driveline.j_e
            * ((self.delta0 - self.delta_end) * k_peak / self.t_ip.max(1e-3) - r_b * c.dw_out);
        self.spark_share = if peak > 1e-6 {
            (authority / peak).clamp(0.0, 1.0)
        } else {
            1.0
        };
        // the throttle takes a large part of the inertia torque (the spark's authority short
        // of the peak by more than TH_MAJOR of it): see `th_major`
        self.th_major = self.t_th_auth > 0.0
            && peak > 1e-6
            && (peak - Self::spark_authority(c)) > TH_MAJOR * peak;
        self.pi_slip.reset();
        self.enter(Phase::Inertia);
    }

    /// Enters the lock-up ramp from the on-coming pressure `p_on` [Pa], with the throttle
    /// addition `d_alpha` [rad] that the ramp takes out (a coast upshift's engine-torque
    /// intervention; 0 for the other shifts).
    fn begin_lock(&mut self, p_on: f64, d_alpha: f64) {
        self.p_lock0 = p_on;
        self.d_alpha0 = d_alpha;
        self.t_red0 = self.t_red;
        self.filling = false;
        self.enter(Phase::Lock);
    }

    /// One controller period.
    #[allow(clippy::too_many_lines)]
    pub fn tick(
        &mut self,
        p: &Params,
        c: &Ctx,
        theta: &[super::model::FrictionParams; 2],
    ) -> SeqOut {
        let h = p.h;
        self.t_phase += h;
        self.t_shift += h;
        let cl = &p.clutch;
        // standby 0.3 bar below the kiss point at the drum speed: the centrifugal apply
        // force lowers the pressure that holds the piston at its kiss point by c_cf ω_e²/A_p
        // (K1 0.16 bar at 3000 rpm, 0.63 bar at 6000 rpm), so a standby at the static
        // P_kp − 0.3 bar strokes the piston into the pack at high engine speed (K1 dragged
        // 11 N·m in neutral at 5000 rpm once the plant's fill reading had the centrifugal
        // force too; 15-40 N·m after a kickdown with the spec's k_bal 0.9)
        let sb = standby_at(p, c.w_e);
        let hold = [
            hold_pressure(p, &cl[0], &theta[0]),
            hold_pressure(p, &cl[1], &theta[1]),
        ];
        let mut o = SeqOut {
            p_set: sb,
            w_e_ref: c.w_e,
            ..SeqOut::default()
        };
        let t_in = drum_torque(c.t_e, p.driveline.j_e, c.dw_e);

        // selector handling outside SAFE
        if self.phase != Phase::Safe {
            if c.selector == 0 && self.phase != Phase::Neutral && !self.phase.shifting() {
                self.enter(Phase::Neutral);
                self.gear = 0;
            }
            if c.selector != 0 && self.phase == Phase::Neutral {
                let v = p.driveline.vehicle_speed(c.w_out).abs();
                if v < 2.0 {
                    self.gear = if c.selector > 0 { 1 } else { REVERSE };
                    self.launch_mode = LaunchMode::Hold;
                    self.creep_t = 0.0;
                    self.creep0 = 0.0;
                    self.enter(Phase::Launch);
                } else if c.selector > 0 && c.w_out > 0.0 {
                    // rolling engagement (N → D while moving): the gear the schedule gives
                    // at this speed, if its fork already holds it
                    let mut g = 1;
                    while g < 6 && p.driveline.vehicle_speed(c.w_out) > v_up(p, g, c.pedal) {
                        g += 1;
                    }
                    if let Some(sh) = shaft_of(g).filter(|&sh| c.engaged[sh] == g) {
                        if (c.w_e - c.w_sh[sh]).abs() < p.dw_lock
                            && c.p_meas[sh] > cl[sh].p_kp + 0.3 * BAR
                        {
                            // already driving in g, its clutch applied and locked (the
                            // rolling start of §6.2): take over in DRIVE(g) from the
                            // measured pressure, without an engagement
                            self.gear = g;
                            self.p_prev[sh] = c.p_meas[sh];
                            self.enter(Phase::Drive);
                        } else {
                            self.start_engagement(p, c, g);
                        }
                    }
                }
            }
        }

        match self.phase {
            Phase::Neutral | Phase::Safe => {
                if self.phase == Phase::Safe {
                    o.p_set = [0.0, 0.0];
                    if c.selector == 0 && self.t_phase > 0.5 {
                        self.enter(Phase::Neutral);
                    }
                }
                self.t_red = 0.0;
            }
            Phase::Launch => {
                self.launch(p, c, theta, &mut o, t_in);
                if let Some(k) = usize::try_from(self.release_shaft - 1)
                    .ok()
                    .filter(|&k| k < 2)
                {
                    self.release_t += h;
                    // (and down to nothing as the engine nears the 650 rpm of the stall
                    // interlock I5: braking through 2nd at 10 km/h, the 0.15 s release dragged
                    // it from 750 to 648 rpm)
                    let margin = ((c.w_e - STALL_SPEED) / (p.w_idle - STALL_SPEED)).clamp(0.0, 1.0);
                    let share = (1.0 - self.release_t / T_SOFT_RELEASE).min(margin);
                    // (not once the launch clutch takes torque: I1)
                    if share > 0.0 && o.p_set[1 - k] <= cl[1 - k].p_kp {
                        o.p_set[k] = cl[k]
                            .at_speed(c.w_e)
                            .pressure_for_locked(&theta[k], share * self.release_cap0)
                            .min(self.p_prev[k]);
                    } else {
                        self.release_shaft = 0;
                    }
                }
            }
            Phase::Drive => {
                let s = shaft_of(self.gear).unwrap_or(0);
                let hold_s = if c.coast_hold {
                    hold[s].min(coast_hold_pressure(p, &cl[s], &theta[s], t_in))
                } else {
                    hold[s]
                };
                o.p_set[s] = (self.p_prev[s] + p.dp_rate * h).min(hold_s);
                // the other clutch drains ctl_t_standby (default 0) after the shift: at
                // standby its film, still squeezed from its last lock, drags tens of N·m at
                // a high slip
                if self.t_phase > p.t_standby {
                    o.p_set[other(s)] = 0.0;
                }
                o.scheduled = Some(s);
                self.t_red = 0.0;
                // back to launch control when the engine would be pulled below idle
                // (at idle speed in 2nd and above, not 5 rad/s over it: braking at 2.7 m/s² in
                // 3rd the fall-back came 0.1 s before the 3-2 could, its preselection of 2nd
                // still running, and the car went from 3rd to creep in 1st at 18.5 km/h)
                let low = below_idle(p, c, self.gear, s);
                // (in 2nd and above the schedule normally downshifts first; under hard
                // braking the clutch opens here rather than by the stall interlock I5, and
                // the launch waits for 1st on shaft 1)
                if low {
                    if shaft_of(1) != Some(s) {
                        // the driving clutch lets go of the engine's drag gently: at once it
                        // took ~170 N.m off the axle in 20 ms under braking (a 3-2's window
                        // read 34-83 m/s3 from the fall-back 150 ms after its lock)
                        self.release_shaft = s as i32 + 1;
                        self.release_t = 0.0;
                        self.release_cap0 = p.k_m * t_in.abs();
                    }
                    if self.gear != REVERSE && self.gear != 1 {
                        self.gear = 1;
                    }
                    self.launch_mode = LaunchMode::Creep;
                    self.creep0 = p.t_creep;
                    self.creep_t = 0.0;
                    self.enter(Phase::Launch);
                }
            }
            Phase::Fill | Phase::Torque | Phase::Inertia => {
                self.shift(p, c, theta, &mut o, t_in, &sb)
            }
            Phase::Lock => {
                let on = shaft_of(self.to).unwrap_or(0);
                let a = (self.t_phase / p.t_lock_ramp).min(1.0);
                o.p_set[on] = self.p_lock0 + (hold[on] - self.p_lock0) * a;
                o.p_set[other(on)] = sb[other(on)];
                o.scheduled = Some(on);
                self.t_red = self.t_red0 * (1.0 - self.t_phase / 0.1).max(0.0);
                // a coast upshift's engine-torque intervention hands the engine's drag back
                // to the locked clutch along the ramp (dropped at once, the drag returned
                // through the just-locked clutch as a step)
                o.d_alpha = self.d_alpha0 * (1.0 - a);
                // the new gear is engaged: a shift's lock-up ramp whose shaft falls below idle
                // (a coast downshift under hard braking, 1500 N.m at the wheels: 2nd at
                // 11 km/h is at idle when the 3-2 locks, and the ramp ran the engine down to
                // the 650 rpm stall interlock I5) ends here, and the drive's fall-back to
                // launch control opens the clutch at the next period (not a launch's: it
                // locks near idle by design, and launch control is where it came from)
                let low = self.kind != Kind::Launch && below_idle(p, c, self.to, on);
                if self.t_phase >= p.t_lock_ramp - 1e-9 || low {
                    self.gear = self.to;
                    self.enter(Phase::Drive);
                }
            }
            Phase::Abort => {
                let (keep, g) = if self.abort_on {
                    (shaft_of(self.to).unwrap_or(0), self.to)
                } else {
                    (shaft_of(self.from).unwrap_or(0), self.from)
                };
                o.p_set[keep] = (self.p_prev[keep] + p.dp_rate * h).min(hold[keep]);
                o.p_set[other(keep)] = sb[other(keep)];
                o.scheduled = Some(keep);
                self.t_red = if self.abort_on { c.t_red_max } else { 0.0 };
                let slip = c.w_e - c.w_sh[keep];
                if self.lock_db.update(slip.abs() < p.dw_lock, h, 0.02) || self.t_phase > 1.0 {
                    self.gear = g;
                    self.t_red = 0.0;
                    self.enter(Phase::Drive);
                }
            }
        }
        o.t_red = self.t_red;
        self.p_prev = o.p_set;
        o
    }

    #[allow(clippy::too_many_arguments)]
    fn launch(
        &mut self,
        p: &Params,
        c: &Ctx,
        theta: &[super::model::FrictionParams; 2],
        o: &mut SeqOut,
        t_in: f64,
    ) {
        let _ = t_in;
        let h = p.h;
        let lg = self.gear;
        let s = shaft_of(lg).unwrap_or(0);
        let geom = &p.clutch[s];
        let th = &theta[s];
        let dir = if lg == REVERSE { -1.0 } else { 1.0 };
        self.t_red = 0.0;
        if c.engaged[s] != lg {
            // launch gear not engaged yet: keep its clutch open (I3) until the fork confirms
            self.launch_mode = LaunchMode::Hold;
            return;
        }
        o.scheduled = Some(s);
        let slip = c.w_e - c.w_sh[s];
        // slip against the filtered output speed: free of the driveline's shuffle mode
        let r_g = p.driveline.ratio(lg);
        let slip_f = c.w_e - r_g * c.w_out_f;
        let pressing = c.pedal >= 0.05;
        let brake = c.brake >= 0.1;
        let mode = self.launch_mode;
        let next = match mode {
            LaunchMode::Hold | LaunchMode::Creep if pressing => {
                self.w_e0 = c.w_e;
                self.t_launch = 0.0;
                self.pi_slip.reset();
                LaunchMode::Slip
            }
            LaunchMode::Hold if !brake => {
                self.creep_t = 0.0;
                self.creep0 = 0.0;
                LaunchMode::Creep
            }
            LaunchMode::Creep if brake => LaunchMode::Hold,
            LaunchMode::Slip | LaunchMode::Close if !pressing => {
                self.creep_t = 0.0;
                self.creep0 = p.t_creep;
                LaunchMode::Creep
            }
            LaunchMode::Slip if slip_f < launch::close_start(p, c.dw_e - r_g * c.dw_out) => {
                self.slip0 = slip_f.max(0.0);
                self.slip_rate0 = c.dw_e - r_g * c.dw_out;
                self.t_launch = 0.0;
                LaunchMode::Close
            }
            m => m,
        };
        self.launch_mode = next;
        let roll = launch::rollback_torque(p, c.w_out, dir);
        // the launch clutch strokes onto its pack before it takes torque: from the kiss-point
        // hold (just short of the pack) a hold 1 bar over the kiss point keeps the
        // proportional valve open until the sensor reads the landing; the torque command then
        // rises from 0 at the launch rate limit (on the physical hydraulics a command
        // ramping through the stroke left the valve nearly closed, the slip loop wound up and
        // the piston landed under 5 bar: 300 N.m at once, 250 m/s3)
        if next == LaunchMode::Hold {
            self.launch_landed = false;
        } else if !self.launch_landed && c.w_e < STALL_SPEED + LAUNCH_FILL_MARGIN {
            // the fill's hold 1 bar over the kiss point waits for an engine near the stall
            // interlock's speed to recover (I5 trips on it): braking to a stop in 20 °C oil
            // the cold pack's drag had taken the idling engine to 677 rpm when the driver
            // tipped in, the hold tripped I5 at 649 rpm
            o.p_set[s] = geom.p_kp - 0.1 * BAR;
            self.t_launch = 0.0;
            self.w_e0 = c.w_e;
            return;
        } else if !self.launch_landed {
            if c.p_meas[s] >= geom.p_kp + p.dp_land {
                self.launch_landed = true;
                self.t_launch_prev = 0.0;
                self.launch_rate = 0.0;
                self.launch_pause = 0.0;
                self.pi_slip.reset();
            } else {
                o.p_set[s] = geom.p_kp + p.dp_fill_hold;
                o.filling[s] = true;
                o.slipping = true;
                self.t_launch = 0.0;
                self.creep_t = 0.0;
                self.w_e0 = c.w_e;
                return;
            }
        }
        match next {
            LaunchMode::Hold => {
                o.p_set[s] = geom.p_kp - 0.1 * BAR;
                self.t_launch_prev = 0.0;
                self.launch_rate = 0.0;
            }
            LaunchMode::Creep => {
                self.creep_t += h;
                let t = launch::creep_torque(p, self.creep0, self.creep_t) + roll;
                self.t_launch_prev = t;
                self.launch_rate = 0.0;
                self.launch_pause = 0.0;
                o.t_ff[s] = t;
                o.p_set[s] = geom.pressure_for(th, t, slip);
                o.p_ff[s] = o.p_set[s];
                o.slipping = true;
            }
            LaunchMode::Slip | LaunchMode::Close => {
                let (w_ref, dw_ref) = if next == LaunchMode::Slip {
                    // the reference's clock runs no faster than the engine's torque can
                    // follow: its acceleration leaves the clutch at least the creep torque
                    // (on its own clock, with the engine's torque still building, the 1600
                    // rpm target asked 570 rad/s² of an engine with 10-30 N.m: the engine lagged
                    // 60 rad/s, the slip loop wound up against the clutch's zero torque and,
                    // the engine flaring 300 rpm over the target, closed the clutch at its
                    // rate limit, a launch jerk of 140 m/s³)
                    let (_, dw) = launch::slip_reference(p, self.w_e0, c.pedal, self.t_launch);
                    let room = (c.t_e - p.t_creep).max(0.0) / p.driveline.j_e;
                    let rate = if dw > 1e-9 { (room / dw).min(1.0) } else { 1.0 };
                    self.t_launch += rate * h;
                    let (w, dw) = launch::slip_reference(p, self.w_e0, c.pedal, self.t_launch);
                    (w, dw * rate)
                } else {
                    self.t_launch += h;
                    // hub speed and acceleration from the output observer
                    let (ds, dds) =
                        launch::close_reference(p, self.slip0, self.slip_rate0, self.t_launch);
                    (r_g * c.w_out_f + ds, r_g * c.dw_out + dds)
                };
                o.w_e_ref = w_ref;
                o.slip_ref = w_ref - c.w_sh[s];
                // on the driver's torque (T̂_e at MBT): the spark takes what the clutch's rate
                // limit cannot yet (below)
                let (t_ff, _) = controlling_torque(c.t_drv, p.driveline.j_e, dw_ref, 0.0, 1.0);
                let p_ff = geom.pressure_for(th, t_ff.max(0.0) + roll, slip);
                let prev = self.p_prev[s];
                // the rise-rate limit itself rises at LAUNCH_DDT (an S-curve: from the kiss
                // point at once at the full rate, the step in the torque's rate drove the
                // driveline's shuffle to twice the ramp's jerk)
                // ... and stops while the chamber catches up with the command: more than
                // LAUNCH_DP_LEAD under it and still rising (on the physical hydraulics the
                // chamber lags a rising command while the film squeezes out, 0.25 bar at 10
                // bar/s, and catches up as the pack closes: 45 N.m in 30 ms)
                let rising = c.p_meas[s] - self.launch_p_meas > launch::LAUNCH_P_RISE * h;
                self.launch_p_meas = c.p_meas[s];
                // (for LAUNCH_PAUSE_MAX at most: under a valve gain 10 % low the chamber
                // stays under its command and rises with it, and the pauses held the clutch
                // back for the whole take-up, the engine flaring to 4100 rpm)
                let catching_up = rising
                    && self.p_prev[s] - c.p_meas[s] > launch::LAUNCH_DP_LEAD
                    && self.launch_pause < launch::LAUNCH_PAUSE_MAX;
                let rate_max = if catching_up {
                    self.launch_pause += h;
                    0.0
                } else {
                    p.dt_launch
                        .min(self.launch_rate.max(0.0) + launch::LAUNCH_DDT * h)
                };
                let limited =
                    (t_ff + self.pi_slip.integ).max(0.0) + roll > self.t_launch_prev + rate_max * h;
                // (frozen also where the command is clamped at no torque and the engine is
                // below its reference: a negative integral there only delays the grip)
                let e = c.w_e - w_ref;
                let floor = t_ff + self.pi_slip.integ + p.kp_slip * e <= 0.0 && e < 0.0;
                let sat =
                    prev >= p.p_max - 1.0 || (t_ff <= 0.0 && c.w_e < w_ref) || floor || limited;
                let fb = self
                    .pi_slip
                    .update(p.kp_slip, p.ki_slip, e, -200.0, 400.0, h, sat);
                // active shuffle damping through the slipping clutch (§4.4 (a) extension)
                let damp = -p.k_damp / r_g.abs().max(1.0) * dir * (c.w_out - c.w_out_f);
                let t_want = (t_ff + fb + damp).max(0.0) + roll;
                let t_cmd = t_want.min(self.t_launch_prev + rate_max * h);
                // (a pause keeps the S-curve's rate: restarted from zero at every paused tick,
                // the rise crawled at 40 N.m/s under a valve gain 10 % low)
                if !catching_up {
                    self.launch_rate = (t_cmd - self.t_launch_prev) / h;
                }
                self.t_launch_prev = t_cmd;
                // engine-torque intervention: the torque the clutch's rise-rate limit holds
                // back comes off the engine by spark retard, so that the engine stays on its
                // reference instead of flaring (a launch at 30 % pedal has 170 N.m to take
                // up: at 1000 N.m/s the closing clutch drove a launch jerk of 140 m/s³, and at
                // the comfortable rate without the spark the engine flared 700 rpm over its
                // 1600 rpm target)
                self.t_red = (t_want - t_cmd).clamp(0.0, c.t_red_max.max(0.0));
                o.t_ff[s] = t_ff + roll;
                o.p_ff[s] = p_ff;
                o.p_set[s] = geom.pressure_for(th, t_cmd, slip_f);
                o.p_fb[s] = o.p_set[s] - p_ff;
                o.slipping = true;
                // locked: the measured clutch slip (engine against input shaft, no
                // compliance between them) inside ±dw_lock for 20 ms. (Not also the slip
                // against the observed output speed: in a launch the observer's speed is off
                // the measured one by several rad/s at the engine once the clutch sticks —
                // the tyre slip, up to 16 % at 30 % pedal, is not in its rigid model — and
                // the lock was then seen 22-89 ms after the clutch had stuck at pedal
                // 0.25-0.4, 0.7 s on the physical hydraulics, where the 1-2 then came at
                // 27.5 km/h.)
                if next == LaunchMode::Close && self.lock_db.update(slip.abs() < p.dw_lock, h, 0.02)
                {
                    self.kind = Kind::Launch;
                    self.from = lg;
                    self.to = lg;
                    let ps = o.p_set[s];
                    self.begin_lock(ps, 0.0);
                }
            }
        }
    }

    #[allow(clippy::too_many_arguments)]
    fn shift(
        &mut self,
        p: &Params,
        c: &Ctx,
        theta: &[super::model::FrictionParams; 2],
        o: &mut SeqOut,
        t_in: f64,
        sb: &[f64; 2],
    ) {
        let h = p.h;
        let on = shaft_of(self.to).unwrap_or(1);
        let off = other(on);
        let (g_on, g_off) = (&p.clutch[on], &p.clutch[off]);
        // torque model at the drum speed (centrifugal apply force); the fill keeps P_kp
        let (m_on, m_off) = (g_on.at_speed(c.w_e), g_off.at_speed(c.w_e));
        let (th_on, th_off) = (&theta[on], &theta[off]);
        let r_a = p.driveline.ratio(self.from);
        let r_b = p.driveline.ratio(self.to);
        let slip_on = c.w_e - c.w_sh[on];
        let slip_off = c.w_e - c.w_sh[off];
        o.slipping = true;
        // the on-coming fill runs in FILL and, for power-on downshifts, during INERTIA
        let mut p_on_fill = None;
        // power-on downshift: the on-coming clutch fills (and squeezes its film) only as the
        // engine nears the new gear's speed; filled early it would drag at its kiss point
        // against the engine for the whole inertia phase (a tie-up by the §6.1 rule)
        let closing = c.dw_e - c.dw_sh[on];
        let t_to_sync = if slip_on < 0.0 && closing > 1.0 {
            -slip_on / closing
        } else if slip_on < 0.0 {
            f64::INFINITY
        } else {
            0.0
        };
        // (and until its gear is in: a power-on downshift may start while the forks engage it)
        let fill_wait = self.filling
            && self.kind == Kind::DownOn
            && self.t_fill == 0.0
            && (t_to_sync > 1.5 * (p.t_fill + p.t_squeeze) || c.engaged[on] != self.to);
        if fill_wait {
            p_on_fill = Some(sb[on]);
        } else if self.filling {
            self.t_fill += h;
            // a power-on downshift strokes the piston to the pack and holds it there at the
            // static kiss point (a hold below it lets the return spring retract the piston:
            // the reduced plant's K2 did at the speed-corrected kiss point, and the squeeze
            // then had to re-stroke it while the engine flared; at drum speed the centrifugal
            // force adds a small apply force) while the engine is still below the new
            // gear's speed, where a squeeze would brake it against the off-going clutch; the
            // squeeze starts so that it ends (with the valve's lag, 20 ms) at that speed
            // (until the engine has passed the new gear's speed: squeezed while the hub still
            // led the drum, the on-coming clutch pulled the engine up against the off-going
            // one, -35 N.m for 20 ms at the end of a 6-3 kickdown's run-up, a tie-up by the
            // §6.1 rule; the off-going clutch holds the engine Δω_m over that speed meanwhile)
            // (latched: once squeezed the clutch grips the engine at the new gear's speed)
            // (or once the landed clutch holds the engine at the new gear's speed for 20 ms:
            // at its touch hold over a kiss point it grips, and the engine, which the
            // off-going clutch's loop aims Δω_m over that speed, cannot pass it)
            let held = self.kind == Kind::DownOn
                && self.t_kiss >= 0.0
                && self.stick_db.update(slip_on.abs() < STUCK_SLIP, h, 0.02);
            if self.kind == Kind::DownOn && (slip_on >= DN_SQUEEZE_SLIP || held) && !self.dn_squeeze
            {
                self.dn_squeeze = true;
                // the squeeze (which counts only with the sensor at its pressure) gets the
                // time for the rest of a stroke: on the physical hydraulics a 3-2 kickdown's
                // K2 read its kiss point under the touch hold while its piston still crept
                // through the film (0.85-0.91 bar under a 0.95 bar hold), took 0.11 s under
                // the squeeze to land, and the fill timeout aborted the shift back into
                // 3rd, the engine pulled down from 3730 to 2440 rpm (past the pulse: a second
                // pulse would overshoot into capacity)
                self.t_fill = self
                    .t_fill
                    .min((p.t_fill_max - p.t_squeeze - 0.2).max(g_on.t_pulse + 0.01));
            }
            let touch = self.kind == Kind::DownOn && !self.dn_squeeze;
            // (at most TOUCH_OVER_AT_SPEED over the kiss point at drum speed: at a 6-3
            // kickdown's 5700 rpm K1's is a bar below the static one, and held at the static
            // one its landed film pulled the engine up with -45 N.m against the off-going
            // clutch)
            let p_touch = g_on.p_kp.min(m_on.p_kp + TOUCH_OVER_AT_SPEED);
            // the stroking chamber reads (F_rs + F_seal − F_cf)/A_p, at the kiss point
            // P_kp(ω_e) + F_seal/A_p: at drum speed that is below P_kp − 0.1 bar
            let p_touched = (p_touch - 0.1 * BAR).min(g_on.at_speed(c.w_e).p_kp + 0.03 * BAR);
            // (a coast upshift's clutch lands at its kiss point at drum speed: at 5100 rpm K1's
            // is a bar below the static one, and under a hold over the static one the landed
            // clutch took 83 N.m at once, a coast 2-3 jerk of 39 m/s3)
            let landing = if self.coast_upshift() { &m_on } else { g_on };
            let kiss = if touch {
                self.t_fill >= p.t_fill - 1e-9 && c.p_meas[on] >= p_touched
            } else {
                fill_done(p, landing, self.t_fill, c.p_meas[on])
            };
            if self.t_kiss < 0.0 && kiss {
                self.t_kiss = 0.0;
                self.t_in_touch = t_in;
                // a power-on downshift's clutch that lands only after the engine passed the
                // new gear's speed (the off-going clutch holds it there) keeps the time of its
                // squeeze
                if self.kind == Kind::DownOn {
                    self.t_fill = self.t_fill.min((p.t_fill_max - p.t_squeeze - 0.1).max(0.0));
                }
            }
            // a power-off downshift's on-coming clutch touches when it pulls the engine: the
            // torque onset on the speeds (the film closes under the pressure after a delay the
            // controller cannot see; a slip loop started before it wound up and the film
            // closed under its command, -75 N.m for -30 asked in a 4-3)
            let coast_down = self.kind == Kind::DownOff && self.from != 0;
            let touched = coast_down
                && self.t_kiss >= 0.0
                && (self.t_in_touch - t_in >= T_TOUCH
                    || self.t_kiss >= p.t_squeeze_off + DP_TOUCH_MAX / R_TOUCH);
            // a coast upshift does not squeeze: with the off-going clutch still locked on the
            // engine's drag, the squeezed film's torque (tens of N.m at the upshift slip)
            // would oppose it; the on-coming slip loop takes over from the kiss point. A
            // coast downshift squeezes gently (dp_squeeze_off, t_squeeze_off): the film
            // closing under the upshifts' squeeze pulled the engine with -35 N.m at once (its
            // slip loop asked -25), and unsqueezed the film closed under the slip loop's
            // wound-up command 0.15 s into the inertia phase (-75 N.m for -30 asked, a 4-3
            // jerk of 38 m/s3)
            let t_squeeze = match self.kind {
                Kind::UpOff if self.from != 0 => 0.0,
                Kind::DownOff if self.from != 0 => p.t_squeeze_off,
                _ => p.t_squeeze,
            };
            // the squeeze lasts t_squeeze with the sensor at its pressure: the chamber
            // regulated and the film closing under it (on the physical hydraulics the open
            // pack's squeeze film holds the chamber 0.2-0.3 bar below the command for 50-80 ms
            // after the landing, with the clutch carrying a few N.m; a torque phase started
            // then found its on-coming torque late and catching up steeply)
            let squeezed = t_squeeze == 0.0
                || c.p_meas[on] >= g_on.p_kp + SQUEEZE_SHARE * squeeze_dp(p, self.kind);
            if self.t_kiss >= 0.0 && touch {
                self.t_kiss = 0.0;
            } else if self.t_kiss >= 0.0 && (squeezed || coast_down) {
                // at the kiss point: squeeze the film into contact before the hand-over
                self.t_kiss += h;
            }
            let done = if coast_down {
                // (or landed with the driver tipping in: the engine runs up to the new gear's
                // speed on its own torque, the drum torque the touch waits for never falls,
                // and the inertia phase's tip-in rule locks at that speed; waiting, a 2-1
                // with the tip-in 0.2 s into its fill timed out, E9)
                touched || self.t_kiss >= 0.0 && c.t_e > 3.0 * p.t_pwr_on
            } else {
                self.t_kiss >= t_squeeze - 1e-9 && squeezed
            };
            if done {
                self.filling = false;
                self.filled = true;
            } else {
                // a pre-filled clutch skips the pulse (it would overshoot into capacity)
                let t_fill = if self.prefilled {
                    self.t_fill + g_on.t_pulse
                } else {
                    self.t_fill
                };
                p_on_fill = Some(if self.t_kiss >= 0.0 && touch {
                    p_touch
                } else if self.t_kiss >= 0.0 && coast_down {
                    g_on.p_kp + squeeze_dp(p, self.kind) + (R_TOUCH * self.t_kiss).min(DP_TOUCH_MAX)
                } else if self.t_kiss >= 0.0 {
                    g_on.p_kp + squeeze_dp(p, self.kind)
                } else if touch && t_fill >= g_on.t_pulse {
                    p_touch
                } else if coast_down || self.coast_upshift() {
                    // a coast shift's clutch lands under a hold just over the landing
                    // confirmation: under the power-on shifts' full-opening hold (1 bar over
                    // the kiss point) the physical chamber overshot to 2.3 bar at the landing
                    // and the closing film pulled the engine with -65 N.m (a 3-2 jerk of
                    // 99 m/s3; a coast 5-6's K2 took 65 N.m at 590 rpm of slip as the
                    // off-going clutch let go); coast shifts have the time for the slower
                    // stroke
                    fill_pressure(p, g_on, t_fill).min(landing.p_kp + p.dp_land + COAST_HOLD_DP)
                } else {
                    fill_pressure(p, g_on, t_fill)
                });
                o.fill_pulse[on] = t_fill < g_on.t_pulse;
                o.filling[on] = true;
            }
            // (a power-on downshift's landed clutch waiting at its kiss point for the engine
            // to pass the new gear's speed is not a fill that takes too long: the run-up of a
            // 6-3 kickdown at 128 km/h outlasts t_fill_max)
            let waiting = self.kind == Kind::DownOn && self.t_kiss >= 0.0 && !self.dn_squeeze;
            if waiting {
                // (the squeeze that follows keeps its time: t_squeeze and 0.1 s for its sensor)
                self.t_fill = self.t_fill.min((p.t_fill_max - p.t_squeeze - 0.1).max(0.0));
            }
            // a coast shift's slower fill (its lower hold) has COAST_FILL_EXTRA more
            let t_max = p.t_fill_max
                + if coast_down || self.coast_upshift() {
                    COAST_FILL_EXTRA
                } else {
                    0.0
                };
            if self.t_fill > t_max {
                o.timeout = true;
                self.abort(false);
                return;
            }
        }
        match self.phase {
            Phase::Fill => {
                // a tip-out during the fill turns a power-on upshift into a coast upshift
                // (and a tip-in the other way): the torque phase of a power-on upshift
                // would hand a negative drum torque to the on-coming clutch
                if self.from != 0 {
                    if self.kind == Kind::UpOn && c.t_e < -p.t_pwr_on {
                        self.kind = Kind::UpOff;
                        self.tipped_out = true;
                    } else if self.kind == Kind::UpOff && c.t_e > 3.0 * p.t_pwr_on {
                        self.kind = Kind::UpOn;
                        self.tipped_out = false;
                    }
                }
                // (a landed coast upshift's clutch waits at its kiss point at drum speed)
                let kiss = if self.coast_upshift() {
                    m_on.p_kp
                } else {
                    g_on.p_kp
                };
                o.p_set[on] = p_on_fill.unwrap_or(kiss);
                // power-off downshift: the off-going clutch opens at once (the idle-speed
                // loop holds the engine, which the on-coming clutch then pulls up); a coast
                // downshift under braking would otherwise drag the engine below idle
                // during the fill. Otherwise it holds k_hold T_in locked.
                // (and after a tip-out: the on-coming clutch is already on its way to the
                // power-on upshift's hold, and landed at 200 rad/s of slip its film drags the
                // engine down with 15-50 N.m; the off-going clutch, still locked under the
                // engine's drag, then carried the opposite torque for 25 ms, a tie-up by the
                // §6.1 rule, in a 2-3 at 5400 rpm. With the engine's torque negative the
                // engine cannot flare when it lets go.)
                o.p_set[off] = if self.kind == Kind::DownOff || self.from == 0 || self.tipped_out {
                    sb[off]
                } else if self.coast_upshift() {
                    // coast upshift: the off-going clutch lets the engine's drag go while the
                    // on-coming one strokes (released after its landing the two clutches
                    // carried opposed torques for the ramp, a tie-up by the §6.1 rule: the
                    // landed clutch grips at 900 rpm of slip); locked while its capacity
                    // exceeds the drag, then slipping with the engine running down
                    self.tau = (self.tau + h / self.t_tp.max(h)).min(1.0);
                    let c_off = (1.0 - torque_ramp(p.tp_shape, self.tau)) * self.c_off0;
                    o.t_ff[off] = -c_off;
                    if c_off > 0.0 {
                        m_off.pressure_for_locked(th_off, c_off)
                    } else {
                        0.0
                    }
                } else {
                    m_off.pressure_for_locked(th_off, p.k_hold * t_in.max(0.0))
                };
                o.scheduled = Some(off);
                if self.filled {
                    if self.kind == Kind::UpOn {
                        self.tau = 0.0;
                        // (the drum torque with the engine's acceleration of the gear it is
                        // locked in: the landing's bite pulls the engine itself down for a
                        // few ms, and T_in of that moment said 15 % more at the hot oil's
                        // physical 1-2, whose torque phase took 0.235 s instead of 0.204)
                        let t_in_gear = drum_torque(c.t_e, p.driveline.j_e, r_a * c.dw_out);
                        self.t_tp = torque_phase_duration(p, self.from, self.to, t_in_gear);
                        // what the on-coming clutch carries at the start: the shear torque of
                        // its film (the static model at the squeeze pressure would count the
                        // film's load as contact: on the physical hydraulics it said 45-60
                        // N.m where the clutch carried 15, and the ramp from there had the
                        // clutch catch up steeply as the film closed)
                        self.t_on0 = th_on.b_v * slip_on.abs();
                        self.enter(Phase::Torque);
                    } else if self.coast_upshift() && !self.tipped_out && self.tau < 1.0 {
                        // a coast upshift's on-coming clutch landed before the off-going one
                        // let the engine's drag go: the release ends (its torque phase) with
                        // the landed clutch at its kiss point (after a tip-out in the fill the
                        // off-going clutch is at standby already)
                        self.enter(Phase::Torque);
                    } else {
                        self.begin_inertia(p, c);
                        o.slip_ref = self.delta0;
                    }
                }
            }
            Phase::Torque => {
                // set at the phase's entry (a restored pre-entry state has 0: one period)
                let t_tp = self.t_tp.max(h);
                let flare = p.fb_enable && self.kind == Kind::UpOn && slip_off > p.dw_flare;
                let rate = if flare { 2.0 } else { 1.0 };
                // a late off-going release (t_off_shift > 0, E2) extends the phase to its end
                let up_on = self.kind == Kind::UpOn;
                let tau_end = if up_on {
                    1.0 + p.t_off_shift.max(0.0) / t_tp
                } else {
                    1.0
                };
                self.tau = (self.tau + rate * h / t_tp).min(tau_end);
                let sigma = if up_on {
                    torque_ramp(p.tp_shape, self.tau - p.t_off_shift / t_tp)
                } else {
                    torque_ramp(p.tp_shape, self.tau)
                };
                // the on-coming clutch leads by t_on_lead (its squeeze film delays the torque)
                let sigma_on = torque_ramp(p.tp_shape, self.tau + p.t_on_lead / t_tp);
                if self.kind == Kind::UpOn {
                    if flare && !self.holding_off {
                        self.holding_off = true;
                        self.hold_off = ((1.0 - sigma) * t_in * p.k_m).max(0.0);
                    }
                    // tie-up guard (§4.4 c): off-going torque from (2.6) with the on-coming
                    // torque of the measured pressure; negative beyond 10 % of T_in → release
                    let t_on_meas = m_on.capacity(th_on, c.p_meas[on], slip_on);
                    if p.fb_enable && t_in - t_on_meas < -0.1 * t_in.abs() {
                        self.tied = true;
                    }
                    let hold_off = if self.tied {
                        Some(0.0)
                    } else if self.holding_off && sigma < 1.0 {
                        Some(self.hold_off)
                    } else {
                        None
                    };
                    let (p_on, p_off, t_on, c_off) = torque_phase(
                        p,
                        (&m_on, th_on),
                        (&m_off, th_off),
                        (sigma_on, sigma),
                        (t_in, self.t_on0),
                        slip_on,
                        hold_off,
                    );
                    o.p_set = [0.0; 2];
                    // not below the squeeze pressure the fill ended with: the film closes
                    // under it while the ramp's pressure rises past it
                    o.p_set[on] = p_on.max(g_on.p_kp + squeeze_dp(p, self.kind));
                    o.p_set[off] = p_off;
                    o.t_ff[on] = t_on;
                    o.t_ff[off] = c_off;
                    o.t_ax_ref = r_a * (t_in - t_on) + r_b * t_on;
                    let dd = c.w_e - r_b * c.w_out_f - p.lock_rate * p.t_lock_tail;
                    o.th_prepare = self.throttle_authority(p, c, dd) > 0.0;
                    if self.tau >= tau_end {
                        self.begin_inertia(p, c);
                        // the tick that enters INERTIA reports its reference (Δ* = Δ_0)
                        o.slip_ref = self.delta0;
                    }
                } else if self.coast_upshift() {
                    // coast upshift: the off-going clutch lets the engine's drag go along the
                    // ramp (locked while its capacity exceeds the drag, then slipping with
                    // the engine running down, its torque the capacity); the on-coming
                    // clutch waits at its kiss point at drum speed (at the static one, 0.3
                    // bar over it at 4400 rpm, K1 drove the car with 30-50 N.m while the
                    // engine's drag left it, a 4-5 jerk of 10 m/s3)
                    let c_off = (1.0 - sigma) * self.c_off0;
                    o.p_set[on] = m_on.p_kp;
                    o.p_set[off] = if sigma >= 1.0 {
                        0.0
                    } else {
                        m_off.pressure_for_locked(th_off, c_off)
                    };
                    o.t_ff[off] = -c_off;
                    o.t_ax_ref = -r_a * c_off;
                    if self.tau >= 1.0 {
                        self.begin_inertia(p, c);
                        o.slip_ref = self.delta0;
                    }
                } else {
                    // power-on downshift hand-over at the new gear's speed: the two clutches
                    // together take the drum torque with the engine accelerating with the
                    // output, T_sync = T̂_e − J_e R_b dω̂_w/dt; on takes σ T_sync, off the rest.
                    // (Not the off-going capacity at the end of the inertia phase: that was
                    // T̂_e − J_e dω_e*/dt with the engine still being pulled up, less than
                    // T_sync, and the engine flared over the new gear at the hand-over once
                    // the torque model included the centrifugal apply force.)
                    let t_sync = (c.t_e - p.driveline.j_e * r_b * c.dw_out).max(0.0);
                    let t_on = sigma * t_sync;
                    let c_off = (1.0 - sigma) * t_sync;
                    // (not below the squeeze pressure it entered with: dropping to the
                    // torque-free kiss point would let the engine flare over the new gear)
                    o.p_set[on] = m_on
                        .pressure_for(th_on, t_on, slip_on)
                        .max(g_on.p_kp + squeeze_dp(p, self.kind));
                    o.p_set[off] = if sigma >= 1.0 {
                        sb[off]
                    } else {
                        m_off.pressure_for(th_off, c_off, slip_off)
                    };
                    o.t_ff[on] = t_on;
                    o.t_ff[off] = c_off;
                    o.t_ax_ref = r_b * t_on + r_a * c_off;
                    if self.tau >= 1.0 {
                        let pon = o.p_set[on];
                        self.begin_lock(pon, 0.0);
                    }
                }
                // (a coast upshift's release: the off-going clutch carries the torque)
                o.scheduled = Some(if self.coast_upshift() { off } else { on });
                if self.t_phase > 2.0 * t_tp {
                    o.timeout = true;
                    self.abort(true);
                }
            }
            Phase::Inertia => {
                let (ctl, dir) = match self.kind {
                    // engagement from neutral: the clutch acts in the direction of its slip
                    _ if self.from == 0 => (on, if slip_on >= 0.0 { 1.0 } else { -1.0 }),
                    Kind::DownOn => (off, 1.0),
                    Kind::DownOff => (on, -1.0),
                    _ => (on, 1.0),
                };
                let geom = &p.clutch[ctl].at_speed(c.w_e);
                let th = &theta[ctl];
                let slip_c = c.w_e - c.w_sh[ctl];
                let r = self.speed_reference(p, self.t_phase, r_b, c);
                // near the lock an upshift's slip loop tracks the clutch's own slip
                let r = if self.upshift() {
                    r.on_shaft(c.w_sh[on], LOCK_APPROACH_SLIP)
                } else {
                    r
                };
                o.w_e_ref = r.w_e;
                o.slip_ref = r.slip;
                // power-on upshift with the axle-torque law (§4.3): the on-coming torque
                // blends from its torque-phase end value to the driver's torque and the
                // spark takes the engine's inertia torque; otherwise (2.7) with T̂_e
                let axle_law = self.power_on_upshift() && p.ip_axle_law;
                let tau_ip = (self.t_phase / self.t_ip).min(1.0);
                // the driver's torque: at the manifold pressure held from before a throttle
                // intervention, or what the engine makes at MBT now where that is more (the
                // manifold refilled after the cut runs above the held pressure at 2nd's lower
                // engine speed: a physical 1-2's clutch held 152 N·m at the lock against an
                // engine at 168, and its slip opened again for 40 ms)
                let t_drv = c.t_drv_free.max(c.t_drv);
                let t_blend = self.t_on_end + (t_drv - self.t_on_end) * tau_ip;
                let inertia = (-p.driveline.j_e * r.dw_e).max(0.0);
                // the spark can only take torque away: where the reference has the engine
                // accelerate (the phase start, the lock-up tail) by more than T_drv − T_on
                // allows, the clutch gives way to (2.7) with the engine at MBT
                let t_on_blend = (t_blend + (1.0 - self.spark_share) * inertia)
                    .min(t_drv - p.driveline.j_e * r.dw_e);
                let (t_ff, _) = if axle_law {
                    (t_on_blend, t_on_blend.max(0.0))
                } else {
                    controlling_torque(c.t_e, p.driveline.j_e, r.dw_e, 0.0, dir)
                };
                // an upshift's on-coming clutch closes its last slip at μ(LOCK_APPROACH_SLIP)
                // at most (a negative slope's rise toward μ_s is no margin to lock on)
                let closing = self.upshift() && ctl == on;
                let p_of = |t: f64| {
                    if closing {
                        geom.pressure_for_closing(th, t, slip_c, LOCK_APPROACH_SLIP)
                    } else {
                        geom.pressure_for(th, t, slip_c)
                    }
                };
                let p_ff = p_of((dir * t_ff).max(0.0));
                if self.kind == Kind::DownOff && self.from != 0 && self.t_phase <= h + 1e-12 {
                    // bumpless from the touch: the slip loop starts with the torque the
                    // clutch carries (the drum torque), not from the feedforward alone
                    self.pi_slip.integ = t_in - t_ff;
                }
                // (where the throttle takes a large part of the inertia torque, the engine's
                // speed error is the manifold's lag behind the plate, not a friction error:
                // integrated, it pulled the engine through a full-pedal 3-4's lock 2 rad/s
                // ahead of its reference at 280 rad/s²)
                let sat = self.p_prev[ctl] >= p.p_max - 1.0
                    || dir * t_ff <= 0.0 && dir * (c.w_e - r.w_e) < 0.0
                    || self.th_major;
                let fb =
                    self.pi_slip
                        .update(p.kp_slip, p.ki_slip, c.w_e - r.w_e, -300.0, 300.0, h, sat);
                // active shuffle damping through the slipping clutch: ΔT = −(c_d/R) (ω_w − ω̂_w)
                let r_c = if ctl == on { r_b } else { r_a };
                let mut damp = -p.k_damp / r_c.abs().max(1.0) * (c.w_out - c.w_out_f);
                // lock-up tail of an upshift: slip-rate feedback against the tail's approach
                // rate (the slip error is too small there for the PI)
                let tail = self.upshift() && self.t_phase > self.t_ip;
                if tail && r.slip > 0.0 {
                    let slip_rate = c.dw_e - c.dw_sh[ctl];
                    let rate_fb = p.k_lock_rate * p.driveline.j_e * (slip_rate + p.lock_rate);
                    // (within the tail's last slip it may only add torque: where the clutch
                    // sticks, its slip rate jumps to zero from the approach's -100..-850
                    // rad/s², and the feedback cut the stuck clutch's pressure by 1.6 bar
                    // within 5 ms: the aged-friction 1-2 broke loose again, j 40 m/s³)
                    damp += if slip_c.abs() < 2.0 * p.lock_rate * p.t_lock_tail {
                        rate_fb.max(0.0)
                    } else {
                        rate_fb
                    };
                }
                let (t_cmd, cap) = if axle_law {
                    let t = t_on_blend + fb + damp;
                    (t, t.max(0.0))
                } else {
                    controlling_torque(c.t_e, p.driveline.j_e, r.dw_e, fb + damp, dir)
                };
                // a power-on downshift's off-going clutch keeps T_off,min (§4.3) while the
                // engine runs up: its film stays closed for the end of the run-up, where it
                // takes the engine's torque (open, on the physical hydraulics its film closed
                // late and its torque rose 95 N.m in 20 ms)
                let cap = if self.kind == Kind::DownOn {
                    cap.max(DN_OFF_MIN * c.t_drv.max(0.0))
                } else {
                    cap
                };
                o.p_set[ctl] = p_of(cap);
                o.t_ff[ctl] = t_ff;
                o.p_ff[ctl] = p_ff;
                o.p_fb[ctl] = o.p_set[ctl] - p_ff;
                o.scheduled = Some(ctl);
                o.t_ax_ref = if ctl == on { r_b * t_cmd } else { r_a * t_cmd };
                let other_c = other(ctl);
                o.p_set[other_c] = if self.kind == Kind::DownOn {
                    p_on_fill.unwrap_or(g_on.p_kp)
                } else if matches!(self.kind, Kind::UpOff | Kind::UpOn) && self.from != 0 {
                    // the released off-going clutch of an upshift drains at once: at standby
                    // its film, squeezed from the lock, drags against the on-coming clutch at
                    // the full upshift slip (on the physical hydraulics the proportional
                    // valve's exhaust, barely open at standby, retracted K1 over 0.6 s and
                    // its drag of -15 N.m at the phase start gave a jerk pair of -12/+15 m/s3)
                    0.0
                } else {
                    sb[other_c]
                };
                // engine torque: spark reduction on power-on upshifts, blip on downshifts
                match self.kind {
                    Kind::UpOn | Kind::UpOff => {
                        // T_e,ff = T_on* + J_e dω_e*/dt, ΔT_red = T_drv − T_e,ff
                        let ff = if axle_law {
                            (c.t_drv - t_on_blend - p.driveline.j_e * r.dw_e).max(0.0)
                        } else {
                            (-p.driveline.j_e * r.dw_e).max(0.0)
                        };
                        // (power-on only; near the lock the spark gives back what the engine
                        // decelerates faster than its reference, `Params::k_lock_spark`)
                        let ff = if self.kind != Kind::UpOn {
                            0.0
                        } else if slip_on.abs() < LOCK_APPROACH_SLIP {
                            ff + p.k_lock_spark * p.driveline.j_e * (c.dw_e - r.dw_e).min(0.0)
                        } else {
                            ff
                        };
                        self.t_red = spark_reduction(p.kp_sp, c.w_e, r.w_e, ff, c.t_red_max);
                        // the throttle takes the engine's share of the inertia torque that
                        // exceeds UP_ON_SPARK_KEEP of the spark's authority, UP_ON_TH_LEAD
                        // ahead (plate, manifold); the spark's feedforward above sees the
                        // torque it took in T̂_e at MBT and its speed loop closes the rest
                        if self.t_th_auth > 0.0 {
                            // (closing UP_ON_TH_LEAD ahead, reopening UP_ON_TH_REOPEN ahead: the
                            // manifold refills slower than it empties, and an engine whose
                            // torque came back late at the profile's end was pulled through the
                            // lock at 100-300 rad/s²)
                            let i_at = |t: f64| {
                                let r = self.speed_reference(p, self.t_phase + t, r_b, c);
                                self.spark_share * (-p.driveline.j_e * r.dw_e).max(0.0)
                            };
                            // (a major cut, its slip loop's integrator held, reopens later:
                            // reopened 110 ms ahead, the spark saturated while the manifold
                            // refilled early, and the clutch took the rest, O 0.18)
                            let reopen = if self.th_major {
                                UP_ON_TH_REOPEN_MAJOR
                            } else {
                                UP_ON_TH_REOPEN
                            };
                            let i_ahead = i_at(UP_ON_TH_LEAD).min(i_at(reopen));
                            // (the spark's authority falls with the indicated torque the
                            // throttle takes: cut + k (T_red,max,free − k_σ cut) = share·I)
                            let k_sigma = 1.0 - p.engine.spark_efficiency(p.spark_retard_max);
                            let keep = UP_ON_SPARK_KEEP * c.t_red_max_free.max(0.0);
                            o.t_th_cut = ((i_ahead - keep) / (1.0 - UP_ON_SPARK_KEEP * k_sigma))
                                .clamp(0.0, self.t_th_auth);
                        }
                        // a coast upshift's engine runs down on its drag faster than the
                        // profile asks where the clutch has nothing left to give (the tail's
                        // approach, 15 rad/s² against 150-250 of drag): the throttle takes
                        // the drag away (engine-torque intervention), so that the clutch
                        // locks with neither the engine's deceleration nor its drag to stop
                        // (a cascade: the engine torque the profile needs UP_OFF_LEAD ahead
                        // (the manifold lags the throttle), with a speed loop, and
                        // UP_OFF_T_CLUTCH left for the clutch to control; the throttle
                        // integrates the shortfall of T̂_e, which follows the manifold; the
                        // rev-match PI on the speed alone, 1 N.m per rad/s, let the engine
                        // fall 210 rpm under a 4-5's new gear)
                        if self.coast_upshift() {
                            let ahead = self.speed_reference(p, self.t_phase + UP_OFF_LEAD, r_b, c);
                            let t_req = p.driveline.j_e
                                * (ahead.dw_e + UP_OFF_KW * (r.w_e - c.w_e))
                                + UP_OFF_T_CLUTCH;
                            let a = self.pi_th.integ + UP_OFF_KT * (t_req - c.t_e) * h;
                            self.pi_th.integ = a.clamp(0.0, UP_OFF_ALPHA_MAX);
                            o.d_alpha = self.pi_th.integ;
                        }
                    }
                    Kind::DownOn | Kind::DownOff => {
                        self.t_red = 0.0;
                        o.d_alpha =
                            self.pi_th
                                .update(p.kp_th, p.ki_th, r.w_e - c.w_e, 0.0, 0.5, h, false);
                    }
                    Kind::Launch => {}
                }
                let done = match self.kind {
                    Kind::DownOn => c.w_e - r_b * c.w_out_f > -p.dw_m && self.filled,
                    // open loop (E2): the profile ends at t_ip and the lock-up ramp closes
                    _ if !p.fb_enable && self.from != 0 => self.t_phase >= self.t_ip,
                    // a tip-in during a coast downshift drives the engine past the new gear's
                    // speed, where the on-coming clutch (acting to pull the engine up) would
                    // only let go: it closes instead (lock-up ramp), catching the engine
                    Kind::DownOff if self.from != 0 && slip_on > p.dw_flare => true,
                    // a coast upshift whose new gear's shaft, decelerating with the braked
                    // car, has reached idle ends here: the lock-up ramp's own idle check then
                    // hands the drive to launch control (braking in 20 °C oil, a 2-3 at 29 km/h
                    // never locked, its slip held at 4-6 rad/s while the spark retard ran the
                    // engine down with 3rd's shaft to the 650 rpm stall interlock I5)
                    _ if self.coast_upshift() && below_idle(p, c, self.to, on) => true,
                    // upshift: the lock-up tail runs to its end before the lock-up ramp
                    // (which would close the last rad/s open loop, at 40-60 rad/s²), unless
                    // the clutch has stuck already
                    _ if self.upshift() => {
                        let near = self.lock_db.update(slip_on.abs() < p.dw_lock, h, 0.02);
                        let stuck = self.stick_db.update(slip_on.abs() < STUCK_SLIP, h, 0.02);
                        let t_tail = if p.lock_rate > 0.0 {
                            p.t_lock_tail
                        } else {
                            0.0
                        };
                        // (a slip that hangs short of the lock after the profile, the
                        // feedforward's friction too high for the unit, is closed by the
                        // lock-up ramp: E9's first 1-2 after its friction step hung at
                        // 2.1-2.9 rad/s, just over dw_lock, for 0.44 s)
                        let hanging = self.t_phase >= self.t_ip + t_tail + LOCK_HANG
                            && slip_on.abs() < LOCK_APPROACH_SLIP;
                        stuck || near && self.t_phase >= self.t_ip + t_tail || hanging
                    }
                    _ => self.lock_db.update(slip_on.abs() < p.dw_lock, h, 0.02),
                };
                if done {
                    if self.kind == Kind::DownOn {
                        self.c_off0 = cap;
                        self.tau = 0.0;
                        // the hand-over at the synchronisation takes the shortest torque
                        // phase: the engine runs up against the released off-going clutch
                        self.t_tp = p.t_tp_min.min(p.t_tp);
                        self.enter(Phase::Torque);
                    } else {
                        let pon = o.p_set[on];
                        let d_alpha = if self.coast_upshift() { o.d_alpha } else { 0.0 };
                        self.begin_lock(pon, d_alpha);
                    }
                } else if self.t_phase > p.t_ip_max {
                    o.timeout = true;
                    // (back to the old gear if the new one never came in)
                    self.abort(c.engaged[on] == self.to);
                }
            }
            _ => {}
        }
    }

    /// I7: ABORT; `to_on` completes on the on-coming clutch, else reverts to the old gear.
    fn abort(&mut self, to_on: bool) {
        self.abort_on = to_on;
        self.filling = false;
        self.enter(Phase::Abort);
    }
}

/// Duration of a power-on upshift's torque phase [s]: the hand-over lowers the axle torque
/// by T_in (R_from − R_to), the vehicle's acceleration by Δa = T_in (R_from − R_to)/(r_w m);
/// the linear ramp's jerk Δa/t_tp is held at the design jerk `j_tp` within
/// [`t_tp_min`, `t_tp`] (a fixed `t_tp` when `j_tp` = 0). At 30 % pedal the 1-2 (Δa ≈ 1.7 m/s²)
/// takes about 0.20 s, the 3-4 and above the minimum.
#[must_use]
pub fn torque_phase_duration(p: &Params, from: Gear, to: Gear, t_in: f64) -> f64 {
    let d = &p.driveline;
    let dr = (d.ratio(from).abs() - d.ratio(to).abs()).max(0.0);
    ramp_at_design_jerk(p, t_in.max(0.0) * dr)
}

/// Duration of a ramp that changes the axle torque by `dt_ax` ≥ 0 [N·m]: the vehicle's
/// acceleration changes by Δa = dt_ax/(r_w m), the linear ramp's jerk Δa/t is held at the
/// design jerk `j_tp` within [`t_tp_min`, `t_tp`] (a fixed `t_tp` when `j_tp` = 0).
fn ramp_at_design_jerk(p: &Params, dt_ax: f64) -> f64 {
    let d = &p.driveline;
    // (NaN-safe: a NaN design jerk or mass falls back to the fixed duration)
    let usable = |x: f64| x.is_finite() && x > 0.0;
    if !usable(p.j_tp) || !usable(d.r_w * d.m) {
        return p.t_tp;
    }
    let da = dt_ax / (d.r_w * d.m);
    (da / p.j_tp).clamp(p.t_tp_min.min(p.t_tp), p.t_tp)
}

/// Duration of a coast upshift's release of the engine's drag [s]: the off-going clutch's
/// torque T_in < 0 leaves the axle (|T_in| R_from), at the design jerk like the power-on
/// torque phase ([`ramp_at_design_jerk`]).
#[must_use]
pub fn coast_release_duration(p: &Params, from: Gear, t_in: f64) -> f64 {
    ramp_at_design_jerk(p, t_in.abs() * p.driveline.ratio(from).abs())
}

/// Squeeze pressure above the kiss point for a shift of `kind` [Pa].
fn squeeze_dp(p: &Params, kind: Kind) -> f64 {
    match kind {
        Kind::DownOn => p.dp_squeeze_dn,
        Kind::DownOff => p.dp_squeeze_off,
        _ => p.dp_squeeze,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::controller::feedforward::torque_ramp;

    fn ctx_in_first() -> Ctx {
        // 1st on shaft 1 locked at 240 rad/s, 2nd preselected on shaft 2
        let w_out = 240.0 / 14.049;
        Ctx {
            w_e: 240.0,
            w_sh: [240.0, 8.319 * w_out],
            w_out,
            w_out_f: w_out,
            p_meas: [6.5 * BAR, 0.0],
            t_e: 150.0,
            t_drv: 150.0,
            t_drv_free: 150.0,
            t_red_max: 60.0,
            t_red_max_free: 60.0,
            pedal: 0.3,
            selector: 1,
            engaged: [1, 2],
            ..Ctx::default()
        }
    }

    /// Driving in 1st (`c`), the 1-2 commanded.
    fn shifting_to_second(p: &Params, c: &Ctx) -> Sequencer {
        let mut s = Sequencer {
            phase: Phase::Drive,
            gear: 1,
            ..Sequencer::default()
        };
        s.start_shift(p, c, 2);
        s
    }

    /// K2's sensor landed and squeezed: over the landing and the squeeze confirmations.
    fn k2_squeezed(p: &Params) -> f64 {
        p.clutch[1].p_kp + p.dp_land.max(SQUEEZE_SHARE * p.dp_squeeze) + 0.02 * BAR
    }

    /// The 1-2 of `shifting_to_second` run to the start of its inertia phase (the K2 fill
    /// landed and squeezed at once); returns the sequencer and the context with that pressure.
    fn in_inertia_phase(p: &Params, c: &Ctx) -> (Sequencer, Ctx) {
        let mut c = *c;
        let mut s = shifting_to_second(p, &c);
        c.p_meas[1] = k2_squeezed(p);
        let mut n = 0;
        while s.phase != Phase::Inertia && n < 5000 {
            s.tick(p, &c, &p.theta_nom);
            n += 1;
        }
        assert_eq!(
            s.phase,
            Phase::Inertia,
            "the 1-2 never reached its inertia phase"
        );
        (s, c)
    }

    /// [`in_inertia_phase`] from [`ctx_in_first`], ticked on until `t_phase` reaches `t`.
    fn inertia_phase_at(p: &Params, t: f64) -> (Sequencer, Ctx) {
        let (mut s, c) = in_inertia_phase(p, &ctx_in_first());
        while s.t_phase < t {
            s.tick(p, &c, &p.theta_nom);
        }
        (s, c)
    }

    #[test]
    fn power_on_upshift_runs_fill_torque_inertia_lock() {
        let p = Params::default();
        let th = p.theta_nom;
        let mut c = ctx_in_first();
        let mut s = shifting_to_second(&p, &c);
        assert_eq!((s.kind, s.phase), (Kind::UpOn, Phase::Fill));
        let o = s.tick(&p, &c, &th);
        // fill pulse on K2 (from the static kiss point), K1 holds k_hold T_in locked (its
        // torque model at the drum speed: the centrifugal force lowers the kiss point)
        assert!((o.p_set[1] - (p.clutch[1].p_kp + p.dp_fill)).abs() < 1.0);
        let k1 = p.clutch[0].at_speed(c.w_e);
        let dp_cf = p.clutch[0].c_cf * c.w_e * c.w_e / p.clutch[0].a_p;
        assert!(dp_cf > 0.01 * BAR && (k1.p_kp - (p.clutch[0].p_kp - dp_cf)).abs() < 1e-9);
        let hold = k1.pressure_for_locked(&th[0], p.k_hold * 150.0);
        assert!((o.p_set[0] - hold).abs() < 1.0);
        // the landing is read 120 ms in (after the pulse), the squeeze adds t_squeeze with
        // the sensor at its pressure; a reading over the kiss point during the pulse is not
        // the landing (a stroking piston's film drag)
        let mut n = 1;
        c.p_meas[1] = p.clutch[1].p_kp + 0.5 * BAR;
        while s.phase == Phase::Fill && n < 1000 {
            if n == 20 {
                c.p_meas[1] = p.clutch[1].p_kp;
            }
            if n == 120 {
                c.p_meas[1] = k2_squeezed(&p);
            }
            s.tick(&p, &c, &th);
            n += 1;
        }
        assert_eq!(s.phase, Phase::Torque);
        let t_fill = n as f64 * p.h;
        assert!((t_fill - (0.120 + p.t_squeeze)).abs() < 2.5e-3, "{t_fill}");
        // the ramp starts from what K2's film carries at the slip (the shear torque b_v Δω):
        // half-way through the torque phase it carries T_on0 + σ (T_in − T_on0)
        let slip2 = c.w_e - c.w_sh[1];
        let t_on0 = th[1].b_v * slip2.abs();
        assert!((s.t_on0 - t_on0).abs() < 1e-9 && t_on0 > 5.0, "{t_on0}");
        let mut o = s.tick(&p, &c, &th);
        // the jerk-limited duration, closed form: Δa = T_in (R_1 − R_2)/(r_w m)
        let d = &p.driveline;
        let da = 150.0 * (d.ratio(1) - d.ratio(2)) / (d.r_w * d.m);
        let t_tp = torque_phase_duration(&p, 1, 2, 150.0);
        assert!(
            (t_tp - (da / p.j_tp).clamp(p.t_tp_min, p.t_tp)).abs() < 1e-12,
            "{t_tp}"
        );
        let small = torque_phase_duration(&p, 5, 6, 50.0);
        assert!((small - p.t_tp_min).abs() < 1e-12, "{small}");
        assert_eq!(
            torque_phase_duration(
                &Params {
                    j_tp: 0.0,
                    ..p.clone()
                },
                1,
                2,
                150.0
            ),
            p.t_tp
        );
        for _ in 1..(t_tp / p.h / 2.0) as usize {
            o = s.tick(&p, &c, &th);
        }
        let sigma = torque_ramp(p.tp_shape, s.tau + p.t_on_lead / t_tp);
        assert!((o.t_ff[1] - (t_on0 + sigma * (150.0 - t_on0))).abs() < 1e-6);
        assert!((s.tau - 0.5).abs() < 0.02);
        let mut n_tp = 0;
        while s.phase == Phase::Torque && n_tp < 1000 {
            s.tick(&p, &c, &th);
            n_tp += 1;
        }
        assert_eq!(s.phase, Phase::Inertia);
        // inertia: the reference starts on the measured slip, the off-going clutch drained
        let o = s.tick(&p, &c, &th);
        assert!((o.slip_ref - (240.0 - 8.319 * c.w_out)).abs() < 0.5);
        assert_eq!(o.p_set[0], 0.0);
        // slip closes at once: the inertia phase still runs the lock-up tail to its end
        // (t_ip + t_tail), then the lock-up ramp, then DRIVE in 2nd
        c.w_e = c.w_sh[1] + 0.5;
        let mut n_ip = 1;
        while s.phase == Phase::Inertia && n_ip < 2000 {
            s.tick(&p, &c, &th);
            n_ip += 1;
        }
        assert_eq!(s.phase, Phase::Lock);
        let t_run = n_ip as f64 * p.h;
        assert!(
            (t_run - (s.t_ip + p.t_lock_tail)).abs() < 2.5e-3,
            "{t_run} vs {}",
            s.t_ip + p.t_lock_tail
        );
        for _ in 0..(p.t_lock_ramp / p.h).round() as usize + 2 {
            s.tick(&p, &c, &th);
        }
        assert_eq!((s.phase, s.gear), (Phase::Drive, 2));
    }

    #[test]
    fn the_torque_phase_is_planned_on_the_drum_torque_of_the_locked_gear_not_a_landing_dip() {
        // a hard landing's bite pulls the engine down for a few ms at the fill end (dω_e
        // −78 rad/s² where the gear's own acceleration R_1 dω_out is +12): T_in of that moment
        // (T_e − J_e dω_e) reads high; the plan takes T_e − J_e R_1 dω_out
        let p = Params::default();
        let r_1 = p.driveline.ratio(1);
        let mut c = ctx_in_first();
        c.t_e = 120.0;
        c.dw_out = 12.0 / r_1;
        c.dw_e = -78.0;
        let mut s = shifting_to_second(&p, &c);
        c.p_meas[1] = k2_squeezed(&p);
        let mut n = 0;
        while s.phase == Phase::Fill && n < 5000 {
            s.tick(&p, &c, &p.theta_nom);
            n += 1;
        }
        assert_eq!(s.phase, Phase::Torque);
        let t_gear = drum_torque(c.t_e, p.driveline.j_e, r_1 * c.dw_out);
        let planned = torque_phase_duration(&p, 1, 2, t_gear);
        let dip = torque_phase_duration(&p, 1, 2, drum_torque(c.t_e, p.driveline.j_e, c.dw_e));
        assert!((s.t_tp - planned).abs() < 1e-12, "{} vs {planned}", s.t_tp);
        // the case is one where the two differ (neither on a clamp of the duration)
        assert!(
            planned > p.t_tp_min && dip < p.t_tp && dip > planned + 0.01,
            "{planned} {dip}"
        );
    }

    #[test]
    fn inertia_phase_plan_stretches_where_the_spark_cannot_take_the_inertia_torque() {
        // the planned duration covers the profile's peak inertia torque with 90 % of the
        // retard authority plus the throttle's (UP_ON_TH_SHARE of the driver's torque, only
        // where the spark alone does not cover the peak at t_ip),
        // t = |Δ_0 − Δ_end| k_peak / (A / J_e + R_b dω_w/dt), within [t_ip, t_ip_stretch]
        let p = Params::default();
        let k_peak = 1.0 / (1.0 - p.ip_ramp);
        let r_b = p.driveline.ratio(2);
        for t_drv_free in [150.0, 10.0] {
            for (t_red_max, dw_out) in [(60.0, 0.0), (200.0, 0.0), (95.0, 8.0), (1e4, 0.0)] {
                let mut c = ctx_in_first();
                c.t_red_max = t_red_max;
                c.t_red_max_free = t_red_max;
                c.t_drv_free = t_drv_free;
                c.dw_out = dw_out;
                let (s, c) = in_inertia_phase(&p, &c);
                let delta0 = c.w_e - r_b * c.w_out_f;
                let dd = delta0 - p.lock_rate * p.t_lock_tail;
                let peak_tip = p.driveline.j_e * (dd * k_peak / p.t_ip - r_b * dw_out);
                let th = if peak_tip > 0.9 * t_red_max {
                    UP_ON_TH_SHARE * t_drv_free
                } else {
                    0.0
                };
                assert!((s.t_th_auth - th).abs() < 1e-9, "{} vs {th}", s.t_th_auth);
                let authority = 0.9 * t_red_max + th;
                let t_cover = dd * k_peak / (authority / p.driveline.j_e + r_b * dw_out);
                let expect = t_cover.clamp(p.t_ip, p.t_ip_stretch);
                assert!(
                    (s.t_ip - expect).abs() < 1e-9,
                    "{t_red_max}: {} vs {expect}",
                    s.t_ip
                );
                // the engine's share follows the plan: 1 where the authority covers the peak
                let peak =
                    p.driveline.j_e * ((delta0 - s.delta_end) * k_peak / s.t_ip - r_b * dw_out);
                let share = (authority / peak).clamp(0.0, 1.0);
                assert!((s.spark_share - share).abs() < 1e-9, "{}", s.spark_share);
                // a major cut (the slip loop's integrator held) where the spark's shortfall
                // exceeds TH_MAJOR of the peak
                let major = th > 0.0 && peak - 0.9 * t_red_max > TH_MAJOR * peak;
                assert_eq!(s.th_major, major, "{t_red_max} {t_drv_free}");
            }
        }
        // the three regimes occur (an engine with little torque for the throttle to take):
        // held at t_ip, stretched inside the band, capped
        let plan = |t_red_max: f64, t_drv_free: f64| {
            let mut c = ctx_in_first();
            c.t_red_max = t_red_max;
            c.t_drv_free = t_drv_free;
            in_inertia_phase(&p, &c).0.t_ip
        };
        assert_eq!(plan(1e4, 10.0), p.t_ip);
        assert_eq!(plan(60.0, 10.0), p.t_ip_stretch);
        let mid = plan(76.2, 10.0);
        assert!(mid > p.t_ip && mid < p.t_ip_stretch, "{mid}");
        // with the driver's 150 N.m the throttle's authority holds t_ip
        assert_eq!(plan(60.0, 150.0), p.t_ip);
    }

    #[test]
    fn a_power_on_upshift_the_spark_cannot_cover_gets_the_throttle() {
        // 60 N.m of retard authority against the 1-2's inertia torque at t_ip: the torque
        // phase prepares the plate, the inertia phase asks the throttle for the engine's
        // share of the inertia torque UP_ON_TH_LEAD ahead beyond UP_ON_SPARK_KEEP of the
        // spark's authority (scaled for the authority the cut takes from the spark), within
        // the throttle's authority; with ample spark authority none of it
        let p = Params::default();
        let th = p.theta_nom;
        for (t_red_max, wanted) in [(60.0, true), (1e4, false)] {
            let mut c = ctx_in_first();
            c.t_red_max = t_red_max;
            c.t_red_max_free = t_red_max;
            let mut s = shifting_to_second(&p, &c);
            c.p_meas[1] = k2_squeezed(&p);
            let mut prepared = false;
            for _ in 0..5000 {
                if s.phase == Phase::Inertia {
                    break;
                }
                let o = s.tick(&p, &c, &th);
                prepared |= o.th_prepare;
            }
            assert_eq!(s.phase, Phase::Inertia);
            assert_eq!(prepared, wanted, "{t_red_max}");
            let k_sigma = 1.0 - p.engine.spark_efficiency(p.spark_retard_max);
            let mut cut_max: f64 = 0.0;
            for _ in 0..200 {
                let t = s.t_phase;
                let r_b = p.driveline.ratio(2);
                let i_at = |dt: f64| {
                    let r = s.speed_reference(&p, t + p.h + dt, r_b, &c);
                    (-p.driveline.j_e * r.dw_e).max(0.0)
                };
                let reopen = if s.th_major {
                    UP_ON_TH_REOPEN_MAJOR
                } else {
                    UP_ON_TH_REOPEN
                };
                let i_ahead = i_at(UP_ON_TH_LEAD).min(i_at(reopen));
                let o = s.tick(&p, &c, &th);
                if s.phase != Phase::Inertia {
                    break;
                }
                let i_ahead = s.spark_share * i_ahead;
                let expect = if wanted {
                    ((i_ahead - UP_ON_SPARK_KEEP * t_red_max) / (1.0 - UP_ON_SPARK_KEEP * k_sigma))
                        .clamp(0.0, s.t_th_auth)
                } else {
                    0.0
                };
                assert!(
                    (o.t_th_cut - expect).abs() < 1e-9,
                    "{} vs {expect}",
                    o.t_th_cut
                );
                cut_max = cut_max.max(o.t_th_cut);
            }
            assert_eq!(cut_max > 0.0, wanted, "{cut_max}");
            assert!(cut_max <= UP_ON_TH_SHARE * c.t_drv_free + 1e-9);
        }
    }

    #[test]
    fn stuck_on_coming_clutch_ends_the_inertia_phase_without_waiting_for_the_tail() {
        // the slip closes early and the clutch sticks (|Δω| < STUCK_SLIP): the lock-up ramp
        // starts after the 20 ms debounce, not at t_ip + t_tail (it has nothing to close)
        let p = Params::default();
        let th = p.theta_nom;
        let (mut s, mut c) = in_inertia_phase(&p, &ctx_in_first());
        for _ in 0..50 {
            s.tick(&p, &c, &th);
        }
        c.w_e = c.w_sh[1] + 0.5 * STUCK_SLIP;
        let mut n = 0;
        while s.phase == Phase::Inertia && n < 1000 {
            s.tick(&p, &c, &th);
            n += 1;
        }
        assert_eq!(s.phase, Phase::Lock);
        assert!((n as f64 * p.h - 0.02).abs() < 1.5e-3, "{n}");
        assert!(0.05 + n as f64 * p.h < s.t_ip);
    }

    #[test]
    fn lock_up_tail_feeds_back_the_slip_rate() {
        // in the lock-up tail (t_ip < t < t_ip + t_tail) a slip closing faster than the tail's
        // rate v_c lowers the on-coming clutch's command by k_r J_e (dΔω/dt + v_c); at the
        // tail's own rate it adds nothing. Two sequencers, the same history, differing only
        // in the measured slip rate during the tail.
        let p = Params::default();
        let th = p.theta_nom;
        let (mut a, c) = in_inertia_phase(&p, &ctx_in_first());
        while a.t_phase < a.t_ip + 0.5 * p.t_lock_tail {
            a.tick(&p, &c, &th);
        }
        let mut b = a;
        let mut c_on_rate = c;
        c_on_rate.dw_sh[1] = c.dw_e + p.lock_rate; // dΔω/dt = −v_c
        let mut c_fast = c;
        c_fast.dw_sh[1] = c.dw_e + p.lock_rate + 40.0; // 40 rad/s² faster
        let oa = a.tick(&p, &c_on_rate, &th);
        let ob = b.tick(&p, &c_fast, &th);
        assert_eq!(a.phase, Phase::Inertia);
        assert!(oa.slip_ref > 0.0, "{}", oa.slip_ref);
        let g = p.clutch[1].at_speed(c.w_e);
        let slip = c.w_e - c.w_sh[1];
        let t_a = g.capacity(&th[1], oa.p_set[1], slip);
        let t_b = g.capacity(&th[1], ob.p_set[1], slip);
        let expect = p.k_lock_rate * p.driveline.j_e * 40.0;
        assert!(expect > 1.0);
        assert!((t_a - t_b - expect).abs() < 1e-6, "{t_a} {t_b} {expect}");
        assert_eq!(oa.t_ff[1], ob.t_ff[1]);
    }

    #[test]
    fn near_the_lock_the_spark_gives_back_what_the_engine_decelerates_too_fast() {
        // a power-on upshift within LOCK_APPROACH_SLIP of the lock: an engine decelerating
        // 50 rad/s² faster than its reference gets k_lock_spark J_e 50 N·m less spark
        // retard; at the reference's rate, or slower, or farther from the lock, nothing
        // changes. Two sequencers, the same history, differing only in the engine's rate.
        let p = Params::default();
        let th = p.theta_nom;
        let (mut a, mut c) = in_inertia_phase(&p, &ctx_in_first());
        let r_b = p.driveline.ratio(2);
        let retard = |s: &Sequencer, c: &Ctx| {
            let mut s = *s;
            s.tick(&p, c, &th);
            s.t_red
        };
        let with_rate = |c: &Ctx, dw: f64| Ctx { dw_e: dw, ..*c };
        // the engine on its reference (speed and rate of the next tick's)
        let on_reference = |a: &Sequencer, c: &mut Ctx| {
            let r = a.speed_reference(&p, a.t_phase + p.h, r_b, c);
            c.w_e = r.w_e;
            r.dw_e
        };
        for _ in 0..50 {
            on_reference(&a, &mut c);
            a.tick(&p, &c, &th);
        }
        // far from the lock: no share
        let dw_ref = on_reference(&a, &mut c);
        assert!(c.w_e - c.w_sh[1] > 2.0 * LOCK_APPROACH_SLIP);
        assert_eq!(
            retard(&a, &with_rate(&c, dw_ref)),
            retard(&a, &with_rate(&c, dw_ref - 50.0))
        );
        // near it
        while c.w_e - c.w_sh[1] > 0.5 * LOCK_APPROACH_SLIP && a.phase == Phase::Inertia {
            on_reference(&a, &mut c);
            a.tick(&p, &c, &th);
        }
        assert_eq!(a.phase, Phase::Inertia);
        let dw_ref = on_reference(&a, &mut c);
        let on_ref = retard(&a, &with_rate(&c, dw_ref));
        let fast = retard(&a, &with_rate(&c, dw_ref - 50.0));
        let slow = retard(&a, &with_rate(&c, dw_ref + 50.0));
        let expect = p.k_lock_spark * p.driveline.j_e * 50.0;
        assert!(
            expect > 1.0 && on_ref > expect && on_ref < c.t_red_max,
            "{on_ref}"
        );
        assert!(
            (on_ref - fast - expect).abs() < 1e-9,
            "{on_ref} {fast} {expect}"
        );
        assert_eq!(slow, on_ref);
    }

    #[test]
    fn at_the_phase_end_the_on_coming_clutch_takes_the_engine_s_mbt_torque_if_it_is_more() {
        // a power-on 1-2 whose throttle intervention held the driver's torque at 150 N·m
        // (the manifold before the cut): where the engine makes more at MBT now (170, the
        // manifold refilled at 2nd's lower speed), the on-coming clutch blends to that at
        // the phase's end; where it makes less (the cut still running), to the held 150
        let p = Params::default();
        let th = p.theta_nom;
        let (s, c) = inertia_phase_at(&p, p.t_ip);
        let t_ff = |t_drv: f64| {
            let mut s = s;
            s.tick(&p, &Ctx { t_drv, ..c }, &th).t_ff[1]
        };
        let (held, more, less) = (t_ff(150.0), t_ff(170.0), t_ff(130.0));
        assert!((more - held - 20.0).abs() < 1e-9, "{held} {more}");
        assert_eq!(less, held);
    }

    #[test]
    fn the_lock_up_tail_s_rate_feedback_does_not_cut_a_clutch_that_sticks() {
        // in the tail's last slip (below 2 v_c t_tail) a slip closing far faster than v_c
        // (a clutch that sticks: its slip rate jumps from -850 rad/s² to 0) may not take
        // pressure away; above it, it does (the approach is slowed)
        let p = Params::default();
        let th = p.theta_nom;
        let (s, c) = inertia_phase_at(&p, p.t_ip + 0.5 * p.t_lock_tail);
        let p_set = |slip: f64, dw_e: f64| {
            let mut s = s;
            let c = Ctx {
                w_e: c.w_sh[1] + slip,
                dw_e,
                ..c
            };
            s.tick(&p, &c, &th).p_set[1]
        };
        let small = 0.5 * p.lock_rate * p.t_lock_tail;
        assert!(p_set(small, -850.0) >= p_set(small, -p.lock_rate) - 1e-9);
        let large = 3.0;
        assert!(p_set(large, -850.0) < p_set(large, -p.lock_rate) - 0.05 * BAR);
    }

    #[test]
    fn a_slip_hanging_short_of_the_lock_after_the_tail_goes_to_the_lock_up_ramp() {
        // the engine held 3 rad/s over the on-coming shaft (above dw_lock, within
        // LOCK_APPROACH_SLIP): LOCK_HANG after the tail the lock-up ramp takes over; held at
        // 8 rad/s the inertia phase goes on
        let p = Params::default();
        let th = p.theta_nom;
        let (s0, c0) = in_inertia_phase(&p, &ctx_in_first());
        let run = |slip: f64| {
            let mut s = s0;
            let c = Ctx {
                w_e: c0.w_sh[1] + slip,
                ..c0
            };
            let end = p.t_ip + p.t_lock_tail + LOCK_HANG + 0.1;
            while s.t_phase < end && s.phase == Phase::Inertia {
                s.tick(&p, &c, &th);
            }
            s.phase
        };
        assert!(3.0 > p.dw_lock && 3.0 < LOCK_APPROACH_SLIP);
        assert_eq!(run(3.0), Phase::Lock);
        assert_eq!(run(8.0), Phase::Inertia);
    }

    #[test]
    fn inertia_phase_clutch_gives_way_where_the_spark_cannot_add_torque() {
        // 1-2 power-on upshift with the vehicle accelerating (R_2 dω_w/dt = 100 rad/s²):
        // near the phase end the reference has the engine accelerate, the spark has no
        // authority left (it only retards), so the on-coming clutch must leave the engine
        // T_drv − T_on = J_e dω_e*/dt, (2.7) with the engine at MBT
        let p = Params::default();
        let th = p.theta_nom;
        let mut c = ctx_in_first();
        c.dw_out = 100.0 / p.driveline.ratio(2);
        let (mut s, c) = in_inertia_phase(&p, &c);
        let (mut capped, mut prev) = (0, None::<f64>);
        while s.t_phase < p.t_ip - 2.0 * p.h {
            let o = s.tick(&p, &c, &th);
            if let Some(w_prev) = prev {
                // dω_e*/dt from the reference (ω̂_w held: only the slip reference moves)
                let dw_ref = p.driveline.ratio(2) * c.dw_out + (o.w_e_ref - w_prev) / p.h;
                let limit = c.t_drv - p.driveline.j_e * dw_ref;
                // (1 N·m: the backward difference of the reference lags its curvature)
                assert!(
                    o.t_ff[1] <= limit + 1.0,
                    "{} {} {}",
                    s.t_phase,
                    o.t_ff[1],
                    limit
                );
                if dw_ref > 0.0 && (o.t_ff[1] - limit).abs() < 1.0 {
                    capped += 1;
                }
            }
            prev = Some(o.w_e_ref);
        }
        // the lock-up tail (the last ~15 % of the phase) has the engine accelerating
        assert!(capped as f64 * p.h > 0.03, "{capped}");
    }

    #[test]
    fn a_launch_fill_waits_for_an_engine_near_the_stall_speed() {
        // a tip-in at a standstill with the idling engine sagged to 675 rpm (cold packs'
        // drag): the launch clutch stays short of its kiss point, so the stall interlock
        // I5 (650 rpm and a set pressure over P_kp + 0.2 bar) cannot trip on the fill's hold;
        // once the engine runs 50 rpm over 650 the fill starts with that hold
        let p = Params::default();
        let th = p.theta_nom;
        let kp = p.clutch[0].p_kp;
        let c = Ctx {
            w_e: STALL_SPEED + 0.5 * LAUNCH_FILL_MARGIN,
            p_meas: [kp - 0.1 * BAR, 0.0],
            t_e: 20.0,
            t_drv: 20.0,
            t_drv_free: 20.0,
            pedal: 0.3,
            selector: 1,
            engaged: [1, 2],
            ..Ctx::default()
        };
        let mut s = Sequencer {
            phase: Phase::Launch,
            gear: 1,
            launch_mode: LaunchMode::Creep,
            ..Sequencer::default()
        };
        for _ in 0..5 {
            let o = s.tick(&p, &c, &th);
            assert!(o.p_set[0] < kp, "{} vs P_kp {kp}", o.p_set[0]);
            assert!(!crate::controller::interlocks::stall_risk(
                c.w_e,
                o.p_set,
                [kp, p.clutch[1].p_kp]
            ));
        }
        let warm = Ctx {
            w_e: STALL_SPEED + 1.5 * LAUNCH_FILL_MARGIN,
            ..c
        };
        let o = s.tick(&p, &warm, &th);
        assert!(
            (o.p_set[0] - (kp + p.dp_fill_hold)).abs() < 1e-9,
            "{}",
            o.p_set[0]
        );
    }

    #[test]
    fn launch_lock_is_seen_on_the_measured_clutch_slip() {
        // closing the launch: the clutch has stuck (engine = input shaft) while the output
        // observer is 6 rad/s (at the engine) off the measured output speed
        let p = Params::default();
        let th = p.theta_nom;
        let r_g = p.driveline.ratio(1);
        let mut s = Sequencer {
            phase: Phase::Launch,
            gear: 1,
            launch_mode: LaunchMode::Close,
            slip0: 20.0,
            t_launch: 1.0,
            ..Sequencer::default()
        };
        let c = Ctx {
            w_e: 200.0,
            w_sh: [200.0, 200.0 * 8.319 / r_g],
            w_out: 200.0 / r_g,
            w_out_f: 194.0 / r_g,
            dw_out: 100.0 / r_g,
            p_meas: [5.0 * BAR, 0.0],
            t_e: 150.0,
            t_drv: 150.0,
            t_drv_free: 150.0,
            pedal: 0.3,
            selector: 1,
            engaged: [1, 2],
            ..Ctx::default()
        };
        let mut n = 0;
        while s.phase == Phase::Launch && n < 100 {
            s.tick(&p, &c, &th);
            n += 1;
        }
        // the 20 ms debounce and one period
        assert_eq!(s.phase, Phase::Lock, "after {n} periods");
        assert!(n <= 22, "{n} periods");
    }

    #[test]
    fn power_on_downshift_hands_over_in_the_shortest_torque_phase() {
        // a sequencer in a power-on 3-2's inertia phase at the synchronisation, never through
        // an upshift before (its torque-phase duration still the default 0): the hand-over
        // takes t_tp_min and ends within it
        let p = Params::default();
        let th = p.theta_nom;
        let w_out = 400.0 / 8.319;
        let c = Ctx {
            w_e: 400.0,
            w_sh: [5.275 * w_out, 400.0],
            w_out,
            w_out_f: w_out,
            p_meas: [3.0 * BAR, 2.0 * BAR],
            t_e: 200.0,
            t_drv: 200.0,
            t_drv_free: 200.0,
            pedal: 1.0,
            selector: 1,
            engaged: [3, 2],
            ..Ctx::default()
        };
        let mut s = Sequencer {
            phase: Phase::Inertia,
            kind: Kind::DownOn,
            gear: 3,
            from: 3,
            to: 2,
            filled: true,
            ..Sequencer::default()
        };
        assert_eq!(s.t_tp, 0.0);
        s.tick(&p, &c, &th);
        assert_eq!((s.phase, s.t_tp), (Phase::Torque, p.t_tp_min));
        let mut n = 0;
        while s.phase == Phase::Torque && n < 1000 {
            let o = s.tick(&p, &c, &th);
            assert!(o.p_set.iter().all(|x| x.is_finite()));
            n += 1;
        }
        assert_eq!(s.phase, Phase::Lock);
        assert!((n as f64 * p.h - p.t_tp_min).abs() <= 2.0 * p.h, "{n}");
    }

    #[test]
    fn power_on_downshift_confirms_the_touch_at_the_kiss_point_at_drum_speed() {
        // 4→3 at 5000 rpm: K1 fills in the inertia phase. Its stroking chamber reads
        // (F_rs + F_seal − F_cf)/A_p, at the kiss point P_kp(ω_e) + F_seal/A_p, which at this
        // speed is ~0.5 bar below P_kp: the touch is confirmed from P_kp(ω_e) + 0.03 bar
        let p = Params::default();
        let th = p.theta_nom;
        let w_e = 524.0;
        let p_kp_w = p.clutch[0].at_speed(w_e).p_kp;
        assert!(p_kp_w + 0.05 * BAR < p.clutch[0].p_kp - 0.1 * BAR);
        let confirmed = |p_meas: f64| {
            let c = Ctx {
                w_e,
                dw_e: 200.0,
                w_sh: [w_e + 20.0, w_e],
                w_out: 50.0,
                w_out_f: 50.0,
                p_meas: [p_meas, 8.0 * BAR],
                t_e: 250.0,
                t_drv: 250.0,
                t_drv_free: 250.0,
                pedal: 1.0,
                selector: 1,
                engaged: [3, 4],
                ..Ctx::default()
            };
            let mut s = Sequencer {
                phase: Phase::Inertia,
                kind: Kind::DownOn,
                gear: 4,
                from: 4,
                to: 3,
                filling: true,
                t_fill: p.t_fill,
                t_kiss: -1.0,
                ..Sequencer::default()
            };
            s.tick(&p, &c, &th);
            s.t_kiss >= 0.0
        };
        assert!(confirmed(p_kp_w + 0.05 * BAR));
        assert!(!confirmed(p_kp_w));
    }

    #[test]
    fn coast_downshift_opens_the_off_going_clutch_at_once() {
        let p = Params::default();
        let th = p.theta_nom;
        // 3rd on shaft 1 at 900 rpm coasting, 2nd preselected
        let w_out = 94.2 / 5.275;
        let c = Ctx {
            w_e: 94.2,
            w_sh: [94.2, 8.319 * w_out],
            w_out,
            w_out_f: w_out,
            p_meas: [6.5 * BAR, 0.0],
            t_e: -20.0,
            t_drv: -20.0,
            t_drv_free: -20.0,
            selector: 1,
            engaged: [3, 2],
            ..Ctx::default()
        };
        let mut s = Sequencer {
            phase: Phase::Drive,
            gear: 3,
            ..Sequencer::default()
        };
        s.start_shift(&p, &c, 2);
        assert_eq!(s.kind, Kind::DownOff);
        let o = s.tick(&p, &c, &th);
        assert_eq!(o.p_set[0], standby_at(&p, c.w_e)[0]);
        assert!(o.p_set[1] > p.clutch[1].p_kp);
    }

    /// Coasting in 4th at 4200 rpm (shaft 2 locked, the engine's drag -35 N·m, pedal
    /// released), 5th preselected on shaft 1.
    fn ctx_coasting_in_fourth(p: &Params) -> Ctx {
        let w_e = 4200.0 * RPM_TEST;
        let w_out = w_e / p.driveline.ratio(4);
        Ctx {
            w_e,
            w_sh: [p.driveline.ratio(5) * w_out, w_e],
            w_out,
            w_out_f: w_out,
            p_meas: [0.0, 6.0 * BAR],
            t_e: -35.0,
            t_drv: -35.0,
            t_drv_free: -35.0,
            t_red_max: 0.0,
            t_red_max_free: 0.0,
            engaged: [5, 4],
            selector: 1,
            ..Ctx::default()
        }
    }

    const RPM_TEST: f64 = std::f64::consts::PI / 30.0;

    #[test]
    fn a_coasting_drive_holds_the_coast_torque_and_a_tip_in_restores_the_full_hold() {
        let p = Params::default();
        let th = p.theta_nom;
        let full = hold_pressure(&p, &p.clutch[1], &th[1]);
        let mut s = Sequencer {
            phase: Phase::Drive,
            gear: 4,
            p_prev: [0.0, full],
            ..Sequencer::default()
        };
        // coasting with a preselection running: K2 (4th) falls to k_res x 60 N.m at once
        let mut c = Ctx {
            coast_hold: true,
            ..ctx_coasting_in_fourth(&p)
        };
        let o = s.tick(&p, &c, &th);
        let coast = coast_hold_pressure(&p, &p.clutch[1], &th[1], -35.0);
        let t_in = drum_torque(c.t_e, p.driveline.j_e, c.dw_e);
        assert!((o.p_set[1] - coast_hold_pressure(&p, &p.clutch[1], &th[1], t_in)).abs() < 1.0);
        assert!((coast - p.clutch[1].pressure_for_locked(&th[1], p.k_res * 60.0)).abs() < 1e-9);
        assert!(
            o.p_set[1] < full - 2.0 * BAR,
            "{} against {full}",
            o.p_set[1]
        );
        // its capacity still holds the drag with the margin
        assert!(p.clutch[1].pressure_for_locked(&th[1], 35.0 * p.k_res) <= o.p_set[1]);
        // the pedal pressed (the caller clears coast_hold): back to the full hold at dp_rate
        c.coast_hold = false;
        let mut last = o.p_set[1];
        for _ in 0..200 {
            let o = s.tick(&p, &c, &th);
            assert!(o.p_set[1] - last <= p.dp_rate * p.h + 1e-6);
            last = o.p_set[1];
        }
        assert!((last - full).abs() < 1.0, "{last} against {full}");
    }

    #[test]
    fn a_coast_downshift_braking_to_a_stop_is_skipped_where_the_new_gear_would_not_drive() {
        let p = Params::default();
        let r2 = p.driveline.ratio(2);
        // braking in 3rd at 20 km/h: 2nd's shaft at 142 rad/s, 2nd's idle margin then lasts
        // `t` s at the deceleration that gives it
        let w_out = 17.05;
        let margin = r2 * w_out - p.w_idle;
        let braking = |t: f64, pedal: f64| Ctx {
            w_out,
            dw_out: -margin / (r2 * t),
            pedal,
            ..Ctx::default()
        };
        assert!(!coast_downshift_worthwhile(
            &p,
            &braking(0.9 * T_NEW_GEAR_MIN, 0.0),
            2
        ));
        assert!(coast_downshift_worthwhile(
            &p,
            &braking(1.1 * T_NEW_GEAR_MIN, 0.0),
            2
        ));
        // gentle coasting, the pedal pressed, or not decelerating: always worth it
        assert!(coast_downshift_worthwhile(&p, &braking(4.0, 0.0), 2));
        assert!(coast_downshift_worthwhile(&p, &braking(0.5, 0.2), 2));
        let rolling = Ctx {
            w_out,
            dw_out: 0.5,
            ..Ctx::default()
        };
        assert!(coast_downshift_worthwhile(&p, &rolling, 2));
        // the same deceleration leaves 1st (a higher ratio) more time than 2nd
        let c = braking(0.9 * T_NEW_GEAR_MIN, 0.0);
        assert!(coast_downshift_worthwhile(&p, &c, 1));
    }

    #[test]
    fn a_coast_upshift_ends_when_its_new_gear_reaches_idle() {
        // coasting 4-5 in its inertia phase, braking: once 5th's shaft falls to idle with the
        // pedal released the shift stops waiting for a lock (whose spark retard would run the
        // engine down with that shaft to the stall interlock): lock-up ramp, then the drive
        // in 5th at the next period, where the drive falls back to launch control
        let p = Params::default();
        let th = p.theta_nom;
        let mut c = ctx_coasting_in_fourth(&p);
        let mut s = Sequencer {
            phase: Phase::Drive,
            gear: 4,
            ..Sequencer::default()
        };
        s.start_shift(&p, &c, 5);
        c.p_meas[0] = p.clutch[0].p_kp + p.dp_land + 0.02 * BAR;
        let mut n = 0;
        while s.phase != Phase::Inertia && n < 2000 {
            s.tick(&p, &c, &th);
            n += 1;
        }
        assert_eq!(s.phase, Phase::Inertia);
        // above idle, 5 rad/s of slip: the inertia phase goes on
        c.w_sh[0] = p.w_idle + 20.0;
        c.w_e = c.w_sh[0] + 5.0;
        s.tick(&p, &c, &th);
        assert_eq!(s.phase, Phase::Inertia);
        // 5th's shaft at idle, the same slip
        c.w_sh[0] = p.w_idle - 1.0;
        c.w_e = c.w_sh[0] + 5.0;
        s.tick(&p, &c, &th);
        assert_eq!(s.phase, Phase::Lock);
        s.tick(&p, &c, &th);
        assert_eq!((s.phase, s.gear), (Phase::Drive, 5));
    }

    #[test]
    fn coast_upshift_releases_the_drag_along_a_ramp_then_runs_down_with_the_throttle_intervention()
    {
        let p = Params::default();
        let th = p.theta_nom;
        let mut c = ctx_coasting_in_fourth(&p);
        let mut s = Sequencer {
            phase: Phase::Drive,
            gear: 4,
            ..Sequencer::default()
        };
        s.start_shift(&p, &c, 5);
        assert_eq!((s.kind, s.phase), (Kind::UpOff, Phase::Fill));
        let t_tp = s.t_tp;
        assert!((t_tp - coast_release_duration(&p, 4, s.c_off0)).abs() < 1e-12);
        assert!(t_tp >= p.t_tp_min.min(p.t_tp) - 1e-12 && t_tp <= p.t_tp + 1e-12);
        assert!((s.c_off0 - 35.0).abs() < 1e-9, "{}", s.c_off0);
        // K1 lands (over its landing confirmation) after the fill time, before the release
        // of the drag has ended; K2's pressure ramps down monotonically from the shift's start
        // to 0 at t_tp, through the fill and the release phase, where K1 waits at its kiss
        // point at drum speed (below the static one)
        c.p_meas[0] = p.clutch[0].p_kp + p.dp_land + 0.02 * BAR;
        let kiss_at_speed = p.clutch[0].at_speed(c.w_e).p_kp;
        assert!(kiss_at_speed < p.clutch[0].p_kp);
        let (mut prev, mut ticks, mut released) = (f64::INFINITY, 0, false);
        let mut t_off = f64::NAN;
        while s.phase != Phase::Inertia && ticks < 2000 {
            let o = s.tick(&p, &c, &th);
            ticks += 1;
            if s.phase == Phase::Inertia {
                break;
            }
            assert!(o.p_set[1] <= prev + 1e-9, "{} after {prev}", o.p_set[1]);
            prev = o.p_set[1];
            t_off = o.t_ff[1];
            if s.phase == Phase::Torque {
                released = true;
                assert!((o.p_set[0] - kiss_at_speed).abs() < 1e-9);
                assert_eq!(o.scheduled, Some(1));
            }
        }
        assert!(released, "K1 landed after the release: no release phase");
        assert_eq!(s.phase, Phase::Inertia);
        // (the drag K2 is left with one period before the end: the ramp's last step)
        assert!(t_off <= 0.0 && -t_off < 0.01 * s.c_off0, "{t_off}");
        let t_ramp = f64::from(ticks) * p.h;
        assert!((t_ramp - t_tp).abs() <= 2.0 * p.h, "{t_ramp} vs {t_tp}");
        // the engine falls under the reference on its drag: the throttle opens
        let mut d_alpha = 0.0;
        for _ in 0..50 {
            let r = s.speed_reference(&p, s.t_phase, p.driveline.ratio(5), &c);
            c.w_e = r.w_e - 5.0;
            let o = s.tick(&p, &c, &th);
            assert!(
                o.d_alpha >= d_alpha - 1e-12,
                "{} after {d_alpha}",
                o.d_alpha
            );
            d_alpha = o.d_alpha;
        }
        assert!(d_alpha > 0.0);
        // locked on 5th: the lock-up ramp takes the throttle addition out along the ramp
        c.w_e = c.w_sh[0];
        let mut n = 0;
        while s.phase == Phase::Inertia && n < 2000 {
            s.tick(&p, &c, &th);
            n += 1;
        }
        assert_eq!(s.phase, Phase::Lock);
        let a0 = s.d_alpha0;
        assert!(a0 > 0.0);
        let o = s.tick(&p, &c, &th);
        let a = (s.t_phase / p.t_lock_ramp).min(1.0);
        assert!((o.d_alpha - a0 * (1.0 - a)).abs() < 1e-12);
        let mut last = o.d_alpha;
        while s.phase == Phase::Lock {
            let o = s.tick(&p, &c, &th);
            assert!(o.d_alpha <= last + 1e-12);
            last = o.d_alpha;
        }
        assert!(last.abs() < 1e-9, "{last}");
        assert_eq!((s.phase, s.gear), (Phase::Drive, 5));
    }
}

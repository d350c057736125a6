//! DctController: the integrated transmission controller (estimation-and-control §4, §5).
//!
//! Pure controller code, independent of the FMI layer and of the plant: `src/fmus/controller.rs`
//! binds it to the variable store. One file per concern:
//! - [`filters`]: SVF speeds/accelerations (§3.4), low-pass, rate limits, ramps;
//! - [`model`]: simplified powertrain and static friction model (§2), friction seam θ;
//! - [`engine_model`]: T̂_e from manifold pressure and speed, MBT and spark map (§4.4 b);
//! - [`calibration`]: pressure→current maps and pressure loops (§5.2);
//! - [`schedule`]: shift schedule (§4.8); [`preselection`]: preselection and forks (§4.7);
//! - [`sequencer`]: shift phases (§4.2, §4.3), [`feedforward`], [`feedback`] (§4.4);
//! - [`launch`]: creep and launch (§4.10); [`interlocks`]: limits and interlocks (§4.9).
//!
//! Timing (§4.1, §5): 1 ms tasks at every 1 ms tick counted from the start time, the
//! schedule every 10 ms; the sensors read at a communication point act in the following
//! step and the outputs are held between ticks (no direct feedthrough).

pub mod adaptation;
pub mod calibration;
pub mod engine_model;
pub mod feedback;
pub mod feedforward;
pub mod fill_adapt;
pub mod filters;
pub mod interlocks;
pub mod launch;
pub mod model;
pub mod params;
pub mod persist;
pub mod plausibility;
pub mod preselection;
pub mod schedule;
pub mod sequencer;

use crate::persist_fields;
use calibration::{clutch_current, cooling_current, line_current, PressureLoop};
use feedback::Pi;
use feedforward::standby_at;
use filters::{rate_limit, Debounce, OutputObserver, Svf, SvfCoeffs};
use model::{shaft_of, Gear};
use params::{Params, BAR, RPM};
use persist::{Cursor, Persist};
use preselection::{
    gears_from_positions, next_preselection, upshift_pending, upshift_soon, ForkManager,
    Preselector,
};
use schedule::{Schedule, ScheduleInputs};
use sequencer::{Ctx, Phase, Sequencer};

/// Sensor inputs (plant outputs of interface.md).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Sensors {
    pub w_e: f64,
    pub w_in: [f64; 2],
    pub w_out: f64,
    pub p_c: [f64; 2],
    pub p_line: f64,
    pub p_man: f64,
    pub x_fork: [f64; 4],
    pub oil_t: f64,
    /// A sensor sits at or beyond its declared range (set by the binding).
    pub range_fault: bool,
}

/// Driver / scenario inputs.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Driver {
    pub pedal: f64,
    pub brake: f64,
    pub selector: i32,
    pub tip: i32,
    pub shift_force: i32,
}

/// Actuator commands (plant inputs of interface.md).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Commands {
    pub throttle: f64,
    pub spark_adv: f64,
    pub i_clutch: [f64; 2],
    pub i_line: f64,
    pub i_cool: f64,
    pub valves: [bool; 4],
    pub mux: bool,
}
persist_fields!(Commands {
    throttle,
    spark_adv,
    i_clutch,
    i_line,
    i_cool,
    valves,
    mux
});

/// Diagnostic outputs (§5.3).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Diagnostics {
    pub gear_cur: i32,
    pub gear_tgt: i32,
    pub gear_presel: i32,
    pub phase: i32,
    pub shift_id: i32,
    pub gear_sh: [i32; 2],
    pub fault: i32,
    pub slip_ref: f64,
    pub w_eng_ref: f64,
    pub t_ax_ref: f64,
    pub t_ff: [f64; 2],
    pub p_ff: [f64; 2],
    pub p_fb: [f64; 2],
    pub p_cmd: [f64; 2],
    pub p_cmd_line: f64,
    pub t_e_est: f64,
    pub t_red: f64,
    pub acc_eng: f64,
    pub acc_in: [f64; 2],
    pub acc_out: f64,
    pub v_veh: f64,
    /// Learned kiss points (static) and fill pulses at the oil temperature, and the fills
    /// learned from / rejected per clutch (§4.11).
    pub kp_hat: [f64; 2],
    pub t_pulse: [f64; 2],
    pub fill_learned: [u32; 2],
    pub fill_rejected: [u32; 2],
    /// Learned valve gain factors of N215/N216 (§4.11, [`calibration::PressureLoop`]).
    pub valve_gain: [f64; 2],
}
persist_fields!(Diagnostics {
    gear_cur,
    gear_tgt,
    gear_presel,
    phase,
    shift_id,
    gear_sh,
    fault,
    slip_ref,
    w_eng_ref,
    t_ax_ref,
    t_ff,
    p_ff,
    p_fb,
    p_cmd,
    p_cmd_line,
    t_e_est,
    t_red,
    acc_eng,
    acc_in,
    acc_out,
    v_veh,
    kp_hat,
    t_pulse,
    fill_learned,
    fill_rejected,
    valve_gain
});

#[derive(Debug, Clone, PartialEq, Default)]
pub struct Controller {
    pub started: bool,
    pub ticks: u64,
    pub svf: [Svf; 4],
    /// Output-speed observer for the references (model (2.2) + disturbance state).
    pub obs: OutputObserver,
    pub sched: Schedule,
    pub presel: Preselector,
    pub forks: ForkManager,
    pub seq: Sequencer,
    pub pi_idle: Pi,
    pub ploop: [PressureLoop; 3],
    pub p_cmd: [f64; 2],
    pub retard: f64,
    pub t_ig_lag: f64,
    pub fault: i32,
    pub i6: [Debounce; 2],
    pub target: Gear,
    /// Time since the last shift stopped using the other shaft: since its lock began (or
    /// since an abort ended) [s]; the §4.7 settle before the next preselection.
    pub t_settle: f64,
    pub last_shift_id: i32,
    pub tip_prev: i32,
    /// Tip-out dashpot: the driver's throttle (pedal map and idle floor) last period [rad]
    /// and T̂_e at MBT then [N·m].
    pub alpha_drv: f64,
    pub t_drv_prev: f64,
    /// The dashpot held the throttle over the driver's last period: a shift waits for the end
    /// of the tip-out.
    pub dashpot: bool,
    /// The pedal last period (the dashpot acts on a falling pedal).
    pub pedal_prev: f64,
    /// A power-on upshift's throttle intervention (`SeqOut::t_th_cut`, `th_prepare`): the
    /// manifold pressure and the pedal held from before it [Pa, -], and the time the hold
    /// lasts after the intervention ends (the manifold refilling) [s].
    pub p_man_free: f64,
    pub pedal_free: f64,
    pub th_hold: f64,
    pub out: Commands,
    pub diag: Diagnostics,
    /// Fill and kiss-point adaptation (§4.11): the learned tables and the running fill
    /// observations (FMU state).
    pub fill: fill_adapt::FillAdapt,
    /// Friction set per clutch from the online estimator (§4.6; `None`: θ_nom). Set by the
    /// caller before each tick from [`adaptation::Adaptation::tick`]; not part of the saved
    /// state (the estimator's state is, and it recomputes this every tick).
    pub theta_adapt: [Option<model::FrictionParams>; 2],
    /// Friction-surface temperature per clutch [K] at which the film's shear torque is taken
    /// ([`model::FrictionParams::at_surface`]): set by the caller before each tick from the
    /// estimator's thermal model (`est_T_surf_K*`); NaN or 0 (no estimator): the sump
    /// temperature.
    /// Not part of the saved state (recomputed every tick, as `theta_adapt`).
    pub t_surf: [f64; 2],
    /// Model-based sensor plausibility and its limp home ([`plausibility`]).
    pub plaus: plausibility::Plausibility,
}
persist_fields!(Controller {
    started,
    ticks,
    svf,
    obs,
    sched,
    presel,
    forks,
    seq,
    pi_idle,
    ploop,
    p_cmd,
    retard,
    t_ig_lag,
    fault,
    i6,
    target,
    t_settle,
    last_shift_id,
    tip_prev,
    alpha_drv,
    t_drv_prev,
    dashpot,
    pedal_prev,
    p_man_free,
    pedal_free,
    th_hold,
    out,
    diag,
    fill,
    plaus
} skip {
    theta_adapt,
    t_surf
});

/// A power-on upshift's throttle intervention [R]: the manifold pressure the plate prepares
/// for during the torque phase, as a share of the driver's [-]; how long the driver's
/// manifold pressure stays held after the intervention (the plate reopening at 600 °/s and the
/// manifold refilling) [s]; the pedal move that ends the hold [-].
const TH_PREPARE: f64 = 0.97;
const TH_REFILL: f64 = 0.25;
const TH_PEDAL_MOVE: f64 = 0.1;
/// Fork travel toward its gear past which the synchronizer's ring has indexed [m] [R]
/// (blocked at 3 mm, indexed at 4.5 mm).
const X_RING_INDEXED: f64 = 4.0e-3;
/// Pedal below which a drive with no engine torque counts as coasting (the coast hold).
const COAST_PEDAL: f64 = 0.02;

/// Bandwidth of the output-speed observer [rad/s]: well below the driveline shuffle mode
/// (≈ 12–20 Hz), so that the speed references do not feed it back.
const OBSERVER_W: f64 = 5.0;

/// Tip-out dashpot: the fastest fall of the engine's torque that a falling pedal commands
/// [N·m/s], and the time constant of the fastest closing of the throttle otherwise [s] (a
/// relative rate: the plate's torque is insensitive to its opening near full load) [R]
/// (160 N.m leave in 0.2 s: without the dashpot the tip-out before a coast 4-5 had a jerk of
/// -13 m/s³).
const TIP_OUT_RATE: f64 = 800.0;
const TIP_OUT_TAU: f64 = 0.08;

/// Tip-out dashpot: the driver's throttle `alpha` [rad] (pedal map and idle floor) after
/// `prev` one period `h` [s] before, in which T̂_e at MBT fell by `t_fall` [N·m]. A falling
/// throttle is held while the torque falls faster than [`TIP_OUT_RATE`] (the plate maps to
/// the torque very unevenly: from full pedal nearly all of it goes in the last third of the
/// travel, 145 N.m in 0.12 s of a 0.3 s lift at 4400 rpm, a shuffle of -13 m/s3 in 4th), and
/// otherwise closes by at most h/[`TIP_OUT_TAU`] of its opening per period (let go at once
/// after a hold, it jumped to the pedal's, and the next burst of torque left with it); a
/// rising throttle follows at once.
fn tip_out_dashpot(alpha: f64, prev: f64, t_fall: f64, h: f64) -> f64 {
    if alpha >= prev {
        alpha
    } else if t_fall > TIP_OUT_RATE * h {
        prev
    } else {
        alpha.max(prev * (1.0 - h / TIP_OUT_TAU))
    }
}

fn finite_sensors(s: &Sensors) -> bool {
    plausibility::values(s).iter().all(|v| v.is_finite())
}

impl Controller {
    #[must_use]
    pub fn new() -> Self {
        Controller::default()
    }

    /// The friction sets the feedforward and the observers use in this tick: θ̂ once adapted
    /// (else θ_nom), its shear torque at the clutch's surface temperature (`t_surf`; the sump
    /// temperature `oil_t` where that is not set). (At a fixed shear coefficient the 20 °C
    /// oil's power-on 1-2 had K2 carry 15 N·m over its command at the torque phase's end, K1
    /// driven to −16 N·m: the film at a 320-345 K surface shears 2-4 times as much as at the
    /// 373 K the coefficient holds at.)
    #[must_use]
    pub fn theta_now(&self, p: &Params, oil_t: f64) -> [model::FrictionParams; 2] {
        std::array::from_fn(|k| {
            let t = self.t_surf[k];
            let t = if t.is_finite() && t > 0.0 { t } else { oil_t };
            self.theta_adapt[k].unwrap_or(p.theta_nom[k]).at_surface(t)
        })
    }

    /// Serialized controller state (FMU state, bit-identical restore).
    #[must_use]
    pub fn save(&self) -> Vec<f64> {
        let mut out = Vec::with_capacity(512);
        Persist::save(self, &mut out);
        out
    }

    /// Restores [`Controller::save`]; on error `self` is unchanged.
    pub fn load(&mut self, data: &[f64]) -> Result<(), String> {
        let mut c = self.clone();
        let mut cur = Cursor::new(data);
        Persist::load(&mut c, &mut cur)?;
        if cur.remaining() != 0 {
            return Err(format!(
                "{} unread values in the controller state",
                cur.remaining()
            ));
        }
        *self = c;
        Ok(())
    }

    /// Initial outputs before the first tick: safe (clutches open, valves off).
    pub fn initialize(&mut self, p: &Params, s: &Sensors) {
        *self = Controller::default();
        let u = [s.w_e, s.w_in[0], s.w_in[1], s.w_out];
        for (f, x) in self.svf.iter_mut().zip(u) {
            f.reset_to(if x.is_finite() { x } else { 0.0 });
        }
        self.obs.w = if s.w_out.is_finite() { s.w_out } else { 0.0 };
        self.out = Commands {
            throttle: p.alpha_idle,
            spark_adv: p.engine.sigma_mbt(s.p_man, s.w_e) - p.spark_reserve_idle,
            i_clutch: [0.0; 2],
            i_line: line_current(p, p.p_line_min),
            i_cool: p.i_cool_base,
            valves: [false; 4],
            mux: false,
        };
        // bumpless start: the clutch setpoints begin at the measured pressures (a plant
        // started in gear with its clutch applied, the rolling start of §6.2, is taken over
        // without a pressure step; at rest both read 0)
        for k in 0..2 {
            if s.p_c[k].is_finite() {
                self.p_cmd[k] = s.p_c[k].clamp(0.0, p.p_max);
            }
        }
        self.diag.phase = Phase::Neutral.code();
        self.started = true;
    }

    /// Number of 1 ms ticks due in a step from `t` to `t + h` of a run started at `t0`.
    #[must_use]
    pub fn ticks_due(&self, p: &Params, t0: f64, t_end: f64) -> u64 {
        let n = ((t_end - t0) / p.h + 1e-6).floor();
        let n = if n.is_finite() && n > 0.0 {
            n as u64
        } else {
            0
        };
        n.saturating_sub(self.ticks)
    }

    /// One 1 ms controller period with the calibration `p_cal`: the sequencer, the limits and
    /// the maps use it with the learned kiss points and fill pulses at the oil temperature
    /// ([`fill_adapt::FillAdapt::apply`]).
    #[allow(clippy::too_many_lines)]
    pub fn tick(&mut self, p_cal: &Params, s: &Sensors, d: &Driver) {
        let p_eff = self.fill.apply(p_cal, s.oil_t);
        let p = &p_eff;
        let h = p.h;
        self.ticks += 1;
        // the friction set of the feedforward (θ̂ once adapted), also the observers' and the
        // plausibility checks'
        let theta = self.theta_now(p, s.oil_t);
        // model-based plausibility and its limp home, also for a sensor on its range limit
        let finite = finite_sensors(s);
        if finite && self.plausibility_tick(p, s, d, &theta) {
            return;
        }
        let sensors_ok = finite && !s.range_fault;
        if !sensors_ok {
            self.fault |= interlocks::SENSOR;
            if self.seq.phase != Phase::Safe {
                self.seq.to_safe();
                self.forks.cancel();
            }
            self.safe_outputs(p);
            self.seq.t_phase += h;
            if d.selector == 0 && self.seq.t_phase > 0.5 {
                // stays SAFE while the sensors are implausible
                self.seq.t_phase = 0.5;
            }
            return;
        }
        // signal conditioning (§3.4)
        let c = SvfCoeffs::new(p.f_svf, p.zeta_svf, h);
        let u = [s.w_e, s.w_in[0], s.w_in[1], s.w_out];
        for (f, x) in self.svf.iter_mut().zip(u) {
            f.update(&c, x);
        }

        let (engaged, double) = gears_from_positions(p, &s.x_fork);
        self.t_ig_lag = if self.ticks == 1 {
            p.engine.indicated_mbt(s.p_man, s.w_e)
        } else {
            p.engine.lag_indicated(self.t_ig_lag, s.p_man, s.w_e, h)
        };
        let t_e = p
            .engine
            .torque_from(self.t_ig_lag, s.p_man, s.w_e, self.retard, s.p_line);
        let t_drv = p
            .engine
            .torque_from(self.t_ig_lag, s.p_man, s.w_e, 0.0, s.p_line);
        let pedal = d.pedal.clamp(0.0, 1.0);
        // the driver's torque under a throttle intervention: at the manifold pressure held
        // from before it (released where the driver moved the pedal meanwhile)
        if self.th_hold > 0.0 && (pedal - self.pedal_free).abs() > TH_PEDAL_MOVE {
            self.th_hold = 0.0;
        }
        if self.th_hold <= 0.0 {
            self.p_man_free = s.p_man;
            self.pedal_free = pedal;
        }
        let t_drv_free = if self.th_hold > 0.0 {
            p.engine.torque(self.p_man_free, s.w_e, 0.0, s.p_line)
        } else {
            t_drv
        };
        let t_ig = p.engine.indicated_mbt(s.p_man, s.w_e);
        let k_red = 1.0 - p.engine.spark_efficiency(p.spark_retard_max);
        let t_red_max = t_ig * k_red;
        let t_red_max_free = if self.th_hold > 0.0 {
            p.engine.indicated_mbt(self.p_man_free, s.w_e) * k_red
        } else {
            t_red_max
        };
        // output acceleration of the simplified model (2.2) from the estimated clutch
        // torques: static model on the measured pressures for a slipping clutch, with the
        // friction set the feedforward uses (with θ_nom under a friction change the
        // observer's ω̂_out ran ahead of the output during the inertia phase and the slip
        // loop tracked that, locking late and fast), the drum balance T_in − T_other for a
        // locked one
        let a_model = {
            let t_in = t_e - p.driveline.j_e * self.svf[0].dx;
            let slip = [s.w_e - s.w_in[0], s.w_e - s.w_in[1]];
            let mut tk = [0.0; 2];
            let mut locked = [false; 2];
            for k in 0..2 {
                if engaged[k] == 0 {
                    continue;
                }
                if slip[k].abs() > 2.0 {
                    tk[k] =
                        slip[k].signum() * p.clutch[k].capacity(&theta[k], s.p_c[k], slip[k].abs());
                } else if s.p_c[k] > p.clutch[k].p_kp {
                    locked[k] = true;
                }
            }
            for k in 0..2 {
                if locked[k] {
                    tk[k] = if locked[1 - k] {
                        0.5 * t_in
                    } else {
                        t_in - tk[1 - k]
                    };
                }
            }
            let v = p.driveline.vehicle_speed(self.obs.w);
            let j = p.driveline.j_w_star(engaged[0], engaged[1]);
            (p.driveline.ratio(engaged[0]) * tk[0] + p.driveline.ratio(engaged[1]) * tk[1]
                - p.driveline.road_load(v))
                / j
        };
        self.obs.update(a_model, s.w_out, OBSERVER_W, h);
        let mut ctx = Ctx {
            w_e: s.w_e,
            dw_e: self.svf[0].dx,
            w_sh: s.w_in,
            dw_sh: [self.svf[1].dx, self.svf[2].dx],
            w_out: s.w_out,
            w_out_f: self.obs.w,
            dw_out: self.obs.accel(a_model),
            p_meas: s.p_c,
            t_e,
            t_drv,
            t_drv_free,
            t_red_max,
            t_red_max_free,
            pedal,
            brake: d.brake,
            selector: d.selector.signum(),
            engaged,
            coast_hold: false,
        };

        // a completed shift reaches the schedule before its next update (updated first, on
        // the lock-up's first Drive tick, it asked for the next gear once before its
        // anti-hunting hold began: E12's coast 5-6 "requested" while 4th was still
        // preselected, 130 ms after the 4-5)
        if self.seq.shift_id != self.last_shift_id && self.seq.phase == Phase::Drive {
            self.last_shift_id = self.seq.shift_id;
            self.sched.shift_completed();
        }
        // schedule (10 ms) and shift requests
        let shifting = self.seq.phase.shifting();
        if self.ticks % 10 == 1 {
            let gear = if self.seq.phase == Phase::Drive {
                self.seq.gear
            } else {
                0
            };
            self.target = self.sched.update(
                p,
                &ScheduleInputs {
                    pedal,
                    w_out: s.w_out,
                    gear,
                    shifting,
                    dw_out: ctx.dw_out,
                },
            );
            if d.shift_force != 0 {
                self.target = d.shift_force;
            }
            if d.tip != 0 && d.tip != self.tip_prev && (1..=6).contains(&(gear + d.tip)) {
                self.target = gear + d.tip;
            }
            self.tip_prev = d.tip;
        }
        self.t_settle = if matches!(
            self.seq.phase,
            Phase::Fill | Phase::Torque | Phase::Inertia | Phase::Abort
        ) {
            0.0
        } else {
            self.t_settle + h
        };

        // shift start or preselection demand
        let mut urgent = None;
        // a power-off downshift that waits for its gear synchronises on the comfort pressure
        // (its band has no time limit, and its car feels the cone: the cone's torque reacts on
        // the output through the gear, and at p_sync a coast 5-4's 4th took 32 N.m at the
        // idler for 10 ms and its dog chamfer 13 N.m, a jerk of 10 m/s3 in the shift; a 4-3
        // whose request came in the free flight of a comfort synchronisation had its chamfer
        // struck at p_sync, 13 m/s3)
        let mut coast_wait = false;
        if self.seq.phase == Phase::Drive && self.target != self.seq.gear && self.target != 0 {
            let g = self.seq.gear;
            let mut tgt = self.target;
            if shaft_of(tgt) == shaft_of(g) {
                // same-shaft skip: substitute the neighbour on the other shaft (§4.7)
                let step = if tgt > g { 1 } else { -1 };
                let larger = tgt + step;
                let rpm_ok = |gn: Gear| {
                    (1..=6).contains(&gn) && p.driveline.ratio(gn) * s.w_out <= 6300.0 * RPM
                };
                tgt = if self.sched.kickdown && rpm_ok(larger) {
                    larger
                } else {
                    g + step
                };
            }
            if let Some(sb) = shaft_of(tgt) {
                if !self.forks.inhibited(tgt) {
                    // (not in a tip-out's dashpot: a power-on upshift started as the torque
                    // fell, its on-coming clutch landed with 100 N.m at 5400 rpm against the
                    // off-going one carrying the rest of a 30 N.m drum torque, a tie-up)
                    // (a power-on skip downshift whose gear the forks are engaging on the
                    // free shaft starts at once: its engine runs up on the slipping off-going
                    // clutch while the fork synchronises, and the on-coming clutch fills
                    // once the gear is in; waiting for the re-preselection first, a 6-3
                    // kickdown took 0.98 s, 0.28 s of it for 5th out and 3rd in)
                    // (skip downshifts only: their run-up outlasts the re-preselection; a 3-2
                    // kickdown's, 0.36 s, reached 2nd's speed before its 4-2 re-preselection
                    // and K2's fill were done, and its hand-over flared 115 rpm against 53)
                    let down = p.driveline.ratio(tgt).abs() > p.driveline.ratio(g).abs();
                    let down_on = down && ctx.t_e > p.t_pwr_on && g != 0 && g - tgt >= 2;
                    let on_its_way = self.forks.busy() && self.forks.target == tgt && down_on;
                    // the schedule's power-off downshift (one the driver forces or taps is his)
                    let coast_down =
                        down && ctx.t_e <= p.t_pwr_on && d.shift_force == 0 && d.tip == 0;
                    // (not one of braking to a stop that the new gear would not drive)
                    let worthwhile =
                        !coast_down || sequencer::coast_downshift_worthwhile(p, &ctx, tgt);
                    let start = (engaged[sb] == tgt && !self.forks.busy() || on_its_way)
                        && !self.dashpot
                        && worthwhile;
                    if start {
                        self.seq.start_shift(p, &ctx, tgt);
                    }
                    if (!start || self.forks.busy()) && worthwhile {
                        urgent = Some(tgt);
                        coast_wait = coast_down;
                    }
                }
            }
        }
        // preselection on the open shaft
        let (cmd_open, sensor_open) = preselection::shaft_open(p, s.w_e, self.p_cmd, s.p_c);
        // §4.7: the preselection for the new gear is decided at the lock plus 100 ms settle
        // (during the lock ramp the new gear drives already and the other clutch is released)
        let driving = if self.seq.phase == Phase::Lock {
            self.seq.to
        } else {
            self.seq.gear
        };
        let mut pending = false;
        let mut certain = false;
        let want = match self.seq.phase {
            Phase::Drive | Phase::Lock => urgent.unwrap_or_else(|| {
                let v = p.driveline.vehicle_speed(s.w_out);
                if self.t_settle >= 0.1 - 1e-9 {
                    // a pending upshift (e.g. after a tip-out) preselects without the
                    // persistence: its request comes before 300 ms are over; so does one
                    // whose line is near with the pedal pressed (upshift_soon)
                    let dv = p.driveline.r_w * self.svf[3].dx;
                    pending = upshift_pending(p, driving, v, pedal);
                    certain = upshift_soon(p, driving, v, dv, pedal);
                    next_preselection(p, driving, v, dv, pedal)
                } else {
                    0
                }
            }),
            Phase::Launch | Phase::Neutral => {
                // at rest: launch gear on shaft 1 first, then 2nd on shaft 2
                let lg = if d.selector < 0 { model::REVERSE } else { 1 };
                let at_rest = p.driveline.vehicle_speed(s.w_out).abs() < 2.0;
                if !at_rest && self.seq.phase == Phase::Neutral {
                    0
                } else if d.selector != 0 && engaged[0] != lg {
                    lg
                } else if d.selector != 0 {
                    2
                } else {
                    0
                }
            }
            _ => 0,
        };
        // the synchronisation has the full p_sync where a shift or a launch waits for it;
        // otherwise the comfort pressure (interlocks::P_SYNC_COMFORT); a neutralisation always
        // has p_sync (its position servo is tuned on it: on the comfort pressure a fork
        // leaving 3rd ran 1.2 mm past neutral)
        let rolling = p.driveline.vehicle_speed(s.w_out).abs() >= 2.0;
        let sync_urgent = urgent.is_some() && !coast_wait
            || pending
            || self.forks.neutralising
            || !matches!(self.seq.phase, Phase::Drive | Phase::Lock) && (!rolling || pedal >= 0.05);
        if let Some(sb) = shaft_of(want) {
            let busy_shaft = matches!(self.seq.phase, Phase::Drive | Phase::Lock)
                && shaft_of(driving) == Some(sb);
            if !busy_shaft {
                if let Some(g) = self.presel.update(
                    p,
                    want,
                    engaged[sb],
                    urgent.is_some()
                        || pending
                        || certain
                        || !matches!(self.seq.phase, Phase::Drive | Phase::Lock),
                ) {
                    if cmd_open[sb] && sensor_open[sb] {
                        self.forks.request(g);
                    }
                }
            }
        }
        let ev = self
            .forks
            .tick(p, &s.x_fork, cmd_open, sensor_open, s.p_line);
        if ev.interlock {
            self.fault |= interlocks::SYNC_INTERLOCK;
        }
        if ev.timeout {
            self.fault |= interlocks::FORK_TIMEOUT;
        }

        // coasting while a preselection synchronises: the locked clutch holds the coast
        // torque and the synchronisation has the coast pressure, so the line falls
        // (interlocks::P_SYNC_COAST)
        // (while the ring blocks: past it the sleeve's free flight and the dogs want the
        // comfort pressure; at the coast pressure 1st's sleeve crossed to its dogs so slowly
        // that the shaft drifted 4-6 rad/s from the idler and the dogs clashed)
        let blocked = usize::try_from(self.forks.fork)
            .ok()
            .and_then(|k| s.x_fork.get(k))
            .is_some_and(|x| self.forks.dir * x < X_RING_INDEXED);
        let coasting = self.seq.phase == Phase::Drive
            && ctx.t_e <= p.t_pwr_on
            && pedal < COAST_PEDAL
            && self.forks.busy()
            && !self.forks.neutralising
            && blocked;
        ctx.coast_hold = coasting;
        // sequencer
        let mut so = self.seq.tick(p, &ctx, &theta);
        if so.timeout {
            self.fault |= interlocks::TIMEOUT;
        }
        let kp = [p.clutch[0].p_kp, p.clutch[1].p_kp];
        let sb = standby_at(p, s.w_e);
        // I3: no apply on a shaft without a confirmed gear
        for k in 0..2 {
            if engaged[k] == 0 && so.p_set[k] > kp[k] && !so.fill_pulse[k] {
                so.p_set[k] = sb[k];
            }
        }
        // a preselection needs its shaft free: the clutch of that shaft fully released (at
        // the standby pressure, just short of the kiss point, the narrow gap's viscous drag at
        // a high slip holds the shaft near engine speed against the synchronizer cone)
        if self.forks.busy() {
            if let Ok(k) = usize::try_from(self.forks.shaft) {
                if k < 2 && !so.filling[k] && so.p_set[k] <= sb[k] {
                    so.p_set[k] = 0.0;
                }
            }
        }
        // I1: capacity on both shafts outside the torque phase
        let both = engaged[0] != 0 && engaged[1] != 0;
        let in_tp = self.seq.phase == Phase::Torque;
        if p.test_p_inject > 0.0 && !in_tp {
            // E13 (a): the test hook's faulty setpoints reach the interlocks
            so.p_set = [
                so.p_set[0].max(p.test_p_inject),
                so.p_set[1].max(p.test_p_inject),
            ];
            so.filling = [false; 2];
        }
        let fill_exempt = |k: usize| so.filling[k];
        if !fill_exempt(0)
            && !fill_exempt(1)
            && interlocks::tie_up_command(so.p_set, kp, both, in_tp)
        {
            let keep = so.scheduled.unwrap_or(0);
            so.p_set[1 - keep] = sb[1 - keep];
            self.fault |= interlocks::TIEUP_CMD;
        }
        // I2: both locked with two different gears while moving
        if both
            && s.w_out.abs() > 1.0
            && (s.w_e - s.w_in[0]).abs() < 1.0
            && (s.w_e - s.w_in[1]).abs() < 1.0
        {
            let keep = shaft_of(self.seq.to).unwrap_or(0);
            so.p_set[1 - keep] = sb[1 - keep];
            self.fault |= interlocks::TIEUP_DETECT;
        }
        // I5: stall prevention
        if interlocks::stall_risk(s.w_e, so.p_set, kp) {
            so.p_set = sb;
            self.fault |= interlocks::STALL;
            if self.seq.phase != Phase::Launch && self.seq.phase != Phase::Safe && d.selector != 0 {
                self.seq.gear = if d.selector > 0 { 1 } else { model::REVERSE };
                self.seq.launch_mode = launch::LaunchMode::Hold;
                self.seq.phase = Phase::Launch;
                self.seq.t_phase = 0.0;
            }
        }
        // I4: overspeed → maximum retard
        if s.w_e > 6500.0 * RPM {
            so.t_red = so.t_red.max(t_red_max);
            self.fault |= interlocks::OVERSPEED;
        }
        // L1/L2 and the pressure loops (§5.2)
        for (k, sbk) in sb.iter().enumerate() {
            self.p_cmd[k] =
                interlocks::limit_clutch(p, self.p_cmd[k], so.p_set[k], *sbk, so.filling[k]);
        }
        // §4.11: each fill's knee on the pressure sensor teaches the kiss point and the pulse
        for k in 0..2 {
            let _ = self.fill.observe(
                p_cal,
                k,
                &fill_adapt::FillTick {
                    pulse: so.fill_pulse[k],
                    filling: so.filling[k],
                    failed: so.timeout,
                    p_meas: s.p_c[k],
                    w_e: s.w_e,
                    oil_t: s.oil_t,
                },
            );
        }
        // I6: pressure tracking
        for k in 0..2 {
            if interlocks::pressure_fault(&mut self.i6[k], self.p_cmd[k], s.p_c[k], h) {
                self.fault |= interlocks::PRESSURE;
                self.seq.to_safe();
            }
        }
        if self.seq.phase == Phase::Safe {
            self.safe_outputs(p);
            let p_line = self.line_target(p, sync_urgent, coasting);
            self.fill_diag(p, &so, engaged, t_e, s, double, p_line);
            return;
        }
        let mut i_cl = [0.0; 2];
        for k in 0..2 {
            // (not during the fill: its profile is open loop through the map, with the learned
            // valve gain; a correction learned at the locked hold, 0.13 bar low, kept a
            // reduced-level fill 0.1 bar under its hold for 0.1 s)
            let filled = s.p_c[k] >= kp[k] && self.p_cmd[k] > kp[k] + 0.3 * BAR && !so.filling[k];
            let set = self.ploop[k].update_clutch(p, self.p_cmd[k], s.p_c[k], filled);
            i_cl[k] = if self.p_cmd[k] <= 0.0 {
                0.0
            } else {
                clutch_current(p, set.max(0.0))
            };
        }
        let p_line = self.line_target(p, sync_urgent, coasting);
        let line_corr = self.ploop[2].update(p, p_line, s.p_line, true);
        // engine: pedal map, idle PI floor, blip, spark
        let alpha_ped = p.alpha_idle + pedal * (p.alpha_wot - p.alpha_idle);
        let idle = self.pi_idle.update(
            p.kp_idle,
            p.ki_idle,
            p.w_idle - s.w_e,
            // only adds to the idle throttle: the engine never sees a closed plate (§4.10)
            0.0,
            0.3,
            h,
            pedal >= 0.05,
        ) + p.alpha_idle;
        let alpha_base = if pedal < 0.05 {
            idle.max(0.0)
        } else {
            alpha_ped.max(idle)
        };
        // engine speed limiter: 4000 rpm without a driving clutch (N, SAFE, engagement from
        // N), 6300 rpm else
        let engaging = self.seq.phase.shifting() && self.seq.from == 0;
        let n_max = if matches!(self.seq.phase, Phase::Neutral | Phase::Safe) || engaging {
            4000.0 * RPM
        } else {
            6300.0 * RPM
        };
        // (a lifted pedal only, and until the throttle is back on the driver's: the idle
        // controller's floor falling as a launch's engine speed rises is no tip-out, and a
        // dashpot acting on it held the throttle for a period at random, one master's step
        // in the inputs apart)
        let tip_out = pedal < self.pedal_prev || self.dashpot;
        self.pedal_prev = pedal;
        let alpha_held = if self.ticks > 1 && tip_out {
            tip_out_dashpot(alpha_base, self.alpha_drv, self.t_drv_prev - t_drv, h)
        } else {
            alpha_base
        };
        self.dashpot = alpha_held > alpha_base;
        let alpha_base = alpha_held;
        self.alpha_drv = alpha_base;
        self.t_drv_prev = t_drv;
        let alpha_base = if s.w_e > n_max {
            p.alpha_idle
        } else {
            alpha_base
        };
        // a power-on upshift's torque intervention by the throttle: the plate closes to the
        // angle that holds the manifold where T̂_e at MBT is the driver's torque less the cut
        // (steady state of the nominal throttle; the spark closes the rest), to where it
        // starts to throttle the engine during the torque phase before
        let th_active = so.t_th_cut > 0.0 || so.th_prepare;
        let alpha_base = if th_active {
            let p_free = self.p_man_free;
            let p_target = if so.t_th_cut > 0.0 {
                p.engine
                    .p_man_for_torque(t_drv_free - so.t_th_cut, s.w_e, s.p_line, p_free)
            } else {
                TH_PREPARE * p_free
            };
            alpha_base.min(p.engine.throttle_for(p_target, s.w_e, p.alpha_wot))
        } else {
            alpha_base
        };
        self.th_hold = if th_active {
            TH_REFILL
        } else {
            (self.th_hold - h).max(0.0)
        };
        let alpha = (alpha_base + so.d_alpha).clamp(0.0, p.alpha_wot);
        let throttle = rate_limit(
            self.out.throttle,
            alpha,
            600.0 * std::f64::consts::PI / 180.0,
            h,
        );
        let reserve = if pedal < 0.05 {
            p.spark_reserve_idle
        } else {
            0.0
        };
        let red = p
            .engine
            .retard_for(so.t_red, s.p_man, s.w_e, p.spark_retard_max);
        self.retard = reserve.max(red).clamp(0.0, p.spark_retard_max);
        let spark = (p.engine.sigma_mbt(s.p_man, s.w_e) - self.retard).clamp(-20.0, 50.0);
        let cool = if so.slipping {
            1.0
        } else {
            (p.i_cool_base - 0.1) / 0.8
        };
        self.out = Commands {
            throttle,
            spark_adv: spark,
            i_clutch: i_cl,
            i_line: line_current(p, line_corr),
            i_cool: if so.slipping {
                cooling_current(cool).max(p.i_cool_slip.min(1.0))
            } else {
                cooling_command(p, s.oil_t, self.plaus.suspects(plausibility::OIL_T))
            },
            valves: self.forks.valves,
            mux: self.forks.mux,
        };
        self.fill_diag(p, &so, engaged, t_e, s, double, p_line);
    }

    /// L1 line-pressure setpoint for the clutch commands and the forks now (a preselection
    /// inside a shift synchronises on `interlocks::P_SYNC_SHIFT`, one that nothing waits for
    /// (`urgent` false) on `interlocks::P_SYNC_COMFORT`).
    fn line_target(&self, p: &Params, urgent: bool, coasting: bool) -> f64 {
        let in_shift = self.seq.phase.shifting() && self.seq.from != 0;
        let mut p_sync = interlocks::sync_pressure(p, self.forks.busy(), in_shift, urgent);
        if coasting && !urgent {
            p_sync = p_sync.min(interlocks::P_SYNC_COAST);
        }
        interlocks::line_setpoint(p, self.p_cmd[0], self.p_cmd[1], p_sync)
    }

    fn safe_outputs(&mut self, p: &Params) {
        self.p_cmd = [0.0; 2];
        self.retard = 0.0;
        self.out.i_clutch = [0.0; 2];
        self.out.valves = [false; 4];
        self.out.throttle = p.alpha_idle;
        self.out.i_line = line_current(p, p.p_line_min);
        self.out.i_cool = p.i_cool_base;
        self.diag.phase = Phase::Safe.code();
        self.diag.p_cmd = [0.0; 2];
        self.diag.fault = self.fault;
    }

    #[allow(clippy::too_many_arguments)]
    fn fill_diag(
        &mut self,
        p: &Params,
        so: &sequencer::SeqOut,
        engaged: [Gear; 2],
        t_e: f64,
        s: &Sensors,
        double: bool,
        p_line: f64,
    ) {
        if double {
            self.fault |= interlocks::TIEUP_DETECT;
        }
        let presel_busy = self.forks.busy();
        let seq = &self.seq;
        self.diag = Diagnostics {
            gear_cur: seq.gear,
            gear_tgt: if seq.phase.shifting() {
                seq.to
            } else if seq.phase == Phase::Drive && self.target == 0 {
                // the schedule's first tick after a lock-up has not run yet: no request
                seq.gear
            } else {
                self.target
            },
            gear_presel: shaft_of(seq.gear).map_or(0, |sa| engaged[1 - sa]),
            phase: seq.phase.code() + if presel_busy { 10 } else { 0 },
            shift_id: seq.shift_id,
            gear_sh: engaged,
            fault: self.fault,
            slip_ref: so.slip_ref,
            w_eng_ref: so.w_e_ref,
            t_ax_ref: so.t_ax_ref,
            t_ff: so.t_ff,
            p_ff: so.p_ff,
            p_fb: so.p_fb,
            p_cmd: self.p_cmd,
            p_cmd_line: p_line,
            t_e_est: t_e,
            t_red: so.t_red,
            acc_eng: self.svf[0].dx,
            acc_in: [self.svf[1].dx, self.svf[2].dx],
            acc_out: self.svf[3].dx,
            v_veh: p.driveline.vehicle_speed(s.w_out),
            kp_hat: [p.clutch[0].p_kp, p.clutch[1].p_kp],
            t_pulse: [p.clutch[0].t_pulse, p.clutch[1].t_pulse],
            fill_learned: self.fill.clutch.map(|c| c.accepted),
            fill_rejected: self.fill.clutch.map(|c| c.rejected),
            valve_gain: [self.ploop[0].gain, self.ploop[1].gain],
        };
    }
}

/// N218's current while no clutch slips: `i_cool_base` from `t_cool_on` oil temperature up,
/// below it 0.1 A (no flow: cooling on demand). Cold packs need no cooling, and an open pack's
/// drag falls with its cooling flow (plant `clu*_phi_0`): with the flow on, the open K1 drags
/// 42 N·m at the 1st-gear idler at 20 °C and idle slip, three times the synchronizer's index
/// torque, and 1st could not be engaged at a standstill [R]. A suspect or non-finite oil
/// temperature counts as warm (the base flow).
#[must_use]
pub fn cooling_command(p: &Params, oil_t: f64, oil_t_suspect: bool) -> f64 {
    if oil_t.is_finite() && !oil_t_suspect && oil_t < p.t_cool_on {
        cooling_current(0.0)
    } else {
        p.i_cool_base
    }
}

#[cfg(test)]
mod tests;

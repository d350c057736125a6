//! One FMU instance: the variable store, the state machine, the callbacks, logging and
//! warning bookkeeping, and the model box. The exported functions (`ffi.rs`) validate the
//! pointers and then call [`Instance::dispatch`], which is the one place that checks the
//! state table, turns a failure into a status plus exactly one log line, and writes the
//! `logFmiCalls` line.

use super::logging::{Category, LogConfig, Logger};
use super::model::{InstantiateContext, Model, ModelInfo, ModelLog, StepEnd, VarStore};
use super::state_machine::{allowed, allowed_states, settable, Func, State};
use super::types::{fmi2StepFinished, Status};
use super::vars::{Causality, Start, VarDef, VarType};
use std::collections::BTreeMap;
use std::fmt::Display;

/// At most this many distinct model warning texts are tracked for rate limiting per run;
/// further distinct texts are always logged.
pub const MAX_TRACKED_WARNINGS: usize = 256;

/// Time tolerance δ(t) = 1e-9 · max(1, |t|) (conformance §0).
pub fn time_tolerance(t: f64) -> f64 {
    1e-9 * t.abs().max(1.0)
}

/// How a call body failed. `Error` enters the Error state; `Discard` leaves the state as
/// the body set it.
#[derive(Debug, Clone, PartialEq)]
pub enum Fail {
    Error(String),
    Discard(String),
}

impl Fail {
    pub fn error(msg: impl Into<String>) -> Fail {
        Fail::Error(msg.into())
    }
}

pub type CallResult = Result<Status, Fail>;

/// Everything an FMU state captures (STATE-01) except the model's own internal state.
#[derive(Clone, Debug, PartialEq)]
pub struct Sim {
    pub mode: State,
    pub store: VarStore,
    pub time: f64,
    pub start_time: f64,
    pub stop_time: Option<f64>,
    pub tolerance: Option<f64>,
    pub setup_done: bool,
    /// The model requested termination (fmi2GetBooleanStatus(fmi2Terminated)).
    pub terminated: bool,
    /// Successful DoStep calls since the last Reset.
    pub steps: u64,
    /// Per variable (table order): how often a set value was clamped to [min, max].
    pub clamp_counts: Vec<u32>,
    /// Model warning texts seen this run and how often (rate limiting, LOG-09).
    pub warn_counts: BTreeMap<String, u32>,
}

impl Sim {
    /// The state right after instantiation: all variables at their start values.
    pub fn fresh(info: &ModelInfo) -> Sim {
        Sim {
            mode: State::Instantiated,
            store: fresh_store(info.variables),
            time: 0.0,
            start_time: 0.0,
            stop_time: None,
            tolerance: None,
            setup_done: false,
            terminated: false,
            steps: 0,
            clamp_counts: vec![0; info.variables.len()],
            warn_counts: BTreeMap::new(),
        }
    }
}

/// Number of store slots of each type (Real, Integer, Boolean).
pub fn store_sizes(vars: &[VarDef]) -> (usize, usize, usize) {
    let slots = |t: VarType| {
        vars.iter()
            .filter(|v| v.ty == t)
            .map(|v| v.index + 1)
            .max()
            .unwrap_or(0)
    };
    (
        slots(VarType::Real),
        slots(VarType::Integer),
        slots(VarType::Boolean),
    )
}

/// A store with every variable at its start value (0 / false where there is none).
pub fn fresh_store(vars: &[VarDef]) -> VarStore {
    let (nr, ni, nb) = store_sizes(vars);
    let mut s = VarStore {
        real: vec![0.0; nr],
        int: vec![0; ni],
        boolean: vec![false; nb],
    };
    for v in vars {
        match v.start {
            Start::Real(x) => {
                if let Some(slot) = s.real.get_mut(v.index) {
                    *slot = x;
                }
            }
            Start::Integer(x) => {
                if let Some(slot) = s.int.get_mut(v.index) {
                    *slot = x;
                }
            }
            Start::Boolean(x) => {
                if let Some(slot) = s.boolean.get_mut(v.index) {
                    *slot = x;
                }
            }
            Start::None => {}
        }
    }
    s
}

fn fmt_bound(b: Option<f64>, neg: bool) -> String {
    match b {
        Some(x) => format!("{x}"),
        None if neg => "-inf".into(),
        None => "inf".into(),
    }
}

/// The instance behind an `fmi2Component`.
pub struct Instance {
    pub info: &'static ModelInfo,
    pub logger: Logger,
    pub step_finished: Option<fmi2StepFinished>,
    pub log_cfg: LogConfig,
    pub sim: Sim,
    pub model: Box<dyn Model>,
    /// (value reference, position in `info.variables`), sorted by value reference.
    vr_map: Vec<(u32, usize)>,
    /// Position in `info.variables` by value reference (`u32::MAX`: none), when the value
    /// references are unique and below [`DENSE_VR_LIMIT`]; else empty (`vr_map` serves).
    vr_dense: Vec<u32>,
    /// Index of the independent variable in `store.real`.
    time_index: Option<usize>,
}

/// Largest value reference a dense lookup table is built for (a table of 4 bytes each).
const DENSE_VR_LIMIT: u32 = 1 << 16;

/// The dense position table of `vr_map` (sorted by value reference): O(1) lookups for the
/// get/set calls of every communication step. Empty if a value reference repeats or
/// exceeds [`DENSE_VR_LIMIT`] (the binary search of `vr_map` then serves).
fn dense_vr_table(vr_map: &[(u32, usize)]) -> Vec<u32> {
    let Some(&(max, _)) = vr_map.last() else {
        return Vec::new();
    };
    let repeated = vr_map
        .iter()
        .zip(vr_map.iter().skip(1))
        .any(|(a, b)| a.0 == b.0);
    if max >= DENSE_VR_LIMIT || repeated {
        return Vec::new();
    }
    let mut table = vec![u32::MAX; max as usize + 1];
    for &(vr, pos) in vr_map {
        match (u32::try_from(pos), table.get_mut(vr as usize)) {
            (Ok(p), Some(slot)) if p != u32::MAX => *slot = p,
            _ => return Vec::new(),
        }
    }
    table
}

impl Instance {
    /// Creates the instance (model creation included). `Err` carries the reason.
    pub fn new(
        info: &'static ModelInfo,
        logger: Logger,
        step_finished: Option<fmi2StepFinished>,
        logging_on: bool,
        instance_name: &str,
        resource_dir: Option<&std::path::Path>,
    ) -> Result<Instance, String> {
        let ctx = InstantiateContext {
            instance_name,
            resource_dir,
        };
        let model = (info.create)(&ctx)?;
        let mut vr_map: Vec<(u32, usize)> = info
            .variables
            .iter()
            .enumerate()
            .map(|(pos, v)| (v.value_reference, pos))
            .collect();
        vr_map.sort_unstable();
        let vr_dense = dense_vr_table(&vr_map);
        let time_index = info
            .variables
            .iter()
            .find(|v| v.causality == Causality::Independent && v.ty == VarType::Real)
            .map(|v| v.index);
        Ok(Instance {
            info,
            logger,
            step_finished,
            log_cfg: LogConfig::new(logging_on),
            sim: Sim::fresh(info),
            model,
            vr_map,
            vr_dense,
            time_index,
        })
    }

    // ---------------------------------------------------------------- logging

    /// Logs `msg` prefixed with the function name, in the category matching `status`.
    pub fn emit(&self, status: Status, func: &str, msg: &str) {
        self.logger.emit(
            &self.log_cfg,
            status,
            Category::for_status(status),
            func,
            msg,
        );
    }

    pub fn emit_events(&self, func: Func, events: &[String]) {
        for e in events {
            self.logger
                .emit(&self.log_cfg, Status::Ok, Category::Events, func.name(), e);
        }
    }

    /// Logs model warnings, rate-limited by exact text: the first occurrence of a text in a
    /// run is logged (all new texts of one call in one line) and makes the call return
    /// `fmi2Warning`; repeats are only counted and reported at Terminate.
    pub fn model_warnings(&mut self, func: Func, warnings: &[String]) -> Status {
        let mut fresh: Vec<&str> = Vec::new();
        for w in warnings {
            if let Some(c) = self.sim.warn_counts.get_mut(w) {
                *c = c.saturating_add(1);
            } else {
                if self.sim.warn_counts.len() < MAX_TRACKED_WARNINGS {
                    self.sim.warn_counts.insert(w.clone(), 1);
                }
                fresh.push(w);
            }
        }
        if fresh.is_empty() {
            return Status::Ok;
        }
        let msg = format!(
            "model warning at t = {}: {}",
            self.sim.time,
            fresh.join("; ")
        );
        self.emit(Status::Warning, func.name(), &msg);
        Status::Warning
    }

    /// Marks the instance Fatal after a caught panic and logs it (ABI-03, SM-02).
    pub fn enter_fatal(&mut self, func: &str, panic_msg: &str) {
        self.sim.mode = State::Fatal;
        self.emit(
            Status::Fatal,
            func,
            &format!(
                "internal error (Rust panic: {panic_msg}); the instance is unusable now, only fmi2FreeInstance is possible"
            ),
        );
    }

    // ---------------------------------------------------------------- dispatch

    /// Runs one API call: SM-02 (Fatal), the SM-01 table, the body, the error/discard
    /// conversion with exactly one log line, and the `logFmiCalls` line.
    pub fn dispatch(
        &mut self,
        func: Func,
        body: impl FnOnce(&mut Instance) -> CallResult,
        describe: impl FnOnce(Status) -> String,
    ) -> Status {
        let state = self.sim.mode;
        if state == State::Fatal {
            // SM-02: no work, no further log lines (the fatal line was logged).
            return Status::Fatal;
        }
        let status = if !allowed(func, state) {
            self.emit(
                Status::Error,
                func.name(),
                &format!(
                    "illegal call in state {state} (allowed in: {})",
                    allowed_states(func)
                ),
            );
            self.sim.mode = State::Error;
            Status::Error
        } else {
            match body(self) {
                Ok(s) => s,
                Err(Fail::Error(msg)) => {
                    self.emit(
                        Status::Error,
                        func.name(),
                        &format!("{msg} (state {state})"),
                    );
                    self.sim.mode = State::Error;
                    Status::Error
                }
                Err(Fail::Discard(msg)) => {
                    self.emit(Status::Discard, func.name(), &msg);
                    Status::Discard
                }
            }
        };
        if func != Func::FreeInstance && self.log_cfg.is_enabled(Category::FmiCalls) {
            let line = format!("{} -> {}", describe(status), status.name());
            self.logger
                .emit(&self.log_cfg, Status::Ok, Category::FmiCalls, "", &line);
        }
        status
    }

    // ---------------------------------------------------------------- variables

    /// The variable with value reference `vr`, with its position in the table.
    pub fn lookup(&self, vr: u32) -> Option<(usize, &'static VarDef)> {
        let pos = if self.vr_dense.is_empty() {
            let k = self.vr_map.binary_search_by_key(&vr, |e| e.0).ok()?;
            self.vr_map.get(k)?.1
        } else {
            let pos = *self.vr_dense.get(usize::try_from(vr).ok()?)?;
            if pos == u32::MAX {
                return None;
            }
            pos as usize
        };
        let vars: &'static [VarDef] = self.info.variables;
        vars.get(pos).map(|v| (pos, v))
    }

    /// Resolves `vr` and checks its type (VAR-03).
    pub fn resolve(&self, vr: u32, ty: VarType) -> Result<(usize, &'static VarDef), Fail> {
        let (pos, v) = self
            .lookup(vr)
            .ok_or_else(|| Fail::Error(format!("unknown value reference {vr}")))?;
        if v.ty != ty {
            return Err(Fail::Error(format!(
                "value reference {vr} is {} of type {:?}, not {ty:?}",
                v.name, v.ty
            )));
        }
        Ok((pos, v))
    }

    /// For the String functions: there are no String variables, so every value reference
    /// is either unknown or of another type.
    pub fn reject_string_vr(&self, vr: u32) -> Fail {
        match self.lookup(vr) {
            None => Fail::Error(format!("unknown value reference {vr}")),
            Some((_, v)) => Fail::Error(format!(
                "value reference {vr} is {} of type {:?}, not String",
                v.name, v.ty
            )),
        }
    }

    /// Sets the instance time and the store slot of the independent variable.
    pub fn set_time(&mut self, t: f64) {
        self.sim.time = t;
        if let Some(slot) = self.time_index.and_then(|i| self.sim.store.real.get_mut(i)) {
            *slot = t;
        }
    }

    /// fmi2Get{Real,Integer,Boolean}: validates every value reference, then writes.
    pub fn get_values<K: Kind>(&self, vrs: &[u32], out: &mut [K::C]) -> CallResult {
        for vr in vrs {
            let (_, v) = self.resolve(*vr, K::TY)?;
            if K::get(self, v).is_none() {
                return Err(Fail::Error(format!(
                    "internal: no store slot for {}",
                    v.name
                )));
            }
        }
        for (vr, o) in vrs.iter().zip(out.iter_mut()) {
            let (_, v) = self.resolve(*vr, K::TY)?;
            if let Some(x) = K::get(self, v) {
                *o = x;
            }
        }
        Ok(Status::Ok)
    }

    /// fmi2Set{Real,Integer,Boolean}: validates all entries (settability, finiteness,
    /// parameter ranges) before applying any (VAR-04, SM-04); out-of-range inputs are
    /// clamped with one warning per variable per run (VAR-05).
    pub fn set_values<K: Kind>(&mut self, func: Func, vrs: &[u32], vals: &[K::C]) -> CallResult {
        let state = self.sim.mode;
        for (vr, x) in vrs.iter().zip(vals.iter()) {
            let (_, v) = self.resolve(*vr, K::TY)?;
            settable(v, state)
                .map_err(|e| Fail::Error(format!("cannot set {} (vr {vr}): {e}", v.name)))?;
            match K::check(v, *x) {
                Err(e) => {
                    return Err(Fail::Error(format!("{} (vr {vr}): {e}", v.name)));
                }
                Ok(Some(_)) if v.causality != Causality::Input => {
                    return Err(Fail::Error(format!(
                        "{} (vr {vr}): value {} is outside its range [{}, {}]",
                        v.name,
                        K::show(*x),
                        fmt_bound(v.min, true),
                        fmt_bound(v.max, false)
                    )));
                }
                Ok(_) => {}
            }
            if K::slot_missing(&self.sim.store, v) {
                return Err(Fail::Error(format!(
                    "internal: no store slot for {}",
                    v.name
                )));
            }
        }
        let mut warn = String::new();
        for (vr, x) in vrs.iter().zip(vals.iter()) {
            let (pos, v) = self.resolve(*vr, K::TY)?;
            let (val, clamped) = match K::check(v, *x) {
                Ok(Some(c)) => (c, true),
                _ => (*x, false),
            };
            K::put(&mut self.sim.store, v, val);
            if clamped {
                if let Some(cnt) = self.sim.clamp_counts.get_mut(pos) {
                    *cnt = cnt.saturating_add(1);
                    if *cnt == 1 {
                        if !warn.is_empty() {
                            warn.push_str("; ");
                        }
                        warn.push_str(&format!(
                            "input {} (vr {vr}) = {} is outside [{}, {}], clamped to {} (reported once per run)",
                            v.name,
                            K::show(*x),
                            fmt_bound(v.min, true),
                            fmt_bound(v.max, false),
                            K::show(val)
                        ));
                    }
                }
            }
        }
        if warn.is_empty() {
            Ok(Status::Ok)
        } else {
            self.emit(Status::Warning, func.name(), &warn);
            Ok(Status::Warning)
        }
    }

    // ---------------------------------------------------------------- life cycle

    /// SETUP-01/02.
    pub fn setup_experiment(
        &mut self,
        tolerance: Option<f64>,
        start: f64,
        stop: Option<f64>,
    ) -> CallResult {
        if let Some(t) = tolerance {
            if !(t.is_finite() && t > 0.0) {
                return Err(Fail::Error(format!("tolerance {t} must be finite and > 0")));
            }
        }
        if !start.is_finite() {
            return Err(Fail::Error(format!("startTime {start} is not finite")));
        }
        if let Some(s) = stop {
            if !s.is_finite() {
                return Err(Fail::Error(format!("stopTime {s} is not finite")));
            }
            if s < start {
                return Err(Fail::Error(format!(
                    "stopTime {s} is before startTime {start}"
                )));
            }
        }
        self.sim.tolerance = tolerance;
        self.sim.start_time = start;
        self.sim.stop_time = stop;
        self.sim.setup_done = true;
        self.set_time(start);
        Ok(Status::Ok)
    }

    /// INIT-01.
    pub fn enter_initialization_mode(&mut self) -> CallResult {
        let mut status = Status::Ok;
        if !self.sim.setup_done {
            self.sim.start_time = 0.0;
            self.sim.stop_time = None;
            self.sim.tolerance = None;
            self.set_time(0.0);
            self.emit(
                Status::Warning,
                Func::EnterInitializationMode.name(),
                "fmi2SetupExperiment was not called; using startTime 0 and no stop time",
            );
            status = Status::Warning;
        }
        self.model
            .setup_experiment(self.sim.tolerance, self.sim.start_time, self.sim.stop_time);
        self.sim.mode = State::InitializationMode;
        Ok(status)
    }

    /// INIT-02: the model computes outputs at startTime.
    pub fn exit_initialization_mode(&mut self) -> CallResult {
        let func = Func::ExitInitializationMode;
        let t0 = self.sim.start_time;
        self.set_time(t0);
        let mut log = ModelLog::default();
        let res = self.model.initialize(&mut self.sim.store, t0, &mut log);
        self.set_time(t0);
        self.emit_events(func, &log.events);
        let ws = self.model_warnings(func, &log.warnings);
        match res {
            Ok(()) => {
                self.sim.mode = State::StepComplete;
                Ok(ws)
            }
            Err(e) => Err(Fail::Error(format!(
                "model initialization at t = {t0} failed: {e}"
            ))),
        }
    }

    /// SM-07, LOG-09 (summary of rate-limited warnings).
    pub fn terminate(&mut self) -> CallResult {
        let mut parts: Vec<String> = Vec::new();
        for (v, n) in self.info.variables.iter().zip(self.sim.clamp_counts.iter()) {
            if *n > 1 {
                parts.push(format!("input {} clamped {n} times", v.name));
            }
        }
        for (w, n) in &self.sim.warn_counts {
            if *n > 1 {
                parts.push(format!("model warning \"{w}\" {n} times"));
            }
        }
        if !parts.is_empty() {
            let msg = format!(
                "warnings repeated in this run (each was logged once): {}",
                parts.join("; ")
            );
            self.logger.emit(
                &self.log_cfg,
                Status::Ok,
                Category::Events,
                Func::Terminate.name(),
                &msg,
            );
        }
        self.sim.mode = State::Terminated;
        Ok(Status::Ok)
    }

    /// RST-01: back to Instantiated with start values; the model clears its state.
    pub fn reset(&mut self) -> CallResult {
        self.sim = Sim::fresh(self.info);
        self.model.reset();
        Ok(Status::Ok)
    }

    /// STEP-01..09.
    pub fn do_step(&mut self, tc: f64, h: f64) -> CallResult {
        let func = Func::DoStep;
        let t = self.sim.time;
        if !tc.is_finite() {
            return Err(Fail::Error(format!(
                "currentCommunicationPoint {tc} is not finite"
            )));
        }
        if (tc - t).abs() > time_tolerance(t) {
            return Err(Fail::Error(format!(
                "currentCommunicationPoint {tc} does not match instance time {t}"
            )));
        }
        if !(h.is_finite() && h > 0.0) {
            return Err(Fail::Error(format!(
                "communicationStepSize {h} must be finite and > 0"
            )));
        }
        let t_end = tc + h;
        if let Some(stop) = self.sim.stop_time {
            if t_end > stop + time_tolerance(stop) {
                return Err(Fail::Error(format!(
                    "currentCommunicationPoint + communicationStepSize = {t_end} is beyond stopTime {stop}"
                )));
            }
        }
        self.set_time(tc);
        let mut log = ModelLog::default();
        let res = self.model.do_step(&mut self.sim.store, tc, h, &mut log);
        self.emit_events(func, &log.events);
        let ws = self.model_warnings(func, &log.warnings);
        match res {
            Ok(StepEnd::Continue) => {
                self.set_time(t_end);
                self.sim.steps = self.sim.steps.saturating_add(1);
                Ok(ws)
            }
            Ok(StepEnd::Terminate { t_reached }) => {
                let tol = time_tolerance(t_end);
                if !(t_reached.is_finite() && t_reached >= tc - tol && t_reached <= t_end + tol) {
                    self.set_time(tc);
                    return Err(Fail::Error(format!(
                        "model requested termination at t = {t_reached}, outside the step [{tc}, {t_end}]"
                    )));
                }
                self.set_time(t_reached.clamp(tc, t_end));
                self.sim.steps = self.sim.steps.saturating_add(1);
                self.sim.terminated = true;
                self.sim.mode = State::StepFailed;
                Err(Fail::Discard(format!(
                    "the model requested the end of the simulation at t = {t_reached} (step from {tc} with h = {h}); fmi2GetBooleanStatus(fmi2Terminated) is true"
                )))
            }
            Err(e) => Err(Fail::Error(format!(
                "model failed in the step from t = {tc} with h = {h}: {e}"
            ))),
        }
    }
}

/// Type-specific parts of Get/Set.
pub trait Kind {
    /// The C value type (`fmi2Real`, `fmi2Integer`, `fmi2Boolean`).
    type C: Copy + Display;
    const TY: VarType;
    fn get(inst: &Instance, v: &VarDef) -> Option<Self::C>;
    /// `Err` if the value is never acceptable (NaN/Inf); `Ok(Some(c))` if it is outside
    /// [min, max], with `c` the clamped value; `Ok(None)` if it is in range.
    fn check(v: &VarDef, x: Self::C) -> Result<Option<Self::C>, String>;
    fn put(store: &mut VarStore, v: &VarDef, x: Self::C);
    fn slot_missing(store: &VarStore, v: &VarDef) -> bool;
    fn show(x: Self::C) -> String {
        format!("{x}")
    }
}

pub struct RealKind;
pub struct IntegerKind;
pub struct BooleanKind;

impl Kind for RealKind {
    type C = f64;
    const TY: VarType = VarType::Real;
    fn get(inst: &Instance, v: &VarDef) -> Option<f64> {
        if v.causality == Causality::Independent {
            return Some(inst.sim.time);
        }
        inst.sim.store.real.get(v.index).copied()
    }
    fn check(v: &VarDef, x: f64) -> Result<Option<f64>, String> {
        if !x.is_finite() {
            return Err(format!("value {x} is not finite"));
        }
        if let Some(lo) = v.min {
            if x < lo {
                return Ok(Some(lo));
            }
        }
        if let Some(hi) = v.max {
            if x > hi {
                return Ok(Some(hi));
            }
        }
        Ok(None)
    }
    fn put(store: &mut VarStore, v: &VarDef, x: f64) {
        if let Some(s) = store.real.get_mut(v.index) {
            *s = x;
        }
    }
    fn slot_missing(store: &VarStore, v: &VarDef) -> bool {
        store.real.get(v.index).is_none()
    }
}

impl Kind for IntegerKind {
    type C = i32;
    const TY: VarType = VarType::Integer;
    fn get(inst: &Instance, v: &VarDef) -> Option<i32> {
        inst.sim.store.int.get(v.index).copied()
    }
    fn check(v: &VarDef, x: i32) -> Result<Option<i32>, String> {
        let xf = f64::from(x);
        if let Some(lo) = v.min {
            if xf < lo {
                return Ok(Some(lo.ceil() as i32));
            }
        }
        if let Some(hi) = v.max {
            if xf > hi {
                return Ok(Some(hi.floor() as i32));
            }
        }
        Ok(None)
    }
    fn put(store: &mut VarStore, v: &VarDef, x: i32) {
        if let Some(s) = store.int.get_mut(v.index) {
            *s = x;
        }
    }
    fn slot_missing(store: &VarStore, v: &VarDef) -> bool {
        store.int.get(v.index).is_none()
    }
}

impl Kind for BooleanKind {
    type C = i32;
    const TY: VarType = VarType::Boolean;
    fn get(inst: &Instance, v: &VarDef) -> Option<i32> {
        inst.sim.store.boolean.get(v.index).map(|b| i32::from(*b))
    }
    fn check(_: &VarDef, _: i32) -> Result<Option<i32>, String> {
        Ok(None)
    }
    /// VAR-06: any non-zero value is true.
    fn put(store: &mut VarStore, v: &VarDef, x: i32) {
        if let Some(s) = store.boolean.get_mut(v.index) {
            *s = x != 0;
        }
    }
    fn slot_missing(store: &VarStore, v: &VarDef) -> bool {
        store.boolean.get(v.index).is_none()
    }
}

#[cfg(test)]
mod vr_table_tests {
    use super::*;

    #[test]
    fn the_dense_table_finds_what_the_binary_search_finds() {
        let map = vec![(0, 2), (3, 0), (7, 1), (1000, 3)];
        let t = dense_vr_table(&map);
        assert_eq!(t.len(), 1001);
        for vr in 0..1100u32 {
            let by_search = map
                .binary_search_by_key(&vr, |e| e.0)
                .ok()
                .and_then(|k| map.get(k))
                .map(|e| e.1);
            let by_table = t
                .get(vr as usize)
                .filter(|&&p| p != u32::MAX)
                .map(|&p| p as usize);
            assert_eq!(by_search, by_table, "vr {vr}");
        }
    }

    #[test]
    fn repeated_or_huge_value_references_keep_the_binary_search() {
        assert!(dense_vr_table(&[(1, 0), (1, 1)]).is_empty());
        assert!(dense_vr_table(&[(1, 0), (DENSE_VR_LIMIT, 1)]).is_empty());
        assert!(dense_vr_table(&[]).is_empty());
    }
}

//! Test-only helpers: a small probe model exercising every path of the layer (warnings,
//! events, termination, model errors, panics), a capturing logger, and a tiny random
//! generator.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    clippy::panic
)]

use super::model::{
    InstantiateContext, Model, ModelError, ModelInfo, ModelLog, StateReader, StateWriter, StepEnd,
    VarStore,
};
use super::types::*;
use super::vars::{Causality, Initial, Start, VarDef, VarType, Variability};
use std::ffi::{c_char, c_void, CStr};
use std::sync::Mutex;

#[allow(clippy::too_many_arguments)]
const fn var(
    name: &'static str,
    vr: u32,
    ty: VarType,
    index: usize,
    causality: Causality,
    variability: Variability,
    initial: Initial,
    start: Start,
    min: Option<f64>,
    max: Option<f64>,
) -> VarDef {
    VarDef {
        name,
        value_reference: vr,
        ty,
        index,
        causality,
        variability,
        initial,
        start,
        min,
        max,
        unit: "",
    }
}

pub mod vr {
    pub const TIME: u32 = 0;
    pub const U: u32 = 1;
    pub const K: u32 = 2;
    pub const P: u32 = 3;
    pub const Y: u32 = 4;
    pub const N: u32 = 10;
    pub const MODE: u32 = 11;
    pub const FLAG: u32 = 20;
    pub const ON: u32 = 21;
}

use Causality as C;
use Initial as I;
use VarType as T;
use Variability as V;

#[rustfmt::skip]
pub static PROBE_VARS: [VarDef; 9] = [
    var("time", vr::TIME, T::Real, 0, C::Independent, V::Continuous, I::None, Start::None, None, None),
    var("u", vr::U, T::Real, 1, C::Input, V::Continuous, I::None, Start::Real(0.0), Some(-1.0), Some(1.0)),
    var("k", vr::K, T::Real, 2, C::Parameter, V::Tunable, I::Exact, Start::Real(1.0), Some(0.0), Some(100.0)),
    var("p", vr::P, T::Real, 3, C::Parameter, V::Fixed, I::Exact, Start::Real(2.0), Some(0.0), Some(10.0)),
    var("y", vr::Y, T::Real, 4, C::Output, V::Continuous, I::Calculated, Start::None, None, None),
    var("n", vr::N, T::Integer, 0, C::Output, V::Discrete, I::Calculated, Start::None, None, None),
    var("mode", vr::MODE, T::Integer, 1, C::Parameter, V::Fixed, I::Exact, Start::Integer(0), Some(0.0), Some(5.0)),
    var("flag", vr::FLAG, T::Boolean, 0, C::Input, V::Discrete, I::None, Start::Boolean(false), None, None),
    var("on", vr::ON, T::Boolean, 1, C::Output, V::Discrete, I::Calculated, Start::None, None, None),
];

/// Probe behaviour: `y` integrates `k * u`, starting from `p`; `n` counts steps; `on`
/// mirrors `flag`. Special values: k = 13 panics in doStep, k = 14 fails, k = 15 requests
/// termination at the middle of the step; u = 0.5 warns, u = -0.5 emits an event;
/// mode = 3 fails initialization, mode = 4 warns in it.
#[derive(Default)]
pub struct Probe {
    x: f64,
    count: u64,
}

impl Model for Probe {
    fn initialize(
        &mut self,
        v: &mut VarStore,
        _t0: f64,
        log: &mut ModelLog,
    ) -> Result<(), ModelError> {
        if v.int[1] == 3 {
            return Err(ModelError(
                "initialization failure requested (mode = 3)".into(),
            ));
        }
        if v.int[1] == 4 {
            log.warn("init warning requested (mode = 4)");
        }
        self.x = v.real[3];
        self.count = 0;
        v.real[4] = self.x;
        v.int[0] = 0;
        v.boolean[1] = v.boolean[0];
        Ok(())
    }

    fn do_step(
        &mut self,
        v: &mut VarStore,
        t: f64,
        h: f64,
        log: &mut ModelLog,
    ) -> Result<StepEnd, ModelError> {
        let (u, k) = (v.real[1], v.real[2]);
        if k == 13.0 {
            panic!("probe panic requested (k = 13)");
        }
        if k == 14.0 {
            return Err(ModelError("step failure requested (k = 14)".into()));
        }
        self.x += k * u * h;
        self.count += 1;
        v.real[4] = self.x;
        v.int[0] = self.count as i32;
        v.boolean[1] = v.boolean[0];
        if u == 0.5 {
            log.warn("u is one half (100% #1)");
        }
        if u == -0.5 {
            log.event("u is minus one half");
        }
        if k == 15.0 {
            return Ok(StepEnd::Terminate {
                t_reached: t + h / 2.0,
            });
        }
        Ok(StepEnd::Continue)
    }

    fn reset(&mut self) {
        *self = Probe::default();
    }

    fn save_state(&self, w: &mut StateWriter) {
        w.f64(self.x);
        w.u64(self.count);
    }

    fn load_state(&mut self, r: &mut StateReader<'_>) -> Result<(), String> {
        let x = r.f64()?;
        let count = r.u64()?;
        self.x = x;
        self.count = count;
        Ok(())
    }
}

fn create_probe(_: &InstantiateContext) -> Result<Box<dyn Model>, String> {
    Ok(Box::new(Probe::default()))
}

fn create_failing(ctx: &InstantiateContext) -> Result<Box<dyn Model>, String> {
    Err(format!(
        "resources missing (looked in {:?})",
        ctx.resource_dir
    ))
}

pub const PROBE_GUID: &str = "{00000000-0000-5000-8000-000000000001}";
pub const PROBE2_GUID: &str = "{00000000-0000-5000-8000-000000000002}";
pub const FAILING_GUID: &str = "{00000000-0000-5000-8000-000000000003}";

pub static PROBE: ModelInfo = ModelInfo {
    model_identifier: "Probe",
    guid: PROBE_GUID,
    variables: &PROBE_VARS,
    model_description_xml: "",
    create: create_probe,
};

/// Same table, different GUID (cross-model state checks).
pub static PROBE2: ModelInfo = ModelInfo {
    model_identifier: "Probe2",
    guid: PROBE2_GUID,
    variables: &PROBE_VARS,
    model_description_xml: "",
    create: create_probe,
};

pub static FAILING: ModelInfo = ModelInfo {
    model_identifier: "Failing",
    guid: FAILING_GUID,
    variables: &PROBE_VARS,
    model_description_xml: "",
    create: create_failing,
};

pub static TEST_MODELS: &[&ModelInfo] = &[&PROBE, &PROBE2, &FAILING];

pub fn probe_info() -> &'static ModelInfo {
    &PROBE
}

/// xorshift64* — deterministic, good enough for property tests.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed.max(1))
    }
    pub fn next_u64(&mut self) -> u64 {
        let mut x = self.0;
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        self.0 = x;
        x.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    pub fn below(&mut self, n: usize) -> usize {
        if n == 0 {
            0
        } else {
            (self.next_u64() % n as u64) as usize
        }
    }
    pub fn byte(&mut self) -> u8 {
        (self.next_u64() >> 56) as u8
    }
}

/// One captured logger call.
#[derive(Clone, Debug, PartialEq)]
pub struct Line {
    pub instance: String,
    pub status: Status,
    pub category: String,
    pub message: String,
}

/// Logger environment: captured lines and stepFinished statuses.
#[derive(Default)]
pub struct Capture {
    pub lines: Mutex<Vec<Line>>,
    pub finished: Mutex<Vec<Status>>,
}

impl Capture {
    pub fn take(&self) -> Vec<Line> {
        std::mem::take(&mut *self.lines.lock().unwrap())
    }
}

unsafe extern "C" fn capture_logger(
    env: fmi2ComponentEnvironment,
    name: fmi2String,
    status: Status,
    category: fmi2String,
    message: fmi2String,
) {
    let cap = unsafe { &*(env as *const Capture) };
    let s = |p: *const c_char| unsafe { CStr::from_ptr(p) }.to_str().unwrap().to_owned();
    cap.lines.lock().unwrap().push(Line {
        instance: s(name),
        status,
        category: s(category),
        message: s(message),
    });
}

unsafe extern "C" fn capture_step_finished(env: fmi2ComponentEnvironment, status: Status) {
    let cap = unsafe { &*(env as *const Capture) };
    cap.finished.lock().unwrap().push(status);
}

type PlainLogger =
    unsafe extern "C" fn(fmi2ComponentEnvironment, fmi2String, Status, fmi2String, fmi2String);

/// Callbacks that record into `cap`. The non-variadic Rust function is passed as the
/// variadic logger type, as C hosts (and ctypes) do; the FMU never passes variadic args.
pub fn callbacks(
    cap: &Capture,
    with_logger: bool,
    with_step_finished: bool,
) -> fmi2CallbackFunctions {
    let logger: fmi2CallbackLogger =
        unsafe { std::mem::transmute::<PlainLogger, fmi2CallbackLogger>(capture_logger) };
    fmi2CallbackFunctions {
        logger: with_logger.then_some(logger),
        allocateMemory: None,
        freeMemory: None,
        stepFinished: with_step_finished.then_some(capture_step_finished as fmi2StepFinished),
        componentEnvironment: cap as *const Capture as *mut c_void,
    }
}

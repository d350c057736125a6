//! Hostile call sequences against the exported FMI 2.0 functions (issue 18 item 3; conformance
//! §0, SM-01..05, ABI-05, ABI-07, VAR-*, STEP-*, STAT-*, STATE-06..10, LOG-04).
//!
//! A sequence is generated from (seed, index) alone: random functions in random states with
//! random arguments — NULL pointers, wrong and huge counts, unknown, repeated and wrong-type
//! value references, NaN, ±inf, huge and denormal values, negative, zero, denormal and
//! mismatched steps, handles that are NULL, freed, garbage or an FMU state, FMU states of
//! another instance and of the other model, truncated, bit-flipped and random serialized
//! states, bad status kinds, bad instantiation arguments. Each sequence starts on a pool of
//! three instances reset to Instantiated with default logging and no FMU states, so it replays
//! alone. Every call is checked against an oracle written from fmi2-conformance.md, not from
//! the implementation:
//! - the status is one the function may return (never Fatal: a caught panic is a bug; never
//!   Pending; Discard only from DoStep and the status inquiries; Warning only where a
//!   warning exists);
//! - a call that SM-01 forbids in the current state, or whose arguments are invalid by
//!   construction, returns fmi2Error;
//! - the next state follows the SM-01 transitions (Error -> Error, SetFMUstate -> the state's
//!   mode, ...), and no other instance changes;
//! - a non-OK status comes with exactly one logStatus* line of that status when its category
//!   is enabled, an OK with none; a bad handle logs nothing anywhere;
//! - after fmi2OK or fmi2Warning no Real output and not the time is NaN or infinite.
//!
//! The process must survive all of it. A failing sequence is shrunk (calls dropped while it
//! still fails) and printed with the seed and its index.

#![allow(clippy::too_many_lines)]

use dct::fmi2::ffi::*;
use dct::fmi2::instance::Instance;
use dct::fmi2::logging::Category;
use dct::fmi2::model::ModelInfo;
use dct::fmi2::registry;
use dct::fmi2::state_machine::State;
use dct::fmi2::types::*;
use dct::fmi2::vars::{Causality, VarType};
use std::ffi::{c_char, c_void, CStr, CString};
use std::ptr::{null, null_mut};
use std::sync::Mutex;

// ------------------------------------------------------------------------------ rng

/// splitmix64: small, fast, reproducible everywhere.
#[derive(Clone)]
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Rng {
        Rng(seed)
    }
    pub fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    pub fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
    pub fn chance(&mut self, p: f64) -> bool {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64 <= p
    }
    pub fn pick<T: Copy>(&mut self, xs: &[T]) -> T {
        xs[self.below(xs.len())]
    }
    pub fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
}

// ------------------------------------------------------------------------------ calls

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Handle {
    /// Pool instance k (0 = the sequence's own instance).
    Pool(usize),
    Null,
    /// An address that was never an instance.
    Garbage,
    /// A freed instance (only used while its address is not live again).
    Stale,
    /// A live FMU state passed where a component is expected.
    StateAsInstance,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Ty {
    Real,
    Integer,
    Boolean,
}

#[derive(Clone, Debug, PartialEq)]
pub enum Vrs {
    /// `vr` NULL with this count.
    Null(usize),
    List(Vec<u32>),
    /// A valid pointer with a count beyond isize::MAX / 4.
    HugeCount,
}

#[derive(Clone, Debug, PartialEq)]
pub enum Vals {
    Null,
    Real(Vec<f64>),
    Int(Vec<i32>),
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum StRef {
    Null,
    /// Live pool state k (any instance of this model).
    Pool(usize),
    Stale,
    Garbage,
    /// A live state of the other model.
    OtherModel,
    /// Base state k of a warmed-up run (kept for the whole campaign, see `Harness::new`).
    Base(usize),
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Slot {
    /// The `fmi2FMUstate*` itself is NULL.
    NullPtr,
    /// `*slot == NULL`: allocate.
    New,
    /// Overwrite a live pool state in place.
    Pool(usize),
    Stale,
    Garbage,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Data {
    /// A serialized state of this model (blob k).
    Valid(usize),
    Truncated(usize, usize),
    BitFlip(usize, usize),
    Random(usize, u64),
    OtherModel,
    /// size 0 with a valid buffer.
    Empty,
    /// NULL buffer with this size.
    Null(usize),
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Buf {
    Null,
    /// A buffer this many bytes shorter than needed.
    Short(usize),
    Exact,
    Larger,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Tc {
    /// The instance's time (legal).
    Now,
    Offset(f64),
    Value(f64),
}

#[derive(Clone, Debug, PartialEq)]
pub enum Cats {
    /// n = 0 (all categories).
    All,
    NullList(usize),
    Names(Vec<&'static [u8]>),
}

#[derive(Clone, Debug, PartialEq)]
pub enum Call {
    SetDebugLogging(Handle, bool, Cats),
    Setup(Handle, bool, f64, f64, bool, f64),
    Enter(Handle),
    Exit(Handle),
    Terminate(Handle),
    Reset(Handle),
    Get(Handle, Ty, Vrs, bool),
    Set(Handle, Ty, Vrs, Vals),
    GetString(Handle, Vrs, bool),
    SetString(Handle, Vrs, bool),
    GetState(Handle, Slot),
    SetState(Handle, StRef),
    FreeState(Handle, Slot),
    StateSize(Handle, StRef, bool),
    Serialize(Handle, StRef, Buf),
    Deserialize(Handle, Data, Slot),
    DirectionalDerivative(Handle),
    SetInputDerivatives(Handle),
    GetOutputDerivatives(Handle),
    CancelStep(Handle),
    DoStep(Handle, Tc, f64, i32),
    /// 0 GetStatus .. 4 GetStringStatus, kind, value NULL.
    Status(Handle, u8, i32, bool),
    /// name (None = NULL), fmuType, GUID ok, functions NULL, logger NULL.
    Instantiate(Option<&'static str>, i32, bool, bool, bool),
    /// Free pool instance k and put a new one in its place.
    FreeAndReplace(usize),
    FreeInstance(Handle),
}

// ------------------------------------------------------------------------------ generation

const POOL: usize = 3;
/// Base states: StepComplete after 50 ms, 1 ms, InitializationMode, Terminated.
const BASE_STATES: usize = 4;

/// Values a hostile host might send for a Real.
fn hostile_real(rng: &mut Rng, v: Option<&dct::fmi2::vars::VarDef>) -> f64 {
    let (lo, hi) = v
        .map(|d| (d.min.unwrap_or(-1e3), d.max.unwrap_or(1e3)))
        .unwrap_or((-1e3, 1e3));
    match rng.below(14) {
        0 => f64::NAN,
        1 => f64::INFINITY,
        2 => f64::NEG_INFINITY,
        3 => f64::MAX,
        4 => -f64::MAX,
        5 => 5e-324,
        6 => -0.0,
        7 => 1e300,
        8 => lo,
        9 => hi,
        10 => lo - (hi - lo).abs() - 1.0,
        11 => hi + (hi - lo).abs() + 1.0,
        _ => lo + (hi - lo) * rng.unit(),
    }
}

fn hostile_int(rng: &mut Rng, v: Option<&dct::fmi2::vars::VarDef>) -> i32 {
    let (lo, hi) = v
        .map(|d| (d.min.unwrap_or(-5.0) as i32, d.max.unwrap_or(5.0) as i32))
        .unwrap_or((-5, 5));
    match rng.below(8) {
        0 => i32::MIN,
        1 => i32::MAX,
        2 => lo.saturating_sub(1),
        3 => hi.saturating_add(1),
        4 => -1,
        _ => lo + rng.below((hi - lo).unsigned_abs() as usize + 1) as i32,
    }
}

fn hostile_step(rng: &mut Rng) -> f64 {
    match rng.below(40) {
        0 => 0.0,
        1 => -1e-3,
        2 => f64::NAN,
        3 => f64::INFINITY,
        4 => f64::NEG_INFINITY,
        5 => 5e-324,
        6 => -0.0,
        7 => 1e-9,
        8 => 0.02,
        _ => rng.pick(&[1e-4, 2e-4, 5e-4, 1e-3]),
    }
}

pub struct Gen<'a> {
    pub info: &'static ModelInfo,
    pub rng: &'a mut Rng,
}

impl Gen<'_> {
    fn handle(&mut self) -> Handle {
        match self.rng.below(40) {
            0 => Handle::Null,
            1 => Handle::Garbage,
            2 => Handle::Stale,
            3 => Handle::StateAsInstance,
            4..=7 => Handle::Pool(1 + self.rng.below(POOL - 1)),
            _ => Handle::Pool(0),
        }
    }

    fn var_of(&mut self, ty: Ty) -> Option<&'static dct::fmi2::vars::VarDef> {
        let want = match ty {
            Ty::Real => VarType::Real,
            Ty::Integer => VarType::Integer,
            Ty::Boolean => VarType::Boolean,
        };
        let vs: Vec<&'static dct::fmi2::vars::VarDef> = self
            .info
            .variables
            .iter()
            .filter(|v| v.ty == want)
            .collect();
        (!vs.is_empty()).then(|| vs[self.rng.below(vs.len())])
    }

    fn vrs(&mut self, ty: Ty) -> (Vrs, Vec<Option<&'static dct::fmi2::vars::VarDef>>) {
        match self.rng.below(30) {
            0 => return (Vrs::Null(1 + self.rng.below(3)), vec![]),
            1 => return (Vrs::List(vec![]), vec![]),
            2 => return (Vrs::HugeCount, vec![]),
            _ => {}
        }
        let n = 1 + self.rng.below(6);
        let mut out = Vec::new();
        let mut defs = Vec::new();
        for _ in 0..n {
            match self.rng.below(25) {
                0 => {
                    out.push(self.rng.pick(&[u32::MAX, 4_000_000_000, 77_777, 99_999]));
                    defs.push(None);
                }
                1 => {
                    // a variable of another type
                    let other = self.rng.pick(&[Ty::Real, Ty::Integer, Ty::Boolean]);
                    let d = self.var_of(other);
                    out.push(d.map_or(u32::MAX, |d| d.value_reference));
                    defs.push(d);
                }
                2 if !out.is_empty() => {
                    let k = self.rng.below(out.len());
                    out.push(out[k]);
                    defs.push(defs[k]);
                }
                _ => {
                    let d = self.var_of(ty);
                    out.push(d.map_or(u32::MAX, |d| d.value_reference));
                    defs.push(d);
                }
            }
        }
        (Vrs::List(out), defs)
    }

    fn st_ref(&mut self) -> StRef {
        match self.rng.below(12) {
            0 => StRef::Null,
            1 => StRef::Stale,
            2 => StRef::Garbage,
            3 => StRef::OtherModel,
            _ => StRef::Pool(self.rng.below(8)),
        }
    }

    fn slot(&mut self) -> Slot {
        match self.rng.below(12) {
            0 => Slot::NullPtr,
            1 => Slot::Stale,
            2 => Slot::Garbage,
            3..=4 => Slot::Pool(self.rng.below(8)),
            _ => Slot::New,
        }
    }

    pub fn call(&mut self) -> Call {
        let r = &mut *self.rng;
        let which = r.below(100);
        let h = self.handle();
        match which {
            0..=2 => {
                let cats = match self.rng.below(6) {
                    0 => Cats::All,
                    1 => Cats::NullList(1 + self.rng.below(3)),
                    _ => {
                        let names: &[&'static [u8]] = &[
                            b"logFmiCalls",
                            b"logEvents",
                            b"logAll",
                            b"logStatusError",
                            b"logStatusWarning",
                            b"logStatusDiscard",
                            b"noSuchCategory",
                            b"cat%s%n#",
                            b"\xff\xfe",
                            b"",
                        ];
                        let n = 1 + self.rng.below(3);
                        Cats::Names((0..n).map(|_| self.rng.pick(names)).collect())
                    }
                };
                Call::SetDebugLogging(h, self.rng.chance(0.5), cats)
            }
            3..=6 => {
                let times = [0.0, 0.0, 0.0, 0.5, -3.0, 1e6, 1e15, 1e300, -1e300, f64::NAN];
                let start = self.rng.pick(&times);
                let tol = self
                    .rng
                    .pick(&[1e-4, 0.0, -1.0, f64::NAN, f64::INFINITY, 5e-324]);
                let stop = self
                    .rng
                    .pick(&[1.0, 10.0, 1e9, -1.0, f64::NAN, f64::INFINITY]);
                Call::Setup(
                    h,
                    self.rng.chance(0.3),
                    tol,
                    start,
                    self.rng.chance(0.3),
                    stop,
                )
            }
            7..=10 => Call::Enter(h),
            11..=14 => Call::Exit(h),
            15 => Call::Terminate(h),
            16..=17 => Call::Reset(h),
            18..=29 => {
                let ty = self
                    .rng
                    .pick(&[Ty::Real, Ty::Real, Ty::Integer, Ty::Boolean]);
                let (vrs, _) = self.vrs(ty);
                Call::Get(h, ty, vrs, self.rng.chance(0.04))
            }
            30..=44 => {
                let ty = self
                    .rng
                    .pick(&[Ty::Real, Ty::Real, Ty::Integer, Ty::Boolean]);
                let (vrs, defs) = self.vrs(ty);
                let vals = if self.rng.chance(0.04) {
                    Vals::Null
                } else {
                    let n = match &vrs {
                        Vrs::List(v) => v.len(),
                        _ => 1,
                    };
                    let d = |k: usize| defs.get(k).copied().flatten();
                    match ty {
                        Ty::Real => {
                            Vals::Real((0..n).map(|k| hostile_real(self.rng, d(k))).collect())
                        }
                        Ty::Integer => {
                            Vals::Int((0..n).map(|k| hostile_int(self.rng, d(k))).collect())
                        }
                        Ty::Boolean => Vals::Int(
                            (0..n)
                                .map(|_| self.rng.pick(&[0, 1, -1, 7, i32::MIN]))
                                .collect(),
                        ),
                    }
                };
                Call::Set(h, ty, vrs, vals)
            }
            45 => {
                let (vrs, _) = self.vrs(Ty::Real);
                Call::GetString(h, vrs, self.rng.chance(0.2))
            }
            46 => {
                let (vrs, _) = self.vrs(Ty::Real);
                Call::SetString(h, vrs, self.rng.chance(0.3))
            }
            47..=50 => Call::GetState(h, self.slot()),
            51..=53 => Call::SetState(h, self.st_ref()),
            54..=55 => Call::FreeState(h, self.slot()),
            56 => Call::StateSize(h, self.st_ref(), self.rng.chance(0.1)),
            57..=58 => {
                let buf = match self.rng.below(6) {
                    0 => Buf::Null,
                    1 => Buf::Short(1 + self.rng.below(64)),
                    2 => Buf::Larger,
                    _ => Buf::Exact,
                };
                Call::Serialize(h, self.st_ref(), buf)
            }
            59..=61 => {
                let k = self.rng.below(8);
                let data = match self.rng.below(10) {
                    0 => Data::Truncated(k, self.rng.next() as usize),
                    1 => Data::BitFlip(k, self.rng.next() as usize),
                    2 => Data::Random(self.rng.below(400), self.rng.next()),
                    3 => Data::OtherModel,
                    4 => Data::Empty,
                    5 => Data::Null(1 + self.rng.below(100)),
                    _ => Data::Valid(k),
                };
                Call::Deserialize(h, data, self.slot())
            }
            62 => match self.rng.below(4) {
                0 => Call::DirectionalDerivative(h),
                1 => Call::SetInputDerivatives(h),
                2 => Call::GetOutputDerivatives(h),
                _ => Call::CancelStep(h),
            },
            63..=74 => {
                let tc = match self.rng.below(12) {
                    0 => Tc::Offset(self.rng.pick(&[1e-3, -1e-3, 0.5, 1e-12, -1e-12])),
                    1 => Tc::Value(self.rng.pick(&[f64::NAN, f64::INFINITY, -1.0, 1e300])),
                    _ => Tc::Now,
                };
                Call::DoStep(h, tc, hostile_step(self.rng), self.rng.pick(&[0, 1, 7]))
            }
            75..=94 => Call::Status(
                h,
                self.rng.below(5) as u8,
                self.rng.pick(&[0, 1, 2, 3, 3, 2, -1, 4, i32::MAX]),
                self.rng.chance(0.1),
            ),
            95..=97 => {
                let name = self
                    .rng
                    .pick(&[None, Some(""), Some("  \t"), Some("h%s#"), Some("ok")]);
                let ty = self.rng.pick(&[1, 1, 0, 2, -1]);
                Call::Instantiate(
                    name,
                    ty,
                    self.rng.chance(0.15),
                    self.rng.chance(0.2),
                    self.rng.chance(0.2),
                )
            }
            98 if self.rng.chance(0.05) => Call::FreeAndReplace(self.rng.below(POOL)),
            _ => Call::FreeInstance(self.rng.pick(&[
                Handle::Null,
                Handle::Garbage,
                Handle::Stale,
                Handle::StateAsInstance,
            ])),
        }
    }

    /// A legal prefix bringing instance 0 into a random state, then `n` hostile calls.
    pub fn sequence(&mut self, n: usize) -> Vec<Call> {
        let mut calls = Vec::new();
        let own = Handle::Pool(0);
        if self.rng.chance(0.6) {
            // from a warmed-up run: no solver start-up cost in the hostile part
            calls.push(Call::SetState(
                own,
                StRef::Base(self.rng.below(BASE_STATES)),
            ));
            calls.extend((0..n).map(|_| self.call()));
            return calls;
        }
        let depth = self.rng.below(5);
        if depth >= 1 {
            calls.push(Call::Setup(
                own,
                false,
                0.0,
                0.0,
                self.rng.chance(0.3),
                10.0,
            ));
        }
        if depth >= 2 {
            calls.push(Call::Enter(own));
        }
        if depth >= 3 {
            // (the plant's first step after initialization costs ~5 ms, its Jacobian: steps
            // come from the hostile part, and from the warmed-up base states above)
            calls.push(Call::Exit(own));
            if self.rng.chance(0.5) {
                calls.push(Call::GetState(own, Slot::New));
            }
        }
        if depth >= 4 {
            calls.push(Call::Terminate(own));
        }
        for _ in 0..n {
            calls.push(self.call());
        }
        calls
    }
}

// ------------------------------------------------------------------------------ the harness

#[derive(Default)]
struct Capture {
    lines: Mutex<Vec<(Status, String)>>,
}

unsafe extern "C" fn logger(
    env: fmi2ComponentEnvironment,
    _name: fmi2String,
    status: Status,
    category: fmi2String,
    _message: fmi2String,
) {
    // SAFETY: env is the Capture given at instantiation; category is never NULL (LOG-01).
    let cap = unsafe { &*(env as *const Capture) };
    let cat = unsafe { CStr::from_ptr(category) }
        .to_string_lossy()
        .into_owned();
    cap.lines.lock().unwrap().push((status, cat));
}

type PlainLogger =
    unsafe extern "C" fn(fmi2ComponentEnvironment, fmi2String, Status, fmi2String, fmi2String);

fn callbacks(cap: *const Capture, with_logger: bool) -> fmi2CallbackFunctions {
    // SAFETY: the FMU never passes variadic arguments (LOG-05).
    let lg = unsafe { std::mem::transmute::<PlainLogger, fmi2CallbackLogger>(logger) };
    fmi2CallbackFunctions {
        logger: with_logger.then_some(lg),
        allocateMemory: None,
        freeMemory: None,
        stepFinished: None,
        componentEnvironment: cap as *mut c_void,
    }
}

struct Slave {
    c: fmi2Component,
    cap: Box<Capture>,
}

fn instantiate(info: &'static ModelInfo, cap: &Capture) -> fmi2Component {
    let cb = callbacks(cap, true);
    let guid = CString::new(info.guid).unwrap();
    // SAFETY: valid arguments.
    unsafe {
        fmi2Instantiate(
            c"hostile".as_ptr(),
            fmi2CoSimulation,
            guid.as_ptr(),
            c"file:///nonexistent/resources".as_ptr(),
            &cb,
            0,
            0,
        )
    }
}

impl Slave {
    fn new(info: &'static ModelInfo) -> Slave {
        let cap = Box::<Capture>::default();
        let c = instantiate(info, &cap);
        assert!(!c.is_null(), "{:?}", cap.lines.lock().unwrap());
        Slave { c, cap }
    }
    fn inst(&self) -> &Instance {
        // SAFETY: pool instances are live (checked by the registry).
        unsafe { &*registry::instance(self.c).unwrap() }
    }
    fn take_lines(&self) -> Vec<(Status, String)> {
        std::mem::take(&mut *self.cap.lines.lock().unwrap())
    }
}

/// A live pool state and the mode it was captured in.
#[derive(Clone, Copy)]
struct PoolState {
    p: fmi2FMUstate,
    mode: State,
}

pub struct Harness {
    info: &'static ModelInfo,
    pool: Vec<Slave>,
    states: Vec<PoolState>,
    stale_states: Vec<usize>,
    stale_insts: Vec<usize>,
    blobs: Vec<(Vec<u8>, State)>,
    other_blob: Vec<u8>,
    /// An instance of the other model owning `other_state`.
    other: Slave,
    other_state: fmi2FMUstate,
    garbage: Box<[u64; 64]>,
    /// Owner of the base states (never in a sequence's reach otherwise).
    base: Slave,
    base_states: Vec<PoolState>,
    /// Real outputs and time (store indices) that must stay finite.
    finite: Vec<usize>,
    pub calls: u64,
    /// How often each status was returned (index = status code), for the report.
    pub statuses: [u64; 6],
}

fn table_allows(c: &Call, s: State) -> bool {
    use State::*;
    let any = true;
    match c {
        Call::SetDebugLogging(..) | Call::Reset(_) => any,
        Call::GetState(..)
        | Call::SetState(..)
        | Call::FreeState(..)
        | Call::StateSize(..)
        | Call::Serialize(..)
        | Call::Deserialize(..) => any,
        Call::Setup(..) | Call::Enter(_) => s == Instantiated,
        Call::Exit(_) => s == InitializationMode,
        Call::Terminate(_) => matches!(s, StepComplete | StepFailed),
        Call::Get(..) | Call::GetString(..) => s != Instantiated,
        Call::Set(..) | Call::SetString(..) => {
            matches!(s, Instantiated | InitializationMode | StepComplete)
        }
        Call::DoStep(..) => s == StepComplete,
        Call::Status(..) => matches!(s, StepComplete | StepFailed | Terminated),
        // always an error (capability off, no step in progress): checked as must_fail
        Call::DirectionalDerivative(_)
        | Call::SetInputDerivatives(_)
        | Call::GetOutputDerivatives(_)
        | Call::CancelStep(_) => false,
        Call::Instantiate(..) | Call::FreeAndReplace(_) | Call::FreeInstance(_) => any,
    }
}

/// Statuses the function may ever return (fmi2-conformance §0, §5).
fn may_return(c: &Call, s: Status) -> bool {
    match s {
        Status::Ok | Status::Error => true,
        Status::Warning => matches!(
            c,
            Call::SetDebugLogging(..)
                | Call::Enter(_)
                | Call::Exit(_)
                | Call::DoStep(..)
                | Call::Terminate(_)
                | Call::Set(..)
        ),
        Status::Discard => matches!(c, Call::DoStep(..) | Call::Status(..)),
        Status::Fatal | Status::Pending => false,
    }
}

fn handle_of(c: &Call) -> Option<Handle> {
    Some(match c {
        Call::SetDebugLogging(h, ..)
        | Call::Setup(h, ..)
        | Call::Enter(h)
        | Call::Exit(h)
        | Call::Terminate(h)
        | Call::Reset(h)
        | Call::Get(h, ..)
        | Call::Set(h, ..)
        | Call::GetString(h, ..)
        | Call::SetString(h, ..)
        | Call::GetState(h, _)
        | Call::SetState(h, _)
        | Call::FreeState(h, _)
        | Call::StateSize(h, ..)
        | Call::Serialize(h, ..)
        | Call::Deserialize(h, ..)
        | Call::DirectionalDerivative(h)
        | Call::SetInputDerivatives(h)
        | Call::GetOutputDerivatives(h)
        | Call::CancelStep(h)
        | Call::DoStep(h, ..)
        | Call::Status(h, ..)
        | Call::FreeInstance(h) => *h,
        Call::Instantiate(..) | Call::FreeAndReplace(_) => return None,
    })
}

struct Outcome {
    status: Option<Status>,
    /// Invalid by construction: must be fmi2Error.
    must_fail: bool,
    /// Mode a successful SetFMUstate must restore.
    restored: Option<State>,
}

impl Harness {
    pub fn new(info: &'static ModelInfo, other_info: &'static ModelInfo) -> Harness {
        let other = Slave::new(other_info);
        let mut other_state: fmi2FMUstate = null_mut();
        // SAFETY: valid instance and slot.
        assert_eq!(
            unsafe { fmi2GetFMUstate(other.c, &mut other_state) },
            Status::Ok
        );
        let mut n = 0usize;
        unsafe { fmi2SerializedFMUstateSize(other.c, other_state, &mut n) };
        let mut other_blob = vec![0u8; n];
        unsafe { fmi2SerializeFMUstate(other.c, other_state, other_blob.as_mut_ptr().cast(), n) };
        let finite = info
            .variables
            .iter()
            .filter(|v| {
                v.ty == VarType::Real
                    && matches!(v.causality, Causality::Output | Causality::Independent)
            })
            .map(|v| v.index)
            .collect();
        let base = Slave::new(info);
        let mut base_states = Vec::new();
        let mut snap = |mode: State| {
            let mut p: fmi2FMUstate = null_mut();
            // SAFETY: live instance, valid slot.
            assert_eq!(unsafe { fmi2GetFMUstate(base.c, &mut p) }, Status::Ok);
            base_states.push(PoolState { p, mode });
        };
        // SAFETY: a legal life cycle of a live instance.
        unsafe {
            assert_eq!(fmi2SetupExperiment(base.c, 0, 0.0, 0.0, 0, 0.0), Status::Ok);
            assert_eq!(fmi2EnterInitializationMode(base.c), Status::Ok);
            snap(State::InitializationMode);
            assert_eq!(fmi2ExitInitializationMode(base.c), Status::Ok);
            assert_eq!(fmi2DoStep(base.c, 0.0, 1e-3, 1), Status::Ok);
            snap(State::StepComplete);
            for k in 1..50 {
                assert_eq!(fmi2DoStep(base.c, k as f64 * 1e-3, 1e-3, 1), Status::Ok);
            }
            snap(State::StepComplete);
            assert_eq!(fmi2Terminate(base.c), Status::Ok);
            snap(State::Terminated);
        }
        assert_eq!(base_states.len(), BASE_STATES);
        Harness {
            info,
            base,
            base_states,
            pool: (0..POOL).map(|_| Slave::new(info)).collect(),
            states: Vec::new(),
            stale_states: Vec::new(),
            stale_insts: Vec::new(),
            blobs: Vec::new(),
            other_blob,
            other,
            other_state,
            garbage: Box::new([0x5A5A_5A5A_5A5A_5A5A; 64]),
            finite,
            calls: 0,
            statuses: [0; 6],
        }
    }

    /// Every pool instance back to Instantiated with default logging, no FMU states.
    fn restart(&mut self) {
        for s in &self.pool {
            // SAFETY: live pool instances; fresh default logging (warnings, errors on).
            unsafe {
                assert_eq!(fmi2Reset(s.c), Status::Ok);
                fmi2SetDebugLogging(s.c, 0, 0, null());
                let cats = [
                    c"logStatusWarning".as_ptr(),
                    c"logStatusError".as_ptr(),
                    c"logStatusFatal".as_ptr(),
                ];
                fmi2SetDebugLogging(s.c, 1, 3, cats.as_ptr());
            }
            s.take_lines();
        }
        for st in std::mem::take(&mut self.states) {
            let mut p = st.p;
            // SAFETY: live pool state.
            unsafe { fmi2FreeFMUstate(self.base.c, &mut p) };
            self.stale_states.push(st.p as usize);
        }
        self.blobs.clear();
        self.stale_states.truncate(64);
        self.stale_insts.truncate(64);
    }

    fn component(&self, h: Handle) -> (fmi2Component, Option<usize>) {
        match h {
            Handle::Pool(k) => (self.pool[k % POOL].c, Some(k % POOL)),
            Handle::Null => (null_mut(), None),
            Handle::Garbage => (self.garbage.as_ptr().cast_mut().cast(), None),
            Handle::Stale => {
                let live = self
                    .stale_insts
                    .iter()
                    .copied()
                    .find(|a| registry::instance(*a as *mut c_void).is_none());
                (live.map_or(8 as *mut c_void, |a| a as *mut c_void), None)
            }
            Handle::StateAsInstance => (
                self.states.first().map_or(self.other_state, |s| s.p).cast(),
                None,
            ),
        }
    }

    fn stale_state(&self) -> fmi2FMUstate {
        self.stale_states
            .iter()
            .copied()
            .find(|a| registry::state(*a as *mut c_void).is_none())
            .map_or(24 as *mut c_void, |a| a as *mut c_void)
    }

    /// (pointer, must fail, mode if a live pool state)
    fn st_ptr(&self, r: StRef) -> (fmi2FMUstate, bool, Option<State>) {
        match r {
            StRef::Null => (null_mut(), true, None),
            StRef::Pool(k) if !self.states.is_empty() => {
                let s = self.states[k % self.states.len()];
                (s.p, false, Some(s.mode))
            }
            StRef::Pool(_) | StRef::Stale => (self.stale_state(), true, None),
            StRef::Garbage => (self.garbage.as_ptr().cast_mut().cast(), true, None),
            StRef::OtherModel => (self.other_state, true, None),
            StRef::Base(k) => {
                let s = self.base_states[k % BASE_STATES];
                (s.p, false, Some(s.mode))
            }
        }
    }

    fn slot_init(&self, s: Slot) -> (fmi2FMUstate, bool, Option<usize>) {
        match s {
            Slot::NullPtr | Slot::New => (null_mut(), false, None),
            Slot::Pool(k) if !self.states.is_empty() => {
                let i = k % self.states.len();
                (self.states[i].p, false, Some(i))
            }
            Slot::Pool(_) | Slot::Stale => (self.stale_state(), true, None),
            Slot::Garbage => (self.garbage.as_ptr().cast_mut().cast(), true, None),
        }
    }

    fn blob(&self, d: Data) -> (Vec<u8>, bool, Option<State>) {
        let pick = |k: usize| self.blobs.get(k % self.blobs.len().max(1)).cloned();
        match d {
            Data::Valid(k) => match pick(k) {
                Some((b, m)) => (b, false, Some(m)),
                None => (vec![1, 2, 3], true, None),
            },
            Data::Truncated(k, cut) => match pick(k) {
                Some((b, _)) => {
                    let n = cut % b.len();
                    (b[..n.max(1).min(b.len() - 1)].to_vec(), true, None)
                }
                None => (vec![9; 17], true, None),
            },
            Data::BitFlip(k, bit) => match pick(k) {
                Some((mut b, _)) => {
                    let i = bit % (b.len() * 8);
                    b[i / 8] ^= 1 << (i % 8);
                    (b, true, None)
                }
                None => (vec![7; 40], true, None),
            },
            Data::Random(n, seed) => {
                let mut r = Rng::new(seed);
                let mut b: Vec<u8> = (0..n.max(1)).map(|_| r.next() as u8).collect();
                if n > 8 && seed % 2 == 0 {
                    // a plausible header in front of the noise
                    if let Some((good, _)) = pick(seed as usize) {
                        let m = good.len().min(b.len()).min(24);
                        b[..m].copy_from_slice(&good[..m]);
                    }
                }
                (b, true, None)
            }
            Data::OtherModel => (self.other_blob.clone(), true, None),
            Data::Empty | Data::Null(_) => (vec![0u8; 8], true, None),
        }
    }

    fn record_state(&mut self, p: fmi2FMUstate, mode: State, slot: Option<usize>) {
        match slot {
            Some(i) => self.states[i] = PoolState { p, mode },
            None => {
                if !p.is_null() {
                    self.states.push(PoolState { p, mode });
                }
            }
        }
    }

    /// Executes one call; returns what the oracle needs.
    fn exec(&mut self, call: &Call, mode_before: Option<State>) -> Outcome {
        let mut must_fail = false;
        let mut restored = None;
        let h = handle_of(call).map(|h| self.component(h));
        let c = h.map_or(null_mut(), |h| h.0);
        let mut vbuf_r = [0f64; 8];
        let mut vbuf_i = [0i32; 8];
        let mut sbuf: [fmi2String; 8] = [null(); 8];
        // SAFETY (all calls below): every pointer passed is NULL or points to a buffer at
        // least as long as the count given with it (hostile, not undefined).
        let status = unsafe {
            match call {
                Call::SetDebugLogging(_, on, cats) => {
                    let names: Vec<CString> = match cats {
                        Cats::Names(v) => v
                            .iter()
                            .map(|b| CString::new(b.to_vec()).unwrap())
                            .collect(),
                        _ => vec![],
                    };
                    let ptrs: Vec<*const c_char> = names.iter().map(|s| s.as_ptr()).collect();
                    match cats {
                        Cats::All => fmi2SetDebugLogging(c, i32::from(*on), 0, null()),
                        Cats::NullList(n) => {
                            must_fail = true;
                            fmi2SetDebugLogging(c, i32::from(*on), *n, null())
                        }
                        Cats::Names(_) => {
                            if names
                                .iter()
                                .any(|n| std::str::from_utf8(n.as_bytes()).is_err())
                            {
                                must_fail = true;
                            }
                            fmi2SetDebugLogging(c, i32::from(*on), ptrs.len(), ptrs.as_ptr())
                        }
                    }
                }
                Call::Setup(_, td, tol, start, sd, stop) => {
                    must_fail = !start.is_finite()
                        || (*td && !(tol.is_finite() && *tol > 0.0))
                        || (*sd && !(stop.is_finite() && *stop >= *start));
                    fmi2SetupExperiment(c, i32::from(*td), *tol, *start, i32::from(*sd), *stop)
                }
                Call::Enter(_) => fmi2EnterInitializationMode(c),
                Call::Exit(_) => fmi2ExitInitializationMode(c),
                Call::Terminate(_) => fmi2Terminate(c),
                Call::Reset(_) => fmi2Reset(c),
                Call::Get(_, ty, vrs, null_vals) => {
                    let (vp, n, bad_vr) = self.vr_args(vrs, *ty);
                    must_fail = n > 0 && (vp.is_null() || *null_vals || bad_vr);
                    match ty {
                        Ty::Real => fmi2GetReal(c, vp, n, vptr(*null_vals, &mut vbuf_r)),
                        Ty::Integer => fmi2GetInteger(c, vp, n, vptr(*null_vals, &mut vbuf_i)),
                        Ty::Boolean => fmi2GetBoolean(c, vp, n, vptr(*null_vals, &mut vbuf_i)),
                    }
                }
                Call::Set(_, ty, vrs, Vals::Null) => {
                    let (vp, n, _) = self.vr_args(vrs, *ty);
                    must_fail = n > 0;
                    match ty {
                        Ty::Real => fmi2SetReal(c, vp, n, null()),
                        Ty::Integer => fmi2SetInteger(c, vp, n, null()),
                        Ty::Boolean => fmi2SetBoolean(c, vp, n, null()),
                    }
                }
                Call::Set(_, ty, vrs, vals) => {
                    let (vp, n, bad_vr) = self.vr_args(vrs, *ty);
                    must_fail = n > 0 && (vp.is_null() || bad_vr);
                    match vals {
                        Vals::Real(v) => {
                            let mut v = v.clone();
                            v.resize(n.min(8).max(v.len()), 0.0);
                            if v.iter().take(n).any(|x| !x.is_finite()) {
                                must_fail |= n > 0;
                            }
                            match ty {
                                Ty::Real => fmi2SetReal(c, vp, n, v.as_ptr()),
                                // a Real buffer as Integers: as many bytes, hostile but sized
                                _ => fmi2SetInteger(c, vp, n, v.as_ptr().cast()),
                            }
                        }
                        Vals::Int(v) => {
                            let mut v = v.clone();
                            v.resize(n.min(8).max(v.len()), 0);
                            match ty {
                                Ty::Boolean => fmi2SetBoolean(c, vp, n, v.as_ptr()),
                                _ => fmi2SetInteger(c, vp, n, v.as_ptr()),
                            }
                        }
                        Vals::Null => Status::Pending, // handled above
                    }
                }
                Call::GetString(_, vrs, null_vals) => {
                    let (vp, n, _) = self.vr_args(vrs, Ty::Real);
                    must_fail = n > 0;
                    let out = if *null_vals {
                        null_mut()
                    } else {
                        sbuf.as_mut_ptr()
                    };
                    fmi2GetString(c, vp, n, out)
                }
                Call::SetString(_, vrs, null_elem) => {
                    let (vp, n, _) = self.vr_args(vrs, Ty::Real);
                    must_fail = n > 0;
                    let x = c"x".as_ptr();
                    let vals: [fmi2String; 8] = [if *null_elem { null() } else { x }; 8];
                    fmi2SetString(c, vp, n, vals.as_ptr())
                }
                Call::GetState(_, slot) => {
                    let (mut p, bad, idx) = self.slot_init(*slot);
                    must_fail = bad || *slot == Slot::NullPtr;
                    let s = if *slot == Slot::NullPtr {
                        fmi2GetFMUstate(c, null_mut())
                    } else {
                        fmi2GetFMUstate(c, &mut p)
                    };
                    if s == Status::Ok {
                        if let Some(m) = mode_before {
                            self.record_state(p, m, idx);
                        }
                    }
                    s
                }
                Call::SetState(_, r) => {
                    let (p, bad, m) = self.st_ptr(*r);
                    must_fail = bad;
                    restored = m;
                    fmi2SetFMUstate(c, p)
                }
                Call::FreeState(_, slot) => {
                    let (mut p, bad, idx) = self.slot_init(*slot);
                    must_fail = bad;
                    let s = if *slot == Slot::NullPtr {
                        fmi2FreeFMUstate(c, null_mut())
                    } else {
                        fmi2FreeFMUstate(c, &mut p)
                    };
                    if s == Status::Ok {
                        if let Some(i) = idx {
                            let gone = self.states.remove(i);
                            self.stale_states.push(gone.p as usize);
                            assert!(p.is_null(), "fmi2FreeFMUstate did not clear *state");
                        }
                    }
                    s
                }
                Call::StateSize(_, r, null_out) => {
                    let (p, bad, _) = self.st_ptr(*r);
                    must_fail = bad || *null_out;
                    let mut n = 0usize;
                    let out = if *null_out {
                        null_mut()
                    } else {
                        &mut n as *mut usize
                    };
                    fmi2SerializedFMUstateSize(c, p, out)
                }
                Call::Serialize(_, r, buf) => {
                    let (p, bad, m) = self.st_ptr(*r);
                    let mut n = 0usize;
                    let known =
                        !bad && fmi2SerializedFMUstateSize(self.base.c, p, &mut n) == Status::Ok;
                    let size = match buf {
                        Buf::Null | Buf::Exact => n,
                        Buf::Short(k) => n.saturating_sub(*k),
                        Buf::Larger => n + 13,
                    };
                    must_fail =
                        bad || matches!(buf, Buf::Null) || (matches!(buf, Buf::Short(_)) && known);
                    let mut bytes = vec![0u8; size.max(1)];
                    let bp = if *buf == Buf::Null {
                        null_mut()
                    } else {
                        bytes.as_mut_ptr().cast()
                    };
                    let s = fmi2SerializeFMUstate(c, p, bp, size);
                    if s == Status::Ok && known {
                        if let Some(m) = m {
                            bytes.truncate(n);
                            self.blobs.push((bytes, m));
                            self.blobs.truncate(16);
                        }
                    }
                    s
                }
                Call::Deserialize(_, data, slot) => {
                    let (bytes, bad, m) = self.blob(*data);
                    let (mut p, bad_slot, idx) = self.slot_init(*slot);
                    must_fail = bad || bad_slot || *slot == Slot::NullPtr;
                    let (bp, size) = match data {
                        Data::Empty => (bytes.as_ptr(), 0),
                        Data::Null(n) => (null(), *n),
                        _ => (bytes.as_ptr(), bytes.len()),
                    };
                    let s = if *slot == Slot::NullPtr {
                        fmi2DeSerializeFMUstate(c, bp.cast(), size, null_mut())
                    } else {
                        fmi2DeSerializeFMUstate(c, bp.cast(), size, &mut p)
                    };
                    if s == Status::Ok {
                        if let Some(m) = m {
                            self.record_state(p, m, idx);
                        }
                    }
                    s
                }
                Call::DirectionalDerivative(_) => {
                    must_fail = true;
                    fmi2GetDirectionalDerivative(c, null(), 0, null(), 0, null(), null_mut())
                }
                Call::SetInputDerivatives(_) => {
                    must_fail = true;
                    fmi2SetRealInputDerivatives(c, null(), 0, null(), null())
                }
                Call::GetOutputDerivatives(_) => {
                    must_fail = true;
                    fmi2GetRealOutputDerivatives(c, null(), 0, null(), null_mut())
                }
                Call::CancelStep(_) => {
                    must_fail = true;
                    fmi2CancelStep(c)
                }
                Call::DoStep(_, tc, step, nsp) => {
                    let now = h
                        .and_then(|h| h.1)
                        .map_or(0.0, |k| self.pool[k].inst().sim.time);
                    let stop = h
                        .and_then(|h| h.1)
                        .and_then(|k| self.pool[k].inst().sim.stop_time);
                    let t = match tc {
                        Tc::Now => now,
                        Tc::Offset(d) => now + d,
                        Tc::Value(v) => *v,
                    };
                    let tol = 1e-9 * now.abs().max(1.0);
                    must_fail = !(step.is_finite() && *step > 0.0 && t.is_finite())
                        || (t - now).abs() > tol * 1.01
                        || stop.is_some_and(|s| t + step > s + 1e-9 * s.abs().max(1.0) * 1.01);
                    fmi2DoStep(c, t, *step, *nsp)
                }
                Call::Status(_, which, kind, null_out) => {
                    let bad_kind = !(0..=3).contains(kind);
                    must_fail = bad_kind || *null_out;
                    let mut st = Status::Ok;
                    let mut r = 0f64;
                    let mut i = 0i32;
                    let mut s: fmi2String = null();
                    let nul = *null_out;
                    match which {
                        0 => fmi2GetStatus(c, *kind, if nul { null_mut() } else { &mut st }),
                        1 => fmi2GetRealStatus(c, *kind, if nul { null_mut() } else { &mut r }),
                        2 => fmi2GetIntegerStatus(c, *kind, if nul { null_mut() } else { &mut i }),
                        3 => fmi2GetBooleanStatus(c, *kind, if nul { null_mut() } else { &mut i }),
                        _ => fmi2GetStringStatus(c, *kind, if nul { null_mut() } else { &mut s }),
                    }
                }
                Call::Instantiate(name, ty, guid_ok, null_fns, null_logger) => {
                    let cap = Capture::default();
                    let cb = callbacks(&cap, !*null_logger);
                    let n = name.map(|s| CString::new(s).unwrap());
                    let guid =
                        CString::new(if *guid_ok { self.info.guid } else { "{bad}" }).unwrap();
                    let comp = fmi2Instantiate(
                        n.as_ref().map_or(null(), |s| s.as_ptr()),
                        *ty,
                        guid.as_ptr(),
                        c"file:///tmp/x".as_ptr(),
                        if *null_fns { null() } else { &cb },
                        0,
                        0,
                    );
                    let valid = name.is_some_and(|s| !s.trim().is_empty())
                        && *ty == fmi2CoSimulation
                        && *guid_ok
                        && !*null_fns;
                    assert_eq!(!comp.is_null(), valid, "fmi2Instantiate({call:?})");
                    if !comp.is_null() {
                        fmi2FreeInstance(comp);
                        self.stale_insts.push(comp as usize);
                    }
                    return Outcome {
                        status: None,
                        must_fail: false,
                        restored: None,
                    };
                }
                Call::FreeAndReplace(k) => {
                    let old = std::mem::replace(&mut self.pool[*k], Slave::new(self.info));
                    fmi2FreeInstance(old.c);
                    self.stale_insts.push(old.c as usize);
                    // its states went with it (SM-03)
                    self.states.retain(|s| registry::state(s.p).is_some());
                    return Outcome {
                        status: None,
                        must_fail: false,
                        restored: None,
                    };
                }
                Call::FreeInstance(_) => {
                    fmi2FreeInstance(c);
                    return Outcome {
                        status: None,
                        must_fail: false,
                        restored: None,
                    };
                }
            }
        };
        Outcome {
            status: Some(status),
            must_fail,
            restored,
        }
    }

    /// (pointer, count, some entry is unknown or of another type)
    fn vr_args(&self, vrs: &Vrs, ty: Ty) -> (*const u32, usize, bool) {
        static ONE: [u32; 1] = [0];
        match vrs {
            Vrs::Null(n) => (null(), *n, true),
            Vrs::HugeCount => (ONE.as_ptr(), usize::MAX / 2, true),
            Vrs::List(v) => {
                let want = match ty {
                    Ty::Real => VarType::Real,
                    Ty::Integer => VarType::Integer,
                    Ty::Boolean => VarType::Boolean,
                };
                let bad = v.iter().any(|vr| {
                    !self
                        .info
                        .variables
                        .iter()
                        .any(|d| d.value_reference == *vr && d.ty == want)
                });
                (v.as_ptr(), v.len(), bad)
            }
        }
    }

    /// Runs one sequence; `Err` describes the first violated property.
    pub fn run(&mut self, calls: &[Call]) -> Result<(), String> {
        self.restart();
        for (k, call) in calls.iter().enumerate() {
            self.calls += 1;
            self.check(call)
                .map_err(|e| format!("call {k} {call:?}: {e}"))?;
        }
        Ok(())
    }

    fn check(&mut self, call: &Call) -> Result<(), String> {
        let target = handle_of(call).map(|h| self.component(h));
        let pool_k = target.and_then(|t| t.1);
        let modes: Vec<State> = self.pool.iter().map(|s| s.inst().sim.mode).collect();
        let before = pool_k.map(|k| modes[k]);
        for s in &self.pool {
            s.take_lines();
        }
        let out = self.exec(call, before);
        if let Some(st) = out.status {
            self.statuses[st as usize] += 1;
        }
        let Some(status) = out.status else {
            // instantiate / free: only the pool's consistency matters
            for s in &self.pool {
                if !s.take_lines().is_empty() && matches!(call, Call::FreeInstance(_)) {
                    return Err("fmi2FreeInstance of a bad handle logged".into());
                }
            }
            return Ok(());
        };
        if !may_return(call, status) {
            return Err(format!(
                "returned {status:?}, never allowed for this function"
            ));
        }
        let Some(k) = pool_k else {
            // NULL, garbage, freed or state handle: an error, nothing touched, no log
            if status != Status::Error {
                return Err(format!("bad handle answered {status:?}"));
            }
            for (j, s) in self.pool.iter().enumerate() {
                if s.inst().sim.mode != modes[j] || !s.take_lines().is_empty() {
                    return Err(format!(
                        "a bad handle changed or logged on pool instance {j}"
                    ));
                }
            }
            return Ok(());
        };
        let before = modes[k];
        let inst = self.pool[k].inst();
        let after = inst.sim.mode;
        if (!table_allows(call, before) || out.must_fail) && status != Status::Error {
            return Err(format!(
                "in {before:?}: expected fmi2Error (illegal state or invalid argument), got {status:?}"
            ));
        }
        let want = match status {
            Status::Error => Some(State::Error),
            Status::Discard if matches!(call, Call::DoStep(..)) => {
                if !inst.sim.terminated {
                    return Err("fmi2Discard from DoStep without the terminated flag".into());
                }
                Some(State::StepFailed)
            }
            Status::Ok | Status::Warning => match call {
                Call::Setup(..) | Call::Reset(_) => Some(State::Instantiated),
                Call::Enter(_) => Some(State::InitializationMode),
                Call::Exit(_) | Call::DoStep(..) => Some(State::StepComplete),
                Call::Terminate(_) => Some(State::Terminated),
                Call::SetState(..) => out.restored,
                _ => Some(before),
            },
            _ => Some(before),
        };
        if let Some(w) = want {
            if after != w {
                return Err(format!(
                    "{before:?} -> {status:?} left the instance in {after:?}, expected {w:?}"
                ));
            }
        }
        for (j, s) in self.pool.iter().enumerate() {
            if j != k && s.inst().sim.mode != modes[j] {
                return Err(format!("pool instance {j} changed from {:?}", modes[j]));
            }
        }
        // LOG-04: one logStatus* line of the returned status when its category is on
        let lines: Vec<(Status, String)> = self.pool[k]
            .take_lines()
            .into_iter()
            .filter(|(_, c)| c.starts_with("logStatus"))
            .collect();
        let cat = match status {
            Status::Warning => Some(Category::StatusWarning),
            Status::Discard => Some(Category::StatusDiscard),
            Status::Error => Some(Category::StatusError),
            _ => None,
        };
        let on = cat.is_some_and(|c| self.pool[k].inst().log_cfg.is_enabled(c));
        let expected = usize::from(on);
        let exact = !matches!(call, Call::SetDebugLogging(..));
        if (exact && lines.len() != expected)
            || lines.len() > 1
            || lines.iter().any(|l| l.0 != status)
        {
            return Err(format!("{status:?} came with the status lines {lines:?}"));
        }
        if matches!(status, Status::Ok | Status::Warning) {
            let store = &self.pool[k].inst().sim.store.real;
            if let Some(i) = self.finite.iter().find(|i| !store[**i].is_finite()) {
                let name = self
                    .info
                    .variables
                    .iter()
                    .find(|v| v.ty == VarType::Real && v.index == *i)
                    .map_or("?", |v| v.name);
                return Err(format!("after {status:?}: {name} = {}", store[*i]));
            }
        }
        Ok(())
    }

    /// Drops calls while the sequence still fails; returns the shortest found.
    pub fn shrink(&mut self, calls: &[Call]) -> Vec<Call> {
        let mut cur = calls.to_vec();
        loop {
            let mut changed = false;
            let mut i = cur.len();
            while i > 0 {
                i -= 1;
                let mut trial = cur.clone();
                trial.remove(i);
                if self.run(&trial).is_err() {
                    cur = trial;
                    changed = true;
                }
            }
            if !changed {
                return cur;
            }
        }
    }
}

fn vptr<T>(null_vals: bool, buf: &mut [T; 8]) -> *mut T {
    if null_vals {
        null_mut()
    } else {
        buf.as_mut_ptr()
    }
}

impl Drop for Harness {
    fn drop(&mut self) {
        for s in &self.pool {
            // SAFETY: live pool instances (their states go with them).
            unsafe { fmi2FreeInstance(s.c) };
        }
        unsafe {
            fmi2FreeInstance(self.other.c);
            fmi2FreeInstance(self.base.c);
        }
    }
}

/// The seeded campaign: `n` sequences of model `info` from index `from`; panics with the
/// seed, the index and the shrunk sequence on the first failure. Returns the number of calls
/// and how often each status came back.
pub fn campaign(
    info: &'static ModelInfo,
    other: &'static ModelInfo,
    seed: u64,
    from: u64,
    n: u64,
) -> (u64, [u64; 6]) {
    let mut h = Harness::new(info, other);
    for i in from..from.saturating_add(n) {
        if i > from && (i - from) % 10_000 == 0 {
            // a crash (which no test can catch) is then narrowed to 10,000 sequences
            eprintln!(
                "hostile {}: sequences {from}..{i} passed",
                info.model_identifier
            );
        }
        let mut rng = Rng::new(seed ^ i.wrapping_mul(0xA24B_AED4_963E_E407));
        let len = 1 + rng.below(24);
        let calls = Gen {
            info,
            rng: &mut rng,
        }
        .sequence(len);
        if let Err(e) = h.run(&calls) {
            let short = h.shrink(&calls);
            let again = h.run(&short).err().unwrap_or_default();
            panic!(
                "{}: hostile sequence {i} of seed {seed} failed: {e}\nshortened to {} calls ({again}):\n{}\nreproduce: HOSTILE_SEED={seed} HOSTILE_FROM={i} HOSTILE_SEQUENCES=1 cargo test --release --test hostile -- --nocapture",
                info.model_identifier,
                short.len(),
                short
                    .iter()
                    .map(|c| format!("  {c:?}"))
                    .collect::<Vec<_>>()
                    .join("\n")
            );
        }
    }
    (h.calls, h.statuses)
}

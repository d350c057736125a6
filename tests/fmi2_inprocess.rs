//! In-process master: drives the exported FMI 2.0 functions of the library (through the
//! rlib) against the registered DctPlant model, as a C host would. Only model-independent
//! properties are asserted (determinism, state exactness, reset, MD-14 start values), so the
//! test holds for any plant implementation.

use dct::fmi2::ffi::*;
use dct::fmi2::types::*;
use dct::fmi2::vars::{Causality, Initial, Start, VarDef, VarType};
use dct::fmus::{self, plant_vars};
use std::ffi::{c_void, CStr, CString};
use std::ptr::{null, null_mut};
use std::sync::Mutex;

#[derive(Default)]
struct Capture {
    lines: Mutex<Vec<(Status, String, String)>>,
    finished: Mutex<usize>,
}

unsafe extern "C" fn logger(
    env: fmi2ComponentEnvironment,
    _name: fmi2String,
    status: Status,
    category: fmi2String,
    message: fmi2String,
) {
    let cap = unsafe { &*(env as *const Capture) };
    let s = |p| unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned();
    cap.lines
        .lock()
        .unwrap()
        .push((status, s(category), s(message)));
}

unsafe extern "C" fn step_finished(env: fmi2ComponentEnvironment, _status: Status) {
    let cap = unsafe { &*(env as *const Capture) };
    *cap.finished.lock().unwrap() += 1;
}

type PlainLogger =
    unsafe extern "C" fn(fmi2ComponentEnvironment, fmi2String, Status, fmi2String, fmi2String);

fn callbacks(cap: &Capture) -> fmi2CallbackFunctions {
    // A C host's non-variadic logger passed as the variadic type (the FMU never passes
    // variadic arguments).
    let lg = unsafe { std::mem::transmute::<PlainLogger, fmi2CallbackLogger>(logger) };
    fmi2CallbackFunctions {
        logger: Some(lg),
        allocateMemory: None,
        freeMemory: None,
        stepFinished: Some(step_finished),
        componentEnvironment: cap as *const Capture as *mut c_void,
    }
}

struct Slave {
    c: fmi2Component,
    cap: Box<Capture>,
}

impl Slave {
    fn new(name: &str, logging_on: bool) -> Slave {
        let cap = Box::<Capture>::default();
        let cb = callbacks(&cap);
        let name = CString::new(name).unwrap();
        let guid = CString::new(fmus::PLANT.guid).unwrap();
        let res = CString::new("file:///tmp/dct%20test/resources").unwrap();
        let c = unsafe {
            fmi2Instantiate(
                name.as_ptr(),
                fmi2CoSimulation,
                guid.as_ptr(),
                res.as_ptr(),
                &cb,
                0,
                i32::from(logging_on),
            )
        };
        assert!(!c.is_null(), "{:?}", cap.lines.lock().unwrap());
        Slave { c, cap }
    }
    fn ok(&self, s: Status, what: &str) {
        assert!(
            s <= Status::Warning,
            "{what} -> {s:?}: {:#?}",
            self.cap.lines.lock().unwrap()
        );
    }
    fn init(&self, t0: f64) {
        unsafe {
            self.ok(fmi2SetupExperiment(self.c, 0, 0.0, t0, 0, 0.0), "setup");
            self.ok(fmi2EnterInitializationMode(self.c), "enter");
            self.ok(fmi2ExitInitializationMode(self.c), "exit");
        }
    }
    fn get_all(&self) -> (Vec<f64>, Vec<i32>, Vec<i32>) {
        let vrs = |t: VarType| -> Vec<u32> {
            plant_vars::VARIABLES
                .iter()
                .filter(|v| v.ty == t)
                .map(|v| v.value_reference)
                .collect()
        };
        let (rv, iv, bv) = (
            vrs(VarType::Real),
            vrs(VarType::Integer),
            vrs(VarType::Boolean),
        );
        let mut r = vec![0.0; rv.len()];
        let mut i = vec![0; iv.len()];
        let mut b = vec![0; bv.len()];
        unsafe {
            self.ok(
                fmi2GetReal(self.c, rv.as_ptr(), rv.len(), r.as_mut_ptr()),
                "getReal",
            );
            self.ok(
                fmi2GetInteger(self.c, iv.as_ptr(), iv.len(), i.as_mut_ptr()),
                "getInteger",
            );
            self.ok(
                fmi2GetBoolean(self.c, bv.as_ptr(), bv.len(), b.as_mut_ptr()),
                "getBoolean",
            );
        }
        (r, i, b)
    }
    /// Steps n times from step index k0 with h, returning all values after each step
    /// (Real values as bit patterns, so that comparisons are exact even for NaN).
    fn run(&self, k0: usize, n: usize, h: f64) -> Vec<(Vec<u64>, Vec<i32>, Vec<i32>)> {
        (k0..k0 + n)
            .map(|k| {
                self.ok(unsafe { fmi2DoStep(self.c, k as f64 * h, h, 1) }, "doStep");
                let (r, i, b) = self.get_all();
                (r.iter().map(|x| x.to_bits()).collect(), i, b)
            })
            .collect()
    }
    fn time(&self) -> f64 {
        let mut t = f64::NAN;
        let vr = plant_vars::vr::time;
        unsafe { self.ok(fmi2GetReal(self.c, &vr, 1, &mut t), "get time") };
        t
    }
}

impl Drop for Slave {
    fn drop(&mut self) {
        unsafe { fmi2FreeInstance(self.c) };
    }
}

const H: f64 = 1e-3;

#[test]
fn c_type_layout_matches_fmi2_headers() {
    use std::mem::{align_of, size_of};
    // fmi2TypesPlatform.h / fmi2FunctionTypes.h on x86_64 Linux (LP64).
    assert_eq!(size_of::<fmi2Real>(), 8);
    assert_eq!(size_of::<fmi2Integer>(), 4);
    assert_eq!(size_of::<fmi2Boolean>(), 4);
    assert_eq!(size_of::<fmi2ValueReference>(), 4);
    assert_eq!(size_of::<fmi2Status>(), 4);
    assert_eq!(size_of::<fmi2Component>(), 8);
    assert_eq!(size_of::<fmi2CallbackFunctions>(), 40);
    assert_eq!(align_of::<fmi2CallbackFunctions>(), 8);
    unsafe {
        assert_eq!(CStr::from_ptr(fmi2GetVersion()).to_bytes(), b"2.0");
        assert_eq!(
            CStr::from_ptr(fmi2GetTypesPlatform()).to_bytes(),
            b"default"
        );
    }
}

#[test]
fn generated_table_is_consistent_with_xml() {
    let xml = plant_vars::MODEL_DESCRIPTION_XML;
    assert!(xml.contains(&format!("guid=\"{}\"", plant_vars::GUID)));
    assert_eq!(fmus::PLANT.guid, plant_vars::GUID);
    assert_eq!(
        fmus::find_by_guid(plant_vars::GUID).map(|m| m.model_identifier),
        Some("DctPlant")
    );
    assert!(fmus::find_by_guid("{nope}").is_none());
    let g = plant_vars::GUID;
    assert!(g.len() == 38 && g.starts_with('{') && g.ends_with('}'));
    let mut pos = 0;
    for v in plant_vars::VARIABLES.iter() {
        let needle = format!(
            "name=\"{}\" valueReference=\"{}\"",
            v.name, v.value_reference
        );
        let at = xml[pos..]
            .find(&needle)
            .unwrap_or_else(|| panic!("{} missing or out of order in the XML", v.name));
        pos += at;
    }
    assert_eq!(plant_vars::VARIABLES[0].name, "time");
    assert_eq!(plant_vars::r::time, 0);
    let count = |t| plant_vars::VARIABLES.iter().filter(|v| v.ty == t).count();
    assert_eq!(count(VarType::Real), plant_vars::N_REAL);
    assert_eq!(count(VarType::Integer), plant_vars::N_INTEGER);
    assert_eq!(count(VarType::Boolean), plant_vars::N_BOOLEAN);
}

/// MD-14: after EnterInitializationMode with no sets, every initial-exact variable (and
/// every input) reads back its XML start value; every variable is gettable.
#[test]
fn start_values_read_back() {
    let s = Slave::new("md14", false);
    unsafe {
        s.ok(fmi2SetupExperiment(s.c, 0, 0.0, 0.0, 0, 0.0), "setup");
        s.ok(fmi2EnterInitializationMode(s.c), "enter");
    }
    let check = |v: &VarDef| {
        let has_start = v.causality == Causality::Input || v.initial == Initial::Exact;
        let vr = v.value_reference;
        unsafe {
            match (v.ty, v.start) {
                (VarType::Real, st) => {
                    let mut x = f64::NAN;
                    s.ok(fmi2GetReal(s.c, &vr, 1, &mut x), v.name);
                    if let (true, Start::Real(y)) = (has_start, st) {
                        assert_eq!(x.to_bits(), y.to_bits(), "{}", v.name);
                    }
                }
                (VarType::Integer, st) => {
                    let mut x = 0;
                    s.ok(fmi2GetInteger(s.c, &vr, 1, &mut x), v.name);
                    if let (true, Start::Integer(y)) = (has_start, st) {
                        assert_eq!(x, y, "{}", v.name);
                    }
                }
                (VarType::Boolean, st) => {
                    let mut x = 7;
                    s.ok(fmi2GetBoolean(s.c, &vr, 1, &mut x), v.name);
                    assert!(x == 0 || x == 1);
                    if let (true, Start::Boolean(y)) = (has_start, st) {
                        assert_eq!(x, i32::from(y), "{}", v.name);
                    }
                }
            }
        }
    };
    plant_vars::VARIABLES.iter().for_each(check);
}

#[test]
fn simulate_get_set_state_reset_free() {
    let s = Slave::new("plant", true);
    s.init(0.0);
    // An input set in StepComplete (within its range) is accepted.
    let thr = plant_vars::vr::eng_throttle_cmd;
    let x = 0.1;
    unsafe { s.ok(fmi2SetReal(s.c, &thr, 1, &x), "set throttle") };
    let mut back = 0.0;
    unsafe { s.ok(fmi2GetReal(s.c, &thr, 1, &mut back), "get throttle") };
    assert_eq!(back, x);
    let first = s.run(0, 100, H);
    assert_eq!(first.len(), 100);
    assert!((s.time() - 0.1).abs() < 1e-12);
    assert_eq!(
        *s.cap.finished.lock().unwrap(),
        100,
        "stepFinished once per doStep"
    );
    // logFmiCalls lines were produced (loggingOn).
    assert!(s
        .cap
        .lines
        .lock()
        .unwrap()
        .iter()
        .any(|(_, c, m)| c == "logFmiCalls" && m.starts_with("fmi2DoStep(")));

    // FMU state: capture at t = 0.1, run on, restore, run again: bit-identical.
    let mut st: fmi2FMUstate = null_mut();
    unsafe { s.ok(fmi2GetFMUstate(s.c, &mut st), "getFMUstate") };
    let a = s.run(100, 50, H);
    unsafe { s.ok(fmi2SetFMUstate(s.c, st), "setFMUstate") };
    let b = s.run(100, 50, H);
    assert_eq!(a, b);

    // Serialize, deserialize into a fresh instance, continue there: identical.
    let mut n = 0usize;
    unsafe { s.ok(fmi2SerializedFMUstateSize(s.c, st, &mut n), "size") };
    let mut buf = vec![0u8; n];
    unsafe {
        s.ok(
            fmi2SerializeFMUstate(s.c, st, buf.as_mut_ptr().cast(), n),
            "serialize",
        )
    };
    let t = Slave::new("restored", false);
    let mut st2: fmi2FMUstate = null_mut();
    unsafe {
        t.ok(
            fmi2DeSerializeFMUstate(t.c, buf.as_ptr().cast(), n, &mut st2),
            "deserialize",
        );
        t.ok(fmi2SetFMUstate(t.c, st2), "set deserialized");
    }
    assert!((t.time() - 0.1).abs() < 1e-12);
    assert_eq!(t.run(100, 50, H), a);
    // A corrupted buffer is rejected and leaves the handle untouched.
    buf[n / 2] ^= 0x01;
    let mut st3: fmi2FMUstate = null_mut();
    assert_eq!(
        unsafe { fmi2DeSerializeFMUstate(t.c, buf.as_ptr().cast(), n, &mut st3) },
        Status::Error
    );
    assert!(st3.is_null());
    unsafe {
        // FMU-state functions stay allowed in Error (SM-01); Reset recovers.
        assert_eq!(fmi2FreeFMUstate(t.c, &mut st2), Status::Ok);
        assert_eq!(fmi2Reset(t.c), Status::Ok);
        assert!(st2.is_null());
        assert_eq!(fmi2FreeFMUstate(s.c, &mut st), Status::Ok);
    }

    // Reset: a rerun is bit-identical to the first run.
    unsafe { s.ok(fmi2Reset(s.c), "reset") };
    s.init(0.0);
    unsafe { s.ok(fmi2SetReal(s.c, &thr, 1, &x), "set throttle") };
    assert_eq!(s.run(0, 100, H), first);
    unsafe { s.ok(fmi2Terminate(s.c), "terminate") };
    assert_eq!(unsafe { fmi2DoStep(s.c, 0.1, H, 0) }, Status::Error);
}

#[test]
fn wrong_guid_is_refused_with_expected_and_received() {
    let cap = Capture::default();
    let cb = callbacks(&cap);
    let name = CString::new("x").unwrap();
    let guid = CString::new("{00000000-0000-0000-0000-000000000000}").unwrap();
    let c = unsafe { fmi2Instantiate(name.as_ptr(), 1, guid.as_ptr(), null(), &cb, 0, 0) };
    assert!(c.is_null());
    let lines = cap.lines.lock().unwrap();
    assert_eq!(lines.len(), 1);
    assert_eq!(lines[0].0, Status::Error);
    assert!(lines[0]
        .2
        .contains("{00000000-0000-0000-0000-000000000000}"));
    assert!(lines[0].2.contains(plant_vars::GUID));
}

/// THR-01: two instances stepped concurrently in two threads give the sequential result.
#[test]
fn two_threads_identical_results() {
    let sequential = {
        let s = Slave::new("seq", false);
        s.init(0.0);
        s.run(0, 200, H)
    };
    let handles: Vec<_> = (0..2)
        .map(|k| {
            std::thread::spawn(move || {
                let s = Slave::new(&format!("thread{k}"), false);
                s.init(0.0);
                s.run(0, 200, H)
            })
        })
        .collect();
    for h in handles {
        assert_eq!(h.join().unwrap(), sequential);
    }
}

/// THR-02: one instance may be called from different threads at different times.
#[test]
fn instance_moves_between_threads() {
    let s = Slave::new("mover", false);
    s.init(0.0);
    let reference = {
        let r = Slave::new("ref", false);
        r.init(0.0);
        r.run(0, 20, H)
    };
    let c = s.c as usize;
    let out = std::thread::spawn(move || {
        let c = c as fmi2Component;
        let mut v = 0.0;
        let vr = plant_vars::vr::time;
        for k in 0..20 {
            assert!(unsafe { fmi2DoStep(c, k as f64 * H, H, 0) } <= Status::Warning);
        }
        unsafe { fmi2GetReal(c, &vr, 1, &mut v) };
        v
    })
    .join()
    .unwrap();
    assert!((out - 0.02).abs() < 1e-12);
    let mut st: fmi2FMUstate = null_mut();
    unsafe {
        fmi2GetFMUstate(s.c, &mut st);
        fmi2Reset(s.c);
    }
    s.init(0.0);
    assert_eq!(s.run(0, 20, H), reference);
}

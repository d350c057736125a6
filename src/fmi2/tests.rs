//! Behaviour tests of the FMI layer through its exported functions, on the probe model
//! (`test_support`), independent of the physics models.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    clippy::panic
)]

use super::ffi::*;
use super::registry;
use super::test_support::{
    callbacks, vr, Capture, Line, FAILING_GUID, PROBE2_GUID, PROBE_GUID, TEST_MODELS,
};
use super::types::*;
use std::ffi::{c_void, CString};
use std::ptr::{null, null_mut};

struct H {
    cap: Box<Capture>,
    c: fmi2Component,
}

fn instantiate(
    cap: &Capture,
    name: Option<&str>,
    ty: fmi2Type,
    guid: Option<&str>,
    res: Option<&str>,
    logging_on: bool,
    with_logger: bool,
) -> fmi2Component {
    let cb = callbacks(cap, with_logger, true);
    let name = name.map(|s| CString::new(s).unwrap());
    let guid = guid.map(|s| CString::new(s).unwrap());
    let res = res.map(|s| CString::new(s).unwrap());
    let p = |s: &Option<CString>| s.as_ref().map_or(null(), |c| c.as_ptr());
    unsafe {
        instantiate_from(
            TEST_MODELS,
            p(&name),
            ty,
            p(&guid),
            p(&res),
            &cb,
            0,
            i32::from(logging_on),
        )
    }
}

impl H {
    fn new(logging_on: bool) -> H {
        Self::with_guid(PROBE_GUID, logging_on)
    }
    fn with_guid(guid: &str, logging_on: bool) -> H {
        let cap = Box::<Capture>::default();
        let c = instantiate(
            &cap,
            Some("probe %s #1"),
            fmi2CoSimulation,
            Some(guid),
            Some("file:///tmp/some%20dir/resources"),
            logging_on,
            true,
        );
        assert!(!c.is_null());
        H { cap, c }
    }
    fn lines(&self) -> Vec<Line> {
        self.cap.take()
    }
    fn init(&self, stop: Option<f64>) {
        unsafe {
            assert_eq!(
                fmi2SetupExperiment(
                    self.c,
                    0,
                    0.0,
                    0.0,
                    i32::from(stop.is_some()),
                    stop.unwrap_or(0.0)
                ),
                Status::Ok
            );
            assert_eq!(fmi2EnterInitializationMode(self.c), Status::Ok);
            assert_eq!(fmi2ExitInitializationMode(self.c), Status::Ok);
        }
    }
    fn get_r(&self, v: u32) -> (Status, f64) {
        let mut x = f64::NAN;
        let s = unsafe { fmi2GetReal(self.c, &v, 1, &mut x) };
        (s, x)
    }
    fn r(&self, v: u32) -> f64 {
        let (s, x) = self.get_r(v);
        assert_eq!(s, Status::Ok);
        x
    }
    fn i(&self, v: u32) -> i32 {
        let mut x = -99;
        assert_eq!(unsafe { fmi2GetInteger(self.c, &v, 1, &mut x) }, Status::Ok);
        x
    }
    fn b(&self, v: u32) -> i32 {
        let mut x = -99;
        assert_eq!(unsafe { fmi2GetBoolean(self.c, &v, 1, &mut x) }, Status::Ok);
        x
    }
    fn set_r(&self, v: u32, x: f64) -> Status {
        unsafe { fmi2SetReal(self.c, &v, 1, &x) }
    }
    fn set_i(&self, v: u32, x: i32) -> Status {
        unsafe { fmi2SetInteger(self.c, &v, 1, &x) }
    }
    fn step(&self, t: f64, h: f64) -> Status {
        unsafe { fmi2DoStep(self.c, t, h, 0) }
    }
    fn all(&self) -> (Vec<f64>, Vec<i32>, Vec<i32>) {
        let rv = [vr::TIME, vr::U, vr::K, vr::P, vr::Y];
        let iv = [vr::N, vr::MODE];
        let bv = [vr::FLAG, vr::ON];
        let mut r = vec![0.0; 5];
        let mut i = vec![0; 2];
        let mut b = vec![0; 2];
        unsafe {
            assert!(fmi2GetReal(self.c, rv.as_ptr(), 5, r.as_mut_ptr()) <= Status::Warning);
            assert!(fmi2GetInteger(self.c, iv.as_ptr(), 2, i.as_mut_ptr()) <= Status::Warning);
            assert!(fmi2GetBoolean(self.c, bv.as_ptr(), 2, b.as_mut_ptr()) <= Status::Warning);
        }
        (r, i, b)
    }
}

impl Drop for H {
    fn drop(&mut self) {
        unsafe { fmi2FreeInstance(self.c) };
    }
}

fn errors(lines: &[Line]) -> Vec<&Line> {
    lines.iter().filter(|l| l.status == Status::Error).collect()
}

fn one_error(lines: &[Line], needles: &[&str]) {
    let e = errors(lines);
    assert_eq!(e.len(), 1, "{lines:#?}");
    assert_eq!(e[0].category, "logStatusError");
    for n in needles {
        assert!(e[0].message.contains(n), "{:?} lacks {n:?}", e[0].message);
    }
}

#[test]
fn static_strings() {
    unsafe {
        assert_eq!(
            std::ffi::CStr::from_ptr(fmi2GetTypesPlatform())
                .to_str()
                .unwrap(),
            "default"
        );
        assert_eq!(
            std::ffi::CStr::from_ptr(fmi2GetVersion()).to_str().unwrap(),
            "2.0"
        );
    }
}

#[test]
fn normal_run() {
    let h = H::new(false);
    h.init(Some(1.0));
    assert_eq!(h.r(vr::Y), 2.0);
    assert_eq!(h.set_r(vr::U, 0.25), Status::Ok);
    let dt = 1e-3;
    for n in 0..100 {
        assert_eq!(h.step(n as f64 * dt, dt), Status::Ok);
    }
    assert_eq!(h.r(vr::TIME), 100.0 * dt);
    assert_eq!(h.i(vr::N), 100);
    assert!((h.r(vr::Y) - (2.0 + 0.25 * 0.1)).abs() < 1e-12);
    unsafe { assert_eq!(fmi2Terminate(h.c), Status::Ok) };
    // SM-07: readable after Terminate, DoStep illegal.
    assert!((h.r(vr::Y) - 2.025).abs() < 1e-12);
    assert_eq!(h.step(0.1, dt), Status::Error);
    assert!(h.lines().iter().all(|l| l.status != Status::Warning));
}

#[test]
fn logger_gets_instance_name_and_escaped_text() {
    let h = H::new(true);
    h.init(None);
    h.set_r(vr::U, 0.5);
    assert_eq!(h.step(0.0, 0.1), Status::Warning);
    let lines = h.lines();
    assert!(lines.iter().all(|l| l.instance == "probe %s #1"));
    let w: Vec<_> = lines
        .iter()
        .filter(|l| l.status == Status::Warning)
        .collect();
    assert_eq!(w.len(), 1);
    assert_eq!(w[0].category, "logStatusWarning");
    assert!(w[0].message.starts_with("fmi2DoStep: "));
    assert!(w[0].message.contains("100%% ##1"), "{}", w[0].message);
    // logFmiCalls lines for every call
    assert!(lines.iter().any(|l| l.category == "logFmiCalls"
        && l.message
            .starts_with("fmi2DoStep(currentCommunicationPoint=0")));
    assert!(lines.iter().any(|l| l.category == "logFmiCalls"
        && l.message
            .starts_with("fmi2SetReal(nvr=1, vr=[1], value=[0.5]) -> fmi2OK")));
    // Identical warning again: rate-limited (status OK, no line); counted at Terminate.
    assert_eq!(h.step(0.1, 0.1), Status::Ok);
    assert!(h.lines().iter().all(|l| l.status != Status::Warning));
    unsafe { assert_eq!(fmi2Terminate(h.c), Status::Ok) };
    let lines = h.lines();
    assert!(
        lines
            .iter()
            .any(|l| l.category == "logEvents" && l.message.contains("2 times")),
        "{lines:#?}"
    );
}

#[test]
fn model_events_are_logged_when_enabled() {
    let h = H::new(true);
    h.init(None);
    h.set_r(vr::U, -0.5);
    h.lines();
    assert_eq!(h.step(0.0, 0.1), Status::Ok);
    let lines = h.lines();
    assert!(lines
        .iter()
        .any(|l| l.category == "logEvents" && l.message == "fmi2DoStep: u is minus one half"));
    let q = H::new(false);
    q.init(None);
    q.set_r(vr::U, -0.5);
    q.step(0.0, 0.1);
    assert!(q.lines().is_empty());
}

#[test]
fn illegal_call_enters_error_and_reset_recovers() {
    let h = H::new(false);
    assert_eq!(h.step(0.0, 0.1), Status::Error);
    one_error(&h.lines(), &["fmi2DoStep", "Instantiated", "StepComplete"]);
    // Error state: Get allowed (b), Set/DoStep not, Reset recovers.
    assert_eq!(h.get_r(vr::Y).0, Status::Ok);
    assert_eq!(h.set_r(vr::U, 0.1), Status::Error);
    one_error(&h.lines(), &["fmi2SetReal", "Error"]);
    unsafe { assert_eq!(fmi2Reset(h.c), Status::Ok) };
    h.init(None);
    assert_eq!(h.step(0.0, 0.1), Status::Ok);
}

#[test]
fn get_in_instantiated_is_illegal() {
    let h = H::new(false);
    assert_eq!(h.get_r(vr::Y).0, Status::Error);
    one_error(&h.lines(), &["fmi2GetReal", "Instantiated"]);
}

#[test]
fn set_is_atomic_and_validates_vrs_and_types() {
    let h = H::new(false);
    h.init(None);
    let before = h.all();
    let vrs = [vr::U, 999];
    let vals = [0.3, 1.0];
    assert_eq!(
        unsafe { fmi2SetReal(h.c, vrs.as_ptr(), 2, vals.as_ptr()) },
        Status::Error
    );
    one_error(&h.lines(), &["fmi2SetReal", "unknown value reference 999"]);
    unsafe { fmi2Reset(h.c) };
    h.init(None);
    assert_eq!(h.all(), before);
    // Wrong type
    let mut x = 0;
    assert_eq!(
        unsafe { fmi2GetInteger(h.c, &vr::Y, 1, &mut x) },
        Status::Error
    );
    one_error(&h.lines(), &["value reference 4", "y", "Real", "Integer"]);
}

#[test]
fn nvr_zero_and_null_pointers() {
    let h = H::new(false);
    h.init(None);
    unsafe {
        assert_eq!(fmi2GetReal(h.c, null(), 0, null_mut()), Status::Ok);
        assert_eq!(fmi2SetReal(h.c, null(), 0, null()), Status::Ok);
        assert_eq!(fmi2GetReal(h.c, null(), 1, null_mut()), Status::Error);
    }
    one_error(&h.lines(), &["vr is NULL"]);
    unsafe {
        fmi2Reset(h.c);
    }
    h.init(None);
    let mut x = 0.0;
    unsafe {
        assert_eq!(fmi2GetReal(h.c, &vr::Y, 1, &mut x), Status::Ok);
        assert_eq!(fmi2GetReal(h.c, &vr::Y, 1, null_mut()), Status::Error);
    }
}

#[test]
fn settability_per_state() {
    let h = H::new(false);
    // Instantiated: inputs and parameters.
    assert_eq!(h.set_r(vr::P, 3.0), Status::Ok);
    assert_eq!(h.set_r(vr::U, 0.1), Status::Ok);
    assert_eq!(h.set_r(vr::Y, 1.0), Status::Error);
    one_error(&h.lines(), &["cannot set y", "outputs"]);
    unsafe { fmi2Reset(h.c) };
    assert_eq!(h.set_r(vr::TIME, 1.0), Status::Error);
    one_error(&h.lines(), &["cannot set time", "independent"]);
    unsafe { fmi2Reset(h.c) };
    h.init(None);
    // StepComplete: inputs and tunable parameters only.
    assert_eq!(h.set_r(vr::K, 2.0), Status::Ok);
    assert_eq!(h.set_r(vr::U, 0.1), Status::Ok);
    assert_eq!(h.set_r(vr::P, 1.0), Status::Error);
    one_error(&h.lines(), &["cannot set p", "fixed"]);
}

#[test]
fn nan_inf_and_parameter_range_are_illegal() {
    let h = H::new(false);
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        assert_eq!(h.set_r(vr::U, bad), Status::Error);
        one_error(&h.lines(), &["u (vr 1)", "not finite"]);
        unsafe { fmi2Reset(h.c) };
    }
    assert_eq!(h.set_r(vr::P, 11.0), Status::Error);
    one_error(&h.lines(), &["p (vr 3)", "11", "[0, 10]"]);
    unsafe { fmi2Reset(h.c) };
    assert_eq!(h.set_i(vr::MODE, 6), Status::Error);
    one_error(&h.lines(), &["mode (vr 11)", "6", "[0, 5]"]);
}

#[test]
fn out_of_range_inputs_are_clamped_and_warned_once_per_run() {
    let h = H::new(false);
    h.init(None);
    assert_eq!(h.set_r(vr::U, 2.0), Status::Warning);
    let l = h.lines();
    assert_eq!(l.len(), 1);
    assert_eq!(l[0].status, Status::Warning);
    assert!(l[0].message.contains("clamped to 1"), "{}", l[0].message);
    assert_eq!(h.r(vr::U), 1.0);
    assert_eq!(h.set_r(vr::U, -3.0), Status::Ok);
    assert_eq!(h.r(vr::U), -1.0);
    assert!(h.lines().is_empty());
    // Reset starts a new run: warned again.
    unsafe { fmi2Reset(h.c) };
    h.init(None);
    assert_eq!(h.set_r(vr::U, 2.0), Status::Warning);
}

#[test]
fn boolean_nonzero_is_true_and_get_writes_0_or_1() {
    let h = H::new(false);
    h.init(None);
    let v = 42;
    assert_eq!(unsafe { fmi2SetBoolean(h.c, &vr::FLAG, 1, &v) }, Status::Ok);
    assert_eq!(h.b(vr::FLAG), 1);
    h.step(0.0, 0.1);
    assert_eq!(h.b(vr::ON), 1);
    let v = 0;
    unsafe { fmi2SetBoolean(h.c, &vr::FLAG, 1, &v) };
    assert_eq!(h.b(vr::FLAG), 0);
}

#[test]
fn string_functions_reject_every_vr() {
    let h = H::new(false);
    h.init(None);
    let mut s: fmi2String = null();
    unsafe {
        assert_eq!(fmi2GetString(h.c, null(), 0, null_mut()), Status::Ok);
        assert_eq!(fmi2GetString(h.c, &vr::Y, 1, &mut s), Status::Error);
    }
    one_error(&h.lines(), &["not String"]);
}

#[test]
fn do_step_time_rules() {
    let h = H::new(false);
    h.init(Some(1.0));
    // within δ
    assert_eq!(h.step(1e-10, 0.1), Status::Ok);
    assert_eq!(h.r(vr::TIME), 1e-10 + 0.1);
    assert_eq!(h.step(0.30000000000000004, 0.1), Status::Error);
    one_error(
        &h.lines(),
        &[
            "0.30000000000000004",
            "does not match instance time 0.1000000001",
        ],
    );
    unsafe { fmi2Reset(h.c) };
    h.init(Some(1.0));
    for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        assert_eq!(h.step(0.0, bad), Status::Error);
        one_error(&h.lines(), &["communicationStepSize"]);
        unsafe { fmi2Reset(h.c) };
        h.init(Some(1.0));
    }
    assert_eq!(h.step(0.0, 1.0 + 1e-10), Status::Ok);
    unsafe { fmi2Reset(h.c) };
    h.init(Some(1.0));
    assert_eq!(h.step(0.0, 1.1), Status::Error);
    one_error(&h.lines(), &["stopTime 1"]);
}

#[test]
fn accumulated_time_does_not_drift() {
    let h = H::new(false);
    h.init(None);
    let mut t = 0.0;
    for _ in 0..100_000 {
        assert_eq!(h.step(t, 1e-3), Status::Ok);
        t += 1e-3;
    }
}

#[test]
fn step_finished_called_once_per_do_step() {
    let h = H::new(false);
    h.init(None);
    h.step(0.0, 0.1);
    h.step(0.5, 0.1); // illegal
    let f = std::mem::take(&mut *h.cap.finished.lock().unwrap());
    assert_eq!(f, vec![Status::Ok, Status::Error]);
}

#[test]
fn model_requested_termination_is_discard() {
    let h = H::new(true);
    h.init(None);
    h.set_r(vr::K, 15.0);
    h.lines();
    assert_eq!(h.step(0.0, 0.2), Status::Discard);
    let l = h.lines();
    let d: Vec<_> = l.iter().filter(|l| l.status == Status::Discard).collect();
    assert_eq!(d.len(), 1);
    assert_eq!(d[0].category, "logStatusDiscard");
    let mut b = 0;
    let mut t = 0.0;
    unsafe {
        assert_eq!(
            fmi2GetBooleanStatus(h.c, fmi2Terminated, &mut b),
            Status::Ok
        );
        assert_eq!(
            fmi2GetRealStatus(h.c, fmi2LastSuccessfulTime, &mut t),
            Status::Ok
        );
    }
    assert_eq!(b, 1);
    assert_eq!(t, 0.1);
    // StepFailed: DoStep illegal, Terminate allowed.
    assert_eq!(h.step(0.1, 0.1), Status::Error);
    unsafe { fmi2Reset(h.c) };
    h.init(None);
    h.set_r(vr::K, 15.0);
    h.step(0.0, 0.2);
    unsafe { assert_eq!(fmi2Terminate(h.c), Status::Ok) };
    // Without logging the discard line is not shown (LOG-02).
    let q = H::new(false);
    q.init(None);
    q.set_r(vr::K, 15.0);
    assert_eq!(q.step(0.0, 0.2), Status::Discard);
    assert!(q.lines().is_empty());
}

#[test]
fn model_error_is_error() {
    let h = H::new(false);
    h.init(None);
    h.set_r(vr::K, 14.0);
    assert_eq!(h.step(0.0, 0.1), Status::Error);
    one_error(
        &h.lines(),
        &["fmi2DoStep", "step failure requested", "StepComplete"],
    );
    assert_eq!(h.step(0.0, 0.1), Status::Error);
}

#[test]
fn initialization_failure_and_warning() {
    let h = H::new(false);
    assert_eq!(h.set_i(vr::MODE, 3), Status::Ok);
    unsafe {
        fmi2SetupExperiment(h.c, 0, 0.0, 0.0, 0, 0.0);
        fmi2EnterInitializationMode(h.c);
        assert_eq!(fmi2ExitInitializationMode(h.c), Status::Error);
    }
    one_error(&h.lines(), &["fmi2ExitInitializationMode", "mode = 3"]);
    unsafe { fmi2Reset(h.c) };
    h.set_i(vr::MODE, 4);
    unsafe {
        fmi2SetupExperiment(h.c, 0, 0.0, 0.0, 0, 0.0);
        fmi2EnterInitializationMode(h.c);
        assert_eq!(fmi2ExitInitializationMode(h.c), Status::Warning);
    }
}

#[test]
fn enter_without_setup_warns() {
    let h = H::new(false);
    assert_eq!(unsafe { fmi2EnterInitializationMode(h.c) }, Status::Warning);
    let l = h.lines();
    assert_eq!(l.len(), 1);
    assert!(l[0].message.contains("fmi2SetupExperiment was not called"));
    assert_eq!(unsafe { fmi2ExitInitializationMode(h.c) }, Status::Ok);
    assert_eq!(h.r(vr::TIME), 0.0);
}

#[test]
fn setup_experiment_validation() {
    let h = H::new(false);
    unsafe {
        assert_eq!(fmi2SetupExperiment(h.c, 0, 0.0, 1.0, 1, 0.5), Status::Error);
        fmi2Reset(h.c);
        assert_eq!(
            fmi2SetupExperiment(h.c, 0, 0.0, f64::NAN, 0, 0.0),
            Status::Error
        );
        fmi2Reset(h.c);
        assert_eq!(fmi2SetupExperiment(h.c, 1, 0.0, 0.0, 0, 0.0), Status::Error);
        fmi2Reset(h.c);
        assert_eq!(fmi2SetupExperiment(h.c, 1, 1e-6, 2.0, 1, 3.0), Status::Ok);
        // may be called repeatedly; last call wins
        assert_eq!(fmi2SetupExperiment(h.c, 0, 0.0, 5.0, 0, 0.0), Status::Ok);
        fmi2EnterInitializationMode(h.c);
        fmi2ExitInitializationMode(h.c);
    }
    assert_eq!(h.r(vr::TIME), 5.0);
    assert_eq!(h.step(5.0, 100.0), Status::Ok);
    unsafe {
        assert_eq!(fmi2SetupExperiment(h.c, 0, 0.0, 0.0, 0, 0.0), Status::Error);
    }
}

#[test]
fn panic_becomes_fatal_and_instance_stays_freeable() {
    let h = H::new(false);
    h.init(None);
    h.set_r(vr::K, 13.0);
    assert_eq!(h.step(0.0, 0.1), Status::Fatal);
    let l = h.lines();
    assert_eq!(l.len(), 1, "{l:#?}");
    assert_eq!(l[0].status, Status::Fatal);
    assert_eq!(l[0].category, "logStatusFatal");
    assert!(l[0].message.contains("probe panic requested (k = 13)"));
    assert!(
        l[0].message.contains("test_support.rs:"),
        "{}",
        l[0].message
    );
    // SM-02: everything returns Fatal without further lines.
    let mut x = 0.0;
    unsafe {
        assert_eq!(fmi2GetReal(h.c, &vr::Y, 1, &mut x), Status::Fatal);
        assert_eq!(fmi2Reset(h.c), Status::Fatal);
        assert_eq!(fmi2Terminate(h.c), Status::Fatal);
        assert_eq!(fmi2SetDebugLogging(h.c, 1, 0, null()), Status::Fatal);
        let mut s: fmi2FMUstate = null_mut();
        assert_eq!(fmi2GetFMUstate(h.c, &mut s), Status::Fatal);
    }
    assert!(h.lines().is_empty());
    // A new instance works.
    let g = H::new(false);
    g.init(None);
    assert_eq!(g.step(0.0, 0.1), Status::Ok);
}

#[test]
fn unknown_component_pointer_is_error_without_deref() {
    let mut junk = [0u64; 8];
    let c = junk.as_mut_ptr() as *mut c_void;
    unsafe {
        assert_eq!(fmi2DoStep(c, 0.0, 0.1, 0), Status::Error);
        assert_eq!(fmi2Reset(c), Status::Error);
        assert_eq!(fmi2DoStep(null_mut(), 0.0, 0.1, 0), Status::Error);
        fmi2FreeInstance(c);
        fmi2FreeInstance(null_mut());
    }
    // Freed component
    let cap = Capture::default();
    let c = instantiate(&cap, Some("x"), 1, Some(PROBE_GUID), None, false, true);
    unsafe {
        fmi2FreeInstance(c);
        assert_eq!(fmi2Reset(c), Status::Error);
        fmi2FreeInstance(c);
    }
    assert!(cap.take().is_empty());
}

#[test]
fn instantiate_rules() {
    let cap = Capture::default();
    // INST-01
    for name in [None, Some(""), Some("  \t")] {
        assert!(instantiate(&cap, name, 1, Some(PROBE_GUID), None, false, true).is_null());
        let l = cap.take();
        assert_eq!(l.len(), 1);
        assert!(l[0].message.contains("instanceName"));
    }
    // INST-02
    assert!(instantiate(&cap, Some("a"), 0, Some(PROBE_GUID), None, false, true).is_null());
    assert!(cap.take()[0].message.contains("fmuType 0"));
    // INST-03
    assert!(instantiate(&cap, Some("a"), 1, Some("{wrong}"), None, false, true).is_null());
    let l = cap.take();
    assert_eq!(l[0].status, Status::Error);
    assert_eq!(l[0].category, "logStatusError");
    assert!(l[0].message.contains("received {wrong}"));
    assert!(l[0].message.contains(PROBE_GUID));
    assert!(instantiate(&cap, Some("a"), 1, None, None, false, true).is_null());
    assert!(cap.take()[0].message.contains("expected"));
    // INST-04: NULL functions
    let g = CString::new(PROBE_GUID).unwrap();
    let n = CString::new("a").unwrap();
    let c =
        unsafe { instantiate_from(TEST_MODELS, n.as_ptr(), 1, g.as_ptr(), null(), null(), 0, 0) };
    assert!(c.is_null());
    // NULL logger: instance created, never logs.
    let c = instantiate(&cap, Some("a"), 1, Some(PROBE_GUID), None, true, false);
    assert!(!c.is_null());
    unsafe {
        assert_eq!(fmi2DoStep(c, 0.0, 0.1, 0), Status::Error);
        fmi2FreeInstance(c);
    }
    // Model creation failure
    assert!(instantiate(
        &cap,
        Some("a"),
        1,
        Some(FAILING_GUID),
        Some("file:///r"),
        false,
        true
    )
    .is_null());
    let l = cap.take();
    assert!(l[0].message.contains("resources missing"), "{l:?}");
    // Bad resource URIs are tolerated (model needs none).
    for res in ["http://x/y", "file://host/x", "", "file:///a%zz"] {
        let c = instantiate(&cap, Some("a"), 1, Some(PROBE_GUID), Some(res), false, true);
        assert!(!c.is_null(), "{res}");
        unsafe { fmi2FreeInstance(c) };
    }
    // Distinct handles
    let a = H::new(false);
    let b = H::new(false);
    assert_ne!(a.c, b.c);
}

#[test]
fn set_debug_logging() {
    let h = H::new(false);
    h.init(None);
    unsafe {
        assert_eq!(fmi2SetDebugLogging(h.c, 1, 0, null()), Status::Ok);
    }
    h.step(0.0, 0.1);
    assert!(h.lines().iter().any(|l| l.category == "logFmiCalls"));
    let names = [
        CString::new("logFmiCalls").unwrap(),
        CString::new("bogus").unwrap(),
    ];
    let ptrs: Vec<fmi2String> = names.iter().map(|c| c.as_ptr()).collect();
    unsafe {
        assert_eq!(
            fmi2SetDebugLogging(h.c, 0, 2, ptrs.as_ptr()),
            Status::Warning
        );
    }
    let l = h.lines();
    let w: Vec<_> = l.iter().filter(|l| l.status == Status::Warning).collect();
    assert_eq!(w.len(), 1);
    assert!(w[0].message.contains("\"bogus\""));
    h.step(0.1, 0.1);
    assert!(h.lines().iter().all(|l| l.category != "logFmiCalls"));
    unsafe {
        assert_eq!(fmi2SetDebugLogging(h.c, 1, 1, null()), Status::Error);
    }
    // logAll switches everything
    let h = H::new(false);
    let all = CString::new("logAll").unwrap();
    let p = all.as_ptr();
    unsafe { assert_eq!(fmi2SetDebugLogging(h.c, 1, 1, &p), Status::Ok) };
    h.init(None);
    assert!(h.lines().iter().any(|l| l.category == "logFmiCalls"));
    unsafe { assert_eq!(fmi2SetDebugLogging(h.c, 0, 0, null()), Status::Ok) };
    h.step(5.0, 0.1);
    assert!(h.lines().is_empty(), "all categories off, even errors");
}

#[test]
fn status_functions() {
    let h = H::new(true);
    h.init(None);
    h.lines();
    let mut st = Status::Ok;
    let mut r = 0.0;
    let mut i = 0;
    let mut b = 7;
    let mut s: fmi2String = null();
    unsafe {
        assert_eq!(
            fmi2GetStatus(h.c, fmi2DoStepStatus, &mut st),
            Status::Discard
        );
        assert_eq!(
            fmi2GetStringStatus(h.c, fmi2PendingStatus, &mut s),
            Status::Discard
        );
        assert_eq!(
            fmi2GetIntegerStatus(h.c, fmi2DoStepStatus, &mut i),
            Status::Discard
        );
        assert_eq!(
            fmi2GetRealStatus(h.c, fmi2Terminated, &mut r),
            Status::Discard
        );
        assert_eq!(
            fmi2GetBooleanStatus(h.c, fmi2Terminated, &mut b),
            Status::Ok
        );
        assert_eq!(b, 0);
        assert_eq!(
            fmi2GetRealStatus(h.c, fmi2LastSuccessfulTime, &mut r),
            Status::Ok
        );
    }
    assert!(s.is_null());
    let l = h.lines();
    assert_eq!(
        l.iter()
            .filter(|l| l.category == "logStatusDiscard")
            .count(),
        4
    );
    // Still StepComplete (STAT-05).
    assert_eq!(h.step(0.0, 0.1), Status::Ok);
    unsafe {
        assert_eq!(fmi2GetRealStatus(h.c, 7, &mut r), Status::Error);
        fmi2Reset(h.c);
    }
    h.init(None);
    unsafe {
        assert_eq!(
            fmi2GetRealStatus(h.c, fmi2LastSuccessfulTime, null_mut()),
            Status::Error
        );
        fmi2Reset(h.c);
        // (g): not in Instantiated
        assert_eq!(
            fmi2GetBooleanStatus(h.c, fmi2Terminated, &mut b),
            Status::Error
        );
    }
}

#[test]
fn capability_stubs_and_cancel_step() {
    let h = H::new(false);
    h.init(None);
    unsafe {
        assert_eq!(
            fmi2GetDirectionalDerivative(h.c, null(), 0, null(), 0, null(), null_mut()),
            Status::Error
        );
    }
    one_error(&h.lines(), &["providesDirectionalDerivative"]);
    unsafe { fmi2Reset(h.c) };
    unsafe {
        assert_eq!(
            fmi2SetRealInputDerivatives(h.c, null(), 0, null(), null()),
            Status::Error
        )
    };
    one_error(&h.lines(), &["canInterpolateInputs"]);
    unsafe { fmi2Reset(h.c) };
    h.init(None);
    unsafe {
        assert_eq!(
            fmi2GetRealOutputDerivatives(h.c, null(), 0, null(), null_mut()),
            Status::Error
        )
    };
    one_error(&h.lines(), &["maxOutputDerivativeOrder"]);
    unsafe { fmi2Reset(h.c) };
    h.init(None);
    unsafe { assert_eq!(fmi2CancelStep(h.c), Status::Error) };
    one_error(&h.lines(), &["fmi2CancelStep", "synchronous"]);
}

fn run(h: &H, from: usize, to: usize) -> Vec<(f64, f64, i32)> {
    let dt = 0.01;
    (from..to)
        .map(|n| {
            let t = n as f64 * dt;
            h.set_r(vr::U, ((n * 7) % 11) as f64 / 11.0 - 0.4);
            assert!(h.step(t, dt) <= Status::Warning);
            (h.r(vr::TIME), h.r(vr::Y), h.i(vr::N))
        })
        .collect()
}

#[test]
fn fmu_state_get_set_is_exact() {
    let h = H::new(false);
    h.init(Some(10.0));
    run(&h, 0, 20);
    let mut s: fmi2FMUstate = null_mut();
    unsafe { assert_eq!(fmi2GetFMUstate(h.c, &mut s), Status::Ok) };
    assert!(!s.is_null());
    let a = run(&h, 20, 50);
    unsafe { assert_eq!(fmi2SetFMUstate(h.c, s), Status::Ok) };
    let b = run(&h, 20, 50);
    assert_eq!(a, b);
    // Overwrite in place keeps the pointer.
    let s0 = s;
    unsafe { assert_eq!(fmi2GetFMUstate(h.c, &mut s), Status::Ok) };
    assert_eq!(s, s0);
    // Set into another instance of the same model; also recovers from Error (SM-05).
    let g = H::new(false);
    g.step(0.0, 0.1); // -> Error
    unsafe { assert_eq!(fmi2SetFMUstate(g.c, s), Status::Ok) };
    assert_eq!(run(&g, 50, 60), run(&h, 50, 60));
    // Into another model: illegal.
    let other = H::with_guid(PROBE2_GUID, false);
    unsafe { assert_eq!(fmi2SetFMUstate(other.c, s), Status::Error) };
    one_error(&other.lines(), &["another model"]);
    // Free: *s = NULL; freeing NULL is OK; freed pointer is unknown afterwards.
    unsafe {
        assert_eq!(fmi2FreeFMUstate(h.c, &mut s), Status::Ok);
        assert!(s.is_null());
        assert_eq!(fmi2FreeFMUstate(h.c, &mut s), Status::Ok);
        assert_eq!(fmi2FreeFMUstate(h.c, null_mut()), Status::Ok);
        let mut dead = s0;
        assert_eq!(fmi2FreeFMUstate(h.c, &mut dead), Status::Error);
        assert_eq!(dead, s0);
    }
    one_error(&h.lines(), &["not a live state"]);
    unsafe {
        fmi2Reset(h.c);
        assert_eq!(fmi2SetFMUstate(h.c, s0), Status::Error);
        fmi2Reset(h.c);
        assert_eq!(fmi2SetFMUstate(h.c, null_mut()), Status::Error);
    }
}

#[test]
fn fmu_state_restores_mode_and_time_in_fresh_instance() {
    let h = H::new(false);
    h.init(None);
    run(&h, 0, 10);
    let mut s: fmi2FMUstate = null_mut();
    unsafe { fmi2GetFMUstate(h.c, &mut s) };
    let mut n = 0usize;
    unsafe { assert_eq!(fmi2SerializedFMUstateSize(h.c, s, &mut n), Status::Ok) };
    let mut buf = vec![0u8; n + 10];
    unsafe {
        assert_eq!(
            fmi2SerializeFMUstate(h.c, s, buf.as_mut_ptr().cast(), n - 1),
            Status::Error
        );
        fmi2Reset(h.c);
        assert_eq!(fmi2SerializeFMUstate(h.c, s, null_mut(), n), Status::Error);
        fmi2Reset(h.c);
        assert_eq!(
            fmi2SerializeFMUstate(h.c, s, buf.as_mut_ptr().cast(), n + 10),
            Status::Ok
        );
    }
    assert!(buf[n..].iter().all(|b| *b == 0), "writes exactly n bytes");
    buf.truncate(n);
    // "Another process": a fresh instance deserializes and continues at the saved time.
    let g = H::new(false);
    let mut t: fmi2FMUstate = null_mut();
    unsafe {
        assert_eq!(
            fmi2DeSerializeFMUstate(g.c, buf.as_ptr().cast(), n, &mut t),
            Status::Ok
        );
        assert_eq!(fmi2SetFMUstate(g.c, t), Status::Ok);
    }
    let h2 = H::new(false);
    h2.init(None);
    run(&h2, 0, 10);
    assert_eq!(run(&g, 10, 30), run(&h2, 10, 30));
    // Reuse a live state on deserialize; corrupted buffer leaves *s unchanged.
    let t0 = t;
    unsafe {
        assert_eq!(
            fmi2DeSerializeFMUstate(g.c, buf.as_ptr().cast(), n, &mut t),
            Status::Ok
        );
    }
    assert_eq!(t, t0);
    let mut bad = buf.clone();
    bad[n / 2] ^= 0x10;
    let mut u: fmi2FMUstate = null_mut();
    unsafe {
        assert_eq!(
            fmi2DeSerializeFMUstate(g.c, bad.as_ptr().cast(), n, &mut u),
            Status::Error
        );
    }
    assert!(u.is_null());
    one_error(&g.lines(), &["checksum mismatch"]);
    unsafe {
        fmi2Reset(g.c);
        assert_eq!(
            fmi2DeSerializeFMUstate(g.c, buf.as_ptr().cast(), n - 3, &mut u),
            Status::Error
        );
        fmi2Reset(g.c);
        assert_eq!(
            fmi2DeSerializeFMUstate(g.c, buf.as_ptr().cast(), 0, &mut u),
            Status::Error
        );
        fmi2Reset(g.c);
        assert_eq!(
            fmi2DeSerializeFMUstate(g.c, null(), n, &mut u),
            Status::Error
        );
    }
    assert!(u.is_null());
    // Another model's instance rejects the bytes (GUID).
    let other = H::with_guid(PROBE2_GUID, false);
    unsafe {
        assert_eq!(
            fmi2DeSerializeFMUstate(other.c, buf.as_ptr().cast(), n, &mut u),
            Status::Error
        );
    }
    one_error(&other.lines(), &["belongs to GUID", PROBE_GUID]);
}

#[test]
fn free_instance_frees_its_states() {
    let cap = Capture::default();
    let c = instantiate(&cap, Some("x"), 1, Some(PROBE_GUID), None, false, true);
    let mut states = vec![];
    for _ in 0..5 {
        let mut s: fmi2FMUstate = null_mut();
        unsafe { fmi2GetFMUstate(c, &mut s) };
        assert!(registry::state(s).is_some());
        states.push(s);
    }
    unsafe { fmi2FreeInstance(c) };
    for s in states {
        assert!(registry::state(s).is_none());
    }
}

#[test]
fn state_cycles_do_not_leak_registry_entries() {
    let h = H::new(false);
    h.init(None);
    let mut buf = Vec::new();
    for _ in 0..10_000 {
        let mut s: fmi2FMUstate = null_mut();
        let mut n = 0;
        unsafe {
            assert_eq!(fmi2GetFMUstate(h.c, &mut s), Status::Ok);
            fmi2SerializedFMUstateSize(h.c, s, &mut n);
            buf.resize(n, 0);
            fmi2SerializeFMUstate(h.c, s, buf.as_mut_ptr().cast(), n);
            let mut t: fmi2FMUstate = null_mut();
            assert_eq!(
                fmi2DeSerializeFMUstate(h.c, buf.as_ptr().cast(), n, &mut t),
                Status::Ok
            );
            assert_eq!(fmi2FreeFMUstate(h.c, &mut t), Status::Ok);
            assert_eq!(fmi2FreeFMUstate(h.c, &mut s), Status::Ok);
        }
    }
}

#[test]
fn reset_reruns_bit_identically() {
    let h = H::new(false);
    h.init(None);
    let a = run(&h, 0, 50);
    unsafe { fmi2Reset(h.c) };
    h.init(None);
    let b = run(&h, 0, 50);
    assert_eq!(a, b);
    let fresh = H::new(false);
    fresh.init(None);
    assert_eq!(run(&fresh, 0, 50), a);
}

#[test]
fn every_illegal_state_function_pair_logs_once_and_enters_error() {
    use super::state_machine::{allowed, Func, State};
    // Drive the instance into each state via legal prefixes, then call each function
    // the table forbids there.
    type Prefix = fn(&H);
    let prefixes: [(State, Prefix); 5] = [
        (State::Instantiated, |_| {}),
        (State::InitializationMode, |h| unsafe {
            fmi2SetupExperiment(h.c, 0, 0.0, 0.0, 0, 0.0);
            fmi2EnterInitializationMode(h.c);
        }),
        (State::StepComplete, |h| h.init(None)),
        (State::StepFailed, |h| {
            h.init(None);
            h.set_r(vr::K, 15.0);
            h.step(0.0, 0.1);
        }),
        (State::Terminated, |h| {
            h.init(None);
            unsafe { fmi2Terminate(h.c) };
        }),
    ];
    let mut b = 0;
    let mut x = 0.0;
    let mut st = Status::Ok;
    for (state, prefix) in prefixes {
        for f in [
            Func::SetupExperiment,
            Func::EnterInitializationMode,
            Func::ExitInitializationMode,
            Func::Terminate,
            Func::GetReal,
            Func::SetReal,
            Func::DoStep,
            Func::CancelStep,
            Func::GetStatus,
            Func::GetBooleanStatus,
        ] {
            if allowed(f, state) {
                continue;
            }
            let h = H::new(false);
            prefix(&h);
            h.lines();
            let s = unsafe {
                match f {
                    Func::SetupExperiment => fmi2SetupExperiment(h.c, 0, 0.0, 0.0, 0, 0.0),
                    Func::EnterInitializationMode => fmi2EnterInitializationMode(h.c),
                    Func::ExitInitializationMode => fmi2ExitInitializationMode(h.c),
                    Func::Terminate => fmi2Terminate(h.c),
                    Func::GetReal => fmi2GetReal(h.c, &vr::Y, 1, &mut x),
                    Func::SetReal => fmi2SetReal(h.c, &vr::U, 1, &0.1),
                    Func::DoStep => fmi2DoStep(h.c, 0.0, 0.1, 0),
                    Func::CancelStep => fmi2CancelStep(h.c),
                    Func::GetStatus => fmi2GetStatus(h.c, fmi2DoStepStatus, &mut st),
                    _ => fmi2GetBooleanStatus(h.c, fmi2Terminated, &mut b),
                }
            };
            assert_eq!(s, Status::Error, "{f} in {state}");
            one_error(&h.lines(), &[f.name(), state.name()]);
            // Now in Error: DoStep illegal, Reset fine.
            assert_eq!(h.step(0.0, 0.1), Status::Error);
            assert_eq!(unsafe { fmi2Reset(h.c) }, Status::Ok);
        }
    }
}

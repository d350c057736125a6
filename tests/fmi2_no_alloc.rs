//! STEP-11: fmi2DoStep and fmi2GetReal/fmi2SetReal allocate nothing on the heap in steady
//! state (logging off). Separate test binary because it installs a counting allocator; the
//! counter is thread-local so the test harness's own threads do not interfere.

mod common;
use common::allocs;

use dct::fmi2::ffi::*;
use dct::fmi2::types::*;
use dct::fmi2::vars::{Causality, VarType};
use dct::fmus::{self, plant_vars};
use std::ffi::CString;
use std::ptr::null_mut;

#[test]
fn do_step_get_set_do_not_allocate() {
    let cb = fmi2CallbackFunctions {
        logger: None,
        allocateMemory: None,
        freeMemory: None,
        stepFinished: None,
        componentEnvironment: null_mut(),
    };
    let name = CString::new("noalloc").unwrap();
    let guid = CString::new(fmus::PLANT.guid).unwrap();
    let c =
        unsafe { fmi2Instantiate(name.as_ptr(), 1, guid.as_ptr(), std::ptr::null(), &cb, 0, 0) };
    assert!(!c.is_null());
    let outputs: Vec<u32> = plant_vars::VARIABLES
        .iter()
        .filter(|v| v.ty == VarType::Real && v.causality == Causality::Output)
        .map(|v| v.value_reference)
        .collect();
    let mut values = vec![0.0; outputs.len()];
    let thr = plant_vars::vr::eng_throttle_cmd;
    let h = 1e-3;
    unsafe {
        assert_eq!(fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0), Status::Ok);
        assert_eq!(fmi2EnterInitializationMode(c), Status::Ok);
        assert!(fmi2ExitInitializationMode(c) <= Status::Warning);
        // Warm-up: let any lazily sized buffers settle.
        for k in 0..200 {
            assert!(fmi2DoStep(c, k as f64 * h, h, 0) <= Status::Warning);
        }
        let before = allocs();
        for k in 200..1200 {
            let x = 0.05 + 0.01 * ((k % 10) as f64);
            assert_eq!(fmi2SetReal(c, &thr, 1, &x), Status::Ok);
            assert!(fmi2DoStep(c, k as f64 * h, h, 0) <= Status::Warning);
            assert_eq!(
                fmi2GetReal(c, outputs.as_ptr(), outputs.len(), values.as_mut_ptr()),
                Status::Ok
            );
        }
        let n = allocs() - before;
        fmi2FreeInstance(c);
        assert_eq!(n, 0, "{n} heap allocations in 1000 steady-state steps");
    }
}

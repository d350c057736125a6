//! FMI 2.0 C types (`fmi2TypesPlatform.h`, `fmi2FunctionTypes.h`), defined here instead of
//! generated with bindgen (ABI-02). Sizes and alignments are asserted at compile time
//! below and cross-checked against the official headers by the Python tests.
#![allow(non_camel_case_types, non_upper_case_globals, non_snake_case)]

use std::ffi::{c_char, c_int, c_uint, c_void};

pub type fmi2Component = *mut c_void;
pub type fmi2ComponentEnvironment = *mut c_void;
pub type fmi2FMUstate = *mut c_void;
pub type fmi2ValueReference = c_uint;
pub type fmi2Real = f64;
pub type fmi2Integer = c_int;
pub type fmi2Boolean = c_int;
pub type fmi2Char = c_char;
pub type fmi2String = *const fmi2Char;
pub type fmi2Byte = c_char;

pub const fmi2True: fmi2Boolean = 1;
pub const fmi2False: fmi2Boolean = 0;

/// `fmi2Status`. Only ever produced by the FMU (returned or written), never read from the
/// host, so a Rust enum is sound here.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Status {
    Ok = 0,
    Warning = 1,
    Discard = 2,
    Error = 3,
    Fatal = 4,
    Pending = 5,
}
pub type fmi2Status = Status;

impl Status {
    pub const fn name(self) -> &'static str {
        match self {
            Status::Ok => "fmi2OK",
            Status::Warning => "fmi2Warning",
            Status::Discard => "fmi2Discard",
            Status::Error => "fmi2Error",
            Status::Fatal => "fmi2Fatal",
            Status::Pending => "fmi2Pending",
        }
    }
}

/// `fmi2Type`, received from the host as a plain `int` (an out-of-range value must not be UB).
pub type fmi2Type = c_int;
pub const fmi2ModelExchange: fmi2Type = 0;
pub const fmi2CoSimulation: fmi2Type = 1;

/// `fmi2StatusKind`, received from the host as a plain `int`.
pub type fmi2StatusKind = c_int;
pub const fmi2DoStepStatus: fmi2StatusKind = 0;
pub const fmi2PendingStatus: fmi2StatusKind = 1;
pub const fmi2LastSuccessfulTime: fmi2StatusKind = 2;
pub const fmi2Terminated: fmi2StatusKind = 3;

/// `fmi2CallbackLogger`: a C-variadic function. We only ever call it with no variadic
/// arguments and a fully formatted message (LOG-05).
pub type fmi2CallbackLogger = unsafe extern "C" fn(
    componentEnvironment: fmi2ComponentEnvironment,
    instanceName: fmi2String,
    status: fmi2Status,
    category: fmi2String,
    message: fmi2String,
    ...
);
pub type fmi2CallbackAllocateMemory = unsafe extern "C" fn(nobj: usize, size: usize) -> *mut c_void;
pub type fmi2CallbackFreeMemory = unsafe extern "C" fn(obj: *mut c_void);
pub type fmi2StepFinished =
    unsafe extern "C" fn(componentEnvironment: fmi2ComponentEnvironment, status: fmi2Status);

/// `fmi2CallbackFunctions`. Function pointers are `Option` so that NULL is representable
/// (nullable-pointer optimisation keeps the C layout).
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct fmi2CallbackFunctions {
    pub logger: Option<fmi2CallbackLogger>,
    pub allocateMemory: Option<fmi2CallbackAllocateMemory>,
    pub freeMemory: Option<fmi2CallbackFreeMemory>,
    pub stepFinished: Option<fmi2StepFinished>,
    pub componentEnvironment: fmi2ComponentEnvironment,
}

// Compile-time layout checks against the C headers (LP64: pointers 8 bytes).
const _: () = {
    use std::mem::{align_of, size_of};
    assert!(size_of::<fmi2ValueReference>() == 4);
    assert!(size_of::<fmi2Real>() == 8);
    assert!(size_of::<fmi2Integer>() == 4);
    assert!(size_of::<fmi2Boolean>() == 4);
    assert!(size_of::<fmi2Char>() == 1);
    assert!(size_of::<fmi2Byte>() == 1);
    assert!(size_of::<fmi2Status>() == size_of::<c_int>());
    assert!(align_of::<fmi2Status>() == align_of::<c_int>());
    assert!(size_of::<fmi2String>() == size_of::<*const c_void>());
    assert!(size_of::<Option<fmi2CallbackLogger>>() == size_of::<*const c_void>());
    assert!(size_of::<fmi2CallbackFunctions>() == 5 * size_of::<*const c_void>());
    assert!(align_of::<fmi2CallbackFunctions>() == align_of::<*const c_void>());
};

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use std::mem::{align_of, offset_of, size_of};

    #[test]
    #[cfg(target_pointer_width = "64")]
    fn layout_matches_headers_on_lp64() {
        assert_eq!(size_of::<fmi2CallbackFunctions>(), 40);
        assert_eq!(align_of::<fmi2CallbackFunctions>(), 8);
        assert_eq!(offset_of!(fmi2CallbackFunctions, logger), 0);
        assert_eq!(offset_of!(fmi2CallbackFunctions, allocateMemory), 8);
        assert_eq!(offset_of!(fmi2CallbackFunctions, freeMemory), 16);
        assert_eq!(offset_of!(fmi2CallbackFunctions, stepFinished), 24);
        assert_eq!(offset_of!(fmi2CallbackFunctions, componentEnvironment), 32);
        assert_eq!(size_of::<fmi2Status>(), 4);
        assert_eq!(Status::Ok as i32, 0);
        assert_eq!(Status::Pending as i32, 5);
    }
}

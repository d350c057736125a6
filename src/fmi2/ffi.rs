//! The 34 exported FMI 2.0 Co-Simulation functions (ABI-01), with the exact header
//! signatures. Each one is a thin wrapper: contain panics (ABI-03), validate the instance
//! pointer against the registry (ABI-07), check argument pointers (ABI-05), and hand a body
//! to [`Instance::dispatch`], which applies the state table (SM-01) and turns failures into
//! a status plus one log line.
#![allow(non_snake_case, non_upper_case_globals)]

use super::instance::{BooleanKind, CallResult, Fail, Instance, IntegerKind, Kind, RealKind};
use super::logging::{Category, LogConfig, Logger};
use super::model::ModelInfo;
use super::panic_guard::contain;
use super::registry;
use super::state_machine::{Func, State};
use super::types::*;
use super::uri;
use std::ffi::{c_char, CString};
use std::fmt::Display;
use std::path::PathBuf;
use std::ptr::null_mut;

/// Longest C string argument read (bounded read, ABI-05).
const MAX_CSTR: usize = 1 << 16;

// ------------------------------------------------------------------------------ helpers

/// Runs `body` on the live instance `c` via [`Instance::dispatch`]. An unknown pointer
/// gives `fmi2Error` without dereferencing it (no log possible); a panic makes the instance
/// Fatal (ABI-03).
fn with_instance(
    c: fmi2Component,
    func: Func,
    body: impl FnOnce(&mut Instance) -> CallResult,
    describe: impl FnOnce(Status) -> String,
) -> Status {
    let Some(p) = registry::instance(c) else {
        return Status::Error;
    };
    let r = contain(|| {
        // SAFETY: registered pointers are live instances; the standard does not allow
        // concurrent calls on one instance (THR-03).
        let inst = unsafe { &mut *p };
        inst.dispatch(func, body, describe)
    });
    match r {
        Ok(s) => s,
        Err(msg) => {
            let _ = contain(|| {
                // SAFETY: as above; the instance is memory-safe after a panic, only its
                // logical state is suspect, hence Fatal.
                let inst = unsafe { &mut *p };
                inst.enter_fatal(func.name(), &msg);
            });
            Status::Fatal
        }
    }
}

fn check_ptr<T>(p: *const T, n: usize, what: &str) -> Result<(), Fail> {
    if p.is_null() {
        return Err(Fail::Error(format!("{what} is NULL (n = {n})")));
    }
    if (p as usize) % std::mem::align_of::<T>() != 0 {
        return Err(Fail::Error(format!("{what} {p:p} is misaligned")));
    }
    if n > isize::MAX as usize / std::mem::size_of::<T>().max(1) {
        return Err(Fail::Error(format!("{what}: count {n} is too large")));
    }
    Ok(())
}

/// A host array as a slice; `n == 0` gives an empty slice without reading `p`.
///
/// # Safety
/// If `p` is non-NULL it must point to `n` readable values.
unsafe fn in_slice<'a, T>(p: *const T, n: usize, what: &str) -> Result<&'a [T], Fail> {
    if n == 0 {
        return Ok(&[]);
    }
    check_ptr(p, n, what)?;
    // SAFETY: non-NULL, aligned, caller guarantees n readable values.
    Ok(unsafe { std::slice::from_raw_parts(p, n) })
}

/// # Safety
/// If `p` is non-NULL it must point to `n` writable values.
unsafe fn out_slice<'a, T>(p: *mut T, n: usize, what: &str) -> Result<&'a mut [T], Fail> {
    if n == 0 {
        return Ok(&mut []);
    }
    check_ptr(p, n, what)?;
    // SAFETY: non-NULL, aligned, caller guarantees n writable values.
    Ok(unsafe { std::slice::from_raw_parts_mut(p, n) })
}

/// # Safety
/// If `p` is non-NULL it must point to a writable value.
unsafe fn out_ref<'a, T>(p: *mut T, what: &str) -> Result<&'a mut T, Fail> {
    check_ptr(p, 1, what)?;
    // SAFETY: non-NULL, aligned, caller guarantees a writable value.
    Ok(unsafe { &mut *p })
}

/// Bounded read of a NUL-terminated UTF-8 string.
///
/// # Safety
/// If `p` is non-NULL it must point to a NUL-terminated string (or at least `MAX_CSTR`
/// readable bytes).
unsafe fn read_cstr<'a>(p: *const c_char) -> Result<&'a str, String> {
    if p.is_null() {
        return Err("NULL string".into());
    }
    let mut n = 0usize;
    // SAFETY: caller guarantees readability up to the NUL; bounded by MAX_CSTR.
    while n < MAX_CSTR && unsafe { *p.add(n) } != 0 {
        n += 1;
    }
    if n == MAX_CSTR {
        return Err(format!(
            "string longer than {MAX_CSTR} bytes or not NUL-terminated"
        ));
    }
    // SAFETY: n bytes before the NUL are readable.
    let bytes = unsafe { std::slice::from_raw_parts(p.cast::<u8>(), n) };
    std::str::from_utf8(bytes).map_err(|_| "string is not valid UTF-8".to_owned())
}

/// Up to 16 entries of a host array, for `logFmiCalls` lines.
fn list<T: Display>(p: *const T, n: usize) -> String {
    if n == 0 {
        return "[]".into();
    }
    if check_ptr(p, n, "").is_err() {
        return "NULL".into();
    }
    let shown = n.min(16);
    // SAFETY: non-NULL and aligned; the call already used (or validated) n entries.
    let s = unsafe { std::slice::from_raw_parts(p, shown) };
    let mut out: Vec<String> = s.iter().map(|x| format!("{x}")).collect();
    if n > shown {
        out.push(format!("...(+{})", n - shown));
    }
    format!("[{}]", out.join(", "))
}

fn ok_like(s: Status) -> bool {
    matches!(s, Status::Ok | Status::Warning)
}

// ------------------------------------------------------------------------------ inquiry

/// # Safety
/// Always safe to call; returns a static string.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetTypesPlatform() -> *const c_char {
    c"default".as_ptr()
}

/// # Safety
/// Always safe to call; returns a static string.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetVersion() -> *const c_char {
    c"2.0".as_ptr()
}

/// # Safety
/// `categories` must point to `nCategories` strings when `nCategories > 0`.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetDebugLogging(
    c: fmi2Component,
    loggingOn: fmi2Boolean,
    nCategories: usize,
    categories: *const fmi2String,
) -> fmi2Status {
    with_instance(
        c,
        Func::SetDebugLogging,
        |inst| {
            let on = loggingOn != 0;
            if nCategories == 0 {
                inst.log_cfg.set_all(on);
                return Ok(Status::Ok);
            }
            // SAFETY: host array of nCategories strings.
            let cats = unsafe { in_slice(categories, nCategories, "categories") }?;
            let mut known = Vec::new();
            let mut unknown = Vec::new();
            for (k, p) in cats.iter().enumerate() {
                // SAFETY: host string.
                let name = unsafe { read_cstr(*p) }
                    .map_err(|e| Fail::Error(format!("categories[{k}]: {e}")))?;
                match Category::from_name(name) {
                    Some(cat) => known.push(cat),
                    None => unknown.push(format!("\"{name}\"")),
                }
            }
            for cat in known {
                inst.log_cfg.set(cat, on);
            }
            if unknown.is_empty() {
                Ok(Status::Ok)
            } else {
                let declared: Vec<&str> = Category::ALL.iter().map(|c| c.name()).collect();
                inst.emit(
                    Status::Warning,
                    Func::SetDebugLogging.name(),
                    &format!(
                        "unknown log categories ignored: {} (declared: {})",
                        unknown.join(", "),
                        declared.join(", ")
                    ),
                );
                Ok(Status::Warning)
            }
        },
        |_| format!("fmi2SetDebugLogging(loggingOn={loggingOn}, nCategories={nCategories})"),
    )
}

// ------------------------------------------------------------------------------ life cycle

/// # Safety
/// Pointer arguments must be NULL or valid for the duration of the call (FMI 2.0).
#[no_mangle]
pub unsafe extern "C" fn fmi2Instantiate(
    instanceName: fmi2String,
    fmuType: fmi2Type,
    fmuGUID: fmi2String,
    fmuResourceLocation: fmi2String,
    functions: *const fmi2CallbackFunctions,
    visible: fmi2Boolean,
    loggingOn: fmi2Boolean,
) -> fmi2Component {
    let own = models_of_this_library();
    // SAFETY: forwarded contract.
    unsafe {
        instantiate_from(
            &own,
            instanceName,
            fmuType,
            fmuGUID,
            fmuResourceLocation,
            functions,
            visible,
            loggingOn,
        )
    }
}

/// The models this copy of the library serves. One cdylib implements every model, and
/// `fmu-pack` copies it into each FMU as `binaries/linux64/<modelIdentifier>.so`: a copy
/// whose file name is a modelIdentifier accepts only that model's GUID (INST-03, and no
/// cross-talk between the FMUs of one process, MI-02); under any other name (`libdct.so`
/// in the build tree) it serves all models.
fn models_of_this_library() -> Vec<&'static ModelInfo> {
    let all = crate::fmus::MODELS;
    let stem = own_library_stem();
    let own: Vec<&'static ModelInfo> = all
        .iter()
        .copied()
        .filter(|m| stem.as_deref() == Some(m.model_identifier))
        .collect();
    if own.is_empty() {
        all.to_vec()
    } else {
        own
    }
}

/// File stem of the shared object this code was loaded from (`dladdr`), if known.
fn own_library_stem() -> Option<String> {
    // SAFETY: dladdr only reads the loader's tables; `info` is written by it on success and
    // `dli_fname` then points to a NUL-terminated string owned by the loader.
    unsafe {
        let mut info: libc::Dl_info = std::mem::zeroed();
        // a private (not exported) function: its address cannot be interposed by another copy
        // of the library loaded with RTLD_GLOBAL (the exported fmi2Instantiate can)
        let addr = own_library_stem as *const () as *const libc::c_void;
        if libc::dladdr(addr, &mut info) == 0 || info.dli_fname.is_null() {
            return None;
        }
        let path = std::ffi::CStr::from_ptr(info.dli_fname).to_str().ok()?;
        let name = std::path::Path::new(path).file_name()?.to_str()?;
        Some(name.strip_suffix(".so").unwrap_or(name).to_owned())
    }
}

/// `fmi2Instantiate` over an explicit model list (the exported function passes the models
/// of this library copy, see [`models_of_this_library`]; tests pass their own models).
///
/// # Safety
/// As `fmi2Instantiate`.
#[allow(clippy::too_many_arguments)]
pub unsafe fn instantiate_from(
    models: &[&'static ModelInfo],
    instanceName: fmi2String,
    fmuType: fmi2Type,
    fmuGUID: fmi2String,
    fmuResourceLocation: fmi2String,
    functions: *const fmi2CallbackFunctions,
    visible: fmi2Boolean,
    loggingOn: fmi2Boolean,
) -> fmi2Component {
    // INST-04: without the callbacks struct there is nobody to tell.
    if check_ptr(functions, 1, "functions").is_err() {
        return null_mut();
    }
    // INST-05: copy the struct (only valid during this call).
    // SAFETY: non-NULL and aligned; the host passes a valid struct.
    let cb = unsafe { *functions };
    let logging_on = loggingOn != 0;
    let cfg = LogConfig::new(logging_on);
    // SAFETY: host string or NULL.
    let name_for_log = unsafe { read_cstr(instanceName) }.unwrap_or("");
    let logger = Logger {
        callback: cb.logger,
        env: cb.componentEnvironment,
        instance_name: CString::new(name_for_log).unwrap_or_default(),
    };
    let fname = "fmi2Instantiate";
    let r = contain(|| -> Result<fmi2Component, String> {
        // INST-01
        // SAFETY: host string or NULL.
        let name = match unsafe { read_cstr(instanceName) } {
            Ok(n) if !n.trim().is_empty() => n,
            Ok(_) => return Err("instanceName is empty or only whitespace".into()),
            Err(e) => return Err(format!("instanceName: {e}")),
        };
        // INST-02
        if fmuType != fmi2CoSimulation {
            return Err(format!(
                "fmuType {fmuType} is not supported: this FMU implements fmi2CoSimulation (1) only"
            ));
        }
        // INST-03
        let expected: Vec<String> = models
            .iter()
            .map(|m| format!("{} ({})", m.guid, m.model_identifier))
            .collect();
        let expected = expected.join(" or ");
        // SAFETY: host string or NULL.
        let guid = unsafe { read_cstr(fmuGUID) }
            .map_err(|e| format!("fmuGUID: {e}; expected {expected}"))?;
        let info: &'static ModelInfo = models
            .iter()
            .copied()
            .find(|m| m.guid == guid)
            .ok_or_else(|| format!("fmuGUID mismatch: received {guid}, expected {expected}"))?;
        // INST-06, RES-01/02: this layer only decodes; the model decides what it needs.
        let resource_dir: Option<PathBuf> = if fmuResourceLocation.is_null() {
            None
        } else {
            // SAFETY: host string.
            match unsafe { read_cstr(fmuResourceLocation) } {
                Ok("") => None,
                Ok(s) => match uri::file_uri_to_path(s) {
                    Ok(p) => Some(p),
                    Err(e) => {
                        logger.emit(
                            &cfg,
                            Status::Ok,
                            Category::Events,
                            fname,
                            &format!("{e}; continuing without a resource directory"),
                        );
                        None
                    }
                },
                Err(e) => {
                    logger.emit(
                        &cfg,
                        Status::Ok,
                        Category::Events,
                        fname,
                        &format!("fmuResourceLocation ignored: {e}"),
                    );
                    None
                }
            }
        };
        let inst = Instance::new(
            info,
            logger.clone(),
            cb.stepFinished,
            logging_on,
            name,
            resource_dir.as_deref(),
        )
        .map_err(|e| format!("model {} could not be created: {e}", info.model_identifier))?;
        let p = Box::into_raw(Box::new(inst));
        registry::add_instance(p);
        logger.emit(
            &cfg,
            Status::Ok,
            Category::FmiCalls,
            "",
            &format!(
                "fmi2Instantiate(instanceName=\"{name}\", fmuType={fmuType}, fmuGUID=\"{guid}\", fmuResourceLocation={}, visible={visible}, loggingOn={loggingOn}) -> {p:p}",
                resource_dir.map_or_else(|| "(none)".to_owned(), |d| format!("\"{}\"", d.display()))
            ),
        );
        Ok(p.cast())
    });
    match r {
        Ok(Ok(p)) => p,
        Ok(Err(msg)) => {
            logger.emit(&cfg, Status::Error, Category::StatusError, fname, &msg);
            null_mut()
        }
        Err(msg) => {
            let _ = contain(|| {
                logger.emit(
                    &cfg,
                    Status::Fatal,
                    Category::StatusFatal,
                    fname,
                    &format!("internal error (Rust panic: {msg}); no instance was created"),
                );
            });
            null_mut()
        }
    }
}

/// # Safety
/// `c` must be NULL or a component returned by `fmi2Instantiate` (unknown pointers are
/// ignored without dereferencing).
#[no_mangle]
pub unsafe extern "C" fn fmi2FreeInstance(c: fmi2Component) {
    let _ = contain(|| {
        let Some(p) = registry::instance(c) else {
            return;
        };
        {
            // SAFETY: registered => live.
            let inst = unsafe { &*p };
            if inst.sim.mode != State::Fatal && inst.log_cfg.is_enabled(Category::FmiCalls) {
                inst.logger.emit(
                    &inst.log_cfg,
                    Status::Ok,
                    Category::FmiCalls,
                    "",
                    "fmi2FreeInstance()",
                );
            }
        }
        if let Some((p, states)) = registry::remove_instance(c) {
            for s in states {
                // SAFETY: unregistered just now; we own these boxes.
                drop(unsafe { Box::from_raw(s) });
            }
            // SAFETY: unregistered just now; we own the box.
            drop(unsafe { Box::from_raw(p) });
        }
    });
}

/// # Safety
/// `c` as for every instance function.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetupExperiment(
    c: fmi2Component,
    toleranceDefined: fmi2Boolean,
    tolerance: fmi2Real,
    startTime: fmi2Real,
    stopTimeDefined: fmi2Boolean,
    stopTime: fmi2Real,
) -> fmi2Status {
    with_instance(
        c,
        Func::SetupExperiment,
        |inst| {
            inst.setup_experiment(
                (toleranceDefined != 0).then_some(tolerance),
                startTime,
                (stopTimeDefined != 0).then_some(stopTime),
            )
        },
        |_| {
            format!("fmi2SetupExperiment(toleranceDefined={toleranceDefined}, tolerance={tolerance}, startTime={startTime}, stopTimeDefined={stopTimeDefined}, stopTime={stopTime})")
        },
    )
}

/// # Safety
/// `c` as for every instance function.
#[no_mangle]
pub unsafe extern "C" fn fmi2EnterInitializationMode(c: fmi2Component) -> fmi2Status {
    with_instance(
        c,
        Func::EnterInitializationMode,
        Instance::enter_initialization_mode,
        |_| "fmi2EnterInitializationMode()".into(),
    )
}

/// # Safety
/// `c` as for every instance function.
#[no_mangle]
pub unsafe extern "C" fn fmi2ExitInitializationMode(c: fmi2Component) -> fmi2Status {
    with_instance(
        c,
        Func::ExitInitializationMode,
        Instance::exit_initialization_mode,
        |_| "fmi2ExitInitializationMode()".into(),
    )
}

/// # Safety
/// `c` as for every instance function.
#[no_mangle]
pub unsafe extern "C" fn fmi2Terminate(c: fmi2Component) -> fmi2Status {
    with_instance(c, Func::Terminate, Instance::terminate, |_| {
        "fmi2Terminate()".into()
    })
}

/// # Safety
/// `c` as for every instance function.
#[no_mangle]
pub unsafe extern "C" fn fmi2Reset(c: fmi2Component) -> fmi2Status {
    with_instance(c, Func::Reset, Instance::reset, |_| "fmi2Reset()".into())
}

// ------------------------------------------------------------------------------ get / set

/// # Safety
/// `vr` and `value` must point to `nvr` entries when `nvr > 0`.
unsafe fn get_impl<K: Kind>(
    c: fmi2Component,
    func: Func,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *mut K::C,
) -> Status {
    with_instance(
        c,
        func,
        |inst| {
            if nvr == 0 {
                return Ok(Status::Ok);
            }
            // SAFETY: host arrays of nvr entries.
            let vrs = unsafe { in_slice(vr, nvr, "vr") }?;
            // SAFETY: as above.
            let out = unsafe { out_slice(value, nvr, "value") }?;
            inst.get_values::<K>(vrs, out)
        },
        |st| {
            let vals = if ok_like(st) {
                list(value.cast_const(), nvr)
            } else {
                "-".into()
            };
            format!("{func}(nvr={nvr}, vr={}) value={vals}", list(vr, nvr))
        },
    )
}

/// # Safety
/// `vr` and `value` must point to `nvr` entries when `nvr > 0`.
unsafe fn set_impl<K: Kind>(
    c: fmi2Component,
    func: Func,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *const K::C,
) -> Status {
    with_instance(
        c,
        func,
        |inst| {
            if nvr == 0 {
                return Ok(Status::Ok);
            }
            // SAFETY: host arrays of nvr entries.
            let vrs = unsafe { in_slice(vr, nvr, "vr") }?;
            // SAFETY: as above.
            let vals = unsafe { in_slice(value, nvr, "value") }?;
            inst.set_values::<K>(func, vrs, vals)
        },
        |_| {
            format!(
                "{func}(nvr={nvr}, vr={}, value={})",
                list(vr, nvr),
                list(value, nvr)
            )
        },
    )
}

/// # Safety
/// `vr` and `value` must point to `nvr` entries when `nvr > 0`.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetReal(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *mut fmi2Real,
) -> fmi2Status {
    // SAFETY: forwarded contract.
    unsafe { get_impl::<RealKind>(c, Func::GetReal, vr, nvr, value) }
}

/// # Safety
/// `vr` and `value` must point to `nvr` entries when `nvr > 0`.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetInteger(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *mut fmi2Integer,
) -> fmi2Status {
    // SAFETY: forwarded contract.
    unsafe { get_impl::<IntegerKind>(c, Func::GetInteger, vr, nvr, value) }
}

/// # Safety
/// `vr` and `value` must point to `nvr` entries when `nvr > 0`.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetBoolean(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *mut fmi2Boolean,
) -> fmi2Status {
    // SAFETY: forwarded contract.
    unsafe { get_impl::<BooleanKind>(c, Func::GetBoolean, vr, nvr, value) }
}

/// # Safety
/// `vr` and `value` must point to `nvr` entries when `nvr > 0`.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetString(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *mut fmi2String,
) -> fmi2Status {
    with_instance(
        c,
        Func::GetString,
        |inst| {
            if nvr == 0 {
                return Ok(Status::Ok);
            }
            // SAFETY: host arrays of nvr entries.
            let vrs = unsafe { in_slice(vr, nvr, "vr") }?;
            // SAFETY: as above.
            unsafe { out_slice(value, nvr, "value") }?;
            // The model has no String variables.
            match vrs.first() {
                Some(v) => Err(inst.reject_string_vr(*v)),
                None => Ok(Status::Ok),
            }
        },
        |_| format!("fmi2GetString(nvr={nvr}, vr={})", list(vr, nvr)),
    )
}

/// # Safety
/// `vr` and `value` must point to `nvr` entries when `nvr > 0`.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetReal(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *const fmi2Real,
) -> fmi2Status {
    // SAFETY: forwarded contract.
    unsafe { set_impl::<RealKind>(c, Func::SetReal, vr, nvr, value) }
}

/// # Safety
/// `vr` and `value` must point to `nvr` entries when `nvr > 0`.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetInteger(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *const fmi2Integer,
) -> fmi2Status {
    // SAFETY: forwarded contract.
    unsafe { set_impl::<IntegerKind>(c, Func::SetInteger, vr, nvr, value) }
}

/// # Safety
/// `vr` and `value` must point to `nvr` entries when `nvr > 0`.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetBoolean(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *const fmi2Boolean,
) -> fmi2Status {
    // SAFETY: forwarded contract.
    unsafe { set_impl::<BooleanKind>(c, Func::SetBoolean, vr, nvr, value) }
}

/// # Safety
/// `vr` and `value` must point to `nvr` entries when `nvr > 0`.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetString(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *const fmi2String,
) -> fmi2Status {
    with_instance(
        c,
        Func::SetString,
        |inst| {
            if nvr == 0 {
                return Ok(Status::Ok);
            }
            // SAFETY: host arrays of nvr entries.
            let vrs = unsafe { in_slice(vr, nvr, "vr") }?;
            // SAFETY: as above.
            let vals = unsafe { in_slice(value, nvr, "value") }?;
            if let Some(k) = vals.iter().position(|p| p.is_null()) {
                return Err(Fail::Error(format!("value[{k}] is NULL")));
            }
            match vrs.first() {
                Some(v) => Err(inst.reject_string_vr(*v)),
                None => Ok(Status::Ok),
            }
        },
        |_| format!("fmi2SetString(nvr={nvr}, vr={})", list(vr, nvr)),
    )
}

// ------------------------------------------------------------------------------ FMU state

/// # Safety
/// `FMUstate` must point to a writable `fmi2FMUstate`.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetFMUstate(
    c: fmi2Component,
    FMUstate: *mut fmi2FMUstate,
) -> fmi2Status {
    with_instance(
        c,
        Func::GetFMUstate,
        |inst| {
            // SAFETY: host pointer.
            let slot = unsafe { out_ref(FMUstate, "FMUstate") }?;
            inst.get_fmu_state(slot)
        },
        |_| {
            let s = if FMUstate.is_null() {
                null_mut()
            } else {
                // SAFETY: checked non-NULL above; host pointer.
                unsafe { *FMUstate }
            };
            format!("fmi2GetFMUstate(FMUstate) *FMUstate={s:p}")
        },
    )
}

/// # Safety
/// `c` as for every instance function; `FMUstate` is validated against the registry.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetFMUstate(c: fmi2Component, FMUstate: fmi2FMUstate) -> fmi2Status {
    with_instance(
        c,
        Func::SetFMUstate,
        |inst| inst.set_fmu_state(FMUstate),
        |_| format!("fmi2SetFMUstate(FMUstate={FMUstate:p})"),
    )
}

/// # Safety
/// `FMUstate` must be NULL or point to a writable `fmi2FMUstate`.
#[no_mangle]
pub unsafe extern "C" fn fmi2FreeFMUstate(
    c: fmi2Component,
    FMUstate: *mut fmi2FMUstate,
) -> fmi2Status {
    with_instance(
        c,
        Func::FreeFMUstate,
        |inst| {
            if FMUstate.is_null() {
                return Ok(Status::Ok);
            }
            // SAFETY: host pointer.
            let slot = unsafe { out_ref(FMUstate, "FMUstate") }?;
            inst.free_fmu_state(slot)
        },
        |_| format!("fmi2FreeFMUstate(FMUstate={FMUstate:p})"),
    )
}

/// # Safety
/// `size` must point to a writable `size_t`.
#[no_mangle]
pub unsafe extern "C" fn fmi2SerializedFMUstateSize(
    c: fmi2Component,
    FMUstate: fmi2FMUstate,
    size: *mut usize,
) -> fmi2Status {
    with_instance(
        c,
        Func::SerializedFMUstateSize,
        |inst| {
            // SAFETY: host pointer.
            let out = unsafe { out_ref(size, "size") }?;
            *out = inst.serialized_size(FMUstate)?;
            Ok(Status::Ok)
        },
        |st| {
            let n = if ok_like(st) && !size.is_null() {
                // SAFETY: written above.
                format!("{}", unsafe { *size })
            } else {
                "-".into()
            };
            format!("fmi2SerializedFMUstateSize(FMUstate={FMUstate:p}) size={n}")
        },
    )
}

/// # Safety
/// `serializedState` must point to `size` writable bytes.
#[no_mangle]
pub unsafe extern "C" fn fmi2SerializeFMUstate(
    c: fmi2Component,
    FMUstate: fmi2FMUstate,
    serializedState: *mut fmi2Byte,
    size: usize,
) -> fmi2Status {
    with_instance(
        c,
        Func::SerializeFMUstate,
        |inst| {
            let bytes = inst.serialized(FMUstate)?;
            if serializedState.is_null() {
                return Err(Fail::error("serializedState is NULL"));
            }
            if size < bytes.len() {
                return Err(Fail::Error(format!(
                    "buffer of {size} bytes is too small: the state needs {} bytes (fmi2SerializedFMUstateSize)",
                    bytes.len()
                )));
            }
            // SAFETY: host buffer of at least `size` >= bytes.len() bytes.
            let out =
                unsafe { out_slice(serializedState.cast::<u8>(), bytes.len(), "serializedState") }?;
            out.copy_from_slice(&bytes);
            Ok(Status::Ok)
        },
        |_| format!("fmi2SerializeFMUstate(FMUstate={FMUstate:p}, size={size})"),
    )
}

/// # Safety
/// `serializedState` must point to `size` readable bytes; `FMUstate` to a writable
/// `fmi2FMUstate`.
#[no_mangle]
pub unsafe extern "C" fn fmi2DeSerializeFMUstate(
    c: fmi2Component,
    serializedState: *const fmi2Byte,
    size: usize,
    FMUstate: *mut fmi2FMUstate,
) -> fmi2Status {
    with_instance(
        c,
        Func::DeSerializeFMUstate,
        |inst| {
            // SAFETY: host pointer.
            let slot = unsafe { out_ref(FMUstate, "FMUstate") }?;
            if size == 0 {
                return Err(Fail::error("size is 0: empty serialized state"));
            }
            // SAFETY: host buffer of `size` bytes.
            let buf = unsafe { in_slice(serializedState.cast::<u8>(), size, "serializedState") }?;
            inst.deserialize_fmu_state(buf, slot)
        },
        |_| format!("fmi2DeSerializeFMUstate(size={size})"),
    )
}

// ------------------------------------------------------------------------------ capability stubs

/// # Safety
/// Pointers are not read (the capability is off).
#[no_mangle]
pub unsafe extern "C" fn fmi2GetDirectionalDerivative(
    c: fmi2Component,
    vUnknown_ref: *const fmi2ValueReference,
    nUnknown: usize,
    vKnown_ref: *const fmi2ValueReference,
    nKnown: usize,
    dvKnown: *const fmi2Real,
    dvUnknown: *mut fmi2Real,
) -> fmi2Status {
    let _ = (vUnknown_ref, vKnown_ref, dvKnown, dvUnknown);
    with_instance(
        c,
        Func::GetDirectionalDerivative,
        |_| {
            Err(Fail::error(
                "not supported: providesDirectionalDerivative=\"false\" in the model description",
            ))
        },
        |_| format!("fmi2GetDirectionalDerivative(nUnknown={nUnknown}, nKnown={nKnown})"),
    )
}

/// # Safety
/// Pointers are not read (the capability is off).
#[no_mangle]
pub unsafe extern "C" fn fmi2SetRealInputDerivatives(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    order: *const fmi2Integer,
    value: *const fmi2Real,
) -> fmi2Status {
    let _ = (vr, order, value);
    with_instance(
        c,
        Func::SetRealInputDerivatives,
        |_| {
            Err(Fail::error(
                "not supported: canInterpolateInputs=\"false\" in the model description",
            ))
        },
        |_| format!("fmi2SetRealInputDerivatives(nvr={nvr})"),
    )
}

/// # Safety
/// Pointers are not read (the capability is off).
#[no_mangle]
pub unsafe extern "C" fn fmi2GetRealOutputDerivatives(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    order: *const fmi2Integer,
    value: *mut fmi2Real,
) -> fmi2Status {
    let _ = (vr, order, value);
    with_instance(
        c,
        Func::GetRealOutputDerivatives,
        |_| {
            Err(Fail::error(
                "not supported: maxOutputDerivativeOrder=\"0\" in the model description",
            ))
        },
        |_| format!("fmi2GetRealOutputDerivatives(nvr={nvr})"),
    )
}

// ------------------------------------------------------------------------------ stepping

/// # Safety
/// `c` as for every instance function.
#[no_mangle]
pub unsafe extern "C" fn fmi2DoStep(
    c: fmi2Component,
    currentCommunicationPoint: fmi2Real,
    communicationStepSize: fmi2Real,
    noSetFMUStatePriorToCurrentPoint: fmi2Boolean,
) -> fmi2Status {
    let status = with_instance(
        c,
        Func::DoStep,
        |inst| inst.do_step(currentCommunicationPoint, communicationStepSize),
        |_| {
            format!("fmi2DoStep(currentCommunicationPoint={currentCommunicationPoint}, communicationStepSize={communicationStepSize}, noSetFMUStatePriorToCurrentPoint={noSetFMUStatePriorToCurrentPoint})")
        },
    );
    // STEP-10: stepFinished once, right before returning, with the returned status.
    if let Some(p) = registry::instance(c) {
        // SAFETY: registered => live.
        let (cb, env) = unsafe { ((*p).step_finished, (*p).logger.env) };
        if let Some(cb) = cb {
            // SAFETY: host callback with the host's own environment pointer.
            unsafe { cb(env, status) };
        }
    }
    status
}

/// # Safety
/// `c` as for every instance function.
#[no_mangle]
pub unsafe extern "C" fn fmi2CancelStep(c: fmi2Component) -> fmi2Status {
    // Never allowed (SM-01): the table check rejects it in every state.
    with_instance(
        c,
        Func::CancelStep,
        |_| Err(Fail::error("no step is in progress")),
        |_| "fmi2CancelStep()".into(),
    )
}

// ------------------------------------------------------------------------------ status

fn check_kind(s: fmi2StatusKind) -> Result<(), Fail> {
    if (fmi2DoStepStatus..=fmi2Terminated).contains(&s) {
        Ok(())
    } else {
        Err(Fail::Error(format!(
            "status kind {s} is not a valid fmi2StatusKind (0..3)"
        )))
    }
}

fn kind_name(s: fmi2StatusKind) -> &'static str {
    match s {
        fmi2DoStepStatus => "fmi2DoStepStatus",
        fmi2PendingStatus => "fmi2PendingStatus",
        fmi2LastSuccessfulTime => "fmi2LastSuccessfulTime",
        fmi2Terminated => "fmi2Terminated",
        _ => "invalid",
    }
}

fn not_available(func: Func, s: fmi2StatusKind) -> Fail {
    Fail::Discard(format!(
        "{} is not available through {} (steps are synchronous; STAT-01..04)",
        kind_name(s),
        func.name()
    ))
}

/// # Safety
/// `value` must point to a writable `fmi2Status`.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetStatus(
    c: fmi2Component,
    s: fmi2StatusKind,
    value: *mut fmi2Status,
) -> fmi2Status {
    with_instance(
        c,
        Func::GetStatus,
        |_| {
            check_ptr(value.cast_const(), 1, "value")?;
            check_kind(s)?;
            Err(not_available(Func::GetStatus, s))
        },
        |_| format!("fmi2GetStatus(s={s})"),
    )
}

/// # Safety
/// `value` must point to a writable `fmi2Real`.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetRealStatus(
    c: fmi2Component,
    s: fmi2StatusKind,
    value: *mut fmi2Real,
) -> fmi2Status {
    with_instance(
        c,
        Func::GetRealStatus,
        |inst| {
            // SAFETY: host pointer.
            let out = unsafe { out_ref(value, "value") }?;
            check_kind(s)?;
            if s == fmi2LastSuccessfulTime {
                *out = inst.sim.time;
                Ok(Status::Ok)
            } else {
                Err(not_available(Func::GetRealStatus, s))
            }
        },
        |_| format!("fmi2GetRealStatus(s={s})"),
    )
}

/// # Safety
/// `value` must point to a writable `fmi2Integer`.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetIntegerStatus(
    c: fmi2Component,
    s: fmi2StatusKind,
    value: *mut fmi2Integer,
) -> fmi2Status {
    with_instance(
        c,
        Func::GetIntegerStatus,
        |_| {
            check_ptr(value.cast_const(), 1, "value")?;
            check_kind(s)?;
            Err(not_available(Func::GetIntegerStatus, s))
        },
        |_| format!("fmi2GetIntegerStatus(s={s})"),
    )
}

/// # Safety
/// `value` must point to a writable `fmi2Boolean`.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetBooleanStatus(
    c: fmi2Component,
    s: fmi2StatusKind,
    value: *mut fmi2Boolean,
) -> fmi2Status {
    with_instance(
        c,
        Func::GetBooleanStatus,
        |inst| {
            // SAFETY: host pointer.
            let out = unsafe { out_ref(value, "value") }?;
            check_kind(s)?;
            if s == fmi2Terminated {
                *out = i32::from(inst.sim.terminated);
                Ok(Status::Ok)
            } else {
                Err(not_available(Func::GetBooleanStatus, s))
            }
        },
        |_| format!("fmi2GetBooleanStatus(s={s})"),
    )
}

/// # Safety
/// `value` must point to a writable `fmi2String`.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetStringStatus(
    c: fmi2Component,
    s: fmi2StatusKind,
    value: *mut fmi2String,
) -> fmi2Status {
    with_instance(
        c,
        Func::GetStringStatus,
        |_| {
            check_ptr(value.cast_const(), 1, "value")?;
            check_kind(s)?;
            Err(not_available(Func::GetStringStatus, s))
        },
        |_| format!("fmi2GetStringStatus(s={s})"),
    )
}

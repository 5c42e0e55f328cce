//! impactobs-fmu: the FMI 2.0 Co-Simulation glue (all 34 `fmi2*`
//! functions) around the core's Paoli–Schatzman stepper and observer API.
//!
//! One shared library serves both FMUs: `impactobs fmu` copies it into
//! impactobs_plant.fmu and impactobs_observer.fmu as
//! binaries/linux64/<modelIdentifier>.so. At fmi2Instantiate the binary
//! reads resources/model.toml (and gains.json for the observer) and tells
//! the two apart by the GUID, which is a digest of exactly those resources
//! and the FMU kind (see impactobs-model-description). No global state:
//! each instance owns everything it uses, so any number of instances of
//! either FMU can live in one process. Every entry point catches panics.
//!
//! See fmu/README.md for the state machine, the internal step rules, the
//! timing of outputs relative to inputs and the logging categories.
#![allow(non_snake_case, non_upper_case_globals, clippy::missing_safety_doc, clippy::not_unsafe_ptr_arg_deref)]

pub mod engine;
pub mod ffi;
pub mod instance;
pub mod log;
pub mod state;

use ffi::*;
use impactobs_model_description::layout::VarType;
use instance::{Fail, Instance, Mode, Snapshot, R};
use log::{Category, Logger};
use std::ffi::CStr;
use std::os::raw::c_char;
use std::panic::{catch_unwind, AssertUnwindSafe};

unsafe fn cstr<'a>(p: fmi2String) -> Option<&'a str> {
    if p.is_null() {
        None
    } else {
        CStr::from_ptr(p).to_str().ok()
    }
}

unsafe fn slice<'a, T>(p: *const T, n: usize, what: &str) -> Result<&'a [T], Fail> {
    if n == 0 {
        Ok(&[])
    } else if p.is_null() {
        Err(Fail::refuse(format!("{} is NULL but its length is {}", what, n)))
    } else {
        Ok(std::slice::from_raw_parts(p, n))
    }
}

unsafe fn slice_mut<'a, T>(p: *mut T, n: usize, what: &str) -> Result<&'a mut [T], Fail> {
    if n == 0 {
        Ok(&mut [])
    } else if p.is_null() {
        Err(Fail::refuse(format!("{} is NULL but its length is {}", what, n)))
    } else {
        Ok(std::slice::from_raw_parts_mut(p, n))
    }
}

fn panic_text(p: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = p.downcast_ref::<&str>() {
        s.to_string()
    } else if let Some(s) = p.downcast_ref::<String>() {
        s.clone()
    } else {
        "unknown panic".into()
    }
}

/// Runs `f` on the instance behind `c`: null check, panic barrier, logging
/// of failures with their status, and the move to the error state.
fn call(c: fmi2Component, fname: &'static str, f: impl FnOnce(&mut Instance) -> R) -> fmi2Status {
    if c.is_null() {
        return fmi2Error;
    }
    let ptr = c as *mut Instance;
    let result = catch_unwind(AssertUnwindSafe(|| {
        let inst = unsafe { &mut *ptr };
        if inst.mode == Mode::Fatal {
            return Err(Fail { status: fmi2Fatal, msg: "the instance had a fatal error; only fmi2FreeInstance is allowed".into(), to_error: false });
        }
        if inst.debug_calls() {
            inst.log.log(fmi2OK, Category::Calls, fname);
        }
        f(inst)
    }));
    let inst = unsafe { &mut *ptr };
    match result {
        Ok(Ok(())) => fmi2OK,
        Ok(Err(fail)) => {
            inst.log.status(fail.status, &format!("{}: {}", fname, fail.msg));
            if fail.to_error {
                inst.mode = Mode::Error;
            }
            fail.status
        }
        Err(p) => {
            inst.mode = Mode::Fatal;
            inst.log.status(fmi2Fatal, &format!("{}: internal error: {}", fname, panic_text(p.as_ref())));
            fmi2Fatal
        }
    }
}

// ------------------------------------------------------------------ common

#[no_mangle]
pub extern "C" fn fmi2GetTypesPlatform() -> *const c_char {
    c"default".as_ptr()
}

#[no_mangle]
pub extern "C" fn fmi2GetVersion() -> *const c_char {
    c"2.0".as_ptr()
}

#[no_mangle]
pub extern "C" fn fmi2SetDebugLogging(c: fmi2Component, loggingOn: fmi2Boolean, nCategories: usize, categories: *const fmi2String) -> fmi2Status {
    call(c, "fmi2SetDebugLogging", |inst| {
        let cats = unsafe { slice(categories, nCategories, "categories")? };
        let mut names = Vec::with_capacity(cats.len());
        for &p in cats {
            names.push(unsafe { cstr(p) }.ok_or_else(|| Fail::refuse("a category name is NULL or not UTF-8"))?);
        }
        inst.log.set_debug_logging(loggingOn != fmi2False, &names).map_err(Fail::refuse)
    })
}

#[no_mangle]
pub extern "C" fn fmi2Instantiate(
    instanceName: fmi2String,
    fmuType: fmi2Type,
    fmuGUID: fmi2String,
    fmuResourceLocation: fmi2String,
    functions: *const fmi2CallbackFunctions,
    _visible: fmi2Boolean,
    loggingOn: fmi2Boolean,
) -> fmi2Component {
    let r = catch_unwind(AssertUnwindSafe(|| {
        let callbacks = unsafe { functions.as_ref() }.copied();
        let name = unsafe { cstr(instanceName) }.unwrap_or("");
        let err_log = Logger::new(callbacks.as_ref(), name, loggingOn != fmi2False);
        let Some(guid) = (unsafe { cstr(fmuGUID) }) else {
            err_log.status(fmi2Error, "fmi2Instantiate: fmuGUID is NULL or not UTF-8");
            return std::ptr::null_mut();
        };
        let log = Logger::new(callbacks.as_ref(), name, loggingOn != fmi2False);
        match Instance::new(name, fmuType, guid, unsafe { cstr(fmuResourceLocation) }, log) {
            Ok(inst) => Box::into_raw(Box::new(inst)) as fmi2Component,
            Err(e) => {
                err_log.status(fmi2Error, &format!("fmi2Instantiate: {}", e));
                std::ptr::null_mut()
            }
        }
    }));
    r.unwrap_or(std::ptr::null_mut())
}

#[no_mangle]
pub extern "C" fn fmi2FreeInstance(c: fmi2Component) {
    if c.is_null() {
        return;
    }
    let _ = catch_unwind(AssertUnwindSafe(|| drop(unsafe { Box::from_raw(c as *mut Instance) })));
}

#[no_mangle]
pub extern "C" fn fmi2SetupExperiment(
    c: fmi2Component,
    _toleranceDefined: fmi2Boolean,
    _tolerance: fmi2Real,
    startTime: fmi2Real,
    stopTimeDefined: fmi2Boolean,
    stopTime: fmi2Real,
) -> fmi2Status {
    call(c, "fmi2SetupExperiment", |inst| inst.setup_experiment(startTime, (stopTimeDefined != fmi2False).then_some(stopTime)))
}

#[no_mangle]
pub extern "C" fn fmi2EnterInitializationMode(c: fmi2Component) -> fmi2Status {
    call(c, "fmi2EnterInitializationMode", |inst| inst.enter_initialization_mode())
}

#[no_mangle]
pub extern "C" fn fmi2ExitInitializationMode(c: fmi2Component) -> fmi2Status {
    call(c, "fmi2ExitInitializationMode", |inst| inst.exit_initialization_mode())
}

#[no_mangle]
pub extern "C" fn fmi2Terminate(c: fmi2Component) -> fmi2Status {
    call(c, "fmi2Terminate", |inst| inst.terminate())
}

#[no_mangle]
pub extern "C" fn fmi2Reset(c: fmi2Component) -> fmi2Status {
    call(c, "fmi2Reset", |inst| inst.reset())
}

// ------------------------------------------------------------ get and set

#[no_mangle]
pub extern "C" fn fmi2GetReal(c: fmi2Component, vr: *const fmi2ValueReference, nvr: usize, value: *mut fmi2Real) -> fmi2Status {
    call(c, "fmi2GetReal", |inst| {
        let vrs = unsafe { slice(vr, nvr, "vr")? };
        let out = unsafe { slice_mut(value, nvr, "value")? };
        inst.get("fmi2GetReal", vrs, VarType::Real, &mut |i, x| out[i] = x)
    })
}

#[no_mangle]
pub extern "C" fn fmi2GetInteger(c: fmi2Component, vr: *const fmi2ValueReference, nvr: usize, value: *mut fmi2Integer) -> fmi2Status {
    call(c, "fmi2GetInteger", |inst| {
        let vrs = unsafe { slice(vr, nvr, "vr")? };
        let out = unsafe { slice_mut(value, nvr, "value")? };
        inst.get("fmi2GetInteger", vrs, VarType::Integer, &mut |i, x| out[i] = x as fmi2Integer)
    })
}

#[no_mangle]
pub extern "C" fn fmi2GetBoolean(c: fmi2Component, vr: *const fmi2ValueReference, nvr: usize, value: *mut fmi2Boolean) -> fmi2Status {
    call(c, "fmi2GetBoolean", |inst| {
        let vrs = unsafe { slice(vr, nvr, "vr")? };
        let out = unsafe { slice_mut(value, nvr, "value")? };
        inst.get("fmi2GetBoolean", vrs, VarType::Boolean, &mut |i, x| out[i] = if x != 0.0 { fmi2True } else { fmi2False })
    })
}

#[no_mangle]
pub extern "C" fn fmi2GetString(c: fmi2Component, vr: *const fmi2ValueReference, nvr: usize, _value: *mut fmi2String) -> fmi2Status {
    call(c, "fmi2GetString", |_inst| {
        let vrs = unsafe { slice(vr, nvr, "vr")? };
        match vrs.first() {
            None => Ok(()),
            Some(v) => Err(Fail::refuse(format!("value reference {} is not a String variable (this FMU has none)", v))),
        }
    })
}

#[no_mangle]
pub extern "C" fn fmi2SetReal(c: fmi2Component, vr: *const fmi2ValueReference, nvr: usize, value: *const fmi2Real) -> fmi2Status {
    call(c, "fmi2SetReal", |inst| {
        let vrs = unsafe { slice(vr, nvr, "vr")? };
        let vals = unsafe { slice(value, nvr, "value")? };
        inst.set("fmi2SetReal", vrs, VarType::Real, &|i| vals[i])
    })
}

#[no_mangle]
pub extern "C" fn fmi2SetInteger(c: fmi2Component, vr: *const fmi2ValueReference, nvr: usize, value: *const fmi2Integer) -> fmi2Status {
    call(c, "fmi2SetInteger", |inst| {
        let vrs = unsafe { slice(vr, nvr, "vr")? };
        let vals = unsafe { slice(value, nvr, "value")? };
        inst.set("fmi2SetInteger", vrs, VarType::Integer, &|i| vals[i] as f64)
    })
}

#[no_mangle]
pub extern "C" fn fmi2SetBoolean(c: fmi2Component, vr: *const fmi2ValueReference, nvr: usize, value: *const fmi2Boolean) -> fmi2Status {
    call(c, "fmi2SetBoolean", |inst| {
        let vrs = unsafe { slice(vr, nvr, "vr")? };
        let vals = unsafe { slice(value, nvr, "value")? };
        inst.set("fmi2SetBoolean", vrs, VarType::Boolean, &|i| if vals[i] != fmi2False { 1.0 } else { 0.0 })
    })
}

#[no_mangle]
pub extern "C" fn fmi2SetString(c: fmi2Component, vr: *const fmi2ValueReference, nvr: usize, _value: *const fmi2String) -> fmi2Status {
    call(c, "fmi2SetString", |_inst| {
        let vrs = unsafe { slice(vr, nvr, "vr")? };
        match vrs.first() {
            None => Ok(()),
            Some(v) => Err(Fail::refuse(format!("value reference {} is not a String variable (this FMU has none)", v))),
        }
    })
}

// --------------------------------------------------------------- FMU state

fn state_ref<'a>(s: fmi2FMUstate) -> Result<&'a Snapshot, Fail> {
    if s.is_null() {
        return Err(Fail::refuse("FMUstate is NULL"));
    }
    Ok(unsafe { &*(s as *const Snapshot) })
}

#[no_mangle]
pub extern "C" fn fmi2GetFMUstate(c: fmi2Component, FMUstate: *mut fmi2FMUstate) -> fmi2Status {
    call(c, "fmi2GetFMUstate", |inst| {
        if FMUstate.is_null() {
            return Err(Fail::refuse("FMUstate is NULL"));
        }
        let snap = inst.snapshot()?;
        unsafe {
            let slot = &mut *FMUstate;
            if slot.is_null() {
                *slot = Box::into_raw(Box::new(snap)) as fmi2FMUstate;
            } else {
                // A state this instance handed out before: overwrite it in place.
                *(*slot as *mut Snapshot) = snap;
            }
        }
        Ok(())
    })
}

#[no_mangle]
pub extern "C" fn fmi2SetFMUstate(c: fmi2Component, FMUstate: fmi2FMUstate) -> fmi2Status {
    call(c, "fmi2SetFMUstate", |inst| {
        let s = state_ref(FMUstate)?;
        inst.restore(s)
    })
}

#[no_mangle]
pub extern "C" fn fmi2FreeFMUstate(c: fmi2Component, FMUstate: *mut fmi2FMUstate) -> fmi2Status {
    call(c, "fmi2FreeFMUstate", |_inst| {
        if FMUstate.is_null() {
            return Err(Fail::refuse("FMUstate is NULL"));
        }
        unsafe {
            let slot = &mut *FMUstate;
            if !slot.is_null() {
                drop(Box::from_raw(*slot as *mut Snapshot));
                *slot = std::ptr::null_mut();
            }
        }
        Ok(())
    })
}

#[no_mangle]
pub extern "C" fn fmi2SerializedFMUstateSize(c: fmi2Component, FMUstate: fmi2FMUstate, size: *mut usize) -> fmi2Status {
    call(c, "fmi2SerializedFMUstateSize", |_inst| {
        let s = state_ref(FMUstate)?;
        if size.is_null() {
            return Err(Fail::refuse("size is NULL"));
        }
        unsafe { *size = state::serialize(s).len() };
        Ok(())
    })
}

#[no_mangle]
pub extern "C" fn fmi2SerializeFMUstate(c: fmi2Component, FMUstate: fmi2FMUstate, serializedState: *mut fmi2Byte, size: usize) -> fmi2Status {
    call(c, "fmi2SerializeFMUstate", |_inst| {
        let s = state_ref(FMUstate)?;
        let bytes = state::serialize(s);
        if size < bytes.len() {
            return Err(Fail::refuse(format!("buffer of {} bytes is too small; fmi2SerializedFMUstateSize says {}", size, bytes.len())));
        }
        let out = unsafe { slice_mut(serializedState as *mut u8, bytes.len(), "serializedState")? };
        out.copy_from_slice(&bytes);
        Ok(())
    })
}

#[no_mangle]
pub extern "C" fn fmi2DeSerializeFMUstate(c: fmi2Component, serializedState: *const fmi2Byte, size: usize, FMUstate: *mut fmi2FMUstate) -> fmi2Status {
    call(c, "fmi2DeSerializeFMUstate", |inst| {
        if FMUstate.is_null() {
            return Err(Fail::refuse("FMUstate is NULL"));
        }
        let bytes = unsafe { slice(serializedState as *const u8, size, "serializedState")? };
        let snap = state::deserialize(bytes).map_err(Fail::refuse)?;
        if snap.guid != inst.guid {
            return Err(Fail::refuse(format!("the serialized state belongs to an FMU with GUID {}, this one is {}", snap.guid, inst.guid)));
        }
        unsafe {
            let slot = &mut *FMUstate;
            if slot.is_null() {
                *slot = Box::into_raw(Box::new(snap)) as fmi2FMUstate;
            } else {
                *(*slot as *mut Snapshot) = snap;
            }
        }
        Ok(())
    })
}

#[no_mangle]
pub extern "C" fn fmi2GetDirectionalDerivative(
    c: fmi2Component,
    _vUnknown_ref: *const fmi2ValueReference,
    _nUnknown: usize,
    _vKnown_ref: *const fmi2ValueReference,
    _nKnown: usize,
    _dvKnown: *const fmi2Real,
    _dvUnknown: *mut fmi2Real,
) -> fmi2Status {
    call(c, "fmi2GetDirectionalDerivative", |_| {
        Err(Fail::refuse("not supported: the FMU declares providesDirectionalDerivative=\"false\" (its dynamics are non-smooth)"))
    })
}

// ---------------------------------------------------------- co-simulation

#[no_mangle]
pub extern "C" fn fmi2SetRealInputDerivatives(
    c: fmi2Component,
    _vr: *const fmi2ValueReference,
    _nvr: usize,
    _order: *const fmi2Integer,
    _value: *const fmi2Real,
) -> fmi2Status {
    call(c, "fmi2SetRealInputDerivatives", |_| {
        Err(Fail::refuse("not supported: the FMU declares canInterpolateInputs=\"false\"; inputs are held over each step"))
    })
}

#[no_mangle]
pub extern "C" fn fmi2GetRealOutputDerivatives(
    c: fmi2Component,
    _vr: *const fmi2ValueReference,
    _nvr: usize,
    _order: *const fmi2Integer,
    _value: *mut fmi2Real,
) -> fmi2Status {
    call(c, "fmi2GetRealOutputDerivatives", |_| {
        Err(Fail::refuse("not supported: the FMU declares maxOutputDerivativeOrder=\"0\""))
    })
}

#[no_mangle]
pub extern "C" fn fmi2DoStep(
    c: fmi2Component,
    currentCommunicationPoint: fmi2Real,
    communicationStepSize: fmi2Real,
    _noSetFMUStatePriorToCurrentPoint: fmi2Boolean,
) -> fmi2Status {
    call(c, "fmi2DoStep", |inst| inst.do_step(currentCommunicationPoint, communicationStepSize))
}

#[no_mangle]
pub extern "C" fn fmi2CancelStep(c: fmi2Component) -> fmi2Status {
    call(c, "fmi2CancelStep", |_| {
        Err(Fail::refuse("not supported: fmi2DoStep runs synchronously (canRunAsynchronuously=\"false\"), so there is no step to cancel"))
    })
}

const STATUS_MODES: [Mode; 4] = [Mode::StepComplete, Mode::StepFailed, Mode::Terminated, Mode::Error];

fn require_status_mode(inst: &Instance, fname: &str) -> R {
    if STATUS_MODES.contains(&inst.mode) {
        Ok(())
    } else {
        Err(Fail::refuse(format!("{} is not allowed in state `{}`", fname, inst.mode.name())))
    }
}

#[no_mangle]
pub extern "C" fn fmi2GetStatus(c: fmi2Component, s: fmi2StatusKind, _value: *mut fmi2Status) -> fmi2Status {
    call(c, "fmi2GetStatus", |_| {
        Err(Fail::refuse(format!(
            "status kind {} is not available: fmi2DoStep never returns fmi2Pending (it runs synchronously)",
            s
        )))
    })
}

#[no_mangle]
pub extern "C" fn fmi2GetRealStatus(c: fmi2Component, s: fmi2StatusKind, value: *mut fmi2Real) -> fmi2Status {
    call(c, "fmi2GetRealStatus", |inst| {
        require_status_mode(inst, "fmi2GetRealStatus")?;
        if s != fmi2LastSuccessfulTime {
            return Err(Fail::refuse(format!("status kind {} is not a Real status (only fmi2LastSuccessfulTime is)", s)));
        }
        if value.is_null() {
            return Err(Fail::refuse("value is NULL"));
        }
        unsafe { *value = inst.last_successful_time() };
        Ok(())
    })
}

#[no_mangle]
pub extern "C" fn fmi2GetIntegerStatus(c: fmi2Component, s: fmi2StatusKind, _value: *mut fmi2Integer) -> fmi2Status {
    call(c, "fmi2GetIntegerStatus", |_| Err(Fail::refuse(format!("status kind {} is not available: FMI 2.0 defines no Integer status", s))))
}

#[no_mangle]
pub extern "C" fn fmi2GetBooleanStatus(c: fmi2Component, s: fmi2StatusKind, value: *mut fmi2Boolean) -> fmi2Status {
    call(c, "fmi2GetBooleanStatus", |inst| {
        require_status_mode(inst, "fmi2GetBooleanStatus")?;
        if s != fmi2Terminated {
            return Err(Fail::refuse(format!("status kind {} is not a Boolean status (only fmi2Terminated is)", s)));
        }
        if value.is_null() {
            return Err(Fail::refuse("value is NULL"));
        }
        // The FMU never asks to end the simulation.
        unsafe { *value = fmi2False };
        Ok(())
    })
}

#[no_mangle]
pub extern "C" fn fmi2GetStringStatus(c: fmi2Component, s: fmi2StatusKind, _value: *mut fmi2String) -> fmi2Status {
    call(c, "fmi2GetStringStatus", |_| {
        Err(Fail::refuse(format!(
            "status kind {} is not available: fmi2PendingStatus only exists while a step is pending, and steps never are",
            s
        )))
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use impactobs_model_description::{guid, FmuKind, MODEL_RESOURCE};

    /// A plant instance on the embedded oscillator, from a temporary resources dir.
    fn plant_instance() -> fmi2Component {
        let text = impactobs_core::Model::thesis_oscillator().to_toml_string();
        let dir = std::env::temp_dir().join(format!("impactobs-fmu-unit-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join(MODEL_RESOURCE), &text).unwrap();
        let g = std::ffi::CString::new(guid(FmuKind::Plant, &text, None)).unwrap();
        let uri = std::ffi::CString::new(format!("file://{}", dir.display())).unwrap();
        let c = fmi2Instantiate(c"unit".as_ptr(), fmi2CoSimulation, g.as_ptr(), uri.as_ptr(), std::ptr::null(), fmi2False, fmi2False);
        let _ = std::fs::remove_dir_all(&dir);
        assert!(!c.is_null());
        c
    }

    #[test]
    fn a_panic_becomes_fmi2fatal_and_only_free_is_allowed_after_it() {
        let c = plant_instance();
        assert_eq!(fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0), fmi2OK);
        assert_eq!(call(c, "test", |_| panic!("injected")), fmi2Fatal);
        assert_eq!(unsafe { &*(c as *const Instance) }.mode, Mode::Fatal);
        assert_eq!(fmi2EnterInitializationMode(c), fmi2Fatal);
        assert_eq!(fmi2Reset(c), fmi2Fatal);
        fmi2FreeInstance(c);
    }

    #[test]
    fn null_instance_is_an_error_for_every_function_that_takes_one() {
        let n = std::ptr::null_mut();
        let mut x = 0.0;
        let mut st: fmi2FMUstate = std::ptr::null_mut();
        assert_eq!(fmi2SetupExperiment(n, 0, 0.0, 0.0, 0, 0.0), fmi2Error);
        assert_eq!(fmi2EnterInitializationMode(n), fmi2Error);
        assert_eq!(fmi2ExitInitializationMode(n), fmi2Error);
        assert_eq!(fmi2Terminate(n), fmi2Error);
        assert_eq!(fmi2Reset(n), fmi2Error);
        assert_eq!(fmi2DoStep(n, 0.0, 1e-3, 0), fmi2Error);
        assert_eq!(fmi2GetReal(n, std::ptr::null(), 0, &mut x), fmi2Error);
        assert_eq!(fmi2GetFMUstate(n, &mut st), fmi2Error);
        assert_eq!(fmi2GetRealStatus(n, fmi2LastSuccessfulTime, &mut x), fmi2Error);
        assert_eq!(fmi2SetDebugLogging(n, 1, 0, std::ptr::null()), fmi2Error);
        fmi2FreeInstance(n);
    }
}

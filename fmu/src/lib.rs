//! impactobs-fmu: the FMI 2.0 Co-Simulation glue (all 34 `fmi2*`
//! functions) around the core's Paoli–Schatzman stepper and observer API.
//!
//! One shared library serves both FMUs: `impactobs fmu` copies it into
//! impactobs_plant.fmu and impactobs_observer.fmu as
//! `binaries/linux64/<modelIdentifier>.so`. At fmi2Instantiate the binary
//! reads resources/model.toml (and gains.json for the observer) and tells
//! the two apart by the GUID, which is a digest of exactly those resources
//! and the FMU kind (see impactobs-model-description). No global state:
//! each instance owns everything it uses, so any number of instances of
//! either FMU can live in one process. Every entry point catches panics.
//!
//! The same library exports the FMI 3.0 functions (module `fmi3`, a thin
//! adapter over the same instances) for the `*_fmi3.fmu` archives.
//!
//! See fmu/README.md for the state machine, the internal step rules, the
//! timing of outputs relative to inputs and the logging categories.

#![deny(missing_docs)]
#![allow(non_snake_case, non_upper_case_globals, clippy::missing_safety_doc, clippy::not_unsafe_ptr_arg_deref)]

mod boundary;
mod engine;
pub mod ffi;
pub mod fmi3;
mod instance;
mod log;
mod state;

use boundary::{check, rules, Failure, Fmi2, Mode, Rule, Standard, R};
use ffi::*;
use impactobs_model_description::layout::VarType;
use instance::Instance;
use state::Snapshot;
use log::{Category, Logger};
use std::ffi::CStr;
use std::os::raw::c_char;
use std::panic::{catch_unwind, AssertUnwindSafe};

/// # Safety
/// `p` is NULL or a NUL-terminated string that outlives the call.
unsafe fn cstr<'a>(p: fmi2String) -> Option<&'a str> {
    if p.is_null() {
        None
    } else {
        CStr::from_ptr(p).to_str().ok()
    }
}

/// # Safety
/// `p` is NULL or points to `n` valid `T` (what the FMI caller promises).
unsafe fn slice<'a, T>(p: *const T, n: usize, what: &str) -> R<&'a [T]> {
    if n == 0 {
        Ok(&[])
    } else if p.is_null() {
        Err(Failure::Refused(format!("{} is NULL but its length is {}", what, n)))
    } else {
        Ok(std::slice::from_raw_parts(p, n))
    }
}

/// # Safety
/// As [`slice`], and nothing else refers to the `n` values during the call.
unsafe fn slice_mut<'a, T>(p: *mut T, n: usize, what: &str) -> R<&'a mut [T]> {
    if n == 0 {
        Ok(&mut [])
    } else if p.is_null() {
        Err(Failure::Refused(format!("{} is NULL but its length is {}", what, n)))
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

/// What the entry points of one FMI version run on: the shared
/// [`Instance`] itself (FMI 2.0) or a wrapper around it (FMI 3.0's
/// `Instance3`), with that version's state table.
trait Entry: Sized {
    /// The version whose table [`call`] checks.
    type Version: Standard;
    /// The version's fmi*FreeInstance (after a fatal error the only call allowed).
    const FREE_INSTANCE: &'static str;
    /// The shared instance.
    fn instance(&mut self) -> &mut Instance;
    /// Whether `p` (not NULL) points at a live one, as far as can be told
    /// ([`Instance::is_live`]).
    ///
    /// # Safety
    /// `p` was handed out by this library's instantiate function.
    unsafe fn is_live(p: *const Self) -> bool;
}

impl Entry for Instance {
    type Version = Fmi2;
    const FREE_INSTANCE: &'static str = "fmi2FreeInstance";
    fn instance(&mut self) -> &mut Instance {
        self
    }
    unsafe fn is_live(p: *const Instance) -> bool {
        Instance::is_live(p)
    }
}

// `call` answers with the FMI 2.0 status numbers for both versions: FMI 3.0
// numbers OK, Error and Fatal the same.
const _: () = assert!(fmi2OK == fmi3::ffi::fmi3OK && fmi2Error == fmi3::ffi::fmi3Error && fmi2Fatal == fmi3::ffi::fmi3Fatal);

/// Runs `f` on the instance behind `c`: null check (and, for a freed
/// instance, no use after free: there is no logger left to tell), panic
/// barrier, the state check of [`boundary::check`], logging of the call
/// and of failures with their status, and the move to the error state when
/// the computation failed. The one wrapper of every fmi2* and fmi3*
/// function that takes an instance.
///
/// # Safety
/// `c` is NULL or an instance of type `E` from this library's instantiate
/// function not yet freed, and no other call on it runs at the same time
/// (FMI: an importer calls an instance from one thread at a time).
unsafe fn call<E: Entry>(c: *mut std::ffi::c_void, rule: Rule<E::Version>, f: impl FnOnce(&mut E) -> R) -> fmi2Status {
    if c.is_null() {
        return fmi2Error;
    }
    let ptr = c as *mut E;
    if !E::is_live(ptr) {
        return fmi2Error;
    }
    let result = catch_unwind(AssertUnwindSafe(|| {
        let entry = &mut *ptr;
        let inst = entry.instance();
        if inst.mode == Mode::Fatal {
            inst.log.status(fmi2Fatal, &format!("{}: the instance had a fatal error; only {} is allowed", rule.name, E::FREE_INSTANCE));
            return fmi2Fatal;
        }
        if inst.debug_calls() {
            inst.log.log(fmi2OK, Category::Calls, rule.name);
        }
        let mode = inst.mode;
        match check(rule, mode).and_then(|()| f(entry)) {
            Ok(()) => fmi2OK,
            Err(fail) => {
                let inst = entry.instance();
                inst.log.status(fail.status(), &format!("{}: {}", rule.name, fail.message()));
                if let Failure::Failed(_) = fail {
                    inst.mode = Mode::Error;
                }
                fail.status()
            }
        }
    }));
    result.unwrap_or_else(|p| {
        let inst = (*ptr).instance();
        inst.mode = Mode::Fatal;
        inst.log.status(fmi2Fatal, &format!("{}: internal error: {}", rule.name, panic_text(p.as_ref())));
        fmi2Fatal
    })
}

/// An instantiate function's body behind the panic barrier: a panic
/// returns NULL (no instance).
fn null_on_panic<T>(f: impl FnOnce() -> *mut T) -> *mut T {
    catch_unwind(AssertUnwindSafe(f)).unwrap_or(std::ptr::null_mut())
}

/// fmi2FreeInstance / fmi3FreeInstance: NULL and an instance freed before
/// (a double free, as far as [`Entry::is_live`] tells) are ignored.
///
/// # Safety
/// `c` is NULL or an instance of type `E` from this library.
unsafe fn free_instance<E: Entry>(c: *mut std::ffi::c_void) {
    if c.is_null() || !E::is_live(c as *const E) {
        return;
    }
    let _ = catch_unwind(AssertUnwindSafe(|| drop(Box::from_raw(c as *mut E))));
}

/// fmi2SetDebugLogging / fmi3SetDebugLogging on `log`: the category names
/// (each must be UTF-8), then the logger's rules.
///
/// # Safety
/// `categories` is NULL or holds `n` NULL or NUL-terminated strings.
unsafe fn set_debug_logging(log: &mut Logger, on: bool, n: usize, categories: *const *const c_char) -> R {
    let cats = slice(categories, n, "categories")?;
    let mut names = Vec::with_capacity(cats.len());
    for &p in cats {
        names.push(cstr(p).ok_or_else(|| Failure::Refused("a category name is NULL or not UTF-8".into()))?);
    }
    log.set_debug_logging(on, &names).map_err(Failure::Refused)
}

/// Get or set of a variable type the FMU has none of (`tname`): an empty
/// list passes, any value reference is refused. `what` names the list.
///
/// # Safety
/// `vr` is NULL or holds `nvr` value references.
unsafe fn none_of(vr: *const fmi2ValueReference, nvr: usize, what: &str, tname: &str) -> R {
    match slice(vr, nvr, what)?.first() {
        None => Ok(()),
        Some(v) => Err(Failure::Refused(format!("value reference {} is not a {} variable (this FMU has none)", v, tname))),
    }
}

/// Exports `$name` under its C name. The unit-test build checks at compile
/// time that it has the type of the header's typedef `$ty`
/// (fmi2FunctionTypes.h through fmi-sys; see ffi.rs).
macro_rules! export {
    (fn $name:ident: $ty:ident ($($arg:ident: $at:ty),* $(,)?) $(-> $ret:ty)? $body:block) => {
        #[doc = concat!("`", stringify!($name), "` of FMI 2.0 Co-Simulation (see fmu/README.md).")]
        ///
        /// # Safety
        /// The FMI 2.0 preconditions: pointer arguments are NULL or valid
        /// for the lengths passed, a component comes from fmi2Instantiate
        /// and is not yet freed, and one instance is called from one
        /// thread at a time.
        #[no_mangle]
        pub unsafe extern "C" fn $name($($arg: $at),*) $(-> $ret)? $body
        #[cfg(test)]
        const _: fmi_sys::fmi2::$ty = Some($name);
    };
}

/// An exported function on one instance: `$body` runs on `inst` through
/// [`call`], after the state check of the function's rule in the table.
macro_rules! on_instance {
    (fn $name:ident: $ty:ident (c $(, $arg:ident: $at:ty)* $(,)?) |$inst:pat_param| $body:expr) => {
        export!(fn $name: $ty(c: fmi2Component $(, $arg: $at)*) -> fmi2Status {
            // SAFETY: `c` is passed on under the precondition of `export!`,
            // which is what `call` needs.
            call::<Instance>(c, rules::$name, |$inst| $body)
        });
    };
}

/// The get and set entry points of one variable type: a C value `$x`
/// becomes the instance's f64 by `$from_c`, and back by `$to_c`.
macro_rules! get_set {
    ($get:ident: $gty:ident, $set:ident: $sty:ident, $c:ty, $vt:expr, to_c |$x:ident| $to_c:expr, from_c |$v:ident| $from_c:expr) => {
        // SAFETY (the four `unsafe` blocks of getter and setter): `vr` and
        // `value` are NULL or hold `nvr` elements, the precondition of
        // `export!`; `slice`/`slice_mut` refuse NULL with a length.
        on_instance!(fn $get: $gty(c, vr: *const fmi2ValueReference, nvr: usize, value: *mut $c) |inst| {
            let vrs = unsafe { slice(vr, nvr, "vr")? };
            let out = unsafe { slice_mut(value, nvr, "value")? };
            inst.get(vrs, $vt, &mut |i, $x| out[i] = $to_c)
        });
        on_instance!(fn $set: $sty(c, vr: *const fmi2ValueReference, nvr: usize, value: *const $c) |inst| {
            let vrs = unsafe { slice(vr, nvr, "vr")? };
            let vals = unsafe { slice(value, nvr, "value")? };
            inst.set(vrs, $vt, &|i| {
                let $v = vals[i];
                $from_c
            })
        });
    };
    (strings $get:ident: $gty:ident, $set:ident: $sty:ident) => {
        on_instance!(fn $get: $gty(c, vr: *const fmi2ValueReference, nvr: usize, _value: *mut fmi2String) |_inst| none_of(vr, nvr, "vr", "String"));
        on_instance!(fn $set: $sty(c, vr: *const fmi2ValueReference, nvr: usize, _value: *const fmi2String) |_inst| none_of(vr, nvr, "vr", "String"));
    };
}

// ------------------------------------------------------------------ common

export!(fn fmi2GetTypesPlatform: fmi2GetTypesPlatformTYPE() -> *const c_char {
    c"default".as_ptr()
});

export!(fn fmi2GetVersion: fmi2GetVersionTYPE() -> *const c_char {
    c"2.0".as_ptr()
});

on_instance!(fn fmi2SetDebugLogging: fmi2SetDebugLoggingTYPE(c, loggingOn: fmi2Boolean, nCategories: usize, categories: *const fmi2String) |inst| {
    set_debug_logging(&mut inst.log, loggingOn != fmi2False, nCategories, categories)
});

export!(fn fmi2Instantiate: fmi2InstantiateTYPE(
    instanceName: fmi2String,
    fmuType: fmi2Type,
    fmuGUID: fmi2String,
    fmuResourceLocation: fmi2String,
    functions: *const fmi2CallbackFunctions,
    _visible: fmi2Boolean,
    loggingOn: fmi2Boolean,
) -> fmi2Component {
    null_on_panic(|| {
        let callbacks = functions.as_ref().copied();
        let name = cstr(instanceName).unwrap_or("");
        let err_log = Logger::new(callbacks.as_ref(), name, loggingOn != fmi2False);
        let Some(guid) = cstr(fmuGUID) else {
            err_log.status(fmi2Error, "fmi2Instantiate: fmuGUID is NULL or not UTF-8");
            return std::ptr::null_mut();
        };
        let log = Logger::new(callbacks.as_ref(), name, loggingOn != fmi2False);
        match Instance::new(name, fmuType, guid, cstr(fmuResourceLocation), log) {
            Ok(inst) => Box::into_raw(Box::new(inst)) as fmi2Component,
            Err(e) => {
                err_log.status(fmi2Error, &format!("fmi2Instantiate: {}", e));
                std::ptr::null_mut()
            }
        }
    })
});

export!(fn fmi2FreeInstance: fmi2FreeInstanceTYPE(c: fmi2Component) {
    free_instance::<Instance>(c)
});

on_instance!(fn fmi2SetupExperiment: fmi2SetupExperimentTYPE(
    c,
    _toleranceDefined: fmi2Boolean,
    _tolerance: fmi2Real,
    startTime: fmi2Real,
    stopTimeDefined: fmi2Boolean,
    stopTime: fmi2Real,
) |inst| inst.setup_experiment(startTime, (stopTimeDefined != fmi2False).then_some(stopTime)));

on_instance!(fn fmi2EnterInitializationMode: fmi2EnterInitializationModeTYPE(c) |inst| inst.enter_initialization_mode());
on_instance!(fn fmi2ExitInitializationMode: fmi2ExitInitializationModeTYPE(c) |inst| inst.exit_initialization_mode());
on_instance!(fn fmi2Terminate: fmi2TerminateTYPE(c) |inst| inst.terminate());
on_instance!(fn fmi2Reset: fmi2ResetTYPE(c) |inst| inst.reset());

// ------------------------------------------------------------ get and set

get_set!(fmi2GetReal: fmi2GetRealTYPE, fmi2SetReal: fmi2SetRealTYPE, fmi2Real, VarType::Real, to_c |x| x, from_c |v| v);
get_set!(
    fmi2GetInteger: fmi2GetIntegerTYPE, fmi2SetInteger: fmi2SetIntegerTYPE, fmi2Integer, VarType::Integer,
    to_c |x| x as fmi2Integer, from_c |v| v as f64
);
get_set!(
    fmi2GetBoolean: fmi2GetBooleanTYPE, fmi2SetBoolean: fmi2SetBooleanTYPE, fmi2Boolean, VarType::Boolean,
    to_c |x| if x != 0.0 { fmi2True } else { fmi2False }, from_c |v| if v != fmi2False { 1.0 } else { 0.0 }
);
get_set!(strings fmi2GetString: fmi2GetStringTYPE, fmi2SetString: fmi2SetStringTYPE);

// --------------------------------------------------------------- FMU state

/// What an fmi2FMUstate points at: the snapshot and a tag, set while it is
/// alive and cleared on free, so that a freed (or stale copied) state is
/// refused with a message instead of read or freed again (issue 22 item 20).
#[repr(C)]
struct TaggedState {
    tag: u64,
    snap: Snapshot,
}

/// [`TaggedState::tag`] of a live FMU state.
const STATE_TAG: u64 = 0x696d_7061_6374_7374; // "impactst"

impl Drop for TaggedState {
    fn drop(&mut self) {
        // SAFETY: a valid, aligned u64 of a live value.
        unsafe { std::ptr::write_volatile(&mut self.tag, 0) };
    }
}

/// The live state behind `s`, or a refusal for NULL or a freed one (best
/// effort, as [`Instance::is_live`]).
///
/// # Safety
/// `s` is NULL or an FMU state this library handed out (freed or not).
unsafe fn tagged<'a>(s: fmi2FMUstate) -> R<&'a mut TaggedState> {
    if s.is_null() {
        return Err(Failure::Refused("FMUstate is NULL".into()));
    }
    let t = s as *mut TaggedState;
    if std::ptr::read_volatile(std::ptr::addr_of!((*t).tag)) != STATE_TAG {
        return Err(Failure::Refused("FMUstate was freed (fmi2FreeFMUstate) or is not a state of this FMU".into()));
    }
    Ok(&mut *t)
}

/// # Safety
/// As [`tagged`].
unsafe fn state_ref<'a>(s: fmi2FMUstate) -> R<&'a Snapshot> {
    Ok(&tagged(s)?.snap)
}

/// Stores `snap` in `*slot`: a new FMU state if `*slot` is NULL, else in
/// place of the one this library handed out before.
///
/// # Safety
/// `slot` is NULL or valid; `*slot` is NULL or from this library, not freed.
unsafe fn store(slot: *mut fmi2FMUstate, snap: Snapshot) -> R {
    if slot.is_null() {
        return Err(Failure::Refused("FMUstate is NULL".into()));
    }
    let slot = &mut *slot;
    if slot.is_null() {
        *slot = Box::into_raw(Box::new(TaggedState { tag: STATE_TAG, snap })) as fmi2FMUstate;
    } else {
        tagged(*slot)?.snap = snap;
    }
    Ok(())
}

on_instance!(fn fmi2GetFMUstate: fmi2GetFMUstateTYPE(c, FMUstate: *mut fmi2FMUstate) |inst| {
    if FMUstate.is_null() {
        return Err(Failure::Refused("FMUstate is NULL".into()));
    }
    let snap = inst.snapshot()?;
    store(FMUstate, snap)
});

on_instance!(fn fmi2SetFMUstate: fmi2SetFMUstateTYPE(c, FMUstate: fmi2FMUstate) |inst| inst.restore(state_ref(FMUstate)?));

on_instance!(fn fmi2FreeFMUstate: fmi2FreeFMUstateTYPE(c, FMUstate: *mut fmi2FMUstate) |_inst| {
    if FMUstate.is_null() {
        return Err(Failure::Refused("FMUstate is NULL".into()));
    }
    let slot = &mut *FMUstate;
    if !slot.is_null() {
        let t: *mut TaggedState = tagged(*slot)?;
        drop(Box::from_raw(t));
        *slot = std::ptr::null_mut();
    }
    Ok(())
});

on_instance!(fn fmi2SerializedFMUstateSize: fmi2SerializedFMUstateSizeTYPE(c, FMUstate: fmi2FMUstate, size: *mut usize) |_inst| {
    let s = state_ref(FMUstate)?;
    if size.is_null() {
        return Err(Failure::Refused("size is NULL".into()));
    }
    *size = state::serialize(s).len();
    Ok(())
});

on_instance!(fn fmi2SerializeFMUstate: fmi2SerializeFMUstateTYPE(c, FMUstate: fmi2FMUstate, serializedState: *mut fmi2Byte, size: usize) |_inst| {
    let s = state_ref(FMUstate)?;
    let bytes = state::serialize(s);
    if size < bytes.len() {
        return Err(Failure::Refused(format!("buffer of {} bytes is too small; fmi2SerializedFMUstateSize says {}", size, bytes.len())));
    }
    let out = slice_mut(serializedState as *mut u8, bytes.len(), "serializedState")?;
    out.copy_from_slice(&bytes);
    Ok(())
});

on_instance!(fn fmi2DeSerializeFMUstate: fmi2DeSerializeFMUstateTYPE(c, serializedState: *const fmi2Byte, size: usize, FMUstate: *mut fmi2FMUstate) |inst| {
    if FMUstate.is_null() {
        return Err(Failure::Refused("FMUstate is NULL".into()));
    }
    let bytes = slice(serializedState as *const u8, size, "serializedState")?;
    let snap = state::deserialize(bytes).map_err(Failure::Refused)?;
    if snap.guid != inst.guid {
        return Err(Failure::Refused(format!("the serialized state belongs to an FMU with GUID {}, this one is {}", snap.guid, inst.guid)));
    }
    store(FMUstate, snap)
});

on_instance!(fn fmi2GetDirectionalDerivative: fmi2GetDirectionalDerivativeTYPE(
    c,
    _vUnknown_ref: *const fmi2ValueReference,
    _nUnknown: usize,
    _vKnown_ref: *const fmi2ValueReference,
    _nKnown: usize,
    _dvKnown: *const fmi2Real,
    _dvUnknown: *mut fmi2Real,
) |_| Err(Failure::Refused("not supported: the FMU declares providesDirectionalDerivative=\"false\" (its dynamics are non-smooth)".into())));

// ---------------------------------------------------------- co-simulation

on_instance!(fn fmi2SetRealInputDerivatives: fmi2SetRealInputDerivativesTYPE(
    c,
    _vr: *const fmi2ValueReference,
    _nvr: usize,
    _order: *const fmi2Integer,
    _value: *const fmi2Real,
) |_| Err(Failure::Refused("not supported: the FMU declares canInterpolateInputs=\"false\"; inputs are held over each step".into())));

on_instance!(fn fmi2GetRealOutputDerivatives: fmi2GetRealOutputDerivativesTYPE(
    c,
    _vr: *const fmi2ValueReference,
    _nvr: usize,
    _order: *const fmi2Integer,
    _value: *mut fmi2Real,
) |_| Err(Failure::Refused("not supported: the FMU declares maxOutputDerivativeOrder=\"0\"".into())));

on_instance!(fn fmi2DoStep: fmi2DoStepTYPE(
    c,
    currentCommunicationPoint: fmi2Real,
    communicationStepSize: fmi2Real,
    _noSetFMUStatePriorToCurrentPoint: fmi2Boolean,
) |inst| inst.do_step(currentCommunicationPoint, communicationStepSize));

on_instance!(fn fmi2CancelStep: fmi2CancelStepTYPE(c) |_| Err(Failure::Refused(
    "not supported: fmi2DoStep runs synchronously (canRunAsynchronuously=\"false\"), so there is no step to cancel".into()
)));

on_instance!(fn fmi2GetStatus: fmi2GetStatusTYPE(c, s: fmi2StatusKind, _value: *mut fmi2Status) |_| Err(Failure::Refused(format!(
    "status kind {} is not available: fmi2DoStep never returns fmi2Pending (it runs synchronously)",
    s
))));

on_instance!(fn fmi2GetRealStatus: fmi2GetRealStatusTYPE(c, s: fmi2StatusKind, value: *mut fmi2Real) |inst| {
    if s != fmi2LastSuccessfulTime {
        return Err(Failure::Refused(format!("status kind {} is not a Real status (only fmi2LastSuccessfulTime is)", s)));
    }
    if value.is_null() {
        return Err(Failure::Refused("value is NULL".into()));
    }
    *value = inst.last_successful_time();
    Ok(())
});

on_instance!(fn fmi2GetIntegerStatus: fmi2GetIntegerStatusTYPE(c, s: fmi2StatusKind, _value: *mut fmi2Integer) |_| {
    Err(Failure::Refused(format!("status kind {} is not available: FMI 2.0 defines no Integer status", s)))
});

on_instance!(fn fmi2GetBooleanStatus: fmi2GetBooleanStatusTYPE(c, s: fmi2StatusKind, value: *mut fmi2Boolean) |_inst| {
    if s != fmi2Terminated {
        return Err(Failure::Refused(format!("status kind {} is not a Boolean status (only fmi2Terminated is)", s)));
    }
    if value.is_null() {
        return Err(Failure::Refused("value is NULL".into()));
    }
    // The FMU never asks to end the simulation.
    *value = fmi2False;
    Ok(())
});

on_instance!(fn fmi2GetStringStatus: fmi2GetStringStatusTYPE(c, s: fmi2StatusKind, _value: *mut fmi2String) |_| Err(Failure::Refused(format!(
    "status kind {} is not available: fmi2PendingStatus only exists while a step is pending, and steps never are",
    s
))));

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
        let c = unsafe { fmi2Instantiate(c"unit".as_ptr(), fmi2CoSimulation, g.as_ptr(), uri.as_ptr(), std::ptr::null(), fmi2False, fmi2False) };
        let _ = std::fs::remove_dir_all(&dir);
        assert!(!c.is_null());
        c
    }

    #[test]
    fn a_panic_becomes_fmi2fatal_and_only_free_is_allowed_after_it() {
        let c = plant_instance();
        // SAFETY: `c` is a live instance until fmi2FreeInstance.
        unsafe {
        assert_eq!(fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0), fmi2OK);
        assert_eq!(call::<Instance>(c, rules::fmi2Reset, |_| panic!("injected")), fmi2Fatal);
        assert_eq!((*(c as *const Instance)).mode, Mode::Fatal);
        assert_eq!(fmi2EnterInitializationMode(c), fmi2Fatal);
        assert_eq!(fmi2Reset(c), fmi2Fatal);
        fmi2FreeInstance(c);
        }
    }

    #[test]
    fn null_instance_is_an_error_for_every_function_that_takes_one() {
        let n = std::ptr::null_mut();
        let mut x = 0.0;
        let mut st: fmi2FMUstate = std::ptr::null_mut();
        // SAFETY: NULL is a component every function must reject.
        unsafe {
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
}

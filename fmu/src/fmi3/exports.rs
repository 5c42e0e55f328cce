//! The exported fmi3* functions: every function of fmi3Functions.h, so
//! importers that resolve them all at load find them. Co-Simulation and the
//! common functions run on [`Instance3`]; Model Exchange, Scheduled
//! Execution, clocks, derivatives and the variable types this FMU has none
//! of answer fmi3Error with the reason.

use super::boundary::{rules, unsupported};
use super::ffi::*;
use super::{resource_uri, Instance3};
use crate::boundary::{Failure, R};
use crate::instance::Instance;
use crate::log::Logger;
use crate::state::{self, Snapshot};
use crate::{call, cstr, none_of, free_instance, null_on_panic, set_debug_logging, slice, slice_mut};
use impactobs_model_description::layout3::Type3;
use std::os::raw::c_char;

/// Exports `$name` under its C name; the unit-test build checks at compile
/// time that it has the type of the header's typedef `$ty` (fmi-sys).
macro_rules! export3 {
    (fn $name:ident: $ty:ident ($($arg:ident: $at:ty),* $(,)?) $(-> $ret:ty)? $body:block) => {
        #[doc = concat!("`", stringify!($name), "` of FMI 3.0 (see fmu/README.md, \"FMI 3.0\").")]
        ///
        /// # Safety
        /// The FMI 3.0 preconditions: pointer arguments are NULL or valid
        /// for the lengths passed, an instance comes from
        /// fmi3InstantiateCoSimulation and is not yet freed, and one
        /// instance is called from one thread at a time.
        #[no_mangle]
        pub unsafe extern "C" fn $name($($arg: $at),*) $(-> $ret)? $body
        #[cfg(test)]
        const _: fmi_sys::fmi3::$ty = Some($name);
    };
}

/// A function on one instance, run through [`call`] under `$rule`.
macro_rules! on3 {
    (fn $name:ident: $ty:ident (c $(, $arg:ident: $at:ty)* $(,)?) $rule:expr, |$w:pat_param| $body:expr) => {
        export3!(fn $name: $ty(c: fmi3Instance $(, $arg: $at)*) -> fmi3Status {
            // SAFETY: `c` is passed on under the precondition of `export3!`.
            call::<Instance3>(c, $rule, |$w| $body)
        });
    };
}

/// A function this FMU does not support: fmi3Error with `$why`.
macro_rules! refuse3 {
    ($(fn $name:ident: $ty:ident (c $(, $arg:ident: $at:ty)* $(,)?) $why:expr;)*) => {
        $(on3!(fn $name: $ty(c $(, $arg: $at)*) unsupported(stringify!($name)), |_| Err(Failure::Refused(String::from($why))));)*
    };
}

/// Get and set of one variable type this FMU has.
macro_rules! get_set3 {
    ($get:ident: $gty:ident, $set:ident: $sty:ident, $c:ty, $t:expr, to_c |$x:ident| $to_c:expr, from_c |$v:ident| $from_c:expr) => {
        // SAFETY (both): `vr`/`values` are NULL or hold the lengths passed
        // (precondition of `export3!`); `slice`/`slice_mut` refuse NULL with a length.
        on3!(fn $get: $gty(c, vr: *const fmi3ValueReference, nvr: usize, values: *mut $c, nValues: usize) rules::$get, |w| {
            let vrs = unsafe { slice(vr, nvr, "valueReferences")? };
            let out = unsafe { slice_mut(values, nValues, "values")? };
            w.get(vrs, $t, nValues, &mut |i, $x| out[i] = $to_c)
        });
        on3!(fn $set: $sty(c, vr: *const fmi3ValueReference, nvr: usize, values: *const $c, nValues: usize) rules::$set, |w| {
            let vrs = unsafe { slice(vr, nvr, "valueReferences")? };
            let vals = unsafe { slice(values, nValues, "values")? };
            w.set(vrs, $t, nValues, &|i| {
                let $v = vals[i];
                $from_c
            })
        });
    };
}

/// Get and set of a variable type this FMU has none of: only an empty list passes.
macro_rules! no_type3 {
    ($($get:ident: $gty:ident, $set:ident: $sty:ident, $c:ty, $tname:expr;)*) => {$(
        on3!(fn $get: $gty(c, vr: *const fmi3ValueReference, nvr: usize, _values: *mut $c, _nValues: usize) unsupported(stringify!($get)), |_| none_of(vr, nvr, "valueReferences", $tname));
        on3!(fn $set: $sty(c, vr: *const fmi3ValueReference, nvr: usize, _values: *const $c, _nValues: usize) unsupported(stringify!($set)), |_| none_of(vr, nvr, "valueReferences", $tname));
    )*};
}

// ------------------------------------------------------------------ common

export3!(fn fmi3GetVersion: fmi3GetVersionTYPE() -> *const c_char {
    c"3.0".as_ptr()
});

on3!(fn fmi3SetDebugLogging: fmi3SetDebugLoggingTYPE(c, loggingOn: fmi3Boolean, nCategories: usize, categories: *const fmi3String) rules::fmi3SetDebugLogging, |w| {
    set_debug_logging(&mut w.inst.log, loggingOn, nCategories, categories)
});

export3!(fn fmi3InstantiateCoSimulation: fmi3InstantiateCoSimulationTYPE(
    instanceName: fmi3String,
    instantiationToken: fmi3String,
    resourcePath: fmi3String,
    _visible: fmi3Boolean,
    loggingOn: fmi3Boolean,
    eventModeUsed: fmi3Boolean,
    earlyReturnAllowed: fmi3Boolean,
    _requiredIntermediateVariables: *const fmi3ValueReference,
    nRequiredIntermediateVariables: usize,
    instanceEnvironment: fmi3InstanceEnvironment,
    logMessage: fmi3LogMessageCallback,
    _intermediateUpdate: fmi3IntermediateUpdateCallback,
) -> fmi3Instance {
    null_on_panic(|| {
        let name = cstr(instanceName).unwrap_or("");
        let log = || Logger::new_fmi3(logMessage, instanceEnvironment, name, loggingOn);
        let fail = |m: &str| {
            log().status(fmi3Error, &format!("fmi3InstantiateCoSimulation: {}", m));
            std::ptr::null_mut()
        };
        if eventModeUsed {
            return fail("eventModeUsed = true, but the FMU has no event mode (hasEventMode=\"false\"): instantiate with eventModeUsed = false");
        }
        if nRequiredIntermediateVariables > 0 {
            return fail("intermediate variables were requested, but the FMU provides no intermediate update (providesIntermediateUpdate=\"false\")");
        }
        let Some(token) = cstr(instantiationToken) else { return fail("instantiationToken is NULL or not UTF-8") };
        let uri = cstr(resourcePath).map(resource_uri);
        match Instance::new(name, crate::ffi::fmi2CoSimulation, token, uri.as_deref(), log()) {
            Ok(mut inst) => {
                inst.early_return = earlyReturnAllowed;
                Box::into_raw(Box::new(Instance3::new(inst))) as fmi3Instance
            }
            Err(e) => fail(&e.replace("fmuResourceLocation", "resourcePath").replace("GUID", "instantiationToken")),
        }
    })
});

export3!(fn fmi3InstantiateModelExchange: fmi3InstantiateModelExchangeTYPE(
    instanceName: fmi3String,
    _instantiationToken: fmi3String,
    _resourcePath: fmi3String,
    _visible: fmi3Boolean,
    loggingOn: fmi3Boolean,
    instanceEnvironment: fmi3InstanceEnvironment,
    logMessage: fmi3LogMessageCallback,
) -> fmi3Instance {
    let name = cstr(instanceName).unwrap_or("");
    Logger::new_fmi3(logMessage, instanceEnvironment, name, loggingOn)
        .status(fmi3Error, "fmi3InstantiateModelExchange: this FMU supports Co-Simulation only");
    std::ptr::null_mut()
});

export3!(fn fmi3InstantiateScheduledExecution: fmi3InstantiateScheduledExecutionTYPE(
    instanceName: fmi3String,
    _instantiationToken: fmi3String,
    _resourcePath: fmi3String,
    _visible: fmi3Boolean,
    loggingOn: fmi3Boolean,
    instanceEnvironment: fmi3InstanceEnvironment,
    logMessage: fmi3LogMessageCallback,
    _clockUpdate: fmi3ClockUpdateCallback,
    _lockPreemption: fmi3LockPreemptionCallback,
    _unlockPreemption: fmi3UnlockPreemptionCallback,
) -> fmi3Instance {
    let name = cstr(instanceName).unwrap_or("");
    Logger::new_fmi3(logMessage, instanceEnvironment, name, loggingOn)
        .status(fmi3Error, "fmi3InstantiateScheduledExecution: this FMU supports Co-Simulation only");
    std::ptr::null_mut()
});

export3!(fn fmi3FreeInstance: fmi3FreeInstanceTYPE(instance: fmi3Instance) {
    free_instance::<Instance3>(instance)
});

on3!(fn fmi3EnterInitializationMode: fmi3EnterInitializationModeTYPE(
    c,
    _toleranceDefined: fmi3Boolean,
    _tolerance: fmi3Float64,
    startTime: fmi3Float64,
    stopTimeDefined: fmi3Boolean,
    stopTime: fmi3Float64,
) rules::fmi3EnterInitializationMode, |w| {
    // setupExperiment checks before it changes anything, and entering cannot fail.
    w.inst.setup_experiment(startTime, stopTimeDefined.then_some(stopTime))?;
    w.inst.enter_initialization_mode()
});

on3!(fn fmi3ExitInitializationMode: fmi3ExitInitializationModeTYPE(c) rules::fmi3ExitInitializationMode, |w| w.inst.exit_initialization_mode());
on3!(fn fmi3Terminate: fmi3TerminateTYPE(c) rules::fmi3Terminate, |w| w.inst.terminate());
on3!(fn fmi3Reset: fmi3ResetTYPE(c) rules::fmi3Reset, |w| w.inst.reset());

// ------------------------------------------------------------ get and set

get_set3!(fmi3GetFloat64: fmi3GetFloat64TYPE, fmi3SetFloat64: fmi3SetFloat64TYPE, fmi3Float64, Type3::Float64, to_c |x| x, from_c |v| v);
get_set3!(fmi3GetInt32: fmi3GetInt32TYPE, fmi3SetInt32: fmi3SetInt32TYPE, fmi3Int32, Type3::Int32, to_c |x| x as fmi3Int32, from_c |v| v as f64);
get_set3!(fmi3GetUInt64: fmi3GetUInt64TYPE, fmi3SetUInt64: fmi3SetUInt64TYPE, fmi3UInt64, Type3::UInt64, to_c |x| x as fmi3UInt64, from_c |v| v as f64);
get_set3!(
    fmi3GetBoolean: fmi3GetBooleanTYPE, fmi3SetBoolean: fmi3SetBooleanTYPE, fmi3Boolean, Type3::Boolean,
    to_c |x| x != 0.0, from_c |v| if v { 1.0 } else { 0.0 }
);
no_type3! {
    fmi3GetFloat32: fmi3GetFloat32TYPE, fmi3SetFloat32: fmi3SetFloat32TYPE, fmi3Float32, "Float32";
    fmi3GetInt8: fmi3GetInt8TYPE, fmi3SetInt8: fmi3SetInt8TYPE, fmi3Int8, "Int8";
    fmi3GetUInt8: fmi3GetUInt8TYPE, fmi3SetUInt8: fmi3SetUInt8TYPE, fmi3UInt8, "UInt8";
    fmi3GetInt16: fmi3GetInt16TYPE, fmi3SetInt16: fmi3SetInt16TYPE, fmi3Int16, "Int16";
    fmi3GetUInt16: fmi3GetUInt16TYPE, fmi3SetUInt16: fmi3SetUInt16TYPE, fmi3UInt16, "UInt16";
    fmi3GetUInt32: fmi3GetUInt32TYPE, fmi3SetUInt32: fmi3SetUInt32TYPE, fmi3UInt32, "UInt32";
    fmi3GetInt64: fmi3GetInt64TYPE, fmi3SetInt64: fmi3SetInt64TYPE, fmi3Int64, "Int64";
    fmi3GetString: fmi3GetStringTYPE, fmi3SetString: fmi3SetStringTYPE, fmi3String, "String";
}
on3!(fn fmi3GetBinary: fmi3GetBinaryTYPE(c, vr: *const fmi3ValueReference, nvr: usize, _sizes: *mut usize, _values: *mut fmi3Binary, _n: usize)
    unsupported("fmi3GetBinary"), |_| none_of(vr, nvr, "valueReferences", "Binary"));
on3!(fn fmi3SetBinary: fmi3SetBinaryTYPE(c, vr: *const fmi3ValueReference, nvr: usize, _sizes: *const usize, _values: *const fmi3Binary, _n: usize)
    unsupported("fmi3SetBinary"), |_| none_of(vr, nvr, "valueReferences", "Binary"));
on3!(fn fmi3GetClock: fmi3GetClockTYPE(c, vr: *const fmi3ValueReference, nvr: usize, _values: *mut fmi3Clock)
    unsupported("fmi3GetClock"), |_| none_of(vr, nvr, "valueReferences", "Clock"));
on3!(fn fmi3SetClock: fmi3SetClockTYPE(c, vr: *const fmi3ValueReference, nvr: usize, _values: *const fmi3Clock)
    unsupported("fmi3SetClock"), |_| none_of(vr, nvr, "valueReferences", "Clock"));

// --------------------------------------------------------------- FMU state

/// # Safety
/// `s` is NULL or an FMU state this library handed out and not yet freed.
unsafe fn state_ref<'a>(s: fmi3FMUState) -> R<&'a Snapshot> {
    if s.is_null() {
        return Err(Failure::Refused("FMUState is NULL".into()));
    }
    Ok(&*(s as *const Snapshot))
}

/// Stores `snap` in `*slot`: a new FMU state if `*slot` is NULL, else in
/// place of the one handed out before.
///
/// # Safety
/// `slot` is NULL or valid; `*slot` is NULL or from this library, not freed.
unsafe fn store(slot: *mut fmi3FMUState, snap: Snapshot) -> R {
    if slot.is_null() {
        return Err(Failure::Refused("FMUState is NULL".into()));
    }
    let slot = &mut *slot;
    if slot.is_null() {
        *slot = Box::into_raw(Box::new(snap)) as fmi3FMUState;
    } else {
        *(*slot as *mut Snapshot) = snap;
    }
    Ok(())
}

on3!(fn fmi3GetFMUState: fmi3GetFMUStateTYPE(c, FMUState: *mut fmi3FMUState) rules::fmi3GetFMUState, |w| {
    if FMUState.is_null() {
        return Err(Failure::Refused("FMUState is NULL".into()));
    }
    let snap = w.inst.snapshot()?;
    store(FMUState, snap)
});

on3!(fn fmi3SetFMUState: fmi3SetFMUStateTYPE(c, FMUState: fmi3FMUState) rules::fmi3SetFMUState, |w| w.inst.restore(state_ref(FMUState)?));

on3!(fn fmi3FreeFMUState: fmi3FreeFMUStateTYPE(c, FMUState: *mut fmi3FMUState) rules::fmi3FreeFMUState, |_| {
    if FMUState.is_null() {
        return Err(Failure::Refused("FMUState is NULL".into()));
    }
    let slot = &mut *FMUState;
    if !slot.is_null() {
        drop(Box::from_raw(*slot as *mut Snapshot));
        *slot = std::ptr::null_mut();
    }
    Ok(())
});

on3!(fn fmi3SerializedFMUStateSize: fmi3SerializedFMUStateSizeTYPE(c, FMUState: fmi3FMUState, size: *mut usize) rules::fmi3SerializedFMUStateSize, |_| {
    let s = state_ref(FMUState)?;
    if size.is_null() {
        return Err(Failure::Refused("size is NULL".into()));
    }
    *size = state::serialize(s).len();
    Ok(())
});

on3!(fn fmi3SerializeFMUState: fmi3SerializeFMUStateTYPE(c, FMUState: fmi3FMUState, serializedState: *mut fmi3Byte, size: usize) rules::fmi3SerializeFMUState, |_| {
    let bytes = state::serialize(state_ref(FMUState)?);
    if size < bytes.len() {
        return Err(Failure::Refused(format!("buffer of {} bytes is too small; fmi3SerializedFMUStateSize says {}", size, bytes.len())));
    }
    slice_mut(serializedState, bytes.len(), "serializedState")?.copy_from_slice(&bytes);
    Ok(())
});

on3!(fn fmi3DeserializeFMUState: fmi3DeserializeFMUStateTYPE(c, serializedState: *const fmi3Byte, size: usize, FMUState: *mut fmi3FMUState) rules::fmi3DeserializeFMUState, |w| {
    if FMUState.is_null() {
        return Err(Failure::Refused("FMUState is NULL".into()));
    }
    let snap = state::deserialize(slice(serializedState, size, "serializedState")?).map_err(Failure::Refused)?;
    if snap.guid != w.inst.guid {
        return Err(Failure::Refused(format!("the serialized state belongs to an FMU with instantiationToken {}, this one is {}", snap.guid, w.inst.guid)));
    }
    store(FMUState, snap)
});

// ---------------------------------------------------------- co-simulation

on3!(fn fmi3DoStep: fmi3DoStepTYPE(
    c,
    currentCommunicationPoint: fmi3Float64,
    communicationStepSize: fmi3Float64,
    _noSetFMUStatePriorToCurrentPoint: fmi3Boolean,
    eventHandlingNeeded: *mut fmi3Boolean,
    terminateSimulation: *mut fmi3Boolean,
    earlyReturn: *mut fmi3Boolean,
    lastSuccessfulTime: *mut fmi3Float64,
) rules::fmi3DoStep, |w| {
    if eventHandlingNeeded.is_null() || terminateSimulation.is_null() || earlyReturn.is_null() || lastSuccessfulTime.is_null() {
        return Err(Failure::Refused("eventHandlingNeeded, terminateSimulation, earlyReturn and lastSuccessfulTime must not be NULL".into()));
    }
    let r = w.do_step(currentCommunicationPoint, communicationStepSize);
    // The outputs are written whatever the outcome: the FMU's time is where
    // the last successful internal step ended.
    *eventHandlingNeeded = false;
    *terminateSimulation = false;
    *lastSuccessfulTime = w.inst.time();
    *earlyReturn = matches!(r, Ok((true, _)));
    r.map(|_| ())
});

refuse3! {
    fn fmi3EnterEventMode: fmi3EnterEventModeTYPE(c) "the FMU has no event mode (hasEventMode=\"false\")";
    fn fmi3EnterStepMode: fmi3EnterStepModeTYPE(c) "the FMU has no event mode (hasEventMode=\"false\"): fmi3ExitInitializationMode enters Step Mode";
    fn fmi3EnterConfigurationMode: fmi3EnterConfigurationModeTYPE(c)
        "the structural parameters are fixed by the model in resources/model.toml; write a new FMU with `impactobs fmu --model FILE --fmi-version 3` to change the sizes";
    fn fmi3ExitConfigurationMode: fmi3ExitConfigurationModeTYPE(c) "configuration mode is never entered";
    fn fmi3EvaluateDiscreteStates: fmi3EvaluateDiscreteStatesTYPE(c) "not supported (providesEvaluateDiscreteStates=\"false\")";
    fn fmi3UpdateDiscreteStates: fmi3UpdateDiscreteStatesTYPE(c, _a: *mut fmi3Boolean, _b: *mut fmi3Boolean, _c2: *mut fmi3Boolean, _d: *mut fmi3Boolean, _e: *mut fmi3Boolean, _f: *mut fmi3Float64)
        "the FMU has no event mode (hasEventMode=\"false\")";
    fn fmi3GetNumberOfVariableDependencies: fmi3GetNumberOfVariableDependenciesTYPE(c, _vr: fmi3ValueReference, _n: *mut usize)
        "not supported: the dependencies are in modelDescription.xml (providesPerElementDependencies=\"false\")";
    fn fmi3GetVariableDependencies: fmi3GetVariableDependenciesTYPE(c, _vr: fmi3ValueReference, _a: *mut usize, _b: *mut fmi3ValueReference, _c2: *mut usize, _d: *mut fmi3DependencyKind, _n: usize)
        "not supported: the dependencies are in modelDescription.xml (providesPerElementDependencies=\"false\")";
    fn fmi3GetDirectionalDerivative: fmi3GetDirectionalDerivativeTYPE(c, _u: *const fmi3ValueReference, _nu: usize, _k: *const fmi3ValueReference, _nk: usize, _s: *const fmi3Float64, _ns: usize, _o: *mut fmi3Float64, _no: usize)
        "not supported: providesDirectionalDerivatives=\"false\" (the dynamics are non-smooth)";
    fn fmi3GetAdjointDerivative: fmi3GetAdjointDerivativeTYPE(c, _u: *const fmi3ValueReference, _nu: usize, _k: *const fmi3ValueReference, _nk: usize, _s: *const fmi3Float64, _ns: usize, _o: *mut fmi3Float64, _no: usize)
        "not supported: providesAdjointDerivatives=\"false\" (the dynamics are non-smooth)";
    fn fmi3GetOutputDerivatives: fmi3GetOutputDerivativesTYPE(c, _vr: *const fmi3ValueReference, _nvr: usize, _o: *const fmi3Int32, _v: *mut fmi3Float64, _n: usize)
        "not supported: maxOutputDerivativeOrder=\"0\"";
    fn fmi3GetIntervalDecimal: fmi3GetIntervalDecimalTYPE(c, _vr: *const fmi3ValueReference, _n: usize, _i: *mut fmi3Float64, _q: *mut fmi3IntervalQualifier) "the FMU has no clocks";
    fn fmi3GetIntervalFraction: fmi3GetIntervalFractionTYPE(c, _vr: *const fmi3ValueReference, _n: usize, _a: *mut fmi3UInt64, _b: *mut fmi3UInt64, _q: *mut fmi3IntervalQualifier) "the FMU has no clocks";
    fn fmi3GetShiftDecimal: fmi3GetShiftDecimalTYPE(c, _vr: *const fmi3ValueReference, _n: usize, _s: *mut fmi3Float64) "the FMU has no clocks";
    fn fmi3GetShiftFraction: fmi3GetShiftFractionTYPE(c, _vr: *const fmi3ValueReference, _n: usize, _a: *mut fmi3UInt64, _b: *mut fmi3UInt64) "the FMU has no clocks";
    fn fmi3SetIntervalDecimal: fmi3SetIntervalDecimalTYPE(c, _vr: *const fmi3ValueReference, _n: usize, _i: *const fmi3Float64) "the FMU has no clocks";
    fn fmi3SetIntervalFraction: fmi3SetIntervalFractionTYPE(c, _vr: *const fmi3ValueReference, _n: usize, _a: *const fmi3UInt64, _b: *const fmi3UInt64) "the FMU has no clocks";
    fn fmi3SetShiftDecimal: fmi3SetShiftDecimalTYPE(c, _vr: *const fmi3ValueReference, _n: usize, _s: *const fmi3Float64) "the FMU has no clocks";
    fn fmi3SetShiftFraction: fmi3SetShiftFractionTYPE(c, _vr: *const fmi3ValueReference, _n: usize, _a: *const fmi3UInt64, _b: *const fmi3UInt64) "the FMU has no clocks";
    fn fmi3ActivateModelPartition: fmi3ActivateModelPartitionTYPE(c, _clock: fmi3ValueReference, _t: fmi3Float64) "Scheduled Execution is not supported";
    fn fmi3EnterContinuousTimeMode: fmi3EnterContinuousTimeModeTYPE(c) "Model Exchange is not supported";
    fn fmi3CompletedIntegratorStep: fmi3CompletedIntegratorStepTYPE(c, _a: fmi3Boolean, _b: *mut fmi3Boolean, _c2: *mut fmi3Boolean) "Model Exchange is not supported";
    fn fmi3SetTime: fmi3SetTimeTYPE(c, _t: fmi3Float64) "Model Exchange is not supported";
    fn fmi3SetContinuousStates: fmi3SetContinuousStatesTYPE(c, _x: *const fmi3Float64, _n: usize) "Model Exchange is not supported";
    fn fmi3GetContinuousStateDerivatives: fmi3GetContinuousStateDerivativesTYPE(c, _x: *mut fmi3Float64, _n: usize) "Model Exchange is not supported";
    fn fmi3GetEventIndicators: fmi3GetEventIndicatorsTYPE(c, _x: *mut fmi3Float64, _n: usize) "Model Exchange is not supported";
    fn fmi3GetContinuousStates: fmi3GetContinuousStatesTYPE(c, _x: *mut fmi3Float64, _n: usize) "Model Exchange is not supported";
    fn fmi3GetNominalsOfContinuousStates: fmi3GetNominalsOfContinuousStatesTYPE(c, _x: *mut fmi3Float64, _n: usize) "Model Exchange is not supported";
    fn fmi3GetNumberOfEventIndicators: fmi3GetNumberOfEventIndicatorsTYPE(c, _n: *mut usize) "Model Exchange is not supported";
    fn fmi3GetNumberOfContinuousStates: fmi3GetNumberOfContinuousStatesTYPE(c, _n: *mut usize) "Model Exchange is not supported";
}

#[cfg(test)]
mod tests {
    use super::*;
    use impactobs_model_description::{guid, FmuKind, MODEL_RESOURCE};
    use std::ffi::{CStr, CString};

    type Log = Vec<(fmi3Status, String)>;

    unsafe extern "C" fn collect(env: fmi3InstanceEnvironment, status: fmi3Status, _category: fmi3String, message: fmi3String) {
        let log = &mut *(env as *mut Log);
        log.push((status, CStr::from_ptr(message).to_string_lossy().into_owned()));
    }

    /// The shared `crate::call` under FMI 3.0: a panic is fmi3Fatal, logged
    /// with the function's name, and afterwards only fmi3FreeInstance is
    /// allowed (as the FMI 2.0 test in lib.rs checks for fmi2*).
    #[test]
    fn a_panic_becomes_fmi3fatal_and_names_fmi3_free_instance() {
        let text = impactobs_core::Model::thesis_oscillator().to_toml_string();
        let dir = std::env::temp_dir().join(format!("impactobs-fmu3-unit-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join(MODEL_RESOURCE), &text).unwrap();
        let token = CString::new(guid(FmuKind::Plant, &text, None)).unwrap();
        let path = CString::new(dir.to_str().unwrap()).unwrap();
        let mut log: Log = Vec::new();
        // SAFETY: valid strings and callback; `c` is live until fmi3FreeInstance,
        // `log` outlives it.
        unsafe {
            let env = &mut log as *mut Log as fmi3InstanceEnvironment;
            let c = fmi3InstantiateCoSimulation(
                c"unit".as_ptr(), token.as_ptr(), path.as_ptr(), false, false, false, false, std::ptr::null(), 0, env, Some(collect), None,
            );
            let _ = std::fs::remove_dir_all(&dir);
            assert!(!c.is_null());
            assert_eq!(crate::call::<Instance3>(c, rules::fmi3Reset, |_| panic!("injected")), fmi3Fatal);
            assert_eq!(fmi3Reset(c), fmi3Fatal);
            fmi3FreeInstance(c);
        }
        let said = |m: &str| log.iter().any(|(s, t)| *s == fmi3Fatal && t == m);
        assert!(said("fmi3Reset: internal error: injected"), "{log:?}");
        assert!(said("fmi3Reset: the instance had a fatal error; only fmi3FreeInstance is allowed"), "{log:?}");
    }
}

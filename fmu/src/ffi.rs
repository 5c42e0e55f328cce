//! FMI 2.0 C types (fmi2TypesPlatform.h, fmi2FunctionTypes.h), written out
//! here: they are few and simple, and the library then links nothing but
//! itself. The unit-test build instead takes them from the official
//! headers (bindgen bindings of `fmi-sys`) and checks at compile time that
//! the ones written here are the same (`same_as_headers` below), so every
//! exported function is checked against its header typedef (lib.rs,
//! `export!`). Enumerations are plain integers, as the headers' ABI on
//! Linux (unsigned int) and as bindgen writes them: an out-of-range value
//! from the importer is a value we can reject, not UB. The items carry the
//! headers' names and meanings (FMI 2.0.4, section 2.1), so they have no
//! docs of their own.
#![allow(non_camel_case_types, non_upper_case_globals, non_snake_case, missing_docs)]

#[cfg_attr(test, allow(dead_code))]
mod written {
    use std::os::raw::{c_char, c_int, c_uint, c_void};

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
    pub type fmi2Status = c_uint;
    pub type fmi2Type = c_uint;
    pub type fmi2StatusKind = c_uint;

    pub type fmi2CallbackLogger = Option<
        unsafe extern "C" fn(
            componentEnvironment: fmi2ComponentEnvironment,
            instanceName: fmi2String,
            status: fmi2Status,
            category: fmi2String,
            message: fmi2String,
            ...
        ),
    >;
    pub type fmi2CallbackAllocateMemory = Option<unsafe extern "C" fn(nobj: usize, size: usize) -> *mut c_void>;
    pub type fmi2CallbackFreeMemory = Option<unsafe extern "C" fn(obj: *mut c_void)>;
    pub type fmi2StepFinished = Option<unsafe extern "C" fn(componentEnvironment: fmi2ComponentEnvironment, status: fmi2Status)>;

    #[repr(C)]
    #[derive(Clone, Copy)]
    pub struct fmi2CallbackFunctions {
        pub logger: fmi2CallbackLogger,
        pub allocateMemory: fmi2CallbackAllocateMemory,
        pub freeMemory: fmi2CallbackFreeMemory,
        pub stepFinished: fmi2StepFinished,
        pub componentEnvironment: fmi2ComponentEnvironment,
    }
}

#[cfg(not(test))]
pub use written::*;
#[cfg(test)]
pub use fmi_sys::fmi2::{
    fmi2Boolean, fmi2Byte, fmi2CallbackAllocateMemory, fmi2CallbackFreeMemory, fmi2CallbackFunctions, fmi2CallbackLogger, fmi2Char,
    fmi2Component, fmi2ComponentEnvironment, fmi2FMUstate, fmi2Integer, fmi2Real, fmi2Status, fmi2StatusKind, fmi2StepFinished, fmi2String,
    fmi2Type, fmi2ValueReference,
};

pub const fmi2True: fmi2Boolean = 1;
pub const fmi2False: fmi2Boolean = 0;

pub const fmi2OK: fmi2Status = 0;
pub const fmi2Warning: fmi2Status = 1;
pub const fmi2Discard: fmi2Status = 2;
pub const fmi2Error: fmi2Status = 3;
pub const fmi2Fatal: fmi2Status = 4;
pub const fmi2Pending: fmi2Status = 5;

pub const fmi2ModelExchange: fmi2Type = 0;
pub const fmi2CoSimulation: fmi2Type = 1;

pub const fmi2DoStepStatus: fmi2StatusKind = 0;
pub const fmi2PendingStatus: fmi2StatusKind = 1;
pub const fmi2LastSuccessfulTime: fmi2StatusKind = 2;
pub const fmi2Terminated: fmi2StatusKind = 3;

pub fn status_name(s: fmi2Status) -> &'static str {
    match s {
        fmi2OK => "fmi2OK",
        fmi2Warning => "fmi2Warning",
        fmi2Discard => "fmi2Discard",
        fmi2Error => "fmi2Error",
        fmi2Fatal => "fmi2Fatal",
        fmi2Pending => "fmi2Pending",
        _ => "(invalid status)",
    }
}

/// The types and constants written here are the headers': each line fails
/// to compile (or to evaluate) if one differs.
#[cfg(test)]
mod same_as_headers {
    use super::written as w;
    use fmi_sys::fmi2 as h;
    use std::mem::{align_of, offset_of, size_of};

    macro_rules! same_type {
        ($($t:ident),*) => { $(const _: fn(w::$t) -> h::$t = |x| x;)* };
    }
    same_type!(
        fmi2Component, fmi2ComponentEnvironment, fmi2FMUstate, fmi2ValueReference, fmi2Real, fmi2Integer, fmi2Boolean, fmi2Char,
        fmi2String, fmi2Byte, fmi2Status, fmi2Type, fmi2StatusKind, fmi2CallbackLogger, fmi2CallbackAllocateMemory,
        fmi2CallbackFreeMemory, fmi2StepFinished
    );

    /// All five fields, by name and type (a missing or renamed one does not compile).
    const _: fn(w::fmi2CallbackFunctions) -> h::fmi2CallbackFunctions = |c| h::fmi2CallbackFunctions {
        logger: c.logger,
        allocateMemory: c.allocateMemory,
        freeMemory: c.freeMemory,
        stepFinished: c.stepFinished,
        componentEnvironment: c.componentEnvironment,
    };
    const _: () = {
        assert!(size_of::<w::fmi2CallbackFunctions>() == size_of::<h::fmi2CallbackFunctions>());
        assert!(align_of::<w::fmi2CallbackFunctions>() == align_of::<h::fmi2CallbackFunctions>());
        assert!(offset_of!(w::fmi2CallbackFunctions, logger) == offset_of!(h::fmi2CallbackFunctions, logger));
        assert!(offset_of!(w::fmi2CallbackFunctions, allocateMemory) == offset_of!(h::fmi2CallbackFunctions, allocateMemory));
        assert!(offset_of!(w::fmi2CallbackFunctions, freeMemory) == offset_of!(h::fmi2CallbackFunctions, freeMemory));
        assert!(offset_of!(w::fmi2CallbackFunctions, stepFinished) == offset_of!(h::fmi2CallbackFunctions, stepFinished));
        assert!(offset_of!(w::fmi2CallbackFunctions, componentEnvironment) == offset_of!(h::fmi2CallbackFunctions, componentEnvironment));
    };
    const _: () = {
        assert!(super::fmi2True as u32 == h::fmi2True && super::fmi2False as u32 == h::fmi2False);
        assert!(super::fmi2OK == h::fmi2Status_fmi2OK && super::fmi2Warning == h::fmi2Status_fmi2Warning);
        assert!(super::fmi2Discard == h::fmi2Status_fmi2Discard && super::fmi2Error == h::fmi2Status_fmi2Error);
        assert!(super::fmi2Fatal == h::fmi2Status_fmi2Fatal && super::fmi2Pending == h::fmi2Status_fmi2Pending);
        assert!(super::fmi2ModelExchange == h::fmi2Type_fmi2ModelExchange && super::fmi2CoSimulation == h::fmi2Type_fmi2CoSimulation);
        assert!(super::fmi2DoStepStatus == h::fmi2StatusKind_fmi2DoStepStatus);
        assert!(super::fmi2PendingStatus == h::fmi2StatusKind_fmi2PendingStatus);
        assert!(super::fmi2LastSuccessfulTime == h::fmi2StatusKind_fmi2LastSuccessfulTime);
        assert!(super::fmi2Terminated == h::fmi2StatusKind_fmi2Terminated);
    };
}

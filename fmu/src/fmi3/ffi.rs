//! FMI 3.0 C types (fmi3PlatformTypes.h, fmi3FunctionTypes.h), written out
//! as the FMI 2.0 ones are (crate::ffi): the unit-test build takes them
//! from the official headers (`fmi-sys`) instead and checks at compile
//! time that both agree, so each exported fmi3* function is checked
//! against its header typedef (fmi3/mod.rs, `export3!`). The items carry
//! the headers' names and meanings (FMI 3.0.1, section 2.2), so they have
//! no docs of their own.
#![allow(non_camel_case_types, non_upper_case_globals, non_snake_case, missing_docs, dead_code)]

#[cfg_attr(test, allow(dead_code))]
mod written {
    use std::os::raw::{c_char, c_uint, c_void};

    pub type fmi3Instance = *mut c_void;
    pub type fmi3InstanceEnvironment = *mut c_void;
    pub type fmi3FMUState = *mut c_void;
    pub type fmi3ValueReference = u32;
    pub type fmi3Float32 = f32;
    pub type fmi3Float64 = f64;
    pub type fmi3Int8 = i8;
    pub type fmi3UInt8 = u8;
    pub type fmi3Int16 = i16;
    pub type fmi3UInt16 = u16;
    pub type fmi3Int32 = i32;
    pub type fmi3UInt32 = u32;
    pub type fmi3Int64 = i64;
    pub type fmi3UInt64 = u64;
    pub type fmi3Boolean = bool;
    pub type fmi3Char = c_char;
    pub type fmi3String = *const fmi3Char;
    pub type fmi3Byte = u8;
    pub type fmi3Binary = *const fmi3Byte;
    pub type fmi3Clock = bool;
    pub type fmi3Status = c_uint;
    pub type fmi3DependencyKind = c_uint;
    pub type fmi3IntervalQualifier = c_uint;

    pub type fmi3LogMessageCallback =
        Option<unsafe extern "C" fn(instanceEnvironment: fmi3InstanceEnvironment, status: fmi3Status, category: fmi3String, message: fmi3String)>;
    pub type fmi3IntermediateUpdateCallback = Option<
        unsafe extern "C" fn(
            instanceEnvironment: fmi3InstanceEnvironment,
            intermediateUpdateTime: fmi3Float64,
            intermediateVariableSetRequested: fmi3Boolean,
            intermediateVariableGetAllowed: fmi3Boolean,
            intermediateStepFinished: fmi3Boolean,
            canReturnEarly: fmi3Boolean,
            earlyReturnRequested: *mut fmi3Boolean,
            earlyReturnTime: *mut fmi3Float64,
        ),
    >;
    pub type fmi3ClockUpdateCallback = Option<unsafe extern "C" fn(instanceEnvironment: fmi3InstanceEnvironment)>;
    pub type fmi3LockPreemptionCallback = Option<unsafe extern "C" fn()>;
    pub type fmi3UnlockPreemptionCallback = Option<unsafe extern "C" fn()>;
}

#[cfg(not(test))]
pub use written::*;
#[cfg(test)]
pub use fmi_sys::fmi3::{
    fmi3Binary, fmi3Boolean, fmi3Byte, fmi3Char, fmi3Clock, fmi3ClockUpdateCallback, fmi3DependencyKind, fmi3FMUState, fmi3Float32,
    fmi3Float64, fmi3Instance, fmi3InstanceEnvironment, fmi3Int16, fmi3Int32, fmi3Int64, fmi3Int8, fmi3IntermediateUpdateCallback,
    fmi3IntervalQualifier, fmi3LockPreemptionCallback, fmi3LogMessageCallback, fmi3Status, fmi3String, fmi3UInt16, fmi3UInt32,
    fmi3UInt64, fmi3UInt8, fmi3UnlockPreemptionCallback, fmi3ValueReference,
};

pub const fmi3OK: fmi3Status = 0;
pub const fmi3Warning: fmi3Status = 1;
pub const fmi3Discard: fmi3Status = 2;
pub const fmi3Error: fmi3Status = 3;
pub const fmi3Fatal: fmi3Status = 4;

/// The types and constants written here are the headers': each line fails
/// to compile (or to evaluate) if one differs.
#[cfg(test)]
mod same_as_headers {
    use super::written as w;
    use fmi_sys::fmi3 as h;

    macro_rules! same_type {
        ($($t:ident),*) => { $(const _: fn(w::$t) -> h::$t = |x| x;)* };
    }
    same_type!(
        fmi3Instance, fmi3InstanceEnvironment, fmi3FMUState, fmi3ValueReference, fmi3Float32, fmi3Float64, fmi3Int8, fmi3UInt8, fmi3Int16,
        fmi3UInt16, fmi3Int32, fmi3UInt32, fmi3Int64, fmi3UInt64, fmi3Boolean, fmi3Char, fmi3String, fmi3Byte, fmi3Binary, fmi3Clock,
        fmi3Status, fmi3DependencyKind, fmi3IntervalQualifier, fmi3LogMessageCallback, fmi3IntermediateUpdateCallback,
        fmi3ClockUpdateCallback, fmi3LockPreemptionCallback, fmi3UnlockPreemptionCallback
    );
    const _: () = {
        assert!(super::fmi3OK == h::fmi3Status_fmi3OK && super::fmi3Warning == h::fmi3Status_fmi3Warning);
        assert!(super::fmi3Discard == h::fmi3Status_fmi3Discard && super::fmi3Error == h::fmi3Status_fmi3Error);
        assert!(super::fmi3Fatal == h::fmi3Status_fmi3Fatal);
    };
}

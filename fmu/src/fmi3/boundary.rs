//! The FMI 3.0 Co-Simulation table: which fmi3* function may be called in
//! which state (FMI 3.0.1, section 4.2.4; Reference-FMUs' `MASK_fmi3*`),
//! checked in one place before any function body runs by crate::boundary's
//! [`check`](crate::boundary::check), as for FMI 2.0. The instance's
//! [`Mode`] is shared with FMI 2.0; this file only names the FMI 3.0
//! states, says which of them each mode is, and holds the table. Configuration,
//! reconfiguration, event and intermediate-update mode are never entered
//! (the sizes are fixed by the model, hasEventMode and
//! providesIntermediateUpdate are false); their columns are kept so the
//! table reads like the standard's.

use crate::boundary::{standard, table, Mode, Rule, Standard, States};
#[cfg(test)]
use crate::boundary::{check, Failure};

standard! {
    /// FMI 3.0 (the type of its table).
    Fmi3 {
        INSTANTIATED = "Instantiated", CONFIGURATION_MODE = "Configuration Mode", INITIALIZATION_MODE = "Initialization Mode",
        EVENT_MODE = "Event Mode", STEP_MODE = "Step Mode", INTERMEDIATE_UPDATE_MODE = "Intermediate Update Mode",
        RECONFIGURATION_MODE = "Reconfiguration Mode", TERMINATED = "Terminated",
        /// After fmi3Error from a step: only state restore, reset, terminate (a no-op) and free.
        ERROR = "error",
        FATAL = "fatal",
    }
    step complete = STEP_MODE
}

/// Every state but fatal.
const ANY: States<Fmi3> = FATAL.others();
/// Where variables can be read: every state but fatal (FMI 3.0 also allows
/// Instantiated, FMI 2.0 does not).
const GET: States<Fmi3> = ANY;
/// Where inputs (and, before initialisation ends, parameters) can be set.
const SET: States<Fmi3> = INSTANTIATED.or(CONFIGURATION_MODE).or(INITIALIZATION_MODE).or(STEP_MODE);

table! {
    fmi3SetDebugLogging: ANY;
    fmi3EnterInitializationMode: INSTANTIATED;
    fmi3ExitInitializationMode: INITIALIZATION_MODE;
    // Initialization mode only after a failed exit, and error, as no-ops
    // (Instance::terminate checks which), as for FMI 2.0.
    fmi3Terminate: INITIALIZATION_MODE.or(EVENT_MODE).or(STEP_MODE).or(ERROR);
    fmi3Reset: ANY;
    fmi3GetFloat64: GET;
    fmi3GetInt32: GET;
    fmi3GetUInt64: GET;
    fmi3GetBoolean: GET;
    fmi3SetFloat64: SET;
    fmi3SetInt32: SET;
    fmi3SetUInt64: SET;
    fmi3SetBoolean: SET;
    fmi3GetFMUState: INSTANTIATED.or(INITIALIZATION_MODE).or(EVENT_MODE).or(STEP_MODE).or(TERMINATED);
    fmi3SetFMUState: ANY;
    fmi3FreeFMUState: ANY;
    fmi3SerializedFMUStateSize: ANY;
    fmi3SerializeFMUState: ANY;
    fmi3DeserializeFMUState: ANY;
    fmi3DoStep: STEP_MODE;
}

/// The rule of a function this FMU does not support (other variable types,
/// interfaces, capabilities it declares false): callable in any state but
/// fatal, where it answers fmi3Error with the reason.
pub const fn unsupported(name: &'static str) -> Rule<Fmi3> {
    Rule { name, allowed: ANY }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fatal_allows_nothing_and_every_function_is_allowed_somewhere_the_fmu_can_be() {
        for r in rules::ALL {
            assert!(check(*r, Mode::Fatal).is_err(), "{}", r.name);
            assert!(!r.allowed.entered_names().is_empty(), "{}", r.name);
        }
        let Err(Failure::Refused(m)) = check(rules::fmi3DoStep, Mode::Instantiated) else { panic!("doStep allowed in Instantiated") };
        assert_eq!(m, "fmi3DoStep is not allowed in state `Instantiated` (allowed in: Step Mode)");
        // FMI 3.0 reads variables in Instantiated; FMI 2.0 does not.
        assert!(check(rules::fmi3GetFloat64, Mode::Instantiated).is_ok());
        assert!(check(rules::fmi3SetFloat64, Mode::Terminated).is_err());
    }
}

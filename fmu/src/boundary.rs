//! The rules of the FMI boundary in one place: the Co-Simulation states,
//! the table of the states each `fmi2*` function may be called in, the
//! check that enforces it, and the one way a call can fail.
//!
//! The table has a column for each state of the FMI 2.0 Co-Simulation
//! state machine (FMI 2.0.4, section 4.2.4), as Reference-FMUs'
//! `MASK_fmi2*` have. Three of them are never entered by this FMU:
//! fmi2DoStep runs synchronously, so nothing is ever in progress or
//! canceled, and a failed step moves to `error` (the instance must be
//! reset or restored, not continued), so `step failed` is not used either.
//! Their columns are kept so the table reads like the standard's.

use crate::ffi::{fmi2Error, fmi2Status};

/// The states this FMU enters. The numbers are those of the serialized
/// FMU state (fmu/src/state.rs); 3 was `step failed` and is never written.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    Instantiated = 0,
    InitializationMode = 1,
    StepComplete = 2,
    Terminated = 4,
    Error = 5,
    Fatal = 6,
}

impl Mode {
    pub fn name(self) -> &'static str {
        self.state().name()
    }

    /// The column of this mode in the table.
    pub fn state(self) -> States {
        match self {
            Mode::Instantiated => INSTANTIATED,
            Mode::InitializationMode => INITIALIZATION_MODE,
            Mode::StepComplete => STEP_COMPLETE,
            Mode::Terminated => TERMINATED,
            Mode::Error => ERROR,
            Mode::Fatal => FATAL,
        }
    }

    /// A mode read back from a serialized FMU state (never `Error` or `Fatal`).
    pub fn from_u8(b: u8) -> Option<Mode> {
        Some(match b {
            0 => Mode::Instantiated,
            1 => Mode::InitializationMode,
            2 => Mode::StepComplete,
            4 => Mode::Terminated,
            _ => return None,
        })
    }
}

/// A set of FMI 2.0 Co-Simulation states (one bit each).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct States(u16);

pub const INSTANTIATED: States = States(1 << 0);
pub const INITIALIZATION_MODE: States = States(1 << 1);
pub const STEP_COMPLETE: States = States(1 << 2);
pub const STEP_IN_PROGRESS: States = States(1 << 3);
pub const STEP_FAILED: States = States(1 << 4);
pub const STEP_CANCELED: States = States(1 << 5);
pub const TERMINATED: States = States(1 << 6);
pub const ERROR: States = States(1 << 7);
pub const FATAL: States = States(1 << 8);

const NAMES: [&str; 9] =
    ["instantiated", "initialization mode", "step complete", "step in progress", "step failed", "step canceled", "terminated", "error", "fatal"];

impl States {
    pub const fn or(self, other: States) -> States {
        States(self.0 | other.0)
    }
    pub const fn contains(self, other: States) -> bool {
        self.0 & other.0 == other.0
    }
    /// Name of a single state.
    fn name(self) -> &'static str {
        NAMES[self.0.trailing_zeros() as usize]
    }
    /// The states of the set that this FMU enters, by name.
    fn entered_names(self) -> Vec<&'static str> {
        let entered = INSTANTIATED.or(INITIALIZATION_MODE).or(STEP_COMPLETE).or(TERMINATED).or(ERROR);
        (0..NAMES.len()).filter(|&i| self.0 & entered.0 & (1 << i) != 0).map(|i| NAMES[i]).collect()
    }
}

/// Every state but `fatal`: after a fatal error only fmi2FreeInstance is allowed.
const ANY: States = INSTANTIATED
    .or(INITIALIZATION_MODE)
    .or(STEP_COMPLETE)
    .or(STEP_IN_PROGRESS)
    .or(STEP_FAILED)
    .or(STEP_CANCELED)
    .or(TERMINATED)
    .or(ERROR);
/// Where outputs (and all variables) can be read.
const GET: States = INITIALIZATION_MODE.or(STEP_COMPLETE).or(STEP_FAILED).or(STEP_CANCELED).or(TERMINATED).or(ERROR);
/// Where inputs (and, before exit of initialization, parameters) can be set.
const SET: States = INSTANTIATED.or(INITIALIZATION_MODE).or(STEP_COMPLETE);
/// Where the fmi2Get*Status functions may be called.
const STATUS: States = STEP_COMPLETE.or(STEP_IN_PROGRESS).or(STEP_FAILED).or(STEP_CANCELED).or(TERMINATED).or(ERROR);

/// One exported function that takes an instance: its name and where it may be called.
#[derive(Clone, Copy, Debug)]
pub struct Rule {
    pub name: &'static str,
    pub allowed: States,
}

macro_rules! table {
    ($($f:ident: $allowed:expr;)*) => {
        /// The table: one [`Rule`] per exported function that takes an
        /// instance (fmi2Instantiate, fmi2FreeInstance, fmi2GetVersion
        /// and fmi2GetTypesPlatform have no state to check).
        pub mod rules {
            use super::*;
            $(pub const $f: Rule = Rule { name: stringify!($f), allowed: $allowed };)*
            /// Every rule (the tests check the table as a whole).
            #[cfg(test)]
            pub const ALL: &[Rule] = &[$($f),*];
        }
    };
}

table! {
    fmi2SetDebugLogging: ANY;
    fmi2SetupExperiment: INSTANTIATED;
    fmi2EnterInitializationMode: INSTANTIATED;
    fmi2ExitInitializationMode: INITIALIZATION_MODE;
    // In initialization mode only after a failed exit, and in error, as a
    // no-op (Instance::terminate checks which): importers call it while
    // cleaning up.
    fmi2Terminate: INITIALIZATION_MODE.or(STEP_COMPLETE).or(STEP_FAILED).or(ERROR);
    fmi2Reset: ANY;
    fmi2GetReal: GET;
    fmi2GetInteger: GET;
    fmi2GetBoolean: GET;
    fmi2GetString: GET;
    fmi2SetReal: SET;
    fmi2SetInteger: SET;
    fmi2SetBoolean: SET;
    fmi2SetString: SET;
    fmi2GetFMUstate: INSTANTIATED.or(INITIALIZATION_MODE).or(STEP_COMPLETE).or(STEP_FAILED).or(STEP_CANCELED).or(TERMINATED);
    fmi2SetFMUstate: ANY;
    fmi2FreeFMUstate: ANY;
    fmi2SerializedFMUstateSize: ANY;
    fmi2SerializeFMUstate: ANY;
    fmi2DeSerializeFMUstate: ANY;
    fmi2DoStep: STEP_COMPLETE;
    fmi2GetRealStatus: STATUS;
    fmi2GetBooleanStatus: STATUS;
    // Not supported (capability flags false, or nothing to report since
    // doStep is synchronous): refused in every state with the reason.
    fmi2GetDirectionalDerivative: ANY;
    fmi2SetRealInputDerivatives: ANY;
    fmi2GetRealOutputDerivatives: ANY;
    fmi2CancelStep: ANY;
    fmi2GetStatus: ANY;
    fmi2GetIntegerStatus: ANY;
    fmi2GetStringStatus: ANY;
}

/// How a call did not succeed.
#[derive(Debug, Clone, PartialEq)]
pub enum Failure {
    /// Bad arguments or a call in the wrong state: fmi2Error, nothing changed.
    Refused(String),
    /// The computation failed: fmi2Error, the instance moves to `error`.
    Failed(String),
}

impl Failure {
    pub fn status(&self) -> fmi2Status {
        fmi2Error
    }
    pub fn message(&self) -> &str {
        match self {
            Failure::Refused(m) | Failure::Failed(m) => m,
        }
    }
}

pub type R<T = ()> = Result<T, Failure>;

/// The refusal of `rule`'s function in `mode`.
pub fn not_allowed(rule: Rule, mode: Mode) -> Failure {
    Failure::Refused(format!(
        "{} is not allowed in state `{}` (allowed in: {})",
        rule.name,
        mode.name(),
        rule.allowed.entered_names().join(", ")
    ))
}

/// The one place the table is enforced.
pub fn check(rule: Rule, mode: Mode) -> R {
    if rule.allowed.contains(mode.state()) {
        Ok(())
    } else {
        Err(not_allowed(rule, mode))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fatal_allows_nothing_and_every_function_is_allowed_somewhere_the_fmu_can_be() {
        for r in rules::ALL {
            assert!(check(*r, Mode::Fatal).is_err(), "{}", r.name);
        }
        for r in rules::ALL {
            assert!(!r.allowed.entered_names().is_empty(), "{}", r.name);
        }
        assert_eq!(rules::ALL.len(), 30);
    }

    #[test]
    fn the_refusal_names_the_function_the_state_and_where_it_is_allowed() {
        let Err(Failure::Refused(m)) = check(rules::fmi2DoStep, Mode::Terminated) else { panic!("fmi2DoStep allowed in terminated") };
        assert_eq!(m, "fmi2DoStep is not allowed in state `terminated` (allowed in: step complete)");
        assert!(check(rules::fmi2DoStep, Mode::StepComplete).is_ok());
    }
}

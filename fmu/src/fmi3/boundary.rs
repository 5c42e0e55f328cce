//! The FMI 3.0 Co-Simulation table: which fmi3* function may be called in
//! which state (FMI 3.0.1, section 4.2.4; Reference-FMUs' `MASK_fmi3*`),
//! checked in one place before any function body runs, as crate::boundary
//! does for FMI 2.0. The instance's [`Mode`] is shared with FMI 2.0; this
//! file only says which FMI 3.0 state each mode is. Configuration,
//! reconfiguration, event and intermediate-update mode are never entered
//! (the sizes are fixed by the model, hasEventMode and
//! providesIntermediateUpdate are false); their columns are kept so the
//! table reads like the standard's.

use crate::boundary::{Failure, Mode, R};

/// A set of FMI 3.0 Co-Simulation states (one bit each).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct States(u16);

pub const INSTANTIATED: States = States(1 << 0);
pub const CONFIGURATION_MODE: States = States(1 << 1);
pub const INITIALIZATION_MODE: States = States(1 << 2);
pub const EVENT_MODE: States = States(1 << 3);
pub const STEP_MODE: States = States(1 << 4);
pub const INTERMEDIATE_UPDATE_MODE: States = States(1 << 5);
pub const RECONFIGURATION_MODE: States = States(1 << 6);
pub const TERMINATED: States = States(1 << 7);
/// After fmi3Error from a step: only state restore, reset, terminate (a no-op) and free.
pub const ERROR: States = States(1 << 8);
pub const FATAL: States = States(1 << 9);

const NAMES: [&str; 10] = [
    "Instantiated",
    "Configuration Mode",
    "Initialization Mode",
    "Event Mode",
    "Step Mode",
    "Intermediate Update Mode",
    "Reconfiguration Mode",
    "Terminated",
    "error",
    "fatal",
];

impl States {
    pub const fn or(self, o: States) -> States {
        States(self.0 | o.0)
    }
    pub const fn contains(self, o: States) -> bool {
        self.0 & o.0 == o.0
    }
    fn name(self) -> &'static str {
        NAMES[self.0.trailing_zeros() as usize]
    }
    /// The states of the set this FMU enters, by name.
    fn entered_names(self) -> Vec<&'static str> {
        let entered = INSTANTIATED.or(INITIALIZATION_MODE).or(STEP_MODE).or(TERMINATED).or(ERROR);
        (0..NAMES.len()).filter(|&i| self.0 & entered.0 & (1 << i) != 0).map(|i| NAMES[i]).collect()
    }
}

/// The FMI 3.0 state of an instance mode.
pub fn state(mode: Mode) -> States {
    match mode {
        Mode::Instantiated => INSTANTIATED,
        Mode::InitializationMode => INITIALIZATION_MODE,
        Mode::StepComplete => STEP_MODE,
        Mode::Terminated => TERMINATED,
        Mode::Error => ERROR,
        Mode::Fatal => FATAL,
    }
}

/// Every state but fatal.
const ANY: States = INSTANTIATED
    .or(CONFIGURATION_MODE)
    .or(INITIALIZATION_MODE)
    .or(EVENT_MODE)
    .or(STEP_MODE)
    .or(INTERMEDIATE_UPDATE_MODE)
    .or(RECONFIGURATION_MODE)
    .or(TERMINATED)
    .or(ERROR);
/// Where variables can be read (FMI 3.0 also allows Instantiated).
const GET: States = INSTANTIATED
    .or(CONFIGURATION_MODE)
    .or(INITIALIZATION_MODE)
    .or(EVENT_MODE)
    .or(STEP_MODE)
    .or(INTERMEDIATE_UPDATE_MODE)
    .or(RECONFIGURATION_MODE)
    .or(TERMINATED)
    .or(ERROR);
/// Where inputs (and, before initialisation ends, parameters) can be set.
const SET: States = INSTANTIATED.or(CONFIGURATION_MODE).or(INITIALIZATION_MODE).or(STEP_MODE);

/// One exported function that takes an instance: name and where it may be called.
#[derive(Clone, Copy, Debug)]
pub struct Rule {
    pub name: &'static str,
    pub allowed: States,
}

macro_rules! table {
    ($($f:ident: $allowed:expr;)*) => {
        /// The table: one [`Rule`] per exported fmi3* function that takes an instance.
        pub mod rules {
            use super::*;
            $(pub const $f: Rule = Rule { name: stringify!($f), allowed: $allowed };)*
            #[cfg(test)]
            pub const ALL: &[Rule] = &[$($f),*];
        }
    };
}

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
pub const fn unsupported(name: &'static str) -> Rule {
    Rule { name, allowed: ANY }
}

/// The refusal of `rule`'s function in `mode`.
pub fn not_allowed(rule: Rule, mode: Mode) -> Failure {
    Failure::Refused(format!(
        "{} is not allowed in state `{}` (allowed in: {})",
        rule.name,
        state(mode).name(),
        rule.allowed.entered_names().join(", ")
    ))
}

/// The one place the table is enforced.
pub fn check(rule: Rule, mode: Mode) -> R {
    if rule.allowed.contains(state(mode)) {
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
            assert!(!r.allowed.entered_names().is_empty(), "{}", r.name);
        }
        let Err(Failure::Refused(m)) = check(rules::fmi3DoStep, Mode::Instantiated) else { panic!("doStep allowed in Instantiated") };
        assert_eq!(m, "fmi3DoStep is not allowed in state `Instantiated` (allowed in: Step Mode)");
        // FMI 3.0 reads variables in Instantiated; FMI 2.0 does not.
        assert!(check(rules::fmi3GetFloat64, Mode::Instantiated).is_ok());
        assert!(check(rules::fmi3SetFloat64, Mode::Terminated).is_err());
    }
}

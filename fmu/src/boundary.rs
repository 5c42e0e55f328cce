//! The rules of the FMI boundary in one place: the Co-Simulation states,
//! the table of the states each `fmi2*` function may be called in, the
//! check that enforces it, and the one way a call can fail. The table's
//! machinery ([`States`], [`Rule`], `table!`, [`check`]) serves the FMI 3.0
//! table (fmi3/boundary.rs) too, through [`Standard`].
//!
//! The table has a column for each state of the FMI 2.0 Co-Simulation
//! state machine (FMI 2.0.4, section 4.2.4), as Reference-FMUs'
//! `MASK_fmi2*` have. Three of them are never entered by this FMU:
//! fmi2DoStep runs synchronously, so nothing is ever in progress or
//! canceled, and a failed step moves to `error` (the instance must be
//! reset or restored, not continued), so `step failed` is not used either.
//! Their columns are kept so the table reads like the standard's.

use crate::ffi::{fmi2Error, fmi2Status};
use std::marker::PhantomData;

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

// ------------------------------------------- the table of either version

/// One FMI version's Co-Simulation state machine as the table sees it:
/// the names of its states (one bit each, in order) and which of them
/// each instance [`Mode`] is. Declared by `standard!`.
pub trait Standard: Copy + 'static {
    /// Names of the states, bit i = `NAMES[i]`.
    const NAMES: &'static [&'static str];
    /// The state of an instance mode.
    fn state(mode: Mode) -> States<Self>;
    /// The states this FMU enters: those of its modes (refusals list only these).
    fn entered() -> States<Self> {
        let modes = [Mode::Instantiated, Mode::InitializationMode, Mode::StepComplete, Mode::Terminated, Mode::Error, Mode::Fatal];
        modes.into_iter().fold(States(0, PhantomData), |set, m| set.or(Self::state(m)))
    }
}

/// Declares one FMI version's states: its type, a constant per state (bit
/// i for the i-th) with the standard's name, and the state of each
/// [`Mode`] (`step complete` names the version's state after a step).
macro_rules! standard {
    ($(#[$doc:meta])* $v:ident { $($(#[$cdoc:meta])* $c:ident = $name:literal,)* } step complete = $step:ident) => {
        $(#[$doc])*
        #[derive(Clone, Copy, Debug, PartialEq, Eq)]
        pub enum $v {}
        pub(crate) type Version = $v;
        /// The states in order: their bit numbers.
        #[allow(non_camel_case_types, clippy::upper_case_acronyms, dead_code)]
        #[repr(u32)]
        enum Bit {
            $($c,)*
        }
        // Every state of the standard, also those no rule names.
        $($(#[$cdoc])* #[allow(dead_code)] pub const $c: States<$v> = States::bit(Bit::$c as u32);)*
        impl Standard for $v {
            const NAMES: &'static [&'static str] = &[$($name),*];
            fn state(mode: Mode) -> States<$v> {
                match mode {
                    Mode::Instantiated => INSTANTIATED,
                    Mode::InitializationMode => INITIALIZATION_MODE,
                    Mode::StepComplete => $step,
                    Mode::Terminated => TERMINATED,
                    Mode::Error => ERROR,
                    Mode::Fatal => FATAL,
                }
            }
        }
    };
}
pub(crate) use standard;

/// A set of states of the version `S` (one bit each).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct States<S>(u16, PhantomData<S>);

impl<S: Standard> States<S> {
    /// The state of bit `i` alone.
    pub const fn bit(i: u32) -> States<S> {
        States(1 << i, PhantomData)
    }
    pub const fn or(self, other: States<S>) -> States<S> {
        States(self.0 | other.0, PhantomData)
    }
    /// Every state of the version not in this set.
    pub const fn others(self) -> States<S> {
        States(((1u32 << S::NAMES.len()) - 1) as u16 & !self.0, PhantomData)
    }
    pub const fn contains(self, other: States<S>) -> bool {
        self.0 & other.0 == other.0
    }
    /// Name of a single state.
    pub(crate) fn name(self) -> &'static str {
        S::NAMES[self.0.trailing_zeros() as usize]
    }
    /// The states of the set that this FMU enters, by name.
    pub(crate) fn entered_names(self) -> Vec<&'static str> {
        let entered = S::entered().0;
        (0..S::NAMES.len()).filter(|&i| self.0 & entered & (1 << i) != 0).map(|i| S::NAMES[i]).collect()
    }
}

/// One exported function that takes an instance: its name and where it may be called.
#[derive(Clone, Copy, Debug)]
pub struct Rule<S> {
    pub name: &'static str,
    pub allowed: States<S>,
}

/// The table of one version: `table! { fname: STATES; ... }` makes a
/// module `rules` with one [`Rule`] constant per function (and `ALL` for
/// the tests), in the module that invokes it.
macro_rules! table {
    ($($f:ident: $allowed:expr;)*) => {
        /// The table: one [`Rule`] per exported function that takes an
        /// instance (instantiation, free and the version queries have no
        /// state to check).
        pub mod rules {
            use super::*;
            $(pub const $f: Rule<Version> = Rule { name: stringify!($f), allowed: $allowed };)*
            /// Every rule (the tests check the table as a whole).
            #[cfg(test)]
            pub const ALL: &[Rule<Version>] = &[$($f),*];
        }
    };
}
pub(crate) use table;

/// The refusal of `rule`'s function in `mode`.
pub fn not_allowed<S: Standard>(rule: Rule<S>, mode: Mode) -> Failure {
    Failure::Refused(format!(
        "{} is not allowed in state `{}` (allowed in: {})",
        rule.name,
        S::state(mode).name(),
        rule.allowed.entered_names().join(", ")
    ))
}

/// The one place the table is enforced.
pub fn check<S: Standard>(rule: Rule<S>, mode: Mode) -> R {
    if rule.allowed.contains(S::state(mode)) {
        Ok(())
    } else {
        Err(not_allowed(rule, mode))
    }
}

// ------------------------------------------------------------- FMI 2.0

standard! {
    /// FMI 2.0 (the type of its table).
    Fmi2 {
        INSTANTIATED = "instantiated", INITIALIZATION_MODE = "initialization mode", STEP_COMPLETE = "step complete",
        STEP_IN_PROGRESS = "step in progress", STEP_FAILED = "step failed", STEP_CANCELED = "step canceled",
        TERMINATED = "terminated", ERROR = "error", FATAL = "fatal",
    }
    step complete = STEP_COMPLETE
}

/// Every state but `fatal`: after a fatal error only fmi2FreeInstance is allowed.
const ANY: States<Fmi2> = FATAL.others();
/// Where outputs (and all variables) can be read.
const GET: States<Fmi2> = INITIALIZATION_MODE.or(STEP_COMPLETE).or(STEP_FAILED).or(STEP_CANCELED).or(TERMINATED).or(ERROR);
/// Where inputs (and, before exit of initialization, parameters) can be set.
const SET: States<Fmi2> = INSTANTIATED.or(INITIALIZATION_MODE).or(STEP_COMPLETE);
/// Where the fmi2Get*Status functions may be called.
const STATUS: States<Fmi2> = STEP_COMPLETE.or(STEP_IN_PROGRESS).or(STEP_FAILED).or(STEP_CANCELED).or(TERMINATED).or(ERROR);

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

//! The time-stepping schemes' error type and their input check.

use std::fmt;

/// Why a step was refused or failed. The stepper's state is unchanged.
#[derive(Clone, Debug, PartialEq)]
pub enum StepError {
    /// Wrong length or non-finite numbers in an argument.
    BadInput(String),
    /// The percussion problem could not be solved.
    Contact(String),
}

impl fmt::Display for StepError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            StepError::BadInput(s) => write!(f, "bad input: {}", s),
            StepError::Contact(s) => write!(f, "contact problem: {}", s),
        }
    }
}

impl std::error::Error for StepError {}

pub(crate) fn check_slice(what: &str, x: &[f64], len: usize) -> Result<(), StepError> {
    if x.len() != len {
        return Err(StepError::BadInput(format!("{} has {} entries, expected {}", what, x.len(), len)));
    }
    if let Some(i) = x.iter().position(|v| !v.is_finite()) {
        return Err(StepError::BadInput(format!("{}[{}] is not a finite number", what, i + 1)));
    }
    Ok(())
}


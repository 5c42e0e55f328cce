//! The design's error type (shared by every module, so that none of them
//! depends on another just for it).

use std::fmt;

/// Why a design could not be attempted (infeasibility is an
/// `Outcome` of the design, not an error).
#[derive(Clone, Debug, PartialEq)]
pub enum DesignError {
    /// Kind without an LMI, options out of range, output unsuitable, or a
    /// model / step / size outside the limits checked up front.
    Invalid(String),
    /// clarabel refused the problem data.
    Solver(String),
}

impl fmt::Display for DesignError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DesignError::Invalid(s) => write!(f, "gain design: {}", s),
            DesignError::Solver(s) => write!(f, "gain design: SDP solver: {}", s),
        }
    }
}

impl std::error::Error for DesignError {}

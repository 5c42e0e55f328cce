//! The solver's state and the types of its answers; the tolerances shared
//! by the Lemke, enumeration and verification paths.

use std::fmt;

/// Which path produced a solution.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LcpMethod {
    /// q >= 0: z = 0, w = q.
    Trivial,
    /// n = 1, solved in closed form.
    Scalar,
    /// M diagonal: the problem decouples, z_i = max(0, −q_i / M_ii).
    Diagonal,
    /// Lemke's complementary pivoting.
    Lemke,
    /// Lemke failed (ray, pivot limit or inaccuracy) and n is small:
    /// a search over all 2^n complementary bases found the solution.
    Enumeration,
}

impl fmt::Display for LcpMethod {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            LcpMethod::Trivial => "trivial",
            LcpMethod::Scalar => "scalar",
            LcpMethod::Diagonal => "diagonal",
            LcpMethod::Lemke => "lemke",
            LcpMethod::Enumeration => "enumeration",
        })
    }
}

/// How a solution was obtained.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LcpInfo {
    /// Number of pivots (0 on the fast paths).
    pub pivots: usize,
    /// Which path produced it.
    pub method: LcpMethod,
}

/// Why no solution was returned.
#[derive(Clone, Debug, PartialEq)]
pub enum LcpError {
    /// An argument does not have the solver's dimension.
    Dimension {
        /// Which argument: "M", "q", "z" or "w".
        what: &'static str,
        /// The shape the solver needs.
        expected: (usize, usize),
        /// The shape given.
        found: (usize, usize),
    },
    /// An entry of M (row, col) or q (index, 0) is NaN or infinite.
    NonFinite {
        /// "M" or "q".
        what: &'static str,
        /// Position of the entry.
        index: (usize, usize),
    },
    /// No solution was found: secondary ray, pivot limit, a provably
    /// infeasible decoupled problem, or a failed verification.
    NoSolution {
        /// What failed, in words.
        reason: String,
    },
}

impl fmt::Display for LcpError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LcpError::Dimension { what, expected, found } => write!(
                f,
                "LCP dimension mismatch: {} is {}x{}, expected {}x{}",
                what, found.0, found.1, expected.0, expected.1
            ),
            LcpError::NonFinite { what, index } => {
                write!(f, "LCP data not finite: {} entry ({}, {})", what, index.0, index.1)
            }
            LcpError::NoSolution { reason } => write!(f, "no LCP solution found: {}", reason),
        }
    }
}

impl std::error::Error for LcpError {}

/// Pivot entries at or below this (on the normalised tableau, and
/// relative to the column's largest entry) are treated as zero.
pub(super) const PIVOT_TOL: f64 = 1e-12;
/// Ratios within this (relative) are ties, resolved lexicographically.
pub(super) const TIE_TOL: f64 = 1e-11;
/// Verification tolerance, relative to the problem scale.
pub(super) const VERIFY_TOL: f64 = 1e-9;
/// Largest n for which a failed Lemke run falls back to enumerating
/// the 2^n complementary bases (4096 small solves at most).
pub const ENUMERATION_MAX_DIM: usize = 12;

/// Reusable LCP solver for one dimension n.
///
/// Lemke's tableau is `n × (2n + 2)`: columns w (n), z (n), the artificial
/// z0 (covering vector e) and the right-hand side. The w block of the
/// tableau is the basis inverse, which the lexicographic rule and the
/// final refinement step use.
#[derive(Clone, Debug)]
pub struct LcpSolver {
    pub(super) n: usize,
    pub(super) stride: usize,
    pub(super) tab: Vec<f64>,
    pub(super) basis: Vec<usize>,
    pub(super) cand: Vec<usize>,
    pub(super) prow: Vec<f64>,
    /// Nonzero positions of the pivot row (other than the pivot column).
    pub(super) nz: Vec<(usize, f64)>,
    pub(super) xb: Vec<f64>,
    pub(super) resid: Vec<f64>,
    /// Enumeration fallback: principal submatrix (row-major) and rhs.
    pub(super) sub: Vec<f64>,
    pub(super) sub_rhs: Vec<f64>,
    pub(super) max_pivots: usize,
    pub(super) last_pivots: usize,
    pub(super) fast_paths: bool,
    /// A candidate solution of the last failed solve overflowed.
    pub(super) out_of_range_seen: bool,
}

/// How a Lemke run failed (no allocation until it is reported).
#[derive(Clone, Copy, Debug)]
pub(super) enum LemkeFailure {
    Ray,
    PivotLimit,
    Inaccurate(Residual),
}

/// Why a candidate failed verification (in the scaled units of [`verify`](super::verify::verify)).
#[derive(Clone, Copy, Debug)]
pub(super) struct Residual {
    pub(super) min_w: f64,
    pub(super) max_zw: f64,
    pub(super) tol: f64,
    /// z or w is not a finite double.
    pub(super) out_of_range: bool,
}

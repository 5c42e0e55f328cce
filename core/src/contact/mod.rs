//! The implicit percussion problem that ends every step of both
//! time-stepping schemes. For u = u_{k+1}:
//!
//! ```text
//! M (u − u_free) = W_N P_N + W_T P_T
//! normal j (active):  r_j = w_jᵀu + b_j,   0 <= r_j ⟂ P_j >= 0
//! friction i:         γ_i = w_T,iᵀu,       −P_T,i ∈ c_i Sign(γ_i),  c_i = μ_i N_i Δt
//! ```
//!
//! Paoli–Schatzman: r = ζ/Δt of (6.5) with (3.63); Moreau: r = ξ of
//! (3.61); friction (3.62) with a known normal force, implicit in u_{k+1}.
//! These are the optimality conditions of the strictly convex problem
//! `min ½|u − u_free|²_M + Σ c_i |w_T,iᵀu|  s.t. r >= 0`, so u is unique.
//!
//! Solved exactly, not regularised: guess which contacts are closed and
//! which frictions stick (last step's answer), solve that guess's linear
//! equations with precomputed inverses of the Delassus sub-matrices,
//! verify every sign condition, correct the guess (primal–dual active
//! set). If that does not settle, Lemke solves the equivalent LCP in which
//! each friction box becomes P_T = β⁺ − β⁻ with a slack σ:
//! `0 <= β⁺ ⟂ γ + σ >= 0, 0 <= β⁻ ⟂ σ − γ >= 0, 0 <= σ ⟂ c − β⁺ − β⁻ >= 0`
//! (Stewart–Trinkle form). Its matrix is positive semidefinite plus
//! skew-symmetric, so Lemke processes it. Models with more than
//! `TABLE_MAX` constraints plus friction contacts use Lemke directly.

mod active_set;
pub(crate) mod dim;
mod error;
mod lemke;
mod solver;
#[cfg(test)]
mod tests;

pub(crate) use dim::{with_dim, Dim, Dyn};
pub(crate) use error::check_slice;
pub use error::StepError;
pub(crate) use solver::{ContactSolver, FREE, OPEN, SLIDE_NEG, SLIDE_POS, STICK};

//! impactobs-core: the mathematics of state estimation for mechanical
//! systems with impacts, after the seed monograph (equation numbers are
//! the seed's). Models, time-stepping, LCP, observers, certificates and
//! performance measures; the CLI, FMU and LCM crates are adapters over it.
//! The LMI gain synthesis lives in `impactobs-design`.

#![deny(missing_docs)]

pub mod gains;
pub mod linalg;
pub mod model;
pub mod lcs;
pub mod lcp;
pub mod contact;
pub mod excitation;
pub mod paoli_schatzman;
pub mod moreau;
pub mod transforms;
pub mod observer;
pub mod analysis;
pub mod kalman;
pub mod metrics;
pub mod experiment;
pub mod identify;

pub use model::{num, num_exact, Constraint, FrictionContact, Model, ModelError};
pub use lcs::DiscreteLcs;

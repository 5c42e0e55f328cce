//! Identification of a model from recorded runs (the seed's §7.2): the
//! template's free stiffness, damping, force-input entries and friction
//! coefficients by equation-error least squares in weak form on the
//! contact-free, slipping stretches (`linear.rs`, kernels in `weak.rs`),
//! refined by output error on contact-free segments simulated with
//! Paoli–Schatzman (`refine.rs`) when the force is clean enough not to
//! bias it; restitution per impact by output error through each contact
//! and as a constant (`impact.rs`, `restitution.rs`, Fig. 7.5); `lsq.rs`
//! hands the output-error problems to the levenberg-marquardt crate;
//! `data.rs` reads runs, `spec.rs` the template's free groups, `fit.rs`
//! puts the stages together. Method and limits: docs/identify.md.

mod data;
mod fit;
mod impact;
mod linear;
mod lsq;
mod refine;
mod restitution;
mod spec;
mod weak;

pub use data::{position_map, Recording, RUN_FILE_MAX_BYTES};
pub use fit::{identify, Identification, IdentifyOptions};
pub use linear::{Estimate, LinearFit, LinearOptions};
pub use refine::{RefineOptions, Refinement};
pub use restitution::{Impact, RestitutionOptions};
pub use spec::{read_template, FreeGroups, Param, GROUPS};
pub use weak::Kernel;

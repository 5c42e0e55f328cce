//! The mechanical model: linear structure (6.1)/(5.3), affine unilateral
//! constraints, non-opening Coulomb friction contacts (5.3–5.5) and the
//! measurement matrix G of (6.14d). Read from the TOML model file of
//! DESIGN.md and validated once, so that every later stage can trust it.

mod chain;
mod read;
#[cfg(test)]
mod tests;
mod types;
mod validate;
mod write;

pub use chain::MassLine;
pub use read::{read_file_bytes, read_text_file, resolve_links, MAX_LINK_DEPTH};
pub use types::{
    num, num_exact, output_is_position_only, Constraint, FrictionContact, Model, ModelError, DIRECTION_RANGE, MASS_MAX_CONDITION,
    MODEL_FILE_MAX_BYTES, THESIS_OSCILLATOR_TOML, TWO_MASS_TOML,
};

//! The model's types, its accessors, the embedded example models and the
//! limits the validation enforces.

use nalgebra::{DMatrix, DVector};
use std::fmt;

/// One unilateral constraint `g = w·q + offset >= 0` with Newton restitution.
#[derive(Clone, Debug, PartialEq)]
pub struct Constraint {
    /// Constraint direction w (n).
    pub w: DVector<f64>,
    /// Offset: the gap at q = 0.
    pub offset: f64,
    /// Newton restitution coefficient ε in [0, 1].
    pub restitution: f64,
}

/// A non-opening Coulomb friction contact with known normal force
/// (5.5): tangential velocity `gamma_T = w·u`, force bound `mu * normal_force`.
#[derive(Clone, Debug, PartialEq)]
pub struct FrictionContact {
    /// Tangential direction w (n).
    pub w: DVector<f64>,
    /// Friction coefficient μ >= 0.
    pub mu: f64,
    /// Known normal force N >= 0.
    pub normal_force: f64,
}

impl FrictionContact {
    /// Largest friction force magnitude, mu·N.
    pub fn max_force(&self) -> f64 {
        self.mu * self.normal_force
    }
}

/// A validated model. Dimensions: n degrees of freedom, m constraints,
/// s force inputs, p outputs, `friction.len()` friction contacts.
#[derive(Clone, Debug, PartialEq)]
pub struct Model {
    /// Model name (free text).
    pub name: String,
    /// M (n×n), symmetric positive definite.
    pub mass: DMatrix<f64>,
    /// D (n×n).
    pub damping: DMatrix<f64>,
    /// K (n×n).
    pub stiffness: DMatrix<f64>,
    /// n×s: generalized force = force_input · f.
    pub force_input: DMatrix<f64>,
    /// Unilateral constraints (m).
    pub constraints: Vec<Constraint>,
    /// Friction contacts.
    pub friction: Vec<FrictionContact>,
    /// G (p×2n): y = G x with x = (q, u).
    pub output: DMatrix<f64>,
}

/// A model file problem, naming the field and, where known, the line.
#[derive(Clone, Debug, PartialEq)]
pub struct ModelError {
    /// Dotted field name, e.g. `constraint[2].restitution`.
    pub field: String,
    /// Line in the model file, where known.
    pub line: Option<usize>,
    /// What is wrong and what would work.
    pub message: String,
}

impl fmt::Display for ModelError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.line {
            Some(l) => write!(f, "model field `{}` (line {}): {}", self.field, l, self.message),
            None => write!(f, "model field `{}`: {}", self.field, self.message),
        }
    }
}

impl std::error::Error for ModelError {}

/// A [`ModelError`] for `field` (at `line` when known).
pub(crate) fn err(field: impl Into<String>, line: Option<usize>, message: impl Into<String>) -> ModelError {
    ModelError { field: field.into(), line, message: message.into() }
}

/// The seed's chapter-7 impact oscillator (eqs. 7.1–7.2), the default model.
pub const THESIS_OSCILLATOR_TOML: &str = include_str!("../../models/thesis-oscillator.toml");
/// The two-mass example of §6.5 (case I, y = q).
pub const TWO_MASS_TOML: &str = include_str!("../../models/two-mass.toml");


impl Model {
    /// The embedded chapter-7 oscillator.
    pub fn thesis_oscillator() -> Model {
        Model::from_toml_str(THESIS_OSCILLATOR_TOML).expect("embedded model is valid")
    }

    /// The §6.5 two-mass example with output matrix `g` (p×4); pass
    /// `None` for case I (y = q).
    pub fn two_mass(g: Option<DMatrix<f64>>) -> Model {
        let mut m = Model::from_toml_str(TWO_MASS_TOML).expect("embedded model is valid");
        if let Some(g) = g {
            m.output = g;
        }
        m
    }

    /// Degrees of freedom n.
    pub fn dof(&self) -> usize {
        self.mass.nrows()
    }
    /// Number of unilateral constraints m.
    pub fn num_constraints(&self) -> usize {
        self.constraints.len()
    }
    /// Number of force inputs s.
    pub fn num_inputs(&self) -> usize {
        self.force_input.ncols()
    }
    /// Number of outputs p.
    pub fn num_outputs(&self) -> usize {
        self.output.nrows()
    }
    /// Number of friction contacts.
    pub fn num_friction(&self) -> usize {
        self.friction.len()
    }
    /// W (n×m): constraint directions as columns.
    pub fn w_matrix(&self) -> DMatrix<f64> {
        let n = self.dof();
        DMatrix::from_fn(n, self.num_constraints(), |i, j| self.constraints[j].w[i])
    }
    /// W_T (n×nf): friction directions as columns.
    pub fn w_friction(&self) -> DMatrix<f64> {
        let n = self.dof();
        DMatrix::from_fn(n, self.num_friction(), |i, j| self.friction[j].w[i])
    }
    /// Constraint offsets (m).
    pub fn offsets(&self) -> DVector<f64> {
        DVector::from_iterator(self.num_constraints(), self.constraints.iter().map(|c| c.offset))
    }
    /// Restitution coefficients ε_i (m).
    pub fn restitutions(&self) -> DVector<f64> {
        DVector::from_iterator(self.num_constraints(), self.constraints.iter().map(|c| c.restitution))
    }
    /// Gaps g = Wᵀq + offset, written into `out` (length m).
    pub fn gaps_into(&self, q: &[f64], out: &mut [f64]) {
        for (j, c) in self.constraints.iter().enumerate() {
            out[j] = c.offset + c.w.iter().zip(q).map(|(a, b)| a * b).sum::<f64>();
        }
    }
    /// True if the output only reads positions (needed by the extended observer, §6.4).
    pub fn output_is_position_only(&self) -> bool {
        output_is_position_only(&self.output)
    }
}

/// True if G (p × 2n) reads positions only (velocity columns zero): the
/// extended observer's back-propagation needs this (§6.4, "An extended
/// version").
pub fn output_is_position_only(g: &DMatrix<f64>) -> bool {
    let n = g.ncols() / 2;
    g.columns(n, g.ncols() - n).iter().all(|&x| x == 0.0)
}

/// Largest accepted condition number of the mass matrix: beyond it the
/// solves with M in every step lose more than 12 of 16 digits.
pub const MASS_MAX_CONDITION: f64 = 1e12;
/// Accepted range of a constraint or friction direction's Euclidean norm.
pub const DIRECTION_RANGE: (f64, f64) = (1e-100, 1e100);
/// Largest model file read (16 MiB; the largest model that `design` can
/// handle is a few kB, and a 1000-DOF dense model is about 40 MB of TOML
/// per matrix, far beyond what the numerics here are meant for).
pub const MODEL_FILE_MAX_BYTES: u64 = 16 << 20;

/// A number for a message, the one formatter of every crate's messages:
/// rounded to 6 significant digits, plain between 1e-3 and 1e6, otherwise
/// in `{:e}` form (`1e300`, `5e-5`, `49.5238`, `NaN`, `inf`): never the
/// 300-digit decimals of `format!("{}", 1e300)`. Where two nearly equal
/// numbers are compared in a message, [`num_exact`].
pub fn num(x: f64) -> String {
    if !x.is_finite() {
        return format!("{}", x);
    }
    // Round to 6 significant digits first, then print the shortest form.
    let r: f64 = format!("{:.5e}", x).parse().unwrap_or(x);
    let a = r.abs();
    if r == 0.0 || (1e-3..1e6).contains(&a) {
        format!("{}", r)
    } else {
        format!("{:e}", r)
    }
}

/// A number for a message that must show every digit (e.g. a step that is
/// not quite a whole multiple of another): the shortest text that reads
/// back as `x`, plain between 1e-4 and 1e15, otherwise in `{:e}` form, so
/// at most 24 characters.
pub fn num_exact(x: f64) -> String {
    let a = x.abs();
    if a == 0.0 || (1e-4..1e15).contains(&a) || !a.is_finite() {
        format!("{}", x)
    } else {
        format!("{:e}", x)
    }
}

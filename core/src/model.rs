//! The mechanical model: linear structure (6.1)/(5.3), affine unilateral
//! constraints, non-opening Coulomb friction contacts (5.3–5.5) and the
//! measurement matrix G of (6.14d). Read from the TOML model file of
//! DESIGN.md and validated once, so that every later stage can trust it.

use nalgebra::{DMatrix, DVector};
use serde::Deserialize;
use std::fmt;
use std::path::Path;

/// One unilateral constraint `g = w·q + offset >= 0` with Newton restitution.
#[derive(Clone, Debug, PartialEq)]
pub struct Constraint {
    pub w: DVector<f64>,
    pub offset: f64,
    pub restitution: f64,
}

/// A non-opening Coulomb friction contact with known normal force
/// (5.5): tangential velocity `gamma_T = w·u`, force bound `mu * normal_force`.
#[derive(Clone, Debug, PartialEq)]
pub struct FrictionContact {
    pub w: DVector<f64>,
    pub mu: f64,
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
    pub name: String,
    /// M (n×n), symmetric positive definite.
    pub mass: DMatrix<f64>,
    /// D (n×n).
    pub damping: DMatrix<f64>,
    /// K (n×n).
    pub stiffness: DMatrix<f64>,
    /// n×s: generalized force = force_input · f.
    pub force_input: DMatrix<f64>,
    pub constraints: Vec<Constraint>,
    pub friction: Vec<FrictionContact>,
    /// G (p×2n): y = G x with x = (q, u).
    pub output: DMatrix<f64>,
}

/// A model file problem, naming the field and, where known, the line.
#[derive(Clone, Debug, PartialEq)]
pub struct ModelError {
    pub field: String,
    pub line: Option<usize>,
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

fn err(field: impl Into<String>, line: Option<usize>, message: impl Into<String>) -> ModelError {
    ModelError { field: field.into(), line, message: message.into() }
}

// ---------------------------------------------------------------- TOML layer

type Spanned<T> = toml::Spanned<T>;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawModel {
    name: Option<String>,
    system: RawSystem,
    #[serde(default)]
    constraint: Vec<RawConstraint>,
    #[serde(default)]
    friction: Vec<RawFriction>,
    measurement: Option<RawMeasurement>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSystem {
    mass: Spanned<Vec<Vec<f64>>>,
    damping: Spanned<Vec<Vec<f64>>>,
    stiffness: Spanned<Vec<Vec<f64>>>,
    force_input: Option<Spanned<Vec<Vec<f64>>>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawConstraint {
    w: Spanned<Vec<f64>>,
    offset: Option<Spanned<f64>>,
    restitution: Spanned<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFriction {
    w: Spanned<Vec<f64>>,
    mu: Spanned<f64>,
    normal_force: Spanned<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawMeasurement {
    output: Spanned<Vec<Vec<f64>>>,
}

struct Lines<'a>(&'a str);

impl Lines<'_> {
    fn of<T>(&self, s: &Spanned<T>) -> Option<usize> {
        let start = s.span().start.min(self.0.len());
        Some(self.0[..start].bytes().filter(|&b| b == b'\n').count() + 1)
    }
}

fn matrix(
    field: &str,
    raw: &Spanned<Vec<Vec<f64>>>,
    rows: Option<usize>,
    cols: Option<usize>,
    lines: &Lines,
) -> Result<DMatrix<f64>, ModelError> {
    let line = lines.of(raw);
    let v = raw.get_ref();
    if v.is_empty() {
        return Err(err(field, line, "matrix has no rows"));
    }
    let c = v[0].len();
    if c == 0 {
        return Err(err(field, line, "matrix has empty rows"));
    }
    for (i, r) in v.iter().enumerate() {
        if r.len() != c {
            return Err(err(field, line, format!("row {} has {} entries, row 1 has {}", i + 1, r.len(), c)));
        }
        if let Some(j) = r.iter().position(|x| !x.is_finite()) {
            return Err(err(field, line, format!("entry ({}, {}) is not a finite number", i + 1, j + 1)));
        }
    }
    if let Some(rows) = rows {
        if v.len() != rows {
            return Err(err(field, line, format!("expected {} rows, found {}", rows, v.len())));
        }
    }
    if let Some(cols) = cols {
        if c != cols {
            return Err(err(field, line, format!("expected {} columns, found {}", cols, c)));
        }
    }
    Ok(DMatrix::from_fn(v.len(), c, |i, j| v[i][j]))
}

fn vector(field: &str, raw: &Spanned<Vec<f64>>, n: usize, lines: &Lines) -> Result<DVector<f64>, ModelError> {
    let line = lines.of(raw);
    let v = raw.get_ref();
    if v.len() != n {
        return Err(err(field, line, format!("expected {} entries (one per degree of freedom), found {}", n, v.len())));
    }
    if let Some(j) = v.iter().position(|x| !x.is_finite()) {
        return Err(err(field, line, format!("entry {} is not a finite number", j + 1)));
    }
    Ok(DVector::from_column_slice(v))
}

fn scalar(field: &str, raw: &Spanned<f64>, lines: &Lines) -> Result<f64, ModelError> {
    let x = *raw.get_ref();
    if !x.is_finite() {
        return Err(err(field, lines.of(raw), "not a finite number"));
    }
    Ok(x)
}

// ---------------------------------------------------------------- Model API

/// The seed's chapter-7 impact oscillator (eqs. 7.1–7.2), the default model.
pub const THESIS_OSCILLATOR_TOML: &str = include_str!("../models/thesis-oscillator.toml");
/// The two-mass example of §6.5 (case I, y = q).
pub const TWO_MASS_TOML: &str = include_str!("../models/two-mass.toml");

impl Model {
    /// Parse and validate a model file's text.
    pub fn from_toml_str(text: &str) -> Result<Model, ModelError> {
        let raw: RawModel = toml::from_str(text).map_err(|e| {
            let line = e.span().map(|s| text[..s.start.min(text.len())].bytes().filter(|&b| b == b'\n').count() + 1);
            err("(file)", line, e.message().to_string())
        })?;
        let lines = Lines(text);
        let sys = &raw.system;
        let mass = matrix("system.mass", &sys.mass, None, None, &lines)?;
        let n = mass.nrows();
        if mass.ncols() != n {
            return Err(err("system.mass", lines.of(&sys.mass), format!("must be square, is {}×{}", n, mass.ncols())));
        }
        let damping = matrix("system.damping", &sys.damping, Some(n), Some(n), &lines)?;
        let stiffness = matrix("system.stiffness", &sys.stiffness, Some(n), Some(n), &lines)?;
        let force_input = match &sys.force_input {
            Some(f) => matrix("system.force_input", f, Some(n), None, &lines)?,
            None => DMatrix::identity(n, n),
        };
        let mut constraints = Vec::with_capacity(raw.constraint.len());
        for (i, c) in raw.constraint.iter().enumerate() {
            let f = |name: &str| format!("constraint[{}].{}", i + 1, name);
            let restitution = scalar(&f("restitution"), &c.restitution, &lines)?;
            if !(0.0..=1.0).contains(&restitution) {
                return Err(err(f("restitution"), lines.of(&c.restitution), format!("{} is outside [0, 1]", restitution)));
            }
            constraints.push(Constraint {
                w: vector(&f("w"), &c.w, n, &lines)?,
                offset: match &c.offset {
                    Some(o) => scalar(&f("offset"), o, &lines)?,
                    None => 0.0,
                },
                restitution,
            });
        }
        let mut friction = Vec::with_capacity(raw.friction.len());
        for (i, c) in raw.friction.iter().enumerate() {
            let f = |name: &str| format!("friction[{}].{}", i + 1, name);
            let mu = scalar(&f("mu"), &c.mu, &lines)?;
            if mu < 0.0 {
                return Err(err(f("mu"), lines.of(&c.mu), "friction coefficient must be >= 0"));
            }
            let normal_force = scalar(&f("normal_force"), &c.normal_force, &lines)?;
            if normal_force < 0.0 {
                return Err(err(f("normal_force"), lines.of(&c.normal_force), "normal force must be >= 0"));
            }
            friction.push(FrictionContact { w: vector(&f("w"), &c.w, n, &lines)?, mu, normal_force });
        }
        let output = match &raw.measurement {
            Some(m) => matrix("measurement.output", &m.output, None, Some(2 * n), &lines)?,
            None => {
                let mut g = DMatrix::zeros(n, 2 * n);
                g.view_mut((0, 0), (n, n)).fill_with_identity();
                g
            }
        };
        let model = Model {
            name: raw.name.unwrap_or_else(|| "model".to_string()),
            mass,
            damping,
            stiffness,
            force_input,
            constraints,
            friction,
            output,
        };
        model.validate()?;
        Ok(model)
    }

    /// Read, parse and validate a model file.
    pub fn from_file(path: impl AsRef<Path>) -> Result<Model, ModelError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path)
            .map_err(|e| err("(file)", None, format!("cannot read {}: {}", path.display(), e)))?;
        Model::from_toml_str(&text).map_err(|mut e| {
            e.message = format!("{} (in {})", e.message, path.display());
            e
        })
    }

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

    /// Checks every invariant the numerics rely on (also after edits made
    /// in code, e.g. FMU parameter changes).
    pub fn validate(&self) -> Result<(), ModelError> {
        let n = self.mass.nrows();
        if n == 0 || self.mass.ncols() != n {
            return Err(err("system.mass", None, "must be a non-empty square matrix"));
        }
        let check_finite = |field: &str, m: &DMatrix<f64>| {
            if m.iter().all(|x| x.is_finite()) {
                Ok(())
            } else {
                Err(err(field, None, "contains a non-finite number"))
            }
        };
        check_finite("system.mass", &self.mass)?;
        check_finite("system.damping", &self.damping)?;
        check_finite("system.stiffness", &self.stiffness)?;
        check_finite("system.force_input", &self.force_input)?;
        check_finite("measurement.output", &self.output)?;
        for (field, m) in [("system.damping", &self.damping), ("system.stiffness", &self.stiffness)] {
            if m.nrows() != n || m.ncols() != n {
                return Err(err(field, None, format!("must be {}×{} like the mass matrix", n, n)));
            }
        }
        if self.force_input.nrows() != n || self.force_input.ncols() == 0 {
            return Err(err("system.force_input", None, format!("must have {} rows and at least one column", n)));
        }
        if self.output.ncols() != 2 * n || self.output.nrows() == 0 {
            return Err(err("measurement.output", None, format!("must have {} columns (x = (q, u))", 2 * n)));
        }
        let scale = self.mass.amax().max(f64::MIN_POSITIVE);
        let asym = (&self.mass - self.mass.transpose()).amax();
        if asym > 1e-12 * scale {
            return Err(err("system.mass", None, "must be symmetric"));
        }
        if nalgebra::Cholesky::new(self.mass.clone()).is_none() {
            return Err(err("system.mass", None, "must be positive definite"));
        }
        let smallest = self.mass.symmetric_eigenvalues().min();
        if smallest <= 1e-14 * scale {
            return Err(err("system.mass", None, "must be positive definite (smallest eigenvalue is not positive)"));
        }
        for (i, c) in self.constraints.iter().enumerate() {
            if c.w.len() != n {
                return Err(err(format!("constraint[{}].w", i + 1), None, format!("expected {} entries", n)));
            }
            if !(0.0..=1.0).contains(&c.restitution) {
                return Err(err(format!("constraint[{}].restitution", i + 1), None, format!("{} is outside [0, 1]", c.restitution)));
            }
            if !c.offset.is_finite() || c.w.iter().any(|x| !x.is_finite()) {
                return Err(err(format!("constraint[{}]", i + 1), None, "contains a non-finite number"));
            }
        }
        for (i, c) in self.friction.iter().enumerate() {
            if c.w.len() != n {
                return Err(err(format!("friction[{}].w", i + 1), None, format!("expected {} entries", n)));
            }
            if !(c.mu >= 0.0 && c.mu.is_finite() && c.normal_force >= 0.0 && c.normal_force.is_finite()) {
                return Err(err(format!("friction[{}]", i + 1), None, "mu and normal_force must be finite and >= 0"));
            }
        }
        // Constraint directions (and friction directions) must be linearly independent (§5.1, §6.1).
        let check_rank = |field: &str, dirs: Vec<&DVector<f64>>| -> Result<(), ModelError> {
            if dirs.is_empty() {
                return Ok(());
            }
            if dirs.iter().any(|w| w.norm() == 0.0) {
                return Err(err(field, None, "a direction w is zero"));
            }
            if dirs.len() > n {
                return Err(err(field, None, format!("{} directions cannot be independent in {} degrees of freedom", dirs.len(), n)));
            }
            let cols: Vec<DVector<f64>> = dirs.iter().map(|w| w.normalize()).collect();
            let w = DMatrix::from_columns(&cols);
            let sv = w.singular_values();
            if sv.min() <= 1e-10 * sv.max() {
                return Err(err(field, None, "directions w are linearly dependent"));
            }
            Ok(())
        };
        check_rank("constraint[].w", self.constraints.iter().map(|c| &c.w).collect())?;
        check_rank("friction[].w", self.friction.iter().map(|c| &c.w).collect())?;
        Ok(())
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
        let n = self.dof();
        self.output.columns(n, n).iter().all(|&x| x == 0.0)
    }

    /// The model as a TOML model file (round-trips through `from_toml_str`).
    pub fn to_toml_string(&self) -> String {
        use std::fmt::Write;
        let mat = |m: &DMatrix<f64>| {
            let rows: Vec<String> = (0..m.nrows())
                .map(|i| format!("[{}]", (0..m.ncols()).map(|j| fmt_f64(m[(i, j)])).collect::<Vec<_>>().join(", ")))
                .collect();
            format!("[{}]", rows.join(", "))
        };
        let vec = |v: &DVector<f64>| format!("[{}]", v.iter().map(|&x| fmt_f64(x)).collect::<Vec<_>>().join(", "));
        let mut s = String::new();
        let _ = writeln!(s, "name = {:?}", self.name);
        let _ = writeln!(s, "[system]");
        let _ = writeln!(s, "mass = {}", mat(&self.mass));
        let _ = writeln!(s, "damping = {}", mat(&self.damping));
        let _ = writeln!(s, "stiffness = {}", mat(&self.stiffness));
        let _ = writeln!(s, "force_input = {}", mat(&self.force_input));
        for c in &self.constraints {
            let _ = writeln!(s, "\n[[constraint]]\nw = {}\noffset = {}\nrestitution = {}", vec(&c.w), fmt_f64(c.offset), fmt_f64(c.restitution));
        }
        for c in &self.friction {
            let _ = writeln!(s, "\n[[friction]]\nw = {}\nmu = {}\nnormal_force = {}", vec(&c.w), fmt_f64(c.mu), fmt_f64(c.normal_force));
        }
        let _ = writeln!(s, "\n[measurement]\noutput = {}", mat(&self.output));
        s
    }
}

/// Shortest text that parses back to the same f64, always with a decimal
/// point or exponent so TOML reads it as a float.
fn fmt_f64(x: f64) -> String {
    let s = format!("{:?}", x);
    if s.contains('.') || s.contains('e') || s.contains("inf") || s.contains("NaN") {
        s
    } else {
        format!("{}.0", s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thesis_oscillator_matches_eq_7_1() {
        let m = Model::thesis_oscillator();
        assert_eq!(m.dof(), 2);
        assert_eq!(m.stiffness[(0, 0)], 5195.0 + 953.0);
        assert_eq!(m.stiffness[(1, 1)], 1004.0 + 953.0);
        assert_eq!(m.stiffness[(0, 1)], -953.0);
        assert_eq!(m.constraints[0].restitution, 0.056);
        assert_eq!(m.friction.len(), 2);
        assert!((m.friction[0].max_force() - 0.04 * 0.760 * 9.81).abs() < 1e-12);
    }

    #[test]
    fn round_trip_through_toml() {
        let m = Model::thesis_oscillator();
        let again = Model::from_toml_str(&m.to_toml_string()).unwrap();
        assert_eq!(m, again);
    }

    fn with(replace: &str, by: &str) -> Result<Model, ModelError> {
        let text = THESIS_OSCILLATOR_TOML.replace(replace, by);
        assert_ne!(text, THESIS_OSCILLATOR_TOML, "test replacement did not apply");
        Model::from_toml_str(&text)
    }

    #[test]
    fn bad_files_name_the_field() {
        let e = with("restitution = 0.056", "restitution = 1.5").unwrap_err();
        assert_eq!(e.field, "constraint[1].restitution");
        assert!(e.line.is_some());
        let e = with("mass        = [[0.760, 0.0], [0.0, 0.696]]", "mass = [[0.760, 1.0], [0.0, 0.696]]").unwrap_err();
        assert_eq!(e.field, "system.mass");
        assert!(e.message.contains("symmetric"));
        let e = with("mass        = [[0.760, 0.0], [0.0, 0.696]]", "mass = [[-0.760, 0.0], [0.0, 0.696]]").unwrap_err();
        assert!(e.message.contains("positive definite"), "{}", e);
        let e = with("mass        = [[0.760, 0.0], [0.0, 0.696]]", "mass = [[0.760, 0.0], [0.0, nan]]").unwrap_err();
        assert!(e.message.contains("finite"), "{}", e);
        let e = with("damping     = [[1.00, 0.0], [0.0, 1.15]]", "damping = [[1.00, 0.0, 0.0], [0.0, 1.15, 0.0]]").unwrap_err();
        assert_eq!(e.field, "system.damping");
        let e = with("w = [0.0, -1.0]\n", "w = [0.0, -1.0, 3.0]\n").unwrap_err();
        assert_eq!(e.field, "constraint[1].w");
        let e = with("[measurement]", "[[constraint]]\nw = [0.0, -2.0]\nrestitution = 0.5\n\n[measurement]").unwrap_err();
        assert!(e.message.contains("linearly dependent"), "{}", e);
        let e = Model::from_toml_str("[system]\nmass = [[1.0]]\n").unwrap_err();
        assert!(e.message.contains("damping"), "{}", e);
        assert!(e.line.is_some());
    }
}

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
            let at = e.span().map(|s| s.start.min(text.len()));
            let line = at.map(|a| text[..a].bytes().filter(|&b| b == b'\n').count() + 1);
            let message = e.message().trim_end().to_string();
            // A syntax error has no field; a type or structure error is
            // located by its span in the (syntactically valid) text.
            let field = match (text.parse::<toml::Table>(), at) {
                (Ok(_), Some(a)) => {
                    let mut f = field_at(text, a);
                    if let Some(missing) = missing_field(&message) {
                        f = if f.is_empty() { missing.to_string() } else { format!("{}.{}", f, missing) };
                    }
                    if f.is_empty() { "(top level)".to_string() } else { f }
                }
                (Ok(_), None) => "(top level)".to_string(),
                (Err(_), _) => "(TOML syntax)".to_string(),
            };
            err(field, line, message)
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
                return Err(err(f("restitution"), lines.of(&c.restitution), format!("{} is outside [0, 1]", num(restitution))));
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

    /// Read, parse and validate a model file: a regular file of at most
    /// [`MODEL_FILE_MAX_BYTES`] (devices, FIFOs and directories are refused
    /// before they are opened, so `/dev/zero` or a FIFO cannot hang us).
    pub fn from_file(path: impl AsRef<Path>) -> Result<Model, ModelError> {
        let path = path.as_ref();
        let text = read_text_file(path, MODEL_FILE_MAX_BYTES, "model file").map_err(|m| err("(file)", None, m))?;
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
        if let Some((i, c)) = self.name.char_indices().find(|(_, c)| c.is_control()) {
            return Err(err(
                "name",
                None,
                format!("contains the control character U+{:04X} at byte {}; use printable characters only", c as u32, i),
            ));
        }
        if self.mass.amax() == 0.0 {
            return Err(err("system.mass", None, "must be positive definite (it is zero)"));
        }
        // Scaled by a power of two (exact), so that entries near f64::MAX
        // cannot overflow the eigenvalue computation.
        let s = pow2_at_least(self.mass.amax());
        let ms = &self.mass / s;
        let asym = (&ms - ms.transpose()).amax();
        if asym > 1e-12 {
            return Err(err("system.mass", None, "must be symmetric"));
        }
        let eig = ms.symmetric_eigenvalues();
        let (lo, hi) = (eig.min(), eig.max());
        if !(lo.is_finite() && hi.is_finite()) {
            return Err(err("system.mass", None, "its eigenvalues could not be computed (badly scaled?)"));
        }
        // Eigenvalues are accurate to about n·eps·max|λ|; below that the
        // sign says nothing, so "singular" rather than "indefinite".
        let noise = 64.0 * f64::EPSILON * n as f64 * hi.abs().max(lo.abs());
        if lo < -noise {
            return Err(err(
                "system.mass",
                None,
                format!("must be positive definite; its smallest eigenvalue is {}", num(lo * s)),
            ));
        }
        // Between: positive definite or singular, but too badly scaled to
        // tell or to compute with (e.g. diag(1e308, 0.696)).
        let cond = if lo > 0.0 { hi / lo } else { f64::INFINITY };
        if lo <= noise || cond > MASS_MAX_CONDITION {
            let singular = if lo <= noise { " (singular to working precision)" } else { "" };
            return Err(err(
                "system.mass",
                None,
                format!(
                    "is badly scaled / ill-conditioned{}: eigenvalues from {} to {}, condition number {} (at most {} \
                     is accepted); choose units in which the masses are of comparable size",
                    singular,
                    num(lo * s),
                    num(hi * s),
                    num(cond),
                    num(MASS_MAX_CONDITION)
                ),
            ));
        }
        if nalgebra::Cholesky::new(ms.clone()).is_none() {
            return Err(err("system.mass", None, "must be positive definite (Cholesky factorisation failed)"));
        }
        for (i, c) in self.constraints.iter().enumerate() {
            if c.w.len() != n {
                return Err(err(format!("constraint[{}].w", i + 1), None, format!("expected {} entries", n)));
            }
            if !(0.0..=1.0).contains(&c.restitution) {
                return Err(err(format!("constraint[{}].restitution", i + 1), None, format!("{} is outside [0, 1]", num(c.restitution))));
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
        // Each direction must be of a size whose Delassus entry wᵀM⁻¹w
        // (the scale of every contact LCP) is a normal f64; scaling w (and
        // the offset) by a positive factor does not change the constraint.
        let chol = nalgebra::Cholesky::new(ms).expect("checked above");
        let check_scale = |field: String, w: &DVector<f64>| -> Result<(), ModelError> {
            let a = w.amax();
            if a == 0.0 {
                return Err(err(field, None, "the direction w is zero"));
            }
            let aw = pow2_at_least(a);
            let unit = w / aw;
            let norm = unit.norm() * aw;
            let delassus = unit.dot(&chol.solve(&unit)) * (aw / s) * aw;
            if !(DIRECTION_RANGE.0..=DIRECTION_RANGE.1).contains(&norm) || !(delassus.is_normal()) {
                return Err(err(
                    field,
                    None,
                    format!(
                        "is badly scaled: |w| = {} and wᵀM⁻¹w = {} (|w| must lie in [{}, {}] and wᵀM⁻¹w be a normal number); \
                         divide w and offset by a common factor, which leaves the constraint unchanged",
                        num(norm),
                        num(delassus),
                        num(DIRECTION_RANGE.0),
                        num(DIRECTION_RANGE.1)
                    ),
                ));
            }
            Ok(())
        };
        for (i, c) in self.constraints.iter().enumerate() {
            check_scale(format!("constraint[{}].w", i + 1), &c.w)?;
        }
        for (i, c) in self.friction.iter().enumerate() {
            check_scale(format!("friction[{}].w", i + 1), &c.w)?;
        }
        // Constraint directions (and friction directions) must be linearly independent (§5.1, §6.1).
        let check_rank = |field: &str, dirs: Vec<&DVector<f64>>| -> Result<(), ModelError> {
            if dirs.is_empty() {
                return Ok(());
            }
            if dirs.len() > n {
                return Err(err(field, None, format!("{} directions cannot be independent in {} degrees of freedom", dirs.len(), n)));
            }
            // Divided by the largest entry first, so normalising cannot overflow.
            let cols: Vec<DVector<f64>> = dirs.iter().map(|w| (*w / w.amax()).normalize()).collect();
            let w = DMatrix::from_columns(&cols);
            let sv = w.singular_values();
            let ratio = sv.min() / sv.max();
            if ratio.is_nan() || ratio <= 1e-10 {
                return Err(err(
                    field,
                    None,
                    format!(
                        "directions w are linearly dependent or nearly so (smallest/largest singular value of the \
                         normalised directions {}, at least 1e-10 is needed)",
                        num(ratio)
                    ),
                ));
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
        // The toml crate's own string encoding: valid TOML for any name.
        let _ = writeln!(s, "name = {}", toml::Value::String(self.name.clone()));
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

/// Largest accepted condition number of the mass matrix: beyond it the
/// solves with M in every step lose more than 12 of 16 digits.
pub const MASS_MAX_CONDITION: f64 = 1e12;
/// Accepted range of a constraint or friction direction's Euclidean norm.
pub const DIRECTION_RANGE: (f64, f64) = (1e-100, 1e100);
/// Largest model file read (16 MiB; the largest model that `design` can
/// handle is a few kB, and a 1000-DOF dense model is about 40 MB of TOML
/// per matrix, far beyond what the numerics here are meant for).
pub const MODEL_FILE_MAX_BYTES: u64 = 16 << 20;

/// A number for a message: plain when moderate, `{:e}` when extreme (no
/// 300-digit decimals).
pub fn num(x: f64) -> String {
    let a = x.abs();
    if a == 0.0 || (1e-4..1e15).contains(&a) || !a.is_finite() {
        format!("{}", x)
    } else {
        format!("{:e}", x)
    }
}

/// The smallest power of two >= x (x > 0, finite); dividing by it is exact.
fn pow2_at_least(x: f64) -> f64 {
    let e = x.log2().ceil().clamp(-1022.0, 1023.0) as i32;
    let p = 2f64.powi(e);
    // log2 may round down across a power of two; 2^1024 is not a double
    // (dividing by 2^1023 leaves entries below 2, which is as good).
    if p < x && e < 1023 {
        p * 2.0
    } else {
        p
    }
}

/// Reads a text file of at most `max` bytes. Refuses anything that is not
/// a regular file before opening it (opening a FIFO blocks; a device may
/// never end) and never reads more than `max + 1` bytes.
pub fn read_text_file(path: &Path, max: u64, what: &str) -> Result<String, String> {
    use std::io::Read;
    let shown = path.display();
    let meta = std::fs::metadata(path).map_err(|e| format!("cannot read {} {}: {}", what, shown, e))?;
    if !meta.is_file() {
        let kind = if meta.is_dir() { "a directory" } else { "not a regular file (a device, FIFO or socket)" };
        return Err(format!("cannot read {} {}: it is {}; give the path of a regular file", what, shown, kind));
    }
    if meta.len() > max {
        return Err(format!("cannot read {} {}: it has {} bytes, more than the limit of {} bytes", what, shown, meta.len(), max));
    }
    let file = std::fs::File::open(path).map_err(|e| format!("cannot read {} {}: {}", what, shown, e))?;
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    file.take(max + 1).read_to_end(&mut bytes).map_err(|e| format!("cannot read {} {}: {}", what, shown, e))?;
    if bytes.len() as u64 > max {
        return Err(format!("cannot read {} {}: it grew beyond the limit of {} bytes while being read", what, shown, max));
    }
    String::from_utf8(bytes).map_err(|e| format!("cannot read {} {}: not UTF-8 text ({})", what, shown, e))
}

/// The dotted field (`system.mass`, `constraint[2].restitution`) whose
/// key or value covers byte `at` of a syntactically valid TOML text.
/// Tracks table headers (counting `[[array]]` entries) and the key of the
/// current value, skipping strings, comments and multi-line values.
fn field_at(text: &str, at: usize) -> String {
    let mut table = String::new();
    let mut key = String::new();
    let mut counts: std::collections::HashMap<String, usize> = std::collections::HashMap::new();
    let mut depth = 0usize;
    let mut line_start = 0usize;
    for line in text.split_inclusive('\n') {
        if line_start > at {
            break;
        }
        line_start += line.len();
        let trimmed = line.trim_start();
        if depth == 0 && trimmed.starts_with('[') {
            let array = trimmed.starts_with("[[");
            let inner = trimmed.trim_start_matches('[');
            let name: String = inner.split(']').next().unwrap_or("").trim().replace(['"', '\''], "");
            table = if array {
                let c = counts.entry(name.clone()).or_insert(0);
                *c += 1;
                format!("{}[{}]", name, c)
            } else {
                name
            };
            key.clear();
            continue;
        }
        let mut value = trimmed;
        if depth == 0 {
            if trimmed.is_empty() || trimmed.starts_with('#') {
                continue;
            }
            if let Some(eq) = trimmed.find('=') {
                key = trimmed[..eq].trim().replace(['"', '\''], "");
                value = &trimmed[eq + 1..];
            }
        }
        // Bracket depth of the value, outside strings and comments.
        let mut quote: Option<char> = None;
        let mut escaped = false;
        for ch in value.chars() {
            match quote {
                Some(q) => {
                    if escaped {
                        escaped = false;
                    } else if ch == '\\' && q == '"' {
                        escaped = true;
                    } else if ch == q {
                        quote = None;
                    }
                }
                None => match ch {
                    '"' | '\'' => quote = Some(ch),
                    '#' => break,
                    '[' | '{' => depth += 1,
                    ']' | '}' => depth = depth.saturating_sub(1),
                    _ => {}
                },
            }
        }
    }
    match (table.is_empty(), key.is_empty()) {
        (true, _) => key,
        (false, true) => table,
        (false, false) => format!("{}.{}", table, key),
    }
}

/// `missing field `x`` in a serde message: the missing key.
fn missing_field(message: &str) -> Option<&str> {
    let rest = message.split("missing field `").nth(1)?;
    rest.split('`').next()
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

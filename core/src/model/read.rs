//! Reading a model file: the TOML layer (with the line of every value for
//! messages) and the file guard.

use super::types::{err, num, Constraint, FrictionContact, Model, ModelError, MODEL_FILE_MAX_BYTES};
use nalgebra::{DMatrix, DVector};
use serde::Deserialize;
use std::path::Path;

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
}

/// Reads a text file of at most `max` bytes, as [`read_file_bytes`].
pub fn read_text_file(path: &Path, max: u64, what: &str) -> Result<String, String> {
    let shown = path.display();
    let bytes = read_file_bytes(path, max, what)?;
    String::from_utf8(bytes).map_err(|e| format!("cannot read {} {}: not UTF-8 text ({})", what, shown, e))
}

/// Symlinks followed at most by [`resolve_links`] (the kernel's ELOOP limit).
pub const MAX_LINK_DEPTH: usize = 40;

/// `path` with its symlinks followed (a dangling one too: the file it would
/// create), so that an output through a link replaces the link's target,
/// not the link (the CLI's and the LCM node's output policies).
pub fn resolve_links(path: &Path) -> Result<std::path::PathBuf, String> {
    let mut p = path.to_path_buf();
    for _ in 0..MAX_LINK_DEPTH {
        match std::fs::symlink_metadata(&p) {
            Ok(m) if m.file_type().is_symlink() => {
                let to = std::fs::read_link(&p).map_err(|e| format!("cannot follow the link {}: {}", p.display(), e))?;
                p = match p.parent() {
                    Some(dir) if to.is_relative() => dir.join(to),
                    _ => to,
                };
            }
            _ => return Ok(p),
        }
    }
    Err(format!("cannot follow the link {}: more than {} levels of links", path.display(), MAX_LINK_DEPTH))
}

/// Reads a file of at most `max` bytes. Refuses anything that is not a
/// regular file before opening it (opening a FIFO blocks; a device may
/// never end) and never reads more than `max + 1` bytes.
pub fn read_file_bytes(path: &Path, max: u64, what: &str) -> Result<Vec<u8>, String> {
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
    Ok(bytes)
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

//! Which parameters are free: the template model plus its optional
//! `[identify]` table.
//!
//! ```toml
//! [identify]
//! free = ["stiffness", "damping", "friction", "restitution"]   # the default
//! ```
//!
//! Groups: `stiffness`, `damping`, `force_input`, `friction` (every μ),
//! `restitution` (every constraint's ε). The masses are always fixed:
//! positions and force fix the model only up to a common scale. Within a
//! matrix, the template's zero entries stay zero (the structure: e.g. no
//! damper between the masses of §7.2) and equal symmetric entries stay
//! tied, so K = [[k1+k3, −k3], [−k3, k2+k3]] has three free entries.

use crate::model::Model;

/// One free parameter.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Param {
    /// D entry (i, j), and (j, i) when tied (0-based).
    Damping(usize, usize),
    /// K entry (i, j), and (j, i) when tied (0-based).
    Stiffness(usize, usize),
    /// force_input entry (i, r) (0-based).
    ForceInput(usize, usize),
    /// μ of friction contact l (0-based).
    Mu(usize),
    /// ε of constraint j (0-based).
    Restitution(usize),
}

impl Param {
    /// The model-file field it sets, 1-based as in messages elsewhere.
    pub fn name(&self) -> String {
        match *self {
            Param::Damping(i, j) => format!("system.damping[{}][{}]", i + 1, j + 1),
            Param::Stiffness(i, j) => format!("system.stiffness[{}][{}]", i + 1, j + 1),
            Param::ForceInput(i, r) => format!("system.force_input[{}][{}]", i + 1, r + 1),
            Param::Mu(l) => format!("friction[{}].mu", l + 1),
            Param::Restitution(j) => format!("constraint[{}].restitution", j + 1),
        }
    }

    /// The value in `model`.
    pub fn get(&self, model: &Model) -> f64 {
        match *self {
            Param::Damping(i, j) => model.damping[(i, j)],
            Param::Stiffness(i, j) => model.stiffness[(i, j)],
            Param::ForceInput(i, r) => model.force_input[(i, r)],
            Param::Mu(l) => model.friction[l].mu,
            Param::Restitution(j) => model.constraints[j].restitution,
        }
    }

    /// Sets the value in `model` (both entries of a tied pair).
    pub fn set(&self, model: &mut Model, x: f64, tied: bool) {
        match *self {
            Param::Damping(i, j) => {
                model.damping[(i, j)] = x;
                if tied {
                    model.damping[(j, i)] = x;
                }
            }
            Param::Stiffness(i, j) => {
                model.stiffness[(i, j)] = x;
                if tied {
                    model.stiffness[(j, i)] = x;
                }
            }
            Param::ForceInput(i, r) => model.force_input[(i, r)] = x,
            Param::Mu(l) => model.friction[l].mu = x,
            Param::Restitution(j) => model.constraints[j].restitution = x,
        }
    }
}

/// The groups of free parameters.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FreeGroups {
    /// K entries.
    pub stiffness: bool,
    /// D entries.
    pub damping: bool,
    /// force_input entries.
    pub force_input: bool,
    /// Friction coefficients μ.
    pub friction: bool,
    /// Restitution coefficients ε.
    pub restitution: bool,
}

impl Default for FreeGroups {
    fn default() -> Self {
        FreeGroups { stiffness: true, damping: true, force_input: false, friction: true, restitution: true }
    }
}

/// The group names accepted in `free`.
pub const GROUPS: [&str; 5] = ["stiffness", "damping", "force_input", "friction", "restitution"];

impl FreeGroups {
    /// From a list of group names (all others fixed).
    pub fn from_names<S: AsRef<str>>(names: &[S]) -> Result<FreeGroups, String> {
        let mut g = FreeGroups { stiffness: false, damping: false, force_input: false, friction: false, restitution: false };
        for n in names {
            match n.as_ref().trim() {
                "stiffness" => g.stiffness = true,
                "damping" => g.damping = true,
                "force_input" => g.force_input = true,
                "friction" => g.friction = true,
                "restitution" => g.restitution = true,
                "mass" => return Err("`mass` cannot be free: positions and force fix the model only up to a common scale".into()),
                other => return Err(format!("unknown parameter group {:?} (known: {})", other, GROUPS.join(", "))),
            }
        }
        Ok(g)
    }

    /// The linear (equation-error) parameters of `model`, each with
    /// whether it is a tied symmetric pair.
    pub fn linear_params(&self, model: &Model) -> Vec<(Param, bool)> {
        let n = model.dof();
        let mut out = Vec::new();
        let mut matrix = |on: bool, a: &nalgebra::DMatrix<f64>, make: fn(usize, usize) -> Param| {
            if !on {
                return;
            }
            for i in 0..n {
                for j in 0..n {
                    let tied = a[(i, j)] == a[(j, i)];
                    if a[(i, j)] != 0.0 && (j >= i || !tied) {
                        out.push((make(i, j), tied && i != j));
                    }
                }
            }
        };
        matrix(self.damping, &model.damping, Param::Damping);
        matrix(self.stiffness, &model.stiffness, Param::Stiffness);
        if self.force_input {
            for i in 0..n {
                for r in 0..model.num_inputs() {
                    if model.force_input[(i, r)] != 0.0 {
                        out.push((Param::ForceInput(i, r), false));
                    }
                }
            }
        }
        if self.friction {
            out.extend((0..model.num_friction()).map(|l| (Param::Mu(l), false)));
        }
        out
    }
}

/// Splits a template into its model and free groups. The `[identify]`
/// section is blanked line by line before the model is read, so the model
/// reader's line numbers stay those of the file.
pub fn read_template(text: &str) -> Result<(Model, FreeGroups), String> {
    let table: toml::Table = text.parse().map_err(|e: toml::de::Error| format!("template (TOML syntax): {}", e.message()))?;
    let groups = match table.get("identify") {
        None => FreeGroups::default(),
        Some(toml::Value::Table(t)) => {
            if let Some(k) = t.keys().find(|k| k.as_str() != "free") {
                return Err(format!("template field `identify.{}`: unknown (only `free` is read)", k));
            }
            match t.get("free") {
                None => FreeGroups::default(),
                Some(toml::Value::Array(a)) => {
                    let names: Option<Vec<&str>> = a.iter().map(|v| v.as_str()).collect();
                    let names = names.ok_or("template field `identify.free`: a list of group names")?;
                    FreeGroups::from_names(&names).map_err(|e| format!("template field `identify.free`: {}", e))?
                }
                Some(_) => return Err("template field `identify.free`: a list of group names, e.g. [\"stiffness\", \"damping\"]".into()),
            }
        }
        Some(_) => return Err("template field `identify`: write it as an `[identify]` section".into()),
    };
    let mut kept = String::with_capacity(text.len());
    let mut inside = false;
    for line in text.lines() {
        let head = line.trim_start();
        if head.starts_with('[') {
            inside = head.trim_start_matches('[').trim_start().starts_with("identify");
        }
        if !inside {
            kept.push_str(line);
        }
        kept.push('\n');
    }
    let model = Model::from_toml_str(&kept).map_err(|e| format!("template: {}", e))?;
    Ok((model, groups))
}

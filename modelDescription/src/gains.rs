//! `resources/gains.json` of the observer FMU: the default observer, its
//! step Δt and default gains per observer kind, written by `impactobs fmu`
//! and read by the FMU at instantiation (they are also the start values of
//! the gain parameters in modelDescription.xml).

use crate::gain_fields::{gain_shape, lcs_channels, GainField};
use impactobs_core::observer::{Gains, ObserverKind};
use impactobs_core::Model;
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Version of the gains.json format (its `format` field).
pub const GAINS_FORMAT: u32 = 1;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
/// resources/gains.json of an observer FMU: the embedded default gains per kind.
pub struct GainsFile {
    /// [`GAINS_FORMAT`].
    pub format: u32,
    /// Observer step the gains were designed for (s).
    pub dt: f64,
    /// Kind name (DESIGN.md) selected by default.
    pub default_observer: String,
    /// Tanwani contact threshold (m).
    pub contact_threshold: f64,
    /// By kind name.
    pub observers: BTreeMap<String, GainEntry>,
}

/// Gains of one kind, named as in `impactobs design --json`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(non_snake_case)]
pub struct GainEntry {
    /// Passivity types: the design reported a feasible LMI and the
    /// certificate check passed when the FMU was bundled.
    #[serde(default)]
    pub certified: bool,
    /// Passivity types: the gain design (`impactobs design --objective`),
    /// e.g. "small-gains" or "kalman" (Kalman gains may be uncertified: no P).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub objective: Option<String>,
    /// Why no gains are given (e.g. "LMI infeasible for this measurement").
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    /// Tanwani L.
    pub L: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    /// L1 (rows of the matrix).
    pub L1: Option<Vec<Vec<f64>>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    /// L2 (rows of the matrix).
    pub L2: Option<Vec<Vec<f64>>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    /// L3 (rows of the matrix).
    pub L3: Option<Vec<Vec<f64>>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    /// L4 (rows of the matrix).
    pub L4: Option<Vec<Vec<f64>>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    /// L5 (rows of the matrix).
    pub L5: Option<Vec<Vec<f64>>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    /// L6 (rows of the matrix).
    pub L6: Option<Vec<Vec<f64>>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    /// Certificate P (rows); absent for uncertified gains.
    pub P: Option<Vec<Vec<f64>>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    /// μ of (6.40).
    pub mu: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    /// Kalman gains: the model-error level σ_w (N per DOF and step) they
    /// were made for.
    pub model_error: Option<f64>,
}

fn to_rows(m: &DMatrix<f64>) -> Vec<Vec<f64>> {
    (0..m.nrows()).map(|i| m.row(i).iter().copied().collect()).collect()
}

impl GainEntry {
    fn slot(&self, f: GainField) -> Option<&Vec<Vec<f64>>> {
        match f {
            GainField::L1 => self.L1.as_ref(),
            GainField::L2 => self.L2.as_ref(),
            GainField::L3 => self.L3.as_ref(),
            GainField::L4 => self.L4.as_ref(),
            GainField::L5 => self.L5.as_ref(),
            GainField::L6 => self.L6.as_ref(),
            GainField::P => self.P.as_ref(),
            GainField::L | GainField::Mu => None,
        }
    }

    /// The entry for `g`, keeping only the fields `kind` uses.
    pub fn from_gains(kind: ObserverKind, model: &Model, g: &Gains, certified: bool) -> GainEntry {
        let mut e = GainEntry { certified, ..Default::default() };
        for (field, _, _) in gain_shape(kind, model, lcs_channels(model, g.l2.nrows())) {
            match field {
                GainField::L => e.L = Some(g.l),
                GainField::Mu => e.mu = Some(g.mu),
                GainField::L1 => e.L1 = Some(to_rows(&g.l1)),
                GainField::L2 => e.L2 = Some(to_rows(&g.l2)),
                GainField::L3 => e.L3 = Some(to_rows(&g.l3)),
                GainField::L4 => e.L4 = Some(to_rows(&g.l4)),
                GainField::L5 => e.L5 = Some(to_rows(&g.l5)),
                GainField::L6 => e.L6 = Some(to_rows(&g.l6)),
                GainField::P => e.P = Some(to_rows(&g.p)),
            }
        }
        e
    }

    /// LCS channels of this entry's gains ([`lcs_channels`] of its L2).
    pub fn channels(&self, model: &Model) -> usize {
        lcs_channels(model, self.L2.as_ref().map_or(0, |rows| rows.len()))
    }

    /// Copies the given fields into `g` (sized by `gain_shape` for this
    /// entry's [`channels`](GainEntry::channels)), checking sizes.
    pub fn apply_to(&self, kind: ObserverKind, model: &Model, g: &mut Gains) -> Result<(), String> {
        for (field, r, c) in gain_shape(kind, model, self.channels(model)) {
            match field {
                GainField::L => {
                    if let Some(l) = self.L {
                        g.l = l;
                    }
                }
                GainField::Mu => {
                    if let Some(mu) = self.mu {
                        g.mu = mu;
                    }
                }
                f => {
                    if let Some(rows) = self.slot(f) {
                        if rows.len() != r || rows.iter().any(|row| row.len() != c) {
                            return Err(format!("gains file: {}.{} must be {}×{}", kind, f.name(), r, c));
                        }
                        let mat = f.matrix_mut(g).expect("matrix gain");
                        *mat = DMatrix::from_fn(r, c, |i, j| rows[i][j]);
                    }
                }
            }
        }
        Ok(())
    }
}

impl GainsFile {
    /// A file without gains.
    pub fn empty(dt: f64, default_observer: ObserverKind, contact_threshold: f64) -> GainsFile {
        GainsFile {
            format: GAINS_FORMAT,
            dt,
            default_observer: default_observer.name().to_string(),
            contact_threshold,
            observers: BTreeMap::new(),
        }
    }

    /// Reads and checks a gains.json text (format, dt, kind names).
    pub fn from_json(text: &str) -> Result<GainsFile, String> {
        let g: GainsFile = serde_json::from_str(text).map_err(|e| format!("gains file: {}", e))?;
        if g.format != GAINS_FORMAT {
            return Err(format!("gains file: format {} is not supported (expected {})", g.format, GAINS_FORMAT));
        }
        if !(g.dt > 0.0 && g.dt.is_finite()) {
            return Err(format!("gains file: dt must be positive, got {}", g.dt));
        }
        for name in g.observers.keys() {
            if ObserverKind::from_name(name).is_none() {
                return Err(format!("gains file: unknown observer kind `{}`", name));
            }
        }
        Ok(g)
    }

    /// The gains.json text.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("gains serialise")
    }

    /// The gains of `kind`, if any.
    pub fn entry(&self, kind: ObserverKind) -> Option<&GainEntry> {
        self.observers.get(kind.name())
    }
}

//! The design report: the JSON document `impactobs design --json` prints
//! and the Python `Design.report` holds. One builder, so that the two stay
//! field-for-field the same (tests/python/test_design.py compares them).
//!
//! `{"observer", "dt", "objective", "feasible", "certified",
//! "certificate": {"holds", "margin_t", "max_eig", "p_min_eig",
//! "lcp_p_matrix", "reason", ("gamma")}, "noise": {"sigma_y", "sigma_f",
//! "model_error"}, "observability": {"rank", "states", "p_matrix"} | null,
//! "gains": {"L1", "L2", ("L3".."L6"), "P"} | null, "stability", "tuning",
//! "mu", "friction_channels"}`; matrices as row-major nested arrays.

use crate::tune::Tuned;
use crate::{stability, Design, DesignOptions, Outcome};
use impactobs_core::analysis::{self, Observability, PMatrixTest};
use impactobs_core::observer::{Gains, ObserverKind};
use impactobs_core::DiscreteLcs;
use nalgebra::DMatrix;
use serde_json::{json, Value};

/// Largest window size (outputs or constraints) × states for which the
/// deadbeat-window observability analysis (6.16)–(6.24) runs: its
/// matrices are (p·2n) × (m·2n) and larger, and the P-matrix test of an
/// (m·2n)-square matrix; beyond this they take GBs and minutes (a 200-DOF
/// model with 200 constraints: 80000-square).
pub const OBSERVABILITY_WINDOW_MAX: usize = 2000;

/// The observability analysis of the report, or why there is none (the
/// window is above [`OBSERVABILITY_WINDOW_MAX`], or the analysis failed):
/// the report then says `"observability": null`.
pub fn observability_if_small(lcs: &DiscreteLcs) -> Result<Observability, String> {
    let w = lcs.g.nrows().max(lcs.b.ncols()) * lcs.states();
    if w > OBSERVABILITY_WINDOW_MAX {
        return Err(format!(
            "observability analysis skipped: its window matrices would have {} rows (limit {}); \"observability\" is null",
            w, OBSERVABILITY_WINDOW_MAX
        ));
    }
    analysis::observability(lcs).map_err(|e| format!("observability analysis failed: {}; \"observability\" is null", e))
}

/// The names of a kind's gains in the report, in order (P not included).
pub fn gain_names(kind: ObserverKind) -> &'static [&'static str] {
    if kind == ObserverKind::ExtendedPassivity {
        &["L1", "L2", "L3", "L4", "L5", "L6"]
    } else {
        &["L1", "L2"]
    }
}

/// The gains of `kind` with their report names, in order (P not included).
pub fn named_gains(kind: ObserverKind, g: &Gains) -> impl Iterator<Item = (&'static str, &DMatrix<f64>)> {
    gain_names(kind).iter().map(move |&name| {
        let m = match name {
            "L1" => &g.l1,
            "L2" => &g.l2,
            "L3" => &g.l3,
            "L4" => &g.l4,
            "L5" => &g.l5,
            _ => &g.l6,
        };
        (name, m)
    })
}

/// Where tuned noise levels came from (`design --tune-from`).
pub struct TuningSource<'a> {
    /// The recorded run, as the user named it.
    pub from: &'a str,
    /// What the tuning chose.
    pub tuned: &'a Tuned,
}

/// Everything the report is made of.
pub struct DesignReport<'a> {
    /// The design (its kind and dt are the report's).
    pub design: &'a Design,
    /// The options it ran with (objective, noise levels, μ when no gains).
    pub opts: &'a DesignOptions,
    /// The LCS it was designed for (its friction channels are reported).
    pub lcs: &'a DiscreteLcs,
    /// The observability analysis of the frictionless LCS, if made.
    pub observability: Option<&'a Observability>,
    /// The noise levels' tuning, if they were tuned.
    pub tuning: Option<TuningSource<'a>>,
}

fn rows(m: &DMatrix<f64>) -> Value {
    Value::Array((0..m.nrows()).map(|i| json!(m.row(i).iter().copied().collect::<Vec<f64>>())).collect())
}

impl DesignReport<'_> {
    /// The report as JSON (keys as in the module docs).
    pub fn to_json(&self) -> Value {
        let (d, opts) = (self.design, self.opts);
        let feasible = d.outcome == Outcome::Feasible;
        let certified = d.certified();
        let gains = match (&d.gains, feasible) {
            (Some(g), true) => {
                let mut m: serde_json::Map<String, Value> = named_gains(d.kind, g).map(|(n, x)| (n.to_string(), rows(x))).collect();
                m.insert("P".into(), if certified { rows(&g.p) } else { Value::Null });
                Value::Object(m)
            }
            _ => Value::Null,
        };
        let mut certificate = json!({
            "holds": certified,
            "margin_t": if d.margin_t.is_finite() { json!(d.margin_t) } else { Value::Null },
            "max_eig": d.certificate.as_ref().filter(|c| c.max_eig.is_finite()).map(|c| c.max_eig),
            "p_min_eig": d.certificate.as_ref().filter(|c| c.p_min_eig.is_finite()).map(|c| c.p_min_eig),
            "lcp_p_matrix": d.certificate.as_ref().map(|c| c.lcp_p_matrix),
            "reason": if certified { None } else { d.note.clone().or_else(|| d.certificate.as_ref().and_then(|c| c.reason.clone())) },
        });
        if let Some(gamma) = d.gamma {
            certificate["gamma"] = json!(gamma);
        }
        json!({
            "observer": d.kind.name(),
            "dt": d.dt,
            "objective": opts.objective.name(),
            "feasible": feasible,
            "certified": certified,
            "certificate": certificate,
            "noise": {"sigma_y": opts.noise.sigma_y, "sigma_f": opts.noise.sigma_f, "model_error": opts.noise.model_error},
            "observability": self.observability.map(|obs| json!({
                "rank": obs.rank,
                "states": obs.states,
                "p_matrix": obs.p_matrix == PMatrixTest::Yes,
            })),
            "gains": gains,
            "stability": stability_json(d),
            "tuning": self.tuning.as_ref().map(|t| json!({
                "from": t.from,
                "method": t.tuned.rule.name(),
                "samples": t.tuned.samples,
                "model_error": t.tuned.noise.model_error,
                "nis": t.tuned.nis,
                "nll_per_sample": t.tuned.nll,
                "candidates": t.tuned.candidates.len(),
            })),
            "mu": d.gains.as_ref().map(|g| g.mu).unwrap_or(opts.mu),
            "friction_channels": self.lcs.friction(),
        })
    }
}

/// How the gains are known not to diverge: the (6.40) certificate, the
/// mode-wise test of [`stability`], or neither (refused or none).
fn stability_json(d: &Design) -> Value {
    if d.certified() {
        return json!({"test": "certificate (6.40)", "stable": true});
    }
    match &d.stability {
        Some(st) => json!({
            "test": "mode-wise spectral radius of the error maps (docs/divergence.md)",
            "stable": st.stable,
            "max_spectral_radius": st.modes.max_spectral_radius,
            "worst_mode_active_channels": stability::mode_channels(st.modes.worst_mode, 32),
            "modes": st.modes.spectral_radius.iter().map(|(m, r)| json!({"active": stability::mode_channels(*m, 32), "spectral_radius": r})).collect::<Vec<_>>(),
            "common_lyapunov": st.common_lyapunov,
            "along_the_run": st.run.map(|rg| json!({
                "exponent_per_step": rg.exponent,
                "steps": rg.steps,
                "expanding_fraction": rg.expanding_fraction,
                "halving_time": if rg.halving_time().is_finite() { json!(rg.halving_time()) } else { Value::Null },
                "holds": rg.holds(),
            })),
            "reason": st.reason,
        }),
        None => Value::Null,
    }
}

//! Default gains for an observer FMU (feature `design`): Tanwani gains of
//! the seed's §7.3 and, for each passivity-type observer whose LMI is
//! feasible for the model's measurement, gains designed with the core's
//! SDP and checked with the independent eigenvalue certificate.

use crate::gains::{GainEntry, GainsFile};
use impactobs_core::analysis;
use impactobs_design::{self as design, DesignOptions, Outcome};
use impactobs_core::lcs::DiscreteLcs;
use impactobs_core::observer::{ObserverConfig, ObserverKind, DEFAULT_CONTACT_THRESHOLD};
use impactobs_core::Model;

/// True if y = q exactly (G = [I 0]), what the Tanwani observers read.
pub fn measures_all_positions(model: &Model) -> bool {
    let n = model.dof();
    model.num_outputs() == n
        && (0..n).all(|i| (0..2 * n).all(|j| model.output[(i, j)] == if i == j { 1.0 } else { 0.0 }))
}

/// Designs and certifies the gains of one passivity-type observer.
pub fn passivity_entry(model: &Model, lcs: &DiscreteLcs, kind: ObserverKind) -> GainEntry {
    let note = |s: String| GainEntry { certified: false, note: Some(s), ..Default::default() };
    if kind == ObserverKind::ExtendedPassivity && !model.output_is_position_only() {
        return note("the extended observer needs an output of positions only".into());
    }
    let d = match design::design(lcs, kind, &DesignOptions::default()) {
        Ok(d) => d,
        Err(e) => return note(e.to_string()),
    };
    match (d.outcome, d.gains) {
        (Outcome::Feasible, Some(g)) => {
            let cert = analysis::certify(lcs, kind, &g);
            if cert.holds {
                GainEntry::from_gains(kind, model, &g, true)
            } else {
                note(format!("designed gains failed the certificate check: {}", cert.reason.unwrap_or_default()))
            }
        }
        (Outcome::Infeasible, _) => note(format!("LMI infeasible for this model's measurement at dt = {}", lcs.dt)),
        (_, _) => note(format!(
            "LMI undetermined at dt = {} ({}{})",
            lcs.dt,
            d.solver_status.join(", "),
            d.note.map(|n| format!(": {}", n)).unwrap_or_default()
        )),
    }
}

/// The gains file for `model` at `dt`.
pub fn default_gains(model: &Model, dt: f64, default_observer: Option<ObserverKind>) -> GainsFile {
    let lcs = DiscreteLcs::new(model, dt);
    let mut file = GainsFile::empty(dt, ObserverKind::Simulation, DEFAULT_CONTACT_THRESHOLD);
    for kind in [ObserverKind::TanwaniReduced, ObserverKind::TanwaniFull] {
        let cfg = ObserverConfig::new(model, kind, dt);
        file.observers.insert(kind.name().into(), GainEntry::from_gains(kind, model, &cfg.gains, false));
    }
    for kind in [ObserverKind::Passivity, ObserverKind::ExtendedPassivity] {
        file.observers.insert(kind.name().into(), passivity_entry(model, &lcs, kind));
    }
    let certified = |k: ObserverKind| file.entry(k).map(|e| e.certified).unwrap_or(false);
    // Tanwani (reduced) first where it applies: it had the smallest velocity
    // error in the seed's Table 7.2 and in our noisy virtual experiment,
    // where the passivity-type observers amplify noise (Remark 7.1).
    let chosen = default_observer.unwrap_or_else(|| {
        if measures_all_positions(model) {
            ObserverKind::TanwaniReduced
        } else if certified(ObserverKind::ExtendedPassivity) {
            ObserverKind::ExtendedPassivity
        } else if certified(ObserverKind::Passivity) {
            ObserverKind::Passivity
        } else {
            ObserverKind::Simulation
        }
    });
    file.default_observer = chosen.name().into();
    file
}


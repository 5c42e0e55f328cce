//! Default gains for an observer FMU, embedded at bundle time: Tanwani gains of
//! the seed's §7.3 and, for each passivity-type observer whose LMI is
//! feasible for the model's measurement, gains designed with the core's
//! SDP and checked with the independent eigenvalue certificate.

use impactobs_model_description::gains::{GainEntry, GainsFile};
use impactobs_core::analysis;
use crate::{self as design, DesignOptions, Outcome};
use impactobs_core::observer::{ObserverConfig, ObserverKind, DEFAULT_CONTACT_THRESHOLD};
use impactobs_core::Model;

/// True if y = q exactly (G = [I 0]), what the Tanwani observers read.
pub fn measures_all_positions(model: &Model) -> bool {
    let n = model.dof();
    model.num_outputs() == n
        && (0..n).all(|i| (0..2 * n).all(|j| model.output[(i, j)] == if i == j { 1.0 } else { 0.0 }))
}

/// Designs the gains of one passivity-type observer with `opts` at `dt`, as
/// `impactobs design` does (`design_for_model`: the model's friction
/// contacts as LCS channels where that LMI is feasible, else without
/// them), and re-checks a certificate independently on the LCS they were
/// designed on. LMI objectives give certified gains or none; Kalman gains
/// are embedded either way, with P only when certified (`certified` and
/// `objective` record which).
pub fn passivity_entry(model: &Model, dt: f64, kind: ObserverKind, opts: &DesignOptions) -> GainEntry {
    let objective = Some(opts.objective.name().to_string());
    let note = |s: String| GainEntry { certified: false, note: Some(s), objective: objective.clone(), ..Default::default() };
    if kind == ObserverKind::ExtendedPassivity && !model.output_is_position_only() {
        return note("the extended observer needs an output of positions only".into());
    }
    let (d, lcs) = match design::design_for_model(model, dt, kind, opts) {
        Ok(r) => r,
        Err(e) => return note(e.to_string()),
    };
    let lcs = &lcs;
    let certified = d.certified();
    match (d.outcome, d.gains) {
        (Outcome::Feasible, Some(g)) if certified => {
            let cert = analysis::certify(lcs, kind, &g);
            if cert.holds {
                GainEntry { objective, ..GainEntry::from_gains(kind, model, &g, true) }
            } else {
                note(format!("designed gains failed the certificate check: {}", cert.reason.unwrap_or_default()))
            }
        }
        (Outcome::Feasible, Some(g)) => GainEntry {
            objective,
            P: None,
            note: d.note,
            ..GainEntry::from_gains(kind, model, &g, false)
        },
        (Outcome::Infeasible, _) => note(format!("LMI infeasible for this model's measurement at dt = {}", impactobs_core::num(lcs.dt))),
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
    default_gains_with(model, dt, default_observer, &DesignOptions::default())
}

/// [`default_gains`] with the passivity-type gains designed by `opts`.
pub fn default_gains_with(model: &Model, dt: f64, default_observer: Option<ObserverKind>, opts: &DesignOptions) -> GainsFile {
    let mut file = GainsFile::empty(dt, ObserverKind::Simulation, DEFAULT_CONTACT_THRESHOLD);
    for kind in [ObserverKind::TanwaniReduced, ObserverKind::TanwaniFull] {
        let cfg = ObserverConfig::new(model, kind, dt);
        file.observers.insert(kind.name().into(), GainEntry::from_gains(kind, model, &cfg.gains, false));
    }
    for kind in [ObserverKind::Passivity, ObserverKind::ExtendedPassivity] {
        file.observers.insert(kind.name().into(), passivity_entry(model, dt, kind, opts));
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


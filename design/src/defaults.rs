//! Default gains for an observer FMU, embedded at bundle time: Tanwani gains of
//! the seed's §7.3 and, for each passivity-type observer whose LMI is
//! feasible for the model's measurement, gains designed with the core's
//! SDP and checked with the independent eigenvalue certificate.

use impactobs_model_description::gains::{GainEntry, GainsFile};
use impactobs_core::analysis;
use crate::{self as design, Design, DesignError, DesignOptions, NoiseLevels, Objective, Outcome};
use impactobs_core::lcs::DiscreteLcs;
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
pub fn passivity_entry(model: &Model, dt: f64, kind: ObserverKind, opts: &Objectives) -> GainEntry {
    let note = |o: Objective, s: String| GainEntry { certified: false, note: Some(s), objective: Some(o.name().to_string()), ..Default::default() };
    let first = match opts {
        Objectives::Named(o) => o.objective,
        Objectives::Default(_) => DEFAULT_OBJECTIVE,
    };
    if kind == ObserverKind::ExtendedPassivity && !model.output_is_position_only() {
        return note(first, "the extended observer needs an output of positions only".into());
    }
    let designed = match opts {
        Objectives::Named(o) => design::design_for_model(model, dt, kind, o).map(|(d, l)| (d, l, None)),
        Objectives::Default(noise) => default_design(model, dt, kind, noise),
    };
    let (d, lcs, fallback) = match designed {
        Ok(r) => r,
        Err(e) => return note(first, e.to_string()),
    };
    let kalman_level = (d.objective == Objective::Kalman).then_some(d_noise(opts).model_error);
    let mut entry = entry_of_design(model, kind, d, &lcs);
    if entry.L1.is_some() {
        entry.model_error = kalman_level;
    }
    if let Some(why) = fallback {
        entry.note = Some(match entry.note.take() {
            Some(n) => format!("{}; {}", why, n),
            None => why,
        });
    }
    entry
}

/// σ_w of a Kalman design that names none: [`NoiseLevels::default`]'s
/// 0.3 N where the output measures every position, else the least level
/// of the tuner's grid (`tune::TuneOptions`), the rule `tune_noise`
/// follows with partial measurement (docs/tuning.md, "Partial measurement").
pub fn default_model_error(model: &Model) -> f64 {
    if crate::tune::measures_fewer_positions_than_dofs(model) {
        crate::tune::TuneOptions::default().model_error_range.0
    } else {
        NoiseLevels::default().model_error
    }
}

/// The noise levels a design by `opts` uses.
fn d_noise(opts: &Objectives) -> NoiseLevels {
    match opts {
        Objectives::Named(o) => o.noise,
        Objectives::Default(n) => *n,
    }
}

/// The objective of a design that names none ([`default_design`]).
pub const DEFAULT_OBJECTIVE: Objective = Objective::Kalman;

/// Which gains to design: the objective the user named, or the default
/// ([`default_design`]) with these noise levels.
#[derive(Clone, Copy, Debug)]
pub enum Objectives {
    /// The objective (and noise levels) the user named.
    Named(DesignOptions),
    /// [`default_design`] with these noise levels.
    Default(NoiseLevels),
}

/// The design a user gets who names no objective (the FMU bundle, the LCM
/// node, `make demo`): Kalman gains for `noise` — the design that measures
/// best on the chapter-7 experiment (docs/comparison.md) — with the
/// model's friction contacts where that works; they are certified by
/// (6.40) or accepted by the contact-mode test (crate::stability), else
/// refused, and then the certified small-gains design is returned instead,
/// with the reason (third value).
pub fn default_design(model: &Model, dt: f64, kind: ObserverKind, noise: &NoiseLevels) -> Result<(Design, DiscreteLcs, Option<String>), DesignError> {
    let kalman = DesignOptions { objective: DEFAULT_OBJECTIVE, noise: *noise, ..DesignOptions::default() };
    let (d, lcs) = design::design_for_model(model, dt, kind, &kalman)?;
    if d.feasible() && d.gains.is_some() {
        return Ok((d, lcs, None));
    }
    let why = d.note.clone().unwrap_or_else(|| format!("outcome {:?}", d.outcome));
    let small = DesignOptions { objective: Objective::SmallGains, ..kalman };
    let (d, lcs) = design::design_for_model(model, dt, kind, &small)?;
    Ok((d, lcs, Some(format!("kalman gains refused ({}); small-gains design instead", why))))
}

/// The gains entry of a finished design: certified gains re-checked on the
/// LCS they were designed on, Kalman gains without P, or why there are none.
fn entry_of_design(model: &Model, kind: ObserverKind, d: Design, lcs: &DiscreteLcs) -> GainEntry {
    let objective = Some(d.objective.name().to_string());
    let note = |s: String| GainEntry { certified: false, note: Some(s), objective: objective.clone(), ..Default::default() };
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

/// The gains file for `model` at `dt`, passivity-type gains by [`default_design`].
pub fn default_gains(model: &Model, dt: f64, default_observer: Option<ObserverKind>) -> GainsFile {
    default_gains_with(model, dt, default_observer, &Objectives::Default(NoiseLevels::default()))
}

/// [`default_gains`] with the passivity-type gains designed by `opts`.
pub fn default_gains_with(model: &Model, dt: f64, default_observer: Option<ObserverKind>, opts: &Objectives) -> GainsFile {
    let mut file = GainsFile::empty(dt, ObserverKind::Simulation, DEFAULT_CONTACT_THRESHOLD);
    for kind in [ObserverKind::TanwaniReduced, ObserverKind::TanwaniFull] {
        let cfg = ObserverConfig::new(model, kind, dt);
        file.observers.insert(kind.name().into(), GainEntry::from_gains(kind, model, &cfg.gains, false));
    }
    for kind in [ObserverKind::Passivity, ObserverKind::ExtendedPassivity] {
        file.observers.insert(kind.name().into(), passivity_entry(model, dt, kind, opts));
    }
    // Gains are embedded only when certified or, without P, accepted by
    // the contact-mode test: either way the observer runs.
    let certified = |k: ObserverKind| file.entry(k).map(|e| e.certified || e.L1.is_some()).unwrap_or(false);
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


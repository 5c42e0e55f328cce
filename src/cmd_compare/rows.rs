//! What one observer run is called and what it gave.

use impactobs_core::metrics::ErrorSummary;
use impactobs_core::observer::ObserverKind;
use impactobs_design::Objective;

/// One observer at one Δt (and one gain design for the passivity type).
#[derive(Clone, Copy, Debug)]
pub struct Job {
    pub kind: ObserverKind,
    pub objective: Option<Objective>,
    pub dt: f64,
}

impl Job {
    /// File-name stem of the job's dumped estimates.
    pub fn stem(&self) -> String {
        format!("estimates_{}{}_dt{:e}", self.kind.name(), self.objective.map(|o| format!("_{}", o.name())).unwrap_or_default(), self.dt)
    }
}

/// A finished run.
pub struct Row {
    pub job: Job,
    /// (7.6)–(7.7) over the whole run.
    pub summary: ErrorSummary,
    /// The same over t >= TRANSIENT_END.
    pub after: ErrorSummary,
    pub offset: i32,
    pub certified: Option<bool>,
    /// Restarts of the observer's divergence guard (0 without a guard).
    pub resets: u64,
}

/// A job refused (design, observer conditions) or diverged, with the reason.
pub struct NotRun {
    pub job: Job,
    pub reason: String,
}

/// The rows `--observers` asks for: (kind, objective or every objective).
/// Empty: every row. Open-loop simulation is always in.
pub struct Selection(Vec<(ObserverKind, Option<Objective>)>);

impl Selection {
    pub fn parse(names: &[String]) -> Result<Selection, String> {
        let kinds: Vec<&str> = ObserverKind::ALL.iter().map(|k| k.name()).collect();
        let mut out = Vec::new();
        for entry in names {
            let entry = entry.trim();
            let (kind, objective) = match entry.split_once(':') {
                Some((k, o)) => (k, Some(o)),
                None => (entry, None),
            };
            let kind = ObserverKind::from_name(kind)
                .ok_or_else(|| format!("--observers: `{}` is not an observer; one of {} (passivity types also KIND:OBJECTIVE)", kind, kinds.join(", ")))?;
            let objective = match objective {
                None => None,
                Some(o) if kind.is_passivity_type() => Some(Objective::from_name(o).ok_or_else(|| {
                    format!("--observers: `{}` is not a gain design of {}; one of small-gains, feasibility, kalman, robust", o, kind.name())
                })?),
                Some(o) => return Err(format!("--observers: {} has no gain designs, so `{}:{}` names nothing", kind.name(), kind.name(), o)),
            };
            out.push((kind, objective));
        }
        Ok(Selection(out))
    }

    pub fn wants(&self, kind: ObserverKind, objective: Option<Objective>) -> bool {
        self.0.is_empty()
            || kind == ObserverKind::Simulation
            || self.0.iter().any(|&(k, o)| k == kind && (o.is_none() || o == objective))
    }
}

pub fn is_chapter6(kind: ObserverKind) -> bool {
    kind.is_passivity_type() || kind == ObserverKind::Deadbeat
}

/// The seed's Table 7.2 (measured on the real setup): e_q^rel, e_u^rel (%),
/// e_q (mm), e_u (m/s).
pub fn seed_table(kind: ObserverKind) -> Option<[f64; 4]> {
    match kind {
        ObserverKind::BaumannLeine => Some([4.8, 4.2, 0.9005, 0.0489]),
        ObserverKind::TanwaniReduced => Some([0.0, 1.8, 0.0, 0.0210]),
        ObserverKind::TanwaniFull => Some([0.5, 2.0, 0.0838, 0.0228]),
        ObserverKind::Simulation => Some([26.4, 23.7, 4.9639, 0.2749]),
        _ => None,
    }
}

pub fn title(kind: ObserverKind) -> &'static str {
    match kind {
        ObserverKind::BaumannLeine => "Baumann & Leine",
        ObserverKind::TanwaniReduced => "Tanwani (reduced)",
        ObserverKind::TanwaniFull => "Tanwani (full)",
        ObserverKind::Simulation => "Simulation",
        ObserverKind::Passivity => "Passivity",
        ObserverKind::ExtendedPassivity => "Ext. passivity",
        ObserverKind::Deadbeat => "Deadbeat",
    }
}

pub fn estimates(kind: ObserverKind) -> &'static [&'static str] {
    match kind {
        ObserverKind::TanwaniReduced => &["u"],
        _ => &["q", "u"],
    }
}

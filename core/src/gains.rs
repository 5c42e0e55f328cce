//! The observer kinds and their gains: the vocabulary the observers, the
//! analysis (certificates) and the design crate share. A leaf module: it
//! imports nothing from the crate, so every layer above may use it.

use nalgebra::DMatrix;
use std::fmt;

/// The observer kinds; the numbers are the FMU's `observer` parameter and
/// the names are used by the CLI, the LCM node and table.json.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ObserverKind {
    /// Open-loop simulation of the nominal model (no output injection).
    Simulation = 0,
    /// Baumann & Leine: simulation switched by measured contact flags.
    BaumannLeine = 1,
    /// Tanwani et al., reduced order (7.4): measured positions, estimated velocities.
    TanwaniReduced = 2,
    /// Tanwani et al., full order (7.5), (5.26).
    TanwaniFull = 3,
    /// Passivity-based Luenberger observer (6.34).
    Passivity = 4,
    /// Extended passivity-based observer (6.42)–(6.45).
    ExtendedPassivity = 5,
    /// Moving-window deadbeat observer (6.26)–(6.27).
    Deadbeat = 6,
}

impl ObserverKind {
    /// Every kind, in the order of their numbers.
    pub const ALL: [ObserverKind; 7] = [
        ObserverKind::Simulation,
        ObserverKind::BaumannLeine,
        ObserverKind::TanwaniReduced,
        ObserverKind::TanwaniFull,
        ObserverKind::Passivity,
        ObserverKind::ExtendedPassivity,
        ObserverKind::Deadbeat,
    ];

    /// The name used by the CLI, the LCM node and table.json.
    pub fn name(self) -> &'static str {
        match self {
            ObserverKind::Simulation => "simulation",
            ObserverKind::BaumannLeine => "baumann-leine",
            ObserverKind::TanwaniReduced => "tanwani-reduced",
            ObserverKind::TanwaniFull => "tanwani-full",
            ObserverKind::Passivity => "passivity",
            ObserverKind::ExtendedPassivity => "extended-passivity",
            ObserverKind::Deadbeat => "deadbeat",
        }
    }

    /// The kind with this [`name`](Self::name), if any.
    pub fn from_name(s: &str) -> Option<ObserverKind> {
        ObserverKind::ALL.iter().copied().find(|k| k.name() == s)
    }

    /// The kind with this number (the FMU's `observer` parameter), if any.
    pub fn from_index(i: i64) -> Option<ObserverKind> {
        ObserverKind::ALL.iter().copied().find(|k| *k as i64 == i)
    }

    /// Measured signals the observer reads, as in Table 7.2's "Inputs" row:
    /// "f", "q"/"y" (outputs), "chi" (contact flags).
    pub fn inputs(self) -> &'static [&'static str] {
        match self {
            ObserverKind::Simulation => &["f"],
            ObserverKind::BaumannLeine => &["f", "chi"],
            ObserverKind::TanwaniReduced | ObserverKind::TanwaniFull => &["f", "q"],
            ObserverKind::Passivity | ObserverKind::ExtendedPassivity | ObserverKind::Deadbeat => &["f", "y"],
        }
    }

    /// True for the observers whose gains come from an LMI certificate.
    pub fn is_passivity_type(self) -> bool {
        matches!(self, ObserverKind::Passivity | ObserverKind::ExtendedPassivity)
    }
}

impl fmt::Display for ObserverKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Observer gains. Unused entries stay empty (0×0).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Gains {
    /// Scalar gain L of the Tanwani observers (7.4), (7.5).
    pub l: f64,
    /// Tanwani full: L1 (n×n, SPD) and L2 (n×n, SPD) of (5.26).
    /// Passivity (6.34): L1 (2n×p), L2 (m×p); extended (6.42): L1..L6.
    pub l1: DMatrix<f64>,
    /// See `l1`.
    pub l2: DMatrix<f64>,
    /// Extended passivity observer (6.42): L3, L5 (2n×p) and L4, L6 (one row
    /// per constraint, plus one per friction contact for friction gains, ×p).
    pub l3: DMatrix<f64>,
    /// See `l3`.
    pub l4: DMatrix<f64>,
    /// See `l3`.
    pub l5: DMatrix<f64>,
    /// See `l3`.
    pub l6: DMatrix<f64>,
    /// Certificate P of (6.40) for the passivity-type observers (2n×2n).
    pub p: DMatrix<f64>,
    /// Decay rate μ used with P in (6.40).
    pub mu: f64,
}

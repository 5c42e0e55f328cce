//! The gain parameters each observer kind reads and their sizes: the one
//! shape both the gains file (gains.rs) and the variable layout (layout.rs)
//! follow. A leaf: it uses only the core.

use impactobs_core::observer::{Gains, ObserverKind};
use impactobs_core::Model;
use nalgebra::DMatrix;

/// Gain entries of [`Gains`] as FMU parameters.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GainField {
    /// Tanwani output gain L (7.4), (7.5).
    L,
    /// L1: Tanwani full (7.5), passivity (6.34), (6.42).
    L1,
    /// L2: Tanwani full (7.5), passivity (6.34), (6.42).
    L2,
    /// L3 of the extended observer (6.42).
    L3,
    /// L4 of the extended observer (6.42).
    L4,
    /// L5 of the extended observer (6.42).
    L5,
    /// L6 of the extended observer (6.42).
    L6,
    /// Certificate P of (6.40).
    P,
    /// μ of (6.40).
    Mu,
}

impl GainField {
    /// Name in parameter names (`passivity.L1[1,1]`) and gains.json.
    pub fn name(self) -> &'static str {
        match self {
            GainField::L => "L",
            GainField::L1 => "L1",
            GainField::L2 => "L2",
            GainField::L3 => "L3",
            GainField::L4 => "L4",
            GainField::L5 => "L5",
            GainField::L6 => "L6",
            GainField::P => "P",
            GainField::Mu => "mu",
        }
    }

    /// The matrix of `g` this field is (None for the scalars L and μ).
    pub fn matrix(self, g: &Gains) -> Option<&DMatrix<f64>> {
        match self {
            GainField::L1 => Some(&g.l1),
            GainField::L2 => Some(&g.l2),
            GainField::L3 => Some(&g.l3),
            GainField::L4 => Some(&g.l4),
            GainField::L5 => Some(&g.l5),
            GainField::L6 => Some(&g.l6),
            GainField::P => Some(&g.p),
            GainField::L | GainField::Mu => None,
        }
    }

    /// As [`GainField::matrix`], for writing.
    pub fn matrix_mut(self, g: &mut Gains) -> Option<&mut DMatrix<f64>> {
        match self {
            GainField::L1 => Some(&mut g.l1),
            GainField::L2 => Some(&mut g.l2),
            GainField::L3 => Some(&mut g.l3),
            GainField::L4 => Some(&mut g.l4),
            GainField::L5 => Some(&mut g.l5),
            GainField::L6 => Some(&mut g.l6),
            GainField::P => Some(&mut g.p),
            GainField::L | GainField::Mu => None,
        }
    }
}

/// LCS channels the passivity-type gains of `model` were designed on, from
/// the row count of their L2: m + nf when it says the model's friction
/// contacts were channels (`DiscreteLcs::with_friction`), else m. The rule
/// of `DiscreteLcs::for_gains`, which builds the LCS the observer runs and
/// is certified on.
pub fn lcs_channels(model: &Model, l2_rows: usize) -> usize {
    let (m, nf) = (model.num_constraints(), model.num_friction());
    if impactobs_core::lcs::DiscreteLcs::gains_use_friction(model, l2_rows) {
        m + nf
    } else {
        m
    }
}

/// The gains an observer kind reads, with their sizes for `model`
/// (scalars are 1×1): Tanwani L = L·I (7.4); Tanwani full L, L1, L2 (7.5);
/// passivity L1 (2n×p), L2 (c×p), certificate P (2n×2n) and μ of (6.40);
/// extended: L̄1 = (L1 L3 L5), L̄2 = (L2 L4 L6) of (6.42)–(6.45). c is the
/// number of LCS channels the gains were designed on ([`lcs_channels`]).
pub fn gain_shape(kind: ObserverKind, model: &Model, channels: usize) -> Vec<(GainField, usize, usize)> {
    let (n, m, p) = (model.dof(), channels, model.num_outputs());
    use GainField::*;
    match kind {
        ObserverKind::Simulation | ObserverKind::BaumannLeine | ObserverKind::Deadbeat => vec![],
        ObserverKind::TanwaniReduced => vec![(L, 1, 1)],
        ObserverKind::TanwaniFull => vec![(L, 1, 1), (L1, n, n), (L2, n, n)],
        ObserverKind::Passivity => vec![(L1, 2 * n, p), (L2, m, p), (P, 2 * n, 2 * n), (Mu, 1, 1)],
        ObserverKind::ExtendedPassivity => vec![
            (L1, 2 * n, p),
            (L2, m, p),
            (L3, 2 * n, p),
            (L4, m, p),
            (L5, 2 * n, p),
            (L6, m, p),
            (P, 2 * n, 2 * n),
            (Mu, 1, 1),
        ],
    }
}

/// Prefix of a kind's gain parameters (`passivity.L1[1,1]`).
pub fn gain_prefix(kind: ObserverKind) -> String {
    kind.name().replace('-', "_")
}

//! The contact-mode error maps of the chapter-6 observers and their
//! spectral radii (docs/divergence.md): for the same model and no noise the
//! error obeys x̃_{k+1} ∈ conv{A_α x̃_k},
//! A_α = A_cl − B_cl E_α D̄_αα⁻¹ E_αᵀ C_cl over the active sets α.
//! ρ(A_α) ≤ 1 for every α is the documented stability test for gains
//! that (6.40) does not certify. Plain nalgebra with bounded iteration, so
//! the FMU re-runs it for its current parameters.

use super::certificate::{error_dynamics, ErrorDynamics};
use crate::gains::{Gains, ObserverKind};
use crate::lcs::DiscreteLcs;
use nalgebra::DMatrix;

/// Most channels the test enumerates (2^k modes).
pub const MAX_MODE_CHANNELS: usize = 10;

/// A mode map with ρ ≤ 1 + this counts as not expanding (a neutral mode:
/// both friction contacts sticking freeze an unmeasured position error).
pub const NEUTRAL_TOL: f64 = 1e-9;

/// The active channels of mode `mask` as a list.
pub fn mode_channels(mask: u32, channels: usize) -> Vec<usize> {
    (0..channels).filter(|i| mask >> i & 1 == 1).collect()
}

/// Friction percussions within this fraction of their bound count as
/// sliding, not sticking, in [`active_mode`].
pub const STICK_TOL: f64 = 1e-9;

/// The contact mode (bit i: channel i active) of a percussion vector w:
/// a stop with w_i > 0, a friction contact with |w_t| below its bound
/// (sticking). `w` lists the `normal` percussions, then the friction ones.
pub fn active_mode(w: &[f64], normal: usize, friction_bound: &[f64]) -> u32 {
    let mut mask = 0u32;
    for (i, &wi) in w.iter().take(normal.min(32)).enumerate() {
        if wi > 0.0 {
            mask |= 1 << i;
        }
    }
    for (j, (&wt, &c)) in w.iter().skip(normal).zip(friction_bound).enumerate() {
        if normal + j < 32 && wt.abs() < c * (1.0 - STICK_TOL) {
            mask |= 1 << (normal + j);
        }
    }
    mask
}

/// A_α for every mode; active sets whose principal block of D̄ is singular
/// are left out (returned second).
pub fn mode_maps(err: &ErrorDynamics) -> Result<(Vec<(u32, DMatrix<f64>)>, Vec<u32>), String> {
    let m = err.d_cl.nrows();
    if m > MAX_MODE_CHANNELS {
        return Err(format!("{} contact channels: 2^{} modes is too many for the mode-wise test (at most {})", m, m, MAX_MODE_CHANNELS));
    }
    let mut out = Vec::with_capacity(1 << m);
    let mut skipped = Vec::new();
    for mask in 0..(1u32 << m) {
        let act = mode_channels(mask, m);
        let mut a = err.a_cl.clone();
        if !act.is_empty() {
            let k = act.len();
            let daa = DMatrix::from_fn(k, k, |i, j| err.d_cl[(act[i], act[j])]);
            let ca = DMatrix::from_fn(k, err.c_cl.ncols(), |i, j| err.c_cl[(act[i], j)]);
            let ba = DMatrix::from_fn(err.b_cl.nrows(), k, |i, j| err.b_cl[(i, act[j])]);
            let sv = crate::linalg::bounded_singular_values(&daa).map_err(|e| format!("contact mode {}: the principal block of D̄: {}", mask, e))?;
            if !(sv.min() > 1e-12 * sv.max()) {
                // Dependent channels (a stop and a friction contact on the
                // same direction): no piece of the solution map has this
                // active set; the state update is that of a smaller one.
                skipped.push(mask);
                continue;
            }
            let sol = daa.lu().solve(&ca).ok_or("singular principal block of D̄")?;
            a -= ba * sol;
        }
        out.push((mask, a));
    }
    if out.is_empty() {
        return Err("no contact mode with a regular principal block of D̄".into());
    }
    Ok((out, skipped))
}

/// Spectral radius of a square finite matrix (bounded iteration: an error,
/// never a hang).
pub fn spectral_radius(a: &DMatrix<f64>) -> Result<f64, String> {
    crate::linalg::bounded_spectral_radius(a)
}

/// ρ(A_α) of every mode, the worst one, and the skipped active sets.
#[derive(Clone, Debug)]
pub struct ModeRadii {
    /// ρ(A_α) per mode; bit i of the mode means channel i active.
    pub spectral_radius: Vec<(u32, f64)>,
    /// Mode with the largest radius.
    pub worst_mode: u32,
    /// Its radius (a lower bound of the joint spectral radius).
    pub max_spectral_radius: f64,
    /// Active sets left out: their channels are linearly dependent.
    pub modes_skipped: Vec<u32>,
}

impl ModeRadii {
    /// No mode map expands (every ρ(A_α) ≤ 1 + [`NEUTRAL_TOL`]).
    pub fn stable(&self) -> bool {
        self.max_spectral_radius <= 1.0 + NEUTRAL_TOL
    }

    /// Why the test fails, naming the mode (None when it passes).
    pub fn reason(&self, channels: usize) -> Option<String> {
        if self.stable() {
            return None;
        }
        let act = mode_channels(self.worst_mode, channels);
        let which = if act.is_empty() { "free flight".to_string() } else { format!("channels {:?} active", act) };
        Some(format!(
            "the error map of mode {} ({}) has spectral radius {:.6}: the estimate diverges while that mode lasts",
            self.worst_mode, which, self.max_spectral_radius
        ))
    }
}

/// The mode-wise test for `gains` on `lcs`, with the maps it looked at.
pub fn mode_radii(lcs: &DiscreteLcs, kind: ObserverKind, gains: &Gains) -> Result<(ModeRadii, Vec<DMatrix<f64>>), String> {
    let err = error_dynamics(lcs, kind, gains)?;
    let (maps, skipped) = mode_maps(&err)?;
    let mut radii = Vec::with_capacity(maps.len());
    for (m, a) in &maps {
        radii.push((*m, spectral_radius(a)?));
    }
    let (worst_mode, max_rho) = radii.iter().copied().fold((0, 0.0), |acc, (m, r)| if r > acc.1 || r.is_nan() { (m, r) } else { acc });
    let out = ModeRadii { spectral_radius: radii, worst_mode, max_spectral_radius: max_rho, modes_skipped: skipped };
    Ok((out, maps.into_iter().map(|(_, a)| a).collect()))
}

//! Limits checked before any SDP is built: the range of Δt for which the
//! scaled problem of §6.5 is representable in f64 and resolvable by the
//! solver, derived from the model's fastest time scales (issue 10: a
//! subnormal Δt made 1/Δt infinite and the SVD of the output basis panic;
//! a huge one overflowed Δt²·M⁻¹K and the solver ran on); the scale of
//! the constraint channel; the order of the largest LMI block (memory)
//! and the solver's time per SDP.

use crate::error::DesignError;
use impactobs_core::observer::ObserverKind;
use impactobs_core::DiscreteLcs;
use nalgebra::DMatrix;

// ---------------------------------------------------------------------
// Limits checked before any SDP is built (module docs, "Limits").
// ---------------------------------------------------------------------

/// Largest Δt²·‖M⁻¹K‖∞ and Δt·‖M⁻¹D‖∞ the scaled problem may carry: its
/// other data are O(1), and clarabel's tolerances (1e-8) cannot resolve
/// data spread over more than this.
pub const SCALED_RATE_MAX: f64 = 1e8;

/// The extended observer's third output direction is Ḡ_s's component
/// Δt²·(G M⁻¹K, …) + Δt·(…, G M⁻¹D) of size ≈ Δt²‖M⁻¹K‖ + Δt‖M⁻¹D‖,
/// computed as a difference of O(1) rows: below this it is rounding noise.
pub const EXTENDED_DIRECTION_MIN: f64 = 1e4 * f64::EPSILON;

/// Powers of Δt that must stay inside the f64 range (basic, extended):
/// physical gains and P carry Δt^±1 (basic) and up to Δt⁻³ (extended),
/// and the certificate (6.40) multiplies such entries pairwise.
const DT_POWER: [i32; 2] = [4, 8];

/// ‖M⁻¹K‖∞ and ‖M⁻¹D‖∞ (max row sums; upper bounds of the spectral
/// radii, i.e. of the model's fastest rates), read back from the discrete
/// model: A₂₁ = −Δt M⁻¹K, A₂₂ = I − Δt M⁻¹D, (6.9).
fn rates(lcs: &DiscreteLcs) -> (f64, f64) {
    let n = lcs.states() / 2;
    let row_sum = |m: DMatrix<f64>| (0..m.nrows()).map(|i| m.row(i).iter().map(|x| x.abs()).sum::<f64>()).fold(0.0, f64::max);
    let a21 = lcs.a.view((n, 0), (n, n)).into_owned();
    let a22 = lcs.a.view((n, n), (n, n)).into_owned();
    (row_sum(a21) / lcs.dt, row_sum(DMatrix::identity(n, n) - a22) / lcs.dt)
}

/// Δt with Δt^±[`DT_POWER`] inside the f64 range.
fn f64_window(kind: ObserverKind) -> (f64, f64) {
    let pow = DT_POWER[(kind == ObserverKind::ExtendedPassivity) as usize] as f64;
    let lo = f64::MAX.powf(-1.0 / pow);
    (lo, 1.0 / lo)
}

/// The usable range of Δt for a model whose fastest rates are ‖M⁻¹K‖∞ =
/// `rk`, ‖M⁻¹D‖∞ = `rd` (module docs, "Limits"). May be empty (lo > hi)
/// for a badly scaled model.
pub fn usable_dt_range(rk: f64, rd: f64, kind: ObserverKind) -> (f64, f64) {
    let ext = kind == ObserverKind::ExtendedPassivity;
    let (f64_lo, mut hi) = f64_window(kind);
    if rk > 0.0 {
        hi = hi.min((SCALED_RATE_MAX / rk).sqrt());
    }
    if rd > 0.0 {
        hi = hi.min(SCALED_RATE_MAX / rd);
    }
    let mut lo = f64_lo;
    if ext && (rk > 0.0 || rd > 0.0) {
        // rk Δt² + rd Δt = c, stable root.
        let c = EXTENDED_DIRECTION_MIN;
        lo = lo.max(2.0 * c / (rd + (rd * rd + 4.0 * rk * c).sqrt()));
    }
    (lo, hi)
}

/// ‖M⁻¹K‖∞, ‖M⁻¹D‖∞ from the model (∞ if M is not positive definite).
fn model_rates(model: &impactobs_core::Model) -> (f64, f64) {
    let norm = |m: &DMatrix<f64>| (0..m.nrows()).map(|i| m.row(i).iter().map(|x| x.abs()).sum::<f64>()).fold(0.0, f64::max);
    match model.mass.clone().cholesky() {
        Some(chol) => (norm(&chol.solve(&model.stiffness)), norm(&chol.solve(&model.damping))),
        None => (f64::INFINITY, f64::INFINITY),
    }
}

/// The usable Δt range of `model` for `kind`, as `design` checks it
/// (empty, lo > hi, for a badly scaled model).
pub fn model_dt_range(model: &impactobs_core::Model, kind: ObserverKind) -> (f64, f64) {
    let (rk, rd) = model_rates(model);
    usable_dt_range(rk, rd, kind)
}

/// Refuses Δt outside [`usable_dt_range`] and a non-finite discrete model.
pub(crate) fn check_dt(lcs: &DiscreteLcs, kind: ObserverKind) -> Result<(), DesignError> {
    let dt = lcs.dt;
    if !(dt.is_finite() && dt > 0.0) {
        return Err(DesignError::Invalid(format!("dt = {:e} must be a positive number", dt)));
    }
    // Far outside the f64 window the rates read back from A are rounding
    // noise (A₂₂ = I − Δt M⁻¹D rounds to I): decide on the window alone.
    let (flo, fhi) = f64_window(kind);
    if dt < flo || dt > fhi {
        return Err(DesignError::Invalid(format!(
            "dt = {:e} s is outside the range the {} design can represent in f64, {:.3e} s <= dt <= {:.3e} s; \
             the model's time scales narrow it further (design::model_dt_range)",
            dt,
            kind.name(),
            flo,
            fhi
        )));
    }
    let finite = [&lcs.a, &lcs.b, &lcs.c, &lcs.d, &lcs.g].iter().all(|m| m.iter().all(|x| x.is_finite()));
    let (rk, rd) = rates(lcs);
    if !finite || !rk.is_finite() || !rd.is_finite() {
        return Err(DesignError::Invalid(format!(
            "dt = {:e} s: the discrete model (6.9)-(6.13) overflows (non-finite entries); \
             the model is badly scaled or dt far too long",
            dt
        )));
    }
    dt_verdict(rk, rd, kind, dt)
}

/// `design`'s Δt check from the model itself (also where the discrete
/// model at `dt` would overflow): the same refusals, with the range.
pub fn check_model_dt(model: &impactobs_core::Model, kind: ObserverKind, dt: f64) -> Result<(), DesignError> {
    if !(dt.is_finite() && dt > 0.0) {
        return Err(DesignError::Invalid(format!("dt = {:e} must be a positive number", dt)));
    }
    let (rk, rd) = model_rates(model);
    dt_verdict(rk, rd, kind, dt)
}

fn dt_verdict(rk: f64, rd: f64, kind: ObserverKind, dt: f64) -> Result<(), DesignError> {
    if !(rk.is_finite() && rd.is_finite()) {
        return Err(DesignError::Invalid("the model is badly scaled for an LMI design: M^-1 K or M^-1 D overflows".into()));
    }
    let (lo, hi) = usable_dt_range(rk, rd, kind);
    let scales = format!(
        "fastest time scales 1/sqrt(|M^-1 K|) = {:.3e} s, 1/|M^-1 D| = {:.3e} s",
        1.0 / rk.sqrt(),
        1.0 / rd
    );
    if lo > hi {
        return Err(DesignError::Invalid(format!(
            "the model is badly scaled for an LMI design ({}): no dt satisfies both \
             dt^2 |M^-1 K|, dt |M^-1 D| <= {:e} and the f64 range (dt >= {:.3e}); rescale mass, stiffness or damping",
            scales, SCALED_RATE_MAX, lo
        )));
    }
    if dt < lo || dt > hi {
        return Err(DesignError::Invalid(format!(
            "dt = {:e} s is outside the range the {} design can represent, {:.3e} s <= dt <= {:.3e} s ({})",
            dt,
            kind.name(),
            lo,
            hi,
            scales
        )));
    }
    Ok(())
}


/// Bounds on the constraint channel M⁻¹W after a Jacobi scaling by
/// WᵀM⁻¹W: the solver cannot resolve B_s entries spread beyond this.
pub const CHANNEL_SCALE_MAX: f64 = 1e8;

/// Largest order of one independent LMI block that is solved (2·states +
/// constraints for the passivity LMI; plus the disturbance channels for
/// the robust one). clarabel keeps a few dense (k(k+1)/2)² matrices per
/// PSD cone, ≈ 2 GB at k = 125, and an order-81 block (a coupled 20-DOF
/// chain with one stop) takes about a minute (README, "LMI design, n-DOF series").
pub const MAX_LMI_DIM: usize = 125;

/// Wall-time bound per SDP solve (s); running into it gives an
/// undetermined design, never a verdict.
pub const SOLVER_TIME_LIMIT: f64 = 300.0;

/// Rough peak memory (bytes) of clarabel on one PSD cone of order k.
pub fn lmi_memory_estimate(k: usize) -> f64 {
    let d = (k * (k + 1) / 2) as f64;
    4.0 * 8.0 * d * d
}

/// Refuses an LMI whose largest independent block (of `blocks`) has an
/// order above [`MAX_LMI_DIM`], before anything of that size is built.
pub(crate) fn check_lmi_order(order: usize, blocks: usize) -> Result<(), DesignError> {
    if order <= MAX_LMI_DIM {
        return Ok(());
    }
    Err(DesignError::Invalid(format!(
        "the LMI is too large: its largest independent block has order {} ({} block{}), the limit is {} \
         (about 30 coupled degrees of freedom with one constraint, or 25 with a constraint each); \
         the SDP would need ~{:.1} GB. Uncoupled parts of a model (no mass, stiffness, damping, \
         constraint or output entry linking them) are split into independent blocks, each within the \
         limit; the kalman certificate and the robust objective solve their LMIs undivided",
        order,
        blocks,
        if blocks == 1 { "" } else { "s" },
        MAX_LMI_DIM,
        lmi_memory_estimate(order) / 1e9
    )))
}

/// Refuses a constraint channel the SDP cannot resolve: the largest entry
/// of B_s·R with R = diag(D_s)^(-1/2) (over the channels with a positive
/// diagonal: the impacts; friction channels have none) outside
/// [`CHANNEL_SCALE_MAX`]^±1. R makes the channel blind to the length of
/// w; what is left is the mass scale, B_s R ~ M^(-1/2).
pub(crate) fn check_channel(b: &DMatrix<f64>, d: &DMatrix<f64>) -> Result<(), DesignError> {
    let m = b.ncols();
    let finite = b.iter().chain(d.iter()).all(|x| x.is_finite());
    let bmax = (0..m).filter(|&i| d[(i, i)] > 0.0).map(|i| b.column(i).amax() / d[(i, i)].sqrt()).fold(f64::NAN, f64::max);
    if !finite || (!bmax.is_nan() && !(1.0 / CHANNEL_SCALE_MAX..=CHANNEL_SCALE_MAX).contains(&bmax)) {
        return Err(DesignError::Invalid(format!(
            "the model is badly scaled for an LMI design: the constraint channel M^-1 W, scaled by \
             diag(W^T M^-1 W)^-1/2, has largest entry {:.3e}, outside [{:e}, {:e}] (masses far from unit \
             size); rescale the model's units",
            bmax,
            1.0 / CHANNEL_SCALE_MAX,
            CHANNEL_SCALE_MAX
        )));
    }
    Ok(())
}

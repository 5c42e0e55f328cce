//! Mode-wise stability test of the chapter-6 error dynamics
//! (docs/divergence.md), for gains that (6.40) does not certify.
//!
//! **Error map.** With the error dynamics (6.35)/(6.44),
//! x̃_{k+1} = A_cl x̃_k + B_cl w̃_k, and the observer's and the truth's
//! contact problems on the same matrix D̄ = D_cl (a P-matrix), w and ŵ are
//! values of one piecewise-affine solution map S of the per-step problem
//! (normal LCP, and friction channels with known bound: slip gives a
//! constant percussion, stick a zero relative velocity). Along the segment
//! between the two arguments S is affine by pieces, so
//! w̃ = J C_cl x̃ with J in the convex hull of the mode Jacobians
//! J_α = −E_α D̄_αα⁻¹ E_αᵀ (α the channels that are active: in contact or
//! sticking). Hence, for the same model and no noise,
//!
//! ```text
//! x̃_{k+1} ∈ conv{ A_α x̃_k },   A_α = A_cl − B_cl E_α D̄_αα⁻¹ E_αᵀ C_cl,
//! ```
//!
//! a polytopic linear difference inclusion over the 2^m contact modes.
//! α = ∅ is the free flight map A_cl (the only one a Kalman design on the
//! linear part looks at).
//!
//! **Test** (what `design` applies to gains (6.40) does not certify):
//! every ρ(A_α) ≤ 1 + [`NEUTRAL_TOL`]. A mode whose map expands makes the
//! estimate diverge for as long as it lasts (a sustained contact, a
//! sticking phase); that is how the Kalman designs of issue 17 diverge
//! (docs/divergence.md). It is necessary, not sufficient, for the LDI.
//! The sufficient condition, a common quadratic Lyapunov function
//! (P ≻ 0 with A_αᵀ P A_α ≺ P for all α; by convexity it covers the hull),
//! is tried too and reported (`common_lyapunov`), but it does not exist
//! for impacting systems in these coordinates: the contact map turns a
//! position error δ into a velocity error of order δ/Δt, more than any
//! metric in which the free flight contracts allows. Solved as phase 1
//! (min t: A_αᵀPA_α − P ⪯ tI, I ⪯ P ⪯ κI) in the §6.5 coordinates, its
//! P is re-checked by the contraction factor max_α ‖Rᵀ A_α R⁻ᵀ‖₂
//! (P = R Rᵀ).

use crate::error::DesignError;
use crate::lmi::assembly::{Conic, Lmi, Vars};
use impactobs_core::analysis::{self, ModeRadii};
use impactobs_core::lcs::DiscreteLcs;
use impactobs_core::linalg::bounded_singular_values;
use impactobs_core::observer::{Gains, ObserverKind};
use nalgebra::DMatrix;

pub use impactobs_core::analysis::{mode_channels, mode_maps, spectral_radius, MAX_MODE_CHANNELS, NEUTRAL_TOL};

/// The common-Lyapunov LMI (dense in P) is tried up to this many states.
pub const CQLF_MAX_STATES: usize = 20;

/// Upper bound κ of P (with P ⪰ I) in the common-Lyapunov LMI.
pub const LYAPUNOV_P_CAP: f64 = 1e6;

/// A certified contraction factor must be below 1 − this.
pub const CONTRACTION_MARGIN: f64 = 1e-9;

/// Result of [`mode_stability`].
#[derive(Clone, Debug)]
pub struct ModeStability {
    /// ρ(A_α) per mode, the worst one and the skipped active sets (core's test).
    pub modes: ModeRadii,
    /// A common quadratic Lyapunov function was found and re-checked.
    pub common_lyapunov: bool,
    /// max_α ‖A_α‖_P for the solver's best P (< 1: `common_lyapunov`).
    pub contraction: Option<f64>,
    /// The test along a recorded run, when a mode expands and the run's
    /// result was given ([`mode_stability_on_run`]).
    pub run: Option<RunGrowth>,
    /// The test passes: no mode map expands (every ρ(A_α) ≤ 1 + [`NEUTRAL_TOL`]),
    /// or the error maps of the run's own mode sequence contract.
    pub stable: bool,
    /// Why it does not pass.
    pub reason: Option<String>,
}

/// §6.5 state scaling T = diag(I, Δt I) applied to a map: T A T⁻¹.
fn scaled(a: &DMatrix<f64>, dt: f64) -> DMatrix<f64> {
    let n = a.nrows() / 2;
    DMatrix::from_fn(a.nrows(), a.ncols(), |i, j| {
        let si = if i < n { 1.0 } else { dt };
        let sj = if j < n { 1.0 } else { dt };
        a[(i, j)] * si / sj
    })
}

/// max_α ‖Rᵀ A_α R⁻ᵀ‖₂ for P = R Rᵀ (None if P is not positive definite).
pub fn contraction_factor(maps: &[DMatrix<f64>], p: &DMatrix<f64>) -> Option<f64> {
    let r = nalgebra::Cholesky::new(p.clone())?.l();
    let rt = r.transpose();
    let rt_inv = rt.clone().try_inverse()?;
    let mut worst = 0.0f64;
    for a in maps {
        worst = worst.max(bounded_singular_values(&(&rt * a * &rt_inv)).ok()?.max());
    }
    Some(worst)
}

/// The mode-wise test of the module docs for `gains` on `lcs`
/// (core's [`impactobs_core::analysis::mode_radii`]), and the common
/// quadratic Lyapunov function where the modes allow one.
pub fn mode_stability(lcs: &DiscreteLcs, kind: ObserverKind, gains: &Gains) -> Result<ModeStability, DesignError> {
    mode_stability_on_run(lcs, kind, gains, None)
}

/// [`mode_stability`], and for gains it refuses, the test along a
/// recorded run ([`run_growth`]) when `run` holds its result for these
/// gains (same observer and σ_w): the gains pass if the error maps of the
/// run's own mode sequence contract ([`RunGrowth::holds`]).
pub fn mode_stability_on_run(lcs: &DiscreteLcs, kind: ObserverKind, gains: &Gains, run: Option<&RunGrowth>) -> Result<ModeStability, DesignError> {
    let (radii, maps) = analysis::mode_radii(lcs, kind, gains).map_err(DesignError::Invalid)?;
    let reason = radii.reason(lcs.channels());
    let mut out = ModeStability {
        stable: radii.stable(),
        modes: radii,
        common_lyapunov: false,
        contraction: None,
        run: None,
        reason,
    };
    if !out.stable {
        if let Some(rg) = run {
            out.stable = rg.holds();
            let why = out.reason.take().unwrap_or_default();
            out.reason = Some(if out.stable {
                format!("{}; accepted by the test along the run: {}", why, rg.summary())
            } else {
                format!("{}, and {}", why, rg.summary())
            });
            out.run = Some(*rg);
        }
        return Ok(out);
    }
    let scaled_maps: Vec<DMatrix<f64>> = maps.iter().map(|a| scaled(a, lcs.dt)).collect();
    if out.modes.max_spectral_radius < 1.0 && lcs.states() <= CQLF_MAX_STATES {
        if let Some(c) = common_lyapunov(&scaled_maps)?.and_then(|p| contraction_factor(&scaled_maps, &p)) {
            out.common_lyapunov = c < 1.0 - CONTRACTION_MARGIN;
            out.contraction = Some(c);
        }
    }
    Ok(out)
}

/// The linearised error must shrink at least by half over this time of
/// the run (s) for [`RunGrowth::holds`].
pub const RUN_HALVING_TIME: f64 = 1.0;

/// Samples at the start of a run that [`run_growth`] leaves out (the
/// power iteration's transient and the observer's own), as a fraction.
pub const RUN_BURN_IN: f64 = 0.1;

/// The error map of the run's own mode sequence: the growth rate of
/// x̃_{k+1} = A_{α_k} x̃_k, α_k the mode of the observer's estimate at
/// step k on a recorded run (docs/divergence.md, "Along the run").
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RunGrowth {
    /// Observer the gains are for.
    pub kind: ObserverKind,
    /// Model-error level σ_w the gains were made with (N).
    pub model_error: f64,
    /// Step of the run (s).
    pub dt: f64,
    /// Channels of the LCS the gains are for (with or without friction).
    pub channels: usize,
    /// Mean ln‖x̃_{k+1}‖/‖x̃_k‖ per step along the run (top Lyapunov exponent).
    pub exponent: f64,
    /// Steps it was measured over.
    pub steps: usize,
    /// Fraction of those steps in a mode whose map expands (ρ > 1 + [`NEUTRAL_TOL`]).
    pub expanding_fraction: f64,
}

impl RunGrowth {
    /// The result for an estimate that left the finite numbers after `steps` steps.
    pub fn diverged(kind: ObserverKind, model_error: f64, lcs: &DiscreteLcs, steps: usize) -> RunGrowth {
        RunGrowth { kind, model_error, dt: lcs.dt, channels: lcs.channels(), exponent: f64::INFINITY, steps: steps.max(1), expanding_fraction: f64::NAN }
    }

    /// The error shrinks at least by half every [`RUN_HALVING_TIME`] of the run.
    pub fn holds(&self) -> bool {
        self.steps > 0 && self.exponent.is_finite() && self.exponent * RUN_HALVING_TIME / self.dt <= -std::f64::consts::LN_2
    }

    /// Time (s) over which the linearised error halves (infinite if it does not shrink).
    pub fn halving_time(&self) -> f64 {
        if self.exponent < 0.0 { std::f64::consts::LN_2 * self.dt / -self.exponent } else { f64::INFINITY }
    }

    /// One line with the figures.
    pub fn summary(&self) -> String {
        format!(
            "along the run ({} steps, {} % of them in an expanding mode) the error map halves the error every {} s (needed: {} s)",
            self.steps,
            impactobs_core::num(100.0 * self.expanding_fraction),
            impactobs_core::num(self.halving_time()),
            impactobs_core::num(RUN_HALVING_TIME)
        )
    }
}

/// The growth of the error maps along `modes` (one active-set mask per
/// step, `analysis::active_mode` of the estimate), measured by power
/// iteration in the §6.5 coordinates after [`RUN_BURN_IN`] of the steps.
/// A mode with no map (dependent channels) is an error.
pub fn run_growth(lcs: &DiscreteLcs, kind: ObserverKind, gains: &Gains, model_error: f64, modes: &[u32]) -> Result<RunGrowth, DesignError> {
    let (radii, maps) = analysis::mode_radii(lcs, kind, gains).map_err(DesignError::Invalid)?;
    let count = 1usize << lcs.channels().min(MAX_MODE_CHANNELS);
    let mut by_mask: Vec<Option<(DMatrix<f64>, bool)>> = vec![None; count];
    for ((mask, rho), a) in radii.spectral_radius.iter().zip(maps) {
        by_mask[*mask as usize] = Some((scaled(&a, lcs.dt), *rho > 1.0 + NEUTRAL_TOL));
    }
    let nx = lcs.states();
    // A generic start: every component, none in a special ratio.
    let mut v = nalgebra::DVector::from_fn(nx, |i, _| 1.0 + 0.37 * i as f64);
    v /= v.norm();
    let burn = (RUN_BURN_IN * modes.len() as f64) as usize;
    let (mut sum, mut steps, mut expanding) = (0.0, 0usize, 0usize);
    for (k, &mask) in modes.iter().enumerate() {
        let Some((a, expands)) = by_mask.get(mask as usize).and_then(|m| m.as_ref()) else {
            return Err(DesignError::Invalid(format!("step {}: the estimate is in mode {} (channels {:?}), which has no error map", k, mask, mode_channels(mask, 32))));
        };
        v = a * &v;
        let norm = v.norm();
        if !(norm.is_finite() && norm > 0.0) {
            return Ok(RunGrowth::diverged(kind, model_error, lcs, steps));
        }
        v /= norm;
        if k >= burn {
            sum += norm.ln();
            steps += 1;
            expanding += *expands as usize;
        }
    }
    let exponent = if steps > 0 { sum / steps as f64 } else { f64::NAN };
    Ok(RunGrowth { kind, model_error, dt: lcs.dt, channels: lcs.channels(), exponent, steps, expanding_fraction: if steps > 0 { expanding as f64 / steps as f64 } else { f64::NAN } })
}

/// Phase 1 of the common-Lyapunov LMI on the (scaled) mode maps; the P
/// of the solver's point when it solved.
fn common_lyapunov(maps: &[DMatrix<f64>]) -> Result<Option<DMatrix<f64>>, DesignError> {
    let nx = maps[0].nrows();
    let mut v = Vars::default();
    let p = v.symmetric(nx);
    let t = v.scalar();
    let mut c = Conic::new(v.count);
    for a in maps {
        // Aᵀ P A − P − tI ⪯ 0, with Aᵀ P A given entrywise.
        let mut f = Lmi::new(&[nx]);
        f.add_var(0, 0, 1.0, Some(&a.transpose()), &p, Some(a));
        f.add_var(0, 0, -1.0, None, &p, None);
        f.add_scalar_identity(0, t, -1.0, nx);
        c.nsd(f);
    }
    // I − P ⪯ 0 and P − κI ⪯ 0.
    let mut floor = Lmi::new(&[nx]);
    floor.add_const(0, 0, &DMatrix::<f64>::identity(nx, nx));
    floor.add_var(0, 0, -1.0, None, &p, None);
    c.nsd(floor);
    let mut cap = Lmi::new(&[nx]);
    cap.add_var(0, 0, 1.0, None, &p, None);
    cap.add_const(0, 0, &(DMatrix::<f64>::identity(nx, nx) * -LYAPUNOV_P_CAP));
    c.nsd(cap);
    c.le(&[(vec![(t, -1.0)], 1.0)]);
    let mut q = vec![0.0; v.count];
    q[t] = 1.0;
    let r = c.solve(&q, None)?;
    if !r.solved() {
        return Ok(None);
    }
    Ok(Some(p.value(&r.x)))
}

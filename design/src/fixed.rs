//! Fixed gains: the certificate P of (6.40) for given gains (an LMI in P
//! alone), and the Kalman objective built on it. Solved undivided (the
//! Kalman gains of a block-diagonal model are block diagonal too, but the
//! size limit bounds the undivided LMI anyway).

use crate::error::DesignError;
use crate::limits::{check_channel, check_lmi_order};
use crate::lmi::assembly::{Progress, ProgressFn};
use crate::lmi::groups::single;
use crate::lmi::scaled::{scaled_system, state_scaling, to_physical};
use crate::lmi::{base_constraints, Design, DesignOptions, Layout, Objective, Outcome, FEASIBLE_TOL, INFEASIBLE_TOL, PHASE1_CAP};
use impactobs_core::analysis::{self, Certificate};
use impactobs_core::lcs::DiscreteLcs;
use impactobs_core::observer::{Gains, ObserverKind};
use nalgebra::DMatrix;

/// Result of [`certify_fixed_gains`].
#[derive(Clone, Debug)]
pub struct FixedGainCertificate {
    /// Feasible: a P was found and [`analysis::certify`] accepted it.
    pub outcome: Outcome,
    /// Phase-1 margin t* of the LMI in P (< 0: strictly feasible); NaN if unknown.
    pub margin_t: f64,
    /// P in physical coordinates, only when certified.
    pub p: Option<DMatrix<f64>>,
    /// The independent check of the last candidate P (None if there was none).
    pub certificate: Option<Certificate>,
    /// clarabel's final status, e.g. "Solved".
    pub solver_status: Vec<String>,
    /// Interior-point iterations.
    pub iterations: u32,
    /// Why the outcome is not `Feasible`.
    pub note: Option<String>,
}

/// Looks for a certificate P of (6.40) (or its analogue for (6.44)) for
/// *given* gains: the LMI of the lmi module docs with S = P L̄1 and L̄2 fixed,
/// an LMI in P alone, decided like phase 1 of `design` (same scaling,
/// normalisation P ⪰ δI and tolerances; the fixed gains enter as linear
/// equalities on the S and L̄2 variables of the shared constraints). A P
/// found is mapped back to physical coordinates and re-checked with
/// [`analysis::certify`]; only then is the outcome `Feasible`.
pub fn certify_fixed_gains(lcs: &DiscreteLcs, kind: ObserverKind, gains: &Gains, mu: f64) -> Result<FixedGainCertificate, DesignError> {
    certify_fixed_gains_with_progress(lcs, kind, gains, mu, None)
}

/// [`certify_fixed_gains`] reporting [`Progress`](crate::lmi::assembly::Progress).
pub fn certify_fixed_gains_with_progress(
    lcs: &DiscreteLcs,
    kind: ObserverKind,
    gains: &Gains,
    mu: f64,
    progress: Option<&ProgressFn>,
) -> Result<FixedGainCertificate, DesignError> {
    let extended = match kind {
        ObserverKind::Passivity => false,
        ObserverKind::ExtendedPassivity => true,
        other => return Err(DesignError::Invalid(format!("{} has no passivity certificate", other.name()))),
    };
    if !(mu.is_finite() && mu > 0.0 && mu < 1.0) {
        return Err(DesignError::Invalid(format!("mu = {} must lie in (0, 1)", mu)));
    }
    analysis::error_dynamics(lcs, kind, gains).map_err(DesignError::Invalid)?;
    let nx = lcs.states();
    let n = nx / 2;
    let m = lcs.b.ncols();
    check_lmi_order(2 * nx + m, 1)?;
    let sys = scaled_system(lcs, extended);
    check_channel(&sys.b, &sys.d)?;
    let blk = single(&sys);
    let lay = Layout::new(nx, sys.gbar.nrows(), m);
    let delta = sys.p_floor();
    // Physical → scaled gains (inverse of `to_physical`), then into the
    // orthonormal output basis: L̄' = L̄ · basis⁻¹.
    let (t, _) = state_scaling(n, lcs.dt);
    let (l1bar, l2bar) = if extended {
        let cat = |a: &DMatrix<f64>, b: &DMatrix<f64>, c: &DMatrix<f64>| {
            let mut out = DMatrix::zeros(a.nrows(), a.ncols() + b.ncols() + c.ncols());
            out.columns_mut(0, a.ncols()).copy_from(a);
            out.columns_mut(a.ncols(), b.ncols()).copy_from(b);
            out.columns_mut(a.ncols() + b.ncols(), c.ncols()).copy_from(c);
            out
        };
        (cat(&gains.l1, &gains.l3, &gains.l5), cat(&gains.l2, &gains.l4, &gains.l6))
    } else {
        (gains.l1.clone(), gains.l2.clone())
    };
    let binv = sys.basis.clone().try_inverse().ok_or_else(|| DesignError::Invalid("output basis is singular".into()))?;
    let l1s = &t * l1bar * &binv;
    let l2s = l2bar * &binv;

    let mut out = FixedGainCertificate {
        outcome: Outcome::Undetermined,
        margin_t: f64::NAN,
        p: None,
        certificate: None,
        solver_status: Vec::new(),
        iterations: 0,
        note: None,
    };
    let ts = lay.scalar;
    let mut c = base_constraints(&blk, &lay, mu, delta, None);
    c.le(&[(vec![(ts, -1.0)], PHASE1_CAP)]);
    // S_ij − Σ_k P_ik L'_kj = 0 and L̄2 = L̄2'.
    let mut eqs = Vec::new();
    for j in 0..lay.s.cols {
        for i in 0..nx {
            let mut terms = vec![(lay.s.index(i, j), 1.0)];
            for k in 0..nx {
                let v = l1s[(k, j)];
                if v != 0.0 {
                    terms.push((lay.p.index(i, k), -v));
                }
            }
            eqs.push((terms, 0.0));
        }
        for i in 0..m {
            eqs.push((vec![(lay.l.index(i, j), 1.0)], l2s[(i, j)]));
        }
    }
    c.eq(&eqs);
    let mut q = vec![0.0; lay.n_vars];
    q[ts] = 1.0;
    let report = progress.map(|f| {
        (f, Progress { stage: "certificate of the fixed gains", block: 0, blocks: 1, lmi_dim: 2 * nx + m, variables: lay.n_vars, iteration: 0 })
    });
    let r = c.solve(&q, report)?;
    out.solver_status.push(format!("{:?}", r.status));
    out.iterations = r.iterations;
    if !r.solved() {
        out.note = Some(format!("the SDP solver stopped without a decision ({:?})", r.status));
        return Ok(out);
    }
    out.margin_t = r.x[ts];
    if r.primal.min(r.dual) > INFEASIBLE_TOL {
        out.outcome = Outcome::Infeasible;
        out.note = Some(format!("no P ⪰ δI (the normalisation of §6.5) satisfies (6.40) for these gains (phase-1 margin t* = {:.3e})", out.margin_t));
        return Ok(out);
    }
    if out.margin_t >= -FEASIBLE_TOL || r.primal > -FEASIBLE_TOL {
        out.note = Some(format!("undecided: the LMI in P is at best marginally feasible (t* = {:e})", out.margin_t));
        return Ok(out);
    }
    let ps = lay.p.value(&r.x);
    let scaled = Gains { p: ps, mu, ..Gains::default() };
    let p_phys = to_physical(&scaled, n, lcs.dt).p;
    let cert = analysis::certify(lcs, kind, &Gains { p: p_phys.clone(), mu, ..gains.clone() });
    if cert.holds {
        out.outcome = Outcome::Feasible;
        out.p = Some(p_phys);
    } else {
        out.note = Some(format!("the solver's P failed the independent check: {}", cert.reason.clone().unwrap_or_default()));
    }
    out.certificate = Some(cert);
    Ok(out)
}

/// [`Objective::Kalman`]: the gains of [`impactobs_core::kalman::kalman_gains`], with
/// the certificate of [`certify_fixed_gains`] when it holds. Outcome
/// `Feasible` whenever the gains exist; `Design::certified` says whether
/// they carry a P (otherwise P is empty and `note` says why).
pub(crate) fn design_kalman(lcs: &DiscreteLcs, kind: ObserverKind, opts: &DesignOptions, progress: Option<&ProgressFn>) -> Result<Design, DesignError> {
    if !kind.is_passivity_type() {
        return Err(DesignError::Invalid(format!("{} has no Kalman design (only passivity, extended-passivity)", kind.name())));
    }
    if !(opts.mu.is_finite() && opts.mu > 0.0 && opts.mu < 1.0) {
        return Err(DesignError::Invalid(format!("mu = {} must lie in (0, 1)", opts.mu)));
    }
    if kind == ObserverKind::ExtendedPassivity && !analysis::output_is_position_only(&lcs.g) {
        return Err(DesignError::Invalid(
            "the extended observer needs a position-only output (velocity columns of G must be 0)".into(),
        ));
    }
    let kd = impactobs_core::kalman::kalman_gains(lcs, kind, &opts.noise, opts.mu).map_err(DesignError::Invalid)?;
    // Too large a certificate LMI leaves the gains uncertified (with the
    // reason) instead of refusing gains that exist.
    let fixed = match check_lmi_order(2 * lcs.states() + lcs.b.ncols(), 1) {
        Ok(()) => certify_fixed_gains_with_progress(lcs, kind, &kd.gains, opts.mu, progress)?,
        Err(DesignError::Invalid(why) | DesignError::Solver(why)) => FixedGainCertificate {
            outcome: Outcome::Undetermined,
            margin_t: f64::NAN,
            p: None,
            certificate: None,
            solver_status: Vec::new(),
            iterations: 0,
            note: Some(why),
        },
    };
    let mut gains = kd.gains;
    let certified = fixed.outcome == Outcome::Feasible;
    if let Some(p) = fixed.p {
        gains.p = p;
    }
    let n = lcs.states() / 2;
    let (t, tinv) = state_scaling(n, lcs.dt);
    let odd = |l: &DMatrix<f64>| &t * l;
    let scaled = Gains {
        l1: odd(&gains.l1),
        l2: gains.l2.clone(),
        l3: if gains.l3.is_empty() { DMatrix::zeros(0, 0) } else { odd(&gains.l3) },
        l4: gains.l4.clone(),
        l5: if gains.l5.is_empty() { DMatrix::zeros(0, 0) } else { odd(&gains.l5) },
        l6: gains.l6.clone(),
        p: if certified { &tinv * &gains.p * &tinv * lcs.dt } else { DMatrix::zeros(0, 0) },
        mu: opts.mu,
        l: 0.0,
    };
    Ok(Design {
        kind,
        dt: lcs.dt,
        outcome: Outcome::Feasible,
        margin_t: fixed.margin_t,
        gains: Some(gains),
        scaled_gains: Some(scaled),
        certificate: fixed.certificate,
        solver_status: fixed.solver_status,
        iterations: fixed.iterations,
        note: if certified {
            None
        } else {
            Some(format!("Kalman gains are uncertified: {}", fixed.note.unwrap_or_else(|| "no certificate found".into())))
        },
        objective: Objective::Kalman,
        gamma: None,
        l2_certificate: None,
    })
}

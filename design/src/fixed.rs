//! Fixed gains: the certificate P of (6.40) for given gains, and the
//! Kalman objective built on it. With the gains fixed, (6.40) itself is
//! linear in P, of order N + m: no dilation (S = P L̄1, the third block
//! row of Φ in the lmi module docs) is needed, and clarabel's cost, the
//! dense PSD block of side k(k+1)/2 for an LMI of order k, drops from
//! (2N + m)⁶ to about (N + m)⁶. Solved undivided (the Kalman gains of a
//! block-diagonal model are block diagonal too, but the size limit bounds
//! the undivided LMI anyway).

use crate::error::DesignError;
use crate::limits::{check_channel, check_lmi_order, lmi_memory_estimate, MAX_LMI_DIM};
use crate::lmi::assembly::{Conic, Lmi, MatVar, ProgressFn, SolveResult, Stage, Vars};
use crate::lmi::groups::{single, Block};
use crate::lmi::scaled::{scaled_system, state_scaling, to_physical, ScaledSystem};
use crate::lmi::{check_mu, p_floor, phase1_verdict, Design, DesignOptions, Objective, Outcome, Phase1, PHASE1_CAP};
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

impl FixedGainCertificate {
    fn undetermined(note: Option<String>) -> FixedGainCertificate {
        FixedGainCertificate {
            outcome: Outcome::Undetermined,
            margin_t: f64::NAN,
            p: None,
            certificate: None,
            solver_status: Vec::new(),
            iterations: 0,
            note,
        }
    }
}

/// Order N + m of the certificate LMI (N states, m channels).
fn certificate_order(lcs: &DiscreteLcs) -> usize {
    lcs.states() + lcs.b.ncols()
}

/// Peak memory (bytes) of the certificate solve: the gains fill A_cl, so
/// every entry of P enters every entry of Ψ and clarabel's KKT matrix is
/// dense over the d = k(k+1)/2 rows of Ψ and the v = N(N+1)/2 entries of
/// P; measured 1.66 GB for a coupled 40-DOF chain (k = 81, d + v = 6561),
/// 0.55 GB at 30 DOF, ≈ 39·(d + v)² bytes.
fn certificate_memory(lcs: &DiscreteLcs) -> f64 {
    let (k, n) = (certificate_order(lcs) as f64, lcs.states() as f64);
    let dv = k * (k + 1.0) / 2.0 + n * (n + 1.0) / 2.0;
    40.0 * dv * dv
}

/// The order limit of `design` and, since this LMI is dense where the
/// design LMI is sparse, its memory budget ([`lmi_memory_estimate`] at
/// [`MAX_LMI_DIM`], ≈ 2 GB: about 41 coupled DOF with one stop, whose
/// solve takes about two minutes).
fn check_certificate_size(lcs: &DiscreteLcs) -> Result<(), DesignError> {
    check_lmi_order(certificate_order(lcs), 1)?;
    let (need, budget) = (certificate_memory(lcs), lmi_memory_estimate(MAX_LMI_DIM));
    if need <= budget {
        return Ok(());
    }
    Err(DesignError::Invalid(format!(
        "the certificate LMI of the fixed gains is too large: order {} with {} state entries of P, all coupled by the gains, \
         would need ~{:.1} GB, the limit is {:.1} GB (about 41 coupled degrees of freedom with one constraint)",
        certificate_order(lcs),
        lcs.states() * (lcs.states() + 1) / 2,
        need / 1e9,
        budget / 1e9
    )))
}

/// Looks for a certificate P of (6.40) (or its analogue for (6.44)) for
/// *given* gains: the LMI `fixed_gain_lmi` in P alone, decided like
/// phase 1 of `design` (same scaling, normalisation P ⪰ δI and
/// tolerances). A P found is mapped back to physical coordinates and
/// re-checked with [`analysis::certify`]; only then is the outcome
/// `Feasible`.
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
    let fixed = FixedProblem::new(lcs, kind, gains, mu)?;
    let (r, p, t) = fixed.solve(progress)?;
    Ok(fixed.decide(&r, &p, t))
}

/// The fixed-gain problem in the scaled coordinates of §6.5.
struct FixedProblem<'a> {
    lcs: &'a DiscreteLcs,
    kind: ObserverKind,
    gains: &'a Gains,
    mu: f64,
    blk: Block,
    /// L̄1 and L̄2 scaled and in the orthonormal output basis of `blk`.
    l1s: DMatrix<f64>,
    l2s: DMatrix<f64>,
    /// δ of P ⪰ δI.
    delta: f64,
}

impl<'a> FixedProblem<'a> {
    /// Checks the inputs and the size limit, and scales the gains.
    fn new(lcs: &'a DiscreteLcs, kind: ObserverKind, gains: &'a Gains, mu: f64) -> Result<FixedProblem<'a>, DesignError> {
        let extended = match kind {
            ObserverKind::Passivity => false,
            ObserverKind::ExtendedPassivity => true,
            other => return Err(DesignError::Invalid(format!("{} has no passivity certificate", other.name()))),
        };
        check_mu(mu)?;
        analysis::error_dynamics(lcs, kind, gains).map_err(DesignError::Invalid)?;
        check_certificate_size(lcs)?;
        let sys = scaled_system(lcs, extended)?;
        check_channel(&sys.b, &sys.d)?;
        let (l1s, l2s) = scaled_gains(lcs, &sys, gains, extended)?;
        let delta = sys.p_floor()?;
        Ok(FixedProblem { lcs, kind, gains, mu, blk: single(&sys), l1s, l2s, delta })
    }

    /// Phase 1 on [`fixed_gain_lmi`]: min t subject to Ψ(P) − tΛ' ⪯ 0,
    /// P ⪰ δI, t ≥ −cap. Returns the solve and where P and t are.
    fn solve(&self, progress: Option<&ProgressFn>) -> Result<(SolveResult, MatVar, usize), DesignError> {
        let mut v = Vars::default();
        let p = v.symmetric(self.lcs.states());
        let t = v.scalar();
        let mut c = Conic::new(v.count);
        c.nsd(fixed_gain_lmi(&self.blk, &self.l1s, &self.l2s, self.mu, self.delta, &p, t));
        c.nsd(p_floor(&p, self.delta));
        c.le(&[(vec![(t, -1.0)], PHASE1_CAP)]);
        let mut q = vec![0.0; v.count];
        q[t] = 1.0;
        let stage = "certificate of the fixed gains";
        let report = progress.map(|f| (f, Stage { name: stage, block: 0, blocks: 1 }));
        Ok((c.solve(&q, report)?, p, t))
    }

    /// The verdict on a solve whose P and t are `p` and `t` (the same
    /// rules as phase 1 of `design`), with the independent re-check.
    fn decide(&self, r: &SolveResult, p: &MatVar, t: usize) -> FixedGainCertificate {
        let mut out = FixedGainCertificate::undetermined(None);
        out.solver_status.push(format!("{:?}", r.status));
        out.iterations = r.iterations;
        if !r.solved() {
            out.note = Some(format!("the SDP solver stopped without a decision ({:?})", r.status));
            return out;
        }
        out.margin_t = r.x[t];
        match phase1_verdict(out.margin_t, r.primal, r.dual) {
            Phase1::Infeasible => {
                out.outcome = Outcome::Infeasible;
                out.note = Some(format!("no P ⪰ δI (the normalisation of §6.5) satisfies (6.40) for these gains (phase-1 margin t* = {})", impactobs_core::num(out.margin_t)));
                return out;
            }
            Phase1::Marginal => {
                out.note = Some(format!("undecided: the LMI in P is at best marginally feasible (t* = {})", impactobs_core::num(out.margin_t)));
                return out;
            }
            Phase1::StrictlyFeasible => {}
        }
        let scaled = Gains { p: p.value(&r.x), mu: self.mu, ..Gains::default() };
        let p_phys = to_physical(&scaled, self.lcs.states() / 2, self.lcs.dt).p;
        let cert = analysis::certify(self.lcs, self.kind, &Gains { p: p_phys.clone(), mu: self.mu, ..self.gains.clone() });
        if cert.holds {
            out.outcome = Outcome::Feasible;
            out.p = Some(p_phys);
        } else {
            out.note = Some(format!("the solver's P failed the independent check: {}", cert.reason.clone().unwrap_or_default()));
        }
        out.certificate = Some(cert);
        out
    }
}

/// Physical → scaled gains (inverse of `to_physical`) in the orthonormal
/// output basis, L̄' = L̄ · basis⁻¹: the L̄1, L̄2 of the lmi module docs.
fn scaled_gains(lcs: &DiscreteLcs, sys: &ScaledSystem, gains: &Gains, extended: bool) -> Result<(DMatrix<f64>, DMatrix<f64>), DesignError> {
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
    let (t, _) = state_scaling(lcs.states() / 2, lcs.dt);
    Ok((&t * l1bar * &binv, l2bar * &binv))
}

/// (6.40) with the gains fixed, in the scaled coordinates, minus tΛ':
/// ```text
/// Ψ(P) − tΛ' = [ A_clᵀ P A_cl − (1−μ)P − tδI    A_clᵀ P B_cl − C̄ᵀ                ]
///              [ B_clᵀ P A_cl − C̄               B_clᵀ P B_cl − (D̄ + D̄ᵀ) − t(D + Dᵀ) ]
/// ```
/// A_cl = A − L̄1Ḡ, B_cl = B − L̄1J, C̄ = C − L̄2Ḡ, D̄ = D − L̄2J: the
/// Schur complement of Φ(P, P L̄1, L̄2) in its (3,3) block −P, so for
/// P ≻ 0 and t = 0 the two LMIs hold together. For t ≠ 0 they differ
/// (Λ' lacks Φ's third δI), but with the same sign of the optimal t*:
/// (P + tδI)⁻¹ ⪰ P⁻¹ for t < 0 and ⪯ for t > 0 give t*_Ψ ≤ t*_Φ < 0 or
/// t*_Ψ ≥ t*_Φ > 0 (the unit test checks this against the dilated form).
fn fixed_gain_lmi(blk: &Block, l1s: &DMatrix<f64>, l2s: &DMatrix<f64>, mu: f64, delta: f64, p: &MatVar, t: usize) -> Lmi {
    let nx = blk.a.nrows();
    let m = blk.b.ncols();
    let a_cl = &blk.a - l1s * &blk.gbar;
    let b_cl = &blk.b - l1s * &blk.j;
    let c_bar = &blk.c - l2s * &blk.gbar;
    let d_bar = &blk.d - l2s * &blk.j;
    let mut f = Lmi::new(&[nx, m]);
    add_congruence(&mut f, 0, &a_cl, p);
    f.add_var(0, 0, -(1.0 - mu), None, p, None);
    f.add_var(1, 0, 1.0, Some(&b_cl.transpose()), p, Some(&a_cl));
    f.add_const(1, 0, &(-c_bar));
    add_congruence(&mut f, 1, &b_cl, p);
    f.add_const(1, 1, &(-(&d_bar + d_bar.transpose())));
    // −tΛ', Λ' = diag(δI, D + Dᵀ)
    f.add_scalar_identity(0, t, -delta, nx);
    f.add_scalar(1, 1, t, &(-(&blk.d + blk.d.transpose())));
    f
}

/// Adds Lᵀ P L to the diagonal block `b`, one upper triangle per entry of
/// P: with a dense L (Kalman gains fill A_cl) `Lmi::add_var` would write
/// each of the k²N²/4 distinct coefficients four times (both orders of
/// the symmetric P_ij and of the block's entries).
fn add_congruence(f: &mut Lmi, b: usize, l: &DMatrix<f64>, p: &MatVar) {
    let k = l.ncols();
    let mut t = DMatrix::zeros(k, k);
    for j in 0..p.rows {
        for i in 0..=j {
            // ∂(LᵀPL)/∂P_ij = l_iᵀ l_j + l_jᵀ l_i (l_i row i of L), halved
            // on the diagonal; as an upper triangle with the strict part
            // doubled, since a diagonal-block term counts by its symmetric part.
            let w = if i == j { 1.0 } else { 2.0 };
            for c in 0..k {
                for r in 0..=c {
                    let v = l[(i, r)] * l[(j, c)] + l[(j, r)] * l[(i, c)];
                    t[(r, c)] = if r == c { 0.5 * w * v } else { w * v };
                }
            }
            f.add_scalar(b, b, p.index(i, j), &t);
        }
    }
}

/// [`Objective::Kalman`]: the gains of [`impactobs_core::kalman::kalman_gains`], with
/// the certificate of [`certify_fixed_gains`] when it holds. Outcome
/// `Feasible` whenever the gains exist; `Design::certified` says whether
/// they carry a P (otherwise P is empty and `note` says why).
pub(crate) fn design_kalman(lcs: &DiscreteLcs, kind: ObserverKind, opts: &DesignOptions, progress: Option<&ProgressFn>) -> Result<Design, DesignError> {
    if !kind.is_passivity_type() {
        return Err(DesignError::Invalid(format!("{} has no Kalman design (only passivity, extended-passivity)", kind.name())));
    }
    check_mu(opts.mu)?;
    if kind == ObserverKind::ExtendedPassivity && !analysis::output_is_position_only(&lcs.g) {
        return Err(DesignError::Invalid(
            "the extended observer needs a position-only output (velocity columns of G must be 0)".into(),
        ));
    }
    let kd = impactobs_core::kalman::kalman_gains(lcs, kind, &opts.noise, opts.mu).map_err(DesignError::Invalid)?;
    // Too large a certificate LMI leaves the gains uncertified (with the
    // reason) instead of refusing gains that exist.
    let fixed = match check_certificate_size(lcs) {
        Ok(()) => certify_fixed_gains_with_progress(lcs, kind, &kd.gains, opts.mu, progress)?,
        Err(DesignError::Invalid(why) | DesignError::Solver(why)) => FixedGainCertificate::undetermined(Some(why)),
    };
    let mut gains = kd.gains;
    let certified = fixed.outcome == Outcome::Feasible;
    // Uncertified gains must pass the mode-wise test or are refused.
    // Past MAX_MODE_CHANNELS the 2^m modes are not enumerated: the gains
    // stay uncertified and untested, and the note says so.
    let untested = !certified && lcs.channels() > crate::stability::MAX_MODE_CHANNELS;
    let stability = if certified || untested { None } else { {
        let run = opts.run_check.as_ref().filter(|r| r.kind == kind && r.model_error == opts.noise.model_error && r.dt == lcs.dt && r.channels == lcs.channels());
        Some(crate::stability::mode_stability_on_run(lcs, kind, &gains, run)?)
    } };
    if let Some(st) = stability.as_ref().filter(|st| !st.stable) {
        let mut d = Design::undetermined(kind, lcs.dt, Objective::Kalman);
        d.outcome = Outcome::Infeasible;
        d.margin_t = fixed.margin_t;
        d.solver_status = fixed.solver_status;
        d.note = Some(format!(
            "Kalman gains refused for model error {} N: no certificate (6.40), and {}",
            opts.noise.model_error,
            st.reason.clone().unwrap_or_default()
        ));
        d.stability = stability;
        return Ok(d);
    }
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
            Some(format!(
                "Kalman gains are uncertified: {}{}",
                fixed.note.unwrap_or_else(|| "no certificate found".into()),
                if untested {
                    format!("; the mode-wise stability test was not run ({} channels, at most {})", lcs.channels(), crate::stability::MAX_MODE_CHANNELS)
                } else {
                    "; they passed the mode-wise stability test".into()
                }
            ))
        },
        objective: Objective::Kalman,
        gamma: None,
        l2_certificate: None,
        stability,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lmi::{base_constraints, Layout};
    use impactobs_core::kalman::{kalman_gains, NoiseLevels};
    use impactobs_core::model::Constraint;
    use impactobs_core::Model;
    use nalgebra::DVector;
    use rand::{Rng, SeedableRng};

    /// The dilated form the certificate used before: Φ(P, S, L̄2) − tΛ of
    /// order 2N + m (lmi::base_constraints) with S = P L̄1 and L̄2 pinned
    /// by equality rows, phase 1 as in `FixedProblem::solve`.
    fn solve_dilated(f: &FixedProblem) -> (SolveResult, Layout) {
        let (nx, q, m) = (f.blk.a.nrows(), f.blk.gbar.nrows(), f.blk.b.ncols());
        let lay = Layout::new(nx, q, m);
        let mut c = base_constraints(&f.blk, &lay, f.mu, f.delta, None);
        c.le(&[(vec![(lay.scalar, -1.0)], PHASE1_CAP)]);
        let mut eqs = Vec::new();
        for j in 0..q {
            for i in 0..nx {
                let mut terms = vec![(lay.s.index(i, j), 1.0)];
                terms.extend((0..nx).filter(|&k| f.l1s[(k, j)] != 0.0).map(|k| (lay.p.index(i, k), -f.l1s[(k, j)])));
                eqs.push((terms, 0.0));
            }
            for i in 0..m {
                eqs.push((vec![(lay.l.index(i, j), 1.0)], f.l2s[(i, j)]));
            }
        }
        c.eq(&eqs);
        let mut cost = vec![0.0; lay.n_vars];
        cost[lay.scalar] = 1.0;
        (c.solve(&cost, None).unwrap(), lay)
    }

    /// The symmetric matrix with clarabel's svec `v`.
    fn unsvec(v: &[f64]) -> DMatrix<f64> {
        let k = ((((8 * v.len() + 1) as f64).sqrt() - 1.0) / 2.0).round() as usize;
        assert_eq!(k * (k + 1) / 2, v.len());
        let mut h = DMatrix::zeros(k, k);
        let mut i = 0;
        for c in 0..k {
            for r in 0..=c {
                let x = if r == c { v[i] } else { v[i] * std::f64::consts::FRAC_1_SQRT_2 };
                h[(r, c)] = x;
                h[(c, r)] = x;
                i += 1;
            }
        }
        h
    }

    /// Largest eigenvalue of the matrix with svec `v` over its largest |entry|.
    fn rel_max_eig(v: &[f64]) -> f64 {
        let h = unsvec(v);
        h.symmetric_eigenvalues().max() / h.amax().max(f64::MIN_POSITIVE)
    }

    /// Ψ(P_s) at t = 0, assembled sparsely in the scaled coordinates, is
    /// the core's (6.40) matrix (`analysis::passivity_matrix` of
    /// `analysis::error_dynamics`, physical coordinates, L1..L6) for
    /// P = σ T P_s T, after the congruence of the lmi module docs:
    /// H = σ·diag(T, σ⁻¹I) Ψ diag(T, σ⁻¹I) (σ = 1/Δt: xᵀPx = σ x_sᵀP_s x_s,
    /// z_s = z and wᵀz = σ w̄ᵀz). Random P_s and gains.
    #[test]
    fn fixed_gain_lmi_is_the_passivity_matrix_of_the_core() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let dt = 1e-3;
        for model in [Model::two_mass(None), positions_only(&Model::thesis_oscillator(), 1), random_model(&mut rng, 3)] {
            let lcs = DiscreteLcs::new(&model, dt);
            let (nx, p_out, m) = (lcs.states(), lcs.g.nrows(), lcs.b.ncols());
            for kind in [ObserverKind::Passivity, ObserverKind::ExtendedPassivity] {
                let mut rand_mat = |r: usize, c: usize, s: f64| DMatrix::from_fn(r, c, |_, _| s * rng.gen_range(-1.0..1.0));
                let mut g = Gains { l1: rand_mat(nx, p_out, 50.0), l2: rand_mat(m, p_out, 2.0), ..Gains::default() };
                if kind == ObserverKind::ExtendedPassivity {
                    (g.l3, g.l4, g.l5, g.l6) = (rand_mat(nx, p_out, 50.0), rand_mat(m, p_out, 2.0), rand_mat(nx, p_out, 5.0), rand_mat(m, p_out, 0.5));
                }
                let f = FixedProblem::new(&lcs, kind, &g, 1e-3).unwrap();
                let mut v = Vars::default();
                let pv = v.symmetric(nx);
                let t = v.scalar();
                let x: Vec<f64> = (0..v.count).map(|i| if i == t { 0.0 } else { rng.gen_range(-1.0..1.0) }).collect();
                let psi = unsvec(&fixed_gain_lmi(&f.blk, &f.l1s, &f.l2s, f.mu, f.delta, &pv, t).svec_at(&x));
                let ps = pv.value(&x);
                let p_phys = to_physical(&Gains { p: ps, mu: f.mu, ..Gains::default() }, nx / 2, dt).p;
                let h = analysis::passivity_matrix(&analysis::error_dynamics(&lcs, kind, &g).unwrap(), &p_phys, f.mu);
                let (tm, _) = state_scaling(nx / 2, dt);
                let mut c = DMatrix::zeros(nx + m, nx + m);
                c.view_mut((0, 0), (nx, nx)).copy_from(&tm);
                c.view_mut((nx, nx), (m, m)).fill_diagonal(dt);
                let want = &c * &psi * &c / dt;
                let err = (&want - &h).amax() / h.amax();
                assert!(err < 1e-9, "{} {kind}: relative difference {err:e}", model.name);
            }
        }
    }

    fn positions_only(model: &Model, k: usize) -> Model {
        let mut m = model.clone();
        let n = m.dof();
        m.output = DMatrix::from_fn(k, 2 * n, |i, j| if i == j { 1.0 } else { 0.0 });
        m
    }

    /// A random n-DOF model: SPD mass, stiffness (~10³) and damping, one or
    /// two stops in random directions, y = the first k positions.
    fn random_model(rng: &mut impl Rng, n: usize) -> Model {
        let spd = |rng: &mut dyn rand::RngCore, scale: f64, base: f64| {
            let r = DMatrix::from_fn(n, n, |_, _| rng.gen_range(-1.0..1.0));
            (&r * r.transpose() + DMatrix::identity(n, n) * base) * scale
        };
        let mut m = Model::two_mass(None);
        m.name = format!("random-{n}");
        m.mass = spd(rng, 0.5, 1.0);
        m.stiffness = spd(rng, 800.0, 1.0);
        m.damping = spd(rng, 0.3, 0.2);
        m.force_input = DMatrix::from_fn(n, 1, |i, _| if i == 0 { 1.0 } else { 0.0 });
        let c = m.constraints[0].clone();
        let stops = rng.gen_range(1..=n.min(2));
        m.constraints = (0..stops).map(|_| Constraint { w: DVector::from_fn(n, |_, _| rng.gen_range(-1.0..1.0)), ..c.clone() }).collect();
        let k = rng.gen_range(1..=n);
        m = positions_only(&m, k);
        m.validate().expect("random model is valid");
        m
    }

    /// The certificate LMI of order N + m against the dilated one of order
    /// 2N + m (a second implementation: other assembly, other variables)
    /// on the §6.5 and chapter-7 models and random 1–3 DOF models, both
    /// observers, with Kalman gains, designed gains scaled by 0 … 3 and
    /// random gains. Checked: t* has the same sign and the order proved at
    /// `fixed_gain_lmi` (|t*_Ψ| ≥ |t*_Φ|), each solver point is feasible in
    /// the other LMI where the proof says so, and the two decide alike (a
    /// verdict of one is never contradicted by the other; the order of the
    /// margins only lets Ψ decide where Φ is undetermined).
    #[test]
    fn certificate_of_order_n_plus_m_agrees_with_the_dilated_lmi() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let dt = 1e-3;
        let mut models = vec![
            Model::two_mass(None),
            positions_only(&Model::two_mass(None), 1),
            Model::thesis_oscillator(),
            positions_only(&Model::thesis_oscillator(), 1),
        ];
        for n in [1, 2, 2, 3, 3] {
            models.push(random_model(&mut rng, n));
        }
        let (mut signs, mut verdicts) = ([0usize; 2], [0usize; 3]);
        for model in &models {
            let lcs = DiscreteLcs::new(model, dt);
            for kind in [ObserverKind::Passivity, ObserverKind::ExtendedPassivity] {
                let mut sets = Vec::new();
                let noise = NoiseLevels { sigma_y: 2e-6 * 10f64.powf(rng.gen_range(-1.0..1.0)), ..NoiseLevels::default() };
                sets.push(("kalman", kalman_gains(&lcs, kind, &noise, 1e-5).unwrap().gains));
                let opts = DesignOptions { objective: Objective::Feasibility, ..DesignOptions::default() };
                let d = crate::lmi::design_passivity(&lcs, kind, &opts, None, true, &mut crate::lmi::Diagnostics::default()).unwrap();
                if let Some(g) = d.gains.clone().filter(|_| d.feasible()) {
                    for s in [1.0, 0.0, rng.gen_range(0.2..3.0)] {
                        let scale = |l: &DMatrix<f64>| l * s;
                        sets.push(("designed", Gains { l1: scale(&g.l1), l2: scale(&g.l2), l3: scale(&g.l3), l4: scale(&g.l4), l5: scale(&g.l5), l6: scale(&g.l6), ..Gains::default() }));
                    }
                    let mut r = sets[1].1.clone();
                    for l in [&mut r.l1, &mut r.l2, &mut r.l3, &mut r.l4, &mut r.l5, &mut r.l6] {
                        l.iter_mut().for_each(|x| *x *= rng.gen_range(0.5..1.5));
                    }
                    sets.push(("perturbed", r));
                }
                for (what, gains) in sets {
                    let label = format!("{} {} {what}", model.name, kind.name());
                    let f = FixedProblem::new(&lcs, kind, &gains, 1e-5).unwrap();
                    let (rn, p, t) = f.solve(None).unwrap();
                    let (ro, lay) = solve_dilated(&f);
                    assert!(rn.solved() && ro.solved(), "{label}: {:?} {:?}", rn.status, ro.status);
                    let (tn, to) = (rn.x[t], ro.x[lay.scalar]);
                    let tol = 1e-6 * (1.0 + to.abs());
                    if to < -tol {
                        assert!(tn <= to + tol, "{label}: t*_Ψ = {tn:e} > t*_Φ = {to:e}");
                        signs[0] += 1;
                    } else if to > tol {
                        assert!(tn >= to - tol, "{label}: t*_Ψ = {tn:e} < t*_Φ = {to:e}");
                        signs[1] += 1;
                    }
                    // Φ's point is feasible for Ψ (t < 0), Ψ's for Φ (t > 0), with S = P L̄1.
                    let psi = fixed_gain_lmi(&f.blk, &f.l1s, &f.l2s, f.mu, f.delta, &p, t);
                    let phi = crate::lmi::design_lmi(&f.blk, &lay, f.mu, f.delta, None);
                    if to < 0.0 {
                        let po = lay.p.value(&ro.x);
                        let mut x = vec![0.0; t + 1];
                        for j in 0..p.rows {
                            for i in 0..=j {
                                x[p.index(i, j)] = po[(i, j)];
                            }
                        }
                        x[t] = to;
                        let e = rel_max_eig(&psi.svec_at(&x));
                        assert!(e <= 1e-7, "{label}: Φ's P violates Ψ by {e:e}");
                    }
                    if tn > 0.0 {
                        let pn = p.value(&rn.x);
                        let mut x = vec![0.0; lay.n_vars];
                        let (s, l) = (&pn * &f.l1s, &f.l2s);
                        for j in 0..pn.ncols() {
                            for i in 0..=j {
                                x[lay.p.index(i, j)] = pn[(i, j)];
                            }
                        }
                        for j in 0..s.ncols() {
                            for i in 0..s.nrows() {
                                x[lay.s.index(i, j)] = s[(i, j)];
                            }
                            for i in 0..l.nrows() {
                                x[lay.l.index(i, j)] = l[(i, j)];
                            }
                        }
                        x[lay.scalar] = tn;
                        let e = rel_max_eig(&phi.svec_at(&x));
                        assert!(e <= 1e-7, "{label}: Ψ's P violates Φ by {e:e}");
                    }
                    let (new, old) = (f.decide(&rn, &p, t), f.decide(&ro, &lay.p, lay.scalar));
                    match old.outcome {
                        Outcome::Undetermined => assert!(
                            match new.outcome {
                                Outcome::Feasible => to < 0.0,
                                Outcome::Infeasible => to > 0.0,
                                Outcome::Undetermined => true,
                            },
                            "{label}: t*_Ψ = {tn:e}, t*_Φ = {to:e}; {:?} vs {:?}",
                            new.note,
                            old.note
                        ),
                        o => assert_eq!(new.outcome, o, "{label}: t*_Ψ = {tn:e}, t*_Φ = {to:e}; {:?} vs {:?}", new.note, old.note),
                    }
                    if new.outcome == Outcome::Feasible {
                        assert!(new.certificate.as_ref().is_some_and(|c| c.holds) && new.p.is_some(), "{label}");
                    }
                    verdicts[match new.outcome { Outcome::Feasible => 0, Outcome::Infeasible => 1, Outcome::Undetermined => 2 }] += 1;
                    println!("{label}: t*_Ψ = {tn:.4e}, t*_Φ = {to:.4e}, {:?} / {:?}", new.outcome, old.outcome);
                }
            }
        }
        println!("t* < 0: {}, t* > 0: {}; feasible / infeasible / undetermined: {verdicts:?}", signs[0], signs[1]);
        assert!(signs[0] >= 5 && signs[1] >= 5, "both signs must be exercised: {signs:?}");
        assert!(verdicts[0] >= 5 && verdicts[1] >= 5, "{verdicts:?}");
    }
}

//! LMI gain synthesis for the passivity-based observers: (6.41) for the
//! observer (6.34) and its counterpart for the extended observer (6.42)
//! with error dynamics (6.44), solved as SDPs with clarabel.
//!
//! **Scaling (§6.5).** The LMI is posed for the scaled system with
//! u → Δq = Δt u and w → w̄ = Δt w (both new variables are Δt times the
//! old, so x_s = T x with T = diag(I, Δt I) and w = σ w̄ with σ = 1/Δt).
//! Then A_s = T A T⁻¹, B_s = σ T B = (M⁻¹W; M⁻¹W) + O(Δt), C_s = C T⁻¹,
//! D_s = σ D = WᵀM⁻¹W, G_s = G T⁻¹ are all O(1). The matrices of (6.40)
//! are related by the diagonal congruence
//! H = σ·diag(T, σ⁻¹I) H_s diag(T, σ⁻¹I), so gains map back to the
//! physical coordinates of (6.34)/(6.45) (x = (q, u), w = P_k) as
//! P = σ T P_s T, L1,3,5 = T⁻¹ L_s, L2,4,6 = L_s, μ unchanged. (Reading
//! the seed's "w by Δt w̄" as w = Δt w̄ instead changes only the factor σ
//! in P, i.e. what the normalisation P_s ⪰ δI means, and leaves B_s and
//! D_s of order Δt²; the gains of Fig. 6.3 do not depend on σ.)
//! The extended outputs are also put in an orthonormal basis (SVD of
//! Ḡ_s): their third direction, a second difference of y, is O(Δt²) and
//! carries the 1/Δt² gains of Fig. 6.3.
//!
//! **LMI** (scaled coordinates, S = P L̄1, Schur complement of (6.40)):
//! ```text
//! Φ(P, S, L̄2) = [ −(1−μ)P     −C̄ᵀ         (PA − SḠ)ᵀ ]
//!               [ −C̄         −(D̄ + D̄ᵀ)    (PB − SJ)ᵀ ]  ⪯ 0,   P ⪰ δI,
//!               [ PA − SḠ     PB − SJ      −P         ]
//! ```
//! C̄ = C − L̄2 Ḡ, D̄ = D − L̄2 J. Basic observer: Ḡ = G, J = 0, L̄1 = L1,
//! L̄2 = L2. Extended: Ḡ = (G; GA; GÃ), J = (0; GB; 0), L̄1 = (L1 L3 L5),
//! L̄2 = (L2 L4 L6), which gives B̄ = B − L3 G B and D̄ = D − L4 G B of
//! (6.44). δ = 0.1·λ_min(D_s + D_sᵀ)/‖B_s‖², well below the largest P
//! that B_sᵀ P B_s ⪯ D_s + D_sᵀ allows (the LMI is not homogeneous in P,
//! so a normalisation too close to that bound would cut the feasible set).
//!
//! **Decision** (like the seed's feasp): phase 1 minimises t subject to
//! Φ ⪯ t Λ, Λ = diag(δI, D_s + D_sᵀ, δI), P ⪰ δI, t ≥ −10⁻². It is always
//! feasible, so the answer does not hinge on the solver's infeasibility
//! detection (which the badly scaled problem can fool; with the literal
//! reading σ = Δt clarabel returned infeasibility certificates for §6.5
//! case III where certified gains exist): t* < −[`FEASIBLE_TOL`] means
//! strictly feasible, t* > [`INFEASIBLE_TOL`] (primal and dual objective)
//! infeasible *for this normalisation of P*, anything between is
//! `Undetermined`. Phase 2 (small gains) then minimises the largest gain
//! entry subject to Φ ⪯ t₂ Λ with the margin t₂ = max(t*/2, −η), so the
//! returned point is strictly inside the LMI rather than on the boundary
//! where the solver's residuals decide the sign. Every gain set returned
//! as feasible has passed [`analysis::certify`]; if phase 2's does not,
//! phase 1's is tried, and otherwise the answer is `Undetermined`.
//!
//! **Structure.** The LMI is assembled sparsely from its blocks
//! ([`assembly`]) and split exactly into the groups of states,
//! constraints and outputs that do not couple ([`groups`], with the
//! proof); each group is solved alone. The Kalman certificate and the
//! robust objective solve their LMIs undivided.

pub(crate) mod assembly;
pub(crate) mod groups;
pub(crate) mod scaled;

use crate::error::DesignError;
use crate::limits::{check_channel, check_lmi_order};
use assembly::{Conic, Lmi, MatVar, ProgressFn, Report, Stage, Vars};
use groups::Block;
use impactobs_core::analysis::{self, Certificate};
use impactobs_core::lcs::DiscreteLcs;
use impactobs_core::observer::{Gains, ObserverKind};
use nalgebra::DMatrix;
use scaled::{scaled_system, to_physical, unstack_gains};

/// Per-step decay rate μ of (6.40) used by default. Small on purpose: a μ
/// that is large per step makes the feasible cases of §6.5 infeasible as
/// Δt shrinks; it certifies V(x̃_k) ≤ (1 − μ)^k V(x̃_0), the actual decay
/// is usually much faster.
pub const DEFAULT_MU: f64 = 1e-5;

/// Default margin η of phase 2, in units of Λ (module docs).
pub const DEFAULT_MARGIN: f64 = 1e-6;

/// Phase 1 stops improving the margin at t = −PHASE1_CAP: only the sign
/// of t* matters, and chasing large margins drives P to extremes.
pub const PHASE1_CAP: f64 = 1e-2;

/// Phase 1 must reach t* < −FEASIBLE_TOL before gains are sought.
pub const FEASIBLE_TOL: f64 = 1e-7;

/// Infeasible needs t* > INFEASIBLE_TOL (primal and dual objective).
/// Between the two tolerances the answer is undetermined: the solver's
/// conditioning can shift t* by that much (§6.5 case III at Δt ≤ 2e-4
/// gives t* ≈ 1.3e4·Δt² > 0, while t* ≈ −0.7 down to Δt = 4e-4 with
/// margin uncapped — a collapse, not a trend).
pub const INFEASIBLE_TOL: f64 = 1e-2;

/// Which feasible point to return.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Objective {
    /// The phase-1 point: largest margin t* (like feasp).
    Feasibility,
    /// Minimise g subject to |S_ij| ≤ g and |(L̄2)_ij| ≤ g (scaled
    /// coordinates, orthonormal output basis). With P ⪰ δI,
    /// ‖L̄1‖₂ = ‖P⁻¹S‖₂ ≤ ‖S‖₂/δ, so this bounds all gains; large gains
    /// amplify measurement noise (Remark 7.1).
    SmallGains,
    /// Steady-state Kalman gains of the linear part for `DesignOptions::noise`
    /// ([`impactobs_core::kalman`]), then an LMI in P alone for the certificate
    /// (`certify_fixed_gains`); returned uncertified (P empty) if none is found.
    Kalman,
    /// Minimise the certified ℓ2 gain γ from the weighted noise
    /// ([`DesignOptions::noise`]) to the velocity error; see the
    /// crate's robust module.
    Robust,
}

impl Objective {
    /// Every objective, in the CLI's order.
    pub const ALL: [Objective; 4] = [Objective::Feasibility, Objective::SmallGains, Objective::Kalman, Objective::Robust];

    /// The CLI / JSON name.
    pub fn name(self) -> &'static str {
        match self {
            Objective::Feasibility => "feasibility",
            Objective::SmallGains => "small-gains",
            Objective::Kalman => "kalman",
            Objective::Robust => "robust",
        }
    }

    /// The objective called `s` by [`Objective::name`].
    pub fn from_name(s: &str) -> Option<Objective> {
        Objective::ALL.iter().copied().find(|o| o.name() == s)
    }
}

pub use impactobs_core::kalman::NoiseLevels;

/// Options of a design.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DesignOptions {
    /// Which point to return.
    pub objective: Objective,
    /// Decay rate μ of (6.40), per step, in (0, 1).
    pub mu: f64,
    /// Phase-2 margin η ≥ 0 (module docs).
    pub margin: f64,
    /// Sensor noise and model error (Kalman and robust objectives).
    pub noise: NoiseLevels,
    /// The test along a recorded run of the Kalman gains of these levels
    /// (`tune::check_on_run`): gains the mode test refuses pass if it holds
    /// for the same observer, σ_w, Δt and LCS.
    pub run_check: Option<crate::stability::RunGrowth>,
}

impl Default for DesignOptions {
    fn default() -> Self {
        DesignOptions { objective: Objective::SmallGains, mu: DEFAULT_MU, margin: DEFAULT_MARGIN, noise: NoiseLevels::default(), run_check: None }
    }
}

/// Outcome of a design.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Outcome {
    /// Gains found and certified by [`analysis::certify`].
    Feasible,
    /// Phase 1 found t* > 0: no P, gains satisfy the LMI.
    Infeasible,
    /// Neither (solver failure, |t*| tiny, or the independent check
    /// failed); see `Design::note`.
    Undetermined,
}

/// Result of a design (`impactobs_design::design`).
#[derive(Clone, Debug)]
pub struct Design {
    /// Observer the gains are for.
    pub kind: ObserverKind,
    /// Step Δt of the discrete model.
    pub dt: f64,
    /// The verdict.
    pub outcome: Outcome,
    /// Optimal phase-1 margin t* (< 0: strictly feasible); NaN if unknown.
    pub margin_t: f64,
    /// Gains in physical coordinates (x = (q, u), w = P_k), with P and μ:
    /// (6.40) / (6.44) hold with them directly. Only when feasible.
    pub gains: Option<Gains>,
    /// The same gains in the scaled coordinates of §6.5 (Fig. 6.3).
    pub scaled_gains: Option<Gains>,
    /// Independent check of `gains`.
    pub certificate: Option<Certificate>,
    /// clarabel's final status per phase, e.g. "Solved".
    pub solver_status: Vec<String>,
    /// Interior-point iterations over all solves.
    pub iterations: u32,
    /// Explanation when undetermined (or, for Kalman gains, why they are uncertified).
    pub note: Option<String>,
    /// Objective the gains were designed for.
    pub objective: Objective,
    /// Certified ℓ2 gain from the weighted noise to the velocity error
    /// (m/s per unit weighted disturbance); robust objective only.
    pub gamma: Option<f64>,
    /// Independent check of `gamma` (robust objective only).
    pub l2_certificate: Option<analysis::L2Certificate>,
    /// Mode-wise stability test of gains (6.40) does not certify
    /// (`crate::stability`); None when not run.
    pub stability: Option<crate::stability::ModeStability>,
}

impl Design {
    /// A design that has not decided anything yet (filled in by the phases).
    pub(crate) fn undetermined(kind: ObserverKind, dt: f64, objective: Objective) -> Design {
        Design {
            kind,
            dt,
            outcome: Outcome::Undetermined,
            margin_t: f64::NAN,
            gains: None,
            scaled_gains: None,
            certificate: None,
            solver_status: Vec::new(),
            iterations: 0,
            note: None,
            objective,
            gamma: None,
            l2_certificate: None,
            stability: None,
        }
    }

    /// Gains were produced: for the LMI objectives certified ones, for
    /// Kalman also uncertified ones (see [`Design::certified`]).
    pub fn feasible(&self) -> bool {
        self.outcome == Outcome::Feasible
    }

    /// The gains carry a certificate P of (6.40) that [`analysis::certify`] accepted.
    pub fn certified(&self) -> bool {
        self.feasible()
            && self.gains.as_ref().is_some_and(|g| !g.p.is_empty())
            && self.certificate.as_ref().is_some_and(|c| c.holds)
    }
}


/// Largest absolute entry over L1..L6 (‖·‖_max of Fig. 6.3).
pub fn max_gain_entry(g: &Gains) -> f64 {
    [&g.l1, &g.l2, &g.l3, &g.l4, &g.l5, &g.l6].iter().map(|m| m.amax()).fold(0.0, f64::max)
}


/// The decay rate μ of (6.40) lies in (0, 1).
pub(crate) fn check_mu(mu: f64) -> Result<(), DesignError> {
    if !(mu.is_finite() && mu > 0.0 && mu < 1.0) {
        return Err(DesignError::Invalid(format!("mu = {} must lie in (0, 1)", impactobs_core::num(mu))));
    }
    Ok(())
}

/// Phase 1's answer (module docs, **Decision**).
pub(crate) enum Phase1 {
    /// The dual bound, too, is above INFEASIBLE_TOL.
    Infeasible,
    /// Neither: at best marginally feasible.
    Marginal,
    /// t* < −FEASIBLE_TOL (and so the primal objective).
    StrictlyFeasible,
}

/// The decision on phase 1's margin t and the solver's primal and dual
/// objectives, for the design LMI and the fixed-gain certificate alike.
pub(crate) fn phase1_verdict(t: f64, primal: f64, dual: f64) -> Phase1 {
    if primal.min(dual) > INFEASIBLE_TOL {
        Phase1::Infeasible
    } else if t >= -FEASIBLE_TOL || primal > -FEASIBLE_TOL {
        Phase1::Marginal
    } else {
        Phase1::StrictlyFeasible
    }
}

/// Options of the two LMI objectives, checked once.
pub(crate) fn check_options(mu: f64, margin: f64) -> Result<(), DesignError> {
    check_mu(mu)?;
    if !(margin.is_finite() && margin >= 0.0) {
        return Err(DesignError::Invalid(format!("margin = {} must be >= 0", impactobs_core::num(margin))));
    }
    Ok(())
}

/// `kind` as "extended?", refusing kinds without an LMI and an extended
/// observer without a position-only output.
pub(crate) fn lmi_kind(lcs: &DiscreteLcs, kind: ObserverKind) -> Result<bool, DesignError> {
    let extended = match kind {
        ObserverKind::Passivity => false,
        ObserverKind::ExtendedPassivity => true,
        other => return Err(DesignError::Invalid(format!("{} has no LMI design (only passivity, extended-passivity)", other.name()))),
    };
    if extended && !analysis::output_is_position_only(&lcs.g) {
        return Err(DesignError::Invalid(
            "the extended observer needs a position-only output (velocity columns of G must be 0)".into(),
        ));
    }
    Ok(extended)
}

/// Decision variables of the design LMI: P (N×N symmetric), S (N×q),
/// L̄2 (m×q), one scalar (t or g).
pub(crate) struct Layout {
    pub(crate) p: MatVar,
    pub(crate) s: MatVar,
    pub(crate) l: MatVar,
    pub(crate) scalar: usize,
    pub(crate) n_vars: usize,
}

impl Layout {
    pub(crate) fn new(nx: usize, q: usize, m: usize) -> Layout {
        let mut v = Vars::default();
        let (p, s, l) = (v.symmetric(nx), v.full(nx, q), v.full(m, q));
        let scalar = v.scalar();
        Layout { p, s, l, scalar, n_vars: v.count }
    }
}

/// Φ(P, S, L̄2) − tΛ of the module docs (t the scalar variable, or the
/// constant `t_fixed`), blocks (x, w, x⁺).
pub(crate) fn design_lmi(blk: &Block, lay: &Layout, mu: f64, delta: f64, t_fixed: Option<f64>) -> Lmi {
    let nx = blk.a.nrows();
    let m = blk.b.ncols();
    let dd = &blk.d + blk.d.transpose();
    let mut f = Lmi::new(&[nx, m, nx]);
    let (p, s, l) = (&lay.p, &lay.s, &lay.l);
    // (1,1) −(1−μ)P, (3,3) −P
    f.add_var(0, 0, -(1.0 - mu), None, p, None);
    f.add_var(2, 2, -1.0, None, p, None);
    // (2,1) −C̄ = −C + L̄2Ḡ; (2,2) −(D̄ + D̄ᵀ) = −(D + Dᵀ) + He(L̄2J)
    f.add_const(1, 0, &(-&blk.c));
    f.add_var(1, 0, 1.0, None, l, Some(&blk.gbar));
    f.add_const(1, 1, &(-&dd));
    f.add_var(1, 1, 2.0, None, l, Some(&blk.j));
    // (3,1) PA − SḠ, (3,2) PB − SJ
    f.add_var(2, 0, 1.0, None, p, Some(&blk.a));
    f.add_var(2, 0, -1.0, None, s, Some(&blk.gbar));
    f.add_var(2, 1, 1.0, None, p, Some(&blk.b));
    f.add_var(2, 1, -1.0, None, s, Some(&blk.j));
    // −tΛ, Λ = diag(δI, D + Dᵀ, δI)
    match t_fixed {
        None => {
            f.add_scalar_identity(0, lay.scalar, -delta, nx);
            f.add_scalar(1, 1, lay.scalar, &(-&dd));
            f.add_scalar_identity(2, lay.scalar, -delta, nx);
        }
        Some(t) => {
            let de = DMatrix::<f64>::identity(nx, nx) * (-delta * t);
            f.add_const(0, 0, &de);
            f.add_const(1, 1, &(&dd * -t));
            f.add_const(2, 2, &de);
        }
    }
    f
}

/// The shared constraints: Φ − tΛ ⪯ 0 and P ⪰ δI.
pub(crate) fn base_constraints(blk: &Block, lay: &Layout, mu: f64, delta: f64, t_fixed: Option<f64>) -> Conic {
    let mut c = Conic::new(lay.n_vars);
    c.nsd(design_lmi(blk, lay, mu, delta, t_fixed));
    c.nsd(p_floor(&lay.p, delta));
    c
}

/// δI − P ⪯ 0, the normalisation of P (module docs).
pub(crate) fn p_floor(p: &MatVar, delta: f64) -> Lmi {
    let nx = p.rows;
    let mut floor = Lmi::new(&[nx]);
    floor.add_const(0, 0, &(DMatrix::<f64>::identity(nx, nx) * delta));
    floor.add_var(0, 0, -1.0, None, p, None);
    floor
}

/// Optimal values the public result does not carry (tests, benchmark).
#[derive(Default, Debug)]
#[doc(hidden)]
pub struct Diagnostics {
    /// Phase-2 optimum g* (max over blocks).
    pub phase2_objective: f64,
    /// Number of independent blocks solved.
    pub blocks: usize,
}

/// What the phases found for one block.
struct BlockSolution {
    phase1: Vec<f64>,
    phase2: Option<Vec<f64>>,
}

/// The feasibility / small-gains design ([`Objective::Feasibility`],
/// [`Objective::SmallGains`]) with the exact split into uncoupled groups
/// (`split`), or undivided in the same block-diagonal output basis.
#[doc(hidden)]
pub fn design_passivity(
    lcs: &DiscreteLcs,
    kind: ObserverKind,
    opts: &DesignOptions,
    progress: Option<&ProgressFn>,
    split: bool,
    diag: &mut Diagnostics,
) -> Result<Design, DesignError> {
    let extended = lmi_kind(lcs, kind)?;
    check_options(opts.mu, opts.margin)?;
    let nx = lcs.states();
    let n = nx / 2;
    let (p, m) = (lcs.g.nrows(), lcs.b.ncols());
    let sys = scaled_system(lcs, extended)?;
    check_channel(&sys.b, &sys.d)?;
    let groups = groups::groups(&sys);
    if groups.is_empty() {
        return Err(DesignError::Invalid("the model has no states to design gains for".into()));
    }
    let (largest, count) = if split { (groups.iter().map(|g| g.lmi_order()).max().unwrap_or(0), groups.len()) } else { (2 * nx + m, 1) };
    check_lmi_order(largest, count)?;
    let blocks: Vec<Block> = if split { groups.into_iter().map(|g| groups::block(&sys, g)).collect::<Result<_, _>>()? } else { vec![groups::whole(&sys, &groups)?] };
    let delta = sys.p_floor()?;
    let mut out = Design::undetermined(kind, lcs.dt, opts.objective);
    let nb = blocks.len();
    diag.blocks = nb;
    let layouts: Vec<Layout> = blocks.iter().map(|b| Layout::new(b.a.nrows(), b.gbar.nrows(), b.b.ncols())).collect();
    let report = |name: &'static str, block: usize| -> Report { progress.map(|f| (f, Stage { name, block, blocks: nb })) };

    // Phase 1: largest margin per block; t* = max over blocks.
    let mut sols = Vec::with_capacity(nb);
    let (mut t_star, mut primal, mut dual) = (f64::NEG_INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
    let mut status1 = clarabel::solver::SolverStatus::Solved;
    for (i, (blk, lay)) in blocks.iter().zip(&layouts).enumerate() {
        let mut c1 = base_constraints(blk, lay, opts.mu, delta, None);
        c1.le(&[(vec![(lay.scalar, -1.0)], PHASE1_CAP)]); // t ≥ −cap
        let mut q1 = vec![0.0; lay.n_vars];
        q1[lay.scalar] = 1.0;
        let r1 = c1.solve(&q1, report("phase 1 (margin)", i))?;
        out.iterations += r1.iterations;
        if !r1.solved() {
            status1 = r1.status;
            break;
        }
        if r1.status != clarabel::solver::SolverStatus::Solved {
            status1 = r1.status;
        }
        t_star = t_star.max(r1.x[lay.scalar]);
        primal = primal.max(r1.primal);
        dual = dual.max(r1.dual);
        sols.push(BlockSolution { phase1: r1.x, phase2: None });
    }
    out.solver_status.push(format!("{:?}", status1));
    if sols.len() < nb {
        out.note = Some(format!("the SDP solver stopped without a decision ({:?})", status1));
        return Ok(out);
    }
    out.margin_t = t_star;
    match phase1_verdict(t_star, primal, dual) {
        Phase1::Infeasible => {
            out.outcome = Outcome::Infeasible;
            return Ok(out);
        }
        Phase1::Marginal => {
            out.note = Some(format!("undecided: the LMI is at best marginally feasible (phase-1 margin t* = {:e})", t_star));
            return Ok(out);
        }
        Phase1::StrictlyFeasible => {}
    }

    // Phase 2: small gains at the fixed margin t2 > t* ≥ t*_g.
    let mut have2 = false;
    if opts.objective == Objective::SmallGains {
        let t2 = (0.5 * t_star).max(-opts.margin);
        let mut status2 = clarabel::solver::SolverStatus::Solved;
        for (i, (blk, lay)) in blocks.iter().zip(&layouts).enumerate() {
            let mut c2 = base_constraints(blk, lay, opts.mu, delta, Some(t2));
            let gi = lay.scalar;
            let bounds: Vec<(Vec<(usize, f64)>, f64)> = (lay.s.offset..gi)
                .flat_map(|v| [(vec![(v, 1.0), (gi, -1.0)], 0.0), (vec![(v, -1.0), (gi, -1.0)], 0.0)])
                .collect();
            c2.le(&bounds);
            let mut q2 = vec![0.0; lay.n_vars];
            q2[gi] = 1.0;
            let r2 = c2.solve(&q2, report("phase 2 (small gains)", i))?;
            out.iterations += r2.iterations;
            if !r2.solved() {
                status2 = r2.status;
                break;
            }
            if r2.status != clarabel::solver::SolverStatus::Solved {
                status2 = r2.status;
            }
            diag.phase2_objective = diag.phase2_objective.max(r2.primal);
            sols[i].phase2 = Some(r2.x);
        }
        out.solver_status.push(format!("{:?}", status2));
        have2 = sols.iter().all(|s| s.phase2.is_some());
    }

    let mut last_reason = String::new();
    for use2 in [true, false] {
        if use2 && !have2 {
            continue;
        }
        // The block solutions, block-diagonal in the groups, original outputs.
        let q_all = sys.gbar_out.nrows();
        let mut ps = DMatrix::zeros(nx, nx);
        let mut l1bar = DMatrix::zeros(nx, q_all);
        let mut l2bar = DMatrix::zeros(m, q_all);
        let mut ok = true;
        for ((blk, lay), sol) in blocks.iter().zip(&layouts).zip(&sols) {
            let x = if use2 { sol.phase2.as_deref().unwrap_or(&sol.phase1) } else { &sol.phase1 };
            let (pg, sg, lg) = (lay.p.value(x), lay.s.value(x), lay.l.value(x));
            let Some(chol) = nalgebra::Cholesky::new(pg.clone()) else {
                ok = false;
                break;
            };
            let l1g = chol.solve(&sg) * &blk.basis;
            let l2g = lg * &blk.basis;
            let g = &blk.group;
            for (a, &i) in g.states.iter().enumerate() {
                for (b, &j) in g.states.iter().enumerate() {
                    ps[(i, j)] = pg[(a, b)];
                }
                for (b, &r) in g.rows.iter().enumerate() {
                    l1bar[(i, r)] = l1g[(a, b)];
                }
            }
            for (a, &c) in g.constraints.iter().enumerate() {
                for (b, &r) in g.rows.iter().enumerate() {
                    l2bar[(c, r)] = l2g[(a, b)];
                }
            }
        }
        if !ok {
            last_reason = "the solver's P is not positive definite".into();
            continue;
        }
        let scaled = unstack_gains(l1bar, l2bar, p, extended, ps, opts.mu);
        let gains = to_physical(&scaled, n, lcs.dt);
        let cert = analysis::certify(lcs, kind, &gains);
        if cert.holds {
            out.outcome = Outcome::Feasible;
            out.gains = Some(gains);
            out.scaled_gains = Some(scaled);
            out.certificate = Some(cert);
            return Ok(out);
        }
        last_reason = cert.reason.clone().unwrap_or_default();
        out.certificate = Some(cert);
    }
    out.note = Some(format!("the solver's gains failed the independent check: {}", last_reason));
    Ok(out)
}

/// The undivided phase-1 LMI data as JSON (A, B, C, D, Gbar, J in the
/// scaled coordinates and the block-diagonal output basis, delta, mu,
/// PHASE1_CAP), row-major: what `benches/cvxpy_design.py` solves.
#[doc(hidden)]
pub fn lmi_data_json(lcs: &DiscreteLcs, kind: ObserverKind, opts: &DesignOptions) -> Result<String, DesignError> {
    let extended = lmi_kind(lcs, kind)?;
    let sys = scaled_system(lcs, extended)?;
    let blk = groups::whole(&sys, &groups::groups(&sys))?;
    let mat = |x: &DMatrix<f64>| {
        let rows: Vec<String> = (0..x.nrows())
            .map(|i| format!("[{}]", x.row(i).iter().map(|v| format!("{:e}", v)).collect::<Vec<_>>().join(",")))
            .collect();
        format!("[{}]", rows.join(","))
    };
    Ok(format!(
        "{{\"nx\":{},\"m\":{},\"q\":{},\"A\":{},\"B\":{},\"C\":{},\"D\":{},\"Gbar\":{},\"J\":{},\"delta\":{:e},\"mu\":{:e},\"cap\":{:e},\"margin\":{:e}}}",
        blk.a.nrows(),
        blk.b.ncols(),
        blk.gbar.nrows(),
        mat(&blk.a),
        mat(&blk.b),
        mat(&blk.c),
        mat(&blk.d),
        mat(&blk.gbar),
        mat(&blk.j),
        sys.p_floor()?,
        opts.mu,
        PHASE1_CAP,
        opts.margin
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use impactobs_core::Model;
    use rand::{Rng, SeedableRng};

    /// Φ of the module docs straight from its formula, dense.
    fn phi_dense(blk: &Block, p: &DMatrix<f64>, s: &DMatrix<f64>, l2: &DMatrix<f64>, mu: f64) -> DMatrix<f64> {
        let (nx, m) = (blk.a.nrows(), blk.b.ncols());
        let cbar = &blk.c - l2 * &blk.gbar;
        let dbar = &blk.d - l2 * &blk.j;
        let x31 = p * &blk.a - s * &blk.gbar;
        let x32 = p * &blk.b - s * &blk.j;
        let mut f = DMatrix::zeros(2 * nx + m, 2 * nx + m);
        f.view_mut((0, 0), (nx, nx)).copy_from(&(p * -(1.0 - mu)));
        f.view_mut((nx, 0), (m, nx)).copy_from(&(-&cbar));
        f.view_mut((0, nx), (nx, m)).copy_from(&(-cbar.transpose()));
        f.view_mut((nx, nx), (m, m)).copy_from(&(-(&dbar + dbar.transpose())));
        f.view_mut((nx + m, 0), (nx, nx)).copy_from(&x31);
        f.view_mut((0, nx + m), (nx, nx)).copy_from(&x31.transpose());
        f.view_mut((nx + m, nx), (nx, m)).copy_from(&x32);
        f.view_mut((nx, nx + m), (m, nx)).copy_from(&x32.transpose());
        f.view_mut((nx + m, nx + m), (nx, nx)).copy_from(&(-p));
        f
    }

    fn svec(m: &DMatrix<f64>) -> Vec<f64> {
        let mut v = Vec::new();
        for j in 0..m.ncols() {
            for i in 0..=j {
                v.push(if i == j { m[(i, j)] } else { m[(i, j)] * std::f64::consts::SQRT_2 });
            }
        }
        v
    }

    /// The sparse assembly of Φ − tΛ equals the dense formula at random
    /// (P, S, L̄2, t), for both observers, on the coupled two-mass model.
    #[test]
    fn sparse_assembly_matches_dense_phi() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let lcs = DiscreteLcs::new(&Model::two_mass(None), 1e-3);
        for extended in [false, true] {
            let sys = scaled_system(&lcs, extended).unwrap();
            let blk = groups::single(&sys);
            let (nx, m, q) = (blk.a.nrows(), blk.b.ncols(), blk.gbar.nrows());
            let lay = Layout::new(nx, q, m);
            let (mu, delta) = (0.01, 0.3);
            let lmi = design_lmi(&blk, &lay, mu, delta, None);
            let dd = &blk.d + blk.d.transpose();
            let mut lambda = DMatrix::<f64>::zeros(2 * nx + m, 2 * nx + m);
            for i in 0..nx {
                lambda[(i, i)] = delta;
                lambda[(nx + m + i, nx + m + i)] = delta;
            }
            lambda.view_mut((nx, nx), (m, m)).copy_from(&dd);
            for _ in 0..5 {
                let x: Vec<f64> = (0..lay.n_vars).map(|_| rng.gen_range(-1.0..1.0)).collect();
                let (p, s, l) = (lay.p.value(&x), lay.s.value(&x), lay.l.value(&x));
                assert_eq!(p, p.transpose());
                let want = svec(&(phi_dense(&blk, &p, &s, &l, mu) - &lambda * x[lay.scalar]));
                let got = lmi.svec_at(&x);
                assert_eq!(want.len(), got.len());
                for (a, b) in want.iter().zip(&got) {
                    assert!((a - b).abs() <= 1e-12 * (1.0 + a.abs()), "extended {extended}: {a} vs {b}");
                }
            }
        }
    }
}

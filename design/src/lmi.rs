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
//! H = σ⁻¹·diag(T, σ⁻¹I) H_s diag(T, σ⁻¹I), so gains map back to the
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

use impactobs_core::analysis::{self, Certificate};
use impactobs_core::lcs::DiscreteLcs;
use impactobs_core::observer::{Gains, ObserverKind};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use nalgebra::DMatrix;
use openblas_src as _;
use std::fmt;

/// Per-step decay rate μ of (6.40) used by default. Small on purpose: a μ
/// that is large per step makes the feasible cases of §6.5 infeasible as
/// Δt shrinks; it certifies V(x̃_k) ≤ (1 − μ)^k V(x̃_0), the actual decay
/// is usually much faster.
pub const DEFAULT_MU: f64 = 1e-5;

/// Default margin η of phase 2, in units of Λ (module docs).
pub const DEFAULT_MARGIN: f64 = 1e-6;

/// Relative normalisation of P (module docs).
pub const P_FLOOR_REL: f64 = 0.1;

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
    /// ([`certify_fixed_gains`]); returned uncertified (P empty) if none is found.
    Kalman,
    /// Minimise the certified ℓ2 gain γ from the weighted noise
    /// ([`DesignOptions::noise`]) to the velocity error; see
    /// [`crate::robust`].
    Robust,
}

impl Objective {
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

    pub fn from_name(s: &str) -> Option<Objective> {
        Objective::ALL.iter().copied().find(|o| o.name() == s)
    }
}

pub use impactobs_core::kalman::NoiseLevels;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DesignOptions {
    pub objective: Objective,
    /// Decay rate μ of (6.40), per step, in (0, 1).
    pub mu: f64,
    /// Phase-2 margin η ≥ 0 (module docs).
    pub margin: f64,
    /// Sensor noise and model error (Kalman and robust objectives).
    pub noise: NoiseLevels,
}

impl Default for DesignOptions {
    fn default() -> Self {
        DesignOptions { objective: Objective::SmallGains, mu: DEFAULT_MU, margin: DEFAULT_MARGIN, noise: NoiseLevels::default() }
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

/// Result of [`design`].
#[derive(Clone, Debug)]
pub struct Design {
    pub kind: ObserverKind,
    pub dt: f64,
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

#[derive(Clone, Debug, PartialEq)]
pub enum DesignError {
    /// Kind without an LMI, options out of range, output unsuitable.
    Invalid(String),
    /// clarabel refused the problem data.
    Solver(String),
}

impl fmt::Display for DesignError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DesignError::Invalid(s) => write!(f, "gain design: {}", s),
            DesignError::Solver(s) => write!(f, "gain design: SDP solver: {}", s),
        }
    }
}

impl std::error::Error for DesignError {}

/// Largest absolute entry over L1..L6 (‖·‖_max of Fig. 6.3).
pub fn max_gain_entry(g: &Gains) -> f64 {
    [&g.l1, &g.l2, &g.l3, &g.l4, &g.l5, &g.l6].iter().map(|m| m.amax()).fold(0.0, f64::max)
}

/// The scaled system of §6.5 in the generic form of the module docs.
pub(crate) struct ScaledSystem {
    pub(crate) a: DMatrix<f64>,
    pub(crate) b: DMatrix<f64>,
    pub(crate) c: DMatrix<f64>,
    pub(crate) d: DMatrix<f64>,
    /// Ḡ_s in the orthonormal output basis (q × N).
    pub(crate) gbar: DMatrix<f64>,
    /// J in the same basis (q × m).
    pub(crate) j: DMatrix<f64>,
    /// ȳ' = basis · ȳ; gains in the original outputs are L̄' · basis.
    pub(crate) basis: DMatrix<f64>,
}

pub(crate) fn state_scaling(n: usize, dt: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    let t = DMatrix::from_fn(2 * n, 2 * n, |i, j| if i != j { 0.0 } else if i < n { 1.0 } else { dt });
    let tinv = DMatrix::from_fn(2 * n, 2 * n, |i, j| if i != j { 0.0 } else if i < n { 1.0 } else { 1.0 / dt });
    (t, tinv)
}

/// ȳ' = R ȳ with R = Σ⁻¹Uᵀ on range(Ḡ) (Ḡ = UΣVᵀ) and an orthonormal
/// complement elsewhere: the new output matrix R Ḡ has orthonormal rows.
fn output_basis(gbar: &DMatrix<f64>) -> DMatrix<f64> {
    let q = gbar.nrows();
    let svd = gbar.clone().svd(true, false);
    let u = svd.u.expect("U was computed");
    let smax = svd.singular_values.max();
    let tol = analysis::rank_tolerance(gbar.nrows(), gbar.ncols(), smax);
    let mut r = DMatrix::zeros(q, q);
    let mut k = 0;
    for i in 0..u.ncols() {
        let sv = svd.singular_values[i];
        if sv > tol {
            r.row_mut(k).copy_from(&(u.column(i).transpose() / sv));
            k += 1;
        }
    }
    if k < q {
        let mut range = DMatrix::zeros(q, k);
        let mut c = 0;
        for i in 0..u.ncols() {
            if svd.singular_values[i] > tol {
                range.column_mut(c).copy_from(&u.column(i));
                c += 1;
            }
        }
        let proj = DMatrix::<f64>::identity(q, q) - &range * range.transpose();
        let u2 = proj.svd(true, false).u.expect("U was computed");
        for i in 0..(q - k) {
            r.row_mut(k + i).copy_from(&u2.column(i).transpose());
        }
    }
    r
}

pub(crate) fn scaled_system(lcs: &DiscreteLcs, extended: bool) -> ScaledSystem {
    let nx = lcs.states();
    let n = nx / 2;
    let dt = lcs.dt;
    let sigma = 1.0 / dt;
    let (t, tinv) = state_scaling(n, dt);
    let a = &t * &lcs.a * &tinv;
    let b = &t * &lcs.b * sigma;
    let c = &lcs.c * &tinv;
    let d = &lcs.d * sigma;
    let g = &lcs.g * &tinv;
    let (p, m) = (g.nrows(), lcs.b.ncols());
    let (gbar, j) = if extended {
        let at = analysis::back_propagation(n, 1.0); // T Ã T⁻¹ = [[I, −I], [0, 0]]
        let mut gbar = DMatrix::zeros(3 * p, nx);
        gbar.rows_mut(0, p).copy_from(&g);
        gbar.rows_mut(p, p).copy_from(&(&g * &a));
        gbar.rows_mut(2 * p, p).copy_from(&(&g * &at));
        let mut j = DMatrix::zeros(3 * p, m);
        j.rows_mut(p, p).copy_from(&(&g * &b));
        (gbar, j)
    } else {
        (g, DMatrix::zeros(p, m))
    };
    let basis = output_basis(&gbar);
    ScaledSystem { a, b, c, d, gbar: &basis * &gbar, j: &basis * &j, basis }
}

/// Decision vector: P (upper triangle, column by column), S (N×q,
/// column-major), L̄2 (m×q, column-major), one scalar (t or g).
pub(crate) struct Layout {
    pub(crate) nx: usize,
    pub(crate) q: usize,
    pub(crate) m: usize,
}

impl Layout {
    pub(crate) fn n_p(&self) -> usize {
        self.nx * (self.nx + 1) / 2
    }
    fn n_s(&self) -> usize {
        self.nx * self.q
    }
    fn n_l(&self) -> usize {
        self.m * self.q
    }
    pub(crate) fn scalar(&self) -> usize {
        self.n_p() + self.n_s() + self.n_l()
    }
    fn n_vars(&self) -> usize {
        self.scalar() + 1
    }
    pub(crate) fn unpack(&self, x: &[f64]) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
        let mut p = DMatrix::zeros(self.nx, self.nx);
        let mut k = 0;
        for j in 0..self.nx {
            for i in 0..=j {
                p[(i, j)] = x[k];
                p[(j, i)] = x[k];
                k += 1;
            }
        }
        let s = DMatrix::from_column_slice(self.nx, self.q, &x[k..k + self.n_s()]);
        k += self.n_s();
        let l = DMatrix::from_column_slice(self.m, self.q, &x[k..k + self.n_l()]);
        (p, s, l)
    }
}

/// Φ of the module docs at (P, S, L̄2) — affine in them.
fn lmi_matrix(sys: &ScaledSystem, p: &DMatrix<f64>, s: &DMatrix<f64>, l2: &DMatrix<f64>, mu: f64) -> DMatrix<f64> {
    let nx = sys.a.nrows();
    let m = sys.b.ncols();
    let k = 2 * nx + m;
    let cbar = &sys.c - l2 * &sys.gbar;
    let dbar = &sys.d - l2 * &sys.j;
    let x31 = p * &sys.a - s * &sys.gbar;
    let x32 = p * &sys.b - s * &sys.j;
    let mut f = DMatrix::zeros(k, k);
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

/// clarabel's PSD-triangle vectorisation: upper triangle column by
/// column, off-diagonal entries times √2.
fn svec(m: &DMatrix<f64>) -> Vec<f64> {
    let n = m.nrows();
    let mut v = Vec::with_capacity(n * (n + 1) / 2);
    for j in 0..n {
        for i in 0..=j {
            v.push(if i == j { m[(i, j)] } else { m[(i, j)] * std::f64::consts::SQRT_2 });
        }
    }
    v
}

pub(crate) struct SolveResult {
    pub(crate) status: SolverStatus,
    pub(crate) x: Vec<f64>,
    pub(crate) iterations: u32,
    primal: f64,
    dual: f64,
}

/// Conic program data in clarabel's form min qᵀx, Ax + s = b, s ∈ K.
pub(crate) struct Conic {
    nv: usize,
    rows: Vec<usize>,
    cols: Vec<usize>,
    vals: Vec<f64>,
    b: Vec<f64>,
    cones: Vec<SupportedConeT<f64>>,
}

impl Conic {
    pub(crate) fn new(nv: usize) -> Conic {
        Conic { nv, rows: Vec::new(), cols: Vec::new(), vals: Vec::new(), b: Vec::new(), cones: Vec::new() }
    }

    /// F(x) ⪯ 0 for F affine in x: s = −svec(F(x)) ∈ PSD.
    pub(crate) fn nsd(&mut self, f: impl Fn(&[f64]) -> DMatrix<f64>) {
        let mut x = vec![0.0; self.nv];
        let f0 = f(&x);
        let f0v = svec(&f0);
        let r0 = self.b.len();
        self.b.extend(f0v.iter().map(|v| -v));
        for i in 0..self.nv {
            x[i] = 1.0;
            let fi = svec(&f(&x));
            x[i] = 0.0;
            for (r, (a, a0)) in fi.iter().zip(&f0v).enumerate() {
                let v = a - a0;
                if v != 0.0 {
                    self.rows.push(r0 + r);
                    self.cols.push(i);
                    self.vals.push(v);
                }
            }
        }
        self.cones.push(SupportedConeT::PSDTriangleConeT(f0.nrows()));
    }

    /// Σ coef·x_var ≤ rhs, each as one row of a nonnegative cone.
    pub(crate) fn le(&mut self, rows: &[(Vec<(usize, f64)>, f64)]) {
        self.linear_rows(rows);
        self.cones.push(SupportedConeT::NonnegativeConeT(rows.len()));
    }

    /// Appends rows Σ coef·x_var + s = rhs (the caller adds their cone).
    fn linear_rows(&mut self, rows: &[(Vec<(usize, f64)>, f64)]) {
        for (terms, rhs) in rows {
            let r = self.b.len();
            for &(v, c) in terms {
                self.rows.push(r);
                self.cols.push(v);
                self.vals.push(c);
            }
            self.b.push(*rhs);
        }
    }

    pub(crate) fn solve(self, q: &[f64]) -> Result<SolveResult, DesignError> {
        let a = CscMatrix::new_from_triplets(self.b.len(), self.nv, self.rows, self.cols, self.vals);
        let p = CscMatrix::<f64>::zeros((self.nv, self.nv));
        let settings = DefaultSettings::<f64> { verbose: false, max_iter: 300, ..DefaultSettings::default() };
        let mut solver =
            DefaultSolver::new(&p, q, &a, &self.b, &self.cones, settings).map_err(|e| DesignError::Solver(format!("{:?}", e)))?;
        solver.solve();
        let sol = &solver.solution;
        Ok(SolveResult { status: sol.status, x: sol.x.clone(), iterations: sol.iterations, primal: sol.obj_val, dual: sol.obj_val_dual })
    }
}

/// The shared constraints: Φ(P, S, L̄2) − t Λ ⪯ 0 (t the scalar variable
/// if `t_fixed` is None) and P ⪰ δI.
fn base_constraints(sys: &ScaledSystem, lay: &Layout, mu: f64, delta: f64, t_fixed: Option<f64>) -> Conic {
    let nx = lay.nx;
    let m = lay.m;
    let dd = &sys.d + sys.d.transpose();
    let mut lambda = DMatrix::<f64>::zeros(2 * nx + m, 2 * nx + m);
    lambda.view_mut((0, 0), (nx, nx)).fill_with_identity();
    lambda.view_mut((nx + m, nx + m), (nx, nx)).fill_with_identity();
    lambda.view_mut((0, 0), (nx, nx)).scale_mut(delta);
    lambda.view_mut((nx + m, nx + m), (nx, nx)).scale_mut(delta);
    lambda.view_mut((nx, nx), (m, m)).copy_from(&dd);
    let mut c = Conic::new(lay.n_vars());
    let ts = lay.scalar();
    c.nsd(|x| {
        let (p, s, l) = lay.unpack(x);
        let t = t_fixed.unwrap_or(x[ts]);
        lmi_matrix(sys, &p, &s, &l, mu) - &lambda * t
    });
    let floor = DMatrix::<f64>::identity(nx, nx) * delta;
    c.nsd(|x| {
        let (p, _, _) = lay.unpack(x);
        &floor - p
    });
    c
}

/// Designs gains for `kind` (passivity or extended-passivity) for `lcs`.
/// Infeasibility is a result (`Outcome::Infeasible`), not an error.
pub fn design(lcs: &DiscreteLcs, kind: ObserverKind, opts: &DesignOptions) -> Result<Design, DesignError> {
    if kind.is_passivity_type() {
        // Before anything is scaled by 1/Δt (crate::limits).
        crate::limits::check_dt(lcs, kind)?;
    }
    match opts.objective {
        Objective::Kalman => return design_kalman(lcs, kind, opts),
        Objective::Robust => return crate::robust::design_robust(lcs, kind, opts),
        Objective::Feasibility | Objective::SmallGains => {}
    }
    let extended = match kind {
        ObserverKind::Passivity => false,
        ObserverKind::ExtendedPassivity => true,
        other => return Err(DesignError::Invalid(format!("{} has no LMI design (only passivity, extended-passivity)", other.name()))),
    };
    if !(opts.mu.is_finite() && opts.mu > 0.0 && opts.mu < 1.0) {
        return Err(DesignError::Invalid(format!("mu = {} must lie in (0, 1)", opts.mu)));
    }
    if !(opts.margin.is_finite() && opts.margin >= 0.0) {
        return Err(DesignError::Invalid(format!("margin = {} must be >= 0", opts.margin)));
    }
    if extended && !analysis::output_is_position_only(&lcs.g) {
        return Err(DesignError::Invalid(
            "the extended observer needs a position-only output (velocity columns of G must be 0)".into(),
        ));
    }
    let nx = lcs.states();
    let n = nx / 2;
    let (p, m) = (lcs.g.nrows(), lcs.b.ncols());
    let sys = scaled_system(lcs, extended);
    let lay = Layout { nx, q: sys.gbar.nrows(), m };
    let delta = if m > 0 {
        let dd = &sys.d + sys.d.transpose();
        let bn = sys.b.norm_squared().max(f64::MIN_POSITIVE);
        P_FLOOR_REL * dd.symmetric_eigenvalues().min() / bn
    } else {
        P_FLOOR_REL
    };
    let mut out = Design::undetermined(kind, lcs.dt, opts.objective);

    // Phase 1: largest margin.
    let ts = lay.scalar();
    let mut c1 = base_constraints(&sys, &lay, opts.mu, delta, None);
    c1.le(&[(vec![(ts, -1.0)], PHASE1_CAP)]); // t ≥ −cap
    let mut q1 = vec![0.0; lay.n_vars()];
    q1[ts] = 1.0;
    let r1 = c1.solve(&q1)?;
    out.solver_status.push(format!("{:?}", r1.status));
    out.iterations += r1.iterations;
    if !matches!(r1.status, SolverStatus::Solved | SolverStatus::AlmostSolved) {
        out.note = Some(format!("the SDP solver stopped without a decision ({:?})", r1.status));
        return Ok(out);
    }
    let x1 = r1.x;
    let t_star = x1[ts];
    out.margin_t = t_star;
    // Infeasible only if the dual bound, too, is above zero.
    if r1.primal.min(r1.dual) > INFEASIBLE_TOL {
        out.outcome = Outcome::Infeasible;
        return Ok(out);
    }
    if t_star >= -FEASIBLE_TOL || r1.primal > -FEASIBLE_TOL {
        out.note = Some(format!("undecided: the LMI is at best marginally feasible (phase-1 margin t* = {:e})", t_star));
        return Ok(out);
    }

    // Phase 2: small gains at a fixed margin.
    let mut candidates = Vec::new();
    if opts.objective == Objective::SmallGains {
        let t2 = (0.5 * t_star).max(-opts.margin);
        let mut c2 = base_constraints(&sys, &lay, opts.mu, delta, Some(t2));
        let gi = lay.scalar();
        let bounds: Vec<(Vec<(usize, f64)>, f64)> = (lay.n_p()..gi)
            .flat_map(|v| [(vec![(v, 1.0), (gi, -1.0)], 0.0), (vec![(v, -1.0), (gi, -1.0)], 0.0)])
            .collect();
        c2.le(&bounds);
        let mut q2 = vec![0.0; lay.n_vars()];
        q2[gi] = 1.0;
        let r2 = c2.solve(&q2)?;
        out.solver_status.push(format!("{:?}", r2.status));
        out.iterations += r2.iterations;
        if matches!(r2.status, SolverStatus::Solved | SolverStatus::AlmostSolved) {
            candidates.push(r2.x);
        }
    }
    candidates.push(x1);

    let mut last_reason = String::new();
    for x in candidates {
        let (ps, s, l2) = lay.unpack(&x);
        let Some(chol) = nalgebra::Cholesky::new(ps.clone()) else {
            last_reason = "the solver's P is not positive definite".into();
            continue;
        };
        let l1bar = chol.solve(&s) * &sys.basis;
        let l2bar = l2 * &sys.basis;
        let mut scaled = Gains { p: ps, mu: opts.mu, ..Gains::default() };
        if extended {
            let split = |l: &DMatrix<f64>| [l.columns(0, p).into_owned(), l.columns(p, p).into_owned(), l.columns(2 * p, p).into_owned()];
            [scaled.l1, scaled.l3, scaled.l5] = split(&l1bar);
            [scaled.l2, scaled.l4, scaled.l6] = split(&l2bar);
        } else {
            scaled.l1 = l1bar;
            scaled.l2 = l2bar;
        }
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

/// Scaled → physical coordinates (module docs): P = σ T P_s T with
/// σ = 1/Δt, L1,3,5 = T⁻¹ L_s, L2,4,6 unchanged.
pub fn to_physical(scaled: &Gains, n: usize, dt: f64) -> Gains {
    let (t, tinv) = state_scaling(n, dt);
    let odd = |l: &DMatrix<f64>| if l.is_empty() { l.clone() } else { &tinv * l };
    Gains {
        l: scaled.l,
        l1: odd(&scaled.l1),
        l2: scaled.l2.clone(),
        l3: odd(&scaled.l3),
        l4: scaled.l4.clone(),
        l5: odd(&scaled.l5),
        l6: scaled.l6.clone(),
        p: &t * &scaled.p * &t / dt,
        mu: scaled.mu,
    }
}

// ------------------------------------------------------ fixed-gain certificate

impl Conic {
    /// Σ coef·x_var = rhs, each as one row of a zero cone.
    fn eq(&mut self, rows: &[(Vec<(usize, f64)>, f64)]) {
        self.linear_rows(rows);
        self.cones.push(SupportedConeT::ZeroConeT(rows.len()));
    }
}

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
    pub solver_status: Vec<String>,
    pub iterations: u32,
    pub note: Option<String>,
}

/// Looks for a certificate P of (6.40) (or its analogue for (6.44)) for
/// *given* gains: the LMI of the module docs with S = P L̄1 and L̄2 fixed,
/// an LMI in P alone, decided like phase 1 of [`design`] (same scaling,
/// normalisation P ⪰ δI and tolerances; the fixed gains enter as linear
/// equalities on the S and L̄2 variables of the shared constraints). A P
/// found is mapped back to physical coordinates and re-checked with
/// [`analysis::certify`]; only then is the outcome `Feasible`.
pub fn certify_fixed_gains(lcs: &DiscreteLcs, kind: ObserverKind, gains: &Gains, mu: f64) -> Result<FixedGainCertificate, DesignError> {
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
    let sys = scaled_system(lcs, extended);
    let lay = Layout { nx, q: sys.gbar.nrows(), m };
    let delta = if m > 0 {
        let dd = &sys.d + sys.d.transpose();
        P_FLOOR_REL * dd.symmetric_eigenvalues().min() / sys.b.norm_squared().max(f64::MIN_POSITIVE)
    } else {
        P_FLOOR_REL
    };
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
    let ts = lay.scalar();
    let mut c = base_constraints(&sys, &lay, mu, delta, None);
    c.le(&[(vec![(ts, -1.0)], PHASE1_CAP)]);
    // S_ij − Σ_k P_ik L'_kj = 0 and L̄2 = L̄2'.
    let p_index = |i: usize, j: usize| {
        let (a, b) = if i <= j { (i, j) } else { (j, i) };
        b * (b + 1) / 2 + a
    };
    let mut eqs = Vec::new();
    for j in 0..lay.q {
        for i in 0..nx {
            let mut terms = vec![(lay.n_p() + i + nx * j, 1.0)];
            for k in 0..nx {
                let v = l1s[(k, j)];
                if v != 0.0 {
                    terms.push((p_index(i, k), -v));
                }
            }
            eqs.push((terms, 0.0));
        }
        for i in 0..m {
            eqs.push((vec![(lay.n_p() + lay.n_s() + i + m * j, 1.0)], l2s[(i, j)]));
        }
    }
    c.eq(&eqs);
    let mut q = vec![0.0; lay.n_vars()];
    q[ts] = 1.0;
    let r = c.solve(&q)?;
    out.solver_status.push(format!("{:?}", r.status));
    out.iterations = r.iterations;
    if !matches!(r.status, SolverStatus::Solved | SolverStatus::AlmostSolved) {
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
    let (ps, _, _) = lay.unpack(&r.x);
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
fn design_kalman(lcs: &DiscreteLcs, kind: ObserverKind, opts: &DesignOptions) -> Result<Design, DesignError> {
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
    let fixed = certify_fixed_gains(lcs, kind, &kd.gains, opts.mu)?;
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

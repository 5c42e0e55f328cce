//! Noise-aware certified gains (`--objective robust`): the passivity LMI
//! (6.41) (or its extended counterpart for (6.44)) with a performance
//! channel, minimising the ℓ2 gain γ from the weighted measurement noise
//! and force disturbance to the velocity error. Derivation:
//! docs/robust-design.md.
//!
//! With noise, x̃⁺ = Āx̃ + B̄w̃ + B_v v and z̃ = C̄x̃ + D̄w̃ + D_v v
//! ([`analysis::noise_channels`]); z̃ᵀw̃ ≤ 0 still holds, since it only
//! uses the two complementarities (6.36). If, with a multiplier λ > 0,
//!
//! ```text
//! V(x̃⁺) − (1 − μ)V(x̃) + |e|² − γ²|v|² − 2λ z̃ᵀw̃ ≤ 0   for all (x̃, w̃, v),
//! ```
//!
//! e = ũ, then Σ|e_k|² ≤ γ²Σ|v_k|² + V(x̃_0). In the scaled coordinates of
//! [`crate::lmi`] (Δq = Δt u, w̄ = Δt w, orthonormal output basis) and
//! with S = P L̄1, R = λ L̄2 the Schur complement of this inequality is the
//! LMI (blocks x̃, w̃, v, Schur; generic innovation Ḡx̃ + Jw̃ + K_v v):
//!
//! ```text
//! [ −(1−μ)P + HᵀH   −(λC − RḠ)ᵀ          0                   (PA − SḠ)ᵀ    ]
//! [ −(λC − RḠ)      −(λ(D+Dᵀ) − RJ − JᵀRᵀ) −(λD_v − RK_v)    (PB − SJ)ᵀ    ]  ⪯ −ηΛ
//! [ 0               −(λD_v − RK_v)ᵀ       −g I               (PB_v − SK_v)ᵀ ]
//! [ PA − SḠ         PB − SJ               PB_v − SK_v        −P            ]
//! ```
//!
//! linear in (P, S, R, λ, g = γ_s²); minimise g. Its (x̃, w̃) principal
//! block is (6.40) for P/λ plus diag(HᵀH, 0), so (6.40) holds with P/λ
//! and [`analysis::certify`] must accept the gains. Back in physical
//! units: P_phys = σ T (P/λ) T (σ = 1/Δt), supply weight ρ = Δt/λ,
//! γ = γ_s/Δt in m/s per unit weighted disturbance; the bound is
//! re-checked by [`analysis::certify_l2`] on the physical matrices.
//!
//! The disturbance columns are multiplied by ν (v = ν v′) so that the
//! solver sees γ′ = νγ_s of order 1; if it is not, the problem is solved
//! again with ν rescaled (the LMI in v′ is congruent to the one in v, so
//! only conditioning changes).

use crate::error::DesignError;
use crate::limits::{check_channel, check_lmi_order};
use crate::lmi::assembly::{Conic, Lmi, ProgressFn, Stage};
use crate::lmi::scaled::{scaled_system, state_scaling, to_physical, unstack_gains, ScaledSystem};
use crate::lmi::{check_mu, design_passivity, lmi_kind, Design, DesignOptions, Diagnostics, Layout, Objective, Outcome};
use impactobs_core::analysis;
use impactobs_core::lcs::DiscreteLcs;
use impactobs_core::observer::ObserverKind;
use nalgebra::DMatrix;

/// Margins η of the robust LMI tried in turn, in units of
/// Λ = diag(I, D + Dᵀ, I, I) (scaled coordinates): the solution must lie
/// off the boundary so that the independent checks decide with room to
/// spare; a larger margin costs a slightly larger γ.
pub const ROBUST_MARGINS: [f64; 3] = [1e-7, 1e-5, 1e-3];

/// Accept the solver's γ′² if within this factor of 1, else rescale ν.
const GAMMA_RANGE: f64 = 1e2;

/// Factors on the first ν tried in turn when the solver fails outright.
const NU_TRIES: [f64; 3] = [1.0, 1e-3, 1e3];

/// Number of solves with rescaled ν before giving up on conditioning.
const MAX_SOLVES: usize = 3;

/// Decision vector: the passivity LMI's layout (P, S, R in the place of
/// L̄2, λ in the place of its scalar) followed by g.
struct RobustLayout(Layout);

impl RobustLayout {
    fn new(nx: usize, q: usize, m: usize) -> RobustLayout {
        RobustLayout(Layout::new(nx, q, m))
    }

    fn lambda(&self) -> usize {
        self.0.scalar
    }

    fn g(&self) -> usize {
        self.0.n_vars
    }

    fn n_vars(&self) -> usize {
        self.0.n_vars + 1
    }

    fn unpack(&self, x: &[f64]) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>, f64, f64) {
        (self.0.p.value(x), self.0.s.value(x), self.0.l.value(x), x[self.lambda()], x[self.g()])
    }
}

/// The scaled problem data: ScaledSystem plus the disturbance columns.
struct RobustData {
    sys: ScaledSystem,
    /// Gain-free part of B_v (scaled state), D_v, and K_v in the
    /// orthonormal output basis; all times ν.
    bv: DMatrix<f64>,
    dv: DMatrix<f64>,
    kv: DMatrix<f64>,
    /// HᵀH with e = Δq-block of the scaled state (= Δt ũ).
    hth: DMatrix<f64>,
}

fn robust_data(lcs: &DiscreteLcs, extended: bool, sigmas: [f64; 3]) -> Result<RobustData, DesignError> {
    let [sy, sf, sw] = sigmas;
    let nx = lcs.states();
    let n = nx / 2;
    let (p, m, s) = (lcs.g.nrows(), lcs.b.ncols(), lcs.e.ncols());
    let sys = scaled_system(lcs, extended)?;
    let (t, _) = state_scaling(n, lcs.dt);
    let r = if extended { 3 } else { 1 };
    let nv = r * p + s + n;
    let mut bv = DMatrix::zeros(nx, nv);
    bv.columns_mut(r * p, s).copy_from(&(&t * &lcs.e * -sf));
    bv.columns_mut(r * p + s, n).copy_from(&(&t * &lcs.e_dof * sw));
    let mut dv = DMatrix::zeros(m, nv);
    dv.columns_mut(r * p, s).copy_from(&(&lcs.f * -sf));
    dv.columns_mut(r * p + s, n).copy_from(&(&lcs.f_dof * sw));
    // Innovation ȳ − ŷ⁽⁻⁾ = Ḡx̃ + Jw̃ + K_v v (original output order).
    let mut kv = DMatrix::zeros(r * p, nv);
    for i in 0..r {
        kv.view_mut((i * p, i * p), (p, p)).fill_with_identity();
        kv.view_mut((i * p, i * p), (p, p)).scale_mut(sy);
    }
    if extended {
        kv.view_mut((p, r * p), (p, s)).copy_from(&(&lcs.g * &lcs.e * -sf));
        kv.view_mut((p, r * p + s), (p, n)).copy_from(&(&lcs.g * &lcs.e_dof * sw));
    }
    let kv = &sys.basis * kv;
    let mut hth = DMatrix::zeros(nx, nx);
    for i in n..nx {
        hth[(i, i)] = 1.0;
    }
    Ok(RobustData { sys, bv, dv, kv, hth })
}

/// Ψ + ηΛ of the module docs, with the disturbance columns times ν,
/// blocks (x̃, w̃, v, Schur).
fn robust_lmi(d: &RobustData, lay: &RobustLayout, nu: f64, mu: f64, eta: f64) -> Lmi {
    let sys = &d.sys;
    let (nx, m, nv) = (sys.a.nrows(), sys.b.ncols(), d.bv.ncols());
    let (bv, dv, kv) = (&d.bv * nu, &d.dv * nu, &d.kv * nu);
    let dd = &sys.d + sys.d.transpose();
    let mut f = Lmi::new(&[nx, m, nv, nx]);
    // (x̃, x̃): HᵀH − (1−μ)P + ηI
    f.add_const(0, 0, &(&d.hth + DMatrix::identity(nx, nx) * eta));
    f.add_var(0, 0, -(1.0 - mu), None, &lay.0.p, None);
    // (w̃, x̃): −(λC − RḠ)
    f.add_scalar(1, 0, lay.lambda(), &(-&sys.c));
    f.add_var(1, 0, 1.0, None, &lay.0.l, Some(&sys.gbar));
    // (w̃, w̃): −(λ(D + Dᵀ) − He(RJ)) + η(D + Dᵀ)
    f.add_scalar(1, 1, lay.lambda(), &(-&dd));
    f.add_var(1, 1, 2.0, None, &lay.0.l, Some(&sys.j));
    f.add_const(1, 1, &(&dd * eta));
    // (w̃, v): −(λD_v − RK_v)
    f.add_scalar(1, 2, lay.lambda(), &(-&dv));
    f.add_var(1, 2, 1.0, None, &lay.0.l, Some(&kv));
    // (v, v): −g I + ηI
    f.add_scalar_identity(2, lay.g(), -1.0, nv);
    f.add_const(2, 2, &(DMatrix::identity(nv, nv) * eta));
    // Schur row: PA − SḠ, PB − SJ, PB_v − SK_v, −P + ηI
    f.add_var(3, 0, 1.0, None, &lay.0.p, Some(&sys.a));
    f.add_var(3, 0, -1.0, None, &lay.0.s, Some(&sys.gbar));
    f.add_var(3, 1, 1.0, None, &lay.0.p, Some(&sys.b));
    f.add_var(3, 1, -1.0, None, &lay.0.s, Some(&sys.j));
    f.add_var(3, 2, 1.0, None, &lay.0.p, Some(&bv));
    f.add_var(3, 2, -1.0, None, &lay.0.s, Some(&kv));
    f.add_var(3, 3, -1.0, None, &lay.0.p, None);
    f.add_const(3, 3, &(DMatrix::identity(nx, nx) * eta));
    f
}

/// Minimises g for margin `eta`, rescaling ν (from `nu0`) until the
/// solver's g is of order 1. None if the solver gives no solution.
fn solve(
    d: &RobustData,
    lay: &RobustLayout,
    mu: f64,
    eta: f64,
    nu0: f64,
    out: &mut Design,
    progress: Option<&ProgressFn>,
) -> Result<Option<(Vec<f64>, f64)>, DesignError> {
    let mut nu = nu0;
    let mut solution = None;
    for _ in 0..MAX_SOLVES {
        let mut c = Conic::new(lay.n_vars());
        c.nsd(robust_lmi(d, lay, nu, mu, eta));
        let mut q = vec![0.0; lay.n_vars()];
        q[lay.g()] = 1.0;
        let report = progress.map(|f| (f, Stage { name: "robust (l2 gain)", block: 0, blocks: 1 }));
        let r = c.solve(&q, report)?;
        out.solver_status.push(format!("{:?}", r.status));
        out.iterations += r.iterations;
        if !r.solved() {
            break;
        }
        let g = r.x[lay.g()];
        let well_scaled = g > 1.0 / GAMMA_RANGE && g < GAMMA_RANGE;
        solution = Some((r.x, nu));
        if well_scaled {
            break;
        }
        nu /= g.max(f64::MIN_POSITIVE).sqrt();
    }
    Ok(solution)
}

/// Designs `kind` gains that minimise the certified ℓ2 gain γ from the
/// disturbance weighted by `opts.noise` to the velocity error.
/// Infeasibility is a result, not an error.
pub fn design_robust(lcs: &DiscreteLcs, kind: ObserverKind, opts: &DesignOptions) -> Result<Design, DesignError> {
    design_robust_with_progress(lcs, kind, opts, None)
}

/// [`design_robust`] reporting [`Progress`](crate::Progress).
pub fn design_robust_with_progress(
    lcs: &DiscreteLcs,
    kind: ObserverKind,
    opts: &DesignOptions,
    progress: Option<&ProgressFn>,
) -> Result<Design, DesignError> {
    let extended = lmi_kind(lcs, kind)?;
    check_mu(opts.mu)?;
    let nl = opts.noise;
    let sigmas = [nl.sigma_y, nl.sigma_f, nl.model_error];
    // The same range check as the kalman objective (σ ≥ 1e155 overflowed σ²).
    nl.check_range().map_err(DesignError::Invalid)?;
    if sigmas.iter().all(|&x| x == 0.0) {
        return Err(DesignError::Invalid(format!(
            "the robust objective needs noise levels >= 0, not all zero (sigma_y = {}, sigma_f = {}, model_error = {})",
            nl.sigma_y, nl.sigma_f, nl.model_error
        )));
    }
    let nx = lcs.states();
    let n = nx / 2;
    let (p, m) = (lcs.g.nrows(), lcs.b.ncols());
    if lcs.e_dof.shape() != (nx, n) || lcs.f_dof.shape() != (m, n) {
        return Err(DesignError::Invalid(format!(
            "the model-error channels e_dof ({:?}) and f_dof ({:?}) of the LCS must be {}×{} and {}×{}",
            lcs.e_dof.shape(),
            lcs.f_dof.shape(),
            nx,
            n,
            m,
            n
        )));
    }
    let r = if extended { 3 } else { 1 };
    check_lmi_order(2 * nx + m + r * p + lcs.e.ncols() + n, 1)?;
    let data = robust_data(lcs, extended, sigmas)?;
    check_channel(&data.sys.b, &data.sys.d)?;
    let lay = RobustLayout::new(nx, data.sys.gbar.nrows(), m);
    let mut out = Design::undetermined(kind, lcs.dt, Objective::Robust);
    let scale = data.bv.amax().max(data.dv.amax()).max(data.kv.amax());
    let mut last_reason = String::new();
    let mut solved_any = false;
    for eta in ROBUST_MARGINS {
        // A solver failure at one margin (conditioning) may not recur at
        // the next, so try them all before deciding.
        let mut found = None;
        for f in NU_TRIES {
            found = solve(&data, &lay, opts.mu, eta, f / scale, &mut out, progress)?;
            if found.is_some() {
                break;
            }
        }
        let Some((x, nu)) = found else {
            continue;
        };
        solved_any = true;
        let (ps, s, r, lambda, g) = lay.unpack(&x);
        let chol = nalgebra::Cholesky::new(ps.clone());
        let Some(chol) = chol.filter(|_| lambda > 0.0) else {
            last_reason = format!("the solver's P is not positive definite or lambda = {:e} <= 0", lambda);
            continue;
        };
        let basis = &data.sys.basis;
        let l1bar = chol.solve(&s) * basis;
        let l2bar = (r / lambda) * basis;
        let scaled = unstack_gains(l1bar, l2bar, p, extended, ps / lambda, opts.mu);
        let gains = to_physical(&scaled, n, lcs.dt);
        let gamma = g.max(0.0).sqrt() / nu / lcs.dt;
        let rho = lcs.dt / lambda;
        let cert = analysis::certify(lcs, kind, &gains);
        let l2 = analysis::certify_l2(lcs, kind, &gains, sigmas, gamma, rho);
        let reason = cert.reason.clone().or_else(|| l2.reason.clone());
        out.certificate = Some(cert);
        out.l2_certificate = Some(l2);
        if reason.is_none() {
            out.outcome = Outcome::Feasible;
            out.gains = Some(gains);
            out.scaled_gains = Some(scaled);
            out.gamma = Some(gamma);
            out.note = None;
            return Ok(out);
        }
        last_reason = reason.unwrap_or_default();
    }
    if !solved_any {
        // Tell infeasible from undecided with the passivity LMI's phase 1.
        let feas = DesignOptions { objective: Objective::Feasibility, ..*opts };
        let base = design_passivity(lcs, kind, &feas, progress, true, &mut Diagnostics::default())?;
        out.margin_t = base.margin_t;
        out.outcome = if base.outcome == Outcome::Infeasible { Outcome::Infeasible } else { Outcome::Undetermined };
        out.note = Some(format!(
            "the robust LMI was not solved ({}); the passivity LMI alone is {:?}",
            out.solver_status.join(", "),
            base.outcome
        ));
        return Ok(out);
    }
    out.note = Some(format!("the solver's gains failed the independent check: {}", last_reason));
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use impactobs_core::Model;
    use rand::{Rng, SeedableRng};

    /// Ψ + ηΛ of the module docs at the decision vector `x`, with the
    /// disturbance columns times ν.
    fn robust_lmi_dense(d: &RobustData, lay: &RobustLayout, nu: f64, mu: f64, eta: f64, x: &[f64]) -> DMatrix<f64> {
        let sys = &d.sys;
        let (p, s, r, lambda, g) = lay.unpack(x);
        let (nx, m) = (lay.0.p.rows, lay.0.l.rows);
        let nv = d.bv.ncols();
        let (bv, dv, kv) = (&d.bv * nu, &d.dv * nu, &d.kv * nu);
        let ax = &p * &sys.a - &s * &sys.gbar;
        let bx = &p * &sys.b - &s * &sys.j;
        let vx = &p * &bv - &s * &kv;
        let cw = &sys.c * lambda - &r * &sys.gbar;
        let dw = &sys.d * lambda - &r * &sys.j;
        let dvw = &dv * lambda - &r * &kv;
        let (ox, ow, ov, os) = (0, nx, nx + m, nx + m + nv);
        let k = os + nx;
        let mut f = DMatrix::zeros(k, k);
        let mut put = |i: usize, j: usize, b: &DMatrix<f64>| {
            f.view_mut((i, j), (b.nrows(), b.ncols())).copy_from(b);
            if i != j {
                f.view_mut((j, i), (b.ncols(), b.nrows())).copy_from(&b.transpose());
            }
        };
        put(ox, ox, &(&d.hth - &p * (1.0 - mu)));
        put(ow, ox, &(-cw));
        put(ow, ow, &(-(&dw + dw.transpose())));
        put(ow, ov, &(-dvw));
        put(ov, ov, &(DMatrix::identity(nv, nv) * -g));
        put(os, ox, &ax);
        put(os, ow, &bx);
        put(os, ov, &vx);
        put(os, os, &(-p));
        // Margin ηΛ, Λ = diag(I, D + Dᵀ, I, I).
        let dd = &sys.d + sys.d.transpose();
        for i in 0..k {
            f[(i, i)] += eta;
        }
        let lw = f.view((ow, ow), (m, m)) + (&dd - DMatrix::identity(m, m)) * eta;
        f.view_mut((ow, ow), (m, m)).copy_from(&lw);
        f
    }

    /// The sparse robust LMI equals the dense formula at random points,
    /// for both observers and all three noise channels.
    #[test]
    fn sparse_robust_lmi_matches_dense() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let lcs = DiscreteLcs::new(&Model::two_mass(None), 1e-3);
        for extended in [false, true] {
            let data = robust_data(&lcs, extended, [1e-4, 0.3, 2.0]).unwrap();
            let lay = RobustLayout::new(lcs.states(), data.sys.gbar.nrows(), lcs.b.ncols());
            let (nu, mu, eta) = (0.7, 1e-3, 1e-4);
            let lmi = robust_lmi(&data, &lay, nu, mu, eta);
            for _ in 0..5 {
                let x: Vec<f64> = (0..lay.n_vars()).map(|_| rng.gen_range(-1.0..1.0)).collect();
                let f = robust_lmi_dense(&data, &lay, nu, mu, eta, &x);
                let mut want = Vec::new();
                for j in 0..f.ncols() {
                    for i in 0..=j {
                        want.push(if i == j { f[(i, j)] } else { f[(i, j)] * std::f64::consts::SQRT_2 });
                    }
                }
                let got = lmi.svec_at(&x);
                assert_eq!(want.len(), got.len());
                for (a, b) in want.iter().zip(&got) {
                    assert!((a - b).abs() <= 1e-12 * (1.0 + a.abs()), "extended {extended}: {a} vs {b}");
                }
            }
        }
    }
}

//! Error dynamics (6.35)/(6.44) and the solver-independent checks of the
//! passivity (6.40) and L2 certificates.

use super::rank::{p_matrix_test, PMatrixTest, MINOR_RTOL};
use super::window::back_propagation;
use crate::model::output_is_position_only;
use crate::gains::{Gains, ObserverKind};
use crate::lcs::DiscreteLcs;
use nalgebra::DMatrix;
use crate::linalg::{bounded_symmetric_eigen, bounded_symmetric_eigenvalues};

/// Closed-loop matrices of the estimation error dynamics:
/// x̃⁺ = a_cl x̃ + b_cl w̃, z̃ = c_cl x̃ + d_cl w̃ — (6.35) for the basic
/// observer, (6.44) with B̄ = B − L3 G B, D̄ = D − L4 G B for the extended.
#[derive(Clone, Debug)]
pub struct ErrorDynamics {
    /// Closed-loop state matrix of the error.
    pub a_cl: DMatrix<f64>,
    /// Input matrix of the error impulse w̃.
    pub b_cl: DMatrix<f64>,
    /// Output matrix of z̃.
    pub c_cl: DMatrix<f64>,
    /// Feedthrough of w̃ into z̃.
    pub d_cl: DMatrix<f64>,
}

fn check_dims(name: &str, m: &DMatrix<f64>, rows: usize, cols: usize) -> Result<(), String> {
    if m.nrows() != rows || m.ncols() != cols {
        return Err(format!("{} must be {}×{}, got {}×{}", name, rows, cols, m.nrows(), m.ncols()));
    }
    if m.iter().any(|x| !x.is_finite()) {
        return Err(format!("{} contains a non-finite number", name));
    }
    Ok(())
}

/// Error dynamics (6.35) / (6.44) for `kind` (passivity or
/// extended-passivity) with `gains`; checks the gain sizes.
pub fn error_dynamics(lcs: &DiscreteLcs, kind: ObserverKind, gains: &Gains) -> Result<ErrorDynamics, String> {
    let nx = lcs.states();
    let (p, m) = (lcs.g.nrows(), lcs.b.ncols());
    check_dims("L1", &gains.l1, nx, p)?;
    check_dims("L2", &gains.l2, m, p)?;
    match kind {
        ObserverKind::Passivity => Ok(ErrorDynamics {
            a_cl: &lcs.a - &gains.l1 * &lcs.g,
            b_cl: lcs.b.clone(),
            c_cl: &lcs.c - &gains.l2 * &lcs.g,
            d_cl: lcs.d.clone(),
        }),
        ObserverKind::ExtendedPassivity => {
            if !output_is_position_only(&lcs.g) {
                return Err("the extended observer needs a position-only output (velocity columns of G must be 0)".into());
            }
            check_dims("L3", &gains.l3, nx, p)?;
            check_dims("L4", &gains.l4, m, p)?;
            check_dims("L5", &gains.l5, nx, p)?;
            check_dims("L6", &gains.l6, m, p)?;
            let ga = &lcs.g * &lcs.a;
            let gat = &lcs.g * back_propagation(nx / 2, lcs.dt);
            let gb = &lcs.g * &lcs.b;
            Ok(ErrorDynamics {
                a_cl: &lcs.a - &gains.l1 * &lcs.g - &gains.l3 * &ga - &gains.l5 * &gat,
                b_cl: &lcs.b - &gains.l3 * &gb,
                c_cl: &lcs.c - &gains.l2 * &lcs.g - &gains.l4 * &ga - &gains.l6 * &gat,
                d_cl: &lcs.d - &gains.l4 * &gb,
            })
        }
        other => Err(format!("{} has no passivity certificate", other.name())),
    }
}

/// The matrix of (6.40) (or its extended analogue from (6.44)):
/// [[Aᶜᵀ P Aᶜ − P + μP, Aᶜᵀ P Bᶜ − Cᶜᵀ], [Bᶜᵀ P Aᶜ − Cᶜ, Bᶜᵀ P Bᶜ − (Dᶜ + Dᶜᵀ)]].
pub fn passivity_matrix(err: &ErrorDynamics, p: &DMatrix<f64>, mu: f64) -> DMatrix<f64> {
    let nx = err.a_cl.nrows();
    let m = err.b_cl.ncols();
    let pa = p * &err.a_cl;
    let pb = p * &err.b_cl;
    let mut h = DMatrix::zeros(nx + m, nx + m);
    h.view_mut((0, 0), (nx, nx)).copy_from(&(err.a_cl.transpose() * &pa - p * (1.0 - mu)));
    let h12 = err.a_cl.transpose() * &pb - err.c_cl.transpose();
    h.view_mut((0, nx), (nx, m)).copy_from(&h12);
    h.view_mut((nx, 0), (m, nx)).copy_from(&h12.transpose());
    h.view_mut((nx, nx), (m, m)).copy_from(&(err.b_cl.transpose() * &pb - (&err.d_cl + err.d_cl.transpose())));
    // symmetrise rounding
    (&h + h.transpose()) * 0.5
}

/// Largest eigenvalue of the symmetric `h` after the diagonal congruence
/// that gives it unit diagonal magnitude (a zero diagonal entry keeps
/// scale 1). Congruence keeps the signs of eigenvalues, and this one is
/// unaffected by the §6.5 coordinate scaling, which is itself diagonal.
/// NaN when the eigenvalues cannot be computed (see
/// [`try_scaled_max_eigenvalue`] for the reason).
pub fn scaled_max_eigenvalue(h: &DMatrix<f64>) -> f64 {
    try_scaled_max_eigenvalue(h).unwrap_or(f64::NAN)
}

/// [`scaled_max_eigenvalue`], or why it cannot be computed (non-finite
/// entries, no convergence of the bounded eigen-solver).
pub fn try_scaled_max_eigenvalue(h: &DMatrix<f64>) -> Result<f64, String> {
    let k = h.nrows();
    if k == 0 {
        return Ok(f64::NEG_INFINITY);
    }
    let d: Vec<f64> = (0..k).map(|i| {
        let a = h[(i, i)].abs();
        if a > 0.0 { 1.0 / a.sqrt() } else { 1.0 }
    }).collect();
    let hs = DMatrix::from_fn(k, k, |i, j| h[(i, j)] * d[i] * d[j]);
    Ok(bounded_symmetric_eigenvalues(&hs)?.max())
}

/// Rounding allowance of [`certify`]: (6.40) holds if the scaled largest
/// eigenvalue is ≤ this (the design keeps a margin far above it).
pub const CERT_TOL: f64 = 1e-12;

/// Result of [`certify`].
#[derive(Clone, Debug, PartialEq)]
pub struct Certificate {
    /// P ≻ 0, 0 < μ < 1, (6.40)/(6.44) matrix ⪯ 0 (scaled max eigenvalue ≤
    /// [`CERT_TOL`]) and, without friction channels, D̄ a P-matrix so the
    /// observer's LCP (6.45) has a unique solution; with friction channels
    /// instead the normal block of D̄ + D̄ᵀ positive definite, which with
    /// (6.40) makes the observer's step solvable with a unique x̂_{k+1}
    /// (docs/discrete-friction.md §3).
    pub holds: bool,
    /// Largest eigenvalue of the (6.40) matrix, scaled to unit diagonal.
    pub max_eig: f64,
    /// Largest eigenvalue of the (6.40) matrix, unscaled.
    pub max_eig_abs: f64,
    /// Smallest eigenvalue of P.
    pub p_min_eig: f64,
    /// Smallest over largest eigenvalue of P.
    pub p_min_eig_rel: f64,
    /// D (basic) or D̄ = D − L4 G B (extended) is a P-matrix.
    pub lcp_p_matrix: bool,
    /// D̄ + D̄ᵀ ≻ 0: the observer's channel problem is strongly monotone,
    /// so also ŵ is unique (reported; not required).
    pub lcp_monotone: bool,
    /// The constraint block of D̄ + D̄ᵀ is positive definite: the channel
    /// problem is coercive in its unbounded directions, so it has a
    /// solution. Required with friction channels.
    pub lcp_normal_coercive: bool,
    /// Why it does not hold (None if it holds).
    pub reason: Option<String>,
}

impl Certificate {
    fn failed(reason: String) -> Certificate {
        Certificate {
            holds: false,
            max_eig: f64::NAN,
            max_eig_abs: f64::NAN,
            p_min_eig: f64::NAN,
            p_min_eig_rel: f64::NAN,
            lcp_p_matrix: false,
            lcp_monotone: false,
            lcp_normal_coercive: false,
            reason: Some(reason),
        }
    }
}

/// Checks, independently of any solver, that `gains` (L1, L2 [, L3..L6],
/// P = `gains.p`, μ = `gains.mu`) make the error dynamics strictly passive:
/// (6.40) for `Passivity`, its analogue for (6.44) for `ExtendedPassivity`.
/// Never panics; bad sizes or values give `holds = false` with a reason.
pub fn certify(lcs: &DiscreteLcs, kind: ObserverKind, gains: &Gains) -> Certificate {
    let nx = lcs.states();
    if let Err(e) = check_dims("P", &gains.p, nx, nx) {
        return Certificate::failed(e);
    }
    if !(gains.mu.is_finite() && gains.mu > 0.0 && gains.mu < 1.0) {
        return Certificate::failed(format!("mu = {} must lie in (0, 1)", gains.mu));
    }
    let p = &gains.p;
    let pscale = p.amax();
    if (p - p.transpose()).amax() > 1e-12 * pscale {
        return Certificate::failed("P is not symmetric".into());
    }
    let p = (p + p.transpose()) * 0.5;
    let err = match error_dynamics(lcs, kind, gains) {
        Ok(e) => e,
        Err(e) => return Certificate::failed(e),
    };
    let peig = match bounded_symmetric_eigenvalues(&p) {
        Ok(e) => e,
        Err(e) => return Certificate::failed(format!("the eigenvalues of P: {}", e)),
    };
    let (pmin, pmax) = (peig.min(), peig.max());
    let h = passivity_matrix(&err, &p, gains.mu);
    let (max_eig, max_eig_abs) = match (try_scaled_max_eigenvalue(&h), bounded_symmetric_eigenvalues(&h)) {
        (Ok(a), Ok(b)) => (a, b.max()),
        (Err(e), _) | (_, Err(e)) => return Certificate::failed(format!("the passivity matrix (6.40) cannot be checked: {}", e)),
    };
    let lcp_p_matrix = p_matrix_test(&err.d_cl).result == PMatrixTest::Yes;
    let lcp_monotone = symmetric_part_positive_definite(&err.d_cl);
    let mn = lcs.normal;
    let lcp_normal_coercive = symmetric_part_positive_definite(&err.d_cl.view((0, 0), (mn, mn)).into_owned());
    let friction = lcs.friction() > 0;
    let reason = if !(pmin > 0.0 && nalgebra::Cholesky::new(p.clone()).is_some()) {
        Some(format!("P is not positive definite (smallest eigenvalue {:e})", pmin))
    } else if !(max_eig <= CERT_TOL) {
        Some(format!("the passivity matrix (6.40) is not negative semidefinite (scaled largest eigenvalue {:e})", max_eig))
    } else if !friction && !lcp_p_matrix {
        Some("the observer's LCP matrix (D, or D − L4 G B) is not a P-matrix".into())
    } else if friction && !lcp_normal_coercive {
        Some("the constraint block of the observer's channel matrix (D, or D − L4 G B) has no positive definite symmetric part".into())
    } else {
        None
    };
    Certificate {
        holds: reason.is_none(),
        max_eig,
        max_eig_abs,
        p_min_eig: pmin,
        p_min_eig_rel: pmin / pmax,
        lcp_p_matrix,
        lcp_monotone,
        lcp_normal_coercive,
        reason,
    }
}

/// Disturbance columns of the error dynamics (6.35) / (6.44) when the
/// measurements are noisy and the model misses a force (see
/// docs/robust-design.md): x̃⁺ = a_cl x̃ + b_cl w̃ + bv v,
/// z̃ = c_cl x̃ + d_cl w̃ + dv v, with the unit-weighted disturbance
/// v = (n_y/σ_y, n_f/σ_f, d/σ_w) for the basic observer and
/// v = (n_{y,k}/σ_y, n_{y,k+1}/σ_y, n_{y,k−1}/σ_y, n_f/σ_f, d/σ_w) for the
/// extended one (it reads three outputs per update). n_y: output noise,
/// n_f: force-sensor noise, d: unmodelled generalized force per DOF.
/// `sigmas` = (σ_y, σ_f, σ_w).
pub fn noise_channels(
    lcs: &DiscreteLcs,
    kind: ObserverKind,
    gains: &Gains,
    sigmas: [f64; 3],
) -> Result<(DMatrix<f64>, DMatrix<f64>), String> {
    let [sy, sf, sw] = sigmas;
    if sigmas.iter().any(|x| !(x.is_finite() && *x >= 0.0)) {
        return Err(format!("noise levels {:?} must be finite and >= 0", sigmas));
    }
    error_dynamics(lcs, kind, gains)?;
    let nx = lcs.states();
    let (p, m, s, n) = (lcs.g.nrows(), lcs.b.ncols(), lcs.e.ncols(), nx / 2);
    check_dims("e_dof", &lcs.e_dof, nx, n)?;
    check_dims("f_dof", &lcs.f_dof, m, n)?;
    // Output-noise columns: −σ_y times each correction gain. The extended
    // observer's ŷ⁽⁻⁾_{k+1} also carries the force noise and misses d.
    let (y_gains_x, y_gains_z, e_eff, ed_eff, f_eff, fd_eff) = if kind == ObserverKind::ExtendedPassivity {
        let ge = &lcs.g * &lcs.e;
        let ged = &lcs.g * &lcs.e_dof;
        (
            vec![&gains.l1, &gains.l3, &gains.l5],
            vec![&gains.l2, &gains.l4, &gains.l6],
            &lcs.e - &gains.l3 * &ge,
            &lcs.e_dof - &gains.l3 * &ged,
            &lcs.f - &gains.l4 * &ge,
            &lcs.f_dof - &gains.l4 * &ged,
        )
    } else {
        (vec![&gains.l1], vec![&gains.l2], lcs.e.clone(), lcs.e_dof.clone(), lcs.f.clone(), lcs.f_dof.clone())
    };
    let r = y_gains_x.len();
    let nv = r * p + s + n;
    let mut bv = DMatrix::zeros(nx, nv);
    let mut dv = DMatrix::zeros(m, nv);
    for i in 0..r {
        bv.columns_mut(i * p, p).copy_from(&(y_gains_x[i] * -sy));
        dv.columns_mut(i * p, p).copy_from(&(y_gains_z[i] * -sy));
    }
    bv.columns_mut(r * p, s).copy_from(&(e_eff * -sf));
    dv.columns_mut(r * p, s).copy_from(&(f_eff * -sf));
    bv.columns_mut(r * p + s, n).copy_from(&(ed_eff * sw));
    dv.columns_mut(r * p + s, n).copy_from(&(fd_eff * sw));
    Ok((bv, dv))
}

/// The dissipation matrix of the ℓ2 bound (docs/robust-design.md): with
/// ξ = (x̃, w̃, v), e = ũ (velocity error),
/// ξᵀΨξ = V(x̃⁺) − (1 − μ)V(x̃) + ρ(|e|² − γ²|v|²) − 2 z̃ᵀw̃,
/// V = x̃ᵀPx̃, P = `gains.p`, μ = `gains.mu`.
pub fn l2_dissipation_matrix(
    lcs: &DiscreteLcs,
    kind: ObserverKind,
    gains: &Gains,
    sigmas: [f64; 3],
    gamma: f64,
    rho: f64,
) -> Result<DMatrix<f64>, String> {
    let err = error_dynamics(lcs, kind, gains)?;
    let (bv, dv) = noise_channels(lcs, kind, gains, sigmas)?;
    let nx = lcs.states();
    let n = nx / 2;
    let m = err.b_cl.ncols();
    let nv = bv.ncols();
    let k = nx + m + nv;
    let mut big_m = DMatrix::zeros(nx, k);
    big_m.columns_mut(0, nx).copy_from(&err.a_cl);
    big_m.columns_mut(nx, m).copy_from(&err.b_cl);
    big_m.columns_mut(nx + m, nv).copy_from(&bv);
    let mut big_n = DMatrix::zeros(m, k);
    big_n.columns_mut(0, nx).copy_from(&err.c_cl);
    big_n.columns_mut(nx, m).copy_from(&err.d_cl);
    big_n.columns_mut(nx + m, nv).copy_from(&dv);
    let p = &gains.p;
    let mut psi = big_m.transpose() * p * &big_m;
    let top_left = psi.view((0, 0), (nx, nx)) - p * (1.0 - gains.mu);
    psi.view_mut((0, 0), (nx, nx)).copy_from(&top_left);
    for i in 0..n {
        psi[(n + i, n + i)] += rho;
    }
    for i in 0..nv {
        psi[(nx + m + i, nx + m + i)] -= rho * gamma * gamma;
    }
    // −2 z̃ᵀw̃ = −ξᵀ(E_wᵀN + NᵀE_w)ξ, E_w selecting w̃.
    let mut ew_n = DMatrix::zeros(k, k);
    ew_n.rows_mut(nx, m).copy_from(&big_n);
    psi -= &ew_n + ew_n.transpose();
    Ok((&psi + psi.transpose()) * 0.5)
}

/// Result of [`certify_l2`].
#[derive(Clone, Debug, PartialEq)]
pub struct L2Certificate {
    /// P ≻ 0, ρ > 0 and the dissipation matrix ⪯ 0 (scaled largest
    /// eigenvalue ≤ [`CERT_TOL`]): then Σ|e_k|² ≤ γ²Σ|v_k|² + V(x̃_0)/ρ.
    pub holds: bool,
    /// The bound γ checked (m/s per unit weighted disturbance).
    pub gamma: f64,
    /// Weight ρ of the supply rate (part of the certificate like P).
    pub rho: f64,
    /// Largest eigenvalue of the dissipation matrix, scaled to unit diagonal.
    pub max_eig: f64,
    /// Why the certificate does not hold (None when it does).
    pub reason: Option<String>,
}

/// Checks, independently of any solver, the ℓ2 bound γ from the weighted
/// noise v to the velocity error for `gains` with storage P = `gains.p`
/// and supply weight `rho`: [`l2_dissipation_matrix`] ⪯ 0. With
/// z̃ᵀw̃ ≤ 0 (6.35) this gives Σ_k |ũ_k|² ≤ γ² Σ_k |v_k|² + V(x̃_0)/ρ.
pub fn certify_l2(lcs: &DiscreteLcs, kind: ObserverKind, gains: &Gains, sigmas: [f64; 3], gamma: f64, rho: f64) -> L2Certificate {
    let fail = |reason: String| L2Certificate { holds: false, gamma, rho, max_eig: f64::NAN, reason: Some(reason) };
    if !(gamma.is_finite() && gamma > 0.0 && rho.is_finite() && rho > 0.0) {
        return fail(format!("gamma = {} and rho = {} must be positive and finite", gamma, rho));
    }
    if let Err(e) = check_dims("P", &gains.p, lcs.states(), lcs.states()) {
        return fail(e);
    }
    let p = (&gains.p + gains.p.transpose()) * 0.5;
    if nalgebra::Cholesky::new(p.clone()).is_none() {
        return fail("P is not positive definite".into());
    }
    let psi = match l2_dissipation_matrix(lcs, kind, gains, sigmas, gamma, rho) {
        Ok(m) => m,
        Err(e) => return fail(e),
    };
    let max_eig = match try_scaled_max_eigenvalue(&psi) {
        Ok(x) => x,
        Err(e) => return fail(format!("the l2 dissipation matrix cannot be checked: {}", e)),
    };
    let reason = if max_eig <= CERT_TOL {
        None
    } else {
        Some(format!("the l2 dissipation matrix is not negative semidefinite (scaled largest eigenvalue {:e})", max_eig))
    };
    L2Certificate { holds: reason.is_none(), gamma, rho, max_eig, reason }
}

/// Whether the observer step of given (possibly uncertified) gains has a
/// solution with a unique next estimate, without a certificate P.
/// Frictionless (`normal` = all channels): D̄ a P-matrix (Remark 6.7).
/// With friction channels (docs/discrete-friction.md §3): D̄ + D̄ᵀ ⪰ 0
/// (monotone), its constraint block ≻ 0 (a solution exists), and every
/// direction d with dᵀ(D̄ + D̄ᵀ)d = 0 has B̄d = 0, so two solutions give the
/// same x̂_{k+1}. Decided relative to the matrices' scale.
pub fn step_uniquely_solvable(err: &ErrorDynamics, normal: usize) -> Result<(), String> {
    let d = &err.d_cl;
    let nc = d.nrows();
    if normal >= nc {
        return match p_matrix_test(d).result {
            PMatrixTest::Yes => Ok(()),
            _ => Err("the LCP matrix (D, or D − L4 G B) is not a P-matrix with these gains: the step would not be uniquely solvable".into()),
        };
    }
    let sym = d + d.transpose();
    let eig = bounded_symmetric_eigen(&sym).map_err(|e| format!("the step's channel matrix D̄ + D̄ᵀ cannot be analysed: {}", e))?;
    let norm = eig.eigenvalues.iter().fold(0.0f64, |a, x| a.max(x.abs())).max(f64::MIN_POSITIVE);
    if eig.eigenvalues.min() < -MINOR_RTOL * norm {
        return Err("D̄ + D̄ᵀ is not positive semidefinite: the friction/contact step is not monotone with these gains".into());
    }
    if !symmetric_part_positive_definite(&d.view((0, 0), (normal, normal)).into_owned()) {
        return Err("the constraint block of D̄ + D̄ᵀ is not positive definite: the step may have no solution".into());
    }
    let bn = err.b_cl.norm().max(f64::MIN_POSITIVE);
    for (i, &l) in eig.eigenvalues.iter().enumerate() {
        if l <= MINOR_RTOL.sqrt() * norm && (&err.b_cl * eig.eigenvectors.column(i)).norm() > MINOR_RTOL.sqrt() * bn {
            return Err("D̄ + D̄ᵀ is singular along a direction that moves the estimate: x̂_{k+1} would not be unique".into());
        }
    }
    Ok(())
}

/// True if (a + aᵀ)/2 ≻ 0, decided relative to its largest eigenvalue
/// magnitude ([`MINOR_RTOL`]) and confirmed by a Cholesky factorisation.
pub fn symmetric_part_positive_definite(a: &DMatrix<f64>) -> bool {
    if a.is_empty() {
        return true;
    }
    let sym = (a + a.transpose()) * 0.5;
    let Ok(eig) = bounded_symmetric_eigenvalues(&sym) else {
        return false;
    };
    let norm = eig.iter().fold(0.0f64, |acc, x| acc.max(x.abs()));
    eig.min() > MINOR_RTOL * norm && nalgebra::Cholesky::new(sym).is_some()
}

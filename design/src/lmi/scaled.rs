//! The scaled system of §6.5 (module docs of the LMI): x_s = T x with
//! T = diag(I, Δt I), w = σ w̄ with σ = 1/Δt, and the orthonormal output
//! basis of Ḡ_s; the map of scaled gains back to physical ones.

use impactobs_core::analysis;
use impactobs_core::lcs::DiscreteLcs;
use impactobs_core::observer::Gains;
use crate::error::DesignError;
use impactobs_core::linalg::{bounded_svd, bounded_symmetric_eigenvalues};
use nalgebra::DMatrix;

/// Relative normalisation of P (module docs of the LMI).
pub const P_FLOOR_REL: f64 = 0.1;

/// The scaled system of §6.5 in the generic form of the LMI's docs.
pub(crate) struct ScaledSystem {
    pub(crate) a: DMatrix<f64>,
    pub(crate) b: DMatrix<f64>,
    pub(crate) c: DMatrix<f64>,
    pub(crate) d: DMatrix<f64>,
    /// Ḡ_s in the original outputs (q × N): (G; G A_s; G Ã_s) for the extended observer.
    pub(crate) gbar_out: DMatrix<f64>,
    /// J in the original outputs (q × m).
    pub(crate) j_out: DMatrix<f64>,
    /// Ḡ_s in the orthonormal output basis (q × N).
    pub(crate) gbar: DMatrix<f64>,
    /// J in the same basis (q × m).
    pub(crate) j: DMatrix<f64>,
    /// ȳ' = basis · ȳ; gains in the original outputs are L̄' · basis.
    pub(crate) basis: DMatrix<f64>,
}

impl ScaledSystem {
    /// δ of P ⪰ δI: 0.1·λ_min(D_s + D_sᵀ)/‖B_s‖² (module docs of the LMI).
    pub(crate) fn p_floor(&self) -> Result<f64, DesignError> {
        if self.b.ncols() == 0 {
            return Ok(P_FLOOR_REL);
        }
        let dd = &self.d + self.d.transpose();
        let eig = bounded_symmetric_eigenvalues(&dd).map_err(|e| DesignError::Invalid(format!("the floor δ of P (eigenvalues of D + Dᵀ): {}", e)))?;
        Ok(P_FLOOR_REL * eig.min() / self.b.norm_squared().max(f64::MIN_POSITIVE))
    }
}

/// T = diag(I, Δt I) and its inverse (n DOF).
pub(crate) fn state_scaling(n: usize, dt: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    let t = DMatrix::from_fn(2 * n, 2 * n, |i, j| if i != j { 0.0 } else if i < n { 1.0 } else { dt });
    let tinv = DMatrix::from_fn(2 * n, 2 * n, |i, j| if i != j { 0.0 } else if i < n { 1.0 } else { 1.0 / dt });
    (t, tinv)
}

/// ȳ' = R ȳ with R = Σ⁻¹Uᵀ on range(Ḡ) (Ḡ = UΣVᵀ) and an orthonormal
/// complement elsewhere: the new output matrix R Ḡ has orthonormal rows.
pub(crate) fn output_basis(gbar: &DMatrix<f64>) -> Result<DMatrix<f64>, DesignError> {
    let q = gbar.nrows();
    if q == 0 || gbar.ncols() == 0 || gbar.amax() == 0.0 {
        return Ok(DMatrix::identity(q, q));
    }
    let fail = |e: String| DesignError::Invalid(format!("the output basis (SVD of the scaled output matrix): {}", e));
    let svd = bounded_svd(gbar, true, false).map_err(fail)?;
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
        let u2 = bounded_svd(&proj, true, false).map_err(fail)?.u.expect("U was computed");
        for i in 0..(q - k) {
            r.row_mut(k + i).copy_from(&u2.column(i).transpose());
        }
    }
    Ok(r)
}

/// The scaled system of `lcs` (extended: the stacked outputs of (6.42)).
pub(crate) fn scaled_system(lcs: &DiscreteLcs, extended: bool) -> Result<ScaledSystem, DesignError> {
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
    let basis = output_basis(&gbar)?;
    Ok(ScaledSystem { a, b, c, d, gbar: &basis * &gbar, j: &basis * &j, gbar_out: gbar, j_out: j, basis })
}

/// Scaled gains from the stacked L̄1 (N×q) and L̄2 (c×q) in the original
/// outputs: the basic observer's L1, L2, or for the extended one the
/// blocks of p columns L̄1 = (L1 L3 L5), L̄2 = (L2 L4 L6) of (6.42)–(6.45).
pub(crate) fn unstack_gains(l1bar: DMatrix<f64>, l2bar: DMatrix<f64>, p_outputs: usize, extended: bool, p: DMatrix<f64>, mu: f64) -> Gains {
    let mut g = Gains { p, mu, ..Gains::default() };
    if extended {
        let q = p_outputs;
        let split = |l: &DMatrix<f64>| [l.columns(0, q).into_owned(), l.columns(q, q).into_owned(), l.columns(2 * q, q).into_owned()];
        [g.l1, g.l3, g.l5] = split(&l1bar);
        [g.l2, g.l4, g.l6] = split(&l2bar);
    } else {
        g.l1 = l1bar;
        g.l2 = l2bar;
    }
    g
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

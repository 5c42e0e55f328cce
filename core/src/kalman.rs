//! Noise-aware gains for the passivity-type observers: the steady-state
//! Kalman filter of the linear part of the discrete LCS (6.14),
//! x_{k+1} = A x_k + B P_k + E f_k, y_k = G x_k.
//!
//! **Noise model.** The observer sees y_k + n_y (n_y ~ N(0, σ_y² I)) and
//! the measured force f_k + n_f (n_f ~ N(0, σ_f² I)); the model misses a
//! generalised force d_k ~ N(0, σ_w² I_n) per DOF, held over the step
//! (friction, restitution and parameter errors lumped; σ_w = `model_error`).
//! Both forces enter x_{k+1} like the model's inputs, through (6.10):
//!
//! ```text
//! Q = σ_w² E_F E_Fᵀ + σ_f² E Eᵀ,  R = σ_y² I,   E_F = (Δt² M⁻¹; Δt M⁻¹)
//! ```
//!
//! **Riccati equation** (filter form, Σ the one-step prediction covariance):
//! ```text
//! Σ = A Σ Aᵀ − A Σ Gᵀ (G Σ Gᵀ + R)⁻¹ G Σ Aᵀ + Q
//! ```
//! solved by the structure-preserving doubling algorithm (SDA) on the dual
//! control form with A → Aᵀ, B → Gᵀ: A₀ = Aᵀ, G₀ = Gᵀ R⁻¹ G, H₀ = Q,
//! W = I + G_k H_k, A_{k+1} = A_k W⁻¹ A_k, G_{k+1} = G_k + A_k W⁻¹ G_k A_kᵀ,
//! H_{k+1} = H_k + A_kᵀ H_k W⁻¹ A_k, H_k → Σ quadratically. W is always
//! invertible (G_k H_k has non-negative eigenvalues), so no step can break
//! down, and there is no eigenvector selection as in Schur methods. The
//! iteration runs in the §6.5 coordinates (q, Δt u) with R normalised to
//! O(1); the result is put back into the equation and refused if its
//! residual is not small. (Rust crates with a DARE solver exist —
//! multicalc for const-generic sizes, solvr on its own tensor type,
//! scirs2-linalg with a large dependency tree — none on nalgebra's dynamic
//! matrices, which the model's dimensions need.)
//!
//! **Gains.** K = Σ Gᵀ (G Σ Gᵀ + R)⁻¹ is the filter gain: x̂_{k|k} =
//! x̂_{k|k−1} + K (y_k − G x̂_{k|k−1}).
//! - Basic observer (6.34): L1 = A K (the predictor gain), L2 = C K. Then
//!   (6.34) reads x̂_{k+1} = A x̂_{k|k} + B ŵ + E v, ẑ = C x̂_{k|k} + D ŵ + F v:
//!   one Paoli–Schatzman step from the filtered estimate, the contact
//!   decision included (with L2 = 0 the LCP would ignore the newest output
//!   and decide the impact on the prediction alone). D̄ = D stays SPD.
//! - Extended observer (6.42): L3 = K, all other gains 0. Then (6.42) is
//!   x̂_{k+1} = x̂⁻ + K (y_{k+1} − G x̂⁻) with x̂⁻ = A x̂_k + B ŵ + E v and
//!   ẑ = C x̂_k + D ŵ + F v: the same filter as the basic one, but the
//!   estimate is the update x̂_{k+1|k+1} (it uses y_{k+1}) where the basic
//!   observer outputs the prediction. L1 = L5 = 0 because x̂_k already is
//!   the filtered estimate that contains y_k and y_{k−1}; L4 = 0 keeps
//!   D̄ = D − L4 G B = D: the alternative L4 = [Wᵀ 0] K (the contact law on
//!   the filtered future gap) gives D̄ = [Wᵀ 0](I − K G) B, which tends to 0
//!   as the sensor gets precise, so position noise would be amplified into
//!   percussions. L2 = L6 = 0 for the same reason as L1, L5.
//!
//! The error dynamics are (6.35) with A − L1 G = A(I − K G) and (6.44) with
//! A − L3 G A = (I − K G) A: both have the spectrum of the stabilised
//! predictor A − A K G, so without impacts the error decays; whether
//! (6.40) certifies the gains with impacts is checked separately
//! (`design::certify_fixed_gains`).

use crate::lcs::DiscreteLcs;
use crate::gains::{Gains, ObserverKind};
use nalgebra::DMatrix;

/// Sensor noise and model-error level of a Kalman (or robust) design.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NoiseLevels {
    /// σ of every output (unit of y: m for positions).
    pub sigma_y: f64,
    /// σ of every force sensor (N).
    pub sigma_f: f64,
    /// σ_w of the unmodelled generalised force per DOF and step (N).
    pub model_error: f64,
}

/// Default model-error level σ_w (N per DOF): the size of the unmodelled
/// Coulomb friction of the chapter-7 oscillator (μ m g ≈ 0.3 N per block),
/// the dominant model error of the frictionless LCS (issue 9).
pub const DEFAULT_MODEL_ERROR: f64 = 0.3;

impl Default for NoiseLevels {
    /// The virtual chapter-7 experiment: σ_q = 2 µm, σ_f = 0.05 N, and
    /// [`DEFAULT_MODEL_ERROR`].
    fn default() -> Self {
        NoiseLevels {
            sigma_y: crate::experiment::CHAPTER7_SIGMA_Q,
            sigma_f: crate::experiment::CHAPTER7_SIGMA_F,
            model_error: DEFAULT_MODEL_ERROR,
        }
    }
}

/// Largest noise level accepted (any unit): the covariances carry σ², and
/// the designs multiply them further; 1e100 is beyond any sensor and far
/// from the overflow of σ² near 1.3e154 (issue 22 item 8).
pub const NOISE_LEVEL_MAX: f64 = 1e100;

impl NoiseLevels {
    /// Every level finite, >= 0 and at most [`NOISE_LEVEL_MAX`], named by
    /// its flag (`--sigma-y`, `--sigma-f`, `--model-error`); the check both
    /// the kalman and the robust objectives make.
    pub fn check_range(&self) -> Result<(), String> {
        for (name, flag, v) in [("sigma_y", "--sigma-y", self.sigma_y), ("sigma_f", "--sigma-f", self.sigma_f), ("model_error", "--model-error", self.model_error)] {
            if !(v.is_finite() && (0.0..=NOISE_LEVEL_MAX).contains(&v)) {
                return Err(format!("{} ({}) = {} must be a number in [0, {:e}]", name, flag, crate::model::num(v), NOISE_LEVEL_MAX));
            }
        }
        Ok(())
    }

    /// σ_y > 0 (R must be positive definite), σ_f, σ_w >= 0, all finite
    /// and in range ([`NoiseLevels::check_range`]).
    pub fn validate(&self) -> Result<(), String> {
        self.check_range()?;
        if !(self.sigma_y.is_finite() && self.sigma_y > 0.0) {
            return Err(format!("sigma_y = {} must be a positive number (the output noise makes R positive definite)", crate::model::num(self.sigma_y)));
        }
        if !(self.sigma_f.is_finite() && self.sigma_f >= 0.0) {
            return Err(format!("sigma_f = {} must be >= 0", crate::model::num(self.sigma_f)));
        }
        if !(self.model_error.is_finite() && self.model_error >= 0.0) {
            return Err(format!("model_error = {} must be >= 0", crate::model::num(self.model_error)));
        }
        Ok(())
    }
}

/// SDA iterations allowed; convergence is quadratic, so a well-posed
/// problem needs far fewer (about log2 of the slowest time constant in steps).
pub const SDA_MAX_ITER: usize = 100;

/// Accepted relative residual of the Riccati equation (see [`dare_residual`]).
pub const DARE_RESIDUAL_TOL: f64 = 1e-8;

/// Relative residual of Σ in the filter DARE: ‖A Σ Aᵀ − A Σ Gᵀ (G Σ Gᵀ + R)⁻¹ G Σ Aᵀ + Q − Σ‖_F
/// over ‖A Σ Aᵀ‖_F + ‖Q‖_F + ‖Σ‖_F.
pub fn dare_residual(a: &DMatrix<f64>, g: &DMatrix<f64>, q: &DMatrix<f64>, r: &DMatrix<f64>, sigma: &DMatrix<f64>) -> f64 {
    let asa = a * sigma * a.transpose();
    let s = g * sigma * g.transpose() + r;
    let Some(sinv) = s.clone().try_inverse() else {
        return f64::INFINITY;
    };
    let cross = a * sigma * g.transpose();
    let rhs = &asa - &cross * sinv * cross.transpose() + q;
    (rhs - sigma).norm() / (asa.norm() + q.norm() + sigma.norm()).max(f64::MIN_POSITIVE)
}

/// Stabilising solution Σ ⪰ 0 of the filter DARE (module docs) by SDA.
/// Needs R ≻ 0, Q ⪰ 0 and the usual conditions ((A, G) detectable,
/// (A, Q^½) without uncontrollable modes on the unit circle).
pub fn solve_dare(a: &DMatrix<f64>, g: &DMatrix<f64>, q: &DMatrix<f64>, r: &DMatrix<f64>) -> Result<DMatrix<f64>, String> {
    let nx = a.nrows();
    if a.ncols() != nx || g.ncols() != nx || q.shape() != (nx, nx) || r.shape() != (g.nrows(), g.nrows()) {
        return Err("DARE: inconsistent dimensions".into());
    }
    if a.iter().chain(g.iter()).any(|x| !x.is_finite()) {
        return Err("DARE: the discrete model (A or G) has a non-finite entry: the model overflows at this dt (--dt, or system.stiffness/damping, too large)".into());
    }
    if q.iter().chain(r.iter()).any(|x| !x.is_finite()) {
        return Err("DARE: the noise covariances (Q or R) have a non-finite entry: --sigma-y, --sigma-f or --model-error is too large".into());
    }
    let rinv = nalgebra::Cholesky::new(r.clone()).ok_or("DARE: the output noise covariance R is not positive definite (--sigma-y must be positive)")?.inverse();
    let mut ak = a.transpose();
    let mut gk = g.transpose() * rinv * g;
    let mut hk = (q + q.transpose()) * 0.5;
    let eye = DMatrix::<f64>::identity(nx, nx);
    let mut converged = false;
    for _ in 0..SDA_MAX_ITER {
        let w = (&eye + &gk * &hk).lu();
        let w_a = w.solve(&ak).ok_or("DARE: singular doubling step")?;
        let w_g = w.solve(&gk).ok_or("DARE: singular doubling step")?;
        let a_next = &ak * &w_a;
        let mut g_next = &gk + &ak * &w_g * ak.transpose();
        let mut h_next = &hk + ak.transpose() * &hk * &w_a;
        g_next = (&g_next + g_next.transpose()) * 0.5;
        h_next = (&h_next + h_next.transpose()) * 0.5;
        let change = (&h_next - &hk).norm();
        let scale = h_next.norm();
        ak = a_next;
        gk = g_next;
        hk = h_next;
        if !hk.iter().all(|x| x.is_finite()) {
            return Err("DARE: the doubling iteration diverged (is (A, G) detectable?)".into());
        }
        if change <= 1e-14 * scale.max(f64::MIN_POSITIVE) || scale == 0.0 {
            converged = true;
            break;
        }
    }
    if !converged {
        return Err(format!("DARE: no convergence in {} doubling steps", SDA_MAX_ITER));
    }
    let res = dare_residual(a, g, q, r, &hk);
    if !res.is_finite() {
        return Err("DARE: the residual of the solution overflows the range of doubles: the noise levels (--sigma-y, --sigma-f, --model-error) or the model are too large at this dt".into());
    }
    if !(res <= DARE_RESIDUAL_TOL) {
        return Err(format!("DARE: residual {:e} of the solution is too large", res));
    }
    Ok(hk)
}

/// A steady-state Kalman design for the LCS.
#[derive(Clone, Debug)]
pub struct KalmanDesign {
    /// Prediction covariance Σ (physical coordinates x = (q, u)).
    pub sigma: DMatrix<f64>,
    /// Filter gain K = Σ Gᵀ (G Σ Gᵀ + R)⁻¹ (2n×p).
    pub filter_gain: DMatrix<f64>,
    /// Relative DARE residual of `sigma`.
    pub residual: f64,
    /// Observer gains (module docs); P empty (no certificate), μ = `mu`.
    pub gains: Gains,
}

/// Q and R of the module docs.
pub fn noise_covariances(lcs: &DiscreteLcs, noise: &NoiseLevels) -> (DMatrix<f64>, DMatrix<f64>) {
    let q = &lcs.e_dof * lcs.e_dof.transpose() * noise.model_error.powi(2) + &lcs.e * lcs.e.transpose() * noise.sigma_f.powi(2);
    let p = lcs.g.nrows();
    (q, DMatrix::identity(p, p) * noise.sigma_y.powi(2))
}

/// Steady-state Kalman gains for `kind` (module docs); `mu` is stored with
/// them for a later certificate.
pub fn kalman_gains(lcs: &DiscreteLcs, kind: ObserverKind, noise: &NoiseLevels, mu: f64) -> Result<KalmanDesign, String> {
    noise.validate()?;
    let extended = match kind {
        ObserverKind::Passivity => false,
        ObserverKind::ExtendedPassivity => true,
        other => return Err(format!("{} has no Kalman design (only passivity, extended-passivity)", other.name())),
    };
    let nx = lcs.states();
    let n = nx / 2;
    let (p, m) = (lcs.g.nrows(), lcs.b.ncols());
    let (q, r) = noise_covariances(lcs, noise);
    // §6.5 coordinates x_s = T x (T = diag(I, Δt I)) and R normalised to O(1).
    let t = DMatrix::from_fn(nx, nx, |i, j| if i != j { 0.0 } else if i < n { 1.0 } else { lcs.dt });
    let tinv = DMatrix::from_fn(nx, nx, |i, j| if i != j { 0.0 } else if i < n { 1.0 } else { 1.0 / lcs.dt });
    let rs = noise.sigma_y.powi(2);
    let a_s = &t * &lcs.a * &tinv;
    let g_s = &lcs.g * &tinv;
    let q_s = &t * &q * &t / rs;
    let r_s = &r / rs;
    let sigma_s = solve_dare(&a_s, &g_s, &q_s, &r_s)?;
    let sigma = &tinv * sigma_s * &tinv * rs;
    let sigma = (&sigma + sigma.transpose()) * 0.5;
    let residual = dare_residual(&lcs.a, &lcs.g, &q, &r, &sigma);
    let s = &lcs.g * &sigma * lcs.g.transpose() + &r;
    let sinv = nalgebra::Cholesky::new(s).ok_or("innovation covariance G Σ Gᵀ + R is not positive definite")?.inverse();
    let k = &sigma * lcs.g.transpose() * sinv;
    let mut gains = Gains { mu, ..Gains::default() };
    if extended {
        gains.l1 = DMatrix::zeros(nx, p);
        gains.l2 = DMatrix::zeros(m, p);
        gains.l3 = k.clone();
        gains.l4 = DMatrix::zeros(m, p);
        gains.l5 = DMatrix::zeros(nx, p);
        gains.l6 = DMatrix::zeros(m, p);
    } else {
        gains.l1 = &lcs.a * &k;
        gains.l2 = &lcs.c * &k;
    }
    Ok(KalmanDesign { sigma, filter_gain: k, residual, gains })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Scalar DARE: g²σ² + (r(1 − a²) − q g²) σ − q r = 0, positive root.
    fn scalar_closed_form(a: f64, g: f64, q: f64, r: f64) -> f64 {
        let b = r * (1.0 - a * a) - q * g * g;
        (-b + (b * b + 4.0 * g * g * q * r).sqrt()) / (2.0 * g * g)
    }

    #[test]
    fn scalar_dare_matches_the_closed_form() {
        for &(a, g, q, r) in &[(0.9, 1.0, 0.1, 1.0), (1.0, 1.0, 1e-4, 1.0), (1.5, 2.0, 0.3, 0.5), (-0.99, 0.5, 1e-6, 1e-3)] {
            let m = |x: f64| DMatrix::from_element(1, 1, x);
            let s = solve_dare(&m(a), &m(g), &m(q), &m(r)).unwrap()[(0, 0)];
            let want = scalar_closed_form(a, g, q, r);
            assert!((s - want).abs() <= 1e-10 * want.abs().max(1e-300), "a={} g={} q={} r={}: {} vs {}", a, g, q, r, s, want);
        }
    }

    #[test]
    fn diagonal_dare_is_the_scalar_one_per_entry() {
        let (a, g, q, r) = ([0.5, 1.0, 1.2], [1.0, 3.0, 0.2], [1.0, 1e-3, 2.0], [0.1, 1.0, 4.0]);
        let d = |v: [f64; 3]| DMatrix::from_diagonal(&nalgebra::DVector::from_row_slice(&v));
        let s = solve_dare(&d(a), &d(g), &d(q), &d(r)).unwrap();
        for i in 0..3 {
            let want = scalar_closed_form(a[i], g[i], q[i], r[i]);
            assert!((s[(i, i)] - want).abs() <= 1e-10 * want, "entry {}: {} vs {}", i, s[(i, i)], want);
            for j in 0..3 {
                if i != j {
                    assert!(s[(i, j)].abs() <= 1e-12 * want, "off-diagonal ({}, {}) = {:e}", i, j, s[(i, j)]);
                }
            }
        }
    }

    #[test]
    fn bad_data_is_refused() {
        let one = DMatrix::from_element(1, 1, 1.0);
        assert!(solve_dare(&one, &one, &one, &DMatrix::from_element(1, 1, -1.0)).is_err());
        assert!(solve_dare(&one, &DMatrix::zeros(1, 2), &one, &one).is_err());
        assert!(NoiseLevels { sigma_y: 0.0, ..NoiseLevels::default() }.validate().is_err());
        assert!(NoiseLevels { model_error: f64::NAN, ..NoiseLevels::default() }.validate().is_err());
    }
}

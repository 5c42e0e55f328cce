//! Nonlinear least squares by simulation: the problems of the output-error
//! stages ([`super::refine`], [`super::impact`]) handed to the
//! `levenberg-marquardt` crate (MINPACK's trust-region LM), with a
//! forward-difference Jacobian that exploits the block structure (a
//! segment's own initial state only moves that segment's residuals), and
//! the parameter covariance from the Jacobian at the optimum.

use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt};
use nalgebra::{DMatrix, DVector, Dyn, Owned};
use std::ops::Range;

/// A residual made of independent blocks (segments): the first `globals`
/// parameters enter every block, the others only the block whose
/// [`Blocks::local`] range holds them.
pub(super) trait Blocks {
    /// Number of parameters shared by every block.
    fn globals(&self) -> usize;
    /// Number of blocks.
    fn blocks(&self) -> usize;
    /// Residual rows of block b.
    fn rows(&self, b: usize) -> usize;
    /// Block b's own parameters (indices into the parameter vector).
    fn local(&self, b: usize) -> Range<usize>;
    /// Block b's residuals at x (length `rows(b)`); false when the
    /// simulation fails there (LM then shortens its step).
    fn residual(&self, b: usize, x: &[f64], out: &mut [f64]) -> bool;
}

struct Problem<'a, B: Blocks> {
    blocks: &'a B,
    x: DVector<f64>,
    /// Forward-difference step scale per parameter (its typical size).
    typical: Vec<f64>,
    offsets: Vec<usize>,
    rows: usize,
}

impl<B: Blocks> Problem<'_, B> {
    fn eval(&self, x: &[f64], out: &mut [f64]) -> bool {
        (0..self.blocks.blocks()).all(|b| self.blocks.residual(b, x, &mut out[self.offsets[b]..self.offsets[b + 1]]))
    }

    fn jacobian_at(&self, x: &[f64]) -> Option<DMatrix<f64>> {
        let p = x.len();
        let mut j = DMatrix::<f64>::zeros(self.rows, p);
        let mut base = vec![0.0; self.rows];
        if !self.eval(x, &mut base) {
            return None;
        }
        let mut xp = x.to_vec();
        let mut buf = vec![0.0; self.rows];
        for c in 0..p {
            let h = 1e-7 * x[c].abs().max(self.typical[c]);
            xp[c] = x[c] + h;
            let owners: Vec<usize> = if c < self.blocks.globals() {
                (0..self.blocks.blocks()).collect()
            } else {
                (0..self.blocks.blocks()).filter(|&b| self.blocks.local(b).contains(&c)).collect()
            };
            for b in owners {
                let r = self.offsets[b]..self.offsets[b + 1];
                if !self.blocks.residual(b, &xp, &mut buf[r.clone()]) {
                    return None;
                }
                for k in r {
                    j[(k, c)] = (buf[k] - base[k]) / h;
                }
            }
            xp[c] = x[c];
        }
        Some(j)
    }
}

impl<B: Blocks> LeastSquaresProblem<f64, Dyn, Dyn> for Problem<'_, B> {
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, Dyn>;
    type ParameterStorage = Owned<f64, Dyn>;

    fn set_params(&mut self, x: &DVector<f64>) {
        self.x.copy_from(x);
    }

    fn params(&self) -> DVector<f64> {
        self.x.clone()
    }

    fn residuals(&self) -> Option<DVector<f64>> {
        let mut out = DVector::zeros(self.rows);
        self.eval(self.x.as_slice(), out.as_mut_slice()).then_some(out)
    }

    fn jacobian(&self) -> Option<DMatrix<f64>> {
        self.jacobian_at(self.x.as_slice())
    }
}

/// The result of [`solve`].
pub(super) struct Solution {
    /// Parameters at the optimum.
    pub x: Vec<f64>,
    /// Covariance σ̂²(JᵀJ)⁻¹ (σ̂² = SSE/(rows − params)); None when JᵀJ is
    /// singular (a parameter the residuals do not determine).
    pub cov: Option<DMatrix<f64>>,
    /// RMS residual at the optimum.
    pub rms: f64,
    /// Residual rows.
    pub rows: usize,
    /// Residual evaluations LM made.
    pub evaluations: usize,
    /// Whether LM reported convergence (else: why it stopped).
    pub converged: Result<(), String>,
}

/// Minimises Σ‖residual‖² from `x0` (`typical`: each parameter's typical
/// magnitude, for the difference steps). None when the residual cannot be
/// evaluated at x0.
pub(super) fn solve<B: Blocks>(blocks: &B, x0: &[f64], typical: &[f64], patience: usize) -> Option<Solution> {
    let mut offsets = vec![0];
    for b in 0..blocks.blocks() {
        offsets.push(offsets[b] + blocks.rows(b));
    }
    let rows = *offsets.last().expect("non-empty");
    let problem = Problem { blocks, x: DVector::from_column_slice(x0), typical: typical.to_vec(), offsets, rows };
    problem.residuals()?;
    let (problem, report) = LevenbergMarquardt::new().with_patience(patience).minimize(problem);
    let x: Vec<f64> = problem.x.iter().copied().collect();
    let r = problem.residuals()?;
    let sse = r.norm_squared();
    let p = x.len();
    let cov = problem.jacobian_at(&x).and_then(|j| {
        let jtj = j.transpose() * &j;
        // Singular directions (relative to the diagonal) mean the data do
        // not determine some combination: report no covariance.
        let d: Vec<f64> = (0..p).map(|i| jtj[(i, i)].sqrt()).collect();
        if d.iter().any(|&v| !(v > 0.0 && v.is_finite())) {
            return None;
        }
        let scaled = DMatrix::from_fn(p, p, |a, b| jtj[(a, b)] / (d[a] * d[b]));
        let inv = scaled.cholesky()?.inverse();
        let s2 = sse / (rows.saturating_sub(p)).max(1) as f64;
        Some(DMatrix::from_fn(p, p, |a, b| s2 * inv[(a, b)] / (d[a] * d[b])))
    });
    let converged = if report.termination.was_successful() { Ok(()) } else { Err(format!("{:?}", report.termination)) };
    Some(Solution { x, cov, rms: (sse / rows.max(1) as f64).sqrt(), rows, evaluations: report.number_of_evaluations, converged })
}

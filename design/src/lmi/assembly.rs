//! Sparse assembly of LMIs straight into clarabel's triplets, and the
//! solve.
//!
//! Every block of the design LMIs is a sum of constants and terms
//! c·L·X·R with X a matrix decision variable (P, S, L̄2, …) and constant
//! L, R (PA, SḠ, L̄2Ḡ, …). [`Lmi`] writes the coefficient of each entry
//! of X, c·L[:, a]·R[b, :], into the svec coordinates of the PSD cone,
//! touching only the nonzeros of L and R: O(N·nnz(A) + N·nnz(Ḡ) + …)
//! work and memory, where probing the affine map with one dense
//! evaluation of the LMI per decision variable took O(k²) per variable
//! (GBs for a 50-DOF model).

use crate::error::DesignError;
use crate::limits::SOLVER_TIME_LIMIT;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultInfo, DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use nalgebra::DMatrix;
use openblas_src as _;
use std::sync::Arc;

/// A matrix-valued decision variable: consecutive variables from
/// `offset`; a symmetric one stores the upper triangle column by column,
/// a full one column-major.
#[derive(Clone, Copy, Debug)]
pub(crate) struct MatVar {
    pub(crate) offset: usize,
    pub(crate) rows: usize,
    pub(crate) cols: usize,
    symmetric: bool,
}

impl MatVar {
    /// Variable index of entry (i, j).
    pub(crate) fn index(&self, i: usize, j: usize) -> usize {
        if self.symmetric {
            let (a, b) = (i.min(j), i.max(j));
            self.offset + b * (b + 1) / 2 + a
        } else {
            self.offset + j * self.rows + i
        }
    }

    pub(crate) fn len(&self) -> usize {
        if self.symmetric {
            self.rows * (self.rows + 1) / 2
        } else {
            self.rows * self.cols
        }
    }

    /// The variable's value in the solution vector `x`.
    pub(crate) fn value(&self, x: &[f64]) -> DMatrix<f64> {
        DMatrix::from_fn(self.rows, self.cols, |i, j| x[self.index(i, j)])
    }
}

/// Allocates decision variables in order.
#[derive(Default)]
pub(crate) struct Vars {
    pub(crate) count: usize,
}

impl Vars {
    pub(crate) fn symmetric(&mut self, n: usize) -> MatVar {
        let v = MatVar { offset: self.count, rows: n, cols: n, symmetric: true };
        self.count += v.len();
        v
    }

    pub(crate) fn full(&mut self, rows: usize, cols: usize) -> MatVar {
        let v = MatVar { offset: self.count, rows, cols, symmetric: false };
        self.count += v.len();
        v
    }

    pub(crate) fn scalar(&mut self) -> usize {
        self.count += 1;
        self.count - 1
    }
}

/// Marks the constant term in [`Lmi`]'s entries.
const CONST: usize = usize::MAX;

/// A symmetric affine matrix function F(x) = F₀ + Σ xᵢ Fᵢ with the block
/// structure `sizes`, kept in clarabel's svec coordinates (upper
/// triangle column by column, off-diagonal entries times √2).
///
/// A term in an off-diagonal block (I, J) also stands for its transpose
/// in (J, I): give each off-diagonal block once. A term T in a diagonal
/// block contributes its symmetric part (T + Tᵀ)/2, so He(L̄2 J) is added
/// as 2·L̄2 J.
pub(crate) struct Lmi {
    offsets: Vec<usize>,
    dim: usize,
    /// (svec row, variable or CONST, value); duplicates are summed.
    entries: Vec<(usize, usize, f64)>,
}

/// Nonzeros of a constant left factor by column (`None`: identity of order n).
fn nz_cols(l: Option<&DMatrix<f64>>, n: usize) -> Vec<Vec<(usize, f64)>> {
    match l {
        None => (0..n).map(|a| vec![(a, 1.0)]).collect(),
        Some(l) => (0..l.ncols()).map(|a| (0..l.nrows()).filter(|&r| l[(r, a)] != 0.0).map(|r| (r, l[(r, a)])).collect()).collect(),
    }
}

/// Nonzeros of a constant right factor by row (`None`: identity of order n).
fn nz_rows(r: Option<&DMatrix<f64>>, n: usize) -> Vec<Vec<(usize, f64)>> {
    match r {
        None => (0..n).map(|b| vec![(b, 1.0)]).collect(),
        Some(r) => (0..r.nrows()).map(|b| (0..r.ncols()).filter(|&c| r[(b, c)] != 0.0).map(|c| (c, r[(b, c)])).collect()).collect(),
    }
}

impl Lmi {
    pub(crate) fn new(sizes: &[usize]) -> Lmi {
        let mut offsets = Vec::with_capacity(sizes.len());
        let mut dim = 0;
        for s in sizes {
            offsets.push(dim);
            dim += s;
        }
        Lmi { offsets, dim, entries: Vec::new() }
    }

    fn emit(&mut self, bi: usize, bj: usize, r: usize, c: usize, var: usize, v: f64) {
        let (gr, gc) = (self.offsets[bi] + r, self.offsets[bj] + c);
        let (lo, hi) = (gr.min(gc), gr.max(gc));
        let w = if gr == gc {
            v
        } else if bi == bj {
            v * std::f64::consts::FRAC_1_SQRT_2
        } else {
            v * std::f64::consts::SQRT_2
        };
        self.entries.push((hi * (hi + 1) / 2 + lo, var, w));
    }

    /// Adds coef·L X R to block (bi, bj); `None` for L or R is the identity.
    pub(crate) fn add_var(&mut self, bi: usize, bj: usize, coef: f64, l: Option<&DMatrix<f64>>, x: &MatVar, r: Option<&DMatrix<f64>>) {
        let lc = nz_cols(l, x.rows);
        let rr = nz_rows(r, x.cols);
        debug_assert_eq!((lc.len(), rr.len()), (x.rows, x.cols));
        for (a, lcol) in lc.iter().enumerate() {
            for (b, rrow) in rr.iter().enumerate() {
                let var = x.index(a, b);
                for &(row, lv) in lcol {
                    for &(col, rv) in rrow {
                        self.emit(bi, bj, row, col, var, coef * lv * rv);
                    }
                }
            }
        }
    }

    /// Adds the constant `m` to block (bi, bj).
    pub(crate) fn add_const(&mut self, bi: usize, bj: usize, m: &DMatrix<f64>) {
        self.add_scaled(bi, bj, CONST, m);
    }

    /// Adds x_var·m to block (bi, bj).
    pub(crate) fn add_scalar(&mut self, bi: usize, bj: usize, var: usize, m: &DMatrix<f64>) {
        self.add_scaled(bi, bj, var, m);
    }

    /// Adds x_var·c·I to the diagonal block b.
    pub(crate) fn add_scalar_identity(&mut self, b: usize, var: usize, c: f64, n: usize) {
        for i in 0..n {
            self.emit(b, b, i, i, var, c);
        }
    }

    fn add_scaled(&mut self, bi: usize, bj: usize, var: usize, m: &DMatrix<f64>) {
        for c in 0..m.ncols() {
            for r in 0..m.nrows() {
                if m[(r, c)] != 0.0 {
                    self.emit(bi, bj, r, c, var, m[(r, c)]);
                }
            }
        }
    }

    /// svec(F(x)), for the tests against the dense formulas.
    #[cfg(test)]
    pub(crate) fn svec_at(&self, x: &[f64]) -> Vec<f64> {
        let mut v = vec![0.0; self.dim * (self.dim + 1) / 2];
        for &(i, var, w) in &self.entries {
            v[i] += if var == CONST { w } else { w * x[var] };
        }
        v
    }
}

/// Progress of a running design: reported when an SDP solve starts
/// (`iteration` 0) and after each interior-point iteration.
#[derive(Clone, Debug, PartialEq)]
pub struct Progress {
    /// What is being solved, e.g. "phase 1 (margin)".
    pub stage: &'static str,
    /// Independent block being solved (0-based) and their number.
    pub block: usize,
    /// Number of independent blocks of this stage.
    pub blocks: usize,
    /// LMI order and number of decision variables of this solve.
    pub lmi_dim: usize,
    /// Decision variables of this solve.
    pub variables: usize,
    /// Interior-point iteration.
    pub iteration: u32,
}

/// Receives [`Progress`]; called from the solving thread.
pub type ProgressFn = Arc<dyn Fn(&Progress) + Send + Sync>;

/// Which solve of a design this is, for its progress reports.
pub(crate) struct Stage {
    pub(crate) name: &'static str,
    pub(crate) block: usize,
    pub(crate) blocks: usize,
}

/// Where a solve reports: the callback and the stage; the LMI order and
/// the number of variables come from the program itself.
pub(crate) type Report<'a> = Option<(&'a ProgressFn, Stage)>;

/// The solver's answer to one conic program.
pub(crate) struct SolveResult {
    pub(crate) status: SolverStatus,
    pub(crate) x: Vec<f64>,
    pub(crate) iterations: u32,
    pub(crate) primal: f64,
    pub(crate) dual: f64,
}

impl SolveResult {
    /// Solved or almost solved: x means something.
    pub(crate) fn solved(&self) -> bool {
        matches!(self.status, SolverStatus::Solved | SolverStatus::AlmostSolved)
    }
}

/// Conic program data in clarabel's form min qᵀx, Ax + s = b, s ∈ K.
pub(crate) struct Conic {
    nv: usize,
    rows: Vec<usize>,
    cols: Vec<usize>,
    vals: Vec<f64>,
    b: Vec<f64>,
    cones: Vec<SupportedConeT<f64>>,
    /// Largest PSD order (for progress reports).
    max_order: usize,
}

impl Conic {
    pub(crate) fn new(nv: usize) -> Conic {
        Conic { nv, rows: Vec::new(), cols: Vec::new(), vals: Vec::new(), b: Vec::new(), cones: Vec::new(), max_order: 0 }
    }

    /// F(x) ⪯ 0: s = −svec(F(x)) ∈ PSD, i.e. b = −svec(F₀), A = svec(Fᵢ).
    pub(crate) fn nsd(&mut self, f: Lmi) {
        let r0 = self.b.len();
        self.b.resize(r0 + f.dim * (f.dim + 1) / 2, 0.0);
        for (i, var, w) in f.entries {
            if var == CONST {
                self.b[r0 + i] -= w;
            } else {
                self.rows.push(r0 + i);
                self.cols.push(var);
                self.vals.push(w);
            }
        }
        self.max_order = self.max_order.max(f.dim);
        self.cones.push(SupportedConeT::PSDTriangleConeT(f.dim));
    }

    /// Σ coef·x_var ≤ rhs, each as one row of a nonnegative cone.
    pub(crate) fn le(&mut self, rows: &[(Vec<(usize, f64)>, f64)]) {
        self.linear_rows(rows);
        self.cones.push(SupportedConeT::NonnegativeConeT(rows.len()));
    }

    /// Σ coef·x_var = rhs, each as one row of a zero cone (today only
    /// the dilated fixed-gain LMI of fixed.rs's test uses it).
    #[cfg(test)]
    pub(crate) fn eq(&mut self, rows: &[(Vec<(usize, f64)>, f64)]) {
        self.linear_rows(rows);
        self.cones.push(SupportedConeT::ZeroConeT(rows.len()));
    }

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

    /// Minimises qᵀx; `report` receives progress.
    pub(crate) fn solve(self, q: &[f64], report: Report) -> Result<SolveResult, DesignError> {
        crate::blas::single_threaded_blas();
        let a = CscMatrix::new_from_triplets(self.b.len(), self.nv, self.rows, self.cols, self.vals);
        let p = CscMatrix::<f64>::zeros((self.nv, self.nv));
        let settings = DefaultSettings::<f64> {
            verbose: false,
            max_iter: 300,
            time_limit: SOLVER_TIME_LIMIT,
            // faer's supernodal LDLᵀ, on one thread: on all threads it
            // oversubscribes a shared machine (56 s against 4.3 s for a
            // 10-DOF chain, README "LMI design, n-DOF series").
            direct_solve_method: "faer".into(),
            max_threads: 1,
            ..DefaultSettings::default()
        };
        let mut solver =
            DefaultSolver::new(&p, q, &a, &self.b, &self.cones, settings).map_err(|e| DesignError::Solver(format!("{:?}", e)))?;
        if let Some((f, st)) = report {
            let base = Progress { stage: st.name, block: st.block, blocks: st.blocks, lmi_dim: self.max_order, variables: self.nv, iteration: 0 };
            f(&base);
            let f = f.clone();
            solver.set_termination_callback(move |info: &DefaultInfo<f64>| {
                f(&Progress { iteration: info.iterations, ..base.clone() });
                false
            });
        }
        solver.solve();
        let sol = &solver.solution;
        Ok(SolveResult { status: sol.status, x: sol.x.clone(), iterations: sol.iterations, primal: sol.obj_val, dual: sol.obj_val_dual })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A diagonal-block term contributes its symmetric part, an
    /// off-diagonal one also its transpose: checked against dense svec.
    #[test]
    fn lmi_terms_match_dense_svec() {
        let mut v = Vars::default();
        let x = v.full(2, 3);
        let l = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 0.0, -1.0]);
        let r = DMatrix::from_row_slice(3, 2, &[0.5, 0.0, 1.0, 3.0, 0.0, -2.0]);
        let mut f = Lmi::new(&[2, 2]);
        f.add_var(0, 0, 1.5, Some(&l), &x, Some(&r));
        f.add_var(1, 0, -1.0, None, &x, Some(&r));
        let vals: Vec<f64> = (0..v.count).map(|i| (i as f64 * 0.37).sin()).collect();
        let xm = x.value(&vals);
        let t = &l * &xm * &r * 1.5;
        let o = -(&xm * &r);
        let mut dense = DMatrix::zeros(4, 4);
        dense.view_mut((0, 0), (2, 2)).copy_from(&((&t + t.transpose()) * 0.5));
        dense.view_mut((2, 0), (2, 2)).copy_from(&o);
        dense.view_mut((0, 2), (2, 2)).copy_from(&o.transpose());
        let mut want = Vec::new();
        for j in 0..4 {
            for i in 0..=j {
                want.push(if i == j { dense[(i, j)] } else { dense[(i, j)] * std::f64::consts::SQRT_2 });
            }
        }
        let got = f.svec_at(&vals);
        for (a, b) in want.iter().zip(&got) {
            assert!((a - b).abs() < 1e-12, "{want:?} vs {got:?}");
        }
    }
}

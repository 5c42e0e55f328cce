//! The moving-window deadbeat observer's matrices (6.15)–(6.28), the
//! extended output (6.43) and the observability summary.

use super::rank::{p_matrix_test, svd_summary, PMatrixReport, PMatrixTest};
use crate::lcs::DiscreteLcs;
use nalgebra::{DMatrix, DVector};

/// Everything the moving-window deadbeat observer (6.26)–(6.27) needs, for
/// a window of `len` = number of states samples y_{k−len+1..k}.
///
/// Stacked vectors are ordered oldest first: Y = (y_{k−len+1}, …, y_k),
/// W = (w_{k−len+1}, …, w_k), V = (v_{k−len+1}, …, v_k). The window's LCP is
/// `Z = lcp_matrix·W + lcp_y·Y + lcp_v·V + lcp_c`, 0 ≤ Z ⟂ W ≥ 0, and the
/// state at the window's end is `x_k = x_y·Y + x_w·W + x_v·V`.
#[derive(Clone, Debug)]
pub struct DeadbeatWindow {
    /// Window length n (= number of states).
    pub len: usize,
    /// O, (6.16)–(6.17): rows G A^i, i = 0..len−1.
    pub o: DMatrix<f64>,
    /// M, (6.16)–(6.17): block (i, j) = G A^{i−1−j} B for i > j.
    pub m: DMatrix<f64>,
    /// Ō, (6.18)–(6.19): rows C A^i.
    pub o_bar: DMatrix<f64>,
    /// M̄, (6.18)–(6.19): D on the diagonal, C A^{i−1−j} B below.
    pub m_bar: DMatrix<f64>,
    /// Q, (6.21): [A^{len−2} B … B 0].
    pub q: DMatrix<f64>,
    /// R of Remark 6.3: [A^{len−2} E … E 0].
    pub r: DMatrix<f64>,
    /// N, (6.28): block (i, j) = G A^{i−1−j} E for i > j.
    pub n_in: DMatrix<f64>,
    /// N̄, (6.28): F on the diagonal, C A^{i−1−j} E below.
    pub n_bar_in: DMatrix<f64>,
    /// O† (SVD, relative tolerance), (6.23).
    pub o_pinv: DMatrix<f64>,
    /// Numerical rank of O (observable without impacts iff = states).
    pub rank: usize,
    /// Singular values of O, descending.
    pub o_singular_values: Vec<f64>,
    /// LCP matrix M̄ − Ō O† M of (6.24).
    pub lcp_matrix: DMatrix<f64>,
    /// Ō O† of (6.24).
    pub lcp_y: DMatrix<f64>,
    /// N̄ − Ō O† N of (6.27).
    pub lcp_v: DMatrix<f64>,
    /// The offsets' constant c0 repeated len times (ζ = Cx + DP + Ff + c0).
    pub lcp_c: DVector<f64>,
    /// A^{len−1} O† of (6.26).
    pub x_y: DMatrix<f64>,
    /// Q − A^{len−1} O† M of (6.26).
    pub x_w: DMatrix<f64>,
    /// R − A^{len−1} O† N of (6.27) (the seed's A^k there means A^{len−1}).
    pub x_v: DMatrix<f64>,
    /// P-matrix test of `lcp_matrix`: unique window solution (§6.3).
    pub p_matrix: PMatrixReport,
}

impl DeadbeatWindow {
    /// Builds the window matrices for `lcs` with window length = states; an
    /// error when they overflow (A^k beyond the doubles: a badly scaled
    /// model or a far too long Δt) or their SVD does not converge.
    pub fn new(lcs: &DiscreteLcs) -> Result<DeadbeatWindow, String> {
        let nx = lcs.states();
        let len = nx;
        let (p, m, s) = (lcs.g.nrows(), lcs.b.ncols(), lcs.e.ncols());
        let mut powers = Vec::with_capacity(len);
        powers.push(DMatrix::<f64>::identity(nx, nx));
        for i in 1..len {
            let next = &lcs.a * &powers[i - 1];
            powers.push(next);
        }
        let mut o = DMatrix::zeros(p * len, nx);
        let mut o_bar = DMatrix::zeros(m * len, nx);
        let mut mm = DMatrix::zeros(p * len, m * len);
        let mut m_bar = DMatrix::zeros(m * len, m * len);
        let mut n_in = DMatrix::zeros(p * len, s * len);
        let mut n_bar_in = DMatrix::zeros(m * len, s * len);
        let mut q = DMatrix::zeros(nx, m * len);
        let mut r = DMatrix::zeros(nx, s * len);
        // A^j B and A^j E, j = 0..len−2
        let ab: Vec<DMatrix<f64>> = powers.iter().map(|ap| ap * &lcs.b).collect();
        let ae: Vec<DMatrix<f64>> = powers.iter().map(|ap| ap * &lcs.e).collect();
        for i in 0..len {
            o.view_mut((i * p, 0), (p, nx)).copy_from(&(&lcs.g * &powers[i]));
            o_bar.view_mut((i * m, 0), (m, nx)).copy_from(&(&lcs.c * &powers[i]));
            m_bar.view_mut((i * m, i * m), (m, m)).copy_from(&lcs.d);
            n_bar_in.view_mut((i * m, i * s), (m, s)).copy_from(&lcs.f);
            for j in 0..i {
                let e = i - 1 - j;
                mm.view_mut((i * p, j * m), (p, m)).copy_from(&(&lcs.g * &ab[e]));
                m_bar.view_mut((i * m, j * m), (m, m)).copy_from(&(&lcs.c * &ab[e]));
                n_in.view_mut((i * p, j * s), (p, s)).copy_from(&(&lcs.g * &ae[e]));
                n_bar_in.view_mut((i * m, j * s), (m, s)).copy_from(&(&lcs.c * &ae[e]));
            }
        }
        for j in 0..len.saturating_sub(1) {
            let e = len - 2 - j;
            q.view_mut((0, j * m), (nx, m)).copy_from(&ab[e]);
            r.view_mut((0, j * s), (nx, s)).copy_from(&ae[e]);
        }
        if o.iter().chain(mm.iter()).chain(m_bar.iter()).chain(o_bar.iter()).any(|x| !x.is_finite()) {
            return Err(format!(
                "the deadbeat window (6.16)-(6.19) overflows at dt = {} s: the powers of A reach beyond the range of \
                 doubles; the model is badly scaled for this dt (rescale its units or take a shorter dt)",
                crate::model::num(lcs.dt)
            ));
        }
        let (o_singular_values, rank, o_pinv) = svd_summary(&o).map_err(|e| format!("the deadbeat window's O (6.16): {}", e))?;
        let lcp_y = &o_bar * &o_pinv;
        let lcp_matrix = &m_bar - &lcp_y * &mm;
        let lcp_v = &n_bar_in - &lcp_y * &n_in;
        let mut lcp_c = DVector::zeros(m * len);
        for i in 0..len {
            lcp_c.rows_mut(i * m, m).copy_from(&lcs.c0);
        }
        let a_last = &powers[len - 1];
        let x_y = a_last * &o_pinv;
        let x_w = &q - &x_y * &mm;
        let x_v = &r - &x_y * &n_in;
        let p_matrix = p_matrix_test(&lcp_matrix);
        Ok(DeadbeatWindow {
            len,
            o,
            m: mm,
            o_bar,
            m_bar,
            q,
            r,
            n_in,
            n_bar_in,
            o_pinv,
            rank,
            o_singular_values,
            lcp_matrix,
            lcp_y,
            lcp_v,
            lcp_c,
            x_y,
            x_w,
            x_v,
            p_matrix,
        })
    }

    /// Number of states (columns of O).
    pub fn states(&self) -> usize {
        self.o.ncols()
    }

    /// Sufficient observability condition of §6.3: rank O = states and
    /// M̄ − Ō O† M a P-matrix.
    pub fn is_observable(&self) -> bool {
        self.rank == self.states() && self.p_matrix.result == PMatrixTest::Yes
    }

    /// σ_max/σ_min of O (∞ if rank deficient).
    pub fn o_condition(&self) -> f64 {
        match (self.o_singular_values.first(), self.o_singular_values.last()) {
            (Some(&a), Some(&b)) if b > 0.0 && self.rank == self.states() => a / b,
            _ => f64::INFINITY,
        }
    }
}

/// Back-propagation matrix Ã = [[I, −Δt I], [0, 0]] of the extended
/// observer: q_{k−1} = q_k − Δt u_k (below (6.43)).
pub fn back_propagation(n: usize, dt: f64) -> DMatrix<f64> {
    let mut at = DMatrix::zeros(2 * n, 2 * n);
    for i in 0..n {
        at[(i, i)] = 1.0;
        at[(i, n + i)] = -dt;
    }
    at
}

/// Extended output matrix Ḡ = (G; G A; G Ã) of (6.43), with the third
/// block row the back-propagation G Ã (the seed prints G A there).
pub fn extended_output(lcs: &DiscreteLcs) -> DMatrix<f64> {
    let n = lcs.states() / 2;
    let p = lcs.g.nrows();
    let mut gbar = DMatrix::zeros(3 * p, lcs.states());
    gbar.rows_mut(0, p).copy_from(&lcs.g);
    gbar.rows_mut(p, p).copy_from(&(&lcs.g * &lcs.a));
    gbar.rows_mut(2 * p, p).copy_from(&(&lcs.g * back_propagation(n, lcs.dt)));
    gbar
}

/// Observability summary for reports (the `observability` object of
/// `impactobs design --json`).
#[derive(Clone, Debug, PartialEq)]
pub struct Observability {
    /// Numerical rank of the window observability matrix O.
    pub rank: usize,
    /// Number of states 2n (full rank means rank = states).
    pub states: usize,
    /// P-matrix test of the window LCP matrix (6.24).
    pub p_matrix: PMatrixTest,
    /// Condition number of O.
    pub o_condition: f64,
}

/// Rank of O and P-matrix test of M̄ − Ō O† M, (6.24); errors as
/// [`DeadbeatWindow::new`].
pub fn observability(lcs: &DiscreteLcs) -> Result<Observability, String> {
    let w = DeadbeatWindow::new(lcs)?;
    Ok(Observability { rank: w.rank, states: w.states(), p_matrix: w.p_matrix.result, o_condition: w.o_condition() })
}

//! Stage 1 of §7.2: the linear parameters (D, K, force_input) and the
//! friction coefficients μ by equation-error least squares on the
//! contact-free, slipping stretches of the runs, in the weak form of
//! [`super::weak`]: for each window centre t_c and each degree of freedom i,
//!
//! (M Ā + D Ū + K Q̄ + Σ_l μ_l N_l w_l S̄_l)_i = (B F̄)_i,
//!
//! the equations of motion (5.3)/(7.1) with the Coulomb force (5.5) of a
//! slipping contact, −μN sign(w·u) along w, filtered by φ (bars). Row i is
//! used only when no constraint or friction contact acting on it (a
//! non-zero entry i of its w) was closed or sticking within the window.

use super::data::Recording;
use super::spec::Param;
use super::weak::{long_runs, window_clear, Kernel};
use crate::model::{num, Model};
use crate::transforms::sgn;
use nalgebra::{DMatrix, DVector};

/// Settings of the equation-error fit.
#[derive(Clone, Debug, PartialEq)]
pub struct LinearOptions {
    /// Kernel width 2T (s).
    pub window: f64,
    /// A gap below this (m) counts as contact.
    pub gap_tol: f64,
    /// A tangential speed below this (m/s) ...
    pub stick_speed: f64,
    /// ... for at least this long (s) counts as sticking.
    pub stick_time: f64,
}

impl Default for LinearOptions {
    fn default() -> Self {
        LinearOptions { window: 0.02, gap_tol: 1e-5, stick_speed: 5e-3, stick_time: 2e-3 }
    }
}

/// One parameter's result.
#[derive(Clone, Debug, PartialEq)]
pub struct Estimate {
    /// Which parameter.
    pub param: Param,
    /// A tied symmetric pair (both entries set).
    pub tied: bool,
    /// The template's value.
    pub template: f64,
    /// The estimate, or None when the data do not determine it.
    pub value: Option<f64>,
    /// Its standard error.
    pub std_error: Option<f64>,
    /// Why it is not determined.
    pub undetermined: Option<String>,
    /// The equation-error estimate and its standard error, when the
    /// output-error refinement replaced it.
    pub equation_error: Option<(f64, f64)>,
}

/// Result of the equation-error fit.
#[derive(Clone, Debug, PartialEq)]
pub struct LinearFit {
    /// One entry per free linear parameter.
    pub estimates: Vec<Estimate>,
    /// Equations used / available.
    pub rows_used: usize,
    /// All equations (every window centre and degree of freedom).
    pub rows_total: usize,
    /// RMS of the equation residual (N, filtered).
    pub residual_rms: f64,
    /// RMS of the filtered force balance's right-hand side (N), for scale.
    pub response_rms: f64,
}

struct Rows {
    x: Vec<Vec<f64>>,
    y: Vec<f64>,
    block: Vec<usize>,
    total: usize,
}

/// Kernel half-width in samples for a run.
pub fn half_width(opt: &LinearOptions, dt: f64) -> usize {
    ((0.5 * opt.window / dt).round() as usize).max(4)
}

fn collect_rows(model: &Model, params: &[(Param, bool)], runs: &[Recording], opt: &LinearOptions) -> Rows {
    let (n, m, s, nf) = (model.dof(), model.num_constraints(), model.num_inputs(), model.num_friction());
    // The fixed part: the template with the free parameters set to zero.
    let mut fixed = model.clone();
    for (p, tied) in params {
        p.set(&mut fixed, 0.0, *tied);
    }
    let mut rows = Rows { x: Vec::new(), y: Vec::new(), block: Vec::new(), total: 0 };
    let mut block_base = 0;
    for run in runs {
        let len = run.len();
        let f = run.f.as_ref().expect("force set before fitting");
        let kern = Kernel::new(half_width(opt, run.dt), run.dt);
        let half = kern.half;
        let small = Kernel::new((half / 5).max(2), run.dt);
        let stride = (half / 2).max(1);
        let block_len = (2 * half).div_ceil(stride) + 1;
        // Smoothed velocities (small kernel) for the slip test, the ends
        // taking the nearest value; contact is tested on the raw gaps (a
        // smoothed gap stays open through a brief impact).
        let smooth = |w: &[f64], i: usize| -> Vec<f64> {
            let mut v = vec![0.0; len];
            for c in small.half..len - small.half {
                v[c] = small.apply(w, &run.q[i], c);
            }
            for c in 0..small.half {
                v[c] = v[small.half];
                v[len - 1 - c] = v[len - 1 - small.half];
            }
            v
        };
        let us: Vec<Vec<f64>> = (0..n).map(|i| smooth(&small.w1, i)).collect();
        let proj = |w: &DVector<f64>, x: &[Vec<f64>], k: usize| (0..n).map(|i| w[i] * x[i][k]).sum::<f64>();
        let contact_clear: Vec<Vec<bool>> = model
            .constraints
            .iter()
            .map(|c| window_clear(&(0..len).map(|k| proj(&c.w, &run.q, k) + c.offset < opt.gap_tol).collect::<Vec<_>>(), half))
            .collect();
        let min_run = ((opt.stick_time / run.dt).round() as usize).max(1);
        let slip_sign: Vec<Vec<f64>> = model.friction.iter().map(|c| (0..len).map(|k| sgn(proj(&c.w, &us, k))).collect()).collect();
        let slip_clear: Vec<Vec<bool>> = model
            .friction
            .iter()
            .map(|c| {
                let slow: Vec<bool> = (0..len).map(|k| proj(&c.w, &us, k).abs() < opt.stick_speed).collect();
                window_clear(&long_runs(&slow, min_run), half)
            })
            .collect();
        let (mut qb, mut ub, mut ab, mut fb, mut sb) = (vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; s], vec![0.0; nf]);
        let mut c = half;
        let mut idx = 0;
        while c + half < len {
            for i in 0..n {
                qb[i] = kern.apply(&kern.w0, &run.q[i], c);
                ub[i] = kern.apply(&kern.w1, &run.q[i], c);
                ab[i] = kern.apply(&kern.w2, &run.q[i], c);
            }
            for r in 0..s {
                fb[r] = kern.apply(&kern.w0, &f[r], c);
            }
            for l in 0..nf {
                sb[l] = kern.apply(&kern.w0, &slip_sign[l], c);
            }
            for i in 0..n {
                rows.total += 1;
                let usable = (0..m).all(|j| model.constraints[j].w[i] == 0.0 || contact_clear[j][c])
                    && (0..nf).all(|l| model.friction[l].w[i] == 0.0 || slip_clear[l][c]);
                if !usable {
                    continue;
                }
                let mut y = 0.0;
                for j in 0..n {
                    y -= model.mass[(i, j)] * ab[j] + fixed.damping[(i, j)] * ub[j] + fixed.stiffness[(i, j)] * qb[j];
                }
                for r in 0..s {
                    y += fixed.force_input[(i, r)] * fb[r];
                }
                for (l, fc) in fixed.friction.iter().enumerate() {
                    y -= fc.mu * fc.normal_force * fc.w[i] * sb[l];
                }
                let x: Vec<f64> = params
                    .iter()
                    .map(|&(p, tied)| match p {
                        Param::Damping(a, b) => pair(i, a, b, tied, &ub),
                        Param::Stiffness(a, b) => pair(i, a, b, tied, &qb),
                        Param::ForceInput(a, r) => {
                            if a == i {
                                -fb[r]
                            } else {
                                0.0
                            }
                        }
                        Param::Mu(l) => model.friction[l].normal_force * model.friction[l].w[i] * sb[l],
                        Param::Restitution(_) => 0.0,
                    })
                    .collect();
                rows.x.push(x);
                rows.y.push(y);
                rows.block.push(block_base + idx / block_len);
            }
            c += stride;
            idx += 1;
        }
        block_base += idx / block_len + 1;
    }
    rows
}

/// Coefficient of matrix entry (a, b) (and (b, a) when tied) in row i of
/// (matrix · v).
fn pair(i: usize, a: usize, b: usize, tied: bool, v: &[f64]) -> f64 {
    let mut x = 0.0;
    if i == a {
        x += v[b];
    }
    if tied && i == b {
        x += v[a];
    }
    x
}

/// The equation-error fit of `params` (the linear ones) over `runs`.
pub fn fit_linear(model: &Model, params: &[(Param, bool)], runs: &[Recording], opt: &LinearOptions) -> LinearFit {
    let rows = collect_rows(model, params, runs, opt);
    let np = params.len();
    let mut est: Vec<Estimate> = params
        .iter()
        .map(|&(param, tied)| Estimate { param, tied, template: param.get(model), value: None, std_error: None, undetermined: None, equation_error: None })
        .collect();
    let mut h = DMatrix::<f64>::zeros(np, np);
    let mut b = DVector::<f64>::zeros(np);
    for (x, &y) in rows.x.iter().zip(&rows.y) {
        for p in 0..np {
            b[p] += x[p] * y;
            for q in 0..np {
                h[(p, q)] += x[p] * x[q];
            }
        }
    }
    let mut active: Vec<usize> = Vec::new();
    for p in 0..np {
        if h[(p, p)] > 0.0 && h[(p, p)].is_finite() {
            active.push(p);
        } else {
            est[p].undetermined = Some("no usable sample: every equation it enters was in contact or sticking (or the motion it multiplies is zero)".into());
        }
    }
    // Drop parameters the data cannot separate (near-null directions of
    // the column-scaled normal matrix), one at a time.
    loop {
        if active.is_empty() {
            break;
        }
        let k = active.len();
        let sc: Vec<f64> = active.iter().map(|&p| h[(p, p)].sqrt()).collect();
        let hn = DMatrix::from_fn(k, k, |a, c| h[(active[a], active[c])] / (sc[a] * sc[c]));
        let eig = match crate::linalg::bounded_symmetric_eigen(&hn) {
            Ok(e) => e,
            Err(why) => {
                for &p in &active {
                    est[p].undetermined = Some(format!("the normal equations could not be analysed ({})", why));
                }
                active.clear();
                break;
            }
        };
        let (imin, lmin) = eig.eigenvalues.iter().enumerate().fold((0, f64::INFINITY), |acc, (i, &l)| if l < acc.1 { (i, l) } else { acc });
        if lmin > 1e-9 {
            break;
        }
        let v = eig.eigenvectors.column(imin);
        let worst = (0..k).max_by(|&a, &c| v[a].abs().total_cmp(&v[c].abs())).expect("non-empty");
        let partners: Vec<String> = (0..k).filter(|&a| a != worst && v[a].abs() > 0.2).map(|a| est[active[a]].param.name()).collect();
        est[active[worst]].undetermined = Some(if partners.is_empty() {
            "the data carry no information on it".into()
        } else {
            format!("not separable from {} in these data", partners.join(", "))
        });
        active.remove(worst);
    }
    let k = active.len();
    let ha = DMatrix::from_fn(k, k, |a, c| h[(active[a], active[c])]);
    let ba = DVector::from_fn(k, |a, _| b[active[a]]);
    let theta = ha.clone().cholesky().map(|ch| ch.solve(&ba)).unwrap_or_else(|| DVector::zeros(k));
    // Residuals (undetermined parameters at zero contribution: they are
    // reported, and no model is written).
    let mut sse = 0.0;
    let mut yy = 0.0;
    let nblocks = rows.block.last().map_or(0, |&b| b + 1);
    let mut g = vec![DVector::<f64>::zeros(k); nblocks];
    for ((x, &y), &blk) in rows.x.iter().zip(&rows.y).zip(&rows.block) {
        let e = y - (0..k).map(|a| x[active[a]] * theta[a]).sum::<f64>();
        sse += e * e;
        yy += y * y;
        for a in 0..k {
            g[blk][a] += x[active[a]] * e;
        }
    }
    // Sandwich covariance with blocks as long as a window: neighbouring
    // window centres share samples, so their errors are correlated.
    let mut meat = DMatrix::<f64>::zeros(k, k);
    for gb in &g {
        meat += gb * gb.transpose();
    }
    let hinv = ha.try_inverse().unwrap_or_else(|| DMatrix::zeros(k, k));
    let cov = &hinv * meat * &hinv;
    for (a, &p) in active.iter().enumerate() {
        let (x, se) = (theta[a], cov[(a, a)].max(0.0).sqrt());
        if se <= 0.5 * x.abs() {
            est[p].value = Some(x);
            est[p].std_error = Some(se);
        } else {
            est[p].undetermined = Some(format!("its standard error {} exceeds half the fitted value {}", num(se), num(x)));
        }
    }
    let used = rows.y.len().max(1) as f64;
    LinearFit { estimates: est, rows_used: rows.y.len(), rows_total: rows.total, residual_rms: (sse / used).sqrt(), response_rms: (yy / used).sqrt() }
}

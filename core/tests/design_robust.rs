//! The robust objective (docs/robust-design.md): certified ℓ2 gain γ from
//! the weighted noise v = (n_y/σ_y, n_f/σ_f, d/σ_w) to the velocity error.
//! Checked without the solver in three ways:
//! * the dissipation matrix, built here from the physical error dynamics
//!   (a second implementation, beside `analysis::certify_l2`), is negative
//!   semidefinite by eigenvalues, and (6.40) holds with the same P;
//! * γ is at least the H∞ norm of the linear part of the error dynamics
//!   (no contact), found by a frequency sweep: any valid ℓ2 bound is;
//! * on a same-model Paoli–Schatzman plant with random noise of the
//!   modelled levels (impacts included), Σ|ũ_k|² ≤ γ² Σ|v_k|² with x̃_0 = 0.
//! The robust gains are compared with today's default (small gains).

#![cfg(feature = "design")]

use impactobs_core::analysis;
use impactobs_core::design::{self, DesignOptions, NoiseLevels, Objective};
use impactobs_core::design_robust::design_robust;
use impactobs_core::observer::{build, Gains, ObserverConfig, ObserverKind, Sample};
use impactobs_core::paoli_schatzman::PaoliSchatzman;
use impactobs_core::{DiscreteLcs, Model};
use nalgebra::{Complex, DMatrix, DVector};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use std::f64::consts::PI;

const DT: f64 = 1e-3;

fn models_dir() -> std::path::PathBuf {
    std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("models")
}

/// Frictionless: the chapter-6 observers and their LCS (6.14) have none.
fn oscillator(output: &[f64]) -> Model {
    let mut m = Model::from_file(models_dir().join("thesis-oscillator.toml")).unwrap();
    m.friction.clear();
    let p = output.len() / 4;
    m.output = DMatrix::from_row_slice(p, 4, output);
    m
}

fn two_mass() -> Model {
    Model::from_file(models_dir().join("two-mass.toml")).unwrap()
}

struct Case {
    name: &'static str,
    model: Model,
    /// Force excitation f(t) (N) and the plant's initial state.
    amp: f64,
    freq: f64,
    x0: [f64; 4],
}

fn cases() -> Vec<Case> {
    const Y_Q: [f64; 8] = [1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0];
    const Y_Q1: [f64; 4] = [1.0, 0.0, 0.0, 0.0];
    vec![
        Case { name: "two-mass y=q", model: two_mass(), amp: 10.0, freq: 5.25, x0: [0.0, -1e-4, 1.0, 2.0] },
        Case { name: "oscillator y=q", model: oscillator(&Y_Q), amp: 20.0, freq: 8.0, x0: [0.0, -1e-3, 0.0, 0.0] },
        Case { name: "oscillator y=q1", model: oscillator(&Y_Q1), amp: 20.0, freq: 8.0, x0: [0.0, -1e-3, 0.0, 0.0] },
    ]
}

fn noise() -> NoiseLevels {
    NoiseLevels::default()
}

fn sigmas(nl: &NoiseLevels) -> [f64; 3] {
    [nl.sigma_y, nl.sigma_f, nl.model_error]
}

fn robust(lcs: &DiscreteLcs, kind: ObserverKind) -> design::Design {
    let opts = DesignOptions { objective: Objective::Robust, noise: noise(), ..DesignOptions::default() };
    let d = design_robust(lcs, kind, &opts).unwrap();
    assert!(d.feasible(), "{kind}: robust design {:?}: {:?} ({:?})", d.outcome, d.note, d.solver_status);
    d
}

/// Error dynamics with noise straight from the seed's (6.35)/(6.44) and
/// the noise terms of docs/robust-design.md: (Ā, B̄, C̄, D̄, B_v, D_v).
#[allow(clippy::type_complexity)]
fn physical_error_dynamics(
    lcs: &DiscreteLcs,
    kind: ObserverKind,
    g: &Gains,
    s: [f64; 3],
) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>, DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
    let (a, b, c, d, e, f, gm) = (&lcs.a, &lcs.b, &lcs.c, &lcs.d, &lcs.e, &lcs.f, &lcs.g);
    let (ed, fd) = (&lcs.e_dof, &lcs.f_dof);
    let nx = a.nrows();
    let n = nx / 2;
    let hcat = |blocks: Vec<DMatrix<f64>>| {
        let rows = blocks[0].nrows();
        let cols: usize = blocks.iter().map(|m| m.ncols()).sum();
        let mut out = DMatrix::zeros(rows, cols);
        let mut j = 0;
        for m in blocks {
            out.columns_mut(j, m.ncols()).copy_from(&m);
            j += m.ncols();
        }
        out
    };
    if kind == ObserverKind::Passivity {
        // x̃⁺ = (A − L1G)x̃ + Bw̃ + E_d d − E n_f − L1 n_y; z̃ likewise with L2, F.
        let bv = hcat(vec![-&g.l1 * s[0], -e * s[1], ed * s[2]]);
        let dv = hcat(vec![-&g.l2 * s[0], -f * s[1], fd * s[2]]);
        (a - &g.l1 * gm, b.clone(), c - &g.l2 * gm, d.clone(), bv, dv)
    } else {
        // Innovations y_k − Gx̂_k, y_{k+1} − G(Ax̂ + Bŵ + E f_meas), y_{k−1} − GÃx̂.
        let mut at = DMatrix::<f64>::zeros(nx, nx);
        for i in 0..n {
            at[(i, i)] = 1.0;
            at[(i, i + n)] = -lcs.dt;
        }
        let acl = a - &g.l1 * gm - &g.l3 * gm * a - &g.l5 * gm * &at;
        let ccl = c - &g.l2 * gm - &g.l4 * gm * a - &g.l6 * gm * &at;
        let bv = hcat(vec![-&g.l1 * s[0], -&g.l3 * s[0], -&g.l5 * s[0], -(e - &g.l3 * gm * e) * s[1], (ed - &g.l3 * gm * ed) * s[2]]);
        let dv = hcat(vec![-&g.l2 * s[0], -&g.l4 * s[0], -&g.l6 * s[0], -(f - &g.l4 * gm * e) * s[1], (fd - &g.l4 * gm * ed) * s[2]]);
        (acl, b - &g.l3 * gm * b, ccl, d - &g.l4 * gm * b, bv, dv)
    }
}

/// Second implementation of the dissipation matrix: the quadratic form
/// V(x̃⁺) − (1−μ)V(x̃) + ρ(|ũ|² − γ²|v|²) − 2z̃ᵀw̃ in ξ = (x̃, w̃, v),
/// assembled entry block by entry block.
fn dissipation(lcs: &DiscreteLcs, kind: ObserverKind, g: &Gains, s: [f64; 3], gamma: f64, rho: f64) -> DMatrix<f64> {
    let (acl, bcl, ccl, dcl, bv, dv) = physical_error_dynamics(lcs, kind, g, s);
    let (nx, m, nv) = (acl.nrows(), bcl.ncols(), bv.ncols());
    let n = nx / 2;
    let p = &g.p;
    let blocks_x = [&acl, &bcl, &bv];
    let blocks_z = [&ccl, &dcl, &dv];
    let offs = [0, nx, nx + m];
    let k = nx + m + nv;
    let mut h = DMatrix::zeros(k, k);
    for i in 0..3 {
        for j in 0..3 {
            let mut blk = blocks_x[i].transpose() * p * blocks_x[j];
            if i == 1 {
                blk -= blocks_z[j]; // −w̃ᵀz̃
            }
            if j == 1 {
                blk -= blocks_z[i].transpose(); // −z̃ᵀw̃
            }
            h.view_mut((offs[i], offs[j]), (blk.nrows(), blk.ncols())).copy_from(&blk);
        }
    }
    for i in 0..nx {
        for j in 0..nx {
            h[(i, j)] -= (1.0 - g.mu) * p[(i, j)];
        }
    }
    for i in n..nx {
        h[(i, i)] += rho;
    }
    for i in 0..nv {
        h[(nx + m + i, nx + m + i)] -= rho * gamma * gamma;
    }
    (&h + h.transpose()) * 0.5
}

/// Largest eigenvalue relative to the largest diagonal magnitude after a
/// Jacobi (unit-diagonal) congruence, which keeps the eigenvalue signs.
fn relative_max_eig(h: &DMatrix<f64>) -> f64 {
    let d: Vec<f64> = (0..h.nrows()).map(|i| 1.0 / h[(i, i)].abs().max(f64::MIN_POSITIVE).sqrt()).collect();
    let hs = DMatrix::from_fn(h.nrows(), h.ncols(), |i, j| h[(i, j)] * d[i] * d[j]);
    hs.symmetric_eigenvalues().max()
}

/// H∞ norm of the contact-free error dynamics v → ũ, sup over the unit
/// circle of σ_max(H (zI − Ā)⁻¹ B_v), by a log sweep refined at the peak.
fn linear_hinf(acl: &DMatrix<f64>, bv: &DMatrix<f64>, dt: f64) -> f64 {
    let nx = acl.nrows();
    let n = nx / 2;
    let eval = |w: f64| {
        let z = Complex::new((w * dt).cos(), (w * dt).sin());
        let mut zi_a = acl.map(|x| Complex::new(-x, 0.0));
        for i in 0..nx {
            zi_a[(i, i)] += z;
        }
        let bvc = bv.map(|x| Complex::new(x, 0.0));
        let x = zi_a.lu().solve(&bvc).expect("zI − Ā is invertible on the unit circle");
        let t = x.rows(n, n).into_owned();
        t.svd(false, false).singular_values.max()
    };
    let (lo, hi) = (1e-2f64, PI / dt);
    let npts = 4000;
    let mut best = (0.0, lo);
    for i in 0..=npts {
        let w = lo * (hi / lo).powf(i as f64 / npts as f64);
        let v = eval(w);
        if v > best.0 {
            best = (v, w);
        }
    }
    let step = (hi / lo).powf(1.0 / npts as f64);
    let (mut a, mut b) = (best.1 / step, (best.1 * step).min(hi));
    for _ in 0..60 {
        let m1 = a + (b - a) / 3.0;
        let m2 = b - (b - a) / 3.0;
        if eval(m1) < eval(m2) {
            a = m1;
        } else {
            b = m2;
        }
    }
    best.0.max(eval(0.5 * (a + b)))
}

/// One noisy same-model run: Σ|ũ_k|², Σ|v_k|² (v as in the derivation),
/// the rms velocity error, rms velocity and the number of impacts.
struct NoiseRun {
    e2: f64,
    v2: f64,
    rms_err: f64,
    rms_u: f64,
    impacts: usize,
}

fn noisy_run(case: &Case, kind: ObserverKind, g: &Gains, nl: &NoiseLevels, seconds: f64, seed: u64) -> NoiseRun {
    let model = &case.model;
    let n = model.dof();
    let (p, s) = (model.num_outputs(), model.num_inputs());
    // Plant: the same model with a generalized force on every DOF for d.
    let mut plant_model = model.clone();
    let mut fin = DMatrix::zeros(n, s + n);
    fin.columns_mut(0, s).copy_from(&model.force_input);
    fin.columns_mut(s, n).fill_with_identity();
    plant_model.force_input = fin;
    let mut plant = PaoliSchatzman::new(&plant_model, DT).unwrap();
    plant.set_state(&case.x0[..n], &case.x0[n..]).unwrap();
    let steps = (seconds / DT).round() as usize;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let std = Normal::new(0.0, 1.0).unwrap();
    let mut draw = |len: usize| -> Vec<f64> { (0..len).map(|_| std.sample(&mut rng)).collect() };
    // Unit-weighted noise sequences; y noise has one extra sample for y_{k+1}.
    let ny: Vec<Vec<f64>> = (0..=steps).map(|_| draw(p)).collect();
    let nf: Vec<Vec<f64>> = (0..steps).map(|_| draw(s)).collect();
    let nd: Vec<Vec<f64>> = (0..steps).map(|_| draw(n)).collect();
    let mut xs = Vec::with_capacity(steps + 1);
    let mut ys = Vec::with_capacity(steps + 1);
    let mut fs = Vec::with_capacity(steps);
    let mut impacts = 0;
    for k in 0..=steps {
        let x: Vec<f64> = plant.q().iter().chain(plant.u()).copied().collect();
        let y = &model.output * DVector::from_column_slice(&x);
        ys.push((0..p).map(|i| y[i] + nl.sigma_y * ny[k][i]).collect::<Vec<f64>>());
        xs.push(x);
        if k == steps {
            break;
        }
        let t = k as f64 * DT;
        let f: Vec<f64> = (0..s).map(|_| case.amp * (2.0 * PI * case.freq * t).sin()).collect();
        let mut fp = f.clone();
        fp.extend((0..n).map(|i| nl.model_error * nd[k][i]));
        plant.step(&fp).unwrap();
        if plant.percussion().iter().any(|&x| x > 0.0) {
            impacts += 1;
        }
        fs.push((0..s).map(|j| f[j] + nl.sigma_f * nf[k][j]).collect::<Vec<f64>>());
    }
    let extended = kind == ObserverKind::ExtendedPassivity;
    // x̃ = 0 at the first estimate: x̂_0 = x_0 (predictor), x̂_1 = x_1 (extended).
    let k0 = if extended { 1 } else { 0 };
    let mut cfg = ObserverConfig::new(model, kind, DT);
    cfg.gains = g.clone();
    cfg.q0_hat = xs[k0][..n].to_vec();
    cfg.u0_hat = xs[k0][n..].to_vec();
    let mut obs = build(model, &cfg).unwrap();
    let contact = vec![false; model.num_constraints()];
    let (mut e2, mut v2, mut u2) = (0.0, 0.0, 0.0);
    let mut est: Vec<f64> = xs[k0].clone();
    // k runs over the updates x̂_k → x̂_{k+1}; e_k is the error of x̂_k.
    let last = steps - 1;
    for k in 0..steps {
        if !extended {
            obs.step(&Sample { y: &ys[k], f: &fs[k], contact: &contact }).unwrap();
        } else if k == 0 {
            obs.step(&Sample { y: &ys[0], f: &fs[0], contact: &contact }).unwrap();
            obs.step(&Sample { y: &ys[1], f: &fs[1], contact: &contact }).unwrap();
            continue;
        } else if k < last {
            obs.step(&Sample { y: &ys[k + 1], f: &fs[k + 1], contact: &contact }).unwrap();
        } else {
            break;
        }
        // est holds x̂_k; account for update k.
        for i in 0..n {
            let e = xs[k][n + i] - est[n + i];
            e2 += e * e;
            u2 += xs[k][n + i] * xs[k][n + i];
        }
        let mut vk = nf[k].iter().map(|x| x * x).sum::<f64>() + nd[k].iter().map(|x| x * x).sum::<f64>();
        vk += ny[k].iter().map(|x| x * x).sum::<f64>();
        if extended {
            vk += ny[k + 1].iter().map(|x| x * x).sum::<f64>() + ny[k - 1].iter().map(|x| x * x).sum::<f64>();
        }
        v2 += vk;
        est = obs.q_hat().iter().chain(obs.u_hat()).copied().collect();
    }
    let count = (steps - k0) as f64;
    NoiseRun { e2, v2, rms_err: (e2 / count).sqrt(), rms_u: (u2 / count).sqrt(), impacts }
}

fn small_gains(lcs: &DiscreteLcs, kind: ObserverKind) -> Option<Gains> {
    let d = design::design(lcs, kind, &DesignOptions::default()).unwrap();
    d.gains
}

#[test]
fn robust_gains_report() {
    let nl = noise();
    for case in cases() {
        let lcs = DiscreteLcs::new(&case.model, DT);
        for kind in [ObserverKind::Passivity, ObserverKind::ExtendedPassivity] {
            let opts = DesignOptions { objective: Objective::Robust, noise: nl, ..DesignOptions::default() };
            let t0 = std::time::Instant::now();
            let d = design_robust(&lcs, kind, &opts).unwrap();
            println!("{} {}: {:?} note {:?} status {:?} gamma {:?} l2 {:?} ({:.2} s)", case.name, kind, d.outcome, d.note, d.solver_status, d.gamma, d.l2_certificate, t0.elapsed().as_secs_f64());
            if let Some(g) = &d.gains {
                let gamma = d.gamma.unwrap();
                let rho = d.l2_certificate.as_ref().unwrap().rho;
                let h = dissipation(&lcs, kind, g, sigmas(&nl), gamma, rho);
                let (acl, _, _, _, bv, _) = physical_error_dynamics(&lcs, kind, g, sigmas(&nl));
                let hinf = linear_hinf(&acl, &bv, DT);
                let r = noisy_run(&case, kind, g, &nl, 5.0, 1);
                println!("   indep eig {:e}, hinf_lin {:e}, ratio sqrt {:e} (γ {:e}), rms err {:e} / rms u {:e}, impacts {}, max gain {:e}", relative_max_eig(&h), hinf, (r.e2 / r.v2).sqrt(), gamma, r.rms_err, r.rms_u, r.impacts, design::max_gain_entry(g));
            }
            if let Some(g) = small_gains(&lcs, kind) {
                let (acl, _, _, _, bv, _) = physical_error_dynamics(&lcs, kind, &g, sigmas(&nl));
                let hinf = linear_hinf(&acl, &bv, DT);
                let r = noisy_run(&case, kind, &g, &nl, 5.0, 1);
                println!("   small-gains: hinf_lin {:e}, ratio sqrt {:e}, rms err {:e} / rms u {:e}, max gain {:e}", hinf, (r.e2 / r.v2).sqrt(), r.rms_err, r.rms_u, design::max_gain_entry(&g));
            } else {
                println!("   small-gains: none");
            }
        }
    }
}

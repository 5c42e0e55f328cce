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
//!
//! The robust gains are compared with today's default (small gains).


use impactobs_core::analysis;
use impactobs_design::{self as design, design_robust, DesignOptions, NoiseLevels, Objective};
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
    std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../core/models")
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

/// The levels the measured numbers of docs/robust-design.md were taken at.
fn noise() -> NoiseLevels {
    NoiseLevels { model_error: 0.1, ..NoiseLevels::default() }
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
/// circle of σ_max(H (zI − Ā)⁻¹ B_v), by a log sweep refined at the peak;
/// also the peak frequency and its input direction (unit vector).
fn linear_hinf(acl: &DMatrix<f64>, bv: &DMatrix<f64>, dt: f64) -> (f64, f64, Vec<Complex<f64>>) {
    let nx = acl.nrows();
    let n = nx / 2;
    let transfer = |w: f64| {
        let z = Complex::new((w * dt).cos(), (w * dt).sin());
        let mut zi_a = acl.map(|x| Complex::new(-x, 0.0));
        for i in 0..nx {
            zi_a[(i, i)] += z;
        }
        let bvc = bv.map(|x| Complex::new(x, 0.0));
        let x = zi_a.lu().solve(&bvc).expect("zI − Ā is invertible on the unit circle");
        x.rows(n, n).into_owned()
    };
    let eval = |w: f64| transfer(w).svd(false, false).singular_values.max();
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
    let wm = 0.5 * (a + b);
    let w = if eval(wm) >= best.0 { wm } else { best.1 };
    let svd = transfer(w).svd(false, true);
    let i = svd.singular_values.imax();
    let v_t = svd.v_t.unwrap();
    // Right singular vector = conjugate of the row of Vᴴ.
    let c: Vec<Complex<f64>> = v_t.row(i).iter().map(|x| x.conj()).collect();
    (svd.singular_values[i], w, c)
}

/// Unit-weighted disturbance sequences: y noise (steps + 1 samples, the
/// extended observer reads y_{k+1}), force noise and model error (steps).
struct Disturbance {
    ny: Vec<Vec<f64>>,
    nf: Vec<Vec<f64>>,
    nd: Vec<Vec<f64>>,
}

impl Disturbance {
    fn zero(steps: usize, (p, s, n): (usize, usize, usize)) -> Disturbance {
        Disturbance { ny: vec![vec![0.0; p]; steps + 1], nf: vec![vec![0.0; s]; steps], nd: vec![vec![0.0; n]; steps] }
    }
    fn white(steps: usize, (p, s, n): (usize, usize, usize), seed: u64) -> Disturbance {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let std = Normal::new(0.0, 1.0).unwrap();
        let mut draw = |len: usize| -> Vec<f64> { (0..len).map(|_| std.sample(&mut rng)).collect() };
        let ny = (0..=steps).map(|_| draw(p)).collect();
        let nf = (0..steps).map(|_| draw(s)).collect();
        let nd = (0..steps).map(|_| draw(n)).collect();
        Disturbance { ny, nf, nd }
    }
    /// v_k = Re(c e^{iωkΔt}) (basic observer: v_k = (n_y, n_f, d)_k).
    fn sinusoid(steps: usize, (p, s, n): (usize, usize, usize), c: &[Complex<f64>], w: f64) -> Disturbance {
        let mut d = Disturbance::zero(steps, (p, s, n));
        for k in 0..=steps {
            let ph = Complex::new(0.0, w * k as f64 * DT).exp();
            let v: Vec<f64> = c.iter().map(|ci| (ci * ph).re).collect();
            d.ny[k].copy_from_slice(&v[..p]);
            if k < steps {
                d.nf[k].copy_from_slice(&v[p..p + s]);
                d.nd[k].copy_from_slice(&v[p + s..]);
            }
        }
        d
    }
}

/// One same-model run: Σ|ũ_k|², Σ|v_k|² (v as in the derivation), the
/// errors x̃_k, the rms velocity error, rms velocity and the impacts.
struct NoiseRun {
    e2: f64,
    v2: f64,
    errors: Vec<Vec<f64>>,
    rms_err: f64,
    rms_u: f64,
    impacts: usize,
}

fn dims(model: &Model) -> (usize, usize, usize) {
    (model.num_outputs(), model.num_inputs(), model.dof())
}

/// Plant: the Paoli–Schatzman stepper on the same model, with a
/// generalized force σ_w·d_k on every DOF; the observer gets
/// y_k + σ_y n_{y,k} and f_k + σ_f n_{f,k}. Its first estimate is the true
/// state plus `offset` (x̂_0 for the predictor, x̂_1 for the extended one).
fn run(case: &Case, kind: ObserverKind, g: &Gains, nl: &NoiseLevels, dist: &Disturbance, offset: [f64; 4]) -> NoiseRun {
    let model = &case.model;
    let (p, s, n) = dims(model);
    let steps = dist.nf.len();
    let mut plant_model = model.clone();
    let mut fin = DMatrix::zeros(n, s + n);
    fin.columns_mut(0, s).copy_from(&model.force_input);
    fin.columns_mut(s, n).fill_with_identity();
    plant_model.force_input = fin;
    let mut plant = PaoliSchatzman::new(&plant_model, DT).unwrap();
    plant.set_state(&case.x0[..n], &case.x0[n..]).unwrap();
    let (mut xs, mut ys, mut fs) = (Vec::new(), Vec::new(), Vec::new());
    let mut impacts = 0;
    for k in 0..=steps {
        let x: Vec<f64> = plant.q().iter().chain(plant.u()).copied().collect();
        let y = &model.output * DVector::from_column_slice(&x);
        ys.push((0..p).map(|i| y[i] + nl.sigma_y * dist.ny[k][i]).collect::<Vec<f64>>());
        xs.push(x);
        if k == steps {
            break;
        }
        let t = k as f64 * DT;
        let f = case.amp * (2.0 * PI * case.freq * t).sin();
        let mut fp = vec![f; s];
        fp.extend((0..n).map(|i| nl.model_error * dist.nd[k][i]));
        plant.step(&fp).unwrap();
        impacts += plant.percussion().iter().any(|&x| x > 0.0) as usize;
        fs.push((0..s).map(|j| f + nl.sigma_f * dist.nf[k][j]).collect::<Vec<f64>>());
    }
    let extended = kind == ObserverKind::ExtendedPassivity;
    let k0 = if extended { 1 } else { 0 };
    let x0_hat: Vec<f64> = (0..2 * n).map(|i| xs[k0][i] + offset[i]).collect();
    let mut cfg = ObserverConfig::new(model, kind, DT);
    cfg.gains = g.clone();
    cfg.q0_hat = x0_hat[..n].to_vec();
    cfg.u0_hat = x0_hat[n..].to_vec();
    let mut obs = build(model, &cfg).unwrap();
    let contact = vec![false; model.num_constraints()];
    let sample = |k: usize| Sample { y: &ys[k], f: &fs[k], contact: &contact };
    let sq = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>();
    let (mut e2, mut v2, mut u2) = (0.0, 0.0, 0.0);
    let mut errors = Vec::new();
    let mut est = x0_hat;
    if extended {
        obs.step(&sample(0)).unwrap();
        obs.step(&sample(1)).unwrap();
    }
    // Update k forms x̂_{k+1} from x̂_k (held in `est`) with disturbance v_k.
    let last = if extended { steps - 1 } else { steps };
    for k in k0..last {
        obs.step(&sample(if extended { k + 1 } else { k })).unwrap();
        let err: Vec<f64> = (0..2 * n).map(|i| xs[k][i] - est[i]).collect();
        e2 += sq(&err[n..]);
        u2 += sq(&xs[k][n..]);
        v2 += sq(&dist.ny[k]) + sq(&dist.nf[k]) + sq(&dist.nd[k]);
        if extended {
            v2 += sq(&dist.ny[k + 1]) + sq(&dist.ny[k - 1]);
        }
        errors.push(err);
        // The scheme state (the ℓ2 bound and V are about it), not the t_k output.
        est = obs.q_hat().iter().chain(obs.scheme_u_hat()).copied().collect();
    }
    let count = errors.len() as f64;
    NoiseRun { e2, v2, errors, rms_err: (e2 / count).sqrt(), rms_u: (u2 / count).sqrt(), impacts }
}

fn small_gains(lcs: &DiscreteLcs, kind: ObserverKind) -> Option<Gains> {
    let d = design::design(lcs, kind, &DesignOptions::default()).unwrap();
    d.gains
}

/// (case, kind) pairs with certified gains; y = q1 has none for (6.34).
fn feasible_pairs() -> Vec<(Case, ObserverKind)> {
    let mut v = Vec::new();
    for case in cases() {
        for kind in [ObserverKind::Passivity, ObserverKind::ExtendedPassivity] {
            if !(case.name == "oscillator y=q1" && kind == ObserverKind::Passivity) {
                v.push((case_clone(&case), kind));
            }
        }
    }
    v
}

fn case_clone(c: &Case) -> Case {
    Case { name: c.name, model: c.model.clone(), amp: c.amp, freq: c.freq, x0: c.x0 }
}

const SECONDS: f64 = 5.0;

#[test]
fn robust_bound_is_certified_independently_of_the_solver() {
    let nl = noise();
    let s = sigmas(&nl);
    for (case, kind) in feasible_pairs() {
        let lcs = DiscreteLcs::new(&case.model, DT);
        let d = robust(&lcs, kind);
        let g = d.gains.as_ref().unwrap();
        let gamma = d.gamma.unwrap();
        let rho = d.l2_certificate.as_ref().unwrap().rho;
        // (6.40) with the same P and μ.
        let cert = analysis::certify(&lcs, kind, g);
        assert!(cert.holds, "{} {kind}: (6.40) fails: {:?}", case.name, cert.reason);
        // The dissipation inequality, second implementation.
        let h = dissipation(&lcs, kind, g, s, gamma, rho);
        let analysis_h = analysis::l2_dissipation_matrix(&lcs, kind, g, s, gamma, rho).unwrap();
        assert!((&h - &analysis_h).amax() <= 1e-9 * h.amax(), "{} {kind}: the two dissipation matrices differ", case.name);
        let eig = relative_max_eig(&h);
        println!("{} {kind}: gamma = {:.4e} m/s, rho = {:.3e}, scaled max eig {:.2e}", case.name, gamma, rho, eig);
        assert!(eig <= 1e-12, "{} {kind}: dissipation matrix has eigenvalue {eig:e}", case.name);
        // Half the bound cannot be certified (it is below the H∞ norm, see
        // the next test), and both checks say so.
        assert!(relative_max_eig(&dissipation(&lcs, kind, g, s, 0.5 * gamma, rho)) > 0.0);
        assert!(!analysis::certify_l2(&lcs, kind, g, s, 0.5 * gamma, rho).holds);
    }
}

#[test]
fn gamma_bounds_the_hinf_norm_of_the_linear_error_dynamics_tightly() {
    let nl = noise();
    for (case, kind) in feasible_pairs() {
        let lcs = DiscreteLcs::new(&case.model, DT);
        let d = robust(&lcs, kind);
        let gamma = d.gamma.unwrap();
        let (acl, _, _, _, bv, _) = physical_error_dynamics(&lcs, kind, d.gains.as_ref().unwrap(), sigmas(&nl));
        let hinf = linear_hinf(&acl, &bv, DT).0;
        println!("{} {kind}: H∞ of the contact-free error dynamics {:.4e} <= gamma {:.4e} (ratio {:.3})", case.name, hinf, gamma, hinf / gamma);
        // Without contact activity the system is linear, so any ℓ2 bound is
        // at least its H∞ norm; the LMI bound is not far above it.
        assert!(hinf <= gamma * (1.0 + 1e-9), "{} {kind}: H∞ {hinf:e} > gamma {gamma:e}", case.name);
        assert!(hinf >= 0.5 * gamma, "{} {kind}: bound more than twice the H∞ norm", case.name);
    }
}

#[test]
fn simulated_noise_energy_stays_below_gamma_squared() {
    let nl = noise();
    let steps = (SECONDS / DT) as usize;
    for (case, kind) in feasible_pairs() {
        let lcs = DiscreteLcs::new(&case.model, DT);
        let d = robust(&lcs, kind);
        let g = d.gains.as_ref().unwrap();
        let gamma = d.gamma.unwrap();
        for seed in [1u64, 2] {
            let r = run(&case, kind, g, &nl, &Disturbance::white(steps, dims(&case.model), seed), [0.0; 4]);
            let ratio = r.e2 / r.v2;
            println!(
                "{} {kind} seed {seed}: white noise sqrt(Σ|ũ|²/Σ|v|²) = {:.4e} (gamma {:.4e}, energy ratio {:.3}), {} impacts",
                case.name,
                ratio.sqrt(),
                gamma,
                ratio / (gamma * gamma),
                r.impacts
            );
            assert!(r.impacts > 20, "{}: the run must have impacts", case.name);
            assert!(ratio <= gamma * gamma, "{} {kind}: energy ratio {ratio:e} above gamma² {:e}", case.name, gamma * gamma);
            // White noise spreads over all frequencies, so it gets a few
            // per cent of γ²: a bound 10× too large would fail here.
            assert!(ratio >= 0.02 * gamma * gamma, "{} {kind}: ratio {ratio:e} far below gamma²", case.name);
        }
        if kind == ObserverKind::Passivity {
            // The worst sinusoid of the linear part, with impacts still on.
            let (acl, _, _, _, bv, _) = physical_error_dynamics(&lcs, kind, g, sigmas(&nl));
            let (hinf, w, c) = linear_hinf(&acl, &bv, DT);
            let nv = c.len() as f64;
            let c: Vec<Complex<f64>> = c.iter().map(|x| x * (2.0 * nv).sqrt()).collect();
            let r = run(&case, kind, g, &nl, &Disturbance::sinusoid(steps, dims(&case.model), &c, w), [0.0; 4]);
            let ratio = r.e2 / r.v2;
            println!(
                "{} {kind}: worst sinusoid at {:.1} Hz: sqrt ratio {:.4e} (H∞ {:.4e}, gamma {:.4e}, energy ratio {:.3}), {} impacts",
                case.name,
                w / (2.0 * PI),
                ratio.sqrt(),
                hinf,
                gamma,
                ratio / (gamma * gamma),
                r.impacts
            );
            assert!(r.impacts > 20);
            assert!(ratio <= gamma * gamma, "{} {kind}: worst-case ratio {ratio:e} above gamma²", case.name);
            assert!(ratio >= 0.25 * gamma * gamma, "{} {kind}: worst-case ratio {ratio:e} not a sizeable part of gamma²", case.name);
        }
    }
}

#[test]
fn noise_free_same_model_error_converges_with_v_non_increasing() {
    let nl = noise();
    let steps = (2.0 / DT) as usize;
    for (case, kind) in feasible_pairs() {
        let lcs = DiscreteLcs::new(&case.model, DT);
        let d = robust(&lcs, kind);
        let g = d.gains.as_ref().unwrap();
        let offset = [1e-3, -2e-3, 0.1, -0.2];
        let r = run(&case, kind, g, &nl, &Disturbance::zero(steps, dims(&case.model)), offset);
        let v = |e: &[f64]| {
            let x = DVector::from_column_slice(e);
            (x.transpose() * &g.p * &x)[(0, 0)]
        };
        let v0 = v(&r.errors[0]);
        for k in 1..r.errors.len() {
            let (a, b) = (v(&r.errors[k - 1]), v(&r.errors[k]));
            assert!(b <= a * (1.0 - g.mu) + 1e-12 * v0, "{} {kind}: V rose at step {k}: {a:e} -> {b:e}", case.name);
        }
        let last = r.errors.last().unwrap();
        let eu = last[2].abs().max(last[3].abs());
        println!("{} {kind}: V {:.3e} -> {:.3e}, final |ũ| {:.2e}, {} impacts", case.name, v0, v(last), eu, r.impacts);
        assert!(r.impacts > 5);
        assert!(v(last) <= 1e-12 * v0 && eu < 1e-8, "{} {kind}: error did not converge", case.name);
    }
}

#[test]
fn robust_gains_amplify_noise_far_less_than_small_gains() {
    let nl = noise();
    let steps = (SECONDS / DT) as usize;
    println!("case | observer | γ robust | H∞ robust | H∞ small-gains | rms ũ robust | rms ũ small-gains | rms u | max gain robust | small");
    for (case, kind) in feasible_pairs() {
        let lcs = DiscreteLcs::new(&case.model, DT);
        let d = robust(&lcs, kind);
        let gr = d.gains.as_ref().unwrap();
        let gamma = d.gamma.unwrap();
        let gs = small_gains(&lcs, kind).expect("small-gains design is feasible where the robust one is");
        let hinf = |g: &Gains| {
            let (acl, _, _, _, bv, _) = physical_error_dynamics(&lcs, kind, g, sigmas(&nl));
            linear_hinf(&acl, &bv, DT).0
        };
        let dist = Disturbance::white(steps, dims(&case.model), 7);
        let rr = run(&case, kind, gr, &nl, &dist, [0.0; 4]);
        let rs = run(&case, kind, &gs, &nl, &dist, [0.0; 4]);
        let (hr, hs) = (hinf(gr), hinf(&gs));
        println!(
            "{} | {kind} | {:.3e} | {:.3e} | {:.3e} | {:.3e} | {:.3e} | {:.3e} | {:.2e} | {:.2e}",
            case.name,
            gamma,
            hr,
            hs,
            rr.rms_err,
            rs.rms_err,
            rr.rms_u,
            design::max_gain_entry(gr),
            design::max_gain_entry(&gs)
        );
        // The certified bound is below the small gains' worst-case gain
        // (their H∞ norm is a lower bound on it).
        assert!(gamma < hs, "{} {kind}: gamma {gamma:e} not below the small gains' H∞ {hs:e}", case.name);
        if case.name != "oscillator y=q1" {
            assert!(10.0 * gamma < hs, "{} {kind}: robust gain not 10× smaller", case.name);
            assert!(2.0 * rr.rms_err < rs.rms_err, "{} {kind}: rms velocity error not halved", case.name);
        }
    }
}

#[test]
fn position_q1_has_no_certified_basic_observer_and_bad_options_are_refused() {
    const Y_Q1: [f64; 4] = [1.0, 0.0, 0.0, 0.0];
    let lcs = DiscreteLcs::new(&oscillator(&Y_Q1), DT);
    let opts = DesignOptions { objective: Objective::Robust, ..DesignOptions::default() };
    let d = design_robust(&lcs, ObserverKind::Passivity, &opts).unwrap();
    assert!(!d.feasible() && d.gains.is_none() && d.gamma.is_none());
    assert_eq!(d.outcome, design::Outcome::Infeasible, "{:?}", d.note);
    // design() dispatches the robust objective.
    let lcs = DiscreteLcs::new(&two_mass(), DT);
    let via = design::design(&lcs, ObserverKind::Passivity, &opts).unwrap();
    assert!(via.feasible() && via.gamma.is_some());
    let zero = DesignOptions { noise: NoiseLevels { sigma_y: 0.0, sigma_f: 0.0, model_error: 0.0 }, ..opts };
    assert!(matches!(design_robust(&lcs, ObserverKind::Passivity, &zero), Err(design::DesignError::Invalid(_))));
    let neg = DesignOptions { noise: NoiseLevels { sigma_y: -1.0, ..NoiseLevels::default() }, ..opts };
    assert!(design_robust(&lcs, ObserverKind::Passivity, &neg).is_err());
    assert!(design_robust(&lcs, ObserverKind::Deadbeat, &opts).is_err());
    // The model-error channels are (6.10)/(6.13) with force_input = I.
    let mut all_dof = two_mass();
    all_dof.force_input = DMatrix::identity(2, 2);
    let full = DiscreteLcs::new(&all_dof, DT);
    assert!((&full.e - &lcs.e_dof).amax() <= 1e-15 && (&full.f - &lcs.f_dof).amax() <= 1e-15);
    assert!((&lcs.e_dof * &two_mass().force_input - &lcs.e).amax() <= 1e-15);
    // certify_l2 refuses nonsense without panicking.
    let g = via.gains.unwrap();
    let s = sigmas(&NoiseLevels::default());
    assert!(!analysis::certify_l2(&lcs, ObserverKind::Passivity, &g, s, f64::NAN, 1.0).holds);
    assert!(!analysis::certify_l2(&lcs, ObserverKind::Passivity, &g, s, 1.0, -1.0).holds);
    assert!(!analysis::certify_l2(&lcs, ObserverKind::ExtendedPassivity, &g, s, 1.0, 1.0).holds);
}

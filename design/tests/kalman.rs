//! Kalman gains for the passivity-type observers (`impactobs_core::kalman`,
//! `design::Objective::Kalman`):
//! * the DARE solution against an independent computation (the Riccati
//!   recursion of the time-varying Kalman filter iterated to its fixed
//!   point) and its residual, on the chapter-7 oscillator;
//! * on a same-model, noise-free plant (the Paoli–Schatzman stepper at the
//!   observer's Δt, frictionless), both observers with Kalman gains drive a
//!   wrong initial estimate to the exact state, across impacts, with y = q
//!   and y = q1;
//! * the `certified` flag of the design agrees with `analysis::certify` on
//!   the returned P (or its absence), and the observer runs uncertified
//!   gains as such but still refuses an LCP that is not uniquely solvable.


use impactobs_core::analysis;
use impactobs_design::{self as design, DesignOptions, NoiseLevels, Objective};
use impactobs_core::kalman::{self, dare_residual, noise_covariances};
use impactobs_core::observer::passivity::PassivityObserver;
use impactobs_core::observer::{Observer, ObserverConfig, ObserverError, ObserverKind, Sample};
use impactobs_core::paoli_schatzman::PaoliSchatzman;
use impactobs_core::{DiscreteLcs, Model};
use nalgebra::{DMatrix, DVector};
use std::f64::consts::PI;

fn q1_only(model: &Model) -> Model {
    let mut m = model.clone();
    let n = m.dof();
    m.output = DMatrix::from_fn(1, 2 * n, |_, j| if j == 0 { 1.0 } else { 0.0 });
    m
}

fn oscillator_frictionless() -> Model {
    let mut m = Model::thesis_oscillator();
    m.friction.clear();
    m
}

fn kalman_opts() -> DesignOptions {
    DesignOptions { objective: Objective::Kalman, ..DesignOptions::default() }
}

/// The time-varying Kalman recursion Σ⁺ = AΣAᵀ − AΣGᵀ(GΣGᵀ+R)⁻¹GΣAᵀ + Q
/// from Σ = Q, iterated until it stops changing: the DARE's stabilising
/// solution, computed without doubling.
fn riccati_fixed_point(a: &DMatrix<f64>, g: &DMatrix<f64>, q: &DMatrix<f64>, r: &DMatrix<f64>) -> DMatrix<f64> {
    let mut s = q.clone();
    for _ in 0..2_000_000 {
        let inn = (g * &s * g.transpose() + r).try_inverse().unwrap();
        let cross = a * &s * g.transpose();
        let next = a * &s * a.transpose() - &cross * inn * cross.transpose() + q;
        let next = (&next + next.transpose()) * 0.5;
        let change = (&next - &s).norm();
        s = next;
        if change <= 1e-15 * s.norm() {
            return s;
        }
    }
    panic!("Riccati recursion did not settle");
}

#[test]
fn dare_solution_equals_the_converged_riccati_recursion_on_the_oscillator() {
    for model in [Model::thesis_oscillator(), q1_only(&Model::thesis_oscillator())] {
        for dt in [1e-3, 2e-4] {
            let lcs = DiscreteLcs::new(&model, dt);
            let noise = NoiseLevels::default();
            let kd = kalman::kalman_gains(&lcs, ObserverKind::Passivity, &noise, 1e-5).unwrap();
            let (q, r) = noise_covariances(&lcs, &noise);
            let reference = riccati_fixed_point(&lcs.a, &lcs.g, &q, &r);
            let rel = (&kd.sigma - &reference).norm() / reference.norm();
            println!("p = {}, dt = {:e}: DARE residual {:.2e}, |Σ − Σ_rec|/|Σ_rec| = {:.2e}", lcs.g.nrows(), dt, kd.residual, rel);
            assert!(kd.residual < 1e-10, "residual {:e}", kd.residual);
            assert!(dare_residual(&lcs.a, &lcs.g, &q, &r, &reference) < 1e-10);
            assert!(rel < 1e-7, "SDA and recursion differ by {:e}", rel);
            // Σ ⪰ 0 and the predictor A − A K G is stable.
            assert!(kd.sigma.clone().symmetric_eigenvalues().min() > -1e-12 * kd.sigma.norm());
            let acl = &lcs.a - &lcs.a * &kd.filter_gain * &lcs.g;
            let rho = acl.complex_eigenvalues().iter().map(|z| z.norm()).fold(0.0, f64::max);
            assert!(rho < 1.0, "spectral radius {}", rho);
        }
    }
}

/// Noise-free plant by the Paoli–Schatzman stepper; returns the states
/// x_k, samples (y_k, f_k) and the number of steps with a percussion.
fn plant(model: &Model, dt: f64, seconds: f64) -> (Vec<Vec<f64>>, Vec<(Vec<f64>, Vec<f64>)>, usize) {
    let n = model.dof();
    let mut ps = PaoliSchatzman::new(model, dt).unwrap();
    // A start that reaches the stop within the first cycle.
    let mut q0 = vec![0.0; n];
    let mut u0 = vec![0.0; n];
    q0[0] = 1e-3;
    u0[n - 1] = 0.5;
    ps.set_state(&q0, &u0).unwrap();
    let (mut xs, mut samples, mut impacts) = (Vec::new(), Vec::new(), 0);
    let steps = (seconds / dt).round() as usize;
    for k in 0..steps {
        let x: Vec<f64> = ps.q().iter().chain(ps.u()).copied().collect();
        let y = (&model.output * DVector::from_column_slice(&x)).as_slice().to_vec();
        let f = vec![20.0 * (2.0 * PI * 8.5 * k as f64 * dt).sin(); model.num_inputs()];
        ps.step(&f).unwrap();
        impacts += ps.percussion().iter().any(|&p| p > 0.0) as usize;
        xs.push(x);
        samples.push((y, f));
    }
    (xs, samples, impacts)
}

/// Runs `obs` over the samples: the largest state error over the first 5
/// steps, over the last 200, and the state's scale.
fn run_errors(obs: &mut PassivityObserver, model: &Model, xs: &[Vec<f64>], samples: &[(Vec<f64>, Vec<f64>)]) -> (f64, f64, f64) {
    let contact = vec![false; model.num_constraints()];
    let (mut e_first, mut e_last) = (0.0f64, 0.0f64);
    let scale = xs.iter().flat_map(|x| x.iter()).fold(0.0f64, |a, v| a.max(v.abs()));
    for (k, (y, f)) in samples.iter().enumerate() {
        obs.step(&Sample { y, f, contact: &contact }).unwrap();
        let j = k as i64 + obs.estimate_offset() as i64;
        if j < 1 || j as usize >= xs.len() {
            continue;
        }
        let e = xs[j as usize].iter().zip(obs.x_hat()).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        if k < 5 {
            e_first = e_first.max(e);
        }
        if k + 200 >= samples.len() {
            e_last = e_last.max(e);
        }
    }
    (e_first, e_last, scale)
}

#[test]
fn kalman_gains_converge_exactly_on_a_same_model_noise_free_plant() {
    let dt = 1e-3;
    let cases = [
        ("two-mass, y = q", Model::two_mass(None)),
        ("two-mass, y = q1", q1_only(&Model::two_mass(None))),
        ("oscillator, y = q", oscillator_frictionless()),
        ("oscillator, y = q1", q1_only(&oscillator_frictionless())),
    ];
    for (name, model) in cases {
        let (xs, samples, impacts) = plant(&model, dt, 3.0);
        assert!(impacts > 10, "{}: only {} impact steps", name, impacts);
        let lcs = DiscreteLcs::new(&model, dt);
        let n = model.dof();
        for kind in [ObserverKind::Passivity, ObserverKind::ExtendedPassivity] {
            let d = design::design(&lcs, kind, &kalman_opts()).unwrap();
            assert!(d.feasible(), "{} {}: {:?}", name, kind, d.note);
            let mut gains = d.gains.clone().unwrap();
            // Run without P either way: convergence is what the plant shows.
            gains.p = DMatrix::zeros(0, 0);
            let mut cfg = ObserverConfig::new(&model, kind, dt);
            cfg.gains = gains;
            cfg.q0_hat = vec![-2e-3; n];
            cfg.u0_hat = vec![0.3; n];
            let mut obs = PassivityObserver::new(&model, &cfg).unwrap();
            assert_eq!(obs.certified(), Some(false));
            let (e_first, e_last, scale) = run_errors(&mut obs, &model, &xs, &samples);
            println!("{} {}: initial error {:.2e}, error over the last 0.2 s {:.2e} (state scale {:.2e}, {} impact steps)", name, kind, e_first, e_last, scale, impacts);
            assert!(e_first > 1e-4, "the initial estimate must be wrong");
            assert!(e_last <= 1e-9 * scale, "{} {}: error {:e} does not vanish", name, kind, e_last);
        }
    }
}

#[test]
fn kalman_design_reports_certified_consistently_with_an_independent_check() {
    let dt = 1e-3;
    let mut seen = (0, 0);
    for model in [Model::two_mass(None), q1_only(&Model::two_mass(None)), Model::thesis_oscillator(), q1_only(&Model::thesis_oscillator())] {
        let lcs = DiscreteLcs::new(&model, dt);
        for kind in [ObserverKind::Passivity, ObserverKind::ExtendedPassivity] {
            let d = design::design(&lcs, kind, &kalman_opts()).unwrap();
            let g = d.gains.clone().unwrap();
            assert_eq!(d.objective, Objective::Kalman);
            // The gains do not depend on the certificate search.
            let kd = kalman::kalman_gains(&lcs, kind, &kalman_opts().noise, kalman_opts().mu).unwrap();
            assert_eq!((&g.l1, &g.l2, &g.l3), (&kd.gains.l1, &kd.gains.l2, &kd.gains.l3));
            if d.certified() {
                seen.0 += 1;
                let cert = analysis::certify(&lcs, kind, &g);
                assert!(cert.holds, "claimed certified but certify says {:?}", cert.reason);
                // And the observer accepts them as certified.
                let mut cfg = ObserverConfig::new(&model, kind, dt);
                cfg.gains = g;
                assert_eq!(PassivityObserver::new(&model, &cfg).unwrap().certified(), Some(true));
            } else {
                seen.1 += 1;
                assert!(g.p.is_empty(), "uncertified gains must not carry a P");
                assert!(!analysis::certify(&lcs, kind, &g).holds);
                assert!(d.note.as_deref().unwrap_or("").contains("uncertified"), "{:?}", d.note);
            }
            println!("{} outputs, {}: certified {} (t* = {:.3e}) {:?}", lcs.g.nrows(), kind, d.certified(), d.margin_t, d.note);
        }
    }
    println!("certified {}, uncertified {}", seen.0, seen.1);
}

#[test]
fn uncertified_gains_run_but_an_lcp_without_unique_solution_is_refused() {
    let dt = 1e-3;
    let model = Model::two_mass(None);
    let lcs = DiscreteLcs::new(&model, dt);
    let kd = kalman::kalman_gains(&lcs, ObserverKind::ExtendedPassivity, &NoiseLevels::default(), 1e-5).unwrap();
    let mut cfg = ObserverConfig::new(&model, ObserverKind::ExtendedPassivity, dt);
    cfg.gains = kd.gains.clone();
    assert_eq!(PassivityObserver::new(&model, &cfg).unwrap().certified(), Some(false));
    // D̄ = D − L4 G B < 0: a negative LCP matrix has several solutions or none.
    let gb = &lcs.g * &lcs.b;
    let l4 = &lcs.d * gb.clone().pseudo_inverse(1e-15).unwrap() * 2.0;
    cfg.gains.l4 = l4;
    match PassivityObserver::new(&model, &cfg) {
        Err(ObserverError::Config(msg)) => assert!(msg.contains("P-matrix"), "{}", msg),
        other => panic!("accepted: {:?}", other.map(|_| ())),
    }
    // Wrong sizes and non-finite gains stay refused without P.
    cfg.gains = kd.gains.clone();
    cfg.gains.l3 = DMatrix::zeros(3, 2);
    assert!(matches!(PassivityObserver::new(&model, &cfg), Err(ObserverError::Config(m)) if m.contains("L3")));
    cfg.gains = kd.gains;
    cfg.gains.l3[(0, 0)] = f64::NAN;
    assert!(matches!(PassivityObserver::new(&model, &cfg), Err(ObserverError::Config(m)) if m.contains("non-finite")));
}

/// The gains are the optimal ones for the noise they were designed for: on
/// the linear LCS with the stop out of reach, driven by exactly that noise
/// (seeded), the basic observer's prediction error has covariance Σ and the
/// extended observer's update error (I − K G) Σ, both entry by entry to
/// within the sampling error of 4·10⁵ steps.
#[test]
fn error_covariance_matches_the_riccati_solution_under_the_design_noise() {
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};
    let dt = 1e-3;
    let mut model = q1_only(&Model::two_mass(None));
    model.constraints[0].offset = 10.0; // never reached: the linear part alone
    let lcs = DiscreteLcs::new(&model, dt);
    let noise = NoiseLevels { sigma_y: 1e-5, sigma_f: 0.05, model_error: 0.3 };
    let n = model.dof();
    let nx = 2 * n;
    let std = Normal::new(0.0, 1.0).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    for kind in [ObserverKind::Passivity, ObserverKind::ExtendedPassivity] {
        let kd = kalman::kalman_gains(&lcs, kind, &noise, 1e-5).unwrap();
        let want = match kind {
            ObserverKind::Passivity => kd.sigma.clone(),
            _ => (DMatrix::identity(nx, nx) - &kd.filter_gain * &lcs.g) * &kd.sigma,
        };
        let mut cfg = ObserverConfig::new(&model, kind, dt);
        cfg.gains = kd.gains.clone();
        let mut obs = PassivityObserver::new(&model, &cfg).unwrap();
        let steps = 400_000;
        let burn = 5_000;
        let mut x = DVector::<f64>::zeros(nx);
        let mut xs = Vec::with_capacity(steps);
        let mut acc = DMatrix::<f64>::zeros(nx, nx);
        let mut count = 0.0;
        let contact = [false];
        for k in 0..steps {
            let f = 10.0 * (2.0 * PI * 3.0 * k as f64 * dt).sin();
            let y = &lcs.g * &x + DVector::from_fn(1, |_, _| noise.sigma_y * std.sample(&mut rng));
            let fm = [f + noise.sigma_f * std.sample(&mut rng)];
            obs.step(&Sample { y: y.as_slice(), f: &fm, contact: &contact }).unwrap();
            assert_eq!(obs.w_hat()[0], 0.0);
            xs.push(x.clone());
            let d = DVector::from_fn(n, |_, _| noise.model_error * std.sample(&mut rng));
            x = &lcs.a * &x + &lcs.e * f + &lcs.e_dof * d;
            // Estimate of x at index j (predictor: the next state).
            let j = k as i64 + obs.estimate_offset() as i64;
            if k >= burn && j >= 0 {
                let truth = if (j as usize) < xs.len() { xs[j as usize].clone() } else { x.clone() };
                let e = truth - DVector::from_column_slice(obs.x_hat());
                acc += &e * e.transpose();
                count += 1.0;
            }
        }
        let got = acc / count;
        for i in 0..nx {
            let rel = (got[(i, i)] - want[(i, i)]).abs() / want[(i, i)];
            println!("{} var x{}: simulated {:.4e}, Riccati {:.4e} ({:+.2} %)", kind, i + 1, got[(i, i)], want[(i, i)], 100.0 * rel);
            assert!(rel < 0.05, "{} x{}: {:e} vs {:e}", kind, i + 1, got[(i, i)], want[(i, i)]);
        }
    }
}

/// With friction: Kalman gains designed on the LCS with the model's Coulomb
/// contacts (`design_for_model`, L2 with a row per friction channel) predict
/// with the plant's own friction, so on the same-model Paoli–Schatzman
/// plant (stick and slip, impacts) the error vanishes too, with y = q and
/// with y = q1.
#[test]
fn friction_aware_kalman_gains_converge_exactly_on_a_plant_with_friction() {
    let dt = 1e-3;
    let two_mass_friction = Model::from_toml_str(include_str!("../../core/models/two-mass-friction.toml")).unwrap();
    let cases = [
        ("two-mass + friction, y = q", two_mass_friction.clone()),
        ("two-mass + friction, y = q1", q1_only(&two_mass_friction)),
        ("oscillator, y = q", Model::thesis_oscillator()),
        ("oscillator, y = q1", q1_only(&Model::thesis_oscillator())),
    ];
    for (name, model) in cases {
        assert!(model.num_friction() > 0);
        let (xs, samples, impacts) = plant(&model, dt, 3.0);
        assert!(impacts > 10, "{}: only {} impact steps", name, impacts);
        let n = model.dof();
        for kind in [ObserverKind::Passivity, ObserverKind::ExtendedPassivity] {
            let (d, lcs) = design::design_for_model(&model, dt, kind, &kalman_opts()).unwrap();
            assert_eq!(lcs.friction(), model.num_friction(), "{name} {kind}: designed without the friction channels");
            let mut cfg = ObserverConfig::new(&model, kind, dt);
            cfg.gains = d.gains.clone().unwrap_or_else(|| panic!("{name} {kind}: {:?}", d.note));
            assert_eq!(cfg.gains.l2.nrows(), lcs.channels());
            cfg.gains.p = DMatrix::zeros(0, 0);
            cfg.q0_hat = vec![-2e-3; n];
            cfg.u0_hat = vec![0.3; n];
            let mut obs = PassivityObserver::new(&model, &cfg).unwrap();
            assert!(obs.uses_friction(), "{name} {kind}");
            let (e_first, e_last, scale) = run_errors(&mut obs, &model, &xs, &samples);
            println!("{} {}: initial error {:.2e}, last 0.2 s {:.2e} (scale {:.2e})", name, kind, e_first, e_last, scale);
            assert!(e_first > 1e-4, "the initial estimate must be wrong");
            assert!(e_last <= 1e-9 * scale, "{} {}: error {:e} does not vanish", name, kind, e_last);
        }
    }
}

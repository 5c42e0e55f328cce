//! Friction in the discrete observers of chapter 6 (docs/discrete-friction.md):
//! * the LCS with friction channels (`DiscreteLcs::with_friction`) is the
//!   plant's Paoli–Schatzman step with Coulomb friction: the plant's
//!   percussions solve the LCS's channel problem and give its next state,
//!   on random states with stick and slip;
//! * certified gains on friction LCSs (two-mass example with a friction
//!   contact on each mass's guide), re-checked by `analysis::certify`
//!   (eigenvalues, independent of the SDP solver);
//! * the thesis oscillator's basic observer cannot be certified with
//!   friction: a structural obstruction, shown without any solver;
//! * a same-model, noise-free Paoli–Schatzman plant with friction (stick,
//!   slip and impacts all present): basic and extended observers converge
//!   to the true state to round-off, V(x̃_k) non-increasing.


use impactobs_core::analysis::{self, symmetric_part_positive_definite};
use impactobs_design::{self as design, DesignOptions, Outcome};
use impactobs_core::observer::passivity::PassivityObserver;
use impactobs_core::observer::{Gains, Observer, ObserverConfig, ObserverKind, Sample};
use impactobs_core::paoli_schatzman::PaoliSchatzman;
use impactobs_core::{DiscreteLcs, Model};
use nalgebra::{DMatrix, DVector};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use std::f64::consts::PI;

/// The §6.5 two-mass oscillator with a Coulomb contact on each mass's
/// guide (directions independent of the stop's: J = [W_N W_T] has full
/// column rank only for the first contact, so the second model keeps just
/// that one).
const TWO_MASS_FRICTION: &str = include_str!("../../core/models/two-mass-friction.toml");

fn two_mass_friction(output: Option<DMatrix<f64>>) -> Model {
    let mut m = Model::from_toml_str(TWO_MASS_FRICTION).unwrap();
    if let Some(g) = output {
        m.output = g;
    }
    m
}

fn y_q1() -> DMatrix<f64> {
    DMatrix::from_row_slice(1, 4, &[1.0, 0.0, 0.0, 0.0])
}

fn state(ps: &PaoliSchatzman) -> DVector<f64> {
    DVector::from_iterator(2 * ps.dof(), ps.q().iter().chain(ps.u()).copied())
}

/// One LCS step checked against one plant step from (q, u) with input f:
/// returns (relative state mismatch, stick?, slip?, contact?).
fn lcs_vs_plant(model: &Model, lcs: &DiscreteLcs, q: &[f64], u: &[f64], f: &[f64]) -> (f64, usize, usize, bool) {
    let mut ps = PaoliSchatzman::new(model, lcs.dt).unwrap();
    ps.set_state(q, u).unwrap();
    let x = state(&ps);
    ps.step(f).unwrap();
    let x1 = state(&ps);
    let (m, nf) = (lcs.normal, lcs.friction());
    let w = DVector::from_iterator(m + nf, ps.percussion().iter().chain(ps.friction_percussion()).copied());
    let fv = DVector::from_column_slice(f);
    // (6.14a) with the plant's percussions reproduces the plant's state…
    let x_lcs = &lcs.a * &x + &lcs.b * &w + &lcs.e * &fv;
    let scale = x1.amax().max(x.amax()).max(1e-300);
    let mismatch = (&x_lcs - &x1).amax() / scale;
    // …and z = Cx + Dw + Ff + c0 satisfies the channel relations with them.
    let z = &lcs.c * &x + &lcs.d * &w + &lcs.f * &fv + &lcs.c0;
    let zscale = z.amax().max((&lcs.d * &w).amax()).max(1e-300);
    let tol = 1e-9 * zscale;
    for j in 0..m {
        assert!(w[j] >= 0.0 && z[j] >= -tol && (w[j] * z[j]).abs() <= tol * w[j].abs().max(1e-300) * 10.0 + tol * tol, "normal {j}: z {} w {}", z[j], w[j]);
    }
    // z_T is Δt·γ_{k+1} of the plant.
    let wt = model.w_friction();
    let (mut stick, mut slip) = (0, 0);
    for i in 0..nf {
        let gamma = wt.column(i).dot(&DVector::from_column_slice(ps.u()));
        assert!((z[m + i] - lcs.dt * gamma).abs() <= 1e-9 * zscale, "z_T {} vs dt·gamma {}", z[m + i], lcs.dt * gamma);
        let c = lcs.friction_bound[i];
        let p = w[m + i];
        assert!(p.abs() <= c * (1.0 + 1e-12), "friction percussion {} outside [-{c}, {c}]", p);
        if p.abs() < c * (1.0 - 1e-9) {
            assert!(z[m + i].abs() <= tol, "sticking contact {i} with z_T = {}", z[m + i]);
            stick += 1;
        } else {
            // −w ∈ c Sign(z): sliding against its velocity.
            assert!(p * z[m + i] <= tol * c, "slip: P_T {} and z_T {} not opposed", p, z[m + i]);
            slip += 1;
        }
    }
    (mismatch, stick, slip, w.rows(0, m).iter().any(|&p| p > 0.0))
}

/// The friction LCS is the plant step: random states near the stop, with
/// velocities from well below to well above the friction's hold (stick and
/// slip), on the thesis oscillator (friction on the stop's axis too) and
/// on the two-mass model.
#[test]
fn friction_lcs_reproduces_the_plant_step() {
    let mut rng = StdRng::seed_from_u64(11);
    for (name, model) in [("thesis-oscillator", Model::thesis_oscillator()), ("two-mass-friction", two_mass_friction(None))] {
        let (mut stick, mut slip, mut contact, mut worst) = (0, 0, 0, 0.0f64);
        for dt in [1e-3, 2e-4] {
            let lcs = DiscreteLcs::with_friction(&model, dt);
            assert_eq!(lcs.channels(), model.num_constraints() + model.num_friction());
            // The constraint channels are those of (6.14) bit for bit.
            let plain = DiscreteLcs::new(&model, dt);
            let m = plain.normal;
            assert_eq!(lcs.a, plain.a);
            assert_eq!(lcs.b.columns(0, m), plain.b.columns(0, m));
            assert_eq!(lcs.c.rows(0, m), plain.c.rows(0, m));
            assert_eq!(lcs.d.view((0, 0), (m, m)), plain.d.view((0, 0), (m, m)));
            // D = Δt JᵀM⁻¹J: symmetric positive semidefinite.
            assert_eq!(lcs.d, lcs.d.transpose());
            assert!(lcs.d.clone().symmetric_eigenvalues().min() >= -1e-12 * lcs.d.amax());
            for _ in 0..400 {
                let n = model.dof();
                let vs = 10f64.powf(rng.gen_range(-7.0..0.0));
                let q: Vec<f64> = (0..n).map(|_| rng.gen_range(-2e-3..1e-3)).collect();
                // The stop is g = -q2 >= 0: keep the start admissible, often on it.
                let on_stop = rng.gen_bool(0.3);
                let q: Vec<f64> = q.iter().enumerate().map(|(i, &v)| if i == 1 { if on_stop { 0.0 } else { -v.abs() * rng.gen_range(0.0..1.0) } } else { v }).collect();
                let u: Vec<f64> = (0..n).map(|_| rng.gen_range(-vs..vs)).collect();
                let f = [rng.gen_range(-3.0..3.0)];
                let (mis, st, sl, c) = lcs_vs_plant(&model, &lcs, &q, &u, &f);
                worst = worst.max(mis);
                stick += st;
                slip += sl;
                contact += c as usize;
            }
        }
        assert!(worst <= 1e-13, "{name}: LCS step differs from the plant by {worst:e} (relative)");
        assert!(stick > 50 && slip > 50 && contact > 20, "{name}: stick {stick}, slip {slip}, contact {contact}");
    }
}

/// Frictionless models: `with_friction` is `new`.
#[test]
fn without_friction_the_lcs_is_the_seeds() {
    let model = Model::two_mass(None);
    let a = DiscreteLcs::with_friction(&model, 1e-3);
    let b = DiscreteLcs::new(&model, 1e-3);
    assert_eq!(a.friction(), 0);
    assert_eq!((a.a, a.b, a.c, a.d, a.e, a.f, a.c0, a.g), (b.a, b.b, b.c, b.d, b.e, b.f, b.c0, b.g));
}

fn design_certified(lcs: &DiscreteLcs, kind: ObserverKind, what: &str) -> Gains {
    let d = design::design(lcs, kind, &DesignOptions::default()).unwrap();
    assert_eq!(d.outcome, Outcome::Feasible, "{what} {kind}: {:?} t* = {:?}", d.note, d.margin_t);
    let g = d.gains.unwrap();
    // Solver-independent re-check: (6.40)/(6.44) by eigenvalues, P ≻ 0,
    // D̄ a P-matrix with positive definite symmetric part.
    let cert = analysis::certify(lcs, kind, &g);
    assert!(cert.holds, "{what} {kind}: {:?}", cert.reason);
    assert!(cert.lcp_normal_coercive);
    let err = analysis::error_dynamics(lcs, kind, &g).unwrap();
    let m = lcs.normal;
    assert!(symmetric_part_positive_definite(&err.d_cl.view((0, 0), (m, m)).into_owned()));
    // (6.40) ⪯ 0 gives D̄ + D̄ᵀ ⪰ B̄ᵀPB̄ ⪰ 0, hence a monotone channel problem.
    let sym = &err.d_cl + err.d_cl.transpose();
    assert!(sym.clone().symmetric_eigenvalues().min() >= -1e-9 * sym.amax());
    let h = analysis::passivity_matrix(&err, &g.p, g.mu);
    assert!(analysis::scaled_max_eigenvalue(&h) <= analysis::CERT_TOL);
    assert_eq!(g.l2.nrows(), lcs.channels());
    g
}

/// Certified gains with friction channels for the two-mass model, y = q
/// (both observers) and y = q1 (extended), and a gain set certified on the
/// frictionless LCS is not a certificate for the friction LCS (the
/// dimensions differ: the check cannot silently pass).
#[test]
fn certified_gains_with_friction() {
    let dt = 1e-3;
    let lcs = DiscreteLcs::with_friction(&two_mass_friction(None), dt);
    for kind in [ObserverKind::Passivity, ObserverKind::ExtendedPassivity] {
        let g = design_certified(&lcs, kind, "two-mass-friction y = q");
        // J has full column rank here: ŵ is unique too.
        let c = analysis::certify(&lcs, kind, &g);
        assert!(c.lcp_monotone && c.lcp_p_matrix, "{kind}");
    }
    // The thesis oscillator (stop and guide friction on the same axis):
    // the extended observer is certified, with D̄ singular along J's null
    // vector (x̂_{k+1} unique, ŵ not).
    for dt in [1e-3, 2e-4] {
        let osc = DiscreteLcs::with_friction(&Model::thesis_oscillator(), dt);
        let g = design_certified(&osc, ObserverKind::ExtendedPassivity, "thesis oscillator y = q");
        assert!(!analysis::certify(&osc, ObserverKind::ExtendedPassivity, &g).lcp_p_matrix);
    }
    // With y = q1 only (case II), where the frictionless extended LMI is
    // feasible, the friction LMI is not (t* clearly positive).
    let lcs1 = DiscreteLcs::with_friction(&two_mass_friction(Some(y_q1())), dt);
    let d1 = design::design(&lcs1, ObserverKind::ExtendedPassivity, &DesignOptions::default()).unwrap();
    eprintln!("two-mass-friction y = q1, extended: {:?}, t* = {:e}", d1.outcome, d1.margin_t);
    let plain = DiscreteLcs::new(&two_mass_friction(None), dt);
    let g = design::design(&plain, ObserverKind::Passivity, &DesignOptions::default()).unwrap().gains.unwrap();
    let c = analysis::certify(&lcs, ObserverKind::Passivity, &g);
    assert!(!c.holds && c.reason.unwrap().contains("L2"));
}

/// The thesis oscillator's stop and mass 2's guide friction act along the
/// same coordinate, so J = [W_N W_T] has a null vector v (P_N and P_T,2
/// trade one for one): B v = 0 and D v = 0. Then the (w, w) block of
/// (6.40) vanishes along v, and (6.40) ⪯ 0 forces (C − L2 G)ᵀ v = 0, i.e.
/// vᵀC in the row space of G. vᵀC has a velocity part −εΔt e_2ᵀ (the
/// restitution term of ζ), which y = q cannot match: no L1, L2, P, μ
/// certify the basic observer. The extended observer's Ḡ has velocity rows.
#[test]
fn thesis_oscillator_basic_observer_has_no_friction_certificate() {
    let model = Model::thesis_oscillator();
    let dt = 1e-3;
    let lcs = DiscreteLcs::with_friction(&model, dt);
    let nc = lcs.channels();
    let svd = lcs.b.clone().svd(false, true);
    let vt = svd.v_t.unwrap();
    let smin = svd.singular_values.min();
    assert!(smin <= 1e-12 * svd.singular_values.max(), "expected a null vector of B");
    let k = (0..nc).min_by(|&a, &b| svd.singular_values[a].total_cmp(&svd.singular_values[b])).unwrap();
    let v = vt.row(k).transpose();
    assert!((&lcs.d * &v).amax() <= 1e-12 * lcs.d.amax());
    // vᵀC projected off the row space of G.
    let vc = v.transpose() * &lcs.c;
    let g = &lcs.g;
    let proj = DMatrix::<f64>::identity(4, 4) - analysis::pseudo_inverse(g).unwrap() * g;
    let resid = (&vc * &proj).amax();
    let eps = model.constraints[0].restitution;
    assert!(resid > 0.5 * eps * dt * v[0].abs(), "vᵀC off row(G): {resid:e}");
    // So the (v, v) and (x, v) entries of (6.40) at any gains: the
    // w-block is exactly B̄ᵀPB̄ − (D + Dᵀ) = 0 along v, the coupling is −(C − L2G)ᵀv;
    // for the best L2 (least squares) it stays equal to resid, and the
    // 2×2 compression [[a, b], [b, 0]] with b ≠ 0 has a positive eigenvalue.
    let mut rng = StdRng::seed_from_u64(3);
    for _ in 0..20 {
        let l1 = DMatrix::from_fn(4, 2, |_, _| rng.gen_range(-100.0..100.0));
        let l2 = DMatrix::from_fn(nc, 2, |_, _| rng.gen_range(-1.0..1.0));
        let a = DMatrix::from_fn(4, 4, |_, _| rng.gen_range(-1.0..1.0));
        let p = &a * a.transpose() + DMatrix::identity(4, 4);
        let gains = Gains { l1, l2, p, mu: 1e-5, ..Gains::default() };
        let c = analysis::certify(&lcs, ObserverKind::Passivity, &gains);
        assert!(!c.holds);
        assert!(c.max_eig > 0.0);
    }
    // The LMI agrees: no certified basic gains.
    let d = design::design(&lcs, ObserverKind::Passivity, &DesignOptions::default()).unwrap();
    assert_ne!(d.outcome, Outcome::Feasible);
}

/// A noise-free plant run with friction: states, outputs, inputs and the
/// count of sticking / sliding / impact steps.
struct Run {
    x: Vec<DVector<f64>>,
    y: Vec<Vec<f64>>,
    f: Vec<[f64; 1]>,
    stick: usize,
    slip: usize,
    impacts: usize,
}

fn simulate(model: &Model, dt: f64, steps: usize) -> Run {
    let mut ps = PaoliSchatzman::new(model, dt).unwrap();
    ps.set_state(&[0.0, -1e-4], &[0.2, 0.4]).unwrap();
    let c: Vec<f64> = model.friction.iter().map(|fc| fc.max_force() * dt).collect();
    let mut run = Run { x: vec![], y: vec![], f: vec![], stick: 0, slip: 0, impacts: 0 };
    for k in 0..steps {
        let t = k as f64 * dt;
        // Bursts of forcing with quiet gaps: impacts, sliding, and sticking
        // where the spring force stays below μN.
        let f = [if (t % 1.0) < 0.6 { 8.0 * (5.25 * 2.0 * PI * t).sin() } else { 0.0 }];
        let x = state(&ps);
        run.y.push((&model.output * &x).as_slice().to_vec());
        run.x.push(x);
        run.f.push(f);
        ps.step(&f).unwrap();
        for (i, &pt) in ps.friction_percussion().iter().enumerate() {
            if pt.abs() < c[i] * (1.0 - 1e-9) {
                run.stick += 1;
            } else {
                run.slip += 1;
            }
        }
        run.impacts += (ps.percussion()[0] > 0.0) as usize;
    }
    run.x.push(state(&ps));
    run
}

/// Same-model, noise-free plant with friction: from a wrong initial
/// estimate the observers converge to the true state to round-off, and
/// V(x̃_k) = x̃_kᵀ P x̃_k never increases (beyond round-off).
#[test]
fn observers_with_friction_converge_exactly() {
    let dt = 1e-3;
    let x0_hat = [2e-3, -3e-3, -0.5, 0.3];
    let osc = Model::thesis_oscillator();
    let tm = two_mass_friction(None);
    for (what, kind, model) in [
        ("two-mass-friction", ObserverKind::Passivity, &tm),
        ("two-mass-friction", ObserverKind::ExtendedPassivity, &tm),
        ("thesis oscillator", ObserverKind::ExtendedPassivity, &osc),
    ] {
        let model = model.clone();
        let lcs = DiscreteLcs::with_friction(&model, dt);
        let gains = design_certified(&lcs, kind, what);
        let run = simulate(&model, dt, 3000);
        assert!(run.stick > 100 && run.slip > 100 && run.impacts > 10, "{what}: stick {} slip {} impacts {}", run.stick, run.slip, run.impacts);
        let mut cfg = ObserverConfig::new(&model, kind, dt);
        cfg.gains = gains;
        cfg.q0_hat = x0_hat[..2].to_vec();
        cfg.u0_hat = x0_hat[2..].to_vec();
        let mut obs = PassivityObserver::new(&model, &cfg).unwrap();
        assert!(obs.uses_friction());
        let off = obs.estimate_offset();
        let contact = [false];
        let (qs, us) = run.x.iter().fold((0.0f64, 0.0f64), |s, x| (s.0.max(x[0].abs()).max(x[1].abs()), s.1.max(x[2].abs()).max(x[3].abs())));
        let mut v_prev = f64::INFINITY;
        let mut v0 = f64::NAN;
        let (mut first_err, mut last_err) = (0.0, 0.0);
        for k in 0..run.y.len() {
            obs.step(&Sample { y: &run.y[k], f: &run.f[k], contact: &contact }).unwrap();
            let kt = k as i64 + off as i64;
            if kind == ObserverKind::ExtendedPassivity && k < 1 {
                continue; // the start-up samples fill the buffer (x̂_1 = x̂0)
            }
            let xt = &run.x[kt as usize];
            let v = obs.lyapunov(xt.as_slice());
            if v0.is_nan() {
                v0 = v;
            }
            assert!(v <= v_prev + 1e-13 * v0, "{kind}: V rose from {v_prev:e} to {v:e} at step {k}");
            v_prev = v.min(v_prev);
            let e = obs.x_hat().iter().zip(xt.iter()).enumerate().map(|(i, (a, b))| (a - b).abs() / if i < 2 { qs } else { us }).fold(0.0, f64::max);
            if first_err == 0.0 {
                first_err = e;
            }
            last_err = e;
        }
        assert!(first_err > 1e-2, "{kind}: the start should be wrong ({first_err:e})");
        assert!(last_err < 1e-10, "{what} {kind}: final relative error {last_err:e}");
        eprintln!("{what} {kind}: stick {} slip {} impacts {}, relative error {first_err:.2e} -> {last_err:.2e}", run.stick, run.slip, run.impacts);
    }
}

/// Deadbeat (6.24)–(6.27): the window formulation with friction entries
/// (W holding the friction impulses, the box relation per entry) needs
/// M̄ − Ō O† M to be a P-matrix, and it is not, where the frictionless one
/// is (§6.5 case II, y = q1). With the friction velocity measured
/// (friction on mass 1, y = q1, O square), z_T,i = y_{i+1} − y_i for
/// i < N−1 is a function of Y alone, so those rows vanish: while mass 1
/// sticks its friction impulse absorbs the spring force that would reveal
/// mass 2, and the window cannot tell it. The observer keeps the
/// frictionless window (exact for frictionless plants only).
#[test]
fn deadbeat_window_with_friction_is_not_a_p_matrix() {
    use impactobs_core::observer::deadbeat::DeadbeatObserver;
    let dt = 1e-3;
    let model = two_mass_friction(Some(y_q1()));
    let fric = DiscreteLcs::with_friction(&model, dt);
    let w = analysis::DeadbeatWindow::new(&fric).unwrap();
    let plain = analysis::DeadbeatWindow::new(&DiscreteLcs::new(&model, dt)).unwrap();
    assert!(plain.is_observable());
    assert_eq!(w.rank, 4);
    assert!(!w.is_observable());
    let (nc, len) = (fric.channels(), w.len);
    let scale = w.lcp_matrix.amax();
    for i in 0..len - 1 {
        let row = w.lcp_matrix.row(i * nc + 1);
        assert!(row.amax() <= 1e-9 * scale, "friction row of window step {i}: {:e}", row.amax() / scale);
        // …and its right-hand side is the measured displacement Δt·u = y_{i+1} − y_i.
        let mut a = DVector::zeros(len);
        a[i + 1] = 1.0;
        a[i] = -1.0;
        assert!((w.lcp_y.row(i * nc + 1) - a.transpose()).amax() <= 1e-8);
    }
    // The thesis oscillator: not with y = q either.
    let osc = DiscreteLcs::with_friction(&Model::thesis_oscillator(), dt);
    assert!(!analysis::DeadbeatWindow::new(&osc).unwrap().is_observable());
    // The observer runs the frictionless window (6.24) where that is observable.
    let cfg = ObserverConfig::new(&model, ObserverKind::Deadbeat, dt);
    assert!(DeadbeatObserver::new(&model, &cfg).is_ok());
}

/// Saved state with friction (it holds the contact solver's guess): a
/// restored observer repeats the original bit for bit; the state of the
/// frictionless observer of the same model is refused (other LCS).
#[test]
fn friction_observer_state_round_trip() {
    let dt = 1e-3;
    let model = two_mass_friction(None);
    let run = simulate(&model, dt, 1200);
    let kind = ObserverKind::ExtendedPassivity;
    let mut cfg = ObserverConfig::new(&model, kind, dt);
    cfg.gains = design_certified(&DiscreteLcs::with_friction(&model, dt), kind, "two-mass-friction");
    let contact = [false];
    let sample = |k: usize| Sample { y: &run.y[k], f: &run.f[k], contact: &contact };
    let mut a = PassivityObserver::new(&model, &cfg).unwrap();
    for k in 0..700 {
        a.step(&sample(k)).unwrap();
    }
    let mut bytes = Vec::new();
    a.save_state(&mut bytes);
    let mut b = PassivityObserver::new(&model, &cfg).unwrap();
    b.load_state(&bytes).unwrap();
    for k in 700..1200 {
        a.step(&sample(k)).unwrap();
        b.step(&sample(k)).unwrap();
        assert_eq!(a.x_hat(), b.x_hat(), "step {k}");
        assert_eq!(a.w_hat(), b.w_hat());
    }
    assert_eq!(a.w_hat().len(), 2);
    let mut plain_cfg = cfg.clone();
    plain_cfg.gains = design::design(&DiscreteLcs::new(&model, dt), kind, &DesignOptions::default()).unwrap().gains.unwrap();
    let mut plain = PassivityObserver::new(&model, &plain_cfg).unwrap();
    assert!(!plain.uses_friction());
    assert!(plain.load_state(&bytes).is_err());
}

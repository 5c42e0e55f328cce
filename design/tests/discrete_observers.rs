//! The discrete observers of chapter 6 — moving-window deadbeat
//! (6.24)–(6.27), passivity-based (6.34) and extended (6.42)–(6.45) — on
//! the §6.5 two-mass example, checked against what the theory promises:
//! with the plant simulated by the same Paoli–Schatzman scheme and Δt, no
//! noise and no model error,
//! * the deadbeat observer returns the exact state once its window is full
//!   (cases I and II, across impacts), and the open-loop LCS prediction
//!   before that;
//! * the passivity observer (case I) and the extended observer (cases I
//!   and II) drive x̃ to 0 with V(x̃_k) = x̃_kᵀ P x̃_k non-increasing
//!   (Fig. 6.2), the certificate P coming from `impactobs_design`;
//! * the extended observer (evaluated in the form (6.45) of Remark 6.7)
//!   equals an independent implementation of its defining form (6.42).
//!
//! Also: bad samples, save/load of the state, refusal of unobservable or
//! uncertified set-ups, and the Fig. 6.2 / 6.4 figures.


use impactobs_core::analysis;
use impactobs_design::{self as design, DesignOptions};
use impactobs_core::lcp::solve_lcp;
use impactobs_core::observer::deadbeat::DeadbeatObserver;
use impactobs_core::observer::passivity::PassivityObserver;
use impactobs_core::observer::{build, Gains, Observer, ObserverConfig, ObserverError, ObserverKind, Sample};
use impactobs_core::paoli_schatzman::PaoliSchatzman;
use impactobs_core::{Constraint, DiscreteLcs, Model};
use impactobs_plot::{save_png, Panel, Series};
use nalgebra::{DMatrix, DVector};
use std::f64::consts::PI;
use std::path::PathBuf;

/// Output matrices of the three cases of §6.5.
fn case_output(case: u8) -> DMatrix<f64> {
    match case {
        1 => DMatrix::from_row_slice(2, 4, &[1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0]),
        2 => DMatrix::from_row_slice(1, 4, &[1.0, 0.0, 0.0, 0.0]),
        3 => DMatrix::from_row_slice(1, 4, &[-1.0, 1.0, 0.0, 0.0]),
        _ => unreachable!(),
    }
}

/// F(t) = a sin(ωt), a = 10 N, ω = 5.25·2π rad/s (§6.5).
fn force(t: f64) -> f64 {
    10.0 * (5.25 * 2.0 * PI * t).sin()
}

/// Initial conditions of Fig. 6.4: plant x0 and observer x̂0.
const X0: [f64; 4] = [0.0, -1e-4, 1.0, 2.0];
const X0_HAT: [f64; 4] = [0.0, -1e-1, 1e-4, 1e-4];

/// A noise-free plant run: x_k, y_k = G x_k, f_k, and whether step k → k+1
/// had a percussion.
struct Run {
    x: Vec<Vec<f64>>,
    y: Vec<Vec<f64>>,
    f: Vec<Vec<f64>>,
    impact: Vec<bool>,
    /// Contact flags (unused by these observers, sized for the model).
    contact: Vec<bool>,
}

impl Run {
    fn len(&self) -> usize {
        self.x.len()
    }
    fn impacts_in(&self, r: std::ops::Range<usize>) -> usize {
        self.impact[r].iter().filter(|&&b| b).count()
    }
    fn sample(&self, k: usize) -> Sample<'_> {
        Sample { y: &self.y[k], f: &self.f[k], contact: &self.contact }
    }
    /// Largest |q_i| and |u_i| over the run (the state scales).
    fn scales(&self) -> (f64, f64) {
        let n = self.x[0].len() / 2;
        let mut s = (0.0f64, 0.0f64);
        for x in &self.x {
            for i in 0..n {
                s.0 = s.0.max(x[i].abs());
                s.1 = s.1.max(x[n + i].abs());
            }
        }
        s
    }
}

/// Plant simulated by the Paoli–Schatzman stepper (an implementation
/// independent of the LCS the observers use), f_k = `input(t_k)`.
fn simulate(model: &Model, dt: f64, x0: &[f64], steps: usize, input: impl Fn(f64) -> Vec<f64>) -> Run {
    let n = model.dof();
    let mut ps = PaoliSchatzman::new(model, dt).unwrap();
    ps.set_state(&x0[..n], &x0[n..]).unwrap();
    let g = &model.output;
    let mut run = Run { x: vec![], y: vec![], f: vec![], impact: vec![], contact: vec![false; model.num_constraints()] };
    for k in 0..steps {
        let x: Vec<f64> = ps.q().iter().chain(ps.u()).copied().collect();
        let y = (g * DVector::from_column_slice(&x)).as_slice().to_vec();
        let f = input(k as f64 * dt);
        ps.step(&f).unwrap();
        run.x.push(x);
        run.y.push(y);
        run.f.push(f);
        run.impact.push(ps.percussion().iter().any(|&p| p > 0.0));
    }
    run
}

fn two_mass_run(case: u8, dt: f64, seconds: f64) -> (Model, Run) {
    let model = Model::two_mass(Some(case_output(case)));
    let run = simulate(&model, dt, &X0, (seconds / dt).round() as usize, |t| vec![force(t)]);
    (model, run)
}

fn config(model: &Model, kind: ObserverKind, dt: f64, x0_hat: &[f64]) -> ObserverConfig {
    let n = model.dof();
    let mut cfg = ObserverConfig::new(model, kind, dt);
    cfg.q0_hat = x0_hat[..n].to_vec();
    cfg.u0_hat = x0_hat[n..].to_vec();
    cfg
}

fn designed_gains(model: &Model, kind: ObserverKind, dt: f64) -> Gains {
    let lcs = DiscreteLcs::new(model, dt);
    let d = design::design(&lcs, kind, &DesignOptions::default()).unwrap();
    assert!(d.feasible(), "{} LMI not solved at dt = {}: {:?} {:?}", kind, dt, d.outcome, d.note);
    d.gains.unwrap()
}

fn estimate(obs: &dyn Observer) -> Vec<f64> {
    obs.q_hat().iter().chain(obs.u_hat()).copied().collect()
}

/// max_i |a_i − b_i| over positions and over velocities.
fn errors(a: &[f64], b: &[f64]) -> (f64, f64) {
    let n = a.len() / 2;
    let e = |r: std::ops::Range<usize>| r.map(|i| (a[i] - b[i]).abs()).fold(0.0, f64::max);
    (e(0..n), e(n..2 * n))
}

fn out_dir() -> PathBuf {
    let d = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../out/figures");
    std::fs::create_dir_all(&d).unwrap();
    d
}

// ------------------------------------------------------------------ deadbeat

/// Relative round-off allowance of the window reconstruction: it grows
/// with cond(O) through O† of (6.23).
fn deadbeat_tolerance(model: &Model, dt: f64) -> f64 {
    let cond = analysis::DeadbeatWindow::new(&DiscreteLcs::new(model, dt)).unwrap().o_condition();
    1e3 * f64::EPSILON * cond.max(1.0)
}

#[test]
fn deadbeat_is_exact_after_its_window_in_cases_i_and_ii() {
    for case in [1u8, 2] {
        for dt in [1e-3, 1e-4] {
            let (model, run) = two_mass_run(case, dt, 0.6);
            let cond = analysis::DeadbeatWindow::new(&DiscreteLcs::new(&model, dt)).unwrap().o_condition();
            let mut obs = DeadbeatObserver::new(&model, &config(&model, ObserverKind::Deadbeat, dt, &[0.0; 4])).unwrap();
            let nwin = obs.window_len();
            assert_eq!(nwin, 4, "window of n = 2·dof samples");
            assert!(run.impacts_in(nwin..run.len()) >= 4, "the run must have impacts after the window is full");
            let (sq, su) = run.scales();
            let tol = deadbeat_tolerance(&model, dt);
            let (mut eq, mut eu) = (0.0f64, 0.0f64);
            for k in 0..run.len() {
                obs.step(&run.sample(k)).unwrap();
                assert_eq!(obs.window_full(), k + 1 >= nwin);
                if obs.window_full() {
                    let (a, b) = errors(obs.x_hat(), &run.x[k]);
                    eq = eq.max(a);
                    eu = eu.max(b);
                }
            }
            let (warm, lemke) = obs.lcp_counts();
            println!(
                "deadbeat case {} dt {:e}: cond O {:.2e}, max error q {:.2e} (of {:.2e}), u {:.2e} (of {:.2e}); window LCPs: {} warm, {} Lemke",
                case, dt, cond, eq, sq, eu, su, warm, lemke
            );
            // Both LCP paths were exercised.
            assert!(warm > 0 && lemke > 0);
            assert!(eq <= tol * sq && eu <= tol * su, "case {} dt {}: relative errors {:e}, {:e} > {:e}", case, dt, eq / sq, eu / su, tol);
            // Well below any physical scale as well.
            assert!(eq / sq < 1e-6 && eu / su < 1e-6);
        }
    }
}

#[test]
fn deadbeat_is_open_loop_until_its_window_is_full() {
    let dt = 1e-3;
    let (model, run) = two_mass_run(1, dt, 0.01);
    let guess = [1e-3, -2e-3, 0.5, 0.0];
    let open = simulate(&model, dt, &guess, 4, |t| vec![force(t)]);
    let mut obs = DeadbeatObserver::new(&model, &config(&model, ObserverKind::Deadbeat, dt, &guess)).unwrap();
    for k in 0..obs.window_len() - 1 {
        obs.step(&run.sample(k)).unwrap();
        let (a, b) = errors(obs.x_hat(), &open.x[k]);
        assert!(a < 1e-15 && b < 1e-13, "step {}: not the open-loop prediction ({:e}, {:e})", k, a, b);
    }
}

/// The two-mass model with a second stop, on mass 1 (two coupled constraints).
fn two_stops(g: DMatrix<f64>) -> Model {
    let mut model = Model::two_mass(Some(g));
    model.name = "two-mass-two-stops".into();
    model.constraints.push(Constraint { w: DVector::from_vec(vec![1.0, 0.0]), offset: 2e-2, restitution: 0.5 });
    model.validate().unwrap();
    model
}

/// A 3-DOF chain driven at mass 1, with stops on masses 3 and 1.
fn three_mass(g: DMatrix<f64>, stops: usize) -> Model {
    let mut model = Model::two_mass(None);
    model.name = "three-mass".into();
    model.mass = DMatrix::from_diagonal(&DVector::from_vec(vec![1.0, 0.8, 1.2]));
    model.stiffness = DMatrix::from_row_slice(3, 3, &[3000.0, -1500.0, 0.0, -1500.0, 3000.0, -1500.0, 0.0, -1500.0, 1500.0]);
    model.damping = &model.stiffness * 2e-4;
    model.force_input = DMatrix::from_row_slice(3, 1, &[1.0, 0.0, 0.0]);
    model.constraints = vec![
        Constraint { w: DVector::from_vec(vec![0.0, 0.0, -1.0]), offset: 2e-3, restitution: 0.8 },
        Constraint { w: DVector::from_vec(vec![1.0, 0.0, 0.0]), offset: 3e-3, restitution: 0.3 },
    ];
    model.constraints.truncate(stops);
    model.output = g;
    model.validate().unwrap();
    model
}

fn three_mass_input(t: f64) -> Vec<f64> {
    vec![30.0 * (5.25 * 2.0 * PI * t).sin()]
}

const X0_THREE: [f64; 6] = [0.0, 0.0, 0.0, 0.5, -0.8, 1.0];

#[test]
fn deadbeat_is_exact_with_two_constraints_and_with_three_dof() {
    let dt = 1e-3;
    let q_only = |n: usize, p: usize| DMatrix::from_fn(p, 2 * n, |i, j| if i == j { 1.0 } else { 0.0 });
    let cases = [
        (two_stops(case_output(1)), vec![0.0, -1e-4, 1.0, 2.0], 4usize),
        (three_mass(q_only(3, 1), 1), X0_THREE.to_vec(), 6),
    ];
    for (model, x0, nwin) in cases {
        let run = simulate(&model, dt, &x0, 600, if model.dof() == 3 { three_mass_input } else { |t| vec![force(t)] });
        let mut obs = DeadbeatObserver::new(&model, &config(&model, ObserverKind::Deadbeat, dt, &vec![0.0; 2 * model.dof()])).unwrap();
        assert_eq!(obs.window_len(), nwin);
        assert!(run.impacts_in(nwin..run.len()) >= 4, "{}: no impacts", model.name);
        let (sq, su) = run.scales();
        let tol = deadbeat_tolerance(&model, dt);
        for k in 0..run.len() {
            obs.step(&run.sample(k)).unwrap();
            if obs.window_full() {
                let (a, b) = errors(obs.x_hat(), &run.x[k]);
                assert!(a <= tol * sq && b <= tol * su, "{} step {}: {:e} {:e} (tol {:e})", model.name, k, a, b, tol);
            }
        }
    }
    // Both stops of the two-stop model are hit.
    let model = two_stops(case_output(1));
    let run = simulate(&model, dt, &[0.0, -1e-4, 1.0, 2.0], 600, |t| vec![force(t)]);
    let hit = |j: usize| run.x.iter().any(|x| {
        let mut g = [0.0; 2];
        model.gaps_into(&x[..2], &mut g);
        g[j] < 1e-4
    });
    assert!(hit(0) && hit(1));
}

#[test]
fn passivity_observers_converge_for_three_dof_with_two_constraints() {
    let dt = 1e-3;
    let model = three_mass(DMatrix::from_fn(3, 6, |i, j| if i == j { 1.0 } else { 0.0 }), 2);
    let run = simulate(&model, dt, &X0_THREE, 1500, three_mass_input);
    for kind in [ObserverKind::Passivity, ObserverKind::ExtendedPassivity] {
        assert_converges(&format!("{}, 3 DOF, 2 stops, dt 1e-3", kind), &model, &run, kind, dt, &[0.0; 6]);
    }
}

#[test]
fn deadbeat_refuses_case_iii() {
    // §6.5: the P-matrix condition fails for y = q2 − q1.
    let model = Model::two_mass(Some(case_output(3)));
    match DeadbeatObserver::new(&model, &config(&model, ObserverKind::Deadbeat, 1e-3, &[0.0; 4])) {
        Err(ObserverError::Config(msg)) => assert!(msg.contains("P-matrix"), "{}", msg),
        other => panic!("case III must be refused, got {:?}", other.map(|_| ())),
    }
}

// ------------------------------------------------------- passivity observers

/// Runs a passivity-type observer over `run`; returns V(x̃) at every
/// estimate that has a true state to compare with, and the final errors.
fn lyapunov_run(model: &Model, run: &Run, kind: ObserverKind, dt: f64, gains: &Gains, x0_hat: &[f64]) -> (Vec<(usize, f64)>, PassivityObserver) {
    let mut cfg = config(model, kind, dt, x0_hat);
    cfg.gains = gains.clone();
    let mut obs = PassivityObserver::new(model, &cfg).unwrap();
    let off = obs.estimate_offset() as usize;
    // The extended observer takes its initial estimate as x̂_1 (start-up).
    let first = if kind == ObserverKind::ExtendedPassivity { 1 } else { 0 };
    let mut v = vec![(first, obs.lyapunov(&run.x[first]))];
    for k in 0..run.len() - off {
        obs.step(&run.sample(k)).unwrap();
        let t = k + off;
        if t > first {
            v.push((t, obs.lyapunov(&run.x[t])));
        }
    }
    (v, obs)
}

/// V non-increasing up to rounding, and x̃ → 0; impacts during the run.
fn assert_converges(label: &str, model: &Model, run: &Run, kind: ObserverKind, dt: f64, x0_hat: &[f64]) -> Vec<(usize, f64)> {
    let gains = designed_gains(model, kind, dt);
    let (v, obs) = lyapunov_run(model, run, kind, dt, &gains, x0_hat);
    let v0 = v[0].1;
    assert!(v0 > 0.0);
    // V is checked until it has dropped ~18 decades: below that, double
    // rounding of x̃ (relative ε, amplified by up to 1e7 through gains and
    // the conditioning of P) decides its last digits.
    let (sq, su) = run.scales();
    let gmax = design::max_gain_entry(&gains);
    let floor = v0 * (1e7 * f64::EPSILON).powi(2);
    let worst = v.windows(2).map(|w| (w[1].1 - w[0].1) / v0).fold(f64::NEG_INFINITY, f64::max);
    for w in v.windows(2) {
        let ((_, a), (t, b)) = (w[0], w[1]);
        assert!(b <= a * (1.0 + 1e-9) + floor, "{}: V increased at step {}: {:e} -> {:e}", label, t, a, b);
    }
    let vend = v.last().unwrap().1;
    let kt = v.iter().position(|&(_, x)| x <= 1e-20 * v0).map(|i| v[i].0);
    println!(
        "{}: max gain {:.3e}, V0 {:.3e}, V_end {:.3e}, V <= 1e-20 V0 from step {:?}, largest step increase {:.1e} V0, impacts {}",
        label,
        gmax,
        v0,
        vend,
        kt,
        worst,
        run.impacts_in(0..run.len())
    );
    assert!(vend <= 1e-20 * v0, "{}: V did not converge ({:e} -> {:e})", label, v0, vend);
    let kt = kt.unwrap();
    assert!(run.impacts_in(0..run.len()) >= 10, "{}: the plant must have impacts", label);
    assert!(run.impacts_in(kt..run.len()) >= 4, "{}: impacts must also happen after convergence", label);
    // Converged estimate: the true state, impacts included.
    let (eq, eu) = errors(obs.x_hat(), &run.x[run.len() - 1]);
    assert!(eq <= 1e-9 * sq && eu <= 1e-9 * su, "{}: final error q {:e}, u {:e}", label, eq, eu);
    v
}

#[test]
fn passivity_observer_converges_in_case_i() {
    let dt = 1e-4;
    let (model, run) = two_mass_run(1, dt, 1.0);
    assert_converges("passivity, case I, dt 1e-4", &model, &run, ObserverKind::Passivity, dt, &X0_HAT);
}

#[test]
fn extended_observer_converges_in_case_i() {
    let dt = 1e-4;
    let (model, run) = two_mass_run(1, dt, 1.0);
    assert_converges("extended, case I, dt 1e-4", &model, &run, ObserverKind::ExtendedPassivity, dt, &X0_HAT);
}

#[test]
fn extended_observer_converges_in_case_ii_with_figures() {
    // As in the seed's Figs. 6.2 and 6.4: dt = 1e-4, 10 periods.
    let dt = 1e-4;
    let periods = 10.0 / 5.25;
    let (model, run) = two_mass_run(2, dt, periods);
    let v = assert_converges("extended, case II, dt 1e-4", &model, &run, ObserverKind::ExtendedPassivity, dt, &X0_HAT);

    // Figures like 6.2 (V over time) and 6.4 (impacting mass, truth vs estimate).
    let gains = designed_gains(&model, ObserverKind::ExtendedPassivity, dt);
    let mut cfg = config(&model, ObserverKind::ExtendedPassivity, dt, &X0_HAT);
    cfg.gains = gains;
    let mut obs = build(&model, &cfg).unwrap();
    let (mut t, mut q2, mut u2, mut q2h, mut u2h) = (vec![], vec![], vec![], vec![], vec![]);
    for k in 0..run.len() {
        obs.step(&run.sample(k)).unwrap();
        if k >= 1 {
            t.push(k as f64 * dt);
            q2.push(run.x[k][1]);
            u2.push(run.x[k][3]);
            q2h.push(obs.q_hat()[1]);
            u2h.push(obs.u_hat()[1]);
        }
    }
    // The transient is over in a few ms at this dt (the gains are large):
    // V over its first 30 ms; the trajectories over all 10 periods and, as
    // the seed's zoom, over the first 20 ms.
    let t_v = 0.03;
    let (tv, vv): (Vec<f64>, Vec<f64>) = v.iter().map(|&(k, x)| (k as f64 * dt, x.max(1e-40))).filter(|&(t, _)| t <= t_v).unzip();
    let title = "Extended observer, case II (y = q1), dt = 0.1 ms";
    let dir = out_dir();
    let fig62 = dir.join("fig6_2_lyapunov_extended_case2.png");
    save_png(
        &fig62,
        &format!("{}: V(x~_k) = x~_k' P x~_k", title),
        "t (s)",
        &[Panel { y_label: "V".into(), series: vec![Series::line("V(x~)", tv, vv)], log_x: false, log_y: true }],
        900,
        400,
    )
    .unwrap();
    let mass2 = |tmax: f64| {
        let keep = |v: &Vec<f64>| -> Vec<f64> { v.iter().zip(&t).filter(|(_, &tt)| tt <= tmax).map(|(x, _)| *x).collect() };
        let tt = keep(&t);
        vec![
            Panel::new("q2 (m)").with(Series::line("plant (discretized)", tt.clone(), keep(&q2))).with(Series::dashed("extended observer", tt.clone(), keep(&q2h))),
            Panel::new("u2 (m/s)").with(Series::line("plant (discretized)", tt.clone(), keep(&u2))).with(Series::dashed("extended observer", tt, keep(&u2h))),
        ]
    };
    let fig64 = dir.join("fig6_4_extended_case2.png");
    save_png(&fig64, &format!("{}: impacting mass, 10 periods", title), "t (s)", &mass2(f64::INFINITY), 900, 600).unwrap();
    let fig64z = dir.join("fig6_4_extended_case2_transient.png");
    save_png(&fig64z, &format!("{}: transient (peaking)", title), "t (s)", &mass2(0.02), 900, 600).unwrap();
    assert!(std::fs::metadata(&fig64z).unwrap().len() > 1000);
    assert!(std::fs::metadata(&fig62).unwrap().len() > 1000 && std::fs::metadata(&fig64).unwrap().len() > 1000);
}

/// The extended observer (which evaluates Remark 6.7's form (6.45)) against
/// an independent implementation of its defining form (6.42)–(6.43) with
/// innovations, the ŵ inside ŷ⁽⁻⁾_{k+1} resolved through D̄ = D − L4 G B
/// and the LCP solved by the general solver: same trajectory.
#[test]
fn extended_observer_equals_its_innovation_form_6_42() {
    let dt = 1e-3;
    let (model, run) = two_mass_run(2, dt, 0.5);
    let g = designed_gains(&model, ObserverKind::ExtendedPassivity, dt);
    let lcs = DiscreteLcs::new(&model, dt);
    let g_back = &lcs.g * analysis::back_propagation(2, dt);
    let gb = &lcs.g * &lcs.b;
    let d_bar = &lcs.d - &g.l4 * &gb;
    let mut cfg = config(&model, ObserverKind::ExtendedPassivity, dt, &X0_HAT);
    cfg.gains = g.clone();
    let mut obs = PassivityObserver::new(&model, &cfg).unwrap();
    let mut x = DVector::from_column_slice(&X0_HAT);
    let col = |v: &Vec<f64>| DVector::from_column_slice(v);
    obs.step(&run.sample(0)).unwrap();
    obs.step(&run.sample(1)).unwrap();
    let mut worst = 0.0f64;
    for k in 1..run.len() - 1 {
        let (ykm1, yk, ykp1, vk) = (col(&run.y[k - 1]), col(&run.y[k]), col(&run.y[k + 1]), col(&run.f[k]));
        let e0 = &yk - &lcs.g * &x;
        let pred = &lcs.a * &x + &lcs.e * &vk; // A x̂ + E v, ŷ⁽⁻⁾_{k+1} = G (pred + B ŵ)
        let e1 = &ykp1 - &lcs.g * &pred;
        let e2 = &ykm1 - &g_back * &x;
        let q = &lcs.c * &x + &lcs.f * &vk + &lcs.c0 + &g.l2 * &e0 + &g.l4 * &e1 + &g.l6 * &e2;
        let (w, z) = solve_lcp(&d_bar, &q).unwrap();
        assert!(w.iter().all(|&v| v >= 0.0) && z.iter().all(|&v| v >= -1e-12) && w.dot(&z).abs() < 1e-12);
        let e1_full = &e1 - &gb * &w;
        x = &pred + &lcs.b * &w + &g.l1 * &e0 + &g.l3 * &e1_full + &g.l5 * &e2;
        obs.step(&run.sample(k + 1)).unwrap();
        let xs = x.as_slice();
        let scale = xs.iter().fold(1e-3f64, |a, v| a.max(v.abs()));
        let (a, b) = errors(obs.x_hat(), xs);
        worst = worst.max(a.max(b) / scale);
    }
    // The two forms differ only in rounding, which the large gains amplify.
    let gmax = design::max_gain_entry(&g);
    println!("forms differ by {:e} relative (max gain {:e})", worst, gmax);
    assert!(worst < 1e3 * f64::EPSILON * (1.0 + gmax), "forms differ by {:e} (max gain {:e})", worst, gmax);
}

#[test]
fn passivity_refuses_uncertified_gains_and_unsuitable_outputs() {
    let dt = 1e-3;
    let model = Model::two_mass(None);
    let good = designed_gains(&model, ObserverKind::Passivity, dt);
    let mut cfg = config(&model, ObserverKind::Passivity, dt, &X0_HAT);
    cfg.gains = good.clone();
    assert!(PassivityObserver::new(&model, &cfg).is_ok());
    // Destroy the certificate: much larger L1.
    cfg.gains.l1 = &good.l1 * 50.0;
    match PassivityObserver::new(&model, &cfg) {
        Err(ObserverError::Config(msg)) => assert!(msg.contains("not certified") && msg.contains("impactobs design"), "{}", msg),
        other => panic!("uncertified gains accepted: {:?}", other.map(|_| ())),
    }
    // Wrong sizes.
    cfg.gains = good.clone();
    cfg.gains.l2 = DMatrix::zeros(1, 3);
    assert!(matches!(PassivityObserver::new(&model, &cfg), Err(ObserverError::Config(m)) if m.contains("L2")));
    // Gains for another dt are not certified for this one.
    cfg.gains = designed_gains(&model, ObserverKind::Passivity, 1e-4);
    assert!(matches!(PassivityObserver::new(&model, &cfg), Err(ObserverError::Config(_))));
    // The extended observer needs a position-only output.
    let vel = Model::two_mass(Some(DMatrix::from_row_slice(1, 4, &[1.0, 0.0, 0.0, 1.0])));
    let cfg = config(&vel, ObserverKind::ExtendedPassivity, dt, &X0_HAT);
    assert!(matches!(PassivityObserver::new(&vel, &cfg), Err(ObserverError::Config(m)) if m.contains("positions only")));
}

#[test]
fn empty_gains_are_designed_or_refused() {
    let dt = 1e-3;
    // Case I: the core refuses to run without gains; build_observer
    // designs them on the fly, certified, and the observer runs.
    let model = Model::two_mass(None);
    let cfg = config(&model, ObserverKind::Passivity, dt, &X0_HAT);
    match build(&model, &cfg) {
        Err(ObserverError::Config(msg)) => assert!(msg.contains("impactobs design"), "{}", msg),
        other => panic!("the core built a passivity observer without gains: {:?}", other.map(|_| ())),
    }
    let mut obs = design::build_observer(&model, &cfg).unwrap();
    let run = simulate(&model, dt, &X0, 10, |t| vec![force(t)]);
    for k in 0..run.len() {
        obs.step(&run.sample(k)).unwrap();
    }
    // Case II: the basic LMI has no solution (§6.5), so no observer.
    let model = Model::two_mass(Some(case_output(2)));
    let cfg = config(&model, ObserverKind::Passivity, dt, &X0_HAT);
    match design::build_observer(&model, &cfg) {
        Err(ObserverError::Config(msg)) => assert!(msg.contains("no certified"), "{}", msg),
        other => panic!("passivity observer built in case II: {:?}", other.map(|_| ())),
    }
}

// ------------------------------------------------- samples and saved state

fn all_three(dt: f64) -> Vec<(Model, Box<dyn Observer>)> {
    let mut v: Vec<(Model, Box<dyn Observer>)> = vec![];
    for kind in [ObserverKind::Passivity, ObserverKind::ExtendedPassivity, ObserverKind::Deadbeat] {
        let model = Model::two_mass(None);
        let mut cfg = config(&model, kind, dt, &X0_HAT);
        if kind.is_passivity_type() {
            cfg.gains = designed_gains(&model, kind, dt);
        }
        let obs = build(&model, &cfg).unwrap();
        v.push((model, obs));
    }
    v
}

fn saved(obs: &dyn Observer) -> Vec<u8> {
    let mut b = vec![];
    obs.save_state(&mut b);
    b
}

#[test]
fn bad_samples_leave_the_state_unchanged() {
    let dt = 1e-3;
    let run = simulate(&Model::two_mass(None), dt, &X0, 20, |t| vec![force(t)]);
    for (_, mut obs) in all_three(dt) {
        for k in 0..10 {
            obs.step(&run.sample(k)).unwrap();
        }
        let before = saved(obs.as_ref());
        let est = estimate(obs.as_ref());
        let nan_y = [f64::NAN, 0.0];
        let inf_f = [f64::INFINITY];
        let bad: Vec<Sample> = vec![
            Sample { y: &run.y[10][..1], f: &run.f[10], contact: &run.contact },
            Sample { y: &[0.0, 0.0, 0.0], f: &run.f[10], contact: &run.contact },
            Sample { y: &run.y[10], f: &[], contact: &run.contact },
            Sample { y: &nan_y, f: &run.f[10], contact: &run.contact },
            Sample { y: &run.y[10], f: &inf_f, contact: &run.contact },
        ];
        for s in &bad {
            match obs.step(s) {
                Err(ObserverError::BadSample(_)) => {}
                other => panic!("{}: bad sample accepted: {:?}", obs.kind(), other),
            }
            assert_eq!(saved(obs.as_ref()), before, "{}: state changed by a bad sample", obs.kind());
            assert_eq!(estimate(obs.as_ref()), est);
        }
        // And it goes on as if nothing happened.
        obs.step(&run.sample(10)).unwrap();
    }
}

#[test]
fn save_and_load_state_round_trip_and_validation() {
    let dt = 1e-3;
    let run = simulate(&Model::two_mass(None), dt, &X0, 60, |t| vec![force(t)]);
    let mut others: Vec<Vec<u8>> = vec![];
    for (model, mut obs) in all_three(dt) {
        for k in 0..20 {
            obs.step(&run.sample(k)).unwrap();
        }
        let bytes = saved(obs.as_ref());
        let cont = |o: &mut Box<dyn Observer>| -> Vec<Vec<f64>> {
            (20..50).map(|k| {
                o.step(&run.sample(k)).unwrap();
                estimate(o.as_ref())
            }).collect()
        };
        let first = cont(&mut obs);
        obs.load_state(&bytes).unwrap();
        assert_eq!(cont(&mut obs), first, "{}: restore + continue differs", obs.kind());
        // Into a fresh instance with the same configuration.
        let mut cfg = config(&model, obs.kind(), dt, &[0.0; 4]);
        if obs.kind().is_passivity_type() {
            cfg.gains = designed_gains(&model, obs.kind(), dt);
        }
        let mut fresh = build(&model, &cfg).unwrap();
        fresh.load_state(&bytes).unwrap();
        assert_eq!(cont(&mut fresh), first, "{}: fresh instance differs", obs.kind());
        // Damaged bytes are refused and change nothing.
        let now = saved(obs.as_ref());
        let mut flipped = bytes.clone();
        let mid = flipped.len() / 2;
        flipped[mid] ^= 0x40;
        for bad in [&bytes[..bytes.len() - 1], &flipped[..], &[][..], &b"IOBS"[..]] {
            assert!(matches!(obs.load_state(bad), Err(ObserverError::Config(_))), "{}", obs.kind());
            assert_eq!(saved(obs.as_ref()), now);
        }
        for o in &others {
            assert!(matches!(obs.load_state(o), Err(ObserverError::Config(_))), "{} took another kind's state", obs.kind());
        }
        others.push(bytes);
        // Another dt (another configuration) is refused.
        let mut cfg2 = config(&model, obs.kind(), 2e-3, &[0.0; 4]);
        if obs.kind().is_passivity_type() {
            cfg2.gains = designed_gains(&model, obs.kind(), 2e-3);
        }
        let mut other_dt = build(&model, &cfg2).unwrap();
        assert!(other_dt.load_state(&others[others.len() - 1]).is_err());
    }
}

#[test]
fn reset_restarts_from_the_initial_behaviour() {
    let dt = 1e-3;
    let run = simulate(&Model::two_mass(None), dt, &X0, 30, |t| vec![force(t)]);
    for (_, mut obs) in all_three(dt) {
        let go = |o: &mut Box<dyn Observer>| -> Vec<Vec<f64>> {
            (0..30).map(|k| {
                o.step(&run.sample(k)).unwrap();
                estimate(o.as_ref())
            }).collect()
        };
        let a = go(&mut obs);
        obs.reset(&X0_HAT[..2], &X0_HAT[2..]);
        assert_eq!(estimate(obs.as_ref()), X0_HAT.to_vec());
        assert_eq!(go(&mut obs), a, "{}", obs.kind());
    }
}

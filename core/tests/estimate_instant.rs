//! The chapter-6 observers' velocity output is u(t_k) to second order
//! (docs/estimate-instant.md): on a noise-free plant whose truth is the
//! exact solution of the linear free motion (no impact in the window), the
//! error of `u_hat` at the estimate's instant falls like Δt² for Δt from
//! 1e-3 to 1e-4. The scheme's own velocity, the backward difference
//! (q_k − q_{k−1})/Δt, falls like Δt (it estimates u(t_k − Δt/2)): that
//! was the output before, so the order test fails on it.

use impactobs_core::kalman::{kalman_gains, NoiseLevels};
use impactobs_core::observer::{build, Observer, ObserverConfig, ObserverKind, Sample};
use impactobs_core::{DiscreteLcs, Model};
use nalgebra::{DMatrix, DVector};

/// The chapter-7 oscillator's M, D, K (7.1) without friction, the stop
/// moved 5 cm away so that the motion below never reaches it, y = q.
const FREE: &str = r#"
name = "oscillator-free-motion"
[system]
mass        = [[0.760, 0.0], [0.0, 0.696]]
damping     = [[1.00, 0.0], [0.0, 1.15]]
stiffness   = [[6148.0, -953.0], [-953.0, 1957.0]]
force_input = [[1.0], [0.0]]
[[constraint]]
w = [0.0, -1.0]
offset = 0.05
restitution = 0.056
[measurement]
output = [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]]
"#;

const X0: [f64; 4] = [1.88e-3, -4.19e-3, 0.26, 0.87];

/// x(t) = exp(A_c t) x0 of M q̈ + D q̇ + K q = 0 (no input, no contact).
struct Exact {
    a_c: DMatrix<f64>,
    x0: DVector<f64>,
}

impl Exact {
    fn new(model: &Model) -> Exact {
        let n = model.dof();
        let minv = model.mass.clone().try_inverse().unwrap();
        let mut a_c = DMatrix::zeros(2 * n, 2 * n);
        a_c.view_mut((0, n), (n, n)).copy_from(&DMatrix::identity(n, n));
        a_c.view_mut((n, 0), (n, n)).copy_from(&(-&minv * &model.stiffness));
        a_c.view_mut((n, n), (n, n)).copy_from(&(-&minv * &model.damping));
        Exact { a_c, x0: DVector::from_column_slice(&X0) }
    }
    fn at(&self, t: f64) -> DVector<f64> {
        (&self.a_c * t).exp() * &self.x0
    }
}

fn config(model: &Model, kind: ObserverKind, dt: f64) -> ObserverConfig {
    let mut cfg = ObserverConfig::new(model, kind, dt);
    // The initial estimate is the scheme state at the instant it is taken
    // for: q and the mean velocity over the step before, at t_0 (the
    // extended observer takes it as x̂_1).
    let t0 = if kind == ObserverKind::ExtendedPassivity { dt } else { 0.0 };
    let ex = Exact::new(model);
    let (x0, xm) = (ex.at(t0), ex.at(t0 - dt));
    cfg.q0_hat = x0.rows(0, 2).iter().copied().collect();
    cfg.u0_hat = (0..2).map(|i| (x0[i] - xm[i]) / dt).collect();
    if kind.is_passivity_type() {
        let lcs = DiscreteLcs::new(model, dt);
        cfg.gains = kalman_gains(&lcs, kind, &NoiseLevels::default(), 0.0).unwrap().gains;
    }
    cfg
}

/// max over t_k in [T_FROM, T_TO] of ‖v̂ − u(t_k)‖ for the output `u_hat`
/// and for the scheme's backward difference `scheme_u_hat`.
fn max_errors(model: &Model, kind: ObserverKind, dt: f64) -> (f64, f64) {
    const T_FROM: f64 = 0.02;
    const T_TO: f64 = 0.1;
    let ex = Exact::new(model);
    let mut obs: Box<dyn Observer> = build(model, &config(model, kind, dt)).unwrap();
    let (mut e_out, mut e_scheme) = (0.0f64, 0.0f64);
    let steps = (T_TO / dt).round() as usize;
    for k in 0..=steps {
        let x = ex.at(k as f64 * dt);
        let y = [x[0], x[1]];
        let y = &y[..model.num_outputs()];
        obs.step(&Sample { y, f: &[0.0], contact: &[false] }).unwrap();
        let j = k as i64 + obs.estimate_offset() as i64;
        let t = j as f64 * dt;
        if t < T_FROM - 1e-12 || t > T_TO + 1e-12 {
            continue;
        }
        let xt = ex.at(t);
        let err = |v: &[f64]| ((v[0] - xt[2]).powi(2) + (v[1] - xt[3]).powi(2)).sqrt();
        e_out = e_out.max(err(obs.u_hat()));
        e_scheme = e_scheme.max(err(obs.scheme_u_hat()));
    }
    assert_eq!(obs.resets(), 0, "{}: the divergence guard fired on a noise-free same-model run", kind);
    (e_out, e_scheme)
}

/// Least-squares slope of log e against log Δt.
fn slope(dts: &[f64], es: &[f64]) -> f64 {
    let xs: Vec<f64> = dts.iter().map(|d| d.ln()).collect();
    let ys: Vec<f64> = es.iter().map(|e| e.ln()).collect();
    let (mx, my) = (xs.iter().sum::<f64>() / xs.len() as f64, ys.iter().sum::<f64>() / ys.len() as f64);
    let sxy: f64 = xs.iter().zip(&ys).map(|(x, y)| (x - mx) * (y - my)).sum();
    let sxx: f64 = xs.iter().map(|x| (x - mx).powi(2)).sum();
    sxy / sxx
}

fn models(damped: bool) -> (Model, Model) {
    let mut y_q = Model::from_toml_str(FREE).unwrap();
    if !damped {
        y_q.damping.fill(0.0);
    }
    // The deadbeat window (6.24) is a P-matrix for this oscillator with
    // y = q1, not with y = q.
    let mut y_q1 = y_q.clone();
    y_q1.output = y_q.output.rows(0, 1).into_owned();
    (y_q, y_q1)
}

const DTS: [f64; 4] = [1e-3, 5e-4, 2.5e-4, 1e-4];
const KINDS: [ObserverKind; 3] = [ObserverKind::Passivity, ObserverKind::ExtendedPassivity, ObserverKind::Deadbeat];

/// Without damping the scheme (6.4) is consistent to second order (it is
/// Störmer–Verlet), so the observers' state is within O(Δt²) of
/// (q(t_k), u(t_k − Δt/2)) and the order of `u_hat` is that of (E1).
#[test]
fn velocity_at_t_k_converges_with_order_two() {
    let (y_q, y_q1) = models(false);
    for kind in KINDS {
        let model = if kind == ObserverKind::Deadbeat { &y_q1 } else { &y_q };
        let (out, scheme): (Vec<f64>, Vec<f64>) = DTS.iter().map(|&dt| max_errors(model, kind, dt)).unzip();
        let (p_out, p_scheme) = (slope(&DTS, &out), slope(&DTS, &scheme));
        eprintln!("{kind}: u_hat errors {out:?} (order {p_out:.2}); backward difference {scheme:?} (order {p_scheme:.2})");
        assert!(p_out > 1.8, "{kind}: u_hat converges with order {p_out:.2} < 2 ({out:?})");
        assert!(p_scheme < 1.2, "{kind}: the backward difference converges with order {p_scheme:.2} ({scheme:?})");
    }
}

/// With the oscillator's damping, (6.4) takes D u at the lagging u_k, a
/// first-order defect of the scheme itself that the observers inherit; the
/// output is still far closer to u(t_k) than the backward difference.
#[test]
fn velocity_at_t_k_with_damping_beats_the_backward_difference() {
    let (y_q, y_q1) = models(true);
    for kind in KINDS {
        let model = if kind == ObserverKind::Deadbeat { &y_q1 } else { &y_q };
        for dt in DTS {
            let (o, s) = max_errors(model, kind, dt);
            eprintln!("{kind}, dt {dt}: u_hat {o:.3e}, backward difference {s:.3e}");
            assert!(o < 0.2 * s, "{kind}, dt {dt}: {o:e} is not well below the backward difference's {s:e}");
        }
    }
}

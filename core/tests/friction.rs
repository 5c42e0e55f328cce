//! Non-opening Coulomb friction with known normal force, implicit in
//! u_{k+1} (3.62; P_T ∈ [−μNΔt, μNΔt]), in both schemes, against the
//! closed-form motion of a block: sticking below μN, constant
//! acceleration (F − μN)/m above it, and a sliding block that stops and
//! then stays stopped.

use impactobs_core::moreau::Moreau;
use impactobs_core::paoli_schatzman::PaoliSchatzman;
use impactobs_core::Model;

const MU: f64 = 0.4;
const N: f64 = 9.81;
const DT: f64 = 1e-3;

fn block(mass: f64, w: f64) -> Model {
    Model::from_toml_str(&format!(
        "[system]\nmass = [[{mass:?}]]\ndamping = [[0.0]]\nstiffness = [[0.0]]\n\n[[friction]]\nw = [{w:?}]\nmu = {MU:?}\nnormal_force = {N:?}\n"
    ))
    .unwrap()
}

/// Both schemes behind one interface for these tests: (step, q, u, P_T).
enum Scheme {
    Ps(PaoliSchatzman),
    Mo(Moreau),
}

impl Scheme {
    fn all(model: &Model, q0: &[f64], u0: &[f64]) -> Vec<(&'static str, Scheme)> {
        let mut ps = PaoliSchatzman::new(model, DT).unwrap();
        ps.set_state(q0, u0).unwrap();
        let mut mo = Moreau::new(model, DT).unwrap();
        mo.set_state(q0, u0).unwrap();
        vec![("paoli-schatzman", Scheme::Ps(ps)), ("moreau", Scheme::Mo(mo))]
    }
    fn step(&mut self, f: &[f64]) {
        match self {
            Scheme::Ps(s) => s.step(f).unwrap(),
            Scheme::Mo(s) => s.step(f).unwrap(),
        }
    }
    fn q(&self) -> &[f64] {
        match self {
            Scheme::Ps(s) => s.q(),
            Scheme::Mo(s) => s.q(),
        }
    }
    fn u(&self) -> &[f64] {
        match self {
            Scheme::Ps(s) => s.u(),
            Scheme::Mo(s) => s.u(),
        }
    }
    fn pt(&self) -> &[f64] {
        match self {
            Scheme::Ps(s) => s.friction_percussion(),
            Scheme::Mo(s) => s.friction_percussion(),
        }
    }
}

#[test]
fn block_pushed_below_mu_n_sticks_exactly() {
    for &w in &[1.0, -1.0] {
        for (name, mut s) in Scheme::all(&block(1.0, w), &[0.0], &[0.0]) {
            for k in 0..5000 {
                let f = [0.99 * MU * N * (0.003 * k as f64).sin()];
                s.step(&f);
                assert_eq!(s.u()[0], 0.0, "{} w {}: step {} moved", name, w, k);
                assert_eq!(s.q()[0], 0.0, "{} w {}: step {} moved", name, w, k);
                // The friction percussion balances the push: w·P_T = −F Δt.
                assert!((w * s.pt()[0] + f[0] * DT).abs() <= 1e-15, "{}: P_T = {}", name, s.pt()[0]);
            }
        }
    }
}

#[test]
fn block_pushed_above_mu_n_accelerates_at_f_minus_mu_n_over_m() {
    for &mass in &[1.0, 0.76] {
        for &w in &[1.0, -1.0] {
            for &push in &[1.5, -3.0] {
                let f = push * MU * N;
                let a = (f - f.signum() * MU * N) / mass;
                for (name, mut s) in Scheme::all(&block(mass, w), &[0.0], &[0.0]) {
                    let mut u_prev = 0.0;
                    for k in 1..=2000 {
                        s.step(&[f]);
                        let acc = (s.u()[0] - u_prev) / DT;
                        u_prev = s.u()[0];
                        assert!((acc - a).abs() <= 1e-9 * a.abs(), "{} m {} w {} F {}: step {} acceleration {} vs {}", name, mass, w, f, k, acc, a);
                        assert!((s.pt()[0].abs() - MU * N * DT).abs() <= 1e-15, "{}: friction percussion not at its bound", name);
                    }
                    let t = 2000.0 * DT;
                    assert!((s.u()[0] - a * t).abs() <= 1e-10 * (a * t).abs());
                    // Positions to the schemes' order: PS is O(Δt), Moreau's trapezoid exact here.
                    let q_exact = 0.5 * a * t * t;
                    let tol = if name == "moreau" { 1e-10 } else { 2.0 * DT / t };
                    assert!((s.q()[0] - q_exact).abs() <= tol * q_exact.abs(), "{}: q {} vs {}", name, s.q()[0], q_exact);
                }
            }
        }
    }
}

#[test]
fn sliding_block_stops_then_stays_stopped() {
    let u0 = 0.7;
    let decel = MU * N; // m = 1
    let t_stop = u0 / decel;
    for (name, mut s) in Scheme::all(&block(1.0, 1.0), &[0.0], &[u0]) {
        let mut k_stop = None;
        for k in 1..=1000 {
            s.step(&[0.0]);
            let t = k as f64 * DT;
            if t < t_stop - DT {
                assert!((s.u()[0] - (u0 - decel * t)).abs() < 1e-12, "{}: step {} u {}", name, k, s.u()[0]);
            }
            if s.u()[0] == 0.0 && k_stop.is_none() {
                k_stop = Some(k);
            }
            if let Some(ks) = k_stop {
                assert_eq!(s.u()[0], 0.0, "{}: restarted at step {} after stopping at {}", name, k, ks);
            }
        }
        let ks = k_stop.expect("block never stopped");
        assert!(((ks as f64) * DT - t_stop).abs() <= DT, "{}: stopped at {} s, expected {} s", name, ks as f64 * DT, t_stop);
    }
}

#[test]
fn friction_between_two_masses_drags_or_slips() {
    // Relative friction γ_T = u1 − u2 (w = [1, −1]); a force F on mass 1.
    let (m1, m2) = (0.76, 0.696);
    let model = Model::from_toml_str(&format!(
        "[system]\nmass = [[{m1:?}, 0.0], [0.0, {m2:?}]]\ndamping = [[0.0, 0.0], [0.0, 0.0]]\nstiffness = [[0.0, 0.0], [0.0, 0.0]]\nforce_input = [[1.0], [0.0]]\n\n[[friction]]\nw = [1.0, -1.0]\nmu = {MU:?}\nnormal_force = {N:?}\n"
    ))
    .unwrap();
    let limit = MU * N * (m1 + m2) / m2; // F above this makes the masses slip
    for &(f, sticks) in &[(0.8 * limit, true), (1.3 * limit, false)] {
        for (name, mut s) in Scheme::all(&model, &[0.0, 0.0], &[0.0, 0.0]) {
            let (mut u1p, mut u2p) = (0.0, 0.0);
            for k in 0..1500 {
                s.step(&[f]);
                let (a1, a2) = ((s.u()[0] - u1p) / DT, (s.u()[1] - u2p) / DT);
                u1p = s.u()[0];
                u2p = s.u()[1];
                if sticks {
                    let a = f / (m1 + m2);
                    assert!((s.u()[0] - s.u()[1]).abs() <= 1e-14, "{} step {}: relative slip {}", name, k, s.u()[0] - s.u()[1]);
                    assert!((a1 - a).abs() <= 1e-9 * a && (a2 - a).abs() <= 1e-9 * a, "{}: {} {} vs {}", name, a1, a2, a);
                } else {
                    let (e1, e2) = ((f - MU * N) / m1, MU * N / m2);
                    assert!((a1 - e1).abs() <= 1e-9 * e1 && (a2 - e2).abs() <= 1e-9 * e2, "{} step {}: {} {} vs {} {}", name, k, a1, a2, e1, e2);
                }
            }
        }
    }
}

//! The Siconos bouncing-ball trajectories (shared/reference/siconos) as an
//! external oracle for both schemes. Setup from the reference README: m = 1,
//! gravity 9.81 as a constant force, gap g = q >= 0, e = 0.9, h = 0.005,
//! q(0) = 1, v(0) = 0.

use impactobs_core::moreau::Moreau;
use impactobs_core::paoli_schatzman::PaoliSchatzman;
use impactobs_core::Model;
use std::path::PathBuf;

const BALL: &str = r#"
name = "siconos-bouncing-ball"
[system]
mass = [[1.0]]
damping = [[0.0]]
stiffness = [[0.0]]
force_input = [[1.0]]

[[constraint]]
w = [1.0]
offset = 0.0
restitution = 0.9
"#;
const H: f64 = 0.005;
const GRAVITY_FORCE: [f64; 1] = [-9.81];

/// Rows (t, q, v, p, lambda) of a Siconos .ref file.
fn reference(name: &str) -> Vec<[f64; 5]> {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/reference/siconos").join(name);
    let path = if path.exists() { path } else { PathBuf::from("/work/shared/reference/siconos").join(name) };
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("cannot read {}: {}", path.display(), e));
    let mut lines = text.lines();
    let head: Vec<usize> = lines.next().unwrap().split_whitespace().map(|x| x.parse().unwrap()).collect();
    assert_eq!(head, vec![2001, 5]);
    let rows: Vec<[f64; 5]> = lines
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let v: Vec<f64> = l.split_whitespace().map(|x| x.parse().unwrap()).collect();
            [v[0], v[1], v[2], v[3], v[4]]
        })
        .collect();
    assert_eq!(rows.len(), 2001);
    rows
}

#[test]
fn moreau_midpoint_reproduces_bouncing_ball_ts() {
    let rows = reference("BouncingBallTS.ref");
    let model = Model::from_toml_str(BALL).unwrap();
    let mut mo = Moreau::new(&model, H).unwrap();
    mo.set_state(&[1.0], &[0.0]).unwrap();
    let (mut eq, mut ev, mut ep) = (0.0f64, 0.0f64, 0.0f64);
    let mut impacts = 0;
    for (k, r) in rows.iter().enumerate() {
        if k > 0 {
            mo.step(&GRAVITY_FORCE).unwrap();
        }
        assert!((mo.time() - r[0]).abs() < 1e-9);
        eq = eq.max((mo.q()[0] - r[1]).abs());
        ev = ev.max((mo.u()[0] - r[2]).abs());
        ep = ep.max((mo.percussion()[0] - r[3]).abs());
        if mo.percussion()[0] > 1.0 {
            impacts += 1;
        }
    }
    eprintln!("Moreau vs BouncingBallTS.ref: max |dq| {:e}, |dv| {:e}, |dP| {:e}", eq, ev, ep);
    assert!(impacts >= 10, "the trajectory should contain many impacts, saw {}", impacts);
    assert!(eq <= 1e-12, "max |q - q_ref| = {:e}", eq);
    assert!(ev <= 1e-12, "max |v - v_ref| = {:e}", ev);
    assert!(ep <= 1e-12, "max |P - p_ref| = {:e}", ep);
}

#[test]
fn paoli_schatzman_reproduces_schatzman_paoli_osi() {
    let rows = reference("BouncingBallTS-SchatzmanPaoliOSI.ref");
    let model = Model::from_toml_str(BALL).unwrap();
    let mut ps = PaoliSchatzman::new(&model, H).unwrap();
    ps.set_state(&[1.0], &[0.0]).unwrap();
    let (mut e_first, mut e_all) = (0.0f64, 0.0f64);
    let mut min_q = f64::INFINITY;
    for (k, r) in rows.iter().enumerate() {
        if k > 0 {
            ps.step(&GRAVITY_FORCE).unwrap();
        }
        let e = (ps.q()[0] - r[1]).abs();
        if k < 1500 {
            e_first = e_first.max(e);
        }
        e_all = e_all.max(e);
        min_q = min_q.min(r[1]);
    }
    eprintln!("PS vs SchatzmanPaoliOSI.ref: max |dq| {:e} (first 1500 rows), {:e} (all)", e_first, e_all);
    assert!(min_q < 0.0, "the reference should show PS penetration");
    assert!(e_first <= 1e-8, "first 1500 rows: max |q - q_ref| = {:e}", e_first);
    assert!(e_all <= 1e-5, "all rows: max |q - q_ref| = {:e}", e_all);
}

//! Unit tests of the contact solver (channel form, active set vs Lemke).

use super::dim::Dyn;
use super::solver::ContactSolver;
use nalgebra::DMatrix;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

/// Checks z = v0 + Gλ against the channel relations; returns the
/// largest violation relative to the problem's scale.
fn channel_violation(g: &DMatrix<f64>, v0: &[f64], m: usize, c: &[f64], lam: &[f64]) -> f64 {
    let nc = v0.len();
    let z: Vec<f64> = (0..nc).map(|a| v0[a] + (0..nc).map(|b| g[(a, b)] * lam[b]).sum::<f64>()).collect();
    let scale = v0.iter().chain(&z).fold(1e-300f64, |s, x| s.max(x.abs()));
    let mut worst = 0.0f64;
    for a in 0..nc {
        if a < m {
            worst = worst.max((-lam[a]).max(0.0) / scale).max((-z[a]).max(0.0) / scale).max((lam[a] * z[a]).abs() / (scale * scale.max(lam[a].abs())));
        } else {
            let ci = c[a - m];
            worst = worst.max((lam[a].abs() - ci).max(0.0) / scale.max(ci));
            if lam[a].abs() < ci * (1.0 - 1e-9) {
                worst = worst.max(z[a].abs() / scale);
            } else {
                // −λ ∈ c Sign(z): λ and z not of the same sign.
                worst = worst.max((lam[a] * z[a]).max(0.0) / (scale * ci.max(1e-300)));
            }
        }
    }
    worst
}

/// The channel form: on the plant's Delassus matrix it gives the same
/// percussion effect as `solve`; on random nonsymmetric matrices with a
/// positive definite symmetric part (the extended observer's D̄) the
/// active-set answer and forced Lemke both satisfy the relations and
/// agree (the solution is unique then).
#[test]
fn channel_form_solves_the_relations() {
    let mut rng = StdRng::seed_from_u64(19);
    let (mut nonsym_active, mut nonsym) = (0, 0);
    for _ in 0..300 {
        let n = rng.gen_range(1..=4);
        let m = rng.gen_range(0..=n.min(2));
        let nf = rng.gen_range(1..=2);
        let nc = m + nf;
        let a = DMatrix::from_fn(n, n, |_, _| rng.gen_range(-1.0..1.0));
        let mass = &a * a.transpose() + DMatrix::identity(n, n) * 0.3;
        let minv = mass.clone().cholesky().unwrap().inverse();
        let w_n = DMatrix::from_fn(n, m, |_, _| rng.gen_range(-1.0..1.0));
        let w_t = DMatrix::from_fn(n, nf, |_, _| rng.gen_range(-1.0..1.0));
        let u_free: Vec<f64> = (0..n).map(|_| rng.gen_range(-1.0..1.0)).collect();
        let b: Vec<f64> = (0..m).map(|_| rng.gen_range(-1.0..1.0)).collect();
        let active = vec![true; m];
        let c: Vec<f64> = (0..nf).map(|_| rng.gen_range(0.0..1.0)).collect();
        // Plant form.
        let mut s = ContactSolver::new(&minv, &w_n, &w_t);
        let (mut u1, mut p1, mut t1) = (vec![0.0; n], vec![0.0; m], vec![0.0; nf]);
        s.solve(Dyn(n), &u_free, &b, &active, &c, &mut u1, &mut p1, &mut t1).unwrap();
        // Channel form on G = JᵀM⁻¹J with v0 = Jᵀu_free + (b, 0).
        let g = DMatrix::from_column_slice(nc, nc, &s.g);
        let v0: Vec<f64> = (0..nc).map(|cc| s.j[cc * n..cc * n + n].iter().zip(&u_free).map(|(x, y)| x * y).sum::<f64>() + if cc < m { b[cc] } else { 0.0 }).collect();
        let mut ch = ContactSolver::from_channel_matrix(&g, nf);
        let mut lam = vec![0.0; nc];
        ch.solve_channels(&v0, &active, &c, &mut lam).unwrap();
        let mut u2 = u_free.clone();
        for cc in 0..nc {
            for k in 0..n {
                u2[k] += s.minv_j[cc * n + k] * lam[cc];
            }
        }
        for k in 0..n {
            assert!((u1[k] - u2[k]).abs() <= 1e-9, "channel form u {:?} vs plant {:?}", u2, u1);
        }
        // Nonsymmetric: G + K with K skew plus a little nonsymmetric noise, symmetric part PD.
        let sk = DMatrix::from_fn(nc, nc, |_, _| rng.gen_range(-0.5..0.5));
        let sk = &sk - sk.transpose();
        let gn = &g + DMatrix::identity(nc, nc) * 0.2 + sk;
        let mut ca = ContactSolver::from_channel_matrix(&gn, nf);
        let mut la = vec![0.0; nc];
        ca.solve_channels(&v0, &active, &c, &mut la).unwrap();
        let mut cl = ContactSolver::from_channel_matrix(&gn, nf);
        cl.table_start.clear();
        let mut ll = vec![0.0; nc];
        cl.solve_channels(&v0, &active, &c, &mut ll).unwrap();
        assert_eq!(cl.lemke_calls, 1);
        assert!(channel_violation(&gn, &v0, m, &c, &la) <= 1e-9, "active set: {:?}", la);
        assert!(channel_violation(&gn, &v0, m, &c, &ll) <= 1e-9, "Lemke: {:?}", ll);
        for k in 0..nc {
            assert!((la[k] - ll[k]).abs() <= 1e-8 * (1.0 + ll[k].abs()), "{:?} vs {:?}", la, ll);
        }
        nonsym += 1;
        nonsym_active += (ca.lemke_calls == 0) as usize;
    }
    assert!(nonsym_active * 10 >= nonsym * 7, "active set settled {} of {}", nonsym_active, nonsym);
}

/// The active-set path and Lemke on the Stewart–Trinkle LCP give the
/// same u on random problems (u is unique; P may not be).
#[test]
fn active_set_agrees_with_lemke() {
    let mut rng = StdRng::seed_from_u64(7);
    let (mut via_active, mut cases) = (0, 0);
    for _ in 0..400 {
        let n = rng.gen_range(1..=4);
        let m = rng.gen_range(0..=n.min(2));
        let nf = rng.gen_range(0..=2);
        if m + nf == 0 || (m == 1 && nf == 0) {
            continue;
        }
        let a = DMatrix::from_fn(n, n, |_, _| rng.gen_range(-1.0..1.0));
        let mass = &a * a.transpose() + DMatrix::identity(n, n) * 0.3;
        let minv = mass.clone().cholesky().unwrap().inverse();
        let w_n = DMatrix::from_fn(n, m, |_, _| rng.gen_range(-1.0..1.0));
        // Friction directions may repeat a normal direction (as in the chapter-7 model).
        let w_t = DMatrix::from_fn(n, nf, |i, j| if j < m && rng.gen_bool(0.3) { w_n[(i, j)] } else { rng.gen_range(-1.0..1.0) });
        let mut s = ContactSolver::new(&minv, &w_n, &w_t);
        let u_free: Vec<f64> = (0..n).map(|_| rng.gen_range(-1.0..1.0)).collect();
        let b: Vec<f64> = (0..m).map(|_| rng.gen_range(-1.0..1.0)).collect();
        let active: Vec<bool> = (0..m).map(|_| rng.gen_bool(0.8)).collect();
        let c: Vec<f64> = (0..nf).map(|_| if rng.gen_bool(0.1) { 0.0 } else { rng.gen_range(0.0..1.0) }).collect();
        let (mut u1, mut p1, mut t1) = (vec![0.0; n], vec![0.0; m], vec![0.0; nf]);
        s.solve(Dyn(n), &u_free, &b, &active, &c, &mut u1, &mut p1, &mut t1).unwrap();
        let used_lemke = s.lemke_calls > 0;
        // Force the Lemke path.
        let mut s2 = ContactSolver::new(&minv, &w_n, &w_t);
        s2.table_start.clear();
        let (mut u2, mut p2, mut t2) = (vec![0.0; n], vec![0.0; m], vec![0.0; nf]);
        s2.solve(Dyn(n), &u_free, &b, &active, &c, &mut u2, &mut p2, &mut t2).unwrap();
        assert_eq!(s2.lemke_calls, 1);
        for k in 0..n {
            assert!((u1[k] - u2[k]).abs() <= 1e-9, "u differs: {:?} vs {:?}", u1, u2);
        }
        cases += 1;
        if !used_lemke {
            via_active += 1;
        }
    }
    assert!(via_active * 10 >= cases * 9, "active set settled only {} of {} cases", via_active, cases);
}

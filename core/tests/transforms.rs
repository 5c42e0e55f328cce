//! The §3.5 transformations on simulated elastic (ε = 1) trajectories.
//! Zhuravlev–Ivanov: where u jumps by O(1), (s, v) moves by O(Δt).
//! Menini: ψ(x_k) follows ż = A z (3.78), checked against the exact
//! z(t) = exp(A t) z(0), with an error that shrinks like Δt.

use impactobs_core::moreau::Moreau;
use impactobs_core::paoli_schatzman::PaoliSchatzman;
use impactobs_core::transforms::{zi_to_physical, zi_track, MeniniImmersion};
use impactobs_core::Model;
use nalgebra::{Matrix3, Vector3};

fn one_dof(m: f64, k: f64, d: f64, eps: f64) -> Model {
    Model::from_toml_str(&format!(
        "[system]\nmass = [[{m:?}]]\ndamping = [[{d:?}]]\nstiffness = [[{k:?}]]\n\n[[constraint]]\nw = [1.0]\nrestitution = {eps:?}\n"
    ))
    .unwrap()
}

/// Elastic bouncing ball under gravity (Moreau, step dt) for 3 s:
/// returns (q_k, u_k).
fn elastic_ball(dt: f64) -> (Vec<f64>, Vec<f64>) {
    let model = one_dof(1.0, 0.0, 0.0, 1.0);
    let mut mo = Moreau::new(&model, dt).unwrap();
    mo.set_state(&[0.6], &[0.0]).unwrap();
    let steps = (3.0 / dt).round() as usize;
    let (mut q, mut u) = (vec![0.6], vec![0.0]);
    for _ in 0..steps {
        mo.step(&[-9.81]).unwrap();
        q.push(mo.q()[0]);
        u.push(mo.u()[0]);
    }
    (q, u)
}

#[test]
fn zhuravlev_ivanov_state_is_continuous_through_impacts() {
    let mut prev_jump = None;
    for &dt in &[1e-4, 5e-5] {
        let (q, u) = elastic_ball(dt);
        let (mut s, mut v) = (vec![0.0; q.len()], vec![0.0; q.len()]);
        zi_track(&q, &u, 1.0, &mut s, &mut v);
        let mut du_max = 0.0f64;
        let mut dz_max = 0.0f64;
        let mut impacts = 0;
        for k in 1..q.len() {
            let du = (u[k] - u[k - 1]).abs();
            if du > 1.0 {
                impacts += 1;
            }
            du_max = du_max.max(du);
            dz_max = dz_max.max((s[k] - s[k - 1]).abs()).max((v[k] - v[k - 1]).abs());
            // The transformed state maps back to the simulated one.
            let (qb, ub) = zi_to_physical(s[k], v[k], 1.0);
            assert!((qb - q[k].max(0.0)).abs() < 1e-15 && (q[k] <= 0.0 || (ub - u[k]).abs() < 1e-12));
        }
        assert!(impacts >= 4, "dt {}: only {} impacts", dt, impacts);
        assert!(du_max > 3.0, "dt {}: u should jump by O(1), max jump {}", dt, du_max);
        // Away from impacts v changes by g Δt per step; through impacts no more than a few times that.
        assert!(dz_max <= 3.0 * 9.81 * dt, "dt {}: (s, v) jumps by {:e}", dt, dz_max);
        if let Some(p) = prev_jump {
            assert!(dz_max < 0.75 * p, "jump did not shrink with Δt: {:e} -> {:e}", p, dz_max);
        }
        prev_jump = Some(dz_max);
    }
}

/// exp(A t) by scaling and squaring with a Taylor series (independent of
/// the schemes; 3×3 only).
fn expm(a: &Matrix3<f64>, t: f64) -> Matrix3<f64> {
    let norm = (a * t).abs().max() * 3.0;
    let squarings = if norm > 0.5 { (norm / 0.5).log2().ceil() as i32 } else { 0 };
    let x = a * (t / 2f64.powi(squarings));
    let (mut term, mut sum) = (Matrix3::identity(), Matrix3::identity());
    for j in 1..25 {
        term = term * x / j as f64;
        sum += term;
    }
    for _ in 0..squarings {
        sum = sum * sum;
    }
    sum
}

/// Time average over 2 s of (3.75) of |ψ(x_k) − exp(A t_k) ψ(x_0)|_∞,
/// relative to max |z|, and the number of impacts. The average (an L¹
/// norm in time) is the natural measure here: Paoli–Schatzman spreads each
/// velocity reversal over two steps, so single steps at impacts are off by
/// O(1) in u² while the set of such steps has measure O(Δt).
fn menini_error(scheme: &str, dt: f64) -> (f64, usize) {
    let (m, k, d) = (0.5, 200.0, 0.4);
    let model = one_dof(m, k, d, 1.0);
    let im = MeniniImmersion::new(m, k, d);
    let a = im.generator();
    let (q0, u0) = (0.05, 0.0);
    let z0 = Vector3::from(im.psi(q0, u0));
    let steps = (2.0 / dt).round() as usize;
    let mut ps = PaoliSchatzman::new(&model, dt).unwrap();
    ps.set_state(&[q0], &[u0]).unwrap();
    let mut mo = Moreau::new(&model, dt).unwrap();
    mo.set_state(&[q0], &[u0]).unwrap();
    let (mut sum, mut scale, mut impacts) = (0.0f64, 0.0f64, 0);
    let mut u_prev = u0;
    for j in 1..=steps {
        let (q, u) = if scheme == "moreau" {
            mo.step(&[0.0]).unwrap();
            (mo.q()[0], mo.u()[0])
        } else {
            ps.step(&[0.0]).unwrap();
            (ps.q()[0], ps.u()[0])
        };
        if u_prev < 0.0 && u > 0.0 {
            impacts += 1;
        }
        u_prev = u;
        let exact = expm(&a, j as f64 * dt) * z0;
        let z = Vector3::from(im.psi(q, u));
        sum += (z - exact).amax();
        scale = scale.max(exact.amax());
    }
    (sum / steps as f64 / scale, impacts)
}

#[test]
fn menini_immersion_follows_the_linear_dynamics_to_first_order() {
    // Paoli–Schatzman: the error halves with Δt.
    let dts = [4e-4, 2e-4, 1e-4, 5e-5, 2.5e-5];
    let errs: Vec<(f64, usize)> = dts.iter().map(|&dt| menini_error("paoli-schatzman", dt)).collect();
    for &(e, impacts) in &errs {
        assert!(impacts >= 10, "only {} impacts", impacts);
        assert!(e < 0.05, "relative error {:e}", e);
    }
    for w in errs.windows(2) {
        let ratio = w[0].0 / w[1].0;
        assert!(ratio > 1.8 && ratio < 2.2, "PS: error ratio {} when Δt halves ({:?})", ratio, errs);
    }
    // Moreau: impact times are caught to within a step, with a phase that
    // varies with Δt, so single halvings are irregular; the log-log slope
    // over a wider range shows at least first order.
    let dts = [8e-4, 4e-4, 2e-4, 1e-4, 5e-5, 2.5e-5, 1.25e-5];
    let pts: Vec<(f64, f64)> = dts
        .iter()
        .map(|&dt| {
            let (e, impacts) = menini_error("moreau", dt);
            assert!(impacts >= 10);
            (dt.ln(), e.ln())
        })
        .collect();
    let n = pts.len() as f64;
    let (mx, my) = (pts.iter().map(|p| p.0).sum::<f64>() / n, pts.iter().map(|p| p.1).sum::<f64>() / n);
    let slope = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum::<f64>() / pts.iter().map(|p| (p.0 - mx).powi(2)).sum::<f64>();
    assert!(slope >= 0.9, "Moreau: log-log slope {} ({:?})", slope, pts);
    assert!(pts.last().unwrap().1.exp() < 1e-3);
}

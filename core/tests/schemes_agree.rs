//! Both schemes discretise the same measure differential inclusion
//! (3.55): on the chapter-7 oscillator (impacts and both friction
//! contacts, (7.9) excitation) their trajectories approach each other as
//! Δt shrinks — an independent check of each against the other.

use impactobs_core::excitation::Chapter7Excitation;
use impactobs_core::moreau::Moreau;
use impactobs_core::paoli_schatzman::PaoliSchatzman;
use impactobs_core::Model;

/// max_t |q_PS(t) − q_Moreau(t)| over 1 s, sampled every millisecond, and
/// the number of impacts seen by Paoli–Schatzman.
fn gap_between_schemes(dt: f64) -> (f64, usize) {
    let model = Model::thesis_oscillator();
    let ex = Chapter7Excitation::default();
    let (q0, u0) = ([1.88e-3, -4.19e-3], [0.26, 0.87]);
    let mut ps = PaoliSchatzman::new(&model, dt).unwrap();
    ps.set_state(&q0, &u0).unwrap();
    let mut mo = Moreau::new(&model, dt).unwrap();
    mo.set_state(&q0, &u0).unwrap();
    let steps = (1.0 / dt).round() as usize;
    let every = (1e-3 / dt).round() as usize;
    let (mut diff, mut impacts, mut was) = (0.0f64, 0, false);
    for k in 0..steps {
        let t = k as f64 * dt;
        ps.step(&[ex.force(t)]).unwrap();
        mo.step(&[ex.force(t + 0.5 * dt)]).unwrap();
        if ps.contact(0) && !was {
            impacts += 1;
        }
        was = ps.contact(0);
        if (k + 1) % every == 0 {
            for i in 0..2 {
                diff = diff.max((ps.q()[i] - mo.q()[i]).abs());
            }
        }
    }
    (diff, impacts)
}

#[test]
fn paoli_schatzman_and_moreau_converge_to_each_other() {
    let dts = [1e-4, 2.5e-5, 6.25e-6];
    let res: Vec<(f64, usize)> = dts.iter().map(|&dt| gap_between_schemes(dt)).collect();
    eprintln!("{:?}", res);
    for &(_, impacts) in &res {
        assert!(impacts >= 5, "too few impacts: {:?}", res);
    }
    for w in res.windows(2) {
        assert!(w[1].0 < 0.5 * w[0].0, "difference does not shrink with Δt: {:?}", res);
    }
    // Positions are of order 5 mm.
    assert!(res.last().unwrap().0 < 1e-5, "{:?}", res);
}

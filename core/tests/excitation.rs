//! The chapter-7 excitation (7.9) and the claim its documentation makes:
//! on the default oscillator (truth-like 20 kHz Paoli–Schatzman, seed
//! initial state of §7.5) the stop is hit about once per forcing period
//! with pre-impact velocities |γ⁻| mostly in [0.2, 0.5] m/s (§7.2).

use impactobs_core::excitation::Chapter7Excitation;
use impactobs_core::paoli_schatzman::PaoliSchatzman;
use impactobs_core::Model;
use std::f64::consts::PI;

#[test]
fn instantaneous_frequency_is_omega_and_amplitude_stays_in_its_band() {
    let ex = Chapter7Excitation::default();
    let h = 1e-6;
    for i in 0..1000 {
        let t = i as f64 * 0.1;
        let inst = (ex.phase(t + h) - ex.phase(t - h)) / (2.0 * h);
        let w = Chapter7Excitation::omega(t);
        assert!((inst - w).abs() < 1e-5, "t {}: {} vs {}", t, inst, w);
        assert!(w >= 17.0 * PI - 1.0 && w <= 17.0 * PI + 1.0);
        let a = ex.amplitude_at(t);
        assert!(a >= 0.7 * ex.amplitude - 1e-12 && a <= 1.3 * ex.amplitude + 1e-12);
        assert!(ex.force(t).abs() <= a + 1e-12);
    }
    let lit = Chapter7Excitation { literal_phase: true, ..ex };
    assert_eq!(lit.phase(3.0), Chapter7Excitation::omega(3.0) * 3.0);
}

#[test]
fn default_oscillator_impacts_mostly_between_0_2_and_0_5_m_per_s() {
    let model = Model::thesis_oscillator();
    let ex = Chapter7Excitation::default();
    let dt = 5e-5;
    let mut ps = PaoliSchatzman::new(&model, dt).unwrap();
    ps.set_state(&[1.88e-3, -4.19e-3], &[0.26, 0.87]).unwrap();
    let w = &model.constraints[0].w;
    let (mut gamma_prev, mut in_contact) = (0.0, false);
    let mut pre: Vec<f64> = vec![];
    let steps = (100.0 / dt) as usize;
    for _ in 0..steps {
        ps.step(&[ex.force(ps.time())]).unwrap();
        let c = ps.contact(0);
        // An impact: contact begins while approaching at more than 5 cm/s
        // (the micro-rebounds of ε = 0.056 after it are not separate impacts).
        if c && !in_contact && gamma_prev < -0.05 {
            pre.push(-gamma_prev);
        }
        in_contact = c;
        if !c {
            gamma_prev = w[0] * ps.u()[0] + w[1] * ps.u()[1];
        }
    }
    let in_band = pre.iter().filter(|&&v| (0.2..=0.5).contains(&v)).count();
    let periods = 100.0 * 17.0 / 2.0;
    assert!(pre.len() as f64 > 0.9 * periods, "{} impacts in {} forcing periods", pre.len(), periods);
    assert!(in_band as f64 >= 0.9 * pre.len() as f64, "{} of {} impacts in [0.2, 0.5] m/s", in_band, pre.len());
}

//! Both FMUs loaded and run by a second importer, the `fmi-rs` crate, and
//! checked against the core used in-process (an independent path to the
//! same numbers): the plant FMU must equal the core's Paoli–Schatzman
//! stepper and every observer FMU the core observer fed the same samples,
//! bit for bit; closed loops through fmi-rs converge where §6.5 says so.

mod common;

use common::{chapter7_force, fmus, fmus_with, THREE_DOF};
use fmi_rs::fmi2::builder::FMU2Builder;
use fmi_rs::fmi2::types::{fmi2False, fmi2Status, fmi2True};
use fmi_rs::fmi2::{FMU2, CS};
use impactobs_core::observer::{self, ObserverConfig, ObserverKind, Sample};
use impactobs_core::paoli_schatzman::PaoliSchatzman;
use impactobs_core::Model;
use impactobs_model_description::GainsFile;
use std::path::Path;
use nalgebra::DVector;
use std::sync::Arc;

struct Loaded {
    builder: FMU2Builder,
    fmu: Arc<FMU2<CS>>,
}

impl Loaded {
    fn new(path: &Path, name: &str) -> Loaded {
        let builder = FMU2Builder::new(&path).expect("fmi-rs reads the FMU");
        let fmu = builder.instantiate_cs(name).expect("fmi-rs instantiates the FMU");
        Loaded { builder, fmu }
    }
    fn vr(&self, name: &str) -> u32 {
        self.builder.model_description.variable_by_name(name).unwrap_or_else(|_| panic!("no variable {}", name)).valueReference
    }
    fn vrs(&self, names: &[String]) -> Vec<u32> {
        names.iter().map(|n| self.vr(n)).collect()
    }
    fn set_real(&self, names: &[(&str, f64)]) {
        for (n, v) in names {
            assert_eq!(self.fmu.setReal(&[self.vr(n)], &[*v]), fmi2Status::Ok, "set {}", n);
        }
    }
    fn init(&self, params: &[(&str, f64)], observer: Option<ObserverKind>) {
        assert_eq!(self.fmu.setupExperiment(None, 0.0, None), fmi2Status::Ok);
        self.set_real(params);
        if let Some(k) = observer {
            assert_eq!(self.fmu.setInteger(&[self.vr("observer")], &[k as i32]), fmi2Status::Ok);
        }
        assert_eq!(self.fmu.enterInitializationMode(), fmi2Status::Ok);
        assert_eq!(self.fmu.exitInitializationMode(), fmi2Status::Ok);
    }
}

fn names(prefix: &str, n: usize) -> Vec<String> {
    (1..=n).map(|i| format!("{}[{}]", prefix, i)).collect()
}

#[test]
fn fmi_rs_validates_loads_and_runs_both_fmus() {
    for (model, tag) in [(Model::thesis_oscillator(), "osc"), (Model::from_toml_str(THREE_DOF).unwrap(), "three")] {
        let b = fmus(&model, &format!("validate-{}", tag));
        let (obs_path, plant_path) = (&b.observer, &b.plant);
        for path in [obs_path, plant_path] {
            let b = FMU2Builder::new(path).expect("read");
            let problems = b.model_description.validate();
            assert!(problems.is_empty(), "{}: {:?}", path.display(), problems.iter().map(|p| &p.message).collect::<Vec<_>>());
        }
        let plant = Loaded::new(plant_path, "plant");
        assert_eq!(plant.fmu.getVersion(), "2.0");
        plant.init(&[("h", 1e-4), ("u0[1]", 0.3)], None);
        let obs = Loaded::new(obs_path, "observer");
        obs.init(&[], Some(ObserverKind::TanwaniReduced));
        let n = model.dof();
        let (qv, yv) = (plant.vrs(&names("q", n)), obs.vrs(&names("y", n)));
        let (mut q, mut est) = (vec![0.0; n], vec![0.0; n]);
        for k in 0..200 {
            let t = k as f64 * 1e-3;
            assert_eq!(plant.fmu.getReal(&qv, &mut q), fmi2Status::Ok);
            assert_eq!(obs.fmu.setReal(&yv, &q), fmi2Status::Ok);
            assert_eq!(obs.fmu.doStep(t, 1e-3, fmi2True), fmi2Status::Ok);
            assert_eq!(plant.fmu.doStep(t, 1e-3, fmi2True), fmi2Status::Ok);
        }
        assert_eq!(obs.fmu.getReal(&obs.vrs(&names("q_hat", n)), &mut est), fmi2Status::Ok);
        assert!(est.iter().zip(&q).all(|(a, b)| a.is_finite() && b.is_finite()));
        // Refused calls come back as errors through this importer too.
        assert_eq!(plant.fmu.doStep(0.2, 1.5e-4, fmi2True), fmi2Status::Error);
        assert_eq!(plant.fmu.terminate(), fmi2Status::Ok);
        assert_eq!(obs.fmu.terminate(), fmi2Status::Ok);
    }
}

#[test]
fn plant_fmu_equals_the_core_stepper_bit_for_bit() {
    let model = Model::from_toml_str(THREE_DOF).unwrap();
    let b = fmus(&model, "plant-vs-core");
    let plant_path = &b.plant;
    let h = 1e-4;
    let x0 = [0.001, 0.0, -0.001, 0.3, -0.4, 0.5];
    let plant = Loaded::new(plant_path, "plant");
    plant.init(&[("h", h), ("q0[1]", x0[0]), ("q0[3]", x0[2]), ("u0[1]", x0[3]), ("u0[2]", x0[4]), ("u0[3]", x0[5])], None);
    let mut ps = PaoliSchatzman::new(&model, h).unwrap();
    ps.set_state(&x0[..3], &x0[3..]).unwrap();
    let out: Vec<String> = [names("q", 3), names("u", 3), names("gap", 2), names("percussion", 2)].concat();
    let (out_vr, f_vr, c_vr) = (plant.vrs(&out), plant.vrs(&names("f", 2)), plant.vrs(&names("contact", 2)));
    let mut got = vec![0.0; out.len()];
    let mut contact = [0i32; 2];
    let mut impacts = 0;
    for k in 0..3000 {
        let t = plant_time(k, h);
        // Communication steps of 1, 2 or 3 internal steps, inputs held.
        let sub = 1 + k % 3;
        let f = [0.5 + 3.0 * (2.0 * std::f64::consts::PI * 6.0 * t).sin(), -0.2];
        assert_eq!(plant.fmu.setReal(&f_vr, &f), fmi2Status::Ok);
        assert_eq!(plant.fmu.doStep(t, sub as f64 * h, fmi2False), fmi2Status::Ok);
        let mut perc = [0.0; 2];
        for _ in 0..sub {
            ps.step(&f).unwrap();
            for j in 0..2 {
                perc[j] += ps.percussion()[j];
            }
        }
        assert_eq!(plant.fmu.getReal(&out_vr, &mut got), fmi2Status::Ok);
        assert_eq!(plant.fmu.getBoolean(&c_vr, &mut contact), fmi2Status::Ok);
        let want: Vec<f64> = [ps.q(), ps.u(), ps.gaps(), &perc[..]].concat();
        assert_eq!(got, want, "step {}", k);
        for j in 0..2 {
            assert_eq!(contact[j] == fmi2True, perc[j] > 0.0);
        }
        impacts += (perc[0] > 0.0 || perc[1] > 0.0) as usize;
    }
    assert!(impacts > 10, "the run should contain impacts ({})", impacts);
}

/// FMU time after the communication steps 1, 2, 3, 1, 2, 3, ... of the test above.
fn plant_time(k: usize, h: f64) -> f64 {
    let steps: usize = (0..k).map(|i| 1 + i % 3).sum();
    steps as f64 * h
}

/// Samples of the chapter-7 oscillator: truth at 20 kHz, sampled every
/// 1 ms, contact flags over the interval each sample closes.
fn samples(model: &Model, count: usize) -> Vec<(Vec<f64>, f64, bool)> {
    let h = 5e-5;
    let mut ps = PaoliSchatzman::new(model, h).unwrap();
    ps.set_state(&[1.88e-3, -4.19e-3], &[0.26, 0.87]).unwrap();
    let mut out = Vec::new();
    let mut contact = false;
    for k in 0..count {
        let t = k as f64 * 1e-3;
        out.push((ps.q().to_vec(), chapter7_force(t), contact));
        contact = false;
        for j in 0..20 {
            ps.step(&[chapter7_force(t + j as f64 * h)]).unwrap();
            contact |= ps.contact(0);
        }
    }
    out
}

#[test]
fn observer_fmu_equals_the_core_observer_for_every_kind() {
    let model = Model::thesis_oscillator();
    let b = fmus(&model, "observer-vs-core");
    let obs_path = &b.observer;
    let dt = 1e-3;
    let data = samples(&model, 1500);
    assert!(data.iter().any(|s| s.2), "the samples should contain impacts");
    let mut ran = Vec::new();
    for kind in ObserverKind::ALL {
        // The reference: the core observer with the core's own defaults; the
        // passivity types get gains designed afresh in-process by the
        // default design the bundler uses (Kalman gains, or small-gains where
        // refused; the oscillator's friction contact as an LCS channel
        // where that works), without P when uncertified as the FMU runs them.
        let mut cfg = ObserverConfig::new(&model, kind, dt);
        if kind.is_passivity_type() {
            let (d, _, _) = impactobs_design::defaults::default_design(&model, dt, kind, &Default::default()).unwrap();
            let certified = d.certified();
            cfg.gains = d.gains.expect("gains for the oscillator at 1 ms");
            if !certified {
                cfg.gains.p.resize_mut(0, 0, 0.0);
            }
        }
        let Ok(mut reference) = observer::build(&model, &cfg) else {
            // Not applicable to this model (deadbeat): the FMU must refuse too.
            let fmu = Loaded::new(obs_path, kind.name());
            assert_eq!(fmu.fmu.setupExperiment(None, 0.0, None), fmi2Status::Ok);
            assert_eq!(fmu.fmu.setInteger(&[fmu.vr("observer")], &[kind as i32]), fmi2Status::Ok);
            assert_eq!(fmu.fmu.enterInitializationMode(), fmi2Status::Ok);
            assert_eq!(fmu.fmu.exitInitializationMode(), fmi2Status::Error, "{}", kind);
            continue;
        };
        let fmu = Loaded::new(obs_path, kind.name());
        fmu.init(&[], Some(kind));
        let (yv, fv, cv) = (fmu.vrs(&names("y", 2)), fmu.vr("f[1]"), fmu.vr("contact[1]"));
        let ov = fmu.vrs(&[names("q_hat", 2), names("u_hat", 2), vec!["estimate_time".to_string()]].concat());
        let mut got = vec![0.0; 5];
        for (k, (y, f, c)) in data.iter().enumerate() {
            let t = k as f64 * dt;
            assert_eq!(fmu.fmu.setReal(&yv, y), fmi2Status::Ok);
            assert_eq!(fmu.fmu.setReal(&[fv], &[*f]), fmi2Status::Ok);
            assert_eq!(fmu.fmu.setBoolean(&[cv], &[*c as i32]), fmi2Status::Ok);
            assert_eq!(fmu.fmu.doStep(t, dt, fmi2True), fmi2Status::Ok);
            reference.step(&Sample { y, f: &[*f], contact: &[*c] }).unwrap();
            assert_eq!(fmu.fmu.getReal(&ov, &mut got), fmi2Status::Ok);
            assert_eq!(&got[..2], reference.q_hat(), "{} q_hat at step {}", kind, k);
            assert_eq!(&got[2..4], reference.u_hat(), "{} u_hat at step {}", kind, k);
            let index = (k as i64 + reference.estimate_offset() as i64).max(0);
            assert_eq!(got[4], index as f64 * dt, "{} estimate_time at step {}", kind, k);
        }
        ran.push(kind);
    }
    assert!(ran.len() >= 6, "kinds that ran: {:?}", ran);
}

#[test]
fn case_ii_closed_loop_through_fmi_rs() {
    let model = Model::from_file(concat!(env!("CARGO_MANIFEST_DIR"), "/../core/models/two-mass-case2.toml")).unwrap();
    // The seed's §6.5 objective by name (the default is Kalman gains).
    let b = fmus_with(&model, "case2", &impactobs_design::defaults::Objectives::Named(Default::default()));
    let (obs_path, plant_path) = (&b.observer, &b.plant);
    let gains = GainsFile::from_json(&unzip_text(obs_path, "resources/gains.json")).unwrap();
    assert!(!gains.entry(ObserverKind::Passivity).unwrap().certified, "§6.5: basic LMI infeasible in case II");
    assert!(gains.entry(ObserverKind::ExtendedPassivity).unwrap().certified, "§6.5: extended LMI feasible in case II");
    let dt = 1e-3;
    let plant = Loaded::new(plant_path, "plant");
    plant.init(&[("h", dt), ("q0[1]", 0.01)], None);
    let obs = Loaded::new(obs_path, "observer");
    obs.init(&[("dt", dt)], Some(ObserverKind::ExtendedPassivity));
    let xv = plant.vrs(&[names("q", 2), names("u", 2)].concat());
    let ov = obs.vrs(&[names("q_hat", 2), names("u_hat", 2), vec!["estimate_time".into()]].concat());
    let (pc, pf) = (plant.vr("contact[1]"), plant.vr("f[1]"));
    let (oy, of, oc) = (obs.vr("y[1]"), obs.vr("f[1]"), obs.vr("contact[1]"));
    let (mut x, mut e, mut c) = (vec![0.0; 4], vec![0.0; 5], [0i32]);
    let mut truth = Vec::new();
    let mut last_err = f64::NAN;
    let mut first_err = f64::NAN;
    let minv = model.mass.clone().try_inverse().unwrap();
    for k in 0..3000 {
        let t = k as f64 * dt;
        let f = 10.0 * (5.25 * 2.0 * std::f64::consts::PI * t).sin();
        plant.fmu.getReal(&xv, &mut x);
        truth.push(x.clone());
        obs.fmu.setReal(&[oy, of], &[x[0], f]);
        obs.fmu.setBoolean(&[oc], &c);
        assert_eq!(obs.fmu.doStep(t, dt, fmi2True), fmi2Status::Ok);
        obs.fmu.getReal(&ov, &mut e);
        let j = (e[4] / dt).round() as usize;
        // The observer outputs u(t_j) (docs/estimate-instant.md (E1)): the
        // plant's scheme velocity plus half a step of its smooth forces.
        let tj = j as f64 * dt;
        let (q, u) = (DVector::from_column_slice(&truth[j][0..2]), DVector::from_column_slice(&truth[j][2..4]));
        let fj = DVector::from_element(1, 10.0 * (5.25 * 2.0 * std::f64::consts::PI * tj).sin());
        let acc = &minv * (&model.force_input * fj - &model.damping * &u - &model.stiffness * &q);
        let u_tj = &u + acc * (0.5 * dt);
        let want = [q[0], q[1], u_tj[0], u_tj[1]];
        let err = (0..4).map(|i| (e[i] - want[i]).abs()).fold(0.0, f64::max);
        if k == 1 {
            first_err = err;
        }
        last_err = err;
        plant.fmu.setReal(&[pf], &[f]);
        assert_eq!(plant.fmu.doStep(t, dt, fmi2True), fmi2Status::Ok);
        plant.fmu.getBoolean(&[pc], &mut c);
    }
    assert!(first_err > 1e-3, "initial error {}", first_err);
    assert!(last_err < 1e-12, "final error {} (q2, u1, u2 from y = q1)", last_err);
}

fn unzip_text(fmu: &Path, name: &str) -> String {
    let b = FMU2Builder::new(&fmu).unwrap();
    std::fs::read_to_string(b.unzipdir.path().join(name)).unwrap()
}

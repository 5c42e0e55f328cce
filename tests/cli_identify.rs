//! `impactobs identify` end to end: runs made by `impactobs simulate` from
//! models drawn at random (seeded) around the chapter-7 oscillator and the
//! §6.5 two-mass example, with the rig's sensor noise added here (2 µm on
//! positions, 0.05 N on force), identified from the nominal model as
//! template; the estimates are checked against the drawn truth (the
//! issue's bounds: K and D within 2 %, μ within 10 %, ε within 0.01). Bad
//! data and undetermined parameters fail with a message naming them and
//! write no model.

use impactobs_core::Model;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const DT: f64 = 5e-5;
const SIGMA_Q: f64 = 2e-6;
const SIGMA_F: f64 = 0.05;

fn tmp(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("cli_identify");
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn impactobs(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_impactobs")).args(args).output().expect("run impactobs")
}

fn ok(out: &Output) {
    assert!(out.status.success(), "failed: {}", String::from_utf8_lossy(&out.stderr));
}

fn assert_clean_failure(out: &Output, needles: &[&str]) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "expected failure ({:?}), stderr: {}", needles, err);
    for n in needles {
        assert!(err.contains(n), "stderr should mention {:?}: {}", n, err);
    }
    assert!(!err.contains("panicked"), "panic: {}", err);
}

/// `simulate` a model with AMP·sin(2π·HZ·t), then the rig's view of it: t,
/// q + noise, f + noise (the u, g, p columns dropped).
fn recorded_run(model: &Model, name: &str, seconds: f64, amp: f64, hz: f64, seed: u64) -> PathBuf {
    let model_path = tmp(&format!("{}.truth.toml", name));
    std::fs::write(&model_path, model.to_toml_string()).unwrap();
    let sim = tmp(&format!("{}.sim.csv", name));
    let steps = format!("{}", (seconds / DT).round() as u64);
    let sine = format!("{},{}", amp, hz);
    ok(&impactobs(&[
        "simulate", "--model", model_path.to_str().unwrap(), "--dt", &DT.to_string(), "--steps", &steps, "--force-sine", &sine, "--out",
        sim.to_str().unwrap(),
    ]));
    let text = std::fs::read_to_string(&sim).unwrap();
    let n = model.dof();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (nq, nf) = (Normal::new(0.0, SIGMA_Q).unwrap(), Normal::new(0.0, SIGMA_F).unwrap());
    let mut out = String::from("t");
    (1..=n).for_each(|i| out.push_str(&format!(",q{}", i)));
    out.push_str(",f1\n");
    for line in text.lines().skip(1) {
        let v: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
        out.push_str(&format!("{:?}", v[0]));
        for i in 0..n {
            out.push_str(&format!(",{:?}", v[1 + i] + nq.sample(&mut rng)));
        }
        let f = amp * (2.0 * std::f64::consts::PI * hz * v[0]).sin() + nf.sample(&mut rng);
        out.push_str(&format!(",{:?}\n", f));
    }
    let path = tmp(&format!("{}.run.csv", name));
    std::fs::write(&path, out).unwrap();
    path
}

fn identify(template: &Path, data: &[&Path], extra: &[&str], name: &str) -> (Output, PathBuf, serde_json::Value) {
    let out = tmp(&format!("{}.id.toml", name));
    let json = tmp(&format!("{}.report.json", name));
    let _ = std::fs::remove_file(&out);
    let _ = std::fs::remove_file(&json);
    let mut args = vec!["identify", "--template", template.to_str().unwrap(), "--out", out.to_str().unwrap(), "--json", json.to_str().unwrap()];
    for d in data {
        args.extend(["--data", d.to_str().unwrap()]);
    }
    args.extend(extra);
    let o = impactobs(&args);
    let report = std::fs::read_to_string(&json).map(|t| serde_json::from_str(&t).unwrap()).unwrap_or(serde_json::Value::Null);
    (o, out, report)
}

fn within(name: &str, got: f64, truth: f64, rel: f64) {
    assert!((got - truth).abs() <= rel * truth.abs(), "{}: identified {} vs truth {} (more than {} % off)", name, got, truth, rel * 100.0);
}

/// Every free entry against the truth, and the model loads in the other commands.
fn check(id_path: &Path, truth: &Model) {
    let id = Model::from_file(id_path).unwrap();
    let n = truth.dof();
    for i in 0..n {
        for j in 0..n {
            if truth.stiffness[(i, j)] != 0.0 {
                within(&format!("K[{}][{}]", i + 1, j + 1), id.stiffness[(i, j)], truth.stiffness[(i, j)], 0.02);
            }
            if truth.damping[(i, j)] != 0.0 {
                within(&format!("D[{}][{}]", i + 1, j + 1), id.damping[(i, j)], truth.damping[(i, j)], 0.02);
            }
        }
    }
    for (l, (a, b)) in id.friction.iter().zip(&truth.friction).enumerate() {
        within(&format!("mu[{}]", l + 1), a.mu, b.mu, 0.10);
    }
    for (j, (a, b)) in id.constraints.iter().zip(&truth.constraints).enumerate() {
        assert!((a.restitution - b.restitution).abs() <= 0.01, "restitution[{}]: {} vs truth {}", j + 1, a.restitution, b.restitution);
    }
    assert_eq!(id.mass, truth.mass, "masses stay fixed");
    let p = id_path.to_str().unwrap();
    ok(&impactobs(&["simulate", "--model", p, "--dt", "1e-4", "--steps", "10", "--out", tmp("load.csv").to_str().unwrap()]));
    ok(&impactobs(&["design", "--model", p, "--observer", "passivity", "--dt", "1e-3", "--json"]));
}

/// The chapter-7 oscillator (7.1)–(7.2) with k1, k2, k3, d1, d2, μ1, μ2 and ε drawn around the seed's values.
fn random_oscillator(rng: &mut ChaCha8Rng) -> Model {
    let mut m = Model::thesis_oscillator();
    let mut draw = |x: f64, spread: f64| x * (1.0 + rng.gen_range(-spread..spread));
    let (k1, k2, k3) = (draw(5195.0, 0.15), draw(1004.0, 0.15), draw(953.0, 0.15));
    m.stiffness = nalgebra::dmatrix![k1 + k3, -k3; -k3, k2 + k3];
    m.damping = nalgebra::dmatrix![draw(1.0, 0.2), 0.0; 0.0, draw(1.15, 0.2)];
    m.friction[0].mu = draw(0.04, 0.2);
    m.friction[1].mu = draw(0.035, 0.2);
    // ε around 0.1: at the seed's 0.056 some drawn oscillators rebound by
    // less than a few noise levels (docs/identify.md, limits).
    m.constraints[0].restitution = draw(0.1, 0.3);
    m
}

/// The §6.5 two-mass example with a friction contact on mass 1 (core/models/two-mass-friction.toml), drawn around it.
fn random_two_mass(rng: &mut ChaCha8Rng) -> Model {
    let mut m = Model::from_file(template("two-mass-friction.toml")).unwrap();
    let mut draw = |x: f64, spread: f64| x * (1.0 + rng.gen_range(-spread..spread));
    let (k1, k2, d1, d2) = (draw(1500.0, 0.15), draw(1500.0, 0.15), draw(0.5, 0.2), draw(0.5, 0.2));
    m.stiffness = nalgebra::dmatrix![k1 + k2, -k2; -k2, k2];
    m.damping = nalgebra::dmatrix![d1 + d2, -d2; -d2, d2];
    m.friction[0].mu = draw(0.1, 0.2);
    m.constraints[0].restitution = draw(0.8, 0.1);
    m
}

fn template(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("core/models").join(name)
}

#[test]
fn recovers_random_chapter7_oscillators() {
    for seed in [1u64, 2] {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let truth = random_oscillator(&mut rng);
        let name = format!("osc{}", seed);
        let run = recorded_run(&truth, &name, 10.0, 25.0, 8.5, 100 + seed);
        let (out, id, report) = identify(&template("thesis-oscillator.toml"), &[&run], &[], &name);
        ok(&out);
        check(&id, &truth);
        let params = report["parameters"].as_array().unwrap();
        assert_eq!(params.len(), 8, "3 K, 2 D, 2 mu, 1 restitution entries: {}", report);
        assert!(params.iter().all(|p| p["std_error"].as_f64().unwrap() > 0.0));
        assert!(report["restitution"]["impacts"].as_array().unwrap().len() > 20);
    }
}

#[test]
fn recovers_random_two_mass_models_from_two_runs() {
    for seed in [3u64, 4] {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let truth = random_two_mass(&mut rng);
        let name = format!("two{}", seed);
        let a = recorded_run(&truth, &format!("{}a", name), 6.0, 10.0, 5.25, 200 + seed);
        let b = recorded_run(&truth, &format!("{}b", name), 6.0, 14.0, 3.0, 300 + seed);
        let (out, id, _) = identify(&template("two-mass-friction.toml"), &[&a, &b], &[], &name);
        ok(&out);
        check(&id, &truth);
    }
}

#[test]
fn a_block_that_never_moves_leaves_its_friction_undetermined() {
    // Force on mass 2 only, mass 1 held by friction far beyond the spring force.
    let mut truth = Model::from_file(template("two-mass-friction.toml")).unwrap();
    truth.force_input = nalgebra::dmatrix![0.0; 1.0];
    truth.friction[0].mu = 5.0;
    let run = recorded_run(&truth, "stuck", 3.0, 10.0, 5.25, 7);
    let tpl = tmp("stuck.template.toml");
    std::fs::write(&tpl, truth.to_toml_string()).unwrap();
    let (out, id, report) = identify(&tpl, &[&run], &[], "stuck");
    assert_clean_failure(&out, &["friction[1].mu", "no model was written"]);
    assert!(!id.exists(), "no model is written");
    let mu = report["parameters"].as_array().unwrap().iter().find(|p| p["name"] == "friction[1].mu").unwrap().clone();
    assert_eq!(mu["determined"], false);
    assert!(mu["estimate"].is_null(), "an undetermined parameter gets no number: {}", mu);
    // Mass 2's own entries are still identified.
    let k22 = report["parameters"].as_array().unwrap().iter().find(|p| p["name"] == "system.stiffness[2][2]").unwrap().clone();
    within("K[2][2]", k22["estimate"].as_f64().unwrap(), truth.stiffness[(1, 1)], 0.02);
}

#[test]
fn bad_data_is_refused_naming_the_problem() {
    let truth = Model::thesis_oscillator();
    let tpl = template("thesis-oscillator.toml");
    let run = recorded_run(&truth, "bad", 1.0, 25.0, 8.5, 9);
    let text = std::fs::read_to_string(&run).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let write = |name: &str, lines: &[String]| {
        let p = tmp(name);
        std::fs::write(&p, lines.join("\n") + "\n").unwrap();
        p
    };
    let owned: Vec<String> = lines.iter().map(|s| s.to_string()).collect();

    let mut nan = owned.clone();
    let mut fields: Vec<String> = nan[500].split(',').map(String::from).collect();
    fields[2] = "NaN".into();
    nan[500] = fields.join(",");
    let (out, id, _) = identify(&tpl, &[&write("nan.csv", &nan)], &[], "nan");
    assert_clean_failure(&out, &["row 500", "`q2`", "NaN"]);
    assert!(!id.exists());

    let mut gap = owned.clone();
    gap.drain(1000..1100);
    let (out, _, _) = identify(&tpl, &[&write("gap.csv", &gap)], &[], "gap");
    assert_clean_failure(&out, &["gap or non-uniform sampling at row 1000"]);

    let (out, _, _) = identify(&tpl, &[&write("short.csv", &owned[..600])], &[], "short");
    assert_clean_failure(&out, &["too short"]);

    let still = recorded_run(&truth, "still", 1.0, 0.0, 8.5, 10);
    let (out, _, _) = identify(&tpl, &[&still], &[], "still");
    assert_clean_failure(&out, &["no excitation"]);

    // The stop 1 m away: never reached, so its restitution is undetermined.
    let mut far = truth.clone();
    far.constraints[0].offset = 1.0;
    let far_run = recorded_run(&far, "far", 2.0, 25.0, 8.5, 11);
    let far_tpl = tmp("far.template.toml");
    std::fs::write(&far_tpl, far.to_toml_string()).unwrap();
    let (out, id, _) = identify(&far_tpl, &[&far_run], &[], "far");
    assert_clean_failure(&out, &["constraint[1].restitution", "no impact"]);
    assert!(!id.exists());
    // ... unless the template fixes it.
    let fixed = far.to_toml_string() + "\n[identify]\nfree = [\"stiffness\", \"damping\", \"friction\"]\n";
    std::fs::write(&far_tpl, fixed).unwrap();
    let (out, id, _) = identify(&far_tpl, &[&far_run], &[], "far-fixed");
    ok(&out);
    assert_eq!(Model::from_file(&id).unwrap().constraints[0].restitution, truth.constraints[0].restitution);
}

#[test]
fn runs_without_force_columns_take_the_applied_force() {
    // simulate's own CSV (no f column, no noise): the force from --force-sine.
    let sim = tmp("plain.csv");
    ok(&impactobs(&["simulate", "--dt", "5e-5", "--steps", "60000", "--force-sine", "25,8.5", "--out", sim.to_str().unwrap()]));
    let tpl = template("thesis-oscillator.toml");
    let (out, _, _) = identify(&tpl, &[&sim], &[], "plain-noforce");
    assert_clean_failure(&out, &["no force columns", "--force-sine"]);
    let (out, id, _) = identify(&tpl, &[&sim], &["--force-sine", "25,8.5"], "plain");
    ok(&out);
    check(&id, &Model::thesis_oscillator());
}

//! `impactobs identify` end to end: runs made by `impactobs simulate` from
//! models drawn at random (seeded) around the chapter-7 oscillator and the
//! §6.5 two-mass example, with the rig's sensor noise added here (2 µm on
//! positions, 0.05 N on force), identified from the nominal model as
//! template; the estimates are checked against the drawn truth (the
//! issue's bounds: K and D within 2 %, μ within 10 %, ε within 0.01).
//! Restitution on compare's truth (Fig. 7.5 law, Moreau) against the law,
//! the output-error refinement with a clean force against the truth and
//! its own standard errors, LCM-log input against the same run as CSV, and
//! observers designed on the identified model against the same observers
//! on the true model in `compare`. Bad data and undetermined parameters
//! fail with a message naming them and write no model.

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
    recorded(model, name, seconds, amp, hz, seed, true)
}

/// As [`recorded_run`]; without the force column when `with_force` is false
/// (the force is then given to identify by --force-sine, noise-free).
fn recorded(model: &Model, name: &str, seconds: f64, amp: f64, hz: f64, seed: u64, with_force: bool) -> PathBuf {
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
    out.push_str(if with_force { ",f1\n" } else { "\n" });
    for line in text.lines().skip(1) {
        let v: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
        out.push_str(&format!("{:?}", v[0]));
        for i in 0..n {
            out.push_str(&format!(",{:?}", v[1 + i] + nq.sample(&mut rng)));
        }
        let f = amp * (2.0 * std::f64::consts::PI * hz * v[0]).sin() + nf.sample(&mut rng);
        if with_force {
            out.push_str(&format!(",{:?}", f));
        }
        out.push('\n');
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
    m.constraints[0].restitution = draw(0.056, 0.3);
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
    // Two amplitudes (§7.2's second stage fits μ against runs at several).
    for seed in [1u64, 2] {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let truth = random_oscillator(&mut rng);
        let name = format!("osc{}", seed);
        let a = recorded_run(&truth, &format!("{}a", name), 6.0, 25.0, 8.5, 100 + seed);
        let b = recorded_run(&truth, &format!("{}b", name), 6.0, 20.0, 8.5, 110 + seed);
        let (out, id, report) = identify(&template("thesis-oscillator.toml"), &[&a, &b], &[], &name);
        ok(&out);
        check(&id, &truth);
        let params = report["parameters"].as_array().unwrap();
        assert_eq!(params.len(), 8, "3 K, 2 D, 2 mu, 1 restitution entries: {}", report);
        assert!(params.iter().all(|p| p["std_error"].as_f64().unwrap() > 0.0));
        assert!(report["restitution"]["impacts"].as_array().unwrap().len() > 20);
        // The force's 0.05 N would bias output error: it is not run, and the report says why.
        assert_eq!(report["fit"]["output_error_adopted"], false);
        assert!(report["fit"]["output_error_note"].as_str().unwrap().contains("force noise"), "{}", report["fit"]);
        let f = report["fit"]["force_noise"][0].as_f64().unwrap();
        assert!((f - SIGMA_F).abs() < 0.1 * SIGMA_F, "force noise level read from the data: {}", f);
    }
}

#[test]
fn output_error_refines_with_a_clean_force() {
    // Force known exactly (--force-sine), positions with 2 µm noise: the
    // output-error stage runs, fits down to the noise level and its
    // standard errors cover the truth.
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let truth = random_oscillator(&mut rng);
    let run = recorded(&truth, "clean", 6.0, 25.0, 8.5, 105, false);
    let (out, id, report) = identify(&template("thesis-oscillator.toml"), &[&run], &["--force-sine", "25,8.5"], "clean");
    ok(&out);
    check(&id, &truth);
    let fit = &report["fit"];
    assert_eq!(fit["output_error_adopted"], true, "{}", fit);
    let oe = &fit["output_error"];
    let rms = oe["residual_rms"].as_f64().unwrap();
    assert!((rms - SIGMA_Q).abs() < 0.1 * SIGMA_Q, "output-error residual {} m should be the position noise {} m", rms, SIGMA_Q);
    assert!(oe["segments"].as_u64().unwrap() >= 16 && oe["converged"] == true, "{}", oe);
    let model = Model::from_file(&id).unwrap();
    for p in report["parameters"].as_array().unwrap() {
        let name = p["name"].as_str().unwrap();
        let (est, se) = (p["estimate"].as_f64().unwrap(), p["std_error"].as_f64().unwrap());
        let t = match name {
            "system.stiffness[1][1]" => truth.stiffness[(0, 0)],
            "system.stiffness[1][2]" => truth.stiffness[(0, 1)],
            "system.stiffness[2][2]" => truth.stiffness[(1, 1)],
            "system.damping[1][1]" => truth.damping[(0, 0)],
            "system.damping[2][2]" => truth.damping[(1, 1)],
            "friction[1].mu" => truth.friction[0].mu,
            "friction[2].mu" => truth.friction[1].mu,
            "constraint[1].restitution" => continue,
            other => panic!("unexpected parameter {}", other),
        };
        assert!(p["equation_error"]["estimate"].is_f64(), "the stage-1 value is kept in the report: {}", p);
        assert!((est - t).abs() <= 5.0 * se, "{}: {} ± {} vs truth {}", name, est, se, t);
    }
    assert_eq!(model.mass, truth.mass);
}

/// compare's truth (Moreau, Fig. 7.5 law) measured at 20 kHz: its dump
/// as identify's data.
fn compare_dump(name: &str, seconds: f64, extra: &[&str]) -> (PathBuf, serde_json::Value) {
    let dir = tmp(name);
    let _ = std::fs::remove_dir_all(&dir);
    let dump = dir.join("dump");
    let mut args = vec!["compare", "--duration", &seconds.to_string(), "--dt", "5e-5", "--out", dir.to_str().unwrap(), "--dump", dump.to_str().unwrap()]
        .into_iter()
        .map(String::from)
        .collect::<Vec<_>>();
    args.extend(extra.iter().map(|s| s.to_string()));
    let argv: Vec<&str> = args.iter().map(|s| s.as_str()).collect();
    ok(&impactobs(&argv));
    let table = serde_json::from_str(&std::fs::read_to_string(dir.join("table.json")).unwrap()).unwrap();
    (dump.join("measurements_dt5e-5.csv"), table)
}

#[test]
fn restitution_on_compares_truth_without_the_contact_interval_bias() {
    // §7.2's ratio of the velocities at the ends of each contact interval
    // is biased low by the forces acting during it (compare reports it);
    // the fit through each impact is not. The measurements have y1, y2
    // (G measures the positions) and the force with its noise.
    let (meas, table) = compare_dump("cmp-restitution", 5.0, &[]);
    let (out, _, report) =
        identify(&template("thesis-oscillator.toml"), &[&meas], &["--restitution-range", "0.2,0.5"], "cmp-restitution");
    ok(&out);
    let law = table["restitution"]["mean_true_law_0.2_0.5"].as_f64().unwrap();
    let ratio = table["restitution"]["mean_estimate_0.2_0.5"].as_f64().unwrap();
    let eps = report["parameters"].as_array().unwrap().iter().find(|p| p["name"] == "constraint[1].restitution").unwrap()["estimate"]
        .as_f64()
        .unwrap();
    assert!((eps - law).abs() <= 0.01, "identified ε {} vs the truth's law {} on [0.2, 0.5] m/s", eps, law);
    assert!((ratio - law).abs() > 0.01, "the contact-interval ratio {} was expected biased against {}", ratio, law);
    assert!(report["restitution"]["impacts_used"][0].as_u64().unwrap() >= 10);
}

/// Writes a run CSV (t, q.., f1) as an LCM log of measurement_t on
/// `channel` (and a few events on another), with event `bad` not a
/// measurement_t and the 49 events after `lost` missing.
fn csv_to_lcm(csv: &Path, lcm: &Path, channel: &str, bad: Option<usize>, lost: Option<usize>) {
    use impactobs_lcm::logfile::LogWriter;
    use impactobs_lcm::types::Measurement;
    let text = std::fs::read_to_string(csv).unwrap();
    let mut w = LogWriter::new(std::fs::File::create(lcm).unwrap()).unwrap();
    for (k, line) in text.lines().skip(1).enumerate() {
        let v: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
        let p = v.len() - 2;
        let msg = Measurement {
            utime: (v[0] * 1e6).round() as i64,
            num_outputs: p as i32,
            y: v[1..1 + p].to_vec(),
            num_inputs: 1,
            f: vec![v[1 + p]],
            num_contacts: 1,
            contact: vec![false],
        };
        let mut data = msg.encode().unwrap();
        if bad == Some(k) {
            data[0] ^= 0xff; // fingerprint broken
        }
        if lost.is_some_and(|d| k > d && k < d + 50) {
            continue;
        }
        w.write_event(msg.utime, channel.as_bytes(), &data).unwrap();
        if k % 1000 == 0 {
            w.write_event(msg.utime, b"OTHER", b"x").unwrap();
        }
    }
    w.finish().unwrap();
}

#[test]
fn lcm_logs_of_measurements_give_the_csv_result() {
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let truth = random_oscillator(&mut rng);
    let csv = recorded_run(&truth, "lcm", 4.0, 25.0, 8.5, 106);
    let log = tmp("lcm.log");
    csv_to_lcm(&csv, &log, "IMPACTOBS_MEASUREMENT", None, None);
    let tpl = template("thesis-oscillator.toml");
    let (o1, id1, r1) = identify(&tpl, &[&csv], &[], "lcm-csv");
    let (o2, id2, r2) = identify(&tpl, &[&log], &[], "lcm-log");
    ok(&o1);
    ok(&o2);
    // Same samples; t from utime (integer µs) differs from the CSV's in the
    // last bits, which moves where LM stops within its tolerance.
    for (a, b) in r1["parameters"].as_array().unwrap().iter().zip(r2["parameters"].as_array().unwrap()) {
        assert_eq!(a["name"], b["name"]);
        let (x, y) = (a["estimate"].as_f64().unwrap(), b["estimate"].as_f64().unwrap());
        assert!((x - y).abs() <= 1e-5 * x.abs(), "{}: {} from the CSV, {} from the LCM log", a["name"], x, y);
    }
    check(&id1, &truth);
    check(&id2, &truth);

    let (out, _, _) = identify(&tpl, &[&log], &["--channel", "RIG"], "lcm-channel");
    assert_clean_failure(&out, &["no measurement_t event on channel \"RIG\"", "--channel"]);
    let bad = tmp("lcm-bad.log");
    csv_to_lcm(&csv, &bad, "IMPACTOBS_MEASUREMENT", Some(3000), None);
    let (out, id, _) = identify(&tpl, &[&bad], &[], "lcm-bad");
    assert_clean_failure(&out, &["event 3001", "not a measurement_t"]);
    assert!(!id.exists());
    let gap = tmp("lcm-gap.log");
    csv_to_lcm(&csv, &gap, "IMPACTOBS_MEASUREMENT", None, Some(3000));
    let (out, _, _) = identify(&tpl, &[&gap], &[], "lcm-gap");
    assert_clean_failure(&out, &["gap or non-uniform sampling at row 3002"]);
}

/// e_u_rel of every row of compare's table.json, by (observer, objective, dt).
fn e_u_rel(table: &serde_json::Value) -> Vec<(String, f64)> {
    table["rows"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| (format!("{} {} {}", r["observer"], r["objective"], r["dt"]), r["e_u_rel"].as_f64().unwrap()))
        .collect()
}

fn compare_on(truth: &Path, model: &Path, name: &str) -> Vec<(String, f64)> {
    let dir = tmp(name);
    ok(&impactobs(&[
        "compare", "--duration", "3", "--model", model.to_str().unwrap(), "--truth-model", truth.to_str().unwrap(), "--out", dir.to_str().unwrap(),
    ]));
    e_u_rel(&serde_json::from_str(&std::fs::read_to_string(dir.join("table.json")).unwrap()).unwrap())
}

#[test]
fn observers_on_the_identified_model_do_as_well_as_on_the_true_one() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let truth = random_oscillator(&mut rng);
    let run = recorded_run(&truth, "obs", 6.0, 25.0, 8.5, 107);
    let (out, id, _) = identify(&template("thesis-oscillator.toml"), &[&run], &[], "obs");
    ok(&out);
    let truth_path = tmp("obs.truth.toml");
    let on_truth = compare_on(&truth_path, &truth_path, "obs-true");
    let on_id = compare_on(&truth_path, &id, "obs-id");
    assert_eq!(on_truth.len(), on_id.len(), "the same rows run");
    for ((row, a), (row2, b)) in on_truth.iter().zip(&on_id) {
        assert_eq!(row, row2);
        assert!(*b <= 1.5 * a, "{}: e_u_rel {} on the identified model, {} on the true model", row, b, a);
    }
    // The bound has teeth: 5 % off in k1 + k3 breaks it for some observer.
    let mut off = truth.clone();
    off.stiffness[(0, 0)] *= 1.05;
    let off_path = tmp("obs.off.toml");
    std::fs::write(&off_path, off.to_toml_string()).unwrap();
    let on_off = compare_on(&truth_path, &off_path, "obs-off");
    assert!(on_truth.iter().zip(&on_off).any(|((_, a), (_, b))| *b > 1.5 * a), "a 5 % stiffness error should show: {:?} vs {:?}", on_off, on_truth);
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

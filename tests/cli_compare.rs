//! `impactobs compare` on the default virtual chapter-7 experiment, read
//! back from table.json: the ordering of the seed's Table 7.2, the
//! contract of table.json, the figures, and bad arguments.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn run(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_impactobs")).arg("compare").args(args).output().expect("run impactobs")
}

fn out_dir(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn table(dir: &Path) -> Value {
    let text = std::fs::read_to_string(dir.join("table.json")).expect("table.json written");
    serde_json::from_str(&text).expect("table.json is JSON")
}

fn row<'a>(t: &'a Value, name: &str) -> &'a Value {
    t["rows"].as_array().unwrap().iter().find(|r| r["observer"] == name).unwrap_or_else(|| panic!("no row {}", name))
}

fn num(r: &Value, key: &str) -> f64 {
    r[key].as_f64().unwrap_or_else(|| panic!("{} of {} is not a number", key, r["observer"]))
}

/// table.json's "tanwani_split": the measured relative difference of the
/// two Tanwani e_u, inside the bound their structures allow, which in turn
/// is far below the seed's split.
fn split_within_structural_gap(t: &Value) {
    let (tr, tf) = (row(t, "tanwani-reduced"), row(t, "tanwani-full"));
    let s = &t["tanwani_split"];
    let measured = (num(tf, "e_u") - num(tr, "e_u")) / num(tr, "e_u");
    assert!((num(s, "measured") - measured).abs() < 1e-12, "{} vs {}", num(s, "measured"), measured);
    let gap = num(s, "structural_gap");
    assert!(measured.abs() <= gap, "Tanwani reduced and full differ by {:.3} % in e_u, above the structural gap {:.3} %", 100.0 * measured, 100.0 * gap);
    assert!(gap < 0.2 * num(s, "seed"), "gap {} vs the seed's split {}", gap, num(s, "seed"));
}

#[test]
fn default_experiment_reproduces_the_ordering_of_table_7_2() {
    let dir = out_dir("compare-default");
    let out = run(&["--out", dir.to_str().unwrap()]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "compare failed: {}\n{}", stdout, String::from_utf8_lossy(&out.stderr));
    assert!(stdout.contains("e_u^rel [%]") && stdout.contains("Baumann & Leine"), "{}", stdout);
    let t = table(&dir);

    // Contract: one row per run observer with the DESIGN.md keys.
    for r in t["rows"].as_array().unwrap() {
        for key in ["e_q", "e_u", "e_q_rel", "e_u_rel"] {
            assert!(num(r, key).is_finite() && num(r, key) >= 0.0, "{} {}", r["observer"], key);
        }
        assert!(r["inputs"].as_array().unwrap().iter().all(|x| x.is_string()));
    }
    let (bl, tr, tf, sim) = (row(&t, "baumann-leine"), row(&t, "tanwani-reduced"), row(&t, "tanwani-full"), row(&t, "simulation"));
    assert_eq!(bl["inputs"], serde_json::json!(["f", "chi"]));
    assert_eq!(tr["inputs"], serde_json::json!(["f", "q"]));
    assert_eq!(sim["inputs"], serde_json::json!(["f"]));

    // The experiment is the one §7.5 describes: primary impacts at |γ⁻| in [0.2, 0.5] m/s.
    let e = &t["experiment"];
    let (primary, in_range) = (num(e, "primary_impacts"), num(e, "primary_impacts_in_0.2_0.5"));
    assert!(primary > 500.0 && in_range >= 0.9 * primary, "impacts: {} primary, {} in range", primary, in_range);

    // Ordering of Table 7.2 among its four columns.
    for key in ["e_q", "e_u"] {
        // Simulation far worst.
        for r in [bl, tr, tf] {
            assert!(num(sim, key) > 2.0 * num(r, key), "{}: simulation {} vs {} {}", key, num(sim, key), r["observer"], num(r, key));
        }
        // Baumann & Leine worse than both Tanwani observers.
        for r in [tr, tf] {
            assert!(num(bl, key) > 2.0 * num(r, key), "{}: baumann-leine {} vs {} {}", key, num(bl, key), r["observer"], num(r, key));
        }
    }
    // The Tanwani observers give the smallest velocity errors of all runs.
    // (The seed's 1.8 % vs 2.0 % split between them is not reproduced:
    // both use the measured positions in ĥ, so they differ only by the
    // L2 (q − q̂) feedback, whose effect the structural gap bounds.)
    for r in t["rows"].as_array().unwrap() {
        if r["observer"] != "tanwani-reduced" && r["observer"] != "tanwani-full" {
            assert!(num(r, "e_u") > num(tr, "e_u") && num(r, "e_u") > num(tf, "e_u"), "{} has a smaller e_u", r["observer"]);
        }
    }
    split_within_structural_gap(&t);
    // Tanwani reduced outputs measured positions: its e_q is the noise,
    // E‖n‖ = σ √(π/2) for two components with σ = 2 µm.
    let sigma = num(e, "sigma_y");
    let expect = sigma * (std::f64::consts::PI / 2.0).sqrt();
    assert!((num(tr, "e_q") - expect).abs() < 0.05 * expect, "e_q of tanwani-reduced {} vs noise {}", num(tr, "e_q"), expect);

    // Discrete observers: one row per applicable design, otherwise listed with a reason.
    discrete_rows_or_reasons(&t);
    // Today's rows (the default small-gains design at Δt = 1 ms) come first
    // under their observer's name.
    for kind in ["passivity", "extended-passivity"] {
        let r = row(&t, kind);
        assert_eq!((r["objective"].as_str(), r["certified"].as_bool(), num(r, "dt")), (Some("small-gains"), Some(true), 1e-3));
    }
    assert!(sim["objective"].is_null() && sim["certified"].is_null() && num(sim, "dt") == 1e-3);
    // §7.2's restitution estimate lands near the truth's law in [0.2, 0.5] m/s.
    let r = &t["restitution"];
    let (est, law) = (num(r, "mean_estimate_0.2_0.5"), num(r, "mean_true_law_0.2_0.5"));
    assert!((law - 0.056).abs() < 0.005, "truth law mean {}", law);
    assert!(est > 0.5 * law && est < 1.2 * law, "estimated {} vs law {}", est, law);

    for f in ["fig_7_5_restitution.png", "fig_7_6_transient.png", "fig_7_6_converged.png", "fig_7_8_moving_window.png", "fig_tanwani_gap.png"] {
        let meta = std::fs::metadata(dir.join(f)).unwrap_or_else(|_| panic!("{} missing", f));
        assert!(meta.len() > 10_000, "{} is too small", f);
    }
}

/// Every (observer, objective) of the chapter-6 observers at every Δt that
/// runs them is either a row (with "objective", "certified" and "dt") or in
/// "not_run" with a reason (refused or diverged).
fn discrete_rows_or_reasons(t: &Value) {
    let rows = t["rows"].as_array().unwrap();
    let not_run = t["not_run"].as_array().expect("table.json has \"not_run\"");
    let mut dts: Vec<f64> = rows.iter().chain(not_run).filter(|r| r["observer"] == "deadbeat" || r["objective"].is_string()).map(|r| num(r, "dt")).collect();
    dts.dedup();
    assert!(!dts.is_empty());
    for dt in dts {
        let mut jobs: Vec<(&str, Value)> = vec![("deadbeat", Value::Null)];
        for kind in ["passivity", "extended-passivity"] {
            for obj in ["small-gains", "feasibility", "kalman", "robust"] {
                jobs.push((kind, Value::from(obj)));
            }
        }
        for (kind, obj) in jobs {
            let at = |r: &&Value| r["observer"] == kind && r["objective"] == obj && num(r, "dt") == dt;
            let ran: Vec<&Value> = rows.iter().filter(at).collect();
            let sk: Vec<&Value> = not_run.iter().filter(at).collect();
            assert_eq!(ran.len() + sk.len(), 1, "{} {} at {} must be run or not run, once", kind, obj, dt);
            for s in sk {
                assert!(!s["reason"].as_str().unwrap().is_empty());
            }
            for r in ran {
                if kind != "deadbeat" {
                    assert!(r["certified"].is_boolean(), "{} {}: certified is {:?}", kind, obj, r["certified"]);
                }
                for key in ["e_u_rel", "e_q_rel", "e_u_rel_after_transient", "e_q_rel_after_transient"] {
                    assert!(num(r, key).is_finite(), "{} {} at {}: {} not finite", kind, obj, dt, key);
                }
            }
        }
    }
}

/// The row of `name` at Δt `dt` (the first design for the passivity type).
fn row_at<'a>(t: &'a Value, name: &str, dt: f64) -> &'a Value {
    t["rows"].as_array().unwrap().iter().find(|r| r["observer"] == name && num(r, "dt") == dt).unwrap_or_else(|| panic!("no row {} at {}", name, dt))
}

/// y = q1 only (core/models/thesis-oscillator-q1.toml): the chapter-6 rows
/// run (the Tanwani observers cannot), the Kalman rows are labelled
/// uncertified, `--dt6` runs them on a finer sampling of the same truth,
/// with the chapter-5 rows at that Δt too, and leaves every 1 ms row unchanged.
#[test]
fn q1_model_runs_the_chapter6_rows_at_the_requested_dt() {
    let q1 = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("core/models/thesis-oscillator-q1.toml");
    let (a, b) = (out_dir("compare-q1-1ms"), out_dir("compare-q1-dt6"));
    for (d, extra) in [(&a, None), (&b, Some(["--dt6", "2e-4"]))] {
        let mut args = vec!["--model", q1.to_str().unwrap(), "--duration", "10", "--out", d.to_str().unwrap()];
        args.extend(extra.into_iter().flatten());
        let out = run(&args);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(stdout.contains("every observer at this step") && stdout.contains("UNCERTIFIED"), "{}", stdout);
    }
    let (ta, tb) = (table(&a), table(&b));
    for t in [&ta, &tb] {
        discrete_rows_or_reasons(t);
        let kalman: Vec<&Value> = t["rows"].as_array().unwrap().iter().filter(|r| r["objective"] == "kalman").collect();
        assert_eq!(kalman.len(), 2, "basic and extended Kalman rows");
        for r in kalman {
            assert_eq!(r["certified"], false, "(6.40) cannot certify Kalman gains with y = q1");
            assert!(num(r, "e_u_rel") < 0.1, "{}: e_u^rel {}", r["observer"], num(r, "e_u_rel"));
        }
        let not_run = t["not_run"].as_array().unwrap();
        assert!(not_run.iter().any(|s| s["observer"] == "tanwani-reduced"));
    }
    assert_eq!(num(&tb["experiment"], "dt6"), 2e-4);
    for r in tb["rows"].as_array().unwrap() {
        let chapter6 = ["passivity", "extended-passivity", "deadbeat"].contains(&r["observer"].as_str().unwrap());
        if chapter6 {
            assert_eq!(num(r, "dt"), 2e-4, "{}", r["observer"]);
        }
    }
    // The 1 ms stream is untouched by the finer one; the chapter-5 rows run at both.
    for name in ["baumann-leine", "simulation"] {
        assert_eq!(row_at(&ta, name, 1e-3), row_at(&tb, name, 1e-3));
        assert_ne!(row_at(&tb, name, 2e-4)["e_u_rel"], row_at(&tb, name, 1e-3)["e_u_rel"]);
    }
}

/// Issue 9's y = q target: at a finer Δt the Kalman-gain observers beat the
/// open-loop simulation on the default 100 s experiment (both with and
/// without certificate; at 1 ms the Paoli–Schatzman step itself limits them).
#[test]
fn kalman_rows_at_a_finer_dt_beat_the_open_loop_simulation_with_y_q() {
    let dir = out_dir("compare-dt6");
    let out = run(&["--dt6", "2e-4", "--out", dir.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let t = table(&dir);
    // The open-loop row at the same Δt.
    let sim = num(row_at(&t, "simulation", 2e-4), "e_u_rel");
    for r in t["rows"].as_array().unwrap().iter().filter(|r| r["objective"] == "kalman") {
        println!("{} kalman: e_u^rel {:.3} % (simulation at 0.2 ms {:.3} %)", r["observer"], 100.0 * num(r, "e_u_rel"), 100.0 * sim);
        assert!(num(r, "e_u_rel") < sim, "{}: {} vs simulation {}", r["observer"], num(r, "e_u_rel"), sim);
    }
}

#[test]
fn same_seed_same_table_other_seed_other_noise() {
    let (a, b, c) = (out_dir("compare-a"), out_dir("compare-b"), out_dir("compare-c"));
    for (d, seed) in [(&a, "5"), (&b, "5"), (&c, "6")] {
        let out = run(&["--duration", "3", "--seed", seed, "--out", d.to_str().unwrap()]);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    }
    let (ta, tb, tc) = (table(&a), table(&b), table(&c));
    assert_eq!(ta["rows"], tb["rows"]);
    assert_ne!(ta["rows"], tc["rows"]);
}

#[test]
fn bad_arguments_give_a_message_not_a_panic() {
    let dir = out_dir("compare-bad");
    for args in [
        vec!["--duration", "-1"],
        vec!["--duration", "nan"],
        vec!["--model", "/nonexistent/model.toml"],
        vec!["--seed", "x"],
        // Issue 22 item 9: no one-sample experiment; the after-transient window needs t >= 1 s.
        vec!["--duration", "1e-9"],
        vec!["--duration", "1.5"],
        vec!["--duration", "1e6"],
        vec!["--dt", "3e-4"],
        vec!["--dt", "1e-3", "--dt6", "1e-4"],
        vec!["--truth-mass-scale", "0"],
        vec!["--truth-model", "/nonexistent/truth.toml"],
        // Issue 22 item 17: extreme numbers are named with a few digits.
        vec!["--dt6", "1e-300"],
        vec!["--duration", "1e300"],
        vec!["--truth-mass-scale", "1e300"],
    ] {
        let mut all = args.clone();
        all.extend(["--out", dir.to_str().unwrap()]);
        let out = run(&all);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{:?} should fail", args);
        assert!(!err.contains("panicked") && !err.is_empty(), "{:?}: {}", args, err);
        let longest_number = err.split(|c: char| !c.is_ascii_digit()).map(str::len).max().unwrap_or(0);
        assert!(longest_number <= 20, "{:?}: a number of {} digits: {}", args, longest_number, err);
        if args[1] == "1e-9" || args[1] == "1.5" {
            assert!(err.contains("at least") || err.contains("[2,"), "{:?}: the message names the limit: {}", args, err);
        }
    }
}

#[test]
fn other_models_run_too() {
    let dir = out_dir("compare-two-mass");
    let model = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("core/models/two-mass.toml");
    let out = run(&["--model", model.to_str().unwrap(), "--duration", "2", "--out", dir.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let t = table(&dir);
    assert!(t["rows"].as_array().unwrap().len() >= 4);
}

/// `--spring-mode` adds §7.5's unmodelled ≈100 Hz spring-internal
/// vibration to the truth only. Table 7.2's coarse ordering survives it
/// (simulation worst, Baumann & Leine worse than both Tanwani observers),
/// but it does not produce the seed's 1.8 % vs 2.0 % split between the two
/// Tanwani observers: both feel the same unmodelled u2 oscillation, and
/// their velocity errors stay within 1 % of each other (which one is
/// smaller changes with the duration).
#[test]
fn spring_mode_raises_the_tanwani_errors_but_does_not_split_them() {
    let (on, off) = (out_dir("compare-spring-on"), out_dir("compare-spring-off"));
    for (d, extra) in [(&on, Some("--spring-mode")), (&off, None)] {
        let mut args = vec!["--duration", "20", "--out", d.to_str().unwrap()];
        args.extend(extra);
        let out = run(&args);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    }
    let (t, t0) = (table(&on), table(&off));
    let s = &t["experiment"]["spring_mode"];
    assert_eq!(s["dof"], 1, "the mode hangs on mass 2");
    assert!(num(s, "mass") > 0.0 && num(s, "stiffness") > 0.0);
    assert!(t0["experiment"]["spring_mode"].is_null(), "default run has no spring mode");

    let (bl, tr, tf, sim) = (row(&t, "baumann-leine"), row(&t, "tanwani-reduced"), row(&t, "tanwani-full"), row(&t, "simulation"));
    for key in ["e_q", "e_u"] {
        for r in [bl, tr, tf] {
            assert!(num(sim, key) > num(r, key), "{}: simulation {} vs {} {}", key, num(sim, key), r["observer"], num(r, key));
        }
    }
    for r in [tr, tf] {
        assert!(num(bl, "e_u") > 2.0 * num(r, "e_u"), "baumann-leine e_u {} vs {} {}", num(bl, "e_u"), r["observer"], num(r, "e_u"));
        assert!(num(bl, "e_q") > 2.0 * num(r, "e_q"), "baumann-leine e_q {} vs {} {}", num(bl, "e_q"), r["observer"], num(r, "e_q"));
    }
    // The mode is felt: the unmodelled oscillation dominates the Tanwani velocity error.
    for name in ["tanwani-reduced", "tanwani-full"] {
        assert!(num(row(&t, name), "e_u") > 3.0 * num(row(&t0, name), "e_u"), "{}: {} vs {} without the mode", name, num(row(&t, name), "e_u"), num(row(&t0, name), "e_u"));
    }
    split_within_structural_gap(&t);
}

/// Issue 9's must-shows on the default 100 s experiment: with the model's
/// friction in the LCS and a model-error level for what is left (0.03 N),
/// the Kalman-gain chapter-6 observers at Δt = 0.1 ms beat the open-loop
/// simulation of the same run at the same Δt, and reach the goals (0.3 % with y = q,
/// 0.5 % with y = q1 only), both without a contact signal.
#[test]
fn friction_aware_kalman_rows_beat_open_loop_at_the_same_dt_with_y_q_and_y_q1() {
    let q1 = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("core/models/thesis-oscillator-q1.toml");
    for (name, model, goal) in [("y = q", None, 0.003), ("y = q1", Some(q1), 0.005)] {
        let dir = out_dir(&format!("compare-friction-kalman-{}", goal));
        let mut args = vec!["--dt6", "1e-4", "--model-error", "0.03", "--out", dir.to_str().unwrap()];
        if let Some(m) = &model {
            args.extend(["--model", m.to_str().unwrap()]);
        }
        let out = run(&args);
        assert!(out.status.success(), "{name}: {}", String::from_utf8_lossy(&out.stderr));
        let t = table(&dir);
        // The open-loop row at the same Δt (0.165 % in issue 17's table, not 1 ms's 0.91 %).
        let sim = num(row_at(&t, "simulation", 1e-4), "e_u_rel");
        let kalman: Vec<&Value> = t["rows"].as_array().unwrap().iter().filter(|r| r["objective"] == "kalman").collect();
        assert_eq!(kalman.len(), 2, "{name}: basic and extended Kalman rows");
        for r in kalman {
            let e = num(r, "e_u_rel");
            println!("{name}: {} kalman at 0.1 ms: e_u^rel {:.3} % (simulation {:.3} %)", r["observer"], 100.0 * e, 100.0 * sim);
            assert!(e < sim && e < goal, "{name}: {} e_u^rel {} vs simulation {} and goal {}", r["observer"], e, sim, goal);
        }
    }
}

/// Issue 17, deliverable 1: every observer runs at every Δt the table
/// reports, and the printed table groups rows by Δt, each group with its
/// own open-loop row. `--dt LIST` runs everything at each Δt; `--dt6` the
/// chapter-5 observers at 1 ms and at Δt6.
#[test]
fn every_dt_has_every_observer_and_the_table_groups_rows_by_dt() {
    let (a, b) = (out_dir("compare-dt-list"), out_dir("compare-dt6-groups"));
    let chapter5 = ["baumann-leine", "tanwani-reduced", "tanwani-full", "simulation"];
    for (d, extra) in [(&a, ["--dt", "1e-3,5e-4"]), (&b, ["--dt6", "5e-4"])] {
        let mut args = vec!["--duration", "3", "--out", d.to_str().unwrap()];
        args.extend(extra);
        let out = run(&args);
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(out.status.success(), "{:?}: {}", extra, String::from_utf8_lossy(&out.stderr));
        let t = table(d);
        for dt in [1e-3, 5e-4] {
            for name in chapter5 {
                let r = row_at(&t, name, dt);
                assert!(num(r, "e_u_rel").is_finite());
            }
            // The group's header, then its own open-loop row before the next group.
            let head = format!("Δt = {:e} s: every observer at this step", dt);
            let group = stdout.split(&head).nth(1).unwrap_or_else(|| panic!("no group {}: {}", head, stdout));
            let group = group.split("Δt = ").next().unwrap();
            assert!(group.contains("Simulation") && group.contains("Baumann & Leine"), "{}", group);
            if extra[0] == "--dt" || dt == 5e-4 {
                assert!(group.contains("Passivity") || group.contains("not run: passivity"), "{}", group);
            }
        }
        discrete_rows_or_reasons(&t);
        assert_eq!(t["experiment"]["dts"], serde_json::json!([1e-3, 5e-4]));
    }
    // The 1 ms rows do not depend on what else runs.
    assert_eq!(row_at(&table(&a), "simulation", 1e-3), row_at(&table(&b), "simulation", 1e-3));
}

/// Reads a dumped CSV: header names and rows.
fn csv(path: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {}", path.display(), e));
    let mut lines = text.lines();
    let head = lines.next().unwrap().split(',').map(str::to_string).collect();
    (head, lines.map(|l| l.split(',').map(|x| x.parse().unwrap()).collect()).collect())
}

/// (7.6)–(7.7) recomputed from dumped truth and estimates, on the 1 ms
/// grid, for t in [from, ∞): (e_q, e_u, e_q_rel, e_u_rel).
fn recompute(truth: &[Vec<f64>], est: &[Vec<f64>], dt: f64, n: usize, from: f64) -> [f64; 4] {
    let (mut sq, mut su, mut mq, mut mu, mut count) = (0.0, 0.0, 0.0f64, 0.0f64, 0.0);
    let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
    for e in est {
        let k = (e[0] / dt).round() as usize;
        let on_grid = ((e[0] / 1e-3).round() - e[0] / 1e-3).abs() < 1e-6;
        if !on_grid || e[0] < from - 1e-9 {
            continue;
        }
        let x = &truth[k];
        assert!((x[0] - e[0]).abs() < 1e-9, "truth row {} is at t = {}", k, x[0]);
        let dq: Vec<f64> = (0..n).map(|i| x[1 + i] - e[1 + i]).collect();
        let du: Vec<f64> = (0..n).map(|i| x[1 + n + i] - e[1 + n + i]).collect();
        sq += norm(&dq);
        su += norm(&du);
        mq = mq.max(norm(&x[1..1 + n]));
        mu = mu.max(norm(&x[1 + n..1 + 2 * n]));
        count += 1.0;
    }
    [sq / count, su / count, sq / count / mq, su / count / mu]
}

/// Issue 17, deliverable 1: (7.7) over the whole run as the seed defines it
/// and after the transient (t >= 1 s, its own maximum), each equal to an
/// independent computation from the dumped truth and estimates.
#[test]
fn whole_run_and_after_transient_metrics_equal_a_recomputation_from_the_dump() {
    let (dir, dump) = (out_dir("compare-dump"), out_dir("compare-dump-files"));
    let out = run(&["--duration", "3", "--dt6", "5e-4", "--out", dir.to_str().unwrap(), "--dump", dump.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let t = table(&dir);
    let files = t["experiment"]["dump"]["files"].as_array().unwrap();
    assert!(files.len() >= 4, "{:?}", files);
    for dt in [1e-3f64, 5e-4] {
        let (th, truth) = csv(&dump.join(format!("truth_dt{:e}.csv", dt)));
        assert_eq!(th, ["t", "q1", "q2", "u1", "u2"]);
        let (mh, meas) = csv(&dump.join(format!("measurements_dt{:e}.csv", dt)));
        assert_eq!(mh, ["t", "y1", "y2", "f1", "contact1"]);
        assert_eq!(meas.len(), truth.len());
        assert_eq!(truth.len(), (3.0 / dt).round() as usize + 1);
        let mut checked = 0;
        for r in t["rows"].as_array().unwrap().iter().filter(|r| num(r, "dt") == dt) {
            let obj = r["objective"].as_str().map(|o| format!("_{}", o)).unwrap_or_default();
            let (eh, est) = csv(&dump.join(format!("estimates_{}{}_dt{:e}.csv", r["observer"].as_str().unwrap(), obj, dt)));
            assert_eq!(eh, ["t", "q_hat1", "q_hat2", "u_hat1", "u_hat2"]);
            let whole = recompute(&truth, &est, dt, 2, 0.0);
            let after = recompute(&truth, &est, dt, 2, 1.0);
            let keys = ["e_q", "e_u", "e_q_rel", "e_u_rel"];
            for (i, key) in keys.iter().enumerate() {
                for (mine, key) in [(whole[i], key.to_string()), (after[i], format!("{}_after_transient", key))] {
                    let theirs = num(r, &key);
                    assert!((mine - theirs).abs() <= 1e-12 * theirs.abs().max(1e-300), "{} {} at {}: {} vs recomputed {}", r["observer"], key, dt, theirs, mine);
                }
            }
            checked += 1;
        }
        assert!(checked >= 4, "{} rows checked at {}", checked, dt);
    }
}

const ORACLE_MODEL: &str = include_str!("../core/models/thesis-oscillator.toml");

/// Issue 17, deliverable 1: a truth that differs from the observers' model.
/// `--truth-model` with stiffer springs (and the `--truth-*-scale` flags)
/// changes the dumped truth and raises the open-loop error, while the
/// observers keep the nominal model: the open-loop simulation, which reads
/// only the (identically drawn) force samples, gives the same estimates.
#[test]
fn a_truth_model_changes_the_truth_while_the_observers_keep_the_nominal_model() {
    let base = out_dir("compare-truth-base");
    std::fs::create_dir_all(&base).unwrap();
    let same = base.join("same.toml");
    std::fs::write(&same, ORACLE_MODEL).unwrap();
    let stiff = base.join("stiff.toml");
    let text = ORACLE_MODEL.replace("[[6148.0, -953.0], [-953.0, 1957.0]]", "[[6332.44, -981.59], [-981.59, 2015.71]]");
    assert_ne!(text, ORACLE_MODEL);
    std::fs::write(&stiff, text).unwrap();
    let go = |name: &str, extra: &[&str]| {
        let (d, dump) = (base.join(name), base.join(format!("{}-dump", name)));
        let mut args = vec!["--duration", "3", "--out", d.to_str().unwrap(), "--dump", dump.to_str().unwrap()];
        args.extend(extra);
        let out = run(&args);
        assert!(out.status.success(), "{}: {}", name, String::from_utf8_lossy(&out.stderr));
        (table(&d), dump)
    };
    let (t0, d0) = go("nominal", &[]);
    let (ts, _) = go("same", &["--truth-model", same.to_str().unwrap()]);
    let (tk, dk) = go("stiff", &["--truth-model", stiff.to_str().unwrap()]);
    let (tm, dm) = go("mass", &["--truth-mass-scale", "1.03", "--truth-stiffness-scale", "0.97"]);
    // The same model as truth file: the same experiment.
    assert_eq!(t0["rows"], ts["rows"]);
    assert_eq!(t0["experiment"]["truth"]["differs_from_observers_model"], false);
    for (t, d, what) in [(&tk, &dk, "stiff"), (&tm, &dm, "mass")] {
        assert_eq!(t["experiment"]["truth"]["differs_from_observers_model"], true, "{what}");
        let read = |dir: &Path, f: &str| std::fs::read_to_string(dir.join(f)).unwrap();
        assert_ne!(read(d, "truth_dt1e-3.csv"), read(&d0, "truth_dt1e-3.csv"), "{what}: the truth differs");
        assert_eq!(read(d, "estimates_simulation_dt1e-3.csv"), read(&d0, "estimates_simulation_dt1e-3.csv"), "{what}: the observers keep the nominal model");
        let (e, e0) = (num(row(t, "simulation"), "e_u_rel_after_transient"), num(row(&t0, "simulation"), "e_u_rel_after_transient"));
        assert!(e > 1.5 * e0, "{what}: open-loop e_u^rel after the transient {} vs {} with the nominal truth", e, e0);
    }
    assert_eq!(num(&tm["experiment"]["truth"], "mass_scale"), 1.03);
}

/// Issue 17 deliverable 1 / DESIGN.md: a design that diverges goes to
/// "not_run" with the reason (the run's time), never silently dropped or
/// reported with non-finite numbers. y = q1 + q2 at 0.1 ms made the
/// passivity Kalman designs diverge on main c97a6fa (estimate non-finite
/// at 0.67 s); whether they still do depends on the observers' guard, so
/// the contract is checked for every job.
#[test]
fn diverged_or_refused_runs_are_listed_in_not_run_with_the_reason() {
    let base = out_dir("compare-sum-output");
    std::fs::create_dir_all(&base).unwrap();
    let m = base.join("sum.toml");
    std::fs::write(&m, ORACLE_MODEL.replace("output = [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]]", "output = [[1.0, 1.0, 0.0, 0.0]]")).unwrap();
    let d = base.join("out");
    let out = run(&["--model", m.to_str().unwrap(), "--duration", "2", "--dt", "1e-4", "--out", d.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let t = table(&d);
    discrete_rows_or_reasons(&t);
    for r in t["not_run"].as_array().unwrap() {
        let why = r["reason"].as_str().unwrap();
        if why.starts_with("diverged") {
            assert!(why.contains("t = "), "{}", why);
        }
    }
    assert!(t.get("skipped").is_none(), "one list, \"not_run\"");
}

/// Issue 22 item 15: progress on stderr also when it is not a terminal
/// (here a pipe): a line at the start, then one every --progress-every s.
#[test]
fn progress_lines_on_stderr_when_it_is_not_a_terminal() {
    let d = out_dir("compare-progress");
    let out = run(&["--duration", "3", "--out", d.to_str().unwrap()]);
    assert!(out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.lines().any(|l| l.starts_with("impactobs compare: building")), "{}", err);
    let out = run(&["--duration", "20", "--dt6", "2e-4", "--progress-every", "0.02", "--out", d.to_str().unwrap()]);
    assert!(out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    let lines: Vec<&str> = err.lines().filter(|l| l.contains("% (") && l.contains("s simulated")).collect();
    assert!(lines.len() >= 3, "progress lines: {}", err);
}

/// `--observers LIST` (for sweeps that need a few rows): only the named
/// rows run, open-loop simulation always, each with the numbers it has in a
/// full run (same truth, noise draws and tuned Kalman level: what runs
/// beside a row does not change it); every row carries the guard's
/// "resets"; unknown names are refused with the list of names.
#[test]
fn observers_flag_runs_only_the_named_rows_with_the_numbers_of_a_full_run() {
    let (full, some) = (out_dir("compare-observers-full"), out_dir("compare-observers-some"));
    let base = ["--duration", "2", "--dt", "1e-3"];
    let mut a = base.to_vec();
    a.extend(["--out", full.to_str().unwrap()]);
    assert!(run(&a).status.success());
    let mut b = base.to_vec();
    b.extend(["--observers", "passivity:kalman,tanwani-full", "--out", some.to_str().unwrap()]);
    let out = run(&b);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let (tf, ts) = (table(&full), table(&some));
    let names = |t: &Value| -> Vec<(String, Value)> {
        t["rows"].as_array().unwrap().iter().chain(t["not_run"].as_array().unwrap()).map(|r| (r["observer"].as_str().unwrap().to_string(), r["objective"].clone())).collect()
    };
    let mut got = names(&ts);
    got.sort_by(|x, y| x.0.cmp(&y.0));
    assert_eq!(got, vec![("passivity".into(), Value::from("kalman")), ("simulation".into(), Value::Null), ("tanwani-full".into(), Value::Null)]);
    for r in ts["rows"].as_array().unwrap() {
        let twin = tf["rows"].as_array().unwrap().iter().find(|f| f["observer"] == r["observer"] && f["objective"] == r["objective"]).expect("row of the full run");
        assert_eq!(r, twin, "{} differs from the full run's row", r["observer"]);
        assert!(r["resets"].is_u64(), "{}: resets {:?}", r["observer"], r["resets"]);
    }
    assert_eq!(ts["experiment"]["model_error_tuned"], tf["experiment"]["model_error_tuned"]);
    for bad in ["tanwani", "passivity:best", "simulation:kalman"] {
        let out = run(&["--duration", "2", "--observers", bad, "--out", some.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && err.contains("--observers") && !err.contains("panicked"), "{}: {}", bad, err);
    }
}

/// y = 0.4377 q1 − q2 (r02 of docs/sweeps.md) at 1 ms: the mode test
/// refuses the Kalman gains of every σ_w (a sticking mode expands), but the
/// error maps along the tuning run's own mode sequence contract
/// (docs/divergence.md, "Along the run"), so the tuner finds a level and
/// both Kalman rows run, without a divergence-guard restart, below open
/// loop at the same Δt. Before the test along the run (main 985a33c)
/// compare refused both rows: "no noise level gave Kalman gains that pass
/// the stability test".
#[test]
fn kalman_rows_the_mode_test_refuses_run_when_the_tuning_run_accepts_them() {
    let base = out_dir("compare-along-the-run");
    std::fs::create_dir_all(&base).unwrap();
    let m = base.join("r02.toml");
    std::fs::write(&m, ORACLE_MODEL.replace("output = [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]]", "output = [[0.4377, -1.0, 0.0, 0.0]]")).unwrap();
    let d = base.join("out");
    let out = run(&["--model", m.to_str().unwrap(), "--duration", "10", "--dt", "1e-3", "--observers", "passivity:kalman,extended-passivity:kalman", "--out", d.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let t = table(&d);
    assert!(t["not_run"].as_array().unwrap().is_empty(), "{}", t["not_run"]);
    let open = num(row(&t, "simulation"), "e_u_rel");
    for kind in ["passivity", "extended-passivity"] {
        let r = t["rows"].as_array().unwrap().iter().find(|r| r["observer"] == kind && r["objective"] == "kalman").expect("kalman row");
        assert_eq!(r["resets"], 0, "{r}");
        assert!(num(r, "e_u_rel") < 0.7 * open, "{kind}: {} against open loop {open}", num(r, "e_u_rel"));
    }
}

/// `--observers` with `--dump` (the sweep's 20 kHz logs): the run writes the
/// truth, the measurements and the estimates of the rows it ran, no others
/// (the merge of main at b8380c7 staged a dump file for every row and failed at the
/// end on the first row not run).
#[test]
fn observers_flag_with_dump_writes_the_rows_it_ran() {
    let (d, dump) = (out_dir("compare-observers-dump"), out_dir("compare-observers-dump-files"));
    let out = run(&["--duration", "2", "--observers", "passivity:kalman", "--dump", dump.to_str().unwrap(), "--out", d.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let mut files: Vec<String> = std::fs::read_dir(&dump).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    files.sort();
    assert_eq!(files, ["estimates_passivity_kalman_dt1e-3.csv", "estimates_simulation_dt1e-3.csv", "measurements_dt1e-3.csv", "truth_dt1e-3.csv"]);
    assert_eq!(table(&d)["experiment"]["dump"]["files"].as_array().unwrap().len(), 4);
}

/// `--dump-lcm DIR`: every Δt's measurements as an LCM log of
/// measurement_t (what `impactobs-lcm replay` reads), event for event the
/// samples of the CSV dump: utime = t in µs, y, f and contact exactly.
#[test]
fn dump_lcm_writes_the_measurements_of_the_csv_dump_as_measurement_t() {
    use impactobs_lcm::logfile::{Item, LogReader};
    use impactobs_lcm::types::Measurement;
    let (d, dump, lcm) = (out_dir("compare-dump-lcm"), out_dir("compare-dump-lcm-csv"), out_dir("compare-dump-lcm-logs"));
    let out = run(&["--duration", "2", "--dt", "1e-3,5e-4", "--observers", "simulation", "--dump", dump.to_str().unwrap(), "--dump-lcm", lcm.to_str().unwrap(), "--out", d.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(table(&d)["experiment"]["dump"]["lcm"]["files"], serde_json::json!(["measurements_dt1e-3.lcmlog", "measurements_dt5e-4.lcmlog"]));
    for dt in [1e-3f64, 5e-4] {
        let (_, meas) = csv(&dump.join(format!("measurements_dt{:e}.csv", dt)));
        let file = std::fs::File::open(lcm.join(format!("measurements_dt{:e}.lcmlog", dt))).unwrap();
        let mut reader = LogReader::new(std::io::BufReader::new(file));
        let mut k = 0;
        while let Some(item) = reader.next_item() {
            let Item::Event(ev) = item else { panic!("damaged stretch in the log") };
            assert_eq!(ev.channel, b"IMPACTOBS_MEASUREMENT");
            let m = Measurement::decode(ev.data).unwrap();
            let row = &meas[k];
            assert_eq!(m.utime, (row[0] * 1e6).round() as i64);
            assert_eq!(ev.timestamp, m.utime);
            assert_eq!((m.y.as_slice(), m.f.as_slice()), (&row[1..3], &row[3..4]));
            assert_eq!(m.contact, [row[4] == 1.0]);
            k += 1;
        }
        assert_eq!(k, meas.len(), "one event per sample at {}", dt);
    }
}

//! Issue 17: "a 20 kHz stream replayed at `impactobs-lcm replay --dt 1e-3`
//! with the node's defaults gives the same e_u^rel as `compare` within 2 %
//! (relative), for every observer."
//!
//! `compare --daq-rate 20000` models the node's sensor (a 20 kHz DAQ
//! decimated to Δt by `impactobs_core::decimate`, the node's own code) and
//! with `--dump-lcm` writes that DAQ stream; the node replays it with its
//! defaults (`--decimate mean`, its default gain design), and its
//! estimates, each at the instant it states (utime + estimate_offset·Δt),
//! are evaluated against compare's dumped truth with (7.7) as compare
//! computes it. compare's Kalman rows get the node's default model-error
//! level (`--model-error` = `default_model_error`: 0.3 N at y = q, 1e-4 N
//! at y = q1) instead of a level tuned on a separate run, so that both run
//! the same design; the passivity-type rows compared are those of the
//! node's default objective.
//!
//! The same check against compare without `--daq-rate` (one noisy sample
//! per Δt, the sensor before this change) fails: the node's `mean` has √20
//! less sensor noise (Tanwani about −50 %).
//!
//! The node is run as the `impactobs-lcm` binary when it was built with
//! this one (`make test`), else in-process through the same replay code
//! (`impactobs_lcm::replay`, `ObserverArgs` at their defaults).

use impactobs_core::metrics::ErrorSummary;
use impactobs_core::observer::ObserverKind;
use impactobs_lcm::config::ObserverArgs;
use impactobs_lcm::logfile::{Item, LogReader};
use impactobs_lcm::node::{Decimate, Node};
use impactobs_lcm::StateEstimate;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

const DT: f64 = 1e-3;
/// Simulated seconds (about 1 s of compare and 0.1 s per replay here).
const DURATION: &str = "20";
const OBSERVERS: [&str; 7] = ["simulation", "baumann-leine", "tanwani-reduced", "tanwani-full", "passivity", "extended-passivity", "deadbeat"];

fn dir(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The chapter-7 oscillator measuring y = q (every observer but deadbeat
/// runs) and y = q1 (deadbeat runs, the Tanwani observers do not).
const MODELS: [&str; 2] = ["thesis-oscillator.toml", "thesis-oscillator-q1.toml"];

fn model_file(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("core/models").join(name)
}

/// The node's default design objective for a passivity-type observer at Δt
/// (what `impactobs-lcm` designs without --gains and --objective).
fn node_objective(model: &Path, kind: ObserverKind) -> &'static str {
    let model = impactobs_core::Model::from_file(model).unwrap();
    let noise = impactobs_design::NoiseLevels { model_error: node_model_error(&model), ..Default::default() };
    let (d, _, _) = impactobs_design::defaults::default_design(&model, DT, kind, &noise).unwrap();
    d.objective.name()
}

/// The node's σ_w when none is named (`impactobs-lcm --model-error` default).
fn node_model_error(model: &impactobs_core::Model) -> f64 {
    impactobs_design::defaults::default_model_error(model)
}

/// `impactobs compare` of the rows the node runs, with its design level; table.json.
fn compare(model: &Path, out: &Path, extra: &[&str]) -> Value {
    let me = node_model_error(&impactobs_core::Model::from_file(model).unwrap()).to_string();
    let obs = "simulation,baumann-leine,tanwani-reduced,tanwani-full,passivity,extended-passivity,deadbeat";
    let mut args = vec!["compare", "--model", model.to_str().unwrap(), "--duration", DURATION, "--dt", "1e-3", "--model-error", &me, "--observers", obs];
    let o = out.join("out");
    args.extend(["--out", o.to_str().unwrap()]);
    args.extend(extra);
    let r = Command::new(env!("CARGO_BIN_EXE_impactobs")).args(&args).output().unwrap();
    assert!(r.status.success(), "compare {:?}: {}", args, String::from_utf8_lossy(&r.stderr));
    serde_json::from_str(&std::fs::read_to_string(o.join("table.json")).unwrap()).unwrap()
}

/// The newest modification time of the files under `dir`.
fn newest(dir: &Path) -> Option<std::time::SystemTime> {
    let mut t = None;
    for e in std::fs::read_dir(dir).ok()?.flatten() {
        let p = e.path();
        let m = if p.is_dir() { newest(&p) } else { e.metadata().and_then(|m| m.modified()).ok() };
        t = t.max(m);
    }
    t
}

/// The `impactobs-lcm` binary beside `impactobs`, if it is newer than
/// every source it is built from (not a stale one).
fn node_binary() -> Option<PathBuf> {
    let node = PathBuf::from(env!("CARGO_BIN_EXE_impactobs")).with_file_name("impactobs-lcm");
    let built = std::fs::metadata(&node).and_then(|m| m.modified()).ok()?;
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let sources = ["lcm-bridge/src", "lcm-bridge/lcmtypes", "core/src", "design/src"].iter().map(|d| newest(&root.join(d))).max().flatten()?;
    (built > sources).then_some(node)
}

/// The node's replay of `log` with its defaults at Δt: Ok(estimates) or Err(why it refused).
fn replay(model: &Path, log: &Path, kind: &str, out: &Path) -> Result<Vec<StateEstimate>, String> {
    let est = out.join(format!("est_{}.lcmlog", kind));
    match node_binary() {
        Some(bin) => {
            let r = Command::new(&bin)
                .args(["replay", "--input", log.to_str().unwrap(), "--output", est.to_str().unwrap(), "--model"])
                .arg(model)
                .args(["--observer", kind, "--dt", "1e-3", "--quiet"])
                .output()
                .unwrap();
            let stderr = String::from_utf8_lossy(&r.stderr);
            match r.status.code() {
                Some(0) => {}
                Some(2) => return Err(stderr.lines().last().unwrap_or("").to_string()),
                _ => panic!("replay of {} failed: {}", kind, stderr),
            }
        }
        None => {
            let (model, cfg) = ObserverArgs::new(model, kind, DT).build()?;
            let mut node = Node::new(&model, &cfg, Decimate::default())?;
            node.set_quiet(true);
            let stop = std::sync::atomic::AtomicBool::new(false);
            let rep = impactobs_lcm::replay::replay(log, &est, &mut node, "IMPACTOBS_MEASUREMENT", "IMPACTOBS_ESTIMATE", &stop, true)?;
            assert!(rep.complete(), "replay of {}: {}", kind, rep.losses());
        }
    }
    let mut reader = LogReader::new(std::io::BufReader::new(std::fs::File::open(&est).unwrap()));
    let mut v = Vec::new();
    while let Some(item) = reader.next_item() {
        let Item::Event(ev) = item else { panic!("damaged stretch in {}", est.display()) };
        v.push(StateEstimate::decode(ev.data).unwrap());
    }
    Ok(v)
}

/// Rows of a CSV dump (header skipped).
fn csv(path: &Path) -> Vec<Vec<f64>> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {}", path.display(), e));
    text.lines().skip(1).map(|l| l.split(',').map(|x| x.parse().unwrap()).collect()).collect()
}

/// (7.7) of the node's estimates against the truth at the instant each
/// states (utime + estimate_offset·Δt), on compare's 1 ms grid; as compare
/// evaluates a predictor (offset > 0), its initial estimate (the node's
/// default, zero) counts for t_0, which the node never publishes. Also the
/// estimates by instant, to compare with compare's dump.
fn node_error(truth: &[Vec<f64>], est: &[StateEstimate]) -> (ErrorSummary, Vec<(usize, Vec<f64>)>) {
    let n = (truth[0].len() - 1) / 2;
    let mut by_instant: Vec<(usize, Vec<f64>)> = Vec::new();
    if est.first().is_some_and(|e| e.estimate_offset > 0) {
        by_instant.push((0, vec![0.0; 2 * n]));
    }
    for e in est {
        let t_us = e.utime as f64 + e.estimate_offset as f64 * DT * 1e6;
        let j = (t_us / (DT * 1e6)).round() as usize;
        assert!((t_us - j as f64 * DT * 1e6).abs() < 1e-6, "estimate at utime {} is off the 1 ms grid", e.utime);
        if j < truth.len() {
            by_instant.push((j, e.q.iter().chain(&e.u).copied().collect()));
        }
    }
    let (mut q, mut qh, mut u, mut uh) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for (j, x) in &by_instant {
        q.push(truth[*j][1..1 + n].to_vec());
        u.push(truth[*j][1 + n..].to_vec());
        qh.push(x[..n].to_vec());
        uh.push(x[n..].to_vec());
    }
    (ErrorSummary::new(&q, &qh, &u, &uh), by_instant)
}

/// compare's row of `kind` (passivity type: the node's objective), or None if not run.
fn row<'a>(t: &'a Value, kind: &str, objective: Option<&str>) -> Option<&'a Value> {
    t["rows"].as_array().unwrap().iter().find(|r| r["observer"] == kind && (objective.is_none() || r["objective"].as_str() == objective))
}

#[test]
fn the_node_replaying_compares_daq_stream_with_its_defaults_gives_compares_e_u_rel() {
    match node_binary() {
        Some(b) => println!("node: {}", b.display()),
        None => println!("node: in-process replay (no impactobs-lcm binary newer than its sources)"),
    }
    let mut worst_plain: f64 = 0.0;
    let mut compared = 0;
    for name in MODELS {
        let (c, w) = one_model(name);
        compared += c;
        worst_plain = worst_plain.max(w);
    }
    assert!(compared >= 9, "only {} (model, observer) pairs ran in both", compared);
    // Without the DAQ model compare does not give the node's numbers: the test discriminates.
    assert!(worst_plain > 0.1, "compare without --daq-rate is within {:.1} % of the node for every observer", 100.0 * worst_plain);
}

/// The check for one model: (observers compared, largest relative
/// difference of compare without --daq-rate).
fn one_model(name: &str) -> (usize, f64) {
    let model = model_file(name);
    let base = dir(&format!("compare-daq-{}", name));
    let (dump, lcm) = (base.join("dump"), base.join("lcm"));
    let with_daq = compare(&model, &base, &["--daq-rate", "20000", "--decimate", "mean", "--dump", dump.to_str().unwrap(), "--dump-lcm", lcm.to_str().unwrap()]);
    assert_eq!(with_daq["experiment"]["daq"]["decimate"], "mean");
    assert_eq!(with_daq["experiment"]["dump"]["lcm"]["files"], serde_json::json!(["daq_dt5e-5.lcmlog"]));
    let plain = compare(&model, &dir(&format!("compare-daq-off-{}", name)), &[]);
    let truth = csv(&dump.join("truth_dt1e-3.csv"));
    let log = lcm.join("daq_dt5e-5.lcmlog");

    let mut worst_plain: f64 = 0.0;
    let mut compared = 0;
    println!("{}: observer: e_u^rel compare --daq-rate 20000 / node replay / relative difference; compare without --daq-rate, relative difference", name);
    for kind in OBSERVERS {
        let k = ObserverKind::from_name(kind).unwrap();
        let objective = k.is_passivity_type().then(|| node_objective(&model, k));
        let node = replay(&model, &log, kind, &base);
        let c = row(&with_daq, kind, objective);
        let (est, c) = match (node, c) {
            (Err(why), None) => {
                println!("{}: refused by both ({})", kind, why);
                continue;
            }
            (Ok(est), Some(c)) => (est, c),
            (n, c) => panic!("{}: the node {} but compare {}", kind, if n.is_ok() { "ran" } else { "refused" }, if c.is_some() { "ran" } else { "did not" }),
        };
        let (e, by_instant) = node_error(&truth, &est);
        let ec = c["e_u_rel"].as_f64().unwrap();
        let rel = (e.e_u_rel - ec) / ec;
        // The estimates themselves: the same samples give the same numbers.
        let stem = match objective {
            Some(o) => format!("estimates_{}_{}_dt1e-3.csv", kind, o),
            None => format!("estimates_{}_dt1e-3.csv", kind),
        };
        let dumped = csv(&dump.join(stem));
        assert_eq!(dumped.len(), by_instant.len(), "{}: estimates per instant", kind);
        let mut worst: f64 = 0.0;
        for (row, (j, x)) in dumped.iter().zip(&by_instant) {
            assert!((row[0] - *j as f64 * DT).abs() < 1e-9, "{}: instant {} vs {}", kind, row[0], j);
            for (a, b) in row[1..].iter().zip(x) {
                worst = worst.max((a - b).abs() / (1.0 + b.abs()));
            }
        }
        let ep = row(&plain, kind, objective).unwrap()["e_u_rel"].as_f64().unwrap();
        let rel_plain = (e.e_u_rel - ep) / ep;
        worst_plain = worst_plain.max(rel_plain.abs());
        println!(
            "{}{}: {:.6} % / {:.6} % / {:+.2e} (estimates differ by at most {:.1e}); {:.6} %, {:+.1} %",
            kind,
            objective.map(|o| format!(" ({})", o)).unwrap_or_default(),
            100.0 * ec,
            100.0 * e.e_u_rel,
            rel,
            worst,
            100.0 * ep,
            100.0 * rel_plain
        );
        assert!(rel.abs() <= 0.02, "{}: node {} vs compare {} ({:+.2} %)", kind, e.e_u_rel, ec, 100.0 * rel);
        assert!(worst < 1e-9, "{}: the node's estimates differ from compare's by {:e}", kind, worst);
        compared += 1;
    }
    (compared, worst_plain)
}

/// Bad DAQ settings are refused before anything runs, naming the flag.
#[test]
fn daq_rates_that_do_not_fit_the_truth_or_dt_are_refused() {
    let out = dir("compare-daq-bad");
    for (args, says) in [
        (vec!["--daq-rate", "30000"], "--daq-rate"),
        (vec!["--daq-rate", "0"], "--daq-rate"),
        (vec!["--daq-rate", "nan"], "--daq-rate"),
        (vec!["--daq-rate", "5000", "--dt", "1e-3,1e-4"], "whole multiple of the DAQ period"),
        (vec!["--decimate", "last"], "--daq-rate"),
        (vec!["--daq-rate", "20000", "--decimate", "median"], "median"),
    ] {
        let r = Command::new(env!("CARGO_BIN_EXE_impactobs"))
            .args(["compare", "--duration", "2", "--out", out.to_str().unwrap()])
            .args(&args)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(!r.status.success() && err.contains(says), "{:?}: {}", args, err);
        assert!(!out.join("table.json").exists());
    }
}

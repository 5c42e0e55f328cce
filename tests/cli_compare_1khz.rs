//! Issue 17, "Δt = 1 ms": on the virtual chapter-7 experiment with the
//! defaults, the best chapter-6 row's e_u^rel (7.7) is within the issue's
//! targets (≤ 0.5 % with y = q, ≤ 0.7 % with y = q1; 1.005 / 1.230 % before
//! the u(t_k) output map (E1)) and below the open-loop simulation at the same
//! Δt, over the whole run and after the transient. 20 s here to keep the
//! suite short; the 100 s numbers are in docs/comparison.md.

use serde_json::Value;
use std::path::PathBuf;
use std::process::Command;

fn compare(name: &str, model: Option<&str>) -> Value {
    let out = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&out);
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_impactobs"));
    cmd.args(["compare", "--duration", "20", "--dt", "1e-3", "--out"]).arg(&out);
    if let Some(m) = model {
        cmd.arg("--model").arg(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(m));
    }
    let r = cmd.output().expect("run impactobs compare");
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    serde_json::from_str(&std::fs::read_to_string(out.join("table.json")).expect("table.json")).expect("JSON")
}

fn check(t: &Value, target: f64) {
    let rows = t["rows"].as_array().unwrap();
    let at_1ms = |r: &&Value| (r["dt"].as_f64().unwrap() - 1e-3).abs() < 1e-12;
    let sim = rows.iter().filter(at_1ms).find(|r| r["observer"] == "simulation").expect("open-loop row at 1 ms");
    let chapter6: Vec<&Value> =
        rows.iter().filter(at_1ms).filter(|r| ["passivity", "extended-passivity", "deadbeat"].contains(&r["observer"].as_str().unwrap())).collect();
    assert!(!chapter6.is_empty());
    let key = |r: &Value, k: &str| r[k].as_f64().unwrap_or(f64::INFINITY);
    let best = chapter6.iter().map(|r| key(r, "e_u_rel")).fold(f64::INFINITY, f64::min);
    let best_late = chapter6.iter().map(|r| key(r, "e_u_rel_after_transient")).fold(f64::INFINITY, f64::min);
    assert!(best <= target, "best chapter-6 e_u^rel {} % > {} %", 100.0 * best, 100.0 * target);
    assert!(best < key(sim, "e_u_rel"), "chapter-6 {} vs open loop {}", best, key(sim, "e_u_rel"));
    assert!(best_late < key(sim, "e_u_rel_after_transient"), "after transient: {} vs open loop {}", best_late, key(sim, "e_u_rel_after_transient"));
    // The Kalman rows are what the FMU and the LCM node use by default.
    let kalman = chapter6.iter().filter(|r| r["objective"] == "kalman").map(|r| key(r, "e_u_rel")).fold(f64::INFINITY, f64::min);
    assert!(kalman < key(sim, "e_u_rel"), "default (kalman) rows {} vs open loop {}", kalman, key(sim, "e_u_rel"));
}

#[test]
fn y_equals_q_best_chapter6_row_at_1ms_within_half_a_percent() {
    check(&compare("c1khz_q", None), 0.005);
}

#[test]
fn y_equals_q1_best_chapter6_row_at_1ms_within_0_7_percent() {
    check(&compare("c1khz_q1", Some("core/models/thesis-oscillator-q1.toml")), 0.007);
}

//! End-to-end latency on udpm (measurement published → estimate received,
//! one private network namespace): the `impactobs-lcm` node next to a
//! C-only LCM echo (lcm-gen's C code, same message types and sizes),
//! measured in the same run by the same C probe (tests/peers/latency.c)
//! at 20 kHz.
//!
//! `cargo bench -p impactobs-lcm --bench latency` (make bench-lcm).
//! Environment: IMPACTOBS_LCM_BENCH_SECONDS (default 10),
//! IMPACTOBS_LCM_BENCH_RATE (default 20000), IMPACTOBS_LCM_BENCH_OBSERVER
//! (default tanwani-full), IMPACTOBS_LCM_BENCH_RT=PRIO to run probe, echo
//! and node under SCHED_FIFO (`chrt -f PRIO`, as real-time lab machines
//! do; default off). Writes out/bench-lcm.json.

#[path = "../tests/common/mod.rs"]
mod common;

use common::{Netns, Peers, Proc};
use impactobs_core::model::Model;
use std::collections::BTreeMap;
use std::io::BufReader;
use std::process::Stdio;
use std::time::Duration;

const URL: &str = "udpm://239.255.76.67:7667?ttl=0&recv_buf_size=4194304";
const MEAS: &str = "IMPACTOBS_MEASUREMENT";
const EST: &str = "IMPACTOBS_ESTIMATE";

/// `exe` inside the namespace, under `chrt -f PRIO` when asked.
fn cmd(ns: &Netns, rt: Option<u32>, exe: impl AsRef<std::ffi::OsStr>) -> std::process::Command {
    match rt {
        Some(prio) => {
            let mut c = ns.command("chrt");
            c.args(["-f", &prio.to_string()]).arg(exe);
            c
        }
        None => ns.command(exe),
    }
}

fn env_or<T: std::str::FromStr>(name: &str, default: T) -> T {
    std::env::var(name).ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

/// Run the probe against whatever answers on EST; parse its key/value line.
fn probe(ns: &Netns, rt: Option<u32>, exe: &std::path::Path, stream: &std::path::Path, rate: f64, seconds: f64) -> BTreeMap<String, f64> {
    let out = cmd(ns, rt, exe)
        .args([URL, MEAS, EST])
        .arg(stream)
        .arg(rate.to_string())
        .arg(seconds.to_string())
        .output()
        .unwrap();
    assert!(out.status.success(), "latency probe: {}", String::from_utf8_lossy(&out.stderr));
    let line = String::from_utf8_lossy(&out.stdout).to_string();
    let t: Vec<&str> = line.split_whitespace().collect();
    t.chunks(2).map(|kv| (kv[0].to_string(), kv[1].parse::<f64>().unwrap())).collect()
}

fn start(ns: &Netns, name: &str, cmd: &mut std::process::Command, ready: &str) -> Proc {
    let _ = ns;
    cmd.stderr(Stdio::piped());
    let mut p = Proc::spawn(name, cmd);
    let mut err = BufReader::new(p.child.stderr.take().unwrap());
    Proc::wait_for_line(name, &mut err, ready, Duration::from_secs(20));
    std::thread::spawn(move || {
        let mut s = String::new();
        while std::io::BufRead::read_line(&mut err, &mut s).unwrap_or(0) > 0 {}
    });
    p
}

fn stop(p: &mut Proc) {
    p.signal(libc::SIGTERM);
    assert!(p.wait(Duration::from_secs(20)).success(), "{} did not stop cleanly", p.name);
}

fn main() {
    // `cargo bench` passes --bench; nothing else is accepted.
    let seconds: f64 = env_or("IMPACTOBS_LCM_BENCH_SECONDS", 10.0);
    let rate: f64 = env_or("IMPACTOBS_LCM_BENCH_RATE", 20_000.0);
    let observer: String = env_or("IMPACTOBS_LCM_BENCH_OBSERVER", "tanwani-full".to_string());
    let rt: Option<u32> = std::env::var("IMPACTOBS_LCM_BENCH_RT").ok().and_then(|v| v.parse().ok());
    let Some(ns) = Netns::new() else {
        eprintln!("bench-lcm: skipped (no network namespace)");
        return;
    };
    let peers = Peers::generate();
    let probe_exe = peers.build_peer("latency.c");
    let echo_exe = peers.build_peer("echo.c");
    let dir = tempfile::tempdir().unwrap();
    let (model_path, model): (_, Model) = common::thesis_model_file(dir.path());
    let dt = 1.0 / rate;
    let stream = dir.path().join("meas.bin");
    common::write_stream_file(&stream, &common::oscillator_stream(&model, dt, 20_000));
    let sched = rt.map(|p| format!("SCHED_FIFO {}", p)).unwrap_or_else(|| "normal scheduling".into());
    eprintln!("bench-lcm: {} s at {} Hz per run, observer {}, {}, {}", seconds, rate, observer, sched, URL);

    // Baseline: C-only echo.
    let mut echo = start(
        &ns,
        "echo",
        cmd(&ns, rt, &echo_exe).args([URL, MEAS, EST, &model.dof().to_string()]),
        "listening",
    );
    let base = probe(&ns, rt, &probe_exe, &stream, rate, seconds);
    stop(&mut echo);

    // The node.
    let summary = dir.path().join("summary.json");
    let mut node = start(
        &ns,
        "impactobs-lcm",
        cmd(&ns, rt, common::node_bin())
            .args(["--lcm-url", URL, "--observer", &observer, "--dt", &dt.to_string(), "--quiet"])
            .arg("--model")
            .arg(&model_path)
            .arg("--summary")
            .arg(&summary),
        "listening on",
    );
    let nodes = probe(&ns, rt, &probe_exe, &stream, rate, seconds);
    stop(&mut node);
    let s = common::summary_json(&summary);

    let keys = ["sent", "received", "lost", "p50_us", "p90_us", "p99_us", "p999_us", "max_us", "mean_us", "slips"];
    println!("\nend-to-end latency, {} Hz, {} s each (same namespace, same probe, {})", rate, seconds, sched);
    println!("{:<22}{}", "", keys.iter().map(|k| format!("{:>10}", k)).collect::<String>());
    for (name, r) in [("C echo (baseline)", &base), (&format!("impactobs-lcm {}", observer)[..], &nodes)] {
        println!("{:<22}{}", name, keys.iter().map(|k| format!("{:>10}", r.get(*k).copied().unwrap_or(f64::NAN))).collect::<String>());
    }
    let over = |k: &str| nodes[k] - base[k];
    println!(
        "overhead of the node: p50 {:+.2} µs, p99 {:+.2} µs, max {:+.2} µs; observer step p50 {} ns, p99 {} ns",
        over("p50_us"),
        over("p99_us"),
        over("max_us"),
        s["step_time_ns"]["p50"],
        s["step_time_ns"]["p99"]
    );
    let json = serde_json::json!({
        "rate_hz": rate,
        "seconds": seconds,
        "observer": observer,
        "url": URL,
        "scheduling": sched,
        "baseline_c_echo": base,
        "node": nodes,
        "p99_overhead_us": over("p99_us"),
        "p50_overhead_us": over("p50_us"),
        "node_summary": s,
        "loadavg": std::fs::read_to_string("/proc/loadavg").unwrap_or_default().trim(),
    });
    let out_dir = common::manifest_dir().join("../out");
    std::fs::create_dir_all(&out_dir).unwrap();
    let path = out_dir.join("bench-lcm.json");
    std::fs::write(&path, serde_json::to_string_pretty(&json).unwrap() + "\n").unwrap();
    println!("wrote {}", path.display());
}

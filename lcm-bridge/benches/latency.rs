//! End-to-end latency on udpm (measurement published → estimate received,
//! one private network namespace): the `impactobs-lcm` node next to a
//! C-only LCM echo (lcm-gen's C code, same message types and sizes),
//! measured in the same run by the same C probe (tests/peers/latency.c)
//! at 20 kHz. The two alternate (echo, node, echo, node, ...) so that
//! changes in the machine's load hit both alike; percentiles are over all
//! samples of all rounds.
//!
//! `cargo bench -p impactobs-lcm --bench latency` (make bench-lcm).
//! Environment: IMPACTOBS_LCM_BENCH_SECONDS per run (default 10),
//! IMPACTOBS_LCM_BENCH_ROUNDS (default 2), IMPACTOBS_LCM_BENCH_RATE
//! (default 20000), IMPACTOBS_LCM_BENCH_OBSERVER (default tanwani-full),
//! IMPACTOBS_LCM_BENCH_RT=PRIO to run probe, echo and node under
//! SCHED_FIFO (`chrt -f PRIO`, as real-time lab machines do; default off).
//! Writes out/bench-lcm.json.

#[path = "../tests/common/mod.rs"]
mod common;

use common::{Netns, Peers, Proc};
use std::io::BufReader;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

const URL: &str = "udpm://239.255.76.67:7667?ttl=0&recv_buf_size=4194304";
const MEAS: &str = "IMPACTOBS_MEASUREMENT";
const EST: &str = "IMPACTOBS_ESTIMATE";

fn env_or<T: std::str::FromStr>(name: &str, default: T) -> T {
    std::env::var(name).ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

/// `exe` inside the namespace, under `chrt -f PRIO` when asked.
fn cmd(ns: &Netns, rt: Option<u32>, exe: impl AsRef<std::ffi::OsStr>) -> Command {
    match rt {
        Some(prio) => {
            let mut c = ns.command("chrt");
            c.args(["-f", &prio.to_string()]).arg(exe);
            c
        }
        None => ns.command(exe),
    }
}

fn start(name: &str, mut c: Command, ready: &str) -> Proc {
    c.stderr(Stdio::piped());
    let mut p = Proc::spawn(name, &mut c);
    let mut err = BufReader::new(p.child.stderr.take().unwrap());
    Proc::wait_for_line(name, &mut err, ready, Duration::from_secs(30));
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

/// Latencies of all samples (ns; None = lost) and the probe's schedule slips.
#[derive(Default)]
struct Runs {
    lat: Vec<Option<i64>>,
    slips: u64,
    rounds: Vec<String>,
}

impl Runs {
    fn add(&mut self, raw: &Path, report: &str) {
        let b = std::fs::read(raw).unwrap();
        self.lat.extend(b.chunks_exact(8).map(|c| {
            let v = i64::from_ne_bytes(c.try_into().unwrap());
            (v >= 0).then_some(v)
        }));
        let kv: Vec<&str> = report.split_whitespace().collect();
        let get = |k: &str| kv.iter().position(|x| *x == k).map(|i| kv[i + 1]).unwrap_or("?");
        self.slips += get("slips").parse::<u64>().unwrap_or(0);
        self.rounds.push(format!("p50 {} µs, p99 {} µs, max {} µs, lost {}", get("p50_us"), get("p99_us"), get("max_us"), get("lost")));
    }

    fn stats(&self) -> serde_json::Value {
        let mut v: Vec<i64> = self.lat.iter().flatten().copied().collect();
        v.sort_unstable();
        let q = |p: f64| if v.is_empty() { f64::NAN } else { v[((v.len() - 1) as f64 * p).round() as usize] as f64 / 1e3 };
        serde_json::json!({
            "sent": self.lat.len(),
            "received": v.len(),
            "lost": self.lat.len() - v.len(),
            "p50_us": q(0.5), "p90_us": q(0.9), "p99_us": q(0.99), "p999_us": q(0.999),
            "max_us": q(1.0),
            "mean_us": v.iter().sum::<i64>() as f64 / v.len().max(1) as f64 / 1e3,
            "schedule_slips": self.slips,
        })
    }
}

fn main() {
    let seconds: f64 = env_or("IMPACTOBS_LCM_BENCH_SECONDS", 10.0);
    let rounds: usize = env_or("IMPACTOBS_LCM_BENCH_ROUNDS", 2);
    let rate: f64 = env_or("IMPACTOBS_LCM_BENCH_RATE", 20_000.0);
    let observer: String = env_or("IMPACTOBS_LCM_BENCH_OBSERVER", "tanwani-full".to_string());
    let mut rt: Option<u32> = std::env::var("IMPACTOBS_LCM_BENCH_RT").ok().and_then(|v| v.parse().ok());
    if let Some(prio) = rt {
        let ok = Command::new("chrt").args(["-f", &prio.to_string(), "true"]).status().is_ok_and(|s| s.success());
        if !ok {
            eprintln!("bench-lcm: SCHED_FIFO is not permitted here; measuring with normal scheduling");
            rt = None;
        }
    }
    let Some(ns) = Netns::new() else {
        eprintln!("bench-lcm: skipped (no network namespace)");
        return;
    };
    let peers = Peers::generate();
    let probe_exe = peers.build_peer("latency.c");
    let echo_exe = peers.build_peer("echo.c");
    let dir = tempfile::tempdir().unwrap();
    let (model_path, model) = common::thesis_model_file(dir.path());
    let dt = 1.0 / rate;
    let stream = dir.path().join("meas.bin");
    common::write_stream_file(&stream, &common::oscillator_stream(&model, dt, 20_000));
    let sched = rt.map(|p| format!("SCHED_FIFO {}", p)).unwrap_or_else(|| "normal scheduling".into());
    eprintln!(
        "bench-lcm: {} rounds of {} s per system at {} Hz, observer {}, {}, {}",
        rounds, seconds, rate, observer, sched, URL
    );

    let raw = dir.path().join("raw.bin");
    let probe = |who: &str| -> String {
        let out = cmd(&ns, rt, &probe_exe)
            .args([URL, MEAS, EST])
            .arg(&stream)
            .arg(rate.to_string())
            .arg(seconds.to_string())
            .arg(&raw)
            .output()
            .unwrap();
        assert!(out.status.success(), "latency probe ({}): {}", who, String::from_utf8_lossy(&out.stderr));
        String::from_utf8_lossy(&out.stdout).to_string()
    };
    let (mut base, mut node) = (Runs::default(), Runs::default());
    let mut summaries = Vec::new();
    for round in 0..rounds {
        let mut c = cmd(&ns, rt, &echo_exe);
        c.args([URL, MEAS, EST, &model.dof().to_string()]);
        let mut echo = start("echo", c, "listening");
        let r = probe("echo");
        stop(&mut echo);
        base.add(&raw, &r);

        let summary = dir.path().join(format!("summary{}.json", round));
        let mut c = cmd(&ns, rt, common::node_bin());
        c.args(["--lcm-url", URL, "--observer", &observer, "--dt", &dt.to_string(), "--quiet"])
            .arg("--model")
            .arg(&model_path)
            .arg("--summary")
            .arg(&summary);
        let mut n = start("impactobs-lcm", c, "listening on");
        let r = probe("node");
        stop(&mut n);
        node.add(&raw, &r);
        summaries.push(common::summary_json(&summary));
        eprintln!("round {}: echo {}; node {}", round + 1, base.rounds[round], node.rounds[round]);
    }

    let (b, n) = (base.stats(), node.stats());
    let keys = ["sent", "received", "lost", "p50_us", "p90_us", "p99_us", "p999_us", "max_us", "mean_us", "schedule_slips"];
    println!(
        "\nend-to-end latency at {} Hz, {} × {} s per system (same namespace, same probe, {})",
        rate, rounds, seconds, sched
    );
    println!("{:<28}{}", "", keys.iter().map(|k| format!("{:>15}", k)).collect::<String>());
    let node_name = format!("impactobs-lcm {}", observer);
    for (name, r) in [("C echo (baseline)", &b), (node_name.as_str(), &n)] {
        let cells: String = keys
            .iter()
            .map(|k| match r[*k].as_f64() {
                Some(x) if x.fract() == 0.0 => format!("{:>15}", x as i64),
                Some(x) => format!("{:>15.1}", x),
                None => format!("{:>15}", "-"),
            })
            .collect();
        println!("{:<28}{}", name, cells);
    }
    let over = |k: &str| n[k].as_f64().unwrap() - b[k].as_f64().unwrap();
    let step = |k: &str| summaries.iter().filter_map(|s| s["step_time_ns"][k].as_u64()).max().unwrap_or(0);
    println!(
        "node overhead over the C echo: p50 {:+.1} µs, p99 {:+.1} µs; observer step p50 {} ns, p99 {} ns (worst round)",
        over("p50_us"),
        over("p99_us"),
        step("p50"),
        step("p99")
    );
    let json = serde_json::json!({
        "rate_hz": rate,
        "seconds_per_run": seconds,
        "rounds": rounds,
        "observer": observer,
        "url": URL,
        "scheduling": sched,
        "baseline_c_echo": b,
        "node": n,
        "p50_overhead_us": over("p50_us"),
        "p99_overhead_us": over("p99_us"),
        "node_summaries": summaries,
        "loadavg_after": std::fs::read_to_string("/proc/loadavg").unwrap_or_default().trim(),
    });
    let out_dir = common::manifest_dir().join("../out");
    std::fs::create_dir_all(&out_dir).unwrap();
    let path = out_dir.join("bench-lcm.json");
    std::fs::write(&path, serde_json::to_string_pretty(&json).unwrap() + "\n").unwrap();
    println!("wrote {}", path.display());
}

//! Whole-process `impactobs simulate` of 1e6 steps (issue 11, item 4):
//! process start, stepping and the complete output file, to CSV and to
//! .npy, and the CSV with `--every 10`. The output goes to
//! $IMPACTOBS_BENCH_DIR (default: target/bench-simulate) so that a tmpfs
//! can be chosen. IMPACTOBS_BIN=path times another build of the CLI (e.g.
//! an older one, for a before/after; it runs the cases it supports).
//!
//! Before each timed run the output is removed and `sync` waits for the
//! previous file's writeback, so that every run writes a new file on an
//! idle disk. `csv_overwrite` keeps the previous file: replacing it costs
//! ext4 a flush of the new file's blocks in `rename` (auto_da_alloc, which
//! spares a zero-length file after a crash), 0.08 s for 127 MB here.
//!
//! cargo bench -p impactobs --bench simulate_output

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use std::path::PathBuf;
use std::process::Command;
use std::time::Duration;

fn bench(c: &mut Criterion) {
    let bin = std::env::var_os("IMPACTOBS_BIN").map(PathBuf::from).unwrap_or_else(|| env!("CARGO_BIN_EXE_impactobs").into());
    let dir = std::env::var_os("IMPACTOBS_BENCH_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("target/bench-simulate"));
    std::fs::create_dir_all(&dir).unwrap();
    let mut g = c.benchmark_group("simulate_1e6_steps");
    g.sample_size(10).measurement_time(Duration::from_secs(20)).warm_up_time(Duration::from_secs(2));
    let cases = [
        ("csv", "run.csv", &[][..], true),
        ("npy", "run.npy", &[][..], true),
        ("csv_every_10", "every.csv", &["--every", "10"][..], true),
        ("csv_overwrite", "over.csv", &[][..], false),
    ];
    for (name, file, extra, fresh) in cases {
        let out = dir.join(file);
        let run = || {
            let o = Command::new(&bin)
                .args(["simulate", "--dt", "1e-4", "--steps", "1000000", "--x0", "0.01,0,0,0", "--force-sine", "20,8.5", "--out"])
                .arg(&out)
                .args(extra)
                .output()
                .expect("run impactobs");
            // An older CLI writes CSV whatever the name: not a .npy run.
            let npy_ok = !file.ends_with(".npy") || std::fs::read(&out).map(|b| b.starts_with(b"\x93NUMPY")).unwrap_or(false);
            o.status.success() && npy_ok
        };
        if !run() {
            eprintln!("{}: `{}` not supported by {}, skipped", name, extra.join(" "), bin.display());
            continue;
        }
        let setup = || {
            if fresh {
                let _ = std::fs::remove_file(&out);
                let _ = Command::new("sync").status();
            }
        };
        g.bench_function(name, |b| b.iter_batched(setup, |_| assert!(run()), BatchSize::PerIteration));
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);

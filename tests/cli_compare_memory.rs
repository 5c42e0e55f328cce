//! Issue 22 item 14: `compare`'s memory does not grow with `--duration`
//! (main c97a6fa kept every sample of every stream and every observer's
//! estimates: ~0.5 GB per 1000 s, 3.9 GB and an abort at 10000 s). Its
//! own process: the peak resident size of the children (getrusage) must
//! see only these runs.

use std::process::Command;

fn peak_child_rss_kb() -> i64 {
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    assert_eq!(unsafe { libc::getrusage(libc::RUSAGE_CHILDREN, &mut u) }, 0);
    u.ru_maxrss
}

fn compare(duration: &str) {
    let d = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("compare-memory-{}", duration));
    let out = Command::new(env!("CARGO_BIN_EXE_impactobs"))
        .args(["compare", "--duration", duration, "--dt6", "2.5e-4", "--out", d.to_str().unwrap()])
        .output()
        .expect("run impactobs");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
}

#[test]
fn memory_does_not_grow_with_the_duration() {
    compare("3");
    let short = peak_child_rss_kb();
    compare("60");
    let long = peak_child_rss_kb();
    // main: 60 s at 4 kHz for 8 chapter-6 runs and 1 kHz for the rest ≈ +90 MB.
    assert!(long - short < 20_000, "peak RSS {} kB for 60 s vs {} kB for 3 s", long, short);
}

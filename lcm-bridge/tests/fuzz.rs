//! Seeded fuzz of `replay` (issue 22, "Must show"): 2000 logs with utime
//! jitter, gaps and corrupt fields (utimes, NaN, sizes, garbage, channel
//! names, log framing). For each: every measurement event read is counted
//! once, as used, unstepped (after the last step's instant) or dropped by
//! reason; the report is complete (exit status 0) exactly when nothing
//! lossy was injected; and nothing is written but the estimate log, one
//! event per published estimate.

mod common;

use impactobs_core::model::Model;
use impactobs_core::observer::{ObserverConfig, ObserverKind};
use impactobs_lcm::eventlog::EventLog;
use impactobs_lcm::logfile::LogWriter;
use impactobs_lcm::node::{Decimate, Node};
use impactobs_lcm::replay;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use std::sync::atomic::AtomicBool;

const CH: &[u8] = b"IMPACTOBS_MEASUREMENT";

#[test]
fn replay_accounts_for_every_event_of_damaged_logs() {
    let model = Model::thesis_oscillator();
    let base = common::oscillator_stream(&model, 5e-5, 400);
    // On tmpfs where there is one: every replay syncs its output.
    let shm = std::path::Path::new("/dev/shm");
    let dir = if shm.is_dir() { tempfile::tempdir_in(shm).unwrap() } else { tempfile::tempdir().unwrap() };
    let (inp_dir, out_dir) = (dir.path().join("in"), dir.path().join("out"));
    std::fs::create_dir_all(&inp_dir).unwrap();
    std::fs::create_dir_all(&out_dir).unwrap();
    let (input, output) = (inp_dir.join("in.lcmlog"), out_dir.join("out.lcmlog"));
    let stop = AtomicBool::new(false);
    let mut rng = StdRng::seed_from_u64(22);
    let (mut lossy_cases, mut clean_cases) = (0, 0);
    for case in 0..2000 {
        let n = rng.gen_range(70..400);
        let factor = [1u64, 4, 20][rng.gen_range(0..3)];
        let jitter = [0i64, 2, 8][rng.gen_range(0..3)];
        let decimate = if rng.gen_bool(0.5) { Decimate::Mean } else { Decimate::Last };
        let rate = [0.0, 0.002, 0.01, 0.05][rng.gen_range(0..4)];
        let mut lossy = false;
        let mut events: Vec<(Vec<u8>, Vec<u8>)> = Vec::new();
        let mut k = 0;
        while k < n {
            let mut m = base[k].clone();
            m.utime = 50 * k as i64 + rng.gen_range(-jitter..=jitter);
            let interior = k > 2 && k + 3 < n;
            let r: f64 = rng.gen();
            let kind = if interior && r < rate { rng.gen_range(0..8) } else { 99 };
            match kind {
                // A gap of 1..30 samples.
                0 => {
                    k += rng.gen_range(1..30).min(n - 3 - k);
                    lossy = true;
                    continue;
                }
                1 => {
                    m.utime += [1_000_000_000, -5_000_000, 300, -1 << 40][rng.gen_range(0..4)];
                    lossy = true;
                }
                2 => {
                    m.y[0] = f64::NAN;
                    lossy = true;
                }
                3 => {
                    m.num_outputs = 1;
                    m.y.truncate(1);
                    lossy = true;
                }
                4 => {
                    events.push((CH.to_vec(), b"\x01garbage".to_vec()));
                    lossy = true;
                }
                5 => events.push((b"OTHER".to_vec(), b"x".to_vec())),
                6 => {
                    let near: &[u8] = [&b"IMPACTOBS_MEASUREMENT\0"[..], b"impactobs_measurement", b"IMPACTOBS_MEASUREMENT\n"][rng.gen_range(0..3)];
                    events.push((near.to_vec(), m.encode().unwrap()));
                    k += 1;
                    lossy = true;
                    continue;
                }
                _ => {}
            }
            events.push((CH.to_vec(), m.encode().unwrap()));
            k += 1;
        }
        // Framing damage: a sync word of an interior event (kind 7's share).
        let damage = rate > 0.0 && rng.gen_bool(0.2);
        {
            let mut w = LogWriter::new(std::fs::File::create(&input).unwrap()).unwrap();
            for (i, (ch, data)) in events.iter().enumerate() {
                w.write_event(1_700_000_000_000_000 + 50 * i as i64, ch, data).unwrap();
            }
            w.finish().unwrap();
        }
        if damage {
            let mut b = std::fs::read(&input).unwrap();
            let i = events.len() / 2;
            let off: usize = events[..i].iter().map(|(c, d)| 28 + c.len() + d.len()).sum();
            b[off] ^= 0x10;
            std::fs::write(&input, &b).unwrap();
            lossy = true;
        }
        let cfg = ObserverConfig::new(&model, ObserverKind::Simulation, 5e-5 * factor as f64);
        let mut node = Node::new(&model, &cfg, decimate).unwrap();
        node.set_quiet(true);
        let rep = replay::replay(&input, &output, &mut node, "IMPACTOBS_MEASUREMENT", "EST", &stop, true)
            .unwrap_or_else(|e| panic!("case {}: replay refused: {}", case, e));
        let s = node.stats();
        let who = format!("case {} (n {}, N {}, jitter {}, {:?}, rate {}): {:?} {:?}", case, n, factor, jitter, decimate, rate, rep.to_json(), s.to_json());
        assert_eq!(rep.measurements, s.received, "{}", who);
        assert_eq!(s.received, s.used + s.unstepped + s.dropped_total(), "{}", who);
        assert_eq!(rep.dropped_events, s.dropped_total(), "{}", who);
        assert_eq!(rep.complete(), !lossy, "{}", who);
        if !lossy {
            assert_eq!((s.dropped_total(), s.missed, s.restarts, s.unstepped < factor), (0, 0, 0, true), "{}", who);
            clean_cases += 1;
        } else {
            lossy_cases += 1;
        }
        // Nothing written but the estimate log.
        let written: Vec<_> = std::fs::read_dir(&out_dir).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(written, vec![std::ffi::OsString::from("out.lcmlog")], "{}", who);
        assert_eq!(std::fs::read_dir(&inp_dir).unwrap().count(), 1, "{}", who);
        let out = EventLog::read_all(&output).unwrap();
        assert_eq!((out.len() as u64, rep.written), (s.published, s.published), "{}", who);
        assert!(out.iter().all(|e| e.channel == "EST"));
    }
    assert!(lossy_cases > 500 && clean_cases > 300, "{} lossy, {} clean", lossy_cases, clean_cases);
}

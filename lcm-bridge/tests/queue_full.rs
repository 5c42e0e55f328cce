//! Issue 22, item 10 (second half): the live node with `--queue-capacity 1`
//! on udpm (inside a private network namespace, multicast over its
//! loopback) under a fast burst of measurement_t. Every message that
//! reaches the node's socket is accounted for: received = published,
//! received = used + unstepped + dropped by reason, the losses dropped as
//! `queue_full`, and the node exits with status 1 ("something was lost").
//! liblcm 1.3.1 dropped them from its own queue and counted them nowhere.

mod common;

use common::{Netns, Proc};
use impactobs_lcm::lcm::Lcm;
use std::io::BufReader;
use std::process::Stdio;
use std::time::Duration;

/// A 4 MiB receive buffer, as the other udpm tests: the kernel keeps the
/// whole burst, so losses can only be the node's.
const URL: &str = "udpm://239.255.76.67:7667?ttl=0&recv_buf_size=4194304";
const MEAS: &str = "IMPACTOBS_MEASUREMENT";

/// UDP datagrams the kernel of the namespace dropped for a full socket
/// buffer (/proc/net/snmp, `Udp: ... RcvbufErrors`).
fn kernel_udp_drops(ns: &Netns) -> u64 {
    let out = ns.command("cat").arg("/proc/net/snmp").output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    let udp: Vec<&str> = text.lines().filter(|l| l.starts_with("Udp:")).collect();
    assert_eq!(udp.len(), 2, "{}", text);
    let (names, values) = (udp[0].split_whitespace(), udp[1].split_whitespace());
    names.zip(values).find(|(n, _)| *n == "RcvbufErrors").map(|(_, v)| v.parse().unwrap()).unwrap()
}

#[test]
fn live_node_counts_every_message_its_full_queue_drops() {
    let Some(ns) = Netns::new() else { return };
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (model_path, model) = common::thesis_model_file(d);
    let summary = d.join("summary.json");
    let mut cmd = ns.command(common::node_bin());
    cmd.arg("--model").arg(&model_path).args(["--observer", "simulation", "--dt", "5e-5", "--queue-capacity", "1"]);
    cmd.arg("--summary").arg(&summary).args(["--lcm-url", URL]).stderr(Stdio::piped());
    let mut node = Proc::spawn("impactobs-lcm", &mut cmd);
    let mut err = BufReader::new(node.child.stderr.take().unwrap());
    Proc::wait_for_line("impactobs-lcm", &mut err, "listening on", Duration::from_secs(30));
    let log = std::thread::spawn(move || {
        let mut all = String::new();
        let _ = std::io::Read::read_to_string(&mut err, &mut all);
        all
    });

    // 10000 samples at 20 kHz: the first 128 paced, so that the node
    // measures the stream's period from regular intervals (a burst's gaps
    // among the first 64 samples could make it refuse the stream), then
    // bursts of 200 back to back (far faster than one observer step each),
    // 2 ms apart.
    let n = 10_000;
    let lead = 128;
    let msgs: Vec<Vec<u8>> = common::oscillator_stream(&model, 5e-5, n).iter().map(|m| m.encode().unwrap()).collect();
    let kernel_before = kernel_udp_drops(&ns);
    ns.run(|| {
        let lcm = Lcm::new(URL).unwrap();
        for m in &msgs[..lead] {
            lcm.publish_str(MEAS, m).unwrap();
            std::thread::sleep(Duration::from_micros(300));
        }
        for burst in msgs[lead..].chunks(200) {
            for m in burst {
                lcm.publish_str(MEAS, m).unwrap();
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    });
    // Let the node take what it holds, then stop it as an operator would.
    std::thread::sleep(Duration::from_millis(500));
    let kernel_lost = kernel_udp_drops(&ns) - kernel_before;
    node.signal(libc::SIGINT);
    let st = node.wait(Duration::from_secs(30));
    let stderr = log.join().unwrap();
    eprintln!("{}", stderr);
    assert!(!stderr.contains("the measurement period (from utime) is"), "the node refused the stream: {}", stderr);
    assert_eq!(kernel_lost, 0, "the kernel dropped {} datagrams (socket buffer): the test cannot tell the node's losses", kernel_lost);

    let s = common::summary_json(&summary);
    let (received, used, unstepped, dropped) =
        (s["received"].as_u64().unwrap(), s["used"].as_u64().unwrap(), s["unstepped"].as_u64().unwrap(), s["dropped_total"].as_u64().unwrap());
    // Every message published reached the node's count ...
    assert_eq!(received, n as u64, "messages lost without being counted: {}", s);
    // ... and each one was used, left unstepped or dropped with a reason.
    assert_eq!(used + unstepped + dropped, received, "{}", s);
    let by_reason: u64 = s["dropped"].as_object().unwrap().values().map(|v| v.as_u64().unwrap()).sum();
    assert_eq!(by_reason, dropped, "{}", s);
    let queue_full = s["dropped"]["queue_full"].as_u64().unwrap();
    assert!(queue_full > 0, "a burst into a queue of 1 should overflow it: {}", s);
    // (The gaps the queue leaves can make a sample after one look
    // corrupt: a few out_of_order drops besides.)
    assert!(queue_full * 10 >= dropped * 9, "the losses are the queue's: {}", s);
    // Something was lost: exit status 1, saying what.
    assert_eq!(st.code(), Some(1), "{}", stderr);
    assert!(stderr.contains(&format!("queue_full {}", queue_full)) && stderr.contains("exit status 1"), "{}", stderr);
    assert!(!stderr.contains("panicked"), "{}", stderr);
}

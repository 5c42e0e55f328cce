//! The safe liblcm wrapper on the providers that need no network (memq,
//! file), and the event-log API.

use impactobs_lcm::eventlog::EventLog;
use impactobs_lcm::lcm::{self, Lcm, LcmError};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

type Inbox = Arc<Mutex<Vec<(String, Vec<u8>)>>>;

fn recorder(lcm: &mut Lcm, channel_re: &str) -> Inbox {
    let inbox: Inbox = Arc::default();
    let i = Arc::clone(&inbox);
    lcm.subscribe(channel_re, move |m, _| i.lock().unwrap().push((m.channel.to_string(), m.data.to_vec())))
        .unwrap();
    inbox
}

#[test]
fn memq_delivers_in_order_to_matching_subscriptions() {
    let mut lcm = Lcm::new("memq://").unwrap();
    let exact = recorder(&mut lcm, &lcm::exact_channel_regex("A.B"));
    let all = recorder(&mut lcm, ".*");
    for (ch, data) in [("A.B", &b"one"[..]), ("AxB", b"two"), ("A.B", b""), ("A.B", &[0u8, 255, 7][..])] {
        lcm.publish_str(ch, data).unwrap();
    }
    let mut handled = 0;
    while lcm.handle_timeout(0).unwrap() {
        handled += 1;
    }
    assert_eq!(handled, 4);
    let exact = exact.lock().unwrap().clone();
    let expect: Vec<(String, Vec<u8>)> =
        vec![("A.B".into(), b"one".to_vec()), ("A.B".into(), vec![]), ("A.B".into(), vec![0, 255, 7])];
    assert_eq!(exact, expect, "the escaped regex matches `A.B` only, not `AxB`");
    assert_eq!(all.lock().unwrap().len(), 4);
}

#[test]
fn handle_timeout_times_out_and_fileno_signals_readiness() {
    let mut lcm = Lcm::new("memq://").unwrap();
    let _inbox = recorder(&mut lcm, "X");
    let t0 = Instant::now();
    assert!(!lcm.handle_timeout(50).unwrap());
    let waited = t0.elapsed();
    assert!(waited >= Duration::from_millis(45), "returned after {:?}", waited);

    let mut pfd = libc::pollfd { fd: lcm.fileno(), events: libc::POLLIN, revents: 0 };
    // SAFETY: one valid pollfd.
    assert_eq!(unsafe { libc::poll(&mut pfd, 1, 0) }, 0, "nothing pending yet");
    lcm.publish_str("X", b"hi").unwrap();
    assert_eq!(unsafe { libc::poll(&mut pfd, 1, 1000) }, 1, "fileno readable after publish");
    assert!(lcm.handle_timeout(0).unwrap());
}

#[test]
fn a_panicking_callback_is_contained_and_disabled() {
    let mut lcm = Lcm::new("memq://").unwrap();
    let calls = Arc::new(AtomicUsize::new(0));
    let c = Arc::clone(&calls);
    lcm.subscribe("BOOM", move |_, _| {
        c.fetch_add(1, Ordering::SeqCst);
        panic!("callback failure (expected by the test)");
    })
    .unwrap();
    let ok = recorder(&mut lcm, "BOOM");
    lcm.publish_str("BOOM", b"1").unwrap();
    lcm.publish_str("BOOM", b"2").unwrap();
    assert_eq!(lcm.handle(), Err(LcmError::CallbackPanicked("BOOM".into())));
    // The other subscription got the message; the panicking one is not called again.
    lcm.handle().unwrap();
    assert_eq!(calls.load(Ordering::SeqCst), 1);
    assert_eq!(ok.lock().unwrap().len(), 2);
}

#[test]
fn callbacks_can_publish_on_the_receiving_instance() {
    let mut lcm = Lcm::new("memq://").unwrap();
    let pong = lcm::channel("PONG").unwrap();
    lcm.subscribe("PING", move |m, p| {
        let mut reply = m.data.to_vec();
        reply.reverse();
        p.publish(&pong, &reply).unwrap();
    })
    .unwrap();
    let got = recorder(&mut lcm, "PONG");
    lcm.publish_str("PING", b"abc").unwrap();
    lcm.handle().unwrap();
    lcm.handle().unwrap();
    assert_eq!(got.lock().unwrap().as_slice(), &[("PONG".to_string(), b"cba".to_vec())]);
}

#[test]
fn bad_urls_and_channels_are_errors() {
    assert!(matches!(Lcm::new("nosuchprovider://x"), Err(LcmError::Create(_))));
    assert!(matches!(Lcm::new("file:///nonexistent/dir/log?mode=r"), Err(LcmError::Create(_))));
    let lcm = Lcm::new("memq://").unwrap();
    assert!(matches!(lcm.publish_str(&"C".repeat(64), b""), Err(LcmError::BadChannel(_))));
    assert!(matches!(lcm.publish_str("A\0B", b""), Err(LcmError::BadChannel(_))));
    assert!(matches!(lcm.publish_str("", b""), Err(LcmError::BadChannel(_))));
    lcm.publish_str(&"C".repeat(63), b"").unwrap();
}

#[test]
fn file_provider_writes_logs_that_eventlog_and_the_file_provider_read_back() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("a.lcmlog");
    let url = format!("file://{}?mode=w", path.display());
    let payloads: Vec<Vec<u8>> = (0..500u32).map(|k| k.to_be_bytes().repeat((k % 7) as usize + 1)).collect();
    {
        let w = Lcm::new(&url).unwrap();
        for (k, p) in payloads.iter().enumerate() {
            w.publish_str(if k % 2 == 0 { "EVEN" } else { "ODD" }, p).unwrap();
        }
    }
    // The event-log API sees every event, in order, with its channel.
    let events = EventLog::read_all(&path).unwrap();
    assert_eq!(events.len(), payloads.len());
    for (k, e) in events.iter().enumerate() {
        assert_eq!(e.eventnum, k as i64);
        assert_eq!(e.channel, if k % 2 == 0 { "EVEN" } else { "ODD" });
        assert_eq!(e.data, payloads[k]);
    }
    assert!(events.windows(2).all(|w| w[0].timestamp <= w[1].timestamp));

    // The read-mode file provider dispatches them as fast as possible and
    // reports the end of the log as an lcm_handle error.
    let mut r = Lcm::new(&format!("file://{}?mode=r&speed=0", path.display())).unwrap();
    let odd = recorder(&mut r, "ODD");
    let mut n = 0;
    loop {
        match r.handle() {
            Ok(()) => n += 1,
            Err(LcmError::Handle) => break,
            Err(e) => panic!("{}", e),
        }
        assert!(n <= payloads.len(), "the file provider did not stop at the end of the log");
    }
    assert_eq!(n, payloads.len());
    let odd = odd.lock().unwrap();
    assert_eq!(odd.len(), payloads.len() / 2);
    assert!(odd.iter().enumerate().all(|(i, (_, d))| *d == payloads[2 * i + 1]));
}

#[test]
fn eventlog_writes_what_it_reads() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("b.lcmlog");
    {
        let mut log = EventLog::create(&path).unwrap();
        for k in 0..50i64 {
            log.write(1_000_000 + k * 50, "CH", &k.to_le_bytes()).unwrap();
        }
    }
    let ev = EventLog::read_all(&path).unwrap();
    assert_eq!(ev.len(), 50);
    for (k, e) in ev.iter().enumerate() {
        assert_eq!((e.eventnum, e.timestamp, e.channel.as_str()), (k as i64, 1_000_000 + k as i64 * 50, "CH"));
        assert_eq!(e.data, (k as i64).to_le_bytes());
    }
    assert!(EventLog::open(dir.path().join("missing.lcmlog")).is_err());
}

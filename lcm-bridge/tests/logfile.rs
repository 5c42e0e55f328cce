//! The replay's log reader and writer against liblcm's event-log API (an
//! independent implementation of the format), and the reader on damaged
//! logs: every intact event comes back byte for byte, and every byte of
//! the file is either in an event or in a reported skipped stretch.

use impactobs_lcm::eventlog::EventLog;
use impactobs_lcm::logfile::{Item, LogReader, LogWriter, SkipReason, Skipped};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

#[derive(Clone, Debug, PartialEq)]
struct Ev {
    offset: u64,
    eventnum: i64,
    timestamp: i64,
    channel: Vec<u8>,
    data: Vec<u8>,
}

fn read(bytes: &[u8]) -> (Vec<Ev>, Vec<Skipped>) {
    let mut r = LogReader::new(bytes);
    let (mut evs, mut skips) = (Vec::new(), Vec::new());
    while let Some(item) = r.next_item() {
        match item {
            Item::Event(e) => evs.push(Ev {
                offset: e.offset,
                eventnum: e.eventnum,
                timestamp: e.timestamp,
                channel: e.channel.to_vec(),
                data: e.data.to_vec(),
            }),
            Item::Skipped(s) => skips.push(s),
        }
    }
    (evs, skips)
}

/// A log of `n` events with random channels (1..63 bytes) and data
/// (0..300 bytes), written by liblcm; returns its bytes and the events
/// with the offsets they must have.
fn liblcm_log(n: usize, seed: u64) -> (Vec<u8>, Vec<Ev>) {
    let mut rng = StdRng::seed_from_u64(seed);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("x.lcmlog");
    let mut log = EventLog::create(&path).unwrap();
    let mut evs = Vec::new();
    let mut off = 0u64;
    for k in 0..n {
        let len = rng.gen_range(1..=63);
        let channel: String = (0..len).map(|_| rng.gen_range(b'A'..=b'Z') as char).collect();
        let data: Vec<u8> = (0..rng.gen_range(0..300)).map(|_| rng.gen()).collect();
        let ts = 1_700_000_000_000_000 + 50 * k as i64;
        log.write(ts, &channel, &data).unwrap();
        evs.push(Ev { offset: off, eventnum: k as i64, timestamp: ts, channel: channel.into_bytes(), data: data.clone() });
        off += 28 + len as u64 + data.len() as u64;
    }
    drop(log);
    let bytes = std::fs::read(&path).unwrap();
    assert_eq!(bytes.len() as u64, off, "the event layout assumed here is liblcm's");
    (bytes, evs)
}

fn accounted(bytes: &[u8], evs: &[Ev], skips: &[Skipped]) {
    let mut parts: Vec<(u64, u64)> = evs.iter().map(|e| (e.offset, 28 + (e.channel.len() + e.data.len()) as u64)).collect();
    parts.extend(skips.iter().map(|s| (s.offset, s.len)));
    parts.sort();
    let mut at = 0;
    for (o, l) in parts {
        assert_eq!(o, at, "bytes {}..{} are neither an event nor reported as skipped", at, o);
        at = o + l;
    }
    assert_eq!(at, bytes.len() as u64);
}

#[test]
fn reader_and_writer_agree_with_liblcm() {
    let (bytes, evs) = liblcm_log(500, 1);
    let (got, skips) = read(&bytes);
    assert!(skips.is_empty(), "{:?}", skips);
    assert_eq!(got, evs);
    // Ours written, liblcm's read back.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("y.lcmlog");
    let mut w = LogWriter::new(std::fs::File::create(&path).unwrap()).unwrap();
    for e in &evs {
        w.write_event(e.timestamp, &e.channel, &e.data).unwrap();
    }
    w.finish().unwrap();
    assert_eq!(std::fs::read(&path).unwrap(), bytes, "same bytes as liblcm writes");
    let back = EventLog::read_all(&path).unwrap();
    assert_eq!(back.len(), evs.len());
    for (b, e) in back.iter().zip(&evs) {
        assert_eq!((b.eventnum, b.timestamp, b.channel.as_bytes(), &b.data), (e.eventnum, e.timestamp, &e.channel[..], &e.data));
    }
}

fn len_of(e: &Ev) -> u64 {
    28 + (e.channel.len() + e.data.len()) as u64
}

#[test]
fn each_kind_of_damage_is_skipped_and_reported_where_it_is() {
    let (bytes, evs) = liblcm_log(200, 2);
    let k = 100;
    let at = evs[k].offset as usize;
    let others: Vec<Ev> = evs.iter().enumerate().filter(|(i, _)| *i != k).map(|(_, e)| e.clone()).collect();
    let whole_k = vec![Skipped { offset: evs[k].offset, len: len_of(&evs[k]), reason: SkipReason::NoHeader }];

    // Damaged sync word (issue 10 item 17: liblcm stopped here).
    let mut b = bytes.clone();
    b[at] ^= 0x10;
    assert_eq!(read(&b), (others.clone(), whole_k.clone()));
    // Channel length 0, and a data length beyond the end of the file.
    let mut b = bytes.clone();
    b[at + 20..at + 24].copy_from_slice(&0i32.to_be_bytes());
    assert_eq!(read(&b), (others.clone(), whole_k.clone()));
    let mut b = bytes.clone();
    b[at + 24..at + 28].copy_from_slice(&(1i32 << 27).to_be_bytes());
    assert_eq!(read(&b), (others.clone(), vec![Skipped { reason: SkipReason::BadLength, ..whole_k[0] }]));
    // A data length that swallows the next events: event k is rejected,
    // the ones it would have swallowed are kept.
    let mut b = bytes.clone();
    let dl = evs[k].data.len() as i32 + len_of(&evs[k + 1]) as i32 + 10;
    b[at + 24..at + 28].copy_from_slice(&dl.to_be_bytes());
    let (got, skips) = read(&b);
    assert_eq!(got, others);
    assert_eq!(skips, vec![Skipped { reason: SkipReason::BadLength, ..whole_k[0] }]);
    // A data length 3 bytes short: event k comes back short (its decoder
    // will reject it), the 3 bytes after it are skipped.
    let mut b = bytes.clone();
    let dl = evs[k].data.len() as i32 - 3;
    b[at + 24..at + 28].copy_from_slice(&dl.to_be_bytes());
    let (got, skips) = read(&b);
    assert_eq!(got.len(), evs.len());
    assert_eq!(got[k].data, evs[k].data[..evs[k].data.len() - 3]);
    assert_eq!(skips, vec![Skipped { offset: evs[k + 1].offset - 3, len: 3, reason: SkipReason::NoHeader }]);
    // Junk before the first event and between two events.
    let mut b = b"junk!".to_vec();
    b.extend_from_slice(&bytes[..at]);
    b.extend_from_slice(&[0xED, 0xA1, 0xDA, 0x01, 0, 0, 0]);
    b.extend_from_slice(&bytes[at..]);
    let (got, skips) = read(&b);
    assert_eq!(got.len(), evs.len());
    assert_eq!(got.iter().map(|e| &e.data).collect::<Vec<_>>(), evs.iter().map(|e| &e.data).collect::<Vec<_>>());
    assert_eq!(skips[0], Skipped { offset: 0, len: 5, reason: SkipReason::NoHeader });
    assert_eq!((skips.len(), skips[1].offset, skips[1].len), (2, at as u64 + 5, 7));
    accounted(&b, &got, &skips);
    // A log cut inside its last event.
    let cut = bytes.len() - 5;
    let (got, skips) = read(&bytes[..cut]);
    assert_eq!(got, evs[..evs.len() - 1]);
    let last = evs.last().unwrap();
    assert_eq!(skips, vec![Skipped { offset: last.offset, len: len_of(last) - 5, reason: SkipReason::TruncatedTail }]);
    // Nothing but junk.
    let junk: Vec<u8> = (0..100_000u32).map(|i| (i.wrapping_mul(2654435761) >> 13) as u8).collect();
    let (got, skips) = read(&junk);
    assert!(got.is_empty());
    assert_eq!(skips, vec![Skipped { offset: 0, len: junk.len() as u64, reason: SkipReason::NoHeader }]);
}

#[test]
fn random_bit_flips_lose_no_intact_event() {
    let (bytes, evs) = liblcm_log(2000, 3);
    let mut rng = StdRng::seed_from_u64(4);
    for trial in 0..40 {
        let mut b = bytes.clone();
        let flips: Vec<usize> = (0..rng.gen_range(1..40)).map(|_| rng.gen_range(0..b.len())).collect();
        for &f in &flips {
            b[f] ^= 1 << rng.gen_range(0..8);
        }
        let (got, skips) = read(&b);
        accounted(&b, &got, &skips);
        for e in &evs {
            let (lo, hi) = (e.offset as usize, (e.offset + len_of(e)) as usize);
            if flips.iter().all(|&f| f < lo || f >= hi) {
                assert!(got.contains(e), "trial {}: intact event {} at offset {} lost (flips {:?})", trial, e.eventnum, e.offset, flips);
            }
        }
        assert!(!skips.is_empty() || got.len() == evs.len());
    }
}

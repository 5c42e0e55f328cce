//! The Rust codec against lcm-gen's own output: fingerprints (C, C++,
//! Python), byte-identical encodings of random messages, each side
//! decoding the other's, and agreement on what is rejected.

mod common;

use common::Peers;
use impactobs_lcm::codec::DecodeError;
use impactobs_lcm::types::ALL_TYPES;
use impactobs_lcm::{Measurement, StateEstimate};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;
use std::process::Command;

fn c_name(full: &str) -> String {
    full.replace('.', "_")
}

fn run(cmd: &mut Command) -> String {
    let out = cmd.output().unwrap();
    assert!(out.status.success(), "{:?}: {}", cmd, String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout).unwrap()
}

fn parse_hashes(text: &str) -> BTreeMap<String, u64> {
    text.lines()
        .map(|l| {
            let (name, hex) = l.split_once(' ').unwrap();
            (name.to_string(), u64::from_str_radix(hex.trim().trim_start_matches("0x"), 16).unwrap())
        })
        .collect()
}

#[test]
fn fingerprints_equal_lcm_gen_c_cpp_python() {
    let peers = Peers::generate();
    let ours: BTreeMap<String, u64> = ALL_TYPES.iter().map(|(n, f)| (n.to_string(), *f)).collect();
    assert_eq!(ours.len(), 2, "expected the two project types, got {:?}", ours.keys());

    // C: lcm-gen's __<type>_get_hash() of every type.
    let mut c = String::from("#include <stdio.h>\n#include <inttypes.h>\n");
    for (n, _) in ALL_TYPES {
        let _ = writeln!(c, "#include \"{}.h\"", c_name(n));
    }
    c.push_str("int main(void) {\n");
    for (n, _) in ALL_TYPES {
        let _ = writeln!(c, "    printf(\"{} 0x%016\" PRIx64 \"\\n\", (uint64_t) __{}_get_hash());", n, c_name(n));
    }
    c.push_str("    return 0;\n}\n");
    let src = peers.path().join("hashes.c");
    std::fs::write(&src, c).unwrap();
    let exe = peers.build("hashes_c", &[src], false);
    assert_eq!(parse_hashes(&run(&mut Command::new(exe))), ours, "C fingerprints");

    // C++: T::getHash().
    let mut cpp = String::from("#include <cstdio>\n#include <cinttypes>\n");
    for (n, _) in ALL_TYPES {
        let _ = writeln!(cpp, "#include \"{}.hpp\"", n.replace('.', "/"));
    }
    cpp.push_str("int main() {\n");
    for (n, _) in ALL_TYPES {
        let _ = writeln!(
            cpp,
            "    std::printf(\"{} 0x%016\" PRIx64 \"\\n\", (uint64_t) {}::getHash());",
            n,
            n.replace('.', "::")
        );
    }
    cpp.push_str("    return 0;\n}\n");
    let src = peers.path().join("hashes.cpp");
    std::fs::write(&src, cpp).unwrap();
    let exe = peers.build("hashes_cpp", &[src], true);
    assert_eq!(parse_hashes(&run(&mut Command::new(exe))), ours, "C++ fingerprints");

    // Python: the packed fingerprint lcm-gen's Python code puts on the wire.
    let mut py = String::from("import struct\n");
    for (n, _) in ALL_TYPES {
        let (pkg, t) = n.split_once('.').unwrap();
        let _ = writeln!(py, "from {} import {}", pkg, t);
        let _ = writeln!(py, "print('{}', '0x%016x' % struct.unpack('>Q', {}._get_packed_fingerprint())[0])", n, t);
    }
    let out = run(Command::new(common::python()).arg("-c").arg(py).env("PYTHONPATH", peers.path()));
    assert_eq!(parse_hashes(&out), ours, "Python fingerprints");

    // The per-type base hash literal in lcm-gen's C source.
    for (name, base) in [
        ("impactobs.measurement_t", Measurement::BASE_HASH),
        ("impactobs.state_estimate_t", StateEstimate::BASE_HASH),
    ] {
        let text = std::fs::read_to_string(peers.path().join(format!("{}.c", c_name(name)))).unwrap();
        let lit = text.split("(uint64_t)0x").nth(1).unwrap().split("LL").next().unwrap();
        assert_eq!(u64::from_str_radix(lit, 16).unwrap(), base, "{} base hash", name);
    }
}

// ------------------------------------------------------------ random data

fn rand_f64(rng: &mut StdRng) -> f64 {
    match rng.gen_range(0..8) {
        0 => f64::from_bits(rng.gen()), // any bit pattern, NaN payloads included
        1 => [0.0, -0.0, f64::INFINITY, f64::NEG_INFINITY, f64::MIN_POSITIVE / 4.0, f64::MAX][rng.gen_range(0..6)],
        _ => rng.gen_range(-1e3..1e3),
    }
}

fn rand_measurement(rng: &mut StdRng) -> Measurement {
    let (p, s, m) = (rng.gen_range(0..7), rng.gen_range(0..4), rng.gen_range(0..5));
    Measurement {
        utime: rng.gen(),
        num_outputs: p,
        y: (0..p).map(|_| rand_f64(rng)).collect(),
        num_inputs: s,
        f: (0..s).map(|_| rand_f64(rng)).collect(),
        num_contacts: m,
        contact: (0..m).map(|_| rng.gen()).collect(),
    }
}

fn rand_estimate(rng: &mut StdRng) -> StateEstimate {
    let n = rng.gen_range(0..6);
    StateEstimate {
        utime: rng.gen(),
        num_dof: n,
        q: (0..n).map(|_| rand_f64(rng)).collect(),
        u: (0..n).map(|_| rand_f64(rng)).collect(),
        observer: rng.gen(),
        estimate_offset: rng.gen(),
        seq: rng.gen(),
        missed: rng.gen(),
        dropped: rng.gen(),
        step_time_ns: rng.gen(),
        resets: rng.gen(),
    }
}

fn bits(v: &[f64]) -> String {
    v.iter().map(|x| format!(" {:016x}", x.to_bits())).collect()
}

fn meas_text(m: &Measurement) -> String {
    let c: String = m.contact.iter().map(|&b| format!(" {}", b as u8)).collect();
    format!("{} {}{} {}{} {}{}", m.utime, m.num_outputs, bits(&m.y), m.num_inputs, bits(&m.f), m.num_contacts, c)
}

fn est_text(e: &StateEstimate) -> String {
    format!(
        "{} {}{}{} {} {} {} {} {} {} {}",
        e.utime,
        e.num_dof,
        bits(&e.q),
        bits(&e.u),
        e.observer,
        e.estimate_offset,
        e.seq,
        e.missed,
        e.dropped,
        e.step_time_ns,
        e.resets
    )
}

fn write_blobs(path: &Path, blobs: &[Vec<u8>]) {
    let mut b = Vec::new();
    for x in blobs {
        b.extend_from_slice(&(x.len() as u32).to_ne_bytes());
        b.extend_from_slice(x);
    }
    std::fs::write(path, b).unwrap();
}

fn read_blobs(path: &Path) -> Vec<Vec<u8>> {
    let b = std::fs::read(path).unwrap();
    let mut v = Vec::new();
    let mut i = 0;
    while i < b.len() {
        let n = u32::from_ne_bytes(b[i..i + 4].try_into().unwrap()) as usize;
        v.push(b[i + 4..i + 4 + n].to_vec());
        i += 4 + n;
    }
    v
}

/// Encode with C, compare with Rust; decode each other's; returns C's
/// decodings of the Rust bytes as text lines.
fn c_roundtrip(peer: &Path, dir: &Path, ty: &str, texts: &[String], rust: &[Vec<u8>]) -> (Vec<Vec<u8>>, Vec<String>) {
    let txt = dir.join(format!("{}.txt", ty));
    std::fs::write(&txt, texts.join("\n") + "\n").unwrap();
    let c_bin = dir.join(format!("{}.c.bin", ty));
    run(Command::new(peer).args(["encode", ty]).arg(&txt).arg(&c_bin));
    let rust_bin = dir.join(format!("{}.rust.bin", ty));
    write_blobs(&rust_bin, rust);
    let back = dir.join(format!("{}.back.txt", ty));
    run(Command::new(peer).args(["decode", ty]).arg(&rust_bin).arg(&back));
    let lines = std::fs::read_to_string(&back).unwrap().lines().map(|l| l.to_string()).collect();
    (read_blobs(&c_bin), lines)
}

#[test]
fn random_messages_are_byte_identical_with_lcm_gen_c() {
    let peers = Peers::generate();
    let peer = peers.build_peer("codec_peer.c");
    let mut rng = StdRng::seed_from_u64(0x1c0_ffee);
    let dir = peers.path();

    let meas: Vec<Measurement> = (0..400).map(|_| rand_measurement(&mut rng)).collect();
    let rust: Vec<Vec<u8>> = meas.iter().map(|m| m.encode().unwrap()).collect();
    let texts: Vec<String> = meas.iter().map(meas_text).collect();
    let (c_bytes, c_decoded) = c_roundtrip(&peer, dir, "measurement", &texts, &rust);
    assert_eq!(c_bytes.len(), meas.len());
    for (k, m) in meas.iter().enumerate() {
        assert_eq!(rust[k], c_bytes[k], "measurement {}: Rust and C encodings differ", k);
        assert_eq!(rust[k].len(), m.encoded_size());
        let d = Measurement::decode(&c_bytes[k]).unwrap();
        assert_eq!(meas_text(&d), texts[k], "measurement {}: Rust decoding of C bytes", k);
        assert_eq!(c_decoded[k], texts[k], "measurement {}: C decoding of Rust bytes", k);
    }

    let est: Vec<StateEstimate> = (0..400).map(|_| rand_estimate(&mut rng)).collect();
    let rust: Vec<Vec<u8>> = est.iter().map(|e| e.encode().unwrap()).collect();
    let texts: Vec<String> = est.iter().map(est_text).collect();
    let (c_bytes, c_decoded) = c_roundtrip(&peer, dir, "estimate", &texts, &rust);
    assert_eq!(c_bytes.len(), est.len());
    for (k, e) in est.iter().enumerate() {
        assert_eq!(rust[k], c_bytes[k], "estimate {}: Rust and C encodings differ", k);
        assert_eq!(rust[k].len(), e.encoded_size());
        let d = StateEstimate::decode(&c_bytes[k]).unwrap();
        assert_eq!(est_text(&d), texts[k], "estimate {}: Rust decoding of C bytes", k);
        assert_eq!(c_decoded[k], texts[k], "estimate {}: C decoding of Rust bytes", k);
    }
}

#[test]
fn rust_and_c_reject_the_same_broken_messages() {
    let peers = Peers::generate();
    let peer = peers.build_peer("codec_peer.c");
    let mut rng = StdRng::seed_from_u64(7);
    let good = Measurement {
        utime: 123,
        num_outputs: 2,
        y: vec![1.0, 2.0],
        num_inputs: 1,
        f: vec![0.5],
        num_contacts: 1,
        contact: vec![true],
    };
    let bytes = good.encode().unwrap();
    let mut cases: Vec<(Vec<u8>, &str)> = Vec::new();
    // Every proper prefix is truncated.
    for n in 0..bytes.len() {
        cases.push((bytes[..n].to_vec(), "truncated"));
    }
    // Any other fingerprint.
    for _ in 0..20 {
        let mut b = bytes.clone();
        let fp: u64 = rng.gen();
        b[..8].copy_from_slice(&fp.to_be_bytes());
        cases.push((b, "fingerprint"));
    }
    // A state estimate is not a measurement.
    cases.push((StateEstimate { num_dof: 2, q: vec![0.0; 2], u: vec![0.0; 2], ..Default::default() }.encode().unwrap(), "fingerprint"));
    // Negative and too-large array lengths.
    for len in [-1i32, -100, 7, 1000] {
        let mut b = bytes.clone();
        b[16..20].copy_from_slice(&len.to_be_bytes());
        cases.push((b, if len < 0 { "negative" } else { "truncated" }));
    }
    // Extra bytes after a complete message.
    let mut b = bytes.clone();
    b.push(0);
    cases.push((b, "trailing"));
    // Lengths near the int32 limits: lcm-gen 1.3.1's C decoder overflows
    // `sizeof(double) * n` in int arithmetic and reads out of bounds
    // (segfault), so only the Rust side is asked about these.
    let mut rust_only: Vec<(Vec<u8>, &str)> = Vec::new();
    for len in [i32::MIN, i32::MAX, i32::MAX / 8 + 1] {
        let mut b = bytes.clone();
        b[16..20].copy_from_slice(&len.to_be_bytes());
        rust_only.push((b, if len < 0 { "negative" } else { "truncated" }));
    }

    for (b, want) in cases.iter().chain(&rust_only) {
        let e = Measurement::decode(b).unwrap_err();
        let got = match e {
            DecodeError::Truncated { .. } => "truncated",
            DecodeError::Fingerprint { .. } => "fingerprint",
            DecodeError::NegativeLength { .. } => "negative",
            DecodeError::TrailingBytes { .. } => "trailing",
            DecodeError::BadString { .. } => "string",
        };
        assert_eq!(got, *want, "{} bytes: {}", b.len(), e);
    }
    // lcm-gen's C decoder rejects all of them too (the peer also requires
    // the whole buffer to be consumed, as the node does).
    let path = peers.path().join("broken.bin");
    write_blobs(&path, &cases.iter().map(|c| c.0.clone()).collect::<Vec<_>>());
    let out_path = peers.path().join("broken.txt");
    run(Command::new(&peer).args(["decode", "measurement"]).arg(&path).arg(&out_path));
    let lines: Vec<String> = std::fs::read_to_string(&out_path).unwrap().lines().map(String::from).collect();
    assert_eq!(lines.len(), cases.len());
    for (i, l) in lines.iter().enumerate() {
        assert_eq!(l, "ERROR", "C accepted broken case {} ({}, {} bytes)", i, cases[i].1, cases[i].0.len());
    }
    // And the intact message decodes on both sides.
    assert_eq!(Measurement::decode(&bytes).unwrap(), good);
}

#[test]
fn encoding_checks_array_lengths_against_their_size_fields() {
    let m = Measurement { num_outputs: 3, y: vec![1.0, 2.0], ..Default::default() };
    let e = m.encode().unwrap_err();
    assert!(e.to_string().contains("`y` has 2 elements but its dimension says 3"), "{}", e);
    let m = Measurement { num_inputs: -1, ..Default::default() };
    assert!(m.encode().is_err());
    // decode_into reuses the vectors and gives the same value as decode.
    let a = Measurement { utime: 5, num_outputs: 1, y: vec![9.0], num_inputs: 0, f: vec![], num_contacts: 2, contact: vec![false, true] };
    let mut b = Measurement { y: Vec::with_capacity(16), ..Default::default() };
    let cap = b.y.capacity();
    b.decode_into(&a.encode().unwrap()).unwrap();
    assert_eq!(a, b);
    assert_eq!(b.y.capacity(), cap);
}

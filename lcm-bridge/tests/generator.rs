//! The build-time generator (impactobs-lcmgen, lcmgen/) on every feature
//! it supports (all primitive types, strings, constants, fixed, variable
//! and multi-dimensional arrays; tests/lcmtypes/codec_test_t.lcm) against
//! lcm-gen: fingerprint and constants (C, Python), and random messages that
//! lcm-gen's Python code decodes to the same field values and re-encodes to
//! the same bytes. Also: the node's generated types carry the `.lcm`
//! comments as docs.

mod common;

use common::Peers;
use impactobs_lcm::test_types::{CodecTest, ALL_TYPES};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use std::fmt::Write as _;
use std::process::Command;

fn types_dir() -> std::path::PathBuf {
    common::manifest_dir().join("tests/lcmtypes")
}

fn run(cmd: &mut Command) -> String {
    let out = cmd.output().unwrap();
    assert!(out.status.success(), "{:?}: {}", cmd.get_program(), String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout).unwrap()
}

fn rand_string(rng: &mut StdRng) -> String {
    let alphabet = ['a', 'Z', '0', ' ', '_', 'µ', 'é', '—', '∑', '😀'];
    (0..rng.gen_range(0..12)).map(|_| alphabet[rng.gen_range(0..alphabet.len())]).collect()
}

fn rand_msg(rng: &mut StdRng) -> CodecTest {
    let n: i16 = rng.gen_range(0..5);
    let m: i8 = rng.gen_range(0..4);
    CodecTest {
        a: rng.gen(),
        b: rng.gen(),
        c: rng.gen(),
        d: rng.gen(),
        e: rng.gen(),
        f: rng.gen_range(-1e6f32..1e6),
        g: f64::from_bits(rng.gen()),
        h: rng.gen(),
        name: rand_string(rng),
        n,
        m,
        fixed: (0..3).map(|_| rng.gen_range(-1.0..1.0)).collect(),
        var: (0..n).map(|_| rng.gen()).collect(),
        grid: (0..n).map(|_| (0..2).map(|_| rng.gen_range(-10f32..10.0)).collect()).collect(),
        names: (0..m).map(|_| rand_string(rng)).collect(),
        flags: (0..2).map(|_| (0..m).map(|_| rng.gen()).collect()).collect(),
        blob: (0..n).map(|_| (0..m).map(|_| rng.gen()).collect()).collect(),
    }
}

/// Field values as text: integers in decimal, floats as the hex of their
/// big-endian bits, strings as hex of their UTF-8, arrays in brackets.
fn text(x: &CodecTest) -> String {
    let hex = |b: &[u8]| b.iter().map(|c| format!("{:02x}", c)).collect::<String>();
    let mut s = String::new();
    let _ = write!(s, "{} {} {} {} {} ", x.a, x.b, x.c, x.d, x.e);
    let _ = write!(s, "{} {} {} {} ", hex(&x.f.to_be_bytes()), hex(&x.g.to_be_bytes()), x.h as u8, hex(x.name.as_bytes()));
    let _ = write!(s, "{} {} ", x.n, x.m);
    let list = |v: Vec<String>| format!("[{}]", v.join(","));
    s += &list(x.fixed.iter().map(|v| hex(&v.to_be_bytes())).collect());
    s += &list(x.var.iter().map(|v| v.to_string()).collect());
    s += &list(x.grid.iter().map(|r| list(r.iter().map(|v| hex(&v.to_be_bytes())).collect())).collect());
    s += &list(x.names.iter().map(|v| hex(v.as_bytes())).collect());
    s += &list(x.flags.iter().map(|r| list(r.iter().map(|v| (*v as u8).to_string()).collect())).collect());
    s += &list(x.blob.iter().map(|r| list(r.iter().map(|v| v.to_string()).collect())).collect());
    s
}

const PY_TEXT: &str = r#"
import struct, sys
from impactobs_test import codec_test_t as T

def hx(b): return b.hex()
def lst(v): return "[" + ",".join(v) + "]"
def text(x):
    s = "%d %d %d %d %d " % (x.a, x.b, x.c, x.d, x.e)
    s += "%s %s %d %s " % (hx(struct.pack(">f", x.f)), hx(struct.pack(">d", x.g)), 1 if x.h else 0, hx(x.name.encode("utf-8")))
    s += "%d %d " % (x.n, x.m)
    s += lst([hx(struct.pack(">d", v)) for v in x.fixed])
    s += lst([str(v) for v in x.var])
    s += lst([lst([hx(struct.pack(">f", v)) for v in r]) for r in x.grid])
    s += lst([hx(v.encode("utf-8")) for v in x.names])
    s += lst([lst(["1" if v else "0" for v in r]) for r in x.flags])
    s += lst([lst([str(v) for v in r]) for r in x.blob])
    return s

print("fingerprint %016x" % struct.unpack(">Q", T._get_packed_fingerprint())[0])
print("consts %d %d %r" % (T.SIZE, T.OTHER, T.SCALE))
for line in open(sys.argv[1]):
    data = bytes.fromhex(line.strip())
    x = T.decode(data)
    # lcm-gen 1.3.1's Python decodes boolean arrays into map objects (a
    # Python 2 idiom), which its own encode cannot slice.
    x.flags = [list(r) for r in x.flags]
    print(x.encode().hex(), text(x))
"#;

#[test]
fn generator_matches_lcm_gen_on_every_supported_feature() {
    assert_eq!(ALL_TYPES.len(), 1);
    assert_eq!((CodecTest::SIZE, CodecTest::OTHER, CodecTest::SCALE), (3, -7, 2.5));
    let peers = Peers::generate_from(&types_dir());

    // C fingerprint and base hash.
    let src = peers.path().join("hash.c");
    std::fs::write(
        &src,
        "#include <stdio.h>\n#include <inttypes.h>\n#include \"impactobs_test_codec_test_t.h\"\n\
         int main(void) { printf(\"%016\" PRIx64 \"\\n\", (uint64_t) __impactobs_test_codec_test_t_get_hash()); return 0; }\n",
    )
    .unwrap();
    let exe = peers.build("hash", &[src], false);
    let c_fp = u64::from_str_radix(run(&mut Command::new(exe)).trim(), 16).unwrap();
    assert_eq!(c_fp, CodecTest::FINGERPRINT, "fingerprint vs lcm-gen's C");
    let c_src = std::fs::read_to_string(peers.path().join("impactobs_test_codec_test_t.c")).unwrap();
    let lit = c_src.split("(uint64_t)0x").nth(1).unwrap().split("LL").next().unwrap();
    assert_eq!(u64::from_str_radix(lit, 16).unwrap(), CodecTest::BASE_HASH);

    // Random messages through lcm-gen's Python code.
    let mut rng = StdRng::seed_from_u64(99);
    let msgs: Vec<CodecTest> = (0..300).map(|_| rand_msg(&mut rng)).collect();
    let bytes: Vec<Vec<u8>> = msgs.iter().map(|m| m.encode().unwrap()).collect();
    let input = peers.path().join("msgs.hex");
    let hex = |b: &[u8]| b.iter().map(|c| format!("{:02x}", c)).collect::<String>();
    std::fs::write(&input, bytes.iter().map(|b| hex(b) + "\n").collect::<String>()).unwrap();
    let out = run(Command::new(common::python()).arg("-c").arg(PY_TEXT).arg(&input).env("PYTHONPATH", peers.path()));
    let mut lines = out.lines();
    assert_eq!(lines.next().unwrap(), format!("fingerprint {:016x}", CodecTest::FINGERPRINT), "Python fingerprint");
    assert_eq!(lines.next().unwrap(), "consts 3 -7 2.5", "Python constants");
    let rest: Vec<&str> = lines.collect();
    assert_eq!(rest.len(), msgs.len());
    for (k, line) in rest.iter().enumerate() {
        let (reenc, fields) = line.split_once(' ').unwrap();
        assert_eq!(fields, text(&msgs[k]), "message {}: lcm-gen's Python decodes other values", k);
        assert_eq!(reenc, hex(&bytes[k]), "message {}: lcm-gen's Python re-encodes other bytes", k);
        assert_eq!(CodecTest::decode(&bytes[k]).unwrap().encode().unwrap(), bytes[k]);
        assert_eq!(bytes[k].len(), msgs[k].encoded_size());
    }

    // Dimension checks on encode: a fixed dimension and an inner one.
    let mut bad = msgs[0].clone();
    bad.fixed.push(0.0);
    assert!(bad.encode().is_err());
    let mut bad = msgs.iter().find(|m| m.n > 0).unwrap().clone();
    bad.grid[0].pop();
    assert!(bad.encode().is_err());
}

/// Every `//` comment of lcmtypes/*.lcm after the `package` line is a doc
/// line of the generated code, and each field's doc names its declaration.
#[test]
fn generated_types_carry_the_lcm_comments_as_docs() {
    let code = std::fs::read_to_string(concat!(env!("OUT_DIR"), "/lcmtypes.rs")).unwrap();
    let docs: Vec<&str> = code.lines().map(str::trim).filter(|l| l.starts_with("///")).collect();
    let mut comments = 0;
    for name in ["measurement_t", "state_estimate_t"] {
        let src = std::fs::read_to_string(common::manifest_dir().join(format!("lcmtypes/{}.lcm", name))).unwrap();
        for line in src.lines().skip_while(|l| !l.starts_with("package")).skip(1) {
            if let Some((decl, comment)) = line.split_once("//") {
                let want = format!("/// {}", comment.trim());
                assert!(docs.contains(&want.as_str()), "{}.lcm: `{}` is not a doc line of the generated code", name, want);
                comments += 1;
                let decl = decl.trim().trim_end_matches(';').split_whitespace().collect::<Vec<_>>().join(" ");
                if !decl.is_empty() {
                    let want = format!("/// LCM: `{}`.", decl);
                    assert!(docs.contains(&want.as_str()), "{}.lcm: no doc line `{}`", name, want);
                }
            }
        }
    }
    assert!(comments > 0, "no comments found in lcmtypes/*.lcm");
}

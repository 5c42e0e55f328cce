//! The fingerprint algorithm against lcm-gen (Debian liblcm-bin 1.3.1):
//! the values it computes for the project's types and the test types,
//! recorded, and random types run through the installed lcm-gen (base hash
//! from its C output, fingerprint from its Python code).

use impactobs_lcmgen::{base_hash, fingerprint, parse, Dim, LcmStruct};
use std::path::{Path, PathBuf};
use std::process::Command;

fn read(rel: &str) -> LcmStruct {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(rel);
    let src = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {}", path.display(), e));
    let mut f = parse(&src, rel).unwrap();
    assert_eq!(f.structs.len(), 1);
    f.structs.remove(0)
}

/// Recorded with `lcm-gen -c -p FILE`: the base hash is the literal in
/// the C file's `__*_get_hash`, the fingerprint what the Python class's
/// `_get_packed_fingerprint()` returns.
#[test]
fn fingerprints_of_the_project_types_as_lcm_gen_computes_them() {
    let cases = [
        ("../lcmtypes/measurement_t.lcm", 0xcd6404b331052261, 0x9ac80966620a44c3),
        ("../lcmtypes/state_estimate_t.lcm", 0x8c9ae850a36b5f5a, 0x1935d0a146d6beb5),
        ("../tests/lcmtypes/codec_test_t.lcm", 0xc74a7c2484a2484e, 0x8e94f8490944909d),
        ("tests/lcmtypes/hash_test_t.lcm", 0xfa3e7ef7a47da97d, 0xf47cfdef48fb52fb),
    ];
    for (rel, base, fp) in cases {
        let s = read(rel);
        assert_eq!(base_hash(&s), base, "{}: base hash", rel);
        assert_eq!(fingerprint(&s), fp, "{}: fingerprint", rel);
    }
}

#[test]
fn constants_and_comments_do_not_change_the_fingerprint_but_order_does() {
    let plain = "struct s { int32_t n; double v[n]; float a, b; }";
    let decorated = "/* doc */ struct s { const int8_t K = 1; // x\n int32_t n; /* y */ double v[n];\n float a, b; }";
    let swapped = "struct s { int32_t n; double v[n]; float b, a; }";
    let fp = |src: &str| fingerprint(&parse(src, "t.lcm").unwrap().structs[0]);
    assert_eq!(fp(plain), fp(decorated));
    assert_ne!(fp(plain), fp(swapped));
}

/// splitmix64, so that the test needs no dependency and is reproducible.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e3779b97f4a7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58476d1ce4e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d049bb133111eb);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
}

const TYPES: [&str; 9] = ["int8_t", "int16_t", "int32_t", "int64_t", "byte", "float", "double", "string", "boolean"];

/// A random struct of primitives: names of 2 to 100 characters (prefixed
/// so that no keyword of LCM, C or Python can occur), up to 3 dimensions,
/// fixed ones of 1 to 6 digits, variable ones naming an earlier integer.
fn random_struct(rng: &mut Rng, name: &str) -> String {
    let mut src = format!("struct {}\n{{\n", name);
    let mut ints: Vec<String> = Vec::new();
    for k in 0..1 + rng.below(12) {
        let ty = TYPES[rng.below(TYPES.len())];
        let mut field = format!("f{}_", k);
        for _ in 0..rng.below(100 - field.len()) {
            field.push(b"abcdefghijklmnopqrstuvwxyz0123456789_"[rng.below(37)] as char);
        }
        let mut dims = String::new();
        for _ in 0..[0, 0, 1, 2, 3][rng.below(5)] {
            if !ints.is_empty() && rng.below(2) == 0 {
                dims += &format!("[{}]", ints[rng.below(ints.len())]);
            } else {
                let digits = 1 + rng.below(6) as u32;
                dims += &format!("[{}]", 1 + rng.below(10usize.pow(digits) - 1));
            }
        }
        if dims.is_empty() && ty.starts_with("int") {
            ints.push(field.clone());
        }
        src += &format!("    {} {}{};\n", ty, field, dims);
    }
    src + "}\n"
}

fn run(cmd: &mut Command) -> String {
    let out = cmd.output().unwrap_or_else(|e| panic!("{:?}: {} (lcm-gen is Debian's liblcm-bin)", cmd.get_program(), e));
    assert!(out.status.success(), "{:?}: {}", cmd, String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout).unwrap()
}

#[test]
fn random_types_hash_as_the_installed_lcm_gen_computes() {
    let dir = std::env::temp_dir().join(format!("impactobs-lcmgen-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut rng = Rng(12);
    let mut ours = Vec::new();
    let mut files: Vec<PathBuf> = Vec::new();
    for i in 0..60 {
        let name = format!("r{}_t", i);
        let src = format!("package impactobs_rand;\n{}", random_struct(&mut rng, &name));
        let s = parse(&src, &name).unwrap_or_else(|e| panic!("{}\n{}", e, src)).structs.remove(0);
        if i == 0 {
            assert!(s.members.iter().any(|m| !m.dims.is_empty()));
        }
        ours.push((name.clone(), base_hash(&s), fingerprint(&s), s.members.iter().any(|m| m.dims.iter().any(|d| matches!(d, Dim::Var(_))))));
        let path = dir.join(format!("{}.lcm", name));
        std::fs::write(&path, src).unwrap();
        files.push(path);
    }
    // The sample must reach the variable-dimension branch of the hash.
    assert!(ours.iter().filter(|o| o.3).count() > 10);
    let d = dir.to_str().unwrap();
    run(Command::new("lcm-gen").args(["-c", "-p", "--c-cpath", d, "--c-hpath", d, "--ppath", d]).args(&files));
    let py = "import importlib, struct, sys\n\
              for n in sys.argv[1:]:\n    T = getattr(importlib.import_module('impactobs_rand.' + n), n)\n    \
              print('%016x' % struct.unpack('>Q', T._get_packed_fingerprint())[0])\n";
    let names: Vec<&str> = ours.iter().map(|o| o.0.as_str()).collect();
    let fps = run(Command::new("python3").arg("-c").arg(py).args(&names).env("PYTHONPATH", &dir));
    let fps: Vec<&str> = fps.lines().collect();
    assert_eq!(fps.len(), ours.len());
    for (k, (name, base, fp, _)) in ours.iter().enumerate() {
        let c = std::fs::read_to_string(dir.join(format!("impactobs_rand_{}.c", name))).unwrap();
        let lit = c.split("(uint64_t)0x").nth(1).and_then(|r| r.split("LL").next()).unwrap();
        assert_eq!(u64::from_str_radix(lit, 16).unwrap(), *base, "{}: base hash vs lcm-gen's C", name);
        assert_eq!(fps[k], format!("{:016x}", fp), "{}: fingerprint vs lcm-gen's Python", name);
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

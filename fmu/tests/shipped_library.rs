//! The library `cargo build --release --workspace` leaves in target/release/
//! is the one `impactobs fmu` ships: it must need only the C runtime (no
//! OpenBLAS, although the same build links it into the CLI) and, in the
//! release profile, carry no debug info.

use impactobs_model_description::bundle::{check_c_runtime_only, needed_libraries};
use object::elf::FileHeader64;
use object::read::elf::FileHeader;
use object::Endianness;

fn section_names(so: &[u8]) -> Vec<String> {
    let header = FileHeader64::<Endianness>::parse(so).expect("64-bit ELF");
    let endian = header.endian().expect("endianness");
    let sections = header.sections(endian, so).expect("section table");
    sections
        .iter()
        .map(|s| String::from_utf8_lossy(sections.section_name(endian, s).expect("section name")).into_owned())
        .collect()
}

/// target/<profile>/libimpactobs_fmu.so, where `cargo build --workspace`
/// leaves the library and the bundler takes it from (not the test build's
/// copy in deps/).
fn shipped_library() -> std::path::PathBuf {
    let exe = std::env::current_exe().expect("test executable");
    let so = exe.parent().and_then(|d| d.parent()).expect("profile dir").join("libimpactobs_fmu.so");
    assert!(so.is_file(), "{} is missing: run `cargo build --release --workspace` first", so.display());
    so
}

#[test]
fn workspace_built_library_needs_only_the_c_runtime() {
    let so = std::fs::read(shipped_library()).expect("read the FMU library");
    let needed = needed_libraries(&so).expect("DT_NEEDED list");
    assert!(needed.iter().any(|l| l == "libc.so.6"), "{:?}", needed);
    if let Err(e) = check_c_runtime_only(&so) {
        panic!("{e} (all: {needed:?})");
    }
    // Not even dropped objects of the SDP solver: the FMU's dependency graph
    // holds no impactobs-design (its default gains are designed by the CLI),
    // so no clarabel code unit reaches the link.
    for name in [&b"clarabel"[..], b"openblas"] {
        assert!(!so.windows(name.len()).any(|w| w == name), "{} in the FMU library", String::from_utf8_lossy(name));
    }
}

/// The release profile keeps `debug = 1` for profiling; the root Cargo.toml
/// strips it from this package's library only.
#[cfg(not(debug_assertions))]
#[test]
fn release_library_carries_no_debug_info() {
    let so = std::fs::read(shipped_library()).expect("read the FMU library");
    let names = section_names(&so);
    assert!(names.iter().any(|n| n == ".text"), "{:?}", names);
    let debug: Vec<&String> = names.iter().filter(|n| n.starts_with(".debug")).collect();
    assert!(debug.is_empty(), "debug sections in the shipped library: {:?}", debug);
}

//! Generates (1) liblcm bindings with bindgen from lcm.h/eventlog.h and
//! (2) the Rust codec of the `.lcm` files in lcmtypes/ (with the generator
//! crate impactobs-lcmgen, lcmgen/).

use std::env;
use std::fs;
use std::path::PathBuf;

fn gen_types(dir: &str, out: &std::path::Path) {
    let mut paths: Vec<PathBuf> = fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("lcm-bridge/{}: {}", dir, e))
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "lcm"))
        .collect();
    paths.sort();
    let mut files = Vec::new();
    for p in &paths {
        println!("cargo:rerun-if-changed={}", p.display());
        let text = fs::read_to_string(p).unwrap();
        match impactobs_lcmgen::parse(&text, &p.display().to_string()) {
            Ok(f) => files.push(f),
            Err(e) => {
                eprintln!("error: {}", e);
                std::process::exit(1);
            }
        }
    }
    fs::write(out, impactobs_lcmgen::generate(&files)).unwrap();
}

fn main() {
    let out = PathBuf::from(env::var("OUT_DIR").unwrap());
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-changed=lcmtypes");
    println!("cargo:rerun-if-env-changed=LCM_INCLUDE_DIR");
    println!("cargo:rerun-if-env-changed=LCM_LIB_DIR");

    // ---- LCM types: the node's, and the generator's test type
    println!("cargo:rerun-if-changed=tests/lcmtypes");
    gen_types("lcmtypes", &out.join("lcmtypes.rs"));
    gen_types("tests/lcmtypes", &out.join("test_lcmtypes.rs"));

    // ---- liblcm bindings
    let mut builder = bindgen::Builder::default()
        .header_contents("lcm_wrapper.h", "#include <lcm/lcm.h>\n#include <lcm/eventlog.h>\n")
        .allowlist_function("lcm_(create|destroy|get_fileno|subscribe|unsubscribe|publish|handle|handle_timeout)")
        .allowlist_function("lcm_subscription_set_queue_capacity")
        .allowlist_function("lcm_eventlog_(create|read_next_event|free_event|write_event|destroy)")
        .allowlist_type("lcm_recv_buf_t")
        .allowlist_var("LCM_MAX_CHANNEL_NAME_LENGTH|LCM_MAX_MESSAGE_SIZE|LCM_(MAJOR|MINOR|MICRO)_VERSION")
        .layout_tests(false)
        .parse_callbacks(Box::new(bindgen::CargoCallbacks::new()));
    if let Ok(inc) = env::var("LCM_INCLUDE_DIR") {
        builder = builder.clang_arg(format!("-I{}", inc));
    }
    let bindings = builder.generate().unwrap_or_else(|e| {
        eprintln!("error: bindgen could not process lcm/lcm.h ({}); install liblcm-dev and libclang-dev", e);
        std::process::exit(1);
    });
    bindings.write_to_file(out.join("lcm_sys.rs")).unwrap();
    if let Ok(dir) = env::var("LCM_LIB_DIR") {
        println!("cargo:rustc-link-search=native={}", dir);
    }
    println!("cargo:rustc-link-lib=lcm");
    // The tests build their C/C++ peers with the cc crate for this target.
    println!("cargo:rustc-env=IMPACTOBS_LCM_TARGET={}", env::var("TARGET").unwrap());
}

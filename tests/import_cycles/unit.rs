//! Unit tests of the checker on synthetic graphs, tokens and crates on disk.

use super::*;

fn graph(edges: &[(&'static str, &'static str)]) -> BTreeMap<&'static str, BTreeSet<&'static str>> {
    let mut g: BTreeMap<&str, BTreeSet<&str>> = BTreeMap::new();
    for (a, b) in edges {
        g.entry(a).or_default().insert(b);
        g.entry(b).or_default();
    }
    g
}

#[test]
fn synthetic_graph_without_cycle_has_none() {
    let g = graph(&[("lib", "a"), ("lib", "b"), ("a", "c"), ("b", "c"), ("c", "d")]);
    assert!(cycles(&g).is_empty());
}

#[test]
fn synthetic_graph_cycles_are_named() {
    // Two separate cycles (a→b→c→a and d⇄e) plus an edge into a cycle that is not part of it.
    let g = graph(&[("lib", "a"), ("a", "b"), ("b", "c"), ("c", "a"), ("d", "e"), ("e", "d"), ("c", "d")]);
    let mut cs = cycles(&g);
    cs.sort();
    assert_eq!(cs, vec![vec!["a", "b", "c", "a"], vec!["d", "e", "d"]]);
}

fn idents(src: &str) -> Vec<String> {
    tokenize(src).into_iter().filter_map(|t| if let Tok::Ident(s) = t { Some(s) } else { None }).collect()
}

#[test]
fn tokenizer_drops_comments_strings_and_chars() {
    let src = r####"
        // use crate::one;
        /* use crate::two; /* nested use crate::three; */ still comment use crate::four; */
        let v1 = "use crate::five; \" crate::six";
        let v2 = r#"crate::seven "quoted" "#;
        let v3 = b"crate::eight";
        let v4 = '"'; let v5 = '\''; let v6: &'static str = "x"; let v7 = '\u{7B}';
        fn keep<'a>(x: &'a str) -> &'a str { x }
    "####;
    let ids = idents(src);
    for gone in ["one", "two", "three", "four", "five", "six", "seven", "eight", "crate", "use"] {
        assert!(!ids.contains(&gone.to_string()), "{} leaked from a comment or literal: {:?}", gone, ids);
    }
    // What follows char literals and lifetimes is still read as code.
    assert_eq!(&ids[ids.len() - 6..], ["fn", "keep", "x", "str", "str", "x"], "{:?}", ids);
}

#[test]
fn use_trees_flatten_into_paths() {
    let toks = tokenize("use crate::{a::{self, B}, c::*, d as e}; use super::f::G;");
    let (_, refs) = scan_file(&toks, &vec!["m".to_string()]);
    let paths: Vec<String> = refs.iter().map(|(_, p)| p.join("::")).collect();
    assert_eq!(paths, vec!["crate::a", "crate::a::B", "crate::c", "crate::d", "super::f::G"]);
}

/// Writes a tiny crate and returns the cycles the checker finds in it.
fn cycles_of(name: &str, files: &[(&str, &str)]) -> Vec<String> {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("import_cycles").join(name);
    let _ = std::fs::remove_dir_all(&dir);
    for (path, text) in files {
        let p = dir.join("src").join(path);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(&p, text).unwrap();
    }
    let krate = load_crate(&dir.join("src/lib.rs"));
    let names = |c: &Vec<PathBuf>| c.iter().map(|p| p.strip_prefix(dir.join("src")).unwrap().display().to_string()).collect::<Vec<_>>().join(" → ");
    cycles(&file_graph(&krate)).iter().map(names).collect()
}

#[test]
fn a_crate_on_disk_with_and_without_a_cycle() {
    // The shape core had: a parent building its children that import their types back from it.
    let lib = "pub mod obs;\npub mod kinds;\n";
    let with = cycles_of(
        "with",
        &[
            ("lib.rs", lib),
            ("kinds.rs", "pub enum Kind { A }\n"),
            ("obs/mod.rs", "mod a;\npub use crate::kinds::Kind;\npub struct Sample;\npub fn build() -> a::A { a::A }\n"),
            ("obs/a.rs", "use super::Sample; // the parent's type\npub struct A;\n#[cfg(test)] mod tests { use super::*; }\n"),
        ],
    );
    assert_eq!(with, vec!["obs/a.rs → obs/mod.rs → obs/a.rs"]);
    // The same with the shared type in a leaf sibling: no cycle (the parent only builds and re-exports).
    let without = cycles_of(
        "without",
        &[
            ("lib.rs", lib),
            ("kinds.rs", "pub enum Kind { A }\n"),
            ("obs/mod.rs", "mod a;\nmod api;\npub use api::Sample;\npub fn build() -> a::A { a::A }\n"),
            ("obs/api.rs", "pub struct Sample;\n"),
            ("obs/a.rs", "use super::api::Sample;\nuse crate::kinds::Kind;\nconst S: &str = \"super::Sample\";\npub struct A;\n"),
        ],
    );
    assert!(without.is_empty(), "{:?}", without);
}

#[test]
fn paths_resolve_through_modules_and_inline_test_modules() {
    // lib.rs: mod a; mod b;  a.rs: use super::b::X; mod tests { use super::*; }
    let mut modules = BTreeMap::new();
    modules.insert(vec![], PathBuf::from("lib.rs"));
    modules.insert(vec!["a".to_string()], PathBuf::from("a.rs"));
    modules.insert(vec!["a".to_string(), "tests".to_string()], PathBuf::from("a.rs"));
    modules.insert(vec!["b".to_string()], PathBuf::from("b.rs"));
    let s = |v: &[&str]| v.iter().map(|x| x.to_string()).collect::<Vec<_>>();
    assert_eq!(resolve(&modules, &s(&["a"]), &s(&["super", "b", "X"])), Some(s(&["b"])));
    // `super` inside the inline test module is a.rs itself, not lib.rs.
    assert_eq!(resolve(&modules, &s(&["a", "tests"]), &s(&["super"])), Some(s(&["a"])));
    assert_eq!(resolve(&modules, &s(&[]), &s(&["b", "X", "new"])), Some(s(&["b"])));
    assert_eq!(resolve(&modules, &s(&["a"]), &s(&["nalgebra", "DMatrix"])), None);
}

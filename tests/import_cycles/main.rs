//! No import cycle among the source files of any crate of the workspace
//! (issue 12): a newcomer can read the files of a crate bottom-up. Also
//! here, on the same file walk: no source file over 700 lines.
//!
//! For every crate target (src/lib.rs, src/main.rs, src/bin/*.rs) the module
//! tree is followed from its root through `mod x;` declarations, and a file
//! graph is built: F → G when F names an item of G by a `use` (re-exports
//! included) or by an inline path starting with `crate::`, `$crate::`,
//! `super::`, `self::` or a module declared in F's scope. A path is
//! resolved through the module tree as far as its segments are modules;
//! the file owning the last of them is G. `mod x;` alone is no edge (a
//! parent that only declares and re-exports nothing does not depend on its
//! children). Paths into other crates are not followed: each crate is
//! checked on its own. The source is tokenized first, so comments, string
//! and char literals never produce edges. Not seen: code pulled in by
//! `include!` (the generated LCM types), and paths whose first segment is
//! a name brought in by a `use` (`use super::*; sibling::f()`) rather than
//! a module of the scope; the tree has neither today as a cycle's only link.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Every crate directory of the workspace whose src/ is checked.
const CRATES: &[&str] = &[".", "core", "design", "fmu", "lcm-bridge", "lcm-bridge/lcmgen", "modelDescription", "plot", "python"];

/// The workspace's `members` (root Cargo.toml) are the crates above: a new
/// member cannot slip past the checks.
#[test]
fn crates_are_the_workspace_members() {
    let toml = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("Cargo.toml")).unwrap();
    let line = toml.lines().find(|l| l.trim_start().starts_with("members")).expect("a members line");
    let mut members: Vec<&str> = line.split('"').skip(1).step_by(2).collect();
    members.push(".");
    members.sort_unstable();
    let mut ours = CRATES.to_vec();
    ours.sort_unstable();
    assert_eq!(members, ours, "update CRATES in tests/import_cycles/main.rs");
}

#[derive(Clone, Debug, PartialEq)]
enum Tok {
    Ident(String),
    /// `::`
    Path,
    Punct(char),
    /// A literal; the text of a plain string literal is kept (for `#[path = ".."]`), other literals are empty.
    Lit(String),
}

/// Rust tokens of `src` without comments; literals collapse to [`Tok::Lit`].
fn tokenize(src: &str) -> Vec<Tok> {
    let c: Vec<char> = src.chars().collect();
    let mut out = Vec::new();
    let mut i = 0;
    let n = c.len();
    let ident_start = |ch: char| ch == '_' || ch.is_alphabetic();
    let ident_char = |ch: char| ch == '_' || ch.is_alphanumeric();
    while i < n {
        let ch = c[i];
        if ch.is_whitespace() {
            i += 1;
        } else if ch == '/' && i + 1 < n && c[i + 1] == '/' {
            while i < n && c[i] != '\n' {
                i += 1;
            }
        } else if ch == '/' && i + 1 < n && c[i + 1] == '*' {
            // Block comments nest in Rust.
            let mut depth = 0;
            while i < n {
                if c[i] == '/' && i + 1 < n && c[i + 1] == '*' {
                    depth += 1;
                    i += 2;
                } else if c[i] == '*' && i + 1 < n && c[i + 1] == '/' {
                    depth -= 1;
                    i += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    i += 1;
                }
            }
        } else if let Some(end) = raw_string_end(&c, i) {
            out.push(Tok::Lit(String::new()));
            i = end;
        } else if ch == '"' || ((ch == 'b' || ch == 'c') && i + 1 < n && c[i + 1] == '"') {
            i += if ch == '"' { 1 } else { 2 };
            let s = i;
            while i < n && c[i] != '"' {
                i += if c[i] == '\\' { 2 } else { 1 };
            }
            out.push(Tok::Lit(c[s..i.min(n)].iter().collect()));
            i += 1;
        } else if ch == '\'' || (ch == 'b' && i + 1 < n && c[i + 1] == '\'') {
            let q = if ch == '\'' { i } else { i + 1 };
            if q + 1 < n && c[q + 1] == '\\' {
                // Escaped char literal: '\n', '\'', '\u{1F600}'.
                let mut j = q + 3;
                while j < n && c[j] != '\'' {
                    j += 1;
                }
                i = j + 1;
                out.push(Tok::Lit(String::new()));
            } else if q + 2 < n && c[q + 2] == '\'' {
                i = q + 3;
                out.push(Tok::Lit(String::new()));
            } else {
                // A lifetime or label: 'a, 'static.
                let mut j = q + 1;
                while j < n && ident_char(c[j]) {
                    j += 1;
                }
                i = j;
                out.push(Tok::Punct('\''));
            }
        } else if ch.is_ascii_digit() {
            while i < n && (ident_char(c[i]) || (c[i] == '.' && i + 1 < n && c[i + 1].is_ascii_digit())) {
                i += 1;
            }
            out.push(Tok::Lit(String::new()));
        } else if ident_start(ch) || (ch == '$' && i + 1 < n && ident_start(c[i + 1])) {
            // A raw identifier r#name is the identifier name.
            let raw = ch == 'r' && i + 2 < n && c[i + 1] == '#' && ident_start(c[i + 2]);
            let s = if raw { i + 2 } else { i };
            i = s + 1;
            while i < n && ident_char(c[i]) {
                i += 1;
            }
            out.push(Tok::Ident(c[s..i].iter().collect()));
        } else if ch == ':' && i + 1 < n && c[i + 1] == ':' {
            out.push(Tok::Path);
            i += 2;
        } else {
            out.push(Tok::Punct(ch));
            i += 1;
        }
    }
    out
}

/// End (exclusive) of a raw string literal starting at `i` (r"..", r#".."#, br#".."#), if one does.
fn raw_string_end(c: &[char], i: usize) -> Option<usize> {
    let mut j = i;
    if j < c.len() && (c[j] == 'b' || c[j] == 'c') {
        j += 1;
    }
    if j >= c.len() || c[j] != 'r' {
        return None;
    }
    j += 1;
    let mut hashes = 0;
    while j < c.len() && c[j] == '#' {
        hashes += 1;
        j += 1;
    }
    if j >= c.len() || c[j] != '"' {
        return None;
    }
    j += 1;
    while j < c.len() {
        if c[j] == '"' && c[j + 1..].iter().take(hashes).filter(|&&h| h == '#').count() == hashes && j + hashes < c.len() {
            return Some(j + 1 + hashes);
        }
        j += 1;
    }
    Some(c.len())
}

/// A module of a crate: its path from the root, and the file that holds it.
type ModPath = Vec<String>;

/// One file's references: (module scope of the reference, path segments).
struct FileRefs {
    refs: Vec<(ModPath, Vec<String>)>,
}

/// The module tree of one crate target and the references of each file.
struct Crate {
    /// Module → file holding it (inline modules map to their file).
    modules: BTreeMap<ModPath, PathBuf>,
    refs: BTreeMap<PathBuf, FileRefs>,
}

/// Directory holding the files of `mod x;` declared in `file` (whose own module ends in inline modules `inline`).
fn child_dir(file: &Path, is_root_or_mod: bool, inline: &[String]) -> PathBuf {
    let dir = file.parent().unwrap().to_path_buf();
    let mut d = if is_root_or_mod { dir } else { dir.join(file.file_stem().unwrap()) };
    for m in inline {
        d = d.join(m);
    }
    d
}

/// Reads the module tree from `root` and every file's references.
fn load_crate(root: &Path) -> Crate {
    let mut krate = Crate { modules: BTreeMap::new(), refs: BTreeMap::new() };
    let mut todo = vec![(root.to_path_buf(), Vec::<String>::new(), true)];
    while let Some((file, module, is_root_or_mod)) = todo.pop() {
        let src = std::fs::read_to_string(&file).unwrap_or_else(|e| panic!("read {}: {}", file.display(), e));
        let toks = tokenize(&src);
        krate.modules.insert(module.clone(), file.clone());
        let (children, refs) = scan_file(&toks, &module);
        for (child, inline, path_attr) in children {
            let dir = child_dir(&file, is_root_or_mod, &inline);
            let name = child.last().unwrap().clone();
            let (path, is_mod) = match path_attr {
                Some(p) => (file.parent().unwrap().join(p), true),
                None if dir.join(format!("{}.rs", name)).exists() => (dir.join(format!("{}.rs", name)), false),
                None => (dir.join(&name).join("mod.rs"), true),
            };
            todo.push((path, child, is_mod));
        }
        for (m, _) in &refs {
            krate.modules.entry(m.clone()).or_insert_with(|| file.clone());
        }
        krate.refs.insert(file, FileRefs { refs });
    }
    krate
}

/// `mod x;` children (module path, inline modules around the declaration,
/// `#[path]`) and references (scope, segments) of one file.
#[allow(clippy::type_complexity)]
fn scan_file(toks: &[Tok], module: &ModPath) -> (Vec<(ModPath, Vec<String>, Option<String>)>, Vec<(ModPath, Vec<String>)>) {
    let mut children = Vec::new();
    let mut refs = Vec::new();
    // Inline module stack: (name, brace depth at which it closes).
    let mut inline: Vec<(String, usize)> = Vec::new();
    let mut depth = 0usize;
    let mut path_attr: Option<String> = None;
    let scope = |inline: &[(String, usize)]| {
        let mut m = module.clone();
        m.extend(inline.iter().map(|(s, _)| s.clone()));
        m
    };
    let mut i = 0;
    while i < toks.len() {
        match &toks[i] {
            Tok::Punct('{') => depth += 1,
            Tok::Punct('}') => {
                depth = depth.saturating_sub(1);
                if inline.last().map(|(_, d)| *d) == Some(depth) {
                    inline.pop();
                }
            }
            Tok::Punct('#') if matches!(toks.get(i + 1), Some(Tok::Punct('['))) => {
                if toks.get(i + 2) == Some(&Tok::Ident("path".into())) && toks.get(i + 3) == Some(&Tok::Punct('=')) {
                    if let Some(Tok::Lit(p)) = toks.get(i + 4) {
                        path_attr = Some(p.clone());
                    }
                }
            }
            Tok::Ident(w) if w == "mod" => {
                if let Some(Tok::Ident(name)) = toks.get(i + 1) {
                    match toks.get(i + 2) {
                        Some(Tok::Punct(';')) => {
                            let mut child = scope(&inline);
                            child.push(name.clone());
                            let inl = inline.iter().map(|(s, _)| s.clone()).collect();
                            children.push((child, inl, path_attr.take()));
                            i += 3;
                            continue;
                        }
                        Some(Tok::Punct('{')) => {
                            inline.push((name.clone(), depth));
                            depth += 1;
                            // Record the inline module even if nothing inside it refers anywhere.
                            refs.push((scope(&inline), Vec::new()));
                            i += 3;
                            continue;
                        }
                        _ => {}
                    }
                }
            }
            Tok::Ident(w) if w == "use" && !matches!(toks.get(i.wrapping_sub(1)), Some(Tok::Path)) => {
                let here = scope(&inline);
                let (paths, end) = parse_use_tree(toks, i + 1, Vec::new());
                for p in paths {
                    refs.push((here.clone(), p));
                }
                i = end;
                continue;
            }
            Tok::Ident(w) if w == "in" && matches!(toks.get(i.wrapping_sub(1)), Some(Tok::Punct('('))) => {
                // `pub(in crate::a)` names a module for visibility only: skip it.
                let mut j = i + 1;
                while j < toks.len() && toks[j] != Tok::Punct(')') {
                    j += 1;
                }
                i = j;
                continue;
            }
            Tok::Ident(w) if matches!(toks.get(i + 1), Some(Tok::Path)) && !matches!(toks.get(i.wrapping_sub(1)), Some(Tok::Path)) => {
                // Inline path: the leading ident and every `::ident` after it.
                let mut segs = vec![w.clone()];
                let mut j = i + 1;
                while toks.get(j) == Some(&Tok::Path) {
                    match toks.get(j + 1) {
                        Some(Tok::Ident(s)) => {
                            segs.push(s.clone());
                            j += 2;
                        }
                        _ => break,
                    }
                }
                refs.push((scope(&inline), segs));
                i = j;
                continue;
            }
            _ => {}
        }
        i += 1;
    }
    (children, refs)
}

/// Flattens the use tree starting at `toks[i]` into full paths; returns them and the index after `;`.
fn parse_use_tree(toks: &[Tok], mut i: usize, prefix: Vec<String>) -> (Vec<Vec<String>>, usize) {
    let mut out = Vec::new();
    let mut cur = prefix.clone();
    // Whether `cur` names something not yet emitted (an ident, `self` or a glob after the prefix).
    let mut pending = false;
    while i < toks.len() {
        match &toks[i] {
            Tok::Ident(w) if w == "as" => i += 2,
            Tok::Ident(w) if w == "self" && cur.len() == prefix.len() && !prefix.is_empty() => {
                // `a::{self, ..}` names a itself.
                pending = true;
                i += 1;
            }
            Tok::Ident(w) => {
                cur.push(w.clone());
                pending = true;
                i += 1;
            }
            Tok::Punct('*') => {
                pending = true;
                i += 1;
            }
            Tok::Punct('{') => {
                let (inner, end) = parse_use_tree(toks, i + 1, cur.clone());
                out.extend(inner);
                cur = prefix.clone();
                pending = false;
                i = end;
            }
            Tok::Punct(',') => {
                if pending {
                    out.push(std::mem::replace(&mut cur, prefix.clone()));
                }
                pending = false;
                i += 1;
            }
            Tok::Punct('}') | Tok::Punct(';') => {
                if pending {
                    out.push(cur);
                }
                return (out, i + 1);
            }
            _ => i += 1,
        }
    }
    (out, i)
}

/// The module a path names (as far as its segments are modules), seen from `scope`; None if it leaves the crate.
fn resolve(modules: &BTreeMap<ModPath, PathBuf>, scope: &ModPath, segs: &[String]) -> Option<ModPath> {
    let first = segs.first()?;
    let (mut base, rest) = match first.as_str() {
        "crate" | "$crate" => (Vec::new(), &segs[1..]),
        "self" => (scope.clone(), &segs[1..]),
        "super" => {
            let mut b = scope.clone();
            let mut k = 0;
            while segs.get(k).map(|s| s.as_str()) == Some("super") {
                b.pop()?;
                k += 1;
            }
            (b, &segs[k..])
        }
        _ => {
            let mut child = scope.clone();
            child.push(first.clone());
            if !modules.contains_key(&child) {
                return None;
            }
            (scope.clone(), segs)
        }
    };
    for s in rest {
        let mut next = base.clone();
        next.push(s.clone());
        if modules.contains_key(&next) {
            base = next;
        } else {
            break;
        }
    }
    Some(base)
}

/// File graph of one crate target: file → files it refers to.
fn file_graph(krate: &Crate) -> BTreeMap<PathBuf, BTreeSet<PathBuf>> {
    let mut g: BTreeMap<PathBuf, BTreeSet<PathBuf>> = BTreeMap::new();
    for (file, fr) in &krate.refs {
        let edges = g.entry(file.clone()).or_default();
        for (scope, segs) in &fr.refs {
            if let Some(m) = resolve(&krate.modules, scope, segs) {
                let target = &krate.modules[&m];
                if target != file {
                    edges.insert(target.clone());
                }
            }
        }
    }
    g
}

/// The cycles of `g`: for every strongly connected component with more than one node, a shortest cycle through each of its nodes (node sequences, first node repeated at the end).
fn cycles<N: Ord + Clone>(g: &BTreeMap<N, BTreeSet<N>>) -> Vec<Vec<N>> {
    // Tarjan's strongly connected components; recursion depth is at most the number of files.
    struct T<'a, N: Ord> {
        g: &'a BTreeMap<N, BTreeSet<N>>,
        index: BTreeMap<N, usize>,
        low: BTreeMap<N, usize>,
        stack: Vec<N>,
        on: BTreeSet<N>,
        next: usize,
        sccs: Vec<Vec<N>>,
    }
    fn visit<N: Ord + Clone>(t: &mut T<N>, v: &N) {
        t.index.insert(v.clone(), t.next);
        t.low.insert(v.clone(), t.next);
        t.next += 1;
        t.stack.push(v.clone());
        t.on.insert(v.clone());
        let empty = BTreeSet::new();
        let succ: Vec<N> = t.g.get(v).unwrap_or(&empty).iter().cloned().collect();
        for w in succ {
            if !t.index.contains_key(&w) {
                visit(t, &w);
                let lw = t.low[&w];
                let lv = t.low.get_mut(v).unwrap();
                *lv = (*lv).min(lw);
            } else if t.on.contains(&w) {
                let iw = t.index[&w];
                let lv = t.low.get_mut(v).unwrap();
                *lv = (*lv).min(iw);
            }
        }
        if t.low[v] == t.index[v] {
            let mut scc = Vec::new();
            loop {
                let w = t.stack.pop().unwrap();
                t.on.remove(&w);
                scc.push(w.clone());
                if &w == v {
                    break;
                }
            }
            t.sccs.push(scc);
        }
    }
    let mut t = T { g, index: BTreeMap::new(), low: BTreeMap::new(), stack: Vec::new(), on: BTreeSet::new(), next: 0, sccs: Vec::new() };
    for v in g.keys() {
        if !t.index.contains_key(v) {
            visit(&mut t, v);
        }
    }
    let mut out = Vec::new();
    for scc in t.sccs.into_iter().filter(|s| s.len() > 1) {
        let members: BTreeSet<N> = scc.iter().cloned().collect();
        // A shortest cycle through each member, so that every file of the component is named; rotations are one cycle.
        let mut found: BTreeSet<Vec<N>> = BTreeSet::new();
        for start in &members {
            let mut c = shortest_cycle(g, &members, start);
            c.pop();
            let k = (0..c.len()).min_by(|&x, &y| c[x].cmp(&c[y])).unwrap();
            c.rotate_left(k);
            c.push(c[0].clone());
            found.insert(c);
        }
        out.extend(found);
    }
    out
}

/// Shortest cycle start → … → start inside `members` (breadth-first).
fn shortest_cycle<N: Ord + Clone>(g: &BTreeMap<N, BTreeSet<N>>, members: &BTreeSet<N>, start: &N) -> Vec<N> {
    let mut prev: BTreeMap<N, N> = BTreeMap::new();
    let mut queue = std::collections::VecDeque::from([start.clone()]);
    let mut seen = BTreeSet::from([start.clone()]);
    let mut last = None;
    'bfs: while let Some(v) = queue.pop_front() {
        for w in g.get(&v).into_iter().flatten().filter(|w| members.contains(*w)) {
            if w == start {
                last = Some(v.clone());
                break 'bfs;
            }
            if seen.insert(w.clone()) {
                prev.insert(w.clone(), v.clone());
                queue.push_back(w.clone());
            }
        }
    }
    let mut path = vec![last.expect("every node of a strongly connected component lies on a cycle")];
    while let Some(p) = prev.get(path.last().unwrap()) {
        path.push(p.clone());
    }
    path.reverse();
    path.push(start.clone());
    path
}

/// Crate roots (lib, main, bins) of the crate in `dir`.
fn targets(dir: &Path) -> Vec<PathBuf> {
    let src = dir.join("src");
    let mut roots: Vec<PathBuf> = ["lib.rs", "main.rs"].iter().map(|f| src.join(f)).filter(|p| p.exists()).collect();
    if let Ok(rd) = std::fs::read_dir(src.join("bin")) {
        for e in rd.flatten() {
            let p = e.path();
            if p.extension().map(|x| x == "rs").unwrap_or(false) {
                roots.push(p);
            } else if p.join("main.rs").exists() {
                roots.push(p.join("main.rs"));
            }
        }
    }
    roots
}

/// The cycles of every crate target, as readable lines, keyed by crate directory.
fn workspace_cycles() -> BTreeMap<String, Vec<String>> {
    let ws = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut found = BTreeMap::new();
    for c in CRATES {
        let dir = ws.join(c);
        let roots = targets(&dir);
        assert!(!roots.is_empty(), "crate {} has no src/lib.rs or src/main.rs", c);
        for root in roots {
            let krate = load_crate(&root);
            let g = file_graph(&krate);
            for cyc in cycles(&g) {
                let names: Vec<String> =
                    cyc.iter().map(|p| p.strip_prefix(&dir).unwrap_or(p).display().to_string()).collect();
                found.entry(c.to_string()).or_insert_with(Vec::new).push(names.join(" → "));
            }
        }
    }
    found
}

#[test]
fn no_import_cycle_in_any_crate() {
    let found = workspace_cycles();
    let mut msg = String::new();
    for (krate, cycles) in &found {
        msg.push_str(&format!("crate {}:\n", krate));
        for c in cycles {
            msg.push_str(&format!("  cycle: {}\n", c));
        }
    }
    assert!(found.is_empty(), "import cycles among source files (break each by moving the shared items to a leaf module):\n{}", msg);
}

/// Every .rs file under `dir`/src.
fn src_files(dir: &Path) -> Vec<PathBuf> {
    rust_files_under(&["src"], dir)
}

/// Every .rs file under the `subdirs` of `dir` that exist, sorted.
fn rust_files_under(subdirs: &[&str], dir: &Path) -> Vec<PathBuf> {
    let mut all = Vec::new();
    let mut stack: Vec<PathBuf> = subdirs.iter().map(|d| dir.join(d)).filter(|d| d.is_dir()).collect();
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().map(|x| x == "rs").unwrap_or(false) {
                all.push(p);
            }
        }
    }
    all.sort();
    all
}

#[test]
fn every_crate_file_is_reached() {
    // A file the checker never reaches is a file it never checks: every src/**/*.rs must be in some target's module tree.
    let ws = Path::new(env!("CARGO_MANIFEST_DIR"));
    for c in CRATES {
        let dir = ws.join(c);
        let mut reached = BTreeSet::new();
        for root in targets(&dir) {
            reached.extend(load_crate(&root).refs.into_keys());
        }
        for p in src_files(&dir) {
            assert!(reached.contains(&p), "{} is not reached from any crate root of {}", p.display(), c);
        }
    }
}

/// Largest source file (issue 12): beyond it a file holds more than one thing; split it along its seams.
const MAX_LINES: usize = 700;

/// Every .rs file of a crate's src/, tests/, benches/ and examples/ (what
/// the length rule covers; the import rule reads the module trees of src/).
fn rust_files(dir: &Path) -> Vec<PathBuf> {
    rust_files_under(&["src", "tests", "benches", "examples"], dir)
}

#[test]
fn no_source_file_over_700_lines() {
    let ws = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut long = Vec::new();
    for c in CRATES {
        let dir = ws.join(c);
        for p in rust_files(&dir) {
            let lines = std::fs::read_to_string(&p).unwrap().lines().count();
            if lines > MAX_LINES {
                long.push(format!("crate {}: {} has {} lines", c, p.strip_prefix(ws).unwrap_or(&p).display(), lines));
            }
        }
    }
    assert!(long.is_empty(), "source files over {} lines:\n  {}", MAX_LINES, long.join("\n  "));
}

#[cfg(test)]
mod unit;

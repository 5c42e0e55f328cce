//! The generator's modules form layers (lex → parse → fingerprint → emit):
//! each refers only to those before it, so there is no import cycle; and
//! no source file reaches 700 lines.

use std::path::Path;

#[test]
fn modules_use_only_earlier_layers_and_stay_short() {
    let layers = ["lex", "parse", "fingerprint", "emit"];
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = 0;
    for entry in std::fs::read_dir(&src).unwrap() {
        let path = entry.unwrap().path();
        let text = std::fs::read_to_string(&path).unwrap();
        let lines = text.lines().count();
        assert!(lines < 700, "{}: {} lines", path.display(), lines);
        let stem = path.file_stem().unwrap().to_str().unwrap();
        if stem == "lib" {
            continue;
        }
        let rank = layers.iter().position(|l| *l == stem).unwrap_or_else(|| panic!("{}: not in the layer list", stem));
        files += 1;
        for (k, _) in text.match_indices("crate::") {
            let used: String = text[k + 7..].chars().take_while(|c| c.is_ascii_alphanumeric() || *c == '_').collect();
            let r = layers.iter().position(|l| *l == used).unwrap_or_else(|| panic!("{}: uses unknown crate::{}", stem, used));
            assert!(r < rank, "{} (layer {}) uses crate::{} (layer {}): layers may only use earlier ones", stem, rank, used, r);
        }
    }
    assert_eq!(files, layers.len());
}

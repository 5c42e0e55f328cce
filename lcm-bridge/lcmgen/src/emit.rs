//! The Rust code for parsed `.lcm` files: one struct per LCM type with
//! its fingerprint, constants, encode and decode (over the `codec` module
//! that the including crate provides), and the `.lcm` comments as docs.

use crate::fingerprint::{base_hash, fingerprint};
use crate::parse::{Const, Dim, LcmFile, Member};
use std::fmt::Write as _;

fn rust_name(lcm_name: &str) -> String {
    let base = lcm_name.strip_suffix("_t").unwrap_or(lcm_name);
    base.split('_')
        .filter(|p| !p.is_empty())
        .map(|p| {
            let mut c = p.chars();
            c.next().map(|f| f.to_ascii_uppercase().to_string() + c.as_str()).unwrap_or_default()
        })
        .collect()
}

/// An LCM primitive in the generated Rust: its type, the suffix of its
/// `codec::put_*`/`Reader::get_*` functions, and its encoded size in bytes
/// (0 for string: variable).
struct Prim {
    rust: &'static str,
    codec: &'static str,
    size: usize,
}

fn prim(ty: &str) -> Prim {
    let (rust, codec, size) = match ty {
        "int8_t" => ("i8", "i8", 1),
        "int16_t" => ("i16", "i16", 2),
        "int32_t" => ("i32", "i32", 4),
        "int64_t" => ("i64", "i64", 8),
        "byte" => ("u8", "u8", 1),
        "float" => ("f32", "f32", 4),
        "double" => ("f64", "f64", 8),
        "string" => ("String", "string", 0),
        "boolean" => ("bool", "bool", 1),
        _ => unreachable!("checked by the parser"),
    };
    Prim { rust, codec, size }
}

fn rust_type(m: &Member) -> String {
    let mut t = prim(&m.ty).rust.to_string();
    for _ in &m.dims {
        t = format!("Vec<{}>", t);
    }
    t
}

fn dim_expr(d: &Dim) -> String {
    match d {
        Dim::Const(n) => format!("{}i64", n),
        Dim::Var(name) => format!("self.{} as i64", name),
    }
}

/// Writes the loop nest over the first `depth` dimensions of an array
/// member, the one shape encode, size and decode share: `open` writes what
/// precedes level `level`'s loop and its header for the array expression,
/// returning the element expression inside; `body` writes the innermost
/// statements for its expression. Each level is indented four more spaces.
fn loop_nest(
    out: &mut String,
    indent: usize,
    (level, depth): (usize, usize),
    expr: &str,
    open: &mut dyn FnMut(&mut String, usize, &str, &str) -> String,
    body: &mut dyn FnMut(&mut String, usize, &str, &str),
) {
    let pad = " ".repeat(indent);
    if level == depth {
        return body(out, level, expr, &pad);
    }
    let inner = open(out, level, expr, &pad);
    loop_nest(out, indent + 4, (level + 1, depth), &inner, open, body);
    let _ = writeln!(out, "{}}}", pad);
}

/// `for vK in x.iter() {`: the element is a reference `vK`.
fn iterate(out: &mut String, level: usize, expr: &str, pad: &str) -> String {
    let v = format!("v{}", level);
    let _ = writeln!(out, "{}for {} in {}.iter() {{", pad, v, expr);
    v
}

fn emit_encode(m: &Member, out: &mut String) {
    let p = prim(&m.ty);
    let nested = !m.dims.is_empty();
    // Inside the loops the element is a reference; a scalar is the field.
    let arg = |e: &str| match (m.ty == "string", nested) {
        (true, true) | (false, false) => e.to_string(),
        (true, false) => format!("&{}", e),
        (false, true) => format!("*{}", e),
    };
    loop_nest(
        out,
        8,
        (0, m.dims.len()),
        &format!("self.{}", m.name),
        &mut |out, level, expr, pad| {
            let _ = writeln!(out, "{}codec::check_len(\"{}\", {}.len(), {})?;", pad, m.name, expr, dim_expr(&m.dims[level]));
            iterate(out, level, expr, pad)
        },
        &mut |out, _, expr, pad| {
            let _ = writeln!(out, "{}codec::put_{}(out, {});", pad, p.codec, arg(expr));
        },
    );
}

fn emit_size(m: &Member, out: &mut String) {
    let es = prim(&m.ty).size;
    // Sizes follow the Vec contents (encode checks them against the dims):
    // the loops stop one level above the elements, whose count is `len()`.
    let nested = !m.dims.is_empty();
    loop_nest(
        out,
        8,
        (0, m.dims.len().saturating_sub(1)),
        &format!("self.{}", m.name),
        &mut |out, level, expr, pad| iterate(out, level, expr, pad),
        &mut |out, _, expr, pad| {
            let _ = match (nested, es > 0) {
                (false, true) => writeln!(out, "{}n += {};", pad, es),
                (false, false) => writeln!(out, "{}n += 4 + {}.len() + 1;", pad, expr),
                (true, true) => writeln!(out, "{}n += {}.len() * {};", pad, expr, es),
                (true, false) => writeln!(out, "{}for s in {}.iter() {{ n += 4 + s.len() + 1; }}", pad, expr),
            };
        },
    );
}

fn emit_decode(m: &Member, out: &mut String) {
    let p = prim(&m.ty);
    if m.dims.is_empty() {
        if m.ty == "string" {
            let _ = writeln!(out, "        r.get_string_into(\"{}\", &mut self.{})?;", m.name, m.name);
        } else {
            let _ = writeln!(out, "        self.{} = r.get_{}(\"{}\")?;", m.name, p.codec, m.name);
        }
        return;
    }
    // Each level reads its length nK and, before reserving, rejects one the
    // remaining buffer cannot hold: by its bytes when every deeper
    // dimension is constant, else by a bound on the row count (rows whose
    // length comes later may be empty).
    let bound = |out: &mut String, level: usize, pad: &str| -> String {
        let nv = format!("n{}", level);
        let _ = writeln!(out, "{}let {} = codec::dim(\"{}\", {})?;", pad, nv, m.name, dim_expr(&m.dims[level]));
        let mut bytes = Some(if p.size > 0 { p.size } else { 5 });
        for d in &m.dims[level + 1..] {
            bytes = match d {
                Dim::Const(k) => bytes.map(|b| b * *k),
                Dim::Var(_) => None,
            };
        }
        let _ = match bytes.filter(|&b| b > 0) {
            Some(b) => writeln!(out, "{}r.need(\"{}\", {}.saturating_mul({}))?;", pad, m.name, nv, b),
            None => writeln!(out, "{}r.rows(\"{}\", {})?;", pad, m.name, nv),
        };
        nv
    };
    loop_nest(
        out,
        8,
        (0, m.dims.len() - 1),
        &format!("self.{}", m.name),
        &mut |out, level, target, pad| {
            let nv = bound(out, level, pad);
            let _ = writeln!(out, "{}{}.truncate({});", pad, target, nv);
            let _ = writeln!(out, "{}for i{} in 0..{} {{", pad, level, nv);
            let _ = writeln!(out, "{}    if i{} == {}.len() {{ {}.push(Vec::new()); }}", pad, level, target, target);
            format!("{}[i{}]", target, level)
        },
        &mut |out, level, target, pad| {
            let nv = bound(out, level, pad);
            if m.ty == "string" {
                let _ = writeln!(out, "{}{}.truncate({});", pad, target, nv);
                let _ = writeln!(out, "{}for i in 0..{} {{", pad, nv);
                let _ = writeln!(out, "{}    if i == {}.len() {{ {}.push(String::new()); }}", pad, target, target);
                let _ = writeln!(out, "{}    r.get_string_into(\"{}\", &mut {}[i])?;", pad, m.name, target);
                let _ = writeln!(out, "{}}}", pad);
            } else {
                let _ = writeln!(out, "{}{}.clear();", pad, target);
                let _ = writeln!(out, "{}{}.reserve({});", pad, target, nv);
                let _ = writeln!(out, "{}for _ in 0..{} {{ {}.push(r.get_{}(\"{}\")?); }}", pad, nv, target, p.codec, m.name);
            }
        },
    );
}

/// The Rust code for `files`, to be `include!`d in a module that has the
/// codec in scope as `codec`.
pub fn generate(files: &[LcmFile]) -> String {
    let mut o = String::new();
    let mut all = Vec::new();
    for f in files {
        for s in &f.structs {
            let rn = rust_name(&s.name);
            let full = if f.package.is_empty() { s.name.clone() } else { format!("{}.{}", f.package, s.name) };
            all.push((full.clone(), rn.clone()));
            let _ = writeln!(o, "/// LCM type `{}` (generated from its .lcm file).", full);
            write_doc(&mut o, "", &s.doc, None);
            let _ = writeln!(o, "#[derive(Clone, Debug, Default, PartialEq)]");
            let _ = writeln!(o, "pub struct {} {{", rn);
            for m in &s.members {
                write_doc(&mut o, "    ", &m.doc, Some(&lcm_decl(m)));
                let _ = writeln!(o, "    pub {}: {},", m.name, rust_type(m));
            }
            let _ = writeln!(o, "}}\n");
            let _ = writeln!(o, "impl {} {{", rn);
            let _ = writeln!(o, "    /// Full LCM type name.");
            let _ = writeln!(o, "    pub const TYPE_NAME: &'static str = \"{}\";", full);
            let _ = writeln!(o, "    /// lcm-gen's per-type base hash.");
            let _ = writeln!(o, "    pub const BASE_HASH: u64 = 0x{:016x};", base_hash(s));
            let _ = writeln!(o, "    /// The 8-byte fingerprint that prefixes every encoded message.");
            let _ = writeln!(o, "    pub const FINGERPRINT: u64 = 0x{:016x};", fingerprint(s));
            for c in &s.consts {
                let rt = prim(&c.ty).rust;
                let v = if rt.starts_with('f') && !c.value.contains('.') && !c.value.contains('e') {
                    format!("{}.0", c.value)
                } else {
                    c.value.clone()
                };
                write_doc(&mut o, "    ", &c.doc, Some(&lcm_const_decl(c)));
                let _ = writeln!(o, "    pub const {}: {} = {};", c.name, rt, v);
            }
            let _ = writeln!(o, "\n    /// Bytes of the encoding, fingerprint included.");
            let _ = writeln!(o, "    pub fn encoded_size(&self) -> usize {{");
            let _ = writeln!(o, "        #[allow(unused_mut)]");
            let _ = writeln!(o, "        let mut n = 8usize;");
            for m in &s.members {
                emit_size(m, &mut o);
            }
            let _ = writeln!(o, "        n\n    }}\n");
            let _ = writeln!(o, "    /// Encode into `out` (cleared first; its capacity is reused).");
            let _ = writeln!(o, "    pub fn encode_into(&self, out: &mut Vec<u8>) -> Result<(), codec::EncodeError> {{");
            let _ = writeln!(o, "        out.clear();");
            let _ = writeln!(o, "        out.reserve(self.encoded_size());");
            let _ = writeln!(o, "        codec::put_u64(out, Self::FINGERPRINT);");
            for m in &s.members {
                emit_encode(m, &mut o);
            }
            let _ = writeln!(o, "        Ok(())\n    }}\n");
            let _ = writeln!(o, "    /// Encode into a new vector.");
            let _ = writeln!(o, "    pub fn encode(&self) -> Result<Vec<u8>, codec::EncodeError> {{");
            let _ = writeln!(o, "        let mut v = Vec::new();\n        self.encode_into(&mut v)?;\n        Ok(v)\n    }}\n");
            let _ = writeln!(o, "    /// Decode a whole message into `self`, reusing its vectors' capacity.");
            let _ = writeln!(o, "    /// The buffer must hold exactly one message. On error `self` is unspecified.");
            let _ = writeln!(o, "    pub fn decode_into(&mut self, buf: &[u8]) -> Result<(), codec::DecodeError> {{");
            let _ = writeln!(o, "        let mut r = codec::Reader::new(buf);");
            let _ = writeln!(o, "        r.fingerprint(Self::FINGERPRINT)?;");
            for m in &s.members {
                emit_decode(m, &mut o);
            }
            let _ = writeln!(o, "        r.finish()\n    }}\n");
            let _ = writeln!(o, "    /// Decode a whole message (see `decode_into`).");
            let _ = writeln!(o, "    pub fn decode(buf: &[u8]) -> Result<Self, codec::DecodeError> {{");
            let _ = writeln!(o, "        let mut v = Self::default();\n        v.decode_into(buf)?;\n        Ok(v)\n    }}");
            let _ = writeln!(o, "}}\n");
        }
    }
    let _ = writeln!(o, "/// Every generated type: (LCM type name, fingerprint).");
    let _ = writeln!(o, "pub const ALL_TYPES: &[(&str, u64)] = &[");
    for (full, rn) in &all {
        let _ = writeln!(o, "    (\"{}\", {}::FINGERPRINT),", full, rn);
    }
    let _ = writeln!(o, "];");
    o
}

/// The member's declaration as written in LCM, e.g. `double y[num_outputs]`.
fn lcm_decl(m: &Member) -> String {
    let mut d = format!("{} {}", m.ty, m.name);
    for dim in &m.dims {
        match dim {
            Dim::Const(n) => {
                let _ = write!(d, "[{}]", n);
            }
            Dim::Var(v) => {
                let _ = write!(d, "[{}]", v);
            }
        }
    }
    d
}

fn lcm_const_decl(c: &Const) -> String {
    format!("const {} {} = {}", c.ty, c.name, c.value)
}

/// `///` lines: the comment text (Markdown link and HTML brackets escaped,
/// so that rustdoc shows it as written), then the LCM declaration if given.
fn write_doc(o: &mut String, pad: &str, doc: &[String], decl: Option<&str>) {
    let mut lines: Vec<String> = doc.iter().map(|l| escape_doc(l)).collect();
    while lines.last().is_some_and(|l| l.is_empty()) {
        lines.pop();
    }
    if let Some(d) = decl {
        if !lines.is_empty() {
            lines.push(String::new());
        }
        lines.push(format!("LCM: `{}`.", d));
    } else if !lines.is_empty() {
        lines.insert(0, String::new());
    }
    for l in lines {
        let sep = if l.is_empty() { "" } else { " " };
        let _ = writeln!(o, "{}///{}{}", pad, sep, l);
    }
}

fn escape_doc(line: &str) -> String {
    let mut s = String::with_capacity(line.len());
    for c in line.chars() {
        if matches!(c, '[' | ']' | '<' | '>' | '\\') {
            s.push('\\');
        }
        s.push(c);
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::parse::parse;

    /// The doc lines right above the first line that starts with `item`.
    fn doc_above(code: &str, item: &str) -> Vec<String> {
        let lines: Vec<&str> = code.lines().collect();
        let at = lines.iter().position(|l| l.trim_start().starts_with(item)).unwrap_or_else(|| panic!("no `{}`", item));
        let mut doc: Vec<String> = lines[..at]
            .iter()
            .rev()
            .take_while(|l| l.trim_start().starts_with("///") || l.trim_start().starts_with("#["))
            .filter(|l| l.trim_start().starts_with("///"))
            .map(|l| l.trim_start().to_string())
            .collect();
        doc.reverse();
        doc
    }

    #[test]
    fn lcm_comments_become_rust_docs() {
        let src = "package p;\n// A sample,\n// in two lines.\nstruct sample_t {\n\
                   \x20 const double GAIN = 2; // a <gain> [1]\n  int32_t n;\n  /* the values */\n\
                   \x20 double y[n][3];  // in m\n}\n";
        let code = generate(&[parse(src, "t.lcm").unwrap()]);
        assert_eq!(
            doc_above(&code, "pub struct Sample "),
            ["/// LCM type `p.sample_t` (generated from its .lcm file).", "///", "/// A sample,", "/// in two lines."]
        );
        assert_eq!(doc_above(&code, "pub n:"), ["/// LCM: `int32_t n`."]);
        assert_eq!(doc_above(&code, "pub y:"), ["/// the values", "/// in m", "///", "/// LCM: `double y[n][3]`."]);
        assert_eq!(doc_above(&code, "pub const GAIN"), ["/// a \\<gain\\> \\[1\\]", "///", "/// LCM: `const double GAIN = 2`."]);
        assert!(code.contains("pub const GAIN: f64 = 2.0;"));
        assert!(code.contains("pub y: Vec<Vec<f64>>,"));
    }

    #[test]
    fn names_types_and_the_type_table() {
        let src = "package pk;\nstruct my_long_name_t { int64_t a; string s[a]; boolean b; }\nstruct x { byte c; }\n";
        let code = generate(&[parse(src, "t.lcm").unwrap()]);
        assert!(code.contains("pub struct MyLongName {"));
        assert!(code.contains("pub struct X {"));
        assert!(code.contains("pub s: Vec<String>,"));
        assert!(code.contains("pub b: bool,"));
        assert!(code.contains("pub const TYPE_NAME: &'static str = \"pk.my_long_name_t\";"));
        assert!(code.contains("(\"pk.my_long_name_t\", MyLongName::FINGERPRINT),\n    (\"pk.x\", X::FINGERPRINT),\n];"));
    }
}

//! Build-time generator: parses the `.lcm` files (the single source of
//! truth for the message layout) and writes Rust structs with LCM
//! encode/decode and lcm-gen's fingerprints.
//!
//! Supported: primitive members (int8_t .. int64_t, byte, float, double,
//! boolean, string), fixed and variable dimensions (any number), constants.
//! Nested struct members are rejected with a clear message.

use std::fmt::Write as _;

#[derive(Clone, Debug)]
pub struct LcmFile {
    pub package: String,
    pub structs: Vec<LcmStruct>,
}

#[derive(Clone, Debug)]
pub struct LcmStruct {
    pub name: String,
    pub members: Vec<Member>,
    pub consts: Vec<Const>,
}

#[derive(Clone, Debug)]
pub struct Member {
    pub name: String,
    pub ty: String,
    pub dims: Vec<Dim>,
}

#[derive(Clone, Debug)]
pub enum Dim {
    Const(usize),
    /// Length given by an earlier integer member.
    Var(String),
}

#[derive(Clone, Debug)]
pub struct Const {
    pub name: String,
    pub ty: String,
    pub value: String,
}

const PRIMITIVES: [&str; 9] = ["int8_t", "int16_t", "int32_t", "int64_t", "byte", "float", "double", "string", "boolean"];
const INTEGERS: [&str; 4] = ["int8_t", "int16_t", "int32_t", "int64_t"];

// ------------------------------------------------------------------ lexer

#[derive(Clone, Debug, PartialEq)]
enum Tok {
    Word(String),
    Punct(char),
}

fn lex(src: &str, file: &str) -> Result<Vec<(Tok, usize)>, String> {
    let b = src.as_bytes();
    let mut i = 0;
    let mut line = 1;
    let mut out = Vec::new();
    while i < b.len() {
        let c = b[i] as char;
        if c == '\n' {
            line += 1;
            i += 1;
        } else if c.is_ascii_whitespace() {
            i += 1;
        } else if src[i..].starts_with("//") {
            while i < b.len() && b[i] != b'\n' {
                i += 1;
            }
        } else if src[i..].starts_with("/*") {
            let end = src[i + 2..].find("*/").ok_or_else(|| format!("{}:{}: unterminated comment", file, line))?;
            line += src[i..i + 2 + end].matches('\n').count();
            i += end + 4;
        } else if "{}[];,=".contains(c) {
            out.push((Tok::Punct(c), line));
            i += 1;
        } else if c.is_ascii_alphanumeric() || c == '_' || c == '-' || c == '+' || c == '.' {
            let start = i;
            while i < b.len() && ((b[i] as char).is_ascii_alphanumeric() || b"_.-+".contains(&b[i])) {
                i += 1;
            }
            out.push((Tok::Word(src[start..i].to_string()), line));
        } else {
            return Err(format!("{}:{}: unexpected character {:?}", file, line, c));
        }
    }
    Ok(out)
}

// ----------------------------------------------------------------- parser

struct Parser<'a> {
    toks: Vec<(Tok, usize)>,
    pos: usize,
    file: &'a str,
}

impl Parser<'_> {
    fn line(&self) -> usize {
        self.toks.get(self.pos).or(self.toks.last()).map(|t| t.1).unwrap_or(0)
    }
    fn err<T>(&self, msg: impl AsRef<str>) -> Result<T, String> {
        Err(format!("{}:{}: {}", self.file, self.line(), msg.as_ref()))
    }
    fn peek(&self) -> Option<&Tok> {
        self.toks.get(self.pos).map(|t| &t.0)
    }
    fn word(&mut self) -> Result<String, String> {
        match self.toks.get(self.pos) {
            Some((Tok::Word(w), _)) => {
                self.pos += 1;
                Ok(w.clone())
            }
            _ => self.err("expected a name"),
        }
    }
    fn ident(&mut self) -> Result<String, String> {
        let w = self.word()?;
        let ok = w.chars().next().is_some_and(|c| c.is_ascii_alphabetic() || c == '_')
            && w.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
        if !ok {
            self.pos -= 1;
            return self.err(format!("`{}` is not a valid identifier", w));
        }
        Ok(w)
    }
    fn punct(&mut self, c: char) -> Result<(), String> {
        match self.toks.get(self.pos) {
            Some((Tok::Punct(p), _)) if *p == c => {
                self.pos += 1;
                Ok(())
            }
            _ => self.err(format!("expected `{}`", c)),
        }
    }
    fn eat(&mut self, c: char) -> bool {
        if self.peek() == Some(&Tok::Punct(c)) {
            self.pos += 1;
            true
        } else {
            false
        }
    }
}

pub fn parse(src: &str, file: &str) -> Result<LcmFile, String> {
    let mut p = Parser { toks: lex(src, file)?, pos: 0, file };
    let mut package = String::new();
    let mut structs = Vec::new();
    while p.peek().is_some() {
        let kw = p.word()?;
        match kw.as_str() {
            "package" => {
                package = p.word()?;
                p.punct(';')?;
            }
            "struct" => structs.push(parse_struct(&mut p)?),
            "enum" => return p.err("LCM enums are not supported by this generator"),
            _ => return p.err(format!("expected `package` or `struct`, found `{}`", kw)),
        }
    }
    if structs.is_empty() {
        return p.err("no struct in file");
    }
    Ok(LcmFile { package, structs })
}

fn parse_struct(p: &mut Parser) -> Result<LcmStruct, String> {
    let name = p.ident()?;
    p.punct('{')?;
    let mut s = LcmStruct { name, members: Vec::new(), consts: Vec::new() };
    while !p.eat('}') {
        let ty = p.word()?;
        if ty == "const" {
            let ty = p.word()?;
            if !PRIMITIVES.contains(&ty.as_str()) || ty == "string" || ty == "boolean" || ty == "byte" {
                return p.err(format!("constant of unsupported type `{}`", ty));
            }
            loop {
                let name = p.ident()?;
                p.punct('=')?;
                let value = p.word()?;
                check_const(p, &ty, &value)?;
                s.consts.push(Const { name, ty: ty.clone(), value });
                if !p.eat(',') {
                    break;
                }
            }
            p.punct(';')?;
            continue;
        }
        if !PRIMITIVES.contains(&ty.as_str()) {
            return p.err(format!("member type `{}`: nested types are not supported, use primitives", ty));
        }
        loop {
            let name = p.ident()?;
            if s.members.iter().any(|m| m.name == name) || s.consts.iter().any(|c| c.name == name) {
                return p.err(format!("duplicate name `{}`", name));
            }
            let mut dims = Vec::new();
            while p.eat('[') {
                let d = p.word()?;
                if let Ok(n) = d.parse::<usize>() {
                    dims.push(Dim::Const(n));
                } else {
                    match s.members.iter().find(|m| m.name == d) {
                        Some(m) if INTEGERS.contains(&m.ty.as_str()) && m.dims.is_empty() => dims.push(Dim::Var(d)),
                        Some(_) => return p.err(format!("array size `{}` must be a scalar integer member", d)),
                        None => return p.err(format!("array size `{}` is not an earlier member", d)),
                    }
                }
                p.punct(']')?;
            }
            s.members.push(Member { name, ty: ty.clone(), dims });
            if !p.eat(',') {
                break;
            }
        }
        p.punct(';')?;
    }
    Ok(s)
}

fn check_const(p: &Parser, ty: &str, v: &str) -> Result<(), String> {
    let ok = match ty {
        "int8_t" => v.parse::<i8>().is_ok(),
        "int16_t" => v.parse::<i16>().is_ok(),
        "int32_t" => v.parse::<i32>().is_ok(),
        "int64_t" => v.parse::<i64>().is_ok(),
        "float" | "double" => v.parse::<f64>().is_ok(),
        _ => false,
    };
    if ok {
        Ok(())
    } else {
        p.err(format!("`{}` is not a valid {} constant", v, ty))
    }
}

// ------------------------------------------------------------ fingerprint

/// lcm-gen's `hash_update`: signed 64-bit arithmetic, `c` a C `char`.
fn hash_update(v: i64, c: i8) -> i64 {
    ((v.wrapping_shl(8)) ^ (v >> 55)).wrapping_add(c as i64)
}

fn hash_string_update(mut v: i64, s: &str) -> i64 {
    v = hash_update(v, s.len() as u8 as i8);
    for b in s.bytes() {
        v = hash_update(v, b as i8);
    }
    v
}

/// lcm-gen's per-type base hash over member names, primitive type names
/// and dimensions (mode 0 = constant, 1 = variable, then the size token).
pub fn base_hash(s: &LcmStruct) -> u64 {
    let mut v: i64 = 0x12345678;
    for m in &s.members {
        v = hash_string_update(v, &m.name);
        v = hash_string_update(v, &m.ty); // every member is primitive here
        v = hash_update(v, m.dims.len() as i8);
        for d in &m.dims {
            match d {
                Dim::Const(n) => {
                    v = hash_update(v, 0);
                    v = hash_string_update(v, &n.to_string());
                }
                Dim::Var(name) => {
                    v = hash_update(v, 1);
                    v = hash_string_update(v, name);
                }
            }
        }
    }
    v as u64
}

/// The fingerprint on the wire: the recursive hash, which for a struct of
/// primitives is the base hash rotated left by one.
pub fn fingerprint(s: &LcmStruct) -> u64 {
    base_hash(s).rotate_left(1)
}

// ------------------------------------------------------------- Rust output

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

fn rust_prim(ty: &str) -> &'static str {
    match ty {
        "int8_t" => "i8",
        "int16_t" => "i16",
        "int32_t" => "i32",
        "int64_t" => "i64",
        "byte" => "u8",
        "float" => "f32",
        "double" => "f64",
        "string" => "String",
        "boolean" => "bool",
        _ => unreachable!("checked by the parser"),
    }
}

fn codec_suffix(ty: &str) -> &'static str {
    match ty {
        "int8_t" => "i8",
        "int16_t" => "i16",
        "int32_t" => "i32",
        "int64_t" => "i64",
        "byte" => "u8",
        "float" => "f32",
        "double" => "f64",
        "string" => "string",
        "boolean" => "bool",
        _ => unreachable!(),
    }
}

fn elem_size(ty: &str) -> usize {
    match ty {
        "int8_t" | "byte" | "boolean" => 1,
        "int16_t" => 2,
        "int32_t" | "float" => 4,
        "int64_t" | "double" => 8,
        _ => 0, // string: variable
    }
}

fn rust_type(m: &Member) -> String {
    let mut t = rust_prim(&m.ty).to_string();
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

fn emit_encode(m: &Member, out: &mut String) {
    fn rec(m: &Member, level: usize, expr: &str, out: &mut String, indent: usize) {
        let pad = " ".repeat(indent);
        if level == m.dims.len() {
            let sfx = codec_suffix(&m.ty);
            let arg = if m.ty == "string" { expr.to_string() } else { format!("*{}", expr) };
            let _ = writeln!(out, "{}codec::put_{}(out, {});", pad, sfx, arg);
            return;
        }
        let _ = writeln!(out, "{}codec::check_len(\"{}\", {}.len(), {})?;", pad, m.name, expr, dim_expr(&m.dims[level]));
        let v = format!("v{}", level);
        let _ = writeln!(out, "{}for {} in {}.iter() {{", pad, v, expr);
        rec(m, level + 1, &v, out, indent + 4);
        let _ = writeln!(out, "{}}}", pad);
    }
    if m.dims.is_empty() {
        let sfx = codec_suffix(&m.ty);
        let arg = if m.ty == "string" { format!("&self.{}", m.name) } else { format!("self.{}", m.name) };
        let _ = writeln!(out, "        codec::put_{}(out, {});", sfx, arg);
    } else {
        rec(m, 0, &format!("self.{}", m.name), out, 8);
    }
}

fn emit_size(m: &Member, out: &mut String) {
    let es = elem_size(&m.ty);
    if m.dims.is_empty() {
        if es > 0 {
            let _ = writeln!(out, "        n += {};", es);
        } else {
            let _ = writeln!(out, "        n += 4 + self.{}.len() + 1;", m.name);
        }
        return;
    }
    // Sizes follow the Vec contents (encode checks them against the dims).
    fn rec(m: &Member, level: usize, expr: &str, es: usize, out: &mut String, indent: usize) {
        let pad = " ".repeat(indent);
        if level + 1 == m.dims.len() {
            if es > 0 {
                let _ = writeln!(out, "{}n += {}.len() * {};", pad, expr, es);
            } else {
                let _ = writeln!(out, "{}for s in {}.iter() {{ n += 4 + s.len() + 1; }}", pad, expr);
            }
            return;
        }
        let v = format!("v{}", level);
        let _ = writeln!(out, "{}for {} in {}.iter() {{", pad, v, expr);
        rec(m, level + 1, &v, es, out, indent + 4);
        let _ = writeln!(out, "{}}}", pad);
    }
    rec(m, 0, &format!("self.{}", m.name), es, out, 8);
}

fn emit_decode(m: &Member, out: &mut String) {
    let sfx = codec_suffix(&m.ty);
    let es = elem_size(&m.ty);
    if m.dims.is_empty() {
        if m.ty == "string" {
            let _ = writeln!(out, "        r.get_string_into(\"{}\", &mut self.{})?;", m.name, m.name);
        } else {
            let _ = writeln!(out, "        self.{} = r.get_{}(\"{}\")?;", m.name, sfx, m.name);
        }
        return;
    }
    // Innermost element size in bytes (0 if it can be empty), used to
    // reject lengths the remaining buffer cannot hold before reserving.
    fn rec(m: &Member, level: usize, target: &str, sfx: &str, es: usize, out: &mut String, indent: usize) {
        let pad = " ".repeat(indent);
        let nv = format!("n{}", level);
        let _ = writeln!(out, "{}let {} = codec::dim(\"{}\", {})?;", pad, nv, m.name, dim_expr(&m.dims[level]));
        let min_inner: Option<usize> = {
            // bytes per element of this level if all deeper dims are constant
            let mut prod = if es > 0 { es } else { 5 };
            let mut ok = true;
            for d in &m.dims[level + 1..] {
                match d {
                    Dim::Const(k) => prod *= *k,
                    Dim::Var(_) => ok = false,
                }
            }
            if ok && prod > 0 { Some(prod) } else { None }
        };
        match min_inner {
            Some(b) => {
                let _ = writeln!(out, "{}r.need(\"{}\", {}.saturating_mul({}))?;", pad, m.name, nv, b);
            }
            // rows whose length comes later may be empty: bound their count
            None => {
                let _ = writeln!(out, "{}r.rows(\"{}\", {})?;", pad, m.name, nv);
            }
        }
        if level + 1 == m.dims.len() {
            if m.ty == "string" {
                let _ = writeln!(out, "{}{}.truncate({});", pad, target, nv);
                let _ = writeln!(out, "{}for i in 0..{} {{", pad, nv);
                let _ = writeln!(out, "{}    if i == {}.len() {{ {}.push(String::new()); }}", pad, target, target);
                let _ = writeln!(out, "{}    r.get_string_into(\"{}\", &mut {}[i])?;", pad, m.name, target);
                let _ = writeln!(out, "{}}}", pad);
            } else {
                let _ = writeln!(out, "{}{}.clear();", pad, target);
                let _ = writeln!(out, "{}{}.reserve({});", pad, target, nv);
                let _ = writeln!(out, "{}for _ in 0..{} {{ {}.push(r.get_{}(\"{}\")?); }}", pad, nv, target, sfx, m.name);
            }
            return;
        }
        let _ = writeln!(out, "{}{}.truncate({});", pad, target, nv);
        let _ = writeln!(out, "{}for i{} in 0..{} {{", pad, level, nv);
        let _ = writeln!(out, "{}    if i{} == {}.len() {{ {}.push(Vec::new()); }}", pad, level, target, target);
        rec(m, level + 1, &format!("{}[i{}]", target, level), sfx, es, out, indent + 4);
        let _ = writeln!(out, "{}}}", pad);
    }
    rec(m, 0, &format!("self.{}", m.name), sfx, es, out, 8);
}

pub fn generate(files: &[LcmFile]) -> String {
    let mut o = String::new();
    let mut all = Vec::new();
    for f in files {
        for s in &f.structs {
            let rn = rust_name(&s.name);
            let full = if f.package.is_empty() { s.name.clone() } else { format!("{}.{}", f.package, s.name) };
            all.push((full.clone(), rn.clone()));
            let _ = writeln!(o, "/// LCM type `{}` (generated from its .lcm file).", full);
            let _ = writeln!(o, "#[derive(Clone, Debug, Default, PartialEq)]");
            let _ = writeln!(o, "pub struct {} {{", rn);
            for m in &s.members {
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
                let rt = rust_prim(&c.ty);
                let v = if rt.starts_with('f') && !c.value.contains('.') && !c.value.contains('e') {
                    format!("{}.0", c.value)
                } else {
                    c.value.clone()
                };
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

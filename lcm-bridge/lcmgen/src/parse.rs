//! The syntax tree of a `.lcm` file, with its comments attached as docs.
//!
//! A comment documents a declaration (struct, member, constant) when it
//! stands on the lines before it, or when it starts on the line of the
//! declaration's `;` (or a struct's `{`); comment lines directly below
//! such a trailing comment that start no further left than it continue
//! it:
//!
//! ```text
//! // documents `a`
//! int8_t a;   // documents `a` too
//!             // (and so does this line)
//! ```

use crate::lex::{lex, Comment, Pos, Tok, Token};

/// One `.lcm` file.
#[derive(Clone, Debug, PartialEq)]
pub struct LcmFile {
    /// The `package` name, empty if there is none.
    pub package: String,
    /// Its structs in source order.
    pub structs: Vec<LcmStruct>,
}

/// One `struct`.
#[derive(Clone, Debug, PartialEq)]
pub struct LcmStruct {
    /// The LCM name (e.g. `measurement_t`).
    pub name: String,
    /// Members in wire order.
    pub members: Vec<Member>,
    /// Constants in source order.
    pub consts: Vec<Const>,
    /// Comment lines that document it.
    pub doc: Vec<String>,
}

/// One member (field).
#[derive(Clone, Debug, PartialEq)]
pub struct Member {
    /// Its name.
    pub name: String,
    /// Its primitive LCM type (`int32_t`, `double`, `string`, ...).
    pub ty: String,
    /// Array dimensions, outermost first; empty for a scalar.
    pub dims: Vec<Dim>,
    /// Comment lines that document it.
    pub doc: Vec<String>,
}

/// One array dimension.
#[derive(Clone, Debug, PartialEq)]
pub enum Dim {
    /// A fixed length.
    Const(usize),
    /// Length given by an earlier integer member.
    Var(String),
}

/// One `const` declaration.
#[derive(Clone, Debug, PartialEq)]
pub struct Const {
    /// Its name.
    pub name: String,
    /// Its LCM type (integer or floating point).
    pub ty: String,
    /// The value as written.
    pub value: String,
    /// Comment lines that document it.
    pub doc: Vec<String>,
}

/// The primitive LCM types.
pub const PRIMITIVES: [&str; 9] = ["int8_t", "int16_t", "int32_t", "int64_t", "byte", "float", "double", "string", "boolean"];
/// The types a variable dimension may have.
pub const INTEGERS: [&str; 4] = ["int8_t", "int16_t", "int32_t", "int64_t"];

struct Parser<'a> {
    toks: Vec<Token>,
    comments: Vec<Comment>,
    pos: usize,
    /// The first comment not yet attached or discarded.
    next_comment: usize,
    file: &'a str,
}

impl Parser<'_> {
    fn line(&self) -> usize {
        self.toks.get(self.pos).or(self.toks.last()).map(|t| t.pos.line).unwrap_or(0)
    }
    fn err<T>(&self, msg: impl AsRef<str>) -> Result<T, String> {
        Err(format!("{}:{}: {}", self.file, self.line(), msg.as_ref()))
    }
    fn peek(&self) -> Option<&Tok> {
        self.toks.get(self.pos).map(|t| &t.tok)
    }
    fn here(&self) -> Pos {
        self.toks.get(self.pos).map_or(Pos { line: usize::MAX, col: 0 }, |t| t.pos)
    }
    fn word(&mut self) -> Result<String, String> {
        match self.toks.get(self.pos) {
            Some(Token { tok: Tok::Word(w), .. }) => {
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
            Some(Token { tok: Tok::Punct(p), .. }) if *p == c => {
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

    /// The lines of the comments before the current token not yet taken.
    fn leading_docs(&mut self) -> Vec<String> {
        let here = self.here();
        let mut doc = Vec::new();
        while let Some(c) = self.comments.get(self.next_comment).filter(|c| c.pos < here) {
            doc.extend(c.lines.iter().cloned());
            self.next_comment += 1;
        }
        doc
    }

    /// Called after the token that ends a declaration: the trailing
    /// comment on its line and the comment lines directly below it that
    /// start no further left. Comments inside the declaration are dropped.
    fn trailing_docs(&mut self) -> Vec<String> {
        let end = self.toks[self.pos - 1].pos;
        while self.comments.get(self.next_comment).is_some_and(|c| c.pos < end) {
            self.next_comment += 1;
        }
        let here = self.here();
        let mut doc = Vec::new();
        let mut line = end.line;
        let mut col = usize::MAX;
        while let Some(c) = self.comments.get(self.next_comment) {
            let first = c.pos.line == end.line;
            let continues = c.pos.line == line + 1 && c.pos.col >= col;
            if c.pos >= here || !(first || continues) {
                break;
            }
            doc.extend(c.lines.iter().cloned());
            line = c.end_line;
            col = col.min(c.pos.col);
            self.next_comment += 1;
        }
        doc
    }
}

/// Parse one file; `file` names it in errors (`file:line: message`).
pub fn parse(src: &str, file: &str) -> Result<LcmFile, String> {
    let lexed = lex(src, file)?;
    let mut p = Parser { toks: lexed.tokens, comments: lexed.comments, pos: 0, next_comment: 0, file };
    let mut package = String::new();
    let mut structs = Vec::new();
    while p.peek().is_some() {
        let doc = p.leading_docs();
        let kw = p.word()?;
        match kw.as_str() {
            "package" => {
                package = p.word()?;
                p.punct(';')?;
                p.trailing_docs();
            }
            "struct" => structs.push(parse_struct(&mut p, doc)?),
            "enum" => return p.err("LCM enums are not supported by this generator"),
            _ => return p.err(format!("expected `package` or `struct`, found `{}`", kw)),
        }
    }
    if structs.is_empty() {
        return p.err("no struct in file");
    }
    Ok(LcmFile { package, structs })
}

fn parse_struct(p: &mut Parser, mut doc: Vec<String>) -> Result<LcmStruct, String> {
    let name = p.ident()?;
    p.punct('{')?;
    doc.extend(p.trailing_docs());
    let mut s = LcmStruct { name, members: Vec::new(), consts: Vec::new(), doc };
    loop {
        let doc = p.leading_docs();
        if p.eat('}') {
            p.trailing_docs();
            return Ok(s);
        }
        let ty = p.word()?;
        if ty == "const" {
            let ty = p.word()?;
            if !PRIMITIVES.contains(&ty.as_str()) || ty == "string" || ty == "boolean" || ty == "byte" {
                return p.err(format!("constant of unsupported type `{}`", ty));
            }
            let first = s.consts.len();
            loop {
                let name = p.ident()?;
                p.punct('=')?;
                let value = p.word()?;
                check_const(p, &ty, &value)?;
                s.consts.push(Const { name, ty: ty.clone(), value, doc: Vec::new() });
                if !p.eat(',') {
                    break;
                }
            }
            p.punct(';')?;
            let doc = [doc, p.trailing_docs()].concat();
            s.consts[first..].iter_mut().for_each(|c| c.doc = doc.clone());
            continue;
        }
        if !PRIMITIVES.contains(&ty.as_str()) {
            return p.err(format!("member type `{}`: nested types are not supported, use primitives", ty));
        }
        let first = s.members.len();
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
            s.members.push(Member { name, ty: ty.clone(), dims, doc: Vec::new() });
            if !p.eat(',') {
                break;
            }
        }
        p.punct(';')?;
        let doc = [doc, p.trailing_docs()].concat();
        s.members[first..].iter_mut().for_each(|m| m.doc = doc.clone());
    }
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

#[cfg(test)]
mod tests {
    use super::*;

    fn err(src: &str) -> String {
        parse(src, "t.lcm").unwrap_err()
    }

    #[test]
    fn members_constants_and_dimensions() {
        let f = parse(
            "package p;\nstruct s_t {\n const int32_t N = 3, M = -7;\n const double X = 2.5e-1;\n\
             int16_t n; int8_t m;\n float g[n][2], h[m];\n}\n",
            "t.lcm",
        )
        .unwrap();
        assert_eq!(f.package, "p");
        let s = &f.structs[0];
        assert_eq!(s.name, "s_t");
        let consts: Vec<_> = s.consts.iter().map(|c| (c.name.as_str(), c.ty.as_str(), c.value.as_str())).collect();
        assert_eq!(consts, [("N", "int32_t", "3"), ("M", "int32_t", "-7"), ("X", "double", "2.5e-1")]);
        let names: Vec<_> = s.members.iter().map(|m| m.name.as_str()).collect();
        assert_eq!(names, ["n", "m", "g", "h"]);
        assert_eq!(s.members[2].dims, [Dim::Var("n".into()), Dim::Const(2)]);
        assert_eq!(s.members[3].dims, [Dim::Var("m".into())]);
        assert_eq!(s.members[3].ty, "float");
    }

    #[test]
    fn errors_name_the_line_and_what_is_wrong() {
        assert_eq!(err("struct s {\n  point_t p;\n}"), "t.lcm:2: member type `point_t`: nested types are not supported, use primitives");
        assert_eq!(err("struct s {\n int8_t a;\n\n double v[k];\n}"), "t.lcm:4: array size `k` is not an earlier member");
        assert_eq!(err("struct s {\n double x;\n double v[x];\n}"), "t.lcm:3: array size `x` must be a scalar integer member");
        assert_eq!(err("struct s {\n int8_t a;\n int8_t a;\n}"), "t.lcm:3: duplicate name `a`");
        assert_eq!(err("struct s {\n const int8_t A = 300;\n}"), "t.lcm:2: `300` is not a valid int8_t constant");
        assert_eq!(err("struct s {\n const string S = x;\n}"), "t.lcm:2: constant of unsupported type `string`");
        assert_eq!(err("struct s {\n int8_t a\n int8_t b;\n}"), "t.lcm:3: expected `;`");
        assert_eq!(err("struct 9s { int8_t a; }"), "t.lcm:1: `9s` is not a valid identifier");
        assert_eq!(err("package p;\n\nenum e { A=1 }"), "t.lcm:3: LCM enums are not supported by this generator");
        assert_eq!(err("package p;\nstuct s { }"), "t.lcm:2: expected `package` or `struct`, found `stuct`");
        assert_eq!(err("package p;\n// nothing here\n"), "t.lcm:1: no struct in file");
        assert_eq!(err("struct s {\n int8_t a;\n"), "t.lcm:2: expected a name");
    }

    #[test]
    fn comments_before_and_after_declarations_become_their_docs() {
        let src = "// file header, not a doc\npackage p; // nor this\n\n\
                   /* The struct.\n * Second line. */\nstruct s { // and its brace line\n\
                   \x20 // before a\n  int8_t a;   // after a\n              // continues a\n\
                   \x20 // before b, not a continuation of a\n  int8_t b, c; /* b and c */\n\
                   \x20 const int32_t K = 1; // the constant\n\
                   \x20 double d /* inside, dropped */;\n  // before the brace, dropped\n} // after it, dropped\n\
                   struct t { int8_t x; }\n";
        let f = parse(src, "t.lcm").unwrap();
        let s = &f.structs[0];
        assert_eq!(s.doc, ["The struct.", "Second line.", "and its brace line"]);
        let docs: Vec<_> = s.members.iter().map(|m| (m.name.as_str(), m.doc.clone())).collect();
        assert_eq!(docs[0], ("a", vec!["before a".to_string(), "after a".into(), "continues a".into()]));
        assert_eq!(docs[1], ("b", vec!["before b, not a continuation of a".to_string(), "b and c".into()]));
        assert_eq!(docs[2].1, docs[1].1);
        assert_eq!(docs[3], ("d", vec![]));
        assert_eq!(s.consts[0].doc, ["the constant"]);
        assert!(f.structs[1].doc.is_empty(), "{:?}", f.structs[1].doc);
    }
}

//! Tokens of a `.lcm` file, and its comments kept apart with their
//! positions so that the parser can attach them to declarations.

/// One token: a word (keyword, name, type, number) or a punctuation mark.
#[derive(Clone, Debug, PartialEq)]
pub enum Tok {
    /// A run of letters, digits and `_ . - +` (names and numbers alike).
    Word(String),
    /// One of `{ } [ ] ; , =`.
    Punct(char),
}

/// A 1-based line and byte column in the source.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub struct Pos {
    /// Line, from 1.
    pub line: usize,
    /// Byte column within the line, from 1.
    pub col: usize,
}

/// A token and where it starts.
#[derive(Clone, Debug, PartialEq)]
pub struct Token {
    /// The token.
    pub tok: Tok,
    /// Its first character.
    pub pos: Pos,
}

/// A `//` or `/* */` comment: its text lines without the comment markers,
/// where it starts and the line it ends on.
#[derive(Clone, Debug, PartialEq)]
pub struct Comment {
    /// Text lines, trimmed; a block comment's ` * ` line prefixes and
    /// empty first and last lines removed.
    pub lines: Vec<String>,
    /// Its first character (the `/`).
    pub pos: Pos,
    /// The line of its last character.
    pub end_line: usize,
}

/// The tokens and the comments of one file, each in source order.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Lexed {
    /// Tokens without comments.
    pub tokens: Vec<Token>,
    /// Comments.
    pub comments: Vec<Comment>,
}

/// Split `src` into tokens and comments; `file` names it in errors
/// (`file:line: message`).
pub fn lex(src: &str, file: &str) -> Result<Lexed, String> {
    let b = src.as_bytes();
    let mut i = 0;
    let mut line = 1;
    let mut line_start = 0;
    let mut out = Lexed::default();
    while i < b.len() {
        let c = b[i] as char;
        let pos = Pos { line, col: i - line_start + 1 };
        if c == '\n' {
            line += 1;
            i += 1;
            line_start = i;
        } else if c.is_ascii_whitespace() {
            i += 1;
        } else if src[i..].starts_with("//") {
            let end = src[i..].find('\n').map_or(b.len(), |e| i + e);
            let text = src[i..end].trim_start_matches('/').trim();
            out.comments.push(Comment { lines: vec![text.to_string()], pos, end_line: line });
            i = end;
        } else if src[i..].starts_with("/*") {
            let len = src[i + 2..].find("*/").ok_or_else(|| format!("{}:{}: unterminated comment", file, line))?;
            let body = &src[i + 2..i + 2 + len];
            let newlines = body.matches('\n').count();
            if let Some(last) = body.rfind('\n') {
                line_start = i + 2 + last + 1;
            }
            line += newlines;
            out.comments.push(Comment { lines: block_lines(body), pos, end_line: line });
            i += len + 4;
        } else if "{}[];,=".contains(c) {
            out.tokens.push(Token { tok: Tok::Punct(c), pos });
            i += 1;
        } else if c.is_ascii_alphanumeric() || "_.-+".contains(c) {
            let start = i;
            while i < b.len() && (b[i].is_ascii_alphanumeric() || b"_.-+".contains(&b[i])) {
                i += 1;
            }
            out.tokens.push(Token { tok: Tok::Word(src[start..i].to_string()), pos });
        } else {
            let c = src[i..].chars().next().unwrap_or(c);
            return Err(format!("{}:{}: unexpected character {:?}", file, line, c));
        }
    }
    Ok(out)
}

/// The text lines of a block comment's body: trimmed, leading `*` (the
/// usual ` * ` margin, `/**`) and trailing `*` (`**/`) dropped, empty
/// first and last lines dropped.
fn block_lines(body: &str) -> Vec<String> {
    let mut lines: Vec<String> = body
        .lines()
        .map(|l| l.trim().trim_start_matches('*').trim_end_matches('*').trim().to_string())
        .collect();
    while lines.last().is_some_and(|l| l.is_empty()) {
        lines.pop();
    }
    while lines.first().is_some_and(|l| l.is_empty()) {
        lines.remove(0);
    }
    lines
}

#[cfg(test)]
mod tests {
    use super::*;

    fn words(l: &Lexed) -> Vec<String> {
        l.tokens
            .iter()
            .map(|t| match &t.tok {
                Tok::Word(w) => w.clone(),
                Tok::Punct(c) => c.to_string(),
            })
            .collect()
    }

    #[test]
    fn line_and_block_comments_are_kept_apart_with_positions() {
        let src = "package p; // after package\n/* one\n * two\n */ struct s { int8_t a; }\n";
        let l = lex(src, "x.lcm").unwrap();
        assert_eq!(words(&l), ["package", "p", ";", "struct", "s", "{", "int8_t", "a", ";", "}"]);
        assert_eq!(l.comments.len(), 2);
        assert_eq!(l.comments[0].lines, ["after package"]);
        assert_eq!(l.comments[0].pos, Pos { line: 1, col: 12 });
        assert_eq!(l.comments[1].lines, ["one", "two"]);
        assert_eq!((l.comments[1].pos.line, l.comments[1].end_line), (2, 4));
        // The line count and column go on after a block comment.
        assert_eq!(l.tokens[3].pos, Pos { line: 4, col: 5 });
    }

    #[test]
    fn comment_markers_do_not_end_up_in_the_text() {
        let l = lex("/// three slashes\n/** doc style **/\n/*a*/ //\n", "x.lcm").unwrap();
        let text: Vec<_> = l.comments.iter().map(|c| c.lines.clone()).collect();
        assert_eq!(text, vec![vec!["three slashes".to_string()], vec!["doc style".into()], vec!["a".into()], vec!["".into()]]);
        assert!(l.tokens.is_empty());
    }

    #[test]
    fn constants_keep_sign_exponent_and_point_in_one_word() {
        let l = lex("const double A = -2.5e-3, B = +7;", "x.lcm").unwrap();
        assert_eq!(words(&l), ["const", "double", "A", "=", "-2.5e-3", ",", "B", "=", "+7", ";"]);
    }

    #[test]
    fn array_dimensions_are_words_between_brackets() {
        let l = lex("float grid[n][2];", "x.lcm").unwrap();
        assert_eq!(words(&l), ["float", "grid", "[", "n", "]", "[", "2", "]", ";"]);
        let cols: Vec<usize> = l.tokens.iter().map(|t| t.pos.col).collect();
        assert_eq!(cols, [1, 7, 11, 12, 13, 14, 15, 16, 17]);
    }

    #[test]
    fn errors_name_file_and_line() {
        assert_eq!(lex("struct s {\n  /* open\n\n", "a.lcm").unwrap_err(), "a.lcm:2: unterminated comment");
        assert_eq!(lex("\n\nint8_t a @;", "b.lcm").unwrap_err(), "b.lcm:3: unexpected character '@'");
        assert_eq!(lex("int8_t µ;", "c.lcm").unwrap_err(), "c.lcm:1: unexpected character 'µ'");
    }
}

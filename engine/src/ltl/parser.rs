//! Spot-syntax LTL parser (a precedence-climbing recursive descent).
//!
//! Precedence, loosest first, as in Spot's grammar (`spot/parsetl/parsetl.yy`:
//! `%right OP_IMPLIES OP_EQUIV`, `%left OP_OR`, `%left OP_XOR`, `%left OP_AND`,
//! `%right OP_U OP_R OP_M OP_W`, then the prefix operators `F G`, `X`, `!`):
//!
//! | level | operators                    | associativity |
//! |-------|------------------------------|---------------|
//! | 1     | `->` `<->`                   | right         |
//! | 2     | `\|`                         | left          |
//! | 3     | `xor`                        | left          |
//! | 4     | `&`                          | left          |
//! | 5     | `U` `R` `W` `M`              | right         |
//! | 6     | prefix `!` `X` `F` `G`       | (bind tightest: `F a U b` is `(F a) U b`) |
//!
//! Accepted aliases (Spot's): `1`/`0` for `true`/`false`, `~` for `!`, `&&` and `/\` for `&`,
//! `||` and `\/` for `|`, `^` for `xor`, `=>` for `->`, `<=>` for `<->`, `[]` for `G`,
//! `<>` for `F`, `V` for `R`.
//!
//! Identifiers are `[a-z_][a-z0-9_]*`. Spot reads `aUb` and `X0` as single propositions; our
//! identifiers cannot hold capitals, so instead of silently reading them differently from
//! Spot those spellings are rejected with a hint to add a space.

use super::ast::{BinOp, Formula, UnOp};
use super::error::LtlError;

/// Parses one formula; the whole input must be consumed.
pub fn parse(src: &str) -> Result<Formula, LtlError> {
    let tokens = lex(src)?;
    let mut p = Parser { src, tokens, pos: 0 };
    let f = p.formula()?;
    if *p.peek() != Tok::End {
        return Err(p.error_here("expected an operator or end of formula"));
    }
    let depth = f.depth();
    if depth > MAX_DEPTH {
        return Err(syntax_error(
            src,
            0,
            format!("formula nesting depth {depth} exceeds the limit of {MAX_DEPTH}"),
        ));
    }
    Ok(f)
}

/// Parser recursion deeper than this is refused instead of risking the stack.
const MAX_NESTING: usize = 1000;

/// Formulas deeper than this (operator nesting, [`Formula::depth`]) are refused. Printing
/// adds parentheses (about three parser frames per level), so with this limit every accepted
/// formula's `Display` output parses again.
pub const MAX_DEPTH: usize = 300;

#[derive(Clone, Debug, PartialEq)]
enum Tok {
    Ident(String),
    True,
    False,
    Not,
    Un(UnOp),
    Bin(BinOp),
    LParen,
    RParen,
    End,
}

impl Tok {
    fn describe(&self) -> String {
        match self {
            Tok::Ident(s) => format!("proposition `{s}`"),
            Tok::True => "`true`".into(),
            Tok::False => "`false`".into(),
            Tok::Not => "`!`".into(),
            Tok::Un(op) => format!(
                "`{}`",
                match op {
                    UnOp::Not => "!",
                    UnOp::Next => "X",
                    UnOp::Finally => "F",
                    UnOp::Globally => "G",
                }
            ),
            Tok::Bin(op) => format!("`{}`", op.symbol()),
            Tok::LParen => "`(`".into(),
            Tok::RParen => "`)`".into(),
            Tok::End => "end of formula".into(),
        }
    }
}

/// A token and the byte offset where it starts.
#[derive(Clone, Debug)]
struct Spanned {
    tok: Tok,
    at: usize,
}

/// Builds the error for byte offset `at` of `src`: 1-based line and column, the line, a caret.
fn syntax_error(src: &str, at: usize, message: String) -> LtlError {
    let at = at.min(src.len());
    let line_start = src[..at].rfind('\n').map_or(0, |i| i + 1);
    let line_end = src[at..].find('\n').map_or(src.len(), |i| at + i);
    let line = src[..at].matches('\n').count() + 1;
    let column = src[line_start..at].chars().count() + 1;
    let snippet = src[line_start..line_end].trim_end_matches('\r').to_string();
    let caret = format!("{}^", " ".repeat(column - 1));
    LtlError::Syntax {
        line,
        column,
        message,
        snippet,
        caret,
    }
}

fn is_ident_start(c: char) -> bool {
    c.is_ascii_lowercase() || c == '_'
}

fn is_ident_char(c: char) -> bool {
    c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_'
}

fn lex(src: &str) -> Result<Vec<Spanned>, LtlError> {
    let bytes = src.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    // Multi-character symbols, longest first.
    const SYMBOLS: &[(&str, Tok)] = &[
        ("<->", Tok::Bin(BinOp::Equiv)),
        ("<=>", Tok::Bin(BinOp::Equiv)),
        ("->", Tok::Bin(BinOp::Implies)),
        ("=>", Tok::Bin(BinOp::Implies)),
        ("&&", Tok::Bin(BinOp::And)),
        ("||", Tok::Bin(BinOp::Or)),
        ("/\\", Tok::Bin(BinOp::And)),
        ("\\/", Tok::Bin(BinOp::Or)),
        ("[]", Tok::Un(UnOp::Globally)),
        ("<>", Tok::Un(UnOp::Finally)),
        ("&", Tok::Bin(BinOp::And)),
        ("|", Tok::Bin(BinOp::Or)),
        ("^", Tok::Bin(BinOp::Xor)),
        ("!", Tok::Not),
        ("~", Tok::Not),
        ("(", Tok::LParen),
        (")", Tok::RParen),
    ];
    'outer: while i < src.len() {
        let c = src[i..].chars().next().unwrap_or(' ');
        if c.is_whitespace() {
            i += c.len_utf8();
            continue;
        }
        for (sym, tok) in SYMBOLS {
            if bytes[i..].starts_with(sym.as_bytes()) {
                out.push(Spanned {
                    tok: tok.clone(),
                    at: i,
                });
                i += sym.len();
                continue 'outer;
            }
        }
        if is_ident_start(c) {
            let start = i;
            while i < src.len() && is_ident_char(bytes[i] as char) {
                i += 1;
            }
            if i < src.len() && bytes[i].is_ascii_uppercase() {
                return Err(syntax_error(
                    src,
                    i,
                    format!(
                        "a capital letter cannot continue the identifier `{}` (Spot would read \
                         `{}` as one proposition); put a space before the operator",
                        &src[start..i],
                        spot_word(src, start)
                    ),
                ));
            }
            let word = &src[start..i];
            let tok = match word {
                "true" => Tok::True,
                "false" => Tok::False,
                "xor" => Tok::Bin(BinOp::Xor),
                _ => Tok::Ident(word.to_string()),
            };
            out.push(Spanned { tok, at: start });
            continue;
        }
        if c == '0' || c == '1' {
            if i + 1 < src.len() && (bytes[i + 1] as char).is_ascii_alphanumeric() {
                return Err(syntax_error(
                    src,
                    i,
                    "identifiers cannot start with a digit".into(),
                ));
            }
            let tok = if c == '1' { Tok::True } else { Tok::False };
            out.push(Spanned { tok, at: i });
            i += 1;
            continue;
        }
        let op = match c {
            'X' => Some(Tok::Un(UnOp::Next)),
            'F' => Some(Tok::Un(UnOp::Finally)),
            'G' => Some(Tok::Un(UnOp::Globally)),
            'U' => Some(Tok::Bin(BinOp::Until)),
            'R' | 'V' => Some(Tok::Bin(BinOp::Release)),
            'W' => Some(Tok::Bin(BinOp::WeakUntil)),
            'M' => Some(Tok::Bin(BinOp::StrongRelease)),
            _ => None,
        };
        if let Some(tok) = op {
            if i + 1 < src.len() && bytes[i + 1].is_ascii_digit() {
                return Err(syntax_error(
                    src,
                    i,
                    format!(
                        "Spot reads `{}` as one proposition, which is not a valid identifier \
                         here; write `{c} {}` or `{c}({})` for the operator",
                        spot_word(src, i),
                        &src[i + 1..i + 2],
                        &src[i + 1..i + 2]
                    ),
                ));
            }
            out.push(Spanned { tok, at: i });
            i += 1;
            continue;
        }
        let what = if c.is_ascii_graphic() {
            format!("`{c}`")
        } else {
            format!("{c:?}")
        };
        return Err(syntax_error(
            src,
            i,
            format!("unexpected character {what}: expected a proposition, constant, operator or parenthesis"),
        ));
    }
    out.push(Spanned {
        tok: Tok::End,
        at: src.len(),
    });
    Ok(out)
}

/// The alphanumeric word starting at `at`, for error messages.
fn spot_word(src: &str, at: usize) -> &str {
    let end = src[at..]
        .find(|c: char| !(c.is_ascii_alphanumeric() || c == '_'))
        .map_or(src.len(), |i| at + i);
    &src[at..end]
}

struct Parser<'a> {
    src: &'a str,
    tokens: Vec<Spanned>,
    pos: usize,
}

/// Binding power of a binary operator: (level, right-associative).
fn level(op: BinOp) -> (u8, bool) {
    match op {
        BinOp::Implies | BinOp::Equiv => (1, true),
        BinOp::Or => (2, false),
        BinOp::Xor => (3, false),
        BinOp::And => (4, false),
        BinOp::Until | BinOp::Release | BinOp::WeakUntil | BinOp::StrongRelease => (5, true),
    }
}

impl Parser<'_> {
    fn peek(&self) -> &Tok {
        &self.tokens[self.pos].tok
    }

    fn error_here(&self, expected: &str) -> LtlError {
        let t = &self.tokens[self.pos];
        syntax_error(self.src, t.at, format!("{expected}, found {}", t.tok.describe()))
    }

    fn formula(&mut self) -> Result<Formula, LtlError> {
        self.binary(1, 0)
    }

    /// Parses operators of level >= `min`; `nesting` guards the recursion depth.
    fn binary(&mut self, min: u8, nesting: usize) -> Result<Formula, LtlError> {
        if nesting > MAX_NESTING {
            return Err(self.error_here("formula nested too deeply"));
        }
        let mut lhs = self.unary(nesting + 1)?;
        while let Tok::Bin(op) = *self.peek() {
            let (lvl, right) = level(op);
            if lvl < min {
                break;
            }
            self.pos += 1;
            let next_min = if right { lvl } else { lvl + 1 };
            let rhs = self.binary(next_min, nesting + 1)?;
            lhs = Formula::Binary(op, Box::new(lhs), Box::new(rhs));
        }
        Ok(lhs)
    }

    fn unary(&mut self, nesting: usize) -> Result<Formula, LtlError> {
        if nesting > MAX_NESTING {
            return Err(self.error_here("formula nested too deeply"));
        }
        let tok = self.peek().clone();
        match tok {
            Tok::Not => {
                self.pos += 1;
                Ok(Formula::Unary(UnOp::Not, Box::new(self.unary(nesting + 1)?)))
            }
            Tok::Un(op) => {
                self.pos += 1;
                Ok(Formula::Unary(op, Box::new(self.unary(nesting + 1)?)))
            }
            Tok::True => {
                self.pos += 1;
                Ok(Formula::True)
            }
            Tok::False => {
                self.pos += 1;
                Ok(Formula::False)
            }
            Tok::Ident(name) => {
                self.pos += 1;
                Ok(Formula::Prop(name))
            }
            Tok::LParen => {
                self.pos += 1;
                let inner = self.binary(1, nesting + 1)?;
                if *self.peek() != Tok::RParen {
                    return Err(self.error_here("expected `)` or an operator"));
                }
                self.pos += 1;
                Ok(inner)
            }
            _ => Err(self.error_here("expected a proposition, `true`, `false`, a prefix operator or `(`")),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(s: &str) -> String {
        parse(s)
            .map(|f| f.to_string())
            .unwrap_or_else(|e| format!("ERR {e}"))
    }

    #[test]
    fn precedence_follows_spot() {
        assert_eq!(p("a | b & c"), p("a | (b & c)"));
        assert_eq!(p("a xor b & c"), p("a xor (b & c)"));
        assert_eq!(p("a | b xor c"), p("a | (b xor c)"));
        assert_eq!(p("a & b U c"), p("a & (b U c)"));
        assert_eq!(p("a U b U c"), p("a U (b U c)"));
        assert_eq!(p("a -> b -> c"), p("a -> (b -> c)"));
        assert_eq!(p("a -> b <-> c"), p("a -> (b <-> c)"));
        assert_eq!(p("a <-> b -> c"), p("a <-> (b -> c)"));
        assert_eq!(p("a -> b | c"), p("a -> (b | c)"));
        assert_eq!(p("F a U b"), p("(F a) U b"));
        assert_eq!(p("!a U b"), p("(!a) U b"));
        assert_eq!(p("a U b R c W d M e"), p("a U (b R (c W (d M e)))"));
        assert_eq!(p("a & b & c"), p("(a & b) & c"));
        assert_eq!(p("GFa"), p("G F a"));
        assert_eq!(p("[]<> a && ~b || 1"), p("(G F a & !b) | true"));
        assert_eq!(p("a V b"), p("a R b"));
    }

    #[test]
    fn errors_name_position_and_expectation() {
        let e = parse("G (a ->\n  (b U ))").unwrap_err().to_string();
        assert!(e.contains("line 2, column 8"), "{e}");
        assert!(e.contains("expected a proposition"), "{e}");
        assert!(e.contains("       ^"), "{e}");
        let e = parse("a b").unwrap_err().to_string();
        assert!(e.contains("column 3") && e.contains("proposition `b`"), "{e}");
        assert!(parse("").is_err());
        assert!(parse("(a").unwrap_err().to_string().contains("expected `)`"));
        assert!(parse("aUb").unwrap_err().to_string().contains("space"));
        assert!(parse("X0").unwrap_err().to_string().contains("X 0"));
        assert!(
            parse("a $ b")
                .unwrap_err()
                .to_string()
                .contains("unexpected character `$`")
        );
        assert!(parse("Ab").is_err());
        assert!(parse(&"!".repeat(100_000)).is_err());
        assert!(parse(&"(".repeat(100_000)).is_err());
        // Accepted formulas print to text that parses again (found by the fuzzer).
        let deep = format!("{}a", "!".repeat(MAX_DEPTH));
        let f = parse(&deep).expect("at the depth limit");
        assert_eq!(parse(&f.to_string()), Ok(f));
        assert!(
            parse(&format!("!{deep}"))
                .unwrap_err()
                .to_string()
                .contains("depth 301")
        );
    }
}

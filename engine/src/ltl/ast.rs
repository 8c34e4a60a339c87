//! The parsed formula, as written (no rewriting: `F`, `W`, `xor`... are kept).

use std::fmt;

/// Prefix operators.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum UnOp {
    /// `!`
    Not,
    /// `X` (next)
    Next,
    /// `F` (eventually)
    Finally,
    /// `G` (always)
    Globally,
}

/// Binary operators.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum BinOp {
    And,
    Or,
    Xor,
    Implies,
    Equiv,
    /// `a U b`: strong until.
    Until,
    /// `a R b`: release, `!(!a U !b)`.
    Release,
    /// `a W b`: weak until, `(a U b) | G a`.
    WeakUntil,
    /// `a M b`: strong release, `(a R b) & F a`.
    StrongRelease,
}

impl BinOp {
    /// Spot's spelling.
    pub const fn symbol(self) -> &'static str {
        match self {
            BinOp::And => "&",
            BinOp::Or => "|",
            BinOp::Xor => "xor",
            BinOp::Implies => "->",
            BinOp::Equiv => "<->",
            BinOp::Until => "U",
            BinOp::Release => "R",
            BinOp::WeakUntil => "W",
            BinOp::StrongRelease => "M",
        }
    }
}

/// An LTL formula over named atomic propositions.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub enum Formula {
    True,
    False,
    Prop(String),
    Unary(UnOp, Box<Formula>),
    Binary(BinOp, Box<Formula>, Box<Formula>),
}

impl Formula {
    /// The propositions in order of first occurrence (left to right), without repeats.
    pub fn propositions(&self) -> Vec<String> {
        let mut out: Vec<String> = Vec::new();
        self.visit_props(&mut |p| {
            if !out.iter().any(|q| q == p) {
                out.push(p.to_string());
            }
        });
        out
    }

    fn visit_props(&self, f: &mut impl FnMut(&str)) {
        match self {
            Formula::True | Formula::False => {}
            Formula::Prop(p) => f(p),
            Formula::Unary(_, a) => a.visit_props(f),
            Formula::Binary(_, a, b) => {
                a.visit_props(f);
                b.visit_props(f);
            }
        }
    }

    /// Nesting depth: constants and propositions have depth 0.
    pub fn depth(&self) -> usize {
        match self {
            Formula::True | Formula::False | Formula::Prop(_) => 0,
            Formula::Unary(_, a) => 1 + a.depth(),
            Formula::Binary(_, a, b) => 1 + a.depth().max(b.depth()),
        }
    }
}

/// Fully parenthesised Spot syntax: re-parsing the output gives the same tree.
impl fmt::Display for Formula {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Formula::True => write!(f, "true"),
            Formula::False => write!(f, "false"),
            Formula::Prop(p) => write!(f, "{p}"),
            Formula::Unary(op, a) => {
                let s = match op {
                    UnOp::Not => "!",
                    UnOp::Next => "X",
                    UnOp::Finally => "F",
                    UnOp::Globally => "G",
                };
                write!(f, "{s}({a})")
            }
            Formula::Binary(op, a, b) => write!(f, "({a}) {} ({b})", op.symbol()),
        }
    }
}

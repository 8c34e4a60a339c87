//! Hash-consed negation normal form over `true false p !p & | X U R`.
//!
//! Every node is interned once, so a set of obligations is a sorted `Vec<NodeId>` and equal
//! subformulas (for instance the copies `<->` and `xor` make of their operands) are shared.

use std::collections::HashMap;

use super::ast::{BinOp, Formula, UnOp};

/// Index of a node in its [`Arena`].
pub type NodeId = u32;

/// One NNF node. Operands of `And`/`Or` are ordered (`lhs < rhs`) so commuted copies coincide.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Node {
    True,
    False,
    /// Proposition index (bit of the letter) and polarity (`true`: `p`, `false`: `!p`).
    Lit(u8, bool),
    And(NodeId, NodeId),
    Or(NodeId, NodeId),
    Next(NodeId),
    Until(NodeId, NodeId),
    Release(NodeId, NodeId),
}

/// The interning table. Ids are dense, in creation order.
#[derive(Debug, Default)]
pub struct Arena {
    nodes: Vec<Node>,
    ids: HashMap<Node, NodeId>,
}

impl Arena {
    pub fn node(&self, id: NodeId) -> Node {
        self.nodes[id as usize]
    }

    fn intern(&mut self, n: Node) -> NodeId {
        if let Some(&id) = self.ids.get(&n) {
            return id;
        }
        let id = self.nodes.len() as NodeId;
        self.nodes.push(n);
        self.ids.insert(n, id);
        id
    }

    pub fn tt(&mut self) -> NodeId {
        self.intern(Node::True)
    }

    pub fn ff(&mut self) -> NodeId {
        self.intern(Node::False)
    }

    /// Conjunction with the constant and idempotence simplifications.
    pub fn and(&mut self, a: NodeId, b: NodeId) -> NodeId {
        match (self.node(a), self.node(b)) {
            (Node::False, _) | (_, Node::False) => self.ff(),
            (Node::True, _) => b,
            (_, Node::True) => a,
            _ if a == b => a,
            _ => self.intern(Node::And(a.min(b), a.max(b))),
        }
    }

    /// Disjunction with the constant and idempotence simplifications.
    pub fn or(&mut self, a: NodeId, b: NodeId) -> NodeId {
        match (self.node(a), self.node(b)) {
            (Node::True, _) | (_, Node::True) => self.tt(),
            (Node::False, _) => b,
            (_, Node::False) => a,
            _ if a == b => a,
            _ => self.intern(Node::Or(a.min(b), a.max(b))),
        }
    }

    pub fn next(&mut self, a: NodeId) -> NodeId {
        match self.node(a) {
            Node::True | Node::False => a,
            _ => self.intern(Node::Next(a)),
        }
    }

    /// `a U b`; `a U true = true`, `a U false = false`.
    pub fn until(&mut self, a: NodeId, b: NodeId) -> NodeId {
        match self.node(b) {
            Node::True | Node::False => b,
            _ if self.node(a) == Node::False || a == b => b,
            _ => self.intern(Node::Until(a, b)),
        }
    }

    /// `a R b`; `a R true = true`, `a R false = false`.
    pub fn release(&mut self, a: NodeId, b: NodeId) -> NodeId {
        match self.node(b) {
            Node::True | Node::False => b,
            _ if self.node(a) == Node::True || a == b => b,
            _ => self.intern(Node::Release(a, b)),
        }
    }

    /// NNF of `f` (if `negate` is false) or of `!f`. `props[i]` names letter bit `i`.
    pub fn lower(&mut self, f: &Formula, negate: bool, props: &[String]) -> NodeId {
        match f {
            Formula::True => {
                if negate {
                    self.ff()
                } else {
                    self.tt()
                }
            }
            Formula::False => {
                if negate {
                    self.tt()
                } else {
                    self.ff()
                }
            }
            Formula::Prop(p) => {
                let i = props.iter().position(|q| q == p).unwrap_or(0) as u8;
                self.intern(Node::Lit(i, !negate))
            }
            Formula::Unary(op, a) => {
                match op {
                    UnOp::Not => self.lower(a, !negate, props),
                    UnOp::Next => {
                        let x = self.lower(a, negate, props);
                        self.next(x)
                    }
                    // F a = true U a; !F a = false R !a.
                    UnOp::Finally | UnOp::Globally => {
                        let x = self.lower(a, negate, props);
                        let eventually = (*op == UnOp::Finally) != negate;
                        if eventually {
                            let t = self.tt();
                            self.until(t, x)
                        } else {
                            let z = self.ff();
                            self.release(z, x)
                        }
                    }
                }
            }
            Formula::Binary(op, a, b) => self.binary(*op, a, b, negate, props),
        }
    }

    fn binary(&mut self, op: BinOp, a: &Formula, b: &Formula, neg: bool, props: &[String]) -> NodeId {
        let pos = |s: &mut Self, f: &Formula, n: bool| s.lower(f, n, props);
        match op {
            BinOp::And | BinOp::Or => {
                let (x, y) = (pos(self, a, neg), pos(self, b, neg));
                if (op == BinOp::And) != neg {
                    self.and(x, y)
                } else {
                    self.or(x, y)
                }
            }
            // a -> b = !a | b; !(a -> b) = a & !b.
            BinOp::Implies => {
                let (x, y) = (pos(self, a, !neg), pos(self, b, neg));
                if neg { self.and(x, y) } else { self.or(x, y) }
            }
            // a <-> b = (a & b) | (!a & !b); a xor b = !(a <-> b).
            BinOp::Equiv | BinOp::Xor => {
                let same = (op == BinOp::Equiv) != neg;
                let (pa, na) = (pos(self, a, false), pos(self, a, true));
                let (pb, nb) = (pos(self, b, false), pos(self, b, true));
                let (l, r) = if same {
                    (self.and(pa, pb), self.and(na, nb))
                } else {
                    (self.and(pa, nb), self.and(na, pb))
                };
                self.or(l, r)
            }
            // !(a U b) = !a R !b and dually.
            BinOp::Until | BinOp::Release => {
                let (x, y) = (pos(self, a, neg), pos(self, b, neg));
                if (op == BinOp::Until) != neg {
                    self.until(x, y)
                } else {
                    self.release(x, y)
                }
            }
            // a W b = b R (a | b); !(a W b) = !b U (!a & !b).
            BinOp::WeakUntil => {
                let (x, y) = (pos(self, a, neg), pos(self, b, neg));
                if neg {
                    let both = self.and(x, y);
                    self.until(y, both)
                } else {
                    let either = self.or(x, y);
                    self.release(y, either)
                }
            }
            // a M b = b U (a & b); !(a M b) = !b R (!a | !b).
            BinOp::StrongRelease => {
                let (x, y) = (pos(self, a, neg), pos(self, b, neg));
                if neg {
                    let either = self.or(x, y);
                    self.release(y, either)
                } else {
                    let both = self.and(x, y);
                    self.until(y, both)
                }
            }
        }
    }
}

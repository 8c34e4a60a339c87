//! On-the-fly tableau: NNF obligations to a transition-based generalised Büchi automaton.
//!
//! A tableau state is a set of NNF formulas that must all hold from the current position
//! (a sorted, flattened `Vec<NodeId>`; the empty set is `true`). Expanding a state branches
//! on `|`, `U` (`b` now, or `a` now and `a U b` next) and `R` (`a & b` now, or `b` now and
//! `a R b` next) and yields transitions `(positive literals, negative literals, postponed
//! untils, next state)`. A run is accepting iff no `U` is postponed forever, i.e. for every
//! until infinitely many transitions do not postpone it (Couvreur's transition-based
//! condition). So an SCC accepts iff the bitwise AND of the `postponed` sets of its internal
//! transitions is zero, and a state's language is non-empty iff it reaches such an SCC.

use std::collections::{HashMap, HashSet};

use super::compile::Budget;
use super::error::LtlError;
use super::nnf::{Arena, Node, NodeId};

/// Index of a tableau state.
pub type StateId = u32;

/// One tableau transition. It is enabled on letter `l` iff `l & pos == pos && l & neg == 0`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Trans {
    pub pos: u32,
    pub neg: u32,
    /// Bit `i`: the `i`-th until (see `Tableau::untils`) is postponed by this transition.
    pub postponed: u128,
    pub to: StateId,
}

impl Trans {
    #[inline]
    pub fn enabled(&self, letter: u32) -> bool {
        letter & self.pos == self.pos && letter & self.neg == 0
    }
}

/// The explored automaton. States are added by [`Tableau::root`] and expanded by
/// [`Tableau::explore`]; [`Tableau::live`] then tells which states have a non-empty language.
pub struct Tableau {
    pub arena: Arena,
    states: Vec<Vec<NodeId>>,
    index: HashMap<Vec<NodeId>, StateId>,
    trans: Vec<Vec<Trans>>,
    /// Until node -> acceptance bit.
    untils: HashMap<NodeId, u32>,
    /// Expansion branches run so far (checked against `Budget::expansion_work`).
    work: usize,
    live: Vec<bool>,
}

/// A partial expansion branch.
#[derive(Clone)]
struct Branch {
    /// Obligations that do not branch (literals, `&`, `X`), processed first.
    simple: Vec<NodeId>,
    /// `|`, `U`, `R`: processed once `simple` is empty.
    complex: Vec<NodeId>,
    seen: Vec<NodeId>,
    pos: u32,
    neg: u32,
    next: Vec<NodeId>,
    postponed: u128,
}

impl Tableau {
    pub fn new(arena: Arena) -> Self {
        Tableau {
            arena,
            states: Vec::new(),
            index: HashMap::new(),
            trans: Vec::new(),
            untils: HashMap::new(),
            work: 0,
            live: Vec::new(),
        }
    }

    pub fn num_states(&self) -> usize {
        self.states.len()
    }

    pub fn transitions(&self, s: StateId) -> &[Trans] {
        &self.trans[s as usize]
    }

    /// Whether state `s` accepts some infinite word (valid after [`Tableau::explore`]).
    pub fn is_live(&self, s: StateId) -> bool {
        self.live[s as usize]
    }

    /// The state for the single obligation `f`, or `None` if `f` is `false`.
    pub fn root(&mut self, f: NodeId) -> Option<StateId> {
        let mut set = Vec::new();
        if !self.flatten_into(f, &mut set) {
            return None;
        }
        Some(self.intern(set))
    }

    /// Adds the conjuncts of `f` to `set`; false if `f` is `false`.
    fn flatten_into(&self, f: NodeId, set: &mut Vec<NodeId>) -> bool {
        match self.arena.node(f) {
            Node::True => true,
            Node::False => false,
            Node::And(a, b) => self.flatten_into(a, set) && self.flatten_into(b, set),
            _ => {
                set.push(f);
                true
            }
        }
    }

    fn intern(&mut self, mut set: Vec<NodeId>) -> StateId {
        set.sort_unstable();
        set.dedup();
        if let Some(&id) = self.index.get(&set) {
            return id;
        }
        let id = self.states.len() as StateId;
        self.index.insert(set.clone(), id);
        self.states.push(set);
        id
    }

    /// Expands every state reachable from the roots, then computes liveness.
    pub fn explore(&mut self, budget: &Budget) -> Result<(), LtlError> {
        let mut done = self.trans.len();
        while done < self.states.len() {
            if self.states.len() > budget.tableau_states {
                return Err(LtlError::Budget {
                    what: "tableau states",
                    limit: budget.tableau_states,
                });
            }
            let set = self.states[done].clone();
            let ts = self.expand(&set, budget)?;
            self.trans.push(ts);
            done += 1;
        }
        self.live = self.compute_live();
        Ok(())
    }

    fn until_bit(&mut self, f: NodeId) -> Result<u128, LtlError> {
        let n = self.untils.len() as u32;
        let i = *self.untils.entry(f).or_insert(n);
        if i >= 128 {
            return Err(LtlError::Budget {
                what: "until subformulas",
                limit: 128,
            });
        }
        Ok(1u128 << i)
    }

    fn expand(&mut self, set: &[NodeId], budget: &Budget) -> Result<Vec<Trans>, LtlError> {
        let mut out: HashSet<Trans> = HashSet::new();
        let mut root = Branch {
            simple: Vec::new(),
            complex: Vec::new(),
            seen: Vec::new(),
            pos: 0,
            neg: 0,
            next: Vec::new(),
            postponed: 0,
        };
        for &f in set {
            self.push(&mut root, f);
        }
        let mut stack = vec![root];
        let mut branches = 0usize;
        while let Some(mut b) = stack.pop() {
            branches += 1;
            self.work += 1;
            if self.work > budget.expansion_work {
                return Err(LtlError::Budget {
                    what: "expansion branches in total",
                    limit: budget.expansion_work,
                });
            }
            if branches > budget.branches_per_state {
                return Err(LtlError::Budget {
                    what: "expansion branches per state",
                    limit: budget.branches_per_state,
                });
            }
            if self.run_branch(&mut b, &mut stack)? {
                let to = self.intern(b.next);
                out.insert(Trans {
                    pos: b.pos,
                    neg: b.neg,
                    postponed: b.postponed,
                    to,
                });
            }
        }
        Ok(prune_dominated(out.into_iter().collect()))
    }

    /// Queues `f` in `b`: formulas that branch wait until the others are done, so that the
    /// "already implied" checks of [`Tableau::run_branch`] see as much as possible.
    fn push(&self, b: &mut Branch, f: NodeId) {
        match self.arena.node(f) {
            Node::Or(..) | Node::Until(..) | Node::Release(..) => b.complex.push(f),
            _ => b.simple.push(f),
        }
    }

    /// Processes branch `b` to completion, pushing the alternatives it forks onto `stack`.
    /// Returns false if the branch is contradictory.
    fn run_branch(&mut self, b: &mut Branch, stack: &mut Vec<Branch>) -> Result<bool, LtlError> {
        loop {
            let f = match b.simple.pop() {
                Some(f) => f,
                None => match b.complex.pop() {
                    Some(f) => f,
                    None => return Ok(true),
                },
            };
            if b.seen.contains(&f) {
                continue;
            }
            b.seen.push(f);
            let alive = match self.arena.node(f) {
                Node::True => true,
                Node::False => false,
                Node::Lit(i, true) => {
                    b.pos |= 1 << i;
                    b.neg & (1 << i) == 0
                }
                Node::Lit(i, false) => {
                    b.neg |= 1 << i;
                    b.pos & (1 << i) == 0
                }
                Node::And(x, y) => {
                    self.push(b, x);
                    self.push(b, y);
                    true
                }
                Node::Next(x) => self.flatten_into(x, &mut b.next),
                // Already implied by an obligation of this branch: nothing to choose.
                Node::Or(x, y) if b.seen.contains(&x) || b.seen.contains(&y) => true,
                Node::Until(_, y) if b.seen.contains(&y) => true,
                Node::Release(x, y) if b.seen.contains(&x) && b.seen.contains(&y) => true,
                Node::Or(x, y) => {
                    let mut c = b.clone();
                    self.push(&mut c, y);
                    stack.push(c);
                    self.push(b, x);
                    true
                }
                Node::Until(x, y) => {
                    let bit = self.until_bit(f)?;
                    let mut c = b.clone();
                    self.push(&mut c, x);
                    c.next.push(f);
                    c.postponed |= bit;
                    stack.push(c);
                    self.push(b, y);
                    true
                }
                Node::Release(x, y) => {
                    let mut c = b.clone();
                    self.push(&mut c, y);
                    c.next.push(f);
                    stack.push(c);
                    self.push(b, x);
                    self.push(b, y);
                    true
                }
            };
            if !alive {
                return Ok(false);
            }
        }
    }

    /// Non-emptiness of every state: it reaches an SCC whose internal transitions postpone no
    /// until in common.
    fn compute_live(&self) -> Vec<bool> {
        let succ: Vec<Vec<(u32, u128)>> = self
            .trans
            .iter()
            .map(|ts| ts.iter().map(|t| (t.to, t.postponed)).collect())
            .collect();
        live_nodes(&succ)
    }
}

/// For a graph whose edges carry "postponed" sets (`succ[v]` = `(target, postponed)`), which
/// nodes start an infinite path that, for every bit, infinitely often takes an edge without
/// that bit. Iterative Tarjan: SCCs complete in reverse topological order, so each SCC's
/// exits are already decided when it completes.
pub fn live_nodes(succ: &[Vec<(u32, u128)>]) -> Vec<bool> {
    let n = succ.len();
    const UNSEEN: u32 = u32::MAX;
    let mut index = vec![UNSEEN; n];
    let mut low = vec![0u32; n];
    let mut on_stack = vec![false; n];
    let mut comp = vec![UNSEEN; n];
    let mut comp_live: Vec<bool> = Vec::new();
    let mut stack: Vec<u32> = Vec::new();
    let mut counter = 0u32;
    for root in 0..n as u32 {
        if index[root as usize] != UNSEEN {
            continue;
        }
        // (node, next edge to look at)
        let mut call: Vec<(u32, usize)> = vec![(root, 0)];
        index[root as usize] = counter;
        low[root as usize] = counter;
        counter += 1;
        stack.push(root);
        on_stack[root as usize] = true;
        while let Some(&mut (v, ref mut k)) = call.last_mut() {
            let es = &succ[v as usize];
            if *k < es.len() {
                let w = es[*k].0;
                *k += 1;
                if index[w as usize] == UNSEEN {
                    index[w as usize] = counter;
                    low[w as usize] = counter;
                    counter += 1;
                    stack.push(w);
                    on_stack[w as usize] = true;
                    call.push((w, 0));
                } else if on_stack[w as usize] {
                    low[v as usize] = low[v as usize].min(index[w as usize]);
                }
                continue;
            }
            call.pop();
            if let Some(&(u, _)) = call.last() {
                low[u as usize] = low[u as usize].min(low[v as usize]);
            }
            if low[v as usize] == index[v as usize] {
                let c = comp_live.len() as u32;
                let mut members = Vec::new();
                while let Some(w) = stack.pop() {
                    on_stack[w as usize] = false;
                    comp[w as usize] = c;
                    members.push(w);
                    if w == v {
                        break;
                    }
                }
                let mut internal = false;
                let mut common = u128::MAX;
                let mut exits_live = false;
                for &m in &members {
                    for &(to, postponed) in &succ[m as usize] {
                        if comp[to as usize] == c {
                            internal = true;
                            common &= postponed;
                        } else {
                            exits_live |= comp_live[comp[to as usize] as usize];
                        }
                    }
                }
                comp_live.push((internal && common == 0) || exits_live);
            }
        }
    }
    comp.iter().map(|&c| comp_live[c as usize]).collect()
}

/// Drops transitions that another one makes redundant: same target, weaker letter guard and
/// no more postponed untils (it is enabled whenever the dropped one is, and at least as good).
/// `ts` has no duplicates; comparisons are within groups of equal target.
fn prune_dominated(mut ts: Vec<Trans>) -> Vec<Trans> {
    let dominates = |a: &Trans, b: &Trans| {
        a.pos & b.pos == a.pos && a.neg & b.neg == a.neg && a.postponed & b.postponed == a.postponed
    };
    ts.sort_unstable_by_key(|t| (t.to, (t.pos | t.neg).count_ones(), t.postponed.count_ones()));
    let mut keep: Vec<Trans> = Vec::with_capacity(ts.len());
    let mut group_start = 0;
    for t in ts {
        if keep.last().is_some_and(|k| k.to != t.to) {
            group_start = keep.len();
        }
        // Sorted by guard size then postponed size, so a dominator precedes what it beats.
        if !keep[group_start..].iter().any(|k| dominates(k, &t)) {
            keep.push(t);
        }
    }
    keep
}

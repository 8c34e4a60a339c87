//! The search tree as preallocated arrays (mctx-style), one tree per root-parallel search.
//!
//! Node `i` is the i-th node expanded; node 0 is the root. Capacity is the iteration budget
//! plus one (every iteration adds at most one node), allocated once and reused.
//!
//! ```text
//! per node [N]:            visits u32 | value_sum f64 | reward f32 | terminal u8 | parent u32
//!                          option u8 | ticks u32 (time from the root) | n_edges u8 | allowed u8
//! per node x option [N, O]: prior f32 | child u32 (NONE until expanded)
//! per node [N]:            order [O] u8 (allowed options by decreasing prior: widening order)
//! per node [N]:            snapshot S (the world after the node's option)
//! ```
//! W(n) (`value_sum`) sums, over the visits of n, the undiscounted return from n's incoming
//! option onward (its own reward included), so Q(s, o) = W(child) / N(child).

use crate::options::MAX_OPTIONS;

/// Index of a node; `NONE` for "no node".
pub type NodeId = u32;
pub const NONE: NodeId = u32::MAX;

/// Why a node ends its branch (0 = it does not).
pub type Terminal = u8;

#[derive(Clone, Debug)]
pub struct Tree<S> {
    pub visits: Vec<u32>,
    pub value_sum: Vec<f64>,
    pub reward: Vec<f32>,
    pub terminal: Vec<Terminal>,
    pub parent: Vec<NodeId>,
    pub option: Vec<u8>,
    pub ticks: Vec<u32>,
    pub n_edges: Vec<u8>,
    pub n_allowed: Vec<u8>,
    pub prior: Vec<[f32; MAX_OPTIONS]>,
    pub child: Vec<[NodeId; MAX_OPTIONS]>,
    pub order: Vec<[u8; MAX_OPTIONS]>,
    pub snapshot: Vec<S>,
    len: usize,
    /// Scratch for `reroot`: old node id -> new id.
    renumber: Vec<NodeId>,
}

impl<S: Clone> Tree<S> {
    /// A tree with room for `capacity` nodes, every snapshot slot filled with `blank`.
    pub fn with_capacity(capacity: usize, blank: &S) -> Tree<S> {
        Tree {
            visits: vec![0; capacity],
            value_sum: vec![0.0; capacity],
            reward: vec![0.0; capacity],
            terminal: vec![0; capacity],
            parent: vec![NONE; capacity],
            option: vec![0; capacity],
            ticks: vec![0; capacity],
            n_edges: vec![0; capacity],
            n_allowed: vec![0; capacity],
            prior: vec![[0.0; MAX_OPTIONS]; capacity],
            child: vec![[NONE; MAX_OPTIONS]; capacity],
            order: vec![[0; MAX_OPTIONS]; capacity],
            snapshot: vec![blank.clone(); capacity],
            len: 0,
            renumber: vec![NONE; capacity],
        }
    }

    pub fn capacity(&self) -> usize {
        self.visits.len()
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Empties the tree and sets the root (no allocation).
    pub fn reset(&mut self, root: &S, prior: &[f32; MAX_OPTIONS], allowed: u8) {
        self.len = 0;
        let id = self.push(NONE, 0, 0.0, 0, 0, root, prior, allowed);
        debug_assert_eq!(id, 0);
    }

    /// Appends a node; returns its id. Panics past capacity (a sizing bug, not input).
    #[allow(clippy::too_many_arguments)]
    pub fn push(
        &mut self,
        parent: NodeId,
        option: u8,
        reward: f32,
        terminal: Terminal,
        ticks: u32,
        snapshot: &S,
        prior: &[f32; MAX_OPTIONS],
        allowed: u8,
    ) -> NodeId {
        let i = self.len;
        assert!(i < self.capacity(), "tree capacity {} exceeded", self.capacity());
        self.len += 1;
        self.visits[i] = 0;
        self.value_sum[i] = 0.0;
        self.reward[i] = reward;
        self.terminal[i] = terminal;
        self.parent[i] = parent;
        self.option[i] = option;
        self.ticks[i] = ticks;
        self.n_edges[i] = 0;
        self.prior[i] = *prior;
        self.child[i] = [NONE; MAX_OPTIONS];
        self.snapshot[i].clone_from(snapshot);
        // Widening order: allowed options by decreasing prior, ties by option index.
        let mut order = [0u8; MAX_OPTIONS];
        let mut n = 0usize;
        for o in 0..MAX_OPTIONS {
            if allowed & (1 << o) != 0 {
                order[n] = o as u8;
                n += 1;
            }
        }
        order[..n].sort_by(|&a, &b| prior[b as usize].total_cmp(&prior[a as usize]).then(a.cmp(&b)));
        self.order[i] = order;
        self.n_allowed[i] = n as u8;
        if parent != NONE {
            self.child[parent as usize][option as usize] = i as NodeId;
        }
        i as NodeId
    }

    /// Takes back the newest edge of `parent` (an expansion a stopped search never finished)
    /// and, if `expanded`, its node, the newest of the tree (never backed up).
    pub fn retract(&mut self, parent: NodeId, expanded: bool) {
        let p = parent as usize;
        debug_assert!(self.n_edges[p] > 0);
        self.n_edges[p] -= 1;
        if expanded {
            let i = self.len - 1;
            debug_assert_eq!(self.parent[i], parent);
            debug_assert_eq!(self.visits[i], 0);
            self.child[p][self.option[i] as usize] = NONE;
            self.len = i;
        }
    }

    /// Keeps only the subtree under `c`, with `c` as the new root (no allocation): its nodes
    /// keep their statistics, priors and snapshots, in their expansion order, and their
    /// times become times from `c`.
    pub fn reroot(&mut self, c: NodeId) {
        let c = c as usize;
        assert!(c < self.len, "reroot at node {c} of {}", self.len);
        // Descendants were expanded after their ancestors: one pass in id order finds them.
        self.renumber[..self.len].fill(NONE);
        self.renumber[c] = 0;
        let mut kept = 1;
        for n in c + 1..self.len {
            let p = self.parent[n] as usize;
            if p != NONE as usize && self.renumber[p] != NONE {
                self.renumber[n] = kept;
                kept += 1;
            }
        }
        // Moving node n to renumber[n] <= n in increasing n never overwrites a node still to move.
        let t0 = self.ticks[c];
        for n in c..self.len {
            let i = self.renumber[n];
            if i == NONE {
                continue;
            }
            let i = i as usize;
            self.visits[i] = self.visits[n];
            self.value_sum[i] = self.value_sum[n];
            self.reward[i] = self.reward[n];
            self.terminal[i] = self.terminal[n];
            self.parent[i] = if i == 0 {
                NONE
            } else {
                self.renumber[self.parent[n] as usize]
            };
            self.option[i] = self.option[n];
            self.ticks[i] = self.ticks[n] - t0;
            self.n_edges[i] = self.n_edges[n];
            self.n_allowed[i] = self.n_allowed[n];
            self.prior[i] = self.prior[n];
            self.child[i] = self.child[n].map(|k| {
                if k == NONE {
                    NONE
                } else {
                    self.renumber[k as usize]
                }
            });
            self.order[i] = self.order[n];
            if i != n {
                let (lo, hi) = self.snapshot.split_at_mut(n);
                lo[i].clone_from(&hi[0]);
            }
        }
        self.len = kept as usize;
    }

    /// Mean return of node `n` (Q of the edge into it).
    pub fn q(&self, n: NodeId) -> f64 {
        let n = n as usize;
        if self.visits[n] == 0 {
            0.0
        } else {
            self.value_sum[n] / f64::from(self.visits[n])
        }
    }

    /// The most visited child of `n` (ties: higher Q, then lower option), if any.
    pub fn best_child(&self, n: NodeId) -> Option<NodeId> {
        let mut best: Option<NodeId> = None;
        for &c in self.child[n as usize].iter() {
            if c == NONE {
                continue;
            }
            best = match best {
                None => Some(c),
                Some(b) => {
                    let better = (self.visits[c as usize], self.q(c)) > (self.visits[b as usize], self.q(b))
                        || ((self.visits[c as usize], self.q(c)) == (self.visits[b as usize], self.q(b))
                            && self.option[c as usize] < self.option[b as usize]);
                    Some(if better { c } else { b })
                }
            };
        }
        best
    }

    /// The most-visited path from the root: node ids after the root.
    pub fn best_path(&self) -> Vec<NodeId> {
        let mut path = Vec::new();
        let mut n = 0;
        while let Some(c) = self.best_child(n) {
            path.push(c);
            n = c;
        }
        path
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// root 0 -> {1 (option 2), 2 (option 0)}; 1 -> {3 (option 1)}; 2 -> {4 (option 3)};
    /// 3 -> {5 (option 0)}. Snapshots are the node ids; each option lasts 10 ticks.
    fn sample() -> Tree<usize> {
        let p = [0.25, 0.25, 0.25, 0.25, 0.0, 0.0, 0.0, 0.0];
        let mut t = Tree::with_capacity(8, &usize::MAX);
        t.reset(&0, &p, 0b1111);
        for (id, parent, option) in [(1, 0, 2), (2, 0, 0), (3, 1, 1), (4, 2, 3), (5, 3, 0)] {
            let ticks = t.ticks[parent as usize] + 10;
            let n = t.push(parent, option, id as f32, 0, ticks, &id, &p, 0b1111);
            assert_eq!(n as usize, id);
            t.n_edges[parent as usize] += 1;
            t.visits[id] = 10 - id as u32;
            t.value_sum[id] = 100.0 * id as f64;
        }
        t
    }

    #[test]
    fn reroot_keeps_exactly_the_subtree_renumbered_in_expansion_order() {
        let mut t = sample();
        t.reroot(1);
        assert_eq!(t.len(), 3);
        // Old nodes 1, 3, 5 become 0, 1, 2.
        assert_eq!(&t.snapshot[..3], &[1, 3, 5]);
        assert_eq!(&t.parent[..3], &[NONE, 0, 1]);
        assert_eq!(&t.ticks[..3], &[0, 10, 20]);
        assert_eq!(&t.visits[..3], &[9, 7, 5]);
        assert_eq!(&t.value_sum[..3], &[100.0, 300.0, 500.0]);
        assert_eq!(&t.option[1..3], &[1, 0]);
        assert_eq!(t.child[0][1], 1);
        assert_eq!(t.child[1][0], 2);
        assert_eq!(t.child[0].iter().filter(|&&c| c != NONE).count(), 1);
        assert_eq!(t.child[2], [NONE; MAX_OPTIONS]);
        // A leaf as the new root.
        t.reroot(2);
        assert_eq!((t.len(), t.snapshot[0], t.ticks[0], t.parent[0]), (1, 5, 0, NONE));
    }

    #[test]
    fn retract_takes_back_the_newest_edge_and_node() {
        let mut t = sample();
        t.visits[5] = 0;
        t.retract(3, true);
        assert_eq!(t.len(), 5);
        assert_eq!(t.n_edges[3], 0);
        assert_eq!(t.child[3][0], NONE);
        t.retract(0, false);
        assert_eq!((t.len(), t.n_edges[0]), (5, 1));
    }
}

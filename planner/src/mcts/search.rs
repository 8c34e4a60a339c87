//! MCTS over options (SPEC section 10; the paper's Algorithm 1), batched across trees.
//!
//! A group of up to `LANES` root-parallel trees shares one batched world, one SIMD lane per
//! tree. Each tree runs its own iterations in its lane: it selects a leaf (`select`), the
//! lane runs the new edge's option (an expansion) and then rolls the new node out with the
//! high-level policy, and the tree backs the return up (`backup`) and selects again at once.
//! Every tick steps all the group's lanes together, so a lane whose rollout ended early does
//! not idle while another's runs to the horizon. Groups are independent, so `search` runs
//! them in parallel and merges the roots afterwards; the result depends on (seed, number of
//! trees), never on the thread count or on how the lanes interleave.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use tamp_engine::rng::Rng;

use super::tree::{NONE, NodeId, Terminal, Tree};
use crate::choice::{Choice, Named};
use crate::options::MAX_OPTIONS;
use tamp_engine::LANES;

/// The exploration term of the selection score.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Score {
    /// Q + C P / (1 + N(s, o)) (the paper).
    Paper,
    /// Q + C P sqrt(N(s)) / (1 + N(s, o)) (AlphaZero's PUCT).
    Alphazero,
}

/// How rollouts pick options from the high-level policy's prior.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RolloutPick {
    /// Sample from the prior (seeded per tree).
    Sample,
    /// The option with the largest prior.
    Greedy,
}

/// How a new leaf is evaluated.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Leaf {
    /// Roll out with the high-level policy to the horizon or the end of the branch (the paper).
    Rollout,
    /// The high-level Q-function's max_o Q(s, o) (AlphaZero-style); falls back to rollouts
    /// where the prior has no Q-function.
    Value,
}

impl Named for Leaf {
    const CHOICES: &'static [Choice<Self>] = &[
        Choice {
            name: "rollout",
            aliases: &[],
            help: "roll out with the high-level policy to the horizon or the end of the branch (the paper)",
            value: Leaf::Rollout,
        },
        Choice {
            name: "value",
            aliases: &[],
            help: "the high-level Q-function's max_o Q(s, o) (AlphaZero-style); rollouts where the prior has no Q-function",
            value: Leaf::Value,
        },
    ];
}

/// Every search parameter; see `configs/planner.toml` for the defaults and their sources.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SearchConfig {
    /// Iterations per tree (the paper: 100).
    pub iterations: usize,
    /// Root-parallel trees R, merged at the root. Their diversity comes from the seeded
    /// rollouts only: a search whose leaves all get values (`leaf = "value"` with a learned
    /// prior) is deterministic, its R trees would be copies, and `Planner` runs one.
    pub trees: usize,
    /// Exploration constant C (the paper: 1).
    pub c: f64,
    pub score: Score,
    /// Progressive widening: a node gets a new child while children < c_pw N(s)^alpha.
    pub widening_c: f64,
    pub widening_alpha: f64,
    /// Search depth, s (the paper: 10 s).
    pub horizon: f32,
    /// How long an option runs during search, s (the paper's code: 1 s).
    pub option_duration: f32,
    /// Execute the plan's first option for this long, then replan, s (the paper: 1 s).
    pub replan_every: f32,
    pub rollout: RolloutPick,
    pub leaf: Leaf,
    /// Temperature of the learned prior softmax(Q / tau).
    pub prior_temperature: f32,
    /// The "Manual" prior's weight on the default option (the rest shared uniformly).
    pub manual_default_weight: f32,
    /// End the search as soon as the root's most visited option leads every other option
    /// it allows by more than the iterations left (each iteration adds one visit to one root
    /// child): the chosen option is then the one the full budget would choose, for fewer
    /// iterations. The reported visits and values are those of the iterations run. Applies
    /// where one group holds all the trees (`trees <= LANES`).
    pub stop_when_decided: bool,
    /// Replanning keeps each tree's subtree under the option just executed when the world
    /// reached exactly that node's state (the world is deterministic, so it does whenever the
    /// option ran as long as in the search), and searches until the root has `iterations`
    /// visits, counting the kept ones.
    pub reuse_tree: bool,
    pub seed: u64,
}

impl Default for SearchConfig {
    fn default() -> Self {
        crate::config::PlannerConfig::default().search
    }
}

/// The environment's answer to an expansion: the state after the option and what it cost.
#[derive(Clone, Debug)]
pub struct Expansion<S> {
    pub snapshot: S,
    /// Undiscounted reward of every tick the option ran.
    pub reward: f32,
    /// Ticks it ran.
    pub ticks: u32,
    /// Nonzero if the branch ends here (collision, violation, goal, ...).
    pub terminal: Terminal,
    /// The prior over options at the new state, and which options may start there.
    pub prior: [f32; MAX_OPTIONS],
    pub allowed: u8,
}

/// What a lane reports when the work it was given ends.
#[derive(Clone, Debug)]
pub enum Finished<S> {
    /// The expansion from [`BatchEnv::start_expansion`] ended (termination, goal or its tick limit).
    Expanded(Expansion<S>),
    /// The rollout from [`BatchEnv::start_rollout`] ended; its undiscounted return.
    RolledOut(f32),
}

/// What the search needs from the world: `lanes()` worlds stepped together, one per tree of a
/// group, each lane given its own work (an expansion, then a rollout) and advanced one batched
/// tick at a time, so no lane waits for another's longer rollout.
///
/// Work given by `start_*` takes effect at the next `tick`; a lane's results never depend on
/// what the other lanes do.
pub trait BatchEnv {
    type Snap: Clone + Send + PartialEq;
    /// Worlds stepped together (trees per group), at most `LANES`.
    fn lanes(&self) -> usize;
    /// Seconds per tick.
    fn dt(&self) -> f32;
    /// Prior and allowed options at a state, computed in lane `l` (which must have no work:
    /// its world is overwritten).
    fn evaluate(&mut self, l: usize, snapshot: &Self::Snap) -> ([f32; MAX_OPTIONS], u8);
    /// Lane `l` runs `option` from `snapshot` until the option terminates, at most `max_ticks`.
    fn start_expansion(&mut self, l: usize, snapshot: &Self::Snap, option: usize, max_ticks: u32);
    /// Lane `l`, whose expansion has just ended in a non-terminal state, follows the high-level
    /// policy from there for at most `ticks` ticks or until the branch ends.
    fn start_rollout(&mut self, l: usize, ticks: u32, pick: RolloutPick, rng: &mut Rng);
    /// The value estimate of lane `l`'s state, whose expansion has just ended, if the
    /// environment has one (`leaf = "value"`); `None` makes the search roll out instead.
    fn leaf_value(&mut self, _l: usize) -> Option<f32> {
        None
    }
    /// Drops every lane's work (the search stopped early).
    fn stop(&mut self);
    /// Drops lane `l`'s work (its search stopped early).
    fn stop_lane(&mut self, l: usize);
    /// Advances every lane with work by one tick; `done[l]` receives lane `l`'s result where
    /// its work ended. `rngs[l]` is lane `l`'s generator (rollout option picks).
    fn tick(&mut self, pick: RolloutPick, rngs: &mut [Rng], done: &mut [Option<Finished<Self::Snap>>]);
}

/// The merged result at the root.
#[derive(Clone, Debug, PartialEq)]
pub struct SearchResult {
    /// Per option: visits and value sums summed over the trees.
    pub visits: [u32; MAX_OPTIONS],
    pub value_sum: [f64; MAX_OPTIONS],
    /// The chosen option (most visits; ties: higher mean value, then lower index).
    pub best: usize,
    /// Options of the most visited path of the tree that visited `best` most.
    pub path: Vec<usize>,
    /// Which tree that was.
    pub path_tree: usize,
    /// Nodes over all trees (kept ones included).
    pub nodes: usize,
    /// Trees that continued from the last search's subtree (`SearchConfig::reuse_tree`).
    pub kept_trees: usize,
    /// World-ticks the search simulated (expansions and rollouts, every tree's lane).
    pub ticks: u64,
}

impl SearchResult {
    pub fn value(&self, o: usize) -> f64 {
        if self.visits[o] == 0 {
            f64::NEG_INFINITY
        } else {
            self.value_sum[o] / f64::from(self.visits[o])
        }
    }
}

/// What a tree's lane is doing.
#[derive(Clone, Copy, Debug)]
enum Lane {
    /// Its next iteration starts with a selection.
    Select,
    /// Running the expansion of `option` from `node`.
    Expanding(NodeId, usize),
    /// Rolling out from the new node.
    RollingOut(NodeId),
    /// Its iterations are done.
    Done,
}

/// One group's trees, environment and generators, kept between searches.
pub struct Group<E: BatchEnv> {
    pub env: E,
    pub trees: Vec<Tree<E::Snap>>,
    rngs: Vec<Rng>,
    /// Per tree (= lane): the path of the running iteration, its state, iterations left.
    paths: Vec<Vec<NodeId>>,
    lanes: Vec<Lane>,
    left: Vec<usize>,
    /// Per tree: world-ticks its lane simulated in the current search.
    ticks: Vec<u64>,
    out: Vec<Option<Finished<E::Snap>>>,
}

impl<E: BatchEnv> Group<E> {
    /// A group of `trees` trees (at most `env.lanes()`), each sized for `iterations`.
    pub fn new(env: E, trees: usize, iterations: usize, blank: &E::Snap) -> Group<E> {
        assert!(trees > 0 && trees <= env.lanes() && env.lanes() <= LANES);
        Group {
            env,
            trees: (0..trees)
                .map(|_| Tree::with_capacity(iterations + 1, blank))
                .collect(),
            rngs: vec![Rng::new(0); LANES],
            paths: (0..trees).map(|_| Vec::with_capacity(64)).collect(),
            lanes: vec![Lane::Done; trees],
            left: vec![0; trees],
            ticks: vec![0; trees],
            out: (0..LANES).map(|_| None).collect(),
        }
    }

    /// Runs `cfg.iterations` iterations on every tree from `root`; tree t of this group is
    /// global tree `first_tree + t` (its generator's stream).
    ///
    /// Each tree runs its iterations one after another in its own lane; the lanes share the
    /// batched ticks but nothing else, so a tree grows exactly as it would alone.
    ///
    /// `alone`: this group holds every tree of the search, so it may stop once the decision
    /// is made (`cfg.stop_when_decided`). `keep`: the option executed since the last search;
    /// a tree whose child for it holds exactly `root` continues from that subtree. Returns
    /// the trees that did.
    pub fn search(
        &mut self,
        cfg: &SearchConfig,
        root: &E::Snap,
        first_tree: usize,
        alone: bool,
        keep: Option<usize>,
    ) -> usize {
        let mut kept = 0;
        let mut evaluated = None;
        for t in 0..self.trees.len() {
            kept += self.begin_tree(t, cfg, root, cfg.seed, first_tree + t, keep, &mut evaluated, 0) as usize;
        }
        let stop = if alone && cfg.stop_when_decided {
            StopRule::Group
        } else {
            StopRule::Never
        };
        while self.advance(cfg, stop) {}
        kept
    }

    /// Starts a search of tree `t` alone from `root` (its lane must be done): tree `t` draws
    /// from the stream of global tree `global_tree` under `seed`, continues from its child
    /// for `keep` where that child holds exactly `root`, and otherwise starts afresh with the
    /// root's prior, computed in lane `eval_lane` unless `evaluated` already holds it.
    /// Returns whether it kept a subtree. `advance` then runs it.
    #[allow(clippy::too_many_arguments)]
    pub fn begin_tree(
        &mut self,
        t: usize,
        cfg: &SearchConfig,
        root: &E::Snap,
        seed: u64,
        global_tree: usize,
        keep: Option<usize>,
        evaluated: &mut Option<([f32; MAX_OPTIONS], u8)>,
        eval_lane: usize,
    ) -> bool {
        let tree = &mut self.trees[t];
        let c = keep.map_or(NONE, |o| tree.child[0][o]);
        let kept = c != NONE && tree.len() > c as usize && tree.snapshot[c as usize] == *root;
        if kept {
            tree.reroot(c);
        } else {
            let env = &mut self.env;
            let (prior, allowed) = *evaluated.get_or_insert_with(|| env.evaluate(eval_lane, root));
            tree.reset(root, &prior, allowed);
        }
        self.left[t] = cfg.iterations.saturating_sub(tree.visits[0] as usize);
        self.rngs[t] = Rng::for_world(seed, global_tree as u64, 0x7EE);
        self.ticks[t] = 0;
        self.lanes[t] = Lane::Select;
        kept
    }

    /// Whether tree `t`'s search (from `begin_tree`) has finished.
    pub fn tree_done(&self, t: usize) -> bool {
        matches!(self.lanes[t], Lane::Done)
    }

    /// Tree `t`'s search result alone (after it finished).
    pub fn tree_result(&self, t: usize, kept: bool) -> SearchResult {
        SearchResult {
            kept_trees: kept as usize,
            ticks: self.ticks[t],
            ..merge_trees(std::iter::once(&self.trees[t]))
        }
    }

    /// One batched tick of every tree that is searching: selections until each needs the
    /// environment, the tick, then growth and backups. Returns whether any tree still
    /// searches. A tree's search never depends on the others' (each lane is its own world).
    pub fn advance(&mut self, cfg: &SearchConfig, stop: StopRule) -> bool {
        let horizon = ticks(cfg.horizon, self.env.dt());
        let option_ticks = ticks(cfg.option_duration, self.env.dt()).max(1);
        let n = self.trees.len();
        let mut busy = false;
        for t in 0..n {
            if let Lane::Select = self.lanes[t] {
                self.lanes[t] = self.select_next(t, cfg, horizon, option_ticks);
            }
            if !matches!(self.lanes[t], Lane::Done) {
                busy = true;
                self.ticks[t] += 1;
            }
        }
        if !busy {
            return false;
        }
        self.env.tick(cfg.rollout, &mut self.rngs, &mut self.out);
        let mut completed = [false; LANES];
        for t in 0..n {
            let Some(finished) = self.out[t].take() else {
                continue;
            };
            completed[t] = true;
            self.lanes[t] = match (self.lanes[t], finished) {
                (Lane::Expanding(node, option), Finished::Expanded(e)) => {
                    self.grow(t, node, option, &e, cfg, horizon)
                }
                (Lane::RollingOut(id), Finished::RolledOut(g)) => {
                    let tree = &mut self.trees[t];
                    backup(
                        tree,
                        &self.paths[t],
                        f64::from(tree.reward[id as usize]) + f64::from(g),
                    );
                    self.left[t] -= 1;
                    Lane::Select
                }
                (lane, _) => unreachable!("lane {t} reported a result its work ({lane:?}) does not give"),
            };
        }
        match stop {
            StopRule::Never => {}
            StopRule::Group => {
                if completed.contains(&true) && self.decided() {
                    for t in 0..n {
                        self.abandon(t);
                    }
                    self.env.stop();
                    return false;
                }
            }
            StopRule::EachTree => {
                for t in 0..n {
                    if completed[t] && self.tree_decided(t) {
                        self.abandon(t);
                        self.env.stop_lane(t);
                    }
                }
            }
        }
        self.lanes.iter().any(|l| !matches!(l, Lane::Done))
    }

    /// Ends tree `t`'s search now: the iteration in flight leaves no trace (a kept subtree
    /// holds backed-up nodes only).
    fn abandon(&mut self, t: usize) {
        let tree = &mut self.trees[t];
        match self.lanes[t] {
            Lane::Expanding(node, _) => tree.retract(node, false),
            Lane::RollingOut(id) => tree.retract(tree.parent[id as usize], true),
            Lane::Select | Lane::Done => {}
        }
        self.lanes[t] = Lane::Done;
    }

    /// `decided` for tree `t` searched alone.
    fn tree_decided(&self, t: usize) -> bool {
        let tree = &self.trees[t];
        let mut visits = [0usize; MAX_OPTIONS];
        for (v, &c) in visits.iter_mut().zip(&tree.child[0]) {
            if c != NONE {
                *v += tree.visits[c as usize] as usize;
            }
        }
        decided_by(&visits, tree, self.left[t])
    }

    /// Whether the root's most visited option (over this group's trees) can no longer change:
    /// it leads every other option the root allows by more than the iterations left, in
    /// flight included. Options the root does not allow never get a visit.
    fn decided(&self) -> bool {
        let mut visits = [0usize; MAX_OPTIONS];
        for tree in &self.trees {
            for (v, &c) in visits.iter_mut().zip(&tree.child[0]) {
                if c != NONE {
                    *v += tree.visits[c as usize] as usize;
                }
            }
        }
        decided_by(&visits, &self.trees[0], self.left.iter().sum())
    }

    /// Selections of tree `t` until one needs the environment (an expansion, started in lane
    /// `t`); selections that end at a terminal node or the horizon back up at once.
    fn select_next(&mut self, t: usize, cfg: &SearchConfig, horizon: u32, option_ticks: u32) -> Lane {
        let tree = &mut self.trees[t];
        let path = &mut self.paths[t];
        while self.left[t] > 0 {
            match select(tree, cfg, horizon, path) {
                Selected::Expand(node, option) => {
                    self.env
                        .start_expansion(t, &tree.snapshot[node as usize], option, option_ticks);
                    return Lane::Expanding(node, option);
                }
                Selected::Leaf(node) => {
                    backup(tree, path, f64::from(tree.reward[node as usize]));
                    self.left[t] -= 1;
                }
            }
        }
        Lane::Done
    }

    /// Adds tree `t`'s expanded node and evaluates it: terminal or at the horizon, its reward;
    /// else a value estimate (`leaf = "value"`) or a rollout started in lane `t`.
    fn grow(
        &mut self,
        t: usize,
        node: NodeId,
        option: usize,
        e: &Expansion<E::Snap>,
        cfg: &SearchConfig,
        horizon: u32,
    ) -> Lane {
        let tree = &mut self.trees[t];
        let time = tree.ticks[node as usize] + e.ticks;
        let id = tree.push(
            node,
            option as u8,
            e.reward,
            e.terminal,
            time,
            &e.snapshot,
            &e.prior,
            e.allowed,
        );
        self.paths[t].push(id);
        let reward = f64::from(e.reward);
        let left = horizon.saturating_sub(time);
        let leaf_return = if e.terminal != 0 || left == 0 {
            Some(0.0)
        } else if cfg.leaf == Leaf::Value {
            self.env.leaf_value(t).map(f64::from)
        } else {
            None
        };
        match leaf_return {
            Some(v) => {
                backup(tree, &self.paths[t], reward + v);
                self.left[t] -= 1;
                Lane::Select
            }
            None => {
                self.env.start_rollout(t, left, cfg.rollout, &mut self.rngs[t]);
                Lane::RollingOut(id)
            }
        }
    }
}

/// When `Group::advance` ends searches early (`SearchConfig::stop_when_decided`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StopRule {
    /// Every tree runs all its iterations.
    Never,
    /// The group's trees are one search: all stop once its root decision is made.
    Group,
    /// Each tree is a search of its own (a world per lane): each stops once its decision is made.
    EachTree,
}

/// Whether the root's most visited option can no longer change: with root-child `visits`
/// (over the trees of one search, whose first tree is `root_tree`) it leads every other option
/// the root allows by more than the `remaining` iterations, in flight included. Options the
/// root does not allow never get a visit.
fn decided_by<S: Clone>(visits: &[usize; MAX_OPTIONS], root_tree: &Tree<S>, remaining: usize) -> bool {
    let allowed = &root_tree.order[0][..root_tree.n_allowed[0] as usize];
    let Some(&best) = allowed.iter().max_by_key(|&&o| visits[o as usize]) else {
        return false;
    };
    let lead = visits[best as usize];
    lead > 0
        && allowed
            .iter()
            .all(|&o| o == best || lead > visits[o as usize] + remaining)
}

fn ticks(seconds: f32, dt: f32) -> u32 {
    (seconds / dt).round().max(0.0) as u32
}

enum Selected {
    /// Run this option from this node (a new edge).
    Expand(NodeId, usize),
    /// The path ends at this node (terminal or at the horizon).
    Leaf(NodeId),
}

/// Descends from the root; `path` receives the visited nodes (root first).
fn select<S: Clone>(
    tree: &mut Tree<S>,
    cfg: &SearchConfig,
    horizon: u32,
    path: &mut Vec<NodeId>,
) -> Selected {
    path.clear();
    let mut node: NodeId = 0;
    loop {
        path.push(node);
        let n = node as usize;
        if tree.terminal[n] != 0 || tree.ticks[n] >= horizon || tree.n_allowed[n] == 0 {
            return Selected::Leaf(node);
        }
        // Progressive widening; a newly added edge is expanded at once.
        let visits = f64::from(tree.visits[n]);
        let edges = tree.n_edges[n];
        let limit = cfg.widening_c * visits.powf(cfg.widening_alpha);
        if edges < tree.n_allowed[n] && (tree.visits[n] == 0 || f64::from(edges) < limit) {
            tree.n_edges[n] = edges + 1;
            let option = tree.order[n][edges as usize] as usize;
            return Selected::Expand(node, option);
        }
        // Best edge by score; ties go to the earlier edge (higher prior).
        let mut best = (f64::NEG_INFINITY, NONE);
        for e in 0..tree.n_edges[n] as usize {
            let o = tree.order[n][e] as usize;
            let c = tree.child[n][o];
            let nc = f64::from(tree.visits[c as usize]);
            let p = f64::from(tree.prior[n][o]);
            let u = match cfg.score {
                Score::Paper => cfg.c * p / (1.0 + nc),
                Score::Alphazero => cfg.c * p * visits.sqrt() / (1.0 + nc),
            };
            let s = tree.q(c) + u;
            if s > best.0 {
                best = (s, c);
            }
        }
        node = best.1;
    }
}

/// Adds the return `g` observed below the last node of `path` to every node on it.
fn backup<S: Clone>(tree: &mut Tree<S>, path: &[NodeId], g_leaf: f64) {
    let mut g = g_leaf;
    for (i, &n) in path.iter().enumerate().rev() {
        let n = n as usize;
        tree.visits[n] += 1;
        tree.value_sum[n] += g;
        if i > 0 {
            // The parent's return adds its own incoming reward.
            g += f64::from(tree.reward[path[i - 1] as usize]);
        }
    }
}

/// Merges the roots of every group's trees (in global tree order).
pub fn merge<E: BatchEnv>(groups: &[Group<E>]) -> SearchResult {
    SearchResult {
        ticks: groups.iter().flat_map(|g| g.ticks.iter()).sum(),
        ..merge_trees(groups.iter().flat_map(|g| g.trees.iter()))
    }
}

/// Merges the roots of `trees` (global tree order) into one result.
pub fn merge_trees<'a, S: Clone + 'a>(trees: impl Iterator<Item = &'a Tree<S>> + Clone) -> SearchResult {
    let mut visits = [0u32; MAX_OPTIONS];
    let mut value_sum = [0.0f64; MAX_OPTIONS];
    let mut nodes = 0;
    for tree in trees.clone() {
        nodes += tree.len();
        for (o, &c) in tree.child[0].iter().enumerate() {
            if c != NONE {
                visits[o] += tree.visits[c as usize];
                value_sum[o] += tree.value_sum[c as usize];
            }
        }
    }
    let mean = |o: usize| {
        if visits[o] == 0 {
            f64::NEG_INFINITY
        } else {
            value_sum[o] / f64::from(visits[o])
        }
    };
    let mut best = 0;
    for o in 1..MAX_OPTIONS {
        if (visits[o], mean(o)) > (visits[best], mean(best)) {
            best = o;
        }
    }
    // The displayed path: the tree that visited `best` most (ties: lower tree index).
    let mut path_tree = 0;
    let mut most = 0;
    let mut path = Vec::new();
    for (t_global, tree) in trees.enumerate() {
        {
            let c = tree.child[0][best];
            if c != NONE && tree.visits[c as usize] > most {
                most = tree.visits[c as usize];
                path_tree = t_global;
                path = std::iter::once(c)
                    .chain({
                        let mut p = Vec::new();
                        let mut n = c;
                        while let Some(k) = tree.best_child(n) {
                            p.push(k);
                            n = k;
                        }
                        p
                    })
                    .map(|n| tree.option[n as usize] as usize)
                    .collect();
            }
        }
    }
    SearchResult {
        visits,
        value_sum,
        best,
        path,
        path_tree,
        nodes,
        kept_trees: 0,
        ticks: 0,
    }
}

/// Runs one search over all groups in parallel and merges them; `keep` as in
/// [`Group::search`].
pub fn search_groups<E>(
    groups: &mut [Group<E>],
    cfg: &SearchConfig,
    root: &E::Snap,
    keep: Option<usize>,
) -> SearchResult
where
    E: BatchEnv + Send,
    E::Snap: Sync,
{
    let mut first = Vec::with_capacity(groups.len());
    let mut t = 0;
    for g in groups.iter() {
        first.push(t);
        t += g.trees.len();
    }
    let alone = groups.len() == 1;
    let kept = groups
        .par_iter_mut()
        .zip(first.par_iter())
        .map(|(g, &first)| g.search(cfg, root, first, alone, keep))
        .sum();
    SearchResult {
        kept_trees: kept,
        ..merge(groups)
    }
}

#[cfg(test)]
mod tests;

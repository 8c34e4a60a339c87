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
mod tests {
    //! The search on small hand-built option MDPs whose answers are known by construction.
    use super::*;

    /// A decision chain: at depth d the "right" option is `best[d]` (+10), any other costs -1;
    /// option `trap` is a constraint violation (-200, terminal). Each option lasts 10 ticks,
    /// the horizon is `best.len()` options. Rollouts return 0 after `rollout_ticks` ticks.
    #[derive(Clone)]
    struct Chain {
        best: Vec<usize>,
        trap: usize,
        lanes: usize,
        prior: [f32; MAX_OPTIONS],
        allowed: u8,
        rollout_ticks: [u32; 8],
        /// Rollouts return a uniform draw from the lane's generator and last 1-20 ticks by it.
        noisy: bool,
        /// Per lane: the work (depth after it, its result) and ticks it still needs.
        work: Vec<Option<(Finished<usize>, u32)>>,
        depth: Vec<usize>,
    }

    /// State: the depth is enough; the snapshot is the depth.
    impl BatchEnv for Chain {
        type Snap = usize;
        fn lanes(&self) -> usize {
            self.lanes
        }
        fn dt(&self) -> f32 {
            0.1
        }
        fn evaluate(&mut self, _l: usize, _s: &usize) -> ([f32; MAX_OPTIONS], u8) {
            (self.prior, self.allowed)
        }
        fn start_expansion(&mut self, l: usize, snapshot: &usize, option: usize, max_ticks: u32) {
            let d = *snapshot;
            let (reward, terminal) = if option == self.trap {
                (-200.0, 3)
            } else if self.best.get(d) == Some(&option) {
                (10.0, 0)
            } else {
                (-1.0, 0)
            };
            self.depth[l] = d + 1;
            let e = Expansion {
                snapshot: d + 1,
                reward,
                ticks: max_ticks,
                terminal,
                prior: self.prior,
                allowed: self.allowed,
            };
            self.work[l] = Some((Finished::Expanded(e), max_ticks));
        }
        fn start_rollout(&mut self, l: usize, ticks: u32, _p: RolloutPick, rng: &mut Rng) {
            let (g, t) = if self.noisy {
                let u = rng.unit_f32();
                (u, 1 + (u * 20.0) as u32)
            } else {
                (0.0, self.rollout_ticks[self.depth[l] % 8])
            };
            self.work[l] = Some((Finished::RolledOut(g), t.min(ticks).max(1)));
        }
        fn leaf_value(&mut self, l: usize) -> Option<f32> {
            // A value estimate of 5 per remaining level, to tell it apart from the rollout's 0.
            Some(5.0 * (3 - self.depth[l].min(3)) as f32)
        }
        fn stop(&mut self) {
            self.work.iter_mut().for_each(|w| *w = None);
        }
        fn stop_lane(&mut self, l: usize) {
            self.work[l] = None;
        }
        fn tick(&mut self, _p: RolloutPick, _r: &mut [Rng], done: &mut [Option<Finished<usize>>]) {
            for l in 0..self.lanes {
                if let Some((_, left)) = &mut self.work[l] {
                    *left -= 1;
                    if *left == 0 {
                        done[l] = self.work[l].take().map(|(f, _)| f);
                    }
                }
            }
        }
    }

    fn cfg(iterations: usize, trees: usize) -> SearchConfig {
        SearchConfig {
            iterations,
            trees,
            horizon: 3.0,
            leaf: Leaf::Rollout,
            stop_when_decided: false,
            reuse_tree: false,
            ..SearchConfig::default()
        }
    }

    fn chain(lanes: usize) -> Chain {
        Chain {
            best: vec![2, 0, 1],
            trap: 3,
            lanes,
            prior: [0.25, 0.25, 0.25, 0.25, 0.0, 0.0, 0.0, 0.0],
            allowed: 0b1111,
            rollout_ticks: [1; 8],
            noisy: false,
            work: vec![None; lanes],
            depth: vec![0; lanes],
        }
    }

    fn run(env: Chain, c: &SearchConfig) -> (SearchResult, Vec<Group<Chain>>) {
        let lanes = env.lanes;
        let mut groups = vec![Group::new(env, lanes.min(c.trees), c.iterations, &0)];
        let r = search_groups(&mut groups, c, &0, None);
        (r, groups)
    }

    #[test]
    fn finds_the_known_best_option_sequence() {
        let c = cfg(200, 1);
        let (r, g) = run(chain(1), &c);
        assert_eq!(r.best, 2);
        assert_eq!(r.path, vec![2, 0, 1]);
        // The best leaf's return is 30 and the root child's mean approaches it.
        let tree = &g[0].trees[0];
        assert!(
            tree.q(tree.child[0][2]) > 20.0,
            "q = {}",
            tree.q(tree.child[0][2])
        );
    }

    #[test]
    fn a_violating_branch_is_terminal_with_its_penalty() {
        let c = cfg(60, 1);
        let (_, g) = run(chain(1), &c);
        let tree = &g[0].trees[0];
        let trap = tree.child[0][3];
        assert_ne!(trap, NONE, "with 60 root visits every option was tried");
        assert_eq!(tree.terminal[trap as usize], 3);
        assert_eq!(tree.reward[trap as usize], -200.0);
        assert_eq!(
            tree.n_edges[trap as usize], 0,
            "nothing expanded below a terminal node"
        );
        assert_eq!(tree.q(trap), -200.0);
    }

    #[test]
    fn widening_adds_children_at_the_right_counts() {
        // c_pw = 1, alpha = 0.5: a child is added at root visit counts 0, 2, 5, 10 (children < sqrt(N)).
        for (iterations, children) in [(1, 1), (2, 1), (3, 2), (5, 2), (6, 3), (10, 3), (11, 4), (30, 4)] {
            let c = cfg(iterations, 1);
            let (_, g) = run(chain(1), &c);
            let tree = &g[0].trees[0];
            assert_eq!(tree.n_edges[0], children, "after {iterations} iterations");
            assert_eq!(tree.visits[0] as usize, iterations);
        }
    }

    #[test]
    fn the_prior_orders_expansion() {
        // Widening adds options by decreasing prior: the root's children appear in that order.
        let mut env = chain(1);
        env.prior = [0.1, 0.2, 0.3, 0.4, 0.0, 0.0, 0.0, 0.0];
        env.trap = 9; // no trap
        let c = cfg(11, 1);
        let (_, g) = run(env, &c);
        let tree = &g[0].trees[0];
        let order: Vec<u8> = (1..tree.len())
            .filter(|&n| tree.parent[n] == 0)
            .map(|n| tree.option[n])
            .collect();
        assert_eq!(order, vec![3, 2, 1, 0]);
        // With equal values the exploration term C P / (1 + N) prefers the larger prior.
        let mut flat = chain(1);
        flat.best = vec![];
        flat.trap = 9;
        flat.prior = [0.7, 0.1, 0.1, 0.1, 0.0, 0.0, 0.0, 0.0];
        let (r, _) = run(flat, &cfg(40, 1));
        assert_eq!(r.best, 0);
    }

    #[test]
    fn value_leaves_replace_rollouts() {
        // One iteration: the root's first child (option 0, wrong at depth 0: -1) is valued
        // -1 + 5 * 2 remaining levels with `leaf = value`, -1 + 0 with rollouts.
        for (leaf, want) in [(Leaf::Value, 9.0), (Leaf::Rollout, -1.0)] {
            let c = SearchConfig { leaf, ..cfg(1, 1) };
            let (_, g) = run(chain(1), &c);
            let tree = &g[0].trees[0];
            assert_eq!(tree.len(), 2);
            assert_eq!(tree.value_sum[1], want, "{leaf:?}");
        }
    }

    #[test]
    fn value_leaf_trees_are_replicas_of_one() {
        // Valued leaves draw no random numbers, so every root-parallel tree grows the same
        // tree: R trees merge to R times one tree's statistics (why `Planner` runs one).
        let c1 = SearchConfig {
            leaf: Leaf::Value,
            ..cfg(60, 1)
        };
        let c4 = SearchConfig {
            trees: 4,
            ..c1.clone()
        };
        let (one, _) = run(chain(1), &c1);
        let (four, g) = run(chain(4), &c4);
        assert_eq!(four.best, one.best);
        assert_eq!(four.path, one.path);
        assert_eq!(four.visits, one.visits.map(|v| 4 * v));
        for t in 1..4 {
            assert_eq!(g[0].trees[t].visits, g[0].trees[0].visits);
        }
    }

    #[test]
    fn root_parallel_result_depends_on_trees_not_threads() {
        let c = cfg(50, 8);
        let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
        let two = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
        let mk = || {
            vec![
                Group::new(chain(4), 4, c.iterations, &0),
                Group::new(chain(4), 4, c.iterations, &0),
            ]
        };
        let a = one.install(|| search_groups(&mut mk(), &c, &0, None));
        let b = two.install(|| search_groups(&mut mk(), &c, &0, None));
        assert_eq!(a, b);
        assert_eq!(a.visits.iter().sum::<u32>(), 8 * 50);
    }

    #[test]
    fn a_tree_grows_the_same_in_a_group_as_alone() {
        // Rollouts of random length: the lanes of a group finish their iterations out of step,
        // yet every tree equals the tree its generator grows in a group of its own.
        let c = cfg(80, 4);
        let noisy = |lanes| Chain {
            noisy: true,
            ..chain(lanes)
        };
        let mut group = Group::new(noisy(4), 4, c.iterations, &0);
        group.search(&c, &0, 0, false, None);
        for t in 0..4 {
            let mut alone = Group::new(noisy(1), 1, c.iterations, &0);
            alone.search(&c, &0, t, false, None);
            let (a, b) = (&group.trees[t], &alone.trees[0]);
            assert_eq!(a.len(), b.len(), "tree {t}");
            assert_eq!(a.visits, b.visits, "tree {t}");
            assert_eq!(a.value_sum, b.value_sum, "tree {t}");
            assert_eq!(a.option, b.option, "tree {t}");
        }
        assert_ne!(
            group.trees[0].value_sum, group.trees[1].value_sum,
            "the trees' generators differ"
        );
    }

    #[test]
    fn stopping_when_decided_keeps_the_decision() {
        // Random rollout returns and equal priors: for every seed the early-stopped search
        // chooses what the full budget chooses, and on some seeds it stops early.
        let mut saved = 0;
        for seed in 0..40 {
            for trees in [1, 4] {
                let full = SearchConfig {
                    seed,
                    ..cfg(100, trees)
                };
                let early = SearchConfig {
                    stop_when_decided: true,
                    ..full.clone()
                };
                let noisy = || Chain {
                    noisy: true,
                    best: vec![],
                    trap: 9,
                    ..chain(trees)
                };
                let (a, _) = run(noisy(), &full);
                let (b, _) = run(noisy(), &early);
                assert_eq!(a.best, b.best, "seed {seed}, {trees} trees");
                let (na, nb) = (a.visits.iter().sum::<u32>(), b.visits.iter().sum::<u32>());
                assert!(nb <= na);
                saved += na - nb;
            }
        }
        assert!(saved > 0, "no search stopped early");
    }

    #[test]
    fn replanning_from_the_chosen_child_keeps_its_subtree() {
        let c = SearchConfig {
            reuse_tree: true,
            ..cfg(60, 4)
        };
        let mut groups = vec![Group::new(chain(4), 4, c.iterations, &0)];
        let first = search_groups(&mut groups, &c, &0, None);
        assert_eq!((first.best, first.kept_trees), (2, 0));
        let child_visits: Vec<u32> = groups[0]
            .trees
            .iter()
            .map(|t| t.visits[t.child[0][2] as usize])
            .collect();
        // The world after option 2 from depth 0 is the chain's state 1: the child's snapshot.
        let second = search_groups(&mut groups, &c, &1, Some(2));
        assert_eq!(second.kept_trees, 4);
        for (t, tree) in groups[0].trees.iter().enumerate() {
            assert!(child_visits[t] > 1);
            assert_eq!(
                tree.visits[0] as usize, c.iterations,
                "searched up to the budget, kept visits included"
            );
        }
        assert_eq!(second.best, 0, "the chain's best option at depth 1");
        // A root that is not the child's state (the world went elsewhere): fresh trees.
        let third = search_groups(&mut groups, &c, &5, Some(0));
        assert_eq!(third.kept_trees, 0);
    }
}

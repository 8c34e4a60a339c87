//! Monte Carlo tree search over options (SPEC section 10).
//!
//! - `tree`: the tree as preallocated arrays;
//! - `search`: selection (paper or AlphaZero score), progressive widening, batched expansion
//!   and rollouts, backup, root-parallel merge;
//! - `prior`: the priors P(s, o) (Manual, Uniform, learned softmax);
//! - `road`: the road world as the search environment.
//!
//! `Planner` ties them together for the road: `plan(snapshot)` runs one search.

pub mod export;
pub(crate) mod prior;
pub(crate) mod road;
pub(crate) mod search;
#[cfg(test)]
mod tests;
pub(crate) mod tree;

use std::sync::Arc;

pub use search::{BatchEnv, Expansion, Finished, Leaf, RolloutPick, Score, SearchConfig, SearchResult};
use tamp_engine::world::EngineError;
use tamp_engine::{EngineConfig, LANES, WorldSnapshot};

use crate::options::OptionSet;
use prior::PriorSource;
use road::RoadEnv;
use search::{Group, search_groups};

/// Trees a search with `cfg` and `prior` runs: `cfg.trees`, or one where every leaf gets a
/// value (then the search draws no random numbers and more trees would be copies of one).
pub fn searched_trees(cfg: &SearchConfig, prior: &dyn PriorSource) -> usize {
    if cfg.leaf == Leaf::Value && prior.has_value() {
        1
    } else {
        cfg.trees
    }
}

/// "1 tree", "8 trees".
pub fn trees_label(trees: usize) -> String {
    if trees == 1 {
        "1 tree".into()
    } else {
        format!("{trees} trees")
    }
}

/// A reusable planner: its groups (one batch of `LANES` worlds each) and trees are allocated
/// once and reused by every search.
pub struct Planner {
    pub cfg: SearchConfig,
    pub options: OptionSet,
    groups: Vec<Group<RoadEnv>>,
    /// Trees actually searched: `cfg.trees`, or 1 where valued leaves make them copies.
    trees: usize,
    /// The option the last search chose (its subtree may be kept: `cfg.reuse_tree`).
    last: Option<usize>,
}

impl Planner {
    pub fn new(
        engine: &EngineConfig,
        cfg: SearchConfig,
        options: OptionSet,
        prior: Arc<dyn PriorSource>,
        blank: &WorldSnapshot,
    ) -> Result<Planner, EngineError> {
        let option_ticks = ((cfg.option_duration / engine.time.dt).round() as u32).max(1);
        let mut groups = Vec::new();
        let trees = searched_trees(&cfg, prior.as_ref());
        let mut left = trees;
        while left > 0 {
            let n = left.min(LANES);
            let env = RoadEnv::new(engine, options.clone(), prior.clone(), n, option_ticks)?;
            groups.push(Group::new(env, n, cfg.iterations, blank));
            left -= n;
        }
        Ok(Planner {
            cfg,
            options,
            groups,
            trees,
            last: None,
        })
    }

    /// One search from `root`. With `cfg.reuse_tree`, a tree whose child for the last chosen
    /// option holds exactly `root` (the option was executed as simulated) continues from it.
    pub fn plan(&mut self, root: &WorldSnapshot) -> SearchResult {
        let keep = if self.cfg.reuse_tree { self.last } else { None };
        let r = search_groups(&mut self.groups, &self.cfg, root, keep);
        self.last = Some(r.best);
        r
    }

    /// The tree `t` (global index) of the last search.
    pub fn tree(&self, t: usize) -> &tree::Tree<WorldSnapshot> {
        let mut t = t;
        for g in &self.groups {
            if t < g.trees.len() {
                return &g.trees[t];
            }
            t -= g.trees.len();
        }
        panic!("tree index out of range")
    }

    /// Trees actually searched (see `SearchConfig::trees`).
    pub fn trees(&self) -> usize {
        self.trees
    }
}

//! The search's tests on a chain environment whose best option sequence is known.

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

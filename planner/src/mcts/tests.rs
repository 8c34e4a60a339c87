//! The road search with lazy features against the same search with eager ones.

use std::sync::Arc;

use tamp_engine::{AutoReset, EngineConfig, FEATURES, ScenarioSet, TrafficScenario, WorldBatch};

use super::prior::{PriorSource, Softmax, Uniform};
use super::{Leaf, Planner, SearchConfig, SearchResult};
use crate::options::{DrivingOption, EgoObs, OptionSet, simple::simple_set};

/// An option that says it reads the features (so the search keeps them current every tick)
/// and otherwise is the one it wraps.
struct Eager(Arc<dyn DrivingOption>);

impl DrivingOption for Eager {
    fn name(&self) -> &str {
        self.0.name()
    }
    fn letter(&self) -> char {
        self.0.letter()
    }
    fn formula(&self) -> Option<&str> {
        self.0.formula()
    }
    fn can_start(&self, obs: &EgoObs) -> bool {
        self.0.can_start(obs)
    }
    fn act(&self, obs: &EgoObs) -> [f32; 2] {
        assert_eq!(obs.features.len(), FEATURES, "an eager search sees every feature");
        self.0.act(obs)
    }
    fn goal(&self, obs: &EgoObs) -> bool {
        self.0.goal(obs)
    }
    fn has_goal(&self) -> bool {
        self.0.has_goal()
    }
}

fn eager(set: &OptionSet) -> OptionSet {
    OptionSet {
        name: set.name.clone(),
        options: set
            .options
            .iter()
            .map(|o| Arc::new(Eager(o.clone())) as Arc<dyn DrivingOption>)
            .collect(),
        default: set.default,
    }
}

/// A prior whose Q-values are a fixed mix of the features (so a stale row would change it).
fn feature_prior() -> Arc<dyn PriorSource> {
    Arc::new(Softmax {
        q: |f: &[f32], q: &mut [f32]| {
            assert_eq!(f.len(), FEATURES, "the prior reads every feature");
            for (o, q) in q.iter_mut().enumerate() {
                *q = (0..FEATURES)
                    .map(|i| f[i] * (((i * 7 + o * 3) % 11) as f32 - 5.0))
                    .sum();
            }
        },
        temperature: 1.0,
        name: "features".into(),
    })
}

/// Replanning three times from stopped-car worlds, the next root being the chosen child's
/// state as an eager batch holds it (so `reuse_tree` keeps subtrees, as in an episode, whose
/// world reaches the state the option was simulated to): every search result.
fn searches(options: OptionSet, prior: Arc<dyn PriorSource>, cfg: &SearchConfig) -> Vec<SearchResult> {
    let engine = EngineConfig::default();
    let scenario = Arc::new(TrafficScenario::new(
        ScenarioSet::default().get("stopped-car").unwrap().clone(),
    ));
    let batch = |n| WorldBatch::new(&engine, scenario.clone(), n, 11, AutoReset::Disabled).unwrap();
    let (mut worlds, mut executed) = (batch(3), batch(1));
    let mut planner = Planner::new(&engine, cfg.clone(), options, prior, &worlds.snapshot(0)).unwrap();
    let mut out = Vec::new();
    for w in 0..3 {
        let mut root = worlds.snapshot(w);
        for _ in 0..3 {
            let r = planner.plan(&root);
            let tree = planner.tree(r.path_tree);
            executed.restore(0, &tree.snapshot[tree.child[0][r.best] as usize]);
            executed.refresh_features(0);
            root = executed.snapshot(0);
            out.push(r);
        }
        worlds.step(None);
    }
    out
}

#[test]
fn lazy_features_leave_every_search_unchanged() {
    let simple = simple_set();
    assert!(
        simple.options.iter().all(|o| !o.reads_features()),
        "the Simple set is searched lazily"
    );
    let rollouts = SearchConfig {
        iterations: 40,
        trees: 8,
        reuse_tree: true,
        ..SearchConfig::default()
    };
    let valued = SearchConfig {
        leaf: Leaf::Value,
        ..rollouts.clone()
    };
    let uniform: Arc<dyn PriorSource> = Arc::new(Uniform);
    for (prior, cfg) in [
        (uniform, &rollouts),
        (feature_prior(), &rollouts),
        (feature_prior(), &valued),
    ] {
        let lazy = searches(simple.clone(), prior.clone(), cfg);
        let kept: usize = lazy.iter().map(|r| r.kept_trees).sum();
        assert!(kept > 0, "{}: no subtree was reused", prior.name());
        assert_eq!(
            lazy,
            searches(eager(&simple), prior.clone(), cfg),
            "{}",
            prior.name()
        );
    }
}

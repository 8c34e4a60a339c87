//! Option training environments: each option's base law (the actor's output at zero) on its
//! own training worlds, through the `VecEnv` adapter.

use std::sync::Arc;

use tamp::options::learned::all_specs;
use tamp::options::training::Outcome;
use tamp::train::env::OptionEnv;
use tamp_engine::{EngineConfig, FEATURES};
use tamp_learners::{Actions, StepOut, VecEnv};

/// Success / violation / collision / other counts of the first episode of `n` worlds under a
/// constant actor output `u`.
fn run(spec_name: &str, u: [f32; 2], n: usize) -> [usize; 4] {
    let cfg = EngineConfig::default();
    let spec = all_specs().into_iter().find(|s| s.name() == spec_name).unwrap();
    let mut env = OptionEnv::new(&cfg, Arc::clone(&spec), n, 7).unwrap();
    let mut out = StepOut::new(n, FEATURES);
    let mut counts = [0usize; 4];
    let mut seen = vec![false; n];
    let act: Vec<f32> = (0..n).flat_map(|_| u).collect();
    for _ in 0..700 {
        env.step(Actions::Continuous(&act), &mut out);
        for (w, seen) in seen.iter_mut().enumerate() {
            if !*seen && env.finished[w] > 0 {
                *seen = true;
                let k = match env.last_outcome[w].unwrap() {
                    Outcome::Success => 0,
                    Outcome::Violation => 1,
                    Outcome::Collision => 2,
                    Outcome::Other => 3,
                };
                counts[k] += 1;
            }
        }
        if seen.iter().all(|s| *s) {
            break;
        }
    }
    counts
}

#[test]
fn base_laws_solve_most_training_worlds() {
    for spec in all_specs() {
        let c = run(spec.name(), [0.0, 0.0], 64);
        eprintln!(
            "{:<8} base law: success/violation/collision/other {c:?}",
            spec.name()
        );
        assert!(c[0] >= 40, "{}: {c:?}", spec.name());
    }
}

#[test]
fn full_throttle_fails_the_stop_worlds() {
    // Must be able to fail: driving through the stop sign is a violation.
    let c = run("Stop", [2.0, 0.0], 32);
    assert!(c[0] < 8, "{c:?}");
}

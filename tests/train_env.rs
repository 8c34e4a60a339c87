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

/// A training start spread moves the ego off its lane centre and the road direction, within
/// its bounds, and leaves every other vehicle where the option's own generator put it.
#[test]
fn start_spread_moves_only_the_ego() {
    use tamp::options::training::{Control, Controlled, OptionSpec, StartSpread};
    use tamp_engine::WorldSpec;
    use tamp_engine::layout::Layout;
    use tamp_engine::rng::Rng;
    let cfg = EngineConfig::default();
    let layout = Layout::new(&cfg);
    let spread = StartSpread {
        lateral: 0.75,
        heading: 0.15,
    };
    assert!(
        StartSpread {
            lateral: f32::NAN,
            heading: 0.0
        }
        .validate()
        .is_err()
    );
    assert!(
        StartSpread {
            lateral: 0.0,
            heading: 2.0
        }
        .validate()
        .is_err()
    );
    for spec in all_specs() {
        let plain = Controlled::new(spec.clone(), Control::Pure);
        let mut spread_spec = Controlled::new(spec.clone(), Control::Pure);
        spread_spec.spread = spread;
        let (g0, g1) = (plain.generator(), spread_spec.generator());
        let (mut moved, mut a, mut b) = (0, WorldSpec::default(), WorldSpec::default());
        for w in 0..50 {
            g0.generate(&cfg, &layout, &mut Rng::for_world(3, w, 0), &mut a);
            g1.generate(&cfg, &layout, &mut Rng::for_world(3, w, 0), &mut b);
            let (e0, e1) = (*a.ego().unwrap(), *b.ego().unwrap());
            let (dy, dth) = (
                e1.lat_offset - e0.lat_offset,
                e1.heading_offset - e0.heading_offset,
            );
            assert!(
                dy.abs() <= 0.75 && dth.abs() <= 0.15,
                "{}: {dy} {dth}",
                spec.name()
            );
            assert_eq!((e1.s, e1.v, e1.lane), (e0.s, e0.v, e0.lane));
            moved += usize::from(dy != 0.0 && dth != 0.0);
            let others = |s: &WorldSpec| s.iter().skip(1).map(|(_, v)| *v).collect::<Vec<_>>();
            assert_eq!(others(&a), others(&b), "{}", spec.name());
        }
        assert!(moved > 40, "{}: moved {moved} of 50", spec.name());
    }
}

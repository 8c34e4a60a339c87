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

/// A training start spread moves the ego off its lane centre and the road direction and turns
/// its wheel, within its bounds, and leaves every other vehicle where the option's own
/// generator put it.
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
        steering: 0.4,
    };
    assert!(
        StartSpread {
            lateral: f32::NAN,
            ..StartSpread::default()
        }
        .validate()
        .is_err()
    );
    assert!(
        StartSpread {
            heading: 2.0,
            ..StartSpread::default()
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
            let (dy, dth, dpsi) = (
                e1.lat_offset - e0.lat_offset,
                e1.heading_offset - e0.heading_offset,
                e1.steering - e0.steering,
            );
            assert!(
                dy.abs() <= 0.75 && dth.abs() <= 0.15 && dpsi.abs() <= 0.4,
                "{}: {dy} {dth} {dpsi}",
                spec.name()
            );
            assert_eq!((e1.s, e1.v, e1.lane), (e0.s, e0.v, e0.lane));
            moved += usize::from(dy != 0.0 && dth != 0.0 && dpsi != 0.0);
            let others = |s: &WorldSpec| s.iter().skip(1).map(|(_, v)| *v).collect::<Vec<_>>();
            assert_eq!(others(&a), others(&b), "{}", spec.name());
        }
        assert!(moved > 40, "{}: moved {moved} of 50", spec.name());
    }
}

/// The high-level env's transitions of worlds 0..3 over `steps` steps in a batch of `n`:
/// world 0 picks Stop (whose goal, stopped in the stop region, ends it early, and at once
/// when it is chosen again while stopped), worlds 1 and 2 option `(w + t) % 8` at step t,
/// the others `(extra + t) % 8`.
fn high_level_rows(n: usize, steps: usize, extra: u32) -> Vec<Vec<u32>> {
    use tamp::options::learned::{learned_set, pretrained_dir};
    use tamp::train::env::HighLevelEnv;
    use tamp::train::full_task_generator;
    let cfg = EngineConfig::default();
    let mut env = HighLevelEnv::new(
        &cfg,
        learned_set(&pretrained_dir()).unwrap(),
        full_task_generator(),
        n,
        3,
        10,
    )
    .unwrap();
    let mut out = StepOut::new(n, FEATURES);
    let mut obs = vec![0.0; n * FEATURES];
    env.reset(3, &mut obs);
    let mut rows = vec![Vec::new(); n.min(3)];
    for t in 0..steps {
        let a: Vec<u32> = (0..n as u32)
            .map(|w| match w {
                0 => 3,
                1 | 2 => (w + t as u32) % 8,
                _ => (extra + t as u32) % 8,
            })
            .collect();
        env.step(Actions::Discrete(&a), &mut out);
        for (w, row) in rows.iter_mut().enumerate() {
            row.extend(
                out.obs[w * FEATURES..(w + 1) * FEATURES]
                    .iter()
                    .map(|x| x.to_bits()),
            );
            row.extend([out.reward[w].to_bits(), out.duration[w].to_bits()]);
            row.extend([u32::from(out.terminated[w]), u32::from(out.truncated[w])]);
        }
    }
    rows
}

#[test]
fn high_level_worlds_do_not_depend_on_the_rest_of_the_batch() {
    // An option that reaches its goal early must not drive on while the batch's other worlds
    // finish theirs, and an episode that ended mid-option must still read as terminated.
    let alone = high_level_rows(1, 60, 0);
    for (n, extra) in [(3, 0), (6, 1), (6, 5)] {
        let rows = high_level_rows(n, 60, extra);
        assert_eq!(
            alone[0], rows[0],
            "world 0 in a batch of {n}, extra worlds choosing {extra}"
        );
    }
    let short = alone[0]
        .chunks(FEATURES + 4)
        .filter(|c| f32::from_bits(c[FEATURES + 1]) < 10.0)
        .count();
    assert!(short > 5, "Stop ended before its 10 ticks in {short} steps");
}

#[test]
fn option_env_reset_modes_agree() {
    use tamp_engine::AutoReset;
    let cfg = EngineConfig::default();
    let spec = all_specs().into_iter().find(|s| s.name() == "Stop").unwrap();
    let n = 8;
    let make = |mode| {
        OptionEnv::new(&cfg, Arc::clone(&spec), n, 9)
            .unwrap()
            .with_auto_reset(mode)
    };
    let (mut same, mut next) = (make(AutoReset::SameStep), make(AutoReset::NextStep));
    let (mut o1, mut o2) = (StepOut::new(n, FEATURES), StepOut::new(n, FEATURES));
    let act = vec![0.5f32; 2 * n];
    let mut checked = 0;
    for _ in 0..400 {
        same.step(Actions::Continuous(&act), &mut o1);
        next.step(Actions::Continuous(&act), &mut o2);
        for w in 0..n {
            if o2.duration[w] == 0.0 {
                // NextStep's reset step: reward 0, no ending (its action ignored).
                assert_eq!(o2.reward[w], 0.0);
                assert!(!o2.terminated[w] && !o2.truncated[w]);
                checked += 1;
            }
        }
        let ended: Vec<usize> = (0..n).filter(|&w| o1.terminated[w] || o1.truncated[w]).collect();
        for &w in &ended {
            let row = w * FEATURES..(w + 1) * FEATURES;
            assert_eq!(
                o1.final_obs[row.clone()],
                o2.obs[row.clone()],
                "NextStep shows the terminal obs"
            );
            assert_eq!(o1.reward[w], o2.reward[w]);
        }
        if checked > 0 && !ended.is_empty() {
            break;
        }
    }
    assert!(checked > 0, "some episode ended and was reset");
}

/// An actor whose every output is the constant `t` in tanh units (zero weights; the bias
/// `atanh(t)`), mapped to the ego's control bounds.
fn constant_actor(t: [f32; 2]) -> tamp_learners::Mlp {
    let cfg = EngineConfig::default();
    let mut rng = tamp_learners::Rng::new(1);
    let mut m =
        tamp_learners::Mlp::new_random(&[FEATURES, 4, 2], tamp_learners::OutputActivation::Tanh, &mut rng);
    for l in &mut m.layers {
        l.weight.fill(0.0);
        l.bias.fill(0.0);
    }
    let last = m.layers.last_mut().unwrap();
    last.bias = t.iter().map(|x| x.atanh()).collect();
    let v = &cfg.vehicle;
    m.set_bounds(&[v.accel_min, -v.psi_dot_max], &[v.accel_max, v.psi_dot_max]);
    m
}

/// `Rates::wound` counts the episodes in which the ego stood with its wheel turned: Wait's
/// ego starts stopped at the line, so braking while turning at half the steering rate winds the
/// wheel to `psi_max` within a second in every world, and braking straight never does; nor does
/// driving on while turning (Default's worlds start at speed).
#[test]
fn wound_steering_is_counted_where_the_ego_stands() {
    let cfg = EngineConfig::default();
    let spec = |name: &str| -> Arc<dyn tamp::options::training::OptionSpec> {
        let s = all_specs().into_iter().find(|s| s.name() == name).unwrap();
        Arc::new(tamp::options::training::Controlled::new(
            s,
            tamp::options::training::Control::Pure,
        ))
    };
    let wait = |t| tamp::train::eval_option(&cfg, spec("Wait"), &constant_actor(t), 24).unwrap();
    let turning = wait([-0.99, 0.5]);
    assert_eq!((turning.worlds, turning.wound), (24, 24), "{turning:?}");
    let straight = wait([-0.99, 0.0]);
    assert_eq!((straight.worlds, straight.wound), (24, 0), "{straight:?}");
    let driving = tamp::train::eval_option(&cfg, spec("Default"), &constant_actor([0.0, 0.5]), 24).unwrap();
    assert_eq!(driving.wound, 0, "{driving:?}");
}

/// Wait starts where the options before it leave the ego: standing in the stop region with
/// its footprint short of the box, anywhere from the region's start to the box (SPEC 1, 6),
/// not only at the stop point. Read through the engine's own predicates and geometry.
#[test]
fn wait_starts_anywhere_in_the_stop_region_short_of_the_box() {
    use tamp_engine::{AutoReset, Predicate, WorldBatch};
    let cfg = EngineConfig::default();
    let spec = all_specs().into_iter().find(|s| s.name() == "Wait").unwrap();
    let n = 256;
    let batch = WorldBatch::new(&cfg, spec.generator(), n, 11, AutoReset::Disabled).unwrap();
    let layout = tamp_engine::layout::Layout::new(&cfg);
    let half = 0.5 * cfg.vehicle.length;
    let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
    for w in 0..n {
        let ego = batch.vehicle(w, 0).unwrap();
        assert_eq!(ego.v, 0.0, "world {w}");
        assert!(
            ego.holds(Predicate::HasStoppedInStopRegion),
            "world {w}: cx {}",
            ego.cx
        );
        assert!(!ego.holds(Predicate::InIntersection), "world {w}: cx {}", ego.cx);
        assert!(
            ego.cx + half <= layout.box_x[0] + 1e-4,
            "world {w}: cx {}",
            ego.cx
        );
        lo = lo.min(ego.cx);
        hi = hi.max(ego.cx);
    }
    let [r0, _] = layout.stop_region[0];
    // Spread over the region: within 0.1 m of both ends, so also well away from the stop point.
    assert!(
        lo < r0 + 0.1 && hi > layout.box_x[0] - half - 0.1,
        "ego centres in [{lo}, {hi}]"
    );
}

/// Wait may start again while the ego crosses the box after its stop, so a replan every second
/// can keep it running to its goal; never before the stop, nor at or past its goal.
#[test]
fn wait_may_continue_through_the_box_after_the_stop() {
    use tamp::options::EgoObs;
    use tamp_engine::layout::Road;
    use tamp_engine::{AutoReset, Kind, Predicate, VehicleSpec, WorldBatch, WorldSpec};
    let cfg = EngineConfig::default();
    let wait = all_specs().into_iter().find(|s| s.name() == "Wait").unwrap();
    let mut batch = WorldBatch::new(&cfg, wait.generator(), 1, 3, AutoReset::Disabled).unwrap();
    let mut can_start = |x: f32, stopped: bool| {
        let mut ego = VehicleSpec::new(Kind::Ego, Road::Main, 0, x, 3.0);
        ego.stopped_for = stopped.then_some(2.0);
        let mut spec = WorldSpec::default();
        spec.set_ego(ego);
        batch.load_world(0, &spec);
        let obs = EgoObs::of(&batch, 0);
        let in_box = obs.ego.holds(Predicate::InIntersection);
        (wait.can_start(&obs), in_box)
    };
    assert_eq!(can_start(42.5, true), (true, false), "stopped in the region");
    assert_eq!(
        can_start(47.0, true),
        (true, true),
        "crossing the box after the stop"
    );
    assert_eq!(can_start(47.0, false), (false, true), "in the box without a stop");
    assert_eq!(
        can_start(42.5, false),
        (false, false),
        "in the region before the stop"
    );
    // Centre past the box, footprint still on it: the goal holds, so Wait may not start.
    assert_eq!(can_start(52.0, true), (false, true), "at its goal");
    assert_eq!(can_start(60.0, true), (false, false), "past the box");
}

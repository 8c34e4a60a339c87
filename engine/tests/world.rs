//! The road world against independent references: closed-form kinematics, hand-computed
//! predicate tables, the traffic rules as invariants, and determinism.

use std::sync::Arc;

use tamp_engine::layout::{Road, obb_overlap};
use tamp_engine::scenario::{Kind, VehicleSpec, WorldSpec};
use tamp_engine::world::VehicleView;
use tamp_engine::{
    AutoReset, EngineConfig, FEATURES, Predicate as P, Reason, ScenarioSet, TrafficScenario, WorldBatch,
};

fn scenario(name: &str) -> Arc<TrafficScenario> {
    Arc::new(TrafficScenario::new(
        ScenarioSet::default().get(name).unwrap().clone(),
    ))
}

fn batch(name: &str, n: usize, seed: u64, mode: AutoReset) -> WorldBatch {
    WorldBatch::new(&EngineConfig::default(), scenario(name), n, seed, mode).unwrap()
}

/// A one-world batch holding exactly `spec`.
fn placed(cfg: &EngineConfig, spec: &WorldSpec) -> WorldBatch {
    let mut b = WorldBatch::new(cfg, scenario("no-stopped-car"), 1, 0, AutoReset::Disabled).unwrap();
    b.load_world(0, spec);
    b
}

fn ego_at(x: f32, lane: u8, v: f32) -> VehicleSpec {
    VehicleSpec::new(Kind::Ego, Road::Main, lane, x, v)
}

fn spec_of(ego: VehicleSpec, others: &[VehicleSpec]) -> WorldSpec {
    let mut s = WorldSpec::default();
    s.set_ego(ego);
    for o in others {
        assert!(s.push(*o));
    }
    s
}

/// Controls that hold the ego still (it starts at v = 0 in these tests).
const HOLD: [[f32; 2]; 1] = [[-2.0, 0.0]];

#[test]
fn constant_controls_follow_the_closed_form_arc() {
    // With a small step the Euler world must match the bicycle model's circle.
    let mut cfg = EngineConfig::default();
    cfg.time.dt = 0.0005;
    let mut b = placed(&cfg, &spec_of(ego_at(5.0, 0, 8.0), &[]));
    // Steer to psi = 0.05 rad at 1 rad/s, then hold the wheel and the speed.
    for _ in 0..100 {
        b.step(Some(&[[0.0, 1.0]]));
    }
    let start = b.vehicle(0, 0).unwrap();
    assert!((start.psi - 0.05).abs() < 1e-5);
    let end = hold_and_check_arc(&cfg, &mut b, 0.8);
    assert!((end.v - 8.0).abs() < 1e-5);
    assert_eq!(b.status(0).reason, Reason::Running);
}

/// Holds the wheel and the speed of world 0's ego for `t` s and checks it drove the bicycle
/// model's circle from where it was (position within 5 mm, heading within 1 mrad); returns
/// its end state.
fn hold_and_check_arc(cfg: &EngineConfig, b: &mut WorldBatch, t: f64) -> VehicleView {
    let start = b.vehicle(0, 0).unwrap();
    let n = (t / cfg.time.dt as f64).round() as usize;
    for _ in 0..n {
        b.step(Some(&[[0.0, 0.0]]));
    }
    let end = b.vehicle(0, 0).unwrap();
    let (v, th0, l) = (start.v as f64, start.theta as f64, cfg.vehicle.wheelbase as f64);
    let k = (start.psi as f64).tan() / l;
    let th = th0 + v * k * t;
    let ex = start.px as f64 + (th.sin() - th0.sin()) / k;
    let ey = start.py as f64 - (th.cos() - th0.cos()) / k;
    let err = ((end.px as f64 - ex).powi(2) + (end.py as f64 - ey).powi(2)).sqrt();
    assert!(err < 5e-3, "position error {err} m");
    assert!((end.theta as f64 - th).abs() < 1e-3);
    end
}

#[test]
fn a_world_spawned_with_the_wheel_turned_follows_the_arc_from_its_first_tick() {
    // The spawn's steering angle must reach the dynamics (and the cached tan(psi)) at once:
    // the same closed-form circle, held from tick 0, and a steering beyond the bound spawns
    // at the bound.
    let mut cfg = EngineConfig::default();
    cfg.time.dt = 0.0005;
    let ego = VehicleSpec {
        steering: 0.05,
        ..ego_at(5.0, 0, 8.0)
    };
    let mut b = placed(&cfg, &spec_of(ego, &[]));
    assert_eq!(b.vehicle(0, 0).unwrap().psi, 0.05);
    hold_and_check_arc(&cfg, &mut b, 0.8);
    let wound = VehicleSpec {
        steering: -2.0,
        ..ego_at(5.0, 0, 0.0)
    };
    let b = placed(&EngineConfig::default(), &spec_of(wound, &[]));
    assert_eq!(
        b.vehicle(0, 0).unwrap().psi,
        -EngineConfig::default().vehicle.psi_max
    );
}

/// SPEC 8's features of a hand-placed world one tick after its start, from its vehicles'
/// states and the formulas: the ego block, each neighbour's block where `features` puts its
/// role, all zeros for the roles nobody fills, and every predicate column the bit of that
/// vehicle's mask. The ego starts with its wheel turned and gets a nonzero control, so that
/// no two ego features share a value.
#[test]
fn features_of_a_hand_placed_world_follow_the_spec() {
    use tamp_engine::features::{EGO, NEIGHBOUR, PREDICATES, neighbour_offset};
    let cfg = EngineConfig::default();
    let mut ego = ego_at(5.0, 1, 8.0);
    ego.steering = 0.1;
    let ahead = VehicleSpec::new(Kind::Traffic, Road::Main, 1, 19.0, 5.0);
    let other_behind = VehicleSpec::new(Kind::Traffic, Road::Main, 0, 0.0, 7.0);
    let mut b = placed(&cfg, &spec_of(ego, &[ahead, other_behind]));
    b.step(Some(&[[1.5, 0.4]]));
    assert_eq!(b.status(0).reason, Reason::Running);
    let f = &b.features()[..FEATURES];
    let p = b.params();
    let lay = &p.layout;
    let h = |d: f32| {
        let m = (1.0 - d.abs() / p.horizon).max(0.0);
        if d < 0.0 {
            -m
        } else if d > 0.0 {
            m
        } else {
            1.0
        }
    };
    let close = |got: f32, want: f32, what: &str| {
        assert!((got - want).abs() <= 1e-5, "{what}: {got} against {want}");
    };
    let bits = |mask: u32, at: usize, who: &str| {
        for (k, pred) in P::FEATURE_BLOCK.iter().enumerate() {
            let want = if pred.holds(mask) { 1.0 } else { 0.0 };
            close(f[at + k], want, &format!("{who}'s {}", pred.name()));
        }
    };
    let a_scale = p.accel_max.max(-p.accel_min);
    let e = b.vehicle(0, 0).unwrap();
    let centre = lay.lane_centre_lat(Road::Main, 1);
    let want = [
        e.v / p.v_max,
        // SPEC 7: the limit, or the braking curve to the stop point where that is lower.
        (2.0 * p.idm_b * (lay.stop_point[0] - e.cx))
            .sqrt()
            .min(p.speed_limit)
            / p.v_max,
        (e.cy - centre) / (1.5 * lay.lane_width),
        e.psi / p.psi_max,
        e.v * e.psi.tan() / p.wheelbase / p.max_yaw_rate,
        e.theta / std::f32::consts::PI,
        1.0,
        (e.cy - centre) / (0.5 * lay.lane_width),
        e.acc / a_scale,
        e.steer_rate / p.psi_dot_max,
    ];
    for (k, w) in want.into_iter().enumerate() {
        close(f[k], w, &format!("ego feature {k}"));
    }
    // A swap of any two of these columns would go unseen if two values were equal.
    let moving = [0, 1, 3, 4, 5, 6, 8, 9].map(|k| f[k]);
    for (i, x) in moving.iter().enumerate() {
        assert!(
            moving[..i].iter().all(|y| y != x),
            "ego features {moving:?} distinct"
        );
    }
    bits(e.mask, EGO, "the ego");
    let views: Vec<VehicleView> = b.vehicles(0).filter(|v| v.slot != 0).collect();
    // Roles: 0 ahead, 1 behind, 2 other lane ahead, 3 other lane behind, 4 and 5 cross road.
    for (role, who) in [(0, &views[0]), (3, &views[1])] {
        let o = neighbour_offset(role);
        close(f[o], h(e.cx - who.cx), "dx");
        close(f[o + 1], h(e.cy - who.cy), "dy");
        close(f[o + 2], who.v / p.v_max, "v");
        close(f[o + 3], who.acc / a_scale, "a");
        close(f[o + 4], 0.0, "waited");
        bits(who.mask, o + 5, &format!("role {role}"));
    }
    assert!(
        f[neighbour_offset(0)] < 0.0 && f[neighbour_offset(3)] > 0.0,
        "ahead and behind signs"
    );
    for role in [1, 2, 4, 5] {
        let o = neighbour_offset(role);
        assert!(
            f[o..o + NEIGHBOUR].iter().all(|&x| x == 0.0),
            "role {role} is absent"
        );
    }
    assert_eq!(EGO + PREDICATES, neighbour_offset(0));
}

#[test]
fn hand_computed_predicate_table() {
    let cfg = EngineConfig::default();
    // Ego stopped mid stop region, lane 0; a cross-road car inside the intersection box;
    // a fast car on the main road's other lane far behind; a car past the intersection.
    let ego = ego_at(42.5, 0, 0.0);
    let crossing = VehicleSpec::new(Kind::Traffic, Road::Cross, 0, 3.0, 5.0);
    let speeding = VehicleSpec::new(Kind::Traffic, Road::Main, 1, 10.0, 12.0);
    let waiting = VehicleSpec {
        stopped_for: Some(2.0),
        ..VehicleSpec::new(Kind::Traffic, Road::Cross, 1, -2.5, 0.0)
    };
    let b = placed(&cfg, &spec_of(ego, &[crossing, speeding, waiting]));
    let m = |k: usize| b.vehicle(0, k).unwrap().mask;
    let bits = |ps: &[P]| ps.iter().fold(0u32, |a, p| a | p.bit());
    // Ego: in its region, stopped there (v = 0), on route, box occupied by another car, and
    // no priority: the waiting cross car stopped 2 s earlier. Both lane predicates: the
    // reference lane is lane 0 (in it); not inside lane 1.
    assert_eq!(
        m(0),
        bits(&[
            P::InStopRegion,
            P::HasEnteredStopRegion,
            P::HasStoppedInStopRegion,
            P::OnRoute,
            P::InInitialLane
        ])
    );
    // Crossing car: in the box, not in its stop region; the box is "clear" for it (no other
    // vehicle inside).
    assert_eq!(
        m(1),
        bits(&[
            P::NotInStopRegion,
            P::InIntersection,
            P::OnRoute,
            P::IntersectionIsClear
        ])
    );
    // Speeding car: over the limit, far from everything.
    assert_eq!(m(2), bits(&[P::NotInStopRegion, P::OverSpeedLimit, P::OnRoute]));
    // Waiting cross car: stopped earliest, so it has priority (box not clear for it).
    assert_eq!(
        m(3),
        bits(&[
            P::InStopRegion,
            P::HasEnteredStopRegion,
            P::HasStoppedInStopRegion,
            P::OnRoute,
            P::HigherPriority
        ])
    );
}

#[test]
fn ego_lane_predicates_track_a_lane_change() {
    let cfg = EngineConfig::default();
    let mut spec = spec_of(ego_at(5.0, 0, 8.0), &[]);
    spec.reference_lane = 0;
    let mut b = placed(&cfg, &spec);
    let ego = |b: &WorldBatch| b.vehicle(0, 0).unwrap();
    assert!(ego(&b).holds(P::InInitialLane) && !ego(&b).holds(P::InTargetLane));
    // Move fully into lane 1 by hand-placing it there (same reference lane).
    let mut spec1 = spec_of(
        VehicleSpec {
            lat_offset: 3.0,
            ..ego_at(5.0, 0, 8.0)
        },
        &[],
    );
    spec1.reference_lane = 0;
    b.load_world(0, &spec1);
    assert!(!ego(&b).holds(P::InInitialLane) && ego(&b).holds(P::InTargetLane));
    // Straddling the lane line: in neither.
    let mut spec2 = spec_of(
        VehicleSpec {
            lat_offset: 1.6,
            ..ego_at(5.0, 0, 8.0)
        },
        &[],
    );
    spec2.reference_lane = 0;
    b.load_world(0, &spec2);
    assert!(!ego(&b).holds(P::InInitialLane) && !ego(&b).holds(P::InTargetLane));
}

#[test]
fn follower_settles_at_the_minimum_gap() {
    let cfg = EngineConfig::default();
    // Past the intersection, so no stop sign interferes: a parked car and a follower.
    // Spawned with the feasible gap of the spawn rule: braking distance at 2 m/s^2 + 6 m.
    let parked = VehicleSpec::new(Kind::Parked, Road::Main, 0, 84.0, 0.0);
    let follower = VehicleSpec::new(Kind::Traffic, Road::Main, 0, 54.0, 8.0);
    let mut b = placed(&cfg, &spec_of(ego_at(2.0, 1, 0.0), &[parked, follower]));
    for _ in 0..400 {
        b.step(Some(&HOLD));
    }
    let (p, f) = (b.vehicle(0, 1).unwrap(), b.vehicle(0, 2).unwrap());
    let gap = p.cx - f.cx - cfg.vehicle.length;
    assert!((gap - cfg.traffic.min_gap).abs() < 0.05, "gap {gap}");
    assert!(f.v < 0.01);
}

#[test]
fn lone_actors_stop_halfway_through_their_stop_region_then_cross() {
    let cfg = EngineConfig::default();
    for road in [Road::Main, Road::Cross] {
        let s0 = if road == Road::Main { 8.0 } else { -38.0 };
        let d = if road == Road::Main { 42.5 - s0 } else { -2.5 - s0 };
        let v0 = tamp_engine::scenario::reference_speed(&cfg, d);
        let car = VehicleSpec::new(Kind::Traffic, road, 0, s0, v0);
        // The ego waits far behind in the other lane so it never interferes.
        let mut b = placed(&cfg, &spec_of(ego_at(0.0, 1, 0.0), &[car]));
        let mut stopped_at = None;
        let mut crossed = false;
        for _ in 0..599 {
            b.step(Some(&HOLD));
            let Some(c) = b.vehicle(0, 1) else { break };
            if stopped_at.is_none() && c.holds(P::HasStoppedInStopRegion) {
                let along = if road == Road::Main { c.cx } else { c.cy };
                stopped_at = Some((along, c.v));
            }
            crossed |= c.holds(P::InIntersection);
        }
        let (along, v) = stopped_at.expect("the actor stopped");
        let mid = if road == Road::Main { 42.5 } else { -2.5 };
        assert!(
            (along - mid).abs() < 0.3,
            "{road:?}: stopped at {along}, region middle {mid}"
        );
        assert!(v <= cfg.vehicle.stop_speed);
        assert!(crossed, "{road:?}: it went on through the intersection");
        assert!(b.vehicle(0, 1).is_none(), "{road:?}: and left the section");
    }
}

/// Independent check of the traffic rules over a trajectory of one world.
#[derive(Default)]
struct RuleLog {
    /// Slot -> first tick seen in the box, with its stop tick then.
    entries: Vec<(usize, i64, i32)>,
}

fn footprint_overlap(a: &VehicleView, b: &VehicleView, cfg: &EngineConfig) -> bool {
    let (hl, hw) = (cfg.vehicle.length / 2.0, cfg.vehicle.width / 2.0);
    obb_overlap(
        a.cx,
        a.cy,
        a.theta.cos(),
        a.theta.sin(),
        b.cx,
        b.cy,
        b.theta.cos(),
        b.theta.sin(),
        hl,
        hw,
    )
}

#[test]
fn traffic_rules_hold_over_ten_thousand_random_worlds() {
    let cfg = EngineConfig::default();
    let n = 10_000;
    for env in ["no-stopped-car", "stopped-car"] {
        let mut b = batch(env, n, 2024, AutoReset::Disabled);
        let mut logs: Vec<RuleLog> = (0..n).map(|_| RuleLog::default()).collect();
        let mut in_box_before = vec![[false; 8]; n];
        let mut outcomes = [0usize; 6];
        for tick in 0..600i64 {
            b.step(None);
            let f = b.features();
            assert!(
                f.iter().all(|x| (-1.0..=1.0).contains(x)),
                "{env}: feature outside [-1, 1]"
            );
            for w in 0..n {
                if b.status(w).done && b.reasons()[w] == Reason::Running {
                    continue; // frozen since an earlier step
                }
                let vs: Vec<VehicleView> = b.vehicles(w).collect();
                let mut roads_in_box = [false; 2];
                for v in &vs {
                    let inside = v.holds(P::InIntersection);
                    if inside {
                        roads_in_box[v.road as usize] = true;
                        if !in_box_before[w][v.slot] {
                            assert!(
                                v.holds(P::HasStoppedInStopRegion),
                                "{env} world {w}: slot {} entered the box without stopping",
                                v.slot
                            );
                            logs[w].entries.push((v.slot, tick, v.stop_tick.unwrap()));
                        }
                    }
                    in_box_before[w][v.slot] = inside;
                }
                assert!(
                    !(roads_in_box[0] && roads_in_box[1]),
                    "{env} world {w} tick {tick}: vehicles of both roads in the intersection"
                );
                for (i, a) in vs.iter().enumerate() {
                    for c in &vs[i + 1..] {
                        let exempt = (a.kind == Kind::Ego && c.kind == Kind::Parked)
                            || (c.kind == Kind::Ego && a.kind == Kind::Parked);
                        if !exempt {
                            assert!(
                                !footprint_overlap(a, c, &cfg),
                                "{env} world {w} tick {tick}: slots {} and {} collide",
                                a.slot,
                                c.slot
                            );
                        }
                    }
                }
            }
            for w in 0..n {
                outcomes[b.reasons()[w] as usize] += 1;
            }
        }
        // First come, first served: box entries in the order of the stops (ties: lower slot).
        for (w, log) in logs.iter().enumerate() {
            let mut by_stop = log.entries.clone();
            by_stop.sort_by_key(|&(slot, _, stop)| (stop, slot));
            let order: Vec<usize> = log.entries.iter().map(|e| e.0).collect();
            let want: Vec<usize> = by_stop.iter().map(|e| e.0).collect();
            assert_eq!(order, want, "{env} world {w}: entries {:?}", log.entries);
        }
        eprintln!(
            "{env}: outcomes by reason (running, goal, collision, violation, off-road, timeout) {outcomes:?}"
        );
        let ended = outcomes[1..].iter().sum::<usize>();
        assert_eq!(ended, n, "{env}: every world ends within 60 s");
        if env == "no-stopped-car" {
            assert_eq!(
                outcomes[Reason::Goal as usize],
                n,
                "{env}: the manual ego always finishes"
            );
        } else {
            // The paper's manual policy "will usually come to a safe stop behind" the stopped
            // car: 19 of its 100 worlds collided (SPEC 3). The placement is calibrated to that
            // (ARCHITECTURE.md, departures); the rest stop behind it and wait (timeouts).
            let rate = outcomes[Reason::Collision as usize] as f64 / n as f64;
            eprintln!(
                "{env}: manual ego collides with the stopped car in {:.1}% of {n} worlds (paper 19%)",
                100.0 * rate
            );
            assert!(
                (0.12..=0.28).contains(&rate),
                "{env}: manual collision rate {rate}"
            );
            assert_eq!(
                outcomes[Reason::Violation as usize] + outcomes[Reason::OffRoad as usize],
                0,
                "{env}: the manual ego never breaks a rule nor leaves the road"
            );
        }
    }
}

fn state_bits(b: &WorldBatch, w: usize) -> Vec<u32> {
    let mut v = Vec::new();
    for x in b.vehicles(w) {
        v.extend([x.px, x.py, x.theta, x.v, x.psi].map(f32::to_bits));
        v.push(x.mask);
    }
    v.push(b.status(w).episode_return.to_bits());
    v.extend(
        b.features()[w * FEATURES..(w + 1) * FEATURES]
            .iter()
            .map(|x| x.to_bits()),
    );
    v
}

fn run_bits(n: usize, threads: usize, mode: AutoReset) -> Vec<Vec<u32>> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let mut b = batch("full-task", n, 99, mode);
        for t in 0..600 {
            // A deterministic, world-dependent control pattern exercises the given-control path.
            if t % 2 == 0 {
                b.step(None);
            } else {
                let u: Vec<[f32; 2]> = (0..n)
                    .map(|w| [((w * 7 + t) % 5) as f32 * 0.5 - 1.0, 0.0])
                    .collect();
                b.step(Some(&u));
            }
        }
        (0..n).map(|w| state_bits(&b, w)).collect()
    })
}

#[test]
fn same_seed_is_bitwise_identical_across_threads_and_batch_sizes() {
    for mode in [AutoReset::NextStep, AutoReset::SameStep] {
        let a = run_bits(37, 1, mode);
        let b = run_bits(37, 2, mode);
        assert_eq!(a, b, "{mode:?}: 1 vs 2 threads");
        let c = run_bits(21, 2, mode);
        assert_eq!(&a[..21], &c[..], "{mode:?}: batch of 37 vs 21");
    }
    // Different seeds differ.
    let x = batch("full-task", 4, 1, AutoReset::Disabled);
    let y = batch("full-task", 4, 2, AutoReset::Disabled);
    assert_ne!(x.features(), y.features());
}

#[test]
fn rollout_equals_stepping() {
    let mut a = batch("stopped-car", 19, 5, AutoReset::SameStep);
    let mut b = batch("stopped-car", 19, 5, AutoReset::SameStep);
    for _ in 0..300 {
        a.step(None);
    }
    b.rollout_manual(300);
    assert_eq!(a.features(), b.features());
    // With a policy: brake in odd worlds, accelerate gently in even ones.
    let policy = |first: usize, _f: &[f32], u: &mut [[f32; 2]]| {
        for (l, c) in u.iter_mut().enumerate() {
            *c = if (first + l) % 2 == 1 {
                [-1.0, 0.0]
            } else {
                [0.5, 0.0]
            };
        }
    };
    for _ in 0..50 {
        let u: Vec<[f32; 2]> = (0..19)
            .map(|w| if w % 2 == 1 { [-1.0, 0.0] } else { [0.5, 0.0] })
            .collect();
        a.step(Some(&u));
    }
    b.rollout(50, &policy);
    assert_eq!(a.features(), b.features());
    assert_eq!(a.rewards(), b.rewards());
}

#[test]
fn snapshot_restore_forks_a_world() {
    let mut a = batch("stopped-car", 10, 8, AutoReset::Disabled);
    for _ in 0..40 {
        a.step(None);
    }
    let snap = a.snapshot(3);
    let mut other = batch("no-stopped-car", 10, 1, AutoReset::Disabled);
    other.restore(7, &snap);
    assert_eq!(other.snapshot(7), snap);
    assert_eq!(
        &a.features()[3 * FEATURES..4 * FEATURES],
        &other.features()[7 * FEATURES..8 * FEATURES]
    );
    for _ in 0..100 {
        a.step(None);
        other.step(None);
    }
    assert_eq!(state_bits(&a, 3), state_bits(&other, 7));
}

#[test]
fn snapshot_bytes_round_trip_and_reject_foreign_bytes() {
    let mut a = batch("stopped-car", 10, 8, AutoReset::Disabled);
    for _ in 0..40 {
        a.step(None);
    }
    let snap = a.snapshot(3);
    let mut bytes = Vec::new();
    snap.to_bytes(&mut bytes);
    let back = tamp_engine::world::WorldSnapshot::from_bytes(&bytes).expect("its own bytes");
    assert_eq!(back, snap);
    // One byte short, one byte long, and a bool byte of 2 (`live` is the first world field
    // after the vehicle fields; any bool works) are not a snapshot.
    assert!(tamp_engine::world::WorldSnapshot::from_bytes(&bytes[..bytes.len() - 1]).is_none());
    let mut long = bytes.clone();
    long.push(0);
    assert!(tamp_engine::world::WorldSnapshot::from_bytes(&long).is_none());
    let bools: Vec<usize> = (0..bytes.len())
        .filter(|&i| {
            let mut b = bytes.clone();
            b[i] = 2;
            tamp_engine::world::WorldSnapshot::from_bytes(&b).is_none()
        })
        .collect();
    assert!(!bools.is_empty(), "no byte is a checked bool");
    // Restored from bytes into another batch, the world steps on to the same bits.
    let mut other = batch("no-stopped-car", 10, 1, AutoReset::Disabled);
    other.restore(7, &back);
    for _ in 0..100 {
        a.step(None);
        other.step(None);
    }
    assert_eq!(state_bits(&a, 3), state_bits(&other, 7));
}

/// Restores copy a snapshot's features and option starts patch only the reference-lane
/// feature (or rewrite the chunk when the ego's lane changed): in every case the features are
/// bit for bit those a full rewrite from the state computes.
#[test]
fn restores_and_option_starts_keep_the_features_of_a_full_rewrite() {
    let mut a = batch("full-task", 24, 5, AutoReset::NextStep);
    let formula = a.add_option_formula("G in_initial_lane").unwrap();
    let mut other = batch("stopped-car", 24, 9, AutoReset::NextStep);
    let mut rng = tamp_engine::rng::Rng::new(17);
    let mut controls = vec![[0.0f32; 2]; 24];
    let mut checked = 0;
    for tick in 0..300 {
        for c in controls.iter_mut() {
            // Steering both ways, so egos cross lane boundaries (the full-rewrite branch).
            *c = [rng.unit_f32() * 2.0 - 1.0, rng.unit_f32() * 2.0 - 1.0];
        }
        a.step(Some(&controls));
        // Option starts on a third of the worlds, restores of another batch's worlds on a few.
        let starts: Vec<(usize, Option<u8>)> = (0..24)
            .filter(|w| (w + tick) % 3 == 0)
            .map(|w| (w, if w % 2 == 0 { Some(formula) } else { None }))
            .collect();
        a.begin_options(starts);
        if tick % 7 == 0 {
            other.step(None);
            let snaps: Vec<_> = (0..24).step_by(5).map(|w| other.snapshot(w)).collect();
            a.restore_many(snaps.iter().enumerate().map(|(k, s)| (k * 5, s)));
        }
        let kept = a.features().to_vec();
        a.rewrite_features();
        let bits = |f: &[f32]| f.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&kept), bits(a.features()), "tick {tick}");
        checked += 1;
    }
    assert_eq!(checked, 300);
}

/// Lazy features: steps skip them, and whatever a batch goes through (steps, option starts,
/// restores of fresh snapshots from another batch and of its own out-of-date ones), a refresh
/// gives the bits an eager batch in the same state holds; until then they read as absent.
#[test]
fn lazy_features_refresh_to_the_bits_of_eager_ones() {
    let n = 20; // two full chunks and a partial one
    let mut eager = batch("full-task", n, 5, AutoReset::NextStep);
    let mut lazy = batch("full-task", n, 5, AutoReset::NextStep);
    lazy.set_lazy_features(true);
    let f_eager = eager.add_option_formula("G in_initial_lane").unwrap();
    let f_lazy = lazy.add_option_formula("G in_initial_lane").unwrap();
    let mut other = batch("stopped-car", n, 9, AutoReset::NextStep);
    let mut rng = tamp_engine::rng::Rng::new(23);
    let mut controls = vec![[0.0f32; 2]; n];
    let (mut saved_eager, mut saved_lazy) = (eager.snapshot(0), lazy.snapshot(0));
    let row = |b: &WorldBatch, w: usize| {
        b.world_features(w)
            .map(|f| f.iter().map(|x| x.to_bits()).collect::<Vec<_>>())
    };
    let (mut compared, mut stale_restores) = (0, 0);
    for tick in 0..200 {
        for c in controls.iter_mut() {
            *c = [rng.unit_f32() * 2.0 - 1.0, rng.unit_f32() * 2.0 - 1.0];
        }
        eager.step(Some(&controls));
        lazy.step(Some(&controls));
        assert!(
            (0..n).all(|w| lazy.world_features(w).is_none()),
            "tick {tick}: a lazy step wrote features"
        );
        let starts = |f: u8| {
            (0..n)
                .filter(move |w| (w + tick) % 3 == 0)
                .map(move |w| (w, (w % 2 == 0).then_some(f)))
        };
        eager.begin_options(starts(f_eager));
        lazy.begin_options(starts(f_lazy));
        if tick % 7 == 0 {
            other.step(None);
            let snaps: Vec<_> = (0..n).step_by(6).map(|w| other.snapshot(w)).collect();
            eager.restore_many(snaps.iter().enumerate().map(|(k, s)| (k * 6, s)));
            lazy.restore_many(snaps.iter().enumerate().map(|(k, s)| (k * 6, s)));
        }
        if tick % 5 == 0 {
            // The lazy batch's own snapshot, taken while out of date, restored into a chunk
            // refreshed in between: the chunk must read as out of date again.
            let (next_eager, next_lazy) = (eager.snapshot(13), lazy.snapshot(13));
            assert_eq!(
                next_eager, next_lazy,
                "tick {tick}: the snapshots hold the same world"
            );
            lazy.refresh_features(9);
            assert!(
                lazy.world_features(13).is_some(),
                "a refresh brings the whole chunk up to date"
            );
            eager.restore(9, &saved_eager);
            lazy.restore(9, &saved_lazy);
            stale_restores += 1;
            // (Tick 0 restores the batch's first snapshot, taken before any lazy step.)
            assert!(
                lazy.world_features(9).is_none() || tick == 0,
                "tick {tick}: a stale restore kept the chunk fresh"
            );
            (saved_eager, saved_lazy) = (next_eager, next_lazy);
        }
        for w in (0..n).filter(|w| (w + tick) % 4 == 0) {
            lazy.refresh_features(w);
            assert_eq!(row(&lazy, w), row(&eager, w), "tick {tick}, world {w}");
            compared += 1;
        }
        for w in 0..n {
            assert_eq!(lazy.snapshot(w), eager.snapshot(w), "tick {tick}, world {w}");
        }
    }
    lazy.set_lazy_features(false);
    let bits = |f: &[f32]| f.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(lazy.features()), bits(eager.features()));
    assert_eq!(lazy.rewards(), eager.rewards());
    assert!(compared > 500 && stale_restores == 40);
}

#[test]
fn auto_reset_modes() {
    // A world that ends at once: the ego is placed over the stopped car.
    let cfg = EngineConfig::default();
    let crash = spec_of(
        ego_at(20.0, 0, 5.0),
        &[VehicleSpec::new(Kind::Parked, Road::Main, 0, 22.0, 0.0)],
    );
    for mode in [AutoReset::Disabled, AutoReset::NextStep, AutoReset::SameStep] {
        let mut b = WorldBatch::new(&cfg, scenario("no-stopped-car"), 2, 4, mode).unwrap();
        b.load_world(0, &crash);
        b.step(None);
        assert_eq!(b.reasons()[0], Reason::Collision, "{mode:?}");
        assert!(b.terminated()[0]);
        assert!(b.rewards()[0] <= cfg.reward.collision_penalty);
        match mode {
            AutoReset::SameStep => {
                // The terminal features (ego speed after one braking tick from 5 m/s) moved
                // to final_features; features show the next episode.
                let v_after = (5.0 + cfg.vehicle.accel_min.max(-cfg.traffic.max_brake) * cfg.time.dt)
                    / cfg.vehicle.v_max;
                assert!(
                    b.final_features()[0] <= 5.0 / cfg.vehicle.v_max
                        && b.final_features()[0] >= v_after - 1e-6
                );
                assert_ne!(&b.final_features()[..FEATURES], &b.features()[..FEATURES]);
                assert_eq!(b.status(0).episode, 1);
                assert!(!b.status(0).done);
            }
            _ => assert_eq!(b.status(0).episode, 0),
        }
        b.step(None);
        match mode {
            AutoReset::Disabled => {
                assert!(b.status(0).done);
                assert_eq!(b.rewards()[0], 0.0);
                assert_eq!(b.reasons()[0], Reason::Running);
            }
            AutoReset::NextStep => {
                assert_eq!(b.status(0).episode, 1);
                assert_eq!(b.status(0).tick, 0, "the reset step does not step");
                assert_eq!(b.rewards()[0], 0.0);
            }
            AutoReset::SameStep => assert_eq!(b.status(0).tick, 1),
        }
    }
}

#[test]
fn running_the_stop_sign_is_a_violation() {
    // Full speed through the stop region. With the paper's rules the intersection rule
    // (!in_intersection U higher_priority) fires first, as the front bumper enters the box.
    let cfg = EngineConfig::default();
    let end = |cfg: &EngineConfig| {
        let mut b = placed(cfg, &spec_of(ego_at(30.0, 0, 11.0), &[]));
        for _ in 0..100 {
            b.step(Some(&[[0.0, 0.0]]));
            if b.status(0).done {
                return (b.status(0).reason, b.vehicle(0, 0).unwrap().cx);
            }
        }
        panic!("no end");
    };
    let (reason, x) = end(&cfg);
    assert_eq!(reason, Reason::Violation);
    let front = x + cfg.vehicle.length / 2.0;
    assert!(
        (45.0..45.0 + 1.2).contains(&front),
        "rejected when the box is entered: front {front}"
    );
    // With only the stop rule, it is rejected when the centre leaves the stop region.
    let mut stop_only = cfg.clone();
    stop_only.rules.global.truncate(1);
    let (reason, x) = end(&stop_only);
    assert_eq!(reason, Reason::Violation);
    assert!(x > 45.0 && x < 46.2, "rejected on leaving the region: centre {x}");
}

#[test]
fn an_option_started_after_a_lane_change_sees_its_own_reference_lane() {
    // The world's reference lane is 0 but the ego drives in lane 1 (a finished lane change).
    // Starting an option makes lane 1 the reference: `in_initial_lane` must hold at once, so
    // "G in_initial_lane" is not rejected on its first tick, and the features (lateral offset
    // from the reference lane, the predicate columns) describe the new reference.
    let cfg = EngineConfig::default();
    let mut spec = spec_of(ego_at(5.0, 1, 0.0), &[]);
    spec.reference_lane = 0;
    let mut b = placed(&cfg, &spec);
    let f = b.add_option_formula("G in_initial_lane").unwrap();
    assert!(!b.vehicle(0, 0).unwrap().holds(P::InInitialLane));
    b.begin_option(0, Some(f));
    assert_eq!(b.reference_lane(0), 1);
    assert!(b.vehicle(0, 0).unwrap().holds(P::InInitialLane));
    assert!(!b.option_violated(0));
    let fresh = placed(&cfg, &spec_of(ego_at(5.0, 1, 0.0), &[]));
    assert_eq!(b.features(), fresh.features(), "features after begin_option");
    b.step(Some(&HOLD));
    assert!(!b.option_violated(0));
    assert_ne!(b.status(0).reason, Reason::Violation);
}

/// `spec` reflected across the main road's centre line: lanes swapped, lateral and heading
/// offsets negated (the world has no cross-road vehicles, so nothing else tells the sides
/// apart).
fn mirrored(spec: &WorldSpec) -> WorldSpec {
    let mut m = WorldSpec::default();
    for (k, v) in spec.iter() {
        let r = VehicleSpec {
            lane: 1 - v.lane,
            lat_offset: -v.lat_offset,
            heading_offset: -v.heading_offset,
            ..*v
        };
        if k == 0 {
            m.set_ego(r);
        } else {
            assert!(m.push(r));
        }
    }
    m.reference_lane = 1 - spec.reference_lane;
    m
}

/// The main road is symmetric about its centre line (lanes, edges, stop region, box, reward,
/// predicates; the cross road's span too), so a world of main-road vehicles and its mirror
/// image, driven by mirrored controls, must trace mirrored trajectories with the same rewards,
/// predicates and ends. An independent reference for every lane-indexed table: a lane or a
/// side confused anywhere in dynamics, lane labels, followers, off-road edges or rewards
/// breaks it.
#[test]
fn a_main_road_world_and_its_mirror_image_stay_mirrored() {
    let cfg = EngineConfig::default();
    let n = 64;
    let mut rng = tamp_engine::rng::Rng::new(2026);
    let mut a = WorldBatch::new(&cfg, scenario("no-stopped-car"), n, 0, AutoReset::Disabled).unwrap();
    let mut b = WorldBatch::new(&cfg, scenario("no-stopped-car"), n, 0, AutoReset::Disabled).unwrap();
    for w in 0..n {
        let ego_s = rng.range_f32(0.0, 30.0);
        let mut ego = ego_at(ego_s, rng.below(2) as u8, rng.range_f32(0.0, 11.0));
        ego.lat_offset = rng.range_f32(-0.5, 0.5);
        ego.heading_offset = rng.range_f32(-0.1, 0.1);
        let mut others = Vec::new();
        for k in 0..rng.below(5) {
            let kind = if rng.below(4) == 0 {
                Kind::Parked
            } else {
                Kind::Traffic
            };
            let s = ego_s + 12.0 * (k + 1) as f32 + rng.range_f32(-2.0, 2.0);
            let v = if kind == Kind::Parked {
                0.0
            } else {
                rng.range_f32(0.0, 11.0)
            };
            others.push(VehicleSpec::new(kind, Road::Main, rng.below(2) as u8, s, v));
        }
        let mut spec = spec_of(ego, &others);
        spec.reference_lane = ego.lane;
        a.load_world(w, &spec);
        b.load_world(w, &mirrored(&spec));
    }
    // The sum of a vehicle's y and its mirror image's: twice the road's centre line.
    let twice_centre = a.vehicle(0, 0).unwrap().py + b.vehicle(0, 0).unwrap().py;
    let mut ua = vec![[0.0f32; 2]; n];
    let mut ub = vec![[0.0f32; 2]; n];
    let mut checked = 0usize;
    for tick in 0..150 {
        if tick % 10 == 0 {
            for w in 0..n {
                let (acc, steer) = (rng.range_f32(-2.0, 2.0), rng.range_f32(-0.3, 0.3));
                ua[w] = [acc, steer];
                ub[w] = [acc, -steer];
            }
        }
        a.step(Some(&ua));
        b.step(Some(&ub));
        for w in 0..n {
            let (sa, sb) = (a.status(w), b.status(w));
            assert_eq!(
                (sa.done, sa.reason, sa.tick),
                (sb.done, sb.reason, sb.tick),
                "world {w} tick {tick}"
            );
            let tol = 1e-3 * sa.last_reward.abs().max(1.0);
            assert!(
                (sa.last_reward - sb.last_reward).abs() <= tol,
                "world {w} tick {tick}: reward {} against {}",
                sa.last_reward,
                sb.last_reward
            );
            assert_eq!(
                a.ego_mask(w),
                b.ego_mask(w),
                "world {w} tick {tick}: ego predicates"
            );
            let (va, vb): (Vec<_>, Vec<_>) = (a.vehicles(w).collect(), b.vehicles(w).collect());
            assert_eq!(va.len(), vb.len(), "world {w} tick {tick}");
            for (x, y) in va.iter().zip(&vb) {
                let what = format!("world {w} tick {tick} slot {}", x.slot);
                assert_eq!((x.slot, x.kind, x.lane), (y.slot, y.kind, 1 - y.lane), "{what}");
                assert!((x.px - y.px).abs() < 1e-3, "{what}: x {} against {}", x.px, y.px);
                assert!(
                    (x.py + y.py - twice_centre).abs() < 1e-3,
                    "{what}: y {} against {}",
                    x.py,
                    y.py
                );
                assert!(
                    (x.theta + y.theta).abs() < 1e-4,
                    "{what}: theta {} against {}",
                    x.theta,
                    y.theta
                );
                assert!(
                    (x.psi + y.psi).abs() < 1e-4,
                    "{what}: psi {} against {}",
                    x.psi,
                    y.psi
                );
                assert!((x.v - y.v).abs() < 1e-3, "{what}: v {} against {}", x.v, y.v);
                assert_eq!(x.mask, y.mask, "{what}: predicates");
                checked += 1;
            }
        }
    }
    assert!(checked > 64 * 100, "too few vehicle-ticks compared: {checked}");
}

/// The world caches each vehicle's sine and cosine of its heading and recomputes them only
/// when the heading changed: every footprint centre must still be the rear axle plus the
/// centre offset along `math::sin_cos` of the current heading, bit for bit, whether the ego
/// steers, drives straight or stands, and across resets.
#[test]
fn footprint_centres_follow_the_current_heading_bit_for_bit() {
    let cfg = EngineConfig::default();
    let offset = tamp_engine::layout::Layout::new(&cfg).centre_offset;
    let n = 24;
    let mut b = batch("full-task", n, 11, AutoReset::SameStep);
    for t in 0..500 {
        // Worlds steer left, right, not at all, or by turns; the manual ego every fifth tick.
        let u: Vec<[f32; 2]> = (0..n)
            .map(|w| {
                let steer = match w % 4 {
                    0 => 1.0,
                    1 => -1.0,
                    2 => 0.0,
                    _ => [1.0, 0.0, -1.0, 0.0][(t / 7) % 4],
                };
                [((w + t) % 3) as f32 - 1.0, steer]
            })
            .collect();
        if t % 5 == 0 {
            b.step(None);
        } else {
            b.step(Some(&u));
        }
        for w in 0..n {
            for v in b.vehicles(w) {
                let (s, c) = tamp_engine::math::sin_cos(v.theta);
                let at = format!("tick {t}, world {w}, slot {}", v.slot);
                assert_eq!(v.cx.to_bits(), (v.px + offset * c).to_bits(), "cx at {at}");
                assert_eq!(v.cy.to_bits(), (v.py + offset * s).to_bits(), "cy at {at}");
            }
        }
    }
}

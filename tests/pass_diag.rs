//! Pass diagnosis (issue 5): outcomes of Pass controllers on the 1,000 held-out worlds of its
//! generator, classified by cause and world parameters. `#[ignore]`d: run with
//! `cargo test --release --test pass_diag -- --ignored --nocapture`.

use std::sync::Arc;

use tamp::options::learned::{LearnedOption, Pass, load_policy, policy_path, pretrained_dir};
use tamp::options::training::{OptionSpec, add_traffic, compose, ego, follow_law, steer_to_lane, stop_law};
use tamp::options::{DrivingOption, EgoObs};
use tamp::train::EVAL_SEED;
use tamp_engine::layout::{Layout, Road};
use tamp_engine::rng::Rng;
use tamp_engine::{AutoReset, EngineConfig, Generator, Kind, Reason, VehicleSpec, WorldBatch, WorldSpec};

#[derive(Clone, Debug)]
struct Row {
    x0: f32,
    gap: f32,
    /// Other main-lane vehicles at start: (dx to the ego, v).
    other: Vec<(f32, f32)>,
    n: usize,
    reason: Reason,
    tick: u32,
    y: f32,
    ego_x: f32,
    /// Who was hit: (kind, slot's lane == ego's start lane).
    hit: Option<(Kind, bool)>,
}

type Ctl<'a> = dyn Fn(&WorldBatch, usize) -> [f32; 2] + 'a;

/// Pass's training worlds before the other lane was cleared (commit 84144f1): the paper's
/// stopped car 15-37 m ahead and 0-3 random vehicles anywhere but the ego's lane.
struct PaperPassWorlds;

impl Generator for PaperPassWorlds {
    fn generate(&self, cfg: &EngineConfig, layout: &Layout, rng: &mut Rng, out: &mut WorldSpec) {
        out.clear();
        let lane = rng.below(2) as u8;
        let x = rng.range_f32(0.0, 10.0);
        out.set_ego(ego(lane, x, cfg.road.speed_limit));
        let s = rng.range_f32(x + 15.0, 37.0);
        out.push(VehicleSpec::new(Kind::Parked, Road::Main, lane, s, 0.0));
        let n = rng.below(4);
        add_traffic(cfg, layout, rng, out, n, &|v| {
            !(v.road == Road::Main && v.lane == lane)
        });
    }
}

/// The base law Pass shipped with at 84144f1: brake for the car ahead, steer gently over.
fn old_base(obs: &EgoObs) -> [f32; 2] {
    let p = obs.params;
    let a = stop_law(obs)
        .min(follow_law(obs, 0))
        .clamp(p.accel_min, p.accel_max);
    [a, steer_to_lane(obs, 1 - obs.start_lane)]
}

fn generators() -> [(&'static str, Arc<dyn Generator>); 2] {
    [
        ("paper worlds (any traffic)", Arc::new(PaperPassWorlds)),
        (
            "Pass's worlds (passing lane clear)",
            Pass.residual_generator().unwrap(),
        ),
    ]
}

fn run(cfg: &EngineConfig, n: usize, worlds_gen: &Arc<dyn Generator>, ctl: &Ctl) -> Vec<Row> {
    let spec = Pass;
    let mut batch = WorldBatch::new(cfg, worlds_gen.clone(), n, EVAL_SEED, AutoReset::Disabled).unwrap();
    for w in 0..n {
        batch.begin_option(w, None);
    }
    let mut rows: Vec<Row> = (0..n)
        .map(|w| {
            let e = batch.vehicle(w, 0).unwrap();
            let mut gap = f32::NAN;
            let mut other = Vec::new();
            let mut k = 0;
            for v in batch.vehicles(w).skip(1) {
                k += 1;
                if v.kind == Kind::Parked {
                    gap = v.cx - e.cx;
                } else if v.road == Road::Main && v.lane != e.lane {
                    other.push((v.cx - e.cx, v.v));
                }
            }
            Row {
                x0: e.cx,
                gap,
                other,
                n: k,
                reason: Reason::Running,
                tick: 0,
                y: e.cy,
                ego_x: e.cx,
                hit: None,
            }
        })
        .collect();
    let mut done = vec![false; n];
    let mut controls = vec![[0.0f32; 2]; n];
    for t in 1..=spec.max_ticks() {
        for w in 0..n {
            if !done[w] {
                controls[w] = ctl(&batch, w);
            }
        }
        batch.step(Some(&controls));
        for w in 0..n {
            if done[w] {
                continue;
            }
            if batch.terminated()[w] || batch.truncated()[w] {
                done[w] = true;
                rows[w].reason = batch.reasons()[w];
                rows[w].tick = t;
                let e = batch.vehicle(w, 0);
                if let Some(e) = e {
                    rows[w].y = e.cy;
                    rows[w].ego_x = e.cx;
                    if rows[w].reason == Reason::Collision {
                        // Nearest vehicle = the one hit.
                        let mut best = (f32::INFINITY, None);
                        for v in batch.vehicles(w).skip(1) {
                            let d = (v.cx - e.cx).hypot(v.cy - e.cy);
                            if d < best.0 {
                                best = (d, Some((v.kind, v.lane == batch.reference_lane(w))));
                            }
                        }
                        rows[w].hit = best.1;
                    }
                }
            }
        }
    }
    for w in 0..n {
        if !done[w] {
            rows[w].reason = Reason::Running; // survived = success
            rows[w].tick = spec.max_ticks();
        }
    }
    rows
}

fn summary(name: &str, rows: &[Row]) {
    let n = rows.len() as f32;
    let c = |f: &dyn Fn(&Row) -> bool| rows.iter().filter(|r| f(r)).count();
    let ok = c(&|r| r.reason == Reason::Running);
    println!(
        "\n== {name}: success {:.1}%  violation {:.1}%  collision {:.1}% (parked {} / traffic {})  off-road {:.1}%  other {:.1}%",
        100.0 * ok as f32 / n,
        100.0 * c(&|r| r.reason == Reason::Violation) as f32 / n,
        100.0 * c(&|r| r.reason == Reason::Collision) as f32 / n,
        c(&|r| matches!(r.hit, Some((Kind::Parked, _)))),
        c(&|r| matches!(r.hit, Some((Kind::Traffic, _)))),
        100.0 * c(&|r| r.reason == Reason::OffRoad) as f32 / n,
        100.0
            * c(&|r| !matches!(
                r.reason,
                Reason::Running | Reason::Violation | Reason::Collision | Reason::OffRoad
            )) as f32
            / n,
    );
    // By gap bucket.
    for (lo, hi) in [(15.0, 20.0), (20.0, 25.0), (25.0, 30.0), (30.0, 38.0)] {
        let b: Vec<&Row> = rows.iter().filter(|r| r.gap >= lo && r.gap < hi).collect();
        let s = b.iter().filter(|r| r.reason == Reason::Running).count();
        let col = b.iter().filter(|r| r.reason == Reason::Collision).count();
        let off = b.iter().filter(|r| r.reason == Reason::OffRoad).count();
        let vio = b.iter().filter(|r| r.reason == Reason::Violation).count();
        println!(
            "  gap [{lo:>4}, {hi:>4}): {:>4} worlds, success {:>5.1}%, coll {col:>3}, off {off:>3}, viol {vio:>3}",
            b.len(),
            100.0 * s as f32 / b.len().max(1) as f32
        );
    }
    // By other-lane traffic near the ego (|dx| < 30 m).
    for (label, f) in [
        (
            "other lane empty",
            &(|r: &Row| r.other.is_empty()) as &dyn Fn(&Row) -> bool,
        ),
        ("other lane: car within 30 m", &|r: &Row| {
            r.other.iter().any(|o| o.0.abs() < 30.0)
        }),
        ("other lane: car only farther", &|r: &Row| {
            !r.other.is_empty() && r.other.iter().all(|o| o.0.abs() >= 30.0)
        }),
    ] {
        let b: Vec<&Row> = rows.iter().filter(|r| f(r)).collect();
        let s = b.iter().filter(|r| r.reason == Reason::Running).count();
        println!(
            "  {label:<30}: {:>4} worlds, success {:>5.1}%",
            b.len(),
            100.0 * s as f32 / b.len().max(1) as f32
        );
    }
    // Failure ticks and positions.
    let mut fails: Vec<&Row> = rows.iter().filter(|r| r.reason != Reason::Running).collect();
    fails.sort_by_key(|r| r.tick);
    let ticks: Vec<u32> = fails.iter().map(|r| r.tick).collect();
    if !ticks.is_empty() {
        println!(
            "  failure ticks: min {} median {} max {}",
            ticks[0],
            ticks[ticks.len() / 2],
            ticks[ticks.len() - 1]
        );
    }
    for r in fails.iter().take(0) {
        println!("    {r:?}");
    }
}

fn dump(rows: &[Row], k: usize) {
    for r in rows.iter().filter(|r| r.reason != Reason::Running).take(k) {
        println!(
            "    x0 {:5.1} gap {:5.1} n {} other {:?} -> {:?} t {} at ({:.1}, {:.2}) hit {:?}",
            r.x0, r.gap, r.n, r.other, r.reason, r.tick, r.ego_x, r.y, r.hit
        );
    }
}

#[test]
#[ignore]
fn pass_diagnosis() {
    let cfg = EngineConfig::default();
    let n = 1000;
    let dir = pretrained_dir();
    // The shipped residual Pass (the Learned rows'): the raw spec's law plus its actor.
    let actor = load_policy(&policy_path(&dir, "residual_pass"), 2).unwrap();
    let shipped = LearnedOption {
        spec: Arc::new(Pass),
        actor: Some(actor),
    };
    for (label, worlds_gen) in generators() {
        let rows = run(&cfg, n, &worlds_gen, &|b, w| shipped.act(&EgoObs::of(b, w)));
        summary(&format!("{label}: shipped Pass"), &rows);
        dump(&rows, 10);
        let rows = run(&cfg, n, &worlds_gen, &|b, w| old_base(&EgoObs::of(b, w)));
        summary(&format!("{label}: old base law alone"), &rows);
        let rows = run(&cfg, n, &worlds_gen, &|b, w| {
            compose(&Pass, &EgoObs::of(b, w), [0.0, 0.0])
        });
        summary(&format!("{label}: new base law alone"), &rows);
        dump(&rows, 10);
    }
}

/// Steering rate towards `lane` with lateral / heading gains `kl`, `kh`.
fn steer(obs: &EgoObs, lane: u8, kl: f32, kh: f32) -> f32 {
    let p = obs.params;
    let target = p.layout.lane_centre_lat(Road::Main, lane);
    let e = obs.ego.cy - target;
    let th = tamp_engine::math::wrap_angle(obs.ego.theta);
    let psi_des = (-(kl * e + kh * th)).clamp(-p.psi_max, p.psi_max);
    (p.steer_gain * (psi_des - obs.ego.psi)).clamp(-p.psi_dot_max, p.psi_dot_max)
}

/// A family of open-loop plans: accelerate `a_pre` in lane until `t_merge` ticks, then change
/// lanes with gains (kl, kh), keeping `a_pre` until the centre is in the target lane; then the
/// stop law and following in the new lane.
fn plan(obs: &EgoObs, a_pre: f32, t_merge: u32, kl: f32, kh: f32) -> [f32; 2] {
    let target = 1 - obs.start_lane;
    if obs.option_ticks < t_merge {
        return [a_pre, steer(obs, obs.start_lane, 0.05, 0.5)];
    }
    let a = if obs.ego.lane != target {
        a_pre
    } else {
        stop_law(obs).min(follow_law(obs, 0)).clamp(-2.0, 2.0)
    };
    [a, steer(obs, target, kl, kh)]
}

#[test]
#[ignore]
fn pass_feasibility() {
    let cfg = EngineConfig::default();
    for (label, worlds_gen) in generators() {
        println!("\n== {label}");
        feasibility(&cfg, &worlds_gen);
    }
}

fn feasibility(cfg: &EngineConfig, worlds_gen: &Arc<dyn Generator>) {
    let cfg = cfg.clone();
    let n = 1000;
    let base = run(&cfg, n, worlds_gen, &|b, w| {
        compose(&Pass, &EgoObs::of(b, w), [0.0, 0.0])
    });
    let mut feasible: Vec<bool> = base.iter().map(|r| r.reason == Reason::Running).collect();
    let old = run(&cfg, n, worlds_gen, &|b, w| old_base(&EgoObs::of(b, w)));
    for (f, r) in feasible.iter_mut().zip(&old) {
        *f |= r.reason == Reason::Running;
    }
    let mut best: Vec<(String, usize)> = Vec::new();
    for &(kl, kh) in &[(0.05f32, 0.5f32), (0.15, 1.0), (0.3, 1.2)] {
        for &a_pre in &[-2.0f32, -1.0, 0.0, 1.0, 2.0] {
            for t_merge in (0..=30).step_by(3) {
                let rows = run(&cfg, n, worlds_gen, &|b, w| {
                    plan(&EgoObs::of(b, w), a_pre, t_merge, kl, kh)
                });
                let ok = rows.iter().filter(|r| r.reason == Reason::Running).count();
                for (f, r) in feasible.iter_mut().zip(&rows) {
                    *f |= r.reason == Reason::Running;
                }
                best.push((format!("kl {kl} kh {kh} a {a_pre} t {t_merge}"), ok));
            }
        }
        let cap = feasible.iter().filter(|f| **f).count();
        println!("after gains ({kl}, {kh}): {cap} of {n} worlds survived by some plan");
    }
    best.sort_by_key(|b| std::cmp::Reverse(b.1));
    for b in best.iter().take(8) {
        println!("  {} -> {}", b.0, b.1);
    }
    let infeasible: Vec<Row> = base
        .iter()
        .zip(&feasible)
        .filter(|(_, f)| !**f)
        .map(|(r, _)| r.clone())
        .collect();
    println!("worlds no plan survives: {}", infeasible.len());
    // Feasibility by the nearest other-lane car (centre dx to the ego at the start).
    for lo in (-30..50).step_by(5) {
        let lo = lo as f32;
        let (mut tot, mut ok) = (0, 0);
        for (r, f) in base.iter().zip(&feasible) {
            let near = r
                .other
                .iter()
                .map(|o| o.0)
                .fold(f32::INFINITY, |a, b| if b.abs() < a.abs() { b } else { a });
            if near >= lo && near < lo + 5.0 {
                tot += 1;
                ok += usize::from(*f);
            }
        }
        println!(
            "  nearest other-lane car dx [{lo:>5}, {:>5}): {ok:>3} of {tot:>3} feasible",
            lo + 5.0
        );
    }
    // The same against the gap between the parked car and that other-lane car.
    for lo in (-40..40).step_by(5) {
        let lo = lo as f32;
        let (mut tot, mut ok) = (0, 0);
        for (r, f) in base.iter().zip(&feasible) {
            let near = r
                .other
                .iter()
                .map(|o| o.0)
                .fold(f32::INFINITY, |a, b| if b.abs() < a.abs() { b } else { a });
            let d = near - r.gap;
            if near.abs() < 40.0 && d >= lo && d < lo + 5.0 {
                tot += 1;
                ok += usize::from(*f);
            }
        }
        println!(
            "  other-lane car minus parked car [{lo:>5}, {:>5}): {ok:>3} of {tot:>3} feasible",
            lo + 5.0
        );
    }
    for r in infeasible.iter().take(0) {
        println!(
            "    x0 {:5.1} gap {:5.1} other {:?} (base: {:?} t {})",
            r.x0, r.gap, r.other, r.reason, r.tick
        );
    }
}

/// Pass's worlds: the stopped car 15-37 m ahead in the ego's lane, and no traffic in the
/// other lane from the ego to `PASS_CLEAR_BEYOND` past the stopped car; the base law alone
/// survives nearly all of them (99.3% of the 1,000 held-out worlds when this was written).
#[test]
fn pass_worlds_keep_the_passing_lane_clear_and_the_base_law_survives_them() {
    use tamp::options::learned::PASS_CLEAR_BEYOND;
    let cfg = EngineConfig::default();
    let n = 1000;
    let batch = WorldBatch::new(
        &cfg,
        Pass.residual_generator().unwrap(),
        n,
        EVAL_SEED,
        AutoReset::Disabled,
    )
    .unwrap();
    for w in 0..n {
        let e = batch.vehicle(w, 0).unwrap();
        let parked: Vec<_> = batch.vehicles(w).filter(|v| v.kind == Kind::Parked).collect();
        assert_eq!(parked.len(), 1);
        let s = parked[0].cx;
        assert!(
            s - e.cx >= 15.0 - 1e-3 && s <= 37.0 + 1e-3,
            "world {w}: stopped car at {s}"
        );
        for v in batch
            .vehicles(w)
            .skip(1)
            .filter(|v| v.kind == Kind::Traffic && v.road == Road::Main)
        {
            assert_ne!(v.lane, e.lane, "world {w}: traffic in the ego's lane");
            assert!(
                v.cx < e.cx || v.cx > s + PASS_CLEAR_BEYOND,
                "world {w}: traffic at {} in the passing lane",
                v.cx
            );
        }
    }
    let rows = run(&cfg, n, &Pass.residual_generator().unwrap(), &|b, w| {
        compose(&Pass, &EgoObs::of(b, w), [0.0, 0.0])
    });
    let ok = rows.iter().filter(|r| r.reason == Reason::Running).count();
    assert!(ok >= 980, "the base law survived {ok} of {n}");
}

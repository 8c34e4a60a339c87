//! Driving one evaluation world with a row's policy.

use std::sync::Arc;
use std::time::Instant;

use tamp_engine::layout::Road;
use tamp_engine::rng::Rng;
use tamp_engine::{AutoReset, EngineConfig, FEATURES, Generator, Kind, Reason, WorldBatch};

use crate::episode::run_planned_episode;
use crate::mcts::Planner;
use crate::mcts::SearchConfig;
use crate::mcts::prior::PriorSource;
use crate::options::OptionSet;

use super::policy::EndToEndPolicy;
use super::{WorldOutcome, WorldStart};

/// A row's policy, ready to run.
#[derive(Clone)]
pub enum Driver {
    ManualPolicy,
    Search {
        options: OptionSet,
        prior: Arc<dyn PriorSource>,
        search: SearchConfig,
    },
    EndToEnd(Arc<EndToEndPolicy>),
}

/// What a worker thread owns: its one-world batch and, for search rows, its planner.
pub struct Worker {
    world: WorldBatch,
    planner: Option<(Planner, Vec<Option<u8>>)>,
}

/// The tree seed of world `index`: the planner config's seed mixed with the world index, so
/// that worlds do not share random streams and each world's search is independent of which
/// thread or shard runs it.
pub fn search_seed(base: u64, index: u64) -> u64 {
    Rng::for_world(base, index, 0x5EA).next_u64()
}

impl Worker {
    pub fn new(
        engine: &EngineConfig,
        generator: Arc<dyn Generator>,
        seed: u64,
        driver: &Driver,
    ) -> anyhow::Result<Worker> {
        let mut world = WorldBatch::new(engine, generator, 1, seed, AutoReset::Disabled)?;
        let planner = match driver {
            Driver::Search {
                options,
                prior,
                search,
            } => {
                let formulas = options.register(&mut world)?;
                let planner = Planner::new(
                    engine,
                    search.clone(),
                    options.clone(),
                    prior.clone(),
                    &world.snapshot(0),
                )?;
                Some((planner, formulas))
            }
            _ => None,
        };
        Ok(Worker { world, planner })
    }

    /// Runs world `index` (episode 0) to its end; returns the outcome and the wall time, ms.
    pub fn run(&mut self, driver: &Driver, env: &str, row: &str, index: u64) -> (WorldOutcome, f64) {
        let start = Instant::now();
        let world = &mut self.world;
        world.reset_world(0, index, 0);
        let start_state = world_start(world);
        let mut options = Vec::new();
        let mut letters = String::new();
        let mut reward = 0.0f32;
        match driver {
            Driver::ManualPolicy => {
                while !world.status(0).done {
                    world.step_serial(None);
                    reward += world.rewards()[0];
                }
            }
            Driver::EndToEnd(policy) => {
                let mut u = [[0.0f32; 2]; 1];
                while !world.status(0).done {
                    let [a, psi_dot] = policy(&world.features()[..FEATURES]);
                    let p = world.params();
                    u[0] = [
                        a.clamp(p.accel_min, p.accel_max),
                        psi_dot.clamp(-p.psi_dot_max, p.psi_dot_max),
                    ];
                    world.step_serial(Some(&u));
                    reward += world.rewards()[0];
                }
            }
            Driver::Search { search, .. } => {
                let (planner, formulas) = self.planner.as_mut().expect("search workers own a planner");
                planner.cfg.seed = search_seed(search.seed, index);
                let result = run_planned_episode(world, 0, planner, formulas, &mut |_, _, _| {});
                reward = result.reward;
                options = result.options(planner).into_iter().map(str::to_string).collect();
                letters = options
                    .iter()
                    .map(|n| {
                        let set = &planner.options.options;
                        set.iter().find(|o| o.name() == n).map_or('?', |o| o.letter())
                    })
                    .collect();
            }
        }
        let status = world.status(0);
        let collided = status.reason == Reason::Collision;
        let trapped = collided.then(|| trapped(world));
        let hit = if collided { nearest_kind(world) } else { None };
        let violated = (status.reason == Reason::Violation).then(|| rejected_formula(world));
        let outcome = WorldOutcome {
            env: env.to_string(),
            row: row.to_string(),
            world: index,
            seed: world.seed(),
            reason: status.reason.name().to_string(),
            ticks: status.tick,
            time_s: status.tick as f32 * world.config().time.dt,
            reward,
            trapped,
            start: start_state,
            hit,
            violated,
            options,
            option_letters: letters,
        };
        (outcome, start.elapsed().as_secs_f64() * 1e3)
    }
}

/// Longitudinal reach of "ahead" for the stopped car, m (centre to centre).
pub const TRAPPED_AHEAD_M: f32 = 10.0;
/// Longitudinal reach of "alongside" for a car in the other lane, m (centre to centre: one
/// car length, 4 m, plus 2 m).
pub const TRAPPED_ALONGSIDE_M: f32 = 6.0;

/// Whether the ego is trapped in the world's current (terminal) state: the stopped (parked)
/// car is on the main road with its centre 0 to `TRAPPED_AHEAD_M` ahead of the ego's centre,
/// and a moving (traffic) car is on the main road in the other lane (not the stopped car's
/// lane, which is the ego's starting lane) with its centre within `TRAPPED_ALONGSIDE_M` of
/// the ego's centre along the road.
pub fn trapped(world: &WorldBatch) -> bool {
    let Some(ego) = world.vehicle(0, 0) else {
        return false;
    };
    let vehicles: Vec<_> = world.vehicles(0).collect();
    vehicles
        .iter()
        .filter(|v| v.kind == Kind::Parked && v.road == Road::Main)
        .any(|p| {
            let ahead = p.cx - ego.cx;
            ahead > 0.0
                && ahead <= TRAPPED_AHEAD_M
                && vehicles.iter().any(|t| {
                    t.kind == Kind::Traffic
                        && t.road == Road::Main
                        && t.lane != p.lane
                        && (t.cx - ego.cx).abs() <= TRAPPED_ALONGSIDE_M
                })
        })
}

/// World 0 of `world` as it is at reset.
fn world_start(world: &WorldBatch) -> WorldStart {
    let ego = world.vehicle(0, 0).expect("every world has an ego");
    let mut start = WorldStart {
        ego_x: ego.cx,
        ego_v: ego.v,
        ego_lane: ego.lane,
        stopped_car_x: None,
        traffic_same_lane: 0,
        traffic_other_lane: 0,
        traffic_cross: 0,
    };
    for v in world.vehicles(0).filter(|v| v.slot != 0) {
        match (v.kind, v.road) {
            (Kind::Parked, _) => start.stopped_car_x = Some(v.cx),
            (_, Road::Cross) => start.traffic_cross += 1,
            (_, Road::Main) if v.lane == ego.lane => start.traffic_same_lane += 1,
            _ => start.traffic_other_lane += 1,
        }
    }
    start
}

/// The kind of the vehicle whose centre is nearest the ego's (at a collision: the one hit).
fn nearest_kind(world: &WorldBatch) -> Option<String> {
    let ego = world.vehicle(0, 0)?;
    world
        .vehicles(0)
        .filter(|v| v.slot != 0)
        .min_by(|a, b| {
            let d = |v: &tamp_engine::world::VehicleView| (v.cx - ego.cx).hypot(v.cy - ego.cy);
            d(a).total_cmp(&d(b))
        })
        .map(|v| match v.kind {
            Kind::Parked => "stopped car".to_string(),
            _ => "traffic".to_string(),
        })
}

/// Which monitor of world 0 rejected: "rule i" (a global rule) or "option" (phi_o).
fn rejected_formula(world: &WorldBatch) -> String {
    let states = world.monitor_states(0);
    let rules = world.rules();
    if let Some(i) = (0..rules.global.len()).find(|&i| rules.global[i].is_reject(states[i])) {
        return format!("rule {i}");
    }
    "option".to_string()
}

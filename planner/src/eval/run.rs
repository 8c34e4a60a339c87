//! Driving one evaluation world with a row's policy.

use std::sync::Arc;
use std::time::Instant;

use tamp_engine::layout::Road;
use tamp_engine::rng::Rng;
use tamp_engine::{AutoReset, EngineConfig, FEATURES, Generator, Kind, LANES, Reason, WorldBatch};

use crate::episode::run_planned_episode;
use crate::mcts::Planner;
use crate::mcts::SearchConfig;
use crate::mcts::prior::PriorSource;
use crate::mcts::road::RoadEnv;
use crate::mcts::search::{Group, StopRule};
use crate::options::{EgoObs, OptionSet, reached_goal};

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
    /// World-ticks simulated since the caller last took them: searches and executed ticks.
    pub ticks: u64,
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
        Ok(Worker {
            world,
            planner,
            ticks: 0,
        })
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
                self.ticks += result.steps.iter().map(|s| s.result.ticks).sum::<u64>();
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
        self.ticks += u64::from(world.status(0).tick);
        let outcome = ended(world, env, row, index, start_state, reward, options, letters);
        (outcome, start.elapsed().as_secs_f64() * 1e3)
    }
}

/// World 0 of `world`, whose episode has ended, as an outcome record.
#[allow(clippy::too_many_arguments)]
fn ended(
    world: &WorldBatch,
    env: &str,
    row: &str,
    index: u64,
    start: WorldStart,
    reward: f32,
    options: Vec<String>,
    option_letters: String,
) -> WorldOutcome {
    let status = world.status(0);
    let collided = status.reason == Reason::Collision;
    WorldOutcome {
        env: env.to_string(),
        row: row.to_string(),
        world: index,
        seed: world.seed(),
        reason: status.reason.name().to_string(),
        ticks: status.tick,
        time_s: status.tick as f32 * world.config().time.dt,
        reward,
        trapped: collided.then(|| trapped(world)),
        start,
        hit: if collided { nearest_kind(world) } else { None },
        violated: (status.reason == Reason::Violation).then(|| rejected_formula(world)),
        options,
        option_letters,
    }
}

/// Whether a search row runs one tree per search, so that `LaneWorker` can give each of its
/// lanes a world of its own (the paper's protocol; root-parallel rows fill the lanes with
/// their own trees and run world by world).
pub fn one_tree(driver: &Driver) -> bool {
    match driver {
        Driver::Search { prior, search, .. } => crate::mcts::searched_trees(search, prior.as_ref()) == 1,
        _ => false,
    }
}

/// A lane's episode in a `LaneWorker`.
struct LaneEpisode {
    index: u64,
    /// The world driven, alone in its batch (as `Worker`'s).
    world: WorldBatch,
    start_state: WorldStart,
    reward: f32,
    chosen: Vec<usize>,
    /// The option the last search chose (`SearchConfig::reuse_tree`) and whether the current
    /// search kept a subtree.
    last: Option<usize>,
    kept: bool,
    started: Instant,
}

/// Drives many worlds of a one-tree search row at once, mctx-style: the search group's
/// `LANES` lanes each hold another world's tree, so every batched tick of the search steps
/// up to `LANES` worlds' searches instead of one. A lane whose search finished executes the
/// chosen option in its own world for `replan_every` (as `run_observed_episode`), searches
/// again, and when its episode ends takes the next world. Each world's episode is the one
/// `Worker::run` drives, bit for bit: a tree's search never depends on the other lanes, and
/// each world keeps its own seed (`search_seed`) and tree stream.
pub struct LaneWorker {
    group: Group<RoadEnv>,
    engine: EngineConfig,
    generator: Arc<dyn Generator>,
    seed: u64,
    formulas: Vec<Option<u8>>,
    options: OptionSet,
    search: SearchConfig,
    /// World-ticks simulated: searches and executed ticks.
    pub ticks: u64,
}

impl LaneWorker {
    pub fn new(
        engine: &EngineConfig,
        generator: Arc<dyn Generator>,
        seed: u64,
        driver: &Driver,
    ) -> anyhow::Result<LaneWorker> {
        let Driver::Search {
            options,
            prior,
            search,
        } = driver
        else {
            anyhow::bail!("a lane worker drives search rows only");
        };
        let mut probe = WorldBatch::new(engine, generator.clone(), 1, seed, AutoReset::Disabled)?;
        let formulas = options.register(&mut probe)?;
        let option_ticks = ((search.option_duration / engine.time.dt).round() as u32).max(1);
        let env = RoadEnv::new(engine, options.clone(), prior.clone(), LANES, option_ticks)?;
        Ok(LaneWorker {
            group: Group::new(env, LANES, search.iterations, &probe.snapshot(0)),
            engine: engine.clone(),
            generator,
            seed,
            formulas,
            options: options.clone(),
            search: search.clone(),
            ticks: 0,
        })
    }

    /// Runs worlds taken from `next` (shared by every worker of the row) until none are left,
    /// passing each finished world's outcome and wall time, ms (from its start to its end, its
    /// lane sharing the ticks with the others), to `done`. Stops taking worlds once `cancel`
    /// is set.
    #[allow(clippy::too_many_arguments)]
    pub fn run(
        &mut self,
        env: &str,
        row: &str,
        next: &dyn Fn() -> Option<u64>,
        cancel: &crate::cancel::Cancel,
        done: &mut dyn FnMut(WorldOutcome, f64),
    ) -> anyhow::Result<()> {
        let dt = self.engine.time.dt;
        let replan = ((self.search.replan_every / dt).round() as u32).max(1);
        let mut lanes: Vec<Option<LaneEpisode>> = (0..LANES).map(|_| None).collect();
        let mut controls = [[0.0f32; 2]; 1];
        loop {
            // Lanes whose episode ended hand their lane to the next world (every other lane
            // is searching: a lane starts its next search as soon as it executed a plan).
            for (l, slot) in lanes.iter_mut().enumerate() {
                if slot.as_ref().is_some_and(|e| !e.world.status(0).done) {
                    continue;
                }
                if let Some(e) = slot.take() {
                    let (o, ms) = self.finish(env, row, e);
                    done(o, ms);
                }
                if cancel.is_cancelled() {
                    continue;
                }
                let Some(index) = next() else { continue };
                let mut world = WorldBatch::new(
                    &self.engine,
                    self.generator.clone(),
                    1,
                    self.seed,
                    AutoReset::Disabled,
                )?;
                self.options.register(&mut world)?;
                world.reset_world(0, index, 0);
                let mut e = LaneEpisode {
                    index,
                    start_state: world_start(&world),
                    world,
                    reward: 0.0,
                    chosen: Vec::new(),
                    last: None,
                    kept: false,
                    started: Instant::now(),
                };
                if !e.world.status(0).done {
                    self.begin_search(l, &mut e);
                }
                *slot = Some(e);
            }
            if lanes.iter().all(Option::is_none) {
                return Ok(());
            }
            let stop = if self.search.stop_when_decided {
                StopRule::EachTree
            } else {
                StopRule::Never
            };
            self.group.advance(&self.search, stop);
            // Lanes whose search just finished execute its choice in their world.
            for (l, slot) in lanes.iter_mut().enumerate() {
                let Some(e) = slot.as_mut() else { continue };
                if !self.group.tree_done(l) || e.world.status(0).done {
                    continue;
                }
                let r = self.group.tree_result(l, e.kept);
                self.ticks += r.ticks;
                e.last = Some(r.best);
                e.chosen.push(r.best);
                let option = self.options.options[r.best].clone();
                e.world.begin_option(0, self.formulas[r.best]);
                for _ in 0..replan {
                    controls[0] = option.act(&EgoObs::of(&e.world, 0));
                    e.world.step_serial(Some(&controls));
                    self.ticks += 1;
                    e.reward += e.world.rewards()[0];
                    if e.world.status(0).done || reached_goal(option.as_ref(), &e.world, 0) {
                        break;
                    }
                }
                if !e.world.status(0).done {
                    self.begin_search(l, e);
                }
            }
        }
    }

    /// Starts lane `l`'s search from its world's state (`Planner::plan` for one tree).
    fn begin_search(&mut self, l: usize, e: &mut LaneEpisode) {
        debug_assert!(self.group.tree_done(l), "lane {l} is still searching");
        let keep = if self.search.reuse_tree { e.last } else { None };
        let seed = search_seed(self.search.seed, e.index);
        let root = e.world.snapshot(0);
        e.kept = self
            .group
            .begin_tree(l, &self.search, &root, seed, 0, keep, &mut None, l);
    }

    /// A finished lane's outcome and wall time, ms (its start to its end).
    fn finish(&self, env: &str, row: &str, e: LaneEpisode) -> (WorldOutcome, f64) {
        let names: Vec<String> = e
            .chosen
            .iter()
            .map(|&o| self.options.options[o].name().to_string())
            .collect();
        let letters = e
            .chosen
            .iter()
            .map(|&o| self.options.options[o].letter())
            .collect();
        let ms = e.started.elapsed().as_secs_f64() * 1e3;
        (
            ended(
                &e.world,
                env,
                row,
                e.index,
                e.start_state,
                e.reward,
                names,
                letters,
            ),
            ms,
        )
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

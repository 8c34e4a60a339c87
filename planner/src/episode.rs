//! Driving one episode with replanning (SPEC section 10): search, execute the best option
//! for `replan_every` seconds (or until it ends), search again from the new state.

use std::time::Instant;

use tamp_engine::{Reason, WorldBatch};

use crate::mcts::{Planner, SearchResult};
use crate::options::{EgoObs, reached_goal};

/// One planning step of an episode.
#[derive(Clone, Debug)]
pub struct PlanStep {
    /// Tick of the episode at which the search started.
    pub tick: u32,
    pub result: SearchResult,
    /// Wall time of the search, ms.
    pub search_ms: f64,
}

/// How an episode went.
#[derive(Clone, Debug)]
pub struct EpisodeResult {
    pub reason: Reason,
    pub ticks: u32,
    pub reward: f32,
    pub steps: Vec<PlanStep>,
}

impl EpisodeResult {
    /// The executed options' names, one per planning step.
    pub fn options<'a>(&self, planner: &'a Planner) -> Vec<&'a str> {
        self.steps
            .iter()
            .map(|s| planner.options.options[s.result.best].name())
            .collect()
    }
}

/// Called after every executed tick with the world, the world index and the current plan.
pub type TickHook<'a> = dyn FnMut(&WorldBatch, usize, &PlanStep) + 'a;

/// Watches an episode: after each search (with the planner, whose trees are still those of
/// that search) and after each executed tick.
pub trait EpisodeObserver {
    fn on_plan(&mut self, _planner: &Planner, _step: &PlanStep) {}
    fn on_tick(&mut self, _world: &WorldBatch, _w: usize, _step: &PlanStep) {}
    /// Whether to end the episode now (a cancelled run); asked after every tick. The result
    /// then has `Reason::Running`.
    fn stop(&self) -> bool {
        false
    }
}

struct HookObserver<'h, 'a>(&'h mut TickHook<'a>);

impl EpisodeObserver for HookObserver<'_, '_> {
    fn on_tick(&mut self, world: &WorldBatch, w: usize, step: &PlanStep) {
        (self.0)(world, w, step)
    }
}

/// Drives world `w` of `world` (stepped alone with `step_serial`, so `world` should hold
/// only the worlds this caller drives) until its episode ends; `hook` sees every tick.
pub fn run_planned_episode(
    world: &mut WorldBatch,
    w: usize,
    planner: &mut Planner,
    formulas: &[Option<u8>],
    hook: &mut TickHook,
) -> EpisodeResult {
    run_observed_episode(world, w, planner, formulas, &mut HookObserver(hook))
}

/// `run_planned_episode` with an observer of searches and ticks.
pub fn run_observed_episode(
    world: &mut WorldBatch,
    w: usize,
    planner: &mut Planner,
    formulas: &[Option<u8>],
    observer: &mut dyn EpisodeObserver,
) -> EpisodeResult {
    let dt = world.config().time.dt;
    let replan = ((planner.cfg.replan_every / dt).round() as u32).max(1);
    let mut steps = Vec::new();
    let mut controls = vec![[0.0f32; 2]; world.len()];
    let mut reward = 0.0;
    while !world.status(w).done && !observer.stop() {
        let start = Instant::now();
        let result = planner.plan(&world.snapshot(w));
        let step = PlanStep {
            tick: world.status(w).tick,
            result,
            search_ms: start.elapsed().as_secs_f64() * 1e3,
        };
        observer.on_plan(planner, &step);
        let option = planner.options.options[step.result.best].clone();
        world.begin_option(w, formulas[step.result.best]);
        for _ in 0..replan {
            controls[w] = option.act(&EgoObs::of(world, w));
            world.step_serial(Some(&controls));
            reward += world.rewards()[w];
            observer.on_tick(world, w, &step);
            if world.status(w).done || reached_goal(option.as_ref(), world, w) || observer.stop() {
                break;
            }
        }
        steps.push(step);
    }
    let s = world.status(w);
    EpisodeResult {
        reason: s.reason,
        ticks: s.tick,
        reward,
        steps,
    }
}

//! TEMPLATE: the Default option, showing the whole learned-option contract in one file.
//!
//! To add an option, copy this file and change each numbered piece. A learned option is an
//! `OptionSpec` (this file: everything but the policy) paired with a DDPG actor by
//! `learned::LearnedOption`, which implements the planner's `DrivingOption`:
//!
//! 1. identity: `name` (also the checkpoint file stem `configs/pretrained/<name>.safetensors`)
//!    and `letter` (trees and pictures);
//! 2. `formula`: phi_o, the option's own LTL constraint (Spot syntax over the predicates of
//!    SPEC section 4 plus `in_initial_lane` / `in_target_lane`); the world checks it every
//!    tick after `begin_option`, next to the global rules, and a rejection is a terminal
//!    violation with the -200 penalty;
//! 3. `can_start`: the initiation condition (the planner only expands allowed options);
//! 4. `goal`: successful termination (the planner stops the option early; training ends the
//!    episode with `goal_reward`);
//! 5. `generator`: the option's own training worlds (a `tamp_engine::Generator`: a pure
//!    function of the world's `Rng`, so world (seed, index, episode) is reproducible);
//! 6. training termination: `max_ticks` (time limit, a truncation), `failed` / `fail_penalty`
//!    (training-only failures) and `survive_is_success` (options without a goal);
//! 7. `base_control` / `residual_scale`: the hand-coded law the actor corrects;
//! 8. the policy: not here. `tamp train option default` trains a DDPG actor on the
//!    `OptionEnv` built from this spec (observation: the ego features of
//!    `tamp_engine::features`, action `[a, psi_dot]` in the engine's bounds) and writes it
//!    as safetensors; `learned::learned_set` loads it next to this spec.
//!
//! Default (SPEC section 6): "drive down a straight road and stop at the stop sign"; trained
//! on roads with random vehicles but the ego's own lane clear.

use std::sync::Arc;

use tamp_engine::config::{EngineConfig, default_ego_x};
use tamp_engine::layout::{Layout, Road};
use tamp_engine::rng::Rng;
use tamp_engine::scenario::spawn_ego_on_curve;
use tamp_engine::{Generator, WorldSpec};

use super::EgoObs;
use super::stop::stopped_in_region;
use super::training::{OptionSpec, add_traffic, drive_in_lane, ego};

/// The Default option's spec.
pub struct DefaultOption;

impl OptionSpec for DefaultOption {
    // 1. Identity.
    fn name(&self) -> &'static str {
        "Default"
    }
    fn letter(&self) -> char {
        'D'
    }

    // 2. phi_o: none of its own; the global rules (stop at the stop sign, wait for priority)
    //    already say what "stay in lane and stop at the sign" must respect.
    fn formula(&self) -> Option<&'static str> {
        None
    }

    // 3. Initiation: anywhere on the road (it is the "Manual" prior's favourite) except where
    //    its goal already holds: stopped in the stop region it would end after one tick, and
    //    a search offered it there crept through the region one tick per replanning
    //    (ARCHITECTURE.md, departures). Wait is the option for that state.
    fn can_start(&self, obs: &EgoObs) -> bool {
        !stopped_in_region(obs)
    }

    // 4. Goal: stopped in the stop region (the world pays its +200 stop bonus on that tick,
    //    so no extra goal reward).
    fn goal(&self, obs: &EgoObs) -> bool {
        stopped_in_region(obs) && obs.option_ticks > 0
    }
    fn goal_reward(&self) -> f32 {
        0.0
    }

    // 5. Training worlds.
    fn generator(&self) -> Arc<dyn Generator> {
        Arc::new(DefaultWorlds)
    }

    // 6. Training termination: 25 s is ample for 45 m and a comfortable stop.
    fn max_ticks(&self) -> u32 {
        250
    }

    // 7. The base law the DDPG actor corrects (see `OptionSpec::base_control`): keep the
    //    lane, follow the stop profile and the car ahead.
    fn base_control(&self, obs: &EgoObs) -> [f32; 2] {
        drive_in_lane(obs)
    }
}

/// Default's training worlds: the ego placed as in the test environments (SPEC 3: x in
/// [0, 20] on the reference curve, so a comfortable stop in the region is always feasible),
/// and 0-5 random vehicles, none in the ego's lane of the main road.
pub struct DefaultWorlds;

impl Generator for DefaultWorlds {
    fn generate(&self, cfg: &EngineConfig, layout: &Layout, rng: &mut Rng, out: &mut WorldSpec) {
        out.clear();
        let e = spawn_ego_on_curve(cfg, layout, default_ego_x(), rng);
        let lane = e.lane;
        out.set_ego(ego(lane, e.s, e.v));
        let n = rng.below(6);
        add_traffic(cfg, layout, rng, out, n, &|v| {
            !(v.road == Road::Main && v.lane == lane)
        });
    }
}

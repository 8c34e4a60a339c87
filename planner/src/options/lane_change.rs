//! Left and Right: change lanes within 21 m where lane changes are allowed.

use std::sync::Arc;

use tamp_engine::config::EngineConfig;
use tamp_engine::layout::{Layout, Road};
use tamp_engine::rng::Rng;
use tamp_engine::{Generator, Predicate, WorldSpec};

use super::EgoObs;
use super::training::{OptionSpec, add_traffic, ego, follow_law, steer_to_lane, stop_law};

/// Before the stop region or past the intersection (where lane changes are allowed).
pub(super) fn lane_change_zone(obs: &EgoObs) -> bool {
    let l = &obs.params.layout;
    obs.ego.cx < l.stop_region[0][0] - 1.0 || obs.ego.cx > l.box_x[1] + l.half_length
}

/// Change into the other lane, entirely, within 21 m (goal); fail otherwise. `to_lane` 1 is
/// Left, 0 is Right.
pub struct LaneChange {
    pub to_lane: u8,
}

/// Distance budget of a lane change, m.
pub const LANE_CHANGE_DISTANCE: f32 = 21.0;

impl OptionSpec for LaneChange {
    fn name(&self) -> &'static str {
        if self.to_lane == 1 { "Left" } else { "Right" }
    }
    fn letter(&self) -> char {
        if self.to_lane == 1 { 'L' } else { 'R' }
    }
    fn can_start(&self, obs: &EgoObs) -> bool {
        obs.ego.lane != self.to_lane && lane_change_zone(obs)
    }
    fn goal(&self, obs: &EgoObs) -> bool {
        obs.ego.holds(Predicate::InTargetLane)
    }
    fn goal_reward(&self) -> f32 {
        200.0
    }
    fn failed(&self, obs: &EgoObs, start_x: f32) -> bool {
        obs.ego.cx - start_x > LANE_CHANGE_DISTANCE
    }
    fn generator(&self) -> Arc<dyn Generator> {
        Arc::new(LaneChangeWorlds {
            to_lane: self.to_lane,
        })
    }
    fn base_control(&self, obs: &EgoObs) -> [f32; 2] {
        let p = obs.params;
        let a = stop_law(obs)
            .min(follow_law(obs, 0))
            .clamp(p.accel_min, p.accel_max);
        [a, steer_to_lane(obs, self.to_lane)]
    }
    fn max_ticks(&self) -> u32 {
        100
    }
}

/// The ego in the lane it leaves, before the stop region (x in [0, 15], speed 5 m/s to the
/// limit) or past the intersection (x in [54, 60]); 0-4 random vehicles, none in the target
/// lane near the ego.
pub struct LaneChangeWorlds {
    pub to_lane: u8,
}

impl Generator for LaneChangeWorlds {
    fn generate(&self, cfg: &EngineConfig, layout: &Layout, rng: &mut Rng, out: &mut WorldSpec) {
        out.clear();
        let lane = 1 - self.to_lane;
        let x = if rng.chance(0.75) {
            rng.range_f32(0.0, 15.0)
        } else {
            rng.range_f32(54.0, 60.0)
        };
        let v = rng.range_f32(5.0, cfg.road.speed_limit);
        out.set_ego(ego(lane, x, v));
        let n = rng.below(5);
        let target = self.to_lane;
        add_traffic(cfg, layout, rng, out, n, &|c| {
            !(c.road == Road::Main && c.lane == target && (c.s - x).abs() < 40.0)
        });
    }
}

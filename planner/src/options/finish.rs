//! Finish: after the intersection, drive to the end of the section.

use std::sync::Arc;

use tamp_engine::config::EngineConfig;
use tamp_engine::layout::Layout;
use tamp_engine::rng::Rng;
use tamp_engine::{Generator, WorldSpec};

use super::EgoObs;
use super::training::{OptionSpec, accelerate, add_traffic, ego, follow_law, steer_to_lane};

/// Finish: past the intersection, drive to the end of the section (the world's goal, +200).
pub struct Finish;

impl OptionSpec for Finish {
    fn name(&self) -> &'static str {
        "Finish"
    }
    fn letter(&self) -> char {
        'E'
    }
    fn can_start(&self, obs: &EgoObs) -> bool {
        obs.ego.cx > obs.params.layout.box_x[1]
    }
    fn generator(&self) -> Arc<dyn Generator> {
        Arc::new(FinishWorlds)
    }
    fn base_control(&self, obs: &EgoObs) -> [f32; 2] {
        let p = obs.params;
        let a = accelerate(obs)
            .min(follow_law(obs, 0))
            .clamp(p.accel_min, p.accel_max);
        [a, steer_to_lane(obs, obs.start_lane)]
    }
    fn max_ticks(&self) -> u32 {
        150
    }
}

/// The ego just past the intersection (x in [54, 70], 3 m/s to the limit), 0-4 random
/// vehicles.
pub struct FinishWorlds;

impl Generator for FinishWorlds {
    fn generate(&self, cfg: &EngineConfig, layout: &Layout, rng: &mut Rng, out: &mut WorldSpec) {
        out.clear();
        let lane = rng.below(2) as u8;
        let v = rng.range_f32(3.0, cfg.road.speed_limit);
        out.set_ego(ego(lane, rng.range_f32(54.0, 70.0), v));
        let n = rng.below(5);
        add_traffic(cfg, layout, rng, out, n, &|_| true);
    }
}

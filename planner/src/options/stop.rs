//! Stop: brake to a stop in the stop region.

use std::sync::Arc;

use tamp_engine::config::EngineConfig;
use tamp_engine::layout::Layout;
use tamp_engine::rng::Rng;
use tamp_engine::{Generator, Predicate, WorldSpec};

use super::EgoObs;
use super::training::{OptionSpec, add_traffic, drive_in_lane, ego};

/// Stopped inside the stop region: Stop's goal, where Wait may start.
pub(super) fn stopped_in_region(obs: &EgoObs) -> bool {
    obs.ego.holds(Predicate::InStopRegion) && obs.ego.holds(Predicate::HasStoppedInStopRegion)
}

/// Stop: brake to a stop in the stop region (goal).
pub struct Stop;

impl OptionSpec for Stop {
    fn name(&self) -> &'static str {
        "Stop"
    }
    fn letter(&self) -> char {
        'S'
    }
    fn can_start(&self, obs: &EgoObs) -> bool {
        !obs.ego.holds(Predicate::HasStoppedInStopRegion)
    }
    fn goal(&self, obs: &EgoObs) -> bool {
        stopped_in_region(obs) && obs.option_ticks > 0
    }
    fn generator(&self) -> Arc<dyn Generator> {
        Arc::new(StopWorlds)
    }
    fn base_control(&self, obs: &EgoObs) -> [f32; 2] {
        drive_in_lane(obs)
    }
    fn max_ticks(&self) -> u32 {
        250
    }
}

/// The ego early on the main road (x in [0, 10], where stopping in the region is feasible) at
/// a speed up to the limit, with 0-5 random vehicles anywhere (they fit behind and ahead).
pub struct StopWorlds;

impl Generator for StopWorlds {
    fn generate(&self, cfg: &EngineConfig, layout: &Layout, rng: &mut Rng, out: &mut WorldSpec) {
        out.clear();
        let lane = rng.below(2) as u8;
        let v = rng.range_f32(0.6, 1.0) * cfg.road.speed_limit;
        out.set_ego(ego(lane, rng.range_f32(0.0, 10.0), v));
        let n = rng.below(6);
        add_traffic(cfg, layout, rng, out, n, &|_| true);
    }
}

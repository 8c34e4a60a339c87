//! Wait: stay stopped at the line until the ego has priority and the box is clear.

use std::sync::Arc;

use tamp_engine::config::EngineConfig;
use tamp_engine::layout::{Layout, Road};
use tamp_engine::rng::Rng;
use tamp_engine::{Generator, Kind, Predicate, VehicleSpec, WorldSpec};

use super::EgoObs;
use super::stop::stopped_in_region;
use super::training::{OptionSpec, accelerate, add_traffic, ego, follow_law, steer_to_lane};

/// Wait: stopped at the sign, wait for every vehicle with priority, then cross (goal: the
/// footprint centre past the intersection box). phi_o keeps it in the region or the box.
pub struct Wait;

impl OptionSpec for Wait {
    fn name(&self) -> &'static str {
        "Wait"
    }
    fn letter(&self) -> char {
        'W'
    }
    fn formula(&self) -> Option<&'static str> {
        Some("G (has_stopped_in_stop_region -> (in_stop_region | in_intersection))")
    }
    /// Stopped in the region (the paper's start), or crossing the box after that stop until
    /// the goal [ours]: the search replans every second, so without the second clause Wait was
    /// cut off in every crossing (136 of 136 validation handovers before the box exit) and Follow
    /// or Default, never trained in the box, drove the rest (docs/options.md, "Wait through the
    /// box").
    fn can_start(&self, obs: &EgoObs) -> bool {
        stopped_in_region(obs)
            || (obs.ego.holds(Predicate::HasStoppedInStopRegion)
                && obs.ego.holds(Predicate::InIntersection)
                && !self.goal(obs))
    }
    fn goal(&self, obs: &EgoObs) -> bool {
        obs.ego.cx >= obs.params.layout.box_x[1]
    }
    fn goal_reward(&self) -> f32 {
        200.0
    }
    fn generator(&self) -> Arc<dyn Generator> {
        Arc::new(WaitWorlds)
    }
    fn base_control(&self, obs: &EgoObs) -> [f32; 2] {
        let p = obs.params;
        let go = obs.ego.holds(Predicate::HigherPriority)
            && (obs.ego.holds(Predicate::IntersectionIsClear) || obs.ego.holds(Predicate::InIntersection));
        let a = if go {
            accelerate(obs).min(follow_law(obs, 0))
        } else {
            p.accel_min
        };
        [
            a.clamp(p.accel_min, p.accel_max),
            steer_to_lane(obs, obs.start_lane),
        ]
    }
    fn max_ticks(&self) -> u32 {
        300
    }
}

/// The ego just stopped somewhere in its stop region with its footprint short of the box
/// (centre uniform over [stop region start, box start - half length], 40-43 m), and 1-3
/// vehicles that stopped earlier (so have priority) waiting at the other stop positions: the
/// cross road's two lanes and the main road's other lane; 0-2 more random vehicles.
///
/// The paper's Wait "starts in a stop region". Until session 13 the ego started at the stop
/// point (42.5 m) only, but the options before Wait stop anywhere in the region: in
/// Learned / Learned's validation episodes (tree seed 0) the ego first stood at 40.0-42.83 m,
/// median 41.0 (docs/options.md, "Wait from where the options before it stop"), and the Wait
/// trained at the stop point succeeded in 68.2% of these worlds.
pub struct WaitWorlds;

/// Where Wait's training ego stands: its centre anywhere in the stop region from which its
/// footprint is short of the intersection box, m along the main road.
pub fn wait_start_range(layout: &Layout) -> [f32; 2] {
    [layout.stop_region[0][0], layout.box_x[0] - layout.half_length]
}

impl Generator for WaitWorlds {
    fn generate(&self, cfg: &EngineConfig, layout: &Layout, rng: &mut Rng, out: &mut WorldSpec) {
        out.clear();
        let lane = rng.below(2) as u8;
        let [lo, hi] = wait_start_range(layout);
        let mut me = ego(lane, rng.range_f32(lo, hi), 0.0);
        me.stopped_for = Some(0.0);
        out.set_ego(me);
        let slots = [(Road::Cross, 0u8), (Road::Cross, 1u8), (Road::Main, 1 - lane)];
        let want = 1 + rng.below(3);
        let first = rng.below(3) as usize;
        for k in 0..want as usize {
            let (road, l) = slots[(first + k) % 3];
            let mut v = VehicleSpec::new(Kind::Traffic, road, l, layout.stop_point[road as usize], 0.0);
            v.stopped_for = Some(rng.range_f32(0.5, 4.0));
            out.push(v);
        }
        let n = rng.below(3);
        add_traffic(cfg, layout, rng, out, n, &|v| {
            let r = v.road as usize;
            v.s < layout.stop_region[r][0] - 8.0 || v.s > layout.box_s[r][1] + 3.0
        });
    }
}

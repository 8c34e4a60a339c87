//! Follow: keep behind the car ahead in the initial lane (phi_o: `G in_initial_lane`), and
//! the worlds Follow and Pass train in: a car immediately ahead.

use std::sync::Arc;

use tamp_engine::config::EngineConfig;
use tamp_engine::layout::{Layout, Road};
use tamp_engine::rng::Rng;
use tamp_engine::scenario::reference_speed;
use tamp_engine::{Generator, Kind, VehicleSpec, WorldSpec};

use super::EgoObs;
use super::training::{OptionSpec, add_traffic, drive_in_lane, ego};

/// Follow: keep behind the car ahead in the initial lane (phi_o: `G in_initial_lane`).
pub struct Follow;

impl OptionSpec for Follow {
    fn name(&self) -> &'static str {
        "Follow"
    }
    fn letter(&self) -> char {
        'F'
    }
    fn formula(&self) -> Option<&'static str> {
        Some("G in_initial_lane")
    }
    fn generator(&self) -> Arc<dyn Generator> {
        Arc::new(LeaderWorlds { parked: false })
    }
    fn base_control(&self, obs: &EgoObs) -> [f32; 2] {
        drive_in_lane(obs)
    }
    fn max_ticks(&self) -> u32 {
        100
    }
    fn survive_is_success(&self) -> bool {
        true
    }
}

/// A car immediately ahead of the ego in its lane: a moving rule-following leader at a
/// feasible gap (`parked == false`), or a stopped car 15-37 m ahead (`parked == true`, the
/// second test environment's obstacle); 0-3 random vehicles elsewhere. With the stopped car,
/// the other lane of the main road is clear from the ego to 10 m past the stopped car
/// (`PASS_CLEAR_BEYOND`): a car there at the start makes most of these worlds impossible for
/// any controller (docs/options.md, "Pass"); traffic behind the ego and farther ahead stays.
pub struct LeaderWorlds {
    pub parked: bool,
}

/// How far past the stopped car the other lane is clear in Pass's training worlds, m.
pub const PASS_CLEAR_BEYOND: f32 = 10.0;

impl Generator for LeaderWorlds {
    fn generate(&self, cfg: &EngineConfig, layout: &Layout, rng: &mut Rng, out: &mut WorldSpec) {
        out.clear();
        let lane = rng.below(2) as u8;
        // Traffic may not share the ego's lane; with the stopped car, nor the stretch of the
        // other lane the ego passes through.
        let clear = if self.parked {
            let x = rng.range_f32(0.0, 10.0);
            out.set_ego(ego(lane, x, cfg.road.speed_limit));
            let s = rng.range_f32(x + 15.0, 37.0);
            out.push(VehicleSpec::new(Kind::Parked, Road::Main, lane, s, 0.0));
            x..=s + PASS_CLEAR_BEYOND
        } else {
            let s_l = rng.range_f32(30.0, 38.0);
            let v = reference_speed(cfg, layout.stop_point[0] - s_l);
            let gap = cfg.traffic.min_gap + v * v / (2.0 * cfg.traffic.max_brake) + rng.range_f32(0.5, 6.0);
            let s_e = (s_l - cfg.vehicle.length - gap).max(layout.half_length);
            out.set_ego(ego(lane, s_e, v));
            out.push(VehicleSpec::new(Kind::Traffic, Road::Main, lane, s_l, v));
            f32::INFINITY..=f32::INFINITY
        };
        let n = rng.below(4);
        add_traffic(cfg, layout, rng, out, n, &|v| {
            v.road != Road::Main || (v.lane != lane && !clear.contains(&v.s))
        });
    }
}

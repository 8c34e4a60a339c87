//! The paper's "Simple" action set: hand-coded options with no LTL-specific logic
//! (SPEC section 6): turn left / right at constant velocity, stop comfortably, stop
//! abruptly, stop at the next goal, accelerate to the speed limit.

use std::sync::Arc;

use tamp_engine::layout::Road;
use tamp_engine::math::{clamp, wrap_angle};
use tamp_engine::Predicate;

use super::{DrivingOption, EgoObs, OptionSet};

/// Steering towards a target lateral position (m, world y) with the traffic's lane keeping
/// gains, so hand-coded options drive like the rule-following actors.
fn steer_to(obs: &EgoObs, target_y: f32) -> f32 {
    let p = obs.params;
    let cy = obs.ego.cy;
    let e_lat = cy - target_y;
    let e_th = wrap_angle(obs.ego.theta);
    let psi_des = clamp(-(p.lateral_gain * e_lat + p.heading_gain * e_th), -p.psi_max, p.psi_max);
    clamp(p.steer_gain * (psi_des - obs.ego.psi), -p.psi_dot_max, p.psi_dot_max)
}

fn lane_centre(obs: &EgoObs, lane: u8) -> f32 {
    obs.params.layout.lane_centre_lat(Road::Main, lane)
}

/// Keep the lane the option started in.
fn keep_lane(obs: &EgoObs) -> f32 {
    steer_to(obs, lane_centre(obs, obs.start_lane))
}

/// Move into the neighbouring lane at constant speed.
pub struct Turn {
    /// Target lane: 1 is the left lane, 0 the right lane.
    pub to_lane: u8,
}

impl DrivingOption for Turn {
    fn name(&self) -> &str {
        if self.to_lane == 1 { "TurnLeft" } else { "TurnRight" }
    }
    fn letter(&self) -> char {
        if self.to_lane == 1 { 'L' } else { 'R' }
    }
    fn can_start(&self, obs: &EgoObs) -> bool {
        obs.ego.lane != self.to_lane
    }
    fn act(&self, obs: &EgoObs) -> [f32; 2] {
        [0.0, steer_to(obs, lane_centre(obs, self.to_lane))]
    }
}

/// Brake at a fixed deceleration in lane.
pub struct Brake {
    pub name: &'static str,
    pub letter: char,
    /// m/s^2, positive.
    pub decel: f32,
}

impl DrivingOption for Brake {
    fn name(&self) -> &str {
        self.name
    }
    fn letter(&self) -> char {
        self.letter
    }
    fn act(&self, obs: &EgoObs) -> [f32; 2] {
        [-self.decel, keep_lane(obs)]
    }
}

/// Drive the reference speed profile: brake to stop at the stop point, then (after a stop)
/// up to the speed limit. Ends when stopped in the stop region.
pub struct StopAtGoal;

impl DrivingOption for StopAtGoal {
    fn name(&self) -> &str {
        "StopAtGoal"
    }
    fn letter(&self) -> char {
        'G'
    }
    fn act(&self, obs: &EgoObs) -> [f32; 2] {
        let p = obs.params;
        let stopped = obs.ego.holds(Predicate::HasStoppedInStopRegion);
        let v = obs.ego.v;
        let d = p.layout.stop_point[0] - obs.ego.cx;
        let a = if stopped || d < -p.layout.half_length {
            p.idm_a * (1.0 - (v / p.speed_limit).powi(4))
        } else if d <= 0.05 {
            p.accel_min
        } else {
            // The constant deceleration that ends at the stop point, once it is needed.
            let need = v * v / (2.0 * d);
            if need >= p.idm_b { -need } else { p.idm_a * (1.0 - (v / p.speed_limit).powi(4)) }
        };
        [clamp(a, p.accel_min, p.accel_max), keep_lane(obs)]
    }
    fn goal(&self, obs: &EgoObs) -> bool {
        obs.ego.holds(Predicate::HasStoppedInStopRegion) && obs.ego.v <= obs.params.stop_speed && obs.option_ticks > 0
    }
}

/// Accelerate to the speed limit in lane.
pub struct Accelerate;

impl DrivingOption for Accelerate {
    fn name(&self) -> &str {
        "Accelerate"
    }
    fn letter(&self) -> char {
        'A'
    }
    fn act(&self, obs: &EgoObs) -> [f32; 2] {
        let p = obs.params;
        let v = obs.ego.v / p.speed_limit;
        [clamp(p.idm_a * (1.0 - v * v * v * v), p.accel_min, p.accel_max), keep_lane(obs)]
    }
}

/// The Simple set; its default ("stay in lane") option is StopAtGoal, which drives the road's
/// reference speed profile in lane.
pub fn simple_set() -> OptionSet {
    OptionSet {
        name: "simple".into(),
        options: vec![
            Arc::new(StopAtGoal),
            Arc::new(Accelerate),
            Arc::new(Brake { name: "StopComfortably", letter: 'C', decel: 1.0 }),
            Arc::new(Brake { name: "StopAbruptly", letter: 'B', decel: 2.0 }),
            Arc::new(Turn { to_lane: 1 }),
            Arc::new(Turn { to_lane: 0 }),
        ],
        default: 0,
    }
}

//! The paper's "Simple" action set: hand-coded options with no LTL-specific logic
//! (SPEC section 6): turn left / right at constant velocity, stop comfortably, stop
//! abruptly, stop at the next goal, accelerate to the speed limit.

use std::sync::Arc;

use tamp_engine::Predicate;
use tamp_engine::layout::Road;
use tamp_engine::math::{clamp, wrap_angle};

use super::{DrivingOption, EgoObs, OptionSet};

/// Steering towards a target lateral position (m, world y): a desired steering angle from
/// the lateral and heading errors, tracked by a steering-rate servo.
fn steer_with(obs: &EgoObs, target_y: f32, lateral_gain: f32, heading_gain: f32) -> f32 {
    let p = obs.params;
    let e_lat = obs.ego.cy - target_y;
    let e_th = wrap_angle(obs.ego.theta);
    let psi_des = clamp(
        -(lateral_gain * e_lat + heading_gain * e_th),
        -p.psi_max,
        p.psi_max,
    );
    clamp(
        p.steer_gain * (psi_des - obs.ego.psi),
        -p.psi_dot_max,
        p.psi_dot_max,
    )
}

/// Lane keeping with the traffic's gains, so hand-coded options drive like the actors.
fn steer_to(obs: &EgoObs, target_y: f32) -> f32 {
    steer_with(obs, target_y, obs.params.lateral_gain, obs.params.heading_gain)
}

/// Lane-change gains [ours]: about 2 s from lane centre to lane centre at the speed limit,
/// without overshoot (tested below).
const TURN_LATERAL_GAIN: f32 = 0.12;
const TURN_HEADING_GAIN: f32 = 0.9;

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
    fn reads_features(&self) -> bool {
        false
    }
    fn name(&self) -> &str {
        if self.to_lane == 1 {
            "TurnLeft"
        } else {
            "TurnRight"
        }
    }
    fn letter(&self) -> char {
        if self.to_lane == 1 { 'L' } else { 'R' }
    }
    fn can_start(&self, obs: &EgoObs) -> bool {
        obs.ego.lane != self.to_lane
    }
    fn has_goal(&self) -> bool {
        false // no goal: it runs its whole duration
    }
    fn act(&self, obs: &EgoObs) -> [f32; 2] {
        [
            0.0,
            steer_with(
                obs,
                lane_centre(obs, self.to_lane),
                TURN_LATERAL_GAIN,
                TURN_HEADING_GAIN,
            ),
        ]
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
    fn reads_features(&self) -> bool {
        false
    }
    fn name(&self) -> &str {
        self.name
    }
    fn letter(&self) -> char {
        self.letter
    }
    fn has_goal(&self) -> bool {
        false // no goal: it runs its whole duration
    }
    fn act(&self, obs: &EgoObs) -> [f32; 2] {
        [-self.decel, keep_lane(obs)]
    }
}

/// Stop at the next goal (SPEC 6): brake on the reference profile to the stop point and stay
/// stopped there for the option's whole duration; only Accelerate (or a turn) moves off again.
/// Past the stop region the next goal is the end of the section, so it drives on at the limit.
/// No goal condition ends it early: it does what its name says for as long as it runs.
pub struct StopAtGoal;

impl DrivingOption for StopAtGoal {
    fn reads_features(&self) -> bool {
        false
    }
    fn name(&self) -> &str {
        "StopAtGoal"
    }
    fn letter(&self) -> char {
        'G'
    }
    fn has_goal(&self) -> bool {
        false // no goal: it runs its whole duration
    }
    fn act(&self, obs: &EgoObs) -> [f32; 2] {
        let p = obs.params;
        let stopped = obs.ego.holds(Predicate::HasStoppedInStopRegion);
        let v = obs.ego.v;
        let d = p.layout.stop_point[0] - obs.ego.cx;
        let cruise = p.idm_a * (1.0 - (v / p.speed_limit).powi(4));
        let a = if stopped && obs.ego.holds(Predicate::InStopRegion) {
            p.accel_min // hold at the line
        } else if stopped || d < -p.layout.half_length {
            cruise
        } else if d <= 0.05 {
            p.accel_min
        } else {
            // The constant deceleration that ends at the stop point, once it is needed.
            let need = v * v / (2.0 * d);
            if need >= p.idm_b { -need } else { cruise }
        };
        [clamp(a, p.accel_min, p.accel_max), keep_lane(obs)]
    }
}

/// Accelerate to the speed limit in lane.
pub struct Accelerate;

impl DrivingOption for Accelerate {
    fn reads_features(&self) -> bool {
        false
    }
    fn name(&self) -> &str {
        "Accelerate"
    }
    fn letter(&self) -> char {
        'A'
    }
    fn has_goal(&self) -> bool {
        false // no goal: it runs its whole duration
    }
    fn act(&self, obs: &EgoObs) -> [f32; 2] {
        let p = obs.params;
        let v = obs.ego.v / p.speed_limit;
        [
            clamp(p.idm_a * (1.0 - v * v * v * v), p.accel_min, p.accel_max),
            keep_lane(obs),
        ]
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
            Arc::new(Brake {
                name: "StopComfortably",
                letter: 'C',
                decel: 1.0,
            }),
            Arc::new(Brake {
                name: "StopAbruptly",
                letter: 'B',
                decel: 2.0,
            }),
            Arc::new(Turn { to_lane: 1 }),
            Arc::new(Turn { to_lane: 0 }),
        ],
        default: 0,
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use tamp_engine::layout::Road;
    use tamp_engine::scenario::{Kind, VehicleSpec, WorldSpec};
    use tamp_engine::{AutoReset, EngineConfig, Predicate, ScenarioSet, TrafficScenario, WorldBatch};

    use super::*;

    fn world(x: f32, lane: u8, v: f32) -> WorldBatch {
        let cfg = EngineConfig::default();
        let sc = ScenarioSet::default().get("no-stopped-car").unwrap().clone();
        let mut b = WorldBatch::new(
            &cfg,
            Arc::new(TrafficScenario::new(sc)),
            1,
            0,
            AutoReset::Disabled,
        )
        .unwrap();
        let mut spec = WorldSpec::default();
        spec.set_ego(VehicleSpec::new(Kind::Ego, Road::Main, lane, x, v));
        b.load_world(0, &spec);
        b
    }

    fn drive(b: &mut WorldBatch, o: &dyn DrivingOption, ticks: usize) {
        b.begin_option(0, None);
        for _ in 0..ticks {
            let u = o.act(&EgoObs::of(b, 0));
            b.step(Some(&[u]));
        }
    }

    #[test]
    fn turns_change_lane_within_two_and_a_half_seconds_without_leaving_the_road() {
        for (from, to) in [(0u8, 1u8), (1, 0)] {
            let mut b = world(0.0, from, 11.0);
            let turn = Turn { to_lane: to };
            let mut max_dev: f32 = 0.0;
            b.begin_option(0, None);
            for _ in 0..25 {
                let u = turn.act(&EgoObs::of(&b, 0));
                b.step(Some(&[u]));
                let target = b.params().layout.lane_centre_lat(Road::Main, to);
                let start = b.params().layout.lane_centre_lat(Road::Main, from);
                let y = b.vehicle(0, 0).unwrap().cy;
                // Overshoot beyond the target lane centre, away from the start.
                max_dev = max_dev.max((y - target) * (target - start).signum());
            }
            let ego = b.vehicle(0, 0).unwrap();
            assert!(ego.holds(Predicate::InTargetLane), "{from}->{to}: y = {}", ego.cy);
            assert_eq!(b.status(0).reason, tamp_engine::Reason::Running);
            assert!(max_dev < 0.6, "{from}->{to}: overshoot {max_dev}");
            assert!((ego.v - 11.0).abs() < 1e-4, "constant velocity");
        }
    }

    /// `has_goal() == false` lets drivers skip `goal`: it must then never hold. Each Simple
    /// option driven from starts before, at and past the stop region, in both lanes.
    #[test]
    fn options_that_declare_no_goal_never_reach_one() {
        let set = simple_set();
        let skipping: Vec<_> = set.options.iter().filter(|o| !o.has_goal()).collect();
        assert_eq!(
            skipping.len(),
            set.options.len(),
            "every Simple option runs its whole duration"
        );
        for o in skipping {
            for (x, lane, v) in [(0.0, 0u8, 9.0), (30.0, 1, 6.0), (41.0, 0, 0.0), (48.0, 1, 4.0)] {
                let mut b = world(x, lane, v);
                b.begin_option(0, None);
                for t in 0..60 {
                    assert!(
                        !o.goal(&EgoObs::of(&b, 0)),
                        "{} at tick {t} from x = {x}",
                        o.name()
                    );
                    let u = o.act(&EgoObs::of(&b, 0));
                    b.step(Some(&[u]));
                    if b.status(0).done {
                        break;
                    }
                }
            }
        }
    }

    #[test]
    fn stop_at_goal_stops_in_the_stop_region_and_holds_until_accelerate() {
        let mut b = world(5.0, 0, 9.0);
        let o = StopAtGoal;
        b.begin_option(0, None);
        let mut stopped_at = None;
        for t in 0..300 {
            let u = o.act(&EgoObs::of(&b, 0));
            b.step(Some(&[u]));
            let ego = b.vehicle(0, 0).unwrap();
            if stopped_at.is_none() && ego.holds(Predicate::HasStoppedInStopRegion) {
                stopped_at = Some((t, ego.cx));
            }
            if stopped_at.is_some() {
                assert!(ego.v <= b.params().stop_speed, "tick {t}: moved off at {}", ego.v);
            }
        }
        let (t, x) = stopped_at.expect("stopped");
        assert!(t < 150 && (x - 42.5).abs() < 1.0, "stopped at {x} (tick {t})");
        assert!(!o.goal(&EgoObs::of(&b, 0)), "no early end: it holds");
        assert_eq!(b.status(0).reason, tamp_engine::Reason::Running);
        drive(&mut b, &Accelerate, 10);
        assert!(b.vehicle(0, 0).unwrap().v > 0.5, "Accelerate moves off");
    }

    #[test]
    fn brakes_and_accelerate_do_what_they_say() {
        let mut b = world(0.0, 0, 10.0);
        drive(
            &mut b,
            &Brake {
                name: "b",
                letter: 'b',
                decel: 2.0,
            },
            10,
        );
        assert!((b.vehicle(0, 0).unwrap().v - 8.0).abs() < 1e-4);
        drive(&mut b, &Accelerate, 30);
        let v = b.vehicle(0, 0).unwrap().v;
        assert!(v > 9.5 && v <= b.params().speed_limit, "v = {v}");
    }
}

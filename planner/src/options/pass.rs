//! Pass: drive on with a car immediately ahead, changing lanes where the gap allows; its
//! hand-coded law (the residual ablation's base).

use std::sync::Arc;

use tamp_engine::Generator;
use tamp_engine::layout::Road;

use super::EgoObs;
use super::follow::LeaderWorlds;
use super::lane_change::lane_change_zone;
use super::training::{OptionSpec, follow_law, stop_law};

/// Pass: drive on with a car immediately ahead; unlike Follow, it may change lanes.
pub struct Pass;

impl OptionSpec for Pass {
    fn name(&self) -> &'static str {
        "Pass"
    }
    fn letter(&self) -> char {
        'P'
    }
    fn can_start(&self, obs: &EgoObs) -> bool {
        lane_change_zone(obs)
    }
    /// The paper's: "Follow and Pass options on scenarios where another car is immediately
    /// ahead of the agent", Follow's worlds. (A stopped car ahead, `residual_generator`, gave
    /// the pure actor 0.0% over every setting tried: docs/options.md, "Pass".)
    fn generator(&self) -> Arc<dyn Generator> {
        Arc::new(LeaderWorlds { parked: false })
    }
    /// The residual Pass and its base law **[ours]**: the stopped car 15-37 m ahead that
    /// `pass_law` was written for.
    fn residual_generator(&self) -> Option<Arc<dyn Generator>> {
        Some(Arc::new(LeaderWorlds { parked: true }))
    }
    fn base_control(&self, obs: &EgoObs) -> [f32; 2] {
        pass_law(obs)
    }
    /// 0.2, not the default 0.5 **[ours]**: the base law alone survives 99.3% of the held-out
    /// worlds, and at 0.5 the 200 k-step actor steered it off the road in 12% of them (85.6%
    /// success; 0.2 gave 97.8%, 0.1 88.8%, all at seed 1: see docs/options.md).
    fn residual_scale(&self) -> f32 {
        0.2
    }
    fn max_ticks(&self) -> u32 {
        100
    }
    fn survive_is_success(&self) -> bool {
        true
    }
}

/// A neighbour of the ego read off its feature block: centre distance along the road (+ ahead),
/// speed and acceleration.
#[derive(Clone, Copy, Debug)]
struct Neighbour {
    dx: f32,
    v: f32,
    a: f32,
}

/// Neighbour block `k` of the features (`tamp_engine::features::NEIGHBOURS`), if present
/// (within the feature horizon).
fn neighbour(obs: &EgoObs, k: usize) -> Option<Neighbour> {
    let p = obs.params;
    let o = tamp_engine::features::neighbour_offset(k);
    let h = obs.features[o];
    if h == 0.0 {
        return None;
    }
    let d = (1.0 - h.abs()) * p.horizon;
    Some(Neighbour {
        // h = response(x_ego - x_j): negative for a vehicle ahead.
        dx: if h < 0.0 { d } else { -d },
        v: obs.features[o + 2] * p.v_max,
        a: obs.features[o + 3] * p.accel_max.max(-p.accel_min),
    })
}

/// Pass's lane change: `steer_to_lane`'s law with three times the lateral gain and twice the
/// heading gain (about 1 s instead of 2 s at the speed limit, still well damped), so the ego
/// clears a stopped car 15 m ahead.
fn pass_steer(obs: &EgoObs, lane: u8) -> f32 {
    let p = obs.params;
    let target = p.layout.lane_centre_lat(Road::Main, lane);
    let e_lat = obs.ego.cy - target;
    let e_th = tamp_engine::math::wrap_angle(obs.ego.theta);
    let psi_des =
        (-(3.0 * p.lateral_gain * e_lat + 2.0 * p.heading_gain * e_th)).clamp(-p.psi_max, p.psi_max);
    (p.steer_gain * (psi_des - obs.ego.psi)).clamp(-p.psi_dot_max, p.psi_dot_max)
}

/// Pass's base law **[ours]** (see docs/options.md, "Pass"). Still in the lane it started in,
/// the ego merges into the other lane when the gap there is acceptable: the car ahead in that
/// lane can be followed (closing it needs at most the brake bound, on top of that car's own
/// braking) and the car behind is clear (1 m plus 1.5 s of its excess speed); meanwhile it
/// brakes with the stop profile and for the car ahead in its lane, and at the brake bound
/// while the other lane has a car within the feature horizon and the gap is not acceptable.
/// When the car ahead in its lane is less than 0.9 s away it merges anyway (braking hard):
/// staying means a certain collision. In the other lane: lane keeping, the stop profile and
/// following.
pub fn pass_law(obs: &EgoObs) -> [f32; 2] {
    let p = obs.params;
    let target = 1 - obs.start_lane;
    let in_lane = stop_law(obs).min(follow_law(obs, 0));
    if obs.ego.lane == target {
        // Past the lane line: the neighbour blocks are now the new lane's.
        return [in_lane.clamp(p.accel_min, p.accel_max), pass_steer(obs, target)];
    }
    let v = obs.ego.v;
    let margin = 1.0;
    let ahead = neighbour(obs, 2);
    let behind = neighbour(obs, 3);
    let ahead_ok = ahead.is_none_or(|n| {
        let gap = n.dx - p.length;
        let closing = (v - n.v).max(0.0);
        gap > margin && closing * closing / (2.0 * (gap - 0.5 * margin)) + (-n.a).max(0.0) <= p.max_brake
    });
    let behind_ok = behind.is_none_or(|n| -n.dx - p.length > margin + 1.5 * (n.v - v).max(0.0));
    let close = neighbour(obs, 0).is_some_and(|n| n.dx - p.length < 0.9 * v);
    let busy = ahead.is_some() || behind.is_some();
    let a = if !busy {
        in_lane
    } else if ahead_ok && behind_ok {
        in_lane.min(follow_law(obs, 2))
    } else {
        p.accel_min
    };
    let lane = if (ahead_ok && behind_ok) || close {
        target
    } else {
        obs.start_lane
    };
    [a.clamp(p.accel_min, p.accel_max), pass_steer(obs, lane)]
}

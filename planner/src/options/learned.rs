//! The paper's eight learned options (SPEC section 6): Default (see `default.rs`, the
//! template), Follow, Pass, Stop, Wait, Left, Right, Finish. Each is an `OptionSpec` (formula,
//! initiation, goal, training worlds, training termination); `LearnedOption` pairs a spec with
//! its DDPG actor and is what the planner runs.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use tamp_engine::config::EngineConfig;
use tamp_engine::layout::{Layout, Road};
use tamp_engine::rng::Rng;
use tamp_engine::scenario::reference_speed;
use tamp_engine::{FEATURES, Generator, Kind, Predicate, VehicleSpec, WorldSpec};
use tamp_learners::Mlp;

use super::default::DefaultOption;
use super::training::{
    Control, Controlled, OptionSpec, accelerate, add_traffic, compose, drive_in_lane, ego, follow_law,
    steer_to_lane, stop_law,
};
use super::{DrivingOption, EgoObs, OptionSet};

fn stopped_in_region(obs: &EgoObs) -> bool {
    obs.ego.holds(Predicate::InStopRegion) && obs.ego.holds(Predicate::HasStoppedInStopRegion)
}

/// Before the stop region or past the intersection (where lane changes are allowed).
fn lane_change_zone(obs: &EgoObs) -> bool {
    let l = &obs.params.layout;
    obs.ego.cx < l.stop_region[0][0] - 1.0 || obs.ego.cx > l.box_x[1] + l.half_length
}

// ---------------------------------------------------------------------------------------
// Follow / Pass: another car immediately ahead.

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

// ---------------------------------------------------------------------------------------
// Stop / Wait: the stop sign.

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
    fn can_start(&self, obs: &EgoObs) -> bool {
        stopped_in_region(obs)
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

/// The ego stopped at its stop point (it just stopped), and 1-3 vehicles that stopped
/// earlier (so have priority) waiting at the other stop positions: the cross road's two lanes
/// and the main road's other lane; 0-2 more random vehicles.
pub struct WaitWorlds;

impl Generator for WaitWorlds {
    fn generate(&self, cfg: &EngineConfig, layout: &Layout, rng: &mut Rng, out: &mut WorldSpec) {
        out.clear();
        let lane = rng.below(2) as u8;
        let mut me = ego(lane, layout.stop_point[0], 0.0);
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

// ---------------------------------------------------------------------------------------
// Left / Right: lane changes within 21 m.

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

// ---------------------------------------------------------------------------------------
// Finish: after the intersection, drive to the end.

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

// ---------------------------------------------------------------------------------------
// The set.

/// The eight option specs in the paper's order; index 0 (Default) is the "Manual" prior's.
pub fn all_specs() -> Vec<Arc<dyn OptionSpec>> {
    vec![
        Arc::new(DefaultOption),
        Arc::new(Follow),
        Arc::new(Pass),
        Arc::new(Stop),
        Arc::new(Wait),
        Arc::new(LaneChange { to_lane: 1 }),
        Arc::new(LaneChange { to_lane: 0 }),
        Arc::new(Finish),
    ]
}

/// A spec by name (case-insensitive).
pub fn spec_by_name(name: &str) -> Option<Arc<dyn OptionSpec>> {
    all_specs()
        .into_iter()
        .find(|s| s.name().eq_ignore_ascii_case(name))
}

/// A learned option: its spec and its DDPG actor (features -> `[a, psi_dot]`); without an
/// actor (`Control::BaseLaw`) the actor's output is zero, so the spec's law drives alone.
pub struct LearnedOption {
    pub spec: Arc<dyn OptionSpec>,
    pub actor: Option<Mlp>,
}

impl DrivingOption for LearnedOption {
    fn name(&self) -> &str {
        self.spec.name()
    }
    fn letter(&self) -> char {
        self.spec.letter()
    }
    fn formula(&self) -> Option<&str> {
        self.spec.formula()
    }
    fn can_start(&self, obs: &EgoObs) -> bool {
        self.spec.can_start(obs)
    }
    fn act(&self, obs: &EgoObs) -> [f32; 2] {
        let mut u = [0.0f32; 2];
        if let Some(actor) = &self.actor {
            actor.forward(obs.features, &mut u);
        }
        compose(self.spec.as_ref(), obs, u)
    }
    fn goal(&self, obs: &EgoObs) -> bool {
        self.spec.goal(obs)
    }
}

/// Where a policy's file lives in a directory of exported policies.
pub fn policy_path(dir: &Path, stem: &str) -> PathBuf {
    dir.join(format!("{}.safetensors", stem.to_ascii_lowercase()))
}

/// Loads an exported policy, checking its input and output widths.
pub fn load_policy(path: &Path, out_dim: usize) -> anyhow::Result<Mlp> {
    if !path.is_file() {
        anyhow::bail!(
            "policy file {} is missing (train it with `tamp train`)",
            path.display()
        );
    }
    let mlp = Mlp::from_safetensors(path).map_err(|e| anyhow::anyhow!("{e}"))?;
    check_widths(mlp, path, out_dim)
}

/// [`load_policy`] of a policy file's bytes (one compiled into a binary); `path` names it.
pub fn load_policy_bytes(bytes: &[u8], path: &Path, out_dim: usize) -> anyhow::Result<Mlp> {
    let mlp = Mlp::from_safetensors_bytes(bytes, path).map_err(|e| anyhow::anyhow!("{e}"))?;
    check_widths(mlp, path, out_dim)
}

fn check_widths(mlp: Mlp, path: &Path, out_dim: usize) -> anyhow::Result<Mlp> {
    if mlp.in_dim() != FEATURES || mlp.out_dim() != out_dim {
        anyhow::bail!(
            "policy file {}: network is {} -> {}, expected {FEATURES} -> {out_dim}",
            path.display(),
            mlp.in_dim(),
            mlp.out_dim()
        );
    }
    Ok(mlp)
}

/// The eight specs under `control`, in `all_specs` order.
pub fn specs(control: Control) -> Vec<Arc<dyn OptionSpec>> {
    all_specs()
        .into_iter()
        .map(|spec| Arc::new(Controlled::new(spec, control)) as Arc<dyn OptionSpec>)
        .collect()
}

/// The name of the option set of each control (also its learned prior's file stem suffix).
pub fn set_name(control: Control) -> &'static str {
    match control {
        Control::Pure => "learned",
        Control::Residual => "residual",
        Control::BaseLaw => "base",
    }
}

/// The eight options under `control`; actors (pure, residual) from
/// `dir/<Control::stem>.safetensors`.
pub fn option_set(dir: &Path, control: Control) -> anyhow::Result<OptionSet> {
    option_set_with(control, |stem| load_policy(&policy_path(dir, stem), 2))
}

/// The eight options under `control`, each actor (pure, residual) from `actor(stem)` with
/// the policy file stem of `Control::stem` (the Python package reads compiled-in policies).
pub fn option_set_with(
    control: Control,
    mut actor: impl FnMut(&str) -> anyhow::Result<Mlp>,
) -> anyhow::Result<OptionSet> {
    let mut options: Vec<Arc<dyn DrivingOption>> = Vec::new();
    for spec in specs(control) {
        let actor = match control {
            Control::BaseLaw => None,
            _ => Some(actor(&control.stem(spec.name()))?),
        };
        options.push(Arc::new(LearnedOption { spec, actor }));
    }
    Ok(OptionSet {
        name: set_name(control).into(),
        options,
        default: 0,
    })
}

/// The learned option set of the paper (pure DDPG actors), from `dir/<name>.safetensors`.
pub fn learned_set(dir: &Path) -> anyhow::Result<OptionSet> {
    option_set(dir, Control::Pure)
}

/// The shipped policies: `$TAMP_PRETRAINED` if set and not empty, else this source tree's
/// `configs/pretrained` (an empty value is unset, not the current directory).
pub fn pretrained_dir() -> PathBuf {
    match std::env::var_os("TAMP_PRETRAINED") {
        Some(d) if !d.is_empty() => PathBuf::from(d),
        _ => Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/pretrained"),
    }
}

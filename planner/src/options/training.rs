//! The training half of the option contract (SPEC section 6, issue 5).
//!
//! `DrivingOption` (in `mod.rs`) is what the planner runs. A *learned* option also needs what
//! its training needs: its own training worlds (a `Generator`), a goal reward, and the
//! termination used while training (goal, a training-only failure such as Left/Right's 21 m
//! budget, and a time limit). `OptionSpec` carries all of it; `default.rs` is the documented
//! template that shows every piece in one file, `learned.rs` holds the other seven.
//!
//! The low-level policy itself is not part of the spec: `learned::LearnedOption` pairs a spec
//! with a DDPG actor (`tamp_learners::Mlp`) and implements `DrivingOption`.

use std::sync::Arc;

use tamp_engine::config::EngineConfig;
use tamp_engine::layout::{Layout, Road};
use tamp_engine::rng::Rng;
use tamp_engine::scenario::feasible_gap;
use tamp_engine::{Generator, Kind, VehicleSpec, WorldSpec};

use super::EgoObs;
use crate::choice::{Choice, Named};

/// How a training episode of an option ended (also the columns of `tamp train eval`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Outcome {
    /// The option's goal (or the world's goal, leaving the section at its end).
    Success,
    /// A rejected LTL formula (a global rule or the option's phi_o).
    Violation,
    Collision,
    /// Anything else: off the road, a training-only failure, or the time limit without goal.
    Other,
}

/// Everything about an option except its low-level policy: see `default.rs` for the template.
pub trait OptionSpec: Send + Sync {
    /// Display name, e.g. "Default" (also the checkpoint's file stem, lower-cased).
    fn name(&self) -> &'static str;
    /// One letter for trees and pictures.
    fn letter(&self) -> char;
    /// The option's LTL formula phi_o (Spot syntax), checked every tick while it runs.
    fn formula(&self) -> Option<&'static str> {
        None
    }
    /// Initiation condition: where the planner (and the high-level DQN) may start it.
    fn can_start(&self, _obs: &EgoObs) -> bool {
        true
    }
    /// Successful termination (planning and training alike).
    fn goal(&self, _obs: &EgoObs) -> bool {
        false
    }
    /// Training worlds: where the option starts when it is trained and evaluated.
    fn generator(&self) -> Arc<dyn Generator>;
    /// Training worlds of the residual and base-law controls where they are not
    /// `generator`'s (Pass: the stopped car its hand-coded law was written for, **[ours]**);
    /// `None`: the same worlds under every control.
    fn residual_generator(&self) -> Option<Arc<dyn Generator>> {
        None
    }
    /// Reward added on the tick the goal is reached (on top of the world's own reward, which
    /// already pays the +200 stop and exit bonuses).
    fn goal_reward(&self) -> f32 {
        0.0
    }
    /// A training-only failure, checked after the goal; `start_x` is the ego's centre x when
    /// the option started (Left/Right: no lane change within 21 m).
    fn failed(&self, _obs: &EgoObs, _start_x: f32) -> bool {
        false
    }
    /// Reward added on such a failure (terminal).
    fn fail_penalty(&self) -> f32 {
        -200.0
    }
    /// Time limit of one training episode, ticks (a truncation: the learner bootstraps).
    fn max_ticks(&self) -> u32;
    /// Whether reaching the time limit without any failure counts as success (options with no
    /// goal of their own, such as Follow and Pass).
    fn survive_is_success(&self) -> bool {
        false
    }
    /// The hand-coded base law an actor corrects under `Control::Residual` (residual policy
    /// learning, **[ours]**, an ablation): the control is `clamp(base + residual_scale *
    /// actor(features))`. A zero base and scale 1 is the paper's pure actor, which
    /// `Controlled` with `Control::Pure` (the default) applies to every option.
    fn base_control(&self, _obs: &EgoObs) -> [f32; 2] {
        [0.0, 0.0]
    }
    /// Scale of the actor's output around the base law.
    fn residual_scale(&self) -> f32 {
        0.5
    }
}

/// How a learned option turns its actor's output into a control.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Control {
    /// control = actor(features), the tanh output mapped to the bounds: the paper's DDPG
    /// options (SPEC 6, 9), the Learned rows of Table 1, the default of training.
    Pure,
    /// control = clamp(base law + residual_scale * actor(features)): residual policy learning
    /// over the spec's hand-coded law **[ours]**: the Residual / Learned ablation row.
    Residual,
    /// control = the hand-coded base law alone, no actor: an ablation ("Base laws / Learned").
    BaseLaw,
}

impl Control {
    /// The policy file stem of option `name` under this control ("default",
    /// "residual_default"); `BaseLaw` has no policy file.
    pub fn stem(self, name: &str) -> String {
        let name = name.to_ascii_lowercase();
        match self {
            Control::Pure | Control::BaseLaw => name,
            Control::Residual => format!("residual_{name}"),
        }
    }

    pub fn name(self) -> &'static str {
        Named::name(self)
    }
}

impl Named for Control {
    const CHOICES: &'static [Choice<Self>] = &[
        Choice {
            name: "pure",
            aliases: &[],
            help: "control = actor(features), the tanh output mapped to the bounds: the paper's DDPG options (SPEC 6, 9), the Learned rows of Table 1",
            value: Control::Pure,
        },
        Choice {
            name: "residual",
            aliases: &[],
            help: "control = clamp(base law + residual_scale * actor(features)) [ours]: the Residual / Learned ablation row (files residual_<name>.safetensors)",
            value: Control::Residual,
        },
        Choice {
            name: "base-law",
            aliases: &[],
            help: "control = the hand-coded base law alone, no actor: the Base laws / Learned ablation row",
            value: Control::BaseLaw,
        },
    ];
}

/// A spec under a `Control`: everything is the spec's own but how the control is composed
/// and, for training, how far its worlds' starts spread (`StartSpread`, none by default).
pub struct Controlled {
    pub spec: Arc<dyn OptionSpec>,
    pub control: Control,
    pub spread: StartSpread,
}

impl Controlled {
    pub fn new(spec: Arc<dyn OptionSpec>, control: Control) -> Controlled {
        Controlled {
            spec,
            control,
            spread: StartSpread::default(),
        }
    }
}

impl OptionSpec for Controlled {
    fn name(&self) -> &'static str {
        self.spec.name()
    }
    fn letter(&self) -> char {
        self.spec.letter()
    }
    fn formula(&self) -> Option<&'static str> {
        self.spec.formula()
    }
    fn can_start(&self, obs: &EgoObs) -> bool {
        self.spec.can_start(obs)
    }
    fn goal(&self, obs: &EgoObs) -> bool {
        self.spec.goal(obs)
    }
    fn generator(&self) -> Arc<dyn Generator> {
        let worlds = match self.control {
            Control::Pure => self.spec.generator(),
            Control::Residual | Control::BaseLaw => self
                .spec
                .residual_generator()
                .unwrap_or_else(|| self.spec.generator()),
        };
        if self.spread.is_none() {
            worlds
        } else {
            Arc::new(SpreadWorlds {
                inner: worlds,
                spread: self.spread,
            })
        }
    }
    fn goal_reward(&self) -> f32 {
        self.spec.goal_reward()
    }
    fn failed(&self, obs: &EgoObs, start_x: f32) -> bool {
        self.spec.failed(obs, start_x)
    }
    fn fail_penalty(&self) -> f32 {
        self.spec.fail_penalty()
    }
    fn max_ticks(&self) -> u32 {
        self.spec.max_ticks()
    }
    fn survive_is_success(&self) -> bool {
        self.spec.survive_is_success()
    }
    fn base_control(&self, obs: &EgoObs) -> [f32; 2] {
        match self.control {
            Control::Pure => [0.0, 0.0],
            Control::Residual | Control::BaseLaw => self.spec.base_control(obs),
        }
    }
    fn residual_scale(&self) -> f32 {
        match self.control {
            Control::Pure => 1.0,
            Control::Residual => self.spec.residual_scale(),
            Control::BaseLaw => 0.0,
        }
    }
}

/// The control an option applies: base law plus the scaled actor output, within the bounds.
pub fn compose(spec: &dyn OptionSpec, obs: &EgoObs, actor_out: [f32; 2]) -> [f32; 2] {
    let b = spec.base_control(obs);
    let k = spec.residual_scale();
    let p = obs.params;
    [
        (b[0] + k * actor_out[0]).clamp(p.accel_min, p.accel_max),
        (b[1] + k * actor_out[1]).clamp(-p.psi_dot_max, p.psi_dot_max),
    ]
}

// ---------------------------------------------------------------------------------------
// Base laws (the traffic's lane keeping and IDM, read off the ego's state and features).

/// Steering rate towards lane `lane` of the main road.
pub fn steer_to_lane(obs: &EgoObs, lane: u8) -> f32 {
    let p = obs.params;
    let target = p.layout.lane_centre_lat(Road::Main, lane);
    let e_lat = obs.ego.cy - target;
    let e_th = tamp_engine::math::wrap_angle(obs.ego.theta);
    let psi_des = (-(p.lateral_gain * e_lat + p.heading_gain * e_th)).clamp(-p.psi_max, p.psi_max);
    (p.steer_gain * (psi_des - obs.ego.psi)).clamp(-p.psi_dot_max, p.psi_dot_max)
}

/// Free-road acceleration towards the speed limit.
pub fn accelerate(obs: &EgoObs) -> f32 {
    let p = obs.params;
    let v = obs.ego.v / p.speed_limit;
    p.idm_a * (1.0 - v * v * v * v)
}

/// The reference speed profile: stop at the stop point unless already stopped there.
pub fn stop_law(obs: &EgoObs) -> f32 {
    let p = obs.params;
    let stopped = obs.ego.holds(tamp_engine::Predicate::HasStoppedInStopRegion);
    let v = obs.ego.v;
    let d = p.layout.stop_point[0] - obs.ego.cx;
    if stopped {
        // After the stop: cross only with priority, into a clear intersection (global rule 2).
        let beyond = obs.ego.cx > p.layout.box_x[1] + p.layout.half_length;
        let may_go = obs.ego.holds(tamp_engine::Predicate::HigherPriority)
            && obs.ego.holds(tamp_engine::Predicate::IntersectionIsClear);
        if beyond || obs.ego.holds(tamp_engine::Predicate::InIntersection) || may_go {
            accelerate(obs)
        } else {
            p.accel_min
        }
    } else if d < -p.layout.half_length {
        accelerate(obs)
    } else if d <= 0.05 {
        p.accel_min
    } else {
        let need = v * v / (2.0 * d);
        if need >= p.idm_b { -need } else { accelerate(obs) }
    }
}

/// IDM towards the neighbour block `k` of the features (0 = ahead in the lane), if present.
pub fn follow_law(obs: &EgoObs, k: usize) -> f32 {
    let p = obs.params;
    let o = tamp_engine::features::neighbour_offset(k);
    let h = obs.features[o];
    if h == 0.0 {
        return p.accel_max;
    }
    let gap = ((1.0 - h.abs()) * p.horizon - p.length).max(0.1);
    let vj = obs.features[o + 2] * p.v_max;
    let v = obs.ego.v;
    let s_star = p.min_gap + v * (v - vj) / (2.0 * (p.idm_a * p.idm_b).sqrt());
    p.idm_a * (1.0 - (v / p.speed_limit).powi(4) - (s_star.max(0.0) / gap).powi(2))
}

/// Lane keeping, the stop profile and following the car ahead.
pub fn drive_in_lane(obs: &EgoObs) -> [f32; 2] {
    let p = obs.params;
    let a = stop_law(obs)
        .min(follow_law(obs, 0))
        .clamp(p.accel_min, p.accel_max);
    [a, steer_to_lane(obs, obs.start_lane)]
}

pub use tamp_engine::scenario::sample_traffic;

/// Whether `cand` keeps a feasible gap to every vehicle of `spec` in its lane.
pub fn fits(cfg: &EngineConfig, spec: &WorldSpec, cand: &VehicleSpec) -> bool {
    spec.iter().all(|(_, other)| {
        if other.road != cand.road || other.lane != cand.lane {
            return true;
        }
        let clear = (other.s - cand.s).abs() >= cfg.vehicle.length + 0.5;
        clear
            && if other.s <= cand.s {
                feasible_gap(cfg, other, cand)
            } else {
                feasible_gap(cfg, cand, other)
            }
    })
}

/// Adds up to `n` random traffic vehicles accepted by `keep` that fit (a few tries each).
pub fn add_traffic(
    cfg: &EngineConfig,
    layout: &Layout,
    rng: &mut Rng,
    out: &mut WorldSpec,
    n: u32,
    keep: &dyn Fn(&VehicleSpec) -> bool,
) {
    for _ in 0..n {
        for _ in 0..20 {
            let cand = sample_traffic(cfg, layout, rng);
            if keep(&cand) && fits(cfg, out, &cand) {
                out.push(cand);
                break;
            }
        }
    }
}

/// The ego on the main road at `s` in `lane` at speed `v`.
pub fn ego(lane: u8, s: f32, v: f32) -> VehicleSpec {
    VehicleSpec::new(Kind::Ego, Road::Main, lane, s, v)
}

/// How far an option's training starts spread around the lane centre **[ours]**: the ego
/// starts `lateral` m at most to either side of its lane centre, heading up to `heading` rad
/// off the road direction (uniform), so the option learns from the off-centre states it
/// meets after another option (docs/options.md, "Start spread").
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StartSpread {
    /// m
    pub lateral: f32,
    /// rad
    pub heading: f32,
    /// The steering angle psi, rad (uniform in [-steering, steering]; at most psi_max).
    pub steering: f32,
}

impl StartSpread {
    pub fn is_none(&self) -> bool {
        self.lateral == 0.0 && self.heading == 0.0 && self.steering == 0.0
    }

    pub fn validate(&self) -> Result<(), String> {
        let ok = |x: f32, max: f32| x.is_finite() && (0.0..=max).contains(&x);
        if !ok(self.lateral, 1.5) || !ok(self.heading, 0.5) || !ok(self.steering, 0.5) {
            return Err(format!(
                "lateral must be in [0, 1.5] m, heading and steering in [0, 0.5] rad, got {}, {} and {}",
                self.lateral, self.heading, self.steering
            ));
        }
        Ok(())
    }
}

struct SpreadWorlds {
    inner: Arc<dyn Generator>,
    spread: StartSpread,
}

impl Generator for SpreadWorlds {
    fn generate(&self, cfg: &EngineConfig, layout: &Layout, rng: &mut Rng, out: &mut WorldSpec) {
        self.inner.generate(cfg, layout, rng, out);
        let (l, h) = (self.spread.lateral, self.spread.heading);
        // Both draws always happen, so a world's other vehicles never depend on the spread.
        let (dy, dth) = (rng.range_f32(-l, l), rng.range_f32(-h, h));
        // Drawn only when asked for, so a spread without it keeps its worlds.
        let s = self.spread.steering;
        let dpsi = if s > 0.0 { rng.range_f32(-s, s) } else { 0.0 };
        if let Some(&ego) = out.ego() {
            out.set_ego(VehicleSpec {
                lat_offset: ego.lat_offset + dy,
                heading_offset: ego.heading_offset + dth,
                steering: ego.steering + dpsi,
                ..ego
            });
        }
    }
}

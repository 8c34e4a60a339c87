//! Engine configuration: every constant of the road world, loaded from TOML.
//!
//! The shipped defaults are `configs/engine.toml` and `configs/scenarios.toml`, embedded at
//! compile time so that the binary runs anywhere; `EngineConfig::from_file` reads a user's
//! copy. Unknown keys are rejected, and every error names the file, the key and the line.

use std::collections::BTreeMap;
use std::path::Path;

use serde::Deserialize;

/// The embedded default engine configuration (`configs/engine.toml`).
pub const DEFAULT_ENGINE_TOML: &str =
    include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/../configs/engine.toml"));
/// The embedded default scenarios (`configs/scenarios.toml`).
pub const DEFAULT_SCENARIOS_TOML: &str =
    include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/../configs/scenarios.toml"));

/// A configuration file that could not be read or understood.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// Unreadable, or not TOML of the config's shape: the file, line, column and key.
    #[error(transparent)]
    File(#[from] tamp_configfile::Error),
    #[error("{file}: {key}: {message}")]
    Invalid {
        file: String,
        key: String,
        message: String,
    },
}

/// Parses `text` (from `file`, for messages) as a `T`, rejecting unknown keys.
pub fn parse_toml<T: for<'de> Deserialize<'de>>(text: &str, file: &str) -> Result<T, ConfigError> {
    Ok(tamp_configfile::parse(text, file)?)
}

/// Reads and parses a TOML file.
pub fn read_toml<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<T, ConfigError> {
    Ok(tamp_configfile::read(path)?)
}

/// Time stepping.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TimeConfig {
    /// Simulation step, s.
    pub dt: f32,
    /// Episode limit, s; reaching it ends the episode as a timeout.
    pub max_time: f32,
}

/// Road layout; the intersection and stop regions are derived from these.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RoadConfig {
    /// Lane width, m.
    pub lane_width: f32,
    /// Speed limit, m/s.
    pub speed_limit: f32,
    /// The main road's section is x in [0, main_end], m.
    pub main_end: f32,
    /// The cross road's surface starts at x = cross_x, m.
    pub cross_x: f32,
    /// The cross road's section is y in [cross_start, cross_end], m.
    pub cross_start: f32,
    pub cross_end: f32,
    /// Length of each stop region along its road, m.
    pub stop_region_length: f32,
}

/// Vehicle geometry and control bounds (shared by every vehicle).
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct VehicleConfig {
    pub length: f32,
    pub width: f32,
    pub wheelbase: f32,
    pub rear_overhang: f32,
    pub v_max: f32,
    pub psi_max: f32,
    pub accel_min: f32,
    pub accel_max: f32,
    pub psi_dot_max: f32,
    pub stop_speed: f32,
}

/// The rule-following traffic policy (IDM form) and lane keeping.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TrafficConfig {
    pub preferred_accel: f32,
    pub max_brake: f32,
    pub comfortable_decel: f32,
    pub min_gap: f32,
    pub time_headway: f32,
    pub follow_band: f32,
    pub lateral_gain: f32,
    pub heading_gain: f32,
    pub steer_gain: f32,
}

/// Reward weights (squared terms) and the goal and penalty values.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RewardConfig {
    pub w_lateral: f32,
    pub w_heading: f32,
    pub w_speed: f32,
    pub w_overspeed: f32,
    pub w_accel: f32,
    pub w_jerk: f32,
    pub w_steer_rate: f32,
    pub w_steer_accel: f32,
    pub w_lateral_accel: f32,
    pub stop_bonus: f32,
    pub exit_bonus: f32,
    pub violation_penalty: f32,
    pub collision_penalty: f32,
    pub off_road_penalty: f32,
}

/// Feature encoding.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FeatureConfig {
    /// Distance horizon H, m: response sign(d) max(0, 1 - |d|/H).
    pub horizon: f32,
    /// Waited time is divided by this, s, and clamped to 1.
    pub waited_scale: f32,
}

/// The global LTL rule set Phi.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RulesConfig {
    pub global: Vec<String>,
}

/// Everything the world step needs.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct EngineConfig {
    pub time: TimeConfig,
    pub road: RoadConfig,
    pub vehicle: VehicleConfig,
    pub traffic: TrafficConfig,
    pub reward: RewardConfig,
    pub features: FeatureConfig,
    pub rules: RulesConfig,
}

impl Default for EngineConfig {
    fn default() -> Self {
        let cfg: EngineConfig = parse_toml(DEFAULT_ENGINE_TOML, "configs/engine.toml (embedded)")
            .expect("the embedded configs/engine.toml is valid (tested)");
        cfg.validate("configs/engine.toml (embedded)")
            .expect("the embedded configs/engine.toml is valid (tested)");
        cfg
    }
}

impl EngineConfig {
    /// Loads and validates an engine config file.
    pub fn from_file(path: &Path) -> Result<Self, ConfigError> {
        let cfg: EngineConfig = read_toml(path)?;
        cfg.validate(&path.display().to_string())?;
        Ok(cfg)
    }

    /// Parses and validates config text.
    pub fn from_toml(text: &str, file: &str) -> Result<Self, ConfigError> {
        let cfg: EngineConfig = parse_toml(text, file)?;
        cfg.validate(file)?;
        Ok(cfg)
    }

    /// Checks the relations the world step relies on.
    pub fn validate(&self, file: &str) -> Result<(), ConfigError> {
        let bad = |key: &str, message: &str| {
            Err(ConfigError::Invalid {
                file: file.to_string(),
                key: key.to_string(),
                message: message.to_string(),
            })
        };
        let positive = [
            ("time.dt", self.time.dt),
            ("time.max_time", self.time.max_time),
            ("road.lane_width", self.road.lane_width),
            ("road.speed_limit", self.road.speed_limit),
            ("road.stop_region_length", self.road.stop_region_length),
            ("vehicle.length", self.vehicle.length),
            ("vehicle.width", self.vehicle.width),
            ("vehicle.wheelbase", self.vehicle.wheelbase),
            ("vehicle.v_max", self.vehicle.v_max),
            ("vehicle.psi_max", self.vehicle.psi_max),
            ("vehicle.psi_dot_max", self.vehicle.psi_dot_max),
            ("traffic.preferred_accel", self.traffic.preferred_accel),
            ("traffic.max_brake", self.traffic.max_brake),
            ("traffic.comfortable_decel", self.traffic.comfortable_decel),
            ("features.horizon", self.features.horizon),
            ("features.waited_scale", self.features.waited_scale),
        ];
        for (key, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return bad(key, &format!("must be a positive finite number, got {value}"));
            }
        }
        let rw = &self.reward;
        let t = &self.traffic;
        let non_negative = [
            ("reward.w_lateral", rw.w_lateral),
            ("reward.w_heading", rw.w_heading),
            ("reward.w_speed", rw.w_speed),
            ("reward.w_overspeed", rw.w_overspeed),
            ("reward.w_accel", rw.w_accel),
            ("reward.w_jerk", rw.w_jerk),
            ("reward.w_steer_rate", rw.w_steer_rate),
            ("reward.w_steer_accel", rw.w_steer_accel),
            ("reward.w_lateral_accel", rw.w_lateral_accel),
            ("traffic.min_gap", t.min_gap),
            ("traffic.time_headway", t.time_headway),
            ("traffic.follow_band", t.follow_band),
            ("traffic.lateral_gain", t.lateral_gain),
            ("traffic.heading_gain", t.heading_gain),
            ("traffic.steer_gain", t.steer_gain),
        ];
        for (key, value) in non_negative {
            if !(value.is_finite() && value >= 0.0) {
                return bad(key, &format!("must be a finite number >= 0, got {value}"));
            }
        }
        for (key, value) in [
            ("reward.stop_bonus", rw.stop_bonus),
            ("reward.exit_bonus", rw.exit_bonus),
            ("reward.violation_penalty", rw.violation_penalty),
            ("reward.collision_penalty", rw.collision_penalty),
            ("reward.off_road_penalty", rw.off_road_penalty),
            ("vehicle.accel_min", self.vehicle.accel_min),
            ("vehicle.accel_max", self.vehicle.accel_max),
            ("vehicle.stop_speed", self.vehicle.stop_speed),
            ("road.main_end", self.road.main_end),
            ("road.cross_x", self.road.cross_x),
            ("road.cross_start", self.road.cross_start),
            ("road.cross_end", self.road.cross_end),
            ("vehicle.rear_overhang", self.vehicle.rear_overhang),
        ] {
            if !value.is_finite() {
                return bad(key, &format!("must be a finite number, got {value}"));
            }
        }
        if self.vehicle.accel_min >= 0.0 || self.vehicle.accel_max <= 0.0 {
            return bad("vehicle.accel_min", "accel_min must be < 0 < accel_max");
        }
        if self.vehicle.psi_max >= std::f32::consts::FRAC_PI_2 {
            return bad("vehicle.psi_max", "must be below pi/2");
        }
        let r = &self.road;
        if !(r.cross_x > r.stop_region_length && r.cross_x + 2.0 * r.lane_width < r.main_end) {
            return bad(
                "road.cross_x",
                "the intersection must lie inside the main road section",
            );
        }
        if !(r.cross_start < -r.stop_region_length && r.cross_end > 2.0 * r.lane_width) {
            return bad(
                "road.cross_start",
                "the intersection must lie inside the cross road section",
            );
        }
        if self.vehicle.rear_overhang < 0.0 || self.vehicle.rear_overhang >= self.vehicle.length {
            return bad("vehicle.rear_overhang", "must be in [0, length)");
        }
        if self.time.max_time / self.time.dt > 1.0e7 {
            return bad("time.max_time", "more than 10^7 ticks per episode");
        }
        // The rules compile here, so a typo is the config's error (file and key), not the
        // world's later.
        for (i, formula) in self.rules.global.iter().enumerate() {
            if let Err(e) = crate::world::rules::MonitorTable::compile(formula) {
                return bad(&format!("rules.global[{i}]"), &e.to_string());
            }
        }
        Ok(())
    }

    /// Ticks per episode before a timeout.
    pub fn max_ticks(&self) -> u32 {
        (self.time.max_time / self.time.dt).round() as u32
    }
}

/// How a world is populated (SPEC sections 3 and 11).
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ScenarioConfig {
    /// One line for listings.
    #[serde(default)]
    pub description: String,
    /// Inclusive range of other (moving) vehicles.
    #[serde(deserialize_with = "pair")]
    pub cars: [u32; 2],
    /// Probability of one vehicle stopped in the ego's lane ahead.
    #[serde(default)]
    pub stopped_car_probability: f32,
    /// The ego's footprint-centre x range, m; it starts on the reference curve
    /// min(v_limit, v_ref(d)) (SPEC 3).
    #[serde(default = "default_ego_x", deserialize_with = "pair")]
    pub ego_x: [f32; 2],
    /// The stopped car's centre is uniform over two pieces of the ego's lane, weighted by
    /// their lengths: before the stop region, [ego x + stopped_car_min_ahead,
    /// stopped_car_max_x], and past the box, `stopped_car_after` (SPEC 3), m.
    #[serde(default = "default_stopped_min_ahead")]
    pub stopped_car_min_ahead: f32,
    #[serde(default = "default_stopped_max_x")]
    pub stopped_car_max_x: f32,
    #[serde(default = "default_stopped_after", deserialize_with = "pair")]
    pub stopped_car_after: [f32; 2],
    /// Placement attempts per vehicle before it is left out.
    #[serde(default = "default_spawn_tries")]
    pub spawn_tries: u32,
}

/// Exactly two values, `[min, max]` (a fixed-size array would take a longer list's first two).
fn pair<'de, D, T>(d: D) -> Result<[T; 2], D::Error>
where
    D: serde::Deserializer<'de>,
    T: Deserialize<'de> + Copy,
{
    let v = Vec::<T>::deserialize(d)?;
    match v[..] {
        [a, b] => Ok([a, b]),
        _ => Err(serde::de::Error::invalid_length(
            v.len(),
            &"two values, [min, max]",
        )),
    }
}

/// SPEC 3: the ego appears like the other actors, anywhere in the first 20 m, on the curve
/// (the test environments' range; Default's training worlds use it too).
pub fn default_ego_x() -> [f32; 2] {
    [0.0, 20.0]
}
// SPEC 3: the stopped car keeps half a car length clear of the stop region (40-45 m) and
// of the box (45-51 m), and stays inside the section (90 m).
fn default_stopped_min_ahead() -> f32 {
    10.0
}
fn default_stopped_max_x() -> f32 {
    37.0
}
fn default_stopped_after() -> [f32; 2] {
    [53.5, 88.0]
}
fn default_spawn_tries() -> u32 {
    32
}

impl ScenarioConfig {
    fn validate(&self, file: &str, name: &str) -> Result<(), ConfigError> {
        let bad = |key: &str, message: String| {
            Err(ConfigError::Invalid {
                file: file.to_string(),
                key: format!("{name}.{key}"),
                message,
            })
        };
        if self.cars[0] > self.cars[1] || self.cars[1] as usize > crate::SLOTS - 2 {
            return bad(
                "cars",
                format!(
                    "need min <= max <= {} (slots: ego + stopped car + traffic), got {:?}",
                    crate::SLOTS - 2,
                    self.cars
                ),
            );
        }
        if !(0.0..=1.0).contains(&self.stopped_car_probability) {
            return bad("stopped_car_probability", "must be in [0, 1]".into());
        }
        if self.ego_x[0].partial_cmp(&self.ego_x[1]) == Some(std::cmp::Ordering::Greater)
            || self.ego_x.iter().any(|x| !x.is_finite())
        {
            return bad("ego_x", format!("need min <= max, got {:?}", self.ego_x));
        }
        let a = self.stopped_car_after;
        if !(a[0].is_finite() && a[1].is_finite() && a[0] <= a[1]) {
            return bad("stopped_car_after", format!("need min <= max, got {a:?}"));
        }
        if !(self.stopped_car_min_ahead.is_finite() && self.stopped_car_max_x.is_finite()) {
            return bad(
                "stopped_car_min_ahead",
                "must be finite (so must stopped_car_max_x)".into(),
            );
        }
        if self.spawn_tries == 0 {
            return bad("spawn_tries", "must be at least 1".into());
        }
        Ok(())
    }
}

/// Named scenarios, as in `configs/scenarios.toml`.
#[derive(Clone, Debug, PartialEq)]
pub struct ScenarioSet {
    pub scenarios: BTreeMap<String, ScenarioConfig>,
}

impl Default for ScenarioSet {
    fn default() -> Self {
        ScenarioSet::from_toml(DEFAULT_SCENARIOS_TOML, "configs/scenarios.toml (embedded)")
            .expect("the embedded configs/scenarios.toml is valid (tested)")
    }
}

impl ScenarioSet {
    pub fn from_toml(text: &str, file: &str) -> Result<Self, ConfigError> {
        let scenarios: BTreeMap<String, ScenarioConfig> = parse_toml(text, file)?;
        for (name, s) in &scenarios {
            s.validate(file, name)?;
        }
        Ok(ScenarioSet { scenarios })
    }

    pub fn from_file(path: &Path) -> Result<Self, ConfigError> {
        let text = tamp_configfile::read_text(path)?;
        ScenarioSet::from_toml(&text, &path.display().to_string())
    }

    /// Looks a scenario up; the error lists the known names.
    pub fn get(&self, name: &str) -> Result<&ScenarioConfig, String> {
        self.scenarios.get(name).ok_or_else(|| {
            let known: Vec<&str> = self.scenarios.keys().map(String::as_str).collect();
            format!("unknown scenario '{name}' (known: {})", known.join(", "))
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_defaults_parse_and_validate() {
        let cfg = EngineConfig::default();
        assert_eq!(cfg.time.dt, 0.1);
        assert_eq!(cfg.max_ticks(), 600);
        let set = ScenarioSet::default();
        for name in ["no-stopped-car", "stopped-car", "full-task"] {
            assert!(set.get(name).is_ok(), "{name}");
        }
    }

    #[test]
    fn unknown_key_is_named_with_its_line() {
        let text = DEFAULT_ENGINE_TOML.replace("dt = 0.1", "dt = 0.1\nd_t = 0.2");
        let err = EngineConfig::from_toml(&text, "my.toml").unwrap_err().to_string();
        let line = text.lines().position(|l| l.starts_with("d_t")).unwrap() + 1;
        assert!(err.starts_with(&format!("my.toml:{line}:1: ")), "{err}");
        assert!(err.contains("unknown field `d_t`"), "{err}");
    }

    #[test]
    fn invalid_value_names_the_key() {
        let text = DEFAULT_ENGINE_TOML.replace("dt = 0.1 ", "dt = -0.1 ");
        let err = EngineConfig::from_toml(&text, "my.toml").unwrap_err().to_string();
        assert!(err.contains("time.dt"), "{err}");
    }

    #[test]
    fn unknown_scenario_lists_known_ones() {
        let err = ScenarioSet::default().get("nope").unwrap_err();
        assert!(err.contains("stopped-car"), "{err}");
    }

    #[test]
    fn scenario_with_too_many_cars_is_rejected() {
        let err = ScenarioSet::from_toml("[x]\ncars = [0, 9]\n", "s.toml").unwrap_err();
        assert!(err.to_string().contains("x.cars"), "{err}");
    }
}

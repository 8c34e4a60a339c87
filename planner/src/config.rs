//! The planner's configuration (`configs/planner.toml`, embedded as the default).

use std::path::Path;

use serde::{Deserialize, Serialize};
use tamp_engine::config::{ConfigError, parse_toml, read_toml};

use crate::mcts::SearchConfig;

pub const DEFAULT_PLANNER_TOML: &str = include_str!("../../configs/planner.toml");

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlannerConfig {
    pub search: SearchConfig,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        parse_toml(DEFAULT_PLANNER_TOML, "configs/planner.toml (embedded)")
            .and_then(|c: PlannerConfig| c.validated("configs/planner.toml (embedded)"))
            .expect("the embedded configs/planner.toml is valid (tested)")
    }
}

impl PlannerConfig {
    pub fn from_file(path: &Path) -> Result<Self, ConfigError> {
        let cfg: PlannerConfig = read_toml(path)?;
        cfg.validated(&path.display().to_string())
    }

    fn validated(self, file: &str) -> Result<Self, ConfigError> {
        let s = &self.search;
        let bad = |key: &str, message: &str| {
            Err(ConfigError::Invalid {
                file: file.into(),
                key: format!("search.{key}"),
                message: message.into(),
            })
        };
        if s.iterations == 0 || s.iterations > 1_000_000 {
            return bad("iterations", "must be in 1..=1000000");
        }
        if s.trees == 0 || s.trees > 4096 {
            return bad("trees", "must be in 1..=4096");
        }
        for (key, v) in [
            ("horizon", s.horizon),
            ("option_duration", s.option_duration),
            ("replan_every", s.replan_every),
            ("prior_temperature", s.prior_temperature),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(key, "must be a positive number");
            }
        }
        let ok = s.c.is_finite()
            && s.c >= 0.0
            && s.widening_c.is_finite()
            && s.widening_c > 0.0
            && s.widening_alpha > 0.0
            && s.widening_alpha <= 1.0;
        if !ok {
            return bad(
                "c",
                "c >= 0, widening_c > 0 and 0 < widening_alpha <= 1 are required",
            );
        }
        if !(0.0..=1.0).contains(&s.manual_default_weight) {
            return bad("manual_default_weight", "must be in [0, 1]");
        }
        Ok(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_default_parses() {
        let c = PlannerConfig::default();
        assert_eq!(c.search.iterations, 100);
        assert_eq!(c.search.c, 1.0);
    }

    #[test]
    fn unknown_key_is_rejected_with_its_name() {
        let text = DEFAULT_PLANNER_TOML.replace("iterations = 100", "iterations = 100\niteratoins = 3");
        let err = parse_toml::<PlannerConfig>(&text, "p.toml")
            .unwrap_err()
            .to_string();
        assert!(err.contains("iteratoins") && err.contains("p.toml"), "{err}");
    }
}

//! The planner's configuration: two shipped, embedded search protocols (SPEC section 10),
//! `configs/planner.toml` (the paper's, the default) and `configs/planner-tuned.toml` (ours).

use std::path::Path;

use serde::{Deserialize, Serialize};
use tamp_engine::config::{ConfigError, parse_toml, read_toml};

use crate::choice::{Choice, Named};
use crate::mcts::SearchConfig;

/// The paper's protocol (the default): one tree, 100 iterations, rollouts, a new tree every
/// second, no early stop.
pub const DEFAULT_PLANNER_TOML: &str = include_str!("../../configs/planner.toml");
pub const DEFAULT_PLANNER_FILE: &str = "configs/planner.toml (embedded)";
/// Our improvements: value leaves and subtree reuse.
pub const TUNED_PLANNER_TOML: &str = include_str!("../../configs/planner-tuned.toml");
pub const TUNED_PLANNER_FILE: &str = "configs/planner-tuned.toml (embedded)";

/// A shipped search protocol.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Protocol {
    /// The paper's (SPEC 10, `configs/planner.toml`): one tree, 100 iterations to 10 s,
    /// rollouts sampling the prior, a new tree every second, no early stop.
    Paper,
    /// Ours (`configs/planner-tuned.toml`): value leaves where the prior has a Q-function,
    /// subtree reuse (one tree and every iteration, as the paper's).
    Tuned,
}

/// Iterations per tree at most.
pub const MAX_ITERATIONS: usize = 1_000_000;
/// Root-parallel trees at most.
pub const MAX_TREES: usize = 4096;
/// Tree nodes over all trees at most (trees x (iterations + 1)): each node holds a world
/// snapshot, so this bounds a search's memory.
pub const MAX_NODES: usize = 4_000_000;

impl Named for Protocol {
    const CHOICES: &'static [Choice<Self>] = &[
        Choice {
            name: "paper",
            aliases: &[],
            help: "the paper's (SPEC 10, configs/planner.toml): one tree, 100 iterations to 10 s, rollouts sampling the prior, a new tree every second",
            value: Protocol::Paper,
        },
        Choice {
            name: "tuned",
            aliases: &[],
            help: "ours (configs/planner-tuned.toml): value leaves where the prior has a Q-function, subtree reuse (one tree and every iteration, as the paper's)",
            value: Protocol::Tuned,
        },
    ];
}

impl Protocol {
    pub fn name(self) -> &'static str {
        Named::name(self)
    }

    /// The protocol's embedded config.
    pub fn config(self) -> PlannerConfig {
        let (text, file) = match self {
            Protocol::Paper => (DEFAULT_PLANNER_TOML, DEFAULT_PLANNER_FILE),
            Protocol::Tuned => (TUNED_PLANNER_TOML, TUNED_PLANNER_FILE),
        };
        parse_toml(text, file)
            .and_then(|c: PlannerConfig| c.validated(file))
            .expect("the embedded planner configs are valid (tested)")
    }

    /// The shipped protocol whose settings `search` has (every field but the seed), if any:
    /// a config file or a flag that changes a setting makes a search neither.
    pub fn of(search: &SearchConfig) -> Option<Protocol> {
        [Protocol::Paper, Protocol::Tuned].into_iter().find(|p| {
            let want = p.config().search;
            SearchConfig {
                seed: want.seed,
                ..search.clone()
            } == want
        })
    }

    /// `Protocol::of(search)`'s name, or "custom".
    pub fn name_of(search: &SearchConfig) -> &'static str {
        Protocol::of(search).map_or("custom", Protocol::name)
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlannerConfig {
    pub search: SearchConfig,
}

/// The paper's protocol (`configs/planner.toml`).
impl Default for PlannerConfig {
    fn default() -> Self {
        Protocol::Paper.config()
    }
}

impl PlannerConfig {
    pub fn from_file(path: &Path) -> Result<Self, ConfigError> {
        let cfg: PlannerConfig = read_toml(path)?;
        cfg.validated(&path.display().to_string())
    }

    /// The config a command searches with: the file if one is given, else `protocol`'s,
    /// else `default`'s. (The commands make `--protocol` and `--planner-config` exclusive.)
    pub fn load(
        protocol: Option<Protocol>,
        file: Option<&Path>,
        default: Protocol,
    ) -> Result<Self, ConfigError> {
        match file {
            Some(p) => Self::from_file(p),
            None => Ok(protocol.unwrap_or(default).config()),
        }
    }

    /// What is wrong with `search`'s sizes, if anything: the caps the config files and the
    /// command-line flags share (`key: message`).
    pub fn size_error(search: &SearchConfig) -> Option<(&'static str, String)> {
        let (i, t) = (search.iterations, search.trees);
        if i == 0 || i > MAX_ITERATIONS {
            Some(("iterations", format!("must be in 1..={MAX_ITERATIONS}, got {i}")))
        } else if t == 0 || t > MAX_TREES {
            Some(("trees", format!("must be in 1..={MAX_TREES}, got {t}")))
        } else if t.saturating_mul(i + 1) > MAX_NODES {
            Some((
                "trees",
                format!(
                    "{t} trees x {i} iterations is more than {MAX_NODES} tree nodes (each holds a world snapshot)"
                ),
            ))
        } else {
            None
        }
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
        if let Some((key, message)) = Self::size_error(s) {
            return bad(key, &message);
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
        if !(s.c.is_finite() && s.c >= 0.0) {
            return bad("c", "must be a finite number >= 0");
        }
        if !(s.widening_c.is_finite() && s.widening_c > 0.0) {
            return bad("widening_c", "must be a finite number > 0");
        }
        if !(s.widening_alpha > 0.0 && s.widening_alpha <= 1.0) {
            return bad("widening_alpha", "must be in (0, 1]");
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

    use crate::mcts::Leaf;

    #[test]
    fn embedded_default_is_the_papers_protocol() {
        let s = PlannerConfig::default().search;
        assert_eq!(
            (s.iterations, s.trees, s.horizon, s.replan_every),
            (100, 1, 10.0, 1.0)
        );
        assert_eq!(s.c, 1.0);
        assert_eq!(s.leaf, Leaf::Rollout);
        assert_eq!(s.rollout, crate::mcts::RolloutPick::Sample);
        assert!(!s.reuse_tree && !s.stop_when_decided);
        assert_eq!(Protocol::of(&s), Some(Protocol::Paper));
    }

    #[test]
    fn tuned_protocol_differs_only_in_the_improvements() {
        let paper = Protocol::Paper.config().search;
        let tuned = Protocol::Tuned.config().search;
        assert_eq!((tuned.trees, tuned.leaf), (1, Leaf::Value));
        assert!(tuned.reuse_tree && !tuned.stop_when_decided);
        let back = SearchConfig {
            leaf: paper.leaf,
            reuse_tree: paper.reuse_tree,
            ..tuned.clone()
        };
        assert_eq!(back, paper);
        assert_eq!(Protocol::of(&tuned), Some(Protocol::Tuned));
    }

    #[test]
    fn a_changed_setting_is_no_protocol_but_a_seed_is() {
        let mut s = Protocol::Paper.config().search;
        s.seed = 42;
        assert_eq!(Protocol::name_of(&s), "paper");
        s.leaf = Leaf::Value;
        assert_eq!(Protocol::name_of(&s), "custom");
        let mut t = Protocol::Tuned.config().search;
        t.iterations = 50;
        assert_eq!(Protocol::name_of(&t), "custom");
    }

    #[test]
    fn load_prefers_the_file_then_the_protocol_then_the_default() {
        let tuned = Protocol::Tuned.config();
        assert_eq!(PlannerConfig::load(None, None, Protocol::Tuned).unwrap(), tuned);
        assert_eq!(
            PlannerConfig::load(Some(Protocol::Tuned), None, Protocol::Paper).unwrap(),
            tuned
        );
        let e = PlannerConfig::load(
            Some(Protocol::Tuned),
            Some(Path::new("/nonexistent/p.toml")),
            Protocol::Paper,
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("/nonexistent/p.toml"), "{e}");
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

//! `configs/eval/table1.toml`: environments, rows and the paper's figures.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::choice::{Choice, Named};
use crate::setup::{LowLevel, PriorKind};

pub const DEFAULT_EVAL_TOML: &str = include_str!("../../../configs/eval/table1.toml");
pub const DEFAULT_EVAL_FILE: &str = "configs/eval/table1.toml (embedded)";

/// The paper's figures for one (env, row): violations, collisions, failures, avg, std.
pub type PaperFigures = [f64; 5];

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawConfig {
    seed: u64,
    validation_seed: u64,
    worlds: u64,
    bootstrap_resamples: usize,
    bootstrap_seed: u64,
    envs: Vec<RawEnv>,
    rows: Vec<RawRow>,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawEnv {
    id: String,
    label: String,
    scenario: String,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRow {
    id: String,
    label: String,
    kind: String,
    low: Option<String>,
    prior: Option<String>,
    hidden: Option<usize>,
    #[serde(default)]
    paper: BTreeMap<String, PaperFigures>,
}

/// How a row drives the ego.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum RowPolicy {
    /// The engine's manual ego policy (`step(None)`), no search.
    ManualPolicy,
    /// MCTS over options with replanning.
    Search {
        #[serde(serialize_with = "ser_low")]
        low: LowLevel,
        #[serde(serialize_with = "ser_prior")]
        prior: PriorKind,
    },
    /// One end-to-end NN policy (hidden layer of `hidden` units), no search.
    EndToEnd { hidden: usize },
}

fn ser_low<S: serde::Serializer>(v: &LowLevel, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(v.name())
}

fn ser_prior<S: serde::Serializer>(v: &PriorKind, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(v.name())
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EnvSpec {
    pub id: String,
    pub label: String,
    pub scenario: String,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RowSpec {
    pub id: String,
    pub label: String,
    pub policy: RowPolicy,
    /// Paper figures by env id.
    pub paper: BTreeMap<String, PaperFigures>,
}

/// Which worlds an evaluation drives: the same scenarios seeded with `seed` (test, the
/// reported table) or `validation_seed` (validation, for choosing settings without looking
/// at the test worlds).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Split {
    Test,
    Validation,
}

impl Split {
    pub fn name(self) -> &'static str {
        Named::name(self)
    }
}

impl Named for Split {
    const CHOICES: &'static [Choice<Self>] = &[
        Choice {
            name: "test",
            aliases: &[],
            help: "the config's `seed`: the reported table",
            value: Split::Test,
        },
        Choice {
            name: "validation",
            aliases: &[],
            help: "its `validation_seed`: the same scenarios, other worlds",
            value: Split::Validation,
        },
    ];
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EvalConfig {
    /// The test split's batch seed.
    pub seed: u64,
    /// The validation split's batch seed (differs from `seed`).
    pub validation_seed: u64,
    pub worlds: u64,
    pub bootstrap_resamples: usize,
    pub bootstrap_seed: u64,
    pub envs: Vec<EnvSpec>,
    pub rows: Vec<RowSpec>,
}

/// A config error: the file, the key and what is wrong.
#[derive(Debug, thiserror::Error)]
#[error("{file}: {key}: {message}")]
pub struct EvalConfigError {
    pub file: String,
    pub key: String,
    pub message: String,
}

impl EvalConfig {
    pub fn from_file(path: &Path) -> anyhow::Result<EvalConfig> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| anyhow::anyhow!("{file}: {e}"))?;
        Self::parse(&text, &file)
    }

    pub fn parse(text: &str, file: &str) -> anyhow::Result<EvalConfig> {
        let raw: RawConfig = tamp_engine::config::parse_toml(text, file)?;
        Ok(raw.validated(file)?)
    }
}

impl EvalConfig {
    /// The batch seed of `split`'s worlds.
    pub fn seed_of(&self, split: Split) -> u64 {
        match split {
            Split::Test => self.seed,
            Split::Validation => self.validation_seed,
        }
    }
}

impl Default for EvalConfig {
    fn default() -> Self {
        EvalConfig::parse(DEFAULT_EVAL_TOML, DEFAULT_EVAL_FILE)
            .expect("the embedded eval config is valid (tested)")
    }
}

fn is_id(s: &str) -> bool {
    !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '-' || c == '_')
}

impl RawConfig {
    fn validated(self, file: &str) -> Result<EvalConfig, EvalConfigError> {
        let bad = |key: String, message: String| EvalConfigError {
            file: file.to_string(),
            key,
            message,
        };
        if self.validation_seed == self.seed {
            return Err(bad(
                "validation_seed".into(),
                format!(
                    "must differ from seed ({}): the validation split's worlds would be the test split's",
                    self.seed
                ),
            ));
        }
        if self.worlds == 0 || self.worlds > crate::eval::MAX_WORLDS {
            return Err(bad(
                "worlds".into(),
                format!("must be in 1..={}", crate::eval::MAX_WORLDS),
            ));
        }
        if self.bootstrap_resamples == 0 || self.bootstrap_resamples > 1_000_000 {
            return Err(bad("bootstrap_resamples".into(), "must be in 1..=1000000".into()));
        }
        if self.envs.is_empty() {
            return Err(bad("envs".into(), "at least one environment is required".into()));
        }
        if self.rows.is_empty() {
            return Err(bad("rows".into(), "at least one row is required".into()));
        }
        let mut envs: Vec<EnvSpec> = Vec::new();
        for (i, e) in self.envs.into_iter().enumerate() {
            if !is_id(&e.id) {
                return Err(bad(
                    format!("envs[{i}].id"),
                    format!("{:?} is not an id ([a-z0-9_-]+)", e.id),
                ));
            }
            if envs.iter().any(|x| x.id == e.id) {
                return Err(bad(
                    format!("envs[{i}].id"),
                    format!("duplicate environment {:?}", e.id),
                ));
            }
            envs.push(EnvSpec {
                id: e.id,
                label: e.label,
                scenario: e.scenario,
            });
        }
        let mut rows: Vec<RowSpec> = Vec::new();
        for (i, r) in self.rows.into_iter().enumerate() {
            let key = |k: &str| format!("rows[{i}].{k}");
            if !is_id(&r.id) {
                return Err(bad(key("id"), format!("{:?} is not an id ([a-z0-9_-]+)", r.id)));
            }
            if rows.iter().any(|x| x.id == r.id) {
                return Err(bad(key("id"), format!("duplicate row {:?}", r.id)));
            }
            let unexpected = |k: &str, present: bool| {
                if present {
                    Err(bad(key(k), format!("not used by kind {:?}", r.kind)))
                } else {
                    Ok(())
                }
            };
            let policy = match r.kind.as_str() {
                "manual-policy" => {
                    unexpected("low", r.low.is_some())?;
                    unexpected("prior", r.prior.is_some())?;
                    unexpected("hidden", r.hidden.is_some())?;
                    RowPolicy::ManualPolicy
                }
                "search" => {
                    unexpected("hidden", r.hidden.is_some())?;
                    let low = r
                        .low
                        .as_deref()
                        .ok_or_else(|| bad(key("low"), "required for kind \"search\"".into()))?;
                    let low = LowLevel::from_name(low).ok_or_else(|| {
                        bad(
                            key("low"),
                            format!(
                                "unknown low level {low:?} ({}; learned = pure)",
                                LowLevel::names()
                            ),
                        )
                    })?;
                    let prior = r
                        .prior
                        .as_deref()
                        .ok_or_else(|| bad(key("prior"), "required for kind \"search\"".into()))?;
                    let prior = PriorKind::from_name(prior).ok_or_else(|| {
                        bad(
                            key("prior"),
                            format!("unknown prior {prior:?} ({})", PriorKind::names()),
                        )
                    })?;
                    RowPolicy::Search { low, prior }
                }
                "end-to-end" => {
                    unexpected("low", r.low.is_some())?;
                    unexpected("prior", r.prior.is_some())?;
                    let hidden = r
                        .hidden
                        .ok_or_else(|| bad(key("hidden"), "required for kind \"end-to-end\"".into()))?;
                    if hidden == 0 {
                        return Err(bad(key("hidden"), "must be at least 1".into()));
                    }
                    RowPolicy::EndToEnd { hidden }
                }
                other => {
                    return Err(bad(
                        key("kind"),
                        format!("unknown kind {other:?} (manual-policy, search, end-to-end)"),
                    ));
                }
            };
            for (env, fig) in &r.paper {
                if !envs.iter().any(|e| &e.id == env) {
                    return Err(bad(
                        key(&format!("paper.{env}")),
                        "no environment of that id".into(),
                    ));
                }
                if fig.iter().any(|v| !v.is_finite()) {
                    return Err(bad(key(&format!("paper.{env}")), "figures must be finite".into()));
                }
            }
            rows.push(RowSpec {
                id: r.id,
                label: r.label,
                policy,
                paper: r.paper,
            });
        }
        Ok(EvalConfig {
            seed: self.seed,
            validation_seed: self.validation_seed,
            worlds: self.worlds,
            bootstrap_resamples: self.bootstrap_resamples,
            bootstrap_seed: self.bootstrap_seed,
            envs,
            rows,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_config_parses_with_every_row() {
        let c = EvalConfig::default();
        assert_eq!(c.envs.len(), 2);
        assert_eq!(c.rows.len(), 11);
        assert_eq!(c.rows[0].paper["stopped-car"], [0.0, 19.0, 19.0, 27.2, 142.1]);
    }

    #[test]
    fn errors_name_the_key() {
        let text = DEFAULT_EVAL_TOML.replace("prior = \"uniform\"", "prior = \"unifrm\"");
        let e = EvalConfig::parse(&text, "t.toml").unwrap_err().to_string();
        assert!(
            e.contains("t.toml") && e.contains("rows[2].prior") && e.contains("unifrm"),
            "{e}"
        );
        let text = DEFAULT_EVAL_TOML.replace("\nseed = 0", "\nseed = 0\nsede = 1");
        let e = EvalConfig::parse(&text, "t.toml").unwrap_err().to_string();
        assert!(e.contains("sede"), "{e}");
    }

    #[test]
    fn the_splits_have_different_seeds() {
        let c = EvalConfig::default();
        assert_eq!(c.seed_of(Split::Test), c.seed);
        assert_eq!(c.seed_of(Split::Validation), c.validation_seed);
        assert_ne!(c.seed, c.validation_seed);
        let text = DEFAULT_EVAL_TOML.replace(
            &format!("validation_seed = {}", c.validation_seed),
            &format!("validation_seed = {}", c.seed),
        );
        assert_ne!(text, DEFAULT_EVAL_TOML);
        let e = EvalConfig::parse(&text, "t.toml").unwrap_err().to_string();
        assert!(e.contains("t.toml") && e.contains("validation_seed"), "{e}");
    }
}

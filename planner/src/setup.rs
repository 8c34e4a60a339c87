//! What a planning command plans with: the low-level option set and the high-level prior
//! (`build_options`), and the error type that marks a problem as the user's input.

use std::sync::Arc;

use crate::choice::{Choice, Named};
use crate::config::PlannerConfig;
use crate::mcts::prior::{Manual, PriorSource, Softmax, Uniform};
use crate::options::OptionSet;
use crate::options::learned::{load_policy, option_set, policy_path, pretrained_dir};
use crate::options::simple::simple_set;
use crate::options::training::Control;

/// An error caused by the user's input (an argument, a config, a file): the command line
/// exits with 2 for these, 1 for everything else.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct BadInput(pub String);

/// A run stopped by a cancellation (SIGINT, SIGTERM, SIGHUP) after finishing what it wrote:
/// the command line exits with 128 + the signal's number for it (130, 143, 129).
#[derive(Debug, thiserror::Error)]
#[error("interrupted: {0}")]
pub struct Interrupted(pub String);

/// The high-level prior P(s, o).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PriorKind {
    Learned,
    Manual,
    Uniform,
}

impl Named for PriorKind {
    const CHOICES: &'static [Choice<Self>] = &[
        Choice {
            name: "learned",
            aliases: &[],
            help: "softmax(Q / tau) of the high-level DQN trained over the option set",
            value: PriorKind::Learned,
        },
        Choice {
            name: "manual",
            aliases: &[],
            help: "the paper's Manual prior: the default option preferred everywhere",
            value: PriorKind::Manual,
        },
        Choice {
            name: "uniform",
            aliases: &[],
            help: "equal priors",
            value: PriorKind::Uniform,
        },
    ];
}

/// The low-level option set.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LowLevel {
    /// The paper's learned options, the Table 1 "Learned" rows: pure DDPG actors.
    Pure,
    /// Ablation [ours]: DDPG actors as residuals over the options' hand-coded laws.
    Residual,
    /// The paper's hand-coded Simple set.
    Simple,
    /// Ablation: the eight options' hand-coded laws alone, no actor.
    BaseLaws,
}

impl Named for LowLevel {
    const CHOICES: &'static [Choice<Self>] = &[
        Choice {
            name: "pure",
            aliases: &["learned"],
            help: "the paper's learned options, the Table 1 \"Learned\" rows: pure DDPG actors, control = actor(features)",
            value: LowLevel::Pure,
        },
        Choice {
            name: "residual",
            aliases: &[],
            help: "ablation [ours]: DDPG actors as residuals over the options' hand-coded laws (the Residual / Learned row)",
            value: LowLevel::Residual,
        },
        Choice {
            name: "simple",
            aliases: &[],
            help: "the paper's hand-coded Simple set",
            value: LowLevel::Simple,
        },
        Choice {
            name: "base-laws",
            aliases: &[],
            help: "ablation: the eight options' hand-coded laws alone, no actor",
            value: LowLevel::BaseLaws,
        },
    ];
}

/// The option set `low` and the prior `prior` over it, from the shipped policies
/// (`configs/pretrained/` or `$TAMP_PRETRAINED`); a missing or bad policy file is bad input.
pub fn build_options(
    low: LowLevel,
    prior: PriorKind,
    cfg: &PlannerConfig,
) -> anyhow::Result<(OptionSet, Arc<dyn PriorSource>)> {
    let learned = |control: Control, flag: &str| {
        option_set(&pretrained_dir(), control).map_err(|e| BadInput(format!("--low-level {flag}: {e:#}")))
    };
    let options = match low {
        LowLevel::Simple => simple_set(),
        LowLevel::Residual => learned(Control::Residual, "residual")?,
        LowLevel::Pure => learned(Control::Pure, "pure")?,
        LowLevel::BaseLaws => learned(Control::BaseLaw, "base-laws")?,
    };
    let prior: Arc<dyn PriorSource> = match prior {
        PriorKind::Manual => Arc::new(Manual {
            default: options.default,
            default_weight: cfg.search.manual_default_weight,
        }),
        PriorKind::Uniform => Arc::new(Uniform),
        PriorKind::Learned => {
            // The DQN trained over this very option set (high_level = the learned options,
            // high_level_simple = the Simple set, ...), from configs/pretrained/.
            let stem = crate::train::high_level_stem(&options.name);
            let path = policy_path(&pretrained_dir(), stem);
            let q =
                load_policy(&path, options.len()).map_err(|e| BadInput(format!("--prior learned: {e:#}")))?;
            let q = tamp_learners::FrozenMlp::new(q);
            let n = options.len();
            Arc::new(Softmax {
                q: move |f: &[f32], out: &mut [f32]| q.forward(f, &mut out[..n]),
                temperature: cfg.search.prior_temperature,
                name: format!("learned ({stem})"),
            })
        }
    };
    Ok((options, prior))
}

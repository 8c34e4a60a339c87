//! # tamp-learners
//!
//! DDPG (continuous low-level option policies) and double DQN (the high-level policy over
//! options) for tamp, with a struct-of-arrays replay buffer, a small vectorised-environment trait,
//! a fast plain-`f32` MLP for inference, checkpoints and a safetensors export in PyTorch's layout.
//!
//! Two numerically equivalent training paths exist: `engine = "fast"` (the default: hand-written
//! exact gradients and Adam for small MLPs, single-threaded) and `engine = "burn"` (burn 0.22 on
//! the flex CPU backend, the reference the fast path is tested against).

use std::path::{Path, PathBuf};

pub mod bench;
pub mod burn_nets;
pub mod checkpoint;
mod config;
pub mod ddpg;
pub mod dqn;
pub mod envs;
pub mod math;
mod mlp;
mod noise;
mod obs_norm;
mod replay;
mod replay_io;
mod rng;
mod run;
pub mod textbook;
mod train;
mod vec_env;

pub use checkpoint::{ExportMeta, export_safetensors};
pub use ddpg::{Ddpg, DdpgConfig, Engine};
pub use dqn::{Dqn, DqnConfig, Exploration};
pub use mlp::{FrozenMlp, Mlp, OutputActivation};
pub use replay::{Batch, ReplayBuffer};
pub use rng::Rng;
pub use train::{CurveRow, Policy, Progress, TrainHook, TrainReport, evaluate, write_curve_csv};
pub use vec_env::{ActionSpace, Actions, StepOut, VecEnv};

/// Everything that can go wrong in the learners.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A config file could not be read or parsed: the file, line, column and key.
    #[error(transparent)]
    ConfigFile(#[from] tamp_configfile::Error),
    /// A config file's values are out of range.
    #[error("{}: {message}", path.display())]
    Config {
        /// The file.
        path: PathBuf,
        /// What is wrong, naming the key.
        message: String,
    },
    /// A file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// A checkpoint or exported policy is corrupt or does not match.
    #[error("checkpoint {}: {message}", path.display())]
    Checkpoint {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A loss became NaN or infinite; training stopped (the last checkpoint, if any, is intact).
    #[error("{what} became non-finite at step {step}; training stopped{}", last_checkpoint.as_ref().map(|p| format!(" (last good checkpoint kept in {})", p.display())).unwrap_or_default())]
    NonFinite {
        /// Which loss.
        what: &'static str,
        /// Environment step.
        step: u64,
        /// The checkpoint directory left untouched.
        last_checkpoint: Option<PathBuf>,
    },
    /// Bad arguments (dimensions, bounds, config values).
    #[error("invalid argument: {0}")]
    InvalidArgument(String),
    /// Not implemented for this configuration.
    #[error("unsupported: {0}")]
    Unsupported(String),
}

impl Error {
    pub(crate) fn checkpoint(path: &Path, message: impl Into<String>) -> Self {
        Error::Checkpoint {
            path: path.to_path_buf(),
            message: message.into(),
        }
    }
}

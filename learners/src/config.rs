//! Loading the learners' TOML configs with errors that name the file, the key and the line.

use std::path::Path;

use serde::de::DeserializeOwned;

use crate::Error;

/// Reads the config file at `path` (missing keys take the defaults, unknown keys are errors)
/// and range-checks it with `validate`; a range error names the file.
pub(crate) fn load_validated<T: DeserializeOwned>(
    path: &Path,
    validate: impl FnOnce(&T) -> Result<(), String>,
) -> Result<T, Error> {
    let c: T = tamp_configfile::read(path)?;
    validate(&c).map_err(|message| Error::Config {
        path: path.to_path_buf(),
        message,
    })?;
    Ok(c)
}

/// Replay capacity at most, transitions (a transition of the driving task is about 0.8 kB).
pub const MAX_REPLAY: usize = 10_000_000;
/// Environments collected from at once, and the minibatch, at most.
pub const MAX_BATCH: usize = 1_000_000;
/// A hidden layer's width at most.
pub const MAX_WIDTH: usize = 65_536;

/// The checks DDPG's and DQN's configs share: sizes within their caps (checked before any
/// allocation), learning rates and Adam's constants finite and in range. `lrs` are
/// `(key, value)` pairs.
pub(crate) fn check_shared(
    lrs: &[(&str, f32)],
    adam: [f32; 3],
    batch_size: usize,
    replay_capacity: usize,
    num_envs: usize,
    hidden: &[usize],
) -> Result<(), String> {
    let bad = |k: &str, why: String| Err(format!("`{k}` {why}"));
    if batch_size == 0 || batch_size > MAX_BATCH {
        return bad(
            "batch_size",
            format!("must be in 1..={MAX_BATCH}, got {batch_size}"),
        );
    }
    if replay_capacity == 0 || replay_capacity > MAX_REPLAY {
        return bad(
            "replay_capacity",
            format!("must be in 1..={MAX_REPLAY}, got {replay_capacity}"),
        );
    }
    if num_envs == 0 || num_envs > MAX_BATCH {
        return bad("num_envs", format!("must be in 1..={MAX_BATCH}, got {num_envs}"));
    }
    if let Some(w) = hidden.iter().find(|&&w| w == 0 || w > MAX_WIDTH) {
        return bad("hidden", format!("widths must be in 1..={MAX_WIDTH}, got {w}"));
    }
    for &(k, lr) in lrs {
        if !(lr.is_finite() && lr > 0.0) {
            return bad(k, format!("must be a finite number > 0, got {lr}"));
        }
    }
    let [b1, b2, eps] = adam;
    for (k, b) in [("adam_beta1", b1), ("adam_beta2", b2)] {
        if !(0.0..1.0).contains(&b) {
            return bad(k, format!("must be in [0, 1), got {b}"));
        }
    }
    if !(eps.is_finite() && eps > 0.0) {
        return bad("adam_epsilon", format!("must be a finite number > 0, got {eps}"));
    }
    Ok(())
}

/// `from_toml_file` and `without_checkpointing` of a learner config (a struct with
/// `validate(&self) -> Result<(), String>` and a `checkpoint_every` field), written once.
macro_rules! config_file_methods {
    () => {
        /// Load from a TOML file (missing keys take the defaults; unknown keys are errors).
        pub fn from_toml_file(path: impl AsRef<std::path::Path>) -> Result<Self, $crate::Error> {
            $crate::config::load_validated(path.as_ref(), Self::validate)
        }

        /// The config with `checkpoint_every` cleared: what determines the trained result (how
        /// often a run is checkpointed does not), as exports record it and resumes compare it.
        pub fn without_checkpointing(&self) -> Self {
            Self {
                checkpoint_every: 0,
                ..self.clone()
            }
        }
    };
}
pub(crate) use config_file_methods;

//! The act-learn loop's plumbing that DDPG and DQN share, written once (each algorithm's file
//! keeps only what is that algorithm: its networks, its action choice, its update cadence):
//! the counters and episode statistics, the environment checks, the replay push, what a step
//! reports (progress, curve rows), when it checkpoints and stops, and the part of a
//! checkpoint both learners store alike.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::Error;
use crate::checkpoint::{self, Manifest};
use crate::replay::ReplayBuffer;
use crate::rng::Rng;
use crate::train::{CurveRow, EpisodeStats, Progress, TrainHook, TrainReport};
use crate::vec_env::{StepOut, VecEnv};

/// The loop's state: checkpoints store it whole (its fields sit at the top level of
/// `state.json`, as they did before it was shared).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub(crate) struct LoopState {
    /// Environment transitions collected so far.
    pub step: u64,
    /// Gradient updates so far.
    pub updates: u64,
    /// Updates owed: `updates_per_step` per transition, paid whole.
    pub credit: f64,
    /// Exploration and replay sampling.
    pub rng: Rng,
    /// Whether the environment was reset (the first `train` call does it).
    pub started: bool,
    /// `[N, obs_dim]`: the observations to act on next.
    pub obs: Vec<f32>,
    pub stats: EpisodeStats,
}

/// What the loop does after a step's bookkeeping.
pub(crate) struct After {
    /// Write a checkpoint now (`checkpoint_every` crossed).
    pub checkpoint: bool,
    /// The hook asked to stop.
    pub stop: bool,
}

impl LoopState {
    pub fn new(num_envs: usize, obs_dim: usize, rng: Rng) -> LoopState {
        LoopState {
            step: 0,
            updates: 0,
            credit: 0.0,
            rng,
            started: false,
            obs: vec![0.0; num_envs * obs_dim],
            stats: EpisodeStats::new(num_envs),
        }
    }

    /// Checks `env`'s shape against the learner's and resets it with `seed` on the first call.
    pub fn begin(
        &mut self,
        env: &mut dyn VecEnv,
        num_envs: usize,
        obs_dim: usize,
        seed: u64,
    ) -> Result<(), Error> {
        let n = env.num_envs();
        if n != num_envs || env.obs_dim() != obs_dim {
            return Err(Error::InvalidArgument(format!(
                "env has {n} envs of obs_dim {}, learner expects {num_envs} of {obs_dim}",
                env.obs_dim(),
            )));
        }
        if !self.started {
            env.reset(seed, &mut self.obs);
            self.started = true;
        }
        Ok(())
    }

    /// Stores the step's transitions: env i acted `act[i * ad..(i + 1) * ad]` on `self.obs`;
    /// the discount is `gamma^duration`, 0 on termination.
    pub fn push(&self, replay: &mut ReplayBuffer, act: &[f32], ad: usize, out: &StepOut, gamma: f32) {
        let od = self.obs.len() / out.reward.len();
        for i in 0..out.reward.len() {
            let disc = if out.terminated[i] {
                0.0
            } else {
                gamma.powf(out.duration[i])
            };
            replay.push(
                &self.obs[i * od..(i + 1) * od],
                &act[i * ad..(i + 1) * ad],
                out.reward[i],
                &out.final_obs[i * od..(i + 1) * od],
                disc,
            );
        }
    }

    /// Counts the step's episodes, takes its next observations and advances the step counter;
    /// returns the step count before.
    pub fn advance(&mut self, out: &mut StepOut, hook: &mut dyn TrainHook) -> u64 {
        self.stats.record(out, hook);
        std::mem::swap(&mut self.obs, &mut out.obs);
        let before = self.step;
        self.step += out.reward.len() as u64;
        before
    }

    /// Reports the step to `hook` (progress; a curve row every `log_every` steps, kept in the
    /// statistics and `report`) and says whether to checkpoint and whether to stop. `loss` is
    /// (critic or Q loss, actor loss or 0).
    #[allow(clippy::too_many_arguments)]
    pub fn after_step(
        &mut self,
        before: u64,
        target: u64,
        loss: (f32, f32),
        log_every: u64,
        checkpoint_every: u64,
        hook: &mut dyn TrainHook,
        report: &mut TrainReport,
    ) -> After {
        let p = Progress {
            step: self.step,
            target_step: target,
            updates: self.updates,
            episodes: self.stats.episodes,
            recent_return: self.stats.recent_mean(),
            loss: loss.0,
            actor_loss: loss.1,
        };
        hook.on_step(&p);
        let le = log_every.max(1);
        if before / le != self.step / le {
            let row = CurveRow {
                step: self.step,
                updates: self.updates,
                episodes: self.stats.episodes,
                recent_return: p.recent_return.unwrap_or(f64::NAN),
                loss: p.loss,
                actor_loss: p.actor_loss,
            };
            hook.on_log(&row);
            self.stats.curve.push(row.clone());
            report.curve.push(row);
        }
        let ce = checkpoint_every;
        After {
            checkpoint: ce > 0 && before / ce != self.step / ce,
            stop: hook.stop(),
        }
    }

    /// The report's totals at the end of a `train` call.
    pub fn finish(&self, mut report: TrainReport) -> TrainReport {
        report.steps = self.step;
        report.updates = self.updates;
        report.episodes = self.stats.episodes;
        report.recent_return = self.stats.recent_mean();
        report
    }

    /// Puts a checkpoint's loop state, replay buffer and environment state back into a learner
    /// built fresh from the checkpoint's config (whose observation buffer sets the size).
    #[allow(clippy::too_many_arguments)]
    pub fn restore(
        &mut self,
        saved: LoopState,
        dir: &Path,
        files: &Manifest,
        replay: &mut ReplayBuffer,
        (replay_head, replay_len): (usize, usize),
        env: Option<&mut dyn VecEnv>,
        env_state: Option<&serde_json::Value>,
    ) -> Result<(), Error> {
        let state_p = dir.join(checkpoint::STATE);
        let (replay_p, bytes) = checkpoint::read_checked(dir, checkpoint::REPLAY, files)?;
        *replay = crate::replay_io::from_bytes(&bytes, &replay_p, replay_head, replay_len, replay)?;
        if saved.obs.len() != self.obs.len() {
            return Err(Error::checkpoint(
                &state_p,
                "observation buffer length differs from num_envs * obs_dim",
            ));
        }
        *self = saved;
        if let (Some(env), Some(es)) = (env, env_state) {
            env.load_state(es)
                .map_err(|e| Error::checkpoint(&state_p, format!("environment state: {e}")))?;
        }
        Ok(())
    }
}

/// The accessors both learners expose of their loop (`self.cfg`, `self.run`,
/// `self.checkpoint_dir`), written once.
macro_rules! loop_accessors {
    ($config:ty) => {
        /// The config.
        pub fn config(&self) -> &$config {
            &self.cfg
        }

        /// Environment steps collected so far.
        pub fn steps(&self) -> u64 {
            self.run.step
        }

        /// Gradient updates so far.
        pub fn updates(&self) -> u64 {
            self.run.updates
        }

        /// Every curve row logged since step 0 (a resumed learner has the rows of the run it
        /// continues).
        pub fn curve(&self) -> &[$crate::train::CurveRow] {
            &self.run.stats.curve
        }

        /// Save a checkpoint into `dir` every `checkpoint_every` steps and at the end of
        /// `train`.
        pub fn set_checkpoint_dir(&mut self, dir: Option<std::path::PathBuf>) {
            self.checkpoint_dir = dir;
        }
    };
}
pub(crate) use loop_accessors;

//! The vectorised environment interface the learners collect experience from.
//!
//! # Semantics
//!
//! A `VecEnv` holds `N` independent environments and steps all of them in one call.
//!
//! * Observations are `f32`, row-major `[N, obs_dim]`.
//! * Actions are either continuous, row-major `[N, act_dim]` and inside the bounds reported by
//!   [`ActionSpace::Continuous`], or discrete indices `[N]` below [`ActionSpace::Discrete`]'s `n`.
//! * **Auto-reset (same step).** When environment `i` terminates or is truncated by a step, the
//!   environment resets itself inside that same call: `StepOut::obs` row `i` is the first
//!   observation of the *next* episode, while `StepOut::final_obs` row `i` is the last observation
//!   of the episode that just ended (what a learner bootstraps from on truncation). For
//!   environments that did not finish, `final_obs` row `i` equals `obs` row `i`, so a learner can
//!   always use `final_obs` as the transition's next state.
//! * `terminated` means a true terminal state (no bootstrapping); `truncated` means the episode
//!   was cut (time limit) and the learner bootstraps from `final_obs`.
//! * `duration` is the number of primitive time steps the transition took (1 for ordinary
//!   environments). Semi-MDPs such as the high-level policy over options, where one step is a whole
//!   option run, report the option's length; the learners discount the bootstrap by
//!   `gamma^duration`.

use serde_json::Value;

/// The action space shared by all `N` environments.
#[derive(Clone, Debug, PartialEq)]
pub enum ActionSpace {
    /// Box actions with per-dimension bounds (`low.len() == high.len() == act_dim`).
    Continuous {
        /// Lower bounds.
        low: Vec<f32>,
        /// Upper bounds.
        high: Vec<f32>,
    },
    /// `n` discrete actions, `0..n`.
    Discrete(usize),
}

/// Actions for one vectorised step.
#[derive(Clone, Copy, Debug)]
pub enum Actions<'a> {
    /// Row-major `[N, act_dim]`.
    Continuous(&'a [f32]),
    /// `[N]` indices.
    Discrete(&'a [u32]),
}

/// The result of one vectorised step; buffers are reused between calls.
#[derive(Clone, Debug, Default)]
pub struct StepOut {
    /// `[N, obs_dim]`: the observation to act on next (first observation of a new episode where
    /// one just ended).
    pub obs: Vec<f32>,
    /// `[N, obs_dim]`: the observation reached by this step (before any auto-reset).
    pub final_obs: Vec<f32>,
    /// `[N]` rewards.
    pub reward: Vec<f32>,
    /// `[N]` true terminal states.
    pub terminated: Vec<bool>,
    /// `[N]` time-limit truncations.
    pub truncated: Vec<bool>,
    /// `[N]` primitive steps the transition took (1 unless the environment is a semi-MDP).
    pub duration: Vec<f32>,
}

impl StepOut {
    /// Buffers sized for `n` environments of `obs_dim` (durations default to 1).
    pub fn new(n: usize, obs_dim: usize) -> Self {
        Self {
            obs: vec![0.0; n * obs_dim],
            final_obs: vec![0.0; n * obs_dim],
            reward: vec![0.0; n],
            terminated: vec![false; n],
            truncated: vec![false; n],
            duration: vec![1.0; n],
        }
    }
}

/// `N` environments stepped together (see the module documentation for the exact semantics).
pub trait VecEnv {
    /// `N`.
    fn num_envs(&self) -> usize;
    /// Length of one observation row.
    fn obs_dim(&self) -> usize;
    /// The action space.
    fn action_space(&self) -> ActionSpace;
    /// Reset every environment; environment `i` is seeded from `(seed, i)`. Writes `[N, obs_dim]`.
    fn reset(&mut self, seed: u64, obs: &mut [f32]);
    /// Step every environment once, auto-resetting finished ones (see module docs).
    fn step(&mut self, actions: Actions<'_>, out: &mut StepOut);
    /// The complete environment state (including its random generators), for bitwise resume.
    /// `None` (the default) means the environment cannot be checkpointed: a resumed run then
    /// restarts its episodes and is not bitwise identical to an uninterrupted one.
    fn save_state(&self) -> Option<Value> {
        None
    }
    /// Restore a state produced by [`VecEnv::save_state`].
    fn load_state(&mut self, _state: &Value) -> Result<(), String> {
        Err("this environment does not support checkpoints".into())
    }
}

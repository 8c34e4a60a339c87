//! What both learners share: progress hooks, curves, reports and policy evaluation.

use std::io::Write;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::Error;
use crate::vec_env::{Actions, StepOut, VecEnv};

/// A snapshot of training progress passed to hooks.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Progress {
    /// Environment transitions collected so far (over the learner's whole life).
    pub step: u64,
    /// The step this `train` call stops at.
    pub target_step: u64,
    /// Gradient updates so far.
    pub updates: u64,
    /// Episodes finished so far.
    pub episodes: u64,
    /// Mean return of the last (up to) 100 finished episodes.
    pub recent_return: Option<f64>,
    /// Last critic / Q loss.
    pub loss: f32,
    /// Last actor loss (DDPG; 0 for DQN).
    pub actor_loss: f32,
}

/// Training callbacks; every method has a no-op default. `()` is the empty hook.
pub trait TrainHook {
    /// After every vectorised step.
    fn on_step(&mut self, _p: &Progress) {}
    /// When an episode ends (`ret` is its undiscounted return).
    fn on_episode(&mut self, _ret: f64, _len: u64) {}
    /// Every `log_every` steps, with the row appended to the curve.
    fn on_log(&mut self, _row: &CurveRow) {}
    /// Asked after every vectorised step: `true` ends `train` there (a cancellation). The
    /// learner's state is then exactly that of an uninterrupted run at the same step, so a
    /// checkpoint saved now resumes to the same bits.
    fn stop(&self) -> bool {
        false
    }
}

impl TrainHook for () {}

/// One row of the learning curve.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CurveRow {
    /// Environment steps.
    pub step: u64,
    /// Gradient updates.
    pub updates: u64,
    /// Episodes finished.
    pub episodes: u64,
    /// Mean return of the last 100 episodes (NaN before the first).
    #[serde(with = "non_finite")]
    pub recent_return: f64,
    /// Critic / Q loss.
    #[serde(with = "non_finite")]
    pub loss: f32,
    /// Actor loss (DDPG).
    #[serde(with = "non_finite")]
    pub actor_loss: f32,
}

/// JSON has no NaN or infinity: such a float is written as the string `"NaN"`, `"inf"` or
/// `"-inf"` (a curve row before the first episode has a NaN return) and read back to the same
/// value; finite floats stay numbers.
mod non_finite {
    use serde::{Deserialize, Deserializer, Serializer};

    pub trait Float: Copy {
        fn to_f64(self) -> f64;
        fn from_f64(v: f64) -> Self;
    }
    impl Float for f64 {
        fn to_f64(self) -> f64 {
            self
        }
        fn from_f64(v: f64) -> Self {
            v
        }
    }
    impl Float for f32 {
        fn to_f64(self) -> f64 {
            self as f64
        }
        fn from_f64(v: f64) -> Self {
            v as f32
        }
    }

    pub fn serialize<T: Float + serde::Serialize, S: Serializer>(v: &T, s: S) -> Result<S::Ok, S::Error> {
        let x = v.to_f64();
        if x.is_nan() {
            s.serialize_str("NaN")
        } else if x.is_infinite() {
            s.serialize_str(if x > 0.0 { "inf" } else { "-inf" })
        } else {
            v.serialize(s)
        }
    }

    #[derive(Deserialize)]
    #[serde(untagged)]
    enum Repr<T> {
        Number(T),
        Text(String),
    }

    pub fn deserialize<'de, T, D>(d: D) -> Result<T, D::Error>
    where
        T: Float + Deserialize<'de>,
        D: Deserializer<'de>,
    {
        match Repr::<T>::deserialize(d)? {
            Repr::Number(v) => Ok(v),
            Repr::Text(t) => match t.as_str() {
                "NaN" => Ok(T::from_f64(f64::NAN)),
                "inf" => Ok(T::from_f64(f64::INFINITY)),
                "-inf" => Ok(T::from_f64(f64::NEG_INFINITY)),
                _ => Err(serde::de::Error::custom(format!(
                    "expected a number, got \"{t}\""
                ))),
            },
        }
    }
}

/// What `train` returns.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TrainReport {
    /// Environment steps at the end.
    pub steps: u64,
    /// Gradient updates at the end.
    pub updates: u64,
    /// Episodes finished at the end.
    pub episodes: u64,
    /// Mean of the last 100 training-episode returns.
    pub recent_return: Option<f64>,
    /// Curve rows written during this call.
    pub curve: Vec<CurveRow>,
    /// The call ended early because the hook asked it to stop (`TrainHook::stop`).
    pub stopped: bool,
}

/// Write curve rows as CSV (header `step,updates,episodes,recent_return,loss,actor_loss`).
pub fn write_curve_csv(rows: &[CurveRow], path: &Path) -> Result<(), Error> {
    let mut s = String::from("step,updates,episodes,recent_return,loss,actor_loss\n");
    for r in rows {
        s.push_str(&format!(
            "{},{},{},{},{},{}\n",
            r.step, r.updates, r.episodes, r.recent_return, r.loss, r.actor_loss
        ));
    }
    let mut f = std::fs::File::create(path).map_err(|e| Error::Io {
        path: path.to_path_buf(),
        source: e,
    })?;
    f.write_all(s.as_bytes()).map_err(|e| Error::Io {
        path: path.to_path_buf(),
        source: e,
    })
}

/// Episode bookkeeping for `N` environments.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub(crate) struct EpisodeStats {
    pub ret: Vec<f64>,
    pub len: Vec<u64>,
    pub recent: std::collections::VecDeque<f64>,
    pub episodes: u64,
    /// Every curve row since step 0, across resumed runs (a checkpoint carries it, so a
    /// resumed run's curve is the uninterrupted run's). Empty in older checkpoints.
    #[serde(default)]
    pub curve: Vec<CurveRow>,
}

impl EpisodeStats {
    pub fn new(n: usize) -> Self {
        Self {
            ret: vec![0.0; n],
            len: vec![0; n],
            recent: Default::default(),
            episodes: 0,
            curve: Vec::new(),
        }
    }
    /// Account for one step's rewards; returns the environments whose episode ended.
    pub fn record(&mut self, out: &StepOut, hook: &mut dyn TrainHook) {
        for i in 0..self.ret.len() {
            self.ret[i] += out.reward[i] as f64;
            self.len[i] += 1;
            if out.terminated[i] || out.truncated[i] {
                hook.on_episode(self.ret[i], self.len[i]);
                self.recent.push_back(self.ret[i]);
                if self.recent.len() > 100 {
                    self.recent.pop_front();
                }
                self.episodes += 1;
                self.ret[i] = 0.0;
                self.len[i] = 0;
            }
        }
    }
    pub fn recent_mean(&self) -> Option<f64> {
        (!self.recent.is_empty()).then(|| self.recent.iter().sum::<f64>() / self.recent.len() as f64)
    }
}

/// `(obs [n, obs_dim], n, actions [n, act_dim])`.
pub type ContinuousPolicyFn<'a> = dyn Fn(&[f32], usize, &mut [f32]) + 'a;
/// `(obs [n, obs_dim], n, action indices [n])`.
pub type DiscretePolicyFn<'a> = dyn Fn(&[f32], usize, &mut [u32]) + 'a;

/// A policy for evaluation: writes actions for `n` observation rows.
pub enum Policy<'a> {
    /// Continuous actions `[n, act_dim]` from observations `[n, obs_dim]`.
    Continuous(&'a ContinuousPolicyFn<'a>),
    /// Discrete actions `[n]` from observations.
    Discrete(&'a DiscretePolicyFn<'a>),
}

/// Run the first episode of every environment in `env` (reset with `seed`) under `policy` and
/// return the `N` undiscounted returns. Use an env with `N` = number of evaluation episodes.
pub fn evaluate(
    env: &mut dyn VecEnv,
    policy: Policy<'_>,
    act_dim: usize,
    seed: u64,
    max_steps: u64,
) -> Vec<f64> {
    let n = env.num_envs();
    let od = env.obs_dim();
    let mut obs = vec![0.0; n * od];
    env.reset(seed, &mut obs);
    let mut out = StepOut::new(n, od);
    let mut ret = vec![0.0; n];
    let mut done = vec![false; n];
    let mut cont = vec![0.0f32; n * act_dim];
    let mut disc = vec![0u32; n];
    for _ in 0..max_steps {
        match &policy {
            Policy::Continuous(f) => {
                f(&obs, n, &mut cont);
                env.step(Actions::Continuous(&cont), &mut out);
            }
            Policy::Discrete(f) => {
                f(&obs, n, &mut disc);
                env.step(Actions::Discrete(&disc), &mut out);
            }
        }
        for i in 0..n {
            if !done[i] {
                ret[i] += out.reward[i] as f64;
                done[i] = out.terminated[i] || out.truncated[i];
            }
        }
        std::mem::swap(&mut obs, &mut out.obs);
        if done.iter().all(|d| *d) {
            break;
        }
    }
    ret
}

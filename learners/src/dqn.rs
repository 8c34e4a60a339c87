//! Double DQN (van Hasselt et al. 2016) for the high-level policy over options, CleanRL style
//! (the loop's plumbing shared with DDPG is `run.rs`).
//!
//! Per update: `a* = argmax_a Q(s', a)` (online), `y = r + discount * Q'(s', a*)` (target),
//! Huber loss (delta 1) on `Q(s, a) - y`, Adam. The target copies the online network every
//! `target_update_every` environment steps. `discount = gamma^duration` (0 on termination), so
//! semi-MDP environments (one step = one option run of `duration` primitive steps) are handled.
//! Exploration: Boltzmann (`softmax(Q / temperature)`, the paper's) or linearly decayed
//! epsilon-greedy; the first `warmup_steps` transitions use uniform random actions and no updates.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::Error;
use crate::burn_nets::{AdamSettings, BurnDqn};
use crate::checkpoint::{self, CheckpointWriter, ExportMeta, Manifest, TensorMap};
use crate::ddpg::Engine;
use crate::mlp::{Adam, Cache, Grads, Mlp, OutputActivation};
use crate::replay::{Batch, ReplayBuffer};
use crate::rng::Rng;
use crate::run::LoopState;
use crate::train::{TrainHook, TrainReport};
use crate::vec_env::{ActionSpace, Actions, StepOut, VecEnv};

/// Exploration rule.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Exploration {
    /// Sample from `softmax(Q / temperature)`.
    Boltzmann,
    /// Uniform random with probability epsilon, greedy otherwise.
    EpsilonGreedy,
}

/// Every DQN hyper-parameter. Defaults follow SPEC section 9 (the paper's code).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DqnConfig {
    /// Hidden-layer widths (paper: one layer of 32).
    pub hidden: Vec<usize>,
    /// Adam learning rate (not stated by the paper; 1e-3 like the low-level policies).
    pub lr: f32,
    /// Adam beta 1.
    pub adam_beta1: f32,
    /// Adam beta 2.
    pub adam_beta2: f32,
    /// Adam epsilon.
    pub adam_epsilon: f32,
    /// Discount factor (per primitive step; SMDP transitions use `gamma^duration`).
    pub gamma: f32,
    /// Minibatch size.
    pub batch_size: usize,
    /// Replay capacity in transitions.
    pub replay_capacity: usize,
    /// Transitions collected (uniform random actions) before the first update.
    pub warmup_steps: u64,
    /// Gradient updates per collected transition (fractions allowed).
    pub updates_per_step: f64,
    /// Environment steps between update bursts; each burst runs the updates owed since the last
    /// one (SB3's `train_freq`; 1 = update after every step).
    pub train_every: u64,
    /// Environment steps between hard target updates.
    pub target_update_every: u64,
    /// Exploration rule (paper: Boltzmann).
    pub exploration: Exploration,
    /// Boltzmann temperature (paper: 1).
    pub temperature: f32,
    /// Epsilon at the end of warm-up (epsilon-greedy).
    pub epsilon_start: f64,
    /// Final epsilon (epsilon-greedy).
    pub epsilon_end: f64,
    /// Steps after warm-up over which epsilon decays linearly.
    pub epsilon_decay_steps: u64,
    /// Total environment steps of a full training run.
    pub total_steps: u64,
    /// Environments collected from at once.
    pub num_envs: usize,
    /// Update implementation.
    pub engine: Engine,
    /// Steps between curve rows / `on_log` calls.
    pub log_every: u64,
    /// Steps between checkpoints when a checkpoint directory is set (0 = only at the end).
    pub checkpoint_every: u64,
}

impl Default for DqnConfig {
    fn default() -> Self {
        Self {
            hidden: vec![32],
            lr: 1e-3,
            adam_beta1: 0.9,
            adam_beta2: 0.999,
            adam_epsilon: 1e-8,
            gamma: 0.99,
            batch_size: 32,
            replay_capacity: 100_000,
            warmup_steps: 1_000,
            updates_per_step: 1.0,
            train_every: 1,
            target_update_every: 10_000,
            exploration: Exploration::Boltzmann,
            temperature: 1.0,
            epsilon_start: 1.0,
            epsilon_end: 0.05,
            epsilon_decay_steps: 100_000,
            total_steps: 1_000_000,
            num_envs: 1,
            engine: Engine::Fast,
            log_every: 1_000,
            checkpoint_every: 0,
        }
    }
}

impl DqnConfig {
    crate::config::config_file_methods!();

    /// Check value ranges.
    pub fn validate(&self) -> Result<(), String> {
        let bad = |k: &str, why: &str| Err(format!("`{k}` {why}"));
        crate::config::check_shared(
            &[("lr", self.lr)],
            [self.adam_beta1, self.adam_beta2, self.adam_epsilon],
            self.batch_size,
            self.replay_capacity,
            self.num_envs,
            &self.hidden,
        )?;
        for (k, v) in [
            ("epsilon_start", self.epsilon_start),
            ("epsilon_end", self.epsilon_end),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return bad(k, "must be in [0, 1]");
            }
        }
        if !(0.0..=1.0).contains(&self.gamma) {
            return bad("gamma", "must be in [0, 1]");
        }
        if self.temperature.is_nan() || self.temperature <= 0.0 {
            return bad("temperature", "must be positive");
        }
        if !(self.updates_per_step >= 0.0 && self.updates_per_step.is_finite()) {
            return bad("updates_per_step", "must be finite and >= 0");
        }
        Ok(())
    }
}

#[derive(Clone, Debug)]
struct FastNets {
    q: Mlp,
    q_t: Mlp,
    opt: Adam,
    cache: Cache,
    grads: Grads,
    q2: Vec<f32>,
    q2t: Vec<f32>,
    qv: Vec<f32>,
    dq: Vec<f32>,
}

/// Sample an index with probability `softmax(row / temperature)` (max-shifted, in `f64`).
pub fn boltzmann(row: &[f32], temperature: f64, rng: &mut Rng) -> usize {
    let m = row.iter().cloned().fold(f32::NEG_INFINITY, f32::max) as f64;
    let mut u = rng.uniform()
        * row
            .iter()
            .map(|q| ((*q as f64 - m) / temperature).exp())
            .sum::<f64>();
    for (k, q) in row.iter().enumerate() {
        let w = ((*q as f64 - m) / temperature).exp();
        if u < w {
            return k;
        }
        u -= w;
    }
    row.len() - 1
}

fn argmax(row: &[f32]) -> usize {
    let mut best = 0;
    for (k, v) in row.iter().enumerate() {
        if *v > row[best] {
            best = k;
        }
    }
    best
}

impl FastNets {
    fn update(&mut self, b: &Batch, na: usize) -> f32 {
        let n = b.reward.len();
        self.q2.resize(n * na, 0.0);
        self.q2t.resize(n * na, 0.0);
        self.q.forward_batch(&b.next_obs, n, &mut self.q2);
        self.q_t.forward_batch(&b.next_obs, n, &mut self.q2t);
        self.q.forward_train(&b.obs, n, &mut self.cache, &mut self.qv);
        self.dq.clear();
        self.dq.resize(n * na, 0.0);
        let mut loss = 0.0;
        for i in 0..n {
            let a_star = argmax(&self.q2[i * na..(i + 1) * na]);
            let y = b.reward[i] + b.discount[i] * self.q2t[i * na + a_star];
            let a = b.act[i] as usize;
            let d = self.qv[i * na + a] - y;
            let c = d.abs().min(1.0);
            loss += 0.5 * c * c + (d.abs() - c);
            self.dq[i * na + a] = d.clamp(-1.0, 1.0) / n as f32;
        }
        self.q.backward(&mut self.cache, &self.dq, &mut self.grads, None);
        self.opt.step(&mut self.q, &self.grads);
        loss / n as f32
    }
}

enum Nets {
    Fast(Box<FastNets>),
    Burn(Box<BurnDqn>),
}

#[derive(Serialize, Deserialize)]
struct State {
    format: String,
    algo: String,
    config: DqnConfig,
    obs_dim: usize,
    num_actions: usize,
    seed: u64,
    #[serde(flatten)]
    run: LoopState,
    last_loss: f32,
    adam_time: u64,
    replay_head: usize,
    replay_len: usize,
    env_state: Option<serde_json::Value>,
    /// Size and hash of every other file of the checkpoint (empty in older checkpoints).
    #[serde(default)]
    files: Manifest,
    /// Burn engine: state-tensor count of the optimiser file.
    #[serde(default)]
    optimizer_tensors: BTreeMap<String, usize>,
}

/// A double-DQN learner.
pub struct Dqn {
    cfg: DqnConfig,
    obs_dim: usize,
    num_actions: usize,
    seed: u64,
    nets: Nets,
    replay: ReplayBuffer,
    run: LoopState,
    last_loss: f32,
    batch: Batch,
    checkpoint_dir: Option<PathBuf>,
}

impl Dqn {
    /// A fresh learner over `num_actions` discrete actions; all randomness derives from `seed`.
    pub fn new(cfg: DqnConfig, obs_dim: usize, num_actions: usize, seed: u64) -> Result<Self, Error> {
        cfg.validate().map_err(Error::InvalidArgument)?;
        if num_actions == 0 {
            return Err(Error::InvalidArgument("num_actions must be positive".into()));
        }
        let mut init = Rng::derive(seed, 0xA11CE);
        let mut w = vec![obs_dim];
        w.extend(&cfg.hidden);
        w.push(num_actions);
        let q = Mlp::new_random(&w, OutputActivation::Identity, &mut init);
        let nets = Self::make_nets(&cfg, q);
        let n = cfg.num_envs;
        Ok(Self {
            replay: ReplayBuffer::new(cfg.replay_capacity, obs_dim, 1),
            run: LoopState::new(n, obs_dim, Rng::derive(seed, 1)),
            cfg,
            obs_dim,
            num_actions,
            seed,
            nets,
            last_loss: 0.0,
            batch: Batch::default(),
            checkpoint_dir: None,
        })
    }

    fn make_nets(cfg: &DqnConfig, q: Mlp) -> Nets {
        match cfg.engine {
            Engine::Fast => Nets::Fast(Box::new(FastNets {
                opt: Adam::new(&q, cfg.lr, cfg.adam_beta1, cfg.adam_beta2, cfg.adam_epsilon),
                grads: Grads::zeros_like(&q),
                q_t: q.clone(),
                q,
                cache: Cache::default(),
                q2: Vec::new(),
                q2t: Vec::new(),
                qv: Vec::new(),
                dq: Vec::new(),
            })),
            Engine::Burn => Nets::Burn(Box::new(BurnDqn::new(
                &q,
                AdamSettings {
                    lr: cfg.lr,
                    beta_1: cfg.adam_beta1,
                    beta_2: cfg.adam_beta2,
                    epsilon: cfg.adam_epsilon,
                },
            ))),
        }
    }

    crate::run::loop_accessors!(DqnConfig);

    /// The online Q-network as a plain MLP.
    pub fn q_mlp(&self) -> Mlp {
        match &self.nets {
            Nets::Fast(f) => f.q.clone(),
            Nets::Burn(b) => b.q_mlp(),
        }
    }

    /// Add one transition (`action` index) to the replay buffer.
    pub fn observe(
        &mut self,
        obs: &[f32],
        action: u32,
        reward: f32,
        next_obs: &[f32],
        terminated: bool,
        duration: f32,
    ) {
        let disc = if terminated {
            0.0
        } else {
            self.cfg.gamma.powf(duration)
        };
        self.replay.push(obs, &[action as f32], reward, next_obs, disc);
    }

    /// One update from a replay sample (`None` while the buffer is empty).
    pub fn update(&mut self) -> Option<f32> {
        if !self
            .replay
            .sample(self.cfg.batch_size, &mut self.run.rng, &mut self.batch)
        {
            return None;
        }
        let b = std::mem::take(&mut self.batch);
        let l = self.update_on(&b);
        self.batch = b;
        Some(l)
    }

    /// One update on a given batch (`b.act` holds action indices as `f32`).
    pub fn update_on(&mut self, b: &Batch) -> f32 {
        self.run.updates += 1;
        match &mut self.nets {
            Nets::Fast(f) => f.update(b, self.num_actions),
            Nets::Burn(n) => n.update(b),
        }
    }

    /// Copy the online network into the target.
    pub fn hard_update_target(&mut self) {
        match &mut self.nets {
            Nets::Fast(f) => f.q_t = f.q.clone(),
            Nets::Burn(b) => b.hard_update(),
        }
    }

    /// Greedy actions for observations `[n, obs_dim]`.
    pub fn act_greedy(&self, obs: &[f32], n: usize, out: &mut [u32]) {
        let q = self.q_mlp();
        let mut v = vec![0.0; n * self.num_actions];
        q.forward_batch(obs, n, &mut v);
        for i in 0..n {
            out[i] = argmax(&v[i * self.num_actions..(i + 1) * self.num_actions]) as u32;
        }
    }

    fn epsilon(&self) -> f64 {
        let t = self.run.step.saturating_sub(self.cfg.warmup_steps);
        if self.cfg.epsilon_decay_steps == 0 {
            return self.cfg.epsilon_end;
        }
        let f = (t as f64 / self.cfg.epsilon_decay_steps as f64).min(1.0);
        self.cfg.epsilon_start + f * (self.cfg.epsilon_end - self.cfg.epsilon_start)
    }

    /// Collect `steps` more transitions from `env`, updating as configured (see [`crate::Ddpg::train`]).
    pub fn train(
        &mut self,
        env: &mut dyn VecEnv,
        steps: u64,
        hook: &mut dyn TrainHook,
    ) -> Result<TrainReport, Error> {
        if env.action_space() != ActionSpace::Discrete(self.num_actions) {
            return Err(Error::InvalidArgument(format!(
                "env action space {:?} is not Discrete({})",
                env.action_space(),
                self.num_actions
            )));
        }
        self.run.begin(env, self.cfg.num_envs, self.obs_dim, self.seed)?;
        let n = env.num_envs();
        let (od, na) = (self.obs_dim, self.num_actions);
        let target = self.run.step + steps;
        let mut out = StepOut::new(n, od);
        let mut act = vec![0u32; n];
        let mut act_f32 = vec![0.0f32; n];
        let mut qv = vec![0.0f32; n * na];
        let mut report = TrainReport::default();
        let mut policy = self.q_mlp();
        while self.run.step < target {
            if self.run.step < self.cfg.warmup_steps {
                for a in act.iter_mut() {
                    *a = self.run.rng.below(na) as u32;
                }
            } else {
                policy.forward_batch(&self.run.obs, n, &mut qv);
                let eps = self.epsilon();
                for (i, act_i) in act.iter_mut().enumerate() {
                    let row = &qv[i * na..(i + 1) * na];
                    *act_i = match self.cfg.exploration {
                        Exploration::EpsilonGreedy => {
                            if self.run.rng.uniform() < eps {
                                self.run.rng.below(na) as u32
                            } else {
                                argmax(row) as u32
                            }
                        }
                        Exploration::Boltzmann => {
                            boltzmann(row, self.cfg.temperature as f64, &mut self.run.rng) as u32
                        }
                    };
                }
            }
            env.step(Actions::Discrete(&act), &mut out);
            for (f, a) in act_f32.iter_mut().zip(&act) {
                *f = *a as f32;
            }
            self.run.push(&mut self.replay, &act_f32, 1, &out, self.cfg.gamma);
            let before = self.run.advance(&mut out, hook);
            let te = self.cfg.train_every.max(1);
            if self.run.step > self.cfg.warmup_steps {
                self.run.credit += self.cfg.updates_per_step * n as f64;
            }
            if self.run.step > self.cfg.warmup_steps && before / te != self.run.step / te {
                let mut updated = false;
                while self.run.credit >= 1.0 {
                    self.run.credit -= 1.0;
                    if let Some(l) = self.update() {
                        if !l.is_finite() {
                            return Err(Error::NonFinite {
                                what: "Q loss",
                                step: self.run.step,
                                last_checkpoint: self.checkpoint_dir.clone(),
                            });
                        }
                        self.last_loss = l;
                        updated = true;
                    }
                }
                if updated {
                    policy = self.q_mlp();
                }
            }
            let tu = self.cfg.target_update_every.max(1);
            if before / tu != self.run.step / tu {
                self.hard_update_target();
            }
            let after = self.run.after_step(
                before,
                target,
                (self.last_loss, 0.0),
                self.cfg.log_every,
                self.cfg.checkpoint_every,
                hook,
                &mut report,
            );
            if after.checkpoint
                && let Some(dir) = self.checkpoint_dir.clone()
            {
                self.save_checkpoint(&dir, Some(&*env))?;
            }
            if after.stop {
                report.stopped = true;
                break;
            }
        }
        if let Some(dir) = self.checkpoint_dir.clone() {
            self.save_checkpoint(&dir, Some(&*env))?;
        }
        Ok(self.run.finish(report))
    }

    /// Write a resumable checkpoint into `dir` (see [`crate::checkpoint`] for the files of each
    /// engine; atomic per file; `state.json`, with the manifest of the other files, is written
    /// last).
    pub fn save_checkpoint(&self, dir: &Path, env: Option<&dyn VecEnv>) -> Result<(), Error> {
        let (_, tensors_p, replay_p) = checkpoint::files(dir);
        let mut out = CheckpointWriter::new(dir);
        let mut optimizer_tensors = BTreeMap::new();
        let adam_time = match &self.nets {
            Nets::Fast(f) => {
                let mut map = TensorMap::default();
                checkpoint::put_mlp(&mut map, "q", &f.q);
                checkpoint::put_mlp(&mut map, "q_target", &f.q_t);
                for (name, g) in [("adam_m", &f.opt.m), ("adam_v", &f.opt.v)] {
                    for (l, (w, b)) in g.weight.iter().zip(&g.bias).enumerate() {
                        map.put(format!("{name}.{}.weight", 2 * l), vec![w.len()], w.clone());
                        map.put(format!("{name}.{}.bias", 2 * l), vec![b.len()], b.clone());
                    }
                }
                let bytes = map.to_bytes(None).map_err(|e| Error::checkpoint(&tensors_p, e))?;
                out.write(checkpoint::TENSORS, &bytes)?;
                f.opt.time
            }
            Nets::Burn(b) => {
                for f in b.to_burnpack(dir)? {
                    if let Some(n) = f.optimizer_tensors {
                        optimizer_tensors.insert(f.name.to_string(), n);
                    }
                    out.write(f.name, &f.bytes)?;
                }
                0
            }
        };
        let bytes = crate::replay_io::to_bytes(&self.replay).map_err(|e| Error::checkpoint(&replay_p, e))?;
        out.write(checkpoint::REPLAY, &bytes)?;
        let st = State {
            format: checkpoint::STATE_FORMAT.into(),
            algo: "dqn".into(),
            config: self.cfg.clone(),
            obs_dim: self.obs_dim,
            num_actions: self.num_actions,
            seed: self.seed,
            run: self.run.clone(),
            last_loss: self.last_loss,
            adam_time,
            replay_head: self.replay.head,
            replay_len: self.replay.len,
            env_state: env.and_then(|e| e.save_state()),
            files: out.manifest,
            optimizer_tensors,
        };
        checkpoint::write_state(dir, &st)
    }

    /// Load a checkpoint written by [`Dqn::save_checkpoint`] (and restore `env`'s state).
    pub fn load_checkpoint(dir: &Path, env: Option<&mut dyn VecEnv>) -> Result<Self, Error> {
        let st: State = checkpoint::read_state(dir, "dqn", "DQN")?;
        let state_p = dir.join(checkpoint::STATE);
        let mut me = Self::new(st.config.clone(), st.obs_dim, st.num_actions, st.seed)
            .map_err(|e| Error::checkpoint(&state_p, e.to_string()))?;
        match &mut me.nets {
            Nets::Fast(fast) => {
                let (f, bytes) = checkpoint::read_checked(dir, checkpoint::TENSORS, &st.files)?;
                let f = &f;
                let (mut map, _) = TensorMap::parse(&bytes, f)?;
                let mut w = vec![st.obs_dim];
                w.extend(&st.config.hidden);
                w.push(st.num_actions);
                let q = checkpoint::take_mlp(&mut map, "q", &w, OutputActivation::Identity, f)?;
                let q_t = checkpoint::take_mlp(&mut map, "q_target", &w, OutputActivation::Identity, f)?;
                for (name, g) in [("adam_m", &mut fast.opt.m), ("adam_v", &mut fast.opt.v)] {
                    for l in 0..q.layers.len() {
                        g.weight[l] =
                            map.take(&format!("{name}.{}.weight", 2 * l), q.layers[l].weight.len(), f)?;
                        g.bias[l] = map.take(&format!("{name}.{}.bias", 2 * l), q.layers[l].bias.len(), f)?;
                    }
                }
                fast.opt.time = st.adam_time;
                fast.q = q;
                fast.q_t = q_t;
            }
            Nets::Burn(b) => b.load_burnpack(dir, &st.files, &st.optimizer_tensors)?,
        }
        me.run.restore(
            st.run,
            dir,
            &st.files,
            &mut me.replay,
            (st.replay_head, st.replay_len),
            env,
            st.env_state.as_ref(),
        )?;
        me.last_loss = st.last_loss;
        Ok(me)
    }

    /// Export the online Q-network to `path` (see [`checkpoint::export_safetensors`]).
    pub fn export_q(&self, path: &Path, feature_layout: &str, command: &str) -> Result<(), Error> {
        let meta = ExportMeta {
            feature_layout: feature_layout.into(),
            command: command.into(),
            config_json: serde_json::to_string(&self.cfg.without_checkpointing()).unwrap_or_default(),
        };
        checkpoint::export_safetensors(&self.q_mlp(), "q", &meta, path)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn boltzmann_frequencies_follow_the_softmax() {
        let row = [1.0f32, 0.0, 2.0, -1.0];
        for t in [1.0, 0.5] {
            let z: f64 = row.iter().map(|q| (*q as f64 / t).exp()).sum();
            let mut counts = [0usize; 4];
            let mut rng = Rng::new(3);
            let n = 200_000;
            for _ in 0..n {
                counts[boltzmann(&row, t, &mut rng)] += 1;
            }
            for k in 0..4 {
                let p = (row[k] as f64 / t).exp() / z;
                let f = counts[k] as f64 / n as f64;
                assert!((f - p).abs() < 0.005, "t={t} k={k}: {f} vs {p}");
            }
        }
    }

    #[test]
    fn epsilon_decays_linearly_after_warmup_and_smdp_discounts_use_duration() {
        let cfg = DqnConfig {
            warmup_steps: 100,
            epsilon_decay_steps: 1000,
            ..Default::default()
        };
        let mut d = Dqn::new(cfg, 2, 3, 0).unwrap();
        d.run.step = 100;
        assert_eq!(d.epsilon(), 1.0);
        d.run.step = 600;
        assert!((d.epsilon() - (1.0 - 0.5 * 0.95)).abs() < 1e-12);
        d.run.step = 5000;
        assert!((d.epsilon() - 0.05).abs() < 1e-12);
        d.observe(&[0.0, 0.0], 1, 1.0, &[0.0, 0.0], false, 3.0);
        d.observe(&[0.0, 0.0], 1, 1.0, &[0.0, 0.0], true, 3.0);
        assert!((d.replay.discount[0] - 0.99f32.powi(3)).abs() < 1e-7);
        assert_eq!(d.replay.discount[1], 0.0);
    }
}

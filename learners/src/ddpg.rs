//! DDPG (Lillicrap et al. 2016) for the continuous low-level option policies, CleanRL style:
//! the config, the networks, one update, the action choice and update cadence of the collection
//! loop, and the checkpoint's tensors are in this file; the loop's plumbing (counters, replay
//! push, curve rows, checkpoint and stop cadence) is `run.rs`, shared with DQN.
//!
//! Per update: the critic regresses `Q(s, a)` on `y = r + discount * Q'(s', mu'(s'))` (MSE), the
//! actor then ascends `Q(s, mu(s))` through the *updated* critic, and both targets move by
//! `theta' <- tau theta + (1 - tau) theta'`. `discount` is `gamma^duration`, 0 on termination.
//! Exploration: `a = clip(mu(s) + half_range * OU(t))`, with `OU`'s sigma annealed linearly; the
//! first `warmup_steps` transitions use uniform random actions (as in SB3 / CleanRL) and no
//! updates. Critic input is `[obs, action]`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::Error;
use crate::burn_nets::{AdamSettings, BurnDdpg};
use crate::checkpoint::{self, CheckpointWriter, ExportMeta, Manifest, TensorMap};
use crate::mlp::{Adam, Cache, Grads, Mlp, OutputActivation};
use crate::noise::OuNoise;
use crate::obs_norm::{self, RunningStats};
use crate::replay::{Batch, ReplayBuffer};
use crate::rng::Rng;
use crate::run::LoopState;
use crate::train::{TrainHook, TrainReport};
use crate::vec_env::{ActionSpace, Actions, StepOut, VecEnv};

/// Which implementation performs the gradient updates.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Engine {
    /// Hand-written exact gradients and Adam on plain `f32` MLPs (default; ~10x faster at the
    /// paper's sizes; tested equal to the burn path).
    #[default]
    Fast,
    /// burn 0.22 on the flex CPU backend (the reference).
    Burn,
}

/// Every DDPG hyper-parameter. Defaults are the paper's (SPEC section 9).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DdpgConfig {
    /// Hidden-layer widths of the actor, and of the critic unless `critic_hidden` is set
    /// (paper: the policies have one layer of 32).
    pub hidden: Vec<usize>,
    /// Hidden-layer widths of the critic alone **[ours]**; empty (the default) means `hidden`.
    /// The paper gives the size of its control policies only.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub critic_hidden: Vec<usize>,
    /// Actor Adam learning rate.
    pub actor_lr: f32,
    /// Critic Adam learning rate.
    pub critic_lr: f32,
    /// Adam beta 1.
    pub adam_beta1: f32,
    /// Adam beta 2.
    pub adam_beta2: f32,
    /// Adam epsilon.
    pub adam_epsilon: f32,
    /// Discount factor.
    pub gamma: f32,
    /// Soft target-update rate.
    pub tau: f32,
    /// Minibatch size.
    pub batch_size: usize,
    /// Replay capacity in transitions.
    pub replay_capacity: usize,
    /// Transitions collected (with uniform random actions) before the first update.
    pub warmup_steps: u64,
    /// Gradient updates per collected transition (paper: 1; fractions allowed).
    pub updates_per_step: f64,
    /// OU mean-reversion rate theta.
    pub ou_theta: f64,
    /// OU time step dt.
    pub ou_dt: f64,
    /// OU sigma at step 0 (in units of the action half-range).
    pub ou_sigma_start: f64,
    /// OU sigma after annealing.
    pub ou_sigma_end: f64,
    /// Steps over which sigma is annealed linearly.
    pub ou_sigma_anneal_steps: u64,
    /// Weight of the actor's penalty on its pre-activations: the actor loss is
    /// `-mean Q(s, mu(s)) + preactivation_l2 * mean(z^2)`, z the actor's output before its tanh.
    /// 0 is the paper's DDPG. Without it an actor may drive its outputs deep into tanh's
    /// saturation, where their gradient vanishes, and stay there (the shipped pure Wait is a
    /// bang-bang controller: docs/options.md, "Wound steering and saturated actors").
    pub preactivation_l2: f32,
    /// Every reward is multiplied by this before the critic learns from it **[ours; 1 = the
    /// paper's DDPG]**: the critic's targets, and so the size of its action gradient, scale
    /// with it (Henderson et al. 2018, "Deep Reinforcement Learning that Matters", find DDPG
    /// sensitive to it). Returns and curves stay in the environment's units.
    #[serde(skip_serializing_if = "is_one")]
    pub reward_scale: f32,
    /// Normalise the nets' observation inputs by the running mean and std of every observation
    /// collected so far **[ours; off = the paper's DDPG]** (OpenAI baselines' DDPG option,
    /// without its clip, so that the normalisation folds into the exported actor's first layer:
    /// [`crate::obs_norm`]).
    #[serde(skip_serializing_if = "is_false")]
    pub obs_norm: bool,
    /// The floor on each feature's std under `obs_norm`: a feature that (nearly) never varied
    /// while training is scaled by at most `1 / obs_norm_min_std`. (Left out of the serialised
    /// config at its default, so the exports of the paper's settings keep their bytes.)
    #[serde(skip_serializing_if = "is_default_min_std")]
    pub obs_norm_min_std: f32,
    /// Total environment steps of a full training run (paper: 1,000,000 iterations).
    pub total_steps: u64,
    /// Environments collected from at once (1 = paper mode; more = fast mode).
    pub num_envs: usize,
    /// Update implementation.
    pub engine: Engine,
    /// Steps between curve rows / `on_log` calls.
    pub log_every: u64,
    /// Steps between checkpoints when a checkpoint directory is set (0 = only at the end).
    pub checkpoint_every: u64,
}

impl Default for DdpgConfig {
    fn default() -> Self {
        Self {
            hidden: vec![32],
            critic_hidden: Vec::new(),
            actor_lr: 1e-3,
            critic_lr: 1e-3,
            adam_beta1: 0.9,
            adam_beta2: 0.999,
            adam_epsilon: 1e-8,
            gamma: 0.99,
            tau: 1e-3,
            batch_size: 32,
            replay_capacity: 100_000,
            warmup_steps: 1_000,
            updates_per_step: 1.0,
            ou_theta: 0.15,
            ou_dt: 1.0,
            ou_sigma_start: 0.3,
            ou_sigma_end: 0.1,
            ou_sigma_anneal_steps: 500_000,
            preactivation_l2: 0.0,
            reward_scale: 1.0,
            obs_norm: false,
            obs_norm_min_std: DEFAULT_OBS_NORM_MIN_STD,
            total_steps: 1_000_000,
            num_envs: 1,
            engine: Engine::Fast,
            log_every: 1_000,
            checkpoint_every: 0,
        }
    }
}

fn is_one(v: &f32) -> bool {
    *v == 1.0
}

fn is_false(b: &bool) -> bool {
    !*b
}

const DEFAULT_OBS_NORM_MIN_STD: f32 = 0.1;

fn is_default_min_std(v: &f32) -> bool {
    *v == DEFAULT_OBS_NORM_MIN_STD
}

impl DdpgConfig {
    crate::config::config_file_methods!();

    /// The critic's hidden widths: `critic_hidden`, or `hidden` where that is empty.
    pub fn critic_widths(&self) -> &[usize] {
        if self.critic_hidden.is_empty() {
            &self.hidden
        } else {
            &self.critic_hidden
        }
    }

    /// Check value ranges.
    pub fn validate(&self) -> Result<(), String> {
        let bad = |k: &str, why: &str| Err(format!("`{k}` {why}"));
        crate::config::check_shared(
            &[("actor_lr", self.actor_lr), ("critic_lr", self.critic_lr)],
            [self.adam_beta1, self.adam_beta2, self.adam_epsilon],
            self.batch_size,
            self.replay_capacity,
            self.num_envs,
            &self.hidden,
        )?;
        if let Some(w) = self
            .critic_hidden
            .iter()
            .find(|&&w| w == 0 || w > crate::config::MAX_WIDTH)
        {
            return bad(
                "critic_hidden",
                &format!("widths must be in 1..={}, got {w}", crate::config::MAX_WIDTH),
            );
        }
        for (k, v) in [
            ("ou_theta", self.ou_theta),
            ("ou_dt", self.ou_dt),
            ("ou_sigma_start", self.ou_sigma_start),
            ("ou_sigma_end", self.ou_sigma_end),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(k, "must be a finite number >= 0");
            }
        }
        if !(self.reward_scale.is_finite() && self.reward_scale > 0.0) {
            return bad("reward_scale", "must be a finite number > 0");
        }
        if !(self.obs_norm_min_std.is_finite() && self.obs_norm_min_std > 0.0) {
            return bad("obs_norm_min_std", "must be a finite number > 0");
        }
        if !(self.preactivation_l2.is_finite() && self.preactivation_l2 >= 0.0) {
            return bad("preactivation_l2", "must be a finite number >= 0");
        }
        if !(0.0..=1.0).contains(&self.tau) {
            return bad("tau", "must be in [0, 1]");
        }
        if !(0.0..=1.0).contains(&self.gamma) {
            return bad("gamma", "must be in [0, 1]");
        }
        if !(self.updates_per_step >= 0.0 && self.updates_per_step.is_finite()) {
            return bad("updates_per_step", "must be finite and >= 0");
        }
        Ok(())
    }
}

/// The fast engine's state: plain MLPs, Adam moments and scratch buffers.
#[derive(Clone, Debug)]
struct FastNets {
    actor: Mlp,
    critic: Mlp,
    actor_t: Mlp,
    critic_t: Mlp,
    actor_opt: Adam,
    critic_opt: Adam,
    ca: Cache,
    cc: Cache,
    ct: Cache,
    ga: Grads,
    gc: Grads,
    buf: Vec<Vec<f32>>,
    preactivation_l2: f32,
}

fn concat_rows(a: &[f32], ad: usize, b: &[f32], bd: usize, n: usize, out: &mut Vec<f32>) {
    out.clear();
    for r in 0..n {
        out.extend_from_slice(&a[r * ad..(r + 1) * ad]);
        out.extend_from_slice(&b[r * bd..(r + 1) * bd]);
    }
}

impl FastNets {
    fn update(&mut self, b: &Batch, od: usize, ad: usize, tau: f32) -> (f32, f32) {
        let n = b.reward.len();
        let [a2, x, q, dq, a_pi, y, da] = &mut self.buf[..] else {
            unreachable!()
        };
        // TD target (the target nets reuse a cache so nothing is allocated per update).
        self.actor_t.forward_train(&b.next_obs, n, &mut self.ct, a2);
        concat_rows(&b.next_obs, od, a2, ad, n, x);
        self.critic_t.forward_train(x, n, &mut self.ct, q);
        y.clear();
        y.extend((0..n).map(|i| b.reward[i] + b.discount[i] * q[i]));
        // Critic: MSE.
        concat_rows(&b.obs, od, &b.act, ad, n, x);
        self.critic.forward_train(x, n, &mut self.cc, q);
        dq.clear();
        let mut closs = 0.0f32;
        for i in 0..n {
            let d = q[i] - y[i];
            closs += d * d;
            dq.push(2.0 * d / n as f32);
        }
        closs /= n as f32;
        self.critic.backward(&mut self.cc, dq, &mut self.gc, None);
        self.critic_opt.step(&mut self.critic, &self.gc);
        // Actor: maximise Q(s, mu(s)) through the updated critic.
        self.actor.forward_train(&b.obs, n, &mut self.ca, a_pi);
        concat_rows(&b.obs, od, a_pi, ad, n, x);
        self.critic.forward_train(x, n, &mut self.cc, q);
        let mut aloss = -q.iter().sum::<f32>() / n as f32;
        dq.clear();
        dq.resize(n, -1.0 / n as f32);
        da.resize(n * ad, 0.0);
        self.critic.backward_input(&mut self.cc, dq, od..od + ad, da);
        if self.preactivation_l2 > 0.0 {
            let l2 = self.preactivation_l2;
            aloss += l2 * self.ca.output_preactivation_mean_square();
            self.actor.backward_penalised(&mut self.ca, da, l2, &mut self.ga);
        } else {
            self.actor.backward(&mut self.ca, da, &mut self.ga, None);
        }
        self.actor_opt.step(&mut self.actor, &self.ga);
        self.actor_t.soft_update_from(&self.actor, tau);
        self.critic_t.soft_update_from(&self.critic, tau);
        (closs, aloss)
    }
}

enum Nets {
    Fast(Box<FastNets>),
    Burn(Box<BurnDdpg>),
}

/// Serialised non-tensor state (see [`crate::checkpoint`]).
#[derive(Serialize, Deserialize)]
struct State {
    format: String,
    algo: String,
    config: DdpgConfig,
    obs_dim: usize,
    act_dim: usize,
    low: Vec<f32>,
    high: Vec<f32>,
    seed: u64,
    #[serde(flatten)]
    run: LoopState,
    noise: OuNoise,
    last_loss: (f32, f32),
    actor_adam_time: u64,
    critic_adam_time: u64,
    replay_head: usize,
    replay_len: usize,
    env_state: Option<serde_json::Value>,
    /// Size and hash of every other file of the checkpoint (empty in older checkpoints).
    #[serde(default)]
    files: Manifest,
    /// Burn engine: state-tensor count of each optimiser file.
    #[serde(default)]
    optimizer_tensors: BTreeMap<String, usize>,
    /// The running observation statistics (`obs_norm` only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    obs_stats: Option<RunningStats>,
}

/// A DDPG learner: networks, replay, exploration and counters.
pub struct Ddpg {
    cfg: DdpgConfig,
    obs_dim: usize,
    act_dim: usize,
    low: Vec<f32>,
    high: Vec<f32>,
    seed: u64,
    nets: Nets,
    replay: ReplayBuffer,
    run: LoopState,
    noise: OuNoise,
    last_loss: (f32, f32),
    batch: Batch,
    checkpoint_dir: Option<PathBuf>,
    /// Every collected observation's running moments, where `obs_norm` is on.
    obs_stats: Option<RunningStats>,
}

impl Ddpg {
    /// A fresh learner; all randomness derives from `seed`.
    pub fn new(
        cfg: DdpgConfig,
        obs_dim: usize,
        act_dim: usize,
        action_low: &[f32],
        action_high: &[f32],
        seed: u64,
    ) -> Result<Self, Error> {
        cfg.validate().map_err(Error::InvalidArgument)?;
        if action_low.len() != act_dim
            || action_high.len() != act_dim
            || action_low
                .iter()
                .zip(action_high)
                .any(|(l, h)| l.partial_cmp(h) != Some(std::cmp::Ordering::Less))
        {
            return Err(Error::InvalidArgument(format!(
                "action bounds must have {act_dim} entries with low < high"
            )));
        }
        let mut init = Rng::derive(seed, 0xA11CE);
        let mut aw = vec![obs_dim];
        aw.extend(&cfg.hidden);
        aw.push(act_dim);
        let mut cw = vec![obs_dim + act_dim];
        cw.extend(cfg.critic_widths());
        cw.push(1);
        let mut actor = Mlp::new_random(&aw, OutputActivation::Tanh, &mut init);
        actor.set_bounds(action_low, action_high);
        let critic = Mlp::new_random(&cw, OutputActivation::Identity, &mut init);
        let nets = Self::make_nets(&cfg, actor, critic);
        let n = cfg.num_envs;
        let obs_stats = cfg.obs_norm.then(|| RunningStats::new(obs_dim));
        Ok(Self {
            obs_stats,
            replay: ReplayBuffer::new(cfg.replay_capacity, obs_dim, act_dim),
            run: LoopState::new(n, obs_dim, Rng::derive(seed, 1)),
            noise: OuNoise::new(
                n * act_dim,
                cfg.ou_theta,
                cfg.ou_dt,
                cfg.ou_sigma_start,
                cfg.ou_sigma_end,
                cfg.ou_sigma_anneal_steps,
            ),
            cfg,
            obs_dim,
            act_dim,
            low: action_low.to_vec(),
            high: action_high.to_vec(),
            seed,
            nets,
            last_loss: (0.0, 0.0),
            batch: Batch::default(),
            checkpoint_dir: None,
        })
    }

    fn make_nets(cfg: &DdpgConfig, actor: Mlp, critic: Mlp) -> Nets {
        let s = |lr| AdamSettings {
            lr,
            beta_1: cfg.adam_beta1,
            beta_2: cfg.adam_beta2,
            epsilon: cfg.adam_epsilon,
        };
        match cfg.engine {
            Engine::Fast => {
                let a = |m: &Mlp, lr| Adam::new(m, lr, cfg.adam_beta1, cfg.adam_beta2, cfg.adam_epsilon);
                Nets::Fast(Box::new(FastNets {
                    actor_opt: a(&actor, cfg.actor_lr),
                    critic_opt: a(&critic, cfg.critic_lr),
                    ga: Grads::zeros_like(&actor),
                    gc: Grads::zeros_like(&critic),
                    actor_t: actor.clone(),
                    critic_t: critic.clone(),
                    actor,
                    critic,
                    ca: Cache::default(),
                    cc: Cache::default(),
                    ct: Cache::default(),
                    buf: vec![Vec::new(); 7],
                    preactivation_l2: cfg.preactivation_l2,
                }))
            }
            Engine::Burn => Nets::Burn(Box::new(
                BurnDdpg::new(&actor, &critic, s(cfg.actor_lr), s(cfg.critic_lr))
                    .with_preactivation_l2(cfg.preactivation_l2),
            )),
        }
    }

    crate::run::loop_accessors!(DdpgConfig);

    /// The current actor as a plain MLP of the raw observations (for the simulator and
    /// planner; under `obs_norm` the normalisation is folded into its first layer).
    pub fn actor_mlp(&self) -> Mlp {
        let net = match &self.nets {
            Nets::Fast(f) => f.actor.clone(),
            Nets::Burn(b) => b.actor_mlp(),
        };
        match &self.obs_stats {
            Some(st) => {
                let (mean, std) = st.moments(self.cfg.obs_norm_min_std);
                obs_norm::fold_into_first_layer(&net, &mean, &std)
            }
            None => net,
        }
    }

    /// The current critic as a plain MLP (of normalised observations under `obs_norm`).
    pub fn critic_mlp(&self) -> Mlp {
        match &self.nets {
            Nets::Fast(f) => f.critic.clone(),
            Nets::Burn(b) => b.critic_mlp(),
        }
    }

    /// Add one transition to the replay buffer (for callers that collect experience themselves).
    pub fn observe(
        &mut self,
        obs: &[f32],
        act: &[f32],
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
        self.replay.push(obs, act, reward, next_obs, disc);
        if let Some(st) = &mut self.obs_stats {
            st.update(obs);
        }
    }

    /// One gradient update from a replay sample; `(critic_loss, actor_loss)`, `None` while the
    /// buffer is empty.
    pub fn update(&mut self) -> Option<(f32, f32)> {
        if !self
            .replay
            .sample(self.cfg.batch_size, &mut self.run.rng, &mut self.batch)
        {
            return None;
        }
        let mut b = std::mem::take(&mut self.batch);
        if self.cfg.reward_scale != 1.0 {
            b.reward.iter_mut().for_each(|r| *r *= self.cfg.reward_scale);
        }
        if let Some(st) = &self.obs_stats {
            let (mean, std) = st.moments(self.cfg.obs_norm_min_std);
            obs_norm::normalise(&mut b.obs, &mean, &std);
            obs_norm::normalise(&mut b.next_obs, &mean, &std);
        }
        let losses = self.update_on(&b);
        self.batch = b;
        Some(losses)
    }

    /// One gradient update on a given batch, as the nets read it (under `obs_norm` its
    /// observations already normalised, its rewards already times `reward_scale`).
    pub fn update_on(&mut self, b: &Batch) -> (f32, f32) {
        self.run.updates += 1;
        match &mut self.nets {
            Nets::Fast(f) => f.update(b, self.obs_dim, self.act_dim, self.cfg.tau),
            Nets::Burn(n) => n.update(b, self.cfg.tau),
        }
    }

    /// Deterministic actions `[n, act_dim]` for observations `[n, obs_dim]`.
    pub fn act(&self, obs: &[f32], n: usize, out: &mut [f32]) {
        match (&self.nets, &self.obs_stats) {
            (Nets::Fast(f), None) => f.actor.forward_batch(obs, n, out),
            _ => self.actor_mlp().forward_batch(obs, n, out),
        }
    }

    /// Collect `steps` more environment transitions from `env` (updating as configured), calling
    /// `hook`. The first call resets `env` with the learner's seed; later calls (and resumed
    /// learners) continue the running episodes.
    pub fn train(
        &mut self,
        env: &mut dyn VecEnv,
        steps: u64,
        hook: &mut dyn TrainHook,
    ) -> Result<TrainReport, Error> {
        match env.action_space() {
            ActionSpace::Continuous { low, high } if low == self.low && high == self.high => {}
            other => {
                return Err(Error::InvalidArgument(format!(
                    "env action space {other:?} differs from the learner's bounds"
                )));
            }
        }
        self.run.begin(env, self.cfg.num_envs, self.obs_dim, self.seed)?;
        let n = env.num_envs();
        let (od, ad) = (self.obs_dim, self.act_dim);
        let target = self.run.step + steps;
        let mut out = StepOut::new(n, od);
        let mut act = vec![0.0f32; n * ad];
        let mut report = TrainReport::default();
        let mut policy = self.actor_mlp();
        while self.run.step < target {
            // Act.
            if self.run.step < self.cfg.warmup_steps {
                for (k, a) in act.iter_mut().enumerate() {
                    let d = k % ad;
                    *a = self
                        .run
                        .rng
                        .uniform_range(self.low[d] as f64, self.high[d] as f64)
                        as f32;
                }
            } else {
                // Under `obs_norm` the moments move with every observation, so the folded
                // actor is refolded before every action.
                if self.obs_stats.is_some() {
                    policy = self.actor_mlp();
                }
                policy.forward_batch(&self.run.obs, n, &mut act);
                let noise = self.noise.sample(self.run.step, &mut self.run.rng);
                for (k, a) in act.iter_mut().enumerate() {
                    let d = k % ad;
                    let half = 0.5 * (self.high[d] - self.low[d]);
                    *a = (*a + half * noise[k] as f32).clamp(self.low[d], self.high[d]);
                }
            }
            env.step(Actions::Continuous(&act), &mut out);
            self.run.push(&mut self.replay, &act, ad, &out, self.cfg.gamma);
            if let Some(st) = &mut self.obs_stats {
                st.update(&self.run.obs);
            }
            for i in 0..n {
                if out.terminated[i] || out.truncated[i] {
                    self.noise.reset_env(i, ad);
                }
            }
            let before = self.run.advance(&mut out, hook);
            // Learn.
            if self.run.step > self.cfg.warmup_steps {
                self.run.credit += self.cfg.updates_per_step * n as f64;
                let mut updated = false;
                while self.run.credit >= 1.0 {
                    self.run.credit -= 1.0;
                    if let Some((c, a)) = self.update() {
                        if !c.is_finite() || !a.is_finite() {
                            return Err(Error::NonFinite {
                                what: if c.is_finite() {
                                    "actor loss"
                                } else {
                                    "critic loss"
                                },
                                step: self.run.step,
                                last_checkpoint: self.checkpoint_dir.clone(),
                            });
                        }
                        self.last_loss = (c, a);
                        updated = true;
                    }
                }
                if updated {
                    policy = self.actor_mlp();
                }
            }
            let after = self.run.after_step(
                before,
                target,
                self.last_loss,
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

    /// The fast engine's networks and Adam moments as named tensors.
    fn fast_tensors(f: &FastNets) -> TensorMap {
        let mut map = TensorMap::default();
        checkpoint::put_mlp(&mut map, "actor", &f.actor);
        checkpoint::put_mlp(&mut map, "critic", &f.critic);
        checkpoint::put_mlp(&mut map, "actor_target", &f.actor_t);
        checkpoint::put_mlp(&mut map, "critic_target", &f.critic_t);
        for (name, g) in [
            ("actor_adam_m", &f.actor_opt.m),
            ("actor_adam_v", &f.actor_opt.v),
            ("critic_adam_m", &f.critic_opt.m),
            ("critic_adam_v", &f.critic_opt.v),
        ] {
            for (l, (w, b)) in g.weight.iter().zip(&g.bias).enumerate() {
                map.put(format!("{name}.{}.weight", 2 * l), vec![w.len()], w.clone());
                map.put(format!("{name}.{}.bias", 2 * l), vec![b.len()], b.clone());
            }
        }
        map
    }

    /// Restore the fast engine from [`Ddpg::fast_tensors`]' file.
    fn load_fast(fast: &mut FastNets, st: &State, bytes: &[u8], f: &Path) -> Result<(), Error> {
        let (mut map, _) = TensorMap::parse(bytes, f)?;
        let mut aw = vec![st.obs_dim];
        aw.extend(&st.config.hidden);
        aw.push(st.act_dim);
        let mut cw = vec![st.obs_dim + st.act_dim];
        cw.extend(st.config.critic_widths());
        cw.push(1);
        let mut actor = checkpoint::take_mlp(&mut map, "actor", &aw, OutputActivation::Tanh, f)?;
        let mut actor_t = checkpoint::take_mlp(&mut map, "actor_target", &aw, OutputActivation::Tanh, f)?;
        actor.set_bounds(&st.low, &st.high);
        actor_t.set_bounds(&st.low, &st.high);
        let critic = checkpoint::take_mlp(&mut map, "critic", &cw, OutputActivation::Identity, f)?;
        let critic_t = checkpoint::take_mlp(&mut map, "critic_target", &cw, OutputActivation::Identity, f)?;
        let mut take_moments = |name: &str, like: &Mlp| -> Result<Grads, Error> {
            let mut g = Grads::zeros_like(like);
            for l in 0..like.layers.len() {
                g.weight[l] = map.take(
                    &format!("{name}.{}.weight", 2 * l),
                    like.layers[l].weight.len(),
                    f,
                )?;
                g.bias[l] = map.take(&format!("{name}.{}.bias", 2 * l), like.layers[l].bias.len(), f)?;
            }
            Ok(g)
        };
        fast.actor_opt.m = take_moments("actor_adam_m", &actor)?;
        fast.actor_opt.v = take_moments("actor_adam_v", &actor)?;
        fast.critic_opt.m = take_moments("critic_adam_m", &critic)?;
        fast.critic_opt.v = take_moments("critic_adam_v", &critic)?;
        fast.actor_opt.time = st.actor_adam_time;
        fast.critic_opt.time = st.critic_adam_time;
        fast.actor = actor;
        fast.actor_t = actor_t;
        fast.critic = critic;
        fast.critic_t = critic_t;
        Ok(())
    }

    /// Write a resumable checkpoint into `dir` (see [`crate::checkpoint`] for the files of each
    /// engine; atomic per file; `state.json`, with the manifest of the other files, is written
    /// last). `env`'s state is included when it provides one.
    pub fn save_checkpoint(&self, dir: &Path, env: Option<&dyn VecEnv>) -> Result<(), Error> {
        let (_, tensors_p, replay_p) = checkpoint::files(dir);
        let mut out = CheckpointWriter::new(dir);
        let mut optimizer_tensors = BTreeMap::new();
        let (ao, co) = match &self.nets {
            Nets::Fast(f) => {
                let bytes = Self::fast_tensors(f)
                    .to_bytes(None)
                    .map_err(|e| Error::checkpoint(&tensors_p, e))?;
                out.write(checkpoint::TENSORS, &bytes)?;
                (f.actor_opt.time, f.critic_opt.time)
            }
            Nets::Burn(b) => {
                for f in b.to_burnpack(dir)? {
                    if let Some(n) = f.optimizer_tensors {
                        optimizer_tensors.insert(f.name.to_string(), n);
                    }
                    out.write(f.name, &f.bytes)?;
                }
                (0, 0)
            }
        };
        let bytes = crate::replay_io::to_bytes(&self.replay).map_err(|e| Error::checkpoint(&replay_p, e))?;
        out.write(checkpoint::REPLAY, &bytes)?;
        let st = State {
            format: checkpoint::STATE_FORMAT.into(),
            algo: "ddpg".into(),
            config: self.cfg.clone(),
            obs_dim: self.obs_dim,
            act_dim: self.act_dim,
            low: self.low.clone(),
            high: self.high.clone(),
            seed: self.seed,
            run: self.run.clone(),
            noise: self.noise.clone(),
            last_loss: self.last_loss,
            actor_adam_time: ao,
            critic_adam_time: co,
            replay_head: self.replay.head,
            replay_len: self.replay.len,
            env_state: env.and_then(|e| e.save_state()),
            files: out.manifest,
            optimizer_tensors,
            obs_stats: self.obs_stats.clone(),
        };
        checkpoint::write_state(dir, &st)
    }

    /// Load a checkpoint written by [`Ddpg::save_checkpoint`]; restores `env`'s state too when
    /// the checkpoint holds one.
    pub fn load_checkpoint(dir: &Path, env: Option<&mut dyn VecEnv>) -> Result<Self, Error> {
        let st: State = checkpoint::read_state(dir, "ddpg", "DDPG")?;
        let state_p = dir.join(checkpoint::STATE);
        let mut me = Self::new(
            st.config.clone(),
            st.obs_dim,
            st.act_dim,
            &st.low,
            &st.high,
            st.seed,
        )
        .map_err(|e| Error::checkpoint(&state_p, e.to_string()))?;
        match &mut me.nets {
            Nets::Fast(fast) => {
                let (path, bytes) = checkpoint::read_checked(dir, checkpoint::TENSORS, &st.files)?;
                Self::load_fast(fast, &st, &bytes, &path)?;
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
        me.noise = st.noise;
        me.last_loss = st.last_loss;
        if me.obs_stats.is_some() {
            me.obs_stats = match st.obs_stats {
                Some(s) if s.dim() == st.obs_dim => Some(s),
                _ => {
                    return Err(Error::checkpoint(
                        &state_p,
                        format!(
                            "obs_norm is on but `obs_stats` of {} features is missing",
                            st.obs_dim
                        ),
                    ));
                }
            };
        }
        Ok(me)
    }

    /// Export the actor to `path` (see [`checkpoint::export_safetensors`]).
    pub fn export_actor(&self, path: &Path, feature_layout: &str, command: &str) -> Result<(), Error> {
        let meta = ExportMeta {
            feature_layout: feature_layout.into(),
            command: command.into(),
            config_json: serde_json::to_string(&self.cfg.without_checkpointing()).unwrap_or_default(),
        };
        checkpoint::export_safetensors(&self.actor_mlp(), "actor", &meta, path)
    }
}

//! Textbook validation: DDPG on Pendulum-v1 and double DQN on CartPole-v1, each trained and then
//! evaluated over independent episodes with the deterministic (greedy) policy.

use std::time::Instant;

use crate::ddpg::{Ddpg, DdpgConfig};
use crate::dqn::{Dqn, DqnConfig};
use crate::envs::{CartPole, Pendulum};
use crate::train::{Policy, TrainHook, evaluate};
use crate::{Error, VecEnv};

/// The outcome of one validation run.
#[derive(Clone, Debug, PartialEq)]
pub struct CheckResult {
    /// `ddpg_pendulum` or `dqn_cartpole`.
    pub name: &'static str,
    /// Environment steps trained.
    pub train_steps: u64,
    /// Gradient updates performed.
    pub updates: u64,
    /// Mean evaluation return.
    pub mean_return: f64,
    /// Standard deviation of the evaluation returns.
    pub std_return: f64,
    /// Evaluation episodes.
    pub episodes: usize,
    /// Required mean return.
    pub threshold: f64,
    /// `mean_return >= threshold`.
    pub passed: bool,
    /// Wall-clock seconds for training.
    pub train_seconds: f64,
}

fn stats(v: &[f64]) -> (f64, f64) {
    let m = v.iter().sum::<f64>() / v.len().max(1) as f64;
    let var = v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / v.len().max(1) as f64;
    (m, var.sqrt())
}

/// What a training run leaves for its evaluation.
struct Trained {
    name: &'static str,
    train_steps: u64,
    updates: u64,
    train_seconds: f64,
}

impl Trained {
    /// Evaluate `policy` over every episode of `eval` (one episode per env), with seeds disjoint
    /// from training's.
    fn evaluate(self, eval: &mut dyn VecEnv, policy: Policy<'_>, seed: u64, threshold: f64) -> CheckResult {
        let episodes = eval.num_envs();
        let r = evaluate(eval, policy, 1, seed.wrapping_add(1_000_003), 10_000);
        let (mean_return, std_return) = stats(&r);
        CheckResult {
            name: self.name,
            train_steps: self.train_steps,
            updates: self.updates,
            mean_return,
            std_return,
            episodes,
            threshold,
            passed: mean_return >= threshold,
            train_seconds: self.train_seconds,
        }
    }
}

/// Train DDPG on `cfg.num_envs` pendulums for `steps` steps, then evaluate `episodes` episodes
/// (evaluation seeds are disjoint from training's). Pass threshold: -200 (rl-zoo: -152 +/- 94).
pub fn ddpg_pendulum(
    cfg: &DdpgConfig,
    steps: u64,
    episodes: usize,
    seed: u64,
    threshold: f64,
    hook: &mut dyn TrainHook,
) -> Result<CheckResult, Error> {
    let mut env = Pendulum::new(cfg.num_envs);
    let (lo, hi) = match env.action_space() {
        crate::ActionSpace::Continuous { low, high } => (low, high),
        crate::ActionSpace::Discrete(_) => unreachable!(),
    };
    let mut agent = Ddpg::new(cfg.clone(), 3, 1, &lo, &hi, seed)?;
    let t0 = Instant::now();
    agent.train(&mut env, steps, hook)?;
    let train_seconds = t0.elapsed().as_secs_f64();
    let actor = agent.actor_mlp();
    let f = |o: &[f32], n: usize, a: &mut [f32]| actor.forward_batch(o, n, a);
    let trained = Trained {
        name: "ddpg_pendulum",
        train_steps: agent.steps(),
        updates: agent.updates(),
        train_seconds,
    };
    Ok(trained.evaluate(
        &mut Pendulum::new(episodes),
        Policy::Continuous(&f),
        seed,
        threshold,
    ))
}

/// Train double DQN on `cfg.num_envs` cart-poles for `steps` steps, then evaluate greedily over
/// `episodes` episodes. Pass threshold: 475 (rl-zoo: 500 at 50k steps).
pub fn dqn_cartpole(
    cfg: &DqnConfig,
    steps: u64,
    episodes: usize,
    seed: u64,
    threshold: f64,
    hook: &mut dyn TrainHook,
) -> Result<CheckResult, Error> {
    let mut env = CartPole::new(cfg.num_envs);
    let mut agent = Dqn::new(cfg.clone(), 4, 2, seed)?;
    let t0 = Instant::now();
    agent.train(&mut env, steps, hook)?;
    let train_seconds = t0.elapsed().as_secs_f64();
    let f = |o: &[f32], n: usize, a: &mut [u32]| agent.act_greedy(o, n, a);
    let trained = Trained {
        name: "dqn_cartpole",
        train_steps: agent.steps(),
        updates: agent.updates(),
        train_seconds,
    };
    Ok(trained.evaluate(
        &mut CartPole::new(episodes),
        Policy::Discrete(&f),
        seed,
        threshold,
    ))
}

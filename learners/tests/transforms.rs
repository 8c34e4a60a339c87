//! What DDPG's input and reward transforms must leave unchanged, checked bit for bit against
//! the same environment seen through the transform (powers of two, so every rounding agrees).

use tamp_learners::envs::Pendulum;
use tamp_learners::{ActionSpace, Actions, Ddpg, DdpgConfig, Rng, StepOut, VecEnv};

mod common;
use common::ddpg_cfg as cfg;

/// An environment seen through a per-feature affine map of its observations, `scale x + shift`,
/// and its rewards times `reward_scale`.
struct Affine<E> {
    env: E,
    scale: Vec<f32>,
    shift: Vec<f32>,
    reward_scale: f32,
}

impl<E> Affine<E> {
    fn map(&self, obs: &mut [f32]) {
        for row in obs.chunks_exact_mut(self.scale.len()) {
            for ((v, s), t) in row.iter_mut().zip(&self.scale).zip(&self.shift) {
                *v = s * *v + t;
            }
        }
    }
}

impl<E: VecEnv> VecEnv for Affine<E> {
    fn num_envs(&self) -> usize {
        self.env.num_envs()
    }
    fn obs_dim(&self) -> usize {
        self.env.obs_dim()
    }
    fn action_space(&self) -> ActionSpace {
        self.env.action_space()
    }
    fn reset(&mut self, seed: u64, obs: &mut [f32]) {
        self.env.reset(seed, obs);
        self.map(obs);
    }
    fn step(&mut self, actions: Actions<'_>, out: &mut StepOut) {
        self.env.step(actions, out);
        self.map(&mut out.obs);
        self.map(&mut out.final_obs);
        out.reward.iter_mut().for_each(|r| *r *= self.reward_scale);
    }
}

/// Under `obs_norm` the nets learn on standardised inputs, so training on the same
/// environment with its features scaled learns the same policy, and the exported actor, the
/// normalisation folded in, reads the scaled features. With powers of two every mean, std and
/// standardised input is the same number, so the two runs agree bit for bit; without
/// `obs_norm` they differ (so the comparison can fail).
#[test]
fn observation_normalisation_makes_training_blind_to_the_features_scale() {
    let (lo, hi) = ([-2.0f32], [2.0f32]);
    let scale = vec![8.0f32, 0.5, 4.0];
    let policy = |obs_norm: bool, scaled: bool| {
        let cfg = DdpgConfig {
            obs_norm,
            obs_norm_min_std: 1e-6,
            ..cfg()
        };
        let mut learner = Ddpg::new(cfg, 3, 1, &lo, &hi, 42).unwrap();
        let mut env = Affine {
            env: Pendulum::new(2),
            scale: if scaled { scale.clone() } else { vec![1.0; 3] },
            shift: vec![0.0; 3],
            reward_scale: 1.0,
        };
        learner.train(&mut env, 400, &mut ()).unwrap();
        learner
    };
    let mut rng = Rng::new(5);
    let probes: Vec<[f32; 3]> = (0..50)
        .map(|_| {
            let th = rng.uniform_range(-3.1, 3.1) as f32;
            [th.cos(), th.sin(), rng.uniform_range(-8.0, 8.0) as f32]
        })
        .collect();
    let actions = |learner: &Ddpg, scaled: bool| -> Vec<f32> {
        let net = learner.actor_mlp();
        probes
            .iter()
            .map(|x| {
                let x: Vec<f32> = (0..3)
                    .map(|d| if scaled { scale[d] * x[d] } else { x[d] })
                    .collect();
                let mut u = [0.0f32];
                net.forward(&x, &mut u);
                u[0]
            })
            .collect()
    };
    let plain = actions(&policy(true, false), false);
    assert_eq!(
        plain,
        actions(&policy(true, true), true),
        "obs_norm: scaling changed the policy"
    );
    let raw = actions(&policy(false, false), false);
    assert_ne!(raw, plain, "obs_norm should change the run");
    assert_ne!(
        raw,
        actions(&policy(false, true), true),
        "without obs_norm the scale should matter"
    );
}

/// `reward_scale = k` learns what the paper's DDPG learns from the environment's rewards
/// times k (the critic's targets scale, nothing else); the returns it reports stay the
/// environment's own.
#[test]
fn reward_scale_learns_what_a_scaled_environment_teaches() {
    let (lo, hi) = ([-2.0f32], [2.0f32]);
    let run = |reward_scale: f32, env_scale: f32| {
        let c = DdpgConfig {
            reward_scale,
            ..cfg()
        };
        let mut learner = Ddpg::new(c, 3, 1, &lo, &hi, 42).unwrap();
        let mut env = Affine {
            env: Pendulum::new(2),
            scale: vec![1.0; 3],
            shift: vec![0.0; 3],
            reward_scale: env_scale,
        };
        learner.train(&mut env, 400, &mut ()).unwrap();
        learner
    };
    let (scaled_learner, scaled_env) = (run(0.25, 1.0), run(1.0, 0.25));
    assert_eq!(scaled_learner.actor_mlp(), scaled_env.actor_mlp());
    assert_eq!(scaled_learner.critic_mlp(), scaled_env.critic_mlp());
    assert_ne!(
        run(1.0, 1.0).actor_mlp(),
        scaled_env.actor_mlp(),
        "the scale should matter"
    );
    let bad = DdpgConfig {
        reward_scale: 0.0,
        ..cfg()
    };
    assert!(Ddpg::new(bad, 3, 1, &lo, &hi, 42).is_err_and(|e| e.to_string().contains("reward_scale")));
}

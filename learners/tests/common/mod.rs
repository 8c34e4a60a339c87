//! What the learners' integration tests share.

use tamp_learners::DdpgConfig;

/// A small, fast DDPG for Pendulum-sized tests: 16 hidden units, 100 warm-up steps, a replay
/// of 500 (so runs of a few hundred steps wrap it), 2 environments.
pub fn ddpg_cfg() -> DdpgConfig {
    DdpgConfig {
        hidden: vec![16],
        warmup_steps: 100,
        replay_capacity: 500,
        num_envs: 2,
        log_every: 50,
        ..Default::default()
    }
}

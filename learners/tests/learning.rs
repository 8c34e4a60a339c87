//! CI-sized learning checks: they fail when learning is broken (random policies score about
//! -1200 on Pendulum and about 22 on CartPole). The full-budget checks are
//! `tamp bench learn --check` (Pendulum >= -200 at 20k steps, CartPole >= 475 at 50k steps).

use std::path::PathBuf;

use tamp_learners::textbook::{ddpg_pendulum, dqn_cartpole};
use tamp_learners::{DdpgConfig, DqnConfig};

fn configs() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../configs/learners")
}

#[test]
fn ddpg_learns_pendulum_in_8k_steps() {
    let cfg = DdpgConfig::from_toml_file(configs().join("ddpg_pendulum.toml")).unwrap();
    let r = ddpg_pendulum(&cfg, 8_000, 50, 0, -400.0, &mut ()).unwrap();
    eprintln!("{r:?}");
    assert!(r.passed, "DDPG Pendulum mean return {:.1} < -400", r.mean_return);
}

#[test]
fn double_dqn_learns_cartpole() {
    // The zoo settings of configs/learners/dqn_cartpole.toml (256 x 256). A 64 x 64 network was
    // faster but a seed lottery at this budget: 2 to 3 of seeds 0..6 reached 300, the others
    // collapsed to 16-137 (measured on two builds); with the zoo network seeds 0 and 1 both
    // score 500 +/- 0 (`tamp bench learn --check --seed S`).
    let cfg = DqnConfig::from_toml_file(configs().join("dqn_cartpole.toml")).unwrap();
    let r = dqn_cartpole(&cfg, 50_000, 50, 0, 400.0, &mut ()).unwrap();
    eprintln!("{r:?}");
    assert!(r.passed, "DQN CartPole mean return {:.1} < 400", r.mean_return);
}

#[test]
fn same_seed_same_result() {
    let cfg = DdpgConfig {
        hidden: vec![16],
        warmup_steps: 200,
        ..Default::default()
    };
    let a = ddpg_pendulum(&cfg, 1_000, 4, 5, -1e9, &mut ()).unwrap();
    let b = ddpg_pendulum(&cfg, 1_000, 4, 5, -1e9, &mut ()).unwrap();
    assert_eq!(a.mean_return, b.mean_return);
    let c = ddpg_pendulum(&cfg, 1_000, 4, 6, -1e9, &mut ()).unwrap();
    assert_ne!(a.mean_return, c.mean_return);
}

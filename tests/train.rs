//! The training pipeline: reproducibility, configs, clear errors on bad policy files, the
//! high-level semi-MDP, and the shipped policies.

use std::path::PathBuf;

use tamp::options::learned::{learned_set, load_policy, policy_path, pretrained_dir};
use tamp::options::simple::simple_set;
use tamp::train::env::HighLevelEnv;
use tamp::train::{PAPER_TOML, TrainConfig, full_task_generator, train_option_job};
use tamp_engine::{EngineConfig, FEATURES};
use tamp_learners::{Actions, StepOut, VecEnv};

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("tamp-train-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn tiny_config(seed: u64) -> TrainConfig {
    let mut tc = TrainConfig::from_toml("", "test").unwrap();
    tc.seed = seed;
    tc.eval_worlds = 16;
    tc.option_ddpg.total_steps = 2_500;
    tc.option_ddpg.warmup_steps = 500;
    tc.option_ddpg.log_every = 500;
    tc
}

#[test]
fn option_training_is_bitwise_reproducible() {
    let engine = EngineConfig::default();
    let (a, b, c) = (temp("a"), temp("b"), temp("c"));
    let sa = train_option_job(&engine, &tiny_config(3), "Left", &a, None).unwrap();
    let sb = train_option_job(&engine, &tiny_config(3), "Left", &b, None).unwrap();
    train_option_job(&engine, &tiny_config(4), "Left", &c, None).unwrap();
    let read = |d: &PathBuf| std::fs::read(policy_path(d, "left")).unwrap();
    assert_eq!(
        read(&a),
        read(&b),
        "same config and seed must give the same bytes"
    );
    assert_ne!(read(&a), read(&c), "another seed must give another policy");
    assert_eq!(sa.rates, sb.rates);
    assert_eq!(sa.steps, 2_500);
    assert!(a.join("curves/left.csv").is_file());
    let actor = load_policy(&policy_path(&a, "left"), 2).unwrap();
    assert_eq!(actor.in_dim(), FEATURES);
}

#[test]
fn configs_parse_and_reject_unknown_keys() {
    let paper = TrainConfig::from_toml(PAPER_TOML, "paper").unwrap();
    assert_eq!(paper.option_ddpg.total_steps, 1_000_000);
    assert_eq!(paper.high_level_dqn.total_steps, 1_000_000);
    assert_eq!(paper.end_to_end_hidden, vec![32, 256]);
    assert_eq!(paper.options.len(), 8);
    for f in ["quick.toml", "ship.toml"] {
        let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("configs/train")
            .join(f);
        TrainConfig::from_file(&p).unwrap();
    }
    assert!(TrainConfig::from_toml("bogus = 1", "t").is_err());
    assert!(TrainConfig::from_toml("options = [\"Fly\"]", "t").is_err());
    assert!(TrainConfig::from_toml("jobs = 0", "t").is_err());
}

#[test]
fn missing_or_corrupt_policies_are_clear_errors() {
    let d = temp("bad");
    let e = format!("{:#}", learned_set(&d).err().expect("no policies: error"));
    assert!(e.contains("default.safetensors"), "{e}");
    let bad = policy_path(&d, "default");
    std::fs::write(&bad, b"not a safetensors file").unwrap();
    let Err(e) = load_policy(&bad, 2) else {
        panic!("a corrupt file must be an error")
    };
    let e = format!("{e:#}");
    assert!(e.contains("default.safetensors"), "{e}");
}

#[test]
fn high_level_steps_run_an_option_to_its_end() {
    let engine = EngineConfig::default();
    let set = simple_set();
    let mut env = HighLevelEnv::new(&engine, set, full_task_generator(), 1, 5, 10).unwrap();
    let mut obs = vec![0.0; FEATURES];
    env.reset(5, &mut obs);
    let mut out = StepOut::new(1, FEATURES);
    let mut ended = false;
    for _ in 0..200 {
        env.step(Actions::Discrete(&[1]), &mut out); // Accelerate: 1 s each
        assert!(out.duration[0] >= 1.0 && out.duration[0] <= 10.0);
        if out.terminated[0] || out.truncated[0] {
            ended = true;
            break;
        }
        assert_eq!(out.duration[0], 10.0);
    }
    // Accelerating through the stop sign must end the episode (a violation).
    assert!(ended);
    assert!(out.reward[0] < -100.0, "{}", out.reward[0]);
}

#[test]
fn shipped_policies_load() {
    let dir = pretrained_dir();
    if !dir.join("manifest.toml").is_file() {
        eprintln!("no shipped policies in {}", dir.display());
        return;
    }
    let set = learned_set(&dir).unwrap();
    assert_eq!(set.len(), 8);
    load_policy(&policy_path(&dir, "high_level"), 8).unwrap();
    for h in [32, 256] {
        tamp::train::end_to_end_policy(h).unwrap();
    }
}

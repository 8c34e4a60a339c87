//! `tamp export` and `tamp bench learn` end to end.

use std::process::Command;

use tamp_learners::envs::Pendulum;
use tamp_learners::{Ddpg, DdpgConfig, Dqn, DqnConfig, Mlp};

fn tamp() -> Command {
    Command::new(env!("CARGO_BIN_EXE_tamp"))
}

fn tmp(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("tamp-learn-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[test]
fn export_writes_the_actor_and_the_q_network() {
    let dir = tmp("export");
    let ck = dir.join("ddpg");
    let cfg = DdpgConfig {
        hidden: vec![16],
        warmup_steps: 100,
        ..Default::default()
    };
    let mut agent = Ddpg::new(cfg, 3, 1, &[-2.0], &[2.0], 0).unwrap();
    agent.set_checkpoint_dir(Some(ck.clone()));
    agent.train(&mut Pendulum::new(1), 300, &mut ()).unwrap();
    let out = dir.join("actor.safetensors");
    let o = tamp()
        .args(["export", "--checkpoint"])
        .arg(&ck)
        .arg("--out")
        .arg(&out)
        .args(["--feature-layout", "cos,sin,thdot"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(Mlp::from_safetensors(&out).unwrap(), agent.actor_mlp());

    let ck = dir.join("dqn");
    let cfg = DqnConfig {
        hidden: vec![8],
        warmup_steps: 50,
        ..Default::default()
    };
    let mut q = Dqn::new(cfg, 4, 2, 0).unwrap();
    q.set_checkpoint_dir(Some(ck.clone()));
    q.train(&mut tamp_learners::envs::CartPole::new(1), 200, &mut ())
        .unwrap();
    let out = dir.join("q.safetensors");
    let o = tamp()
        .args(["export", "--checkpoint"])
        .arg(&ck)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(Mlp::from_safetensors(&out).unwrap(), q.q_mlp());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn export_of_a_missing_or_corrupt_checkpoint_is_bad_input() {
    let dir = tmp("bad");
    let o = tamp()
        .args(["export", "--checkpoint"])
        .arg(dir.join("nope"))
        .args(["--out", "x.safetensors"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("state.json"));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("state.json"), "{}").unwrap();
    let o = tamp()
        .args(["export", "--checkpoint"])
        .arg(&dir)
        .args(["--out", "x.safetensors"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("unknown algo"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bench_learn_ends_with_the_headline() {
    let o = tamp()
        .args(["bench", "learn", "--seconds", "0.05", "--no-burn"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout);
    let last = text.lines().last().unwrap_or("");
    let v: f64 = last
        .strip_prefix("ddpg_updates_per_s: ")
        .expect(last)
        .parse()
        .unwrap();
    assert!(v > 100.0, "{last}");
}

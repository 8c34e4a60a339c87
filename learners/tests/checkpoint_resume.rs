//! Checkpoints: bitwise resume, corrupt/mismatched files, export round trip, config errors,
//! NaN handling.

use std::path::PathBuf;

use tamp_learners::envs::{CartPole, Pendulum};
use tamp_learners::{CurveRow, Ddpg, DdpgConfig, Dqn, DqnConfig, Engine, Error, Mlp, Rng, VecEnv};

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("tamp-learners-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn fail<T>(r: Result<T, Error>) -> Error {
    match r {
        Ok(_) => panic!("must fail"),
        Err(e) => e,
    }
}

mod common;
use common::ddpg_cfg;

#[test]
fn ddpg_resume_is_bitwise_identical() {
    let (lo, hi) = ([-2.0f32], [2.0f32]);
    // Uninterrupted: 600 steps.
    let mut env = Pendulum::new(2);
    let mut a = Ddpg::new(ddpg_cfg(), 3, 1, &lo, &hi, 42).unwrap();
    a.train(&mut env, 600, &mut ()).unwrap();
    // Interrupted at 300 (replay has wrapped: capacity 500 < 600), resumed from disk.
    let dir = tmp("ddpg-resume");
    let mut env1 = Pendulum::new(2);
    let mut b = Ddpg::new(ddpg_cfg(), 3, 1, &lo, &hi, 42).unwrap();
    b.train(&mut env1, 300, &mut ()).unwrap();
    b.save_checkpoint(&dir, Some(&env1)).unwrap();
    drop((b, env1));
    let mut env2 = Pendulum::new(2);
    let mut c = Ddpg::load_checkpoint(&dir, Some(&mut env2)).unwrap();
    assert_eq!(c.steps(), 300);
    c.train(&mut env2, 300, &mut ()).unwrap();
    assert_eq!(c.steps(), a.steps());
    assert_eq!(c.updates(), a.updates());
    assert_eq!(c.actor_mlp(), a.actor_mlp(), "actor differs after resume");
    assert_eq!(c.critic_mlp(), a.critic_mlp(), "critic differs after resume");
    assert_eq!(env2.save_state(), env.save_state());
    // A different seed gives a different result (the comparison can fail).
    let mut env3 = Pendulum::new(2);
    let mut d = Ddpg::new(ddpg_cfg(), 3, 1, &lo, &hi, 43).unwrap();
    d.train(&mut env3, 600, &mut ()).unwrap();
    assert_ne!(d.actor_mlp(), a.actor_mlp());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn dqn_resume_is_bitwise_identical() {
    let cfg = DqnConfig {
        hidden: vec![16],
        warmup_steps: 100,
        target_update_every: 50,
        num_envs: 3,
        ..Default::default()
    };
    let mut env = CartPole::new(3);
    let mut a = Dqn::new(cfg.clone(), 4, 2, 7).unwrap();
    a.train(&mut env, 900, &mut ()).unwrap();
    let dir = tmp("dqn-resume");
    let mut env1 = CartPole::new(3);
    let mut b = Dqn::new(cfg.clone(), 4, 2, 7).unwrap();
    b.set_checkpoint_dir(Some(dir.clone()));
    b.train(&mut env1, 450, &mut ()).unwrap(); // writes the checkpoint at the end
    let mut env2 = CartPole::new(3);
    let mut c = Dqn::load_checkpoint(&dir, Some(&mut env2)).unwrap();
    c.train(&mut env2, 450, &mut ()).unwrap();
    assert_eq!(c.q_mlp(), a.q_mlp());
    assert_eq!(c.updates(), a.updates());
    let _ = std::fs::remove_dir_all(&dir);
}

/// A curve row as bits (NaN returns compare equal to themselves).
fn row_bits(r: &CurveRow) -> (u64, u64, u64, u64, u32, u32) {
    (
        r.step,
        r.updates,
        r.episodes,
        r.recent_return.to_bits(),
        r.loss.to_bits(),
        r.actor_loss.to_bits(),
    )
}

fn rows_after(curve: &[CurveRow], step: u64) -> Vec<(u64, u64, u64, u64, u32, u32)> {
    curve.iter().filter(|r| r.step > step).map(row_bits).collect()
}

const BURN_DDPG_FILES: [&str; 6] = [
    "actor.bpk",
    "critic.bpk",
    "actor_target.bpk",
    "critic_target.bpk",
    "actor_opt.bpk",
    "critic_opt.bpk",
];

/// Edit `state.json` in `dir` as JSON.
fn edit_state(dir: &std::path::Path, f: impl FnOnce(&mut serde_json::Value)) {
    let p = dir.join("state.json");
    let mut v: serde_json::Value = serde_json::from_slice(&std::fs::read(&p).unwrap()).unwrap();
    f(&mut v);
    std::fs::write(&p, serde_json::to_vec_pretty(&v).unwrap()).unwrap();
}

/// DDPG on Pendulum for 400 steps whole, and for 200 steps, checkpointed into `dir`, loaded
/// and trained 200 more: both learners, after checking that the resumed one's actor and critic
/// are the whole run's, bit for bit.
fn whole_and_resumed(cfg: &DdpgConfig, dir: &std::path::Path) -> (Ddpg, Ddpg) {
    let (lo, hi) = ([-2.0f32], [2.0f32]);
    let mut env = Pendulum::new(2);
    let mut a = Ddpg::new(cfg.clone(), 3, 1, &lo, &hi, 42).unwrap();
    a.train(&mut env, 400, &mut ()).unwrap();
    let mut env1 = Pendulum::new(2);
    let mut b = Ddpg::new(cfg.clone(), 3, 1, &lo, &hi, 42).unwrap();
    b.train(&mut env1, 200, &mut ()).unwrap();
    b.save_checkpoint(dir, Some(&env1)).unwrap();
    drop((b, env1));
    let mut env2 = Pendulum::new(2);
    let mut c = Ddpg::load_checkpoint(dir, Some(&mut env2)).unwrap();
    c.train(&mut env2, 200, &mut ()).unwrap();
    let engine = cfg.engine;
    assert_eq!(
        c.actor_mlp(),
        a.actor_mlp(),
        "{engine:?}: actor differs after resume"
    );
    assert_eq!(
        c.critic_mlp(),
        a.critic_mlp(),
        "{engine:?}: critic differs after resume"
    );
    (a, c)
}

/// `critic_hidden` sizes the critic alone (the actor keeps `hidden`), both engines build it,
/// a checkpoint of it resumes to the same bits, and a zero width is a clear error.
#[test]
fn a_critic_of_its_own_size_trains_and_resumes() {
    let (lo, hi) = ([-2.0f32], [2.0f32]);
    for engine in [Engine::Fast, Engine::Burn] {
        let cfg = DdpgConfig {
            critic_hidden: vec![24, 8],
            engine,
            ..ddpg_cfg()
        };
        let dir = tmp(&format!("ddpg-critic-hidden-{engine:?}"));
        let (a, _) = whole_and_resumed(&cfg, &dir);
        assert_eq!(a.actor_mlp().widths(), vec![3, 16, 1]);
        assert_eq!(a.critic_mlp().widths(), vec![4, 24, 8, 1]);
        let _ = std::fs::remove_dir_all(&dir);
    }
    let bad = DdpgConfig {
        critic_hidden: vec![8, 0],
        ..ddpg_cfg()
    };
    let e = fail(Ddpg::new(bad, 3, 1, &lo, &hi, 42)).to_string();
    assert!(e.contains("critic_hidden"), "{e}");
}

#[test]
fn ddpg_burn_engine_resume_is_bitwise_identical() {
    let cfg = DdpgConfig {
        engine: Engine::Burn,
        ..ddpg_cfg()
    };
    let (lo, hi) = ([-2.0f32], [2.0f32]);
    // Uninterrupted: 600 steps (500 burn updates).
    let mut env = Pendulum::new(2);
    let mut a = Ddpg::new(cfg.clone(), 3, 1, &lo, &hi, 42).unwrap();
    let ra = a.train(&mut env, 600, &mut ()).unwrap();
    // Stopped at 300 (200 updates: both Adam states are live), saved, dropped, loaded, resumed.
    let dir = tmp("ddpg-burn-resume");
    let mut env1 = Pendulum::new(2);
    let mut b = Ddpg::new(cfg.clone(), 3, 1, &lo, &hi, 42).unwrap();
    b.train(&mut env1, 300, &mut ()).unwrap();
    b.save_checkpoint(&dir, Some(&env1)).unwrap();
    drop((b, env1));
    for f in BURN_DDPG_FILES
        .iter()
        .chain(&["state.json", "replay.safetensors"])
    {
        assert!(dir.join(f).is_file(), "{f} missing");
    }
    assert!(!dir.join("tensors.safetensors").exists());
    let mut env2 = Pendulum::new(2);
    let mut c = Ddpg::load_checkpoint(&dir, Some(&mut env2)).unwrap();
    assert_eq!((c.steps(), c.updates()), (300, 200));
    let rc = c.train(&mut env2, 300, &mut ()).unwrap();
    assert_eq!((c.steps(), c.updates()), (a.steps(), a.updates()));
    assert_eq!(c.actor_mlp(), a.actor_mlp(), "actor differs after resume");
    assert_eq!(c.critic_mlp(), a.critic_mlp(), "critic differs after resume");
    assert_eq!(env2.save_state(), env.save_state());
    // Losses logged after the resume point, and the next actions, are the same bits.
    assert_eq!(rows_after(&rc.curve, 300), rows_after(&ra.curve, 300));
    assert_eq!(rc.curve.len(), 6);
    let obs: Vec<f32> = (0..30).map(|k| (k as f32 * 0.37).sin()).collect();
    let (mut xa, mut xc) = (vec![0.0; 10], vec![0.0; 10]);
    a.act(&obs, 10, &mut xa);
    c.act(&obs, 10, &mut xc);
    assert_eq!(
        xa.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
        xc.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
    );
    assert_eq!(c.update(), a.update(), "the next update's losses differ");
    // Control: the same checkpoint with the Adam states dropped (the manifest and the recorded
    // counts removed so it loads) resumes to different weights, so the comparison above does
    // depend on burn's optimiser record.
    let fresh = tmp("ddpg-burn-fresh-opt");
    let b0 = Ddpg::new(cfg, 3, 1, &lo, &hi, 42).unwrap();
    b0.save_checkpoint(&fresh, None).unwrap(); // before any update: empty optimiser records
    for f in ["actor_opt.bpk", "critic_opt.bpk"] {
        std::fs::copy(fresh.join(f), dir.join(f)).unwrap();
    }
    edit_state(&dir, |v| {
        v["files"] = serde_json::json!({});
        v["optimizer_tensors"] = serde_json::json!({"actor_opt.bpk": 0, "critic_opt.bpk": 0});
    });
    let mut env3 = Pendulum::new(2);
    let mut d = Ddpg::load_checkpoint(&dir, Some(&mut env3)).unwrap();
    d.train(&mut env3, 300, &mut ()).unwrap();
    assert_ne!(d.actor_mlp(), a.actor_mlp());
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_dir_all(&fresh);
}

#[test]
fn dqn_burn_engine_resume_is_bitwise_identical() {
    let cfg = DqnConfig {
        hidden: vec![16],
        warmup_steps: 100,
        target_update_every: 50,
        num_envs: 3,
        log_every: 60,
        engine: Engine::Burn,
        ..Default::default()
    };
    let mut env = CartPole::new(3);
    let mut a = Dqn::new(cfg.clone(), 4, 2, 7).unwrap();
    let ra = a.train(&mut env, 900, &mut ()).unwrap();
    // Checkpoints every 150 steps and at the end of the 450-step run; resume from the last.
    let dir = tmp("dqn-burn-resume");
    let mut env1 = CartPole::new(3);
    let mut b = Dqn::new(
        DqnConfig {
            checkpoint_every: 150,
            ..cfg.clone()
        },
        4,
        2,
        7,
    )
    .unwrap();
    b.set_checkpoint_dir(Some(dir.clone()));
    b.train(&mut env1, 450, &mut ()).unwrap();
    drop((b, env1));
    for f in [
        "q.bpk",
        "q_target.bpk",
        "q_opt.bpk",
        "state.json",
        "replay.safetensors",
    ] {
        assert!(dir.join(f).is_file(), "{f} missing");
    }
    let mut env2 = CartPole::new(3);
    let mut c = Dqn::load_checkpoint(&dir, Some(&mut env2)).unwrap();
    assert_eq!(c.steps(), 450);
    let rc = c.train(&mut env2, 450, &mut ()).unwrap();
    assert_eq!(c.q_mlp(), a.q_mlp(), "Q-network differs after resume");
    assert_eq!((c.steps(), c.updates()), (a.steps(), a.updates()));
    assert_eq!(rows_after(&rc.curve, 450), rows_after(&ra.curve, 450));
    assert!(!rc.curve.is_empty());
    assert_eq!(env2.save_state(), env.save_state());
    let obs: Vec<f32> = (0..40).map(|k| 0.1 * (k as f32 * 0.71).cos()).collect();
    let (mut ga, mut gc) = (vec![0; 10], vec![0; 10]);
    a.act_greedy(&obs, 10, &mut ga);
    c.act_greedy(&obs, 10, &mut gc);
    assert_eq!(ga, gc);
    assert_eq!(
        c.update().map(f32::to_bits),
        a.update().map(f32::to_bits),
        "the next update's loss differs"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn corrupt_and_mismatched_burn_checkpoints_are_clear_errors() {
    let cfg = DdpgConfig {
        engine: Engine::Burn,
        ..ddpg_cfg()
    };
    let dir = tmp("burn-corrupt");
    let later = tmp("burn-corrupt-later");
    let mut env = Pendulum::new(2);
    let mut a = Ddpg::new(cfg, 3, 1, &[-2.0], &[2.0], 1).unwrap();
    a.train(&mut env, 150, &mut ()).unwrap();
    a.save_checkpoint(&dir, Some(&env)).unwrap();
    a.train(&mut env, 10, &mut ()).unwrap();
    a.save_checkpoint(&later, Some(&env)).unwrap();
    assert!(Ddpg::load_checkpoint(&dir, None).is_ok());
    let good: Vec<(String, Vec<u8>)> = BURN_DDPG_FILES
        .iter()
        .map(|f| (f.to_string(), std::fs::read(dir.join(f)).unwrap()))
        .collect();
    let restore = || {
        for (f, b) in &good {
            std::fs::write(dir.join(f), b).unwrap();
        }
    };
    let expect = |file: &str, words: &[&str]| {
        let e = fail(Ddpg::load_checkpoint(&dir, None));
        let m = e.to_string();
        assert!(matches!(e, Error::Checkpoint { .. }), "{m}");
        assert!(m.contains(file), "{m}");
        for w in words {
            assert!(m.contains(w), "`{w}` not in: {m}");
        }
    };
    // With the manifest: truncated, garbage, missing, and a valid file from another save.
    for (k, f) in BURN_DDPG_FILES.iter().enumerate() {
        let b = &good[k].1;
        std::fs::write(dir.join(f), &b[..b.len() / 2]).unwrap();
        expect(f, &["state.json expects"]);
        std::fs::write(dir.join(f), b"garbage").unwrap();
        expect(f, &["state.json expects"]);
        std::fs::remove_file(dir.join(f)).unwrap();
        expect(f, &["missing"]);
        std::fs::copy(later.join(f), dir.join(f)).unwrap();
        expect(f, &["from another save"]);
        restore();
    }
    // Without the manifest (as a hand-edited state.json would be), burn's own parsing and our
    // structural checks still name the file instead of panicking.
    edit_state(&dir, |v| v["files"] = serde_json::json!({}));
    assert!(Ddpg::load_checkpoint(&dir, None).is_ok());
    for (k, f) in BURN_DDPG_FILES.iter().enumerate() {
        let b = &good[k].1;
        for cut in [0, 4, 20, b.len() / 2, b.len() - 1] {
            std::fs::write(dir.join(f), &b[..cut]).unwrap();
            expect(f, &["burnpack"]);
        }
        std::fs::write(dir.join(f), vec![0xA5u8; b.len()]).unwrap();
        expect(f, &["burnpack"]);
        restore();
    }
    // A network of another shape (the critic's record in the actor's file).
    std::fs::copy(dir.join("critic.bpk"), dir.join("actor.bpk")).unwrap();
    expect("actor.bpk", &["shape mismatch"]);
    restore();
    // A network record where an optimiser record belongs, and a wrong recorded count.
    std::fs::copy(dir.join("actor.bpk"), dir.join("actor_opt.bpk")).unwrap();
    expect("actor_opt.bpk", &["optimiser"]);
    restore();
    edit_state(&dir, |v| {
        v["optimizer_tensors"]["critic_opt.bpk"] = serde_json::json!(3)
    });
    expect("critic_opt.bpk", &["state.json recorded 3"]);
    edit_state(&dir, |v| {
        v["optimizer_tensors"]
            .as_object_mut()
            .unwrap()
            .remove("critic_opt.bpk");
    });
    expect("critic_opt.bpk", &["no optimiser tensor count"]);
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_dir_all(&later);
}

#[test]
fn corrupt_and_mismatched_checkpoints_are_clear_errors() {
    let dir = tmp("corrupt");
    let mut env = Pendulum::new(2);
    let mut a = Ddpg::new(ddpg_cfg(), 3, 1, &[-2.0], &[2.0], 1).unwrap();
    a.train(&mut env, 150, &mut ()).unwrap();
    a.save_checkpoint(&dir, Some(&env)).unwrap();
    // DQN cannot load a DDPG checkpoint.
    let e = fail(Dqn::load_checkpoint(&dir, None));
    assert!(
        e.to_string().contains("not a DQN checkpoint") && e.to_string().contains("state.json"),
        "{e}"
    );
    // Truncated tensors file.
    let t = dir.join("tensors.safetensors");
    let bytes = std::fs::read(&t).unwrap();
    std::fs::write(&t, &bytes[..bytes.len() / 2]).unwrap();
    let e = fail(Ddpg::load_checkpoint(&dir, None));
    assert!(
        matches!(e, Error::Checkpoint { .. }) && e.to_string().contains("tensors.safetensors"),
        "{e}"
    );
    // Shape mismatch: state says hidden [8] but the tensors hold [16].
    std::fs::write(&t, &bytes).unwrap();
    let s = dir.join("state.json");
    let text = std::fs::read_to_string(&s).unwrap();
    std::fs::write(
        &s,
        text.replacen(
            "\"hidden\": [\n      16\n    ]",
            "\"hidden\": [\n      8\n    ]",
            1,
        ),
    )
    .unwrap();
    let e = fail(Ddpg::load_checkpoint(&dir, None));
    assert!(
        e.to_string().contains("expected") && e.to_string().contains("actor.0.weight"),
        "{e}"
    );
    // Garbage state.
    std::fs::write(&s, "{ not json").unwrap();
    let e = fail(Ddpg::load_checkpoint(&dir, None));
    assert!(e.to_string().contains("corrupt state"), "{e}");
    // Missing directory.
    assert!(matches!(
        Ddpg::load_checkpoint(&dir.join("nope"), None),
        Err(Error::Io { .. })
    ));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn export_round_trips_and_reproduces_actions() {
    let dir = tmp("export");
    let mut env = Pendulum::new(2);
    let mut a = Ddpg::new(ddpg_cfg(), 3, 1, &[-2.0], &[2.0], 3).unwrap();
    a.train(&mut env, 300, &mut ()).unwrap();
    let f = dir.join("actor.safetensors");
    a.export_actor(&f, "cos_theta,sin_theta,theta_dot", "test")
        .unwrap();
    let m = Mlp::from_safetensors(&f).unwrap();
    assert_eq!(m, a.actor_mlp());
    // A weight that is not finite, and a weight whose header shape is transposed (same count):
    // clear errors naming the file and the tensor, never a policy that plans with NaN.
    let edited = |edit: &dyn Fn(&mut tamp_learners::checkpoint::TensorMap)| {
        let (mut map, md) = tamp_learners::checkpoint::TensorMap::read(&f).unwrap();
        edit(&mut map);
        let g = dir.join("edited.safetensors");
        std::fs::write(&g, map.to_bytes(Some(md)).unwrap()).unwrap();
        fail(Mlp::from_safetensors(&g)).to_string()
    };
    for bad in [f32::NAN, f32::INFINITY] {
        let e = edited(&|m| m.0.get_mut("actor.2.weight").unwrap().1[1] = bad);
        assert!(
            e.contains("edited.safetensors") && e.contains("actor.2.weight") && e.contains("not finite"),
            "{e}"
        );
    }
    let e = edited(&|m| m.0.get_mut("actor.0.weight").unwrap().0.reverse());
    assert!(e.contains("actor.0.weight") && e.contains("shape"), "{e}");
    // Garbage file.
    std::fs::write(&f, b"garbage").unwrap();
    let e = fail(Mlp::from_safetensors(&f));
    assert!(e.to_string().contains("actor.safetensors"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn python_numpy_forward_reproduces_the_exported_actions() {
    let ok = std::process::Command::new("python3")
        .args(["-c", "import safetensors, numpy"])
        .status()
        .map(|s| s.success())
        .unwrap_or(false);
    if !ok {
        eprintln!("skipped: python3 with safetensors + numpy not available");
        return;
    }
    let dir = tmp("python");
    std::fs::create_dir_all(&dir).unwrap();
    let mut rng = Rng::new(9);
    let mut mlp = Mlp::new_random(&[5, 32, 16, 2], tamp_learners::OutputActivation::Tanh, &mut rng);
    mlp.set_bounds(&[-2.0, 0.0], &[2.0, 3.0]);
    let f = dir.join("p.safetensors");
    tamp_learners::export_safetensors(&mlp, "actor", &tamp_learners::ExportMeta::default(), &f).unwrap();
    let x: Vec<f32> = (0..40).map(|_| 2.0 * rng.normal() as f32).collect();
    let mut want = vec![0.0; 16];
    mlp.forward_batch(&x, 8, &mut want);
    let xs: Vec<String> = x.iter().map(|v| format!("{v:e}")).collect();
    let script = format!(
        r#"
import json, numpy as np
from safetensors.numpy import load_file
from safetensors import safe_open
t = load_file("{f}")
with safe_open("{f}", "np") as h:
    md = h.metadata()
widths = json.loads(md["widths"])
x = np.array([{xs}], dtype=np.float32).reshape(-1, widths[0])
n = len(widths) - 1
for l in range(n):
    x = x @ t[f"actor.{{2*l}}.weight"].T + t[f"actor.{{2*l}}.bias"]
    if l + 1 < n:
        x = np.maximum(x, 0)
y = np.array(json.loads(md["action_offset"])) + np.array(json.loads(md["action_scale"])) * np.tanh(x)
print(" ".join(repr(float(v)) for v in y.ravel()))
"#,
        f = f.display(),
        xs = xs.join(",")
    );
    let out = std::process::Command::new("python3")
        .args(["-c", &script])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let got: Vec<f64> = String::from_utf8_lossy(&out.stdout)
        .split_whitespace()
        .map(|v| v.parse().unwrap())
        .collect();
    assert_eq!(got.len(), want.len());
    for (g, w) in got.iter().zip(&want) {
        assert!((g - *w as f64).abs() < 1e-5, "{g} vs {w}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn config_errors_name_file_key_and_line() {
    let dir = tmp("cfg");
    std::fs::create_dir_all(&dir).unwrap();
    let f = dir.join("bad.toml");
    std::fs::write(&f, "gamma = 0.9\n\nbatch_sise = 32\n").unwrap();
    let e = fail(DdpgConfig::from_toml_file(&f)).to_string();
    assert!(
        e.contains("bad.toml") && e.contains(":3") && e.contains("batch_sise"),
        "{e}"
    );
    std::fs::write(&f, "tau = \"fast\"\n").unwrap();
    let e = fail(DdpgConfig::from_toml_file(&f)).to_string();
    assert!(e.contains("bad.toml:1") && e.contains("tau"), "{e}");
    std::fs::write(&f, "batch_size = 0\n").unwrap();
    let e = fail(DqnConfig::from_toml_file(&f)).to_string();
    assert!(e.contains("batch_size"), "{e}");
    // The shipped configs parse, and the paper ones equal the defaults.
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../configs/learners");
    assert_eq!(
        DdpgConfig::from_toml_file(root.join("ddpg.toml")).unwrap(),
        DdpgConfig::default()
    );
    assert_eq!(
        DqnConfig::from_toml_file(root.join("dqn.toml")).unwrap(),
        DqnConfig::default()
    );
    DdpgConfig::from_toml_file(root.join("ddpg_pendulum.toml")).unwrap();
    DqnConfig::from_toml_file(root.join("dqn_cartpole.toml")).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
}

/// An environment whose reward explodes, to check the NaN guard.
struct Exploding(Pendulum);
impl VecEnv for Exploding {
    fn num_envs(&self) -> usize {
        self.0.num_envs()
    }
    fn obs_dim(&self) -> usize {
        3
    }
    fn action_space(&self) -> tamp_learners::ActionSpace {
        self.0.action_space()
    }
    fn reset(&mut self, seed: u64, obs: &mut [f32]) {
        self.0.reset(seed, obs)
    }
    fn step(&mut self, a: tamp_learners::Actions<'_>, out: &mut tamp_learners::StepOut) {
        self.0.step(a, out);
        out.reward.fill(f32::INFINITY);
    }
}

#[test]
fn non_finite_loss_stops_training_and_keeps_the_last_checkpoint() {
    let dir = tmp("nan");
    let mut env = Pendulum::new(2);
    let mut a = Ddpg::new(ddpg_cfg(), 3, 1, &[-2.0], &[2.0], 1).unwrap();
    a.set_checkpoint_dir(Some(dir.clone()));
    a.train(&mut env, 200, &mut ()).unwrap();
    let before = std::fs::read(dir.join("tensors.safetensors")).unwrap();
    let mut bad = Exploding(env);
    let e = fail(a.train(&mut bad, 400, &mut ()));
    assert!(
        matches!(e, Error::NonFinite { .. }) && e.to_string().contains("critic loss"),
        "{e}"
    );
    assert_eq!(std::fs::read(dir.join("tensors.safetensors")).unwrap(), before);
    assert!(Ddpg::load_checkpoint(&dir, None).is_ok());
    let _ = std::fs::remove_dir_all(&dir);
}

/// The running statistics are part of a checkpoint: both engines resume to the same bits, and
/// a checkpoint without them is a clear error.
#[test]
fn observation_normalisation_resumes_bitwise_and_needs_its_statistics() {
    let (lo, hi) = ([-2.0f32], [2.0f32]);
    for engine in [Engine::Fast, Engine::Burn] {
        let cfg = DdpgConfig {
            obs_norm: true,
            engine,
            ..ddpg_cfg()
        };
        let dir = tmp(&format!("ddpg-obs-norm-{engine:?}"));
        let (a, c) = whole_and_resumed(&cfg, &dir);
        let (mut ua, mut uc) = ([0.0f32; 4], [0.0f32; 4]);
        let obs = [0.6f32, 0.8, 1.0, -1.0, 0.0, -3.0, 0.0, 1.0, 2.0, 0.3, -0.95, 0.1];
        a.act(&obs, 4, &mut ua);
        c.act(&obs, 4, &mut uc);
        assert_eq!(ua, uc);
        edit_state(&dir, |v| {
            v.as_object_mut().unwrap().remove("obs_stats");
        });
        let e = fail(Ddpg::load_checkpoint(&dir, None)).to_string();
        assert!(e.contains("obs_stats") && e.contains("state.json"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
    let bad = DdpgConfig {
        obs_norm_min_std: 0.0,
        ..ddpg_cfg()
    };
    let e = fail(Ddpg::new(bad, 3, 1, &lo, &hi, 42)).to_string();
    assert!(e.contains("obs_norm_min_std"), "{e}");
}

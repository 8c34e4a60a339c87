//! The training pipeline: reproducibility, configs, clear errors on bad policy files, the
//! high-level semi-MDP, and the shipped policies.

use std::path::PathBuf;

use tamp::options::EgoObs;
use tamp::options::learned::{learned_set, load_policy, option_set, policy_path, pretrained_dir};
use tamp::options::simple::simple_set;
use tamp::options::training::{Control, Controlled, OptionSpec};
use tamp::progress::Silent;
use tamp::train::env::HighLevelEnv;
use tamp::train::{
    JobRun, PAPER_TOML, TrainConfig, checkpoint_dir, full_task_generator, job_record_path, job_seed,
    train_high_level_job, train_option_job,
};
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
    let sa = train_option_job(
        &engine,
        &tiny_config(3),
        "Left",
        Control::Pure,
        &a,
        &JobRun::plain(&Silent),
    )
    .unwrap();
    let sb = train_option_job(
        &engine,
        &tiny_config(3),
        "Left",
        Control::Pure,
        &b,
        &JobRun::plain(&Silent),
    )
    .unwrap();
    train_option_job(
        &engine,
        &tiny_config(4),
        "Left",
        Control::Pure,
        &c,
        &JobRun::plain(&Silent),
    )
    .unwrap();
    let read = |d: &PathBuf| std::fs::read(policy_path(d, "left")).unwrap();
    assert_eq!(
        read(&a),
        read(&b),
        "same config and seed must give the same bytes"
    );
    assert_ne!(read(&a), read(&c), "another seed must give another policy");
    assert_eq!(sa.rates, sb.rates);
    // Lane keeping is measured for options (m from the nearest lane centre): a mean within
    // the road's half width, and each episode's largest at least the mean.
    let (mean, max) = (
        sa.rates.lane_offset_mean_m.unwrap(),
        sa.rates.lane_offset_max_m.unwrap(),
    );
    assert!(
        (0.0..=3.0).contains(&mean) && max >= mean && max <= 3.0,
        "{mean} {max}"
    );
    assert_eq!(sa.steps, 2_500);
    assert!(a.join("curves/left.csv").is_file());
    let actor = load_policy(&policy_path(&a, "left"), 2).unwrap();
    assert_eq!(actor.in_dim(), FEATURES);
}

/// Progress that cancels its run once a task passes `at` steps (a Ctrl-C mid-training).
struct CancelAt {
    cancel: tamp::cancel::Cancel,
    at: u64,
}

struct CancelTask {
    cancel: tamp::cancel::Cancel,
    at: u64,
}

impl tamp::progress::Progress for CancelAt {
    fn task(&self, _label: &str, _total: u64) -> Box<dyn tamp::progress::Task> {
        Box::new(CancelTask {
            cancel: self.cancel.clone(),
            at: self.at,
        })
    }
}

impl tamp::progress::Task for CancelTask {
    fn set_position(&self, done: u64) {
        if done >= self.at {
            self.cancel.cancel();
        }
    }
    fn inc(&self, _n: u64) {}
    fn set_message(&self, _message: String) {}
    fn finish(&self) {}
}

/// A job stopped mid-run and resumed from its checkpoint ends with the bytes of the same job
/// run without a stop (policy and curve), leaves a record, and removes its checkpoint.
fn assert_resume_is_exact(
    stem: &str,
    train: &dyn Fn(&std::path::Path, &JobRun) -> anyhow::Result<tamp::train::JobSummary>,
) {
    let (whole, cut) = (temp(&format!("whole-{stem}")), temp(&format!("cut-{stem}")));
    let checkpointed = |progress| JobRun {
        checkpoints: true,
        ..JobRun::plain(progress)
    };
    train(&whole, &checkpointed(&Silent)).unwrap();
    // Training in checkpointed segments steps exactly as one uninterrupted call.
    let plain = temp(&format!("plain-{stem}"));
    train(&plain, &JobRun::plain(&Silent)).unwrap();
    assert_eq!(
        std::fs::read(policy_path(&whole, stem)).unwrap(),
        std::fs::read(policy_path(&plain, stem)).unwrap(),
        "checkpointing changed the policy"
    );
    let stop = CancelAt {
        cancel: tamp::cancel::Cancel::new(),
        at: 1_500,
    };
    let run = JobRun {
        cancel: stop.cancel.clone(),
        ..checkpointed(&stop)
    };
    let err = train(&cut, &run).unwrap_err();
    assert!(err.chain().any(|c| c.is::<tamp::setup::Interrupted>()), "{err:#}");
    assert!(checkpoint_dir(&cut, stem).join("state.json").is_file(), "{err:#}");
    assert!(!policy_path(&cut, stem).exists(), "a stopped job exports nothing");
    let resumed = JobRun {
        resume: true,
        ..checkpointed(&Silent)
    };
    train(&cut, &resumed).unwrap();
    for file in [format!("{stem}.safetensors"), format!("curves/{stem}.csv")] {
        assert_eq!(
            std::fs::read(whole.join(&file)).unwrap(),
            std::fs::read(cut.join(&file)).unwrap(),
            "{file} differs after the resume"
        );
    }
    assert!(job_record_path(&cut, stem).is_file());
    assert!(
        !checkpoint_dir(&cut, stem).exists(),
        "the finished job keeps its checkpoint"
    );
    // Resumed again, the finished job is kept, not retrained (the policy file is untouched).
    let before = std::fs::metadata(policy_path(&cut, stem))
        .unwrap()
        .modified()
        .unwrap();
    train(&cut, &resumed).unwrap();
    let after = std::fs::metadata(policy_path(&cut, stem))
        .unwrap()
        .modified()
        .unwrap();
    assert_eq!(before, after, "a finished job was trained again");
}

#[test]
fn a_stopped_option_job_resumes_to_the_same_bits() {
    let engine = EngineConfig::default();
    let mut tc = tiny_config(5);
    tc.option_ddpg.checkpoint_every = 1_000;
    assert_resume_is_exact("left", &|out, run| {
        train_option_job(&engine, &tc, "Left", Control::Pure, out, run)
    });
}

/// A checkpoint written under another training config is refused on resume, naming it.
#[test]
fn a_resume_under_another_config_is_refused() {
    let engine = EngineConfig::default();
    let mut tc = tiny_config(7);
    tc.option_ddpg.checkpoint_every = 1_000;
    let out = temp("other-config");
    let stop = CancelAt {
        cancel: tamp::cancel::Cancel::new(),
        at: 1_500,
    };
    let run = JobRun {
        checkpoints: true,
        cancel: stop.cancel.clone(),
        ..JobRun::plain(&stop)
    };
    assert!(train_option_job(&engine, &tc, "Left", Control::Pure, &out, &run).is_err());
    let mut other = tc.clone();
    other.option_ddpg.actor_lr *= 2.0;
    let resumed = JobRun {
        checkpoints: true,
        resume: true,
        ..JobRun::plain(&Silent)
    };
    let err = train_option_job(&engine, &other, "Left", Control::Pure, &out, &resumed).unwrap_err();
    assert!(err.chain().any(|c| c.is::<tamp::setup::BadInput>()), "{err:#}");
    assert!(format!("{err:#}").contains("another training config"), "{err:#}");
    // The same config resumes.
    train_option_job(&engine, &tc, "Left", Control::Pure, &out, &resumed).unwrap();
}

#[test]
fn a_stopped_high_level_job_resumes_to_the_same_bits() {
    let engine = EngineConfig::default();
    let mut tc = tiny_config(6);
    tc.high_level_dqn.total_steps = 2_500;
    tc.high_level_dqn.warmup_steps = 500;
    tc.high_level_dqn.log_every = 500;
    tc.high_level_dqn.checkpoint_every = 1_000;
    assert_resume_is_exact("high_level_simple", &|out, run| {
        train_high_level_job(&engine, &tc, "simple", &pretrained_dir(), out, run)
    });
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
    // Per-option training rewards: a known policy stem, known weights, sane values.
    assert_eq!(paper.option_reward["default"].w_lateral, Some(1.0));
    assert!(
        !paper.option_reward.contains_key("wait"),
        "Wait trains with the engine's reward"
    );
    let e = format!(
        "{:#}",
        TrainConfig::from_toml("[option_reward.fly]\nw_speed = 1.0", "t").unwrap_err()
    );
    assert!(e.contains("option_reward.fly"), "{e}");
    let e = format!(
        "{:#}",
        TrainConfig::from_toml("[option_reward.wait]\nw_speed = -1.0", "t").unwrap_err()
    );
    assert!(e.contains("option_reward.wait") && e.contains("-1"), "{e}");
    assert!(TrainConfig::from_toml("[option_reward.wait]\nw_sped = 1.0", "t").is_err());
    let engine = EngineConfig::default();
    let tuned = TrainConfig::from_toml("[option_reward.wait]\nw_speed = 0.00578\nw_overspeed = 0.01", "t")
        .unwrap()
        .option_reward["wait"]
        .apply(&engine);
    assert_eq!(tuned.reward.w_speed, 0.00578);
    assert_eq!(tuned.reward.w_overspeed, 0.01);
    assert_eq!(
        tuned.reward.w_heading, engine.reward.w_heading,
        "other weights are the engine's"
    );
    // Per-job seeds: a known policy stem replaces the base seed for that job only.
    assert_eq!(paper.seeds["pass"], 0);
    assert_eq!(paper.job_seed("stop"), job_seed(2, "stop"));
    assert_eq!(paper.job_seed("finish"), job_seed(paper.seed, "finish"));
    assert_eq!(paper.job_seed("high_level"), job_seed(15, "high_level"));
    assert_eq!(paper.job_seed("wait"), job_seed(2, "wait"));
    assert_ne!(paper.job_seed("stop"), job_seed(paper.seed, "stop"));
    let e = format!(
        "{:#}",
        TrainConfig::from_toml(
            "[seeds]
fly = 1",
            "t"
        )
        .unwrap_err()
    );
    assert!(e.contains("[seeds] fly"), "{e}");
    TrainConfig::from_toml(
        "[seeds]
end_to_end_256 = 3
high_level = 1",
        "t",
    )
    .unwrap();
    assert!(
        TrainConfig::from_toml(
            "[seeds]
high_level_simple = 1",
            "t"
        )
        .is_err()
    );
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
    // The ablation rows' options and priors ship too.
    assert_eq!(option_set(&dir, Control::Residual).unwrap().len(), 8);
    for stem in ["high_level_simple", "high_level_residual", "high_level_base"] {
        load_policy(
            &policy_path(&dir, stem),
            if stem == "high_level_simple" { 6 } else { 8 },
        )
        .unwrap();
    }
}

/// The pure option set (`--low-level pure`, the Learned rows) is the paper's: what a
/// shipped pure option does is its actor's output and nothing else (no hand-coded law), on
/// states where the laws act.
#[test]
fn shipped_pure_options_have_no_base_law() {
    let dir = pretrained_dir();
    if !dir.join("manifest.toml").is_file() {
        eprintln!("no shipped policies in {}", dir.display());
        return;
    }
    let set = learned_set(&dir).unwrap();
    let engine = EngineConfig::default();
    let mut checked = 0;
    for spec in tamp::options::learned::all_specs() {
        let stem = spec.name().to_ascii_lowercase();
        let actor = load_policy(&policy_path(&dir, &stem), 2).unwrap();
        let pure = Controlled::new(spec.clone(), Control::Pure);
        let option = set.options.iter().find(|o| o.name() == spec.name()).unwrap();
        let mut batch = tamp_engine::WorldBatch::new(
            &engine,
            spec.generator(),
            16,
            11,
            tamp_engine::AutoReset::Disabled,
        )
        .unwrap();
        for w in 0..16 {
            batch.begin_option(w, None);
            let obs = EgoObs::of(&batch, w);
            assert_eq!(pure.base_control(&obs), [0.0, 0.0]);
            assert_eq!(pure.residual_scale(), 1.0);
            let mut u = [0.0f32; 2];
            actor.forward(obs.features, &mut u);
            let p = obs.params;
            let want = [
                u[0].clamp(p.accel_min, p.accel_max),
                u[1].clamp(-p.psi_dot_max, p.psi_dot_max),
            ];
            assert_eq!(option.act(&obs), want, "{} world {w}", spec.name());
            // The hand-coded law would have acted differently somewhere (the test can fail).
            if spec.base_control(&obs) != [0.0, 0.0] {
                checked += 1;
            }
        }
    }
    assert!(
        checked > 0,
        "no state where a base law acts: the check above proves nothing"
    );
}

/// The headline's Learned rows plan with the paper's pure options (the set the test above
/// checks), and the residual set is a row of its own, labelled as the ablation it is.
#[test]
fn table1_learned_rows_use_the_pure_options() {
    use tamp::eval::config::{DEFAULT_EVAL_TOML, EvalConfig, RowPolicy};
    use tamp::setup::LowLevel;
    let cfg = EvalConfig::parse(DEFAULT_EVAL_TOML, "configs/eval/table1.toml").unwrap();
    let low = |label: &str| match cfg.rows.iter().find(|r| r.label == label).map(|r| r.policy) {
        Some(RowPolicy::Search { low, .. }) => low,
        other => panic!("row {label}: {other:?}"),
    };
    for label in ["Learned / Manual", "Learned / Uniform", "Learned / Learned"] {
        assert_eq!(low(label), LowLevel::Pure, "{label}");
    }
    assert_eq!(low("Residual / Learned"), LowLevel::Residual);
    assert_eq!(low("Base laws / Learned"), LowLevel::BaseLaws);
}

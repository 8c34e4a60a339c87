//! The training pipeline (issue 5): the eight learned options (DDPG on their own training
//! worlds), the high-level DQN over options on the full task, and the end-to-end DDPG
//! baselines; their evaluation, and shipping the exported policies to `configs/pretrained/`.
//!
//! Every job is a deterministic function of (engine config, training config, seed, and for
//! the high level the option policies): the fast learners are single-threaded and the world
//! batch is deterministic, so training again reproduces the exported files bitwise.

mod checkpoints;
pub mod env;
mod held_out;
pub mod manifest;
pub mod schedule;

pub use checkpoints::{
    JobRecord, JobRun, checkpoint_dir, finished_job, job_fingerprint, job_record_path, set_fingerprint,
};
use checkpoints::{finish_job, resumable, run_learner, skip_finished};
pub use held_out::{
    HighPolicy, Rates, eval_high_level, eval_high_levels, eval_option, eval_options, rates_table,
};

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use serde::{Deserialize, Serialize};
use tamp_engine::config::EngineConfig;
use tamp_engine::rng::Rng;
use tamp_engine::{FEATURES, ScenarioSet, TrafficScenario};
use tamp_learners::{
    ActionSpace, CurveRow, Ddpg, DdpgConfig, Dqn, DqnConfig, Mlp, Progress, TrainHook, write_curve_csv,
};

use crate::options::OptionSet;
use crate::options::learned::{all_specs, load_policy, option_set, policy_path, set_name, spec_by_name};
use crate::options::simple::simple_set;
use crate::options::training::OptionSpec;
use crate::options::training::{Control, Controlled, StartSpread};
use env::{HighLevelEnv, OptionEnv, WholeTask};

/// The embedded default training config (the paper's budgets).
pub const PAPER_TOML: &str = include_str!("../../../configs/train/paper.toml");

/// Seed of the held-out evaluation worlds (never used for training worlds).
pub const EVAL_SEED: u64 = 0xE7A1_5EED;

/// `configs/train/*.toml`.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    /// Base seed; each job derives its own.
    pub seed: u64,
    /// Jobs run at once by `tamp train all`.
    pub jobs: usize,
    /// Where policies (`<name>.safetensors`), curves and the summary go.
    pub out_dir: PathBuf,
    /// Held-out worlds per evaluation.
    pub eval_worlds: usize,
    /// Ticks an option runs per high-level step (1 s).
    pub option_ticks: u32,
    /// Options to train (names; all eight by default).
    pub options: Vec<String>,
    /// How the options' actors make their controls: each control trains every option of
    /// `options` ("pure": the paper's actors, the default; "residual": the ablation over the
    /// hand-coded laws, files `residual_<name>.safetensors`).
    pub option_controls: Vec<Control>,
    /// DDPG for the options.
    pub option_ddpg: DdpgConfig,
    /// Reward weights of one option's training worlds, by policy file stem (`wait`: the pure
    /// Wait; `residual_wait`: the residual one), over the engine config's `[reward]`. Training
    /// only: the planner and Table 1 judge every option with the engine's own reward.
    pub option_reward: BTreeMap<String, RewardWeights>,
    /// Base seed of one job, by its policy file stem (`pass`, `high_level`, ...), in place of
    /// `seed`: the seed chosen over several on the policy's own held-out worlds
    /// (docs/options.md). `--seed` on the command line replaces these too.
    pub seeds: BTreeMap<String, u64>,
    /// Spread of the options' training starts around the lane centre (`StartSpread`,
    /// **[ours]**; none by default), for the options of `spread_controls`.
    pub start_spread: StartSpread,
    /// The controls whose options train from spread starts.
    pub spread_controls: Vec<Control>,
    /// Double DQN for the high level.
    pub high_level_dqn: DqnConfig,
    /// Option sets the high level is trained over: "learned" (the pure options), "simple",
    /// "residual" (the residual options), "base" (the hand-coded laws alone).
    pub high_level_sets: Vec<String>,
    /// Hidden widths of the end-to-end baselines (one policy each).
    pub end_to_end_hidden: Vec<usize>,
    /// DDPG for the end-to-end baselines (`hidden` is replaced by each width).
    pub end_to_end_ddpg: DdpgConfig,
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            seed: 0,
            jobs: 2,
            out_dir: PathBuf::from("runs/train"),
            eval_worlds: 1000,
            option_ticks: 10,
            options: all_specs().iter().map(|s| s.name().to_string()).collect(),
            option_controls: vec![Control::Pure],
            option_ddpg: DdpgConfig::default(),
            option_reward: BTreeMap::new(),
            seeds: BTreeMap::new(),
            start_spread: StartSpread::default(),
            spread_controls: vec![Control::Pure],
            high_level_dqn: DqnConfig::default(),
            high_level_sets: vec!["learned".into()],
            end_to_end_hidden: vec![32, 256],
            end_to_end_ddpg: DdpgConfig::default(),
        }
    }
}

impl TrainConfig {
    /// The engine config an option's training worlds run under: `engine` with the
    /// `[option_reward.<stem>]` weights of the option's policy file stem, if any.
    pub fn option_engine(&self, engine: &EngineConfig, stem: &str) -> EngineConfig {
        match self.option_reward.get(stem) {
            Some(w) => w.apply(engine),
            None => engine.clone(),
        }
    }

    pub fn from_toml(text: &str, what: &str) -> anyhow::Result<TrainConfig> {
        let c: TrainConfig = tamp_engine::config::parse_toml(text, what)?;
        c.option_ddpg
            .validate()
            .map_err(|e| anyhow::anyhow!("{what}: [option_ddpg] {e}"))?;
        c.end_to_end_ddpg
            .validate()
            .map_err(|e| anyhow::anyhow!("{what}: [end_to_end_ddpg] {e}"))?;
        c.high_level_dqn
            .validate()
            .map_err(|e| anyhow::anyhow!("{what}: [high_level_dqn] {e}"))?;
        if c.jobs == 0 || c.eval_worlds == 0 || c.option_ticks == 0 {
            anyhow::bail!("{what}: jobs, eval_worlds and option_ticks must be at least 1");
        }
        for o in &c.options {
            if spec_by_name(o).is_none() {
                anyhow::bail!("{what}: unknown option `{o}`");
            }
        }
        for s in &c.high_level_sets {
            if !HIGH_LEVEL_SETS.contains(&s.as_str()) {
                anyhow::bail!(
                    "{what}: unknown high_level_sets entry `{s}` ({})",
                    HIGH_LEVEL_SETS.join(", ")
                );
            }
            if let Some(control) = set_control(s)
                && control != Control::BaseLaw
                && !c.option_controls.contains(&control)
            {
                anyhow::bail!(
                    "{what}: high_level_sets has `{s}` but option_controls lacks `{}` (its options)",
                    control.name()
                );
            }
        }
        let known = |stem: &str| {
            c.options
                .iter()
                .flat_map(|o| c.option_controls.iter().map(move |k| k.stem(o)))
                .any(|s| s == stem)
        };
        if let Some(stem) = c.seeds.keys().find(|s| !known(s) && !c.trains_stem(s)) {
            anyhow::bail!(
                "{what}: [seeds] {stem}: not the file stem of a policy this config trains (e.g. `pass`, `residual_pass`, `high_level`, `end_to_end_32`)"
            );
        }
        for (stem, w) in &c.option_reward {
            if !known(stem) {
                anyhow::bail!(
                    "{what}: [option_reward.{stem}]: not the policy stem of an option this config trains (e.g. `wait`, `residual_wait`)"
                );
            }
            w.validate()
                .map_err(|e| anyhow::anyhow!("{what}: [option_reward.{stem}] {e}"))?;
        }
        c.start_spread
            .validate()
            .map_err(|e| anyhow::anyhow!("{what}: [start_spread] {e}"))?;
        if c.option_controls.contains(&Control::BaseLaw) {
            anyhow::bail!(
                "{what}: option_controls: `base-law` has nothing to train (it is a high_level_sets entry, `base`)"
            );
        }
        Ok(c)
    }

    /// Whether `stem` is a high level or end-to-end policy this config trains.
    fn trains_stem(&self, stem: &str) -> bool {
        self.high_level_sets.iter().any(|s| high_level_stem(s) == stem)
            || self.end_to_end_hidden.iter().any(|&h| end_to_end_stem(h) == stem)
    }

    /// The seed of the job that trains policy `stem` (`[seeds]`, else the base seed).
    pub fn job_seed(&self, stem: &str) -> u64 {
        job_seed(self.seeds.get(stem).copied().unwrap_or(self.seed), stem)
    }

    pub fn from_file(path: &Path) -> anyhow::Result<TrainConfig> {
        let text = std::fs::read_to_string(path).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        Self::from_toml(&text, &path.display().to_string())
    }
}

/// Reward weights that replace the engine's (`[reward]`, SPEC 7) in one option's training
/// worlds; a missing key keeps the engine's value.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RewardWeights {
    pub w_lateral: Option<f32>,
    pub w_heading: Option<f32>,
    pub w_speed: Option<f32>,
    pub w_overspeed: Option<f32>,
    pub w_accel: Option<f32>,
    pub w_jerk: Option<f32>,
    pub w_steer_rate: Option<f32>,
    pub w_steer_accel: Option<f32>,
    pub w_lateral_accel: Option<f32>,
}

impl RewardWeights {
    fn fields(&self) -> [Option<f32>; 9] {
        [
            self.w_lateral,
            self.w_heading,
            self.w_speed,
            self.w_overspeed,
            self.w_accel,
            self.w_jerk,
            self.w_steer_rate,
            self.w_steer_accel,
            self.w_lateral_accel,
        ]
    }

    fn validate(&self) -> Result<(), String> {
        match self
            .fields()
            .into_iter()
            .flatten()
            .find(|w| !(w.is_finite() && *w >= 0.0))
        {
            Some(w) => Err(format!("a weight must be finite and >= 0, got {w}")),
            None => Ok(()),
        }
    }

    /// `engine` with these weights in its `[reward]`.
    pub fn apply(&self, engine: &EngineConfig) -> EngineConfig {
        let mut e = engine.clone();
        let r = &mut e.reward;
        let slots = [
            &mut r.w_lateral,
            &mut r.w_heading,
            &mut r.w_speed,
            &mut r.w_overspeed,
            &mut r.w_accel,
            &mut r.w_jerk,
            &mut r.w_steer_rate,
            &mut r.w_steer_accel,
            &mut r.w_lateral_accel,
        ];
        for (slot, w) in slots.into_iter().zip(self.fields()) {
            if let Some(w) = w {
                *slot = w;
            }
        }
        e
    }
}

/// Per-job seeds: independent streams from the base seed.
pub fn job_seed(base: u64, job: &str) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in job.bytes() {
        h = (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
    }
    Rng::for_world(base, h, 0).next_u64()
}

/// What one job reports (and the manifest records).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct JobSummary {
    pub name: String,
    /// Policy file stem in the output directory.
    pub file: String,
    pub steps: u64,
    pub seconds: f64,
    pub seed: u64,
    pub rates: Rates,
    /// A second evaluation for comparison (the high level: Uniform over the same options).
    pub baseline: Option<Rates>,
}

/// A hook that feeds a progress task and asks training to stop when `cancel` is set (the
/// curve is the learner's own, `Ddpg::curve` / `Dqn::curve`).
pub struct ProgressHook {
    pub task: Box<dyn crate::progress::Task>,
    pub cancel: crate::cancel::Cancel,
}

impl TrainHook for ProgressHook {
    fn on_step(&mut self, p: &Progress) {
        if p.step.is_multiple_of(500) {
            self.task.set_position(p.step);
            if let Some(r) = p.recent_return {
                self.task.set_message(format!("return {r:8.1}"));
            }
        }
    }
    fn stop(&self) -> bool {
        self.cancel.is_cancelled()
    }
}

fn bounds(cfg: &EngineConfig) -> (Vec<f32>, Vec<f32>) {
    match env::action_space(cfg) {
        ActionSpace::Continuous { low, high } => (low, high),
        ActionSpace::Discrete(_) => unreachable!("the ego's controls are continuous"),
    }
}

fn write_curve(out_dir: &Path, stem: &str, curve: &[CurveRow]) -> anyhow::Result<()> {
    let dir = out_dir.join("curves");
    std::fs::create_dir_all(&dir).map_err(|e| anyhow::anyhow!("{}: {e}", dir.display()))?;
    write_curve_csv(curve, &dir.join(format!("{stem}.csv"))).map_err(|e| anyhow::anyhow!("{e}"))
}

/// Trains a DDPG actor on `spec`'s training worlds, exports it to `out_dir/<stem>.safetensors`
/// with its curve in `out_dir/curves/<stem>.csv`, and evaluates it on held-out worlds of
/// `held_out`'s generator (the option's own worlds, without a training start spread).
#[allow(clippy::too_many_arguments)]
pub fn train_ddpg_job(
    engine: &EngineConfig,
    spec: Arc<dyn OptionSpec>,
    held_out: Arc<dyn OptionSpec>,
    ddpg_cfg: &DdpgConfig,
    stem: &str,
    seed: u64,
    eval_worlds: usize,
    out_dir: &Path,
    run: &JobRun,
) -> anyhow::Result<JobSummary> {
    let start = Instant::now();
    let fingerprint = job_fingerprint(stem, seed, &ddpg_cfg.without_checkpointing(), engine, "");
    if let Some(done) = skip_finished(run, out_dir, stem, &fingerprint, 2, ddpg_cfg.total_steps) {
        return Ok(done);
    }
    let mut env = OptionEnv::new(engine, spec.clone(), ddpg_cfg.num_envs, seed)?;
    let (low, high) = bounds(engine);
    let dir = checkpoint_dir(out_dir, stem);
    let mut ddpg = resume_or_new(
        resumable(run, &dir),
        stem,
        |d| Ddpg::load_checkpoint(d, Some(&mut env)),
        |l| l.config().without_checkpointing() == ddpg_cfg.without_checkpointing(),
        || Ddpg::new(ddpg_cfg.clone(), FEATURES, 2, &low, &high, seed),
    )?;
    run_learner(
        &mut ddpg,
        &mut env,
        ddpg_cfg.total_steps,
        ddpg_cfg.checkpoint_every,
        run,
        run.checkpoints.then_some(dir.as_path()),
        stem,
    )?;
    std::fs::create_dir_all(out_dir).map_err(|e| anyhow::anyhow!("{}: {e}", out_dir.display()))?;
    write_curve(out_dir, stem, ddpg.curve())?;
    let path = policy_path(out_dir, stem);
    ddpg.export_actor(
        &path,
        &tamp_engine::features::names().join(","),
        &format!("tamp train ({stem}, seed {seed})"),
    )
    .map_err(|e| anyhow::anyhow!("{e}"))?;
    canonicalize_safetensors(&path)?;
    let seconds = start.elapsed().as_secs_f64();
    let rates = eval_option(engine, held_out, &ddpg.actor_mlp(), eval_worlds)?;
    let summary = JobSummary {
        name: stem.to_string(),
        file: format!("{}.safetensors", stem.to_ascii_lowercase()),
        steps: ddpg.steps(),
        seconds,
        seed,
        rates,
        baseline: None,
    };
    if run.checkpoints {
        finish_job(out_dir, fingerprint, &summary)?;
    }
    Ok(summary)
}

/// The learner a job continues from its checkpoint `resume` (its training config, checked by
/// `same_config`, must be this run's), or a fresh one.
fn resume_or_new<L>(
    resume: Option<PathBuf>,
    stem: &str,
    load: impl FnOnce(&Path) -> Result<L, tamp_learners::Error>,
    same_config: impl Fn(&L) -> bool,
    fresh: impl FnOnce() -> Result<L, tamp_learners::Error>,
) -> anyhow::Result<L> {
    let Some(d) = resume else {
        return fresh().map_err(|e| anyhow::anyhow!("{e}"));
    };
    let l = load(&d).map_err(|e| crate::setup::BadInput(format!("--resume: {stem}: {e}")))?;
    if !same_config(&l) {
        return Err(crate::setup::BadInput(format!(
            "--resume: {}: written with another training config than this run's",
            d.display()
        ))
        .into());
    }
    Ok(l)
}

/// Rewrites a safetensors file's JSON header with sorted keys, so an export is a
/// deterministic byte string (the learners' export writes its metadata from a `HashMap`,
/// whose order varies between runs); tensors and offsets are unchanged.
pub fn canonicalize_safetensors(path: &Path) -> anyhow::Result<()> {
    let bytes = std::fs::read(path).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    let bad = || anyhow::anyhow!("{}: not a safetensors file", path.display());
    let n = u64::from_le_bytes(bytes.get(..8).ok_or_else(bad)?.try_into().map_err(|_| bad())?) as usize;
    let header = bytes.get(8..8 + n).ok_or_else(bad)?;
    let value: serde_json::Value = serde_json::from_slice(header).map_err(|_| bad())?;
    let mut text = serde_json::to_string(&value)?;
    while !(8 + text.len()).is_multiple_of(8) {
        text.push(' ');
    }
    let mut out = Vec::with_capacity(bytes.len());
    out.extend_from_slice(&(text.len() as u64).to_le_bytes());
    out.extend_from_slice(text.as_bytes());
    out.extend_from_slice(&bytes[8 + n..]);
    tamp_learners::checkpoint::atomic_write(path, &out).map_err(|e| anyhow::anyhow!("{e}"))
}

/// The full-task worlds (high level and end-to-end).
pub fn full_task_generator() -> Arc<TrafficScenario> {
    let sc = ScenarioSet::default()
        .get("full-task")
        .cloned()
        .expect("embedded full-task scenario");
    Arc::new(TrafficScenario::new(sc))
}

/// The option sets a high level can be trained over.
pub const HIGH_LEVEL_SETS: [&str; 4] = ["learned", "simple", "residual", "base"];

/// The control of a learned option set (None for the Simple set).
pub fn set_control(which: &str) -> Option<Control> {
    [Control::Pure, Control::Residual, Control::BaseLaw]
        .into_iter()
        .find(|&c| set_name(c) == which)
}

/// The policy file stem of the high level over option set `which`.
pub fn high_level_stem(which: &str) -> &'static str {
    match which {
        "learned" => "high_level",
        "simple" => "high_level_simple",
        "residual" => "high_level_residual",
        _ => "high_level_base",
    }
}

/// The option set a high-level policy is over, with its policy file stem.
pub fn high_level_set(which: &str, policies: &Path) -> anyhow::Result<(OptionSet, &'static str)> {
    let set = match (which, set_control(which)) {
        ("simple", _) => simple_set(),
        (_, Some(control)) => option_set(policies, control)?,
        (other, None) => anyhow::bail!("unknown option set `{other}` ({})", HIGH_LEVEL_SETS.join(", ")),
    };
    Ok((set, high_level_stem(which)))
}

/// Trains the high-level double DQN over `set` on the full task; the option policies are read
/// from `policies` (the options' output directory).
pub fn train_high_level_job(
    engine: &EngineConfig,
    tc: &TrainConfig,
    which: &str,
    policies: &Path,
    out_dir: &Path,
    run: &JobRun,
) -> anyhow::Result<JobSummary> {
    let start = Instant::now();
    let (set, stem) = high_level_set(which, policies)?;
    let seed = tc.job_seed(stem);
    let cfg = &tc.high_level_dqn;
    let fingerprint = job_fingerprint(
        stem,
        seed,
        &cfg.without_checkpointing(),
        engine,
        &set_fingerprint(which, policies),
    );
    if let Some(done) = skip_finished(run, out_dir, stem, &fingerprint, set.len(), cfg.total_steps) {
        return Ok(done);
    }
    let mut env = HighLevelEnv::new(
        engine,
        set.clone(),
        full_task_generator(),
        cfg.num_envs,
        seed,
        tc.option_ticks,
    )?;
    let dir = checkpoint_dir(out_dir, stem);
    let mut dqn = resume_or_new(
        resumable(run, &dir),
        stem,
        |d| Dqn::load_checkpoint(d, Some(&mut env)),
        |l| l.config().without_checkpointing() == cfg.without_checkpointing(),
        || Dqn::new(cfg.clone(), FEATURES, set.len(), seed),
    )?;
    run_learner(
        &mut dqn,
        &mut env,
        cfg.total_steps,
        cfg.checkpoint_every,
        run,
        run.checkpoints.then_some(dir.as_path()),
        stem,
    )?;
    std::fs::create_dir_all(out_dir).map_err(|e| anyhow::anyhow!("{}: {e}", out_dir.display()))?;
    write_curve(out_dir, stem, dqn.curve())?;
    dqn.export_q(
        &policy_path(out_dir, stem),
        &tamp_engine::features::names().join(","),
        &format!("tamp train high-level ({which}, seed {seed})"),
    )
    .map_err(|e| anyhow::anyhow!("{e}"))?;
    canonicalize_safetensors(&policy_path(out_dir, stem))?;
    let seconds = start.elapsed().as_secs_f64();
    let q = dqn.q_mlp();
    let rates = eval_high_level(
        engine,
        &set,
        HighPolicy::Greedy(&q),
        tc.option_ticks,
        tc.eval_worlds,
    )?;
    let uniform = eval_high_level(engine, &set, HighPolicy::Uniform, tc.option_ticks, tc.eval_worlds)?;
    let summary = JobSummary {
        name: stem.to_string(),
        file: format!("{stem}.safetensors"),
        steps: dqn.steps(),
        seconds,
        seed,
        rates,
        baseline: Some(uniform),
    };
    if run.checkpoints {
        finish_job(out_dir, fingerprint, &summary)?;
    }
    Ok(summary)
}

/// The end-to-end baseline's policy file stem for a hidden width.
pub fn end_to_end_stem(hidden: usize) -> String {
    format!("end_to_end_{hidden}")
}

/// Trains one end-to-end DDPG policy (hidden layer `hidden`) on the whole task.
pub fn train_end_to_end_job(
    engine: &EngineConfig,
    tc: &TrainConfig,
    hidden: usize,
    out_dir: &Path,
    run: &JobRun,
) -> anyhow::Result<JobSummary> {
    let stem = end_to_end_stem(hidden);
    let mut cfg = tc.end_to_end_ddpg.clone();
    cfg.hidden = vec![hidden];
    let spec: Arc<dyn OptionSpec> = Arc::new(WholeTask {
        generator: full_task_generator(),
    });
    train_ddpg_job(
        engine,
        spec.clone(),
        spec,
        &cfg,
        &stem,
        tc.job_seed(&stem),
        tc.eval_worlds,
        out_dir,
        run,
    )
}

/// The shipped end-to-end policy with hidden width `hidden` ("32 NN" / "256 NN" rows): a
/// features -> `[a, psi_dot]` network (use `Mlp::forward` on `EgoObs::features`).
pub fn end_to_end_policy(hidden: usize) -> anyhow::Result<Mlp> {
    let dir = crate::options::learned::pretrained_dir();
    load_policy(&policy_path(&dir, &end_to_end_stem(hidden)), 2)
}

/// Trains option `name` under `control` per the config.
pub fn train_option_job(
    engine: &EngineConfig,
    tc: &TrainConfig,
    name: &str,
    control: Control,
    out_dir: &Path,
    run: &JobRun,
) -> anyhow::Result<JobSummary> {
    let spec = spec_by_name(name).ok_or_else(|| anyhow::anyhow!("unknown option `{name}`"))?;
    let stem = control.stem(spec.name());
    let held_out: Arc<dyn OptionSpec> = Arc::new(Controlled::new(spec.clone(), control));
    let mut spec = Controlled::new(spec, control);
    if tc.spread_controls.contains(&control) {
        spec.spread = tc.start_spread;
    }
    let spec: Arc<dyn OptionSpec> = Arc::new(spec);
    let engine = tc.option_engine(engine, &stem);
    train_ddpg_job(
        &engine,
        spec,
        held_out,
        &tc.option_ddpg,
        &stem,
        tc.job_seed(&stem),
        tc.eval_worlds,
        out_dir,
        run,
    )
}

/// The directory a fresh output directory's policies are read from by the high level.
pub fn policies_dir(out_dir: &Path) -> PathBuf {
    out_dir.to_path_buf()
}

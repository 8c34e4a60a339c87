//! How a training job runs (`JobRun`): checkpoints swapped in whole under
//! `<out>/checkpoints/<stem>/`, the stop request, resuming to the bits of an uninterrupted run,
//! and the records (`<out>/jobs/<stem>.json`) by which a resumed run keeps finished jobs.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use tamp_engine::config::EngineConfig;
use tamp_learners::{Ddpg, Dqn, TrainHook};

use super::{JobSummary, ProgressHook, set_control};
use crate::options::learned::{load_policy, policy_path, specs};
use crate::options::training::Control;

/// How a training job runs: where its progress goes, whether it checkpoints and resumes,
/// and the stop request it obeys.
pub struct JobRun<'a> {
    pub progress: &'a dyn crate::progress::Progress,
    /// Save a resumable checkpoint into `<out>/checkpoints/<stem>/` every `checkpoint_every`
    /// steps of the job's learner config and when stopped; removed once the job finished.
    pub checkpoints: bool,
    /// Continue from the job's checkpoint when there is one.
    pub resume: bool,
    /// Set by the command line's signal handler: the job stops after the current step, saves
    /// its checkpoint (with `checkpoints`) and returns `setup::Interrupted`.
    pub cancel: crate::cancel::Cancel,
}

impl<'a> JobRun<'a> {
    /// No checkpoints, never cancelled (tests, benchmarks).
    pub fn plain(progress: &'a dyn crate::progress::Progress) -> JobRun<'a> {
        JobRun {
            progress,
            checkpoints: false,
            resume: false,
            cancel: crate::cancel::Cancel::new(),
        }
    }
}

/// A job's checkpoint directory in its output directory.
pub fn checkpoint_dir(out_dir: &Path, stem: &str) -> PathBuf {
    out_dir.join("checkpoints").join(stem)
}

/// A job's record of its finished run, `<out>/jobs/<stem>.json`.
pub fn job_record_path(out_dir: &Path, stem: &str) -> PathBuf {
    out_dir.join("jobs").join(format!("{stem}.json"))
}

/// What `<out>/jobs/<stem>.json` holds: the summary and what determined the result.
#[derive(Serialize, Deserialize)]
pub struct JobRecord {
    /// FNV-1a-64 of the job's inputs (`job_fingerprint`): a record with another one is stale.
    pub fingerprint: String,
    pub summary: JobSummary,
}

/// The learner a job drives (DDPG or DQN), as far as the job loop needs it.
pub(super) trait Learner {
    fn steps(&self) -> u64;
    fn train(
        &mut self,
        env: &mut dyn tamp_learners::VecEnv,
        steps: u64,
        hook: &mut dyn TrainHook,
    ) -> Result<tamp_learners::TrainReport, tamp_learners::Error>;
    fn save(&self, dir: &Path, env: &dyn tamp_learners::VecEnv) -> Result<(), tamp_learners::Error>;
}

/// DDPG and DQN drive the job loop the same way.
macro_rules! learner {
    ($t:ty) => {
        impl Learner for $t {
            fn steps(&self) -> u64 {
                <$t>::steps(self)
            }
            fn train(
                &mut self,
                env: &mut dyn tamp_learners::VecEnv,
                steps: u64,
                hook: &mut dyn TrainHook,
            ) -> Result<tamp_learners::TrainReport, tamp_learners::Error> {
                <$t>::train(self, env, steps, hook)
            }
            fn save(&self, dir: &Path, env: &dyn tamp_learners::VecEnv) -> Result<(), tamp_learners::Error> {
                self.save_checkpoint(dir, Some(env))
            }
        }
    };
}
learner!(Ddpg);
learner!(Dqn);

/// Trains `learner` on `env` up to `total` steps in segments of `every` steps (a multiple of
/// the env count, so the segments step exactly as one call would), with a progress task of
/// `run` and its stop request, saving a checkpoint into `dir` after each segment but the last.
/// On a stop request it saves one and returns `Interrupted`. A learner resumed from such a
/// checkpoint ends with the same bits.
pub(super) fn run_learner(
    learner: &mut dyn Learner,
    env: &mut dyn tamp_learners::VecEnv,
    total: u64,
    every: u64,
    run: &JobRun,
    dir: Option<&Path>,
    stem: &str,
) -> anyhow::Result<()> {
    let cancel = &run.cancel;
    let mut hook = ProgressHook {
        task: run.progress.task(stem, total),
        cancel: cancel.clone(),
    };
    hook.task.set_position(learner.steps());
    let n = env.num_envs() as u64;
    let every = if every == 0 {
        u64::MAX
    } else {
        every.div_ceil(n) * n
    };
    while learner.steps() < total {
        let seg = (total - learner.steps()).min(every);
        let report = learner
            .train(env, seg, &mut hook)
            .map_err(|e| anyhow::anyhow!("{stem}: {e}"))?;
        let stopped = report.stopped || cancel.is_cancelled();
        if let Some(dir) = dir
            && (stopped || learner.steps() < total)
        {
            save_swapped(learner, env, dir)
                .map_err(|e| anyhow::anyhow!("{stem}: saving the checkpoint: {e}"))?;
        }
        if stopped && learner.steps() < total {
            return Err(crate::setup::Interrupted(match dir {
                Some(d) => format!(
                    "{stem} stopped at step {} of {total}; checkpoint {} (continue with --resume)",
                    learner.steps(),
                    d.display()
                ),
                None => format!(
                    "{stem} stopped at step {} of {total} (no checkpoint)",
                    learner.steps()
                ),
            })
            .into());
        }
    }
    hook.task.finish();
    Ok(())
}

/// A resumed run's job that finished before: its recorded summary (shown finished).
pub(super) fn skip_finished(
    run: &JobRun,
    out_dir: &Path,
    stem: &str,
    fingerprint: &str,
    outputs: usize,
    total: u64,
) -> Option<JobSummary> {
    let done = finished_job(out_dir, stem, fingerprint, outputs).filter(|_| run.resume)?;
    let task = run.progress.task(stem, total);
    task.set_position(total);
    task.set_message("finished in an earlier run".into());
    task.finish();
    Some(done)
}

/// `dir` with a suffix on its last component (`checkpoints/pass.next`).
fn sibling(dir: &Path, suffix: &str) -> PathBuf {
    let mut name = dir.file_name().unwrap_or_default().to_os_string();
    name.push(suffix);
    dir.with_file_name(name)
}

/// Saves a checkpoint whole into `<dir>.next`, then swaps it in for `dir` (the old one goes
/// to `<dir>.prev` for the moment between the two renames): a process killed at any point
/// leaves one complete checkpoint, which `resumable` finds.
fn save_swapped(learner: &dyn Learner, env: &dyn tamp_learners::VecEnv, dir: &Path) -> anyhow::Result<()> {
    let (next, prev) = (sibling(dir, ".next"), sibling(dir, ".prev"));
    for d in [&next, &prev] {
        if d.exists() {
            std::fs::remove_dir_all(d).map_err(|e| anyhow::anyhow!("{}: {e}", d.display()))?;
        }
    }
    learner.save(&next, env).map_err(|e| anyhow::anyhow!("{e}"))?;
    let io = |p: &Path, e: std::io::Error| anyhow::anyhow!("{}: {e}", p.display());
    if dir.exists() {
        std::fs::rename(dir, &prev).map_err(|e| io(dir, e))?;
    }
    std::fs::rename(&next, dir).map_err(|e| io(&next, e))?;
    if prev.exists() {
        std::fs::remove_dir_all(&prev).map_err(|e| io(&prev, e))?;
    }
    Ok(())
}

/// The checkpoint to resume from, if the run resumes and the job has one: `dir`, or the
/// previous one where a kill came between the two renames of `save_swapped`.
pub(super) fn resumable(run: &JobRun, dir: &Path) -> Option<PathBuf> {
    if !run.resume {
        return None;
    }
    [dir.to_path_buf(), sibling(dir, ".prev")]
        .into_iter()
        .find(|d| d.join("state.json").is_file())
}

/// FNV-1a-64 of what determines a job's result besides the code: its stem, seed, learner
/// config, engine config and (the high level) its option policies.
pub fn job_fingerprint(
    stem: &str,
    seed: u64,
    learner: &impl Serialize,
    engine: &EngineConfig,
    extra: &str,
) -> String {
    let text = format!(
        "{stem}\n{seed}\n{}\n{engine:?}\n{extra}\n{}",
        serde_json::to_string(learner).unwrap_or_default(),
        env!("CARGO_PKG_VERSION")
    );
    format!("{:016x}", crate::eval::fnv1a(text.as_bytes()))
}

/// After a finished job: its record, and its checkpoint removed (the policy is the result).
pub(super) fn finish_job(out_dir: &Path, fingerprint: String, summary: &JobSummary) -> anyhow::Result<()> {
    let path = job_record_path(out_dir, &summary.name);
    let record = JobRecord {
        fingerprint,
        summary: summary.clone(),
    };
    tamp_learners::checkpoint::atomic_write(&path, serde_json::to_string_pretty(&record)?.as_bytes())
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let dir = checkpoint_dir(out_dir, &summary.name);
    for d in [sibling(&dir, ".next"), sibling(&dir, ".prev"), dir] {
        if d.exists() {
            std::fs::remove_dir_all(&d).map_err(|e| anyhow::anyhow!("{}: {e}", d.display()))?;
        }
    }
    Ok(())
}

/// A finished job's summary from its record, if the record's fingerprint is `fingerprint` and
/// its policy file loads.
pub fn finished_job(out_dir: &Path, stem: &str, fingerprint: &str, outputs: usize) -> Option<JobSummary> {
    let text = std::fs::read_to_string(job_record_path(out_dir, stem)).ok()?;
    let record: JobRecord = serde_json::from_str(&text).ok()?;
    (record.fingerprint == fingerprint && load_policy(&policy_path(out_dir, stem), outputs).is_ok())
        .then_some(record.summary)
}

/// FNV-1a-64 of the option policy files a high level over `which` is trained over ("none"
/// for the Simple set and the hand-coded laws).
pub fn set_fingerprint(which: &str, policies: &Path) -> String {
    let Some(control) = set_control(which).filter(|c| *c != Control::BaseLaw) else {
        return "none".into();
    };
    let mut bytes = Vec::new();
    for spec in specs(control) {
        let path = policy_path(policies, &control.stem(spec.name()));
        bytes.extend_from_slice(&std::fs::read(&path).unwrap_or_default());
    }
    format!("{:016x}", crate::eval::fnv1a(&bytes))
}

//! `tamp train`: the learned options, the high-level DQN and the end-to-end baselines.

use std::path::{Path, PathBuf};
use std::time::Instant;

use clap::{Args, Subcommand};
use serde::{Deserialize, Serialize};

use crate::cli::BadInput;
use crate::cli::progress::Bars;
use crate::cli::world_args::WorldArgs;
use tamp::options::learned::pretrained_dir;
use tamp::options::training::Control;
use tamp::train::manifest::{self, ship_dir};
use tamp::train::schedule::Job;
use tamp::train::{
    HIGH_LEVEL_SETS, JobRun, JobSummary, PAPER_TOML, Rates, TrainConfig, checkpoint_dir, end_to_end_stem,
    eval_high_levels, eval_options, high_level_stem, job_record_path, rates_table, train_end_to_end_job,
    train_high_level_job, train_option_job,
};

#[derive(Args, Debug)]
pub struct TrainArgs {
    #[command(subcommand)]
    command: TrainCommand,
}

#[derive(Args, Debug, Clone)]
struct Common {
    /// Training config (TOML); default: the embedded configs/train/paper.toml.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Output directory (default: the config's out_dir).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Override the training budget (environment steps) of the job(s).
    #[arg(long)]
    steps: Option<u64>,
    /// Override the base seed (and every `[seeds]` entry of the config).
    #[arg(long)]
    seed: Option<u64>,
    /// Continue the run in the output directory: finished jobs (`jobs/<stem>.json` with the
    /// same inputs) are kept, interrupted ones continue from `checkpoints/<stem>/` to the bits
    /// an uninterrupted run ends with.
    #[arg(long, conflicts_with = "force")]
    resume: bool,
    /// Replace the checkpoints and job records of an earlier run in the output directory
    /// (without it, or --resume, they are an error).
    #[arg(long)]
    force: bool,
    #[command(flatten)]
    world: WorldArgs,
}

impl Common {
    /// How this command's jobs run: checkpoints in the output directory, the process's
    /// signal flag, resumed with --resume.
    fn job_run<'a>(&self, progress: &'a dyn tamp::progress::Progress) -> JobRun<'a> {
        JobRun {
            progress,
            checkpoints: true,
            resume: self.resume,
            cancel: crate::cli::signals::cancel_on_signal(),
        }
    }
}

/// Before any training: the jobs' checkpoints and records of an earlier run in `out` are an
/// error unless the run resumes them (--resume) or replaces them (--force, removed now).
fn check_earlier_run(common: &Common, out: &Path, stems: &[String]) -> anyhow::Result<()> {
    if common.resume {
        return Ok(());
    }
    for stem in stems {
        for path in [checkpoint_dir(out, stem), job_record_path(out, stem)] {
            if !path.exists() {
                continue;
            }
            if !common.force {
                return Err(BadInput(format!(
                    "--out {}: {} is from an earlier run (--resume continues it, --force replaces it)",
                    out.display(),
                    path.display()
                ))
                .into());
            }
            let removed = if path.is_dir() {
                std::fs::remove_dir_all(&path)
            } else {
                std::fs::remove_file(&path)
            };
            removed.map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        }
    }
    Ok(())
}

#[derive(Subcommand, Debug)]
enum TrainCommand {
    /// Everything: the 8 options, the high-level DQN(s) and the end-to-end baselines.
    All {
        #[command(flatten)]
        common: Common,
        /// Copy the policies to configs/pretrained/ and write its manifest.toml.
        #[arg(long)]
        ship: bool,
    },
    /// One option (Default, Follow, Pass, Stop, Wait, Left, Right, Finish).
    Option {
        name: String,
        /// How its actor makes the control: pure (the paper's) or residual (over the
        /// option's hand-coded law; file residual_<name>.safetensors).
        #[arg(long, value_parser = crate::cli::choice::choice::<Control>(), default_value = "pure")]
        control: Control,
        /// Copy the policy to configs/pretrained/ and replace its entry in manifest.toml, whose
        /// [config] becomes --config's text. The shipped high levels were trained over the old
        /// option: retrain them too (`train high-level --ship`).
        #[arg(long)]
        ship: bool,
        #[command(flatten)]
        common: Common,
    },
    /// The high-level DQN over an option set, on the full task.
    HighLevel {
        /// Option set: learned (the pure options), simple, residual or base (the hand-coded
        /// laws alone).
        #[arg(long, default_value = "learned")]
        set: String,
        /// Where the option policies are (default: the output directory; with --ship,
        /// configs/pretrained/).
        #[arg(long, value_name = "DIR")]
        policies: Option<PathBuf>,
        /// Copy the policy to configs/pretrained/ and replace (or add) its entry in
        /// manifest.toml, whose [config] becomes --config's text.
        #[arg(long)]
        ship: bool,
        #[command(flatten)]
        common: Common,
    },
    /// One end-to-end DDPG baseline.
    EndToEnd {
        #[arg(long, default_value_t = 32)]
        hidden: usize,
        /// Copy the policy to configs/pretrained/ and replace (or add) its entry in
        /// manifest.toml, whose [config] becomes --config's text.
        #[arg(long)]
        ship: bool,
        #[command(flatten)]
        common: Common,
    },
    /// Ship a finished `train all` run: copy its policies to configs/pretrained/ and write the
    /// manifest from its summary.json (what `train all --ship` does at the end of the run).
    Ship {
        /// The run's output directory (holds summary.json).
        #[arg(value_name = "RUN_DIR")]
        run: PathBuf,
    },
    /// Success / violation / collision rates of every option on held-out worlds of its own
    /// generator, and the learned high level (greedy, no search) against Uniform on the full task.
    Eval {
        /// Policy directory (default: configs/pretrained).
        #[arg(long, value_name = "DIR")]
        policies: Option<PathBuf>,
        #[arg(long, default_value_t = 1000)]
        worlds: usize,
        #[command(flatten)]
        world: WorldArgs,
    },
}

fn load_config(c: &Common) -> anyhow::Result<(TrainConfig, String)> {
    let (mut tc, name) = match &c.config {
        Some(p) => (
            TrainConfig::from_file(p).map_err(|e| BadInput(format!("{e:#}")))?,
            p.display().to_string(),
        ),
        None => (
            TrainConfig::from_toml(PAPER_TOML, "configs/train/paper.toml")?,
            "configs/train/paper.toml".into(),
        ),
    };
    if let Some(o) = &c.out {
        tc.out_dir = o.clone();
    }
    if let Some(s) = c.seed {
        tc.seed = s;
        tc.seeds.clear();
    }
    if let Some(s) = c.steps {
        tc.option_ddpg.total_steps = s;
        tc.end_to_end_ddpg.total_steps = s;
        tc.high_level_dqn.total_steps = s;
    }
    // Before any training: an output directory that cannot be made fails now, not after it.
    std::fs::create_dir_all(&tc.out_dir)
        .map_err(|e| BadInput(format!("--out {}: {e}", tc.out_dir.display())))?;
    Ok((tc, name))
}

fn print_summary(rows: &[JobSummary]) {
    let mut table: Vec<(String, Rates)> = Vec::new();
    for r in rows {
        table.push((r.name.clone(), r.rates));
        if let Some(b) = r.baseline {
            table.push((format!("{} uniform", r.name), b));
        }
    }
    print!("{}", rates_table(&table));
    for r in rows {
        println!("{:<18} {:>9} steps {:>8.1} s", r.name, r.steps, r.seconds);
    }
}

/// What `train all` leaves in `out_dir/summary.json` (and `--ship` turns into the manifest).
#[derive(Serialize, Deserialize)]
struct Summary {
    config: String,
    config_text: String,
    seed: u64,
    commit: String,
    command: String,
    seconds: f64,
    jobs: Vec<JobSummary>,
}

/// HEAD's commit, with "-dirty" when tracked files differ from it (then the commit alone
/// does not reproduce the run). Shipped policies (`configs/pretrained/`) do not count: a job
/// shipped after another, before a commit, is built by the same code.
fn git_commit() -> String {
    let git = |args: &[&str]| {
        std::process::Command::new("git")
            .args(args)
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
    };
    match git(&["rev-parse", "HEAD"]) {
        Some(head) => match git(&[
            "status",
            "--porcelain",
            "--untracked-files=no",
            "--",
            ":/",
            ":(top,exclude)configs/pretrained",
        ]) {
            Some(changes) if !changes.is_empty() => format!("{head}-dirty"),
            _ => head,
        },
        None => "unknown".into(),
    }
}

fn run_all(common: Common, ship: bool, commit: String) -> anyhow::Result<()> {
    let (tc, config_name) = load_config(&common)?;
    let engine = common.world.engine()?;
    let out = tc.out_dir.clone();
    std::fs::create_dir_all(&out).map_err(|e| anyhow::anyhow!("{}: {e}", out.display()))?;
    let list = tamp::train::schedule::jobs(&tc);
    let stems: Vec<String> = list.iter().map(Job::stem).collect();
    check_earlier_run(&common, &out, &stems)?;
    let multi = crate::cli::progress::Bars::steps(Some(indicatif::MultiProgress::new()));
    let run = common.job_run(&multi);
    let start = Instant::now();
    let results = tamp::train::schedule::run_jobs(&engine, &tc, &out, &run, &list, tc.jobs);
    let mut rows = Vec::new();
    let mut errors = Vec::new();
    let mut stopped = Vec::new();
    for r in results {
        match r {
            Ok(s) => rows.push(s),
            Err(e) if e.chain().any(|c| c.is::<tamp::setup::Interrupted>()) => stopped.push(format!("{e:#}")),
            Err(e) => errors.push(format!("{e:#}")),
        }
    }
    let seconds = start.elapsed().as_secs_f64();
    if run.cancel.is_cancelled() {
        // No summary.json: it describes a finished run. The finished jobs have their records
        // (jobs/), the stopped ones their checkpoints; --resume continues from both.
        print_summary(&rows);
        for s in &stopped {
            println!("{s}");
        }
        return Err(tamp::setup::Interrupted(format!(
            "train all stopped after {seconds:.1} s: {} of {} jobs finished, {} with a checkpoint; \
             continue with `tamp train all --resume --out {}` (and the same config)",
            rows.len(),
            stems.len(),
            stems
                .iter()
                .filter(|s| tamp::train::checkpoint_dir(&out, s).is_dir())
                .count(),
            out.display()
        ))
        .into());
    }
    print_summary(&rows);
    println!(
        "train all: {} jobs in {:.1} s ({} failed)",
        rows.len() + errors.len(),
        seconds,
        errors.len()
    );
    let config_text = match &common.config {
        Some(p) => std::fs::read_to_string(p).unwrap_or_default(),
        None => PAPER_TOML.to_string(),
    };
    let summary = Summary {
        config: config_name,
        config_text,
        seed: tc.seed,
        commit,
        command: std::env::args().collect::<Vec<_>>().join(" "),
        seconds,
        jobs: rows,
    };
    let path = out.join("summary.json");
    std::fs::write(&path, serde_json::to_string_pretty(&summary)?)
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    if !errors.is_empty() {
        anyhow::bail!("{} job(s) failed: {}", errors.len(), errors.join("; "));
    }
    if ship {
        ship_to_pretrained(&out, &summary)?;
    }
    Ok(())
}

/// Copies the policies of a finished run to configs/pretrained/ with manifest.toml.
fn ship_to_pretrained(out: &Path, summary: &Summary) -> anyhow::Result<()> {
    let dest = ship_dir();
    std::fs::create_dir_all(&dest).map_err(|e| anyhow::anyhow!("{}: {e}", dest.display()))?;
    let mut m = String::from(manifest::HEADER);
    m.push_str(&format!(
        "[run]\nconfig = {:?}\nseed = {}\ncommit = {:?}\ncommand = {:?}\nseconds = {:.1}\n\n",
        summary.config, summary.seed, summary.commit, summary.command, summary.seconds
    ));
    for j in &summary.jobs {
        let src = out.join(&j.file);
        std::fs::copy(&src, dest.join(&j.file)).map_err(|e| anyhow::anyhow!("{}: {e}", src.display()))?;
        m.push_str(&manifest::policy_block(j));
    }
    m.push_str(&manifest::config_block(&summary.config_text));
    let path = dest.join("manifest.toml");
    std::fs::write(&path, m).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    println!("shipped {} policies to {}", summary.jobs.len(), dest.display());
    Ok(())
}

/// `--ship` of a job trained alone: its policy into configs/pretrained/, its entry (with the
/// commit the job started from, and this command) into the manifest.
fn ship_alone(common: &Common, out: &Path, job: &JobSummary, commit: &str) -> anyhow::Result<()> {
    let config_text = match &common.config {
        Some(p) => Some(std::fs::read_to_string(p).map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?),
        None => None,
    };
    let command = std::env::args().collect::<Vec<_>>().join(" ");
    manifest::ship_one(out, &ship_dir(), job, commit, &command, config_text.as_deref())?;
    println!("shipped {} to {}", job.file, ship_dir().display());
    Ok(())
}

pub fn run(args: TrainArgs) -> anyhow::Result<()> {
    // The code that trains is the code at the start (the tree may change while it runs).
    let commit = git_commit();
    match args.command {
        TrainCommand::All { common, ship } => run_all(common, ship, commit),
        TrainCommand::Option {
            name,
            control,
            ship,
            common,
        } => {
            let (tc, _) = load_config(&common)?;
            if tamp::options::learned::spec_by_name(&name).is_none() {
                return Err(BadInput(format!(
                    "unknown option `{name}` (Default, Follow, Pass, Stop, Wait, Left, Right, Finish)"
                ))
                .into());
            }
            let engine = common.world.engine()?;
            if control == Control::BaseLaw {
                return Err(BadInput("--control base-law has nothing to train".into()).into());
            }
            check_earlier_run(&common, &tc.out_dir, &[control.stem(&name)])?;
            let bars = Bars::steps(None);
            let s = train_option_job(&engine, &tc, &name, control, &tc.out_dir, &common.job_run(&bars))?;
            print_summary(std::slice::from_ref(&s));
            if ship {
                ship_alone(&common, &tc.out_dir, &s, &commit)?;
            }
            Ok(())
        }
        TrainCommand::HighLevel {
            set,
            policies,
            ship,
            common,
        } => {
            let (tc, _) = load_config(&common)?;
            if !HIGH_LEVEL_SETS.contains(&set.as_str()) {
                return Err(
                    BadInput(format!("unknown --set `{set}` ({})", HIGH_LEVEL_SETS.join(", "))).into(),
                );
            }
            let engine = common.world.engine()?;
            let default = if ship { ship_dir() } else { tc.out_dir.clone() };
            let policies = policies.unwrap_or(default);
            check_earlier_run(&common, &tc.out_dir, &[high_level_stem(&set).to_string()])?;
            let bars = Bars::steps(None);
            let s = train_high_level_job(&engine, &tc, &set, &policies, &tc.out_dir, &common.job_run(&bars))?;
            print_summary(std::slice::from_ref(&s));
            if ship {
                ship_alone(&common, &tc.out_dir, &s, &commit)?;
            }
            Ok(())
        }
        TrainCommand::EndToEnd { hidden, ship, common } => {
            let (tc, _) = load_config(&common)?;
            if hidden == 0 {
                return Err(BadInput("--hidden must be at least 1".into()).into());
            }
            let engine = common.world.engine()?;
            check_earlier_run(&common, &tc.out_dir, &[end_to_end_stem(hidden)])?;
            let bars = Bars::steps(None);
            let s = train_end_to_end_job(&engine, &tc, hidden, &tc.out_dir, &common.job_run(&bars))?;
            print_summary(std::slice::from_ref(&s));
            if ship {
                ship_alone(&common, &tc.out_dir, &s, &commit)?;
            }
            Ok(())
        }
        TrainCommand::Ship { run } => {
            let path = run.join("summary.json");
            let text =
                std::fs::read_to_string(&path).map_err(|e| BadInput(format!("{}: {e}", path.display())))?;
            let summary: Summary = serde_json::from_str(&text)
                .map_err(|e| BadInput(format!("{}: not a `train all` summary: {e}", path.display())))?;
            ship_to_pretrained(&run, &summary)
        }
        TrainCommand::Eval {
            policies,
            worlds,
            world,
        } => {
            if worlds == 0 {
                return Err(BadInput("--worlds must be at least 1".into()).into());
            }
            let engine = world.engine()?;
            let dir = policies.unwrap_or_else(pretrained_dir);
            let mut rows = eval_options(&engine, &dir, worlds).map_err(|e| BadInput(format!("{e:#}")))?;
            rows.extend(eval_high_levels(&engine, &dir, 10, worlds)?);
            print!("{}", rates_table(&rows));
            Ok(())
        }
    }
}

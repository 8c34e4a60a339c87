//! `tamp sim`: drive worlds with the manual ego and print what happened to each.

use std::path::PathBuf;

use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use tamp_engine::{AutoReset, Reason, WorldBatch};

use crate::cli::BadInput;
use crate::cli::world_args::{WorldArgs, with_threads};
use tamp::record::Recorder;

/// Worlds one `tamp sim` steps at most (a world's state is a few kB).
const MAX_SIM_WORLDS: usize = 1_000_000;

#[derive(Args, Debug)]
pub struct SimArgs {
    /// Scenario name (see configs/scenarios.toml): no-stopped-car, stopped-car, full-task.
    #[arg(long)]
    pub scenario: String,
    /// Seed; world i is generated from (seed, i).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Number of worlds.
    #[arg(long, default_value_t = 10)]
    pub worlds: usize,
    /// Worker threads (default: all cores). Results do not depend on it.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Print only the summary, not one line per world.
    #[arg(long)]
    pub quiet: bool,
    /// Record one world's episode to an MCAP file (open it in Foxglove, or `tamp render` it).
    #[arg(long, value_name = "FILE.mcap")]
    pub record: Option<PathBuf>,
    /// The world to record (index into the batch).
    #[arg(long, default_value_t = 0, requires = "record")]
    pub record_world: usize,
    #[command(flatten)]
    pub world: WorldArgs,
}

pub fn run(args: SimArgs) -> anyhow::Result<()> {
    if args.worlds == 0 || args.worlds > MAX_SIM_WORLDS {
        return Err(BadInput(format!(
            "--worlds must be in 1..={MAX_SIM_WORLDS}, got {}",
            args.worlds
        ))
        .into());
    }
    if args.record.is_some() && args.record_world >= args.worlds {
        return Err(BadInput(format!(
            "--record-world {} is out of range: there are {} worlds",
            args.record_world, args.worlds
        ))
        .into());
    }
    let cfg = args.world.engine()?;
    let generator = args.world.generator(&args.scenario)?;
    let max_ticks = cfg.max_ticks();
    let mut interrupted = false;
    let cancel = args
        .record
        .as_ref()
        .map(|_| crate::cli::signals::cancel_on_signal());
    let batch = with_threads(args.threads, || -> anyhow::Result<WorldBatch> {
        let mut batch = WorldBatch::new(&cfg, generator, args.worlds, args.seed, AutoReset::Disabled)?;
        // Nothing of the recorder exists (or runs) unless --record was given.
        let mut rec = match &args.record {
            Some(path) => {
                let mut rec = Recorder::create(path, &batch).map_err(|e| BadInput(e.to_string()))?;
                let (seed, world) = (args.seed.to_string(), args.record_world.to_string());
                rec.record_info(&[
                    ("command", "sim"),
                    ("scenario", &args.scenario),
                    ("seed", &seed),
                    ("world", &world),
                    ("ego", "manual"),
                ])?;
                rec.record_tick(&batch, args.record_world, None, None)?;
                Some(rec)
            }
            None => None,
        };
        let bar = ProgressBar::new(u64::from(max_ticks));
        bar.set_style(ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} ticks").unwrap());
        bar.set_message(format!("sim {}", args.scenario));
        for _ in 0..max_ticks {
            batch.step(None);
            bar.inc(1);
            if let Some(rec) = rec.as_mut() {
                rec.record_tick(&batch, args.record_world, None, None)?;
                if cancel.as_ref().is_some_and(|c| c.is_cancelled()) {
                    interrupted = true;
                    break;
                }
            }
            if (0..batch.len()).all(|w| batch.status(w).done) {
                break;
            }
        }
        bar.finish_and_clear();
        if let Some(rec) = rec {
            let (path, ticks) = (rec.path().to_path_buf(), rec.ticks());
            let writer = if rec.writer_thread() {
                "a writer thread"
            } else {
                "written inline"
            };
            rec.finish()?;
            eprintln!(
                "recorded world {} ({ticks} ticks) to {} ({writer})",
                args.record_world,
                path.display()
            );
        }
        Ok(batch)
    })??;
    if interrupted {
        return Err(tamp::setup::Interrupted("the recording was finished up to the last tick".into()).into());
    }
    let dt = cfg.time.dt;
    let mut counts = [0usize; 6];
    let mut returns = Vec::with_capacity(batch.len());
    if !args.quiet {
        println!(
            "{:>6}  {:<10} {:>7} {:>9} {:>6}",
            "world", "outcome", "time_s", "reward", "others"
        );
    }
    for w in 0..batch.len() {
        let s = batch.status(w);
        let reason = if s.done { s.reason } else { Reason::Running };
        counts[reason as usize] += 1;
        returns.push(f64::from(s.episode_return));
        if !args.quiet {
            let others = batch.vehicles(w).count().saturating_sub(1);
            println!(
                "{:>6}  {:<10} {:>7.1} {:>9.2} {:>6}",
                w,
                reason.name(),
                s.tick as f32 * dt,
                s.episode_return,
                others
            );
        }
    }
    let n = returns.len() as f64;
    let mean = returns.iter().sum::<f64>() / n;
    let std = (returns.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / n).sqrt();
    let summary: Vec<String> = [
        Reason::Goal,
        Reason::Collision,
        Reason::Violation,
        Reason::OffRoad,
        Reason::Timeout,
    ]
    .iter()
    .map(|r| format!("{} {}", r.name(), counts[*r as usize]))
    .collect();
    println!(
        "scenario {} seed {}: {} worlds; {}; reward mean {:.1} std {:.1}",
        args.scenario,
        args.seed,
        batch.len(),
        summary.join(", "),
        mean,
        std
    );
    Ok(())
}

//! `tamp sim`: drive worlds with the manual ego and print what happened to each.

use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use tamp_engine::{AutoReset, Reason, WorldBatch};

use crate::cli::BadInput;
use crate::cli::world_args::{WorldArgs, with_threads};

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
    #[command(flatten)]
    pub world: WorldArgs,
}

pub fn run(args: SimArgs) -> anyhow::Result<()> {
    if args.worlds == 0 {
        return Err(BadInput("--worlds must be at least 1".into()).into());
    }
    let cfg = args.world.engine()?;
    let generator = args.world.generator(&args.scenario)?;
    let max_ticks = cfg.max_ticks();
    let batch = with_threads(args.threads, || -> anyhow::Result<WorldBatch> {
        let mut batch = WorldBatch::new(&cfg, generator, args.worlds, args.seed, AutoReset::Disabled)?;
        let bar = ProgressBar::new(u64::from(max_ticks));
        bar.set_style(ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} ticks").unwrap());
        bar.set_message(format!("sim {}", args.scenario));
        for _ in 0..max_ticks {
            batch.step(None);
            bar.inc(1);
            if (0..batch.len()).all(|w| batch.status(w).done) {
                break;
            }
        }
        bar.finish_and_clear();
        Ok(batch)
    })??;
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

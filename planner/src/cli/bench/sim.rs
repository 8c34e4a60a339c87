//! `tamp bench sim`: world-steps per second of the batched world, manual ego, 5 other
//! vehicles per world, everything included (policies, dynamics, predicates, collisions,
//! reward, LTL monitors, features, auto-reset).

use std::time::Instant;

use clap::Args;
use tamp_engine::{AutoReset, ScenarioConfig, TrafficScenario, WorldBatch};

use crate::cli::BadInput;
use crate::cli::world_args::{WorldArgs, with_threads};

#[derive(Args, Debug)]
pub struct SimBenchArgs {
    /// Worlds in the batch.
    #[arg(long, default_value_t = 4096)]
    pub worlds: usize,
    /// Ticks per measured run.
    #[arg(long, default_value_t = 600)]
    pub steps: usize,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Measured runs; the best is reported (the machines are noisy).
    #[arg(long, default_value_t = 5)]
    pub repeats: usize,
    /// Step with one fork-join per tick (`WorldBatch::step`) instead of in-worker rollouts.
    #[arg(long)]
    pub per_tick: bool,
    /// Turn the LTL rules off (to measure what the monitors cost).
    #[arg(long)]
    pub no_rules: bool,
    #[command(flatten)]
    pub world: WorldArgs,
}

/// The world's own speed on this machine, now: ns per world-step of `tamp bench sim --threads
/// 1` (its scenario, manual ego, 4,096 worlds, best of 3 runs of 200 steps; about 0.6 s).
/// `search_efficiency` and `eval_efficiency` divide by it, measured in the same process.
pub fn ns_per_world_step(world: &WorldArgs) -> anyhow::Result<f64> {
    let cfg = world.engine()?;
    let scenario = ScenarioConfig {
        description: "bench: 5 other vehicles".into(),
        cars: [5, 5],
        ..world.scenario("no-stopped-car")?
    };
    let generator = std::sync::Arc::new(TrafficScenario::new(scenario));
    let (worlds, steps) = (4096usize, 200usize);
    with_threads(Some(1), || -> anyhow::Result<f64> {
        let mut batch = WorldBatch::new(&cfg, generator, worlds, 1, AutoReset::SameStep)?;
        batch.rollout_manual(50);
        let mut best = f64::INFINITY;
        for _ in 0..3 {
            let t = Instant::now();
            batch.rollout_manual(steps);
            best = best.min(t.elapsed().as_secs_f64());
        }
        Ok(best * 1e9 / (worlds * steps) as f64)
    })?
}

pub fn run(args: SimBenchArgs) -> anyhow::Result<()> {
    if args.worlds == 0 || args.steps == 0 || args.repeats == 0 {
        return Err(BadInput("--worlds, --steps and --repeats must be at least 1".into()).into());
    }
    let mut cfg = args.world.engine()?;
    if args.no_rules {
        cfg.rules.global.clear();
    }
    let threads = args.threads.unwrap_or_else(rayon::current_num_threads);
    let scenario = ScenarioConfig {
        description: "bench: 5 other vehicles".into(),
        cars: [5, 5],
        ..args.world.scenario("no-stopped-car")?
    };
    let generator = std::sync::Arc::new(TrafficScenario::new(scenario));
    println!(
        "bench sim: worlds {} steps {} threads {} repeats {}",
        args.worlds, args.steps, threads, args.repeats
    );
    println!(
        "  ego manual, 5 other vehicles, rules {}, mode {}, auto-reset same-step",
        cfg.rules.global.len(),
        if args.per_tick {
            "per-tick fork-join"
        } else {
            "in-worker rollout"
        }
    );
    let best = with_threads(Some(threads), || -> anyhow::Result<f64> {
        let mut batch = WorldBatch::new(&cfg, generator, args.worlds, 1, AutoReset::SameStep)?;
        batch.rollout_manual(50); // warm-up
        let mut best = f64::INFINITY;
        for _ in 0..args.repeats {
            let t = Instant::now();
            if args.per_tick {
                for _ in 0..args.steps {
                    batch.step(None);
                }
            } else {
                batch.rollout_manual(args.steps);
            }
            best = best.min(t.elapsed().as_secs_f64());
        }
        Ok(best)
    })??;
    let world_steps = (args.worlds * args.steps) as f64;
    let rate = world_steps / best;
    println!(
        "  best run {:.3} s; {:.1} ns per world-step per core",
        best,
        best * 1e9 * threads as f64 / world_steps
    );
    println!("world_steps_per_s: {rate:.0}");
    Ok(())
}

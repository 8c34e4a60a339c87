//! Where the manual ego's reward goes: the mean per-episode sum of each weighted reward term
//! over many worlds of a scenario (for calibrating `configs/engine.toml` `[reward]`).
//!
//! `cargo run --release -p tamp-engine --example reward_terms -- [scenario] [worlds] [seed]`
//!
//! Calibrate on a seed of no test split (the eval's test seed is 0).

use std::sync::Arc;

use tamp_engine::world::{Params, REWARD_TERMS};
use tamp_engine::{AutoReset, EngineConfig, ScenarioSet, TrafficScenario, WorldBatch};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let scenario = args.get(1).map(String::as_str).unwrap_or("no-stopped-car");
    let n: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(1000);
    let seed: u64 = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(1);
    let cfg = EngineConfig::default();
    let set = ScenarioSet::default();
    let sc = match set.get(scenario) {
        Ok(s) => s.clone(),
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(2);
        }
    };
    let mut b = WorldBatch::new(
        &cfg,
        Arc::new(TrafficScenario::new(sc)),
        n,
        seed,
        AutoReset::Disabled,
    )
    .expect("default config is valid");
    let w = Params::new(&cfg).weights;
    let mut sums = [0.0f64; REWARD_TERMS.len()];
    for _ in 0..cfg.max_ticks() {
        b.step(None);
        for i in 0..n {
            if b.reasons()[i] != tamp_engine::Reason::Running || !b.status(i).done {
                let t = b.reward_terms(i);
                for k in 0..t.len() {
                    sums[k] -= f64::from(w[k] * t[k] * t[k]);
                }
            }
        }
    }
    let ret: f64 = (0..n).map(|i| f64::from(b.status(i).episode_return)).sum::<f64>() / n as f64;
    for (k, name) in REWARD_TERMS.iter().enumerate() {
        println!("{name:>16}: {:9.2}", sums[k] / n as f64);
    }
    let time: f64 =
        (0..n).map(|i| f64::from(b.status(i).tick)).sum::<f64>() / n as f64 * f64::from(cfg.time.dt);
    let var: f64 = (0..n)
        .map(|i| (f64::from(b.status(i).episode_return) - ret).powi(2))
        .sum::<f64>()
        / (n as f64 - 1.0).max(1.0);
    let mut ends = std::collections::BTreeMap::new();
    for i in 0..n {
        *ends.entry(b.status(i).reason.name()).or_insert(0usize) += 1;
    }
    println!("ends {ends:?}");
    println!(
        "mean return {ret:.1} (std {:.1}), mean episode {time:.1} s",
        var.sqrt()
    );
}

//! The world step alone, on one thread, for a profiler: `tamp bench sim --threads 1`'s batch
//! (4,096 no-stopped-car worlds with 5 other vehicles, the manual ego, same-step auto-reset)
//! in a binary that builds in about a minute, without the learners.
//!
//! `cargo build --release -p tamp-engine --example step_profile`, then
//! `perf record target/release/examples/step_profile [steps] [worlds]` (default 2,000 ticks
//! of 4,096 worlds; one world shows what a search's one-world step pays for eight lanes).
//! To see the step's phases apart, build with `RUSTFLAGS="-C target-cpu=native"` in a
//! separate `CARGO_TARGET_DIR` after marking them `#[inline(never)]` (with the target CPU's
//! features everywhere, the un-inlined phases keep the dispatched step's instructions).

use std::sync::Arc;
use std::time::Instant;

use tamp_engine::{AutoReset, EngineConfig, ScenarioSet, TrafficScenario, WorldBatch};

fn main() {
    let arg = |i: usize, default: usize| match std::env::args().nth(i).map(|s| s.parse()) {
        None => default,
        Some(Ok(n)) if n > 0 => n,
        Some(_) => {
            eprintln!("usage: step_profile [steps > 0] [worlds > 0]");
            std::process::exit(2);
        }
    };
    let (steps, worlds) = (arg(1, 2_000), arg(2, 4096));
    rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build_global()
        .expect("the global pool is built once, first");
    let mut scenario = ScenarioSet::default()
        .get("no-stopped-car")
        .expect("a shipped scenario")
        .clone();
    scenario.cars = [5, 5];
    let mut batch = WorldBatch::new(
        &EngineConfig::default(),
        Arc::new(TrafficScenario::new(scenario)),
        worlds,
        1,
        AutoReset::SameStep,
    )
    .expect("the embedded config is valid");
    batch.rollout_manual(50);
    let t = Instant::now();
    batch.rollout_manual(steps);
    let ns = t.elapsed().as_secs_f64() * 1e9 / (worlds * steps) as f64;
    println!("ns_per_world_step: {ns:.1}");
}

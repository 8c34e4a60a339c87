//! Criterion bench of the batched world: `rollout` of 10 ticks over 1024 worlds with the
//! manual ego and 5 other vehicles per world (the scenario of `tamp bench sim`), everything
//! included (policies, dynamics, predicates, collisions, reward, LTL monitors, features,
//! same-step auto-reset). Throughput is in world-steps.

use std::sync::Arc;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use tamp_engine::{AutoReset, EngineConfig, ScenarioConfig, ScenarioSet, TrafficScenario, WorldBatch};

const WORLDS: usize = 1024;
const TICKS: usize = 10;

fn rollout(c: &mut Criterion) {
    let scenario = ScenarioConfig {
        description: "bench: 5 other vehicles".into(),
        cars: [5, 5],
        ..ScenarioSet::default()
            .get("no-stopped-car")
            .expect("built-in scenario")
            .clone()
    };
    let generator = Arc::new(TrafficScenario::new(scenario));
    let mut batch = WorldBatch::new(
        &EngineConfig::default(),
        generator,
        WORLDS,
        1,
        AutoReset::SameStep,
    )
    .expect("default config is valid");
    batch.rollout_manual(50); // leave the spawn state behind
    let mut g = c.benchmark_group("sim");
    g.throughput(Throughput::Elements((WORLDS * TICKS) as u64));
    g.bench_function("rollout_1024x10", |b| b.iter(|| batch.rollout_manual(TICKS)));
    g.finish();
}

criterion_group!(benches, rollout);
criterion_main!(benches);

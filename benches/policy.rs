//! Criterion bench of one learned option's actor at the task's shape: the shipped Default
//! actor (96-32-2, tanh) on 1,024 feature vectors of the `tamp bench sim` scenario after 50
//! manual ticks, dense ([`Mlp::forward`]) against zero-skipping ([`FrozenMlp::forward`],
//! bitwise the same outputs). Throughput is in forwards.

use std::sync::Arc;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use tamp::options::learned::{load_policy, policy_path, pretrained_dir};
use tamp_engine::{AutoReset, EngineConfig, FEATURES, ScenarioSet, TrafficScenario, WorldBatch};
use tamp_learners::{FrozenMlp, Mlp};

const WORLDS: usize = 1024;

fn forward(c: &mut Criterion) {
    let scenario = ScenarioSet::default()
        .get("no-stopped-car")
        .expect("built-in scenario")
        .clone();
    let mut batch = WorldBatch::new(
        &EngineConfig::default(),
        Arc::new(TrafficScenario::new(scenario)),
        WORLDS,
        1,
        AutoReset::SameStep,
    )
    .expect("default config is valid");
    batch.rollout_manual(50);
    let features = batch.features().to_vec();
    let actor: Mlp = load_policy(&policy_path(&pretrained_dir(), "default"), 2).expect("shipped actor");
    let frozen = FrozenMlp::new(actor.clone());
    let mut g = c.benchmark_group("policy");
    g.throughput(Throughput::Elements(WORLDS as u64));
    let mut out = [0.0f32; 2];
    g.bench_function("actor_dense_1024", |b| {
        b.iter(|| {
            for x in features.chunks_exact(FEATURES) {
                actor.forward(std::hint::black_box(x), &mut out);
                std::hint::black_box(&out);
            }
        })
    });
    g.bench_function("actor_frozen_1024", |b| {
        b.iter(|| {
            for x in features.chunks_exact(FEATURES) {
                frozen.forward(std::hint::black_box(x), &mut out);
                std::hint::black_box(&out);
            }
        })
    });
    g.finish();
}

criterion_group!(benches, forward);
criterion_main!(benches);

//! Criterion benches of the LTL monitors: one batched tick of the paper's three formulas over
//! 4096 worlds, and compiling each formula.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;
use tamp_engine::ltl::{BoundMonitor, Monitor};

const PAPER: [&str; 3] = [
    "G (in_stop_region -> (in_stop_region U has_stopped_in_stop_region))",
    "G ((in_intersection -> intersection_is_clear) & (!in_intersection U higher_priority))",
    "G (has_stopped_in_stop_region -> (in_stop_region | in_intersection))",
];

const WORLDS: usize = 4096;

fn step_batch(c: &mut Criterion) {
    let monitors: Vec<BoundMonitor> = PAPER
        .iter()
        .map(|f| BoundMonitor::compile(f).expect("paper formulas compile"))
        .collect();
    // Masks: a fixed pseudo-random pattern over the 11 predicate bits.
    let masks: Vec<u32> = (0..WORLDS as u32)
        .map(|i| i.wrapping_mul(2_654_435_761) >> 21)
        .collect();
    let mut states: Vec<Vec<u8>> = monitors.iter().map(|m| vec![m.initial(); WORLDS]).collect();
    let mut g = c.benchmark_group("ltl");
    g.throughput(Throughput::Elements((WORLDS * PAPER.len()) as u64));
    g.bench_function("step_batch_4096x3", |b| {
        b.iter(|| {
            for (m, s) in monitors.iter().zip(states.iter_mut()) {
                m.step_batch(s, black_box(&masks));
            }
        })
    });
    g.finish();
}

fn compile(c: &mut Criterion) {
    let mut g = c.benchmark_group("ltl_compile");
    for (i, f) in PAPER.iter().enumerate() {
        g.bench_function(format!("paper_{i}"), |b| {
            b.iter(|| Monitor::compile(black_box(f)).expect("compiles"))
        });
    }
    g.finish();
}

criterion_group!(benches, step_batch, compile);
criterion_main!(benches);

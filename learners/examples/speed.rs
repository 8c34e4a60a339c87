//! `cargo run --release -p tamp-learners --example speed`: update throughput of both engines.
use tamp_learners::Engine;
use tamp_learners::bench::*;

fn main() {
    for engine in [Engine::Fast, Engine::Burn] {
        for batch in [32, 256] {
            println!(
                "ddpg {engine:?} batch {batch} hidden 32: {:.0} updates/s",
                ddpg_updates_per_s(engine, batch, OBS_DIM, &[32], 2.0).wall
            );
        }
        println!(
            "dqn {engine:?} batch 32 hidden 32: {:.0} updates/s",
            dqn_updates_per_s(engine, 32, OBS_DIM, &[32], 2.0).wall
        );
    }
    let (s, b) = mlp_inference_per_s(&[10, 32, 2], 1.0);
    println!(
        "mlp 10-32-2: {:.3} us/sample single, {:.3} us/sample batched",
        1e6 / s.wall,
        1e6 / b.wall
    );
}

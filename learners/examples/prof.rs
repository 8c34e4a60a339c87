//! Profiling helper: `prof ddpg|dqn|mlp SECONDS`.
use tamp_learners::Engine;
use tamp_learners::bench::*;
fn main() {
    let a: Vec<String> = std::env::args().collect();
    let s: f64 = a[2].parse().unwrap();
    match a[1].as_str() {
        "ddpg" => println!("{}", ddpg_updates_per_s(Engine::Fast, 32, OBS_DIM, &[32], s).wall),
        "burn" => println!("{}", ddpg_updates_per_s(Engine::Burn, 32, OBS_DIM, &[32], s).wall),
        "dqn" => println!("{}", dqn_updates_per_s(Engine::Fast, 32, OBS_DIM, &[32], s).wall),
        _ => println!("{:?}", mlp_inference_per_s(&[10, 32, 2], s)),
    }
}

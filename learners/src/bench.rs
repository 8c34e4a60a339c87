//! Update-throughput measurements behind `tamp bench learn` (single thread, replay pre-filled
//! with random transitions; action 2 for DDPG, 5 actions for DQN; observation width given:
//! [`OBS_DIM`] for the textbook-sized figures, 96 for the driving task's features).

use std::time::Instant;

use crate::ddpg::{Ddpg, DdpgConfig, Engine};
use crate::dqn::{Dqn, DqnConfig};
use crate::rng::Rng;

/// Observation width of the textbook-sized benchmark figures.
pub const OBS_DIM: usize = 10;
/// DDPG action width used by the benchmarks.
pub const ACT_DIM: usize = 2;
/// DQN action count used by the benchmarks.
pub const NUM_ACTIONS: usize = 5;

/// A measured rate: per wall-clock second, and per second of this thread's on-CPU time (Linux
/// `/proc/thread-self/schedstat`; `None` elsewhere). On a shared, loaded machine the wall rate
/// understates what one free core does; the CPU-time rate does not.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rate {
    /// Per wall-clock second.
    pub wall: f64,
    /// Per second on a CPU.
    pub cpu: Option<f64>,
}

fn cpu_ns() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    s.split_whitespace().next()?.parse().ok()
}

fn time_updates(mut f: impl FnMut(), min_seconds: f64) -> Rate {
    // Warm up, then run until `min_seconds` have passed.
    for _ in 0..50 {
        f();
    }
    let t0 = Instant::now();
    let c0 = cpu_ns();
    let mut n = 0u64;
    loop {
        for _ in 0..50 {
            f();
        }
        n += 50;
        let dt = t0.elapsed().as_secs_f64();
        if dt >= min_seconds {
            let cpu = match (c0, cpu_ns()) {
                (Some(a), Some(b)) if b > a => Some(n as f64 / ((b - a) as f64 * 1e-9)),
                _ => None,
            };
            return Rate {
                wall: n as f64 / dt,
                cpu,
            };
        }
    }
}

/// DDPG gradient updates per second (critic + actor + both soft target updates, replay sampling
/// included).
pub fn ddpg_updates_per_s(
    engine: Engine,
    batch: usize,
    obs_dim: usize,
    hidden: &[usize],
    min_seconds: f64,
) -> Rate {
    let cfg = DdpgConfig {
        engine,
        batch_size: batch,
        hidden: hidden.to_vec(),
        ..Default::default()
    };
    let mut agent = match Ddpg::new(cfg, obs_dim, ACT_DIM, &[-1.0; ACT_DIM], &[1.0; ACT_DIM], 0) {
        Ok(a) => a,
        Err(_) => return Rate { wall: 0.0, cpu: None },
    };
    let mut rng = Rng::new(1);
    for _ in 0..10_000 {
        let o: Vec<f32> = (0..obs_dim).map(|_| rng.normal() as f32).collect();
        let o2: Vec<f32> = (0..obs_dim).map(|_| rng.normal() as f32).collect();
        let a: Vec<f32> = (0..ACT_DIM)
            .map(|_| rng.uniform_range(-1.0, 1.0) as f32)
            .collect();
        agent.observe(&o, &a, rng.normal() as f32, &o2, rng.uniform() < 0.01, 1.0);
    }
    time_updates(
        || {
            agent.update();
        },
        min_seconds,
    )
}

/// Double-DQN gradient updates per second (replay sampling included).
pub fn dqn_updates_per_s(
    engine: Engine,
    batch: usize,
    obs_dim: usize,
    hidden: &[usize],
    min_seconds: f64,
) -> Rate {
    let cfg = DqnConfig {
        engine,
        batch_size: batch,
        hidden: hidden.to_vec(),
        ..Default::default()
    };
    let mut agent = match Dqn::new(cfg, obs_dim, NUM_ACTIONS, 0) {
        Ok(a) => a,
        Err(_) => return Rate { wall: 0.0, cpu: None },
    };
    let mut rng = Rng::new(1);
    for _ in 0..10_000 {
        let o: Vec<f32> = (0..obs_dim).map(|_| rng.normal() as f32).collect();
        let o2: Vec<f32> = (0..obs_dim).map(|_| rng.normal() as f32).collect();
        agent.observe(
            &o,
            rng.below(NUM_ACTIONS) as u32,
            rng.normal() as f32,
            &o2,
            rng.uniform() < 0.01,
            1.0,
        );
    }
    time_updates(
        || {
            agent.update();
        },
        min_seconds,
    )
}

/// Single-sample and batched inference throughput of a plain MLP (`[obs, hidden.., out]`):
/// `(samples/s single, samples/s batched at 256)`.
pub fn mlp_inference_per_s(widths: &[usize], min_seconds: f64) -> (Rate, Rate) {
    let mut rng = Rng::new(2);
    let mlp = crate::Mlp::new_random(widths, crate::OutputActivation::Tanh, &mut rng);
    let x: Vec<f32> = (0..256 * widths[0]).map(|_| rng.normal() as f32).collect();
    let mut out = vec![0.0f32; 256 * widths[widths.len() - 1]];
    let mut k = 0usize;
    let single = time_updates(
        || {
            k = (k + 1) % 256;
            mlp.forward(&x[k * widths[0]..(k + 1) * widths[0]], &mut out);
            std::hint::black_box(&out);
        },
        min_seconds,
    );
    let mut batched = time_updates(
        || {
            mlp.forward_batch(&x, 256, &mut out);
            std::hint::black_box(&out);
        },
        min_seconds,
    );
    batched.wall *= 256.0;
    batched.cpu = batched.cpu.map(|c| c * 256.0);
    (single, batched)
}

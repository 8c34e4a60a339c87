//! Inference timing of the plain `f32` MLP ([`tamp_learners::Mlp`]) on the shapes the planner
//! runs: single-sample forward of an option actor (96-32-2, scaled tanh) and of the high-level
//! Q-net (96-32-8, identity), and a batch of 64 samples through 96-32-32-2 (the batch and
//! training paths share the affine kernel).
//!
//! A plain timing harness (no criterion, no extra dependency): `rounds` short rounds per case,
//! printing the median and the minimum ns per call; on a shared machine compare builds by
//! alternating whole runs, or use the minimum.
//!
//! `cargo bench -p tamp-learners --bench mlp [-- ROUNDS]`

use std::hint::black_box;
use std::time::Instant;

use tamp_learners::OutputActivation::{self, Identity, Tanh};
use tamp_learners::{Mlp, Rng};

fn net(widths: &[usize], output: OutputActivation) -> Mlp {
    let mut mlp = Mlp::new_random(widths, output, &mut Rng::new(7));
    let o = mlp.out_dim();
    let low: Vec<f32> = (0..o).map(|k| -1.0 - k as f32).collect();
    let high: Vec<f32> = (0..o).map(|k| 2.0 + k as f32).collect();
    mlp.set_bounds(&low, &high);
    mlp
}

/// Median and minimum ns per call of `f` over `rounds` rounds of `calls` calls.
fn time(rounds: usize, calls: usize, mut f: impl FnMut()) -> (f64, f64) {
    let mut per_call: Vec<f64> = (0..rounds)
        .map(|_| {
            let t = Instant::now();
            for _ in 0..calls {
                f();
            }
            t.elapsed().as_secs_f64() * 1e9 / calls as f64
        })
        .collect();
    per_call.sort_by(f64::total_cmp);
    (per_call[rounds / 2], per_call[0])
}

fn single(name: &str, widths: &[usize], output: OutputActivation, rounds: usize) {
    let mlp = net(widths, output);
    let (i, o) = (mlp.in_dim(), mlp.out_dim());
    let mut rng = Rng::new(99);
    let x: Vec<f32> = (0..64 * i).map(|_| rng.normal() as f32).collect();
    let mut out = vec![0.0f32; o];
    let mut k = 0;
    let (median, min) = time(rounds, 20_000, || {
        k = (k + 1) % 64;
        mlp.forward(black_box(&x[k * i..(k + 1) * i]), black_box(&mut out));
    });
    println!("{name}: median {median:.1} ns, min {min:.1} ns per forward");
}

fn batch(name: &str, widths: &[usize], output: OutputActivation, n: usize, rounds: usize) {
    let mlp = net(widths, output);
    let mut rng = Rng::new(98);
    let x: Vec<f32> = (0..n * mlp.in_dim()).map(|_| rng.normal() as f32).collect();
    let mut out = vec![0.0f32; n * mlp.out_dim()];
    let (median, min) = time(rounds, 500, || {
        mlp.forward_batch(black_box(&x), n, black_box(&mut out))
    });
    println!("{name}: median {median:.0} ns, min {min:.0} ns per batch of {n}");
}

fn main() {
    // `cargo bench` passes `--bench`; a bare number is the round count.
    let rounds = std::env::args()
        .skip(1)
        .find_map(|a| a.parse().ok())
        .unwrap_or(15)
        .max(1);
    single("forward 96-32-2 tanh", &[96, 32, 2], Tanh, rounds);
    single("forward 96-32-8 identity", &[96, 32, 8], Identity, rounds);
    batch(
        "forward_batch 96-32-32-2 tanh",
        &[96, 32, 32, 2],
        Tanh,
        64,
        rounds,
    );
}

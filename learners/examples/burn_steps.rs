//! `cargo run --release -p tamp-learners --example burn_steps`: the burn DDPG update measured
//! step by step (numbers recorded in `learners/PERF.md`). obs 10, action 2, hidden 32, batch 32.
//! Rates are per second of on-CPU time of the measuring thread (robust to a loaded machine).
use std::time::Instant;

use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::activation::tanh;
use burn::tensor::{Device, Tensor, TensorData};
use tamp_learners::burn_nets::{AdamSettings, BurnDdpg, BurnMlp, soft_update, train_device};
use tamp_learners::{Batch, Mlp, OutputActivation, Rng};

fn t2(v: &[f32], r: usize, c: usize, d: &Device) -> Tensor<2> {
    Tensor::from_data(TensorData::new(v.to_vec(), [r, c]), d)
}

/// Nanoseconds this thread has run on a CPU (Linux `schedstat`), so figures taken on a shared,
/// loaded machine can be compared; falls back to wall time.
fn cpu_ns() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    s.split_whitespace().next()?.parse().ok()
}

/// Updates per second of on-CPU time (wall time when schedstat is unavailable).
fn rate(mut f: impl FnMut(), secs: f64) -> f64 {
    for _ in 0..50 {
        f();
    }
    let t0 = Instant::now();
    let c0 = cpu_ns();
    let mut n = 0;
    while t0.elapsed().as_secs_f64() < secs {
        for _ in 0..50 {
            f();
        }
        n += 50;
    }
    match (c0, cpu_ns()) {
        (Some(a), Some(b)) if b > a => n as f64 / ((b - a) as f64 * 1e-9),
        _ => n as f64 / t0.elapsed().as_secs_f64(),
    }
}

fn main() {
    let (od, ad, n) = (10, 2, 32);
    let mut rng = Rng::new(0);
    let mut actor = Mlp::new_random(&[od, 32, ad], OutputActivation::Tanh, &mut rng);
    actor.set_bounds(&[-1.0; 2], &[1.0; 2]);
    let critic = Mlp::new_random(&[od + ad, 32, 1], OutputActivation::Identity, &mut rng);
    let mut v = |k: usize| (0..k).map(|_| rng.normal() as f32).collect::<Vec<_>>();
    let b = Batch {
        obs: v(n * od),
        act: v(n * ad),
        reward: v(n),
        next_obs: v(n * od),
        discount: vec![0.99; n],
    };
    let secs = 2.0;

    // Step 0: a straightforward port: every network on the autodiff device, TD target built with
    // autodiff tensors and detached, soft updates through autodiff tensors.
    let dev = train_device();
    let mut a = BurnMlp::from_mlp(&actor, &dev);
    let mut c = BurnMlp::from_mlp(&critic, &dev);
    let mut at = a.clone();
    let mut ct = c.clone();
    let mut ao = AdamConfig::new().with_epsilon(1e-8).init();
    let mut co = AdamConfig::new().with_epsilon(1e-8).init();
    let naive = rate(
        || {
            let s2 = t2(&b.next_obs, n, od, &dev);
            let a2 = tanh(at.forward(s2.clone()));
            let q2 = ct.forward(Tensor::cat(vec![s2, a2], 1));
            let y = (t2(&b.reward, n, 1, &dev) + t2(&b.discount, n, 1, &dev) * q2).detach();
            let s = t2(&b.obs, n, od, &dev);
            let q = c.forward(Tensor::cat(vec![s.clone(), t2(&b.act, n, ad, &dev)], 1));
            let l = (q - y).square().mean();
            let _ = l.clone().into_scalar::<f32>();
            let g = GradientsParams::from_grads(l.backward(), &c);
            c = co.step(1e-3, c.clone(), g);
            let l = -c
                .forward(Tensor::cat(vec![s.clone(), tanh(a.forward(s))], 1))
                .mean();
            let _ = l.clone().into_scalar::<f32>();
            let g = GradientsParams::from_grads(l.backward(), &a);
            a = ao.step(1e-3, a.clone(), g);
            // Soft update with autodiff tensors on both sides.
            at = BurnMlp {
                layers: at
                    .layers
                    .clone()
                    .into_iter()
                    .zip(&a.layers)
                    .map(|(t, s)| {
                        let w =
                            s.weight.val().detach().mul_scalar(1e-3) + t.weight.val().mul_scalar(1.0 - 1e-3);
                        let bb = s.bias.as_ref().unwrap().val().detach().mul_scalar(1e-3)
                            + t.bias.as_ref().unwrap().val().mul_scalar(1.0 - 1e-3);
                        burn::nn::Linear {
                            weight: burn::module::Param::from_tensor(w.detach()),
                            bias: Some(burn::module::Param::from_tensor(bb.detach())),
                        }
                    })
                    .collect(),
            };
            ct = soft_update(ct.valid(), &c, 1e-3).fork(&dev);
        },
        secs,
    );
    println!("step 0 (all autodiff):                        {naive:.0} updates/s");

    // Step 1: the library's path: targets and TD targets on the inner backend.
    let s = AdamSettings {
        lr: 1e-3,
        beta_1: 0.9,
        beta_2: 0.999,
        epsilon: 1e-8,
    };
    let mut lib = BurnDdpg::new(&actor, &critic, s, s);
    let r1 = rate(
        || {
            lib.update(&b, 1e-3);
        },
        secs,
    );
    println!("step 1 (targets + TD target on inner backend): {r1:.0} updates/s");

    // The fast engine on the same batch.
    let mut fast = tamp_learners::Ddpg::new(
        tamp_learners::DdpgConfig::default(),
        od,
        ad,
        &[-1.0; 2],
        &[1.0; 2],
        0,
    )
    .unwrap();
    let rf = rate(
        || {
            fast.update_on(&b);
        },
        secs,
    );
    println!("fast engine (hand-written exact gradients):    {rf:.0} updates/s");

    // Inference: burn forward of one sample vs the plain MLP.
    let inner = dev.clone().inner();
    let net = BurnMlp::from_mlp(&actor, &inner);
    let x = v(od);
    let burn_fwd = rate(
        || {
            let y = tanh(net.forward(t2(&x, 1, od, &inner)));
            std::hint::black_box(y.into_data());
        },
        1.0,
    );
    let mut out = [0.0f32; 2];
    let mlp_fwd = rate(
        || {
            actor.forward(&x, &mut out);
            std::hint::black_box(&out);
        },
        1.0,
    );
    println!(
        "inference one sample: burn {:.2} us, plain Mlp {:.3} us",
        1e6 / burn_fwd,
        1e6 / mlp_fwd
    );
}

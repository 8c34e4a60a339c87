//! The fast path against burn, the reference: forward passes, a DDPG update and a DQN update
//! from identical weights on identical batches.

use tamp_learners::burn_nets::{AdamSettings, BurnDdpg, BurnDqn, BurnMlp, train_device};
use tamp_learners::ddpg::{Ddpg, DdpgConfig, Engine};
use tamp_learners::dqn::{Dqn, DqnConfig};
use tamp_learners::{Batch, Mlp, OutputActivation, Rng};

use burn::tensor::activation::tanh;
use burn::tensor::{Tensor, TensorData};

fn max_diff(a: &Mlp, b: &Mlp) -> f32 {
    let mut m = 0.0f32;
    for (x, y) in a.layers.iter().zip(&b.layers) {
        for (p, q) in x.weight.iter().zip(&y.weight).chain(x.bias.iter().zip(&y.bias)) {
            m = m.max((p - q).abs());
        }
    }
    m
}

#[test]
fn exported_mlp_matches_burn_forward_within_1e5() {
    let device = train_device().inner();
    for widths in [vec![3usize, 32, 1], vec![7, 256, 64, 4]] {
        let net = BurnMlp::new(&widths, &device);
        let (lo, hi) = (
            vec![-2.0f32; widths[widths.len() - 1]],
            vec![3.0f32; widths[widths.len() - 1]],
        );
        let mlp = net.to_mlp(OutputActivation::Tanh, Some((&lo, &hi)));
        let n = 17;
        let mut rng = Rng::new(4);
        let x: Vec<f32> = (0..n * widths[0]).map(|_| 2.0 * rng.normal() as f32).collect();
        let xt = Tensor::<2>::from_data(TensorData::new(x.clone(), [n, widths[0]]), &device);
        let o = *widths.last().unwrap();
        let z = tanh(net.forward(xt));
        let want: Vec<f32> = z.into_data().try_to_vec::<f32>().unwrap();
        let mut got = vec![0.0; n * o];
        mlp.forward_batch(&x, n, &mut got);
        for (k, (w, g)) in want.iter().zip(&got).enumerate() {
            let w = 0.5 + 2.5 * w; // offset + scale * tanh
            assert!((w - g).abs() < 1e-5, "batch {k}: {w} vs {g}");
        }
        let mut one = vec![0.0; o];
        mlp.forward(&x[..widths[0]], &mut one);
        for j in 0..o {
            assert!((one[j] - got[j]).abs() < 1e-6);
        }
        // Round trip burn -> mlp -> burn.
        let back = BurnMlp::from_mlp(&mlp, &device).to_mlp(OutputActivation::Tanh, Some((&lo, &hi)));
        assert_eq!(back, mlp);
    }
}

fn batch(rng: &mut Rng, n: usize, od: usize, ad: usize, discrete: Option<usize>) -> Batch {
    let mut v = |k: usize| (0..k).map(|_| rng.normal() as f32).collect::<Vec<_>>();
    let obs = v(n * od);
    let next_obs = v(n * od);
    let reward = v(n);
    let act = match discrete {
        Some(na) => (0..n).map(|i| (i % na) as f32).collect(),
        None => v(n * ad).into_iter().map(|a| a.clamp(-2.0, 2.0)).collect(),
    };
    let discount = (0..n).map(|i| if i % 5 == 0 { 0.0 } else { 0.99 }).collect();
    Batch {
        obs,
        act,
        reward,
        next_obs,
        discount,
    }
}

#[test]
fn fast_ddpg_updates_match_burn() {
    fast_ddpg_updates_match_burn_with(0.0);
}

/// The pre-activation penalty's hand-written gradient against burn's autodiff of the same loss.
#[test]
fn fast_ddpg_updates_with_the_preactivation_penalty_match_burn() {
    fast_ddpg_updates_match_burn_with(0.5);
}

fn fast_ddpg_updates_match_burn_with(preactivation_l2: f32) {
    let (od, ad, n) = (3, 2, 32);
    // tau = 0.1 so that the target networks move visibly.
    let cfg = DdpgConfig {
        hidden: vec![16, 8],
        tau: 0.1,
        preactivation_l2,
        ..Default::default()
    };
    let mut fast = Ddpg::new(cfg.clone(), od, ad, &[-2.0, -1.0], &[2.0, 1.0], 11).unwrap();
    let s = |lr| AdamSettings {
        lr,
        beta_1: 0.9,
        beta_2: 0.999,
        epsilon: 1e-8,
    };
    let mut reference = BurnDdpg::new(
        &fast.actor_mlp(),
        &fast.critic_mlp(),
        s(cfg.actor_lr),
        s(cfg.critic_lr),
    )
    .with_preactivation_l2(preactivation_l2);
    let mut rng = Rng::new(3);
    for k in 0..5 {
        let b = batch(&mut rng, n, od, ad, None);
        let (c1, a1) = fast.update_on(&b);
        let (c2, a2) = reference.update(&b, cfg.tau);
        assert!(
            (c1 - c2).abs() < 1e-4 * (1.0 + c2.abs()),
            "update {k}: critic loss {c1} vs {c2}"
        );
        assert!(
            (a1 - a2).abs() < 1e-4 * (1.0 + a2.abs()),
            "update {k}: actor loss {a1} vs {a2}"
        );
        let da = max_diff(&fast.actor_mlp(), &reference.actor_mlp());
        let dc = max_diff(&fast.critic_mlp(), &reference.critic_mlp());
        assert!(
            da < 1e-5 && dc < 1e-5,
            "update {k}: actor diff {da}, critic diff {dc}"
        );
    }
    // The updates did move the weights (so the comparison is not vacuous).
    let fresh = Ddpg::new(cfg.clone(), od, ad, &[-2.0, -1.0], &[2.0, 1.0], 11).unwrap();
    assert!(max_diff(&fresh.actor_mlp(), &fast.actor_mlp()) > 1e-3);
    assert!(max_diff(&fresh.critic_mlp(), &fast.critic_mlp()) > 1e-3);
    // And the burn engine behind the same public API agrees too.
    let mut via_burn = Ddpg::new(
        DdpgConfig {
            engine: Engine::Burn,
            ..cfg.clone()
        },
        od,
        ad,
        &[-2.0, -1.0],
        &[2.0, 1.0],
        11,
    )
    .unwrap();
    let mut fast2 = Ddpg::new(cfg, od, ad, &[-2.0, -1.0], &[2.0, 1.0], 11).unwrap();
    let mut rng = Rng::new(8);
    for _ in 0..3 {
        let b = batch(&mut rng, n, od, ad, None);
        via_burn.update_on(&b);
        fast2.update_on(&b);
    }
    assert!(max_diff(&via_burn.actor_mlp(), &fast2.actor_mlp()) < 1e-5);
}

#[test]
fn fast_double_dqn_updates_match_burn() {
    let (od, na, n) = (4, 3, 32);
    let cfg = DqnConfig {
        hidden: vec![16],
        ..Default::default()
    };
    let mut fast = Dqn::new(cfg.clone(), od, na, 5).unwrap();
    let mut reference = BurnDqn::new(
        &fast.q_mlp(),
        AdamSettings {
            lr: cfg.lr,
            beta_1: 0.9,
            beta_2: 0.999,
            epsilon: 1e-8,
        },
    );
    let mut rng = Rng::new(2);
    for k in 0..6 {
        // Large rewards put some TD errors in the Huber loss's linear part.
        let mut b = batch(&mut rng, n, od, 1, Some(na));
        for r in &mut b.reward {
            *r *= 3.0;
        }
        let l1 = fast.update_on(&b);
        let l2 = reference.update(&b);
        assert!(
            (l1 - l2).abs() < 1e-4 * (1.0 + l2.abs()),
            "update {k}: {l1} vs {l2}"
        );
        let d = max_diff(&fast.q_mlp(), &reference.q_mlp());
        assert!(d < 1e-5, "update {k}: q diff {d}");
        if k == 2 {
            fast.hard_update_target();
            reference.hard_update();
        }
    }
    let fresh = Dqn::new(cfg, od, na, 5).unwrap();
    assert!(max_diff(&fresh.q_mlp(), &fast.q_mlp()) > 1e-3);
}

#[test]
fn burn_engine_networks_round_trip_through_burns_own_recorder() {
    use burn::module::Module;
    let (od, ad) = (3, 1);
    let cfg = DdpgConfig {
        hidden: vec![8],
        ..Default::default()
    };
    let agent = Ddpg::new(cfg.clone(), od, ad, &[-2.0], &[2.0], 4).unwrap();
    let s = AdamSettings {
        lr: 1e-3,
        beta_1: 0.9,
        beta_2: 0.999,
        epsilon: 1e-8,
    };
    let mut reference = BurnDdpg::new(&agent.actor_mlp(), &agent.critic_mlp(), s, s);
    let mut rng = Rng::new(1);
    reference.update(&batch(&mut rng, 8, od, ad, None), 0.1);
    let dir = std::env::temp_dir().join(format!("tamp-burn-rec-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    reference.save(&dir).unwrap();
    for f in [
        "actor.bpk",
        "critic.bpk",
        "actor_target.bpk",
        "critic_target.bpk",
        "actor_opt.bpk",
        "critic_opt.bpk",
    ] {
        assert!(dir.join(f).is_file(), "{f} missing");
    }
    let fresh = BurnMlp::new(&[od, 8, ad], &train_device());
    let loaded = fresh.try_load_file(dir.join("actor.bpk")).unwrap();
    let want = reference.actor_mlp();
    let got = loaded.to_mlp(OutputActivation::Tanh, Some((&[-2.0], &[2.0])));
    assert_eq!(got, want);
    let _ = std::fs::remove_dir_all(&dir);
}

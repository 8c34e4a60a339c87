//! The MLP's tests: gradients against numerical ones, every kernel and SIMD level against
//! a naive evaluation, bitwise.

use super::*;

fn loss(mlp: &Mlp, x: &[f32], n: usize, w: &[f32]) -> f64 {
    let mut out = vec![0.0; n * mlp.out_dim()];
    mlp.forward_batch(x, n, &mut out);
    out.iter().zip(w).map(|(a, b)| (*a as f64) * (*b as f64)).sum()
}

#[test]
fn backward_matches_numerical_gradients() {
    let mut rng = Rng::new(5);
    for output in [OutputActivation::Identity, OutputActivation::Tanh] {
        let mut mlp = Mlp::new_random(&[3, 7, 5, 2], output, &mut rng);
        mlp.set_bounds(&[-2.0, 0.0], &[2.0, 1.0]);
        let n = 4;
        let x: Vec<f32> = (0..n * 3).map(|_| rng.normal() as f32).collect();
        let w: Vec<f32> = (0..n * 2).map(|_| rng.normal() as f32).collect();
        let mut cache = Cache::default();
        let mut out = Vec::new();
        mlp.forward_train(&x, n, &mut cache, &mut out);
        let mut g = Grads::zeros_like(&mlp);
        let mut dx = vec![0.0; n * 3];
        mlp.backward(&mut cache, &w, &mut g, Some(&mut dx));
        let h = 1e-3f32;
        for l in 0..mlp.layers.len() {
            for k in 0..mlp.layers[l].weight.len() {
                let mut p = mlp.clone();
                p.layers[l].weight[k] += h;
                let mut m = mlp.clone();
                m.layers[l].weight[k] -= h;
                let num = (loss(&p, &x, n, &w) - loss(&m, &x, n, &w)) / (2.0 * h as f64);
                assert!(
                    (num - g.weight[l][k] as f64).abs() < 2e-2 * (1.0 + num.abs()),
                    "w{l}[{k}] {num} vs {}",
                    g.weight[l][k]
                );
            }
            for k in 0..mlp.layers[l].bias.len() {
                let mut p = mlp.clone();
                p.layers[l].bias[k] += h;
                let mut m = mlp.clone();
                m.layers[l].bias[k] -= h;
                let num = (loss(&p, &x, n, &w) - loss(&m, &x, n, &w)) / (2.0 * h as f64);
                assert!((num - g.bias[l][k] as f64).abs() < 2e-2 * (1.0 + num.abs()));
            }
        }
        for k in 0..x.len() {
            let mut xp = x.clone();
            xp[k] += h;
            let mut xm = x.clone();
            xm[k] -= h;
            let num = (loss(&mlp, &xp, n, &w) - loss(&mlp, &xm, n, &w)) / (2.0 * h as f64);
            assert!((num - dx[k] as f64).abs() < 2e-2 * (1.0 + num.abs()));
        }
    }
}

/// A pool of awkward values: normals, zeros of both signs, subnormals, tiny and large
/// magnitudes and small integers (exact cancellations, exact zeros at the ReLU).
fn awkward_pool(rng: &mut Rng, len: usize) -> Vec<f32> {
    (0..len)
        .map(|_| {
            let u = rng.uniform();
            let sign = if rng.uniform() < 0.5 { -1.0 } else { 1.0 };
            if u < 0.45 {
                rng.normal() as f32
            } else if u < 0.55 {
                0.0
            } else if u < 0.6 {
                -0.0
            } else if u < 0.7 {
                // Subnormal: a random mantissa under the smallest normal exponent.
                sign * f32::from_bits(1 + (rng.next_u64() % 0x7F_FFFF) as u32)
            } else if u < 0.75 {
                sign * f32::MIN_POSITIVE * (1.0 + 8.0 * rng.uniform() as f32)
            } else if u < 0.85 {
                (rng.normal() * 1e3) as f32
            } else {
                (rng.next_u64() % 5) as f32 - 2.0
            }
        })
        .collect()
}

/// The instruction sets this CPU can run, portable first.
fn isas() -> Vec<Isa> {
    #[allow(unused_mut)]
    let mut v = vec![Isa::Portable];
    #[cfg(target_arch = "x86_64")]
    {
        v.push(Isa::Sse2);
        if std::arch::is_x86_feature_detected!("avx2") {
            v.push(Isa::Avx2);
        }
    }
    v
}

/// `act(bias[j] + dot(W[j, :], x[b, :]))`, one row at a time.
#[allow(clippy::too_many_arguments)]
fn affine_reference(
    w: &[f32],
    bias: &[f32],
    i: usize,
    o: usize,
    x: &[f32],
    n: usize,
    relu: bool,
) -> Vec<f32> {
    let mut out = Vec::with_capacity(n * o);
    for b in 0..n {
        for j in 0..o {
            let v = bias[j] + dot(&w[j * i..(j + 1) * i], &x[b * i..(b + 1) * i]);
            out.push(if relu { v.max(0.0) } else { v });
        }
    }
    out
}

fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|v| v.to_bits()).collect()
}

#[test]
fn single_and_batch_forward_agree_with_a_naive_evaluation() {
    let mut rng = Rng::new(1);
    let mut mlp = Mlp::new_random(&[5, 9, 3], OutputActivation::Tanh, &mut rng);
    mlp.set_bounds(&[-1.0, -3.0, 0.0], &[1.0, 3.0, 2.0]);
    let x: Vec<f32> = (0..10).map(|_| rng.normal() as f32).collect();
    let mut batch = vec![0.0; 6];
    mlp.forward_batch(&x, 2, &mut batch);
    for s in 0..2 {
        let xs = &x[5 * s..5 * s + 5];
        let mut one = [0.0; 3];
        mlp.forward(xs, &mut one);
        let (l0, l1) = (&mlp.layers[0], &mlp.layers[1]);
        let h: Vec<f64> = (0..9)
            .map(|j| {
                (l0.bias[j] as f64
                    + (0..5)
                        .map(|k| l0.weight[j * 5 + k] as f64 * xs[k] as f64)
                        .sum::<f64>())
                .max(0.0)
            })
            .collect();
        for j in 0..3 {
            let z = l1.bias[j] as f64 + (0..9).map(|k| l1.weight[j * 9 + k] as f64 * h[k]).sum::<f64>();
            let y = mlp.out_offset[j] as f64 + mlp.out_scale[j] as f64 * z.tanh();
            assert!((y - one[j] as f64).abs() < 1e-5);
            assert!((y - batch[3 * s + j] as f64).abs() < 1e-5);
        }
    }

    // Bitwise: single, batch and a layer-by-layer evaluation with `dot`, for the shipped
    // shapes (actors 96-32-2 tanh, the Q-net 96-32-8), odd widths, and layers wider than
    // the 64 and 512 stack buffers.
    let shapes: [(&[usize], OutputActivation); 7] = [
        (&[96, 32, 2], OutputActivation::Tanh),
        (&[96, 32, 8], OutputActivation::Identity),
        (&[96, 32, 32, 2], OutputActivation::Tanh),
        (&[13, 70, 17, 1], OutputActivation::Tanh),
        (&[130, 40, 33, 9], OutputActivation::Identity),
        (&[7, 600, 5], OutputActivation::Tanh),
        (&[1, 3, 1], OutputActivation::Identity),
    ];
    for (widths, output) in shapes {
        let mut mlp = Mlp::new_random(widths, output, &mut rng);
        let o = mlp.out_dim();
        let lo: Vec<f32> = (0..o).map(|k| -1.0 - k as f32).collect();
        let hi: Vec<f32> = (0..o).map(|k| 0.5 + k as f32).collect();
        mlp.set_bounds(&lo, &hi);
        let (i, n) = (mlp.in_dim(), 5);
        let x: Vec<f32> = (0..n * i).map(|_| rng.normal() as f32).collect();
        let mut batch = vec![0.0; n * o];
        mlp.forward_batch(&x, n, &mut batch);
        for s in 0..n {
            let mut cur = x[s * i..(s + 1) * i].to_vec();
            for (l, layer) in mlp.layers.iter().enumerate() {
                let relu = l + 1 < mlp.layers.len();
                cur = affine_reference(
                    &layer.weight,
                    &layer.bias,
                    cur.len(),
                    layer.out_dim,
                    &cur,
                    1,
                    relu,
                );
            }
            mlp.finish(&mut cur);
            let mut one = vec![0.0; o];
            mlp.forward(&x[s * i..(s + 1) * i], &mut one);
            assert_eq!(bits(&one), bits(&cur), "{widths:?} sample {s}: forward");
            assert_eq!(
                bits(&batch[s * o..(s + 1) * o]),
                bits(&cur),
                "{widths:?} sample {s}: batch"
            );
        }
    }
}

#[test]
fn four_row_kernels_are_bitwise_equal_to_dot() {
    // Each row block kernel, lane by lane, against `dot` on the same row, for every width
    // 1..=130 (every tail length, with and without whole chunks), including blocks that
    // repeat their last row (how partial blocks are filled).
    let mut rng = Rng::new(3);
    let pool = awkward_pool(&mut rng, 1 << 14);
    for i in 1..=130 {
        let off = (rng.next_u64() % (pool.len() - 9 * i) as u64) as usize;
        let rows = &pool[off..off + 8 * i];
        let x = &pool[off + 8 * i..off + 9 * i];
        let row = |r: usize| &rows[r * i..(r + 1) * i];
        let want: Vec<u32> = (0..8).map(|r| dot(row(r), x).to_bits()).collect();
        assert_eq!(
            dot4(&rows[..4 * i], i, x).map(f32::to_bits)[..],
            want[..4],
            "portable, i = {i}"
        );
        #[cfg(target_arch = "x86_64")]
        {
            use std::arch::x86_64::*;
            for rows_used in 1..=8 {
                let p8: [*const f32; 8] = std::array::from_fn(|r| row(r.min(rows_used - 1)).as_ptr());
                let p4: [*const f32; 4] = std::array::from_fn(|r| p8[r]);
                let check = |got: &[f32], what: &str| {
                    for (r, g) in got.iter().enumerate() {
                        let want = want[r.min(rows_used - 1)];
                        assert_eq!(g.to_bits(), want, "{what}, i = {i}, {rows_used} rows, lane {r}");
                    }
                };
                let mut got = [0.0f32; 8];
                // SAFETY: every pointer and `x` hold `i` values; SSE2 is part of x86-64.
                unsafe { _mm_storeu_ps(got.as_mut_ptr(), simd::rows4_sse2(p4, x.as_ptr(), i)) };
                check(&got[..4], "sse2 rows4");
                if std::arch::is_x86_feature_detected!("avx2") {
                    // SAFETY: as above; AVX2 checked just above.
                    unsafe {
                        _mm_storeu_ps(got.as_mut_ptr(), simd::rows4_avx2(p4, x.as_ptr(), i));
                    }
                    check(&got[..4], "avx2 rows4");
                    // SAFETY: as above.
                    unsafe {
                        _mm256_storeu_ps(got.as_mut_ptr(), simd::rows8_avx2(p8, x.as_ptr(), i));
                    }
                    check(&got, "avx2 rows8");
                }
            }
        }
    }
}

#[test]
fn simd_dispatch_is_bitwise_identical_to_the_baseline_kernels() {
    // Whole layers on every instruction set against the row-by-row `dot` reference: every
    // in_dim 1..=130 and out_dim 1..=40 (every 8-, 4- and 1-row remainder), 1-3 samples,
    // with and without ReLU, awkward values (signed zeros, subnormals, cancellations).
    let mut rng = Rng::new(12);
    let pool = awkward_pool(&mut rng, 1 << 15);
    let isas = isas();
    for i in 1..=130 {
        for o in 1..=40 {
            let n = 1 + (i + o) % 3;
            let relu = (i + o) % 2 == 0;
            let mut take = |k: usize| {
                let off = (rng.next_u64() % (pool.len() - k) as u64) as usize;
                &pool[off..off + k]
            };
            let (w, b, x) = (take(o * i), take(o), take(n * i));
            let want = bits(&affine_reference(w, b, i, o, x, n, relu));
            for &isa in &isas {
                let mut got = vec![f32::NAN; n * o];
                affine_with(isa, w, b, i, o, x, n, &mut got, relu);
                assert_eq!(
                    bits(&got),
                    want,
                    "{isa:?}: i = {i}, o = {o}, n = {n}, relu = {relu}"
                );
            }
            let mut got = vec![f32::NAN; n * o];
            affine_k(w, b, i, o, x, n, &mut got, relu);
            assert_eq!(bits(&got), want, "dispatch: i = {i}, o = {o}, n = {n}");
        }
    }
    // Short inputs or outputs: whole samples only, the rest of `out` untouched.
    let (i, o) = (9, 5);
    let (w, b, x) = (&pool[..o * i], &pool[100..100 + o], &pool[200..200 + 2 * i + 3]);
    let want = bits(&affine_reference(w, b, i, o, x, 2, true));
    for &isa in &isas {
        let mut got = vec![7.0; 4 * o];
        affine_with(isa, w, b, i, o, x, 4, &mut got, true);
        assert_eq!(bits(&got[..2 * o]), want, "{isa:?}");
        assert!(got[2 * o..].iter().all(|v| *v == 7.0), "{isa:?}");
    }
}

#[test]
fn frozen_forward_is_bitwise_the_dense_forward() {
    // The zero-skipping first layer against `Mlp::forward` (itself held to `dot` above): the
    // shipped shapes and odd ones (tails, partial row groups, a layer past 32 rows), inputs
    // that are mostly zeros of both signs (as the planner's features are) mixed with awkward
    // values, NaN and infinities, and layers with a non-finite weight (which run dense).
    let mut rng = Rng::new(21);
    let pool = awkward_pool(&mut rng, 1 << 14);
    let shapes: [(&[usize], OutputActivation); 7] = [
        (&[96, 32, 2], OutputActivation::Tanh),
        (&[96, 32, 8], OutputActivation::Identity),
        (&[96, 256, 2], OutputActivation::Tanh),
        (&[13, 70, 17, 1], OutputActivation::Tanh),
        (&[263, 40, 9], OutputActivation::Identity),
        (&[7, 5, 3], OutputActivation::Tanh),
        (&[96, 2], OutputActivation::Tanh),
    ];
    for (widths, output) in shapes {
        for poison in [None, Some(f32::INFINITY), Some(f32::NAN)] {
            let mut mlp = Mlp::new_random(widths, output, &mut rng);
            if let Some(p) = poison {
                let w = &mut mlp.layers[0].weight;
                let k = (rng.next_u64() % w.len() as u64) as usize;
                w[k] = p;
            }
            let frozen = FrozenMlp::new(mlp.clone());
            let (i, o) = (mlp.in_dim(), mlp.out_dim());
            for sample in 0..200 {
                let zeros = [0.0, 0.5, 0.8, 0.95, 1.0][sample % 5];
                let x: Vec<f32> = (0..i)
                    .map(|_| {
                        let u = rng.uniform();
                        if u < zeros {
                            if rng.uniform() < 0.5 { 0.0 } else { -0.0 }
                        } else if u < zeros + 0.01 {
                            [f32::NAN, f32::INFINITY, f32::NEG_INFINITY][(rng.next_u64() % 3) as usize]
                        } else if rng.uniform() < 0.5 {
                            pool[(rng.next_u64() % pool.len() as u64) as usize]
                        } else {
                            rng.normal() as f32
                        }
                    })
                    .collect();
                let (mut want, mut got) = (vec![0.0; o], vec![f32::NAN; o]);
                mlp.forward(&x, &mut want);
                frozen.forward(&x, &mut got);
                assert_eq!(
                    bits(&got),
                    bits(&want),
                    "{widths:?}, poison {poison:?}, sample {sample}"
                );
            }
        }
    }
}

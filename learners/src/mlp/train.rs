//! The training-path kernels of [`super::Mlp`]: the batched affine forward of
//! [`super::Mlp::forward_train`], the two backward products and Adam's update.
//!
//! Every output is one sum taken in a fixed order, each term added with a fused multiply-add
//! (`f32::mul_add`, rounded once): the affine output `bias[j] + sum_c W[j, c] x[b, c]` over
//! columns `c` in order, the weight gradient over samples in order, the input gradient over rows
//! in order. A SIMD lane holds one output and never mixes with another, so the plain-Rust bodies
//! below give bitwise the same results whether they run as written (`mul_add` is exact
//! everywhere; without a hardware FMA it is a library call), or compiled again for AVX2 + FMA
//! (8 outputs per instruction) or AVX-512 (16): the dispatch picks the widest the CPU has, and
//! the tiling (a block of outputs kept in registers while the operands stream past) is free to
//! change without changing a bit. Tests check each kernel against a direct loop.
//!
//! Inference ([`super::Mlp::forward`], [`super::Mlp::forward_batch`]) has its own kernels, tuned
//! for one sample at a time; the two agree to rounding, not bitwise.

/// Samples per register tile of [`affine_body`] (the transposed input is padded to a multiple).
pub(super) const SAMPLE_TILE: usize = 16;

/// Runtime CPU dispatch: `$name` runs `$body` compiled for AVX-512 (F + VL) where the CPU has
/// it, else for AVX2 + FMA, else as plain Rust. The bodies are `#[inline(always)]`; bitwise the
/// same results on every path (see the module doc). No closures in the bodies: a closure is
/// compiled as its own function without the target features, and `mul_add` there becomes a
/// call to the software `fmaf` (a blocks-then-rest helper taking a closure made training about
/// 10x slower before it was reverted).
macro_rules! dispatch {
    ($name:ident, $body:ident, ($($a:ident: $t:ty),*)) => {
        dispatch!($name, $body, $body, $body, ($($a: $t),*));
    };
    // One body per level (the same function at different tile sizes).
    ($name:ident, $b512:path, $b2:path, $plain:path, ($($a:ident: $t:ty),*)) => {
        #[allow(clippy::too_many_arguments)]
        pub(super) fn $name($($a: $t),*) {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f,avx512vl,avx2,fma")]
                #[allow(clippy::too_many_arguments)]
                fn avx512($($a: $t),*) {
                    $b512($($a),*)
                }
                #[target_feature(enable = "avx2,fma")]
                #[allow(clippy::too_many_arguments)]
                fn avx2($($a: $t),*) {
                    $b2($($a),*)
                }
                match simd_level() {
                    // SAFETY: the CPU has AVX-512 F + VL, AVX2 and FMA (checked by `simd_level`).
                    Simd::Avx512 => return unsafe { avx512($($a),*) },
                    // SAFETY: the CPU has AVX2 and FMA (checked by `simd_level`).
                    Simd::Avx2 => return unsafe { avx2($($a),*) },
                    Simd::Plain => {}
                }
            }
            $plain($($a),*)
        }
    };
}

/// The widest instruction set the dispatch may use.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Simd {
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    Avx512,
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    Avx2,
    Plain,
}

/// What this CPU has, capped by [`force`] (tests run every path on one machine).
#[inline(always)]
pub(super) fn simd_level() -> Simd {
    #[cfg(target_arch = "x86_64")]
    {
        let cap = CAP.load(std::sync::atomic::Ordering::Relaxed);
        if cap >= 2
            && std::arch::is_x86_feature_detected!("avx512f")
            && std::arch::is_x86_feature_detected!("avx512vl")
            && std::arch::is_x86_feature_detected!("avx2")
            && std::arch::is_x86_feature_detected!("fma")
        {
            return Simd::Avx512;
        }
        if cap >= 1
            && std::arch::is_x86_feature_detected!("avx2")
            && std::arch::is_x86_feature_detected!("fma")
        {
            return Simd::Avx2;
        }
    }
    Simd::Plain
}

/// The highest [`Simd`] level the dispatch may pick: 2 = AVX-512, 1 = AVX2, 0 = plain.
static CAP: std::sync::atomic::AtomicU8 = std::sync::atomic::AtomicU8::new(2);

/// Caps the dispatch (for tests that compare the paths; process-wide).
#[cfg(test)]
pub(super) fn force(level: Simd) {
    let v = match level {
        Simd::Avx512 => 2,
        Simd::Avx2 => 1,
        Simd::Plain => 0,
    };
    CAP.store(v, std::sync::atomic::Ordering::Relaxed);
}

/// `xt [i, np] = transpose(x [n, i])`, samples `n..np` zero (`np` = `n` rounded up to
/// [`SAMPLE_TILE`]). Returns `np`.
pub(super) fn transpose_padded(x: &[f32], n: usize, i: usize, xt: &mut Vec<f32>) -> usize {
    let np = n.div_ceil(SAMPLE_TILE) * SAMPLE_TILE;
    xt.clear();
    xt.resize(i * np, 0.0);
    let x = &x[..n * i];
    // A block of samples at a time: each column of the block is one contiguous store.
    for (blk, rows) in x.chunks(SAMPLE_TILE * i).enumerate() {
        let b0 = blk * SAMPLE_TILE;
        let m = rows.len() / i;
        for (c, col) in xt.chunks_exact_mut(np).enumerate() {
            let col: &mut [f32; SAMPLE_TILE] = (&mut col[b0..b0 + SAMPLE_TILE]).try_into().expect("a block");
            for (t, row) in col[..m].iter_mut().zip(rows.chunks_exact(i)) {
                *t = row[c];
            }
        }
    }
    np
}

/// `out[b, j] = act(bias[j] + sum_c W[j, c] x[b, c])` for the `n` samples of `xt` (the input
/// transposed and padded, `[i, np]`, from [`transpose_padded`]); `out` is `[n, o]`, and `out_t`,
/// if not empty, receives the same transposed and padded (`[o, np]`: the next layer's `xt`;
/// padding samples hold `act(bias)`, which no output reads). `R` rows x [`SAMPLE_TILE`] samples
/// are held in registers: `R` independent accumulators must cover the multiply-add latency.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn affine_body<const R: usize>(
    w: &[f32],
    bias: &[f32],
    i: usize,
    o: usize,
    xt: &[f32],
    np: usize,
    n: usize,
    out: &mut [f32],
    out_t: &mut [f32],
    relu: bool,
) {
    let (w, bias, xt, out) = (&w[..o * i], &bias[..o], &xt[..i * np], &mut out[..n * o]);
    let mut j = 0;
    while j + R <= o {
        affine_rows::<R>(w, bias, i, o, j, xt, np, n, out, out_t, relu);
        j += R;
    }
    while j < o {
        affine_rows::<1>(w, bias, i, o, j, xt, np, n, out, out_t, relu);
        j += 1;
    }
}

/// Rows `j..j + R` of [`affine_body`].
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn affine_rows<const R: usize>(
    w: &[f32],
    bias: &[f32],
    i: usize,
    o: usize,
    j: usize,
    xt: &[f32],
    np: usize,
    n: usize,
    out: &mut [f32],
    out_t: &mut [f32],
    relu: bool,
) {
    const S: usize = SAMPLE_TILE;
    // The bounds the unchecked reads below rely on (checked once per call, not per operand:
    // a bounds check per multiply-add costs more than the multiply-add).
    assert!(
        w.len() >= (j + R) * i
            && bias.len() >= j + R
            && np.is_multiple_of(S)
            && n <= np
            && xt.len() >= i * np
    );
    let transposed = !out_t.is_empty();
    let (pw, px) = (w.as_ptr(), xt.as_ptr());
    let mut b = 0;
    while b < n {
        let mut acc: [[f32; S]; R] = std::array::from_fn(|r| [bias[j + r]; S]);
        for c in 0..i {
            // SAFETY: c < i and b + S <= np, so `c * np + b + S <= i * np <= xt.len()`.
            let xs: &[f32; S] = unsafe { &*(px.add(c * np + b) as *const [f32; S]) };
            for (r, a) in acc.iter_mut().enumerate() {
                // SAFETY: (j + r) * i + c < (j + R) * i <= w.len().
                let wv = unsafe { *pw.add((j + r) * i + c) };
                for (a, x) in a.iter_mut().zip(xs) {
                    *a = wv.mul_add(*x, *a);
                }
            }
        }
        if relu {
            for a in acc.iter_mut().flatten() {
                *a = a.max(0.0);
            }
        }
        if transposed {
            for (r, a) in acc.iter().enumerate() {
                out_t[(j + r) * np + b..(j + r) * np + b + S].copy_from_slice(a);
            }
        }
        for (k, ob) in out.chunks_exact_mut(o).skip(b).take(S).enumerate() {
            for (r, a) in acc.iter().enumerate() {
                ob[j + r] = a[k];
            }
        }
        b += S;
    }
}

// [`affine_body`] on the widest instruction set this CPU has (bitwise the same on each): on
// AVX-512 8 rows of 16 samples (8 zmm accumulators cover two FMA units x 4 cycles of latency),
// on AVX2 4 rows (8 ymm accumulators, leaving registers for the operands).
dispatch!(affine_k, affine_body::<8>, affine_body::<4>, affine_body::<4>, (w: &[f32], bias: &[f32], i: usize, o: usize, xt: &[f32], np: usize, n: usize, out: &mut [f32], out_t: &mut [f32], relu: bool));

/// `gw[j, :] = sum_b delta[b, j] x[b, :]` and `gb[j] = sum_b delta[b, j]` over the first `n`
/// samples (overwritten), each from `0.0` in sample order.
#[inline(always)]
fn grad_w_body(x: &[f32], delta: &[f32], i: usize, o: usize, n: usize, gw: &mut [f32], gb: &mut [f32]) {
    let (x, delta, gw) = (&x[..n * i], &delta[..n * o], &mut gw[..o * i]);
    for (j, gb) in gb[..o].iter_mut().enumerate() {
        let mut s = 0.0f32;
        for d in delta.chunks_exact(o) {
            s += d[j];
        }
        *gb = s;
    }
    let mut j = 0;
    while j + 4 <= o {
        grad_w_rows::<4>(x, delta, i, o, j, gw);
        j += 4;
    }
    while j < o {
        grad_w_rows::<1>(x, delta, i, o, j, gw);
        j += 1;
    }
}

/// Rows `j..j + R` of [`grad_w_body`]'s `gw`: `R` rows x 16 columns in registers, then 8, then
/// one column at a time (narrow inputs such as 10 observations still get a vector tile).
#[inline(always)]
fn grad_w_rows<const R: usize>(x: &[f32], delta: &[f32], i: usize, o: usize, j: usize, gw: &mut [f32]) {
    let mut c = 0;
    c = grad_w_tiles::<R, 16>(x, delta, i, o, j, c, gw);
    c = grad_w_tiles::<R, 8>(x, delta, i, o, j, c, gw);
    for r in 0..R {
        for c in c..i {
            let mut s = 0.0f32;
            for (xb, db) in x.chunks_exact(i).zip(delta.chunks_exact(o)) {
                s = db[j + r].mul_add(xb[c], s);
            }
            gw[(j + r) * i + c] = s;
        }
    }
}

/// Tiles of `R` rows x `C` columns of `gw` from column `c` while `C` columns remain; returns
/// the first column not done.
#[inline(always)]
fn grad_w_tiles<const R: usize, const C: usize>(
    x: &[f32],
    delta: &[f32],
    i: usize,
    o: usize,
    j: usize,
    mut c: usize,
    gw: &mut [f32],
) -> usize {
    while c + C <= i {
        let mut acc = [[0.0f32; C]; R];
        for (xb, db) in x.chunks_exact(i).zip(delta.chunks_exact(o)) {
            let xs: &[f32; C] = xb[c..c + C].try_into().expect("C columns");
            let ds: &[f32; R] = db[j..j + R].try_into().expect("R rows");
            for (a, d) in acc.iter_mut().zip(ds) {
                for (a, x) in a.iter_mut().zip(xs) {
                    *a = d.mul_add(*x, *a);
                }
            }
        }
        for (r, a) in acc.iter().enumerate() {
            gw[(j + r) * i + c..(j + r) * i + c + C].copy_from_slice(a);
        }
        c += C;
    }
    c
}

dispatch!(grad_w_k, grad_w_body, (x: &[f32], delta: &[f32], i: usize, o: usize, n: usize, gw: &mut [f32], gb: &mut [f32]));

/// `dx[b, c - c0] = sum_j delta[b, j] W[j, c]` for the columns `c` in `c0..c1` of the first `n`
/// samples (`dx` is `[n, c1 - c0]`, overwritten), each from `0.0` in row order.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn grad_x_body(w: &[f32], delta: &[f32], i: usize, o: usize, n: usize, c0: usize, c1: usize, dx: &mut [f32]) {
    let (w, delta) = (&w[..o * i], &delta[..n * o]);
    let dx = &mut dx[..n * (c1 - c0)];
    let mut b = 0;
    while b + 4 <= n {
        grad_x_samples::<4>(w, delta, i, o, b, c0, c1, dx);
        b += 4;
    }
    while b < n {
        grad_x_samples::<1>(w, delta, i, o, b, c0, c1, dx);
        b += 1;
    }
}

/// Samples `b..b + B` of [`grad_x_body`]'s `dx`: `B` samples x 16 columns in registers, then
/// 8, then one column at a time.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn grad_x_samples<const B: usize>(
    w: &[f32],
    delta: &[f32],
    i: usize,
    o: usize,
    b: usize,
    c0: usize,
    c1: usize,
    dx: &mut [f32],
) {
    let width = c1 - c0;
    let ds: [&[f32]; B] = std::array::from_fn(|s| &delta[(b + s) * o..(b + s + 1) * o]);
    let mut c = c0;
    c = grad_x_tiles::<B, 16>(w, &ds, i, b, c0, c, c1, dx);
    c = grad_x_tiles::<B, 8>(w, &ds, i, b, c0, c, c1, dx);
    for (s, d) in ds.iter().enumerate() {
        for c in c..c1 {
            let mut t = 0.0f32;
            for (dj, wj) in d.iter().zip(w.chunks_exact(i)) {
                t = dj.mul_add(wj[c], t);
            }
            dx[(b + s) * width + (c - c0)] = t;
        }
    }
}

/// Tiles of `B` samples x `C` columns of `dx` from column `c` while `C` columns remain before
/// `c1`; returns the first column not done.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn grad_x_tiles<const B: usize, const C: usize>(
    w: &[f32],
    ds: &[&[f32]; B],
    i: usize,
    b: usize,
    c0: usize,
    mut c: usize,
    c1: usize,
    dx: &mut [f32],
) -> usize {
    let width = c1 - c0;
    while c + C <= c1 {
        let mut acc = [[0.0f32; C]; B];
        for (j, wj) in w.chunks_exact(i).enumerate() {
            let ws: &[f32; C] = wj[c..c + C].try_into().expect("C columns");
            for (a, d) in acc.iter_mut().zip(ds) {
                let d = d[j];
                for (a, w) in a.iter_mut().zip(ws) {
                    *a = d.mul_add(*w, *a);
                }
            }
        }
        for (s, a) in acc.iter().enumerate() {
            let at = (b + s) * width + (c - c0);
            dx[at..at + C].copy_from_slice(a);
        }
        c += C;
    }
    c
}

dispatch!(grad_x_k, grad_x_body, (w: &[f32], delta: &[f32], i: usize, o: usize, n: usize, c0: usize, c1: usize, dx: &mut [f32]));

/// `p = 0` where the ReLU output `a` is not positive (branch-free select).
#[inline(always)]
fn relu_mask_body(p: &mut [f32], a: &[f32]) {
    for (p, a) in p.iter_mut().zip(a) {
        *p = if *a > 0.0 { *p } else { 0.0 };
    }
}

dispatch!(relu_mask_k, relu_mask_body, (p: &mut [f32], a: &[f32]));

/// Adam's update of one parameter slice (the rule: [`super::Adam::step`]). A moment whose
/// magnitude falls below `f32::MIN_POSITIVE` is stored as zero: weights whose gradient is
/// exactly zero for a while (a dead ReLU unit, a feature that is 0 in every sample) let `m`
/// decay geometrically through the subnormal range, and every x86 multiply, divide or square
/// root on a subnormal takes a microcode assist (~100+ cycles). Measured on an option job: 10-20%
/// of `m` subnormal at any time, Adam 37% of the training run's profile. What the flush drops
/// moves a parameter by less than `lr * 1e-38 / eps`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn adam_body(
    p: &mut [f32],
    g: &[f32],
    m: &mut [f32],
    v: &mut [f32],
    b1: f32,
    b2: f32,
    lr: f32,
    factor: f32,
    eps: f32,
) {
    let flush = |x: f32| if x.abs() < f32::MIN_POSITIVE { 0.0 } else { x };
    for (((p, g), m), v) in p.iter_mut().zip(g).zip(m.iter_mut()).zip(v.iter_mut()) {
        let mk = flush(*m * b1 + g * (1.0 - b1));
        let vk = flush(*v * b2 + g * g * (1.0 - b2));
        *m = mk;
        *v = vk;
        *p -= lr * (mk * factor / (vk.sqrt() + eps));
    }
}

dispatch!(adam_k, adam_body, (p: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32], b1: f32, b2: f32, lr: f32, factor: f32, eps: f32));

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    /// Values with exact zeros, negatives, and wide magnitudes (so rounding order matters).
    fn pool(rng: &mut Rng, len: usize) -> Vec<f32> {
        (0..len)
            .map(|k| match k % 7 {
                0 => 0.0,
                1 => (rng.normal() * 1e3) as f32,
                2 => (rng.normal() * 1e-3) as f32,
                _ => rng.normal() as f32,
            })
            .collect()
    }

    fn bits(v: &[f32]) -> Vec<u32> {
        v.iter().map(|x| x.to_bits()).collect()
    }

    /// Every dispatch level this CPU has.
    fn levels() -> Vec<Simd> {
        let mut v = vec![Simd::Plain];
        for l in [Simd::Avx2, Simd::Avx512] {
            force(l);
            if simd_level() == l {
                v.push(l);
            }
        }
        force(Simd::Avx512);
        v
    }

    // One test drives every level (the cap is process-wide, so the levels must not run in
    // parallel tests).
    #[test]
    fn training_kernels_equal_direct_sequential_sums_on_every_simd_level() {
        let mut rng = Rng::new(11);
        let shapes = [
            (1, 1, 1),
            (3, 5, 2),
            (98, 256, 32),
            (96, 32, 17),
            (256, 1, 32),
            (33, 2, 7),
            (16, 4, 16),
        ];
        for level in levels() {
            force(level);
            for &(i, o, n) in &shapes {
                let w = pool(&mut rng, o * i);
                let bias = pool(&mut rng, o);
                let x = pool(&mut rng, n * i);
                let delta = pool(&mut rng, n * o);
                // Affine.
                let mut xt = Vec::new();
                let np = transpose_padded(&x, n, i, &mut xt);
                for relu in [false, true] {
                    let mut out = vec![f32::NAN; n * o];
                    let mut out_t = vec![f32::NAN; o * np];
                    affine_k(&w, &bias, i, o, &xt, np, n, &mut out, &mut out_t, relu);
                    for b in 0..n {
                        for j in 0..o {
                            assert_eq!(out_t[j * np + b].to_bits(), out[b * o + j].to_bits(), "out_t");
                        }
                    }
                    let mut plain = vec![f32::NAN; n * o];
                    affine_k(&w, &bias, i, o, &xt, np, n, &mut plain, &mut [], relu);
                    assert_eq!(bits(&plain), bits(&out), "without out_t");
                    let want: Vec<f32> = (0..n * o)
                        .map(|k| {
                            let (b, j) = (k / o, k % o);
                            let mut s = bias[j];
                            for c in 0..i {
                                s = w[j * i + c].mul_add(x[b * i + c], s);
                            }
                            if relu { s.max(0.0) } else { s }
                        })
                        .collect();
                    assert_eq!(
                        bits(&out),
                        bits(&want),
                        "affine {i}x{o} n {n} relu {relu} {level:?}"
                    );
                }
                // Weight gradient.
                let (mut gw, mut gb) = (vec![f32::NAN; o * i], vec![f32::NAN; o]);
                grad_w_k(&x, &delta, i, o, n, &mut gw, &mut gb);
                for j in 0..o {
                    let mut sb = 0.0f32;
                    for b in 0..n {
                        sb += delta[b * o + j];
                    }
                    assert_eq!(gb[j].to_bits(), sb.to_bits(), "gb {level:?}");
                    for c in 0..i {
                        let mut s = 0.0f32;
                        for b in 0..n {
                            s = delta[b * o + j].mul_add(x[b * i + c], s);
                        }
                        assert_eq!(gw[j * i + c].to_bits(), s.to_bits(), "gw {i}x{o} n {n} {level:?}");
                    }
                }
                // Input gradient, all columns and a window.
                for (c0, c1) in [(0, i), (i / 3, i)] {
                    let mut dx = vec![f32::NAN; n * (c1 - c0)];
                    grad_x_k(&w, &delta, i, o, n, c0, c1, &mut dx);
                    for b in 0..n {
                        for c in c0..c1 {
                            let mut s = 0.0f32;
                            for j in 0..o {
                                s = delta[b * o + j].mul_add(w[j * i + c], s);
                            }
                            let got = dx[b * (c1 - c0) + c - c0];
                            assert_eq!(got.to_bits(), s.to_bits(), "dx {i}x{o} n {n} {level:?}");
                        }
                    }
                }
            }
            // Adam, against the rule written out (moments flushed below MIN_POSITIVE).
            let len = 37;
            let mut g = pool(&mut rng, len);
            let mut m: Vec<f32> = pool(&mut rng, len).iter().map(|v| v * 1e-3).collect();
            let mut v: Vec<f32> = pool(&mut rng, len).iter().map(|v| v * v).collect();
            // A zero gradient decays this moment from just above the subnormal range into it.
            (g[3], m[3]) = (0.0, 1.2e-38);
            let mut p = pool(&mut rng, len);
            let (b1, b2, lr, factor, eps) = (0.9f32, 0.999f32, 1e-3f32, 1.3f32, 1e-8f32);
            let (mut pw, mut mw, mut vw) = (p.clone(), m.clone(), v.clone());
            for k in 0..len {
                let mut mk = mw[k] * b1 + g[k] * (1.0 - b1);
                let mut vk = vw[k] * b2 + g[k] * g[k] * (1.0 - b2);
                if mk.abs() < f32::MIN_POSITIVE {
                    mk = 0.0;
                }
                if vk.abs() < f32::MIN_POSITIVE {
                    vk = 0.0;
                }
                mw[k] = mk;
                vw[k] = vk;
                pw[k] -= lr * (mk * factor / (vk.sqrt() + eps));
            }
            adam_k(&mut p, &g, &mut m, &mut v, b1, b2, lr, factor, eps);
            assert_eq!(m[3].to_bits(), 0, "a subnormal moment is stored as +0");
            assert_eq!(bits(&p), bits(&pw), "adam p {level:?}");
            assert_eq!(bits(&m), bits(&mw), "adam m {level:?}");
            assert_eq!(bits(&v), bits(&vw), "adam v {level:?}");
        }
        force(Simd::Avx512);
    }
}

//! A trained MLP frozen for inference: [`FrozenMlp::forward`] is bitwise [`Mlp::forward`],
//! with layers that skip the inputs that are exactly zero.
//!
//! The planner's feature vectors are mostly zeros (an absent neighbour is thirteen of them, a
//! false predicate one, a distance beyond the horizon one): over the paper-protocol search of
//! `tamp bench plan`, 73 of the 96 inputs of a learned option's actor were zero on average, 76
//! over a Learned / Learned evaluation, and a ReLU layer's outputs are zero wherever its
//! pre-activation is negative. The dense kernels spend most of a forward multiplying them.
//!
//! Why skipping is exact. Every kernel computes an output as `act(bias + ((s + P) + Q))`,
//! `P = (a0 + a4) + (a1 + a5)`, `Q = (a2 + a6) + (a3 + a7)`, where the accumulator `a_k` sums
//! `w[8m + k] * x[8m + k]` over the input's chunks `m` in order, starting from +0.0, and `s`
//! sums the `in % 8` tail the same way. With `w` finite, `w * (+-0)` is +-0, and adding +-0 to
//! an accumulator leaves it unchanged unless the accumulator is -0, which it never is: it
//! starts at +0, and under round-to-nearest a sum is -0 only when both terms are. So a zero
//! input's terms are no-ops, bit for bit, and each accumulator sums the remaining terms in the
//! same order. A net with a non-finite weight (where `inf * 0` is NaN) runs dense.
//!
//! The skipping kernel holds each layer transposed (`[in, rows]`, the outputs padded to a
//! multiple of eight), so one input's weights are contiguous: lane `r` of a register is output
//! row `r`, each of the eight accumulators `a_k` is a register per block of eight rows, and the
//! final sums run lane-wise.

#[cfg_attr(not(target_arch = "x86_64"), allow(unused_imports))]
use super::{Isa, Mlp, STACK_WIDTH};

/// The widest layer input the skipping kernel takes, in 8-input chunks: a lane's nonzero
/// chunks are the bits of a u32.
const MAX_CHUNKS: usize = 32;

/// One layer, transposed for the skipping kernel.
#[derive(Clone, Debug)]
struct Transposed {
    /// `[in_dim, rows]`: input `c`'s weights to every output row, the padding rows zero.
    weight_t: Vec<f32>,
    /// `[rows]`, the padding zero.
    bias: Vec<f32>,
    in_dim: usize,
    /// The output width rounded up to a multiple of 8.
    rows: usize,
    /// ReLU (a hidden layer) or linear (the output layer, before the output activation).
    relu: bool,
}

/// An [`Mlp`] prepared for fast inference; see the module docs.
#[derive(Clone, Debug)]
pub struct FrozenMlp {
    mlp: Mlp,
    /// Every layer transposed, input first; empty where the skipping kernel is not used.
    layers: Vec<Transposed>,
    /// The widest padded layer output.
    widest: usize,
}

impl FrozenMlp {
    /// Prepares `mlp`. The skipping kernel is used where it applies: every layer at most
    /// `8 * MAX_CHUNKS + 7` inputs and 512 outputs, each layer's input the previous one's
    /// output, every weight finite; elsewhere [`FrozenMlp::forward`] runs [`Mlp::forward`].
    pub fn new(mlp: Mlp) -> Self {
        let n = mlp.layers.len();
        let applies = n > 0
            && mlp.layers.iter().enumerate().all(|(l, layer)| {
                let (i, o) = (layer.in_dim, layer.out_dim);
                i > 0
                    && i / 8 <= MAX_CHUNKS
                    && o > 0
                    && o <= STACK_WIDTH
                    && (l == 0 || mlp.layers[l - 1].out_dim == i)
                    && layer.weight.len() == i * o
                    && layer.bias.len() == o
                    && layer.weight.iter().all(|w| w.is_finite())
            });
        let layers: Vec<Transposed> = if applies {
            mlp.layers
                .iter()
                .enumerate()
                .map(|(l, layer)| {
                    let (i, o) = (layer.in_dim, layer.out_dim);
                    let rows = o.div_ceil(8) * 8;
                    let mut weight_t = vec![0.0f32; i * rows];
                    for j in 0..o {
                        for c in 0..i {
                            weight_t[c * rows + j] = layer.weight[j * i + c];
                        }
                    }
                    let mut bias = layer.bias.clone();
                    bias.resize(rows, 0.0);
                    Transposed {
                        weight_t,
                        bias,
                        in_dim: i,
                        rows,
                        relu: l + 1 < n,
                    }
                })
                .collect()
        } else {
            Vec::new()
        };
        let widest = layers.iter().map(|t| t.rows).max().unwrap_or(0);
        Self { mlp, layers, widest }
    }

    /// The network itself.
    pub fn mlp(&self) -> &Mlp {
        &self.mlp
    }

    /// Input width.
    pub fn in_dim(&self) -> usize {
        self.mlp.in_dim()
    }

    /// Output width.
    pub fn out_dim(&self) -> usize {
        self.mlp.out_dim()
    }

    /// One sample, `x [in] -> out [out]`: bitwise [`Mlp::forward`].
    pub fn forward(&self, x: &[f32], out: &mut [f32]) {
        #[cfg(target_arch = "x86_64")]
        if !self.layers.is_empty() && Isa::detect() == Isa::Avx2 {
            // SAFETY: `detect` says `Avx2` only where the CPU has AVX2.
            return unsafe { self.forward_avx2(x, out) };
        }
        self.mlp.forward(x, out)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn forward_avx2(&self, x: &[f32], out: &mut [f32]) {
        // The shipped nets' layers fit the small buffers (no 2 KB memsets a call).
        if self.widest <= 64 {
            self.forward_stack::<64>(x, out);
        } else {
            self.forward_stack::<STACK_WIDTH>(x, out);
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[inline]
    fn forward_stack<const W: usize>(&self, x: &[f32], out: &mut [f32]) {
        let (mut bufa, mut bufb) = ([0.0f32; W], [0.0f32; W]);
        let (mut cur, mut nxt) = (&mut bufa, &mut bufb);
        let first = &self.layers[0];
        // SAFETY: `new` built every layer as `[in_dim, rows]` weights and `[rows]` biases with
        // `rows` a multiple of 8 and at most W, `in_dim / 8 <= MAX_CHUNKS`; `x` holds the first
        // layer's inputs (checked by the slice), a buffer the previous layer's `rows`.
        unsafe { layer_avx2(first, &x[..first.in_dim], &mut cur[..]) };
        for t in &self.layers[1..] {
            // SAFETY: as above; layer l's `in_dim` is layer l - 1's output width.
            unsafe { layer_avx2(t, &cur[..t.in_dim], &mut nxt[..]) };
            std::mem::swap(&mut cur, &mut nxt);
        }
        let o = self.mlp.out_dim();
        out[..o].copy_from_slice(&cur[..o]);
        self.mlp.finish(&mut out[..o]);
    }
}

/// Layer `t` on `x`: `y[j] = act(bias[j] + dot(W[j, :], x))` for every padded row `j < rows`,
/// the terms of zero inputs skipped (module docs).
///
/// # Safety
/// `t.weight_t` holds `t.in_dim * t.rows` and `t.bias` `t.rows` values, `t.rows` a multiple of
/// 8; `x` holds at least `t.in_dim`, `y` at least `t.rows`; `t.in_dim / 8 <= MAX_CHUNKS`; the
/// CPU has AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn layer_avx2(t: &Transposed, x: &[f32], y: &mut [f32]) {
    use std::arch::x86_64::*;
    let (i, rows) = (t.in_dim, t.rows);
    debug_assert!(rows.is_multiple_of(8) && t.weight_t.len() >= i * rows && t.bias.len() >= rows);
    debug_assert!(x.len() >= i && y.len() >= rows && i / 8 <= MAX_CHUNKS);
    let body = i - i % 8;
    // Lane k of `nonzero`: bit m set where input 8m + k is not zero (NaN compares unequal to
    // zero and is kept; -0 is skipped like +0). Built with vector ORs, one per chunk, instead
    // of per-lane counters, whose load-increment-store chains cost more than the skipped work.
    let zero = _mm256_setzero_ps();
    let mut nonzero = _mm256_setzero_si256();
    let mut bit = _mm256_set1_epi32(1);
    for m in 0..body / 8 {
        // SAFETY: 8m + 8 <= body <= i.
        let v = unsafe { _mm256_loadu_ps(x.as_ptr().add(8 * m)) };
        let ne = _mm256_castps_si256(_mm256_cmp_ps::<_CMP_NEQ_UQ>(v, zero));
        nonzero = _mm256_or_si256(nonzero, _mm256_and_si256(ne, bit));
        bit = _mm256_slli_epi32::<1>(bit);
    }
    let mut chunks = [0u32; 8];
    // SAFETY: `chunks` holds eight u32.
    unsafe { _mm256_storeu_si256(chunks.as_mut_ptr().cast(), nonzero) };
    // Groups of four 8-row blocks, then the rest (one to three blocks).
    let blocks = rows / 8;
    let mut b = 0;
    // SAFETY (every call): rows 8b .. 8b + 8B exist; the rest is the caller's.
    while b + 4 <= blocks {
        unsafe { rows_avx2::<4>(t, &chunks, x, y, 8 * b) };
        b += 4;
    }
    match blocks - b {
        3 => unsafe { rows_avx2::<3>(t, &chunks, x, y, 8 * b) },
        2 => unsafe { rows_avx2::<2>(t, &chunks, x, y, 8 * b) },
        1 => unsafe { rows_avx2::<1>(t, &chunks, x, y, 8 * b) },
        _ => {}
    }
}

/// Rows `g .. g + 8B` of [`layer_avx2`], `B` registers per accumulator.
///
/// # Safety
/// As [`layer_avx2`], and `g + 8B <= t.rows`; `chunks[k]` names chunks below `t.in_dim / 8`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn rows_avx2<const B: usize>(t: &Transposed, chunks: &[u32; 8], x: &[f32], y: &mut [f32], g: usize) {
    use std::arch::x86_64::*;
    let (i, rows) = (t.in_dim, t.rows);
    let body = i - i % 8;
    let zero = _mm256_setzero_ps();
    let px = x.as_ptr();
    // SAFETY: g < rows.
    let pg = unsafe { t.weight_t.as_ptr().add(g) };
    // Accumulators a_k (one row per lane, B registers), folded into P and Q as soon as both
    // terms of a sum exist: no array of all eight to clear and spill. Plain calls, no
    // closure: one compiled out of line would lose AVX2.
    // SAFETY (each call): the caller's.
    let (t0, t4) = unsafe {
        (
            lane_terms::<B>(chunks[0], 0, px, pg, rows),
            lane_terms::<B>(chunks[4], 4, px, pg, rows),
        )
    };
    let mut p = [zero; B];
    for r in 0..B {
        p[r] = _mm256_add_ps(t0[r], t4[r]);
    }
    let (t1, t5) = unsafe {
        (
            lane_terms::<B>(chunks[1], 1, px, pg, rows),
            lane_terms::<B>(chunks[5], 5, px, pg, rows),
        )
    };
    for r in 0..B {
        p[r] = _mm256_add_ps(p[r], _mm256_add_ps(t1[r], t5[r]));
    }
    let (t2, t6) = unsafe {
        (
            lane_terms::<B>(chunks[2], 2, px, pg, rows),
            lane_terms::<B>(chunks[6], 6, px, pg, rows),
        )
    };
    let mut q = [zero; B];
    for r in 0..B {
        q[r] = _mm256_add_ps(t2[r], t6[r]);
    }
    let (t3, t7) = unsafe {
        (
            lane_terms::<B>(chunks[3], 3, px, pg, rows),
            lane_terms::<B>(chunks[7], 7, px, pg, rows),
        )
    };
    for r in 0..B {
        q[r] = _mm256_add_ps(q[r], _mm256_add_ps(t3[r], t7[r]));
    }
    // The tail s, from +0 over inputs body..i in order, as the dense kernels sum it.
    let mut tail = [zero; B];
    for c in body..i {
        // SAFETY: c < i; row c of the weights holds `rows >= g + 8B` values.
        unsafe {
            let xv = _mm256_set1_ps(*px.add(c));
            let w = pg.add(c * rows);
            for (r, s) in tail.iter_mut().enumerate() {
                *s = _mm256_add_ps(*s, _mm256_mul_ps(_mm256_loadu_ps(w.add(8 * r)), xv));
            }
        }
    }
    for r in 0..B {
        let d = _mm256_add_ps(_mm256_add_ps(tail[r], p[r]), q[r]);
        // SAFETY: g + 8r + 8 <= rows.
        unsafe {
            let v = _mm256_add_ps(_mm256_loadu_ps(t.bias.as_ptr().add(g + 8 * r)), d);
            let v = if t.relu { _mm256_max_ps(v, zero) } else { v };
            _mm256_storeu_ps(y.as_mut_ptr().add(g + 8 * r), v);
        }
    }
}

/// Accumulator `a_k` for `B` 8-row blocks: the sum of `w[c, ..8B] * x[c]` over the inputs
/// `c = 8m + k`, `m` the set bits of `chunks` in ascending order, from +0, each product
/// rounded and then added (never fused), as the dense kernels sum it.
///
/// # Safety
/// Every `8m + k` is an index of `x`, and `w + (8m + k) * rows` points at `8B` readable values;
/// the CPU has AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn lane_terms<const B: usize>(
    chunks: u32,
    k: usize,
    x: *const f32,
    w: *const f32,
    rows: usize,
) -> [std::arch::x86_64::__m256; B] {
    use std::arch::x86_64::*;
    let mut a = [_mm256_setzero_ps(); B];
    let mut left = chunks;
    while left != 0 {
        let c = 8 * left.trailing_zeros() as usize + k;
        left &= left - 1;
        // SAFETY: the caller's.
        unsafe {
            let xv = _mm256_set1_ps(*x.add(c));
            let wc = w.add(c * rows);
            for (r, a) in a.iter_mut().enumerate() {
                *a = _mm256_add_ps(*a, _mm256_mul_ps(_mm256_loadu_ps(wc.add(8 * r)), xv));
            }
        }
    }
    a
}

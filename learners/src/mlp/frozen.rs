//! A trained MLP frozen for inference: [`FrozenMlp::forward`] is bitwise [`Mlp::forward`],
//! with a first layer that skips the inputs that are exactly zero.
//!
//! The planner's feature vectors are mostly zeros (an absent neighbour is thirteen of them, a
//! false predicate one, a distance beyond the horizon one): over the paper-protocol search of
//! `tamp bench plan`, 73 of the 96 inputs of a learned option's actor were zero on average, 76
//! over a Learned / Learned evaluation. The dense first layer spends nearly all of the
//! forward's time multiplying them.
//!
//! Why skipping is exact. Every kernel computes an output as `act(bias + ((s + P) + Q))`,
//! `P = (a0 + a4) + (a1 + a5)`, `Q = (a2 + a6) + (a3 + a7)`, where the accumulator `a_k` sums
//! `w[8m + k] * x[8m + k]` over the input's chunks `m` in order, starting from +0.0, and `s`
//! sums the `in % 8` tail the same way. With `w` finite, `w * (+-0)` is +-0, and adding +-0 to
//! an accumulator leaves it unchanged unless the accumulator is -0, which it never is: it
//! starts at +0, and under round-to-nearest a sum is -0 only when both terms are. So a zero
//! input's terms are no-ops, bit for bit, and each accumulator sums the remaining terms in the
//! same order. A first layer with a non-finite weight (where `inf * 0` is NaN) runs dense.
//!
//! Measured on 200,000 feature vectors recorded from a Learned / Learned evaluation (four
//! shipped actors, the best of four alternated runs of five passes, one core): 106-112 ns a
//! forward against 146-155 ns dense, 0.72x. Two variants were slower on the same vectors and
//! not kept: every layer skipping (127-142 ns: the hidden layer's 32 inputs, about half of
//! them ReLU zeros, are faster dense), and padding the eight accumulator lanes to one trip
//! count with no-op terms to spare branch mispredictions (133-141 ns: the padding terms cost
//! more than the mispredictions).
//!
//! The skipping kernel holds the first layer transposed (`[in, rows]`), so one input's weights
//! are contiguous: lane `r` of a register is output row `r`, each of the eight accumulators
//! `a_k` is a register per block of eight rows, and the final sums run lane-wise.

#[cfg_attr(not(target_arch = "x86_64"), allow(unused_imports))]
use super::{Isa, Mlp, STACK_WIDTH};

/// The widest first-layer input the skipping kernel takes, in 8-input chunks: a lane's
/// nonzero chunks are the bits of a u32.
const MAX_CHUNKS: usize = 32;

/// Output rows are handled in groups of four 8-row blocks (four registers per accumulator).
const GROUP: usize = 32;

/// An [`Mlp`] prepared for fast inference; see the module docs.
#[derive(Clone, Debug)]
pub struct FrozenMlp {
    mlp: Mlp,
    /// The first layer's weights transposed, `[in, rows]`, `rows` its output width rounded up
    /// to [`GROUP`], the padding zero; empty where the skipping kernel is not used.
    weight_t: Vec<f32>,
    /// The first layer's bias padded to `rows`.
    bias: Vec<f32>,
    rows: usize,
    /// The widest output of the layers after the first.
    rest_max: usize,
}

impl FrozenMlp {
    /// Prepares `mlp`. The skipping kernel is used where it applies: a hidden first layer
    /// (ReLU, so at least two layers) whose output is the second layer's input, 1 to
    /// `8 * MAX_CHUNKS + 7` inputs, every layer at most 512 wide, every first-layer weight
    /// finite; elsewhere [`FrozenMlp::forward`] runs [`Mlp::forward`].
    pub fn new(mlp: Mlp) -> Self {
        let mut frozen = Self {
            weight_t: Vec::new(),
            bias: Vec::new(),
            rows: 0,
            rest_max: mlp.max_width(1),
            mlp,
        };
        let Some(first) = frozen.mlp.layers.first() else {
            return frozen;
        };
        let (i, o) = (first.in_dim, first.out_dim);
        let applies = frozen.mlp.layers.len() >= 2
            && frozen.mlp.layers[1].in_dim == o
            && i > 0
            && i / 8 <= MAX_CHUNKS
            && o > 0
            && o <= STACK_WIDTH
            && frozen.rest_max <= STACK_WIDTH
            && first.weight.len() == i * o
            && first.bias.len() == o
            && first.weight.iter().all(|w| w.is_finite());
        if applies {
            let rows = o.div_ceil(GROUP) * GROUP;
            let mut wt = vec![0.0f32; i * rows];
            for j in 0..o {
                for c in 0..i {
                    wt[c * rows + j] = first.weight[j * i + c];
                }
            }
            let mut bias = first.bias.clone();
            bias.resize(rows, 0.0);
            frozen.weight_t = wt;
            frozen.bias = bias;
            frozen.rows = rows;
        }
        frozen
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
        if self.rows > 0 && Isa::detect() == Isa::Avx2 {
            // SAFETY: `detect` says `Avx2` only where the CPU has AVX2.
            return unsafe { self.forward_avx2(x, out) };
        }
        self.mlp.forward(x, out)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn forward_avx2(&self, x: &[f32], out: &mut [f32]) {
        let first = &self.mlp.layers[0];
        let (i, o) = (first.in_dim, first.out_dim);
        let x = &x[..i];
        // The shipped nets' 32 hidden units fit the small buffer (no 2 KB memset a call).
        if self.rows <= 64 {
            let mut hidden = [0.0f32; 64];
            // SAFETY: `new` built `weight_t` as `[i, rows]` and `bias` as `[rows]`, `rows` a
            // multiple of GROUP and at most the buffer; `x` holds `i` values; AVX2 is here.
            unsafe { first_layer_avx2(&self.weight_t, &self.bias, i, self.rows, x, &mut hidden) };
            self.mlp
                .forward_from(Isa::Avx2, 1, &hidden[..o], out, self.rest_max);
        } else {
            let mut hidden = [0.0f32; STACK_WIDTH];
            // SAFETY: as above, `rows <= STACK_WIDTH`.
            unsafe { first_layer_avx2(&self.weight_t, &self.bias, i, self.rows, x, &mut hidden) };
            self.mlp
                .forward_from(Isa::Avx2, 1, &hidden[..o], out, self.rest_max);
        }
    }
}

/// The first layer with ReLU, `hidden[j] = max(bias[j] + dot(W[j, :], x), 0)` for every padded
/// row `j < rows`, the terms of zero inputs skipped (module docs).
///
/// # Safety
/// `wt` holds `i * rows` and `bias` `rows` values, `x` at least `i`, `hidden` at least `rows`;
/// `rows` is a multiple of [`GROUP`]; `i / 8 <= MAX_CHUNKS`; the CPU has AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn first_layer_avx2(wt: &[f32], bias: &[f32], i: usize, rows: usize, x: &[f32], hidden: &mut [f32]) {
    use std::arch::x86_64::*;
    debug_assert!(rows.is_multiple_of(GROUP) && wt.len() >= i * rows && bias.len() >= rows);
    debug_assert!(x.len() >= i && hidden.len() >= rows && i / 8 <= MAX_CHUNKS);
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
    let (pw, px) = (wt.as_ptr(), x.as_ptr());
    for g in (0..rows).step_by(GROUP) {
        // P and Q of rows g .. g + 32, one row per lane. Plain calls, no closure: one
        // compiled out of line would lose AVX2.
        // SAFETY (each call): `chunks[k]` names chunks below body / 8; rows of `wt` hold
        // `rows >= g + GROUP` values.
        let pg = unsafe { pw.add(g) };
        let p = unsafe { pair_sums(&chunks, 0, px, pg, rows) };
        let q = unsafe { pair_sums(&chunks, 2, px, pg, rows) };
        // The tail s, from +0 over inputs body..i in order, as the dense kernels sum it.
        let mut tail = [zero; 4];
        for c in body..i {
            // SAFETY: as above, c < i.
            unsafe {
                let xv = _mm256_set1_ps(*px.add(c));
                let w = pw.add(c * rows + g);
                for (b, s) in tail.iter_mut().enumerate() {
                    *s = _mm256_add_ps(*s, _mm256_mul_ps(_mm256_loadu_ps(w.add(8 * b)), xv));
                }
            }
        }
        for b in 0..4 {
            let d = _mm256_add_ps(_mm256_add_ps(tail[b], p[b]), q[b]);
            // SAFETY: g + 8b + 8 <= rows.
            unsafe {
                let v = _mm256_add_ps(_mm256_loadu_ps(bias.as_ptr().add(g + 8 * b)), d);
                _mm256_storeu_ps(hidden.as_mut_ptr().add(g + 8 * b), _mm256_max_ps(v, zero));
            }
        }
    }
}

/// `(a_j + a_{j+4}) + (a_{j+1} + a_{j+5})` for four 8-row blocks: P for `j = 0`, Q for
/// `j = 2`. Each accumulator is folded in as soon as both terms of its sum exist, so no array
/// of all eight is cleared and spilled.
///
/// # Safety
/// As [`lane_terms`], for lanes `j`, `j + 1`, `j + 4` and `j + 5`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn pair_sums(
    chunks: &[u32; 8],
    j: usize,
    x: *const f32,
    w: *const f32,
    rows: usize,
) -> [std::arch::x86_64::__m256; 4] {
    use std::arch::x86_64::*;
    // SAFETY: the caller's.
    let (a, b) = unsafe {
        (
            lane_terms(chunks[j], j, x, w, rows),
            lane_terms(chunks[j + 4], j + 4, x, w, rows),
        )
    };
    let mut s = [_mm256_setzero_ps(); 4];
    for r in 0..4 {
        s[r] = _mm256_add_ps(a[r], b[r]);
    }
    // SAFETY: the caller's.
    let (a, b) = unsafe {
        (
            lane_terms(chunks[j + 1], j + 1, x, w, rows),
            lane_terms(chunks[j + 5], j + 5, x, w, rows),
        )
    };
    for r in 0..4 {
        s[r] = _mm256_add_ps(s[r], _mm256_add_ps(a[r], b[r]));
    }
    s
}

/// Accumulator `a_k` for four 8-row blocks: the sum of `w[c, ..32] * x[c]` over the inputs
/// `c = 8m + k`, `m` the set bits of `chunks` in ascending order, from +0, each product
/// rounded and then added (never fused), as the dense kernels sum it.
///
/// # Safety
/// Every `8m + k` is an index of `x`, and `w + (8m + k) * rows` points at 32 readable values;
/// the CPU has AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn lane_terms(
    chunks: u32,
    k: usize,
    x: *const f32,
    w: *const f32,
    rows: usize,
) -> [std::arch::x86_64::__m256; 4] {
    use std::arch::x86_64::*;
    let mut a = [_mm256_setzero_ps(); 4];
    let mut left = chunks;
    while left != 0 {
        let c = 8 * left.trailing_zeros() as usize + k;
        left &= left - 1;
        // SAFETY: the caller's.
        unsafe {
            let xv = _mm256_set1_ps(*x.add(c));
            let wc = w.add(c * rows);
            for (b, a) in a.iter_mut().enumerate() {
                *a = _mm256_add_ps(*a, _mm256_mul_ps(_mm256_loadu_ps(wc.add(8 * b)), xv));
            }
        }
    }
    a
}

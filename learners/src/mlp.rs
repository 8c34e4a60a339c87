//! The plain `f32` MLP: fast inference for the simulator and planner, and the exact-gradient
//! training path (hand-written backprop + Adam) for small networks. The inference kernels are
//! here; the training kernels (fused multiply-adds, register tiles over the batch) in `mlp/train.rs`.
//!
//! Layout follows PyTorch: layer `l` has `weight [out, in]` row-major and `bias [out]`; hidden
//! layers use ReLU; the output is either linear (Q-networks) or `offset + scale * tanh(z)`
//! (actors, scaled to the action bounds). The burn networks in [`crate::burn_nets`] are the
//! reference: tests check forward passes, gradients and whole Adam updates against them.

use serde::{Deserialize, Serialize};

use crate::rng::Rng;

mod train;

/// How the last layer's pre-activation becomes the output.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OutputActivation {
    /// `y = z` (Q-values).
    Identity,
    /// `y = offset + scale * tanh(z)` (bounded actions).
    Tanh,
}

/// One affine layer in PyTorch layout.
#[derive(Clone, Debug, PartialEq)]
pub struct Layer {
    /// Input width.
    pub in_dim: usize,
    /// Output width.
    pub out_dim: usize,
    /// `[out_dim, in_dim]`, row-major.
    pub weight: Vec<f32>,
    /// `[out_dim]`.
    pub bias: Vec<f32>,
}

/// A ReLU MLP with an optional scaled-tanh output.
#[derive(Clone, Debug, PartialEq)]
pub struct Mlp {
    /// Affine layers, input first.
    pub layers: Vec<Layer>,
    /// Output activation.
    pub output: OutputActivation,
    /// Per-output scale applied after `tanh` (ignored for [`OutputActivation::Identity`]).
    pub out_scale: Vec<f32>,
    /// Per-output offset applied after `tanh` (ignored for [`OutputActivation::Identity`]).
    pub out_offset: Vec<f32>,
}

/// The widest layer [`Mlp::forward`] evaluates on the stack; wider ones allocate.
const STACK_WIDTH: usize = 512;

impl Mlp {
    /// Widths `[in, hidden..., out]`, weights and biases `U(-1/sqrt(in), 1/sqrt(in))` like
    /// PyTorch's and burn's `Linear` defaults, drawn from `rng`.
    pub fn new_random(widths: &[usize], output: OutputActivation, rng: &mut Rng) -> Self {
        let layers = widths
            .windows(2)
            .map(|w| {
                let (i, o) = (w[0], w[1]);
                let k = 1.0 / (i as f64).sqrt();
                let weight = (0..i * o).map(|_| rng.uniform_range(-k, k) as f32).collect();
                let bias = (0..o).map(|_| rng.uniform_range(-k, k) as f32).collect();
                Layer {
                    in_dim: i,
                    out_dim: o,
                    weight,
                    bias,
                }
            })
            .collect();
        let out = *widths.last().unwrap_or(&0);
        Self {
            layers,
            output,
            out_scale: vec![1.0; out],
            out_offset: vec![0.0; out],
        }
    }

    /// Set the tanh output's affine map so that outputs span `[low, high]`.
    pub fn set_bounds(&mut self, low: &[f32], high: &[f32]) {
        self.out_scale = low.iter().zip(high).map(|(l, h)| 0.5 * (h - l)).collect();
        self.out_offset = low.iter().zip(high).map(|(l, h)| 0.5 * (h + l)).collect();
    }

    /// Input width.
    pub fn in_dim(&self) -> usize {
        self.layers.first().map_or(0, |l| l.in_dim)
    }

    /// Output width.
    pub fn out_dim(&self) -> usize {
        self.layers.last().map_or(0, |l| l.out_dim)
    }

    /// Widths `[in, hidden..., out]`.
    pub fn widths(&self) -> Vec<usize> {
        let mut w = vec![self.in_dim()];
        w.extend(self.layers.iter().map(|l| l.out_dim));
        w
    }

    /// Total number of parameters.
    pub fn num_params(&self) -> usize {
        self.layers.iter().map(|l| l.weight.len() + l.bias.len()).sum()
    }

    fn finish(&self, z: &mut [f32]) {
        if self.output == OutputActivation::Tanh {
            for (j, v) in z.iter_mut().enumerate() {
                *v = self.out_offset[j] + self.out_scale[j] * v.tanh();
            }
        }
    }

    /// One sample: `x [in] -> out [out]`. No allocation for layers up to 512 wide.
    pub fn forward(&self, x: &[f32], out: &mut [f32]) {
        let max = self.layers.iter().map(|l| l.out_dim).max().unwrap_or(0);
        if max > STACK_WIDTH {
            return self.forward_batch(x, 1, out);
        }
        // One dispatch per call: on AVX2 the whole pass, kernels inlined, is AVX2 code.
        match Isa::detect() {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `detect` says `Avx2` only where the CPU has AVX2.
            Isa::Avx2 => unsafe { self.forward_avx2(x, out, max) },
            isa => self.forward_on(isa, x, out, max),
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn forward_avx2(&self, x: &[f32], out: &mut [f32], max: usize) {
        self.forward_on(Isa::Avx2, x, out, max);
    }

    #[inline(always)]
    fn forward_on(&self, isa: Isa, x: &[f32], out: &mut [f32], max: usize) {
        if max <= 64 {
            self.forward_stack::<64>(isa, x, out);
        } else {
            self.forward_stack::<STACK_WIDTH>(isa, x, out);
        }
    }

    #[inline(always)]
    fn forward_stack<const W: usize>(&self, isa: Isa, x: &[f32], out: &mut [f32]) {
        let mut bufa = [0.0f32; W];
        let mut bufb = [0.0f32; W];
        let (mut cur, mut nxt) = (&mut bufa[..], &mut bufb[..]);
        let n = self.layers.len();
        for (l, layer) in self.layers.iter().enumerate() {
            let input: &[f32] = if l == 0 {
                &x[..layer.in_dim]
            } else {
                &cur[..layer.in_dim]
            };
            let (w, b, i, o) = (&layer.weight, &layer.bias, layer.in_dim, layer.out_dim);
            if l + 1 == n {
                // The last layer writes straight into `out`.
                affine_with(isa, w, b, i, o, input, 1, &mut out[..o], false);
            } else {
                affine_with(isa, w, b, i, o, input, 1, &mut nxt[..o], true);
                std::mem::swap(&mut cur, &mut nxt);
            }
        }
        let o = self.out_dim();
        self.finish(&mut out[..o]);
    }

    /// `n` samples: `x [n, in] -> out [n, out]`, row-major.
    pub fn forward_batch(&self, x: &[f32], n: usize, out: &mut [f32]) {
        let x = &x[..n * self.in_dim()];
        let nl = self.layers.len();
        let (mut cur, mut next) = (Vec::new(), Vec::new());
        let mut len = x.len();
        for (l, layer) in self.layers.iter().enumerate() {
            let input = if l == 0 { x } else { &cur[..] };
            if l + 1 == nl {
                // The last layer writes straight into `out`.
                let (w, b, o) = (&layer.weight, &layer.bias, layer.out_dim);
                len = n * o;
                if input.len() < n * layer.in_dim {
                    // Mismatched widths: the samples the kernel skips read 0, as before.
                    out[..len].fill(0.0);
                }
                affine_k(w, b, layer.in_dim, o, input, n, &mut out[..len], false);
            } else {
                affine(layer, input, n, &mut next, true);
                std::mem::swap(&mut cur, &mut next);
            }
        }
        if nl == 0 {
            out[..len].copy_from_slice(x);
        }
        for row in out[..len].chunks_mut(self.out_dim().max(1)) {
            self.finish(row);
        }
    }
}

#[inline(always)]
fn dot(a: &[f32], b: &[f32]) -> f32 {
    // Eight independent accumulators over fixed-size chunks: no bounds checks, vectorisable.
    let n = a.len().min(b.len());
    let (ca, ra) = a[..n].as_chunks::<8>();
    let (cb, rb) = b[..n].as_chunks::<8>();
    let mut acc = [0.0f32; 8];
    for (x, y) in ca.iter().zip(cb) {
        for k in 0..8 {
            acc[k] += x[k] * y[k];
        }
    }
    let mut s = 0.0;
    for (x, y) in ra.iter().zip(rb) {
        s += x * y;
    }
    s + ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]))
}

/// `out[b, j] = bias[j] + sum_k W[j, k] x[b, k]`, ReLU if `relu`.
fn affine(layer: &Layer, x: &[f32], n: usize, out: &mut Vec<f32>, relu: bool) {
    let (i, o) = (layer.in_dim, layer.out_dim);
    out.clear();
    out.resize(n * o, 0.0);
    affine_k(&layer.weight, &layer.bias, i, o, x, n, out, relu);
}

/// The instruction set the affine kernels run on. Every choice gives bitwise the same results:
/// each output is `act(bias[j] + dot(W[j, :], x))` with `dot`'s exact operation order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Isa {
    /// Plain Rust: the path off x86-64 (compiled, and tested, everywhere).
    #[cfg_attr(target_arch = "x86_64", allow(dead_code))]
    Portable,
    /// Four rows per pass in 4-wide registers (part of x86-64).
    #[cfg(target_arch = "x86_64")]
    Sse2,
    /// Eight rows per pass in 8-wide registers.
    #[cfg(target_arch = "x86_64")]
    Avx2,
}

impl Isa {
    /// The best one this CPU has. std caches the CPUID probe, so this is one relaxed load.
    #[inline(always)]
    fn detect() -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx2") {
                Isa::Avx2
            } else {
                Isa::Sse2
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            Isa::Portable
        }
    }
}

/// [`affine_with`] on the best instruction set of this CPU.
#[allow(clippy::too_many_arguments)]
fn affine_k(w: &[f32], bias: &[f32], i: usize, o: usize, x: &[f32], n: usize, out: &mut [f32], relu: bool) {
    affine_with(Isa::detect(), w, bias, i, o, x, n, out, relu);
}

/// `out[b, j] = act(bias[j] + dot(W[j, :], x[b, :]))` for the first `n` samples (fewer where `x`
/// or `out` hold fewer), bitwise equal to [`dot`] whatever `isa` is.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn affine_with(
    isa: Isa,
    w: &[f32],
    bias: &[f32],
    i: usize,
    o: usize,
    x: &[f32],
    n: usize,
    out: &mut [f32],
    relu: bool,
) {
    assert!(i > 0 && o > 0, "affine layer with a zero width ({i} -> {o})");
    // Whole samples only, at most `n`, like `chunks_exact(..).take(n)` (no division when the
    // slices are long enough, the usual case).
    let fits = |len: usize, width: usize| n.checked_mul(width).is_some_and(|t| t <= len);
    let n = if fits(x.len(), i) && fits(out.len(), o) {
        n
    } else {
        n.min(x.len() / i).min(out.len() / o)
    };
    if n == 0 {
        return;
    }
    let (w, bias) = (&w[..o * i], &bias[..o]);
    match isa {
        Isa::Portable => affine_portable(w, bias, i, o, x, n, out, relu),
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `w` holds `o` rows of `i`, `bias` `o`, `x` `n * i` and `out` `n * o` values.
        Isa::Sse2 => unsafe { simd::affine_sse2(w, bias, i, o, x, n, out, relu) },
        #[cfg(target_arch = "x86_64")]
        Isa::Avx2 => {
            debug_assert!(std::arch::is_x86_feature_detected!("avx2"));
            // SAFETY: as for SSE2; `isa` is `Avx2` only where the CPU has AVX2.
            unsafe { simd::affine_avx2(w, bias, i, o, x, n, out, relu) }
        }
    }
}

/// [`affine_with`] in plain Rust: four rows at a time ([`dot4`]), [`dot`] for the rest.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn affine_portable(
    w: &[f32],
    bias: &[f32],
    i: usize,
    o: usize,
    x: &[f32],
    n: usize,
    out: &mut [f32],
    relu: bool,
) {
    let act = |s: f32| if relu { s.max(0.0) } else { s };
    for (xb, ob) in x.chunks_exact(i).zip(out.chunks_exact_mut(o)).take(n) {
        let (ob4, ob_rest) = ob.as_chunks_mut::<4>();
        let (b4, b_rest) = bias.as_chunks::<4>();
        for (blk, (v4, bb)) in ob4.iter_mut().zip(b4).enumerate() {
            let d = dot4(&w[4 * blk * i..4 * (blk + 1) * i], i, xb);
            for r in 0..4 {
                v4[r] = act(bb[r] + d[r]);
            }
        }
        let done = 4 * ob4.len();
        for (k, (v, b)) in ob_rest.iter_mut().zip(b_rest).enumerate() {
            let j = done + k;
            *v = act(b + dot(&w[j * i..(j + 1) * i], xb));
        }
    }
}

/// `dot` of four consecutive rows of `rows` (`[4, i]`) with `x`, each bitwise equal to `dot`.
#[inline(always)]
fn dot4(rows: &[f32], i: usize, x: &[f32]) -> [f32; 4] {
    let (r0, rest) = rows.split_at(i);
    let (r1, rest) = rest.split_at(i);
    let (r2, r3) = rest.split_at(i);
    let r = [r0, r1, r2, &r3[..i]];
    let x = &x[..i];
    let body = i - i % 8;
    let mut acc = [[0.0f32; 8]; 4];
    for c in (0..body).step_by(8) {
        for (a, w) in acc.iter_mut().zip(r) {
            for k in 0..8 {
                a[k] += w[c + k] * x[c + k];
            }
        }
    }
    std::array::from_fn(|j| {
        let mut s = 0.0;
        for (w, v) in r[j][body..].iter().zip(&x[body..]) {
            s += w * v;
        }
        let a = &acc[j];
        s + ((a[0] + a[4]) + (a[1] + a[5])) + ((a[2] + a[6]) + (a[3] + a[7]))
    })
}

/// The x86-64 kernels. Each keeps, per output row, exactly [`dot`]'s operations in its order:
/// lane `k` of the row's 8-lane accumulator sums `w[8c + k] * x[8c + k]` (separate multiply and
/// add, never fused) over chunks `c` in order, a scalar tail `s` runs from `0.0` over the last
/// `i % 8` elements, and the result is `s + ((a0 + a4) + (a1 + a5)) + ((a2 + a6) + (a3 + a7))`.
/// Several rows share each load of `x`, and their final reductions run side by side in
/// registers (row `r` in lane `r`), lane-wise the same additions.
#[cfg(target_arch = "x86_64")]
mod simd {
    use std::arch::x86_64::*;

    use super::dot;

    /// The scalar tails `s` of rows `p[r]` (`[body, i)`), as `dot` sums them.
    ///
    /// # Safety
    /// Every `p[r]` and `x` point at `i` readable values.
    #[inline(always)]
    unsafe fn tails<const R: usize>(p: &[*const f32; R], x: *const f32, body: usize, i: usize) -> [f32; R] {
        let mut s = [0.0f32; R];
        if body < i {
            for (s, &row) in s.iter_mut().zip(p) {
                let mut t = 0.0f32;
                for k in body..i {
                    // SAFETY: k < i.
                    t += unsafe { *row.add(k) * *x.add(k) };
                }
                *s = t;
            }
        }
        s
    }

    /// `dot`'s eight lane accumulators for each row `p[r]` over the first `body` values (a
    /// multiple of 8): lane k of register r sums `p[r][8c + k] * x[8c + k]` over chunks c in
    /// order, a separate multiply and add as in `dot`.
    ///
    /// # Safety
    /// Every `p[r]` and `x` point at `body` readable values; the CPU has AVX2.
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn lanes_avx2<const R: usize>(p: &[*const f32; R], x: *const f32, body: usize) -> [__m256; R] {
        let mut a = [_mm256_setzero_ps(); R];
        let mut c = 0;
        while c < body {
            // SAFETY: c + 8 <= body.
            unsafe {
                let xv = _mm256_loadu_ps(x.add(c));
                for r in 0..R {
                    a[r] = _mm256_add_ps(a[r], _mm256_mul_ps(_mm256_loadu_ps(p[r].add(c)), xv));
                }
            }
            c += 8;
        }
        a
    }

    /// `dot(row p[r], x)` in lane `r` for eight rows of `i` values.
    ///
    /// # Safety
    /// Every `p[r]` and `x` point at `i` readable values; the CPU has AVX2.
    #[target_feature(enable = "avx2")]
    #[inline]
    pub(super) unsafe fn rows8_avx2(p: [*const f32; 8], x: *const f32, i: usize) -> __m256 {
        let body = i - i % 8;
        // SAFETY: forwarded.
        let a = unsafe { lanes_avx2(&p, x, body) };
        // SAFETY: forwarded.
        let s = unsafe { tails(&p, x, body, i) };
        // u_r = [a_r[k] + a_r[k + 4]; k < 4]; rows r and r + 4 share a register.
        let u = |r: usize| {
            _mm256_add_ps(
                _mm256_permute2f128_ps::<0x20>(a[r], a[r + 4]),
                _mm256_permute2f128_ps::<0x31>(a[r], a[r + 4]),
            )
        };
        // [P0, Q0, P1, Q1 | P4, Q4, P5, Q5] with P = u[0] + u[1], Q = u[2] + u[3] per row.
        let h01 = _mm256_hadd_ps(u(0), u(1));
        let h23 = _mm256_hadd_ps(u(2), u(3));
        let pp = _mm256_shuffle_ps::<0b10_00_10_00>(h01, h23);
        let qq = _mm256_shuffle_ps::<0b11_01_11_01>(h01, h23);
        // SAFETY: `s` holds 8 values.
        let s = unsafe { _mm256_loadu_ps(s.as_ptr()) };
        _mm256_add_ps(_mm256_add_ps(s, pp), qq)
    }

    /// `dot(row p[r], x)` in lane `r` for four rows of `i` values.
    ///
    /// # Safety
    /// Every `p[r]` and `x` point at `i` readable values; the CPU has AVX2.
    #[target_feature(enable = "avx2")]
    #[inline]
    pub(super) unsafe fn rows4_avx2(p: [*const f32; 4], x: *const f32, i: usize) -> __m128 {
        let body = i - i % 8;
        // SAFETY: forwarded.
        let a = unsafe { lanes_avx2(&p, x, body) };
        // SAFETY: forwarded.
        let s = unsafe { tails(&p, x, body, i) };
        let u = |r: usize| {
            _mm256_add_ps(
                _mm256_permute2f128_ps::<0x20>(a[r], a[r + 2]),
                _mm256_permute2f128_ps::<0x31>(a[r], a[r + 2]),
            )
        };
        // [P0, Q0, P1, Q1 | P2, Q2, P3, Q3].
        let h = _mm256_hadd_ps(u(0), u(1));
        let (lo, hi) = (_mm256_castps256_ps128(h), _mm256_extractf128_ps::<1>(h));
        let pp = _mm_shuffle_ps::<0b10_00_10_00>(lo, hi);
        let qq = _mm_shuffle_ps::<0b11_01_11_01>(lo, hi);
        // SAFETY: `s` holds 4 values.
        let s = unsafe { _mm_loadu_ps(s.as_ptr()) };
        _mm_add_ps(_mm_add_ps(s, pp), qq)
    }

    /// `dot(row p[r], x)` in lane `r` for four rows of `i` values, in 4-wide registers (lanes
    /// `0..4` and `4..8` of each row's accumulator in two registers).
    ///
    /// # Safety
    /// Every `p[r]` and `x` point at `i` readable values.
    #[target_feature(enable = "sse2")]
    #[inline]
    pub(super) unsafe fn rows4_sse2(p: [*const f32; 4], x: *const f32, i: usize) -> __m128 {
        let body = i - i % 8;
        let zero = _mm_setzero_ps();
        let (mut lo, mut hi) = ([zero; 4], [zero; 4]);
        let mut c = 0;
        while c < body {
            // SAFETY: c + 8 <= body <= i.
            unsafe {
                let xl = _mm_loadu_ps(x.add(c));
                let xh = _mm_loadu_ps(x.add(c + 4));
                for r in 0..4 {
                    lo[r] = _mm_add_ps(lo[r], _mm_mul_ps(_mm_loadu_ps(p[r].add(c)), xl));
                    hi[r] = _mm_add_ps(hi[r], _mm_mul_ps(_mm_loadu_ps(p[r].add(c + 4)), xh));
                }
            }
            c += 8;
        }
        // SAFETY: forwarded.
        let s = unsafe { tails(&p, x, body, i) };
        let u: [__m128; 4] = std::array::from_fn(|r| _mm_add_ps(lo[r], hi[r]));
        // Transpose: t_k = [u_0[k], u_1[k], u_2[k], u_3[k]].
        let (e01, e23) = (_mm_unpacklo_ps(u[0], u[1]), _mm_unpacklo_ps(u[2], u[3]));
        let (f01, f23) = (_mm_unpackhi_ps(u[0], u[1]), _mm_unpackhi_ps(u[2], u[3]));
        let (t0, t1) = (_mm_movelh_ps(e01, e23), _mm_movehl_ps(e23, e01));
        let (t2, t3) = (_mm_movelh_ps(f01, f23), _mm_movehl_ps(f23, f01));
        // SAFETY: `s` holds 4 values.
        let s = unsafe { _mm_loadu_ps(s.as_ptr()) };
        _mm_add_ps(_mm_add_ps(s, _mm_add_ps(t0, t1)), _mm_add_ps(t2, t3))
    }

    /// `rows` (at most `R`) consecutive rows from `j`: the last one repeated to fill `R` lanes.
    ///
    /// # Safety
    /// `1 <= rows`, rows `j..j + rows` of `w` (`i` values each) exist.
    #[inline(always)]
    unsafe fn row_ptrs<const R: usize>(w: *const f32, i: usize, j: usize, rows: usize) -> [*const f32; R] {
        // SAFETY: every index is below `j + rows`.
        std::array::from_fn(|r| unsafe { w.add((j + r.min(rows - 1)) * i) })
    }

    /// `act(bias[j + r] + d[r])` into `out[j + r]` for `r < rows` (a partial block).
    ///
    /// # Safety
    /// `out` and `bias` hold `j + rows` values.
    #[inline(always)]
    unsafe fn store_partial(d: &[f32], bias: &[f32], out: *mut f32, j: usize, rows: usize, relu: bool) {
        for r in 0..rows {
            let v = bias[j + r] + d[r];
            // SAFETY: j + r < j + rows.
            unsafe { *out.add(j + r) = if relu { v.max(0.0) } else { v } };
        }
    }

    /// [`super::affine_with`] with AVX2: eight rows per pass, then four, then one.
    ///
    /// # Safety
    /// `w` holds `o` rows of `i`, `bias` `o`, `x` `n * i` and `out` `n * o` values; `i, o >= 1`;
    /// the CPU has AVX2.
    #[target_feature(enable = "avx2")]
    #[allow(clippy::too_many_arguments)]
    pub(super) unsafe fn affine_avx2(
        w: &[f32],
        bias: &[f32],
        i: usize,
        o: usize,
        x: &[f32],
        n: usize,
        out: &mut [f32],
        relu: bool,
    ) {
        debug_assert!(w.len() >= o * i && bias.len() >= o && x.len() >= n * i && out.len() >= n * o);
        let act8 = |v: __m256| {
            if relu {
                _mm256_max_ps(v, _mm256_setzero_ps())
            } else {
                v
            }
        };
        let act4 = |v: __m128| if relu { _mm_max_ps(v, _mm_setzero_ps()) } else { v };
        let (pw, pb) = (w.as_ptr(), bias.as_ptr());
        // Row blocks outside, samples inside: a block of W (8 rows, a few KB) stays in L1 while
        // every sample passes through it, instead of all of W streaming from L2 per sample
        // (a 98 x 256 layer is 100 KB). Each output's arithmetic is the same either way.
        let mut j = 0;
        while j + 8 <= o {
            // SAFETY (whole loop): rows j..j + 8 exist; sample `b < n` has `i` inputs and `o`
            // outputs.
            unsafe {
                let p = row_ptrs(pw, i, j, 8);
                let bj = _mm256_loadu_ps(pb.add(j));
                for b in 0..n {
                    let d = rows8_avx2(p, x.as_ptr().add(b * i), i);
                    _mm256_storeu_ps(out.as_mut_ptr().add(b * o + j), act8(_mm256_add_ps(bj, d)));
                }
            }
            j += 8;
        }
        let rest = o - j;
        if rest == 0 {
            return;
        }
        for b in 0..n {
            // SAFETY (whole loop): as above; every row index stays below `o`.
            unsafe {
                let xb = x.as_ptr().add(b * i);
                let ob = out.as_mut_ptr().add(b * o);
                if rest > 4 {
                    let mut d = [0.0f32; 8];
                    _mm256_storeu_ps(d.as_mut_ptr(), rows8_avx2(row_ptrs(pw, i, j, rest), xb, i));
                    store_partial(&d, bias, ob, j, rest, relu);
                } else if rest == 4 {
                    let d = rows4_avx2(row_ptrs(pw, i, j, 4), xb, i);
                    _mm_storeu_ps(ob.add(j), act4(_mm_add_ps(_mm_loadu_ps(pb.add(j)), d)));
                } else if rest > 1 {
                    let mut d = [0.0f32; 4];
                    _mm_storeu_ps(d.as_mut_ptr(), rows4_avx2(row_ptrs(pw, i, j, rest), xb, i));
                    store_partial(&d, bias, ob, j, rest, relu);
                } else {
                    let row = std::slice::from_raw_parts(pw.add(j * i), i);
                    let d = [dot(row, std::slice::from_raw_parts(xb, i))];
                    store_partial(&d, bias, ob, j, 1, relu);
                }
            }
        }
    }

    /// [`super::affine_with`] with SSE2: four rows per pass, then one.
    ///
    /// # Safety
    /// `w` holds `o` rows of `i`, `bias` `o`, `x` `n * i` and `out` `n * o` values; `i, o >= 1`.
    #[target_feature(enable = "sse2")]
    #[allow(clippy::too_many_arguments)]
    pub(super) unsafe fn affine_sse2(
        w: &[f32],
        bias: &[f32],
        i: usize,
        o: usize,
        x: &[f32],
        n: usize,
        out: &mut [f32],
        relu: bool,
    ) {
        debug_assert!(w.len() >= o * i && bias.len() >= o && x.len() >= n * i && out.len() >= n * o);
        let act4 = |v: __m128| if relu { _mm_max_ps(v, _mm_setzero_ps()) } else { v };
        let (pw, pb) = (w.as_ptr(), bias.as_ptr());
        for b in 0..n {
            // SAFETY (whole loop): as in `affine_avx2`.
            unsafe {
                let xb = x.as_ptr().add(b * i);
                let ob = out.as_mut_ptr().add(b * o);
                let mut j = 0;
                while j + 4 <= o {
                    let d = rows4_sse2(row_ptrs(pw, i, j, 4), xb, i);
                    _mm_storeu_ps(ob.add(j), act4(_mm_add_ps(_mm_loadu_ps(pb.add(j)), d)));
                    j += 4;
                }
                let xs = std::slice::from_raw_parts(xb, i);
                let mut d = [0.0f32; 3];
                for (k, d) in d.iter_mut().enumerate().take(o - j) {
                    *d = dot(std::slice::from_raw_parts(pw.add((j + k) * i), i), xs);
                }
                store_partial(&d, bias, ob, j, o - j, relu);
            }
        }
    }
}

/// Gradients (or Adam moments) shaped like an [`Mlp`]'s parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct Grads {
    /// Per layer, `[out, in]`.
    pub weight: Vec<Vec<f32>>,
    /// Per layer, `[out]`.
    pub bias: Vec<Vec<f32>>,
}

impl Grads {
    /// Zeros shaped like `mlp`.
    pub fn zeros_like(mlp: &Mlp) -> Self {
        Self {
            weight: mlp.layers.iter().map(|l| vec![0.0; l.weight.len()]).collect(),
            bias: mlp.layers.iter().map(|l| vec![0.0; l.bias.len()]).collect(),
        }
    }
}

/// Activations kept by [`Mlp::forward_train`] for [`Mlp::backward`].
#[derive(Clone, Debug, Default)]
pub struct Cache {
    n: usize,
    /// `acts[0]` is the input, `acts[l + 1]` layer `l`'s output (post-activation; for the tanh
    /// output layer, `tanh(z)` before scaling).
    acts: Vec<Vec<f32>>,
    /// The current layer's input transposed, `[in, n rounded up]` (the affine kernel's operand),
    /// and the next one's.
    input_t: Vec<f32>,
    next_t: Vec<f32>,
    delta: Vec<f32>,
    delta_prev: Vec<f32>,
}

impl Mlp {
    /// Batched forward that remembers what [`Mlp::backward`] needs; writes `out [n, out]`.
    pub fn forward_train(&self, x: &[f32], n: usize, cache: &mut Cache, out: &mut Vec<f32>) {
        let nl = self.layers.len();
        cache.n = n;
        cache.acts.resize_with(nl + 1, Vec::new);
        cache.acts[0].clear();
        cache.acts[0].extend_from_slice(&x[..n * self.in_dim()]);
        // The kernel reads its input transposed and writes the next layer's input transposed
        // as well, so only the network input is transposed here.
        let np = train::transpose_padded(x, n, self.in_dim(), &mut cache.input_t);
        for (l, layer) in self.layers.iter().enumerate() {
            let (i, o) = (layer.in_dim, layer.out_dim);
            let out = &mut cache.acts[l + 1];
            out.clear();
            out.resize(n * o, 0.0);
            let hidden = l + 1 < nl;
            cache.next_t.clear();
            if hidden {
                cache.next_t.resize(o * np, 0.0);
            }
            let (w, b) = (&layer.weight, &layer.bias);
            train::affine_k(w, b, i, o, &cache.input_t, np, n, out, &mut cache.next_t, hidden);
            std::mem::swap(&mut cache.input_t, &mut cache.next_t);
        }
        let last = &mut cache.acts[nl];
        out.clear();
        out.extend_from_slice(last);
        if self.output == OutputActivation::Tanh {
            let o = self.out_dim();
            for v in last.iter_mut() {
                *v = v.tanh();
            }
            for (k, v) in out.iter_mut().enumerate() {
                *v = self.out_offset[k % o] + self.out_scale[k % o] * last[k];
            }
        }
    }

    /// Backpropagate `dout = dL/dy [n, out]` through the last [`Mlp::forward_train`]: overwrites
    /// `grads` with `dL/dparams` and, if given, writes `dL/dx [n, in]` into `dx`.
    pub fn backward(&self, cache: &mut Cache, dout: &[f32], grads: &mut Grads, dx: Option<&mut [f32]>) {
        let cols = 0..self.in_dim();
        self.backprop(cache, dout, Some(grads), dx.map(|dx| (dx, cols)));
    }

    /// `dL/dx[:, cols]` only (`dx [n, cols.len()]`), for `dout = dL/dy [n, out]` through the last
    /// [`Mlp::forward_train`]; no parameter gradients. DDPG's actor step needs the critic's
    /// gradient with respect to its action inputs alone: the critic's weight gradients of that
    /// pass would be thrown away.
    pub fn backward_input(
        &self,
        cache: &mut Cache,
        dout: &[f32],
        cols: std::ops::Range<usize>,
        dx: &mut [f32],
    ) {
        assert!(
            cols.start <= cols.end && cols.end <= self.in_dim(),
            "input columns {cols:?} outside 0..{}",
            self.in_dim()
        );
        self.backprop(cache, dout, None, Some((dx, cols)));
    }

    fn backprop(
        &self,
        cache: &mut Cache,
        dout: &[f32],
        mut grads: Option<&mut Grads>,
        dx: Option<(&mut [f32], std::ops::Range<usize>)>,
    ) {
        let n = cache.n;
        let nl = self.layers.len();
        let o = self.out_dim();
        let mut delta = std::mem::take(&mut cache.delta);
        let mut prev = std::mem::take(&mut cache.delta_prev);
        delta.clear();
        delta.extend_from_slice(&dout[..n * o]);
        if self.output == OutputActivation::Tanh {
            let t = &cache.acts[nl];
            for (k, d) in delta.iter_mut().enumerate() {
                *d *= self.out_scale[k % o] * (1.0 - t[k] * t[k]);
            }
        }
        for l in (0..nl).rev() {
            let layer = &self.layers[l];
            let (i, o) = (layer.in_dim, layer.out_dim);
            let input = &cache.acts[l];
            if let Some(g) = grads.as_deref_mut() {
                train::grad_w_k(input, &delta, i, o, n, &mut g.weight[l], &mut g.bias[l]);
            }
            if l == 0 {
                if let Some((dx, cols)) = dx {
                    train::grad_x_k(&layer.weight, &delta, i, o, n, cols.start, cols.end, dx);
                }
                break;
            }
            prev.clear();
            prev.resize(n * i, 0.0);
            train::grad_x_k(&layer.weight, &delta, i, o, n, 0, i, &mut prev);
            // ReLU: the derivative is 1 where the post-activation is positive.
            train::relu_mask_k(&mut prev, input);
            std::mem::swap(&mut delta, &mut prev);
        }
        cache.delta = delta;
        cache.delta_prev = prev;
    }

    /// `self <- tau * other + (1 - tau) * self` (soft target update; `tau = 1` copies).
    pub fn soft_update_from(&mut self, other: &Mlp, tau: f32) {
        for (t, s) in self.layers.iter_mut().zip(&other.layers) {
            for (a, b) in t.weight.iter_mut().zip(&s.weight) {
                *a = tau * b + (1.0 - tau) * *a;
            }
            for (a, b) in t.bias.iter_mut().zip(&s.bias) {
                *a = tau * b + (1.0 - tau) * *a;
            }
        }
    }
}

/// Adam with burn 0.22's update rule:
/// `p -= lr * m * (sqrt(1 - b2^t) / (1 - b1^t)) / (sqrt(v) + eps * sqrt(1 - b2^t))`, except that
/// a moment below `f32::MIN_POSITIVE` in magnitude is stored as zero (why: `train::adam_body`).
#[derive(Clone, Debug, PartialEq)]
pub struct Adam {
    /// Learning rate.
    pub lr: f32,
    /// First-moment decay.
    pub beta_1: f32,
    /// Second-moment decay.
    pub beta_2: f32,
    /// Numerical-stability term.
    pub epsilon: f32,
    /// Steps taken.
    pub time: u64,
    /// First moments.
    pub m: Grads,
    /// Second moments.
    pub v: Grads,
}

impl Adam {
    /// Fresh state for `mlp`.
    pub fn new(mlp: &Mlp, lr: f32, beta_1: f32, beta_2: f32, epsilon: f32) -> Self {
        Self {
            lr,
            beta_1,
            beta_2,
            epsilon,
            time: 0,
            m: Grads::zeros_like(mlp),
            v: Grads::zeros_like(mlp),
        }
    }

    /// One step on `mlp` with gradients `g`.
    pub fn step(&mut self, mlp: &mut Mlp, g: &Grads) {
        self.time += 1;
        let t = self.time.min(i32::MAX as u64) as i32;
        let bc2 = (1.0 - self.beta_2.powi(t)).sqrt();
        let factor = bc2 / (1.0 - self.beta_1.powi(t));
        let eps = self.epsilon * bc2;
        let (b1, b2, lr) = (self.beta_1, self.beta_2, self.lr);
        for (l, layer) in mlp.layers.iter_mut().enumerate() {
            let (m, v) = (&mut self.m, &mut self.v);
            train::adam_k(
                &mut layer.weight,
                &g.weight[l],
                &mut m.weight[l],
                &mut v.weight[l],
                b1,
                b2,
                lr,
                factor,
                eps,
            );
            train::adam_k(
                &mut layer.bias,
                &g.bias[l],
                &mut m.bias[l],
                &mut v.bias[l],
                b1,
                b2,
                lr,
                factor,
                eps,
            );
        }
    }
}

#[cfg(test)]
mod tests {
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
}

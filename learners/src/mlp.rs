//! The plain `f32` MLP: fast inference for the simulator and planner, and the exact-gradient
//! training path (hand-written backprop + Adam) for small networks.
//!
//! Layout follows PyTorch: layer `l` has `weight [out, in]` row-major and `bias [out]`; hidden
//! layers use ReLU; the output is either linear (Q-networks) or `offset + scale * tanh(z)`
//! (actors, scaled to the action bounds). The burn networks in [`crate::burn_nets`] are the
//! reference: tests check forward passes, gradients and whole Adam updates against them.

use serde::{Deserialize, Serialize};

use crate::rng::Rng;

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
        if max <= 64 {
            self.forward_stack::<64>(x, out);
        } else if max <= STACK_WIDTH {
            self.forward_stack::<STACK_WIDTH>(x, out);
        } else {
            self.forward_batch(x, 1, out);
        }
    }

    fn forward_stack<const W: usize>(&self, x: &[f32], out: &mut [f32]) {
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
            let last = l + 1 == n;
            affine_k(
                &layer.weight,
                &layer.bias,
                layer.in_dim,
                layer.out_dim,
                input,
                1,
                &mut nxt[..layer.out_dim],
                !last,
            );
            std::mem::swap(&mut cur, &mut nxt);
        }
        let o = self.out_dim();
        out[..o].copy_from_slice(&cur[..o]);
        self.finish(&mut out[..o]);
    }

    /// `n` samples: `x [n, in] -> out [n, out]`, row-major.
    pub fn forward_batch(&self, x: &[f32], n: usize, out: &mut [f32]) {
        let mut cur = x[..n * self.in_dim()].to_vec();
        let mut next = Vec::new();
        let nl = self.layers.len();
        for (l, layer) in self.layers.iter().enumerate() {
            affine(layer, &cur, n, &mut next, l + 1 < nl);
            std::mem::swap(&mut cur, &mut next);
        }
        out[..cur.len()].copy_from_slice(&cur);
        for row in out[..cur.len()].chunks_mut(self.out_dim().max(1)) {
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

#[inline(always)]
fn axpy(y: &mut [f32], a: f32, x: &[f32]) {
    for (y, x) in y.iter_mut().zip(x) {
        *y += a * x;
    }
}

/// `out[b, j] = bias[j] + sum_k W[j, k] x[b, k]`, ReLU if `relu`.
fn affine(layer: &Layer, x: &[f32], n: usize, out: &mut Vec<f32>, relu: bool) {
    let (i, o) = (layer.in_dim, layer.out_dim);
    out.clear();
    out.resize(n * o, 0.0);
    affine_k(&layer.weight, &layer.bias, i, o, x, n, out, relu);
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn affine_body(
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
        // Four rows at a time share each load of the input: four independent accumulator
        // chains instead of one keeps the adders busy. Every output keeps `dot`'s order.
        let (ob4, ob_rest) = ob.as_chunks_mut::<4>();
        let (b4, b_rest) = bias[..o].as_chunks::<4>();
        for (blk, (v4, bb)) in ob4.iter_mut().zip(b4).enumerate() {
            let rows = &w[4 * blk * i..4 * (blk + 1) * i];
            let d = dot4(rows, i, xb);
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
///
/// Written with explicit vectors because the auto-vectoriser transposes this loop nest
/// across rows (shuffles and broadcasts) instead of vectorising along `k`.
#[inline(always)]
fn dot4(rows: &[f32], i: usize, x: &[f32]) -> [f32; 4] {
    let (r0, rest) = rows.split_at(i);
    let (r1, rest) = rest.split_at(i);
    let (r2, r3) = rest.split_at(i);
    let r = [r0, r1, r2, &r3[..i]];
    let x = &x[..i];
    let body = i - i % 8;
    let acc = dot4_chunks(r, x, body);
    std::array::from_fn(|j| {
        let mut s = 0.0;
        for (w, v) in r[j][body..].iter().zip(&x[body..]) {
            s += w * v;
        }
        let a = &acc[j];
        s + ((a[0] + a[4]) + (a[1] + a[5])) + ((a[2] + a[6]) + (a[3] + a[7]))
    })
}

/// The 8-lane accumulators of `dot` for four rows over the first `body` (a multiple of 8)
/// elements: lane `k` sums `w[8c + k] * x[8c + k]` over chunks `c` in order.
#[inline(always)]
fn dot4_chunks(r: [&[f32]; 4], x: &[f32], body: usize) -> [[f32; 8]; 4] {
    debug_assert!(body.is_multiple_of(8) && x.len() >= body && r.iter().all(|r| r.len() >= body));
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: AVX2 is present (checked above); every row and `x` hold `body` values.
            return unsafe { simd::dot4_chunks_avx2(r, x, body) };
        }
        // SAFETY: SSE2 is part of x86-64; every row and `x` hold `body` values.
        unsafe { simd::dot4_chunks_sse2(r, x, body) }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let mut acc = [[0.0f32; 8]; 4];
        for c in (0..body).step_by(8) {
            for (a, w) in acc.iter_mut().zip(r) {
                for k in 0..8 {
                    a[k] += w[c + k] * x[c + k];
                }
            }
        }
        acc
    }
}

#[cfg(target_arch = "x86_64")]
mod simd {
    use std::arch::x86_64::*;

    /// One 8-wide register per row: lanes `0..8` of `dot`'s accumulators.
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn dot4_chunks_avx2(r: [&[f32]; 4], x: &[f32], body: usize) -> [[f32; 8]; 4] {
        let (mut a0, mut a1, mut a2, mut a3) = (
            _mm256_setzero_ps(),
            _mm256_setzero_ps(),
            _mm256_setzero_ps(),
            _mm256_setzero_ps(),
        );
        let (p0, p1, p2, p3, px) = (
            r[0].as_ptr(),
            r[1].as_ptr(),
            r[2].as_ptr(),
            r[3].as_ptr(),
            x.as_ptr(),
        );
        let mut c = 0;
        while c < body {
            // SAFETY: c + 8 <= body <= every slice's length.
            unsafe {
                let xv = _mm256_loadu_ps(px.add(c));
                a0 = _mm256_add_ps(a0, _mm256_mul_ps(_mm256_loadu_ps(p0.add(c)), xv));
                a1 = _mm256_add_ps(a1, _mm256_mul_ps(_mm256_loadu_ps(p1.add(c)), xv));
                a2 = _mm256_add_ps(a2, _mm256_mul_ps(_mm256_loadu_ps(p2.add(c)), xv));
                a3 = _mm256_add_ps(a3, _mm256_mul_ps(_mm256_loadu_ps(p3.add(c)), xv));
            }
            c += 8;
        }
        let mut out = [[0.0f32; 8]; 4];
        // SAFETY: each destination holds 8 floats.
        unsafe {
            _mm256_storeu_ps(out[0].as_mut_ptr(), a0);
            _mm256_storeu_ps(out[1].as_mut_ptr(), a1);
            _mm256_storeu_ps(out[2].as_mut_ptr(), a2);
            _mm256_storeu_ps(out[3].as_mut_ptr(), a3);
        }
        out
    }

    /// Two 4-wide registers per row (lanes `0..4` and `4..8`): the same sums as AVX2's.
    pub(super) unsafe fn dot4_chunks_sse2(r: [&[f32]; 4], x: &[f32], body: usize) -> [[f32; 8]; 4] {
        // SAFETY: SSE2 is part of x86-64.
        let zero = unsafe { _mm_setzero_ps() };
        let (mut lo, mut hi) = ([zero; 4], [zero; 4]);
        let mut c = 0;
        while c < body {
            // SAFETY: c + 8 <= body <= every slice's length.
            unsafe {
                let xl = _mm_loadu_ps(x.as_ptr().add(c));
                let xh = _mm_loadu_ps(x.as_ptr().add(c + 4));
                for j in 0..4 {
                    let p = r[j].as_ptr().add(c);
                    lo[j] = _mm_add_ps(lo[j], _mm_mul_ps(_mm_loadu_ps(p), xl));
                    hi[j] = _mm_add_ps(hi[j], _mm_mul_ps(_mm_loadu_ps(p.add(4)), xh));
                }
            }
            c += 8;
        }
        let mut out = [[0.0f32; 8]; 4];
        for j in 0..4 {
            // SAFETY: each half of a destination holds 4 floats.
            unsafe {
                _mm_storeu_ps(out[j].as_mut_ptr(), lo[j]);
                _mm_storeu_ps(out[j].as_mut_ptr().add(4), hi[j]);
            }
        }
        out
    }
}

/// `gw[j, :] += sum_b delta[b, j] x[b, :]`, `gb[j] += sum_b delta[b, j]`.
#[inline(always)]
fn grad_w_body(x: &[f32], delta: &[f32], i: usize, o: usize, n: usize, gw: &mut [f32], gb: &mut [f32]) {
    for (xb, db) in x.chunks_exact(i).zip(delta.chunks_exact(o)).take(n) {
        for ((gw_j, gb_j), d) in gw.chunks_exact_mut(i).zip(gb.iter_mut()).zip(db) {
            *gb_j += d;
            axpy(gw_j, *d, xb);
        }
    }
}

/// `prev[b, :] += sum_j delta[b, j] W[j, :]`.
#[inline(always)]
fn grad_x_body(w: &[f32], delta: &[f32], i: usize, o: usize, prev: &mut [f32]) {
    for (pb, db) in prev.chunks_exact_mut(i).zip(delta.chunks_exact(o)) {
        for (w_j, d) in w.chunks_exact(i).zip(db) {
            axpy(pb, *d, w_j);
        }
    }
}

/// Runtime CPU dispatch: the kernels are `#[inline(always)]` bodies; on x86-64 CPUs with AVX2
/// they are compiled a second time inside an AVX2-enabled function (8-wide vectors instead of
/// SSE2's 4). The arithmetic has an explicit accumulation order and no fused multiply-adds, so
/// results are bitwise identical with and without AVX2.
macro_rules! dispatch {
    ($name:ident, $avx:ident, $body:ident, ($($a:ident: $t:ty),*)) => {
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2")]
        #[allow(clippy::too_many_arguments)]
        fn $avx($($a: $t),*) {
            $body($($a),*)
        }

        #[allow(clippy::too_many_arguments)]
        fn $name($($a: $t),*) {
            #[cfg(target_arch = "x86_64")]
            {
                if std::arch::is_x86_feature_detected!("avx2") {
                    // SAFETY: the CPU supports AVX2 (checked just above).
                    return unsafe { $avx($($a),*) };
                }
            }
            $body($($a),*)
        }
    };
}

dispatch!(affine_k, affine_avx2, affine_body, (w: &[f32], bias: &[f32], i: usize, o: usize, x: &[f32], n: usize, out: &mut [f32], relu: bool));
dispatch!(grad_w_k, grad_w_avx2, grad_w_body, (x: &[f32], delta: &[f32], i: usize, o: usize, n: usize, gw: &mut [f32], gb: &mut [f32]));
/// `p = 0` where the ReLU output `a` is not positive (branch-free select).
#[inline(always)]
fn relu_mask_body(p: &mut [f32], a: &[f32]) {
    for (p, a) in p.iter_mut().zip(a) {
        *p = if *a > 0.0 { *p } else { 0.0 };
    }
}

dispatch!(relu_mask_k, relu_mask_avx2, relu_mask_body, (p: &mut [f32], a: &[f32]));
dispatch!(grad_x_k, grad_x_avx2, grad_x_body, (w: &[f32], delta: &[f32], i: usize, o: usize, prev: &mut [f32]));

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
        for (l, layer) in self.layers.iter().enumerate() {
            let (head, tail) = cache.acts.split_at_mut(l + 1);
            affine(layer, &head[l], n, &mut tail[0], l + 1 < nl);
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
        let want_dx = dx.is_some();
        for l in (0..nl).rev() {
            let layer = &self.layers[l];
            let (i, o) = (layer.in_dim, layer.out_dim);
            let input = &cache.acts[l];
            let gw = &mut grads.weight[l];
            let gb = &mut grads.bias[l];
            gw.fill(0.0);
            gb.fill(0.0);
            grad_w_k(input, &delta, i, o, n, gw, gb);
            if l == 0 && !want_dx {
                break;
            }
            prev.clear();
            prev.resize(n * i, 0.0);
            grad_x_k(&layer.weight, &delta, i, o, &mut prev);
            if l > 0 {
                // ReLU: the derivative is 1 where the post-activation is positive.
                relu_mask_k(&mut prev, input);
            }
            std::mem::swap(&mut delta, &mut prev);
        }
        if let Some(dx) = dx {
            dx[..delta.len()].copy_from_slice(&delta);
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

/// Adam with exactly burn 0.22's update rule:
/// `p -= lr * m * (sqrt(1 - b2^t) / (1 - b1^t)) / (sqrt(v) + eps * sqrt(1 - b2^t))`.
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
        let upd = |p: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32]| {
            for k in 0..p.len() {
                m[k] = m[k] * b1 + g[k] * (1.0 - b1);
                v[k] = v[k] * b2 + g[k] * g[k] * (1.0 - b2);
                p[k] -= lr * (m[k] * factor / (v[k].sqrt() + eps));
            }
        };
        for (l, layer) in mlp.layers.iter_mut().enumerate() {
            upd(
                &mut layer.weight,
                &g.weight[l],
                &mut self.m.weight[l],
                &mut self.v.weight[l],
            );
            upd(
                &mut layer.bias,
                &g.bias[l],
                &mut self.m.bias[l],
                &mut self.v.bias[l],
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
    }

    #[test]
    fn four_row_kernels_are_bitwise_equal_to_dot() {
        let mut rng = Rng::new(3);
        for i in [1, 7, 8, 13, 96, 100, 133] {
            let rows: Vec<f32> = (0..4 * i).map(|_| rng.normal() as f32).collect();
            let x: Vec<f32> = (0..i).map(|_| rng.normal() as f32).collect();
            let want: [f32; 4] = std::array::from_fn(|r| dot(&rows[r * i..(r + 1) * i], &x));
            assert_eq!(
                dot4(&rows, i, &x).map(f32::to_bits),
                want.map(f32::to_bits),
                "i = {i}"
            );
            #[cfg(target_arch = "x86_64")]
            {
                let body = i - i % 8;
                let r = [&rows[..i], &rows[i..2 * i], &rows[2 * i..3 * i], &rows[3 * i..]];
                // SAFETY: SSE2 is part of x86-64; the slices hold `body` values.
                let sse = unsafe { simd::dot4_chunks_sse2(r, &x, body) };
                if std::arch::is_x86_feature_detected!("avx2") {
                    // SAFETY: AVX2 checked just above.
                    let avx = unsafe { simd::dot4_chunks_avx2(r, &x, body) };
                    assert_eq!(sse, avx, "i = {i}");
                }
            }
        }
    }

    #[test]
    fn simd_dispatch_is_bitwise_identical_to_the_baseline_kernels() {
        let mut rng = Rng::new(12);
        let (i, o, n) = (37, 19, 9);
        let v = |k: usize, rng: &mut Rng| (0..k).map(|_| rng.normal() as f32).collect::<Vec<_>>();
        let (w, b, x, d) = (
            v(o * i, &mut rng),
            v(o, &mut rng),
            v(n * i, &mut rng),
            v(n * o, &mut rng),
        );
        let (mut o1, mut o2) = (vec![0.0; n * o], vec![0.0; n * o]);
        affine_k(&w, &b, i, o, &x, n, &mut o1, true);
        affine_body(&w, &b, i, o, &x, n, &mut o2, true);
        assert_eq!(o1, o2);
        let (mut g1, mut g2, mut b1, mut b2) =
            (vec![0.0; o * i], vec![0.0; o * i], vec![0.0; o], vec![0.0; o]);
        grad_w_k(&x, &d, i, o, n, &mut g1, &mut b1);
        grad_w_body(&x, &d, i, o, n, &mut g2, &mut b2);
        assert_eq!((g1, b1), (g2, b2));
        let (mut p1, mut p2) = (vec![0.0; n * i], vec![0.0; n * i]);
        grad_x_k(&w, &d, i, o, &mut p1);
        grad_x_body(&w, &d, i, o, &mut p2);
        assert_eq!(p1, p2);
    }
}

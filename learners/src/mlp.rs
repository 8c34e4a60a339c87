//! The plain `f32` MLP: fast inference for the simulator and planner, and the exact-gradient
//! training path (hand-written backprop + Adam) for small networks. The inference kernels are
//! here (their x86-64 versions in `mlp/simd.rs`); backpropagation in `mlp/backward.rs`, Adam in
//! `mlp/adam.rs`, and the training kernels they call (fused multiply-adds, register tiles over
//! the batch) in `mlp/train.rs`.
//!
//! Layout follows PyTorch: layer `l` has `weight [out, in]` row-major and `bias [out]`; hidden
//! layers use ReLU; the output is either linear (Q-networks) or `offset + scale * tanh(z)`
//! (actors, scaled to the action bounds). The burn networks in [`crate::burn_nets`] are the
//! reference: tests check forward passes, gradients and whole Adam updates against them.

use serde::{Deserialize, Serialize};

use crate::rng::Rng;

mod adam;
mod backward;
mod frozen;
mod train;

pub use adam::Adam;
pub use frozen::FrozenMlp;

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
                *v = self.out_offset[j] + self.out_scale[j] * crate::math::tanh(*v);
            }
        }
    }

    /// One sample: `x [in] -> out [out]`. No allocation for layers up to 512 wide.
    pub fn forward(&self, x: &[f32], out: &mut [f32]) {
        let max = self.max_width(0);
        if max > STACK_WIDTH {
            return self.forward_batch(x, 1, out);
        }
        // One dispatch per call: on AVX2 the whole pass, kernels inlined, is AVX2 code.
        match Isa::detect() {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `detect` says `Avx2` only where the CPU has AVX2.
            Isa::Avx2 => unsafe { self.forward_avx2(x, out, max) },
            isa => self.forward_from(isa, 0, x, out, max),
        }
    }

    /// The widest output of layers `first..`.
    fn max_width(&self, first: usize) -> usize {
        self.layers[first.min(self.layers.len())..]
            .iter()
            .map(|l| l.out_dim)
            .max()
            .unwrap_or(0)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn forward_avx2(&self, x: &[f32], out: &mut [f32], max: usize) {
        self.forward_from(Isa::Avx2, 0, x, out, max);
    }

    /// Layers `first..` on the input `x` of layer `first` (at most `max` wide, at most
    /// [`STACK_WIDTH`]), then the output activation.
    #[inline(always)]
    fn forward_from(&self, isa: Isa, first: usize, x: &[f32], out: &mut [f32], max: usize) {
        if let [last] = &self.layers[first.min(self.layers.len())..] {
            // Only the output layer is left (`FrozenMlp` after its first layer, for a net with
            // one hidden layer): `forward_stack`'s last-layer call and `finish`, without its
            // buffers and loop.
            let (i, o) = (last.in_dim, last.out_dim);
            affine_with(
                isa,
                &last.weight,
                &last.bias,
                i,
                o,
                &x[..i],
                1,
                &mut out[..o],
                false,
            );
            self.finish(&mut out[..o]);
            return;
        }
        if max <= 64 {
            self.forward_stack::<64>(isa, first, x, out);
        } else {
            self.forward_stack::<STACK_WIDTH>(isa, first, x, out);
        }
    }

    #[inline(always)]
    fn forward_stack<const W: usize>(&self, isa: Isa, first: usize, x: &[f32], out: &mut [f32]) {
        let mut bufa = [0.0f32; W];
        let mut bufb = [0.0f32; W];
        let (mut cur, mut nxt) = (&mut bufa[..], &mut bufb[..]);
        let n = self.layers.len();
        for (l, layer) in self.layers.iter().enumerate().skip(first) {
            let input: &[f32] = if l == first {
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

#[cfg(target_arch = "x86_64")]
mod simd;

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
    /// The tanh output layer's pre-activations z, `[n, out]` (empty for a linear output).
    pre: Vec<f32>,
    /// The current layer's input transposed, `[in, n rounded up]` (the affine kernel's operand),
    /// and the next one's.
    input_t: Vec<f32>,
    next_t: Vec<f32>,
    delta: Vec<f32>,
    delta_prev: Vec<f32>,
}

impl Cache {
    /// `mean(z^2)` over the tanh output layer's pre-activations of the last
    /// [`Mlp::forward_train`] (0 for a linear output).
    pub fn output_preactivation_mean_square(&self) -> f32 {
        if self.pre.is_empty() {
            return 0.0;
        }
        self.pre.iter().map(|z| z * z).sum::<f32>() / self.pre.len() as f32
    }
}

#[cfg(test)]
mod tests;

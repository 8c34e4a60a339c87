//! The training half of the MLP: the forward pass that keeps activations, backpropagation
//! (parameter and input gradients) and the soft target update.

use super::*;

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
        cache.pre.clear();
        if self.output == OutputActivation::Tanh {
            cache.pre.extend_from_slice(last);
            let o = self.out_dim();
            for v in last.iter_mut() {
                *v = crate::math::tanh(*v);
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
        self.backprop(cache, dout, 0.0, Some(grads), dx.map(|dx| (dx, cols)));
    }

    /// [`Mlp::backward`] of the loss plus `l2 * mean(z^2)`, z the tanh output layer's
    /// pre-activations of the last [`Mlp::forward_train`] (`[n, out]`, the mean over all of
    /// them): DDPG's `preactivation_l2`. A linear output has no penalty.
    pub fn backward_penalised(&self, cache: &mut Cache, dout: &[f32], l2: f32, grads: &mut Grads) {
        self.backprop(cache, dout, l2, Some(grads), None);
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
        self.backprop(cache, dout, 0.0, None, Some((dx, cols)));
    }

    fn backprop(
        &self,
        cache: &mut Cache,
        dout: &[f32],
        preactivation_l2: f32,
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
            if preactivation_l2 > 0.0 {
                let k2 = 2.0 * preactivation_l2 / (n * o) as f32;
                for (d, z) in delta.iter_mut().zip(&cache.pre) {
                    *d += k2 * z;
                }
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

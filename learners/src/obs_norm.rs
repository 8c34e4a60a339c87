//! Running observation statistics for DDPG's optional input normalisation (`obs_norm`), as in
//! OpenAI baselines' DDPG: the nets learn on `z = (x - mean) / std`, per feature, with the
//! mean and variance of every observation collected so far.
//!
//! The deployed actor must stay a plain MLP of the raw features (the engine's zero-skipping
//! forward, the safetensors export), so the normalisation is folded into the actor's first
//! layer: `W (x - m) / s + b = (W / s) x + (b - (W / s) m)`. That fold is exact only without
//! baselines' clip of `z` to [-5, 5], so there is none here; a floor on `std` (`min_std`)
//! bounds how far a feature that barely varied in training can push the first layer.

use serde::{Deserialize, Serialize};

use crate::mlp::Mlp;

/// Per-feature running mean and variance (Welford, in `f64`, so the result does not depend on
/// how the observations were batched).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunningStats {
    count: u64,
    mean: Vec<f64>,
    /// Sum of squared deviations from the mean.
    m2: Vec<f64>,
}

impl RunningStats {
    /// No observations yet, `dim` features.
    pub fn new(dim: usize) -> Self {
        Self {
            count: 0,
            mean: vec![0.0; dim],
            m2: vec![0.0; dim],
        }
    }

    /// Feature count.
    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// Add `rows` observations `[rows, dim]`, one at a time.
    pub fn update(&mut self, x: &[f32]) {
        let d = self.dim();
        for row in x.chunks_exact(d) {
            self.count += 1;
            let n = self.count as f64;
            for ((m, m2), &v) in self.mean.iter_mut().zip(&mut self.m2).zip(row) {
                let v = v as f64;
                let delta = v - *m;
                *m += delta / n;
                *m2 += delta * (v - *m);
            }
        }
    }

    /// `(mean, std)` per feature as the nets use them: the population std floored at
    /// `min_std`; before any observation, mean 0 and std 1 (the identity).
    pub fn moments(&self, min_std: f32) -> (Vec<f32>, Vec<f32>) {
        if self.count == 0 {
            return (vec![0.0; self.dim()], vec![1.0; self.dim()]);
        }
        let n = self.count as f64;
        let mean = self.mean.iter().map(|&m| m as f32).collect();
        let std = self
            .m2
            .iter()
            .map(|&m2| ((m2 / n).sqrt() as f32).max(min_std))
            .collect();
        (mean, std)
    }
}

/// Normalise `x` `[rows, dim]` in place: `(x - mean) / std`.
pub fn normalise(x: &mut [f32], mean: &[f32], std: &[f32]) {
    for row in x.chunks_exact_mut(mean.len()) {
        for ((v, m), s) in row.iter_mut().zip(mean).zip(std) {
            *v = (*v - m) / s;
        }
    }
}

/// `net` (which reads normalised inputs) as a net of the raw inputs: its first layer's weights
/// divided by `std` per input column, and its bias less the weights times `mean / std`.
pub fn fold_into_first_layer(net: &Mlp, mean: &[f32], std: &[f32]) -> Mlp {
    let mut out = net.clone();
    let Some(first) = out.layers.first_mut() else {
        return out;
    };
    let inp = first.in_dim;
    debug_assert_eq!(inp, mean.len());
    for (row, b) in first.weight.chunks_exact_mut(inp).zip(&mut first.bias) {
        let mut shift = 0.0f64;
        for ((w, &m), &s) in row.iter_mut().zip(mean).zip(std) {
            let scaled = *w as f64 / s as f64;
            shift += scaled * m as f64;
            *w = scaled as f32;
        }
        *b = (*b as f64 - shift) as f32;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mlp::OutputActivation;
    use crate::rng::Rng;

    #[test]
    fn welford_matches_the_two_pass_mean_and_variance_whatever_the_batching() {
        let mut rng = Rng::new(7);
        let (rows, dim) = (1_000, 3);
        let x: Vec<f32> = (0..rows * dim)
            .map(|k| rng.uniform_range(-1.0, 1.0) as f32 * (k % dim + 1) as f32 + (k % dim) as f32)
            .collect();
        let mut whole = RunningStats::new(dim);
        whole.update(&x);
        let mut parts = RunningStats::new(dim);
        for c in x.chunks(7 * dim) {
            parts.update(c);
        }
        assert_eq!(whole, parts);
        let (mean, std) = whole.moments(0.0);
        for d in 0..dim {
            let col: Vec<f64> = (0..rows).map(|r| x[r * dim + d] as f64).collect();
            let m = col.iter().sum::<f64>() / rows as f64;
            let var = col.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / rows as f64;
            assert!((mean[d] as f64 - m).abs() < 1e-6, "mean {d}");
            assert!((std[d] as f64 - var.sqrt()).abs() < 1e-5, "std {d}");
        }
        // The floor applies to a constant feature, and nothing seen is the identity.
        let mut flat = RunningStats::new(1);
        flat.update(&[0.25, 0.25, 0.25]);
        assert_eq!(flat.moments(0.1), (vec![0.25], vec![0.1]));
        assert_eq!(RunningStats::new(2).moments(0.1), (vec![0.0; 2], vec![1.0; 2]));
    }

    #[test]
    fn the_folded_net_of_raw_inputs_equals_the_net_of_normalised_inputs() {
        let mut rng = Rng::new(3);
        let mut net = Mlp::new_random(&[5, 8, 2], OutputActivation::Tanh, &mut rng);
        net.set_bounds(&[-1.0, -2.0], &[1.0, 2.0]);
        let mean = [0.3, -0.2, 0.0, 0.9, -0.5];
        let std = [0.1, 0.5, 1.0, 0.25, 2.0];
        let folded = fold_into_first_layer(&net, &mean, &std);
        for _ in 0..50 {
            let raw: Vec<f32> = (0..5).map(|_| rng.uniform_range(-1.0, 1.0) as f32).collect();
            let mut z = raw.clone();
            normalise(&mut z, &mean, &std);
            let (mut a, mut b) = ([0.0f32; 2], [0.0f32; 2]);
            net.forward(&z, &mut a);
            folded.forward(&raw, &mut b);
            for k in 0..2 {
                assert!((a[k] - b[k]).abs() < 1e-5, "{a:?} vs {b:?}");
            }
        }
        // The identity moments fold to the same net, bit for bit.
        assert_eq!(fold_into_first_layer(&net, &[0.0; 5], &[1.0; 5]), net);
    }
}

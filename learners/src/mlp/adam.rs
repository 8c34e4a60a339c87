//! Adam (Kingma and Ba 2015) over an MLP's parameters, with bias correction.

use super::{Grads, Mlp, train};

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

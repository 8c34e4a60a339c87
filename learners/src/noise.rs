//! Ornstein-Uhlenbeck exploration noise with a linearly annealed sigma.

use serde::{Deserialize, Serialize};

use crate::rng::Rng;

/// `x <- x + theta (mu - x) dt + sigma(t) sqrt(dt) N(0, 1)`, one process per action dimension per
/// environment; `sigma(t)` goes linearly from `sigma_start` to `sigma_end` over `anneal_steps`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct OuNoise {
    /// Mean reversion rate.
    pub theta: f64,
    /// Long-run mean.
    pub mu: f64,
    /// Time step.
    pub dt: f64,
    /// Sigma at step 0.
    pub sigma_start: f64,
    /// Sigma after annealing.
    pub sigma_end: f64,
    /// Steps over which sigma is annealed.
    pub anneal_steps: u64,
    /// Current state, `[N * act_dim]`.
    pub x: Vec<f64>,
}

impl OuNoise {
    /// Zero-initialised processes for `n` values.
    pub fn new(n: usize, theta: f64, dt: f64, sigma_start: f64, sigma_end: f64, anneal_steps: u64) -> Self {
        Self {
            theta,
            mu: 0.0,
            dt,
            sigma_start,
            sigma_end,
            anneal_steps,
            x: vec![0.0; n],
        }
    }

    /// Sigma at global step `t`.
    pub fn sigma(&self, t: u64) -> f64 {
        if self.anneal_steps == 0 {
            return self.sigma_end;
        }
        let f = (t as f64 / self.anneal_steps as f64).min(1.0);
        self.sigma_start + f * (self.sigma_end - self.sigma_start)
    }

    /// Advance every process one step at global step `t`.
    pub fn sample(&mut self, t: u64, rng: &mut Rng) -> &[f64] {
        let sigma = self.sigma(t);
        for x in &mut self.x {
            *x += self.theta * (self.mu - *x) * self.dt + sigma * self.dt.sqrt() * rng.normal();
        }
        &self.x
    }

    /// Reset the processes of environment `env` (`act_dim` values each) to the mean.
    pub fn reset_env(&mut self, env: usize, act_dim: usize) {
        for x in &mut self.x[env * act_dim..(env + 1) * act_dim] {
            *x = self.mu;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn anneals_and_has_the_ou_stationary_variance() {
        let n = OuNoise::new(1, 0.15, 1.0, 0.3, 0.1, 500_000);
        assert_eq!(n.sigma(0), 0.3);
        assert!((n.sigma(250_000) - 0.2).abs() < 1e-12);
        assert_eq!(n.sigma(10_000_000), 0.1);
        // Discrete OU with dt=1: x' = (1 - theta) x + sigma e; Var = sigma^2 / (1 - (1-theta)^2).
        let mut p = OuNoise::new(1, 0.15, 1.0, 0.3, 0.3, 0);
        let mut rng = Rng::new(2);
        let (mut s, mut s2, k) = (0.0, 0.0, 400_000);
        for _ in 0..k {
            let x = p.sample(0, &mut rng)[0];
            s += x;
            s2 += x * x;
        }
        let var = s2 / k as f64 - (s / k as f64).powi(2);
        let want = 0.09 / (1.0 - 0.85f64 * 0.85);
        assert!((var - want).abs() / want < 0.05, "{var} vs {want}");
    }
}

//! Priors over options P(s, o): the high-level policy's view the search starts from.

use crate::options::{EgoObs, MAX_OPTIONS};

/// A prior over a set's options; entries outside `allowed` must be 0 and the rest sum to 1.
pub trait PriorSource: Send + Sync {
    fn name(&self) -> &str;
    fn prior(&self, obs: &EgoObs, allowed: u8, out: &mut [f32; MAX_OPTIONS]);
    /// A value estimate V(s) = max over allowed options of Q(s, o), where the prior has a
    /// Q-function (the learned one); used by `leaf = "value"` instead of rollouts.
    fn value(&self, _obs: &EgoObs, _allowed: u8) -> Option<f32> {
        None
    }
    /// Whether `value` gives estimates (then `leaf = "value"` never rolls out).
    fn has_value(&self) -> bool {
        false
    }
    /// Whether `prior` and `value` read `EgoObs::features` (`true` is always correct).
    fn reads_features(&self) -> bool {
        true
    }
}

fn normalise(out: &mut [f32; MAX_OPTIONS], allowed: u8) {
    let total: f32 = out.iter().sum();
    if total > 0.0 && total.is_finite() {
        out.iter_mut().for_each(|p| *p /= total);
    } else {
        // Degenerate weights: fall back to uniform over the allowed options.
        let n = allowed.count_ones().max(1) as f32;
        for (o, p) in out.iter_mut().enumerate() {
            *p = if allowed & (1 << o) != 0 { 1.0 / n } else { 0.0 };
        }
    }
}

/// Equal prior on every allowed option ("Uniform").
pub struct Uniform;

impl PriorSource for Uniform {
    fn name(&self) -> &str {
        "uniform"
    }
    fn reads_features(&self) -> bool {
        false
    }
    fn prior(&self, _obs: &EgoObs, allowed: u8, out: &mut [f32; MAX_OPTIONS]) {
        for (o, p) in out.iter_mut().enumerate() {
            *p = if allowed & (1 << o) != 0 { 1.0 } else { 0.0 };
        }
        normalise(out, allowed);
    }
}

/// A fixed prior that prefers the default "stay in lane" option everywhere ("Manual").
pub struct Manual {
    pub default: usize,
    /// Weight of the default option; the others share the rest equally.
    pub default_weight: f32,
}

impl PriorSource for Manual {
    fn name(&self) -> &str {
        "manual"
    }
    fn reads_features(&self) -> bool {
        false
    }
    fn prior(&self, _obs: &EgoObs, allowed: u8, out: &mut [f32; MAX_OPTIONS]) {
        let others = (allowed & !(1 << self.default)).count_ones() as f32;
        let default_allowed = allowed & (1 << self.default) != 0;
        for (o, p) in out.iter_mut().enumerate() {
            *p = if allowed & (1 << o) == 0 {
                0.0
            } else if o == self.default {
                self.default_weight
            } else if default_allowed {
                (1.0 - self.default_weight) / others.max(1.0)
            } else {
                1.0
            };
        }
        normalise(out, allowed);
    }
}

/// softmax(q / temperature) over the allowed options, from any Q-function of the features
/// (the learned DQN's, in practice).
pub struct Softmax<F: Fn(&[f32], &mut [f32]) + Send + Sync> {
    pub q: F,
    pub temperature: f32,
    pub name: String,
}

impl<F: Fn(&[f32], &mut [f32]) + Send + Sync> PriorSource for Softmax<F> {
    fn name(&self) -> &str {
        &self.name
    }
    fn prior(&self, obs: &EgoObs, allowed: u8, out: &mut [f32; MAX_OPTIONS]) {
        let mut q = [0.0f32; MAX_OPTIONS];
        (self.q)(obs.features, &mut q);
        let mut max = f32::NEG_INFINITY;
        for o in 0..MAX_OPTIONS {
            if allowed & (1 << o) != 0 {
                max = max.max(q[o]);
            }
        }
        for o in 0..MAX_OPTIONS {
            out[o] = if allowed & (1 << o) != 0 {
                // Not `f32::exp`: the C library's bits differ between systems and CPUs.
                tamp_learners::math::exp((q[o] - max) / self.temperature)
            } else {
                0.0
            };
        }
        normalise(out, allowed);
    }
    fn value(&self, obs: &EgoObs, allowed: u8) -> Option<f32> {
        let mut q = [0.0f32; MAX_OPTIONS];
        (self.q)(obs.features, &mut q);
        // Where no option may start the node is a dead end for the search; its best Q over
        // all options still estimates it (and keeps valued searches free of rollouts).
        let allowed = if allowed == 0 { u8::MAX } else { allowed };
        (0..MAX_OPTIONS)
            .filter(|o| allowed & (1 << o) != 0)
            .map(|o| q[o])
            .reduce(f32::max)
    }
    fn has_value(&self) -> bool {
        true
    }
}

//! A preallocated struct-of-arrays ring buffer of transitions with seeded uniform sampling.

use crate::rng::Rng;

/// One sampled minibatch, struct-of-arrays, row-major; buffers are reused between samples.
#[derive(Clone, Debug, Default)]
pub struct Batch {
    /// `[B, obs_dim]`.
    pub obs: Vec<f32>,
    /// `[B, act_dim]` (continuous) or `[B, 1]` holding the discrete index as `f32`.
    pub act: Vec<f32>,
    /// `[B]`.
    pub reward: Vec<f32>,
    /// `[B, obs_dim]`: the state reached (the pre-reset final observation on episode ends).
    pub next_obs: Vec<f32>,
    /// `[B]`: the bootstrap multiplier, `gamma^duration` times 0 on termination and 1 otherwise.
    pub discount: Vec<f32>,
}

/// Ring buffer of `(obs, act, reward, next_obs, discount)`; the oldest entries are overwritten.
#[derive(Clone, Debug, PartialEq)]
pub struct ReplayBuffer {
    pub(crate) capacity: usize,
    pub(crate) obs_dim: usize,
    pub(crate) act_dim: usize,
    pub(crate) obs: Vec<f32>,
    pub(crate) act: Vec<f32>,
    pub(crate) reward: Vec<f32>,
    pub(crate) next_obs: Vec<f32>,
    pub(crate) discount: Vec<f32>,
    /// Next slot to write.
    pub(crate) head: usize,
    /// Number of valid entries.
    pub(crate) len: usize,
}

impl ReplayBuffer {
    /// A buffer of `capacity` transitions, all memory allocated up front.
    pub fn new(capacity: usize, obs_dim: usize, act_dim: usize) -> Self {
        let capacity = capacity.max(1);
        Self {
            capacity,
            obs_dim,
            act_dim,
            obs: vec![0.0; capacity * obs_dim],
            act: vec![0.0; capacity * act_dim],
            reward: vec![0.0; capacity],
            next_obs: vec![0.0; capacity * obs_dim],
            discount: vec![0.0; capacity],
            head: 0,
            len: 0,
        }
    }

    /// Number of stored transitions.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether nothing is stored.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Capacity in transitions.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Append one transition (overwrites the oldest when full).
    pub fn push(&mut self, obs: &[f32], act: &[f32], reward: f32, next_obs: &[f32], discount: f32) {
        let (i, o, a) = (self.head, self.obs_dim, self.act_dim);
        self.obs[i * o..(i + 1) * o].copy_from_slice(obs);
        self.act[i * a..(i + 1) * a].copy_from_slice(act);
        self.reward[i] = reward;
        self.next_obs[i * o..(i + 1) * o].copy_from_slice(next_obs);
        self.discount[i] = discount;
        self.head = (self.head + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
    }

    /// Sample `batch_size` transitions uniformly with replacement into `out`.
    /// Returns `false` (and leaves `out` untouched) when the buffer is empty.
    pub fn sample(&self, batch_size: usize, rng: &mut Rng, out: &mut Batch) -> bool {
        if self.len == 0 {
            return false;
        }
        let (o, a) = (self.obs_dim, self.act_dim);
        out.obs.resize(batch_size * o, 0.0);
        out.act.resize(batch_size * a, 0.0);
        out.reward.resize(batch_size, 0.0);
        out.next_obs.resize(batch_size * o, 0.0);
        out.discount.resize(batch_size, 0.0);
        for b in 0..batch_size {
            let i = rng.below(self.len);
            out.obs[b * o..(b + 1) * o].copy_from_slice(&self.obs[i * o..(i + 1) * o]);
            out.act[b * a..(b + 1) * a].copy_from_slice(&self.act[i * a..(i + 1) * a]);
            out.reward[b] = self.reward[i];
            out.next_obs[b * o..(b + 1) * o].copy_from_slice(&self.next_obs[i * o..(i + 1) * o]);
            out.discount[b] = self.discount[i];
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ring_overwrites_oldest_and_sampling_is_seeded_and_uniform() {
        let mut rb = ReplayBuffer::new(4, 2, 1);
        for k in 0..6 {
            let x = k as f32;
            rb.push(&[x, -x], &[x], x, &[x + 0.5, 0.0], 0.99);
        }
        assert_eq!(rb.len(), 4);
        // Slots hold transitions 4, 5, 2, 3.
        assert_eq!(rb.reward, vec![4.0, 5.0, 2.0, 3.0]);
        let mut b1 = Batch::default();
        let mut b2 = Batch::default();
        assert!(rb.sample(1000, &mut Rng::new(9), &mut b1));
        assert!(rb.sample(1000, &mut Rng::new(9), &mut b2));
        assert_eq!(b1.obs, b2.obs);
        for (j, r) in b1.reward.iter().enumerate() {
            assert!((2.0..=5.0).contains(r));
            assert_eq!(b1.obs[2 * j], *r);
            assert_eq!(b1.obs[2 * j + 1], -*r);
            assert_eq!(b1.next_obs[2 * j], *r + 0.5);
        }
        let mut counts = [0; 6];
        for r in &b1.reward {
            counts[*r as usize] += 1;
        }
        assert!(counts[2..].iter().all(|&c| (200..300).contains(&c)), "{counts:?}");
        assert!(!ReplayBuffer::new(3, 1, 1).sample(2, &mut Rng::new(0), &mut b1));
    }
}

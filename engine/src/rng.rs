//! A small counter-seeded generator for world generation.
//!
//! Worlds must be a pure function of (seed, world index, episode), stable across library
//! versions, batch sizes and thread counts, so the engine owns its generator (SplitMix64,
//! Steele et al. 2014) instead of depending on `rand`'s algorithm choices.

/// SplitMix64: 64 bits of state, passes BigCrush, trivially seekable by construction.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Rng {
    state: u64,
}

const GOLDEN: u64 = 0x9E37_79B9_7F4A_7C15;

/// The SplitMix64 output function, also a good 64-bit mixer.
#[inline]
pub const fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng {
            state: mix64(seed ^ 0x005E_ED0F_7A3D),
        }
    }

    /// The generator for one world's episode; independent streams for distinct triples.
    pub fn for_world(seed: u64, world_index: u64, episode: u32) -> Self {
        let a = mix64(seed.wrapping_add(GOLDEN));
        let b = mix64(a ^ world_index.wrapping_mul(0xD6E8_FEB8_6659_FD93));
        Rng::new(b ^ (u64::from(episode)).wrapping_mul(0xA076_1D64_78BD_642F))
    }

    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(GOLDEN);
        mix64(self.state)
    }

    /// Uniform in [0, 1) with 24 bits of precision.
    #[inline]
    pub fn unit_f32(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 * (1.0 / (1u64 << 24) as f32)
    }

    /// Uniform in [lo, hi).
    #[inline]
    pub fn range_f32(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.unit_f32()
    }

    /// Uniform integer in [0, n); n > 0. Lemire's multiply-shift (bias below 2^-32 for our n).
    #[inline]
    pub fn below(&mut self, n: u32) -> u32 {
        (((self.next_u64() >> 32) * u64::from(n)) >> 32) as u32
    }

    /// True with probability p.
    #[inline]
    pub fn chance(&mut self, p: f32) -> bool {
        self.unit_f32() < p
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splitmix_matches_reference_vector() {
        // Reference: SplitMix64 seeded with 0 yields 0xE220A8397B1DCDAF first (Vigna's splitmix64.c).
        let mut state = 0u64;
        state = state.wrapping_add(GOLDEN);
        assert_eq!(mix64(state), 0xE220_A839_7B1D_CDAF);
    }

    #[test]
    fn streams_differ_and_repeat() {
        let a: Vec<u64> = (0..4).map(|_| Rng::for_world(1, 2, 3).next_u64()).collect();
        assert!(a.windows(2).all(|w| w[0] == w[1]));
        assert_ne!(
            Rng::for_world(1, 2, 3).next_u64(),
            Rng::for_world(1, 3, 3).next_u64()
        );
        assert_ne!(
            Rng::for_world(1, 2, 3).next_u64(),
            Rng::for_world(1, 2, 4).next_u64()
        );
        assert_ne!(
            Rng::for_world(1, 2, 3).next_u64(),
            Rng::for_world(2, 2, 3).next_u64()
        );
    }

    #[test]
    fn below_and_unit_are_in_range_and_roughly_uniform() {
        let mut r = Rng::new(7);
        let mut counts = [0u32; 6];
        for _ in 0..60_000 {
            counts[r.below(6) as usize] += 1;
            let u = r.unit_f32();
            assert!((0.0..1.0).contains(&u));
        }
        for c in counts {
            assert!((9_400..10_600).contains(&c), "{counts:?}");
        }
    }
}

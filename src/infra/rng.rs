//! A tiny, portable, seedable random number generator (SplitMix64).
//!
//! Kept in-tree so that a (seed, index) pair gives the same draws on every platform and every
//! version of every dependency: the dataset's reproducibility rests on it.

#[derive(Clone, Debug)]
pub struct SplitMix64 {
    state: u64,
}

impl SplitMix64 {
    pub fn new(seed: u64) -> Self {
        Self { state: seed }
    }

    /// The stream for instance `index` of a batch seeded with `seed`: independent of the batch size,
    /// so instance `i` can be re-drawn alone.
    pub fn for_instance(seed: u64, index: u64) -> Self {
        let mut mix = Self::new(seed ^ 0x9E37_79B9_7F4A_7C15u64.wrapping_mul(index.wrapping_add(1)));
        // Burn a few outputs so nearby (seed, index) pairs decorrelate.
        let s = mix.next_u64() ^ index.rotate_left(17);
        Self::new(s)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1) with 53 bits.
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next_f64()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn instance_streams_are_reproducible_and_distinct() {
        let a: Vec<u64> = (0..4).map(|_| SplitMix64::for_instance(7, 3).next_u64()).collect();
        assert!(a.windows(2).all(|w| w[0] == w[1]));
        assert_ne!(SplitMix64::for_instance(7, 3).next_u64(), SplitMix64::for_instance(7, 4).next_u64());
        assert_ne!(SplitMix64::for_instance(7, 3).next_u64(), SplitMix64::for_instance(8, 3).next_u64());
        let mut r = SplitMix64::new(1);
        let mean: f64 = (0..10_000).map(|_| r.next_f64()).sum::<f64>() / 10_000.0;
        assert!((mean - 0.5).abs() < 0.02, "mean {mean}");
    }
}

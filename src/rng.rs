//! The one hand-written random generator: SplitMix64 (Steele, Lea & Flood 2014, with Vigna's
//! finaliser constants).
//!
//! Why not `rand`: the measuring core must draw the same numbers on every build, and `rand`
//! documents its `StdRng` as not reproducible across its versions; a RANSAC sample or a
//! background start that moved with a dependency update would move the reported areas. The
//! core also stays free of `rand`, which only the `synth` feature needs. `synth` draws its
//! scenes from `rand_pcg` and its per-pixel grain from this generator: one add and two
//! multiply-xorshifts per 64 bits, and another generator would change every committed frame
//! digest (`default_hard_and_bright_frames_are_unchanged`).

/// SplitMix64's state; the seed is the initial state.
pub(crate) struct SplitMix64(pub(crate) u64);

impl SplitMix64 {
    #[inline]
    pub(crate) fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in 0..n by Lemire's multiply-shift (bias below 2⁻³² for n < 2³²).
    pub(crate) fn below(&mut self, n: usize) -> usize {
        ((self.next_u64() as u128 * n as u128) >> 64) as usize
    }

    /// Uniform in [-1, 1), from the top 24 bits (an f32's precision).
    #[cfg(feature = "synth")]
    #[inline]
    pub(crate) fn sym_f32(&mut self) -> f32 {
        ((self.next_u64() >> 40) as f32) * (2.0 / 16_777_216.0) - 1.0
    }

    /// Approximately standard normal: the Irwin–Hall sum of the four 16-bit parts of one draw.
    #[cfg(feature = "synth")]
    #[inline]
    pub(crate) fn gauss_f32(&mut self) -> f32 {
        let z = self.next_u64();
        let s = (z & 0xFFFF) + ((z >> 16) & 0xFFFF) + ((z >> 32) & 0xFFFF) + (z >> 48);
        (s as f32 * (1.0 / 65536.0) - 2.0) * 1.732_050_8
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The reference outputs for seed 1234567 (Rosetta Code's SplitMix64 task), so the
    /// sequence every seed in orifice relies on cannot drift.
    #[test]
    fn matches_the_reference_sequence() {
        let mut r = SplitMix64(1_234_567);
        let got: Vec<u64> = (0..5).map(|_| r.next_u64()).collect();
        assert_eq!(
            got,
            [
                6_457_827_717_110_365_317,
                3_203_168_211_198_807_973,
                9_817_491_932_198_370_423,
                4_593_380_528_125_082_431,
                16_408_922_859_458_223_821,
            ]
        );
    }

    #[test]
    fn below_stays_in_range_and_reaches_every_value() {
        let mut r = SplitMix64(7);
        let mut seen = [0usize; 7];
        for _ in 0..7000 {
            seen[r.below(7)] += 1;
        }
        assert!(seen.iter().all(|&c| (800..1200).contains(&c)), "{seen:?}");
    }
}

//! A small, seeded, portable PRNG (no floats, no platform dependence).
//!
//! `SplitMix64` expands seeds; `Pcg32` (O'Neill's PCG-XSH-RR 64/32) draws numbers. Both give
//! the same stream on every target, so a baseline run on the host and on the MCU agree.

/// SplitMix64: used to derive independent seeds from one seed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct SplitMix64(u64);

impl SplitMix64 {
    /// A generator seeded with `seed`.
    pub const fn new(seed: u64) -> Self {
        Self(seed)
    }

    /// The next 64-bit output.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
}

/// Mixes a seed with a stream index into a new, well-spread seed.
pub fn derive_seed(seed: u64, stream: u64) -> u64 {
    let mut s = SplitMix64::new(seed ^ stream.wrapping_mul(0xD1B5_4A32_D192_ED03));
    s.next_u64()
}

/// The three seed streams of every experiment (docs/DESIGN.md §11): training episodes,
/// the validation episodes that pick a checkpoint, and the test episodes every reported
/// figure rests on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[serde(rename_all = "lowercase")]
pub enum Stream {
    /// Training episodes.
    Train = 1,
    /// Checkpoint selection.
    Validation = 2,
    /// Reported figures (and the flight controller's missions).
    Test = 3,
}

/// Episode indices per stream: `index` is taken modulo this (never reached in practice).
pub const STREAM_LEN: u64 = 1 << 56;

/// The reset seed of episode `index` of `stream` with base seed `base`:
/// `derive_seed(base, stream << 56 | index)`. For one `base`, [`derive_seed`] is a bijection
/// of `u64` (an odd multiply, an xor, an add and SplitMix64's invertible finaliser), so the
/// streams are disjoint by construction for `index < 2^56`.
pub fn episode_seed(stream: Stream, base: u64, index: u64) -> u64 {
    derive_seed(base, ((stream as u64) << 56) | (index % STREAM_LEN))
}

/// PCG-XSH-RR 64/32.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Pcg32 {
    state: u64,
    inc: u64,
}

impl Pcg32 {
    const MUL: u64 = 6_364_136_223_846_793_005;

    /// A generator seeded with `seed` (stream derived from the seed too).
    pub fn new(seed: u64) -> Self {
        let mut sm = SplitMix64::new(seed);
        let mut rng = Self {
            state: 0,
            inc: (sm.next_u64() << 1) | 1,
        };
        rng.next_u32();
        rng.state = rng.state.wrapping_add(sm.next_u64());
        rng.next_u32();
        rng
    }

    /// The next 32-bit output.
    pub fn next_u32(&mut self) -> u32 {
        let old = self.state;
        self.state = old.wrapping_mul(Self::MUL).wrapping_add(self.inc);
        let xorshifted = (((old >> 18) ^ old) >> 27) as u32;
        let rot = (old >> 59) as u32;
        xorshifted.rotate_right(rot)
    }

    /// A uniform integer in `0..n` (Lemire's multiply-shift; `n = 0` gives 0).
    pub fn below(&mut self, n: u32) -> u32 {
        ((u64::from(self.next_u32()) * u64::from(n)) >> 32) as u32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splitmix_reference_values() {
        // Reference outputs of SplitMix64 seeded with 0 (Vigna's C implementation).
        let mut s = SplitMix64::new(0);
        assert_eq!(s.next_u64(), 0xE220_A839_7B1D_CDAF);
        assert_eq!(s.next_u64(), 0x6E78_9E6A_A1B9_65F4);
    }

    #[test]
    fn below_stays_in_range_and_covers_it() {
        let mut r = Pcg32::new(7);
        let mut seen = [0u32; 7];
        for _ in 0..7000 {
            let v = r.below(7) as usize;
            assert!(v < 7);
            seen[v] += 1;
        }
        assert!(seen.iter().all(|&c| c > 800), "{seen:?}");
        assert_eq!(r.below(0), 0);
    }

    #[test]
    fn same_seed_same_stream() {
        let mut a = Pcg32::new(42);
        let mut b = Pcg32::new(42);
        for _ in 0..100 {
            assert_eq!(a.next_u32(), b.next_u32());
        }
        assert_ne!(Pcg32::new(1).next_u32(), Pcg32::new(2).next_u32());
    }
}

//! Seeded random streams of the trainer, with state that a checkpoint can restore exactly.
//!
//! Only `next_u32` / `next_u64` of ChaCha8 are used; the mapping to ranges is written here, so
//! the streams do not change with `rand`'s distribution code.

use rand_chacha::rand_core::{Rng as _, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Independent streams derived from the master seed (ChaCha stream ids).
pub mod stream {
    /// Network initialisation.
    pub const INIT: u64 = 1;
    /// Epsilon draws and random legal actions.
    pub const ACT: u64 = 2;
    /// Replay sampling.
    pub const REPLAY: u64 = 3;
}

/// A ChaCha8 stream.
#[derive(Clone, Debug, PartialEq)]
pub struct Rng(ChaCha8Rng);

/// Everything needed to continue a stream where it stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct RngState {
    /// ChaCha key.
    pub seed: [u8; 32],
    /// ChaCha stream id.
    pub stream: u64,
    /// Position in the stream, in 32-bit words.
    pub word_pos: u128,
}

impl Rng {
    /// Stream `stream` of master seed `seed`.
    pub fn new(seed: u64, stream: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(stream);
        Self(rng)
    }

    /// Uniform in `0..n` (Lemire's multiply-and-reject; unbiased). `n` must be > 0.
    pub fn below(&mut self, n: usize) -> usize {
        debug_assert!(n > 0);
        let n = n as u64;
        loop {
            let m = (self.0.next_u64() as u128) * (n as u128);
            let low = m as u64;
            if low >= n.wrapping_neg() % n {
                return (m >> 64) as usize;
            }
        }
    }

    /// Uniform in [0, 1) with 24 bits.
    pub fn unit_f32(&mut self) -> f32 {
        (self.0.next_u32() >> 8) as f32 * (1.0 / (1u32 << 24) as f32)
    }

    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.unit_f32()
    }

    /// The raw next 64 bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0.next_u64()
    }

    /// Snapshot of the stream position.
    pub fn state(&self) -> RngState {
        RngState {
            seed: self.0.get_seed(),
            stream: self.0.get_stream(),
            word_pos: self.0.get_word_pos(),
        }
    }

    /// Continues a stream from a snapshot.
    pub fn from_state(s: &RngState) -> Self {
        let mut rng = ChaCha8Rng::from_seed(s.seed);
        rng.set_stream(s.stream);
        rng.set_word_pos(s.word_pos);
        Self(rng)
    }
}

/// The reset seed of training episode `index`: episode `index` of the training stream
/// ([`host_common::seeds`]) of master seed `seed`, disjoint from the validation and test
/// streams.
pub fn episode_seed(seed: u64, index: u64) -> u64 {
    host_common::seeds::episode_seed(host_common::seeds::Stream::Train, seed, index)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn state_round_trip_continues_the_stream() {
        let mut a = Rng::new(42, stream::ACT);
        for _ in 0..37 {
            a.next_u64();
        }
        let mut b = Rng::from_state(&a.state());
        for _ in 0..100 {
            assert_eq!(a.next_u64(), b.next_u64());
        }
    }

    #[test]
    fn below_stays_in_range_and_covers_it() {
        let mut r = Rng::new(1, 0);
        let mut seen = [false; 7];
        for _ in 0..1000 {
            let k = r.below(7);
            seen[k] = true;
        }
        assert!(seen.iter().all(|&s| s));
        assert_eq!(r.below(1), 0);
    }

    #[test]
    fn training_episodes_are_not_the_evaluation_episodes() {
        use host_common::seeds::{episode_seed as stream_seed, Stream};
        for i in 0..100 {
            for j in 0..100 {
                assert_ne!(episode_seed(1, i), stream_seed(Stream::Validation, 1, j));
                assert_ne!(episode_seed(1, i), stream_seed(Stream::Test, 1, j));
            }
            assert_eq!(episode_seed(1, i), episode_seed(1, i));
        }
        assert_ne!(episode_seed(1, 0), episode_seed(2, 0));
    }

    #[test]
    fn streams_differ() {
        let mut a = Rng::new(5, stream::ACT);
        let mut b = Rng::new(5, stream::REPLAY);
        assert_ne!(a.next_u64(), b.next_u64());
    }
}

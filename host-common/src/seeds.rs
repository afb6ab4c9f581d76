//! The three seed streams of every experiment (docs/DESIGN.md §11).
//!
//! Episode `i` of a stream resets the world (its start under [`policy_core::Starts::Random`])
//! and the policy with `episode_seed(stream, base, i) = derive_seed(base, stream << 56 | i)`.
//!
//! - [`Stream::Train`]: training episodes; `base` is the run's training seed.
//! - [`Stream::Validation`]: the held-out episodes on which a run picks `best.ckpt`; `base` is
//!   the run's training seed.
//! - [`Stream::Test`]: the episodes every reported figure rests on (`eval`, `sweep`,
//!   `reproduce`, `firmware-sim run`); `base` is the evaluation seed (`--seed` / `--eval-seed`).
//!
//! For one `base`, `derive_seed(base, .)` is a bijection of `u64` (an odd multiply, an xor, an
//! add and SplitMix64's invertible finaliser), so distinct `(stream, i)` give distinct seeds:
//! the streams are disjoint by construction, not by chance, for `i < 2^56`. With different bases
//! (a run's seed against another evaluation seed) two seeds coincide with probability 2^-64 per
//! pair.

pub use policy_core::rng::{episode_seed, Stream, STREAM_LEN};

/// A description of the streams for a JSON record.
pub fn describe(train_seed: Option<u64>, test_seed: Option<u64>) -> serde_json::Value {
    serde_json::json!({
        "rule": "episode i of a stream resets with derive_seed(base, stream << 56 | i)",
        "train": train_seed.map(|b| serde_json::json!({"stream": Stream::Train as u64, "base": b})),
        "validation": train_seed.map(|b| serde_json::json!({"stream": Stream::Validation as u64, "base": b})),
        "test": test_seed.map(|b| serde_json::json!({"stream": Stream::Test as u64, "base": b})),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use policy_core::rng::derive_seed;
    use std::collections::HashSet;

    #[test]
    fn the_three_streams_are_disjoint() {
        for base in [0u64, 1, 2, 0xDEAD_BEEF, u64::MAX] {
            let mut seen = HashSet::new();
            for s in [Stream::Train, Stream::Validation, Stream::Test] {
                for i in 0..20_000 {
                    assert!(
                        seen.insert(episode_seed(s, base, i)),
                        "{s:?} {i} repeats a seed"
                    );
                }
            }
        }
        // Different bases: the test stream of one evaluation seed against another run's
        // training and validation streams.
        let mut seen = HashSet::new();
        for base in 1..=5u64 {
            for s in [Stream::Train, Stream::Validation, Stream::Test] {
                for i in 0..5_000 {
                    assert!(seen.insert(episode_seed(s, base, i)));
                }
            }
        }
    }

    #[test]
    fn seeds_are_a_pure_function_of_stream_base_and_index() {
        assert_eq!(
            episode_seed(Stream::Test, 1, 7),
            episode_seed(Stream::Test, 1, 7)
        );
        assert_ne!(
            episode_seed(Stream::Test, 1, 7),
            episode_seed(Stream::Test, 2, 7)
        );
        assert_eq!(
            episode_seed(Stream::Validation, 9, 3),
            derive_seed(9, (2 << 56) | 3)
        );
    }
}

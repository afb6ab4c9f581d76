//! RW: a uniformly random legal action (paper §IV).

use super::Policy;
use crate::rng::{derive_seed, Pcg32};
use crate::shield::{Action, ActionMask};
use crate::world::World;

/// Random walk with its own seeded PRNG.
#[derive(Clone, Debug)]
pub struct RandomWalk {
    rng: Pcg32,
}

impl RandomWalk {
    /// A random walk whose stream is derived from `seed` (re-derived at each episode reset).
    pub fn new(seed: u64) -> Self {
        Self {
            rng: Pcg32::new(seed),
        }
    }
}

impl Policy for RandomWalk {
    fn name(&self) -> &'static str {
        "rw"
    }

    fn reset(&mut self, _world: &World, seed: u64) {
        self.rng = Pcg32::new(derive_seed(seed, 0x5257));
    }

    fn decide(&mut self, _world: &World, _u: usize, mask: &ActionMask) -> Action {
        let k = self.rng.below(mask.count());
        mask.nth_legal(k).unwrap_or(Action::IDLE)
    }
}

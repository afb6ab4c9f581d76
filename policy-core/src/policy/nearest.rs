//! NN: a random legal move, then schedule the nearest free cluster (paper §IV, Fig. 2a).

use super::{best_cluster, Policy};
use crate::rng::{derive_seed, Pcg32};
use crate::shield::{Action, ActionMask, Move};
use crate::world::World;

/// Nearest-neighbour baseline with its own seeded PRNG for the moves.
#[derive(Clone, Debug)]
pub struct NearestNeighbour {
    rng: Pcg32,
}

impl NearestNeighbour {
    /// A policy whose move stream is derived from `seed`.
    pub fn new(seed: u64) -> Self {
        Self {
            rng: Pcg32::new(seed),
        }
    }
}

impl Policy for NearestNeighbour {
    fn name(&self) -> &'static str {
        "nn"
    }

    fn reset(&mut self, _world: &World, seed: u64) {
        self.rng = Pcg32::new(derive_seed(seed, 0x4E4E));
    }

    fn decide(&mut self, world: &World, u: usize, mask: &ActionMask) -> Action {
        let Some(me) = world.uav(u) else {
            return Action::IDLE;
        };
        let n = world.config().grid_n;
        let moves = mask.moves_plain | mask.moves_sched;
        let k = self.rng.below(moves.count_ones());
        let mv = Move::ALL
            .into_iter()
            .filter(|m| moves & (1 << *m as u8) != 0)
            .nth(k as usize)
            .unwrap_or(Move::Hover);
        let next = mv.apply(me.cell, n).unwrap_or(me.cell);
        let schedule = if mask.moves_sched & (1 << mv as u8) != 0 {
            // Nearest = the smallest distance from the new cell's centre to the centroid.
            let here = crate::grid::cell_offset_m(world.config(), next);
            best_cluster(
                mask,
                |l| {
                    let c = world.cluster_centroid_m(l);
                    let (dx, dy) = (c[0] - here[0], c[1] - here[1]);
                    -(dx * dx + dy * dy)
                },
                f32::NEG_INFINITY,
            )
        } else {
            None
        };
        Action { mv, schedule }
    }
}

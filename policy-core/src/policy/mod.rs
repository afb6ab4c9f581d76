//! Policies: the paper's baselines (RW, GA, NN), a strong hand-designed Tour baseline, and the
//! slot runner, and [`QNetPolicy`] for trained networks (f32 or int8 model blobs). Every decision passes through the safety shield ([`crate::shield`]).

mod ga;
mod nearest;
mod qnet;
mod rw;
mod tour;

pub use ga::Greedy;
pub use nearest::NearestNeighbour;
pub use qnet::{QNetPolicy, QNetwork};
pub use rw::RandomWalk;
pub use tour::{Scores, Tour, WorldScores};

use crate::metrics::Metrics;
use crate::shield::{Action, ActionMask, Move};
use crate::world::{SlotReport, World};

/// A decision rule for one UAV at a time.
pub trait Policy {
    /// Short name (`rw`, `ga`, `nn`, `tour`, ...).
    fn name(&self) -> &'static str;

    /// Called at the start of each episode, after the world was reset.
    fn reset(&mut self, _world: &World, _seed: u64) {}

    /// The action of UAV `u`, given its shield mask. An illegal answer is replaced by the
    /// shield's fallback, so a policy cannot strand a UAV.
    fn decide(&mut self, world: &World, u: usize, mask: &ActionMask) -> Action;

    /// The action of UAV `u` from a policy that does not read the shield's mask to choose it
    /// (a plant that asks the UAV's flight controller over its link): a loop that gets one
    /// checks that action alone ([`World::act`]) and computes the mask only to replace a
    /// refused one. `None`, the default: the loop computes the mask and asks
    /// [`Policy::decide`]. Either way the same action reaches the world.
    fn decide_unmasked(&mut self, _world: &World, _u: usize) -> Option<Action> {
        None
    }
}

/// Runs one slot: every deciding UAV in index order asks `policy`, the shield filters, the
/// world steps. Returns the slot report.
pub fn step_slot<P: Policy + ?Sized>(world: &mut World, policy: &mut P) -> SlotReport {
    for u in 0..world.n_uavs() {
        if world.needs_decision(u) {
            let mask = world.mask(u);
            let a = policy.decide(world, u, &mask);
            world.act_masked(u, a, &mask);
        }
    }
    world.end_slot()
}

/// Resets the world and the policy with `seed`, runs one episode (paper mode) or mission,
/// and adds it to `metrics`.
pub fn run_episode<P: Policy + ?Sized>(
    world: &mut World,
    policy: &mut P,
    seed: u64,
    metrics: &mut Metrics,
) {
    world.reset(seed);
    policy.reset(world, seed);
    loop {
        let r = step_slot(world, policy);
        metrics.record(&r);
        if r.done {
            break;
        }
    }
    metrics.end_episode();
}

/// Among the moves allowed by `allowed` (bit per [`Move`]), the one that brings `from` closest
/// to `to` in Manhattan distance; ties go to the axis with the larger gap, then to index order.
pub fn step_toward(from: [u8; 2], to: [u8; 2], allowed: u8, n: u8) -> Option<Move> {
    let mut best: Option<(u32, u32, Move)> = None;
    let gap_x = from[0].abs_diff(to[0]);
    let gap_y = from[1].abs_diff(to[1]);
    for mv in Move::ALL {
        if allowed & (1 << mv as u8) == 0 {
            continue;
        }
        let Some(next) = mv.apply(from, n) else {
            continue;
        };
        let d = crate::grid::manhattan(next, to);
        let along_major = match mv {
            Move::East | Move::West => u32::from(gap_x < gap_y),
            Move::North | Move::South => u32::from(gap_y < gap_x),
            Move::Hover => 1,
        };
        let key = (d, along_major);
        if best.is_none_or(|(bd, bm, _)| key < (bd, bm)) {
            best = Some((d, along_major, mv));
        }
    }
    best.map(|(_, _, m)| m)
}

/// [`best_cluster`] over scores computed beforehand (`scores[l]` for cluster `l`, overwritten
/// here): the same cluster, found without a loop-carried comparison per cluster. Clusters that
/// are not free, not above `floor` or NaN drop out; the best remaining score wins, the lowest
/// index among equal ones (as `best_cluster`'s strict `>` in index order keeps the first).
pub(crate) fn best_cluster_of(
    mask: &ActionMask,
    scores: &mut [f32; crate::MAX_CLUSTERS],
    floor: f32,
) -> Option<u8> {
    let n = usize::from(mask.n_clusters).min(crate::MAX_CLUSTERS);
    let scores = scores.get_mut(..n)?;
    // `v > floor` is false for NaN: every value left is above the floor or -inf.
    for v in scores.iter_mut() {
        *v = if *v > floor { *v } else { f32::NEG_INFINITY };
    }
    // The claimed clusters (few: the other UAVs' grants of this slot) drop out.
    let mut taken = !mask.clusters & crate::shield::cluster_set(n);
    while taken != 0 {
        let l = taken.trailing_zeros() as usize;
        taken &= taken - 1;
        if let Some(v) = scores.get_mut(l) {
            *v = f32::NEG_INFINITY;
        }
    }
    // The maximum, eight lanes at a time (no NaN is left, so the order of the comparisons
    // does not change it).
    let mut lanes = [f32::NEG_INFINITY; 8];
    let chunks = scores.chunks_exact(8);
    let rest = chunks.remainder();
    for chunk in chunks {
        for (m, &v) in lanes.iter_mut().zip(chunk) {
            *m = if v > *m { v } else { *m };
        }
    }
    let best = lanes
        .iter()
        .chain(rest)
        .fold(f32::NEG_INFINITY, |m, &v| if v > m { v } else { m });
    if best == f32::NEG_INFINITY {
        // Nothing above the floor (a score of -inf never beats `best_cluster`'s floor either).
        return None;
    }
    scores.iter().position(|&v| v == best).map(|l| l as u8)
}

/// The free cluster maximising `score`, among those with `score > floor` (ties: lowest index).
pub(crate) fn best_cluster(
    mask: &ActionMask,
    mut score: impl FnMut(usize) -> f32,
    floor: f32,
) -> Option<u8> {
    let mut best: Option<(f32, u8)> = None;
    let n = u32::from(mask.n_clusters);
    let mut free = if n >= 64 {
        mask.clusters
    } else {
        mask.clusters & ((1u64 << n) - 1)
    };
    // The free clusters in index order, set bit by set bit.
    while free != 0 {
        let l = free.trailing_zeros() as usize;
        free &= free - 1;
        let s = score(l);
        if s > floor && best.is_none_or(|(bs, _)| s > bs) {
            best = Some((s, l as u8));
        }
    }
    best.map(|(_, l)| l)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// A score drawn from what matters to the comparisons: ties, signed zeros, infinities,
    /// NaN and ordinary values.
    fn score() -> impl Strategy<Value = f32> {
        prop_oneof![
            Just(0.0f32),
            Just(-0.0f32),
            Just(1.5f32),
            Just(f32::INFINITY),
            Just(f32::NEG_INFINITY),
            Just(f32::NAN),
            -100.0f32..100.0,
        ]
    }

    proptest! {
        /// The vectorised pick over scores computed beforehand is `best_cluster`'s: the same
        /// cluster (ties to the lowest index, NaN never, nothing at or below the floor) for
        /// every free set, floor and cluster count.
        #[test]
        fn best_cluster_of_is_best_cluster(
            scores in proptest::collection::vec(score(), crate::MAX_CLUSTERS),
            clusters in any::<u64>(),
            n in 0u8..=(crate::MAX_CLUSTERS as u8),
            floor in prop_oneof![Just(0.0f32), Just(f32::NEG_INFINITY), -50.0f32..50.0],
        ) {
            let mask = ActionMask { moves_plain: 1, moves_sched: 1, clusters, n_clusters: n };
            let mut table = [0.0f32; crate::MAX_CLUSTERS];
            table.copy_from_slice(&scores);
            let expected = best_cluster(&mask, |l| scores[l], floor);
            prop_assert_eq!(best_cluster_of(&mask, &mut table, floor), expected);
        }
    }
}

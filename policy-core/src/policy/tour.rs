//! Tour: a strong hand-designed baseline (beyond the paper; its conclusion suggests "a free
//! flight passing above these centroids").
//!
//! At each episode start the clusters are split among the UAVs: one short closed tour over all
//! centroid cells (nearest-neighbour construction, then 2-opt) is cut into `U` contiguous arcs
//! of equal size, and each UAV takes the arc nearest to where it starts, re-optimised as its own
//! closed tour. Scores trade the age a cluster would shed against the transmit power its
//! devices need: `g * delta_l * A_l - lambda * P_l / K` (`g` = [`DEFAULT_AGE_GAIN`]).
//!
//! - Motion: each slot the UAV heads for the centroid of its own free cluster with the best
//!   score seen from its cell (or, with [`Tour::circuit`], simply flies its closed tour
//!   centroid by centroid).
//! - Schedule: the free cluster with the best score from the UAV's new cell — the cluster below
//!   when power matters, the oldest near one when age does; nothing when no cluster is worth
//!   its power (`lambda > 0`).
//!
//! Heading for the best own cluster about halves GA's power at about GA's age on the `paper`
//! preset (docs/RESULTS.md, baselines); `Tour::circuit` flies the fixed circuit instead (its
//! figures are not recorded in this repository).

use heapless::Vec;

use super::{best_cluster, best_cluster_of, step_toward, Policy};
use crate::grid::{depot_cell, manhattan};
use crate::shield::{Action, ActionMask, Move};
use crate::world::World;
use crate::{MAX_CLUSTERS, MAX_UAVS};

/// Default weight of the age term against power in Tour's score (chosen on the `paper` preset at
/// lambda = 25; the runs that chose it were not recorded).
pub const DEFAULT_AGE_GAIN: f32 = 8.0;

/// The Tour baseline.
#[derive(Clone, Debug)]
pub struct Tour {
    lambda: f32,
    age_gain: f32,
    circuit: bool,
    tours: [Vec<u8, MAX_CLUSTERS>; MAX_UAVS],
    next: [usize; MAX_UAVS],
}

impl Tour {
    /// A tour policy that weighs power with `lambda` (use the reward's `lambda`).
    pub fn new(lambda: f32) -> Self {
        Self::with_age_gain(lambda, DEFAULT_AGE_GAIN)
    }

    /// As [`Tour::new`] with the age term scaled by `age_gain` (> 1 favours age).
    pub fn with_age_gain(lambda: f32, age_gain: f32) -> Self {
        Self {
            lambda,
            age_gain,
            circuit: false,
            tours: Default::default(),
            next: [0; MAX_UAVS],
        }
    }

    /// Fly the closed tour waypoint by waypoint instead of heading for the best own cluster.
    pub fn circuit(mut self, on: bool) -> Self {
        self.circuit = on;
        self
    }

    /// UAV `u`'s tour (cluster indices in flying order).
    pub fn tour(&self, u: usize) -> &[u8] {
        self.tours.get(u).map_or(&[], |t| t.as_slice())
    }

    fn plan(&mut self, world: &World) {
        let l = world.n_clusters();
        let mut cells: Vec<[u8; 2], MAX_CLUSTERS> = Vec::new();
        for c in 0..l {
            let _ = cells.push(world.centroid_cell(c));
        }
        let dist = |a: u8, b: u8| -> u32 {
            match (cells.get(usize::from(a)), cells.get(usize::from(b))) {
                (Some(&x), Some(&y)) => manhattan(x, y),
                _ => 0,
            }
        };
        // Nearest-neighbour tour from the cluster nearest to depot 0.
        let n = world.config().grid_n;
        let start_cell = depot_cell(n, 0);
        let mut order: Vec<u8, MAX_CLUSTERS> = Vec::new();
        let mut used = 0u64;
        let mut cur = (0..l)
            .min_by_key(|&c| cells.get(c).map_or(u32::MAX, |&x| manhattan(x, start_cell)))
            .unwrap_or(0) as u8;
        for _ in 0..l {
            let _ = order.push(cur);
            used |= 1 << cur;
            let cand = (0..l as u8)
                .filter(|&c| (used >> c) & 1 == 0)
                .min_by_key(|&c| (dist(cur, c), c));
            match cand {
                Some(c) => cur = c,
                None => break,
            }
        }
        two_opt(&mut order, &dist);

        // Cut into U arcs of near-equal size; give each UAV the nearest unassigned arc.
        let uavs = world.n_uavs().max(1);
        let mut arcs: Vec<(usize, usize), MAX_UAVS> = Vec::new();
        let mut start = 0;
        for a in 0..uavs {
            let len = l / uavs + usize::from(a < l % uavs);
            let _ = arcs.push((start, start + len));
            start += len;
        }
        let mut taken = [false; MAX_UAVS];
        for (u, tour) in self.tours.iter_mut().enumerate() {
            tour.clear();
            let Some(me) = world.uav(u) else {
                continue;
            };
            let best = arcs
                .iter()
                .enumerate()
                .filter(|(a, _)| !taken.get(*a).copied().unwrap_or(true))
                .min_by_key(|(a, &(s, e))| {
                    let near = order
                        .get(s..e)
                        .unwrap_or(&[])
                        .iter()
                        .filter_map(|&c| cells.get(usize::from(c)))
                        .map(|&x| manhattan(x, me.cell))
                        .min()
                        .unwrap_or(u32::MAX);
                    (near, *a)
                })
                .map(|(a, &r)| (a, r));
            if let Some((a, (s, e))) = best {
                if let Some(t) = taken.get_mut(a) {
                    *t = true;
                }
                for &c in order.get(s..e).unwrap_or(&[]) {
                    let _ = tour.push(c);
                }
                two_opt(tour, &dist);
            }
        }
        // Start each UAV at the waypoint nearest to it.
        for (u, next) in self.next.iter_mut().enumerate() {
            *next = 0;
            let (Some(me), Some(tour)) = (world.uav(u), self.tours.get(u)) else {
                continue;
            };
            if let Some((i, _)) = tour.iter().enumerate().min_by_key(|(i, &c)| {
                (
                    cells
                        .get(usize::from(c))
                        .map_or(u32::MAX, |&x| manhattan(x, me.cell)),
                    *i,
                )
            }) {
                *next = i;
            }
        }
    }
}

/// 2-opt on a closed tour until no reversal shortens it (bounded passes).
fn two_opt(order: &mut [u8], dist: &impl Fn(u8, u8) -> u32) {
    let n = order.len();
    if n < 4 {
        return;
    }
    for _ in 0..32 {
        let mut improved = false;
        for i in 0..n - 1 {
            for j in i + 2..n {
                let (a, b) = (order[i], order[i + 1]);
                let (c, d) = (order[j], order[(j + 1) % n]);
                if a == d {
                    continue;
                }
                if dist(a, c) + dist(b, d) < dist(a, b) + dist(c, d) {
                    if let Some(run) = order.get_mut(i + 1..=j) {
                        run.reverse();
                        improved = true;
                    }
                }
            }
        }
        if !improved {
            break;
        }
    }
}

/// Where Tour's score `g * w_l * A_l - lambda * P_l(cell) / K` comes from: the world's closed
/// form ([`WorldScores`]), or a caller's table of the same values (the host's rollout reference
/// simulates Tour thousands of times per decision and tabulates the static part once).
pub trait Scores {
    /// A cell, prepared for scoring every cluster from it.
    type From: Copy;
    /// Prepares `cell`.
    fn from(&self, world: &World, cell: [u8; 2]) -> Self::From;
    /// The score of cluster `l` from `at`, with the world's current ages.
    fn score(&self, world: &World, l: usize, at: Self::From) -> f32;
    /// Whether [`Scores::fill`] computes every cluster's score at once: Tour then scores
    /// into a buffer of [`MAX_CLUSTERS`] floats (with `false` the buffer is never read, and
    /// the optimiser drops it: a flight controller's release image neither fills nor holds
    /// it).
    const FILLS: bool = false;
    /// Writes every cluster's score from `at` into `out[l]` (the values of
    /// [`Scores::score`], to the bit) and returns true, or returns false to be asked cluster by
    /// cluster. A table's scores are a multiply and a subtraction per cluster, which the
    /// compiler vectorises when they are computed together.
    fn fill(&self, _world: &World, _at: Self::From, _out: &mut [f32; MAX_CLUSTERS]) -> bool {
        false
    }
}

/// Tour's scores computed from the world's closed-form power ([`World::cluster_power_at_mw`]).
#[derive(Clone, Copy, Debug)]
pub struct WorldScores {
    /// The age weight `g`.
    pub age_gain: f32,
    /// `lambda`.
    pub lambda: f32,
    /// `1 / K`.
    pub inv_k: f32,
}

impl Scores for WorldScores {
    type From = [f32; 2];

    fn from(&self, world: &World, cell: [u8; 2]) -> [f32; 2] {
        world.cell_offset_m(cell)
    }

    fn score(&self, world: &World, l: usize, at: [f32; 2]) -> f32 {
        self.age_gain * world.cluster_weight(l) * f32::from(world.cluster_age(l))
            - self.lambda * world.cluster_power_at_mw(l, at) * self.inv_k
    }
}

impl Tour {
    /// The scores [`Policy::decide`] uses on `world`.
    pub fn world_scores(&self, world: &World) -> WorldScores {
        WorldScores {
            age_gain: self.age_gain,
            lambda: self.lambda,
            inv_k: 1.0 / f32::from(world.config().devices),
        }
    }

    /// [`Policy::decide`] with the scores of `scores` (the same action when they are
    /// [`Tour::world_scores`]' values).
    pub fn decide_scored<S: Scores>(
        &mut self,
        world: &World,
        u: usize,
        mask: &ActionMask,
        scores: &S,
    ) -> Action {
        let Some(me) = world.uav(u) else {
            return Action::IDLE;
        };
        if self.tour(u).is_empty() {
            self.plan(world);
        }
        let n = world.config().grid_n;
        // Advance past waypoints already reached.
        let (Some(tour), Some(next)) = (self.tours.get(u), self.next.get_mut(u)) else {
            return Action::IDLE;
        };
        let len = tour.len();
        let mut target = me.cell;
        for _ in 0..len {
            let c = tour.get(*next % len).copied().unwrap_or(0);
            target = world.centroid_cell(usize::from(c));
            if target != me.cell {
                break;
            }
            *next = (*next + 1) % len;
        }
        let moves = mask.moves_plain | mask.moves_sched;
        if !self.circuit {
            // Fly towards the own cluster with the best trade-off seen from here.
            let here = scores.from(world, me.cell);
            let mut buf = [0.0f32; MAX_CLUSTERS];
            target = if S::FILLS && scores.fill(world, here, &mut buf) {
                best_own(tour, mask, target, world, |l| {
                    buf.get(l).copied().unwrap_or(f32::NEG_INFINITY)
                })
            } else {
                best_own(tour, mask, target, world, |l| scores.score(world, l, here))
            };
        }
        let mv = step_toward(me.cell, target, moves, n).unwrap_or(Move::Hover);
        let next_cell = mv.apply(me.cell, n).unwrap_or(me.cell);
        let schedule = if mask.moves_sched & (1 << mv as u8) != 0 {
            let floor = if self.lambda > 0.0 {
                0.0
            } else {
                f32::NEG_INFINITY
            };
            let there = scores.from(world, next_cell);
            let mut buf = [0.0f32; MAX_CLUSTERS];
            if S::FILLS && scores.fill(world, there, &mut buf) {
                best_cluster_of(mask, &mut buf, floor)
            } else {
                best_cluster(mask, |l| scores.score(world, l, there), floor)
            }
        } else {
            None
        };
        Action { mv, schedule }
    }
}

/// The centroid of the free cluster of `tour` with the best `score` (the first among equals),
/// `target` when none scores above -inf.
fn best_own(
    tour: &[u8],
    mask: &ActionMask,
    mut target: [u8; 2],
    world: &World,
    mut score: impl FnMut(usize) -> f32,
) -> [u8; 2] {
    let mut best = f32::NEG_INFINITY;
    for &c in tour {
        let l = usize::from(c);
        if (mask.clusters >> l) & 1 == 0 {
            continue;
        }
        let s = score(l);
        if s > best {
            best = s;
            target = world.centroid_cell(l);
        }
    }
    target
}

impl Policy for Tour {
    fn name(&self) -> &'static str {
        "tour"
    }

    fn reset(&mut self, world: &World, _seed: u64) {
        self.plan(world);
    }

    fn decide(&mut self, world: &World, u: usize, mask: &ActionMask) -> Action {
        let scores = self.world_scores(world);
        self.decide_scored(world, u, mask, &scores)
    }
}

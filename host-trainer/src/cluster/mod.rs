//! Size-constrained k-means clustering of IoT devices (docs/DESIGN.md §2, "Clusters").
//!
//! Every cluster receives between 1 and `capacity` devices and the clusters are chosen to
//! minimise the total squared distance of the devices to their cluster centroid.
//!
//! Algorithm (several starts, best result kept):
//!
//! 1. Starts: `starts` k-means++ seedings, each with a `ChaCha8Rng` seeded from `seed`
//!    on stream `start`, plus one deterministic greedy start (farthest-first centres,
//!    capacity-respecting nearest assignment), so the result is never worse than that
//!    greedy heuristic.
//! 2. Assignment step: a min-cost assignment of devices (rows) to the
//!    `n_clusters * capacity` cluster slots (columns), solved with
//!    `pathfinding::kuhn_munkres`. Slot costs are squared distances quantised to `i64`
//!    (after mapping the bounding box into the unit square, so any finite input works).
//!    The first slot of every cluster is *mandatory*: a bonus larger than any possible
//!    difference in total cost is subtracted from its cost, so the optimum fills every
//!    mandatory slot and no cluster can be empty, even when several devices coincide or
//!    two centroids coincide.
//! 3. Update step: every centroid becomes the mean of its members.
//! 4. Repeat while the assignment changes and the cost decreases, at most `max_iters`
//!    assignment steps. When the steps stall, a local search (single moves to clusters
//!    with a free slot and pairwise swaps, exact cost changes) tries to escape the local
//!    optimum; the start ends when that finds nothing either.
//!
//! The result is a pure function of the input and the parameters: the same points and
//! seed give a bit-identical [`Clustering`] (fixed summation order, deterministic
//! solver, ties between starts broken in favour of the earlier start).

use std::fmt;

use pathfinding::kuhn_munkres::{kuhn_munkres, Weights};
use pathfinding::num_traits::Signed;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Default number of k-means++ starts.
pub const DEFAULT_STARTS: usize = 8;
/// Default maximum number of assignment steps per start.
pub const DEFAULT_MAX_ITERS: usize = 50;

/// Parameters of [`size_constrained_kmeans`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ClusterParams {
    /// Number of clusters `L`.
    pub n_clusters: usize,
    /// Maximum number of devices per cluster `C`.
    pub capacity: usize,
    /// Seed of the k-means++ initialisations.
    pub seed: u64,
    /// Number of k-means++ starts (0 is treated as 1).
    pub starts: usize,
    /// Maximum number of assignment steps per start (0 is treated as 1).
    pub max_iters: usize,
}

impl ClusterParams {
    /// `n_clusters` clusters of at most `capacity` devices, default starts and iterations.
    pub fn new(n_clusters: usize, capacity: usize, seed: u64) -> Self {
        Self {
            n_clusters,
            capacity,
            seed,
            starts: DEFAULT_STARTS,
            max_iters: DEFAULT_MAX_ITERS,
        }
    }

    /// The paper's choice `L = ceil(n_points / capacity)` clusters (0 if `capacity` is 0,
    /// which [`size_constrained_kmeans`] then reports as an error).
    pub fn for_points(n_points: usize, capacity: usize, seed: u64) -> Self {
        let n_clusters = n_points.checked_div(capacity).map_or(0, |q| {
            if n_points.is_multiple_of(capacity) {
                q
            } else {
                q + 1
            }
        });
        Self::new(n_clusters, capacity, seed)
    }
}

/// Result of [`size_constrained_kmeans`].
#[derive(Debug, Clone, PartialEq)]
pub struct Clustering {
    /// Cluster index (`0..n_clusters`) of every device, in input order.
    pub assignment: Vec<usize>,
    /// Centroid (mean of the members) of every cluster.
    pub centroids: Vec<[f64; 2]>,
    /// Total squared distance of the devices to their centroids.
    pub cost: f64,
    /// Number of devices of every cluster, each in `1..=capacity`.
    pub sizes: Vec<usize>,
}

/// Why a clustering could not be computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ClusterError {
    /// No points were given.
    NoPoints,
    /// `n_clusters` is 0.
    ZeroClusters,
    /// `capacity` is 0.
    ZeroCapacity,
    /// Every cluster needs at least one point, but there are fewer points than clusters.
    TooManyClusters { clusters: usize, points: usize },
    /// `n_clusters * capacity` slots cannot hold all points.
    InsufficientCapacity { points: usize, slots: usize },
    /// The point with this index has a NaN or infinite coordinate.
    NonFinitePoint(usize),
}

impl fmt::Display for ClusterError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::NoPoints => write!(f, "no points to cluster"),
            Self::ZeroClusters => write!(f, "the number of clusters must be at least 1"),
            Self::ZeroCapacity => write!(f, "the cluster capacity must be at least 1"),
            Self::TooManyClusters { clusters, points } => write!(
                f,
                "{clusters} clusters need at least one point each, but only {points} points were given"
            ),
            Self::InsufficientCapacity { points, slots } => write!(
                f,
                "{points} points do not fit into {slots} cluster slots (clusters * capacity)"
            ),
            Self::NonFinitePoint(i) => write!(f, "point {i} has a non-finite coordinate"),
        }
    }
}

impl std::error::Error for ClusterError {}

/// Size-constrained k-means: partitions `points` into `params.n_clusters` clusters of
/// `1..=params.capacity` points each, minimising the total squared distance to the
/// cluster means (a local optimum, the best over `params.starts` k-means++ starts).
///
/// Runs in `O(starts * max_iters * n^2 * n_clusters * capacity)` in the worst case
/// (one Hungarian assignment per step); a few milliseconds for the paper's
/// K = 100, C = 4, L = 25.
pub fn size_constrained_kmeans(
    points: &[[f64; 2]],
    params: &ClusterParams,
) -> Result<Clustering, ClusterError> {
    let n = points.len();
    let l = params.n_clusters;
    if n == 0 {
        return Err(ClusterError::NoPoints);
    }
    if l == 0 {
        return Err(ClusterError::ZeroClusters);
    }
    if params.capacity == 0 {
        return Err(ClusterError::ZeroCapacity);
    }
    if let Some(i) = points
        .iter()
        .position(|p| !(p[0].is_finite() && p[1].is_finite()))
    {
        return Err(ClusterError::NonFinitePoint(i));
    }
    if l > n {
        return Err(ClusterError::TooManyClusters {
            clusters: l,
            points: n,
        });
    }
    let slots = l.saturating_mul(params.capacity);
    if n > slots {
        return Err(ClusterError::InsufficientCapacity { points: n, slots });
    }

    let problem = Problem::new(points, l, params.capacity);
    let max_iters = params.max_iters.max(1);
    // The deterministic greedy start: the result is never worse than that heuristic.
    let mut best = problem.refine(Start::Assignment(problem.greedy()), max_iters);
    for start in 0..params.starts.max(1) {
        let mut rng = ChaCha8Rng::seed_from_u64(params.seed);
        rng.set_stream(start as u64);
        let candidate = problem.refine(Start::Seeds(problem.kmeans_pp(&mut rng)), max_iters);
        if candidate.better_than(&best) {
            best = candidate;
        }
    }
    let (centroids, sizes, cost) = evaluate(points, &best.assignment, l);
    Ok(Clustering {
        assignment: best.assignment,
        centroids,
        cost,
        sizes,
    })
}

/// Centroids (member means), sizes and total squared distance of an assignment, in the
/// caller's coordinates. An empty cluster (never produced here) gets centroid `[0, 0]`.
fn evaluate(
    points: &[[f64; 2]],
    assignment: &[usize],
    n_clusters: usize,
) -> (Vec<[f64; 2]>, Vec<usize>, f64) {
    let mut sums = vec![[0.0f64; 2]; n_clusters];
    let mut sizes = vec![0usize; n_clusters];
    for (p, &a) in points.iter().zip(assignment) {
        sums[a][0] += p[0];
        sums[a][1] += p[1];
        sizes[a] += 1;
    }
    let mut centroids = vec![[0.0f64; 2]; n_clusters];
    for (j, c) in centroids.iter_mut().enumerate() {
        if sizes[j] == 0 {
            continue;
        }
        let m = sizes[j] as f64;
        *c = [sums[j][0] / m, sums[j][1] / m];
        if !(c[0].is_finite() && c[1].is_finite()) {
            // The plain sum overflowed (coordinates near f64::MAX): sum scaled terms.
            let mut s = [0.0f64; 2];
            for (p, &a) in points.iter().zip(assignment) {
                if a == j {
                    s[0] += p[0] / m;
                    s[1] += p[1] / m;
                }
            }
            *c = s;
        }
    }
    let cost = points
        .iter()
        .zip(assignment)
        .map(|(p, &a)| dist2(*p, centroids[a]))
        .sum();
    (centroids, sizes, cost)
}

fn dist2(a: [f64; 2], b: [f64; 2]) -> f64 {
    let dx = a[0] - b[0];
    let dy = a[1] - b[1];
    dx * dx + dy * dy
}

/// Improvements of the normalised cost (at most 2 per point) below this are treated as
/// rounding noise.
const IMPROVEMENT_EPS: f64 = 1e-12;

/// Where a run of [`Problem::refine`] starts.
enum Start {
    /// Initial centroids (normalised coordinates).
    Seeds(Vec<[f64; 2]>),
    /// Initial assignment with every cluster non-empty and within capacity.
    Assignment(Vec<usize>),
}

/// Result of one start.
struct Candidate {
    assignment: Vec<usize>,
    /// Cost in the caller's coordinates (may overflow to infinity for absurd inputs).
    cost: f64,
    /// Cost in normalised coordinates (always finite), used when `cost` ties.
    norm_cost: f64,
}

impl Candidate {
    fn better_than(&self, other: &Candidate) -> bool {
        self.cost < other.cost || (self.cost == other.cost && self.norm_cost < other.norm_cost)
    }
}

/// Slot weights in the form `kuhn_munkres` maximises: row `i`, column `t * L + j` is slot
/// `t` of cluster `j`; slot 0 is the mandatory one.
struct SlotWeights {
    rows: usize,
    columns: usize,
    data: Vec<i64>,
}

impl Weights<i64> for SlotWeights {
    fn rows(&self) -> usize {
        self.rows
    }

    fn columns(&self) -> usize {
        self.columns
    }

    fn at(&self, row: usize, col: usize) -> i64 {
        self.data[row * self.columns + col]
    }

    fn neg(&self) -> Self
    where
        i64: Signed,
    {
        Self {
            rows: self.rows,
            columns: self.columns,
            data: self.data.iter().map(|&w| -w).collect(),
        }
    }
}

/// The validated problem in normalised coordinates (the bounding box mapped into the unit
/// square, so squared distances are at most 2 and quantise without overflow).
struct Problem<'a> {
    points: &'a [[f64; 2]],
    norm: Vec<[f64; 2]>,
    n_clusters: usize,
    /// Slots per cluster: `min(capacity, n - n_clusters + 1)` (no cluster can hold more).
    slots_per_cluster: usize,
    /// Quantisation factor: normalised squared distance -> integer weight.
    scale: f64,
    /// Largest quantised squared distance.
    max_q: i64,
    /// Bonus of the mandatory slots, larger than any difference of total quantised cost.
    bonus: i64,
}

impl<'a> Problem<'a> {
    fn new(points: &'a [[f64; 2]], n_clusters: usize, capacity: usize) -> Self {
        let n = points.len();
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for p in points {
            for d in 0..2 {
                lo[d] = lo[d].min(p[d]);
                hi[d] = hi[d].max(p[d]);
            }
        }
        // Half extents, computed so that they cannot overflow.
        let half = (0.5 * hi[0] - 0.5 * lo[0]).max(0.5 * hi[1] - 0.5 * lo[1]);
        let norm = points
            .iter()
            .map(|p| {
                if half > 0.0 {
                    [
                        ((0.5 * p[0] - 0.5 * lo[0]) / half).clamp(0.0, 1.0),
                        ((0.5 * p[1] - 0.5 * lo[1]) / half).clamp(0.0, 1.0),
                    ]
                } else {
                    [0.0, 0.0]
                }
            })
            .collect();
        // Weights are at most (n + 1) * max_q in magnitude and sums of n of them stay
        // below 2^58, far from i64 overflow inside the solver.
        let n1 = (n as u128 + 1).pow(2);
        let max_q = ((1u128 << 58) / n1).clamp(1, 1 << 58) as i64;
        let bonus = (n as i64).saturating_mul(max_q).saturating_add(1);
        Self {
            points,
            norm,
            n_clusters,
            slots_per_cluster: capacity.min(n - n_clusters + 1),
            scale: max_q as f64 / 2.0,
            max_q,
            bonus,
        }
    }

    fn quantise(&self, d2: f64) -> i64 {
        ((d2 * self.scale).round() as i64).clamp(0, self.max_q)
    }

    /// k-means++ seeding (D^2 sampling) in normalised coordinates. Points that coincide
    /// with a chosen seed have probability 0; only when every point coincides with a
    /// seed (fewer distinct points than clusters) is a seed repeated.
    fn kmeans_pp(&self, rng: &mut ChaCha8Rng) -> Vec<[f64; 2]> {
        let n = self.norm.len();
        let mut seeds = Vec::with_capacity(self.n_clusters);
        let first = self.norm[rng.random_range(0..n)];
        seeds.push(first);
        let mut d2: Vec<f64> = self.norm.iter().map(|&p| dist2(p, first)).collect();
        while seeds.len() < self.n_clusters {
            let total: f64 = d2.iter().sum();
            let idx = if total > 0.0 {
                let target = rng.random::<f64>() * total;
                let mut acc = 0.0;
                let mut chosen = None;
                let mut last_positive = 0;
                for (i, &d) in d2.iter().enumerate() {
                    if d > 0.0 {
                        last_positive = i;
                        acc += d;
                        if acc > target {
                            chosen = Some(i);
                            break;
                        }
                    }
                }
                chosen.unwrap_or(last_positive)
            } else {
                rng.random_range(0..n)
            };
            let c = self.norm[idx];
            seeds.push(c);
            for (d, &p) in d2.iter_mut().zip(&self.norm) {
                *d = d.min(dist2(p, c));
            }
        }
        seeds
    }

    /// Optimal assignment of the points to the cluster slots for fixed centroids: every
    /// cluster gets `1..=slots_per_cluster` points.
    fn assign(&self, centroids: &[[f64; 2]]) -> Vec<usize> {
        let l = self.n_clusters;
        let columns = l * self.slots_per_cluster;
        let rows = self.norm.len();
        let mut data = Vec::with_capacity(rows * columns);
        let mut q = vec![0i64; l];
        for &p in &self.norm {
            for (qj, &c) in q.iter_mut().zip(centroids) {
                *qj = self.quantise(dist2(p, c));
            }
            // Mandatory slots first, then the optional ones; kuhn_munkres maximises.
            data.extend(q.iter().map(|&w| self.bonus - w));
            for _ in 1..self.slots_per_cluster {
                data.extend(q.iter().map(|&w| -w));
            }
        }
        let weights = SlotWeights {
            rows,
            columns,
            data,
        };
        let (_, slot_of_row) = kuhn_munkres(&weights);
        slot_of_row.into_iter().map(|s| s % l).collect()
    }

    /// Member means in normalised coordinates; an empty cluster keeps its old centroid.
    fn update(&self, assignment: &[usize], centroids: &mut [[f64; 2]]) {
        let mut sums = vec![[0.0f64; 2]; self.n_clusters];
        let mut sizes = vec![0usize; self.n_clusters];
        for (p, &a) in self.norm.iter().zip(assignment) {
            sums[a][0] += p[0];
            sums[a][1] += p[1];
            sizes[a] += 1;
        }
        for ((c, s), &m) in centroids.iter_mut().zip(&sums).zip(&sizes) {
            if m > 0 {
                *c = [s[0] / m as f64, s[1] / m as f64];
            }
        }
    }

    fn norm_cost(&self, assignment: &[usize], centroids: &[[f64; 2]]) -> f64 {
        self.norm
            .iter()
            .zip(assignment)
            .map(|(&p, &a)| dist2(p, centroids[a]))
            .sum()
    }

    /// Alternating assignment and update steps from a start. Whenever they stall (the
    /// assignment repeats or the cost stops decreasing), a local search over single
    /// moves and pairwise swaps tries to escape; the loop ends when neither improves or
    /// after `max_iters` assignment steps. Every accepted step lowers the cost, so the
    /// final assignment is the best one seen and never worse than a given start.
    fn refine(&self, start: Start, max_iters: usize) -> Candidate {
        let (mut current, mut steps) = match start {
            Start::Seeds(seeds) => (self.assign(&seeds), max_iters - 1),
            Start::Assignment(a) => (a, max_iters),
        };
        let mut centroids = vec![[0.0f64; 2]; self.n_clusters];
        self.update(&current, &mut centroids);
        let mut norm_cost = self.norm_cost(&current, &centroids);
        let mut polished = false;
        while steps > 0 {
            steps -= 1;
            let next = self.assign(&centroids);
            let mut next_centroids = centroids.clone();
            self.update(&next, &mut next_centroids);
            let next_cost = self.norm_cost(&next, &next_centroids);
            if next != current && next_cost < norm_cost - IMPROVEMENT_EPS {
                current = next;
                centroids = next_centroids;
                norm_cost = next_cost;
            } else if self.local_search(&mut current) {
                self.update(&current, &mut centroids);
                norm_cost = self.norm_cost(&current, &centroids);
            } else {
                polished = true;
                break;
            }
        }
        if !polished && self.local_search(&mut current) {
            self.update(&current, &mut centroids);
            norm_cost = self.norm_cost(&current, &centroids);
        }
        let (_, _, cost) = evaluate(self.points, &current, self.n_clusters);
        Candidate {
            assignment: current,
            cost,
            norm_cost,
        }
    }

    /// Deterministic capacity-respecting greedy clustering, in the caller's coordinates:
    /// farthest-first centres starting at point 0 (ties to the lower index), every centre
    /// takes its nearest free point (so no cluster is empty), then all (point, cluster)
    /// pairs in ascending distance fill the remaining slots.
    fn greedy(&self) -> Vec<usize> {
        let n = self.points.len();
        let l = self.n_clusters;
        let mut centres = Vec::with_capacity(l);
        centres.push(self.points[0]);
        let mut near: Vec<f64> = self
            .points
            .iter()
            .map(|&p| dist2(p, self.points[0]))
            .collect();
        while centres.len() < l {
            let mut far = 0;
            for i in 1..n {
                if near[i] > near[far] {
                    far = i;
                }
            }
            let c = self.points[far];
            centres.push(c);
            for (d, &p) in near.iter_mut().zip(self.points) {
                *d = d.min(dist2(p, c));
            }
        }
        let mut assignment = vec![usize::MAX; n];
        let mut sizes = vec![0usize; l];
        for (j, &c) in centres.iter().enumerate() {
            let mut pick: Option<(f64, usize)> = None;
            for (i, &p) in self.points.iter().enumerate() {
                let d = dist2(p, c);
                if assignment[i] == usize::MAX && pick.is_none_or(|(b, _)| d < b) {
                    pick = Some((d, i));
                }
            }
            // `l <= n`, so a free point always exists.
            if let Some((_, i)) = pick {
                assignment[i] = j;
                sizes[j] += 1;
            }
        }
        let mut pairs: Vec<(f64, usize, usize)> = Vec::with_capacity(n * l);
        for (i, &p) in self.points.iter().enumerate() {
            for (j, &c) in centres.iter().enumerate() {
                pairs.push((dist2(p, c), i, j));
            }
        }
        pairs.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
        for (_, i, j) in pairs {
            if assignment[i] == usize::MAX && sizes[j] < self.slots_per_cluster {
                assignment[i] = j;
                sizes[j] += 1;
            }
        }
        // `n <= l * slots_per_cluster`, so every point found a slot; the fallback (never
        // taken) keeps the assignment in range.
        for a in &mut assignment {
            if *a == usize::MAX {
                *a = 0;
            }
        }
        assignment
    }

    /// First-improvement local search in normalised coordinates: move one point to a
    /// cluster with a free slot (never emptying its own), or swap two points of different
    /// clusters, whenever that lowers the exact total cost (centroids follow each
    /// change). Returns whether anything changed.
    fn local_search(&self, assignment: &mut [usize]) -> bool {
        /// Bound on the passes over all moves and swaps (each pass is O(n^2)).
        const MAX_PASSES: usize = 100;
        let l = self.n_clusters;
        let cap = self.slots_per_cluster;
        let n = self.norm.len();
        let mut sums = vec![[0.0f64; 2]; l];
        let mut sizes = vec![0usize; l];
        for (p, &a) in self.norm.iter().zip(assignment.iter()) {
            sums[a][0] += p[0];
            sums[a][1] += p[1];
            sizes[a] += 1;
        }
        let mean = |s: [f64; 2], m: usize| {
            let m = m.max(1) as f64;
            [s[0] / m, s[1] / m]
        };
        let mut cen: Vec<[f64; 2]> = sums.iter().zip(&sizes).map(|(&s, &m)| mean(s, m)).collect();
        let mut changed = false;
        for _ in 0..MAX_PASSES {
            let mut improved = false;
            // Single moves: Hartigan's exact cost change.
            for (slot, &x) in assignment.iter_mut().zip(&self.norm) {
                let from = *slot;
                if sizes[from] < 2 {
                    continue;
                }
                let na = sizes[from] as f64;
                let gain = na / (na - 1.0) * dist2(x, cen[from]);
                let mut best: Option<(f64, usize)> = None;
                for j in 0..l {
                    if j == from || sizes[j] >= cap {
                        continue;
                    }
                    let nb = sizes[j] as f64;
                    let delta = nb / (nb + 1.0) * dist2(x, cen[j]) - gain;
                    if delta < -IMPROVEMENT_EPS && best.is_none_or(|(d, _)| delta < d) {
                        best = Some((delta, j));
                    }
                }
                if let Some((_, to)) = best {
                    for d in 0..2 {
                        sums[from][d] -= x[d];
                        sums[to][d] += x[d];
                    }
                    sizes[from] -= 1;
                    sizes[to] += 1;
                    cen[from] = mean(sums[from], sizes[from]);
                    cen[to] = mean(sums[to], sizes[to]);
                    *slot = to;
                    improved = true;
                }
            }
            // Pairwise swaps (sizes unchanged).
            for i in 0..n {
                for k in (i + 1)..n {
                    let (a, b) = (assignment[i], assignment[k]);
                    if a == b {
                        continue;
                    }
                    let (x, y) = (self.norm[i], self.norm[k]);
                    let dxy = dist2(x, y);
                    let delta = dist2(y, cen[a]) - dist2(x, cen[a]) - dxy / sizes[a] as f64
                        + dist2(x, cen[b])
                        - dist2(y, cen[b])
                        - dxy / sizes[b] as f64;
                    if delta < -IMPROVEMENT_EPS {
                        for d in 0..2 {
                            sums[a][d] += y[d] - x[d];
                            sums[b][d] += x[d] - y[d];
                        }
                        cen[a] = mean(sums[a], sizes[a]);
                        cen[b] = mean(sums[b], sizes[b]);
                        assignment[i] = b;
                        assignment[k] = a;
                        improved = true;
                    }
                }
            }
            if !improved {
                break;
            }
            changed = true;
        }
        changed
    }
}

#[cfg(test)]
mod tests;

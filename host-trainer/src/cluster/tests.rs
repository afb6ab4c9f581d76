//! Tests of the size-constrained k-means: sizes, optimality against brute force, determinism.

use super::*;
use proptest::prelude::*;
use std::time::Instant;

fn check_valid(points: &[[f64; 2]], params: &ClusterParams, c: &Clustering) {
    let l = params.n_clusters;
    assert_eq!(c.assignment.len(), points.len());
    assert_eq!(c.centroids.len(), l);
    assert_eq!(c.sizes.len(), l);
    let mut sizes = vec![0usize; l];
    for &a in &c.assignment {
        assert!(a < l, "cluster index {a} out of range");
        sizes[a] += 1;
    }
    assert_eq!(sizes, c.sizes);
    for &s in &c.sizes {
        assert!((1..=params.capacity).contains(&s), "size {s} out of range");
    }
    assert_eq!(c.sizes.iter().sum::<usize>(), points.len());
    let (centroids, sizes, cost) = evaluate(points, &c.assignment, l);
    assert_eq!(centroids, c.centroids);
    assert_eq!(sizes, c.sizes);
    assert_eq!(cost.to_bits(), c.cost.to_bits());
}

fn bits(c: &Clustering) -> (Vec<usize>, Vec<[u64; 2]>, u64, Vec<usize>) {
    (
        c.assignment.clone(),
        c.centroids
            .iter()
            .map(|p| [p[0].to_bits(), p[1].to_bits()])
            .collect(),
        c.cost.to_bits(),
        c.sizes.clone(),
    )
}

/// Plain capacity-respecting greedy baseline: farthest-point centres, every cluster
/// first takes its nearest free point, then all (point, cluster) pairs in ascending
/// distance fill the remaining capacity; centroids are the member means.
fn greedy_baseline(points: &[[f64; 2]], l: usize, cap: usize) -> f64 {
    let n = points.len();
    let mut centres = vec![points[0]];
    while centres.len() < l {
        let far = (0..n)
            .max_by(|&a, &b| {
                let da = centres
                    .iter()
                    .map(|&c| dist2(points[a], c))
                    .fold(f64::MAX, f64::min);
                let db = centres
                    .iter()
                    .map(|&c| dist2(points[b], c))
                    .fold(f64::MAX, f64::min);
                da.total_cmp(&db).then(b.cmp(&a))
            })
            .unwrap();
        centres.push(points[far]);
    }
    let mut assignment = vec![usize::MAX; n];
    let mut sizes = vec![0usize; l];
    for (j, &c) in centres.iter().enumerate() {
        let i = (0..n)
            .filter(|&i| assignment[i] == usize::MAX)
            .min_by(|&a, &b| dist2(points[a], c).total_cmp(&dist2(points[b], c)))
            .unwrap();
        assignment[i] = j;
        sizes[j] += 1;
    }
    let mut pairs: Vec<(f64, usize, usize)> = (0..n)
        .flat_map(|i| (0..l).map(move |j| (i, j)))
        .map(|(i, j)| (dist2(points[i], centres[j]), i, j))
        .collect();
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
    for (_, i, j) in pairs {
        if assignment[i] == usize::MAX && sizes[j] < cap {
            assignment[i] = j;
            sizes[j] += 1;
        }
    }
    assert!(assignment.iter().all(|&a| a < l));
    evaluate(points, &assignment, l).2
}

/// `n` devices on random cell centres of an `cells x cells` grid of `d` metre cells
/// centred on the origin (duplicates allowed, as in the simulator).
fn grid_devices(n: usize, cells: i64, d: f64, seed: u64) -> Vec<[f64; 2]> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let h = cells / 2;
    (0..n)
        .map(|_| {
            let i = rng.random_range(0..cells);
            let j = rng.random_range(0..cells);
            [(i - h) as f64 * d, (j - h) as f64 * d]
        })
        .collect()
}

#[test]
fn validation_errors() {
    let p = [[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]];
    let run = |pts: &[[f64; 2]], l, c| size_constrained_kmeans(pts, &ClusterParams::new(l, c, 1));
    assert_eq!(run(&[], 1, 1), Err(ClusterError::NoPoints));
    assert_eq!(run(&p, 0, 4), Err(ClusterError::ZeroClusters));
    assert_eq!(run(&p, 1, 0), Err(ClusterError::ZeroCapacity));
    assert_eq!(
        run(&p, 4, 4),
        Err(ClusterError::TooManyClusters {
            clusters: 4,
            points: 3
        })
    );
    assert_eq!(
        run(&p, 1, 2),
        Err(ClusterError::InsufficientCapacity {
            points: 3,
            slots: 2
        })
    );
    let bad = [[0.0, 0.0], [f64::NAN, 1.0], [f64::INFINITY, 0.0]];
    assert_eq!(run(&bad, 1, 4), Err(ClusterError::NonFinitePoint(1)));
    assert_eq!(
        run(&p, usize::MAX, usize::MAX),
        Err(ClusterError::TooManyClusters {
            clusters: usize::MAX,
            points: 3
        })
    );
    // Errors display and work as `std::error::Error`.
    let e: Box<dyn std::error::Error> = Box::new(ClusterError::NonFinitePoint(7));
    assert_eq!(e.to_string(), "point 7 has a non-finite coordinate");
    assert!(!ClusterError::InsufficientCapacity {
        points: 3,
        slots: 2
    }
    .to_string()
    .is_empty());
}

#[test]
fn params_for_points() {
    assert_eq!(ClusterParams::for_points(100, 4, 0).n_clusters, 25);
    assert_eq!(ClusterParams::for_points(101, 4, 0).n_clusters, 26);
    assert_eq!(ClusterParams::for_points(256, 4, 0).n_clusters, 64);
    assert_eq!(ClusterParams::for_points(5, 0, 0).n_clusters, 0);
    let p = ClusterParams::new(3, 4, 9);
    assert_eq!((p.starts, p.max_iters), (DEFAULT_STARTS, DEFAULT_MAX_ITERS));
}

#[test]
fn separated_blobs_are_recovered() {
    let centres = [
        [-1000.0, -1000.0],
        [1000.0, -1000.0],
        [-1000.0, 1000.0],
        [1000.0, 1000.0],
    ];
    let offsets = [[0.0, 0.0], [3.0, 1.0], [-2.0, 2.0], [1.0, -3.0]];
    // Interleave the blobs so that input order does not give the answer away.
    let mut points = Vec::new();
    let mut truth = Vec::new();
    for o in offsets {
        for (b, c) in centres.iter().enumerate() {
            points.push([c[0] + o[0], c[1] + o[1]]);
            truth.push(b);
        }
    }
    for seed in 0..20 {
        let params = ClusterParams::new(4, 4, seed);
        let c = size_constrained_kmeans(&points, &params).unwrap();
        check_valid(&points, &params, &c);
        for i in 0..points.len() {
            for j in 0..points.len() {
                assert_eq!(c.assignment[i] == c.assignment[j], truth[i] == truth[j]);
            }
        }
        assert_eq!(c.sizes, vec![4; 4]);
        for &cen in &c.centroids {
            assert!(centres.iter().any(|&t| dist2(cen, t) < 25.0));
        }
    }
}

#[test]
fn capacity_splits_a_crowded_blob() {
    // Six points in one spot and two far away, capacity 4: the crowd must be split.
    let mut points = vec![[0.0, 0.0]; 6];
    points.extend([[500.0, 0.0], [501.0, 0.0]]);
    let params = ClusterParams::new(2, 4, 3);
    let c = size_constrained_kmeans(&points, &params).unwrap();
    check_valid(&points, &params, &c);
    assert_eq!(c.sizes, vec![4, 4]);
}

#[test]
fn duplicate_points() {
    // All points identical, one per cluster.
    let points = vec![[100.0, -200.0]; 12];
    for (l, cap) in [(12, 1), (12, 4), (3, 4), (6, 2), (1, 12)] {
        let params = ClusterParams::new(l, cap, 5);
        let c = size_constrained_kmeans(&points, &params).unwrap();
        check_valid(&points, &params, &c);
        assert_eq!(c.cost, 0.0);
    }
    // Three distinct sites, many devices, more clusters than sites.
    let sites = [[0.0, 0.0], [100.0, 0.0], [0.0, 100.0]];
    let points: Vec<[f64; 2]> = (0..20).map(|i| sites[i % 3]).collect();
    for seed in 0..10 {
        let params = ClusterParams::new(8, 4, seed);
        let c = size_constrained_kmeans(&points, &params).unwrap();
        check_valid(&points, &params, &c);
        // 7 + 7 + 6 devices fit into co-located clusters: zero cost is achievable.
        assert_eq!(c.cost, 0.0, "seed {seed}");
    }
    // Single point.
    let params = ClusterParams::new(1, 1, 0);
    let c = size_constrained_kmeans(&[[3.0, 4.0]], &params).unwrap();
    assert_eq!(c.assignment, vec![0]);
    assert_eq!(c.centroids, vec![[3.0, 4.0]]);
    assert_eq!(c.cost, 0.0);
}

#[test]
fn extreme_coordinates() {
    let points = [
        [f64::MAX, -f64::MAX],
        [-f64::MAX, f64::MAX],
        [1e-300, 0.0],
        [0.0, 5e-324],
    ];
    let params = ClusterParams::new(2, 2, 1);
    let c = size_constrained_kmeans(&points, &params).unwrap();
    assert_eq!(c.sizes.iter().sum::<usize>(), 4);
    assert!(c.sizes.iter().all(|&s| (1..=2).contains(&s)));
    let tiny: Vec<[f64; 2]> = (0..8)
        .map(|i| [i as f64 * 1e-9, (i % 2) as f64 * 1e-9])
        .collect();
    let params = ClusterParams::new(2, 4, 1);
    let c = size_constrained_kmeans(&tiny, &params).unwrap();
    check_valid(&tiny, &params, &c);
    assert_eq!(c.sizes, vec![4, 4]);
    // The split must follow x (the long axis), not y.
    assert_eq!(
        c.assignment[0..4]
            .iter()
            .filter(|&&a| a == c.assignment[0])
            .count(),
        4
    );
}

#[test]
fn huge_capacity_and_zero_starts() {
    let points = grid_devices(30, 11, 100.0, 2);
    let params = ClusterParams {
        n_clusters: 3,
        capacity: usize::MAX,
        seed: 1,
        starts: 0,
        max_iters: 0,
    };
    let c = size_constrained_kmeans(&points, &params).unwrap();
    check_valid(&points, &params, &c);
}

#[test]
fn more_starts_never_hurt() {
    let points = grid_devices(60, 11, 100.0, 8);
    let mut last = f64::INFINITY;
    for starts in [1, 2, 4, 8, 16] {
        let params = ClusterParams {
            starts,
            ..ClusterParams::for_points(60, 4, 11)
        };
        let c = size_constrained_kmeans(&points, &params).unwrap();
        check_valid(&points, &params, &c);
        assert!(c.cost <= last);
        last = c.cost;
    }
}

/// Smallest quantised total over all assignments with sizes in 1..=cap (brute force).
fn brute_force_q(problem: &Problem<'_>, centroids: &[[f64; 2]], cap: usize) -> i64 {
    fn rec(i: usize, q: &[Vec<i64>], sizes: &mut Vec<usize>, cap: usize, acc: i64, best: &mut i64) {
        let l = sizes.len();
        if i == q.len() {
            if sizes.iter().all(|&s| s >= 1) {
                *best = (*best).min(acc);
            }
            return;
        }
        let empty = sizes.iter().filter(|&&s| s == 0).count();
        if empty > q.len() - i {
            return;
        }
        for j in 0..l {
            if sizes[j] < cap {
                sizes[j] += 1;
                rec(i + 1, q, sizes, cap, acc + q[i][j], best);
                sizes[j] -= 1;
            }
        }
    }
    let q: Vec<Vec<i64>> = problem
        .norm
        .iter()
        .map(|&p| {
            centroids
                .iter()
                .map(|&c| problem.quantise(dist2(p, c)))
                .collect()
        })
        .collect();
    let mut best = i64::MAX;
    rec(0, &q, &mut vec![0; centroids.len()], cap, 0, &mut best);
    best
}

fn small_case() -> impl Strategy<Value = (Vec<[f64; 2]>, usize, usize, Vec<[f64; 2]>)> {
    (1usize..=3, 1usize..=3).prop_flat_map(|(l, cap)| {
        (l..=(l * cap).min(7)).prop_flat_map(move |n| {
            (
                prop::collection::vec((0i32..5, 0i32..5), n),
                prop::collection::vec((0i32..5, 0i32..5), l),
            )
                .prop_map(move |(pts, cen)| {
                    let f = |v: Vec<(i32, i32)>| -> Vec<[f64; 2]> {
                        v.into_iter()
                            .map(|(x, y)| [x as f64 * 100.0, y as f64 * 100.0])
                            .collect()
                    };
                    (f(pts), l, cap, f(cen))
                })
        })
    })
}

fn random_case() -> impl Strategy<Value = (Vec<[f64; 2]>, usize, usize, u64)> {
    (1usize..=12, 1usize..=5).prop_flat_map(|(l, cap)| {
        (
            prop::collection::vec(
                prop_oneof![
                    // Grid cell centres (many duplicates) or arbitrary positions.
                    (-5i32..=5, -5i32..=5).prop_map(|(i, j)| [i as f64 * 100.0, j as f64 * 100.0]),
                    (-600.0f64..600.0, -600.0f64..600.0).prop_map(|(x, y)| [x, y]),
                ],
                l..=l * cap,
            ),
            Just(l),
            Just(cap),
            any::<u64>(),
        )
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(128))]

    #[test]
    fn assignment_step_is_optimal((points, l, cap, centroids) in small_case()) {
        let problem = Problem::new(&points, l, cap);
        let norm_centroids: Vec<[f64; 2]> = centroids
            .iter()
            .map(|c| {
                // Map the centroids the same way as the points (bounding box of points).
                let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
                for p in &points {
                    for d in 0..2 { lo[d] = lo[d].min(p[d]); hi[d] = hi[d].max(p[d]); }
                }
                let half = (0.5 * hi[0] - 0.5 * lo[0]).max(0.5 * hi[1] - 0.5 * lo[1]);
                if half > 0.0 {
                    [(0.5 * c[0] - 0.5 * lo[0]) / half, (0.5 * c[1] - 0.5 * lo[1]) / half]
                } else {
                    [0.0, 0.0]
                }
            })
            .collect();
        let a = problem.assign(&norm_centroids);
        let mut sizes = vec![0usize; l];
        for &j in &a { sizes[j] += 1; }
        prop_assert!(sizes.iter().all(|&s| (1..=cap).contains(&s)));
        let total: i64 = a
            .iter()
            .zip(&problem.norm)
            .map(|(&j, &p)| problem.quantise(dist2(p, norm_centroids[j])))
            .sum();
        prop_assert_eq!(total, brute_force_q(&problem, &norm_centroids, cap));
    }

    #[test]
    fn valid_deterministic_and_no_worse_than_greedy((points, l, cap, seed) in random_case()) {
        let params = ClusterParams { starts: 4, ..ClusterParams::new(l, cap, seed) };
        let a = size_constrained_kmeans(&points, &params).unwrap();
        check_valid(&points, &params, &a);
        let b = size_constrained_kmeans(&points, &params).unwrap();
        prop_assert_eq!(bits(&a), bits(&b));
        let greedy = greedy_baseline(&points, l, cap);
        prop_assert!(
            a.cost <= greedy * (1.0 + 1e-12) + 1e-9,
            "cost {} worse than greedy {}", a.cost, greedy
        );
    }
}

#[test]
fn paper_grid_k100() {
    // Table I: K = 100 devices on an 11 x 11 grid of 100 m cells, C = 4, L = 25.
    let mut total_cost = 0.0;
    let mut total_greedy = 0.0;
    for seed in 0..5 {
        let points = grid_devices(100, 11, 100.0, 100 + seed);
        let params = ClusterParams::for_points(100, 4, seed);
        assert_eq!(params.n_clusters, 25);
        let t = Instant::now();
        let c = size_constrained_kmeans(&points, &params).unwrap();
        let dt = t.elapsed();
        check_valid(&points, &params, &c);
        let again = size_constrained_kmeans(&points, &params).unwrap();
        assert_eq!(bits(&c), bits(&again));
        let greedy = greedy_baseline(&points, 25, 4);
        assert!(c.cost <= greedy);
        total_cost += c.cost;
        total_greedy += greedy;
        println!(
            "K=100 C=4 L=25 seed {seed}: cost {:.0} m^2 (greedy {:.0}) in {:.1} ms",
            c.cost,
            greedy,
            dt.as_secs_f64() * 1e3
        );
    }
    println!("K=100 total cost {total_cost:.0} vs greedy {total_greedy:.0}");
}

#[test]
fn large_k256() {
    // K = 256, C = 4, L = 64 on the 11 x 11 grid and on a sparser 17 x 17 grid.
    for cells in [11, 17] {
        let points = grid_devices(256, cells, 100.0, 7);
        let params = ClusterParams::for_points(256, 4, 1);
        assert_eq!(params.n_clusters, 64);
        let t = Instant::now();
        let c = size_constrained_kmeans(&points, &params).unwrap();
        let dt = t.elapsed();
        check_valid(&points, &params, &c);
        println!(
            "K=256 C=4 L=64 on {cells}x{cells}: cost {:.0} m^2 (greedy {:.0}) in {:.1} ms",
            c.cost,
            greedy_baseline(&points, 64, 4),
            dt.as_secs_f64() * 1e3
        );
    }
}

//! Tests of the world: battery margins, the shield in the world, eqs. (2) and (8), both episode modes, the observation.

use super::*;
use crate::deployment::tests::simple_deployment;
use crate::physics::device_tx_power_mw;
use crate::policy::{step_slot, Greedy, Policy, RandomWalk};

fn paper_world() -> (Deployment, World) {
    let dep = simple_deployment(ScenarioConfig::paper(), 11);
    let w = World::new(&dep, EpisodeMode::Paper).unwrap();
    (dep, w)
}

#[test]
fn beta_golden_values_at_depots_and_centre() {
    let (_, mut w) = paper_world();
    // Full battery (200 quanta) at every depot: h = 0, beta = 200.
    for d in 0..4 {
        let cell = depot_cell(11, d);
        assert_eq!(w.depot_distance(cell), 0);
        assert_eq!(w.margin(cell, 200), 200);
    }
    // The centre (5,5) is 10 cells from every corner: beta = 200 - 10 * 3 = 170.
    assert_eq!(w.depot_distance([5, 5]), 10);
    assert_eq!(w.margin([5, 5], 200), 170);
    w.uavs[0].cell = [5, 5];
    assert_eq!(w.beta(0), 170);
    // With only depot (0,0), the far corner is 20 cells away.
    let mut cfg = ScenarioConfig::paper();
    cfg.depots = 1;
    let w1 = World::new(&simple_deployment(cfg, 1), EpisodeMode::Paper).unwrap();
    assert_eq!(w1.margin([10, 10], 200), 200 - 60);
}

#[test]
fn battery_mask_blocks_stranding_moves() {
    let mut cfg = ScenarioConfig::paper();
    cfg.depots = 1;
    let mut w = World::new(&simple_deployment(cfg, 1), EpisodeMode::Paper).unwrap();
    // At (5,5), 10 cells from depot (0,0), with 32 quanta: beta = 32 - 30 = 2.
    w.uavs[0].cell = [5, 5];
    w.uavs[0].battery = 32;
    let m = w.mask(0);
    let legal = |mv: Move| m.is_legal(Action { mv, schedule: None });
    assert!(!legal(Move::Hover), "hover costs 5 > beta");
    assert!(
        !legal(Move::North) && !legal(Move::East),
        "away from the depot"
    );
    assert!(
        legal(Move::South) && legal(Move::West),
        "towards the depot keeps beta"
    );
    assert!(m.is_legal(Action {
        mv: Move::West,
        schedule: Some(0)
    }));
    // Homing: only moves that shorten the way home, whatever the battery.
    w.uavs[0].battery = 200;
    w.uavs[0].status = UavStatus::Homing;
    let m = w.mask(0);
    assert_eq!(
        m.moves_plain,
        (1 << Move::South as u8) | (1 << Move::West as u8)
    );
}

#[test]
fn cluster_power_equals_sum_of_eq2() {
    let (dep, w) = paper_world();
    for l in 0..w.n_clusters() {
        for cell in [[0u8, 0u8], [5, 5], [10, 3], [7, 9]] {
            let u = grid::cell_offset_m(&dep.config, cell);
            let direct: f32 = dep
                .devices
                .iter()
                .filter(|d| usize::from(d.cluster) == l)
                .map(|d| {
                    let p = grid::cell_offset_m(&dep.config, d.cell);
                    let (dx, dy) = (u[0] - p[0], u[1] - p[1]);
                    device_tx_power_mw(&dep.config.physics, dx * dx + dy * dy)
                })
                .sum();
            let ours = w.cluster_power_mw(l, cell);
            assert!((ours - direct).abs() <= 1e-5 * direct, "{ours} vs {direct}");
        }
    }
}

#[test]
fn ages_follow_eq8_and_reward_matches() {
    let (_, mut w) = paper_world();
    w.set_lambda(25.0);
    let a = Action {
        mv: Move::North,
        schedule: Some(3),
    };
    w.act(0, a).unwrap();
    assert_eq!(
        w.act(
            1,
            Action {
                mv: Move::Hover,
                schedule: Some(3)
            }
        ),
        Err(ActError::Illegal),
        "cluster 3 was claimed by UAV 0"
    );
    w.act(1, Action::IDLE).unwrap();
    let power = w.cluster_power_mw(3, [0, 1]) / 100.0;
    let r = w.end_slot();
    assert_eq!(w.cluster_age(3), 1);
    assert_eq!(w.cluster_age(4), 2);
    assert!((r.power_mw - power).abs() < 1e-9);
    let expected_age = 2.0 - w.cluster_weight(3);
    assert!((r.age - expected_age).abs() < 1e-5, "{}", r.age);
    assert!((r.reward - (-r.age - 25.0 * r.power_mw)).abs() < 1e-6);
    assert_eq!(r.updates, w.cluster_size(3));
    // Battery: UAV 0 moved and scheduled (3 quanta), UAV 1 hovered (5 quanta).
    assert_eq!(w.uav(0).unwrap().battery, 197);
    assert_eq!(w.uav(1).unwrap().battery, 195);
    // Ages cap at A_max.
    for _ in 0..40 {
        w.end_slot();
    }
    assert!(w.ages().iter().all(|&a| (1..=30).contains(&a)));
}

#[test]
fn paper_episode_ends_when_a_uav_must_recharge() {
    let (_, mut w) = paper_world();
    let mut p = Greedy;
    p.reset(&w, 0);
    let mut slots = 0;
    loop {
        let r = step_slot(&mut w, &mut p);
        slots += 1;
        if r.done {
            break;
        }
        assert!(slots < 1000);
    }
    assert!(w
        .uavs()
        .iter()
        .any(|s| w.margin(s.cell, s.battery) < w.recharge_threshold()));
    assert!(w.uavs().iter().all(|s| w.margin(s.cell, s.battery) >= 0));
    assert!(!w.needs_decision(0));
}

#[test]
fn mission_mode_recharges_and_resumes() {
    let dep = simple_deployment(ScenarioConfig::paper(), 5);
    let mut w = World::new(&dep, EpisodeMode::Mission { slots: 600 }).unwrap();
    let mut p = RandomWalk::new(3);
    p.reset(&w, 3);
    let (mut landed, mut took_off, mut homing) = (0u32, 0u32, 0u32);
    loop {
        let r = step_slot(&mut w, &mut p);
        landed += r.events.landed.count_ones();
        took_off += r.events.took_off.count_ones();
        homing += r.events.started_homing.count_ones();
        for u in 0..w.n_uavs() {
            if (r.events.landed >> u) & 1 == 1 {
                let s = w.uav(u).unwrap();
                assert_eq!(w.depot_distance(s.cell), 0, "landed off a depot");
            }
        }
        for u in 0..w.n_uavs() {
            assert!(w.beta(u) >= 0, "UAV {u} stranded");
        }
        if r.done {
            break;
        }
    }
    assert_eq!(w.slot(), 600);
    assert!(landed >= 2, "landed {landed}");
    assert!(took_off >= 2, "took off {took_off}");
    assert!(homing >= 1, "no UAV was flown home");
}

/// Missions keep the default reserve (15 % of a full battery, rounded up), paper episodes
/// none; an explicit one replaces it, and one that leaves no room to fly is refused.
#[test]
fn mission_reserve_defaults_and_limits() {
    let dep = simple_deployment(ScenarioConfig::paper(), 5);
    let full = i32::from(ScenarioConfig::paper().battery_quanta);
    let mut w = World::new(&dep, EpisodeMode::Mission { slots: 10 }).unwrap();
    let want = (full * i32::from(DEFAULT_MISSION_RESERVE_PERCENT) + 99) / 100;
    assert_eq!(w.reserve(), want);
    let paper = World::new(&dep, EpisodeMode::Paper).unwrap();
    assert_eq!(paper.reserve(), 0);
    w.set_reserve_percent(Some(0)).unwrap();
    assert_eq!(w.reserve(), 0);
    w.set_reserve_percent(Some(40)).unwrap();
    assert_eq!(w.reserve(), (full * 40 + 99) / 100);
    assert!(w.set_reserve_percent(Some(100)).is_err());
    assert_eq!(
        w.reserve(),
        (full * 40 + 99) / 100,
        "a refused reserve changes nothing"
    );
    w.set_reserve_percent(None).unwrap();
    assert_eq!(w.reserve(), want);
    // The margin the policies see is the battery above the reserve.
    let s = *w.uav(0).unwrap();
    assert_eq!(
        w.beta(0),
        s.battery - want - w.depot_distance(s.cell) as i32 * w.costs().c_move
    );
}

/// Over missions of the random walk (which pushes every margin to the limit the shield
/// allows), every landing keeps the reserve; with no reserve some land near empty.
#[test]
fn landings_keep_the_reserve() {
    let dep = simple_deployment(ScenarioConfig::paper(), 5);
    let mut lowest = [i32::MAX; 2];
    for (k, pct) in [Some(0u8), None].into_iter().enumerate() {
        let mut w = World::new(&dep, EpisodeMode::Mission { slots: 3000 }).unwrap();
        w.set_reserve_percent(pct).unwrap();
        w.reset(9);
        let mut p = RandomWalk::new(9);
        p.reset(&w, 9);
        let mut landings = 0;
        loop {
            let r = step_slot(&mut w, &mut p);
            assert_eq!(r.events.stranded, 0, "the model's costs never strand");
            for u in 0..w.n_uavs() {
                if (r.events.landed >> u) & 1 == 1 {
                    let b = w.uav(u).unwrap().battery;
                    assert!(
                        b >= w.reserve(),
                        "landed with {b} under the reserve {}",
                        w.reserve()
                    );
                    lowest[k] = lowest[k].min(b);
                    landings += 1;
                }
            }
            if r.done {
                break;
            }
        }
        assert!(landings >= 10, "{landings} landings");
    }
    assert!(
        lowest[0] < lowest[1],
        "the reserve raised the lowest landing: {lowest:?}"
    );
}

/// True costs above the model's strand UAVs when nothing is kept in reserve, and the
/// stranding is counted once per UAV when its battery goes below zero; the noise has its own
/// random stream (the same seed gives the same mission) and 0 is the model.
#[test]
fn energy_noise_strands_without_a_reserve() {
    let dep = simple_deployment(ScenarioConfig::paper(), 5);
    let run = |noise: f32, pct: Option<u8>| -> (u32, f32, [i32; 2]) {
        let mut w = World::new(&dep, EpisodeMode::Mission { slots: 2000 }).unwrap();
        w.set_reserve_percent(pct).unwrap();
        w.set_energy_noise(noise);
        w.reset(4);
        let mut p = RandomWalk::new(4);
        p.reset(&w, 4);
        let (mut stranded, mut age) = (0u32, 0.0f32);
        loop {
            let r = step_slot(&mut w, &mut p);
            stranded += r.events.stranded.count_ones();
            age += r.age;
            if r.done {
                break;
            }
        }
        let b = [w.uav(0).unwrap().battery, w.uav(1).unwrap().battery];
        (stranded, age, b)
    };
    assert_eq!(run(0.5, Some(0)), run(0.5, Some(0)), "seeded");
    assert_ne!(
        run(0.5, Some(0)).2,
        run(0.0, Some(0)).2,
        "the noise changes the costs"
    );
    let (stranded, _, _) = run(1.0, Some(0));
    assert!(
        stranded > 0,
        "costs up to twice the model's with no reserve strand a UAV"
    );
    // Its own stream: the random starts (cells, batteries, ages) are the same with noise.
    for seed in [1, 2, 3] {
        let mut a = World::new(&dep, EpisodeMode::Mission { slots: 10 }).unwrap();
        let mut b = a.clone();
        a.set_starts(Starts::Random);
        b.set_starts(Starts::Random);
        b.set_energy_noise(0.3);
        a.reset(seed);
        b.reset(seed);
        assert_eq!(a.uavs(), b.uavs());
        assert_eq!(a.ages(), b.ages());
    }
    // Counted once per UAV each time its battery goes below zero.
    let mut w = World::new(&dep, EpisodeMode::Mission { slots: 2000 }).unwrap();
    w.set_reserve_percent(Some(0)).unwrap();
    w.set_energy_noise(1.0);
    w.reset(4);
    let mut p = RandomWalk::new(4);
    p.reset(&w, 4);
    let (mut counted, mut entered) = (0u32, 0u32);
    let mut below = [false; 2];
    loop {
        let r = step_slot(&mut w, &mut p);
        counted += r.events.stranded.count_ones();
        for (u, b) in below.iter_mut().enumerate() {
            let s = w.uav(u).unwrap();
            let now = s.battery < 0 && !matches!(s.status, UavStatus::Charging { .. });
            entered += u32::from(now && !*b);
            *b = now;
        }
        if r.done {
            break;
        }
    }
    assert!(entered > 0);
    assert_eq!(counted, entered);
}

#[test]
fn reference_code_episodes_are_fixed_length_and_batteryless() {
    let dep = simple_deployment(ScenarioConfig::reference_code(), 2);
    let mut w = World::new(&dep, EpisodeMode::Paper).unwrap();
    w.reset(9);
    let cells: heapless::Vec<[u8; 2], 8> = w.uavs().iter().map(|s| s.cell).collect();
    w.reset(9);
    assert!(w.uavs().iter().map(|s| s.cell).eq(cells.iter().copied()));
    let mut p = RandomWalk::new(1);
    let mut n = 0;
    while !step_slot(&mut w, &mut p).done {
        n += 1;
    }
    assert_eq!(n + 1, 100);
    assert_eq!(w.beta(0), i32::MAX);
}

#[test]
fn observation_layout_and_range() {
    let (_, mut w) = paper_world();
    let mut obs = [0.0f32; crate::MAX_OBS];
    assert_eq!(w.obs_dim(), 57);
    assert_eq!(w.observe(0, &mut obs), 57);
    // UAV 0 at depot (0,0), full battery; UAV 1 at (10,10).
    assert_eq!(&obs[..7], &[0.0, 0.0, 1.0, 1.0, 1.0, 1.0, 1.0]);
    w.act(
        0,
        Action {
            mv: Move::North,
            schedule: Some(2),
        },
    )
    .unwrap();
    let n = w.observe(1, &mut obs);
    assert_eq!(n, 57);
    assert_eq!(&obs[..4], &[1.0, 1.0, 1.0, 1.0]);
    assert_eq!(obs[4], 0.0);
    assert_eq!(obs[5], 0.1);
    assert_eq!(obs[7 + 25 + 2], 1.0, "claim of cluster 2 is visible");
    assert!(obs[..n].iter().all(|v| (0.0..=1.0).contains(v)));
    assert_eq!(w.observe(5, &mut obs), 0);
    let mut short = [0.0f32; 3];
    assert_eq!(w.observe(0, &mut short), 3);
}

/// Along a random-walk episode, every feature of every UAV's observation is `k / d`
/// for an integer `k` in `[0, d]`, with `d` from `observation_denominators`.
#[test]
fn observation_features_are_integers_over_their_denominators() {
    let (_, mut w) = paper_world();
    let mut d = [0u16; crate::MAX_OBS];
    assert_eq!(w.observation_denominators(&mut d), 57);
    assert_eq!(&d[..8], &[10, 10, 200, 200, 10, 10, 200, 30]);
    assert_eq!(d[7 + 25], 1);
    let mut p = RandomWalk::new(3);
    let mut obs = [0.0f32; crate::MAX_OBS];
    let mut checked = 0;
    w.reset(5);
    for _ in 0..300 {
        for u in 0..w.n_uavs() {
            let n = w.observe(u, &mut obs);
            for (i, (&x, &den)) in obs[..n].iter().zip(&d).enumerate() {
                let k = x * f32::from(den);
                assert!(
                    (k - k.round()).abs() < 1e-3 && (0.0..=f32::from(den)).contains(&k.round()),
                    "feature {i}: {x} is not an integer over {den}"
                );
                checked += 1;
            }
        }
        if step_slot(&mut w, &mut p).done {
            w.reset(6);
            p.reset(&w, 6);
        }
    }
    assert!(checked > 30_000);
    let mut short = [0u16; 3];
    assert_eq!(w.observation_denominators(&mut short), 3);
}

/// `observe_fractions` over `observation_denominators` is exactly `observe`, feature for
/// feature, and the integer networks' input codes from the fractions equal those from the f32
/// features: for the exporter's steps (multiples of the denominators), for steps that are not
/// multiples (the float fallback), in both schemes, in paper episodes and recharge missions
/// (margins that go negative, batteries that refill).
#[test]
fn observe_fractions_are_observe_and_code_alike() {
    use crate::nn::{MlpI16x8View, MlpI8View};
    let mut den = [0u16; crate::MAX_OBS];
    let mut num = [0u16; crate::MAX_OBS];
    let mut obs = [0.0f32; crate::MAX_OBS];
    for mode in [EpisodeMode::Paper, EpisodeMode::Mission { slots: 400 }] {
        let dep = simple_deployment(ScenarioConfig::paper(), 11);
        let mut w = World::new(&dep, mode).unwrap();
        let n = w.observation_denominators(&mut den);
        let exporter: std::vec::Vec<u8> = den[..n].iter().map(|&d| (255 / d * d) as u8).collect();
        let odd: std::vec::Vec<u8> = (0..n).map(|i| [7u8, 255, 1, 99, 200][i % 5]).collect();
        // One-layer networks, only for their input quantisation.
        let (weights, bias, mult, shift) = (std::vec![0u8; n], [0u8; 4], [0u8, 0, 0, 64], [0u8]);
        let mut p = RandomWalk::new(9);
        w.reset(4);
        let mut checked = 0;
        for _ in 0..400 {
            for u in 0..w.n_uavs() {
                assert_eq!(w.observe_fractions(u, &mut num), n);
                assert_eq!(w.observe(u, &mut obs), n);
                for i in 0..n {
                    assert_eq!(
                        (f32::from(num[i]) / f32::from(den[i])).to_bits(),
                        obs[i].to_bits(),
                        "feature {i}"
                    );
                }
                for steps in [&exporter, &odd] {
                    let layer =
                        crate::nn::LayerI8View::new(n, 1, &weights, &bias, &mult, &shift).unwrap();
                    let net8 = MlpI8View::new(&[layer], steps, 1.0).unwrap();
                    let (mut a, mut b) = ([0i8; crate::MAX_OBS], [0i8; crate::MAX_OBS]);
                    net8.quantize_obs(&obs[..n], &mut a[..n]).unwrap();
                    net8.quantize_fractions(&num[..n], &den[..n], &mut b[..n])
                        .unwrap();
                    assert_eq!(a[..n], b[..n]);
                    let layer =
                        crate::nn::LayerI16View::new(n, 1, &weights, &bias, &mult, &shift).unwrap();
                    let net16 = MlpI16x8View::new(&[layer], steps, 1.0).unwrap();
                    let (mut a, mut b) = ([0i16; crate::MAX_OBS], [0i16; crate::MAX_OBS]);
                    net16.quantize_obs(&obs[..n], &mut a[..n]).unwrap();
                    net16
                        .quantize_fractions(&num[..n], &den[..n], &mut b[..n])
                        .unwrap();
                    assert_eq!(a[..n], b[..n]);
                    checked += n;
                }
            }
            if step_slot(&mut w, &mut p).done {
                w.reset(7);
                p.reset(&w, 7);
            }
        }
        assert!(checked > 50_000);
    }
}

#[test]
fn random_starts_are_legal_reachable_and_seeded() {
    let (_, mut w) = paper_world();
    w.set_starts(Starts::Random);
    let full = i32::from(w.config().battery_quanta);
    let a_max = w.config().age_max;
    let mut cells = std::collections::BTreeSet::new();
    let mut batteries = std::collections::BTreeSet::new();
    let mut ages = std::collections::BTreeSet::new();
    for seed in 0..400u64 {
        w.reset(seed);
        for u in 0..w.n_uavs() {
            let s = *w.uav(u).unwrap();
            assert!(
                s.cell[0] < 11 && s.cell[1] < 11,
                "cell {:?} off the grid",
                s.cell
            );
            assert_eq!(s.status, UavStatus::Flying);
            // Reachable: the shield's need at that cell fits a full battery, and the drawn
            // battery covers it, so the UAV is not low (eq. of end_slot) and has a legal action.
            let need = w.battery_needed(s.cell);
            assert!(need <= full && s.battery >= need && s.battery <= full);
            assert!(w.beta(u) >= w.recharge_threshold());
            assert!(w.mask(u).count() > 0);
            cells.insert(s.cell);
            batteries.insert(s.battery);
        }
        for &a in w.ages().iter().take(w.n_clusters()) {
            assert!((1..=a_max).contains(&a));
            ages.insert(a);
        }
    }
    // Spread: many cells, batteries and every age value appear.
    assert!(cells.len() > 60, "{} cells", cells.len());
    assert!(batteries.len() > 50, "{} battery levels", batteries.len());
    assert_eq!(ages.len(), usize::from(a_max));
    // Seeded: one seed, one start; another seed, another start.
    w.reset(7);
    let (u7, a7) = (w.uavs().to_vec(), w.ages().to_vec());
    w.reset(8);
    assert!(w.uavs() != u7.as_slice() || w.ages() != a7.as_slice());
    w.reset(7);
    assert_eq!((w.uavs(), w.ages()), (u7.as_slice(), a7.as_slice()));
    // The setting persists across resets and Depots restores the paper's start.
    w.set_starts(Starts::Depots);
    w.reset(7);
    assert_eq!(w.uav(0).unwrap().cell, depot_cell(11, 0));
    assert_eq!(w.uav(0).unwrap().battery, full);
    assert!(w.ages().iter().all(|&a| a == 1));
}

#[test]
fn random_starts_stay_where_a_single_far_depot_is_reachable() {
    // One depot at (0,0) and a fifth of the battery energy: the far cells cannot be reached,
    // and are never drawn.
    let mut cfg = ScenarioConfig::paper();
    cfg.depots = 1;
    cfg.physics.battery_energy /= 5.0;
    let mut w = World::new(&simple_deployment(cfg, 1), EpisodeMode::Paper).unwrap();
    w.set_starts(Starts::Random);
    let full = i32::from(cfg.battery_quanta);
    let mut far_seen = false;
    for seed in 0..300 {
        w.reset(seed);
        for u in 0..w.n_uavs() {
            let s = *w.uav(u).unwrap();
            assert!(w.battery_needed(s.cell) <= s.battery && s.battery <= full);
            far_seen |= w.depot_distance(s.cell) > 0;
        }
    }
    assert!(far_seen, "some start away from the depot");
    assert!(
        w.battery_needed([10, 10]) > full,
        "the far corner is out of reach"
    );
}

#[test]
fn sync_ages_sets_the_clusters_that_exist_clamped() {
    let (_, mut w) = paper_world();
    let l = w.n_clusters();
    let a_max = w.config().age_max;
    // Against the element-wise rule: cluster `first + i` gets `ages[i]` clamped to
    // `1..=A_max` while it exists; the others keep their age.
    for first in [0, 1, l - 3, l - 1, l, l + 5] {
        for n in [0, 1, 3, 7] {
            let mut before = [0u16; MAX_CLUSTERS];
            before[..l].copy_from_slice(w.ages());
            let mut buf = [0u16; 7];
            for (i, a) in buf.iter_mut().enumerate() {
                *a = [0, 2, a_max + 9][i % 3] + (first + i) as u16 % 2;
            }
            let ages = &buf[..n];
            let set = w.sync_ages(first, ages);
            assert_eq!(set, n.min(l.saturating_sub(first)), "first {first} n {n}");
            for (k, (&now, &was)) in w.ages().iter().zip(&before).enumerate() {
                let want = match k.checked_sub(first).and_then(|i| ages.get(i)) {
                    Some(&a) => a.clamp(1, a_max),
                    None => was,
                };
                assert_eq!(now, want, "cluster {k}, first {first} n {n}");
            }
        }
    }
}

//! Property tests over random valid scenarios and every policy: the shield's guarantees and the
//! model's invariants hold whatever the policy does.

use policy_core::config::StartMode;
use policy_core::grid::cell_offset_m;
use policy_core::policy::{step_slot, Greedy, NearestNeighbour, Policy, RandomWalk, Tour};
use policy_core::rng::Pcg32;
use policy_core::world::UavStatus;
use policy_core::{Action, ActionMask, Deployment, Device, EpisodeMode, ScenarioConfig, World};
use proptest::prelude::*;

/// Picks uniformly among all `5 (L + 1)` raw actions, legal or not: the shield must cope.
struct UniformRaw(Pcg32);

impl Policy for UniformRaw {
    fn name(&self) -> &'static str {
        "raw"
    }
    fn decide(&mut self, w: &World, _u: usize, _m: &ActionMask) -> Action {
        let a = self.0.below(w.n_actions() as u32) as usize;
        Action::from_index(a, w.n_clusters()).unwrap_or(Action::IDLE)
    }
}

fn deployment(cfg: ScenarioConfig, seed: u64) -> Deployment {
    let mut rng = Pcg32::new(seed);
    let l = usize::from(cfg.clusters);
    let mut devices = heapless::Vec::new();
    for i in 0..usize::from(cfg.devices) {
        let cell = [
            rng.below(u32::from(cfg.grid_n)) as u8,
            rng.below(u32::from(cfg.grid_n)) as u8,
        ];
        let weight = (1 + rng.below(4)) as f32;
        devices
            .push(Device {
                cell,
                cluster: (i % l) as u8,
                weight,
            })
            .unwrap();
    }
    let mut centroids = heapless::Vec::new();
    for c in 0..l {
        let members: Vec<[f32; 2]> = devices
            .iter()
            .filter(|d| usize::from(d.cluster) == c)
            .map(|d| cell_offset_m(&cfg, d.cell))
            .collect();
        let n = members.len() as f32;
        let sx: f32 = members.iter().map(|p| p[0]).sum();
        let sy: f32 = members.iter().map(|p| p[1]).sum();
        centroids.push([sx / n, sy / n]).unwrap();
    }
    Deployment {
        config: cfg,
        devices,
        centroids,
    }
}

prop_compose! {
    fn scenario()(
        grid_n in 2u8..=16,
        cap in 1u8..=8,
        k_frac in 0.0f64..1.0,
        uavs in 1u8..=8,
        depots in 1u8..=4,
        age_max in 1u16..=60,
        battery in 40u16..=400,
        charge in 1u32..=4,
        random_start in any::<bool>(),
        battery_on in prop::bool::weighted(0.8),
        seed in any::<u64>(),
    ) -> (ScenarioConfig, u64) {
        let max_k = (64 * u32::from(cap)).min(256);
        let k = (1 + (k_frac * f64::from(max_k - 1)) as u32) as u16;
        let mut cfg = ScenarioConfig::paper();
        cfg.preset = policy_core::Preset::Custom;
        cfg.grid_n = grid_n;
        cfg.devices = k;
        cfg.cluster_capacity = cap;
        cfg.clusters = k.div_ceil(u16::from(cap)) as u8;
        cfg.uavs = uavs;
        cfg.depots = depots;
        cfg.age_max = age_max;
        cfg.battery_quanta = battery;
        cfg.charge_slots = charge;
        cfg.battery_enabled = battery_on;
        cfg.episode_slots = if battery_on { 0 } else { 150 };
        cfg.start = if random_start { StartMode::RandomCells } else { StartMode::Depots };
        (cfg, seed)
    }
}

fn policies(seed: u64, lambda: f32) -> Vec<Box<dyn Policy>> {
    vec![
        Box::new(RandomWalk::new(seed)),
        Box::new(Greedy),
        Box::new(NearestNeighbour::new(seed)),
        Box::new(Tour::new(lambda)),
        Box::new(UniformRaw(Pcg32::new(seed))),
    ]
}

/// Checks the invariants after every slot; returns the number of slots run.
fn run_checked(w: &mut World, p: &mut dyn Policy, seed: u64, max_slots: u32) -> u32 {
    let cfg = *w.config();
    w.reset(seed);
    p.reset(w, seed);
    let mission = matches!(w.mode(), EpisodeMode::Mission { .. });
    // Per UAV: slot at which it started homing, and at which it landed.
    let mut homing_since: [Option<(u32, u32)>; 8] = [None; 8];
    let mut landed_at: [Option<u32>; 8] = [None; 8];
    let mut slots = 0;
    while slots < max_slots {
        let r = step_slot(w, p);
        slots += 1;
        assert!(
            r.power_mw.is_finite() && r.power_mw >= 0.0,
            "power {}",
            r.power_mw
        );
        assert!(r.energy_j.is_finite() && r.energy_j >= 0.0);
        assert!(r.reward.is_finite());
        for &a in w.ages() {
            assert!((1..=cfg.age_max).contains(&a), "age {a}");
        }
        for (u, s) in w.uavs().iter().enumerate() {
            assert!(
                s.cell[0] < cfg.grid_n && s.cell[1] < cfg.grid_n,
                "UAV {u} left the grid"
            );
            if cfg.battery_enabled {
                let beta = w.beta(u);
                assert!(beta >= 0, "UAV {u} beta {beta} < 0");
                // beta >= 0 means the battery covers the way home at c_move per cell.
                assert!(s.battery >= w.depot_distance(s.cell) as i32 * w.costs().c_move);
            }
            let bit = 1u8 << u;
            if mission {
                if r.events.started_homing & bit != 0 {
                    homing_since[u] = Some((r.slot, w.depot_distance(s.cell)));
                }
                if r.events.landed & bit != 0 {
                    assert_eq!(w.depot_distance(s.cell), 0);
                    if let Some((t0, h)) = homing_since[u].take() {
                        assert!(r.slot - t0 <= h, "UAV {u} took too long to get home");
                    }
                    landed_at[u] = Some(r.slot);
                }
                if r.events.took_off & bit != 0 {
                    let t = landed_at[u].take().expect("took off without landing");
                    assert_eq!(r.slot - t, cfg.charge_slots, "UAV {u} recharge time");
                    assert_eq!(s.battery, i32::from(cfg.battery_quanta));
                    assert_eq!(s.status, UavStatus::Flying);
                }
                // Every UAV that ran low is on its way, or on the ground.
                if let Some((t0, h)) = homing_since[u] {
                    assert!(r.slot - t0 <= h, "UAV {u} never made it home");
                }
            }
        }
        if r.done {
            break;
        }
    }
    slots
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    #[test]
    fn paper_episodes_keep_every_invariant((cfg, seed) in scenario()) {
        prop_assume!(cfg.validate().is_ok());
        let dep = deployment(cfg, seed);
        prop_assert_eq!(dep.validate(), Ok(()));
        let mut w = World::new(&dep, EpisodeMode::Paper).unwrap();
        w.set_lambda(25.0);
        for mut p in policies(seed, 25.0) {
            let slots = run_checked(&mut w, p.as_mut(), seed, 3000);
            prop_assert!(w.is_done(), "{} ran {} slots without ending", p.name(), slots);
        }
    }

    #[test]
    fn missions_recharge_and_resume((cfg, seed) in scenario()) {
        prop_assume!(cfg.validate().is_ok());
        let dep = deployment(cfg, seed);
        let mut w = World::new(&dep, EpisodeMode::Mission { slots: 400 }).unwrap();
        w.set_lambda(10.0);
        for mut p in policies(seed, 10.0) {
            let slots = run_checked(&mut w, p.as_mut(), seed, 400);
            prop_assert_eq!(slots, 400);
        }
    }
}

#[test]
fn paper_missions_do_recharge() {
    let dep = deployment(ScenarioConfig::paper(), 4);
    let mut w = World::new(&dep, EpisodeMode::Mission { slots: 1000 }).unwrap();
    for mut p in policies(4, 25.0) {
        w.reset(4);
        p.reset(&w, 4);
        let mut landings = [0u32; 2];
        loop {
            let r = step_slot(&mut w, p.as_mut());
            for (u, n) in landings.iter_mut().enumerate() {
                *n += u32::from((r.events.landed >> u) & 1);
            }
            if r.done {
                break;
            }
        }
        assert!(
            landings.iter().all(|&n| n >= 2),
            "{}: {landings:?}",
            p.name()
        );
    }
}

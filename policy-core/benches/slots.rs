//! Simulator throughput: slots per second, single thread, RW policy, on both presets.
//!
//! `cargo bench -p policy-core --bench slots` (a bench binary, not a timed test). The RW policy
//! computes the full shield mask and draws uniformly among the legal actions every decision.

use std::hint::black_box;
use std::time::Instant;

use policy_core::grid::cell_offset_m;
use policy_core::policy::{step_slot, Policy, RandomWalk};
use policy_core::rng::Pcg32;
use policy_core::{Deployment, Device, EpisodeMode, ScenarioConfig, World};

fn deployment(cfg: ScenarioConfig, seed: u64) -> Deployment {
    let mut rng = Pcg32::new(seed);
    let l = usize::from(cfg.clusters);
    let mut devices = heapless::Vec::new();
    for i in 0..usize::from(cfg.devices) {
        let cell = [
            rng.below(u32::from(cfg.grid_n)) as u8,
            rng.below(u32::from(cfg.grid_n)) as u8,
        ];
        let _ = devices.push(Device {
            cell,
            cluster: (i % l) as u8,
            weight: 1.0 / f32::from(cfg.devices),
        });
    }
    let mut centroids = heapless::Vec::new();
    for c in 0..l {
        let pts: Vec<[f32; 2]> = devices
            .iter()
            .filter(|d| usize::from(d.cluster) == c)
            .map(|d| cell_offset_m(&cfg, d.cell))
            .collect();
        let n = pts.len() as f32;
        let _ = centroids.push([
            pts.iter().map(|p| p[0]).sum::<f32>() / n,
            pts.iter().map(|p| p[1]).sum::<f32>() / n,
        ]);
    }
    Deployment {
        config: cfg,
        devices,
        centroids,
    }
}

fn measure(name: &str, cfg: ScenarioConfig, mode: EpisodeMode) {
    let dep = deployment(cfg, 1);
    let mut world = World::new(&dep, mode).expect("valid preset");
    world.set_lambda(25.0);
    let mut rw = RandomWalk::new(1);
    let target_slots: u64 = 20_000_000;
    // Warm-up.
    let mut episode = 0u64;
    let mut run = |world: &mut World, rw: &mut RandomWalk, slots: u64| {
        let mut n = 0u64;
        let mut acc = 0.0f32;
        while n < slots {
            world.reset(episode);
            rw.reset(world, episode);
            episode += 1;
            loop {
                let r = step_slot(world, rw);
                acc += r.reward;
                n += 1;
                if r.done {
                    break;
                }
            }
        }
        black_box(acc);
        n
    };
    run(&mut world, &mut rw, 200_000);
    let mut best = 0.0f64;
    for _ in 0..3 {
        let t = Instant::now();
        let n = run(&mut world, &mut rw, target_slots / 3);
        let rate = n as f64 / t.elapsed().as_secs_f64();
        best = best.max(rate);
    }
    println!(
        "{name:<32} {:>12.0} slots/s (best of 3 runs of {} slots)",
        best,
        target_slots / 3
    );
}

fn main() {
    println!("single thread, RW policy, lambda = 25");
    measure(
        "reference-code (paper episodes)",
        ScenarioConfig::reference_code(),
        EpisodeMode::Paper,
    );
    measure(
        "paper (paper episodes)",
        ScenarioConfig::paper(),
        EpisodeMode::Paper,
    );
    measure(
        "paper (mission, T = 2000)",
        ScenarioConfig::paper(),
        EpisodeMode::Mission { slots: 2000 },
    );
}

//! Time per training slot on the real world (all UAVs observe, mask and decide, the world
//! steps, transitions enter the replay buffer, one learn step), and the learn step alone.
//!
//! `cargo bench -p host-trainer --features burn --bench dqn_slot [-- reference|paper [native|burn] [slots]]`
//! (without `--features burn` the burn columns say so).
//!
//! Default: the `reference-code` preset (N=10, K=40, L=10, U=2, 100-slot episodes) with the
//! authors' network, hidden (256, 256), one batch of 64 per slot (their 2 UAVs x batch 32) and
//! one learn step per slot — the equal-work comparison (their loop: 3.77 ms/slot).
//! Epsilon is held at 0.05 so that nearly every decision runs the network (the costly case).
//! Reports wall-clock and on-CPU time (from `/proc/thread-self/schedstat`, insensitive to
//! waiting for a core on a shared machine).

mod common;

use std::time::Instant;

use common::cpu_ms;

use host_trainer::dqn::config::{DqnConfig, Engine};
#[cfg(feature = "burn")]
use host_trainer::dqn::learn::Learner;
use host_trainer::dqn::learn::{NativeLearner, StepParams};
use host_trainer::dqn::replay::Batch;
use host_trainer::dqn::rng::Rng;
use host_trainer::dqn::train::{Budget, NoCallbacks, Trainer};
use host_trainer::dqn::{Mlp, MultiAgentEnv, WorldEnv};
use host_trainer::scenario::{configure, generate, Overrides};
use policy_core::EpisodeMode;

fn main() {
    // `cargo bench` passes `--bench`; skip flags.
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with("--"))
        .collect();
    let preset = args.first().map(String::as_str).unwrap_or("reference");
    let engine = match args.get(1).map(String::as_str).unwrap_or("native") {
        "burn" => Engine::Burn,
        _ => Engine::Native,
    };
    let slots: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(5_000);
    let (preset_name, base) = match preset {
        "paper" => ("paper", DqnConfig::default()),
        _ => ("reference-code", DqnConfig::reference_code()),
    };
    let cfg_s = configure(preset_name, &Overrides::default()).expect("preset");
    let dep = generate(cfg_s, preset_name, 1, 4)
        .expect("scenario")
        .deployment;
    let mut env = WorldEnv::new(&dep, EpisodeMode::Paper, 25.0).expect("world");
    let cfg = DqnConfig {
        engine,
        batch_size: 64,
        learning_starts: 500,
        start_e: 0.05,
        end_e: 0.05,
        ..base
    };
    let (d, na, nu) = (env.obs_dim(), env.n_actions(), env.n_agents());
    println!(
        "preset {preset_name} (real World, paper mode): obs {d}, actions {na}, UAVs {nu}, hidden {:?}, batch {} per slot, 1 learn step per slot, engine {engine:?}",
        cfg.hidden, cfg.batch_size
    );

    let mut trainer = Trainer::new(cfg.clone(), d, na, nu).expect("trainer");
    trainer
        .run(&mut env, Budget::slots(2_000), &mut NoCallbacks)
        .expect("warm-up");
    trainer.enable_profiling();
    let (t, c) = (Instant::now(), cpu_ms());
    trainer
        .run(&mut env, Budget::slots(slots), &mut NoCallbacks)
        .expect("run");
    let ms = t.elapsed().as_secs_f64() * 1e3 / slots as f64;
    let cpu = (cpu_ms() - c) / slots as f64;
    let p = *trainer.profile().expect("profile");
    let per = |x: f64| x / p.slots as f64;
    println!(
        "full slot: {ms:.3} ms/slot wall, {cpu:.3} ms/slot on-CPU over {slots} slots ({:.0} slots/s){}",
        1e3 / ms,
        if preset_name == "reference-code" {
            "; target <= 0.75 ms/slot (5x the authors' 3.77)"
        } else {
            ""
        }
    );
    println!(
        "  act {:.3} | world + replay add {:.3} | sample {:.3} | learn {:.3} (forward+target {:.3}, backward {:.3}, clip+adam {:.3}) ms/slot",
        per(p.act),
        per(p.env),
        per(p.sample),
        per(p.learn),
        per(p.learn_parts.forward),
        per(p.learn_parts.backward),
        per(p.learn_parts.update)
    );

    learn_steps(&cfg, d, na);
}

/// The learn step alone on a fixed batch of 64, on this configuration's network and on the
/// paper's: native against burn (with `--features burn`).
fn learn_steps(cfg: &DqnConfig, d: usize, na: usize) {
    // The learn step alone on a fixed batch: this net and the paper's.
    let paper_dims = vec![57, 64, 128, 256, 128, 128, 130];
    for (name, dims) in [
        ("this net", cfg.layer_dims(d, na)),
        ("paper net 57-(64,128,256,128,128)-130", paper_dims),
    ] {
        let mut rng = Rng::new(1, 0);
        let init = Mlp::init(&dims, &mut rng).expect("dims");
        let (d, na) = (dims[0], dims[dims.len() - 1]);
        let mut batch = Batch::new(64, d, na);
        batch.states.iter_mut().for_each(|x| *x = rng.unit_f32());
        batch.next_legal.iter_mut().for_each(|w| *w = u64::MAX);
        for i in 0..64 {
            batch.actions[i] = rng.below(na) as u32;
            batch.rewards[i] = -5.0;
            batch.discounts[i] = 0.99;
        }
        let mut native = NativeLearner::new(init.clone(), StepParams::from_config(cfg));
        for _ in 0..200 {
            native.learn(&batch);
        }
        let n = 2_000;
        let (t, c) = (Instant::now(), cpu_ms());
        for _ in 0..n {
            native.learn(&batch);
        }
        let native_ms = t.elapsed().as_secs_f64() * 1e3 / n as f64;
        let native_cpu = (cpu_ms() - c) / n as f64;
        #[cfg(feature = "burn")]
        let burn = {
            let mut burn = Learner::from_online(
                &DqnConfig {
                    engine: Engine::Burn,
                    ..cfg.clone()
                },
                init,
            )
            .expect("burn engine");
            for _ in 0..30 {
                burn.learn(&batch, None);
            }
            let n_burn = 300;
            let (t, c) = (Instant::now(), cpu_ms());
            for _ in 0..n_burn {
                burn.learn(&batch, None);
            }
            let burn_ms = t.elapsed().as_secs_f64() * 1e3 / n_burn as f64;
            let burn_cpu = (cpu_ms() - c) / n_burn as f64;
            format!("burn flex {burn_ms:.3} / {burn_cpu:.3} (burn's on-CPU is this thread only)")
        };
        #[cfg(not(feature = "burn"))]
        let burn = "burn not built (--features burn)";
        println!(
            "learn step, batch 64, {name} {dims:?}: native {native_ms:.3} ms wall / {native_cpu:.3} on-CPU; {burn}"
        );
    }
}

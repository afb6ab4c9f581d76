//! The evaluation protocol's costs (docs/DESIGN.md §11), on the paper preset's deployments 1-3
//! at lambda = 25, random starts, paper mode:
//!
//! 1. `eval` of RW, GA, NN and Tour over 200 test episodes x 3 deployments (the whole
//!    `host-trainer eval --scenario s1 --scenario s2 --scenario s3` path, pooling included);
//! 2. the rollout planner's time per decision (Tour base, default horizon), over 50 test
//!    episodes of deployment 1.
//!
//! `cargo bench -p host-trainer --bench evaluation [-- EPISODES ROLLOUT_EPISODES]`. Reports
//! wall-clock and on-CPU time (`/proc/thread-self/schedstat`: insensitive to waiting for a
//! core on a shared machine).

mod common;

use std::time::Instant;

use common::cpu_ms;

use host_trainer::eval::{evaluate, evaluate_deployments, make_policy, EvalSettings, PolicySpec};
use host_trainer::rollout::DEFAULT_HORIZON;
use host_trainer::scenario::{configure, generate, Overrides};
use policy_core::rng::Stream;
use policy_core::Starts;

fn main() {
    let args: Vec<u32> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let episodes = args.first().copied().unwrap_or(200);
    let rollout_episodes = args.get(1).copied().unwrap_or(50);
    let cfg = configure("paper", &Overrides::default()).expect("preset");
    let deps: Vec<_> = (1..=3)
        .map(|s| generate(cfg, "paper", s, 8).expect("scenario").deployment)
        .collect();
    let refs: Vec<_> = deps.iter().collect();
    let settings = EvalSettings {
        episodes,
        lambda: 25.0,
        mission_slots: None,
        seed: 1,
        starts: Starts::Random,
        stream: Stream::Test,
    };
    let specs = [
        PolicySpec::Rw,
        PolicySpec::Ga,
        PolicySpec::Nn,
        PolicySpec::Tour,
    ];
    let (t0, c0) = (Instant::now(), cpu_ms());
    let r = evaluate_deployments(&refs, &specs, &settings, true).expect("eval");
    let (wall, cpu) = (t0.elapsed().as_secs_f64(), (cpu_ms() - c0) / 1000.0);
    let slots: u64 = r.pooled.iter().map(|p| p.slots).sum();
    println!(
        "eval rw,ga,nn,tour: {episodes} episodes x 3 deployments = {slots} slots in {wall:.3} s wall, {cpu:.3} s on CPU"
    );

    let spec = PolicySpec::Rollout {
        horizon: DEFAULT_HORIZON,
        base: "tour".into(),
    };
    let s = EvalSettings {
        episodes: rollout_episodes,
        ..settings
    };
    let mut p = make_policy(&spec, &deps[0], 25.0, 1).expect("rollout");
    let (t0, c0) = (Instant::now(), cpu_ms());
    let r = evaluate(&deps[0], p.as_mut(), spec.name(), &s, || {}).expect("rollout eval");
    let (wall, cpu) = (t0.elapsed().as_secs_f64(), (cpu_ms() - c0) / 1000.0);
    // Every UAV decides in every slot of a paper episode (no landings in paper mode).
    let decisions = r.slots * u64::from(deps[0].config.uavs);
    println!(
        "rollout (Tour base, H = {DEFAULT_HORIZON}): {rollout_episodes} episodes, {decisions} decisions in {wall:.2} s wall, {cpu:.2} s on CPU: {:.2} ms per decision on CPU ({:.1} ms per episode)",
        1000.0 * cpu / decisions as f64,
        1000.0 * cpu / f64::from(rollout_episodes)
    );
}

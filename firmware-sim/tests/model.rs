//! A trained model blob flown by the flight-controller loop: the mission equals
//! `host-trainer eval --policy blob:...` on the same scenario and seed, to the last digit, and
//! a blob for another scenario is refused.
#![cfg(feature = "host")]

use std::path::PathBuf;

use firmware_sim::mission::{self, MissionSpec};
use firmware_sim::BaselineKind;
use host_trainer::eval::{evaluate, make_policy, EvalSettings, PolicySpec};
use host_trainer::scenario::{configure, generate, Overrides, ScenarioFile};

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../host-trainer/tests/fixtures")
        .join(name)
}

#[test]
fn model_mission_equals_eval_of_the_same_blob() {
    let file = ScenarioFile::load(&fixture("paper-seed1.json")).unwrap();
    let dep = &file.deployment;
    let path = fixture("fixture-h32.bin");
    let blob: &'static [u8] = Box::leak(std::fs::read(&path).unwrap().into_boxed_slice());
    use policy_core::Starts;
    for (slots, seed, starts, episode) in [
        (500u32, 1u64, Starts::Depots, 0u64),
        (300, 9, Starts::Random, 0),
        (300, 9, Starts::Random, 2),
    ] {
        let spec = MissionSpec {
            policy: BaselineKind::Tour,
            mission_slots: slots,
            lambda: 25.0,
            seed,
            episode,
            starts,
        };
        let mut frames = 0usize;
        let mut sink = |_: &[u8]| frames += 1;
        let summary = mission::simulate_model(dep, &spec, blob, &mut sink).unwrap();
        assert!(frames > 0);
        let ours = mission::results(&summary.metrics, 2);
        // Mission `episode` is test episode `episode` of `host-trainer eval`.
        let settings = EvalSettings {
            episodes: episode as u32 + 1,
            lambda: 25.0,
            mission_slots: Some(slots),
            seed,
            starts,
            stream: host_common::seeds::Stream::Test,
        };
        let mut p = make_policy(&PolicySpec::Blob(path.clone()), dep, 25.0, seed).unwrap();
        let theirs = evaluate(dep, p.as_mut(), "blob".into(), &settings, || {}).unwrap();
        let i = episode as usize;
        let s = &theirs.samples[0];
        assert_eq!(ours.ergodic_age, s.age[i], "{starts:?} episode {episode}");
        assert_eq!(ours.ergodic_power_mw, s.power_mw[i]);
        assert_eq!(ours.reward_per_episode, s.reward[i]);
    }
}

#[test]
fn a_blob_for_another_scenario_is_refused() {
    let cfg = configure("paper", &Overrides::default()).unwrap();
    let other = generate(cfg, "paper", 2, 2).unwrap();
    let blob: &'static [u8] = Box::leak(
        std::fs::read(fixture("fixture-h32.bin"))
            .unwrap()
            .into_boxed_slice(),
    );
    let spec = MissionSpec {
        policy: BaselineKind::Tour,
        mission_slots: 10,
        lambda: 25.0,
        seed: 1,
        episode: 0,
        starts: policy_core::Starts::Depots,
    };
    let err =
        mission::simulate_model(&other.deployment, &spec, blob, &mut |_: &[u8]| {}).unwrap_err();
    assert!(format!("{err:#}").contains("another scenario"), "{err:#}");
}

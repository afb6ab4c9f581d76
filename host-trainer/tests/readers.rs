//! Every reader of the host tools against damaged input: random bytes, truncations and bit
//! flips of valid files. The outcome is a named error or a valid result; never a panic, an
//! abort, or a loaded file with non-finite contents.

use std::path::{Path, PathBuf};

use host_trainer::dqn::{load_checkpoint, save_checkpoint, train, Budget, DqnConfig, WorldEnv};
use host_trainer::rows::{self, EvalRow, MetricsRow};
use host_trainer::scenario::ScenarioFile;
use host_trainer::training::{EVAL_HEADER, METRICS_HEADER};
use policy_core::blob::Blob;
use policy_core::policy::QNetPolicy;
use policy_core::EpisodeMode;
use proptest::prelude::*;

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("readers-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

/// A small valid checkpoint of the paper world, written once.
fn checkpoint_bytes() -> &'static [u8] {
    static BYTES: std::sync::OnceLock<Vec<u8>> = std::sync::OnceLock::new();
    BYTES.get_or_init(|| {
        let file = ScenarioFile::load(&fixture("paper-seed1.json")).unwrap();
        let mut env = WorldEnv::new(&file.deployment, EpisodeMode::Paper, 25.0).unwrap();
        let cfg = DqnConfig {
            hidden: vec![8, 8],
            buffer_size: 500,
            batch_size: 8,
            learning_starts: 20,
            exploration_slots: 100,
            ..DqnConfig::default()
        };
        let t = train(
            &mut env,
            cfg,
            Budget::slots(120),
            &mut host_trainer::dqn::train::NoCallbacks,
        )
        .unwrap();
        let p = tmp("seed.ckpt");
        save_checkpoint(&t, &p, true).unwrap();
        std::fs::read(&p).unwrap()
    })
}

/// `valid` damaged by one of three mutations chosen by `kind`: truncated at `at`, a bit of
/// byte `at` flipped, or replaced by `noise`.
fn damage(valid: &[u8], kind: u8, at: usize, noise: &[u8]) -> Vec<u8> {
    match kind % 3 {
        0 => valid[..at % (valid.len() + 1)].to_vec(),
        1 if !valid.is_empty() => {
            let mut v = valid.to_vec();
            let i = at % v.len();
            v[i] ^= 1 << (at % 8);
            v
        }
        _ => noise.to_vec(),
    }
}

fn write(name: &str, bytes: &[u8]) -> PathBuf {
    let p = tmp(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

fn finite_scenario(f: &ScenarioFile) -> bool {
    f.deployment.devices.iter().all(|d| d.weight.is_finite())
        && f.deployment
            .centroids
            .iter()
            .all(|c| c[0].is_finite() && c[1].is_finite())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, .. ProptestConfig::default() })]

    #[test]
    fn scenario_files(kind in 0u8..3, at in 0usize..1 << 20, noise in proptest::collection::vec(any::<u8>(), 0..2048)) {
        let valid = std::fs::read(fixture("paper-seed1.json")).unwrap();
        let p = write("scenario.json", &damage(&valid, kind, at, &noise));
        if let Ok(f) = ScenarioFile::load(&p) {
            prop_assert!(finite_scenario(&f));
        }
    }

    #[test]
    fn model_blobs(kind in 0u8..3, at in 0usize..1 << 20, noise in proptest::collection::vec(any::<u8>(), 0..4096)) {
        let own = ScenarioFile::load(&fixture("paper-seed1.json")).unwrap();
        for name in ["fixture-h32.bin", "fixture-h32.f32.bin"] {
            let valid = std::fs::read(fixture(name)).unwrap();
            let bytes = damage(&valid, kind, at, &noise);
            // The blob's CRC covers every byte: a damaged blob never parses.
            if bytes != valid {
                prop_assert!(Blob::parse(&bytes).is_err());
                prop_assert!(QNetPolicy::from_blob(&bytes, &own.deployment).is_err());
            }
        }
    }

    #[test]
    fn checkpoints(kind in 0u8..3, at in 0usize..1 << 24, noise in proptest::collection::vec(any::<u8>(), 0..4096)) {
        let valid = checkpoint_bytes();
        let bytes = damage(valid, kind, at, &noise);
        let p = write("damaged.ckpt", &bytes);
        let r = load_checkpoint(&p);
        if bytes.as_slice() != valid {
            prop_assert!(r.is_err(), "a damaged checkpoint loaded");
        } else {
            prop_assert!(r.is_ok());
        }
    }

    #[test]
    fn run_csvs(kind in 0u8..3, at in 0usize..1 << 16, noise in proptest::collection::vec(any::<u8>(), 0..512)) {
        let metrics = format!(
            "{METRICS_HEADER}\n0,55,0,-320.1000,55,6.1000,0.050000,1.0000,,900.0,0.1\n1,110,50,-330.2000,55,6.2000,0.040000,0.9000,0.123400,950.0,0.2\n"
        );
        let evals = format!("{EVAL_HEADER}\n100,1,0.1,6.5000,0.030000,-350.0000,54.00,7.2500,1\n");
        let p = write("metrics.csv", &damage(metrics.as_bytes(), kind, at, &noise));
        // A named error or rows; reaching the end without a panic is the property.
        let _ = rows::read_all::<MetricsRow>(&p, METRICS_HEADER);
        let _ = rows::last_row::<MetricsRow>(&p);
        let p = write("eval.csv", &damage(evals.as_bytes(), kind, at, &noise));
        let _ = rows::read_all::<EvalRow>(&p, EVAL_HEADER);
    }
}

#[cfg(target_os = "linux")]
#[test]
fn readers_refuse_endless_input_quickly() {
    let zero = Path::new("/dev/zero");
    assert!(ScenarioFile::load(zero).is_err());
    assert!(load_checkpoint(zero).is_err());
    assert!(host_trainer::eval::load_blob_policy(
        zero,
        &ScenarioFile::load(&fixture("paper-seed1.json"))
            .unwrap()
            .deployment
    )
    .is_err());
}

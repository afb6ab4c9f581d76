//! Quantised vs float, on the shipped fixture model (see `tests/fixtures/README.md`):
//! policy-core's f32 forward against burn's, int8 against f32 over evaluation rollouts, and the
//! scenario binding of blobs.

use std::path::PathBuf;

use host_trainer::export::{layers_of_f32_blob, quantise_layers, ExportSettings};
use host_trainer::scenario::{configure, generate, Overrides, ScenarioFile};
use policy_core::blob::BlobError;
use policy_core::policy::QNetPolicy;

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

fn scenario() -> ScenarioFile {
    ScenarioFile::load(&fixture("paper-seed1.json")).unwrap()
}

/// policy-core's f32 forward against burn's (the burn engine is a cargo feature).
#[cfg(feature = "burn")]
mod burn_reference {
    use super::fixture;
    use burn::tensor::{Device, Tensor, TensorData};
    use host_trainer::dqn::QNet;
    use host_trainer::export::layers_of_f32_blob;
    use policy_core::blob::Blob;
    use policy_core::nn::Network;
    use policy_core::rng::Pcg32;

    #[test]
    fn policy_core_f32_forward_equals_burn_forward() {
        let bytes = std::fs::read(fixture("fixture-h32.f32.bin")).unwrap();
        let layers = layers_of_f32_blob(&bytes).unwrap();
        let blob = Blob::parse(&bytes).unwrap();
        let Network::F32(ours) = blob.network() else {
            panic!("fixture is not an f32 blob");
        };
        let device = Device::flex();
        let burn_net = QNet::from_layers(&layers, &device).unwrap();
        let (rows, d) = (32usize, ours.input_dim());
        let mut rng = Pcg32::new(5);
        let inputs: Vec<f32> = (0..rows * d)
            .map(|_| rng.below(1 << 20) as f32 / (1 << 20) as f32)
            .collect();
        let q_burn: Vec<f32> = burn_net
            .forward(Tensor::<2>::from_data(
                TensorData::new(inputs.clone(), [rows, d]),
                &device,
            ))
            .into_data()
            .try_into_vec()
            .unwrap();
        let n_out = ours.output_dim();
        let mut q = vec![0.0f32; n_out];
        let mut worst = 0.0f32;
        for r in 0..rows {
            ours.forward(&inputs[r * d..(r + 1) * d], &mut q).unwrap();
            for (a, (&x, &y)) in q
                .iter()
                .zip(&q_burn[r * n_out..(r + 1) * n_out])
                .enumerate()
            {
                let rel = (x - y).abs() / y.abs().max(1.0);
                worst = worst.max(rel);
                assert!(
                    rel <= 1e-5,
                    "row {r} action {a}: policy-core {x} vs burn {y}"
                );
            }
        }
        eprintln!("worst relative difference policy-core vs burn: {worst:e}");
    }
}

#[test]
fn int8_tracks_float_over_evaluation_rollouts() {
    let file = scenario();
    let bytes = std::fs::read(fixture("fixture-h32.f32.bin")).unwrap();
    let layers = layers_of_f32_blob(&bytes).unwrap();
    let s = ExportSettings {
        calib_episodes: 50,
        calib_epsilon: host_trainer::export::DEFAULT_CALIB_EPSILON,
        eval_episodes: 200,
        lambda: 25.0,
        seed: 1,
        rust: false,
    };
    let q = quantise_layers(&layers, &file.deployment, &s).unwrap();
    let a = &q.agreement;
    eprintln!(
        "fixture int8 vs f32: agreement {:.4} over {} decisions, d_age {:+.4}, d_power {:+.4}",
        a.agreement, a.decisions, a.rel_delta_age, a.rel_delta_power
    );
    // Measured on this fixture (a small 32x32 policy, held-out age 7.47, power 0.032 mW):
    // agreement 0.941 on the greedy trajectories and 0.927 on held-out perturbed ones, age
    // +3.1 %, power -0.65 % (format version 1: 0.898, +2.2 %, -2.8 %). The bounds leave a
    // little room, no more.
    assert!(a.decisions > 10_000 && a.perturbed_decisions > 10_000);
    assert!(a.agreement >= 0.92, "agreement {}", a.agreement);
    assert!(
        a.perturbed_agreement >= 0.91,
        "perturbed agreement {}",
        a.perturbed_agreement
    );
    assert!(a.rel_delta_age.abs() <= 0.04, "age {}", a.rel_delta_age);
    assert!(
        a.rel_delta_power.abs() <= 0.02,
        "power {}",
        a.rel_delta_power
    );
    // Out-of-range settings are refused with a message, not a panic.
    for bad in [
        ExportSettings {
            calib_epsilon: 1.5,
            ..s.clone()
        },
        ExportSettings {
            calib_episodes: 0,
            ..s.clone()
        },
    ] {
        let err = quantise_layers(&layers, &file.deployment, &bad).unwrap_err();
        assert!(err.to_string().contains("--calib-"), "{err}");
    }
    // The export is deterministic: it reproduces the shipped int8 blob byte for byte.
    let shipped = std::fs::read(fixture("fixture-h32.bin")).unwrap();
    assert_eq!(
        q.int8_blob, shipped,
        "re-export differs from tests/fixtures/fixture-h32.bin"
    );
    assert_eq!(q.f32_blob, bytes);
}

#[test]
fn blob_for_another_scenario_is_refused() {
    let bytes = std::fs::read(fixture("fixture-h32.bin")).unwrap();
    let own = scenario();
    assert!(QNetPolicy::from_blob(&bytes, &own.deployment).is_ok());
    // Same sizes, other device layout (seed 2): refused.
    let cfg = configure("paper", &Overrides::default()).unwrap();
    let other = generate(cfg, "paper", 2, 2).unwrap();
    let err = QNetPolicy::from_blob(&bytes, &other.deployment).unwrap_err();
    assert_eq!(err, BlobError::ScenarioMismatch);
    // Other sizes (3 UAVs): refused too.
    let cfg = configure(
        "paper",
        &Overrides {
            uavs: Some(3),
            ..Default::default()
        },
    )
    .unwrap();
    let other = generate(cfg, "paper", 1, 2).unwrap();
    assert_eq!(
        QNetPolicy::from_blob(&bytes, &other.deployment).unwrap_err(),
        BlobError::ScenarioMismatch
    );
}

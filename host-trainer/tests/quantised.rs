//! Quantised vs float, on the shipped fixture model (see `tests/fixtures/README.md`):
//! policy-core's f32 forward against burn's, int8 against f32 over evaluation rollouts, and the
//! scenario binding of blobs.

use std::path::PathBuf;

use host_trainer::eval::{evaluate, EvalSettings};
use host_trainer::export::{layers_of_f32_blob, quantise_layers, ExportSettings};
use host_trainer::scenario::{configure, generate, Overrides, ScenarioFile};
use policy_core::blob::BlobError;
use policy_core::policy::{Policy, QNetPolicy};
use policy_core::{Action, ActionMask, World, MAX_OBS};

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

fn scenario() -> ScenarioFile {
    ScenarioFile::load(&fixture("paper-seed1.json")).unwrap()
}

/// A Q-network policy that counts its decisions and checks that the network itself (before
/// the shield's fallback) only ever picks a legal action.
struct Watched<'a> {
    inner: QNetPolicy<'a>,
    decisions: u64,
}

impl<'a> Watched<'a> {
    fn new(inner: QNetPolicy<'a>) -> Self {
        Self {
            inner,
            decisions: 0,
        }
    }
}

impl Policy for Watched<'_> {
    fn name(&self) -> &'static str {
        "watched"
    }

    fn decide(&mut self, w: &World, u: usize, m: &ActionMask) -> Action {
        let mut obs = [0.0f32; MAX_OBS];
        let n = w.observe(u, &mut obs);
        let raw = self
            .inner
            .network()
            .decide(&obs[..n], |a| m.is_legal_index(a))
            .expect("the network runs on the world's observation");
        if let Some(a) = raw {
            assert!(
                m.is_legal_index(a),
                "{} picked illegal action {a}",
                self.inner.name()
            );
        }
        self.decisions += 1;
        self.inner.decide(w, u, m)
    }
}

/// `got` as pretty JSON against `tests/fixtures/<name>`; `UPDATE_FIXTURES=1` rewrites the file.
/// A changed figure is then a reviewed diff of a committed file, not a re-tuned bound.
fn golden(name: &str, got: &impl serde::Serialize) {
    let path = fixture(name);
    let text = serde_json::to_string_pretty(got).unwrap() + "\n";
    if std::env::var("UPDATE_FIXTURES").is_ok_and(|v| v == "1") {
        std::fs::write(&path, &text).unwrap();
        return;
    }
    let want = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("{}: {e} (create it with UPDATE_FIXTURES=1)", path.display()));
    assert_eq!(
        text,
        want,
        "{} differs; if intended, rerun with UPDATE_FIXTURES=1 and commit the diff",
        path.display()
    );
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

/// The committed fixtures' export, for both schemes: int8 against the trained weights
/// (`fixture-h32.bin`, which the MCU image embeds by default) and 16x8 with the grid reference
/// (`fixture-h32-16x8.bin` and its `.f32.bin`).
#[test]
fn integer_blobs_track_float_over_evaluation_rollouts() {
    use host_trainer::export::Reference;
    use host_trainer::quant::Scheme;
    let file = scenario();
    let bytes = std::fs::read(fixture("fixture-h32.f32.bin")).unwrap();
    let layers = layers_of_f32_blob(&bytes).unwrap();
    let base = ExportSettings {
        calib_episodes: 50,
        calib_epsilon: host_trainer::export::DEFAULT_CALIB_EPSILON,
        calib_starts: policy_core::Starts::Depots,
        eval_episodes: 200,
        mission_episodes: 3,
        mission_slots: 2000,
        scheme: Scheme::Int8,
        reference: Reference::Trained,
        lambda: 25.0,
        seed: 1,
        rust: false,
    };
    // The int8 fixture keeps the calibration it was made with (from the depots); the 16x8
    // one has export's defaults (random starts).
    for (scheme, reference, calib_starts, stem) in [
        (
            Scheme::Int8,
            Reference::Trained,
            policy_core::Starts::Depots,
            "fixture-h32",
        ),
        (
            Scheme::Int16x8,
            Reference::Grid,
            policy_core::Starts::Random,
            "fixture-h32-16x8",
        ),
    ] {
        let s = ExportSettings {
            scheme,
            reference,
            calib_starts,
            ..base.clone()
        };
        let q = quantise_layers(&layers, &file.deployment, &s).unwrap();
        let a = &q.agreement;
        eprintln!(
            "fixture {scheme} vs f32 ({}): agreement {:.4} over {} decisions, missions {:.4}, d_age {:+.4}, d_power {:+.4}",
            reference.name(),
            a.test.agreement,
            a.test.decisions,
            a.missions.agreement,
            a.test.rel_delta_age,
            a.test.rel_delta_power
        );
        assert_eq!(a.scheme, scheme);
        // The other scheme against its own reference, and with the grid both against the
        // trained weights too.
        let against: Vec<(Scheme, &str)> = q.others.iter().map(|o| (o.scheme, o.against)).collect();
        let other = if scheme == Scheme::Int8 {
            Scheme::Int16x8
        } else {
            Scheme::Int8
        };
        match reference {
            Reference::Trained => assert_eq!(against, [(other, "trained")]),
            Reference::Grid => assert_eq!(
                against,
                [(scheme, "trained"), (other, "grid"), (other, "trained")]
            ),
        }
        // (1) Exact: the check's rollouts are `host-trainer eval` of each blob, bit for bit.
        let settings = EvalSettings {
            episodes: s.eval_episodes,
            lambda: s.lambda,
            mission_slots: None,
            seed: s.seed,
            starts: policy_core::Starts::Random,
            stream: host_common::seeds::Stream::Test,
        };
        let dep = &file.deployment;
        let mut float = Watched::new(QNetPolicy::from_blob(&q.f32_blob, dep).unwrap());
        let rf = evaluate(dep, &mut float, "f32".into(), &settings, || {}).unwrap();
        let mut int = Watched::new(QNetPolicy::from_blob(&q.int_blob, dep).unwrap());
        let ri = evaluate(dep, &mut int, "int".into(), &settings, || {}).unwrap();
        let t = &a.test;
        assert!(t.agreed <= t.decisions && a.perturbed_agreed <= a.perturbed_decisions);
        assert!(t.near_ties <= t.decisions && t.mean_regret <= t.max_regret);
        assert_eq!(rf.ergodic_age.to_bits(), t.float_age.to_bits());
        assert_eq!(rf.ergodic_power_mw.to_bits(), t.float_power_mw.to_bits());
        assert_eq!(ri.ergodic_age.to_bits(), t.int_age.to_bits());
        assert_eq!(ri.ergodic_power_mw.to_bits(), t.int_power_mw.to_bits());
        // (2) Invariant (asserted inside `Watched`): neither network ever picks an illegal
        // action, and no forward pass failed.
        assert_eq!((float.inner.failures, int.inner.failures), (0, 0));
        assert!(float.decisions > 0 && int.decisions > 0);
        // (3) Regression: every count and ratio equals the committed summary, regenerated
        // with the blob (`UPDATE_FIXTURES=1`, see tests/fixtures/README.md).
        let summary = serde_json::json!({
            "agreement": a,
            "others": q.others,
        });
        golden(&format!("{stem}.agreement.json"), &summary);
        // The export is deterministic: it reproduces the shipped blobs byte for byte.
        let blob_path = fixture(&format!("{stem}.bin"));
        let f32_path = fixture(&format!("{stem}.f32.bin"));
        if std::env::var("UPDATE_FIXTURES").is_ok_and(|v| v == "1") {
            std::fs::write(&blob_path, &q.int_blob).unwrap();
            std::fs::write(&f32_path, &q.f32_blob).unwrap();
        }
        let shipped = std::fs::read(&blob_path).unwrap();
        assert_eq!(
            q.int_blob,
            shipped,
            "re-export differs from {}",
            blob_path.display()
        );
        assert_eq!(q.f32_blob, std::fs::read(&f32_path).unwrap());
        if reference == Reference::Trained {
            assert_eq!(q.f32_blob, bytes);
        }
    }
    // Out-of-range settings are refused with a message, not a panic.
    for bad in [
        ExportSettings {
            calib_epsilon: 1.5,
            ..base.clone()
        },
        ExportSettings {
            calib_episodes: 0,
            ..base.clone()
        },
        ExportSettings {
            eval_episodes: 0,
            ..base.clone()
        },
        ExportSettings {
            mission_episodes: 0,
            ..base.clone()
        },
        ExportSettings {
            lambda: f32::NAN,
            ..base.clone()
        },
    ] {
        let err = quantise_layers(&layers, &file.deployment, &bad).unwrap_err();
        assert!(err.to_string().contains("must"), "{err}");
    }
}

/// The grid reference holds the integer blob's own weights: the 16x8 network follows it at
/// least as closely as it follows the trained weights, and more closely than int8 follows its
/// own.
#[test]
fn grid_reference_is_the_integer_network() {
    use host_trainer::export::Reference;
    use host_trainer::quant::Scheme;
    let file = scenario();
    let bytes = std::fs::read(fixture("fixture-h32.f32.bin")).unwrap();
    let layers = layers_of_f32_blob(&bytes).unwrap();
    let s = ExportSettings {
        calib_episodes: 20,
        calib_epsilon: host_trainer::export::DEFAULT_CALIB_EPSILON,
        calib_starts: policy_core::Starts::Random,
        eval_episodes: 50,
        mission_episodes: 1,
        mission_slots: 500,
        scheme: Scheme::Int16x8,
        reference: Reference::Grid,
        lambda: 25.0,
        seed: 3,
        rust: false,
    };
    let q = quantise_layers(&layers, &file.deployment, &s).unwrap();
    let grid = layers_of_f32_blob(&q.f32_blob).unwrap();
    assert_eq!(grid.len(), layers.len());
    assert!(grid
        .iter()
        .flat_map(|(w, b)| w.iter().chain(b))
        .all(|v| v.is_finite()));
    assert_ne!(
        grid, layers,
        "the grid reference is not the trained weights"
    );
    let a = &q.agreement;
    // 16x8 follows its own grid more closely than int8 follows its own.
    let int8_grid = &q.others[1];
    assert_eq!(
        (int8_grid.scheme, int8_grid.against),
        (Scheme::Int8, "grid")
    );
    assert!(
        a.test.agreed >= int8_grid.test.agreed,
        "16x8 {} vs int8 {}",
        a.test.agreement,
        int8_grid.test.agreement
    );
    let vt = &q.others[0];
    assert_eq!(vt.against, "trained");
    assert!(
        a.test.agreement >= vt.test.agreement,
        "{} vs {}",
        a.test.agreement,
        vt.test.agreement
    );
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

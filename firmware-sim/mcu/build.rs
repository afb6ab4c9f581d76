//! Host side of the image build: embeds the deployment and passes the linker scripts.
//!
//! The deployment is the `deployment` field of a scenario JSON written by
//! `host-trainer scenario` (default `scenarios/paper-seed1.json`, or the file named by the
//! environment variable `UAV_MCU_SCENARIO`). It is deserialised into
//! `policy_core::Deployment` with serde_json, validated, and postcard-encoded into
//! `$OUT_DIR/deployment.postcard`, which the image `include_bytes!`s and decodes with
//! `postcard::from_bytes`. The BS does the clustering; the device only receives the result.
//!
//! The model blob (a `host-trainer export` file, int8 or f32) is the file named by
//! `MCU_MODEL_BLOB` (absolute, or relative to this folder), default the committed fixture
//! `../../host-trainer/tests/fixtures/fixture-h32.bin` (int8, hidden 32,32, trained on
//! `scenarios/paper-seed1.json`). It is copied verbatim to `$OUT_DIR/model.bin`, which the
//! image `include_bytes!`s and parses at start (`Blob::parse`, CRC included) and checks
//! against the deployment's fingerprint. Here it is only parsed to warn early: a blob that
//! does not fit the deployment still builds (the image then refuses it at run time, with
//! exit status 1), so that refusal can be tested.

use std::env;
use std::fs;
use std::path::PathBuf;

use policy_core::blob::Blob;
use policy_core::Deployment;

fn main() {
    let manifest = PathBuf::from(env::var_os("CARGO_MANIFEST_DIR").expect("CARGO_MANIFEST_DIR"));
    let out = PathBuf::from(env::var_os("OUT_DIR").expect("OUT_DIR"));

    // Memory layout and linker scripts (only when linking for a Cortex-M target).
    // One board per core: the Cortex-M4F (thumbv7em-none-eabihf, the default) is the
    // STM32F405 of QEMU `netduinoplus2`, the Cortex-M0 (thumbv6m-none-eabi) the nRF51822 of
    // QEMU `microbit`, the Cortex-M3 (thumbv7m-none-eabi) QEMU `mps2-an385`.
    let target = env::var("TARGET").unwrap_or_default();
    let board = match target.as_str() {
        "thumbv6m-none-eabi" => "nrf51822",
        "thumbv7m-none-eabi" => "an385",
        _ => "stm32f405",
    };
    let layout = manifest.join("memory").join(format!("{board}.x"));
    fs::copy(&layout, out.join("memory.x")).expect("copy the board's memory layout");
    println!("cargo:rustc-link-search={}", out.display());
    println!("cargo:rerun-if-changed={}", layout.display());
    if target.starts_with("thumb") {
        println!("cargo:rustc-link-arg-bins=-Tlink.x");
        if env::var_os("CARGO_FEATURE_DEFMT").is_some() {
            println!("cargo:rustc-link-arg-bins=-Tdefmt.x");
        }
    }

    // The deployment.
    println!("cargo:rerun-if-env-changed=UAV_MCU_SCENARIO");
    let scenario = match env::var_os("UAV_MCU_SCENARIO") {
        Some(p) => PathBuf::from(p),
        None => manifest.join("scenarios/paper-seed1.json"),
    };
    println!("cargo:rerun-if-changed={}", scenario.display());
    let text = fs::read_to_string(&scenario)
        .unwrap_or_else(|e| panic!("cannot read scenario {}: {e}", scenario.display()));
    let json: serde_json::Value = serde_json::from_str(&text)
        .unwrap_or_else(|e| panic!("{}: not JSON: {e}", scenario.display()));
    let dep_json = json
        .get("deployment")
        .unwrap_or_else(|| panic!("{}: no `deployment` field", scenario.display()));
    // The image's capacities (`.cargo/config.toml` [env]) must hold the deployment.
    let count = |field: &str| {
        dep_json
            .get(field)
            .and_then(|v| v.as_array())
            .map_or(0, |a| a.len())
    };
    for (field, n, cap, var) in [
        (
            "devices",
            count("devices"),
            policy_core::MAX_DEVICES,
            "POLICY_CORE_MAX_DEVICES",
        ),
        (
            "centroids",
            count("centroids"),
            policy_core::MAX_CLUSTERS,
            "POLICY_CORE_MAX_CLUSTERS",
        ),
    ] {
        if n > cap {
            panic!(
                "{}: {n} {field}, but the image is built for at most {cap}: raise {var} in \
                 .cargo/config.toml [env] (more RAM)",
                scenario.display()
            );
        }
    }
    let dep: Deployment = serde_json::from_value(dep_json.clone())
        .unwrap_or_else(|e| panic!("{}: bad deployment: {e}", scenario.display()));
    if let Err(e) = dep.validate() {
        panic!("{}: invalid deployment: {e}", scenario.display());
    }
    let bytes = postcard::to_allocvec(&dep).expect("postcard encode");
    // Round trip: what the MCU decodes is what the host read.
    let back: Deployment = postcard::from_bytes(&bytes).expect("postcard decode");
    assert_eq!(back, dep, "postcard round trip changed the deployment");
    fs::write(out.join("deployment.postcard"), &bytes).expect("write deployment.postcard");
    fs::write(
        out.join("scenario.rs"),
        format!(
            "/// Scenario hash (`Deployment::scenario_hash`) of the embedded deployment.\n\
             pub const SCENARIO_HASH: u32 = 0x{:08x};\n\
             /// Length of the postcard-encoded deployment in bytes.\n\
             pub const DEPLOYMENT_LEN: usize = {};\n",
            dep.scenario_hash(),
            bytes.len()
        ),
    )
    .expect("write scenario.rs");

    // The model blob.
    println!("cargo:rerun-if-env-changed=MCU_MODEL_BLOB");
    let model = match env::var_os("MCU_MODEL_BLOB") {
        Some(p) => manifest.join(PathBuf::from(p)),
        None => manifest.join("../../host-trainer/tests/fixtures/fixture-h32.bin"),
    };
    println!("cargo:rerun-if-changed={}", model.display());
    let blob = fs::read(&model)
        .unwrap_or_else(|e| panic!("cannot read model blob {}: {e}", model.display()));
    // The blob's kind selects the network type the image decides with (`model::Net`), so
    // the image links that kind's kernels only; a blob that does not parse keeps every kind
    // (the image then refuses it at start).
    println!("cargo::rustc-check-cfg=cfg(mcu_model, values(\"f32\", \"int8\", \"16x8\", \"any\"))");
    let kind = Blob::parse(&blob).map_or("any", |b| b.kind().name());
    println!("cargo::rustc-cfg=mcu_model=\"{kind}\"");
    match Blob::parse(&blob) {
        Ok(b) if b.check_fingerprint(&dep.fingerprint()).is_err() => println!(
            "cargo:warning=model blob {} was made for another scenario than {}; \
             the image will refuse it (policy=dqn exits with status 1)",
            model.display(),
            scenario.display()
        ),
        Ok(_) => {}
        Err(e) => println!(
            "cargo:warning=model blob {} does not parse ({e}); \
             the image will refuse it (policy=dqn exits with status 1)",
            model.display()
        ),
    }
    fs::write(out.join("model.bin"), &blob).expect("write model.bin");
}

//! `host-trainer reproduce --quick` at test size: every promised file is produced and is
//! non-trivial (figures decode to real pictures, tables hold every policy, the JSON parses and
//! holds every result).

use std::path::{Path, PathBuf};
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_host-trainer"))
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ht-repro-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// Decodes a PNG; returns width, height and the fraction of pixels that are not white.
fn decode_png(path: &Path) -> (u32, u32, f64) {
    let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let decoder = png::Decoder::new(std::io::BufReader::new(file));
    let mut reader = decoder
        .read_info()
        .unwrap_or_else(|e| panic!("{} is not a PNG: {e}", path.display()));
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader
        .next_frame(&mut buf)
        .unwrap_or_else(|e| panic!("{}: cannot decode: {e}", path.display()));
    let channels = info.color_type.samples();
    assert_eq!(info.bit_depth, png::BitDepth::Eight, "{}", path.display());
    let data = &buf[..info.buffer_size()];
    let px = data.chunks_exact(channels);
    let n = px.len();
    let inked = px.filter(|p| p.iter().take(3).any(|&c| c < 240)).count();
    (info.width, info.height, inked as f64 / n as f64)
}

fn run_reproduce(out: &Path, extra: &[&str]) -> String {
    let o = bin()
        .args([
            "reproduce",
            "--quick",
            "--test-size",
            "--jobs",
            "2",
            "--out",
        ])
        .arg(out)
        .args(extra)
        .output()
        .expect("run host-trainer reproduce");
    let stdout = String::from_utf8_lossy(&o.stdout).to_string();
    let stderr = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(o.status.success(), "{stdout}\n{stderr}");
    assert!(stderr.contains("expect about"), "{stderr}");
    stdout
}

#[test]
fn quick_reproduction_writes_every_promised_file() {
    let out = tmp("quick");
    let stdout = run_reproduce(&out, &[]);
    assert!(stdout.contains("results.md"), "{stdout}");

    // Figures: decodable, of a sensible size, with ink on them.
    for (name, min_w, min_h) in [
        ("fig2_trajectories.png", 2000, 800),
        ("fig3_vs_lambda.png", 1500, 500),
        ("fig4_region.png", 800, 600),
        ("learning_curves.png", 1500, 500),
    ] {
        let p = out.join(name);
        let (w, h, ink) = decode_png(&p);
        assert!(
            w >= min_w && h >= min_h && w <= 6000 && h <= 4000,
            "{name}: {w}x{h}"
        );
        assert!(
            ink > 0.02 && ink < 0.9,
            "{name}: {:.1}% of pixels not white",
            100.0 * ink
        );
    }

    // Other artefacts.
    for f in [
        "scenario.json",
        "policy_l25.bin",
        "policy_l25.f32.bin",
        "runs/d0_u2_k100_l0/metrics.csv",
        "runs/d1_u2_k100_l25/best.ckpt",
        "scenarios/scenario_d1_u2_k100.json",
        "episodes.csv",
    ] {
        let len = std::fs::metadata(out.join(f))
            .unwrap_or_else(|e| panic!("{f}: {e}"))
            .len();
        assert!(len > 100, "{f}: {len} bytes");
    }

    // results.md: a row for every policy in every table.
    let md = std::fs::read_to_string(out.join("results.md")).unwrap();
    for row in [
        "| RW |",
        "| GA |",
        "| NN |",
        "| Tour |",
        "| DQN |",
        "| 16x8 | grid | paper |",
        "| int8 | trained | missions |",
        "| DQN 16x8 (flight controller) |",
        "| DQN f32 blob |",
        "| DQN paper-trained (f32) |",
        "### Pooled over 2 deployments",
        "| `runs/d1_u2_k100_l25_m100` |",
        "| 0 |",
        "| 25 |",
        "| `runs/d0_u2_k100_l0` |",
        "| `runs/d1_u2_k100_l25` |",
        "| rollout (Tour base, H = 30) |",
        "### Per deployment",
        "| **total** |",
    ] {
        assert!(md.contains(row), "results.md has no `{row}` row:\n{md}");
    }
    for section in [
        "## Scenario",
        "## The paper's claims, checked",
        "## Wall times",
        "## Configurations",
        "![fig2_trajectories.png](fig2_trajectories.png)",
    ] {
        assert!(md.contains(section), "results.md lacks `{section}`");
    }

    // results.json: parses and holds every result.
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap())
            .expect("results.json parses");
    assert_eq!(doc["seed"], 1);
    assert_eq!(doc["scenarios"][0]["config"]["devices"], 100);
    // Two deployments x two lambdas, and the two pooled points.
    let points = doc["points"].as_array().unwrap();
    assert_eq!(points.len(), 4);
    let pooled = doc["pooled"].as_array().unwrap();
    assert_eq!(pooled.len(), 2);
    for p in points.iter().chain(pooled) {
        assert!(p["dqn"]["ergodic_age"].as_f64().unwrap() > 0.0, "{p}");
        assert!(
            p["dqn"]["ci95"]["ergodic_age"].as_f64().unwrap() > 0.0,
            "{p}"
        );
        let names: Vec<&str> = p["baselines"]
            .as_array()
            .unwrap()
            .iter()
            .map(|b| b["policy"].as_str().unwrap())
            .collect();
        assert_eq!(names, ["rw", "ga", "nn", "tour", "rollout"]);
        assert_eq!(p["verdicts"].as_array().unwrap().len(), 5);
    }
    assert_eq!(pooled[0]["deployments"], 2);
    assert_eq!(pooled[0]["dqn"]["deployments"], 2);
    assert_eq!(doc["evaluation"]["starts"], "random");
    assert_eq!(doc["evaluation"]["seed_streams"]["validation"]["stream"], 2);
    let agree = doc["export"]["agreement"]["agreement"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&agree));
    // The missions fly each deployment's mission-trained flight policy, the paper-trained one
    // beside it; the rollout on deployment 0 only, so the pooled table has one row fewer.
    let mission = doc["mission"]["results"].as_array().unwrap();
    let names: Vec<&str> = mission
        .iter()
        .map(|r| r["policy"].as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        [
            "dqn-16x8",
            "dqn-f32",
            "dqn-paper",
            "rw",
            "ga",
            "nn",
            "tour",
            "rollout"
        ]
    );
    assert_eq!(doc["mission"]["missions"], 2);
    assert_eq!(doc["mission"]["deployment"], 0);
    // Every run trained for its own budget: the flight runs for the plan's flight budget, with
    // the overrides of that budget, the paper-trained ones for the plan's.
    let plan = &doc["plan"];
    let (paper_slots, flight_slots) = (
        plan["train_slots"].as_u64().unwrap(),
        plan["flight_train_slots"].as_u64().unwrap(),
    );
    assert!(flight_slots > paper_slots);
    let training = doc["training"].as_array().unwrap();
    assert_eq!(training.len(), 6);
    for r in training {
        let want = if r["mission_slots"].is_null() {
            paper_slots
        } else {
            flight_slots
        };
        let got = r["outcome"]["slots"].as_u64().unwrap();
        // A run stops at the end of the episode in which it spends its budget: a mission run
        // at a whole number of missions, a paper one within an episode (far below 1000 slots).
        match r["mission_slots"].as_u64() {
            Some(t) => assert_eq!(got, want.div_ceil(t) * t, "{}", r["run_dir"]),
            None => assert!(
                got >= want && got < want + 1000,
                "{}: {got} slots, budget {want}",
                r["run_dir"]
            ),
        }
        assert_eq!(r["stopped_by_cap"], false);
        let config: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(Path::new(r["run_dir"].as_str().unwrap()).join("config.json"))
                .unwrap(),
        )
        .unwrap();
        assert_eq!(config["budget"]["slots"].as_u64(), Some(want));
        assert_eq!(config["dqn"]["exploration_slots"].as_u64(), Some(want / 2));
    }
    assert_eq!(mission[0]["episodes"], 2);
    assert_eq!(doc["mission"]["comparisons"].as_array().unwrap().len(), 7);
    let others = doc["mission_others"].as_array().unwrap();
    assert_eq!(others.len(), 1);
    assert_eq!(others[0]["deployment"], 1);
    assert_eq!(others[0]["results"].as_array().unwrap().len(), 7);
    let pooled_m = &doc["mission_pooled"];
    assert_eq!(pooled_m["deployments"], 2);
    assert_eq!(pooled_m["results"][0]["episodes"], 4);
    assert_eq!(pooled_m["results"].as_array().unwrap().len(), 7);
    assert!(out.join("policy_l25_d1.bin").is_file());
    assert!(doc["claims"].as_array().unwrap().len() >= 4);
    assert!(doc["timings_s"]["total_s"].as_f64().unwrap() > 0.0);
    let training = doc["training"].as_array().unwrap();
    assert_eq!(training.len(), 6);
    assert_eq!(training[5]["mission_slots"], 100);
    assert!(training[0].get("mission_slots").is_none());

    // Again with --reuse: the runs are kept, the report rewritten with the same numbers.
    let first = doc["points"].clone();
    run_reproduce(&out, &["--reuse"]);
    let again: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    assert_eq!(again["training"][0]["reused"], true);
    assert_eq!(again["points"], first);

    // Packed into a pretrained folder, then reproduced from it without training: every
    // figure and table again, the PNGs byte for byte.
    let packed = tmp("packed");
    let o = bin()
        .args(["pack", "--report"])
        .arg(&out)
        .arg("--out")
        .arg(&packed)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in [
        "manifest.json",
        "results.json",
        "d0_l0.bin",
        "d0_l25.f32.bin",
        "d1_l25.bin",
        "d0_l25.curve.csv",
        "d0_l25_m100.bin",
        "d1_l25_m100.f32.bin",
    ] {
        assert!(packed.join(f).is_file(), "pack wrote no {f}");
    }
    assert!(!packed.join("d1_l25.curve.csv").exists());
    assert!(!packed.join("d0_l25_m100.curve.csv").exists());
    assert_eq!(
        std::fs::read(packed.join("d0_l25_m100.bin")).unwrap(),
        std::fs::read(out.join("policy_l25.bin")).unwrap(),
        "the packed flight blob is the reproduction's"
    );
    assert_eq!(
        std::fs::read(packed.join("d1_l25_m100.bin")).unwrap(),
        std::fs::read(out.join("policy_l25_d1.bin")).unwrap(),
        "deployment 1's packed flight blob is the reproduction's"
    );
    let from = tmp("from-pretrained");
    run_reproduce(&from, &["--pretrained", packed.to_str().unwrap()]);
    let pre: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(from.join("results.json")).unwrap()).unwrap();
    for k in [
        "points",
        "pooled",
        "mission",
        "mission_others",
        "mission_pooled",
        "trajectories",
        "claims",
    ] {
        assert_eq!(pre[k], again[k], "`{k}` differs from the trained run's");
    }
    assert_eq!(pre["export"]["agreement"], again["export"]["agreement"]);
    assert_eq!(pre["training"].as_array().unwrap().len(), 6);
    assert_eq!(
        pre["training"][1]["outcome"]["slots"],
        again["training"][1]["outcome"]["slots"]
    );
    assert_eq!(pre["pretrained"]["dir"], packed.to_str().unwrap());
    for f in [
        "fig2_trajectories.png",
        "fig3_vs_lambda.png",
        "fig4_region.png",
        "learning_curves.png",
        "episodes.csv",
    ] {
        assert!(
            std::fs::read(from.join(f)).unwrap() == std::fs::read(out.join(f)).unwrap(),
            "{f} differs from the trained run's"
        );
    }
    let md = std::fs::read_to_string(from.join("results.md")).unwrap();
    assert!(md.contains("This run trained nothing"), "{md}");
    assert!(md.contains("No training in this run"), "{md}");

    // Refusals: another plan, --reuse with it, a missing file, a tampered blob.
    let fail = |args: &[&str], want: &str| {
        let o = bin()
            .args(["reproduce", "--jobs", "2", "--out"])
            .arg(tmp("refused"))
            .args(args)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr).to_string();
        assert!(!o.status.success(), "{args:?} succeeded");
        assert!(err.contains(want), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    };
    let dir = packed.to_str().unwrap();
    fail(&["--quick", "--pretrained", dir], "another plan");
    fail(
        &["--quick", "--test-size", "--seed", "2", "--pretrained", dir],
        "seed",
    );
    fail(
        &["--quick", "--test-size", "--reuse", "--pretrained", dir],
        "--reuse",
    );
    let good = std::fs::read(packed.join("d0_l25.bin")).unwrap();
    let mut blob = good.clone();
    let mid = blob.len() / 2;
    blob[mid] ^= 0x40;
    std::fs::write(packed.join("d0_l25.bin"), &blob).unwrap();
    fail(&["--quick", "--test-size", "--pretrained", dir], "CRC");
    std::fs::write(packed.join("d0_l25.bin"), &good).unwrap();
    // A valid blob of the same deployment, but not the export of the flight weights.
    let flight = std::fs::read(packed.join("d0_l25_m100.bin")).unwrap();
    std::fs::copy(packed.join("d0_l0.bin"), packed.join("d0_l25_m100.bin")).unwrap();
    fail(
        &["--quick", "--test-size", "--pretrained", dir],
        "byte for byte",
    );
    std::fs::write(packed.join("d0_l25_m100.bin"), &flight).unwrap();
    // Weights of another deployment.
    let d0 = std::fs::read(packed.join("d0_l0.f32.bin")).unwrap();
    std::fs::copy(packed.join("d1_l0.f32.bin"), packed.join("d0_l0.f32.bin")).unwrap();
    fail(
        &["--quick", "--test-size", "--pretrained", dir],
        "another scenario",
    );
    std::fs::write(packed.join("d0_l0.f32.bin"), &d0).unwrap();
    std::fs::remove_file(packed.join("d1_l0.f32.bin")).unwrap();
    fail(
        &["--quick", "--test-size", "--pretrained", dir],
        "d1_l0.f32.bin, which is missing",
    );
    let o = bin()
        .args(["pack", "--report"])
        .arg(from.join("scenarios"))
        .arg("--out")
        .arg(tmp("nopack"))
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("results.json"));
    for d in [&out, &packed, &from] {
        std::fs::remove_dir_all(d).ok();
    }
}

#[test]
fn reproduce_rejects_bad_flags() {
    let o = bin()
        .args(["reproduce", "--quick", "--full", "--out"])
        .arg(tmp("bad"))
        .output()
        .unwrap();
    assert!(!o.status.success());
    let o = bin()
        .args(["reproduce", "--jobs", "0", "--out"])
        .arg(tmp("bad2"))
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("--jobs"), "{err}");
}

/// `--full` at test size: the U and K variants are trained and evaluated, Fig. 4 gets its
/// per-U and per-K panels, and the claim about them is checked instead of skipped.
#[test]
fn full_variants_at_test_size() {
    let out = tmp("full");
    let o = bin()
        .args([
            "reproduce",
            "--full",
            "--test-size",
            "--deployments",
            "1",
            "--jobs",
            "2",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in [
        "scenarios/scenario_d0_u1_k100.json",
        "scenarios/scenario_d0_u3_k100.json",
        "scenarios/scenario_d0_u2_k50.json",
        "runs/d0_u3_k100_l25/best.ckpt",
        "runs/d0_u2_k50_l0/metrics.csv",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }
    let (w, h, ink) = decode_png(&out.join("fig4_region.png"));
    assert!(w >= 2400 && h >= 700 && ink > 0.02, "{w}x{h}, {ink}");
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    assert_eq!(doc["points"].as_array().unwrap().len(), 8);
    let claims = doc["claims"].as_array().unwrap();
    let region = claims
        .iter()
        .find(|c| c["claim"].as_str().unwrap().contains("More UAVs"))
        .unwrap();
    assert_ne!(region["verdict"], "not run", "{region}");
    let md = std::fs::read_to_string(out.join("results.md")).unwrap();
    assert!(md.contains("### Variants (Fig. 4)"), "{md}");
    assert!(md.contains("| 3 | 100 | 25 |"), "{md}");
    std::fs::remove_dir_all(&out).ok();
}

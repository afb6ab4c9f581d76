//! The `host-trainer` command line as a user runs it: outputs, JSON, and errors.

use std::path::PathBuf;
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_host-trainer"))
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ht-cli-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn scenario(dir: &std::path::Path, extra: &[&str]) -> PathBuf {
    let p = dir.join("scenario.json");
    let out = bin()
        .args(["scenario", "--preset", "paper", "--seed", "1", "--out"])
        .arg(&p)
        .args(extra)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("clusters of"), "{text}");
    p
}

#[test]
fn scenario_is_reproducible_from_its_seed() {
    let d1 = tmp("s1");
    let d2 = tmp("s2");
    let a = std::fs::read(scenario(&d1, &[])).unwrap();
    let b = std::fs::read(scenario(&d2, &[])).unwrap();
    assert_eq!(a, b);
    let v: serde_json::Value = serde_json::from_slice(&a).unwrap();
    assert_eq!(v["generator"]["seed"], 1);
    assert_eq!(v["deployment"]["devices"].as_array().unwrap().len(), 100);
    assert_eq!(v["deployment"]["centroids"].as_array().unwrap().len(), 25);
}

#[test]
fn eval_table_and_json_hold_every_policy_seed_and_config() {
    let d = tmp("eval");
    let s = scenario(&d, &["--k", "40", "--uavs", "3"]);
    let json = d.join("out.json");
    let out = bin()
        .args([
            "eval",
            "--quiet",
            "--episodes",
            "20",
            "--lambda",
            "25",
            "--seed",
            "7",
            "--scenario",
        ])
        .arg(&s)
        .arg("--json")
        .arg(&json)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let table = String::from_utf8_lossy(&out.stdout);
    for p in [
        "rw",
        "ga",
        "nn",
        "tour",
        "ergodic age",
        "power (mW)",
        "RR bound",
    ] {
        assert!(table.contains(p), "missing {p} in\n{table}");
    }
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    assert_eq!(v["settings"]["seed"], 7);
    assert_eq!(v["settings"]["episodes"], 20);
    assert_eq!(v["config"]["uavs"], 3);
    assert_eq!(v["config"]["devices"], 40);
    let results = v["results"].as_array().unwrap();
    assert_eq!(results.len(), 4);
    for r in results {
        assert_eq!(r["episodes"], 20);
        assert!(r["ergodic_age"].as_f64().unwrap() >= 1.0);
    }
}

#[test]
fn bad_input_is_a_clear_error_not_a_panic() {
    let d = tmp("bad");
    let cases: Vec<(Vec<String>, &str)> = vec![
        (
            vec![
                "eval".into(),
                "--scenario".into(),
                d.join("missing.json").display().to_string(),
            ],
            "cannot read",
        ),
        (
            vec![
                "scenario".into(),
                "--preset".into(),
                "nope".into(),
                "--out".into(),
                d.join("x.json").display().to_string(),
            ],
            "unknown preset",
        ),
        (
            vec![
                "scenario".into(),
                "--uavs".into(),
                "0".into(),
                "--out".into(),
                d.join("x.json").display().to_string(),
            ],
            "no UAVs",
        ),
        (
            vec![
                "scenario".into(),
                "--depots".into(),
                "9".into(),
                "--out".into(),
                d.join("x.json").display().to_string(),
            ],
            "depots",
        ),
        (
            vec![
                "scenario".into(),
                "--k".into(),
                "1000".into(),
                "--out".into(),
                d.join("x.json").display().to_string(),
            ],
            "exceeds",
        ),
    ];
    for (args, needle) in cases {
        let out = bin().args(&args).output().unwrap();
        assert_eq!(out.status.code(), Some(1), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains("error:") && err.contains(needle),
            "{args:?}: {err}"
        );
        assert!(!err.contains("panicked"), "{err}");
    }
    let garbage = d.join("garbage.json");
    std::fs::write(&garbage, b"{\"format\": 3").unwrap();
    let s = scenario(&d, &[]);
    for (args, needle) in [
        (
            vec!["--scenario".to_string(), garbage.display().to_string()],
            "not a valid scenario",
        ),
        (
            vec![
                "--scenario".to_string(),
                s.display().to_string(),
                "--policy".into(),
                "foo".into(),
            ],
            "unknown policy",
        ),
        (
            vec![
                "--scenario".to_string(),
                s.display().to_string(),
                "--lambda=-1".into(),
            ],
            "lambda",
        ),
        (
            vec![
                "--scenario".to_string(),
                s.display().to_string(),
                "--episodes".into(),
                "0".into(),
            ],
            "episodes",
        ),
    ] {
        let out = bin().arg("eval").args(&args).output().unwrap();
        assert_eq!(out.status.code(), Some(1), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(needle), "{args:?}: {err}");
    }
    // Unknown flags are rejected by the parser with usage help (exit code 2).
    let out = bin().args(["eval", "--bogus"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
}

/// The sanity relations the baselines must show on the paper preset (seed 1, lambda = 25).
#[test]
fn baselines_show_the_expected_ordering_on_the_paper_preset() {
    use host_trainer::eval::{evaluate_all, parse_policies, rr_bound, EvalSettings};
    use host_trainer::scenario::{configure, generate, Overrides};
    let cfg = configure("paper", &Overrides::default()).unwrap();
    let file = generate(cfg, "paper", 1, 8).unwrap();
    let dep = &file.deployment;
    let specs = parse_policies("rw,ga,nn,tour").unwrap();
    for mission in [None, Some(2000)] {
        let s = EvalSettings {
            episodes: if mission.is_some() { 20 } else { 200 },
            lambda: 25.0,
            mission_slots: mission,
            seed: 1,
        };
        let r = evaluate_all(dep, &specs, &s, true).unwrap();
        let (rw, ga, nn, tour) = (&r[0], &r[1], &r[2], &r[3]);
        let bound = rr_bound(dep);
        assert!(
            (ga.ergodic_age - bound).abs() / bound < 0.1,
            "GA age {} vs bound {bound}",
            ga.ergodic_age
        );
        assert!(
            nn.ergodic_power_mw < ga.ergodic_power_mw && nn.ergodic_power_mw < rw.ergodic_power_mw
        );
        assert!(tour.ergodic_power_mw < ga.ergodic_power_mw);
        assert!(
            tour.ergodic_age < 1.05 * ga.ergodic_age,
            "Tour age {} vs GA {}",
            tour.ergodic_age,
            ga.ergodic_age
        );
        assert!(tour.ergodic_age < rw.ergodic_age && tour.ergodic_age < nn.ergodic_age);
    }
}

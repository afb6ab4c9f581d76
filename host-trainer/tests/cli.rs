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
    assert_eq!(v["settings"]["starts"], "random");
    assert_eq!(v["settings"]["stream"], "test");
    assert_eq!(v["seed_streams"]["test"]["base"], 7);
    let results = v["deployments"][0]["results"].as_array().unwrap();
    assert_eq!(results.len(), 4);
    for r in results {
        assert_eq!(r["episodes"], 20);
        assert!(r["ergodic_age"].as_f64().unwrap() >= 1.0);
        // Every figure carries its 95 % interval, finite and positive over random starts.
        for f in ["ergodic_age", "ergodic_power_mw", "reward_per_episode"] {
            let h = r["ci95"][f].as_f64().unwrap();
            assert!(h.is_finite() && h > 0.0, "{f}: {h}");
        }
    }
    // Six paired comparisons of four policies, each with a verdict.
    let cmp = v["deployments"][0]["comparisons"].as_array().unwrap();
    assert_eq!(cmp.len(), 6);
    assert!(cmp.iter().all(|c| c["verdict"].is_string()));
    assert!(table.contains(" ± "), "{table}");
}

/// Two scenarios: each deployment's table and the pooled one; a trained policy is refused
/// with several deployments; the per-episode CSV has a row per policy, deployment and episode.
#[test]
fn eval_pools_several_deployments() {
    let d = tmp("pool");
    let mut files = Vec::new();
    for seed in [1, 2] {
        let s = d.join(format!("s{seed}.json"));
        let out = bin()
            .args([
                "scenario",
                "--preset",
                "paper",
                "--seed",
                &seed.to_string(),
                "--out",
            ])
            .arg(&s)
            .output()
            .unwrap();
        assert!(out.status.success());
        files.push(s);
    }
    let csv = d.join("episodes.csv");
    let out = bin()
        .args([
            "eval",
            "--policy",
            "ga,tour,rollout:2",
            "--episodes",
            "6",
            "--quiet",
        ])
        .args(["--scenario"])
        .arg(&files[0])
        .args(["--scenario"])
        .arg(&files[1])
        .arg("--episodes-csv")
        .arg(&csv)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let table = String::from_utf8_lossy(&out.stdout);
    assert!(table.contains("pooled over 2 deployments"), "{table}");
    // A row in each deployment's table and the pooled one, and two pooled comparisons.
    assert_eq!(table.matches("rollout:2:tour").count(), 3 + 2, "{table}");
    let rows = std::fs::read_to_string(&csv).unwrap();
    assert_eq!(rows.lines().count(), 1 + 3 * 2 * 6);
    let out = bin()
        .args(["eval", "--policy", "dqn:nowhere", "--scenario"])
        .arg(&files[0])
        .arg("--scenario")
        .arg(&files[1])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("trained on one deployment"));
}

/// `blob:…{d}…` flies each deployment's own blob (`{d}` is the position of its `--scenario`),
/// so that trained policies pool: a missing file of deployment 1 is named, and with both
/// present the pooled table holds the blob.
#[test]
fn eval_pools_one_blob_per_deployment() {
    let d = tmp("pool-blobs");
    let fixtures = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures");
    let scenario = fixtures.join("paper-seed1.json");
    let template = format!("blob:{}", d.join("net{d}.bin").display());
    let run = || {
        bin()
            .args(["eval", "--episodes", "3", "--quiet", "--policy"])
            .arg(format!("{template},tour"))
            .arg("--scenario")
            .arg(&scenario)
            .arg("--scenario")
            .arg(&scenario)
            .output()
            .unwrap()
    };
    // Neither file: deployment 0's is named; then only deployment 1's is missing.
    for (have, missing) in [(None, "net0.bin"), (Some("net0.bin"), "net1.bin")] {
        if let Some(f) = have {
            std::fs::copy(fixtures.join("fixture-h32.bin"), d.join(f)).unwrap();
        }
        let out = run();
        assert_eq!(out.status.code(), Some(1));
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(missing), "{err}");
    }
    std::fs::copy(fixtures.join("fixture-h32.bin"), d.join("net1.bin")).unwrap();
    let out = run();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let table = String::from_utf8_lossy(&out.stdout);
    let pooled = table
        .split("pooled over 2 deployments")
        .nth(1)
        .unwrap_or_else(|| panic!("no pooled table: {table}"));
    assert!(pooled.contains("net{d}.bin"), "{table}");
    assert!(pooled.contains(" vs tour"), "{table}");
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
    // Bad DQN settings are refused before the run folder exists.
    for (settings, needle) in [
        (r#"{"reward_offset": 2e6}"#, "reward_offset"),
        (r#"{"reward_offset": "x"}"#, "bad DQN settings"),
        (r#"{"gamma": 2}"#, "gamma"),
    ] {
        let cfg = d.join("dqn.json");
        std::fs::write(&cfg, settings).unwrap();
        let run = d.join("run_bad_dqn");
        let out = bin()
            .args(["train", "--scenario"])
            .arg(&s)
            .args(["--lambda", "10", "--slots", "1000", "--dqn-config"])
            .arg(&cfg)
            .arg("--out")
            .arg(&run)
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(1), "{settings}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(needle), "{settings}: {err}");
        assert!(!run.exists(), "{settings}: the run folder was created");
    }
    // Pooling deployments of two configurations, zero k-means restarts, an empty list item:
    // refused before any work.
    let other = scenario(&tmp("bad-k40"), &["--k", "40"]);
    for (args, needle) in [
        (
            vec![
                "eval".to_string(),
                "--quiet".into(),
                "--scenario".into(),
                s.display().to_string(),
                "--scenario".into(),
                other.display().to_string(),
            ],
            "another configuration",
        ),
        (
            vec![
                "scenario".into(),
                "--starts".into(),
                "0".into(),
                "--out".into(),
                d.join("z.json").display().to_string(),
            ],
            "--starts",
        ),
        (
            vec![
                "train".into(),
                "--scenario".into(),
                s.display().to_string(),
                "--hidden".into(),
                "16,,16".into(),
                "--out".into(),
                d.join("run_hidden").display().to_string(),
            ],
            "empty width",
        ),
        (
            vec![
                "sweep".into(),
                "--scenario".into(),
                s.display().to_string(),
                "--lambdas".into(),
                "5,,10".into(),
                "--out".into(),
                d.join("sweep_empty").display().to_string(),
            ],
            "empty item",
        ),
    ] {
        let out = bin().args(&args).output().unwrap();
        assert_eq!(out.status.code(), Some(1), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.starts_with("error: ") && err.contains(needle),
            "{args:?}: {err}"
        );
    }
    assert!(!d.join("z.json").exists() && !d.join("run_hidden").exists());
    // Unknown flags: one line, exit code 1, as every other bad input.
    let out = bin().args(["eval", "--bogus"]).output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.starts_with("error: ") && err.contains("--bogus"),
        "{err}"
    );
    // --help still prints the help and succeeds.
    let out = bin().args(["eval", "--help"]).output().unwrap();
    assert!(out.status.success() && String::from_utf8_lossy(&out.stdout).contains("Usage"));
}

/// No output overwrites an input or another output, and a bad output path is refused before
/// any work: the inputs stay byte for byte as they were.
#[test]
fn outputs_never_overwrite_inputs() {
    let d = tmp("overwrite");
    let s = scenario(&d, &[]);
    let before = std::fs::read(&s).unwrap();
    // The f32 blob of deployment 0 (the scenario of seed 1), as `export` reads a checkpoint.
    let pretrained = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../pretrained");
    let ckpt = d.join("d0_l25.f32.bin");
    std::fs::copy(pretrained.join("d0_l25.f32.bin"), &ckpt).unwrap();
    let ckpt_before = std::fs::read(&ckpt).unwrap();
    let sp = s.display().to_string();
    let cases: Vec<(Vec<String>, &str)> = vec![
        (
            vec![
                "eval",
                "--quiet",
                "--episodes",
                "2",
                "--scenario",
                &sp,
                "--json",
                &sp,
            ]
            .into_iter()
            .map(String::from)
            .collect(),
            "--json",
        ),
        (
            vec![
                "eval".into(),
                "--quiet".into(),
                "--scenario".into(),
                sp.clone(),
                "--json".into(),
                d.join("a.json").display().to_string(),
                "--episodes-csv".into(),
                d.join("./a.json").display().to_string(),
            ],
            "name the same file",
        ),
        (
            vec![
                "eval".into(),
                "--quiet".into(),
                "--scenario".into(),
                sp.clone(),
                "--policy".into(),
                format!("blob:{}", d.join("d{d}_l25.f32.bin").display()),
                "--json".into(),
                ckpt.display().to_string(),
            ],
            "--policy",
        ),
        (
            // The integer blob's `.f32.bin` sibling is the checkpoint read.
            vec![
                "export".into(),
                "--checkpoint".into(),
                ckpt.display().to_string(),
                "--scenario".into(),
                sp.clone(),
                "--out".into(),
                d.join("d0_l25.bin").display().to_string(),
            ],
            "--checkpoint",
        ),
        (
            vec![
                "eval".into(),
                "--quiet".into(),
                "--scenario".into(),
                sp.clone(),
                "--json".into(),
                "/proc/no-such-dir/out.json".into(),
            ],
            "cannot write there",
        ),
    ];
    for (args, needle) in cases {
        let out = bin().args(&args).output().unwrap();
        assert_eq!(out.status.code(), Some(1), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.starts_with("error: ") && err.contains(needle),
            "{args:?}: {err}"
        );
        // Refused before the evaluation: no table was printed.
        assert!(out.stdout.is_empty(), "{args:?}");
    }
    assert_eq!(std::fs::read(&s).unwrap(), before);
    assert_eq!(std::fs::read(&ckpt).unwrap(), ckpt_before);
    assert!(!d.join("a.json").exists() && !d.join("d0_l25.bin").exists());
    // A missing required flag is named in the one-line error.
    let out = bin().arg("eval").output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        err.contains("--scenario") && err.lines().count() == 1,
        "{err}"
    );
}

/// The sanity relations the baselines must show on the paper preset (seed 1, lambda = 25): the
/// orderings the baselines are designed for (no tuned factors; the figures themselves are
/// bounded below by `no_policy_beats_the_least_weighted_age_in_any_slot`).
#[test]
fn baselines_show_the_expected_ordering_on_the_paper_preset() {
    use host_trainer::eval::{evaluate_all, parse_policies, EvalSettings};
    use host_trainer::scenario::{configure, generate, Overrides};
    let cfg = configure("paper", &Overrides::default()).unwrap();
    let file = generate(cfg, "paper", 1, 8).unwrap();
    let dep = &file.deployment;
    let specs = parse_policies("rw,ga,nn,tour").unwrap();
    for (mission, starts) in [None, Some(2000)].into_iter().flat_map(|m| {
        [
            (m, policy_core::Starts::Depots),
            (m, policy_core::Starts::Random),
        ]
    }) {
        let s = EvalSettings {
            episodes: if mission.is_some() { 20 } else { 200 },
            lambda: 25.0,
            mission_slots: mission,
            seed: 1,
            starts,
            stream: host_common::seeds::Stream::Test,
        };
        let r = evaluate_all(dep, &specs, &s, true).unwrap();
        let (rw, ga, nn, tour) = (&r[0], &r[1], &r[2], &r[3]);
        assert!(
            nn.ergodic_power_mw < ga.ergodic_power_mw && nn.ergodic_power_mw < rw.ergodic_power_mw
        );
        assert!(tour.ergodic_power_mw < ga.ergodic_power_mw);
        assert!(tour.ergodic_age < rw.ergodic_age && tour.ergodic_age < nn.ergodic_age);
    }
}

/// The least weighted age any schedule can reach at the end of slot `t` (0-based) of an episode
/// that starts with every age at 1, when at most `u` clusters are served per slot (eq. 8: a
/// served cluster's age restarts at 1, every other one grows by 1 up to `A_max`): at most `u`
/// clusters have each age `k <= t + 1`, the rest at least `min(t + 2, A_max)`, and the least sum
/// gives the smallest ages to the heaviest clusters. Rank `j` of the weights (descending) gets
/// `min(j / u + 1, t + 2, A_max)`. In steady state with equal weights this is the round-robin
/// bound `(L/U + 1)/2`.
fn least_weighted_age(weights_desc: &[f64], u: usize, t: u32, age_max: u16) -> f64 {
    let never = (f64::from(t) + 2.0).min(f64::from(age_max));
    weights_desc
        .iter()
        .enumerate()
        .map(|(j, w)| w * ((j / u) as f64 + 1.0).min(never))
        .sum()
}

/// No baseline beats that bound in any slot, in paper episodes or in a recharge mission.
#[test]
fn no_policy_beats_the_least_weighted_age_in_any_slot() {
    use host_trainer::eval::{make_policy, parse_policies};
    use host_trainer::scenario::{configure, generate, Overrides};
    use policy_core::policy::step_slot;
    use policy_core::rng::derive_seed;
    use policy_core::{EpisodeMode, World};
    let cfg = configure("paper", &Overrides::default()).unwrap();
    let file = generate(cfg, "paper", 1, 8).unwrap();
    let dep = &file.deployment;
    for mode in [EpisodeMode::Paper, EpisodeMode::Mission { slots: 2000 }] {
        let mut w = World::new(dep, mode).unwrap();
        w.set_lambda(25.0);
        let mut weights: Vec<f64> = (0..w.n_clusters())
            .map(|l| f64::from(w.cluster_weight(l)))
            .collect();
        weights.sort_by(|a, b| b.total_cmp(a));
        let (u, a_max) = (w.n_uavs(), w.config().age_max);
        let episodes: u64 = if matches!(mode, EpisodeMode::Paper) {
            20
        } else {
            1
        };
        for spec in parse_policies("rw,ga,nn,tour").unwrap() {
            let mut p = make_policy(&spec, dep, 25.0, 1).unwrap();
            for i in 0..episodes {
                let seed = derive_seed(1, i);
                w.reset(seed);
                p.reset(&w, seed);
                loop {
                    let r = step_slot(&mut w, p.as_mut());
                    let bound = least_weighted_age(&weights, u, r.slot, a_max);
                    // The world sums L f32 products: relative error below L * 2^-23.
                    let tol = weights.len() as f64 * f64::from(f32::EPSILON) * bound;
                    assert!(
                        f64::from(r.age) >= bound - tol,
                        "{} {mode:?} slot {}: age {} below {bound}",
                        spec.name(),
                        r.slot,
                        r.age
                    );
                    if r.done {
                        break;
                    }
                }
            }
        }
    }
}

/// `tools/flight-policies.sh`, at a test budget: the folder holds, per deployment of the
/// paper preset (the shipped flight folders' deployments), the blob (bound to that deployment
/// only), its f32 weights, the export's report and the run's configuration (λ, budget,
/// exploration over half of it, the trainer's reward scale, the head asked for), and
/// `missions.json` pools the three
/// deployments' own blobs with the baselines. A bad budget or λ is refused before anything is
/// written, and so is a second run into the same folder.
#[test]
fn flight_policies_tool_writes_a_folder_of_three_deployments() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let dir = tmp("flight-tool");
    let out = dir.join("flight-l7.5");
    let run_with = |lambda: &str, slots: &str, head: &str| {
        Command::new("bash")
            .arg(root.join("tools/flight-policies.sh"))
            .env("HOST_TRAINER", env!("CARGO_BIN_EXE_host-trainer"))
            .env("LAMBDA", lambda)
            .env("SLOTS", slots)
            .env("HEAD", head)
            .env("MISSIONS", "2")
            .env("MISSION_SLOTS", "100")
            .env("POLICIES", "tour,nn")
            .env("OUT", &out)
            .output()
            .unwrap()
    };
    let run = |lambda: &str, slots: &str| run_with(lambda, slots, "factored");
    for (lambda, slots, head, why) in [
        ("7.5", "many", "", "'many' is not a positive whole number"),
        ("7.5", "010", "", "'010' is not a positive whole number"),
        ("-1", "2000", "", "LAMBDA '-1' is not a decimal number"),
        (
            "7.5",
            "2000",
            "branching",
            "HEAD 'branching' is not plain, dueling or factored",
        ),
    ] {
        let bad = run_with(lambda, slots, head);
        assert_eq!(bad.status.code(), Some(2), "{lambda} {slots}");
        assert!(String::from_utf8_lossy(&bad.stderr).contains(why), "{why}");
        assert!(!out.exists(), "nothing is written for a refused setting");
    }

    let ok = run("7.5", "2000");
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    let load = |p: PathBuf| -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(p).unwrap()).unwrap()
    };
    let shipped = load(root.join("pretrained/flight-l1000/missions.json"));
    let scenarios: Vec<_> = (0..3)
        .map(|d| {
            host_common::scenario::ScenarioFile::load(&out.join(format!("runs/s{d}.json")))
                .unwrap()
                .deployment
        })
        .collect();
    let doc = load(out.join("missions.json"));
    let deps = doc["deployments"].as_array().unwrap();
    assert_eq!(deps.len(), 3);
    for (d, dep) in deps.iter().enumerate() {
        assert_eq!(
            dep["scenario_hash"], shipped["deployments"][d]["scenario_hash"],
            "deployment {d} is the shipped folders' deployment {d}"
        );
        for ext in ["bin", "f32.bin", "export.json", "config.json"] {
            let f = out.join(format!("d{d}_l7.5_m200.{ext}"));
            assert!(f.is_file(), "{} missing", f.display());
        }
        let blob = std::fs::read(out.join(format!("d{d}_l7.5_m200.bin"))).unwrap();
        for (o, other) in scenarios.iter().enumerate() {
            let loads = policy_core::policy::QNetPolicy::from_blob(&blob, other).is_ok();
            assert_eq!(loads, o == d, "d{d}'s blob on deployment {o}");
        }
        let config = load(out.join(format!("d{d}_l7.5_m200.config.json")));
        assert_eq!(config["lambda"], 7.5);
        assert_eq!(config["budget"]["slots"], 2000);
        assert_eq!(config["mission_slots"], 200);
        assert_eq!(config["dqn"]["exploration_slots"], 1000);
        assert_eq!(config["dqn"]["head"], "factored");
        let scale = config["dqn"]["reward_scale"].as_f64().unwrap();
        assert!(
            (scale - 0.2).abs() < 1e-6,
            "the trainer's reward scale, got {scale}"
        );
        assert_eq!(config["scenario_hash"], dep["scenario_hash"]);
        let names: Vec<&str> = dep["results"]
            .as_array()
            .unwrap()
            .iter()
            .map(|r| r["policy"].as_str().unwrap())
            .collect();
        assert_eq!(names, ["blob:d{d}_l7.5_m200.bin", "tour", "nn"]);
    }
    assert_eq!(doc["pooled"]["results"].as_array().unwrap().len(), 3);
    assert_eq!(doc["settings"]["lambda"], 25.0);

    let again = run("7.5", "2000");
    assert_eq!(again.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&again.stderr).contains("already exists"));
    std::fs::remove_dir_all(&dir).unwrap();
}

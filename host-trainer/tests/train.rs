//! `host-trainer train`, `eval --policy dqn:...` and `sweep` as a user runs them: a ~300-slot
//! smoke training on the real world, the run folder, loading for evaluation, resume, and the
//! refusal of a checkpoint trained on another scenario.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_host-trainer"))
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ht-train-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn ok(out: Output) -> String {
    assert!(
        out.status.success(),
        "stdout:\n{}\nstderr:\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn fails(out: Output) -> String {
    assert_eq!(out.status.code(), Some(1), "expected exit code 1");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn scenario(dir: &Path, name: &str, seed: &str) -> PathBuf {
    let p = dir.join(name);
    ok(bin()
        .args(["scenario", "--preset", "paper", "--seed", seed, "--out"])
        .arg(&p)
        .output()
        .unwrap());
    p
}

/// Small and fast: a 32x32 network, learning from slot 50.
fn small_settings(dir: &Path) -> PathBuf {
    let p = dir.join("small.json");
    std::fs::write(
        &p,
        r#"{"hidden": [32, 32], "buffer_size": 5000, "batch_size": 16, "learning_starts": 50,
            "exploration_slots": 200, "target_update": {"kind": "hard", "period": 50}}"#,
    )
    .unwrap();
    p
}

fn train(scen: &Path, run: &Path, settings: &Path, extra: &[&str]) -> Output {
    bin()
        .args(["train", "--lambda", "25", "--eval-every", "100"])
        .args(["--heldout-episodes", "2", "--scenario"])
        .arg(scen)
        .arg("--out")
        .arg(run)
        .arg("--dqn-config")
        .arg(settings)
        .args(extra)
        .output()
        .unwrap()
}

fn csv_rows(p: &Path) -> Vec<String> {
    std::fs::read_to_string(p)
        .unwrap()
        .lines()
        .map(str::to_string)
        .collect()
}

/// The files of a fresh 300-slot run of `smoke_training...` and what they record; returns the
/// number of episode rows.
fn assert_run_folder(run: &std::path::Path) -> usize {
    // The run folder.
    for f in [
        "config.json",
        "metrics.csv",
        "eval.csv",
        "latest.ckpt",
        "best.ckpt",
    ] {
        assert!(run.join(f).is_file(), "{f} missing");
    }
    let cfg: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("config.json")).unwrap()).unwrap();
    assert_eq!(cfg["seed"], 3);
    assert_eq!(cfg["dqn"]["seed"], 3);
    assert_eq!(cfg["dqn"]["hidden"], serde_json::json!([32, 32]));
    // The full configuration is recorded, defaults included.
    assert!((cfg["dqn"]["gamma"].as_f64().unwrap() - 0.8).abs() < 1e-6);
    assert_eq!(cfg["dqn"]["bootstrap_at_end"], true);
    assert!((cfg["dqn"]["guide_fraction"].as_f64().unwrap() - 0.8).abs() < 1e-6);
    assert_eq!(cfg["dqn"]["device"]["kind"], "cpu");
    assert_eq!(cfg["device"], "cpu");
    assert_eq!(cfg["lambda"], 25.0);
    assert_eq!(cfg["mode"], "paper");
    assert_eq!(cfg["scenario_hash"].as_str().unwrap().len(), 8);
    assert!(cfg["command_line"].as_array().unwrap().len() > 3);
    let rows = csv_rows(&run.join("metrics.csv"));
    assert_eq!(
        rows[0],
        "episode,global_slot,learn_steps,reward,length,age,power,epsilon,loss,slots_per_s,wall_s"
    );
    // Episodes tile the slots: each row's global_slot is the previous one plus its length.
    let mut prev = 0u64;
    for r in &rows[1..] {
        let f: Vec<&str> = r.split(',').collect();
        let (slot, len): (u64, u64) = (f[1].parse().unwrap(), f[4].parse().unwrap());
        assert!(len >= 1, "{r}");
        assert_eq!(slot, prev + len, "row {r}");
        prev = slot;
    }
    let last: Vec<&str> = rows.last().unwrap().split(',').collect();
    assert_eq!(last.len(), 11);
    assert!(last[1].parse::<u64>().unwrap() >= 300);
    assert!(
        last[8].parse::<f64>().unwrap().is_finite(),
        "loss after learning starts"
    );
    let evals = csv_rows(&run.join("eval.csv"));
    assert_eq!(
        evals[0],
        "global_slot,episode,wall_s,age,power,reward,length,score,best"
    );
    assert!(evals.len() >= 4, "held-out evaluations every 100 slots");
    rows.len() - 1
}

#[test]
fn smoke_training_writes_a_run_that_evaluates_resumes_and_is_bound_to_its_scenario() {
    let d = tmp("smoke");
    let scen = scenario(&d, "scenario.json", "1");
    let settings = small_settings(&d);
    let run = d.join("run");
    let text = ok(train(
        &scen,
        &run,
        &settings,
        &["--slots", "300", "--seed", "3"],
    ));
    assert!(text.contains("trained"), "{text}");

    let episodes_before = assert_run_folder(&run);

    // Evaluation of the run folder (best.ckpt) and of a checkpoint file, beside a baseline.
    let out = ok(bin()
        .args(["eval", "--quiet", "--episodes", "5", "--scenario"])
        .arg(&scen)
        .arg("--policy")
        .arg(format!(
            "dqn:{},dqn:{},ga",
            run.display(),
            run.join("latest.ckpt").display()
        ))
        .output()
        .unwrap());
    // One table row per checkpoint (the paired comparisons below it name them again).
    let rows = out
        .lines()
        .filter(|l| l.starts_with("dqn:") && !l.contains(" vs "));
    assert_eq!(rows.count(), 2, "{out}");
    assert!(out.contains("paired"), "{out}");

    // Resume to 500 slots: counters go on, the CSV continues.
    ok(train(
        &scen,
        &run,
        &settings,
        &["--slots", "500", "--resume"],
    ));
    let rows = csv_rows(&run.join("metrics.csv"));
    assert!(rows.len() - 1 > episodes_before);
    let episodes: Vec<u64> = rows[1..]
        .iter()
        .map(|r| r.split(',').next().unwrap().parse().unwrap())
        .collect();
    assert!(
        episodes.windows(2).all(|w| w[1] == w[0] + 1),
        "one row per episode, in order, across the resume"
    );
    let last: Vec<&str> = rows.last().unwrap().split(',').collect();
    assert!(last[1].parse::<u64>().unwrap() >= 500);

    // A resume keeps the run's held-out evaluation (what chose best.ckpt): without the flags
    // it takes the run's own, another one is refused; a resume whose budget is spent fails
    // without touching config.json.
    let config = std::fs::read(run.join("config.json")).unwrap();
    // A bare resume: no --eval-every, --heldout-episodes or --dqn-config.
    let resume = |extra: &[&str]| {
        bin()
            .args(["train", "--lambda", "25", "--resume", "--scenario"])
            .arg(&scen)
            .arg("--out")
            .arg(&run)
            .args(extra)
            .output()
            .unwrap()
    };
    let e = fails(resume(&["--slots", "400"]));
    assert!(e.contains("already spent"), "{e}");
    assert_eq!(std::fs::read(run.join("config.json")).unwrap(), config);
    let e = fails(resume(&["--slots", "600", "--heldout-episodes", "5"]));
    assert!(e.contains("held-out evaluation"), "{e}");
    ok(resume(&["--slots", "600"]));
    let cfg: serde_json::Value =
        serde_json::from_slice(&std::fs::read(run.join("config.json")).unwrap()).unwrap();
    assert_eq!(
        (cfg["eval_every"].as_u64(), cfg["eval_episodes"].as_u64()),
        (Some(100), Some(2))
    );

    // A new run cannot overwrite it; resume refuses other settings or another scenario.
    let e = fails(train(&scen, &run, &settings, &["--slots", "100"]));
    assert!(e.contains("--resume"), "{e}");
    let other = scenario(&d, "other.json", "2");
    let e = fails(train(
        &other,
        &run,
        &settings,
        &["--resume", "--slots", "900"],
    ));
    assert!(e.contains("trained on scenario"), "{e}");

    // Evaluation on another scenario is refused with a clear error.
    for target in [run.clone(), run.join("best.ckpt")] {
        let e = fails(
            bin()
                .args(["eval", "--quiet", "--episodes", "2", "--scenario"])
                .arg(&other)
                .arg("--policy")
                .arg(format!("dqn:{}", target.display()))
                .output()
                .unwrap(),
        );
        assert!(
            e.starts_with("error: ") && e.contains("trained on scenario"),
            "{e}"
        );
    }
}

#[test]
fn bad_train_flags_are_one_line_errors() {
    let d = tmp("bad");
    let scen = scenario(&d, "scenario.json", "1");
    let settings = small_settings(&d);
    let run = d.join("run");
    for (extra, needle) in [
        // (Built without the GPU features, as the suite builds it.)
        (
            &["--device", "cuda", "--engine", "burn"][..],
            "--features cuda",
        ),
        (
            &["--device", "wgpu", "--engine", "burn"][..],
            "--features wgpu",
        ),
        (&["--device", "tpu"][..], "unknown device `tpu`"),
        (
            &["--device", "cpu", "--engine", "gpu"][..],
            "unknown engine",
        ),
        (&["--hidden", "64,x"][..], "hidden width"),
        (&["--engine", "torch"][..], "unknown engine"),
        (&["--slots", "0"][..], "at least 1"),
        (&["--resume"][..], "nothing to resume"),
    ] {
        let e = fails(train(&scen, &run, &settings, extra));
        assert!(
            e.starts_with("error: ") && e.contains(needle),
            "{extra:?}: {e}"
        );
    }
    let e = fails(
        bin()
            .args(["eval", "--quiet", "--scenario"])
            .arg(&scen)
            .arg("--policy")
            .arg(format!("dqn:{}", d.join("missing").display()))
            .output()
            .unwrap(),
    );
    assert!(e.contains("no such checkpoint"), "{e}");
}

#[test]
fn a_tiny_sweep_reports_dqn_and_baseline_points() {
    let d = tmp("sweep");
    let scen = scenario(&d, "scenario.json", "1");
    let settings = small_settings(&d);
    let out = d.join("sweep");
    let sweep = |slots: &str, reuse: bool| {
        let mut c = bin();
        c.args(["sweep", "--quiet", "--lambdas", "0,50", "--slots", slots])
            .args(["--deployments", "2", "--jobs", "2", "--eval-episodes", "3"]);
        // A resumed point keeps its own held-out evaluation: `--reuse` runs leave it out.
        if !reuse {
            c.args(["--eval-every", "100", "--heldout-episodes", "1"]);
        }
        c.arg("--scenario")
            .arg(&scen)
            .arg("--out")
            .arg(&out)
            .arg("--dqn-config")
            .arg(&settings);
        if reuse {
            c.arg("--reuse");
        }
        c.output().unwrap()
    };
    let text = ok(sweep("150", false));
    assert!(text.contains("4 point(s) over 2 deployment(s)"), "{text}");
    assert!(text.contains("pooled over 2 deployments"), "{text}");
    // Again without --reuse: refused, naming the flag that exists.
    let e = fails(sweep("150", false));
    assert!(e.contains("--reuse") && !e.contains("--resume"), "{e}");
    // A larger budget with --reuse: the points' budgets are not spent, so they resume (and
    // are not counted as finished); the same budget again reuses them.
    let out_text = sweep("300", true);
    let err = String::from_utf8_lossy(&out_text.stderr).to_string();
    ok(out_text);
    assert_eq!(err.matches("resuming").count(), 4, "{err}");
    let rows = csv_rows(&out.join("d1_u2_k100_l0").join("metrics.csv"));
    let last: Vec<&str> = rows.last().unwrap().split(',').collect();
    assert!(
        last[1].parse::<u64>().unwrap() >= 300,
        "resumed to the new budget"
    );
    let again = sweep("300", true);
    let err = String::from_utf8_lossy(&again.stderr).to_string();
    ok(again);
    assert_eq!(err.matches("budget spent").count(), 4, "{err}");
    // The resumed points kept evaluating every 100 slots on 1 episode.
    for entry in std::fs::read_dir(&out).unwrap().flatten() {
        let cfg = entry.path().join("config.json");
        if let Ok(text) = std::fs::read_to_string(&cfg) {
            let c: serde_json::Value = serde_json::from_str(&text).unwrap();
            assert_eq!(
                (c["eval_every"].as_u64(), c["eval_episodes"].as_u64()),
                (Some(100), Some(1)),
                "{}",
                cfg.display()
            );
        }
    }
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("sweep.json")).unwrap()).unwrap();
    let points = doc["points"].as_array().unwrap();
    assert_eq!(points.len(), 4);
    // Deployment 1 is the base file's configuration regenerated with generator seed 2.
    assert_eq!(doc["scenarios"][1]["generator_seed"], 2);
    assert_ne!(
        doc["scenarios"][0]["scenario_hash"],
        doc["scenarios"][1]["scenario_hash"]
    );
    let pooled = doc["pooled"].as_array().unwrap();
    assert_eq!(pooled.len(), 2);
    assert_eq!(pooled[0]["deployments"], 2);
    assert_eq!(pooled[0]["dqn"]["episodes"], 6);
    assert_eq!(pooled[0]["verdicts"].as_array().unwrap().len(), 5);
    assert_eq!(doc["seed_streams"]["test"]["stream"], 3);
    let csv = csv_rows(&out.join("episodes.csv"));
    assert_eq!(
        csv.len(),
        1 + 4 * 6 * 3,
        "4 points x 6 policies x 3 episodes"
    );
    for p in points {
        assert!(p["dqn"]["ergodic_age"].as_f64().unwrap() >= 1.0);
        let names: Vec<&str> = p["baselines"]
            .as_array()
            .unwrap()
            .iter()
            .map(|b| b["policy"].as_str().unwrap())
            .collect();
        assert_eq!(names, ["rw", "ga", "nn", "tour", "rollout"]);
        assert_eq!(p["dqn"]["episodes"], 3);
    }
    assert_eq!(points[1]["lambda"], 50.0);
    assert_eq!(points[2]["deployment"], 1);
}

#[test]
fn a_run_folder_is_locked_while_a_run_holds_it() {
    use host_trainer::training::lock_run_folder;
    let d = tmp("lock");
    let held = lock_run_folder(&d).unwrap();
    let e = format!("{:#}", lock_run_folder(&d).unwrap_err());
    assert!(e.contains("in use by another host-trainer run"), "{e}");
    // And through the CLI: a second `train` on the folder is refused with exit code 1.
    let scen = scenario(&d, "scenario.json", "1");
    let settings = small_settings(&d);
    let e = fails(train(&scen, &d, &settings, &["--slots", "100"]));
    assert!(e.starts_with("error: ") && e.contains("in use"), "{e}");
    drop(held);
    lock_run_folder(&d).unwrap();
}

/// Ctrl-C stops a run after its episode with latest.ckpt written and a message naming
/// `--resume`, and the run then resumes.
#[cfg(unix)]
#[test]
fn ctrl_c_checkpoints_and_says_how_to_resume() {
    let d = tmp("sigint");
    let scen = scenario(&d, "scenario.json", "1");
    let settings = small_settings(&d);
    let run = d.join("run");
    let child = bin()
        .args(["train", "--lambda", "25", "--eval-every", "100"])
        .args([
            "--heldout-episodes",
            "2",
            "--slots",
            "100000000",
            "--scenario",
        ])
        .arg(&scen)
        .arg("--out")
        .arg(&run)
        .arg("--dqn-config")
        .arg(&settings)
        .stderr(std::process::Stdio::piped())
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Wait until it has finished a few episodes, then interrupt it.
    let metrics = run.join("metrics.csv");
    let started = std::time::Instant::now();
    while csv_rows_or_empty(&metrics).len() < 4 {
        assert!(started.elapsed().as_secs() < 120, "no training progress");
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    let sent = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap()
        .success();
    assert!(sent, "kill -INT");
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("interrupted at episode") && err.contains("--resume"),
        "{err}"
    );
    assert!(run.join("latest.ckpt").is_file());
    let rows = csv_rows(&metrics);
    let last: u64 = rows
        .last()
        .unwrap()
        .split(',')
        .nth(1)
        .unwrap()
        .parse()
        .unwrap();
    let budget = (last + 200).to_string();
    ok(train(
        &scen,
        &run,
        &settings,
        &["--slots", &budget, "--resume"],
    ));
    assert!(
        csv_rows(&metrics).len() > rows.len(),
        "the resumed run went on"
    );
}

fn csv_rows_or_empty(p: &Path) -> Vec<String> {
    std::fs::read_to_string(p)
        .map(|t| t.lines().map(str::to_string).collect())
        .unwrap_or_default()
}

//! The Slurm executor on a real one-node cluster (tools/slurm/cluster.sh): a 4-point sweep
//! through `--executor slurm --wait` whose `sweep.json` equals a local run's, one task requeued
//! mid-training (it must resume, not restart), one cancelled (reported missing, then run alone
//! by a second call). Skipped, and said so, where Slurm is not installed or the test is not
//! root; `SLURM_TESTS_REQUIRED=1` (the test command in CI) turns that into a failure.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_host-trainer"))
}

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Why Slurm cannot run here, if it cannot.
fn unavailable() -> Option<String> {
    // On PATH (running them would need a slurm.conf, which the cluster writes later).
    let path = std::env::var_os("PATH").unwrap_or_default();
    for tool in ["sbatch", "squeue", "scontrol", "scancel", "sinfo"] {
        let found = std::env::split_paths(&path).any(|d| d.join(tool).is_file());
        if !found {
            return Some(format!(
                "{tool} is not installed (apt-get install slurm-wlm munge)"
            ));
        }
    }
    let uid = Command::new("id").arg("-u").output().ok()?;
    if String::from_utf8_lossy(&uid.stdout).trim() != "0" {
        return Some("the local cluster runs as root".into());
    }
    None
}

/// The cluster, stopped when dropped.
struct Cluster {
    dir: PathBuf,
}

impl Cluster {
    fn start(dir: &Path) -> Cluster {
        let out = Command::new(repo().join("tools/slurm/cluster.sh"))
            .arg("start")
            .arg(dir)
            .output()
            .unwrap();
        assert!(out.status.success(), "cluster start: {}", text(&out));
        Cluster {
            dir: dir.to_path_buf(),
        }
    }

    fn conf(&self) -> PathBuf {
        self.dir.join("slurm.conf")
    }

    fn cmd(&self, tool: &str) -> Command {
        let mut c = Command::new(tool);
        c.env("SLURM_CONF", self.conf());
        c
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        let _ = Command::new(repo().join("tools/slurm/cluster.sh"))
            .arg("stop")
            .arg(&self.dir)
            .output();
    }
}

fn text(o: &Output) -> String {
    format!(
        "{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// The last global slot in a run's metrics.csv.
fn last_slot(run: &Path) -> u64 {
    std::fs::read_to_string(run.join("metrics.csv"))
        .ok()
        .and_then(|t| {
            t.lines()
                .last()
                .and_then(|l| l.split(',').nth(1).and_then(|v| v.parse().ok()))
        })
        .unwrap_or(0)
}

fn wait_for(what: &str, limit: Duration, mut ok: impl FnMut() -> bool) {
    let t = Instant::now();
    while !ok() {
        assert!(t.elapsed() < limit, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn slurm_sweep_matches_local_resumes_requeued_and_reruns_cancelled() {
    if let Some(why) = unavailable() {
        let var = "SLURM_TESTS_REQUIRED";
        assert!(
            !std::env::var(var).is_ok_and(|v| v == "1"),
            "{var}=1 but Slurm cannot run: {why}"
        );
        // Straight to stderr (libtest does not capture it): the test command fails on skips.
        use std::io::Write as _;
        let _ = writeln!(
            std::io::stderr().lock(),
            "SKIPPED: slurm_sweep_matches_local_resumes_requeued_and_reruns_cancelled because {why}; set {var}=1 to require it"
        );
        return;
    }
    let root = std::env::temp_dir().join(format!("ht-slurm-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(&root).unwrap();
    let cluster = Cluster::start(&root.join("cluster"));
    let scenario = repo().join("host-trainer/tests/fixtures/paper-seed1.json");
    let sweep = |out: &Path, extra: &[&str]| {
        let mut c = bin();
        c.env("SLURM_CONF", cluster.conf())
            .arg("sweep")
            .arg("--scenario")
            .arg(&scenario)
            .args([
                "--lambdas",
                "0,25",
                "--deployments",
                "2",
                "--slots",
                "12000",
            ])
            .args([
                "--hidden",
                "16,16",
                "--eval-every",
                "1000",
                "--heldout-episodes",
                "3",
            ])
            .args(["--eval-episodes", "10", "--no-rollout", "--quiet", "--out"])
            .arg(out)
            .args(extra);
        c
    };

    // The local reference.
    let local = root.join("local");
    let o = sweep(&local, &["--jobs", "2"]).output().unwrap();
    assert!(o.status.success(), "local sweep: {}", text(&o));

    // The Slurm run, two tasks at a time: task 3 is cancelled while pending, task 1 requeued
    // once it has checkpointed and before it finishes.
    let sl = root.join("slurm");
    let child = sweep(
        &sl,
        &["--executor", "slurm", "--wait", "--slurm-parallel", "2"],
    )
    .stdout(std::process::Stdio::piped())
    .stderr(std::process::Stdio::piped())
    .spawn()
    .unwrap();
    let jobs = sl.join("slurm/jobs.json");
    wait_for("the submission", Duration::from_secs(30), || jobs.is_file());
    let job = json(&jobs)[0]["job_id"].as_str().unwrap().to_string();
    let o = cluster
        .cmd("scancel")
        .arg(format!("{job}_3"))
        .output()
        .unwrap();
    assert!(o.status.success(), "scancel: {}", text(&o));
    let run1 = sl.join("d0_u2_k100_l25");
    wait_for("task 1's first checkpoint", Duration::from_secs(60), || {
        run1.join("latest.ckpt").is_file() && last_slot(&run1) >= 2000
    });
    let before = last_slot(&run1);
    assert!(
        before < 12000,
        "task 1 finished before it could be requeued"
    );
    let o = cluster
        .cmd("scontrol")
        .args(["requeue", &format!("{job}_1")])
        .output()
        .unwrap();
    assert!(o.status.success(), "requeue: {}", text(&o));
    // Once pending again, start it now (the requeue delays it otherwise).
    let pending = || {
        cluster
            .cmd("squeue")
            .args(["-h", "-r", "-j", &format!("{job}_1"), "-o", "%t"])
            .output()
            .is_ok_and(|o| String::from_utf8_lossy(&o.stdout).trim() == "PD")
    };
    wait_for(
        "task 1 pending after the requeue",
        Duration::from_secs(30),
        pending,
    );
    let _ = cluster
        .cmd("scontrol")
        .args(["update", &format!("JobId={job}_1"), "StartTime=now"])
        .output();
    let first = child.wait_with_output().unwrap();
    let msg = text(&first);
    assert!(
        !first.status.success(),
        "a cancelled point must fail the gather: {msg}"
    );
    assert!(
        msg.contains("did not finish") && msg.contains("task 3 d1_u2_k100_l25"),
        "{msg}"
    );
    assert!(
        msg.contains("task-3.out"),
        "the failed point names its log: {msg}"
    );
    let partial = json(&sl.join("sweep.json"));
    assert_eq!(partial["missing"][0]["index"], 3, "{partial}");
    assert_eq!(partial["points"].as_array().unwrap().len(), 3);
    // The requeued task resumed from its checkpoint rather than starting again.
    let log1 = std::fs::read_to_string(sl.join("slurm/logs/task-1.out")).unwrap();
    assert!(
        log1.contains("restart 1") && log1.contains("resuming from latest.ckpt"),
        "{log1}"
    );

    // The second call submits only the missing point, waits and gathers everything.
    let o = sweep(&sl, &["--executor", "slurm", "--wait", "--reuse"])
        .output()
        .unwrap();
    let msg = text(&o);
    assert!(o.status.success(), "second slurm sweep: {msg}");
    assert!(msg.contains("1 of 4 points (3)"), "{msg}");
    let (a, b) = (
        json(&local.join("sweep.json")),
        json(&sl.join("sweep.json")),
    );
    assert_eq!(
        a["points"], b["points"],
        "per-point results differ from the local run's"
    );
    assert_eq!(
        a["pooled"], b["pooled"],
        "pooled results differ from the local run's"
    );
    assert!(b.get("missing").is_none());
    drop(cluster);
    let _ = std::fs::remove_dir_all(&root);
}

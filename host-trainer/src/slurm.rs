//! The Slurm executor of `sweep` and `reproduce`: every training point as one task of a job
//! array, resumable, gathered into the same results a local run gives.
//!
//! The output folder is on a filesystem every node sees. `--executor slurm` writes, under
//! `OUT/slurm/`:
//!
//! - `plan.jsonl`: one [`Task`] per line, the point's full training configuration (scenario
//!   file, `lambda`, run folder, budget, seed, network, DQN settings, starts);
//! - `array.sh`: the batch script; task `i` runs `host-trainer run-point --plan plan.jsonl
//!   --index i` and logs to `logs/task-i.out` (appended across requeues);
//! - `jobs.json`: every array job submitted for this plan, with its task indices.
//!
//! A task is idempotent ([`run_point`]): a point whose budget is spent is skipped, one with a
//! `latest.ckpt` resumes from it (a requeued or preempted task continues, and the trainer's
//! per-seed determinism makes the result the uninterrupted run's, bit for bit), anything else
//! trains afresh. Submission ([`train_all`]) runs only the points that are neither finished nor
//! queued already (`sbatch --array=I,J,..%M --requeue`, plus `--slurm-args`); `--wait` polls
//! `squeue` every second and shows how many points are done, running, pending and failed, then
//! gathers: the finished points are evaluated as a local run evaluates them, and every point
//! that is not finished is listed with its log.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};

use crate::experiment::{outcome_of_run_dir, Job, Runner, TrainRecord};
use crate::training::{self, RunBudget, TrainOptions};
use host_common::fsio::write_atomic;

/// How the Slurm executor submits and waits.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SlurmOptions {
    /// Poll the queue until every task has left it, then gather.
    pub wait: bool,
    /// Extra `sbatch` arguments (`--slurm-args`, split on whitespace).
    pub sbatch_args: Vec<String>,
    /// At most this many tasks at a time (`--array=..%M`); `None`: no limit.
    pub parallel: Option<usize>,
    /// Submit nothing: gather what has finished and list the rest.
    pub gather_only: bool,
}

/// Where training runs: here, or as Slurm array tasks.
#[derive(Clone, Debug, Default, PartialEq)]
pub enum Executor {
    /// Threads of this process (`--jobs`).
    #[default]
    Local,
    /// A Slurm job array.
    Slurm(SlurmOptions),
}

impl Executor {
    /// From `--executor local|slurm` and the Slurm flags.
    pub fn parse(name: &str, slurm: SlurmOptions) -> Result<Executor> {
        match name {
            "local" => {
                if slurm.wait || !slurm.sbatch_args.is_empty() || slurm.parallel.is_some() {
                    bail!("--wait, --slurm-args and --slurm-parallel need --executor slurm");
                }
                Ok(Executor::Local)
            }
            "slurm" => Ok(Executor::Slurm(slurm)),
            other => bail!("--executor must be `local` or `slurm`, got `{other}`"),
        }
    }
}

/// One point of the plan: everything its task needs to train.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Task {
    /// Index in the plan (the array task id).
    pub index: usize,
    /// Run name `d{d}_u{U}_k{K}_l{lambda}`.
    pub name: String,
    /// Scenario file (absolute).
    pub scenario: PathBuf,
    /// Reward weight.
    pub lambda: f32,
    /// Run folder (absolute).
    pub run_dir: PathBuf,
    /// Training budget (totals across resumes).
    pub budget: RunBudget,
    /// Master seed.
    pub seed: Option<u64>,
    /// Hidden widths.
    pub hidden: Option<Vec<usize>>,
    /// DQN settings file (absolute).
    pub dqn_config: Option<PathBuf>,
    /// Mission mode.
    pub mission_slots: Option<u32>,
    /// `random` or `depots`.
    pub starts: String,
    /// Slots between validations and checkpoints.
    pub eval_every: u64,
    /// Validation episodes.
    pub eval_episodes: u32,
    /// Replay buffer in `latest.ckpt` (exact resume).
    pub checkpoint_replay: bool,
}

impl Task {
    fn of(index: usize, job: &Job, t: &TrainOptions) -> Result<Task> {
        if t.engine
            .is_some_and(|e| e != crate::dqn::config::Engine::Native)
            || t.device.is_some()
        {
            bail!(
                "--executor slurm runs the native engine on the CPU (no --engine burn or --device)"
            );
        }
        Ok(Task {
            index,
            name: job.name(),
            scenario: absolute(&job.scenario_path)?,
            lambda: job.lambda,
            run_dir: absolute(&job.run_dir)?,
            budget: job.budget(t),
            seed: t.seed,
            hidden: t.hidden.clone(),
            dqn_config: job.dqn_config(t).as_deref().map(absolute).transpose()?,
            mission_slots: job.mission_slots.or(t.mission_slots),
            starts: t.starts.name().to_string(),
            eval_every: t.eval_every,
            eval_episodes: t.eval_episodes,
            checkpoint_replay: t.checkpoint_replay,
        })
    }

    /// The training options of a fresh run (`resume` false) or of a resume.
    fn options(&self, resume: bool) -> Result<TrainOptions> {
        let starts = policy_core::Starts::from_name(&self.starts).with_context(|| {
            format!("plan task {}: unknown starts `{}`", self.index, self.starts)
        })?;
        // A resumed point keeps evaluating as it did (what chose its best.ckpt).
        let (eval_every, eval_episodes) =
            match (resume, crate::training::stored_eval_settings(&self.run_dir)) {
                (true, Some(stored)) => stored,
                _ => (self.eval_every, self.eval_episodes),
            };
        Ok(TrainOptions {
            budget: self.budget,
            seed: if resume { None } else { self.seed },
            hidden: self.hidden.clone(),
            dqn_config: self.dqn_config.clone(),
            resume,
            mission_slots: self.mission_slots,
            starts,
            eval_every,
            eval_episodes,
            checkpoint_replay: self.checkpoint_replay,
            quiet: true,
            command_line: std::env::args().collect(),
            ..TrainOptions::new(self.scenario.clone(), self.lambda, self.run_dir.clone())
        })
    }
}

fn absolute(p: &Path) -> Result<PathBuf> {
    std::path::absolute(p).with_context(|| format!("cannot make {} absolute", p.display()))
}

/// The plan's folder, `OUT/slurm`.
pub fn slurm_dir(out: &Path) -> PathBuf {
    out.join("slurm")
}

/// Log of task `i`.
pub fn log_path(out: &Path, i: usize) -> PathBuf {
    slurm_dir(out).join("logs").join(format!("task-{i}.out"))
}

/// Reads task `index` of `plan` (a `plan.jsonl`).
pub fn read_task(plan: &Path, index: usize) -> Result<Task> {
    let text = host_common::fsio::read_capped(plan, 64 << 20, "plan file")?;
    let text =
        String::from_utf8(text).with_context(|| format!("{} is not UTF-8", plan.display()))?;
    let line = text
        .lines()
        .nth(index)
        .with_context(|| format!("{} has no task {index}", plan.display()))?;
    let task: Task = serde_json::from_str(line)
        .with_context(|| format!("{}: task {index} is not a valid plan line", plan.display()))?;
    if task.index != index {
        bail!("{}: line {index} holds task {}", plan.display(), task.index);
    }
    Ok(task)
}

/// The body of one array task: skip a finished point, resume an unfinished one from its
/// `latest.ckpt`, train a new one. Prints what it does (the task's log).
pub fn run_point(plan: &Path, index: usize) -> Result<()> {
    let task = read_task(plan, index)?;
    let job = std::env::var("SLURM_JOB_ID").unwrap_or_else(|_| "-".into());
    let restarts = std::env::var("SLURM_RESTART_COUNT").unwrap_or_else(|_| "0".into());
    println!(
        "task {index} ({}), Slurm job {job}, restart {restarts}: {}",
        task.name,
        task.run_dir.display()
    );
    if training::run_finished(&task.run_dir, &task.budget) == Some(true) {
        println!("task {index}: finished already (budget spent), skipping");
        return Ok(());
    }
    let resume = task.run_dir.join("latest.ckpt").is_file();
    if resume {
        let at =
            crate::rows::last_row::<crate::rows::MetricsRow>(&task.run_dir.join("metrics.csv"))
                .map_or(0, |r| r.global_slot);
        println!("task {index}: resuming from latest.ckpt (metrics at slot {at})");
    } else {
        println!("task {index}: training from the start");
    }
    let r = training::run(&task.options(resume)?)?;
    if training::run_finished(&task.run_dir, &task.budget) != Some(true) {
        bail!(
            "task {index}: stopped at slot {} before its budget was spent (interrupted); it resumes when run again",
            r.slots
        );
    }
    println!(
        "task {index}: done, {} slots, {} episodes in {:.1} s",
        r.slots, r.episodes, r.wall_s
    );
    Ok(())
}

/// An array job submitted for the plan.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct Submitted {
    job_id: String,
    indices: Vec<usize>,
}

/// A point that is not finished after gathering.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Missing {
    /// Plan index.
    pub index: usize,
    /// Run name.
    pub name: String,
    /// Task log.
    pub log: PathBuf,
    /// Its last line, if any.
    pub last_log_line: Option<String>,
}

/// What the executor returns: the records of the finished points (in plan order), the
/// points that are not finished, and whether tasks were left running (no `--wait`).
#[derive(Clone, Debug)]
pub struct Gathered {
    /// `Some` for a finished point.
    pub records: Vec<Option<TrainRecord>>,
    /// The points not finished.
    pub missing: Vec<Missing>,
    /// Tasks are still queued (submitted without `--wait`).
    pub in_flight: bool,
}

fn command_output(cmd: &mut Command, what: &str) -> Result<String> {
    let out = cmd
        .output()
        .with_context(|| format!("cannot run {what} (is Slurm installed and SLURM_CONF set?)"))?;
    if !out.status.success() {
        bail!(
            "{what} failed ({}): {}",
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    Ok(String::from_utf8_lossy(&out.stdout).into_owned())
}

/// `sbatch --array=...` of `indices`; returns the job id.
fn submit(dir: &Path, indices: &[usize], o: &SlurmOptions) -> Result<String> {
    let mut spec = indices
        .iter()
        .map(|i| i.to_string())
        .collect::<Vec<_>>()
        .join(",");
    if let Some(m) = o.parallel {
        spec.push_str(&format!("%{}", m.max(1)));
    }
    let mut cmd = Command::new("sbatch");
    cmd.arg("--parsable")
        .arg(format!("--array={spec}"))
        .arg("--requeue")
        .args(&o.sbatch_args)
        .arg(dir.join("array.sh"));
    let out = command_output(&mut cmd, "sbatch")?;
    let id = out.trim().split(';').next().unwrap_or("").to_string();
    if id.is_empty() || !id.chars().all(|c| c.is_ascii_digit()) {
        bail!("sbatch printed no job id: `{}`", out.trim());
    }
    Ok(id)
}

/// Queue states of the plan's tasks still in the queue, by index: `R` running, `PD` pending,
/// and the others squeue reports (`CG` completing, `S` suspended, ...).
fn queued(jobs: &[Submitted]) -> Result<BTreeMap<usize, String>> {
    let mut states = BTreeMap::new();
    if jobs.is_empty() {
        return Ok(states);
    }
    let ids = jobs
        .iter()
        .map(|j| j.job_id.as_str())
        .collect::<Vec<_>>()
        .join(",");
    // A job id squeue no longer knows makes it fail; then ask one job at a time.
    let run = |ids: &str| {
        command_output(
            Command::new("squeue").args(["-h", "-r", "-j", ids, "-o", "%i %t"]),
            "squeue",
        )
    };
    let text = match run(&ids) {
        Ok(t) => t,
        Err(_) => {
            let mut all = String::new();
            for j in jobs {
                all.push_str(&run(&j.job_id).unwrap_or_default());
            }
            all
        }
    };
    // Finished jobs stay listed for `MinJobAge` seconds in these end states.
    const ENDED: [&str; 10] = ["CD", "CA", "F", "TO", "NF", "PR", "OOM", "DL", "BF", "RV"];
    for line in text.lines() {
        let mut it = line.split_whitespace();
        let (Some(id), Some(state)) = (it.next(), it.next()) else {
            continue;
        };
        if ENDED.contains(&state) {
            continue;
        }
        if let Some((_, idx)) = id.split_once('_') {
            if let Ok(i) = idx.parse::<usize>() {
                states.insert(i, state.to_string());
            }
        }
    }
    Ok(states)
}

/// The array script: task `i` runs `run-point` on the plan, its output appended to its log.
fn array_script(dir: &Path) -> Result<String> {
    let exe = std::env::current_exe().context("cannot find the host-trainer executable")?;
    let q = |p: &Path| format!("'{}'", p.display().to_string().replace('\'', r"'\''"));
    Ok(format!(
        "#!/bin/bash\n\
         # Written by host-trainer --executor slurm: one array task per point of plan.jsonl.\n\
         #SBATCH --job-name=uav-points\n\
         #SBATCH --output={logs}/task-%a.out\n\
         #SBATCH --open-mode=append\n\
         exec {exe} run-point --plan {plan} --index \"$SLURM_ARRAY_TASK_ID\"\n",
        logs = dir.join("logs").display(),
        exe = q(&exe),
        plan = q(&dir.join("plan.jsonl")),
    ))
}

fn read_jobs(path: &Path) -> Vec<Submitted> {
    std::fs::read_to_string(path)
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or_default()
}

fn finished(task: &Task) -> bool {
    training::run_finished(&task.run_dir, &task.budget) == Some(true)
}

/// Trains `jobs` as Slurm array tasks (see the module docs); `out` holds `slurm/`.
pub fn train_all(runner: &Runner, jobs: &[Job], out: &Path, o: &SlurmOptions) -> Result<Gathered> {
    let dir = slurm_dir(out);
    std::fs::create_dir_all(dir.join("logs"))
        .with_context(|| format!("cannot create {}", dir.display()))?;
    let tasks = jobs
        .iter()
        .enumerate()
        .map(|(i, j)| Task::of(i, j, &runner.template))
        .collect::<Result<Vec<_>>>()?;
    let plan = tasks
        .iter()
        .map(serde_json::to_string)
        .collect::<Result<Vec<_>, _>>()?
        .join("\n")
        + "\n";
    let plan_path = dir.join("plan.jsonl");
    if let Ok(old) = std::fs::read_to_string(&plan_path) {
        if old != plan && !o.gather_only {
            let unchanged = old.lines().count() == tasks.len();
            bail!(
                "{} holds another plan ({}); use another --out, or remove {} to start over",
                plan_path.display(),
                if unchanged {
                    "other settings"
                } else {
                    "another number of points"
                },
                dir.display()
            );
        }
    }
    write_atomic(&plan_path, plan.as_bytes())?;
    write_atomic(&dir.join("array.sh"), array_script(&dir)?.as_bytes())?;
    let jobs_path = dir.join("jobs.json");
    let mut submitted = read_jobs(&jobs_path);

    if !o.gather_only {
        let in_queue = queued(&submitted)?;
        let to_run: Vec<usize> = tasks
            .iter()
            .filter(|t| !finished(t) && !in_queue.contains_key(&t.index))
            .map(|t| t.index)
            .collect();
        if to_run.is_empty() {
            runner.log(format!(
                "slurm: nothing to submit ({} of {} points finished, {} queued)",
                tasks.iter().filter(|t| finished(t)).count(),
                tasks.len(),
                in_queue.len()
            ));
        } else {
            if !runner.reuse
                && to_run
                    .iter()
                    .any(|&i| tasks[i].run_dir.join("latest.ckpt").is_file())
            {
                bail!(
                    "{} already holds runs; pass --reuse to keep finished points and resume the others",
                    out.display()
                );
            }
            let id = submit(&dir, &to_run, o)?;
            runner.log(format!(
                "slurm: submitted job {id}: {} of {} points ({}), logs in {}",
                to_run.len(),
                tasks.len(),
                compact_list(&to_run),
                dir.join("logs").display()
            ));
            submitted.push(Submitted {
                job_id: id,
                indices: to_run,
            });
            write_atomic(
                &jobs_path,
                serde_json::to_string_pretty(&submitted)?.as_bytes(),
            )?;
        }
    }

    let mut in_flight = false;
    if o.wait && !o.gather_only {
        wait(runner, &tasks, &submitted)?;
    } else if !o.gather_only {
        in_flight = !queued(&submitted)?.is_empty();
    }
    let mut records = Vec::with_capacity(tasks.len());
    let mut missing = Vec::new();
    for (t, job) in tasks.iter().zip(jobs) {
        if finished(t) {
            records.push(Some(TrainRecord {
                deployment: job.deployment,
                uavs: job.uavs,
                devices: job.devices,
                lambda: job.lambda,
                run_dir: job.run_dir.display().to_string(),
                mission_slots: job.mission_slots,
                reused: false,
                resumed: false,
                outcome: outcome_of_run_dir(&job.run_dir),
                stopped_by_cap: false,
            }));
        } else {
            records.push(None);
            let log = log_path(out, t.index);
            let last_log_line = std::fs::read_to_string(&log).ok().and_then(|s| {
                s.lines()
                    .rev()
                    .find(|l| !l.trim().is_empty())
                    .map(str::to_string)
            });
            missing.push(Missing {
                index: t.index,
                name: t.name.clone(),
                log,
                last_log_line,
            });
        }
    }
    Ok(Gathered {
        records,
        missing,
        in_flight,
    })
}

/// `0-3,7` for `[0, 1, 2, 3, 7]`.
fn compact_list(v: &[usize]) -> String {
    let mut parts = Vec::new();
    let mut i = 0;
    while i < v.len() {
        let mut j = i;
        while j + 1 < v.len() && v[j + 1] == v[j] + 1 {
            j += 1;
        }
        parts.push(if j > i {
            format!("{}-{}", v[i], v[j])
        } else {
            v[i].to_string()
        });
        i = j + 1;
    }
    parts.join(",")
}

/// Polls the queue every second until none of the plan's tasks is in it, with a progress bar
/// of finished points and a line whenever the counts change.
fn wait(runner: &Runner, tasks: &[Task], submitted: &[Submitted]) -> Result<()> {
    let bar = runner
        .mp
        .add(indicatif::ProgressBar::new(tasks.len() as u64));
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "  slurm [{bar:30}] {pos}/{len} points {msg} {elapsed_precise}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    let started = Instant::now();
    let mut last = String::new();
    loop {
        let q = queued(submitted)?;
        let (mut done, mut running, mut pending, mut failed) = (0, 0, 0, 0);
        for t in tasks {
            match (finished(t), q.get(&t.index).map(String::as_str)) {
                (true, _) => done += 1,
                (false, Some("R" | "CG")) => running += 1,
                (false, Some(_)) => pending += 1,
                (false, None) => failed += 1,
            }
        }
        let msg = format!(
            "done {done}, running {running}, pending {pending}, failed or cancelled {failed}"
        );
        bar.set_position(done as u64);
        bar.set_message(msg.clone());
        if msg != last {
            runner.log(format!(
                "slurm: {msg} ({:.0} s)",
                started.elapsed().as_secs_f64()
            ));
            last = msg;
        }
        if q.is_empty() {
            break;
        }
        std::thread::sleep(Duration::from_secs(1));
    }
    bar.finish_and_clear();
    Ok(())
}

/// The message for points that are not finished: each with its log, and how to run them.
pub fn missing_message(missing: &[Missing]) -> String {
    let mut s = format!("{} point(s) did not finish:\n", missing.len());
    for m in missing {
        s.push_str(&format!(
            "  task {} {}: log {}{}\n",
            m.index,
            m.name,
            m.log.display(),
            m.last_log_line
                .as_deref()
                .map_or(String::new(), |l| format!(" (last line: {l})"))
        ));
    }
    s.push_str("run the same command with --reuse to submit only these (finished points are kept)");
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn test_compact_list() {
        assert_eq!(compact_list(&[0, 1, 2, 3, 7]), "0-3,7");
        assert_eq!(compact_list(&[5]), "5");
        assert_eq!(compact_list(&[1, 3, 4]), "1,3-4");
        assert_eq!(compact_list(&[]), "");
    }

    #[test]
    fn test_executor_parse() {
        assert_eq!(
            Executor::parse("local", SlurmOptions::default()).unwrap(),
            Executor::Local
        );
        assert!(Executor::parse("pbs", SlurmOptions::default()).is_err());
        let wait = SlurmOptions {
            wait: true,
            ..Default::default()
        };
        assert!(Executor::parse("local", wait.clone()).is_err());
        assert_eq!(
            Executor::parse("slurm", wait.clone()).unwrap(),
            Executor::Slurm(wait)
        );
    }

    /// A plan line round-trips, and a task reads back only at its own index.
    #[test]
    fn test_plan_round_trip() {
        let dir = std::env::temp_dir().join(format!("uav-slurm-plan-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let t = |i: usize| Task {
            index: i,
            name: format!("d{i}_u2_k100_l0"),
            scenario: dir.join("s.json"),
            lambda: 0.0,
            run_dir: dir.join(format!("r{i}")),
            budget: RunBudget::default_slots(),
            seed: Some(1),
            hidden: Some(vec![8, 8]),
            dqn_config: None,
            mission_slots: None,
            starts: "random".into(),
            eval_every: 100,
            eval_episodes: 2,
            checkpoint_replay: true,
        };
        let plan = dir.join("plan.jsonl");
        let text = [t(0), t(1)]
            .iter()
            .map(|x| serde_json::to_string(x).unwrap())
            .collect::<Vec<_>>()
            .join("\n");
        std::fs::write(&plan, text).unwrap();
        assert_eq!(read_task(&plan, 1).unwrap(), t(1));
        assert!(read_task(&plan, 2)
            .unwrap_err()
            .to_string()
            .contains("no task 2"));
        let o = t(1).options(true).unwrap();
        assert!(o.resume && o.seed.is_none() && o.quiet);
        assert_eq!(t(1).options(false).unwrap().seed, Some(1));
        let _ = std::fs::remove_dir_all(&dir);
    }
}

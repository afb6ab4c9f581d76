//! The experiment runner behind both `host-trainer sweep` and `host-trainer reproduce`.
//!
//! An experiment is a list of scenarios (deployments `0..N`, the generator seeds
//! `seed..seed+N-1`, of one or more `(U, K)` variants) and a list of training [`Job`]s, one
//! per scenario and `lambda`. The runner
//!
//! - trains the jobs `jobs` at a time, one progress bar per running job read from the tail of
//!   its `metrics.csv` through typed rows ([`crate::rows`]); an existing run folder is reused
//!   when its budget is spent and resumed when it is not (`--reuse`), else cleared or refused
//!   ([`Existing`]);
//! - evaluates every point (a scenario at one `lambda`: the DQN's `best.ckpt` and the
//!   baselines) on the same test episodes, points in parallel;
//! - pools the points of one `(U, K, lambda)` over the deployments, with the paired verdict of
//!   the DQN against each baseline ([`PointResult::pooled`]).

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Duration;

use anyhow::{bail, Context, Result};
use host_common::result::{Comparison, PolicyResult};
use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use policy_core::Deployment;
use serde::Serialize;

use crate::eval::{self, EvalSettings, PolicySpec};
use crate::rows::{self, EvalRow, MetricsRow};
use crate::scenario::ScenarioFile;
use crate::training::{self, RunBudget, RunOutcome, TrainOptions, EVAL_HEADER};

/// One scenario of an experiment.
#[derive(Clone, Debug)]
pub struct Scenario {
    /// Deployment index `d` (generator seed `seed + d`).
    pub deployment: u32,
    /// UAVs.
    pub uavs: u8,
    /// Devices.
    pub devices: u16,
    /// Where the scenario file was written.
    pub path: PathBuf,
    /// The scenario.
    pub file: ScenarioFile,
}

/// One training job: a scenario at one `lambda`.
#[derive(Clone, Debug)]
pub struct Job {
    /// Index into the experiment's scenarios.
    pub scenario: usize,
    /// Deployment index.
    pub deployment: u32,
    /// UAVs.
    pub uavs: u8,
    /// Devices.
    pub devices: u16,
    /// Reward weight.
    pub lambda: f32,
    /// Scenario file.
    pub scenario_path: PathBuf,
    /// Run folder.
    pub run_dir: PathBuf,
    /// Train on recharge missions of this many slots instead of paper episodes (`None`:
    /// paper episodes).
    pub mission_slots: Option<u32>,
    /// Budget and DQN settings of this job in place of the runner's template (`None`: the
    /// template's).
    pub settings: Option<JobSettings>,
}

/// A job's own budget and DQN settings, where they differ from the runner's template (the
/// reproduction's flight policies train longer than its paper-trained runs).
#[derive(Clone, Debug, PartialEq)]
pub struct JobSettings {
    /// Training budget.
    pub budget: RunBudget,
    /// DQN settings file (`None`: the trainer's defaults).
    pub dqn_config: Option<PathBuf>,
}

impl Job {
    /// The job of scenario `i` (`s`) at `lambda`, trained on missions of `mission_slots`
    /// slots (`None`: paper episodes), its run folder [`Job::name`] under `root`.
    fn new(i: usize, s: &Scenario, lambda: f32, mission_slots: Option<u32>, root: &Path) -> Job {
        let mut j = Job {
            scenario: i,
            deployment: s.deployment,
            uavs: s.uavs,
            devices: s.devices,
            lambda,
            scenario_path: s.path.clone(),
            run_dir: PathBuf::new(),
            mission_slots,
            settings: None,
        };
        j.run_dir = root.join(j.name());
        j
    }

    /// This job with its own budget and DQN settings.
    pub fn with_settings(mut self, settings: JobSettings) -> Job {
        self.settings = Some(settings);
        self
    }

    /// The budget this job trains for under `template` (its own, else the template's, else
    /// the trainer's default).
    pub fn budget(&self, template: &TrainOptions) -> RunBudget {
        let b = self.settings.as_ref().map_or(template.budget, |s| s.budget);
        if b.is_empty() {
            RunBudget::default_slots()
        } else {
            b
        }
    }

    /// The DQN settings file of this job under `template`.
    pub fn dqn_config(&self, template: &TrainOptions) -> Option<PathBuf> {
        match &self.settings {
            Some(s) => s.dqn_config.clone(),
            None => template.dqn_config.clone(),
        }
    }

    /// The training slots of this job under `template`.
    pub fn slots(&self, template: &TrainOptions) -> u64 {
        self.budget(template)
            .slots
            .unwrap_or(crate::dqn::config::DEFAULT_SLOTS)
    }

    /// Run name: [`run_name`], with [`mission_suffix`].
    pub fn name(&self) -> String {
        mission_suffix(
            run_name(self.deployment, self.uavs, self.devices, self.lambda),
            self.mission_slots,
        )
    }
}

/// `stem` with `_m{T}` appended for a run trained on missions of `T` slots.
pub fn mission_suffix(stem: String, mission_slots: Option<u32>) -> String {
    match mission_slots {
        Some(t) => format!("{stem}_m{t}"),
        None => stem,
    }
}

/// `0.5` as `0p5`, for folder names.
pub fn lambda_tag(l: f32) -> String {
    format!("{l}").replace('.', "p")
}

/// The jobs of `scenarios` x `lambdas`, run folders `root/d{d}_u{U}_k{K}_l{lambda}`.
pub fn jobs_of(scenarios: &[Scenario], lambdas: &[f32], root: &Path) -> Vec<Job> {
    let mut jobs = Vec::new();
    for (i, s) in scenarios.iter().enumerate() {
        for &lambda in lambdas {
            jobs.push(Job::new(i, s, lambda, None, root));
        }
    }
    jobs
}

/// The jobs that train on recharge missions of `mission_slots` slots: one per scenario of
/// `scenarios` at `lambda`, run folders `root/d{d}_u{U}_k{K}_l{lambda}_m{T}`.
pub fn mission_jobs(
    scenarios: &[(usize, &Scenario)],
    lambda: f32,
    mission_slots: u32,
    root: &Path,
) -> Vec<Job> {
    scenarios
        .iter()
        .map(|&(i, s)| Job::new(i, s, lambda, Some(mission_slots), root))
        .collect()
}

/// `d{d}_u{U}_k{K}_l{lambda}`.
pub fn run_name(d: u32, u: u8, k: u16, l: f32) -> String {
    format!("d{d}_u{u}_k{k}_l{}", lambda_tag(l))
}

/// What to do with a run folder that already holds a run, without `--reuse`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Existing {
    /// Delete it and train afresh (the reproduction owns its report folder).
    Clear,
    /// Stop with an error (a sweep never deletes a user's runs).
    Refuse,
}

/// The outcome of one training job.
#[derive(Clone, Debug, Serialize)]
pub struct TrainRecord {
    /// Deployment index.
    pub deployment: u32,
    /// UAVs.
    pub uavs: u8,
    /// Devices.
    pub devices: u16,
    /// Reward weight.
    pub lambda: f32,
    /// Run folder.
    pub run_dir: String,
    /// Mission length it trained on (`None`: paper episodes).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mission_slots: Option<u32>,
    /// Whether an existing finished run was reused (`--reuse`).
    pub reused: bool,
    /// Whether an unfinished run was resumed (`--reuse`).
    pub resumed: bool,
    /// Episodes, slots, learn steps, wall time, best validation score.
    pub outcome: Option<RunOutcome>,
    /// Whether the wall-clock cap stopped the run before its slot budget (a failure to
    /// report, not a result).
    pub stopped_by_cap: bool,
}

fn style(template: &str) -> ProgressStyle {
    ProgressStyle::with_template(template)
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> ")
}

/// Trains and evaluates; holds the progress display.
pub struct Runner {
    /// The progress display (hidden when stderr is not a terminal, or quiet).
    pub mp: MultiProgress,
    /// Training runs (and point evaluations) at a time.
    pub jobs: usize,
    /// Reuse finished runs and resume unfinished ones.
    pub reuse: bool,
    /// Without `reuse`, what happens to an existing run.
    pub existing: Existing,
    /// Options of every run (scenario, lambda and folder are the job's).
    pub template: TrainOptions,
}

impl Runner {
    /// A runner; `quiet` hides the progress bars (the log lines still go to stderr).
    pub fn new(
        jobs: usize,
        reuse: bool,
        existing: Existing,
        template: TrainOptions,
        quiet: bool,
    ) -> Self {
        let mp = MultiProgress::new();
        if quiet || !std::io::IsTerminal::is_terminal(&std::io::stderr()) {
            mp.set_draw_target(ProgressDrawTarget::hidden());
        }
        Self {
            mp,
            jobs: jobs.max(1),
            reuse,
            existing,
            template,
        }
    }

    /// A line above the bars.
    pub fn log(&self, line: impl AsRef<str>) {
        if self.mp.is_hidden() {
            eprintln!("{}", line.as_ref());
        } else {
            let _ = self.mp.println(line.as_ref());
        }
    }

    /// A bar of `len` episodes.
    pub fn eval_bar(&self, len: u64, prefix: &str) -> ProgressBar {
        let bar = self.mp.add(ProgressBar::new(len));
        bar.set_style(style(
            "  {prefix:<26} [{bar:30}] {pos}/{len} episodes {elapsed_precise}",
        ));
        bar.set_prefix(prefix.to_string());
        bar
    }

    /// Evaluates `specs` on `dep` with `settings`, with a progress bar; a `dqn:` policy is
    /// named `dqn` in the results.
    pub fn evaluate(
        &self,
        dep: &Deployment,
        specs: &[PolicySpec],
        settings: &EvalSettings,
        prefix: &str,
    ) -> Result<Vec<PolicyResult>> {
        let bar = self.eval_bar(u64::from(settings.episodes) * specs.len() as u64, prefix);
        let mut out = Vec::new();
        for spec in specs {
            let mut p = eval::make_policy(spec, dep, settings.lambda, settings.seed)?;
            let mut r = eval::evaluate(dep, p.as_mut(), spec.name(), settings, || bar.inc(1))?;
            if matches!(spec, PolicySpec::Dqn(_)) {
                r.policy = "dqn".into();
            }
            out.push(r);
        }
        bar.finish_and_clear();
        Ok(out)
    }

    /// `f` over `items`, `self.jobs` at a time, results in the items' order; the first error
    /// is returned.
    pub fn par_map<T: Sync, R: Send>(
        &self,
        items: &[T],
        f: impl Fn(&T) -> Result<R> + Sync,
    ) -> Result<Vec<R>> {
        let next = AtomicUsize::new(0);
        let results: Mutex<Vec<Option<Result<R>>>> =
            Mutex::new((0..items.len()).map(|_| None).collect());
        std::thread::scope(|s| {
            for _ in 0..self.jobs.min(items.len()) {
                s.spawn(|| loop {
                    let i = next.fetch_add(1, Ordering::SeqCst);
                    let Some(item) = items.get(i) else { break };
                    let r = f(item);
                    if let Ok(mut v) = results.lock() {
                        v[i] = Some(r);
                    }
                });
            }
        });
        let mut out = Vec::with_capacity(items.len());
        for r in results
            .into_inner()
            .map_err(|_| anyhow::anyhow!("a worker thread panicked"))?
        {
            match r {
                Some(r) => out.push(r?),
                None => bail!("a work item did not run"),
            }
        }
        Ok(out)
    }

    /// Runs the training jobs, `self.jobs` at a time, with one progress bar per running job.
    pub fn train_all(&self, jobs: &[Job]) -> Result<Vec<TrainRecord>> {
        let total_slots: u64 = jobs.iter().map(|j| j.slots(&self.template)).sum();
        let done = AtomicBool::new(false);
        let active: Mutex<Vec<(ProgressBar, PathBuf, f32, u64)>> = Mutex::new(Vec::new());
        let finished = AtomicUsize::new(0);
        // Slots of the finished jobs, for the overall bar.
        let finished_slots = std::sync::atomic::AtomicU64::new(0);
        let overall = self.mp.add(ProgressBar::new(total_slots));
        overall.set_style(style(
            "  training {msg:<13} [{bar:30}] {percent:>3}% {elapsed_precise} eta {eta}",
        ));
        overall.set_message(format!("0/{} runs", jobs.len()));
        let out = std::thread::scope(|s| {
            // The poller: progress of every running job from the tail of its metrics.csv.
            s.spawn(|| {
                while !done.load(Ordering::SeqCst) {
                    let mut total = finished_slots.load(Ordering::SeqCst);
                    if let Ok(a) = active.lock() {
                        for (bar, dir, lambda, slots) in a.iter() {
                            let slots = *slots;
                            if let Some(v) = rows::last_row::<MetricsRow>(&dir.join("metrics.csv"))
                            {
                                let slot = v.global_slot.min(slots);
                                bar.set_position(slot);
                                total += slot;
                                bar.set_message(format!(
                                    "λ={lambda:<5} ep {:>5} reward {:>8.1} age {:>6.2} power {:.4} mW eps {:.2}",
                                    v.episode, v.reward, v.age, v.power, v.epsilon
                                ));
                            }
                        }
                    }
                    overall.set_position(total);
                    std::thread::sleep(Duration::from_millis(300));
                }
            });
            let r = self.par_map(jobs, |job| {
                let r = self.train_one(job, &active);
                finished_slots.fetch_add(job.slots(&self.template), Ordering::SeqCst);
                finished.fetch_add(1, Ordering::SeqCst);
                overall.set_message(format!(
                    "{}/{} runs",
                    finished.load(Ordering::SeqCst),
                    jobs.len()
                ));
                r
            });
            done.store(true, Ordering::SeqCst);
            r
        });
        overall.finish_and_clear();
        out
    }

    fn train_one(
        &self,
        job: &Job,
        active: &Mutex<Vec<(ProgressBar, PathBuf, f32, u64)>>,
    ) -> Result<TrainRecord> {
        let budget = job.budget(&self.template);
        let slots = job.slots(&self.template);
        let name = job.name();
        let record = |outcome: Option<RunOutcome>, reused: bool, resumed: bool| {
            let stopped_by_cap =
                budget.slots.is_some() && outcome.as_ref().is_some_and(|r| r.slots < slots);
            TrainRecord {
                deployment: job.deployment,
                uavs: job.uavs,
                devices: job.devices,
                lambda: job.lambda,
                run_dir: job.run_dir.display().to_string(),
                mission_slots: job.mission_slots,
                reused,
                resumed,
                outcome,
                stopped_by_cap,
            }
        };
        let has_run = job.run_dir.join("latest.ckpt").is_file();
        let mut resume = false;
        if has_run && self.reuse {
            if training::run_finished(&job.run_dir, &budget) == Some(true) {
                self.log(format!(
                    "  reusing {} (budget spent)",
                    job.run_dir.display()
                ));
                return Ok(record(outcome_of_run_dir(&job.run_dir), true, false));
            }
            self.log(format!(
                "  resuming {} (budget not spent)",
                job.run_dir.display()
            ));
            resume = true;
        } else if job.run_dir.exists() {
            match self.existing {
                Existing::Clear => std::fs::remove_dir_all(&job.run_dir)
                    .with_context(|| format!("cannot clear {}", job.run_dir.display()))?,
                Existing::Refuse if has_run => bail!(
                    "{} already holds a run; pass --reuse to keep finished runs and resume unfinished ones, or choose another --out",
                    job.run_dir.display()
                ),
                Existing::Refuse => {}
            }
        }
        let bar = self.mp.add(ProgressBar::new(slots));
        bar.set_style(style(
            "  {prefix:<20} [{bar:24}] {pos:>7}/{len} slots | {msg}",
        ));
        bar.set_prefix(name.clone());
        if let Ok(mut a) = active.lock() {
            a.push((bar.clone(), job.run_dir.clone(), job.lambda, slots));
        }
        let mut opts = TrainOptions {
            scenario: job.scenario_path.clone(),
            lambda: job.lambda,
            out: job.run_dir.clone(),
            budget,
            seed: if resume { None } else { self.template.seed },
            resume,
            mission_slots: job.mission_slots.or(self.template.mission_slots),
            dqn_config: job.dqn_config(&self.template),
            quiet: true,
            ..self.template.clone()
        };
        // A resumed point keeps evaluating as it did (what chose its best.ckpt).
        if let (true, Some((every, episodes))) =
            (resume, training::stored_eval_settings(&job.run_dir))
        {
            opts.eval_every = every;
            opts.eval_episodes = episodes;
        }
        let r = training::run(&opts).with_context(|| format!("training {}", job.run_dir.display()));
        if let Ok(mut a) = active.lock() {
            a.retain(|(_, d, _, _)| d != &job.run_dir);
        }
        bar.finish_and_clear();
        let r = r?;
        self.log(format!(
            "  trained {name}: {} slots, {} episodes in {:.1} min; best validation age + λ·power {}",
            r.slots,
            r.episodes,
            r.wall_s / 60.0,
            r.best_score.map_or("-".into(), |b| format!("{b:.3}"))
        ));
        Ok(record(Some(r), false, resume))
    }
}

/// Trains `jobs` with `executor`: here (`--jobs` at a time), or as Slurm array tasks whose
/// plan and logs go under `out/slurm/` ([`crate::slurm`]).
pub fn train_with(
    runner: &Runner,
    executor: &crate::slurm::Executor,
    jobs: &[Job],
    out: &Path,
) -> Result<crate::slurm::Gathered> {
    match executor {
        crate::slurm::Executor::Local => Ok(crate::slurm::Gathered {
            records: runner.train_all(jobs)?.into_iter().map(Some).collect(),
            missing: Vec::new(),
            in_flight: false,
        }),
        crate::slurm::Executor::Slurm(s) => crate::slurm::train_all(runner, jobs, out, s),
    }
}

/// What a finished run folder says about its training (from `metrics.csv` and `eval.csv`).
pub fn outcome_of_run_dir(dir: &Path) -> Option<RunOutcome> {
    let last: MetricsRow = rows::last_row(&dir.join("metrics.csv"))?;
    let evals: Vec<EvalRow> = rows::read_all(&dir.join("eval.csv"), EVAL_HEADER).ok()?;
    let best = evals.iter().rev().find(|r| r.best == 1);
    Some(RunOutcome {
        run_dir: dir.to_path_buf(),
        episodes: last.episode + 1,
        slots: last.global_slot,
        learn_steps: last.learn_steps,
        wall_s: last.wall_s,
        best_score: best.map(|b| b.score),
        best_slot: best.map(|b| b.global_slot),
        last_eval: None,
    })
}

/// One evaluated point: a scenario (or, pooled, every deployment of a variant) at one `lambda`.
#[derive(Clone, Debug, Serialize)]
pub struct PointResult {
    /// Deployment index; `None` for the pooled point.
    pub deployment: Option<u32>,
    /// Deployments the point rests on.
    pub deployments: u32,
    /// UAVs.
    pub uavs: u8,
    /// Devices.
    pub devices: u16,
    /// Reward weight.
    pub lambda: f32,
    /// Scenario hash (per deployment).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub scenario_hash: Option<String>,
    /// The DQN (its `best.ckpt`); `None` before training or without one.
    pub dqn: Option<PolicyResult>,
    /// The baselines (RW, GA, NN, Tour, rollout) on the same episodes.
    pub baselines: Vec<PolicyResult>,
    /// The DQN against each baseline: paired tests on age and power, and the verdict.
    pub verdicts: Vec<Comparison>,
}

impl PointResult {
    /// The result of policy `name` (`dqn` or a baseline's name).
    pub fn get(&self, name: &str) -> Option<&PolicyResult> {
        if name == "dqn" {
            return self.dqn.as_ref();
        }
        self.baselines.iter().find(|r| r.policy == name)
    }

    /// The verdict of the DQN against baseline `name`.
    pub fn verdict(&self, name: &str) -> Option<&Comparison> {
        self.verdicts.iter().find(|c| c.b == name)
    }

    /// Fills [`PointResult::verdicts`] (the DQN against each baseline).
    pub fn compare(&mut self) -> Result<()> {
        self.verdicts.clear();
        if let Some(d) = &self.dqn {
            for b in &self.baselines {
                self.verdicts
                    .push(Comparison::of(d, b).map_err(anyhow::Error::msg)?);
            }
        }
        Ok(())
    }

    /// The points of one `(U, K, lambda)` pooled over their deployments (the mean of their
    /// means, stratified intervals, paired verdicts over all episodes), in first-seen order.
    pub fn pooled(points: &[PointResult]) -> Result<Vec<PointResult>> {
        let mut keys: Vec<(u8, u16, u32)> = Vec::new();
        for p in points {
            let k = (p.uavs, p.devices, p.lambda.to_bits());
            if !keys.contains(&k) {
                keys.push(k);
            }
        }
        let mut out = Vec::new();
        for (u, k, l) in keys {
            let group: Vec<&PointResult> = points
                .iter()
                .filter(|p| (p.uavs, p.devices, p.lambda.to_bits()) == (u, k, l))
                .collect();
            let dqn = if group.iter().all(|p| p.dqn.is_some()) {
                let parts: Vec<PolicyResult> = group.iter().filter_map(|p| p.dqn.clone()).collect();
                PolicyResult::pool(&parts)
            } else {
                None
            };
            let mut baselines = Vec::new();
            if let Some(first) = group.first() {
                for b in &first.baselines {
                    let parts: Vec<PolicyResult> = group
                        .iter()
                        .filter_map(|p| p.get(&b.policy).cloned())
                        .collect();
                    if parts.len() == group.len() {
                        baselines.extend(PolicyResult::pool(&parts));
                    }
                }
            }
            let mut p = PointResult {
                deployment: None,
                deployments: group.len() as u32,
                uavs: u,
                devices: k,
                lambda: f32::from_bits(l),
                scenario_hash: None,
                dqn,
                baselines,
                verdicts: Vec::new(),
            };
            p.compare()?;
            out.push(p);
        }
        Ok(out)
    }
}

/// `episodes.csv` of an experiment: every policy of every point, one row per test episode,
/// labelled `d{d}_u{U}_k{K}_l{lambda}` ([`crate::eval::episodes_csv`]).
pub fn episodes_csv(points: &[PointResult]) -> String {
    let rows: Vec<(String, &PolicyResult)> = points
        .iter()
        .flat_map(|p| {
            let tag = run_name(p.deployment.unwrap_or(0), p.uavs, p.devices, p.lambda);
            p.dqn
                .iter()
                .chain(&p.baselines)
                .map(move |r| (tag.clone(), r))
        })
        .collect();
    eval::episodes_csv(&rows)
}

/// The baselines of every experiment: RW, GA, NN, Tour and the rollout reference.
pub fn baseline_specs(rollout: bool) -> Vec<PolicySpec> {
    let mut v = vec![
        PolicySpec::Rw,
        PolicySpec::Ga,
        PolicySpec::Nn,
        PolicySpec::Tour,
    ];
    if rollout {
        v.push(PolicySpec::Rollout {
            horizon: crate::rollout::DEFAULT_HORIZON,
            base: "tour".into(),
        });
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;
    use host_common::result::EpisodeSamples;
    use host_common::stats::Verdict;
    use policy_core::Metrics;

    fn result(policy: &str, ages: &[f64], power: f64) -> PolicyResult {
        let mut s = EpisodeSamples::default();
        for &a in ages {
            s.age.push(a);
            s.power_mw.push(power + a * 1e-4);
            s.reward.push(-a);
            s.len.push(10.0);
        }
        PolicyResult::from_samples(policy.into(), s, &Metrics::new(), 2)
    }

    fn point(d: u32, lambda: f32, dqn_shift: f64) -> PointResult {
        let ages: Vec<f64> = (0..30)
            .map(|i| 10.0 + f64::from((i * 7 + d as i32) % 5))
            .collect();
        let better: Vec<f64> = ages.iter().map(|a| a + dqn_shift).collect();
        let mut p = PointResult {
            deployment: Some(d),
            deployments: 1,
            uavs: 2,
            devices: 100,
            lambda,
            scenario_hash: Some(format!("{d:08x}")),
            dqn: Some(result("dqn", &better, 0.05)),
            baselines: vec![result("ga", &ages, 0.05)],
            verdicts: Vec::new(),
        };
        p.compare().unwrap();
        p
    }

    #[test]
    fn pooling_groups_by_variant_and_lambda_and_keeps_the_pairing() {
        let pts = vec![
            point(0, 0.0, -0.5),
            point(1, 0.0, -0.5),
            point(0, 25.0, 0.0),
            point(1, 25.0, 0.0),
        ];
        let pooled = PointResult::pooled(&pts).unwrap();
        assert_eq!(pooled.len(), 2);
        assert_eq!(pooled[0].deployments, 2);
        assert_eq!(pooled[0].dqn.as_ref().unwrap().deployments, 2);
        assert_eq!(
            pooled[0].dqn.as_ref().unwrap().episodes,
            0,
            "no Metrics behind the samples"
        );
        assert_eq!(pooled[0].dqn.as_ref().unwrap().samples.len(), 2);
        assert_eq!(pooled[0].verdict("ga").unwrap().verdict, Verdict::Dominates);
        assert_eq!(pooled[1].verdict("ga").unwrap().verdict, Verdict::Tie);
        let ga = pooled[0].get("ga").unwrap();
        let mean0 = pts[0].get("ga").unwrap().ergodic_age;
        let mean1 = pts[1].get("ga").unwrap().ergodic_age;
        assert!((ga.ergodic_age - (mean0 + mean1) / 2.0).abs() < 1e-12);
    }

    #[test]
    fn jobs_cover_every_scenario_and_lambda_with_distinct_folders() {
        let file =
            crate::scenario::generate(policy_core::ScenarioConfig::paper(), "paper", 1, 1).unwrap();
        let scen = |d| Scenario {
            deployment: d,
            uavs: 2,
            devices: 100,
            path: PathBuf::from(format!("s{d}.json")),
            file: file.clone(),
        };
        let jobs = jobs_of(&[scen(0), scen(1)], &[0.0, 2.5], Path::new("runs"));
        assert_eq!(jobs.len(), 4);
        let dirs: std::collections::HashSet<_> = jobs.iter().map(|j| j.run_dir.clone()).collect();
        assert_eq!(dirs.len(), 4);
        assert_eq!(jobs[1].run_dir, Path::new("runs/d0_u2_k100_l2p5"));
        assert_eq!(jobs[3].scenario, 1);
    }

    #[test]
    fn par_map_keeps_order_and_reports_errors() {
        let r = Runner::new(
            3,
            false,
            Existing::Refuse,
            TrainOptions::new(PathBuf::new(), 0.0, PathBuf::new()),
            true,
        );
        let v: Vec<u32> = (0..20).collect();
        assert_eq!(
            r.par_map(&v, |x| Ok(x * 2)).unwrap(),
            (0..20).map(|x| x * 2).collect::<Vec<_>>()
        );
        let e = r.par_map(&v, |x| if *x == 7 { bail!("seven") } else { Ok(*x) });
        assert!(e.unwrap_err().to_string().contains("seven"));
    }
}

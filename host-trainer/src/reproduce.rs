//! `host-trainer reproduce`: the paper's results in one command.
//!
//! On the `paper` preset (Table I) with one seed: the scenario; the baselines RW, GA, NN and
//! Tour evaluated in paper mode at every `lambda`; one DQN trained per `lambda`
//! ([`crate::training::run`], two runs at a time on two cores); each DQN evaluated on the same
//! episodes as the baselines; the `lambda = 25` policy quantised to an int8 model blob
//! ([`crate::export::export`]) with the int8-vs-float agreement; a recharge mission of the
//! int8 policy exactly as `firmware-sim run --model` flies it (mission-mode world, the blob's
//! [`policy_core::policy::QNetPolicy`], the `step_slot` loop of [`crate::eval::evaluate`]);
//! then the figures (trajectories, metrics vs `lambda`, achievable region, learning curves),
//! `results.md` and `results.json` in the output folder.
//!
//! Fidelities: the default (6 `lambda`, 300 000 training slots each), `--quick` (4 `lambda`,
//! 60 000 slots, fewer evaluation episodes: the same outputs at lower fidelity) and `--full`
//! (the default plus the U ∈ {1, 2, 3} and K ∈ {50, 100} scenario variants of Fig. 4).
//!
//! Seeds: the scenario, every training run and the evaluation episodes use `--seed`
//! (episode `i` of an evaluation: `derive_seed(seed, i)`, the same for every policy; training
//! runs hold out their own evaluation seeds, see [`crate::training`]).

use std::collections::VecDeque;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use policy_core::policy::{step_slot, Policy};
use policy_core::rng::derive_seed;
use policy_core::{Deployment, EpisodeMode, Metrics, World};
use serde::Serialize;
use serde_json::{json, Value};

use crate::eval::{self, EvalSettings, PolicySpec};
use crate::export::{self, ExportOutcome, ExportSettings};
use crate::scenario::{self, Overrides, ScenarioFile};
use crate::training::{self, RunBudget, RunOutcome, TrainOptions};
use host_common::fsio::write_atomic;
use host_common::plot::{
    self, ChartFigure, ChartPanel, Line, MapPanel, Marker, RGBColor, Series, SeriesStyle,
    TrajectoryFigure, UavPath, PALETTE,
};
use host_common::result::PolicyResult;

/// Training slots per second per core assumed for the up-front time estimate (paper preset
/// and network, native engine, one core of the 2-core development machine, with held-out
/// evaluations).
pub const NOMINAL_SLOTS_PER_S: f64 = 1_000.0;

/// How much of the paper's setting a run reproduces.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Fidelity {
    /// The smallest run that still produces every output (tests).
    Test,
    /// `--quick`: a first look in about 3 minutes.
    Quick,
    /// The default: every `lambda` of the paper at a training budget that fits 20 minutes.
    Default,
    /// `--full`: the default plus the U and K variants of Fig. 4.
    Full,
}

impl Fidelity {
    /// Name as shown in the report.
    pub fn name(self) -> &'static str {
        match self {
            Fidelity::Test => "test",
            Fidelity::Quick => "quick",
            Fidelity::Default => "default",
            Fidelity::Full => "full",
        }
    }
}

/// Everything `host-trainer reproduce` needs.
#[derive(Clone, Debug)]
pub struct ReproduceOptions {
    /// Report folder.
    pub out: PathBuf,
    /// Fidelity.
    pub fidelity: Fidelity,
    /// Seed of the scenario, the training runs and the evaluation episodes.
    pub seed: u64,
    /// Training runs at a time (`None`: the available cores, at most the number of runs).
    pub jobs: Option<usize>,
    /// Keep finished training runs already in the report folder instead of retraining.
    pub reuse: bool,
    /// Add the U and K scenario variants of Fig. 4 (always with [`Fidelity::Full`]; with
    /// [`Fidelity::Test`] it tests that path).
    pub variants: bool,
    /// The command line, for the report.
    pub command_line: Vec<String>,
}

/// The settings a fidelity stands for.
#[derive(Clone, Debug, Serialize)]
pub struct Plan {
    /// Fidelity name.
    pub fidelity: Fidelity,
    /// `lambda` values (DQN runs and evaluations).
    pub lambdas: Vec<f32>,
    /// The `lambda` of the exported policy, the trajectory figure and the mission.
    pub export_lambda: f32,
    /// Training slots per run.
    pub train_slots: u64,
    /// Safety cap on a run's wall-clock time (minutes); normally the slot budget stops first.
    pub train_minutes_cap: f64,
    /// Evaluation episodes per policy and `lambda`.
    pub eval_episodes: u32,
    /// Held-out evaluation (for `best.ckpt`) every this many training slots...
    pub heldout_every: u64,
    /// ...over this many episodes.
    pub heldout_episodes: u32,
    /// Mission length of the int8 mission (slots).
    pub mission_slots: u32,
    /// Calibration episodes of the int8 export.
    pub calib_episodes: u32,
    /// Episodes of the int8-vs-float agreement check.
    pub agreement_episodes: u32,
    /// Hidden widths (`None`: the trainer's default, the paper's).
    pub hidden: Option<Vec<usize>>,
    /// DQN settings that replace the trainer's defaults (written to `dqn_overrides.json`).
    pub dqn_overrides: serde_json::Map<String, Value>,
    /// Scenario variants `(U, K)`; the first is the preset's own.
    pub variants: Vec<(u8, u16)>,
    /// Training runs at a time.
    pub jobs: usize,
}

impl Plan {
    /// The plan of a fidelity for the base scenario `(U, K)`.
    /// With `variants` (implied by [`Fidelity::Full`]) also the U ∈ {1, 2, 3} and K ∈ {50, 100}
    /// scenario variants.
    pub fn new(f: Fidelity, base: (u8, u16), jobs: Option<usize>, with_variants: bool) -> Plan {
        let paper_lambdas = vec![0.0, 5.0, 10.0, 25.0, 50.0, 100.0];
        let (lambdas, slots, cap, eval_eps, every, heldout, mission, calib, agree, hidden) = match f
        {
            Fidelity::Test => (
                vec![0.0, 25.0],
                2_000,
                0.5,
                8,
                1_000,
                3,
                300,
                4,
                8,
                Some(vec![32, 32]),
            ),
            Fidelity::Quick => (
                vec![0.0, 10.0, 25.0, 100.0],
                60_000,
                1.2,
                50,
                10_000,
                10,
                2_000,
                20,
                50,
                None,
            ),
            Fidelity::Default | Fidelity::Full => (
                paper_lambdas,
                300_000,
                6.0,
                200,
                20_000,
                20,
                2_000,
                50,
                200,
                None,
            ),
        };
        let defaults = crate::dqn::DqnConfig::default();
        let mut over = serde_json::Map::new();
        // Explore over at most half of the run, so that every fidelity ends greedy.
        if defaults.exploration_slots > slots / 2 {
            over.insert("exploration_slots".into(), json!(slots / 2));
        }
        if defaults.learning_starts > slots / 10 {
            over.insert("learning_starts".into(), json!(slots / 10));
        }
        if f == Fidelity::Test {
            over.insert("buffer_size".into(), json!(5_000));
        }
        let mut variants = vec![base];
        if f == Fidelity::Full || with_variants {
            for v in [(1, base.1), (3, base.1), (base.0, 50)] {
                if !variants.contains(&v) {
                    variants.push(v);
                }
            }
        }
        let runs = variants.len() * lambdas.len();
        let cores = std::thread::available_parallelism().map_or(2, |n| n.get());
        let jobs = jobs.unwrap_or(cores).clamp(1, runs.max(1));
        Plan {
            fidelity: f,
            export_lambda: 25.0,
            lambdas,
            train_slots: slots,
            train_minutes_cap: cap,
            eval_episodes: eval_eps,
            heldout_every: every,
            heldout_episodes: heldout,
            mission_slots: mission,
            calib_episodes: calib,
            agreement_episodes: agree,
            hidden,
            dqn_overrides: over,
            variants,
            jobs,
        }
    }

    /// Training runs.
    pub fn runs(&self) -> usize {
        self.variants.len() * self.lambdas.len()
    }

    /// Expected wall-clock time in seconds: rounds of `jobs` parallel runs at
    /// [`NOMINAL_SLOTS_PER_S`], plus the evaluations, export and figures.
    pub fn expected_s(&self) -> f64 {
        let rounds = self.runs().div_ceil(self.jobs) as f64;
        let per_run =
            (self.train_slots as f64 / NOMINAL_SLOTS_PER_S).min(self.train_minutes_cap * 60.0);
        // Evaluation: ~55 slots per paper episode, ~12 000 DQN decisions per second, 5 policies.
        let eval = self.runs() as f64 * f64::from(self.eval_episodes) * 55.0 * 2.0 / 12_000.0;
        let export =
            f64::from(self.calib_episodes + 3 * self.agreement_episodes) * 110.0 / 20_000.0;
        rounds * per_run + eval + export + 10.0
    }
}

/// One training job.
#[derive(Clone, Debug)]
struct Job {
    uavs: u8,
    devices: u16,
    lambda: f32,
    scenario: PathBuf,
    run_dir: PathBuf,
}

/// The outcome of one training job.
#[derive(Clone, Debug, Serialize)]
pub struct TrainRecord {
    /// UAVs.
    pub uavs: u8,
    /// Devices.
    pub devices: u16,
    /// Reward weight.
    pub lambda: f32,
    /// Run folder.
    pub run_dir: String,
    /// Whether an existing run was reused (`--reuse`).
    pub reused: bool,
    /// Episodes, slots, learn steps, wall time, best held-out score.
    pub outcome: Option<RunOutcome>,
    /// Whether the wall-clock cap stopped the run before its slot budget.
    pub stopped_by_cap: bool,
}

/// One evaluated point: a scenario variant at one `lambda`.
#[derive(Clone, Debug, Serialize)]
pub struct PointResult {
    /// UAVs.
    pub uavs: u8,
    /// Devices.
    pub devices: u16,
    /// Reward weight.
    pub lambda: f32,
    /// The DQN (its `best.ckpt`).
    pub dqn: Option<PolicyResult>,
    /// RW, GA, NN, Tour on the same episodes.
    pub baselines: Vec<PolicyResult>,
}

impl PointResult {
    fn get(&self, name: &str) -> Option<&PolicyResult> {
        if name == "dqn" {
            return self.dqn.as_ref();
        }
        self.baselines.iter().find(|r| r.policy == name)
    }
}

/// Results of the int8 mission and its references.
#[derive(Clone, Debug, Serialize)]
pub struct MissionResults {
    /// Mission length (slots).
    pub mission_slots: u32,
    /// Reward weight.
    pub lambda: f32,
    /// Base seed (the mission is episode 0: `derive_seed(seed, 0)`).
    pub seed: u64,
    /// int8 blob, f32 blob, then the baselines.
    pub results: Vec<PolicyResult>,
}

/// One trajectory panel of Fig. 2.
#[derive(Clone, Debug, Serialize)]
pub struct TrajectoryStats {
    /// Policy.
    pub policy: String,
    /// Episode length (slots).
    pub slots: u64,
    /// Ergodic age over the episode.
    pub ergodic_age: f64,
    /// Ergodic power over the episode (mW).
    pub ergodic_power_mw: f64,
    /// Moves per UAV.
    pub moves: Vec<usize>,
    /// Device updates delivered.
    pub updates: u64,
}

/// A paper claim checked against our numbers.
#[derive(Clone, Debug, Serialize)]
pub struct Claim {
    /// The claim, as the paper makes it.
    pub claim: String,
    /// `agrees`, `partly`, `differs` or `not run`.
    pub verdict: String,
    /// The numbers behind the verdict.
    pub evidence: String,
}

/// Wall-clock time of each step (s).
#[derive(Clone, Debug, Default, Serialize)]
pub struct Timings {
    /// Scenario generation.
    pub scenario_s: f64,
    /// Baseline evaluations.
    pub baselines_s: f64,
    /// Training (all runs, in parallel).
    pub training_s: f64,
    /// DQN evaluations.
    pub dqn_eval_s: f64,
    /// int8 export and agreement check.
    pub export_s: f64,
    /// Missions.
    pub mission_s: f64,
    /// Figures and report.
    pub report_s: f64,
    /// Everything.
    pub total_s: f64,
}

fn lambda_tag(l: f32) -> String {
    format!("{l}").replace('.', "p")
}

fn run_name(u: u8, k: u16, l: f32) -> String {
    format!("u{u}_k{k}_l{}", lambda_tag(l))
}

fn style(template: &str) -> ProgressStyle {
    ProgressStyle::with_template(template)
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> ")
}

/// The last complete row of a run's `metrics.csv` (the file may be growing).
fn last_metrics_row(path: &Path) -> Option<Vec<f64>> {
    let mut f = std::fs::File::open(path).ok()?;
    let len = f.metadata().ok()?.len();
    let from = len.saturating_sub(1024);
    f.seek(SeekFrom::Start(from)).ok()?;
    let mut text = String::new();
    f.read_to_string(&mut text).ok()?;
    let line = text
        .lines()
        .rev()
        .find(|l| l.split(',').count() == 11 && l.starts_with(|c: char| c.is_ascii_digit()))?;
    Some(
        line.split(',')
            .map(|v| v.parse::<f64>().unwrap_or(f64::NAN))
            .collect(),
    )
}

/// Reads a run's `metrics.csv`: `(episode, reward, age, power)` per row.
fn read_metrics(path: &Path) -> Result<Vec<[f64; 4]>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut rows = Vec::new();
    for l in text.lines().skip(1) {
        let v: Vec<f64> = l
            .split(',')
            .map(|x| x.parse().unwrap_or(f64::NAN))
            .collect();
        if v.len() >= 7 {
            rows.push([v[0], v[3], v[5], v[6]]);
        }
    }
    Ok(rows)
}

/// Trailing moving average over `w` rows.
fn smooth(v: &[f64], w: usize) -> Vec<f64> {
    let mut out = Vec::with_capacity(v.len());
    let mut sum = 0.0;
    let mut q = VecDeque::new();
    for &x in v {
        q.push_back(x);
        sum += x;
        if q.len() > w {
            sum -= q.pop_front().unwrap_or(0.0);
        }
        out.push(sum / q.len() as f64);
    }
    out
}

/// Runs one paper-mode episode and records each UAV's path.
pub fn record_episode(
    dep: &Deployment,
    policy: &mut dyn Policy,
    lambda: f32,
    seed: u64,
) -> Result<(Vec<UavPath>, Metrics)> {
    let mut world = World::new(dep, EpisodeMode::Paper)?;
    world.set_lambda(lambda);
    world.reset(seed);
    policy.reset(&world, seed);
    let mut paths: Vec<UavPath> = world
        .uavs()
        .iter()
        .map(|u| UavPath {
            start: Some(u.cell),
            moves: Vec::new(),
        })
        .collect();
    let mut last: Vec<[u8; 2]> = world.uavs().iter().map(|u| u.cell).collect();
    let mut m = Metrics::new();
    loop {
        let r = step_slot(&mut world, policy);
        m.record(&r);
        for (u, s) in world.uavs().iter().enumerate() {
            if s.cell != last[u] {
                paths[u].moves.push((r.slot, s.cell));
                last[u] = s.cell;
            }
        }
        if r.done {
            break;
        }
    }
    m.end_episode();
    Ok((paths, m))
}

fn display_name(policy: &str) -> String {
    match policy {
        "dqn" => "DQN".into(),
        "rw" => "RW".into(),
        "ga" => "GA".into(),
        "nn" => "NN".into(),
        "tour" => "Tour".into(),
        p if p.starts_with("blob:") && p.ends_with(".f32.bin") => "DQN f32 blob".into(),
        p if p.starts_with("blob:") => "DQN int8 blob".into(),
        p => p.into(),
    }
}

/// The fixed colour and marker of each policy in every chart.
fn policy_style(policy: &str) -> (RGBColor, Marker) {
    match policy {
        "dqn" => (PALETTE[0], Marker::Circle),
        "ga" => (PALETTE[1], Marker::Square),
        "nn" => (PALETTE[2], Marker::Triangle),
        "rw" => (PALETTE[8], Marker::Cross),
        "tour" => (PALETTE[4], Marker::Ring),
        _ => (PALETTE[3], Marker::Circle),
    }
}

const POLICIES: [&str; 5] = ["dqn", "ga", "nn", "rw", "tour"];

struct Ctx<'a> {
    o: &'a ReproduceOptions,
    plan: &'a Plan,
    mp: MultiProgress,
    steps: ProgressBar,
}

impl Ctx<'_> {
    fn step(&self, msg: impl Into<String>) {
        self.steps.inc(1);
        self.steps.set_message(msg.into());
    }

    fn log(&self, line: impl AsRef<str>) {
        if self.mp.is_hidden() {
            eprintln!("{}", line.as_ref());
        } else {
            let _ = self.mp.println(line.as_ref());
        }
    }

    fn eval_bar(&self, len: u64, prefix: &str) -> ProgressBar {
        let bar = self.mp.add(ProgressBar::new(len));
        bar.set_style(style(
            "  {prefix:<22} [{bar:30}] {pos}/{len} episodes {elapsed_precise}",
        ));
        bar.set_prefix(prefix.to_string());
        bar
    }
}

/// Evaluates `specs` on `dep` at `lambda` with the plan's episodes, with a progress bar.
fn evaluate_specs(
    ctx: &Ctx<'_>,
    dep: &Deployment,
    specs: &[PolicySpec],
    settings: &EvalSettings,
    prefix: &str,
) -> Result<Vec<PolicyResult>> {
    let bar = ctx.eval_bar(u64::from(settings.episodes) * specs.len() as u64, prefix);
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

/// Runs the training jobs, `plan.jobs` at a time, with one progress bar per running job.
fn train_all(ctx: &Ctx<'_>, jobs: &[Job], template: &TrainOptions) -> Result<Vec<TrainRecord>> {
    let plan = ctx.plan;
    let next = AtomicUsize::new(0);
    let done = AtomicBool::new(false);
    let active: Mutex<Vec<(ProgressBar, PathBuf, f32)>> = Mutex::new(Vec::new());
    let results: Mutex<Vec<Option<Result<TrainRecord>>>> =
        Mutex::new((0..jobs.len()).map(|_| None).collect());
    let finished = AtomicUsize::new(0);
    let overall = ctx
        .mp
        .add(ProgressBar::new(jobs.len() as u64 * plan.train_slots));
    overall.set_style(style(
        "  training {msg:<13} [{bar:30}] {percent:>3}% {elapsed_precise} eta {eta}",
    ));
    overall.set_message(format!("0/{} runs", jobs.len()));
    std::thread::scope(|s| {
        // The poller: progress of every running job from the tail of its metrics.csv.
        s.spawn(|| {
            while !done.load(Ordering::SeqCst) {
                let mut total = finished.load(Ordering::SeqCst) as u64 * plan.train_slots;
                if let Ok(a) = active.lock() {
                    for (bar, dir, lambda) in a.iter() {
                        if let Some(v) = last_metrics_row(&dir.join("metrics.csv")) {
                            let slot = v[1] as u64;
                            bar.set_position(slot.min(plan.train_slots));
                            total += slot.min(plan.train_slots);
                            bar.set_message(format!(
                                "λ={lambda:<5} ep {:>5} reward {:>8.1} age {:>6.2} power {:.4} mW eps {:.2}",
                                v[0], v[3], v[5], v[6], v[7]
                            ));
                        }
                    }
                }
                overall.set_position(total);
                std::thread::sleep(Duration::from_millis(300));
            }
        });
        let workers: Vec<_> = (0..plan.jobs)
            .map(|_| {
                s.spawn(|| loop {
                    let i = next.fetch_add(1, Ordering::SeqCst);
                    let Some(job) = jobs.get(i) else { break };
                    let r = train_one(ctx, job, template, &active);
                    finished.fetch_add(1, Ordering::SeqCst);
                    overall.set_message(format!(
                        "{}/{} runs",
                        finished.load(Ordering::SeqCst),
                        jobs.len()
                    ));
                    if let Ok(mut v) = results.lock() {
                        v[i] = Some(r);
                    }
                })
            })
            .collect();
        for w in workers {
            let _ = w.join();
        }
        done.store(true, Ordering::SeqCst);
    });
    overall.finish_and_clear();
    let mut out = Vec::new();
    for r in results
        .into_inner()
        .map_err(|_| anyhow::anyhow!("a training thread panicked"))?
    {
        match r {
            Some(r) => out.push(r?),
            None => bail!("a training job did not run"),
        }
    }
    Ok(out)
}

fn train_one(
    ctx: &Ctx<'_>,
    job: &Job,
    template: &TrainOptions,
    active: &Mutex<Vec<(ProgressBar, PathBuf, f32)>>,
) -> Result<TrainRecord> {
    let plan = ctx.plan;
    let name = run_name(job.uavs, job.devices, job.lambda);
    let record = |outcome: Option<RunOutcome>, reused: bool| {
        let stopped_by_cap = outcome.as_ref().is_some_and(|r| r.slots < plan.train_slots);
        TrainRecord {
            uavs: job.uavs,
            devices: job.devices,
            lambda: job.lambda,
            run_dir: job.run_dir.display().to_string(),
            reused,
            outcome,
            stopped_by_cap,
        }
    };
    if ctx.o.reuse && job.run_dir.join("best.ckpt").is_file() {
        ctx.log(format!("  reusing {}", job.run_dir.display()));
        return Ok(record(outcome_of_run_dir(&job.run_dir), true));
    }
    if job.run_dir.exists() {
        std::fs::remove_dir_all(&job.run_dir)
            .with_context(|| format!("cannot clear {}", job.run_dir.display()))?;
    }
    let bar = ctx.mp.add(ProgressBar::new(plan.train_slots));
    bar.set_style(style(
        "  {prefix:<16} [{bar:24}] {pos:>7}/{len} slots | {msg}",
    ));
    bar.set_prefix(name.clone());
    if let Ok(mut a) = active.lock() {
        a.push((bar.clone(), job.run_dir.clone(), job.lambda));
    }
    let opts = TrainOptions {
        scenario: job.scenario.clone(),
        lambda: job.lambda,
        out: job.run_dir.clone(),
        ..template.clone()
    };
    let r = training::run(&opts).with_context(|| format!("training {}", job.run_dir.display()));
    if let Ok(mut a) = active.lock() {
        a.retain(|(_, d, _)| d != &job.run_dir);
    }
    bar.finish_and_clear();
    let r = r?;
    ctx.log(format!(
        "  trained {name}: {} slots, {} episodes in {:.1} min; best held-out age + λ·power {}",
        r.slots,
        r.episodes,
        r.wall_s / 60.0,
        r.best_score.map_or("-".into(), |b| format!("{b:.3}"))
    ));
    Ok(record(Some(r), false))
}

/// What a finished run folder says about its training (from `metrics.csv` and `eval.csv`).
fn outcome_of_run_dir(dir: &Path) -> Option<RunOutcome> {
    let last = last_metrics_row(&dir.join("metrics.csv"))?;
    let evals = std::fs::read_to_string(dir.join("eval.csv")).ok()?;
    let best = evals
        .lines()
        .skip(1)
        .filter(|l| l.ends_with(",1"))
        .filter_map(|l| {
            let v: Vec<&str> = l.split(',').collect();
            Some((
                v.first()?.parse::<u64>().ok()?,
                v.get(7)?.parse::<f64>().ok()?,
            ))
        })
        .last();
    Some(RunOutcome {
        run_dir: dir.to_path_buf(),
        episodes: last[0] as u64 + 1,
        slots: last[1] as u64,
        learn_steps: last[2] as u64,
        wall_s: last[10],
        best_score: best.map(|b| b.1),
        best_slot: best.map(|b| b.0),
        last_eval: None,
    })
}

/// Runs `host-trainer reproduce`; returns the `results.json` document.
pub fn run(o: &ReproduceOptions) -> Result<Value> {
    let t_all = Instant::now();
    let mut times = Timings::default();
    let preset = "paper";
    let base_cfg = scenario::configure(preset, &Overrides::default())?;
    let plan = Plan::new(
        o.fidelity,
        (base_cfg.uavs, base_cfg.devices),
        o.jobs,
        o.variants,
    );
    if !plan.lambdas.contains(&plan.export_lambda) {
        bail!("the plan has no lambda = {} run", plan.export_lambda);
    }
    std::fs::create_dir_all(&o.out)
        .with_context(|| format!("cannot create report folder {}", o.out.display()))?;

    let expected = plan.expected_s();
    eprintln!(
        "reproduce ({} run): paper preset, seed {}, {} lambda x {} scenario variant(s) = {} DQN runs of {} slots, {} at a time; expect about {:.0} min on 2 cores (estimated at {:.0} training slots/s per core)",
        plan.fidelity.name(),
        o.seed,
        plan.lambdas.len(),
        plan.variants.len(),
        plan.runs(),
        plan.train_slots,
        plan.jobs,
        (expected / 60.0).ceil(),
        NOMINAL_SLOTS_PER_S
    );

    let mp = MultiProgress::new();
    if !std::io::IsTerminal::is_terminal(&std::io::stderr()) {
        mp.set_draw_target(ProgressDrawTarget::hidden());
    }
    let steps = mp.add(ProgressBar::new(8));
    steps.set_style(style(
        "{prefix:>10} step {pos}/{len} {wide_msg} {elapsed_precise}",
    ));
    steps.set_prefix("reproduce");
    steps.enable_steady_tick(Duration::from_millis(500));
    let ctx = Ctx {
        o,
        plan: &plan,
        mp,
        steps,
    };

    // 1. Scenarios.
    ctx.step("scenario: devices, size-constrained k-means");
    let t = Instant::now();
    let mut scenarios: Vec<(u8, u16, PathBuf, ScenarioFile)> = Vec::new();
    for &(u, k) in &plan.variants {
        let ov = Overrides {
            devices: Some(k),
            uavs: Some(u),
            ..Overrides::default()
        };
        let cfg = if (u, k) == plan.variants[0] {
            base_cfg
        } else {
            scenario::configure(preset, &ov)?
        };
        let file = scenario::generate(cfg, preset, o.seed, 8)?;
        let path = if (u, k) == plan.variants[0] {
            o.out.join("scenario.json")
        } else {
            o.out
                .join("scenarios")
                .join(format!("scenario_u{u}_k{k}.json"))
        };
        file.save(&path)?;
        scenarios.push((u, k, path, file));
    }
    let base = &scenarios[0].3;
    ctx.log(base.summary());
    times.scenario_s = t.elapsed().as_secs_f64();

    // 2. Baselines in paper mode at every lambda, for every variant.
    ctx.step("baselines RW, GA, NN, Tour in paper mode at every λ");
    let t = Instant::now();
    let baseline_specs = [
        PolicySpec::Rw,
        PolicySpec::Ga,
        PolicySpec::Nn,
        PolicySpec::Tour,
    ];
    let mut points: Vec<PointResult> = Vec::new();
    for (u, k, _, file) in &scenarios {
        for &lambda in &plan.lambdas {
            let settings = EvalSettings {
                episodes: plan.eval_episodes,
                lambda,
                mission_slots: None,
                seed: o.seed,
            };
            let baselines = evaluate_specs(
                &ctx,
                &file.deployment,
                &baseline_specs,
                &settings,
                &format!("baselines λ={lambda}"),
            )?;
            points.push(PointResult {
                uavs: *u,
                devices: *k,
                lambda,
                dqn: None,
                baselines,
            });
        }
    }
    times.baselines_s = t.elapsed().as_secs_f64();

    // 3. Training, one DQN per (variant, lambda).
    ctx.step(format!(
        "training {} DQN runs, {} at a time",
        plan.runs(),
        plan.jobs
    ));
    let t = Instant::now();
    let overrides_path = o.out.join("dqn_overrides.json");
    let dqn_config = if plan.dqn_overrides.is_empty() {
        None
    } else {
        write_atomic(
            &overrides_path,
            serde_json::to_string_pretty(&plan.dqn_overrides)?.as_bytes(),
        )?;
        Some(overrides_path.clone())
    };
    let template = TrainOptions {
        scenario: PathBuf::new(),
        lambda: 0.0,
        out: PathBuf::new(),
        budget: RunBudget {
            minutes: Some(plan.train_minutes_cap),
            episodes: None,
            slots: Some(plan.train_slots),
        },
        seed: Some(o.seed),
        hidden: plan.hidden.clone(),
        engine: None,
        device: None,
        dqn_config,
        resume: false,
        mission_slots: None,
        eval_every: plan.heldout_every,
        eval_episodes: plan.heldout_episodes,
        checkpoint_replay: false,
        quiet: true,
        command_line: o.command_line.clone(),
    };
    let mut jobs = Vec::new();
    for (u, k, path, _) in &scenarios {
        for &lambda in &plan.lambdas {
            jobs.push(Job {
                uavs: *u,
                devices: *k,
                lambda,
                scenario: path.clone(),
                run_dir: o.out.join("runs").join(run_name(*u, *k, lambda)),
            });
        }
    }
    let training = train_all(&ctx, &jobs, &template)?;
    times.training_s = t.elapsed().as_secs_f64();

    // 4. Each DQN on the baselines' episodes.
    ctx.step("evaluating each DQN on the baselines' episodes");
    let t = Instant::now();
    for (job, p) in jobs.iter().zip(points.iter_mut()) {
        let file = &scenarios
            .iter()
            .find(|s| s.0 == job.uavs && s.1 == job.devices)
            .context("scenario of a job")?
            .3;
        let settings = EvalSettings {
            episodes: plan.eval_episodes,
            lambda: job.lambda,
            mission_slots: None,
            seed: o.seed,
        };
        let mut r = evaluate_specs(
            &ctx,
            &file.deployment,
            &[PolicySpec::Dqn(job.run_dir.clone())],
            &settings,
            &format!("DQN {}", run_name(job.uavs, job.devices, job.lambda)),
        )?;
        p.dqn = r.pop();
    }
    times.dqn_eval_s = t.elapsed().as_secs_f64();
    let base_points: Vec<&PointResult> = points
        .iter()
        .filter(|p| (p.uavs, p.devices) == plan.variants[0])
        .collect();
    for p in &base_points {
        if let Some(d) = &p.dqn {
            ctx.log(format!(
                "  λ = {:>5}: DQN age {:.3} power {:.4} mW reward {:.1}",
                p.lambda, d.ergodic_age, d.ergodic_power_mw, d.reward_per_episode
            ));
        }
    }

    // 5. int8 export of the lambda = 25 policy.
    ctx.step(format!(
        "int8 export of the λ = {} policy",
        plan.export_lambda
    ));
    let t = Instant::now();
    let (u0, k0) = plan.variants[0];
    let export_run = o
        .out
        .join("runs")
        .join(run_name(u0, k0, plan.export_lambda));
    let blob_path = o
        .out
        .join(format!("policy_l{}.bin", lambda_tag(plan.export_lambda)));
    let exported: ExportOutcome = export::export(
        &export_run,
        &base.deployment,
        &blob_path,
        &ExportSettings {
            calib_episodes: plan.calib_episodes,
            calib_epsilon: export::DEFAULT_CALIB_EPSILON,
            eval_episodes: plan.agreement_episodes,
            lambda: plan.export_lambda,
            seed: o.seed,
            rust: false,
        },
    )?;
    let a = &exported.agreement;
    ctx.log(format!(
        "  int8 blob {} bytes; {:.2}% of {} decisions agree with float; age {:.3} vs {:.3}, power {:.4} vs {:.4} mW",
        exported.blob_len,
        100.0 * a.agreement,
        a.decisions,
        a.int8_age,
        a.float_age,
        a.int8_power_mw,
        a.float_power_mw
    ));
    times.export_s = t.elapsed().as_secs_f64();

    // 6. The int8 mission (as firmware-sim flies it), with the f32 blob and the baselines.
    ctx.step(format!(
        "recharge mission of the int8 policy, T = {} slots",
        plan.mission_slots
    ));
    let t = Instant::now();
    let mission_settings = EvalSettings {
        episodes: 1,
        lambda: plan.export_lambda,
        mission_slots: Some(plan.mission_slots),
        seed: o.seed,
    };
    let mission_specs = [
        PolicySpec::Blob(exported.blob_path.clone()),
        PolicySpec::Blob(exported.f32_blob_path.clone()),
        PolicySpec::Rw,
        PolicySpec::Ga,
        PolicySpec::Nn,
        PolicySpec::Tour,
    ];
    let mut mission_results = Vec::new();
    let bar = ctx.eval_bar(mission_specs.len() as u64, "missions");
    for spec in &mission_specs {
        let mut p = eval::make_policy(spec, &base.deployment, plan.export_lambda, o.seed)?;
        let mut r = eval::evaluate(
            &base.deployment,
            p.as_mut(),
            spec.name(),
            &mission_settings,
            || {},
        )?;
        r.policy = match spec {
            PolicySpec::Blob(p) if p == &exported.blob_path => "dqn-int8".into(),
            PolicySpec::Blob(_) => "dqn-f32".into(),
            s => s.name(),
        };
        mission_results.push(r);
        bar.inc(1);
    }
    bar.finish_and_clear();
    let mission = MissionResults {
        mission_slots: plan.mission_slots,
        lambda: plan.export_lambda,
        seed: o.seed,
        results: mission_results,
    };
    times.mission_s = t.elapsed().as_secs_f64();

    // 7. Figures.
    ctx.step("figures");
    let t = Instant::now();
    let traj = fig2(&ctx, base, &export_run)?;
    let slots_note = training_note(&plan, &training);
    fig3(&ctx, &base_points, &slots_note)?;
    fig4(&ctx, &points, &slots_note)?;
    let dqn_config = training::build_config(&TrainOptions {
        scenario: scenarios[0].2.clone(),
        ..template.clone()
    })?;
    learning_curves(&ctx, &jobs, &dqn_config, &slots_note)?;

    // 8. Report.
    ctx.step("results.md, results.json");
    let claims = claims(&plan, &points);
    times.report_s = t.elapsed().as_secs_f64();
    times.total_s = t_all.elapsed().as_secs_f64();
    let doc = json!({
        "command": "reproduce",
        "command_line": o.command_line,
        "version": env!("CARGO_PKG_VERSION"),
        "fidelity": plan.fidelity,
        "seed": o.seed,
        "plan": plan,
        "expected_s": expected,
        "scenarios": scenarios.iter().map(|(u, k, p, f)| json!({
            "uavs": u, "devices": k,
            "file": p.display().to_string(),
            "scenario_hash": format!("{:08x}", f.scenario_hash),
            "generator": f.generator,
            "config": f.deployment.config,
            "round_robin_age_bound": eval::rr_bound(&f.deployment),
        })).collect::<Vec<_>>(),
        "dqn_config": dqn_config,
        "training_budget": template.budget,
        "evaluation": {
            "mode": "paper",
            "episodes": plan.eval_episodes,
            "seed": o.seed,
            "episode_seeds": "derive_seed(seed, i), the same for every policy",
        },
        "training": training,
        "points": points,
        "export": exported,
        "mission": mission,
        "trajectories": traj,
        "claims": claims,
        "timings_s": times,
        "figures": FIGURES,
    });
    let md = results_md(
        o, &plan, &doc, &scenarios, &points, &training, &exported, &mission, &traj, &claims, &times,
    );
    write_atomic(&o.out.join("results.md"), md.as_bytes())?;
    write_atomic(
        &o.out.join("results.json"),
        serde_json::to_string_pretty(&doc)?.as_bytes(),
    )?;
    ctx.steps.finish_and_clear();
    Ok(doc)
}

/// The figure files of a report.
pub const FIGURES: [&str; 4] = [
    "fig2_trajectories.png",
    "fig3_vs_lambda.png",
    "fig4_region.png",
    "learning_curves.png",
];

fn fig2(ctx: &Ctx<'_>, base: &ScenarioFile, dqn_run: &Path) -> Result<Vec<TrajectoryStats>> {
    let dep = &base.deployment;
    let lambda = ctx.plan.export_lambda;
    let seed = derive_seed(ctx.o.seed, 0);
    let specs = [
        (PolicySpec::Nn, "NN"),
        (PolicySpec::Ga, "GA"),
        (PolicySpec::Dqn(dqn_run.to_path_buf()), "DQN"),
    ];
    let mut all_paths = Vec::new();
    let mut stats = Vec::new();
    for (spec, name) in &specs {
        let mut p = eval::make_policy(spec, dep, lambda, ctx.o.seed)?;
        let (paths, m) = record_episode(dep, p.as_mut(), lambda, seed)?;
        stats.push(TrajectoryStats {
            policy: name.to_string(),
            slots: m.slots,
            ergodic_age: m.ergodic_age(),
            ergodic_power_mw: m.ergodic_power_mw(),
            moves: paths.iter().map(|p| p.moves.len()).collect(),
            updates: m.updates,
        });
        all_paths.push(paths);
    }
    let letters = ["(a)", "(b)", "(c)"];
    let panels = specs
        .iter()
        .zip(&all_paths)
        .zip(&stats)
        .zip(letters)
        .map(|(((spec, paths), st), letter)| MapPanel {
            title: format!(
                "{letter} {}{}: {} slots, age {:.2}, power {:.4} mW",
                spec.1,
                if matches!(spec.0, PolicySpec::Dqn(_)) {
                    format!(" (λ = {lambda})")
                } else {
                    String::new()
                },
                st.slots,
                st.ergodic_age,
                st.ergodic_power_mw
            ),
            paths: paths.as_slice(),
            max_slot: None,
        })
        .collect();
    let c = &dep.config;
    let fig = TrajectoryFigure {
        title: Some(format!(
            "Fig. 2: UAV trajectories of one paper-mode episode (K = {}, U = {}, {} clusters; same start and random stream for all three)",
            c.devices, c.uavs, c.clusters
        )),
        panels,
        uav_labels: (0..usize::from(c.uavs))
            .map(|u| format!("UAV {u} path (from depot {})", u % usize::from(c.depots)))
            .collect(),
        notes: {
            let mut n = vec![
                format!("scenario {:08x}, seed {}", base.scenario_hash, ctx.o.seed),
                format!(
                    "{}x{} cells of {} m; slot tau = {} s",
                    c.grid_n,
                    c.grid_n,
                    c.cell_m,
                    c.cell_m / c.physics.speed_mps
                ),
                format!("episode seed derive_seed({}, 0)", ctx.o.seed),
                "the episode ends when a UAV must recharge".to_string(),
                String::new(),
                "moves per UAV / device updates:".to_string(),
            ];
            for s in &stats {
                n.push(format!("  {}: {:?} / {}", s.policy, s.moves, s.updates));
            }
            n
        },
    };
    plot::draw_trajectories(&ctx.o.out.join(FIGURES[0]), dep, &fig)?;
    Ok(stats)
}

fn metric(r: &PolicyResult, m: usize) -> f64 {
    match m {
        0 => r.reward_per_episode,
        1 => r.ergodic_age,
        _ => r.ergodic_power_mw,
    }
}

/// "N training slots" per run, or the range reached when the wall-clock cap stopped runs.
fn training_note(plan: &Plan, training: &[TrainRecord]) -> String {
    let slots: Vec<u64> = training
        .iter()
        .filter_map(|r| r.outcome.as_ref().map(|o| o.slots))
        .collect();
    let (lo, hi) = (
        slots.iter().copied().min().unwrap_or(0),
        slots.iter().copied().max().unwrap_or(0),
    );
    if slots.is_empty() || training.iter().all(|r| !r.stopped_by_cap) {
        format!("{} training slots", plan.train_slots)
    } else {
        format!(
            "{lo}..{hi} training slots (budget {}; the {}-min wall-clock cap stopped {} of {} runs)",
            plan.train_slots,
            plan.train_minutes_cap,
            training.iter().filter(|r| r.stopped_by_cap).count(),
            training.len()
        )
    }
}

fn fig3(ctx: &Ctx<'_>, points: &[&PointResult], slots_note: &str) -> Result<()> {
    let titles = [
        (
            "(a) Accumulated reward per episode",
            "reward per episode (eq. 12, summed over the slots)",
        ),
        ("(b) Ergodic age", "ergodic age Σ δ_k A_k (slots)"),
        ("(c) Ergodic power", "ergodic power (1/K) Σ P_k (mW)"),
    ];
    let panels = titles
        .iter()
        .enumerate()
        .map(|(m, (title, y))| ChartPanel {
            title: title.to_string(),
            x_desc: "λ (weight of power in the reward, slots/mW)".into(),
            y_desc: y.to_string(),
            series: POLICIES
                .iter()
                .map(|&pol| {
                    let (c, mk) = policy_style(pol);
                    let st = if pol == "dqn" {
                        SeriesStyle::line(c, mk)
                    } else {
                        SeriesStyle {
                            line: Line::Dashed,
                            width: 2,
                            ..SeriesStyle::line(c, mk)
                        }
                    };
                    Series::new(
                        display_name(pol),
                        st,
                        points
                            .iter()
                            .filter_map(|p| p.get(pol).map(|r| (f64::from(p.lambda), metric(r, m))))
                            .collect(),
                    )
                })
                .collect(),
            x_range: None,
            y_range: None,
            own_legend: false,
        })
        .collect();
    let plan = ctx.plan;
    let fig = ChartFigure {
        title: format!(
            "Fig. 3: reward, age and power vs λ (paper mode, U = {}, K = {})",
            plan.variants[0].0, plan.variants[0].1
        ),
        panels,
        columns: 3,
        panel_size: (760, 600),
        legend: POLICIES
            .iter()
            .map(|&p| {
                let (c, mk) = policy_style(p);
                let st = if p == "dqn" {
                    SeriesStyle::line(c, mk)
                } else {
                    SeriesStyle {
                        line: Line::Dashed,
                        width: 2,
                        ..SeriesStyle::line(c, mk)
                    }
                };
                (
                    match p {
                        "dqn" => "DQN (one run per λ)".to_string(),
                        "tour" => "Tour (uses λ)".to_string(),
                        p => display_name(p),
                    },
                    st,
                )
            })
            .collect(),
        footnote: Some(format!(
            "{} evaluation episodes per policy and λ, seed {}, common random numbers; DQN: one run per λ, {} each ({} run)",
            plan.eval_episodes,
            ctx.o.seed,
            slots_note,
            plan.fidelity.name()
        )),
    };
    plot::draw_charts(&ctx.o.out.join(FIGURES[1]), &fig)
}

/// The colour of scenario variant `v` in Fig. 4 (by its place in the plan).
fn variant_colour(plan: &Plan, v: (u8, u16)) -> RGBColor {
    let i = plan.variants.iter().position(|&x| x == v).unwrap_or(0);
    [PALETTE[0], PALETTE[1], PALETTE[2], PALETTE[3], PALETTE[4]][i % 5]
}

/// One region panel. `colour`: `None` colours by policy (one scenario), `Some` by scenario
/// variant (policies then differ by marker only).
fn region_panel(
    title: String,
    points: &[PointResult],
    variants: &[(u8, u16)],
    colour: Option<&dyn Fn((u8, u16)) -> RGBColor>,
) -> ChartPanel {
    let mut series = Vec::new();
    for &(u, k) in variants {
        let pts: Vec<&PointResult> = points
            .iter()
            .filter(|p| (p.uavs, p.devices) == (u, k))
            .collect();
        let pick = |pol: &str| colour.map_or_else(|| policy_style(pol).0, |f| f((u, k)));
        let dqn: Vec<(f64, f64, String)> = pts
            .iter()
            .filter_map(|p| {
                p.dqn
                    .as_ref()
                    .map(|r| (r.ergodic_power_mw, r.ergodic_age, format!("λ={}", p.lambda)))
            })
            .collect();
        series.push(Series {
            label: "DQN over λ".into(),
            style: SeriesStyle::line(pick("dqn"), Marker::Circle),
            points: dqn.iter().map(|d| (d.0, d.1)).collect(),
            annotations: dqn.iter().map(|d| d.2.clone()).collect(),
        });
        for pol in ["ga", "nn", "rw"] {
            // lambda does not change these baselines' behaviour: one point.
            if let Some(r) = pts.first().and_then(|p| p.get(pol)) {
                series.push(Series::new(
                    display_name(pol),
                    SeriesStyle::points(pick(pol), policy_style(pol).1),
                    vec![(r.ergodic_power_mw, r.ergodic_age)],
                ));
            }
        }
        series.push(Series::new(
            "Tour over λ",
            SeriesStyle {
                line: Line::Dashed,
                width: 2,
                ..SeriesStyle::line(pick("tour"), Marker::Ring)
            },
            pts.iter()
                .filter_map(|p| p.get("tour").map(|r| (r.ergodic_power_mw, r.ergodic_age)))
                .collect(),
        ));
    }
    ChartPanel {
        title,
        x_desc: "ergodic power (1/K) Σ P_k (mW)".into(),
        y_desc: "ergodic age Σ δ_k A_k (slots)".into(),
        series,
        x_range: None,
        y_range: None,
        own_legend: false,
    }
}

fn fig4(ctx: &Ctx<'_>, points: &[PointResult], slots_note: &str) -> Result<()> {
    let plan = ctx.plan;
    let (u0, k0) = plan.variants[0];
    let by_variant = |v: (u8, u16)| variant_colour(plan, v);
    let colour: Option<&dyn Fn((u8, u16)) -> RGBColor> = if plan.variants.len() > 1 {
        Some(&by_variant)
    } else {
        None
    };
    let mut panels = vec![region_panel(
        format!("(a) U = {u0}, K = {k0}: DQN over λ, baselines"),
        points,
        &plan.variants[..1],
        colour,
    )];
    if plan.variants.len() > 1 {
        let mut by_u: Vec<(u8, u16)> = plan
            .variants
            .iter()
            .copied()
            .filter(|v| v.1 == k0)
            .collect();
        by_u.sort_unstable();
        let mut by_k: Vec<(u8, u16)> = plan
            .variants
            .iter()
            .copied()
            .filter(|v| v.0 == u0)
            .collect();
        by_k.sort_unstable();
        panels.push(region_panel(
            format!(
                "(b) U ∈ {{{}}} at K = {k0}",
                by_u.iter()
                    .map(|v| v.0.to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
            points,
            &by_u,
            colour,
        ));
        panels.push(region_panel(
            format!(
                "(c) K ∈ {{{}}} at U = {u0}",
                by_k.iter()
                    .map(|v| v.1.to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
            points,
            &by_k,
            colour,
        ));
    }
    let n = panels.len();
    let mut legend: Vec<(String, SeriesStyle)> = Vec::new();
    for p in &panels {
        for s in &p.series {
            if !s.label.is_empty() && !legend.iter().any(|l| l.0 == s.label) {
                let mut st = s.style;
                if colour.is_some() {
                    // Marker and line tell the policy; the colour tells the scenario.
                    st.colour = RGBColor(70, 70, 70);
                }
                legend.push((s.label.clone(), st));
            }
        }
    }
    if colour.is_some() {
        for &v in &plan.variants {
            legend.push((
                format!("U = {}, K = {}", v.0, v.1),
                SeriesStyle {
                    colour: variant_colour(plan, v),
                    marker: Marker::None,
                    line: Line::Solid,
                    width: 8,
                },
            ));
        }
    }
    let fig = ChartFigure {
        title: "Fig. 4: achievable region of ergodic age and power (paper mode; lower left is better)"
            .into(),
        panels,
        columns: n,
        panel_size: if n == 1 { (1100, 800) } else { (900, 760) },
        legend,
        footnote: Some(format!(
            "DQN: one run per λ ∈ {{{}}}, {} each; GA, NN, RW do not depend on λ (one point each); Tour uses λ; {} evaluation episodes, seed {}",
            plan.lambdas.iter().map(|l| l.to_string()).collect::<Vec<_>>().join(", "),
            slots_note,
            plan.eval_episodes,
            ctx.o.seed
        )),
    };
    plot::draw_charts(&ctx.o.out.join(FIGURES[2]), &fig)
}

fn learning_curves(
    ctx: &Ctx<'_>,
    jobs: &[Job],
    cfg: &crate::dqn::DqnConfig,
    slots_note: &str,
) -> Result<()> {
    let (u0, k0) = ctx.plan.variants[0];
    let base_jobs: Vec<&Job> = jobs
        .iter()
        .filter(|j| (j.uavs, j.devices) == (u0, k0))
        .collect();
    let mut data = Vec::new();
    for j in &base_jobs {
        data.push((j.lambda, read_metrics(&j.run_dir.join("metrics.csv"))?));
    }
    let longest = data.iter().map(|d| d.1.len()).max().unwrap_or(0);
    let window = (longest / 40).clamp(1, 100);
    let titles = [
        ("(a) Reward per training episode", "reward per episode"),
        (
            "(b) Ergodic age per training episode",
            "ergodic age (slots)",
        ),
        (
            "(c) Ergodic power per training episode",
            "ergodic power (mW)",
        ),
    ];
    let panels = titles
        .iter()
        .enumerate()
        .map(|(m, (title, y))| ChartPanel {
            title: title.to_string(),
            x_desc: "training episode (ε-greedy actions)".into(),
            y_desc: y.to_string(),
            series: data
                .iter()
                .enumerate()
                .map(|(i, (lambda, rows))| {
                    let ys: Vec<f64> = rows.iter().map(|r| r[m + 1]).collect();
                    let sm = smooth(&ys, window);
                    Series::new(
                        format!("λ = {lambda}"),
                        SeriesStyle {
                            colour: PALETTE[i % PALETTE.len()],
                            marker: Marker::None,
                            line: Line::Solid,
                            width: 2,
                        },
                        rows.iter().zip(sm).map(|(r, s)| (r[0], s)).collect(),
                    )
                })
                .collect(),
            x_range: None,
            y_range: None,
            own_legend: false,
        })
        .collect();
    let fig = ChartFigure {
        title: format!(
            "Learning curves of the DQN runs (U = {u0}, K = {k0}){}",
            if window > 1 {
                format!(": moving average over {window} episodes")
            } else {
                String::new()
            }
        ),
        panels,
        columns: 3,
        panel_size: (760, 560),
        legend: data
            .iter()
            .enumerate()
            .map(|(i, (lambda, _))| {
                (
                    format!("λ = {lambda}"),
                    SeriesStyle {
                        colour: PALETTE[i % PALETTE.len()],
                        marker: Marker::None,
                        line: Line::Solid,
                        width: 3,
                    },
                )
            })
            .collect(),
        footnote: Some(format!(
            "from each run's metrics.csv; {slots_note}, seed {}; ε falls linearly from {} to {} over the first {} slots, learning starts at slot {}",
            ctx.o.seed,
            cfg.start_e,
            cfg.end_e,
            cfg.exploration_slots,
            cfg.learning_starts
        )),
    };
    plot::draw_charts(&ctx.o.out.join(FIGURES[3]), &fig)
}

fn rel(a: f64, b: f64) -> f64 {
    if b == 0.0 {
        0.0
    } else {
        (a - b) / b
    }
}

fn spread(v: &[f64]) -> f64 {
    let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let mean = v.iter().sum::<f64>() / v.len().max(1) as f64;
    if v.is_empty() || mean == 0.0 {
        0.0
    } else {
        (hi - lo) / mean.abs()
    }
}

/// The paper's qualitative claims against our numbers.
pub fn claims(plan: &Plan, points: &[PointResult]) -> Vec<Claim> {
    let base: Vec<&PointResult> = points
        .iter()
        .filter(|p| (p.uavs, p.devices) == plan.variants[0])
        .collect();
    let mut out = Vec::new();
    let vals = |pol: &str, m: usize| -> Vec<f64> {
        base.iter()
            .filter_map(|p| p.get(pol).map(|r| metric(r, m)))
            .collect()
    };

    // 1. DRL beats RW on reward at every lambda. The accumulated reward of an episode also
    // depends on its length (every slot adds a negative reward), so the per-slot reward is
    // reported beside it.
    let mut wins = 0;
    let mut wins_slot = 0;
    let mut ev = Vec::new();
    let per_slot = |r: &PolicyResult| r.reward_per_episode / r.episode_len.max(1.0);
    for p in &base {
        if let (Some(d), Some(r)) = (p.get("dqn"), p.get("rw")) {
            wins += usize::from(d.reward_per_episode > r.reward_per_episode);
            wins_slot += usize::from(per_slot(d) > per_slot(r));
            ev.push(format!(
                "λ={}: {:.1} vs {:.1}",
                p.lambda, d.reward_per_episode, r.reward_per_episode
            ));
        }
    }
    let mean_len = |pol: &str| {
        let v: Vec<f64> = base
            .iter()
            .filter_map(|p| p.get(pol).map(|r| r.episode_len))
            .collect();
        v.iter().sum::<f64>() / v.len().max(1) as f64
    };
    out.push(Claim {
        claim: "DRL has a higher accumulated reward than RW for every λ (Fig. 3a)".into(),
        verdict: if wins == base.len() && wins_slot == base.len() {
            "agrees".into()
        } else if wins > 0 {
            "partly".into()
        } else {
            "differs".into()
        },
        evidence: format!(
            "per episode, DQN above RW at {wins} of {} λ (DQN vs RW: {}); per slot, DQN above RW at {wins_slot} of {} λ (episodes: DQN {:.1} slots, RW {:.1} slots on average; a shorter episode accumulates less negative reward)",
            base.len(),
            ev.join("; "),
            base.len(),
            mean_len("dqn"),
            mean_len("rw")
        ),
    });

    // 2. Baselines' age and power do not depend on lambda; the DQN's do.
    let sp = |pol: &str| (spread(&vals(pol, 1)), spread(&vals(pol, 2)));
    let (ga, nn, rw, tour, dqn) = (sp("ga"), sp("nn"), sp("rw"), sp("tour"), sp("dqn"));
    let fixed = [ga, nn, rw].iter().all(|s| s.0 < 1e-9 && s.1 < 1e-9);
    let dqn_p = vals("dqn", 2);
    let dqn_a = vals("dqn", 1);
    let (p_first, p_last) = (
        dqn_p.first().copied().unwrap_or(f64::NAN),
        dqn_p.last().copied().unwrap_or(f64::NAN),
    );
    let (a_first, a_last) = (
        dqn_a.first().copied().unwrap_or(f64::NAN),
        dqn_a.last().copied().unwrap_or(f64::NAN),
    );
    let dqn_moves = dqn.0 > 0.05 || dqn.1 > 0.05;
    let steps_down = dqn_p.windows(2).filter(|w| w[1] < w[0]).count();
    let steps_up = dqn_a.windows(2).filter(|w| w[1] > w[0]).count();
    let trade = p_last < p_first && a_last >= a_first;
    out.push(Claim {
        claim: "Age and power of GA, NN and RW do not depend on λ; those of DRL do, trading age for power as λ grows (Fig. 3b, 3c)".into(),
        verdict: if fixed && dqn_moves && trade {
            "agrees".into()
        } else if fixed && dqn_moves {
            "partly".into()
        } else {
            "differs".into()
        },
        evidence: format!(
            "spread (max - min) / mean over λ of age / power: GA {:.1}% / {:.1}%, NN {:.1}% / {:.1}%, RW {:.1}% / {:.1}% (same behaviour, common random numbers); DQN {:.1}% / {:.1}%; DQN from λ={} to λ={}: age {:.3} → {:.3}, power {:.4} → {:.4} mW (power falls at {steps_down} and age rises at {steps_up} of the {} steps between neighbouring λ); Tour (uses λ, beyond the paper) {:.1}% / {:.1}%",
            100.0 * ga.0, 100.0 * ga.1, 100.0 * nn.0, 100.0 * nn.1, 100.0 * rw.0, 100.0 * rw.1,
            100.0 * dqn.0, 100.0 * dqn.1,
            plan.lambdas.first().copied().unwrap_or(0.0),
            plan.lambdas.last().copied().unwrap_or(0.0),
            a_first, a_last, p_first, p_last,
            dqn_p.len().saturating_sub(1),
            100.0 * tour.0, 100.0 * tour.1
        ),
    });

    // 3. GA-like age at small lambda, NN-like power at large lambda.
    let ga_age = vals("ga", 1).first().copied().unwrap_or(f64::NAN);
    let nn_power = vals("nn", 2).first().copied().unwrap_or(f64::NAN);
    let best_age_small = dqn_a.iter().take(2).copied().fold(f64::INFINITY, f64::min);
    let age_gap = rel(best_age_small, ga_age);
    let power_gap = rel(p_last, nn_power);
    let ok_age = age_gap <= 0.10;
    let ok_power = power_gap <= 0.25;
    out.push(Claim {
        claim: "DRL reaches GA-like age at small λ and NN-like power at large λ (Figs. 3, 4)".into(),
        verdict: match (ok_age, ok_power) {
            (true, true) => "agrees".into(),
            (true, false) | (false, true) => "partly".into(),
            _ => "differs".into(),
        },
        evidence: format!(
            "best DQN age at the two smallest λ {:.3} vs GA {:.3} ({:+.1}%; within 10% counts as GA-like); DQN power at λ={} {:.4} mW vs NN {:.4} mW ({:+.1}%; within 25% counts as NN-like)",
            best_age_small,
            ga_age,
            100.0 * age_gap,
            plan.lambdas.last().copied().unwrap_or(0.0),
            p_last,
            nn_power,
            100.0 * power_gap
        ),
    });

    // 4. More UAVs and fewer devices improve the region.
    if plan.variants.len() > 1 {
        let (u0, k0) = plan.variants[0];
        // A region summary per variant: the DQN's best age and best power over lambda.
        let summary = |u: u8, k: u16| -> Option<(f64, f64)> {
            let v: Vec<&PolicyResult> = points
                .iter()
                .filter(|p| (p.uavs, p.devices) == (u, k))
                .filter_map(|p| p.dqn.as_ref())
                .collect();
            if v.is_empty() {
                return None;
            }
            Some((
                v.iter()
                    .map(|r| r.ergodic_age)
                    .fold(f64::INFINITY, f64::min),
                v.iter()
                    .map(|r| r.ergodic_power_mw)
                    .fold(f64::INFINITY, f64::min),
            ))
        };
        let mut us: Vec<u8> = plan
            .variants
            .iter()
            .filter(|v| v.1 == k0)
            .map(|v| v.0)
            .collect();
        us.sort_unstable();
        let mut ks: Vec<u16> = plan
            .variants
            .iter()
            .filter(|v| v.0 == u0)
            .map(|v| v.1)
            .collect();
        ks.sort_unstable();
        let su: Vec<(u8, (f64, f64))> = us
            .iter()
            .filter_map(|&u| summary(u, k0).map(|s| (u, s)))
            .collect();
        let sk: Vec<(u16, (f64, f64))> = ks
            .iter()
            .filter_map(|&k| summary(u0, k).map(|s| (k, s)))
            .collect();
        let u_age_better = su.windows(2).all(|w| w[1].1 .0 <= w[0].1 .0);
        let u_pow_better = su.windows(2).all(|w| w[1].1 .1 <= w[0].1 .1);
        let k_age_better = sk.windows(2).all(|w| w[0].1 .0 <= w[1].1 .0);
        let k_pow_better = sk.windows(2).all(|w| w[0].1 .1 <= w[1].1 .1);
        let n_ok = [u_age_better, u_pow_better, k_age_better, k_pow_better]
            .iter()
            .filter(|b| **b)
            .count();
        out.push(Claim {
            claim: "More UAVs and fewer devices improve both age and power of the achievable region (Fig. 4)".into(),
            verdict: match n_ok {
                4 => "agrees".into(),
                0 => "differs".into(),
                _ => "partly".into(),
            },
            evidence: format!(
                "DQN best age / best power over λ: {}; {}. GA for reference (power is per device and slot, so more updates per device cost more of it): {}",
                su.iter()
                    .map(|(u, s)| format!("U={u}: {:.3} / {:.4} mW", s.0, s.1))
                    .collect::<Vec<_>>()
                    .join(", "),
                sk.iter()
                    .map(|(k, s)| format!("K={k}: {:.3} / {:.4} mW", s.0, s.1))
                    .collect::<Vec<_>>()
                    .join(", "),
                plan.variants
                    .iter()
                    .filter_map(|&(u, k)| {
                        points
                            .iter()
                            .find(|p| (p.uavs, p.devices) == (u, k))
                            .and_then(|p| p.get("ga"))
                            .map(|r| {
                                format!(
                                    "U={u} K={k}: {:.3} / {:.4} mW",
                                    r.ergodic_age, r.ergodic_power_mw
                                )
                            })
                    })
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        });
    } else {
        out.push(Claim {
            claim: "More UAVs and fewer devices improve both age and power of the achievable region (Fig. 4)".into(),
            verdict: "not run".into(),
            evidence: "the U and K variants run with --full".into(),
        });
    }

    // Beyond the paper: the DQN against the Tour baseline.
    let mut dominated_by_tour = 0;
    let mut beats_tour = 0;
    for p in &base {
        if let (Some(d), Some(t)) = (p.get("dqn"), p.get("tour")) {
            dominated_by_tour += usize::from(crate::sweep::dominates(t, d));
            beats_tour += usize::from(d.reward_per_episode > t.reward_per_episode);
        }
    }
    out.push(Claim {
        claim: "(beyond the paper) A learned policy is credible only against a strong hand-designed baseline: DQN vs Tour".into(),
        verdict: if beats_tour == base.len() {
            "agrees".into()
        } else if beats_tour > 0 {
            "partly".into()
        } else {
            "differs".into()
        },
        evidence: format!(
            "DQN reward above Tour's at {beats_tour} of {} λ; Tour dominates the DQN (age and power both no worse) at {dominated_by_tour} of {} λ",
            base.len(),
            base.len()
        ),
    });
    out
}

fn fmt_row(label: &str, r: &PolicyResult) -> String {
    format!(
        "| {label} | {:.3} | {:.4} | {:.2} | {:.1} | {:.3} |\n",
        r.ergodic_age,
        r.ergodic_power_mw,
        r.reward_per_episode,
        r.episode_len,
        r.energy_per_update_kj
    )
}

#[allow(clippy::too_many_arguments)]
fn results_md(
    o: &ReproduceOptions,
    plan: &Plan,
    doc: &Value,
    scenarios: &[(u8, u16, PathBuf, ScenarioFile)],
    points: &[PointResult],
    training: &[TrainRecord],
    ex: &ExportOutcome,
    mission: &MissionResults,
    traj: &[TrajectoryStats],
    claims: &[Claim],
    t: &Timings,
) -> String {
    let base = &scenarios[0].3;
    let c = &base.deployment.config;
    let mut s = String::new();
    s.push_str("# Reproduction of Eldeeb et al., \"Multi-UAV Path Learning for Age and Power Optimization in IoT with UAV Battery Recharge\"\n\n");
    s.push_str(&format!(
        "Generated by `{}` ({} run, host-trainer {}). Seed {} for the scenario, every training run and the evaluation episodes. Total wall time {:.1} min (estimated up front: {:.0} min); {} training runs, {} at a time.\n\n",
        o.command_line.join(" "),
        plan.fidelity.name(),
        env!("CARGO_PKG_VERSION"),
        o.seed,
        t.total_s / 60.0,
        (doc["expected_s"].as_f64().unwrap_or(0.0) / 60.0).ceil(),
        plan.runs(),
        plan.jobs
    ));
    s.push_str("## Scenario\n\n");
    s.push_str(&format!(
        "`paper` preset (Table I): {}x{} cells of {} m, K = {} devices, U = {} UAVs, C = {}, L = {} clusters, {} depots, A_max = {}; scenario hash `{:08x}` (`scenario.json`), clustering cost {:.0} m². Round-robin age bound (L/U + 1)/2 = {:.3}.\n\n",
        c.grid_n, c.grid_n, c.cell_m, c.devices, c.uavs, c.cluster_capacity, c.clusters, c.depots,
        c.age_max, base.scenario_hash, base.generator.clustering_cost_m2, eval::rr_bound(&base.deployment)
    ));
    if scenarios.len() > 1 {
        s.push_str(
            "Variants (`scenarios/`):\n\n| U | K | L | hash | RR bound |\n|---|---|---|---|---|\n",
        );
        for (u, k, _, f) in scenarios {
            s.push_str(&format!(
                "| {u} | {k} | {} | `{:08x}` | {:.3} |\n",
                f.deployment.config.clusters,
                f.scenario_hash,
                eval::rr_bound(&f.deployment)
            ));
        }
        s.push('\n');
    }
    s.push_str(&format!(
        "Evaluation: paper mode (episodes start at the depots with full batteries and end when a UAV must recharge), {} episodes per policy and λ; episode i uses `derive_seed({}, i)` for every policy (common random numbers).\n\n",
        plan.eval_episodes, o.seed
    ));

    // Baselines.
    let base_points: Vec<&PointResult> = points
        .iter()
        .filter(|p| (p.uavs, p.devices) == plan.variants[0])
        .collect();
    let at = |l: f32| base_points.iter().find(|p| p.lambda == l).copied();
    if let Some(p) = at(plan.export_lambda) {
        s.push_str(&format!(
            "## Baselines and DQN at λ = {}\n\n| policy | ergodic age (slots) | power (mW) | reward/episode | ep. length (slots) | kJ/update |\n|---|---|---|---|---|---|\n",
            plan.export_lambda
        ));
        for pol in ["rw", "ga", "nn", "tour", "dqn"] {
            if let Some(r) = p.get(pol) {
                s.push_str(&fmt_row(&display_name(pol), r));
            }
        }
        s.push('\n');
    }

    // Per lambda.
    s.push_str("## DQN and baselines per λ (Fig. 3)\n\nErgodic age (slots) / ergodic power (mW) / reward per episode:\n\n| λ | DQN | GA | NN | RW | Tour |\n|---|---|---|---|---|---|\n");
    for p in &base_points {
        s.push_str(&format!("| {} |", p.lambda));
        for pol in POLICIES {
            match p.get(pol) {
                Some(r) => s.push_str(&format!(
                    " {:.3} / {:.4} / {:.1} |",
                    r.ergodic_age, r.ergodic_power_mw, r.reward_per_episode
                )),
                None => s.push_str(" - |"),
            }
        }
        s.push('\n');
    }
    s.push('\n');
    if scenarios.len() > 1 {
        s.push_str("### Variants (Fig. 4)\n\nDQN ergodic age / power (mW) per λ; GA and NN (λ-independent):\n\n| U | K | λ | DQN | GA | NN | Tour |\n|---|---|---|---|---|---|---|\n");
        for p in points {
            let f = |pol: &str| {
                p.get(pol).map_or("-".to_string(), |r| {
                    format!("{:.3} / {:.4}", r.ergodic_age, r.ergodic_power_mw)
                })
            };
            s.push_str(&format!(
                "| {} | {} | {} | {} | {} | {} | {} |\n",
                p.uavs,
                p.devices,
                p.lambda,
                f("dqn"),
                f("ga"),
                f("nn"),
                f("tour")
            ));
        }
        s.push('\n');
    }

    // Training.
    s.push_str(&format!(
        "## Training\n\nOne DQN per λ with the `host-trainer train` defaults (native engine, Double DQN, Adam; hidden widths {}, the paper's are [64,128,256,128,128]), budget {} slots per run (safety cap {} min), held-out greedy evaluation every {} slots over {} episodes selects `best.ckpt` (score age + λ·power); the DQN rows above evaluate `best.ckpt`.{}\n\n| run | slots | episodes | learn steps | wall (min) | best held-out score | at slot |\n|---|---|---|---|---|---|---|\n",
        doc["dqn_config"]["hidden"],
        plan.train_slots,
        plan.train_minutes_cap,
        plan.heldout_every,
        plan.heldout_episodes,
        if plan.dqn_overrides.is_empty() {
            String::new()
        } else {
            format!(" Overrides of the defaults for this budget (`dqn_overrides.json`): `{}`.", Value::Object(plan.dqn_overrides.clone()))
        }
    ));
    for r in training {
        let name = run_name(r.uavs, r.devices, r.lambda);
        match &r.outcome {
            Some(x) => s.push_str(&format!(
                "| `runs/{name}` | {}{}{} | {} | {} | {:.2} | {} | {} |\n",
                x.slots,
                if r.stopped_by_cap { " (cap)" } else { "" },
                if r.reused { " (reused)" } else { "" },
                x.episodes,
                x.learn_steps,
                x.wall_s / 60.0,
                x.best_score.map_or("-".into(), |b| format!("{b:.4}")),
                x.best_slot.map_or("-".into(), |b| b.to_string())
            )),
            None => s.push_str(&format!("| `runs/{name}` | ? | | | | | |\n")),
        }
    }
    s.push('\n');

    // int8.
    let a = &ex.agreement;
    s.push_str(&format!(
        "## int8 vs float (λ = {} policy)\n\n`{}`: {} bytes ({} parameters, {:.3} bytes/parameter), calibrated on {} observations of {} episodes (float policy, random legal action w.p. {}); agreement over {} paper episodes (seeds `derive_seed({}, i)`).\n\n| network | ergodic age (slots) | power (mW) |\n|---|---|---|\n| DQN float | {:.4} | {:.5} |\n| DQN int8 | {:.4} | {:.5} |\n\nint8 picks the float network's action in {:.2}% of {} decisions; age {:+.2}%, power {:+.2}%. On held-out perturbed trajectories (random legal action w.p. {}): {:.2}% of {} decisions.\n\n",
        plan.export_lambda,
        ex.blob_path.file_name().and_then(|f| f.to_str()).unwrap_or(""),
        ex.blob_len,
        ex.params,
        ex.blob_len as f64 / ex.params.max(1) as f64,
        ex.report.calibration_len,
        plan.calib_episodes,
        export::DEFAULT_CALIB_EPSILON,
        plan.agreement_episodes,
        o.seed,
        a.float_age,
        a.float_power_mw,
        a.int8_age,
        a.int8_power_mw,
        100.0 * a.agreement,
        a.decisions,
        100.0 * a.rel_delta_age,
        100.0 * a.rel_delta_power,
        export::PERTURBED_EPSILON,
        100.0 * a.perturbed_agreement,
        a.perturbed_decisions
    ));

    // Mission.
    s.push_str(&format!(
        "## Recharge mission of the int8 policy (firmware-sim equivalent)\n\nMission mode, T = {} slots, λ = {}, seed `derive_seed({}, 0)`: UAVs that run low are flown home by the shield, recharge and take off again; ages carry over. The int8 row is what `firmware-sim run --model {} --mission-slots {} --lambda {} --seed {}` reports (same world, policy and loop).\n\n| policy | ergodic age (slots) | power (mW) | reward/mission | slots | kJ/update | recharges per UAV |\n|---|---|---|---|---|---|---|\n",
        mission.mission_slots,
        mission.lambda,
        mission.seed,
        ex.blob_path.file_name().and_then(|f| f.to_str()).unwrap_or(""),
        mission.mission_slots,
        mission.lambda,
        mission.seed
    ));
    for r in &mission.results {
        let name = match r.policy.as_str() {
            "dqn-int8" => "DQN int8 (flight controller)".to_string(),
            "dqn-f32" => "DQN f32 blob".to_string(),
            p => display_name(p),
        };
        s.push_str(&format!(
            "| {name} | {:.3} | {:.4} | {:.1} | {} | {:.3} | {:?} |\n",
            r.ergodic_age,
            r.ergodic_power_mw,
            r.reward_per_episode,
            r.slots,
            r.energy_per_update_kj,
            r.recharges
        ));
    }
    s.push('\n');

    // Claims.
    s.push_str("## The paper's claims, checked\n\n| claim | ours | numbers |\n|---|---|---|\n");
    for c in claims {
        s.push_str(&format!(
            "| {} | **{}** | {} |\n",
            c.claim, c.verdict, c.evidence
        ));
    }
    s.push('\n');

    // Figures.
    s.push_str("## Figures\n\n");
    let captions = [
        format!(
            "Fig. 2: trajectories of NN, GA and the DQN (λ = {}) in one paper-mode episode. Episode lengths: {}.",
            plan.export_lambda,
            traj.iter().map(|t| format!("{} {} slots", t.policy, t.slots)).collect::<Vec<_>>().join(", ")
        ),
        "Fig. 3: accumulated reward, ergodic age and ergodic power vs λ.".to_string(),
        "Fig. 4: achievable region of age and power; the DQN over λ as a line, baselines as points.".to_string(),
        "Learning curves: reward, age and power per training episode (moving average).".to_string(),
    ];
    for (f, cap) in FIGURES.iter().zip(captions) {
        s.push_str(&format!("{cap}\n\n![{f}]({f})\n\n"));
    }

    // Times.
    s.push_str(&format!(
        "## Wall times\n\n| step | s |\n|---|---|\n| scenario | {:.1} |\n| baselines | {:.1} |\n| training ({} runs, {} at a time) | {:.1} |\n| DQN evaluation | {:.1} |\n| int8 export + agreement | {:.1} |\n| missions | {:.1} |\n| figures + report | {:.1} |\n| **total** | **{:.1}** |\n\n",
        t.scenario_s, t.baselines_s, plan.runs(), plan.jobs, t.training_s, t.dqn_eval_s, t.export_s, t.mission_s, t.report_s, t.total_s
    ));

    // Configurations.
    s.push_str("## Configurations\n\n<details><summary>Scenario configuration (scenario.json)</summary>\n\n```json\n");
    s.push_str(&serde_json::to_string_pretty(&c).unwrap_or_default());
    s.push_str("\n```\n\n</details>\n\n<details><summary>DQN configuration of every run</summary>\n\n```json\n");
    s.push_str(&serde_json::to_string_pretty(&doc["dqn_config"]).unwrap_or_default());
    s.push_str("\n```\n\n</details>\n\n<details><summary>Plan</summary>\n\n```json\n");
    s.push_str(&serde_json::to_string_pretty(&doc["plan"]).unwrap_or_default());
    s.push_str("\n```\n\n</details>\n\nEverything above is also in `results.json`.\n");
    s
}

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

mod claims;
mod figures;
mod report;
mod runs;

pub use claims::claims;
pub use figures::FIGURES;
use figures::*;
use report::*;
pub use report::{EvaluationProtocol, Report, ScenarioEntry};
use runs::*;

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

const POLICIES: [&str; 5] = ["dqn", "ga", "nn", "rw", "tour"];

struct Ctx<'a> {
    o: &'a ReproduceOptions,
    plan: &'a Plan,
    mp: MultiProgress,
    steps: ProgressBar,
}

impl<'a> Ctx<'a> {
    /// The context of a run: the step display (hidden when stderr is not a terminal).
    fn new(o: &'a ReproduceOptions, plan: &'a Plan) -> Self {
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
        Ctx { o, plan, mp, steps }
    }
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

/// Runs `host-trainer reproduce`; returns the `results.json` document.
pub fn run(o: &ReproduceOptions) -> Result<Value> {
    let t_all = Instant::now();
    let mut times = Timings::default();
    let preset = "paper";
    let base_cfg = scenario::configure(preset, &Overrides::default())?;
    let plan = plan_of(o, &base_cfg)?;

    let expected = announce(o, &plan);

    let ctx = Ctx::new(o, &plan);

    // 1. Scenarios.
    ctx.step("scenario: devices, size-constrained k-means");
    let t = Instant::now();
    let scenarios = make_scenarios(&ctx, preset, base_cfg)?;
    let base = &scenarios[0].3;
    ctx.log(base.summary());
    times.scenario_s = t.elapsed().as_secs_f64();

    // 2. Baselines in paper mode at every lambda, for every variant.
    ctx.step("baselines RW, GA, NN, Tour in paper mode at every λ");
    let t = Instant::now();
    let mut points = baseline_points(&ctx, &scenarios)?;
    times.baselines_s = t.elapsed().as_secs_f64();

    // 3. Training, one DQN per (variant, lambda).
    ctx.step(format!(
        "training {} DQN runs, {} at a time",
        plan.runs(),
        plan.jobs
    ));
    let t = Instant::now();
    let template = train_template(o, &plan)?;
    let jobs = training_jobs(o, &plan, &scenarios);
    let training = train_all(&ctx, &jobs, &template)?;
    times.training_s = t.elapsed().as_secs_f64();

    // 4. Each DQN on the baselines' episodes.
    ctx.step("evaluating each DQN on the baselines' episodes");
    let t = Instant::now();
    evaluate_dqns(&ctx, &jobs, &scenarios, &mut points)?;
    times.dqn_eval_s = t.elapsed().as_secs_f64();
    let base_points: Vec<&PointResult> = points
        .iter()
        .filter(|p| (p.uavs, p.devices) == plan.variants[0])
        .collect();

    // 5. int8 export of the lambda = 25 policy.
    ctx.step(format!(
        "int8 export of the λ = {} policy",
        plan.export_lambda
    ));
    let t = Instant::now();
    let (export_run, exported) = export_policy(&ctx, base)?;
    times.export_s = t.elapsed().as_secs_f64();

    // 6. The int8 mission (as firmware-sim flies it), with the f32 blob and the baselines.
    ctx.step(format!(
        "recharge mission of the int8 policy, T = {} slots",
        plan.mission_slots
    ));
    let t = Instant::now();
    let mission = missions(&ctx, base, &exported)?;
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
    let report = Report {
        command: "reproduce",
        command_line: &o.command_line,
        version: env!("CARGO_PKG_VERSION"),
        fidelity: plan.fidelity,
        seed: o.seed,
        plan: &plan,
        expected_s: expected,
        scenarios: scenarios.iter().map(ScenarioEntry::of).collect(),
        dqn_config: &dqn_config,
        training_budget: template.budget,
        evaluation: EvaluationProtocol {
            mode: "paper",
            episodes: plan.eval_episodes,
            seed: o.seed,
            episode_seeds: "derive_seed(seed, i), the same for every policy",
        },
        training: &training,
        points: &points,
        export: &exported,
        mission: &mission,
        trajectories: &traj,
        claims: &claims,
        timings_s: &times,
        figures: FIGURES,
    };
    // Through a JSON value, whose objects keep their keys sorted (the file's layout).
    let doc = serde_json::to_value(&report)?;
    let md = results_md(&report);
    write_atomic(&o.out.join("results.md"), md.as_bytes())?;
    write_atomic(
        &o.out.join("results.json"),
        serde_json::to_string_pretty(&doc)?.as_bytes(),
    )?;
    ctx.steps.finish_and_clear();
    Ok(doc)
}

/// The plan of a run, checked, with the report folder made.
fn plan_of(o: &ReproduceOptions, base_cfg: &policy_core::ScenarioConfig) -> Result<Plan> {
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
    Ok(plan)
}

/// Prints the plan and its expected time (s), before anything runs; returns that time.
fn announce(o: &ReproduceOptions, plan: &Plan) -> f64 {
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
    expected
}

/// Step 1: the base scenario and its variants, saved in the report folder.
fn make_scenarios(
    ctx: &Ctx<'_>,
    preset: &str,
    base_cfg: policy_core::ScenarioConfig,
) -> Result<Vec<(u8, u16, PathBuf, ScenarioFile)>> {
    let (o, plan) = (ctx.o, ctx.plan);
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
    Ok(scenarios)
}

/// Step 2: RW, GA, NN and Tour in paper mode at every lambda, for every variant; one point
/// each, its DQN still to come.
fn baseline_points(
    ctx: &Ctx<'_>,
    scenarios: &[(u8, u16, PathBuf, ScenarioFile)],
) -> Result<Vec<PointResult>> {
    let (o, plan) = (ctx.o, ctx.plan);
    let baseline_specs = [
        PolicySpec::Rw,
        PolicySpec::Ga,
        PolicySpec::Nn,
        PolicySpec::Tour,
    ];
    let mut points: Vec<PointResult> = Vec::new();
    for (u, k, _, file) in scenarios {
        for &lambda in &plan.lambdas {
            let settings = EvalSettings {
                episodes: plan.eval_episodes,
                lambda,
                mission_slots: None,
                seed: o.seed,
            };
            let baselines = evaluate_specs(
                ctx,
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
    Ok(points)
}

/// Step 3's run settings, common to every run (the plan's DQN overrides go to a file the runs
/// read).
fn train_template(o: &ReproduceOptions, plan: &Plan) -> Result<TrainOptions> {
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
    Ok(TrainOptions {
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
    })
}

/// Step 3's runs: one per (variant, lambda), in the points' order.
fn training_jobs(
    o: &ReproduceOptions,
    plan: &Plan,
    scenarios: &[(u8, u16, PathBuf, ScenarioFile)],
) -> Vec<Job> {
    let mut jobs = Vec::new();
    for (u, k, path, _) in scenarios {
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
    jobs
}

/// Step 4: each run's `best.ckpt` on the baselines' episodes, into its point.
fn evaluate_dqns(
    ctx: &Ctx<'_>,
    jobs: &[Job],
    scenarios: &[(u8, u16, PathBuf, ScenarioFile)],
    points: &mut [PointResult],
) -> Result<()> {
    let (o, plan) = (ctx.o, ctx.plan);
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
            ctx,
            &file.deployment,
            &[PolicySpec::Dqn(job.run_dir.clone())],
            &settings,
            &format!("DQN {}", run_name(job.uavs, job.devices, job.lambda)),
        )?;
        p.dqn = r.pop();
    }
    for p in points
        .iter()
        .filter(|p| (p.uavs, p.devices) == plan.variants[0])
    {
        if let Some(d) = &p.dqn {
            ctx.log(format!(
                "  λ = {:>5}: DQN age {:.3} power {:.4} mW reward {:.1}",
                p.lambda, d.ergodic_age, d.ergodic_power_mw, d.reward_per_episode
            ));
        }
    }
    Ok(())
}

/// Step 5: the int8 export of the export lambda's policy; its run folder and the outcome.
fn export_policy(ctx: &Ctx<'_>, base: &ScenarioFile) -> Result<(PathBuf, ExportOutcome)> {
    let (o, plan) = (ctx.o, ctx.plan);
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
    Ok((export_run, exported))
}

/// Step 6: one recharge mission of the int8 blob (as `firmware-sim run --model` flies it), of
/// the f32 blob and of each baseline.
fn missions(
    ctx: &Ctx<'_>,
    base: &ScenarioFile,
    exported: &ExportOutcome,
) -> Result<MissionResults> {
    let (o, plan) = (ctx.o, ctx.plan);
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
    Ok(MissionResults {
        mission_slots: plan.mission_slots,
        lambda: plan.export_lambda,
        seed: o.seed,
        results: mission_results,
    })
}

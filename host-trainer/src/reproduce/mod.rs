//! `host-trainer reproduce`: the paper's results in one command.
//!
//! On the `paper` preset (Table I), for deployments `d = 0..N` (scenario generator seeds
//! `seed + d`): the scenarios; the baselines RW, GA, NN, Tour and the rollout reference
//! evaluated at every `lambda` on randomised test episodes; one DQN trained per deployment and
//! `lambda` ([`crate::experiment`]'s runner, the one `sweep` uses, two runs at a time on two
//! cores); each DQN evaluated on the same test episodes as the baselines; every point pooled
//! over the deployments with 95 % intervals and paired verdicts; per deployment a flight
//! policy trained on recharge missions at `lambda = 25`, quantised to an integer model blob
//! ([`crate::export::export`], 16x8 by default); recharge missions of those blobs exactly as
//! `firmware-sim run --model` flies them, beside the paper-trained policy and the baselines,
//! pooled over the deployments; then the figures (trajectories, metrics vs `lambda` and the achievable
//! region with error bars, learning curves), `results.md` and `results.json`.
//!
//! Fidelities: the default (6 `lambda` x 3 deployments, 300 000 training slots each, and per
//! deployment a flight policy trained on recharge missions for 1 200 000 slots),
//! `--quick` (3 `lambda` x 2 deployments, 60 000 slots, fewer episodes: the same outputs at
//! lower fidelity) and `--full` (the default plus the U ∈ {1, 2, 3} and K ∈ {50, 100}
//! scenario variants of Fig. 4).
//!
//! Seeds: training episodes, the validation episodes that pick `best.ckpt` and the test
//! episodes of every reported figure come from three disjoint streams
//! ([`host_common::seeds`]); the training and validation streams of every run take `--seed`,
//! the test stream takes `--seed` too, and episode `i` of the test stream starts every policy
//! from the same state (common random numbers).

use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use policy_core::policy::{step_slot, Policy};
use policy_core::{Deployment, EpisodeMode, Metrics, Starts, World};
use serde::Serialize;
use serde_json::{json, Value};

use crate::eval::{self, EvalSettings, PolicySpec};
use crate::experiment::{
    self, run_name, Existing, Job, JobSettings, PointResult, Runner, Scenario, TrainRecord,
};
use crate::export::{self, ExportOutcome, ExportSettings};
use crate::scenario::{self, Overrides, ScenarioFile};
use crate::training::{self, RunBudget, TrainOptions};
use host_common::fsio::write_atomic;
use host_common::plot::{
    self, ChartFigure, ChartPanel, Line, MapPanel, Marker, RGBColor, Series, SeriesStyle,
    TrajectoryFigure, UavPath, PALETTE,
};
use host_common::result::{Comparison, PolicyResult};
use host_common::seeds::Stream;

mod claims;
mod figures;
pub mod pretrained;
mod report;

pub use claims::claims;
pub use figures::FIGURES;
use figures::*;
use report::*;
pub use report::{EvaluationProtocol, Report, ScenarioEntry};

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
    /// `--quick`: a first look in a few minutes (3 `lambda` x 2 deployments).
    Quick,
    /// The default: every `lambda` of the paper, 300 000 slots per paper-mode run.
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

    /// The fidelity [`Fidelity::name`] names.
    pub fn from_name(s: &str) -> Option<Fidelity> {
        [
            Fidelity::Test,
            Fidelity::Quick,
            Fidelity::Default,
            Fidelity::Full,
        ]
        .into_iter()
        .find(|f| f.name() == s)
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
    /// Keep finished training runs already in the report folder (and resume unfinished ones)
    /// instead of retraining.
    pub reuse: bool,
    /// Deployments (`None`: the fidelity's).
    pub deployments: Option<u32>,
    /// Where training, validation and test episodes start.
    pub starts: Starts,
    /// Add the U and K scenario variants of Fig. 4 (always with [`Fidelity::Full`]; with
    /// [`Fidelity::Test`] it tests that path).
    pub variants: bool,
    /// The command line, for the report.
    pub command_line: Vec<String>,
    /// Where the training runs: here, or as Slurm array tasks.
    pub executor: crate::slurm::Executor,
    /// No training: the policies of this folder ([`pretrained`]), trained by a reproduction of
    /// the same plan.
    pub pretrained: Option<PathBuf>,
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
    /// Mission length of the recharge missions (slots).
    pub mission_slots: u32,
    /// The flight policies (exported, and flown in the recharge missions) train on recharge
    /// missions of this many slots, one per deployment of the base variant at
    /// `export_lambda`, beside the paper-trained runs of the figures (`None`: fly the
    /// paper-trained policy).
    pub flight_mission_slots: Option<u32>,
    /// Training slots of each flight policy: four times the paper-trained runs' at the
    /// default fidelity (1 200 000, twice the trainer's default budget: its objective is below
    /// the 600 000-slot policy's and Tour's on every deployment, docs/TRAINING.md), twice with
    /// the test fidelity, the same with `--quick`.
    pub flight_train_slots: u64,
    /// DQN settings that replace the trainer's defaults in the flight runs
    /// (`dqn_overrides_flight.json`).
    pub flight_dqn_overrides: serde_json::Map<String, Value>,
    /// Calibration episodes of the integer export.
    pub calib_episodes: u32,
    /// Episodes of the integer-vs-float agreement check.
    pub agreement_episodes: u32,
    /// Recharge missions of the agreement check (at most 5, from `missions`).
    pub agreement_missions: u32,
    /// Integer scheme of the exported blob.
    pub scheme: crate::quant::Scheme,
    /// Hidden widths (`None`: the trainer's default, the paper's).
    pub hidden: Option<Vec<usize>>,
    /// DQN settings that replace the trainer's defaults (written to `dqn_overrides.json`).
    pub dqn_overrides: serde_json::Map<String, Value>,
    /// Scenario variants `(U, K)`; the first is the preset's own.
    pub variants: Vec<(u8, u16)>,
    /// Deployments per variant (generator seeds `seed..seed+N-1`).
    pub deployments: u32,
    /// Recharge missions per policy (test episodes of `mission_slots` slots).
    pub missions: u32,
    /// Where every episode starts.
    pub starts: Starts,
    /// Training runs at a time.
    pub jobs: usize,
}

impl Plan {
    /// The plan of a fidelity for the base scenario `(U, K)`.
    /// With `variants` (implied by [`Fidelity::Full`]) also the U ∈ {1, 2, 3} and K ∈ {50, 100}
    /// scenario variants.
    pub fn new(f: Fidelity, base: (u8, u16), jobs: Option<usize>, with_variants: bool) -> Plan {
        Self::with_deployments(f, base, jobs, with_variants, None)
    }

    /// [`Plan::new`] with `deployments` instead of the fidelity's (2 for test and quick runs,
    /// 3 otherwise).
    pub fn with_deployments(
        f: Fidelity,
        base: (u8, u16),
        jobs: Option<usize>,
        with_variants: bool,
        deployments: Option<u32>,
    ) -> Plan {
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
                vec![0.0, 25.0, 100.0],
                60_000,
                10.0,
                50,
                10_000,
                20,
                2_000,
                20,
                50,
                None,
            ),
            Fidelity::Default | Fidelity::Full => (
                paper_lambdas,
                300_000,
                30.0,
                200,
                20_000,
                50,
                2_000,
                50,
                200,
                None,
            ),
        };
        let over = budget_overrides(f, slots);
        // Four times the paper-trained runs' budget (1 200 000 slots at the default fidelity,
        // twice the trainer's default), where each doubling was measured to pay
        // (docs/TRAINING.md); `--quick` stays a first look, and the test fidelity keeps the
        // two budgets apart so that the per-job budget is exercised.
        let flight_slots = match f {
            Fidelity::Quick => slots,
            Fidelity::Test => 2 * slots,
            Fidelity::Default | Fidelity::Full => 4 * slots,
        };
        let mut variants = vec![base];
        if f == Fidelity::Full || with_variants {
            for v in [(1, base.1), (3, base.1), (base.0, 50)] {
                if !variants.contains(&v) {
                    variants.push(v);
                }
            }
        }
        let deployments = deployments
            .unwrap_or(match f {
                Fidelity::Test | Fidelity::Quick => 2,
                Fidelity::Default | Fidelity::Full => 3,
            })
            .max(1);
        let missions = match f {
            Fidelity::Test => 2,
            Fidelity::Quick => 5,
            Fidelity::Default | Fidelity::Full => 20,
        };
        let flight_mission_slots = Some(match f {
            Fidelity::Test => 100,
            _ => 200,
        });
        let runs = variants.len() * lambdas.len() * deployments as usize
            + flight_mission_slots.map_or(0, |_| deployments as usize);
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
            flight_mission_slots,
            flight_train_slots: flight_slots,
            flight_dqn_overrides: flight_overrides(f, flight_slots),
            calib_episodes: calib,
            agreement_episodes: agree,
            agreement_missions: missions.min(5),
            scheme: crate::quant::QuantConfig::default().scheme,
            hidden,
            dqn_overrides: over,
            variants,
            deployments,
            missions,
            starts: Starts::Random,
            jobs,
        }
    }

    /// The integer export of step 5 (and of `pack`) for the policy of `lambda`, with the f32
    /// sibling holding `reference`.
    pub fn export_settings(
        &self,
        seed: u64,
        lambda: f32,
        reference: export::Reference,
    ) -> ExportSettings {
        ExportSettings {
            calib_episodes: self.calib_episodes,
            calib_epsilon: export::DEFAULT_CALIB_EPSILON,
            calib_starts: self.starts,
            eval_episodes: self.agreement_episodes,
            mission_episodes: self.agreement_missions,
            mission_slots: self.mission_slots,
            scheme: self.scheme,
            reference,
            lambda,
            seed,
            rust: false,
        }
    }

    /// Training runs: the paper-trained ones and the flight policies.
    pub fn runs(&self) -> usize {
        self.paper_runs() + self.flight_runs()
    }

    /// Paper-trained runs: every variant, `lambda` and deployment.
    pub fn paper_runs(&self) -> usize {
        self.variants.len() * self.lambdas.len() * self.deployments as usize
    }

    /// Mission-trained flight policies: one per deployment of the base variant.
    pub fn flight_runs(&self) -> usize {
        self.flight_mission_slots
            .map_or(0, |_| self.deployments as usize)
    }

    /// The training jobs of this plan on `scenarios` (as `make_scenarios` orders them), run
    /// folders under `report/runs`: the paper-trained ones (one per point, in the points'
    /// order), and the flight policies (one per deployment of the base variant, with
    /// [`Plan::flight_settings`]).
    pub fn jobs(&self, scenarios: &[Scenario], report: &Path) -> (Vec<Job>, Vec<Job>) {
        let root = &report.join("runs");
        let paper = experiment::jobs_of(scenarios, &self.lambdas, root);
        let base: Vec<(usize, &Scenario)> = scenarios
            .iter()
            .enumerate()
            .filter(|(_, s)| (s.uavs, s.devices) == self.variants[0])
            .collect();
        let flight = match self.flight_mission_slots {
            Some(t) => experiment::mission_jobs(&base, self.export_lambda, t, root)
                .into_iter()
                .map(|j| j.with_settings(self.flight_settings(report)))
                .collect(),
            None => Vec::new(),
        };
        (paper, flight)
    }

    /// The budget and DQN settings of the flight runs of the report in `report`: a wall-clock
    /// cap scaled with the slots, and the overrides in `report/dqn_overrides_flight.json`
    /// (written by step 3).
    pub fn flight_settings(&self, report: &Path) -> JobSettings {
        JobSettings {
            budget: RunBudget {
                minutes: Some(self.flight_minutes_cap()),
                episodes: None,
                slots: Some(self.flight_train_slots),
            },
            dqn_config: (!self.flight_dqn_overrides.is_empty())
                .then(|| report.join(FLIGHT_OVERRIDES_FILE)),
        }
    }

    /// The flight runs' wall-clock cap (minutes): the paper-trained runs' scaled with the
    /// slots.
    pub fn flight_minutes_cap(&self) -> f64 {
        self.train_minutes_cap * (self.flight_train_slots as f64 / self.train_slots.max(1) as f64)
    }

    /// The training slots of `job`, one of [`Plan::jobs`].
    pub fn slots_of(&self, job: &Job) -> u64 {
        job.settings
            .as_ref()
            .and_then(|s| s.budget.slots)
            .unwrap_or(self.train_slots)
    }

    /// Expected wall-clock time in seconds: rounds of `jobs` parallel runs at
    /// [`NOMINAL_SLOTS_PER_S`], plus the evaluations, export and figures.
    pub fn expected_s(&self) -> f64 {
        self.expected_training_s() + self.expected_evaluation_s()
    }

    /// The training part of [`Plan::expected_s`]: [`Plan::training_wall_s`] with `jobs`
    /// workers.
    pub fn expected_training_s(&self) -> f64 {
        self.training_wall_s(self.jobs)
    }

    /// Expected seconds of each run at [`NOMINAL_SLOTS_PER_S`] (or its wall-clock cap), the
    /// flight runs first, in the order step 3 starts them.
    pub fn run_seconds(&self) -> Vec<f64> {
        let run_s =
            |slots: u64, cap_min: f64| (slots as f64 / NOMINAL_SLOTS_PER_S).min(cap_min * 60.0);
        let flight = run_s(self.flight_train_slots, self.flight_minutes_cap());
        let paper = run_s(self.train_slots, self.train_minutes_cap);
        std::iter::repeat_n(flight, self.flight_runs())
            .chain(std::iter::repeat_n(paper, self.paper_runs()))
            .collect()
    }

    /// Expected wall-clock seconds of training with `workers` runs at a time: each run, in
    /// [`Plan::run_seconds`]' order, to the first free worker.
    pub fn training_wall_s(&self, workers: usize) -> f64 {
        list_schedule_s(&self.run_seconds(), workers)
    }

    /// [`Plan::expected_training_s`] of only `flight_left` flight runs and `paper_left`
    /// paper-trained runs: what a `--reuse` still has to train.
    pub fn expected_training_left_s(&self, flight_left: usize, paper_left: usize) -> f64 {
        let secs = self.run_seconds();
        let (flight, paper) = secs.split_at(self.flight_runs().min(secs.len()));
        let runs: Vec<f64> = flight
            .iter()
            .take(flight_left)
            .chain(paper.iter().take(paper_left))
            .copied()
            .collect();
        list_schedule_s(&runs, self.jobs)
    }

    /// The rest of [`Plan::expected_s`]: evaluations, export, figures.
    pub fn expected_evaluation_s(&self) -> f64 {
        let jobs = self.jobs as f64;
        // Paper mode, at every point: ~20 slots per randomised episode, ~12 000 DQN decisions
        // per second; the rollout reference ~33 ms per episode (benches/evaluation.rs).
        let paper = self.paper_runs() as f64
            * f64::from(self.eval_episodes)
            * (20.0 * 2.0 / 12_000.0 + 0.033)
            / jobs;
        // Missions: the rollout reference on deployment 0, ~6.3 s per 2000 slots; on each
        // flight deployment the blob, its f32 sibling and the paper-trained policy (2 decisions
        // per slot at ~60 000 per second; the other baselines cost little beside them).
        let flights = self.flight_runs().max(1);
        let mission_slots = f64::from(self.missions) * f64::from(self.mission_slots);
        let missions = (mission_slots * 6.3 / 2000.0
            + flights as f64 * 3.0 * mission_slots * 2.0 / 60_000.0)
            / jobs;
        // Export of each flight policy, `jobs` at a time: both schemes against the reference
        // and the written one against the trained weights, 3 x 3 passes over the test and
        // perturbed episodes (~110 decisions each), 3 x 2 over the missions (~4000 decisions
        // each), at ~30 000 decisions per second.
        let export = flights.div_ceil(self.jobs) as f64
            * (f64::from(self.calib_episodes + 9 * self.agreement_episodes) * 110.0
                + f64::from(6 * self.agreement_missions) * 4000.0)
            / 30_000.0;
        paper + missions + export + 10.0
    }
}

/// The flight runs' DQN overrides, in the report folder.
pub const FLIGHT_OVERRIDES_FILE: &str = "dqn_overrides_flight.json";

/// The DQN settings of fidelity `f` that replace the trainer's defaults for a run of `slots`
/// slots.
fn budget_overrides(f: Fidelity, slots: u64) -> serde_json::Map<String, Value> {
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
    over
}

/// The DQN settings of the flight runs: [`budget_overrides`], and the factored output head
/// (docs/TRAINING.md, "Output heads": on missions it dominates the plain head pooled over the
/// three deployments; in paper mode it did not help, so the paper-trained runs keep theirs).
fn flight_overrides(f: Fidelity, slots: u64) -> serde_json::Map<String, Value> {
    let mut over = budget_overrides(f, slots);
    over.insert("head".into(), json!(crate::dqn::QHead::Factored));
    over
}

/// Results of the integer blob's missions and their references.
#[derive(Clone, Debug, Serialize)]
pub struct MissionResults {
    /// Deployment; `None` when pooled.
    pub deployment: Option<u32>,
    /// Deployments the results rest on.
    pub deployments: u32,
    /// Mission length (slots).
    pub mission_slots: u32,
    /// Missions per policy (test episodes `0..missions`).
    pub missions: u32,
    /// Reward weight.
    pub lambda: f32,
    /// Base seed of the test stream.
    pub seed: u64,
    /// Integer blob, f32 blob, then the baselines (intervals over missions).
    pub results: Vec<PolicyResult>,
    /// The integer policy against each other policy, paired over the missions.
    pub comparisons: Vec<Comparison>,
}

impl MissionResults {
    /// The missions of every deployment pooled (`None` for fewer than two): each policy flown
    /// on all of them (the rollout reference, flown on deployment 0 only, drops out), the
    /// integer blobs against each other policy paired over all missions.
    pub fn pooled(parts: &[MissionResults]) -> Result<Option<MissionResults>> {
        let Some(first) = parts.first() else {
            return Ok(None);
        };
        if parts.len() < 2 {
            return Ok(None);
        }
        let mut results = Vec::new();
        for r in &first.results {
            let group: Vec<PolicyResult> = parts
                .iter()
                .filter_map(|m| m.results.iter().find(|x| x.policy == r.policy).cloned())
                .collect();
            if group.len() == parts.len() {
                results.extend(PolicyResult::pool(&group));
            }
        }
        let comparisons = against_first(&results)?;
        Ok(Some(MissionResults {
            deployment: None,
            deployments: parts.len() as u32,
            results,
            comparisons,
            ..first.clone()
        }))
    }
}

/// The first result (the integer blob) paired against each of the others.
fn against_first(results: &[PolicyResult]) -> Result<Vec<Comparison>> {
    let Some((int, others)) = results.split_first() else {
        return Ok(Vec::new());
    };
    others
        .iter()
        .map(|other| Comparison::of(int, other).map_err(anyhow::Error::msg))
        .collect()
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
    /// Integer export and agreement check.
    pub export_s: f64,
    /// Missions.
    pub mission_s: f64,
    /// Figures and report.
    pub report_s: f64,
    /// Everything.
    pub total_s: f64,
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

const POLICIES: [&str; 6] = ["dqn", "ga", "nn", "rw", "tour", "rollout"];

struct Ctx<'a> {
    o: &'a ReproduceOptions,
    plan: &'a Plan,
    runner: Runner,
    steps: ProgressBar,
}

impl<'a> Ctx<'a> {
    /// The context of a run: the runner and the step display (hidden when stderr is not a
    /// terminal).
    fn new(o: &'a ReproduceOptions, plan: &'a Plan, template: TrainOptions) -> Self {
        let runner = Runner::new(plan.jobs, o.reuse, Existing::Clear, template, false);
        let steps = runner.mp.add(ProgressBar::new(8));
        steps.set_style(style(
            "{prefix:>10} step {pos}/{len} {wide_msg} {elapsed_precise}",
        ));
        steps.set_prefix("reproduce");
        steps.enable_steady_tick(Duration::from_millis(500));
        Ctx {
            o,
            plan,
            runner,
            steps,
        }
    }
}

impl Ctx<'_> {
    fn step(&self, msg: impl Into<String>) {
        self.steps.inc(1);
        self.steps.set_message(msg.into());
    }

    fn log(&self, line: impl AsRef<str>) {
        self.runner.log(line);
    }

    fn settings(&self, lambda: f32, episodes: u32, mission_slots: Option<u32>) -> EvalSettings {
        EvalSettings {
            episodes,
            lambda,
            mission_slots,
            seed: self.o.seed,
            starts: self.plan.starts,
            stream: Stream::Test,
        }
    }
}

/// Runs `host-trainer reproduce`; returns the `results.json` document.
pub fn run(o: &ReproduceOptions) -> Result<Value> {
    let t_all = Instant::now();
    let mut times = Timings::default();
    let preset = "paper";
    let base_cfg = scenario::configure(preset, &Overrides::default())?;
    let plan = plan_of(o, &base_cfg)?;
    let pretrained = match &o.pretrained {
        Some(dir) => {
            let p = pretrained::Pretrained::load(dir)?;
            p.check_plan(&plan, o.seed)?;
            if o.reuse {
                bail!("--pretrained trains nothing, so --reuse has nothing to reuse; drop one of them");
            }
            if !matches!(o.executor, crate::slurm::Executor::Local) {
                bail!("--pretrained trains nothing; drop the Slurm executor");
            }
            Some(p)
        }
        None => None,
    };

    let expected = announce(o, &plan);
    let template = train_template(o, &plan)?;
    let ctx = Ctx::new(o, &plan, template.clone());

    // 1. Scenarios.
    ctx.step("scenarios: devices, size-constrained k-means, per deployment");
    let t = Instant::now();
    let scenarios = make_scenarios(&ctx, preset, base_cfg)?;
    let base = &scenarios[0].file;
    ctx.log(base.summary());
    times.scenario_s = t.elapsed().as_secs_f64();

    let (jobs, flight_jobs) = plan.jobs(&scenarios, &o.out);
    let all_jobs: Vec<Job> = jobs.iter().chain(&flight_jobs).cloned().collect();
    if o.reuse {
        // The announcement counted every run; say what is left.
        let finished =
            |j: &Job| training::run_finished(&j.run_dir, &j.budget(&template)) == Some(true);
        let done = all_jobs.iter().filter(|j| finished(j)).count();
        let left = |js: &[Job]| js.iter().filter(|j| !finished(j)).count();
        let left_s = plan.expected_training_left_s(left(&flight_jobs), left(&jobs))
            + plan.expected_evaluation_s();
        ctx.log(format!(
            "--reuse: {done} of {} runs finished already; expect about {:.0} min for the rest",
            all_jobs.len(),
            (left_s / 60.0).ceil()
        ));
    }
    if let Some(p) = &pretrained {
        p.check_jobs(&all_jobs, &scenarios)?;
    }

    // 2. Baselines at every lambda, for every deployment and variant.
    ctx.step("baselines RW, GA, NN, Tour, rollout at every λ");
    let t = Instant::now();
    let mut points = baseline_points(&ctx, &scenarios)?;
    times.baselines_s = t.elapsed().as_secs_f64();

    // 3. Training, one DQN per (deployment, variant, lambda), or the shipped policies.
    let t = Instant::now();
    let (training, policies, curves) = if let Some(p) = &pretrained {
        ctx.step(format!(
            "{} pretrained policies from {} (no training)",
            all_jobs.len(),
            p.dir.display()
        ));
        let training = all_jobs
            .iter()
            .map(|j| p.record(j))
            .collect::<Result<Vec<_>>>()?;
        let policies = all_jobs
            .iter()
            .map(|j| p.weights(j))
            .collect::<Result<Vec<_>>>()?;
        let curves = curve_jobs(&plan, &jobs)
            .into_iter()
            .map(|j| Ok((j.lambda, p.curve(j)?)))
            .collect::<Result<Vec<_>>>()?;
        (training, policies, curves)
    } else {
        ctx.step(format!(
            "training {} DQN runs, {} at a time",
            plan.runs(),
            plan.jobs
        ));
        // The flight runs are the longest: first, so that the others fill around them.
        let longest_first: Vec<Job> = flight_jobs.iter().chain(&jobs).cloned().collect();
        let gathered = experiment::train_with(
            &ctx.runner,
            &o.executor,
            &longest_first,
            &o.out.join("runs"),
        )?;
        if gathered.in_flight {
            ctx.steps.finish_and_clear();
            ctx.log(format!(
                "reproduce: training submitted to Slurm; run the same command with --reuse --wait (or --reuse alone once `squeue` is empty) to gather the report into {}",
                o.out.display()
            ));
            return Ok(serde_json::json!({"command": "reproduce", "in_flight": true}));
        }
        if !gathered.missing.is_empty() {
            bail!(
                "the report needs every point; {}",
                crate::slurm::missing_message(&gathered.missing)
            );
        }
        let mut training: Vec<experiment::TrainRecord> =
            gathered.records.into_iter().flatten().collect();
        // Back in the order of `all_jobs`.
        let first = flight_jobs.len().min(training.len());
        training.rotate_left(first);
        let policies: Vec<PathBuf> = all_jobs.iter().map(|j| j.run_dir.clone()).collect();
        let curves = curve_jobs(&plan, &jobs)
            .into_iter()
            .map(|j| Ok((j.lambda, read_metrics(&j.run_dir.join("metrics.csv"))?)))
            .collect::<Result<Vec<_>>>()?;
        (training, policies, curves)
    };
    times.training_s = t.elapsed().as_secs_f64();
    let (policies, flight_policies) = policies.split_at(jobs.len());

    // 4. Each DQN on the baselines' episodes; the pooled points.
    ctx.step("evaluating each DQN on the baselines' episodes");
    let t = Instant::now();
    evaluate_dqns(&ctx, &jobs, policies, &scenarios, &mut points)?;
    let pooled = PointResult::pooled(&points)?;
    times.dqn_eval_s = t.elapsed().as_secs_f64();
    let base_points: Vec<&PointResult> = pooled
        .iter()
        .filter(|p| (p.uavs, p.devices) == plan.variants[0])
        .collect();
    for p in &base_points {
        ctx.log(format!(
            "  λ = {:>5}, pooled: {}",
            p.lambda,
            crate::sweep::point_line(p)
        ));
    }

    // 5. Integer export of each deployment's flight policy (deployment 0's into the report).
    ctx.step(format!(
        "integer export of the λ = {} flight policies",
        plan.export_lambda
    ));
    let t = Instant::now();
    let paper_index = |d: u32| {
        jobs.iter()
            .position(|j| {
                j.deployment == d
                    && (j.uavs, j.devices) == plan.variants[0]
                    && j.lambda == plan.export_lambda
            })
            .with_context(|| format!("no λ = {} run of deployment {d}", plan.export_lambda))
    };
    let export_run = policies[paper_index(0)?].clone();
    // Each deployment's export is independent of the others': they share the threads.
    let mut exports = Vec::new();
    for d in 0..plan.deployments {
        let paper = policies[paper_index(d)?].clone();
        let (job, run) = match flight_jobs.iter().position(|j| j.deployment == d) {
            Some(i) => (&flight_jobs[i], flight_policies[i].clone()),
            None if plan.flight_mission_slots.is_none() => {
                let i = paper_index(d)?;
                (&jobs[i], policies[i].clone())
            }
            None => bail!("no flight policy of deployment {d}"),
        };
        exports.push((d, job, run, paper));
    }
    let mut flights = ctx.runner.par_map(&exports, |(d, job, run, paper)| {
        let sc = &scenarios[job.scenario];
        let exported = export_policy(&ctx, &sc.file, run, *d)?;
        if let Some(p) = &pretrained {
            check_shipped_blob(&ctx, p, job, &exported)?;
        }
        Ok(Flight {
            deployment: *d,
            scenario: job.scenario,
            exported,
            paper: plan.flight_mission_slots.map(|_| paper.clone()),
        })
    })?;
    times.export_s = t.elapsed().as_secs_f64();

    // 6. Each deployment's integer blob in missions (as firmware-sim flies it), with its f32
    // blob, the paper-trained policy and the baselines; pooled over the deployments.
    ctx.step(format!(
        "{} recharge missions of T = {} slots per policy and deployment",
        plan.missions, plan.mission_slots
    ));
    let t = Instant::now();
    let per_deployment = flights
        .iter()
        .map(|f| missions(&ctx, &scenarios[f.scenario].file, f))
        .collect::<Result<Vec<_>>>()?;
    let mission_pooled = MissionResults::pooled(&per_deployment)?;
    let exported = flights.swap_remove(0).exported;
    let mut per_deployment = per_deployment.into_iter();
    let mission = per_deployment.next().context("no missions")?;
    let mission_others: Vec<MissionResults> = per_deployment.collect();
    times.mission_s = t.elapsed().as_secs_f64();

    // 7. Figures.
    ctx.step("figures");
    let t = Instant::now();
    let traj = fig2(&ctx, base, &export_run)?;
    let slots_note = training_note(&plan, &training);
    fig3(&ctx, &base_points, &slots_note)?;
    fig4(&ctx, &pooled, &slots_note)?;
    let dqn_config = training::build_config(&TrainOptions {
        scenario: scenarios[0].path.clone(),
        ..template.clone()
    })?;
    learning_curves(&ctx, &curves, &dqn_config, &slots_note)?;

    // 8. Report.
    ctx.step("results.md, results.json");
    let claims = claims(&plan, &pooled);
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
        evaluation: protocol(o, &plan),
        training: &training,
        points: &points,
        pooled: &pooled,
        export: &exported,
        mission: &mission,
        mission_others: &mission_others,
        mission_pooled: mission_pooled.as_ref(),
        trajectories: &traj,
        claims: &claims,
        timings_s: &times,
        figures: FIGURES,
        pretrained: pretrained.as_ref().map(|p| PretrainedSource {
            dir: p.dir.display().to_string(),
            trained_by: p.manifest.reproduction.command_line.clone(),
            trained_version: p.manifest.reproduction.version.clone(),
        }),
    };
    let doc = write_report(o, &report, &points)?;
    ctx.steps.finish_and_clear();
    Ok(doc)
}

/// How the policies of this run were evaluated.
fn protocol(o: &ReproduceOptions, plan: &Plan) -> EvaluationProtocol {
    EvaluationProtocol {
        mode: "paper",
        starts: plan.starts.name(),
        episodes: plan.eval_episodes,
        deployments: plan.deployments,
        training_seeds_per_point: 1,
        seed: o.seed,
        seed_streams: host_common::seeds::describe(Some(o.seed), Some(o.seed)),
        intervals: "95 %: Student t over episodes per deployment; stratified bootstrap (2000 resamples) over episodes within deployments for pooled figures; verdicts: paired t tests at 5 % on the same episodes",
    }
}

/// Writes `results.md`, `results.json` and `episodes.csv`; returns the JSON document.
fn write_report(
    o: &ReproduceOptions,
    report: &Report<'_>,
    points: &[PointResult],
) -> Result<Value> {
    // Through a JSON value, whose objects keep their keys sorted (the file's layout).
    let doc = serde_json::to_value(report)?;
    let md = results_md(report);
    write_atomic(&o.out.join("results.md"), md.as_bytes())?;
    write_atomic(
        &o.out.join("results.json"),
        serde_json::to_string_pretty(&doc)?.as_bytes(),
    )?;
    write_atomic(
        &o.out.join("episodes.csv"),
        experiment::episodes_csv(points).as_bytes(),
    )?;
    Ok(doc)
}

/// The plan of a run, checked, with the report folder made.
fn plan_of(o: &ReproduceOptions, base_cfg: &policy_core::ScenarioConfig) -> Result<Plan> {
    let mut plan = Plan::with_deployments(
        o.fidelity,
        (base_cfg.uavs, base_cfg.devices),
        o.jobs,
        o.variants,
        o.deployments,
    );
    plan.starts = o.starts;
    if !plan.lambdas.contains(&plan.export_lambda) {
        bail!("the plan has no lambda = {} run", plan.export_lambda);
    }
    std::fs::create_dir_all(&o.out)
        .with_context(|| format!("cannot create report folder {}", o.out.display()))?;
    Ok(plan)
}

/// `" + N flight policies (λ = ..) on T-slot missions"`, or nothing without them.
fn flight_note(plan: &Plan) -> String {
    plan.flight_mission_slots.map_or(String::new(), |t| {
        format!(
            " + {} flight policies (λ = {}) on {t}-slot missions, of {} slots",
            plan.flight_runs(),
            plan.export_lambda,
            plan.flight_train_slots
        )
    })
}

/// Prints the plan and its expected time (s), before anything runs; returns that time.
fn announce(o: &ReproduceOptions, plan: &Plan) -> f64 {
    if let Some(dir) = &o.pretrained {
        let expected = plan.expected_evaluation_s();
        eprintln!(
            "reproduce ({} run) from the pretrained policies in {}: paper preset, seed {}, {} lambda x {} scenario variant(s) x {} deployment(s) = {} DQNs{}, no training; expect about {:.0} min on 2 cores",
            plan.fidelity.name(),
            dir.display(),
            o.seed,
            plan.lambdas.len(),
            plan.variants.len(),
            plan.deployments,
            plan.paper_runs(),
            flight_note(plan),
            (expected / 60.0).ceil(),
        );
        return expected;
    }
    let expected = plan.expected_s();
    eprintln!(
        "reproduce ({} run): paper preset, seed {}, {} lambda x {} scenario variant(s) x {} deployment(s) = {} DQN runs of {} slots{}, {} at a time; expect about {:.0} min on 2 cores (estimated at {:.0} training slots/s per core)",
        plan.fidelity.name(),
        o.seed,
        plan.lambdas.len(),
        plan.variants.len(),
        plan.deployments,
        plan.paper_runs(),
        plan.train_slots,
        flight_note(plan),
        plan.jobs,
        (expected / 60.0).ceil(),
        NOMINAL_SLOTS_PER_S
    );
    if let crate::slurm::Executor::Slurm(s) = &o.executor {
        let cpu_h = plan.run_seconds().iter().sum::<f64>() / 3600.0;
        let points = plan.runs();
        let at_once = s.parallel.unwrap_or(points).clamp(1, points.max(1));
        eprintln!(
            "slurm plan: {points} points (array tasks of one core each), {:.1} CPU-hours of training; expected wall time {:.1} h with {at_once} task(s) at a time (--slurm-parallel; that many cores over the nodes), {:.1} h on one 16-core node; then the evaluation here",
            cpu_h,
            plan.training_wall_s(at_once) / 3600.0,
            plan.training_wall_s(16) / 3600.0,
        );
    }
    expected
}

/// Where a reproduction in `out` keeps deployment `d`'s scenario of variant `(u, k)`:
/// `scenario.json` for deployment 0 of the base variant, else
/// `scenarios/scenario_d{d}_u{u}_k{k}.json`.
fn scenario_path(out: &Path, plan: &Plan, d: u32, (u, k): (u8, u16)) -> PathBuf {
    if d == 0 && (u, k) == plan.variants[0] {
        out.join("scenario.json")
    } else {
        out.join("scenarios")
            .join(format!("scenario_d{d}_u{u}_k{k}.json"))
    }
}

/// The scenarios a finished reproduction in `out` saved (step 1), in [`make_scenarios`]'s
/// order.
fn load_scenarios(out: &Path, plan: &Plan) -> Result<Vec<Scenario>> {
    let mut scenarios = Vec::new();
    for d in 0..plan.deployments {
        for &(u, k) in &plan.variants {
            let path = scenario_path(out, plan, d, (u, k));
            scenarios.push(Scenario {
                deployment: d,
                uavs: u,
                devices: k,
                file: ScenarioFile::load(&path)?,
                path,
            });
        }
    }
    Ok(scenarios)
}

/// The fields in which `plan` differs from `recorded` (a plan as `results.json` writes it),
/// `jobs` aside: the cores of a machine are not part of a reproduction.
fn plan_differences(plan: &Plan, recorded: &Value) -> Result<Vec<String>> {
    let ours = serde_json::to_value(plan)?;
    Ok(ours
        .as_object()
        .into_iter()
        .flatten()
        .filter(|(k, v)| k.as_str() != "jobs" && recorded.get(k.as_str()) != Some(v))
        .map(|(k, _)| k.clone())
        .collect())
}

/// Step 1: every deployment of the base scenario and its variants, saved in the report
/// folder (deployment 0 of the base variant as `scenario.json`).
fn make_scenarios(
    ctx: &Ctx<'_>,
    preset: &str,
    base_cfg: policy_core::ScenarioConfig,
) -> Result<Vec<Scenario>> {
    let (o, plan) = (ctx.o, ctx.plan);
    let mut scenarios = Vec::new();
    for d in 0..plan.deployments {
        for &(u, k) in &plan.variants {
            let ov = Overrides {
                devices: Some(k),
                uavs: Some(u),
                ..Overrides::default()
            };
            let first = (u, k) == plan.variants[0];
            let cfg = if first {
                base_cfg
            } else {
                scenario::configure(preset, &ov)?
            };
            let file = scenario::generate(cfg, preset, o.seed + u64::from(d), 8)?;
            let path = scenario_path(&o.out, plan, d, (u, k));
            file.save(&path)?;
            scenarios.push(Scenario {
                deployment: d,
                uavs: u,
                devices: k,
                path,
                file,
            });
        }
    }
    Ok(scenarios)
}

/// Step 2: the baselines at every lambda, for every scenario; one point each, its DQN still
/// to come (the points in the order of [`experiment::jobs_of`]).
fn baseline_points(ctx: &Ctx<'_>, scenarios: &[Scenario]) -> Result<Vec<PointResult>> {
    let plan = ctx.plan;
    let specs = experiment::baseline_specs(true);
    let mut keys = Vec::new();
    for (i, _) in scenarios.iter().enumerate() {
        for &lambda in &plan.lambdas {
            keys.push((i, lambda));
        }
    }
    ctx.runner.par_map(&keys, |&(i, lambda)| {
        let sc = &scenarios[i];
        let baselines = ctx.runner.evaluate(
            &sc.file.deployment,
            &specs,
            &ctx.settings(lambda, plan.eval_episodes, None),
            &format!("baselines d{} λ={lambda}", sc.deployment),
        )?;
        Ok(PointResult {
            deployment: Some(sc.deployment),
            deployments: 1,
            uavs: sc.uavs,
            devices: sc.devices,
            lambda,
            scenario_hash: Some(format!("{:08x}", sc.file.scenario_hash)),
            dqn: None,
            baselines,
            verdicts: Vec::new(),
        })
    })
}

/// Step 3's run settings, common to every run (the plan's DQN overrides go to a file the runs
/// read, the flight runs' to another, [`Plan::flight_settings`]).
fn train_template(o: &ReproduceOptions, plan: &Plan) -> Result<TrainOptions> {
    if !plan.flight_dqn_overrides.is_empty() {
        write_atomic(
            &o.out.join(FLIGHT_OVERRIDES_FILE),
            serde_json::to_string_pretty(&plan.flight_dqn_overrides)?.as_bytes(),
        )?;
    }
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
        starts: plan.starts,
        eval_every: plan.heldout_every,
        eval_episodes: plan.heldout_episodes,
        checkpoint_replay: false,
        quiet: true,
        command_line: o.command_line.clone(),
    })
}

/// Step 4: each run's `best.ckpt` on the baselines' episodes, into its point.
fn evaluate_dqns(
    ctx: &Ctx<'_>,
    jobs: &[Job],
    policies: &[PathBuf],
    scenarios: &[Scenario],
    points: &mut [PointResult],
) -> Result<()> {
    let plan = ctx.plan;
    let keyed: Vec<(&Job, &PathBuf)> = jobs.iter().zip(policies).collect();
    let results = ctx.runner.par_map(&keyed, |&(job, policy)| {
        let sc = &scenarios[job.scenario];
        let mut r = ctx.runner.evaluate(
            &sc.file.deployment,
            &[PolicySpec::Dqn(policy.clone())],
            &ctx.settings(job.lambda, plan.eval_episodes, None),
            &format!(
                "DQN {}",
                run_name(job.deployment, job.uavs, job.devices, job.lambda)
            ),
        )?;
        r.pop().context("no DQN result")
    })?;
    if results.len() != points.len() {
        bail!("{} DQN results for {} points", results.len(), points.len());
    }
    for (p, r) in points.iter_mut().zip(results) {
        p.dqn = Some(r);
        p.compare()?;
    }
    Ok(())
}

/// The runs whose training curves the learning-curve figure shows: deployment 0 of the base
/// variant, every lambda.
fn curve_jobs<'j>(plan: &Plan, jobs: &'j [Job]) -> Vec<&'j Job> {
    jobs.iter()
        .filter(|j| (j.uavs, j.devices) == plan.variants[0] && j.deployment == 0)
        .collect()
}

/// With `--pretrained`: the export of the shipped weights must give the shipped integer blob,
/// byte for byte (else this build quantises otherwise than the one that packed them).
fn check_shipped_blob(
    ctx: &Ctx<'_>,
    p: &pretrained::Pretrained,
    job: &Job,
    exported: &ExportOutcome,
) -> Result<()> {
    let shipped = pretrained::shipped_blob(p, job)?;
    let a =
        std::fs::read(&shipped).with_context(|| format!("cannot read {}", shipped.display()))?;
    let b = std::fs::read(&exported.blob_path)
        .with_context(|| format!("cannot read {}", exported.blob_path.display()))?;
    if a != b {
        bail!(
            "the export of {} is not the shipped {} byte for byte ({} against {} bytes): this build quantises differently from the one that packed the folder; re-pack it (`host-trainer pack`) or retrain",
            p.weights(job)?.display(),
            shipped.display(),
            b.len(),
            a.len()
        );
    }
    ctx.log(format!(
        "  the exported blob equals the shipped {} byte for byte",
        shipped.display()
    ));
    Ok(())
}

/// One deployment's flight policy after step 5.
struct Flight {
    /// Deployment index.
    deployment: u32,
    /// Index of its scenario.
    scenario: usize,
    /// Its integer export.
    exported: ExportOutcome,
    /// The paper-trained policy of the same deployment and `lambda`, flown beside it (`None`
    /// when the flight policy is that policy).
    paper: Option<PathBuf>,
}

/// Step 5: the integer export of deployment `d`'s flight policy (a run folder or weights),
/// `policy_l{λ}.bin` for deployment 0 and `policy_l{λ}_d{d}.bin` for the others.
fn export_policy(
    ctx: &Ctx<'_>,
    scenario: &ScenarioFile,
    export_run: &Path,
    d: u32,
) -> Result<ExportOutcome> {
    let (o, plan) = (ctx.o, ctx.plan);
    let tag = experiment::lambda_tag(plan.export_lambda);
    let blob_path = o.out.join(if d == 0 {
        format!("policy_l{tag}.bin")
    } else {
        format!("policy_l{tag}_d{d}.bin")
    });
    let exported: ExportOutcome = export::export(
        export_run,
        &scenario.deployment,
        &blob_path,
        &plan.export_settings(o.seed, plan.export_lambda, export::Reference::Grid),
    )?;
    let a = &exported.agreement;
    ctx.log(format!(
        "  deployment {d}: {} blob {} bytes; {:.2}% of {} test decisions and {:.2}% of {} mission decisions agree with the f32 reference; mission age {:.3} vs {:.3}, power {:.4} vs {:.4} mW",
        a.scheme,
        exported.blob_len,
        100.0 * a.test.agreement,
        a.test.decisions,
        100.0 * a.missions.agreement,
        a.missions.decisions,
        a.missions.int_age,
        a.missions.float_age,
        a.missions.int_power_mw,
        a.missions.float_power_mw,
    ));
    Ok(exported)
}

/// Step 6: `plan.missions` recharge missions of the integer blob (as `firmware-sim run --model`
/// flies each), of the f32 blob and of each baseline, on the same test episodes.
fn missions(ctx: &Ctx<'_>, base: &ScenarioFile, flight: &Flight) -> Result<MissionResults> {
    let (o, plan) = (ctx.o, ctx.plan);
    let exported = &flight.exported;
    let settings = ctx.settings(plan.export_lambda, plan.missions, Some(plan.mission_slots));
    let mut specs = vec![
        PolicySpec::Blob(exported.blob_path.clone()),
        PolicySpec::Blob(exported.f32_blob_path.clone()),
    ];
    if let Some(p) = &flight.paper {
        specs.push(PolicySpec::Dqn(p.clone()));
    }
    // The rollout reference on deployment 0 only: it costs more than everything else here.
    specs.extend(experiment::baseline_specs(flight.deployment == 0));
    // The rollout reference costs more than all the others together: its missions are
    // shared among the threads after the others (the same figures as one thread's).
    let slow = |s: &PolicySpec| matches!(s, PolicySpec::Rollout { .. });
    let mut by_spec = ctx.runner.par_map(&specs, |spec| {
        if slow(spec) {
            return Ok(None);
        }
        ctx.runner
            .evaluate(
                &base.deployment,
                std::slice::from_ref(spec),
                &settings,
                "missions",
            )?
            .pop()
            .context("no mission result")
            .map(Some)
    })?;
    for (spec, r) in specs.iter().zip(&mut by_spec) {
        if r.is_none() {
            let bar = ctx
                .runner
                .eval_bar(u64::from(settings.episodes), "missions (rollout)");
            *r = Some(eval::evaluate_split(
                &base.deployment,
                spec,
                &settings,
                plan.jobs,
                || bar.inc(1),
            )?);
            bar.finish_and_clear();
        }
    }
    let results = specs
        .iter()
        .zip(by_spec)
        .map(|(spec, r)| {
            let mut r = r.context("no mission result")?;
            r.policy = match spec {
                PolicySpec::Blob(p) if p == &exported.blob_path => {
                    format!("dqn-{}", exported.agreement.scheme)
                }
                PolicySpec::Blob(_) => "dqn-f32".into(),
                PolicySpec::Dqn(_) => "dqn-paper".into(),
                s => s.name(),
            };
            Ok(r)
        })
        .collect::<Result<Vec<PolicyResult>>>()?;
    let comparisons = against_first(&results)?;
    Ok(MissionResults {
        deployment: Some(flight.deployment),
        deployments: 1,
        mission_slots: plan.mission_slots,
        missions: plan.missions,
        lambda: plan.export_lambda,
        seed: o.seed,
        results,
        comparisons,
    })
}

/// Wall-clock seconds of `runs` (seconds each) with `workers` at a time, each run in order to
/// the first free worker.
fn list_schedule_s(runs: &[f64], workers: usize) -> f64 {
    let mut free = vec![0.0f64; workers.max(1)];
    for &r in runs {
        if let Some(w) = free.iter_mut().min_by(|a, b| a.total_cmp(b)) {
            *w += r;
        }
    }
    free.into_iter().fold(0.0, f64::max)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn list_schedule_gives_each_run_to_the_first_free_worker() {
        assert_eq!(list_schedule_s(&[], 2), 0.0);
        assert_eq!(list_schedule_s(&[2.0, 2.0, 2.0], 2), 4.0);
        assert_eq!(list_schedule_s(&[4.0, 1.0, 1.0, 1.0, 1.0], 2), 4.0);
        assert_eq!(list_schedule_s(&[1.0, 1.0, 1.0], 0), 3.0);
    }

    /// What is left of a `--reuse`: everything is the whole training, nothing is nothing,
    /// and the flight runs (the longer ones) weigh more than the paper-trained ones.
    #[test]
    fn training_left_counts_only_the_unfinished_runs() {
        let plan = Plan::new(Fidelity::Default, (2, 100), Some(2), false);
        let (f, p) = (plan.flight_runs(), plan.paper_runs());
        assert_eq!(
            plan.expected_training_left_s(f, p),
            plan.expected_training_s()
        );
        assert_eq!(plan.expected_training_left_s(0, 0), 0.0);
        assert!(plan.expected_training_left_s(1, 0) > plan.expected_training_left_s(0, 1));
        assert!(plan.expected_training_left_s(f, 0) < plan.expected_training_s());
    }
}

//! `host-trainer`: scenario generation, evaluation against baselines, DQN training and sweeps.
//!
//! Run `host-trainer --help` for the commands.

use host_common::fsio;
use host_trainer::dqn::ComputeDevice;
use host_trainer::training::{self, RunBudget, TrainOptions};
use host_trainer::{eval, scenario, sweep};

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use serde_json::json;

use host_trainer::scenario::{Overrides, ScenarioFile};

/// Multi-UAV path learning for Age-of-Information and power optimisation with battery recharge
/// (Eldeeb et al., IEEE TVT 2023): scenarios, baselines, DQN training, evaluation, sweeps.
#[derive(Parser, Debug)]
#[command(name = "host-trainer", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Quantise a trained checkpoint into a flashable int8 model blob (post-training
    /// quantisation calibrated on rollouts), with an int8-vs-float agreement check.
    Export(ExportArgs),
    /// Generate a scenario: devices on random cells, size-constrained k-means clusters.
    Scenario(ScenarioArgs),
    /// Evaluate policies on a scenario and print the metrics table.
    Eval(EvalArgs),
    /// Train a DQN on a scenario into a run folder (config.json, metrics.csv, eval.csv,
    /// latest.ckpt, best.ckpt).
    Train(TrainArgs),
    /// Train one DQN per (U, K, lambda) point and evaluate each with the baselines; one JSON.
    Sweep(SweepArgs),
    /// Reproduce the paper's results in one command on the `paper` preset: scenarios of several
    /// deployments, baselines (with the rollout planner), one DQN per deployment and lambda,
    /// int8 export, recharge missions of the int8 policy, figures
    /// (trajectories, metrics vs lambda, achievable region, learning curves), results.md and
    /// results.json, every figure with its 95 % interval over randomised test episodes of
    /// several deployments. Default run (6 lambda x 3 deployments, 21 trainings): about 40
    /// minutes to 2 hours on 2 cores, by the machine; it prints its own estimate first
    /// (docs/RESULTS.md, Timings).
    Reproduce(ReproduceArgs),
    /// Pack a finished reproduction's policies into a pretrained folder: per deployment and
    /// lambda the integer blob and the trained weights (an f32 blob) exported with the
    /// reproduction's settings, deployment 0's training curves, a manifest and the
    /// reproduction's results.json (what `reproduce --pretrained` reads).
    Pack(PackArgs),
    /// One point of a Slurm plan (what each array task of `--executor slurm` runs): skips a
    /// finished point, resumes an unfinished one from its latest.ckpt, else trains it.
    RunPoint(RunPointArgs),
}

/// The arguments of `host-trainer run-point`.
#[derive(clap::Args, Debug)]
struct RunPointArgs {
    /// The plan written by `--executor slurm` (`OUT/slurm/plan.jsonl`).
    #[arg(long)]
    plan: PathBuf,
    /// The point's index (`$SLURM_ARRAY_TASK_ID`).
    #[arg(long)]
    index: usize,
}

/// Where the training points run.
#[derive(clap::Args, Debug)]
struct ExecutorArgs {
    /// `local` (threads of this process, `--jobs` at a time) or `slurm` (one job-array task per
    /// point, `sbatch --array --requeue`; OUT must be on a filesystem the nodes share).
    #[arg(long, default_value = "local")]
    executor: String,
    /// With slurm: poll the queue, show points done, running, pending and failed, and gather
    /// the results when every task has left the queue. Without it the command submits and
    /// exits; run it again with --reuse (and --wait) to gather.
    #[arg(long)]
    wait: bool,
    /// With slurm: extra sbatch options, e.g. "--partition=cpu --time=02:00:00".
    #[arg(long, allow_hyphen_values = true)]
    slurm_args: Option<String>,
    /// With slurm: at most this many tasks at a time (`--array=...%N`).
    #[arg(long)]
    slurm_parallel: Option<usize>,
    /// With slurm: submit nothing; gather the finished points and list the others.
    #[arg(long)]
    gather: bool,
}

impl ExecutorArgs {
    fn to_executor(&self) -> Result<host_trainer::slurm::Executor> {
        if self.slurm_parallel == Some(0) {
            anyhow::bail!("--slurm-parallel must be at least 1");
        }
        let s = host_trainer::slurm::SlurmOptions {
            wait: self.wait,
            sbatch_args: self
                .slurm_args
                .as_deref()
                .map(|a| a.split_whitespace().map(str::to_string).collect())
                .unwrap_or_default(),
            parallel: self.slurm_parallel,
            gather_only: self.gather,
        };
        if self.gather && self.executor != "slurm" {
            anyhow::bail!("--gather needs --executor slurm");
        }
        host_trainer::slurm::Executor::parse(&self.executor, s)
    }
}

/// The arguments of `host-trainer export`.
#[derive(clap::Args, Debug)]
struct ExportArgs {
    /// Checkpoint file or run folder (its best.ckpt, else latest.ckpt).
    #[arg(long)]
    checkpoint: PathBuf,
    /// Scenario file the checkpoint was trained on (default: the run's `scenario_file`).
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// Output integer blob; the f32 reference blob goes beside it as `*.f32.bin`.
    #[arg(long)]
    out: PathBuf,
    /// Paper-mode episodes of float-policy rollouts whose observations calibrate the
    /// quantisation.
    #[arg(long, default_value_t = 50)]
    calib_episodes: u32,
    /// Probability of a random legal action in a calibration rollout (paper episodes of a
    /// greedy policy repeat one trajectory; 0 calibrates on exactly that).
    #[arg(long, allow_negative_numbers = true, default_value_t = host_trainer::export::DEFAULT_CALIB_EPSILON)]
    calib_epsilon: f64,
    /// Where the calibration rollouts start: random (the evaluation's start distribution, so
    /// the int8 ranges cover the states the policy is judged on) or depots.
    #[arg(long, default_value = "random", value_parser = host_common::cli::parse_starts)]
    calib_starts: policy_core::Starts,
    /// Integer scheme of the written blob: `16x8` (int8 weights, 16-bit activations; the
    /// default: it follows the float network's decisions far more closely) or `int8` (int8
    /// activations). The other scheme is measured too and reported beside it.
    #[arg(long, default_value = "16x8", value_parser = host_trainer::quant::Scheme::parse)]
    scheme: host_trainer::quant::Scheme,
    /// What the `.f32.bin` reference holds: `grid` (the integer blob's own weights in f32,
    /// so the float policy evaluated is the one flashed; the default) or `trained` (the
    /// checkpoint's weights before rounding). With `grid` the blob is also checked against
    /// the trained weights.
    #[arg(long, default_value = "grid", value_parser = host_trainer::export::Reference::parse)]
    reference: host_trainer::export::Reference,
    /// Recharge missions of the agreement check (random starts, the test stream).
    #[arg(long, default_value_t = 5)]
    missions: u32,
    /// Slots per mission of the agreement check.
    #[arg(long, default_value_t = 2000)]
    mission_slots: u32,
    /// Paper-mode episodes of the integer-vs-float agreement check.
    #[arg(long, default_value_t = 200)]
    eval_episodes: u32,
    /// Reward weight used in the check's rollouts.
    #[arg(long, allow_negative_numbers = true, default_value_t = 25.0)]
    lambda: f32,
    /// Base seed of the rollouts.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// `bin` (default), or `rust` to also write a `.rs` file with a `static` byte array.
    #[arg(long, default_value = "bin")]
    format: String,
    /// Also write the export report (scales, agreement, seeds) as JSON.
    #[arg(long)]
    json: Option<PathBuf>,
}

/// The arguments of `host-trainer scenario`.
#[derive(clap::Args, Debug)]
struct ScenarioArgs {
    /// Preset: `paper` (Table I) or `reference-code` (the authors' public code sizes).
    #[arg(long, default_value = "paper")]
    preset: String,
    /// Seed of device placement and clustering.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Output scenario file (JSON).
    #[arg(long)]
    out: PathBuf,
    /// Number of IoT devices K (clusters follow as ceil(K / C)).
    #[arg(long)]
    k: Option<u16>,
    /// Number of UAVs U.
    #[arg(long)]
    uavs: Option<u8>,
    /// Grid side N in cells.
    #[arg(long)]
    grid: Option<u8>,
    /// Number of charging depots D (1..=4, at the grid corners).
    #[arg(long)]
    depots: Option<u8>,
    /// Cluster capacity C (devices per cluster).
    #[arg(long)]
    capacity: Option<u8>,
    /// k-means++ restarts of the clustering.
    #[arg(long, default_value_t = 8)]
    starts: usize,
}

/// The arguments of `host-trainer eval`.
#[derive(clap::Args, Debug)]
struct EvalArgs {
    /// Scenario file from `host-trainer scenario`; repeat it for several deployments (each
    /// is evaluated on its own, then pooled: the mean of their means).
    #[arg(long, required = true)]
    scenario: Vec<PathBuf>,
    /// Comma-separated policies: rw, ga, nn, tour, rollout[:H[:BASE]] (the planning reference,
    /// H slots of look-ahead over BASE = tour, ga or nn; default 30 and tour),
    /// dqn:RUN_DIR (its best.ckpt), dqn:CHECKPOINT or dqn:F32_BLOB (the float network), and
    /// blob:FILE (an integer or f32 blob as the flight controller runs it). With several --scenario, a trained policy names one file per deployment
    /// with {d}, the position of its --scenario from 0 (e.g. blob:pretrained/d{d}_l25_m200.bin;
    /// with one --scenario, {d} is 0).
    #[arg(long, default_value = "rw,ga,nn,tour")]
    policy: String,
    /// Where episodes start: `random` (cell, battery and ages drawn from each episode's seed;
    /// see the README) or `depots` (the paper's fixed start: one trajectory per deterministic
    /// policy).
    #[arg(long, default_value = "random", value_parser = host_common::cli::parse_starts)]
    starts: policy_core::Starts,
    /// Also write one CSV row per episode (policy, deployment, episode, age, power, reward,
    /// length).
    #[arg(long)]
    episodes_csv: Option<PathBuf>,
    /// Episodes (or missions) per policy.
    #[arg(long, default_value_t = 200)]
    episodes: u32,
    /// Weight of the power term in the reward (and Tour's trade-off).
    #[arg(long, allow_negative_numbers = true, default_value_t = 25.0)]
    lambda: f32,
    /// Run recharge missions of this many slots instead of paper episodes.
    #[arg(long)]
    mission_slots: Option<u32>,
    /// Base seed of the evaluation episodes.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Also write the results, seed and configuration as JSON.
    #[arg(long)]
    json: Option<PathBuf>,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

/// The arguments of `host-trainer train`.
#[derive(clap::Args, Debug)]
struct TrainArgs {
    /// Scenario file from `host-trainer scenario`.
    #[arg(long)]
    scenario: PathBuf,
    /// Weight of the power term in the reward.
    #[arg(long, allow_negative_numbers = true, default_value_t = 25.0)]
    lambda: f32,
    /// Run folder.
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    budget: BudgetArgs,
    #[command(flatten)]
    net: NetArgs,
    /// Master seed (network init, exploration, replay sampling, episodes); default 1.
    #[arg(long)]
    seed: Option<u64>,
    /// Continue the run in --out from its latest.ckpt (see docs/TRAINING.md).
    #[arg(long)]
    resume: bool,
    /// Train on recharge missions of this many slots instead of paper episodes.
    #[arg(long)]
    mission_slots: Option<u32>,
    /// Where training and validation episodes start: `random` (drawn from each episode's
    /// seed; see the README) or `depots` (the paper's fixed start).
    #[arg(long, default_value = "random", value_parser = host_common::cli::parse_starts)]
    starts: policy_core::Starts,
}

/// The arguments of `host-trainer sweep`.
#[derive(clap::Args, Debug)]
struct SweepArgs {
    /// Base scenario file.
    #[arg(long)]
    scenario: PathBuf,
    /// Comma-separated lambda values. The default is the paper's 0,5,10,25,50,100 plus 3
    /// and 400, the points where the DQN dominated GA and NN at the default budget in paper-mode
    /// evaluations (docs/RESULTS.md).
    #[arg(long, default_value = "0,3,5,10,25,50,100,400")]
    lambdas: String,
    /// Comma-separated UAV counts (default: the scenario's).
    #[arg(long)]
    uavs: Option<String>,
    /// Comma-separated device counts K (default: the scenario's).
    #[arg(long)]
    k: Option<String>,
    /// Output folder (one run folder per point, sweep.json).
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    budget: BudgetArgs,
    #[command(flatten)]
    net: NetArgs,
    /// Evaluation episodes per policy and point.
    #[arg(long, default_value_t = 200)]
    eval_episodes: u32,
    /// Base seed of the evaluation episodes.
    #[arg(long, default_value_t = 1)]
    eval_seed: u64,
    /// Master seed of every training run.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Recharge missions of this many slots instead of paper episodes.
    #[arg(long)]
    mission_slots: Option<u32>,
    /// Keep runs whose budget is spent and resume unfinished ones (without it, an existing
    /// run folder is an error).
    #[arg(long)]
    reuse: bool,
    /// Deployments per variant: scenario generator seeds seed..seed+N-1 of the base file, one
    /// DQN per deployment and lambda; tables show each deployment and the pooled figure.
    #[arg(long, default_value_t = 1)]
    deployments: u32,
    /// Training runs (and point evaluations) at a time (default: the available cores).
    #[arg(long)]
    jobs: Option<usize>,
    /// Where training, validation and test episodes start: random (default) or depots.
    #[arg(long, default_value = "random", value_parser = host_common::cli::parse_starts)]
    starts: policy_core::Starts,
    /// Leave the rollout planning reference out of the baselines (it costs about 25 ms per
    /// paper episode from a random start, 0.4 ms per decision, on one core).
    #[arg(long)]
    no_rollout: bool,
    /// No progress bars.
    #[arg(long)]
    quiet: bool,
    #[command(flatten)]
    executor: ExecutorArgs,
}

/// The arguments of `host-trainer reproduce`.
#[derive(clap::Args, Debug)]
struct ReproduceArgs {
    /// Report folder.
    #[arg(long, default_value = "report")]
    out: PathBuf,
    /// A first look in a few minutes: 3 lambda values on 2 deployments, short training, fewer
    /// episodes.
    #[arg(long, conflicts_with = "full")]
    quick: bool,
    /// Also the U in {1,2,3} and K in {50,100} variants of Fig. 4 (prints its expected time).
    #[arg(long)]
    full: bool,
    /// Seed of the scenario, the training runs and the evaluation episodes.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Training runs at a time (default: the available cores).
    #[arg(long)]
    jobs: Option<usize>,
    /// Keep finished training runs already in the report folder (and resume unfinished ones)
    /// instead of retraining.
    #[arg(long)]
    reuse: bool,
    /// Deployments: scenario generator seeds seed..seed+N-1, one DQN per deployment and λ,
    /// every figure pooled over them (default 3; 2 with --quick).
    #[arg(long)]
    deployments: Option<u32>,
    /// Where training, validation and test episodes start: random (default) or depots (the
    /// paper's fixed start; Fig. 2 always starts from the depots).
    #[arg(long, default_value = "random", value_parser = host_common::cli::parse_starts)]
    starts: policy_core::Starts,
    /// The smallest run that produces every output (for tests).
    #[arg(long, hide = true)]
    test_size: bool,
    /// No training: evaluate the shipped policies of this folder (default `pretrained`, the
    /// repository's, packed from the default reproduction) and regenerate every table and
    /// figure from them. The other flags must describe the reproduction that trained them.
    #[arg(long, num_args = 0..=1, default_missing_value = "pretrained", value_name = "DIR")]
    pretrained: Option<PathBuf>,
    #[command(flatten)]
    executor: ExecutorArgs,
}

/// The arguments of `host-trainer pack`.
#[derive(clap::Args, Debug)]
struct PackArgs {
    /// A finished reproduction's report folder (`host-trainer reproduce --out DIR`).
    #[arg(long)]
    report: PathBuf,
    /// The pretrained folder to write (the repository's is `pretrained`).
    #[arg(long)]
    out: PathBuf,
}

/// Training budget; the first limit reached stops (checked between episodes). Without any,
/// the default is 600 000 slots (`--resume`: the run's stored budget).
#[derive(clap::Args, Debug)]
struct BudgetArgs {
    /// Wall-clock minutes of training (all sessions of the run).
    #[arg(long, allow_negative_numbers = true)]
    budget_minutes: Option<f64>,
    /// Training episodes.
    #[arg(long)]
    episodes: Option<u64>,
    /// Training slots.
    #[arg(long)]
    slots: Option<u64>,
}

impl BudgetArgs {
    fn to_budget(&self) -> Result<RunBudget> {
        if self
            .budget_minutes
            .is_some_and(|m| !(m.is_finite() && m > 0.0))
        {
            anyhow::bail!("--budget-minutes must be a positive number");
        }
        if self.episodes == Some(0) || self.slots == Some(0) {
            anyhow::bail!("--episodes and --slots must be at least 1");
        }
        Ok(RunBudget {
            minutes: self.budget_minutes,
            episodes: self.episodes,
            slots: self.slots,
        })
    }
}

/// Network, engine and learner settings.
#[derive(clap::Args, Debug)]
struct NetArgs {
    /// Hidden layer widths (default the paper's 64,128,256,128,128).
    #[arg(long)]
    hidden: Option<String>,
    /// Learn-step engine: native (hand-written f32, default) or burn (autodiff reference).
    #[arg(long)]
    engine: Option<String>,
    /// Where burn's learn step runs (with --engine burn): cpu (default), cuda, cuda:N or wgpu.
    /// GPU backends are cargo features (`--features cuda` / `--features wgpu`).
    #[arg(long)]
    device: Option<String>,
    /// File holding a JSON object of DQN settings that replace the defaults (field names of
    /// config.json's `dqn`, e.g. `{"gamma": 0.9}`).
    #[arg(long)]
    dqn_config: Option<PathBuf>,
    /// Slots between held-out greedy evaluations and checkpoints [default: 20000; with
    /// --resume, the run's own].
    #[arg(long)]
    eval_every: Option<u64>,
    /// Validation episodes per held-out evaluation (the same episodes every time, from the
    /// validation seed stream; best.ckpt is the checkpoint that scored best on them)
    /// [default: 50; with --resume, the run's own].
    #[arg(long)]
    heldout_episodes: Option<u32>,
    /// Leave the replay buffer out of latest.ckpt (smaller files; --resume then refills it).
    #[arg(long)]
    no_replay_checkpoint: bool,
}

impl NetArgs {
    #[allow(clippy::too_many_arguments)]
    fn to_options(
        &self,
        scenario: PathBuf,
        lambda: f32,
        out: PathBuf,
        budget: RunBudget,
        seed: Option<u64>,
        resume: bool,
        mission_slots: Option<u32>,
        quiet: bool,
    ) -> Result<TrainOptions> {
        let device = self
            .device
            .as_deref()
            .map(ComputeDevice::parse)
            .transpose()
            .map_err(anyhow::Error::msg)?;
        // A resumed run keeps evaluating as it did: best.ckpt compares scores of one set of
        // validation episodes.
        let stored = if resume {
            training::stored_eval_settings(&out)
        } else {
            None
        };
        Ok(TrainOptions {
            device,
            scenario,
            lambda,
            out,
            budget,
            seed,
            hidden: self
                .hidden
                .as_deref()
                .map(training::parse_hidden)
                .transpose()?,
            engine: self
                .engine
                .as_deref()
                .map(training::parse_engine)
                .transpose()?,
            dqn_config: self.dqn_config.clone(),
            resume,
            mission_slots,
            starts: policy_core::Starts::Random,
            eval_every: self.eval_every.or(stored.map(|s| s.0)).unwrap_or(20_000),
            eval_episodes: self.heldout_episodes.or(stored.map(|s| s.1)).unwrap_or(50),
            checkpoint_replay: !self.no_replay_checkpoint,
            quiet,
            command_line: std::env::args().collect(),
        })
    }
}

fn main() -> ExitCode {
    let cli = match host_common::cli::parse::<Cli>() {
        Ok(cli) => cli,
        Err(code) => return code,
    };
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(1)
        }
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Export(a) => cmd_export(a),
        Command::Scenario(a) => cmd_scenario(a),
        Command::Eval(a) => cmd_eval(a),
        Command::Train(a) => cmd_train(a),
        Command::Sweep(a) => cmd_sweep(a),
        Command::Reproduce(a) => cmd_reproduce(a),
        Command::Pack(a) => cmd_pack(a),
        Command::RunPoint(a) => {
            training::stop_on_ctrl_c();
            host_trainer::slurm::run_point(&a.plan, a.index)
        }
    }
}

fn cmd_export(a: ExportArgs) -> Result<()> {
    let ExportArgs {
        checkpoint,
        scenario,
        out,
        calib_episodes,
        calib_epsilon,
        calib_starts,
        eval_episodes,
        scheme,
        reference,
        missions,
        mission_slots,
        lambda,
        seed,
        format,
        json,
    } = a;
    let rust = match format.as_str() {
        "bin" => false,
        "rust" => true,
        other => anyhow::bail!("--format must be `bin` or `rust`, got `{other}`"),
    };
    if !checkpoint.exists() {
        anyhow::bail!(
            "cannot read checkpoint {}: no such file or folder",
            checkpoint.display()
        );
    }
    let scenario = match scenario {
        Some(s) => s,
        None => run_scenario_file(&checkpoint)?,
    };
    {
        let f32_out = out.with_extension("f32.bin");
        let rs_out = out.with_extension("rs");
        let mut reads = read_files(&checkpoint);
        if checkpoint.is_file() {
            // Its run folder's config.json (the scenario is read from it without --scenario).
            if let Some(dir) = checkpoint.parent() {
                reads.push(dir.join("config.json"));
            }
        }
        let mut inputs: Vec<(&str, Option<&std::path::Path>)> = reads
            .iter()
            .map(|p| ("--checkpoint", Some(p.as_path())))
            .collect();
        inputs.push(("--scenario", Some(&scenario)));
        fsio::check_outputs(
            &inputs,
            &[
                ("--out", Some(&out)),
                ("--out's .f32.bin", Some(&f32_out)),
                ("--out's .rs", rust.then_some(rs_out.as_path())),
                ("--json", json.as_deref()),
            ],
        )?;
    }
    let file = ScenarioFile::load(&scenario)?;
    let settings = host_trainer::export::ExportSettings {
        calib_episodes,
        calib_epsilon,
        calib_starts,
        eval_episodes,
        mission_episodes: missions,
        mission_slots,
        scheme,
        reference,
        lambda,
        seed,
        rust,
    };
    let outcome = host_trainer::export::export(&checkpoint, &file.deployment, &out, &settings)?;
    print!("{}", host_trainer::export::summary(&outcome));
    if let Some(path) = json {
        let doc = json!({
            "command": "export",
            "checkpoint": checkpoint.display().to_string(),
            "scenario_file": scenario.display().to_string(),
            "scenario_hash": format!("{:08x}", file.scenario_hash),
            "calib_episodes": calib_episodes,
            "calib_epsilon": calib_epsilon,
            "calib_starts": calib_starts.name(),
            "eval_episodes": eval_episodes,
            "scheme": scheme,
            "reference": reference,
            "missions": missions,
            "mission_slots": mission_slots,
            "lambda": lambda,
            "seed": seed,
            "outcome": outcome,
        });
        fsio::write_atomic(&path, serde_json::to_string_pretty(&doc)?.as_bytes())?;
        println!("wrote {}", path.display());
    }
    Ok(())
}

fn cmd_scenario(a: ScenarioArgs) -> Result<()> {
    let ScenarioArgs {
        preset,
        seed,
        out,
        k,
        uavs,
        grid,
        depots,
        capacity,
        starts,
    } = a;
    let o = Overrides {
        devices: k,
        uavs,
        grid,
        depots,
        capacity,
    };
    let cfg = scenario::configure(&preset, &o)?;
    if starts == 0 {
        anyhow::bail!("--starts must be at least 1 (k-means++ restarts of the clustering)");
    }
    let file = scenario::generate(cfg, &preset, seed, starts)?;
    file.save(&out)?;
    println!("{}", file.summary());
    println!("wrote {}", out.display());
    Ok(())
}

fn cmd_eval(a: EvalArgs) -> Result<()> {
    let EvalArgs {
        scenario,
        policy,
        starts,
        episodes_csv,
        episodes,
        lambda,
        mission_slots,
        seed,
        json,
        quiet,
    } = a;
    if !lambda.is_finite() || lambda < 0.0 {
        anyhow::bail!("--lambda must be a finite number >= 0, got {lambda}");
    }
    if episodes == 0 {
        anyhow::bail!("--episodes must be at least 1");
    }
    if mission_slots == Some(0) {
        anyhow::bail!("--mission-slots must be at least 1");
    }
    let specs = eval::parse_policies(&policy)?;
    {
        let mut reads: Vec<(&str, PathBuf)> =
            scenario.iter().map(|p| ("--scenario", p.clone())).collect();
        for spec in &specs {
            if let eval::PolicySpec::Dqn(p) | eval::PolicySpec::Blob(p) = spec {
                for d in 0..scenario.len() {
                    let p = PathBuf::from(p.to_string_lossy().replace("{d}", &d.to_string()));
                    reads.extend(read_files(&p).into_iter().map(|f| ("--policy", f)));
                }
            }
        }
        let inputs: Vec<(&str, Option<&std::path::Path>)> =
            reads.iter().map(|(f, p)| (*f, Some(p.as_path()))).collect();
        fsio::check_outputs(
            &inputs,
            &[
                ("--json", json.as_deref()),
                ("--episodes-csv", episodes_csv.as_deref()),
            ],
        )?;
    }
    let files = scenario
        .iter()
        .map(|p| ScenarioFile::load(p))
        .collect::<Result<Vec<_>>>()?;
    // Pooling averages the deployments' means: only deployments of one configuration (the
    // same K, U, grid, clusters and physics, other device layouts) make one figure.
    if let Some((i, _)) = files
        .iter()
        .enumerate()
        .skip(1)
        .find(|(_, f)| f.deployment.config != files[0].deployment.config)
    {
        anyhow::bail!(
            "--scenario {} has another configuration than {} (K, U, grid, clusters or physics differ): pooled figures need deployments of one configuration; evaluate it on its own",
            scenario[i].display(),
            scenario[0].display()
        );
    }
    let deps: Vec<&policy_core::Deployment> = files.iter().map(|f| &f.deployment).collect();
    let settings = eval::EvalSettings {
        episodes,
        lambda,
        mission_slots,
        seed,
        starts,
        stream: host_common::seeds::Stream::Test,
    };
    let started = std::time::Instant::now();
    let multi = eval::evaluate_deployments(&deps, &specs, &settings, quiet)?;
    let wall_s = started.elapsed().as_secs_f64();
    let mode = match mission_slots {
        Some(t) => format!("mission mode, T = {t} slots"),
        None => "paper mode".to_string(),
    };
    let mut per = Vec::new();
    for (file, results) in files.iter().zip(&multi.per_deployment) {
        let bound = eval::rr_bound(&file.deployment);
        println!(
            "scenario {:08x}, {mode}, {episodes} episodes ({} starts), lambda = {lambda}, test seed {seed}",
            file.scenario_hash,
            starts.name()
        );
        print!("{}", host_common::result::table(results, bound));
        let cmp =
            host_common::result::Comparison::all_pairs(results).map_err(anyhow::Error::msg)?;
        per.push(json!({
            "scenario_hash": format!("{:08x}", file.scenario_hash),
            "scenario_generator": file.generator,
            "round_robin_age_bound": bound,
            "results": results,
            "comparisons": cmp,
        }));
        if files.len() == 1 && results.len() > 1 {
            print!("{}", host_common::result::comparison_table(&cmp));
        }
    }
    let pooled_cmp =
        host_common::result::Comparison::all_pairs(&multi.pooled).map_err(anyhow::Error::msg)?;
    if files.len() > 1 {
        let bound = eval::rr_bound(&files[0].deployment);
        println!(
            "pooled over {} deployments (mean of their means; 95 % stratified bootstrap intervals)",
            files.len()
        );
        print!("{}", host_common::result::table(&multi.pooled, bound));
        if multi.pooled.len() > 1 {
            print!("{}", host_common::result::comparison_table(&pooled_cmp));
        }
    }
    if !quiet {
        eprintln!("evaluated in {wall_s:.1} s");
    }
    if let Some(path) = episodes_csv {
        let rows: Vec<(String, &host_common::result::PolicyResult)> = files
            .iter()
            .zip(&multi.per_deployment)
            .flat_map(|(f, rs)| {
                rs.iter()
                    .map(move |r| (format!("{:08x}", f.scenario_hash), r))
            })
            .collect();
        fsio::write_atomic(&path, eval::episodes_csv(&rows).as_bytes())
            .with_context(|| format!("writing {}", path.display()))?;
        println!("wrote {}", path.display());
    }
    if let Some(path) = json {
        let doc = json!({
            "command": "eval",
            "command_line": std::env::args().collect::<Vec<_>>(),
            "settings": settings,
            "seed_streams": host_common::seeds::describe(None, Some(seed)),
            "mode": if mission_slots.is_some() { "mission" } else { "paper" },
            "scenario_files": scenario.iter().map(|p| p.display().to_string()).collect::<Vec<_>>(),
            "config": files[0].deployment.config,
            "deployments": per,
            "pooled": if files.len() > 1 { json!({"results": multi.pooled, "comparisons": pooled_cmp}) } else { serde_json::Value::Null },
            "wall_s": wall_s,
            "version": env!("CARGO_PKG_VERSION"),
        });
        fsio::write_atomic(&path, serde_json::to_string_pretty(&doc)?.as_bytes())
            .with_context(|| format!("writing {}", path.display()))?;
        println!("wrote {}", path.display());
    }
    Ok(())
}

fn cmd_train(a: TrainArgs) -> Result<()> {
    training::stop_on_ctrl_c();
    let TrainArgs {
        scenario,
        lambda,
        out,
        budget,
        net,
        seed,
        resume,
        mission_slots,
        starts,
    } = a;
    let mut opts = net.to_options(
        scenario,
        lambda,
        out,
        budget.to_budget()?,
        seed,
        resume,
        mission_slots,
        false,
    )?;
    opts.starts = starts;
    let r = training::run(&opts)?;
    println!(
        "trained {}: {} episodes, {} slots, {} learn steps in {:.1} min",
        r.run_dir.display(),
        r.episodes,
        r.slots,
        r.learn_steps,
        r.wall_s / 60.0
    );
    if r.learn_steps == 0 {
        eprintln!(
            "warning: the budget ended before the first learn step (learning_starts, 5 000 slots by default): the network is still its initialisation"
        );
    }
    if let (Some(b), Some(s)) = (r.best_score, r.best_slot) {
        println!("best held-out score (age + lambda * power) {b:.4} at slot {s}");
    }
    if let Some(e) = &r.last_eval {
        println!(
            "last held-out evaluation: age {:.3}, power {:.4} mW, {:.1} slots/episode",
            e.ergodic_age, e.ergodic_power_mw, e.episode_len
        );
    }
    println!(
        "evaluate: host-trainer eval --scenario {} --policy dqn:{},rw,ga,nn,tour --lambda {lambda}",
        opts.scenario.display(),
        r.run_dir.display()
    );
    Ok(())
}

fn cmd_sweep(a: SweepArgs) -> Result<()> {
    training::stop_on_ctrl_c();
    let SweepArgs {
        scenario,
        lambdas,
        uavs,
        k,
        out,
        budget,
        net,
        eval_episodes,
        eval_seed,
        seed,
        mission_slots,
        reuse,
        deployments,
        jobs,
        starts,
        no_rollout,
        quiet,
        executor,
    } = a;
    let executor = executor.to_executor()?;
    if eval_episodes == 0 {
        anyhow::bail!("--eval-episodes must be at least 1");
    }
    if jobs == Some(0) {
        anyhow::bail!("--jobs must be at least 1");
    }
    let lambdas = sweep::parse_list::<f32>(&lambdas, "--lambdas")?;
    let budget = budget.to_budget()?;
    let template = net.to_options(
        scenario.clone(),
        0.0,
        out.clone(),
        budget,
        Some(seed),
        false,
        mission_slots,
        quiet,
    )?;
    let cores = std::thread::available_parallelism().map_or(2, |n| n.get());
    let opts = sweep::SweepOptions {
        scenario,
        lambdas,
        uavs: uavs
            .as_deref()
            .map(|s| sweep::parse_list(s, "--uavs"))
            .transpose()?,
        devices: k
            .as_deref()
            .map(|s| sweep::parse_list(s, "--k"))
            .transpose()?,
        out: out.clone(),
        budget,
        seed,
        episodes: eval_episodes,
        eval_seed,
        mission_slots,
        train_template: template,
        reuse,
        deployments,
        jobs: jobs.unwrap_or(cores),
        starts,
        rollout: !no_rollout,
        quiet,
        command_line: std::env::args().collect(),
        executor,
    };
    let sweep::SweepOutcome {
        points,
        pooled,
        in_flight,
        ..
    } = sweep::run(&opts)?;
    if in_flight {
        println!(
            "submitted to Slurm; follow with squeue, and gather with the same command plus --reuse --wait (or --reuse --gather once the tasks are done)"
        );
        return Ok(());
    }
    if deployments > 1 {
        print!("{}", sweep::table(&points));
    }
    print!("{}", sweep::table(&pooled));
    println!(
        "{} point(s) over {deployments} deployment(s); wrote {} and {}",
        points.len(),
        out.join("sweep.json").display(),
        out.join("episodes.csv").display()
    );
    Ok(())
}

fn cmd_pack(a: PackArgs) -> Result<()> {
    let s =
        host_trainer::reproduce::pretrained::pack(&a.report, &a.out, std::env::args().collect())?;
    println!(
        "pack: {} policies, {:.1} MB in {}",
        s.policies,
        s.bytes as f64 / 1e6,
        s.out.display()
    );
    Ok(())
}

fn cmd_reproduce(a: ReproduceArgs) -> Result<()> {
    let ReproduceArgs {
        out,
        quick,
        full,
        seed,
        jobs,
        reuse,
        deployments,
        starts,
        test_size,
        pretrained,
        executor,
    } = a;
    let executor = executor.to_executor()?;
    if deployments == Some(0) {
        anyhow::bail!("--deployments must be at least 1");
    }
    use host_trainer::reproduce::{self, Fidelity, ReproduceOptions};
    if jobs == Some(0) {
        anyhow::bail!("--jobs must be at least 1");
    }
    let fidelity = match (test_size, quick, full) {
        (true, _, _) => Fidelity::Test,
        (_, true, _) => Fidelity::Quick,
        (_, _, true) => Fidelity::Full,
        _ => Fidelity::Default,
    };
    let opts = ReproduceOptions {
        out: out.clone(),
        fidelity,
        seed,
        jobs,
        reuse,
        deployments,
        starts,
        variants: full,
        command_line: std::env::args().collect(),
        executor,
        pretrained,
    };
    let doc = reproduce::run(&opts)?;
    if doc["in_flight"] == true {
        return Ok(());
    }
    println!(
        "reproduce: done in {:.1} min; report in {}",
        doc["timings_s"]["total_s"].as_f64().unwrap_or(0.0) / 60.0,
        out.display()
    );
    for f in ["results.md", "results.json"]
        .iter()
        .chain(reproduce::FIGURES.iter())
    {
        println!("  {}", out.join(f).display());
    }
    Ok(())
}

/// The files a command reads through `p`: `p` itself, or for a run folder its checkpoints and
/// `config.json` (which no output may overwrite).
fn read_files(p: &std::path::Path) -> Vec<PathBuf> {
    if p.is_dir() {
        ["best.ckpt", "latest.ckpt", "config.json"]
            .iter()
            .map(|f| p.join(f))
            .collect()
    } else {
        vec![p.to_path_buf()]
    }
}

/// The scenario file a run folder (or a checkpoint inside one) was trained on, from its
/// config.json.
fn run_scenario_file(checkpoint: &std::path::Path) -> Result<PathBuf> {
    let dir = if checkpoint.is_dir() {
        checkpoint.to_path_buf()
    } else {
        checkpoint.parent().map(PathBuf::from).unwrap_or_default()
    };
    let cfg = dir.join("config.json");
    let text = std::fs::read_to_string(&cfg).with_context(|| {
        format!(
            "no --scenario given and cannot read {} to find the run's scenario",
            cfg.display()
        )
    })?;
    let v: serde_json::Value = serde_json::from_str(&text)
        .with_context(|| format!("{} is not valid JSON", cfg.display()))?;
    match v.get("scenario_file").and_then(|s| s.as_str()) {
        Some(s) => Ok(PathBuf::from(s)),
        None => anyhow::bail!("{} names no scenario_file; pass --scenario", cfg.display()),
    }
}

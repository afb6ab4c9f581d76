//! `host-trainer train`: one DQN training run on a scenario, in a run folder.
//!
//! The algorithm is [`crate::dqn::train`]'s loop; this module owns what a run needs around it:
//!
//! - the run folder: `config.json` (command line, seed, scenario hash, the full [`DqnConfig`],
//!   budget, evaluation plan), `metrics.csv` (one row per training episode, columns
//!   [`METRICS_HEADER`]), `eval.csv` (one row per held-out evaluation, [`EVAL_HEADER`]),
//!   `latest.ckpt` (everything needed to resume, replay buffer included) and `best.ckpt` (the
//!   network with the best held-out score; no replay buffer). Files are written atomically
//!   (temporary file, then rename); the CSVs are appended and flushed after every row.
//! - periodic greedy evaluation on validation episodes (the validation stream of the master
//!   seed, [`host_common::seeds`]: never a training episode, never a test episode of
//!   `host-trainer eval`), through [`crate::eval::evaluate`],
//!   the code path of `host-trainer eval`. Score: ergodic `age + lambda * power` (lower is
//!   better), the per-slot cost the reward (eq. 12) penalises.
//! - `--resume`: see [`run`].
//! - a progress bar with the running means of reward, age and power.

use std::collections::VecDeque;
use std::fs::OpenOptions;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use policy_core::{Deployment, EpisodeMode};
use serde::{Deserialize, Serialize};
use serde_json::json;

use crate::dqn::train::Callbacks;
use crate::dqn::{
    load_checkpoint_with_meta, save_checkpoint_with_meta, Budget, ComputeDevice, Control,
    DqnConfig, Engine, EpisodeMetrics, Trainer, WorldEnv,
};
use crate::dqn_policy::{hash_hex, CheckpointMeta, DqnPolicy, META_FORMAT};
use crate::eval::{self, EvalSettings};
use crate::rows::{self, EvalRow, MetricsRow};
use crate::scenario::ScenarioFile;
use host_common::fsio::write_atomic;
use host_common::result::PolicyResult;

/// Columns of `metrics.csv`, one row per training episode:
/// `episode` (0-based), `global_slot` (slots so far), `learn_steps`, `reward` (sum over the
/// episode, unscaled), `length` (slots), `age` and `power` (ergodic over the episode: mean of
/// `sum delta_k A_k` in slots and of `(1/K) sum P_k` in mW), `epsilon` (at the episode's last
/// slot), `loss` (mean Huber loss of the episode's learn steps, empty before learning starts),
/// `slots_per_s` (over the episode), `wall_s` (training time of the run so far, all sessions).
pub const METRICS_HEADER: &str =
    "episode,global_slot,learn_steps,reward,length,age,power,epsilon,loss,slots_per_s,wall_s";

/// Columns of `eval.csv`, one row per held-out greedy evaluation: `global_slot`, `episode`,
/// `wall_s`, `age`, `power` (ergodic, as in `host-trainer eval`), `reward` (per episode),
/// `length` (mean episode length), `score` (`age + lambda * power`), `best` (1 if this
/// evaluation wrote `best.ckpt`).
pub const EVAL_HEADER: &str = "global_slot,episode,wall_s,age,power,reward,length,score,best";

/// Slots of the default budget (see [`crate::dqn::config::DEFAULT_SLOTS`]).
pub use crate::dqn::config::DEFAULT_SLOTS;

/// When a run stops: the first limit reached, checked after each episode (an episode is never
/// cut). All limits are totals of the run, across `--resume` sessions.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RunBudget {
    /// Wall-clock minutes of training.
    pub minutes: Option<f64>,
    /// Training episodes.
    pub episodes: Option<u64>,
    /// Training slots (global steps).
    pub slots: Option<u64>,
}

impl RunBudget {
    /// `true` if no limit is set.
    pub fn is_empty(&self) -> bool {
        self.minutes.is_none() && self.episodes.is_none() && self.slots.is_none()
    }

    /// The default budget, [`DEFAULT_SLOTS`] slots.
    pub fn default_slots() -> Self {
        Self {
            slots: Some(DEFAULT_SLOTS),
            ..Self::default()
        }
    }

    /// Whether a run at `episodes`, `slots` and `wall_s` has spent this budget.
    pub fn reached(&self, episodes: u64, slots: u64, wall_s: f64) -> bool {
        self.episodes.is_some_and(|e| episodes >= e)
            || self.slots.is_some_and(|s| slots >= s)
            || self.minutes.is_some_and(|m| wall_s >= m * 60.0)
    }

    /// A human-readable description.
    pub fn describe(&self) -> String {
        let mut parts = Vec::new();
        if let Some(m) = self.minutes {
            parts.push(format!("{m} min"));
        }
        if let Some(e) = self.episodes {
            parts.push(format!("{e} episodes"));
        }
        if let Some(s) = self.slots {
            parts.push(format!("{s} slots"));
        }
        parts.join(" or ")
    }
}

/// Everything `host-trainer train` needs.
#[derive(Clone, Debug)]
pub struct TrainOptions {
    /// Scenario file.
    pub scenario: PathBuf,
    /// Reward weight of power.
    pub lambda: f32,
    /// Run folder.
    pub out: PathBuf,
    /// Budget; empty = the default ([`DEFAULT_SLOTS`]), or the stored one on `--resume`.
    pub budget: RunBudget,
    /// Master seed; `None` = 1 (or the run's on `--resume`).
    pub seed: Option<u64>,
    /// Hidden widths; `None` = the default.
    pub hidden: Option<Vec<usize>>,
    /// Engine; `None` = native.
    pub engine: Option<Engine>,
    /// Device of the burn engine; `None` = the CPU (or `--dqn-config`'s).
    pub device: Option<ComputeDevice>,
    /// A JSON file with [`DqnConfig`] fields that replace the defaults.
    pub dqn_config: Option<PathBuf>,
    /// Continue the run in `out` from its `latest.ckpt`.
    pub resume: bool,
    /// Train on recharge missions of this many slots instead of paper episodes.
    pub mission_slots: Option<u32>,
    /// Where training and validation episodes start.
    pub starts: policy_core::Starts,
    /// Slots between held-out evaluations (and checkpoints).
    pub eval_every: u64,
    /// Episodes per held-out evaluation.
    pub eval_episodes: u32,
    /// Store the replay buffer in `latest.ckpt` (exact resume; ~50 MB at capacity 100 000).
    pub checkpoint_replay: bool,
    /// No progress bar.
    pub quiet: bool,
    /// The command line, for `config.json`.
    pub command_line: Vec<String>,
}

impl TrainOptions {
    /// The trainer's defaults for `scenario` at `lambda` into `out`: the default budget and
    /// network, random starts, validation every 20 000 slots over 50 episodes, quiet.
    pub fn new(scenario: PathBuf, lambda: f32, out: PathBuf) -> Self {
        Self {
            scenario,
            lambda,
            out,
            budget: RunBudget::default(),
            seed: None,
            hidden: None,
            engine: None,
            device: None,
            dqn_config: None,
            resume: false,
            mission_slots: None,
            starts: policy_core::Starts::Random,
            eval_every: 20_000,
            eval_episodes: 50,
            checkpoint_replay: true,
            quiet: true,
            command_line: Vec::new(),
        }
    }
}

/// What a finished run reports.
#[derive(Clone, Debug, Serialize)]
pub struct RunOutcome {
    /// Run folder.
    pub run_dir: PathBuf,
    /// Episodes, slots and learn steps of the run (all sessions).
    pub episodes: u64,
    /// Slots.
    pub slots: u64,
    /// Learn steps.
    pub learn_steps: u64,
    /// Training wall-clock time of the run, all sessions (s).
    pub wall_s: f64,
    /// Best held-out score and the slot it was reached at.
    pub best_score: Option<f64>,
    /// Global slot of the best evaluation.
    pub best_slot: Option<u64>,
    /// The last held-out evaluation.
    pub last_eval: Option<PolicyResult>,
}

/// The `config.json` of a run folder.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RunConfig {
    /// The command line that started (or last resumed) the run.
    pub command_line: Vec<String>,
    /// Scenario file path as given.
    pub scenario_file: String,
    /// Scenario hash, 8 hex digits.
    pub scenario_hash: String,
    /// Master seed.
    pub seed: u64,
    /// Reward weight of power.
    pub lambda: f32,
    /// `paper` or `mission`.
    pub mode: String,
    /// Mission length (mission mode).
    pub mission_slots: Option<u32>,
    /// Where training and validation episodes start (`depots` or `random`).
    pub starts: String,
    /// The training, validation and test seed streams ([`host_common::seeds`]).
    pub seed_streams: serde_json::Value,
    /// Budget (totals of the run).
    pub budget: RunBudget,
    /// Held-out evaluation: every this many slots...
    pub eval_every: u64,
    /// ...this many episodes...
    pub eval_episodes: u32,
    /// ...from the validation stream of this base seed (the master seed): `best.ckpt` is
    /// chosen on these episodes only.
    pub eval_seed: u64,
    /// Compute device of the learn step (also in `dqn.device`).
    pub device: String,
    /// The full DQN configuration.
    pub dqn: DqnConfig,
    /// Observation length, actions per UAV, UAVs.
    pub sizes: [usize; 3],
    /// Scenario configuration.
    pub scenario_config: serde_json::Value,
    /// host-trainer version.
    pub version: String,
}

/// Parses `64,128,256` into widths.
pub fn parse_hidden(s: &str) -> Result<Vec<usize>> {
    let v: Vec<usize> = s
        .split(',')
        .map(str::trim)
        .map(|p| {
            p.parse::<usize>().ok().filter(|&w| w > 0).with_context(|| {
                if p.is_empty() {
                    format!("--hidden `{s}` has an empty width (expected e.g. 64,128,128)")
                } else {
                    format!("bad hidden width `{p}` (expected e.g. 64,128,128)")
                }
            })
        })
        .collect::<Result<_>>()?;
    if v.is_empty() {
        bail!("--hidden needs at least one width");
    }
    Ok(v)
}

/// Parses `native` or `burn`.
pub fn parse_engine(s: &str) -> Result<Engine> {
    match s {
        "native" => Ok(Engine::Native),
        "burn" => Ok(Engine::Burn),
        other => bail!("unknown engine `{other}` (expected native or burn)"),
    }
}

fn mode_of(mission_slots: Option<u32>) -> EpisodeMode {
    match mission_slots {
        Some(t) => EpisodeMode::Mission { slots: t },
        None => EpisodeMode::Paper,
    }
}

/// The DQN configuration of a fresh run: [`DqnConfig::default`] (with `exploration_slots` half
/// of a `--slots` budget), then the fields of `--dqn-config`, then `--hidden` / `--engine`.
pub fn build_config(o: &TrainOptions) -> Result<DqnConfig> {
    let seed = o.seed.unwrap_or(1);
    let mut cfg = DqnConfig {
        seed,
        ..DqnConfig::default()
    };
    if let Some(slots) = o.budget.slots {
        // Explore over the first half of a slot budget (unless --dqn-config says otherwise).
        cfg.exploration_slots = slots / 2;
    }
    if let Some(p) = &o.dqn_config {
        let text =
            std::fs::read_to_string(p).with_context(|| format!("cannot read {}", p.display()))?;
        let mut v = serde_json::to_value(&cfg)?;
        let patch: serde_json::Value =
            serde_json::from_str(&text).with_context(|| format!("{} is not JSON", p.display()))?;
        let Some(obj) = patch.as_object() else {
            bail!("{}: expected a JSON object of DQN settings", p.display());
        };
        for (k, val) in obj {
            v[k] = val.clone();
        }
        cfg = serde_json::from_value(v)
            .with_context(|| format!("{}: bad DQN settings", p.display()))?;
        if o.seed.is_some() {
            cfg.seed = seed;
        }
    }
    if let Some(h) = &o.hidden {
        cfg.hidden = h.clone();
    }
    if let Some(e) = o.engine {
        cfg.engine = e;
    }
    if let Some(d) = o.device {
        cfg.device = d;
    }
    cfg.validate().context("invalid DQN configuration")?;
    Ok(cfg)
}

/// Runs `host-trainer train`.
///
/// With `resume`, the run continues from `out/latest.ckpt`: restored are the counters
/// (episodes, slots, learn steps — hence epsilon and the learning schedule), both networks,
/// Adam's moments and step count, the exploration and replay-sampling random streams, the
/// replay buffer (when the checkpoint holds it, the default), the best held-out score and the
/// run's training time. Not restored: the episode in progress at the interruption (the resumed
/// run starts the next episode, seeded by the episode counter as an uninterrupted run would)
/// and the transitions still open in it; rows of `metrics.csv` / `eval.csv` written after the
/// checkpoint are dropped, since that work is redone. With the replay buffer restored and a
/// slot or episode budget, the resumed run equals an uninterrupted one (native engine).
pub fn run(o: &TrainOptions) -> Result<RunOutcome> {
    let file = ScenarioFile::load(&o.scenario)?;
    let dep = &file.deployment;
    check_options(o)?;
    // A fresh run's settings, built (and a bad --dqn-config refused) before the run folder
    // exists.
    let fresh = if o.resume {
        None
    } else {
        Some(build_config(o)?)
    };
    // Nothing to resume: said before the folder (and its lock file) is created.
    if o.resume && !o.out.join("latest.ckpt").is_file() {
        bail!(
            "--resume: {} does not exist (nothing to resume in {})",
            o.out.join("latest.ckpt").display(),
            o.out.display()
        );
    }
    // Held until the run returns: a second process on the same folder stops here.
    let _lock = lock_run_folder(&o.out)?;
    let hash = hash_hex(dep.scenario_hash());
    let latest = o.out.join("latest.ckpt");
    let env = WorldEnv::new(dep, mode_of(o.mission_slots), o.lambda)?;
    let sizes = {
        use crate::dqn::MultiAgentEnv;
        [env.obs_dim(), env.n_actions(), env.n_agents()]
    };

    let (trainer, meta, budget) = match fresh {
        None => resumed_state(o, &latest, &hash)?,
        Some(cfg) => fresh_state(o, cfg, &latest, &hash, sizes)?,
    };
    let cfg = trainer.config().clone();
    let mut env = env
        .with_age_shaping(cfg.age_potential, cfg.gamma)
        .with_truncation(cfg.bootstrap_at_end)
        .with_guide((cfg.guide_fraction > 0.0).then_some(o.lambda))
        .with_starts(o.starts);
    {
        // Refused before config.json is rewritten: a failed resume leaves the run as it was.
        let c = trainer.counters();
        if budget.reached(c.episode, c.global_slot, meta.elapsed_s) {
            bail!(
                "the run's budget ({}) is already spent at episode {} / slot {}; pass a larger budget to continue",
                budget.describe(),
                c.episode,
                c.global_slot
            );
        }
    }
    std::fs::create_dir_all(&o.out)
        .with_context(|| format!("cannot create run folder {}", o.out.display()))?;
    let eval_seed = cfg.seed;
    let run_cfg = run_config(o, &cfg, &hash, budget, eval_seed, sizes, dep)?;
    write_atomic(
        &o.out.join("config.json"),
        serde_json::to_string_pretty(&run_cfg)?.as_bytes(),
    )?;
    let c = trainer.counters();
    let metrics_csv = o.out.join("metrics.csv");
    let eval_csv = o.out.join("eval.csv");
    rows::keep_rows(&metrics_csv, METRICS_HEADER, |r: &MetricsRow| {
        r.episode < c.episode
    })?;
    rows::keep_rows(&eval_csv, EVAL_HEADER, |r: &EvalRow| {
        r.global_slot <= c.global_slot
    })?;

    if !o.quiet {
        eprintln!(
            "train: scenario {hash}, lambda {}, {} episodes, seed {}, engine {:?}, hidden {:?}, budget {}{}",
            o.lambda,
            run_cfg.mode,
            cfg.seed,
            cfg.engine,
            cfg.hidden,
            budget.describe(),
            if o.resume {
                format!(
                    ", resumed at episode {} / slot {}",
                    c.episode, c.global_slot
                )
            } else {
                String::new()
            }
        );
    }
    let bar = progress_bar(&budget, o.quiet);
    let mut cb = RunCallbacks {
        dep,
        lambda: o.lambda,
        eval: EvalSettings {
            episodes: o.eval_episodes,
            lambda: o.lambda,
            mission_slots: o.mission_slots,
            seed: eval_seed,
            starts: o.starts,
            stream: host_common::seeds::Stream::Validation,
        },
        eval_every: o.eval_every,
        next_eval: (c.global_slot / o.eval_every + 1) * o.eval_every,
        budget,
        started: Instant::now(),
        elapsed_before: meta.elapsed_s,
        meta,
        out: o.out.clone(),
        metrics: rows::appender(OpenOptions::new().append(true).open(&metrics_csv)?),
        eval_file: rows::appender(OpenOptions::new().append(true).open(&eval_csv)?),
        recent: VecDeque::new(),
        bar,
        checkpoint_replay: o.checkpoint_replay,
        last_eval: None,
        last_eval_slot: None,
        error: None,
    };
    let mut trainer = trainer;
    trainer
        .run(&mut env, Budget::default(), &mut cb)
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    if let Some(e) = cb.error.take() {
        cb.bar.finish_and_clear();
        return Err(e);
    }
    // A final evaluation and checkpoint at the stopping point.
    if cb.last_eval_slot != Some(trainer.counters().global_slot) {
        cb.evaluate_and_checkpoint(&trainer)?;
    }
    cb.bar.finish_and_clear();
    let c = trainer.counters();
    if interrupted() {
        bail!(
            "interrupted at episode {} / slot {}; {} holds latest.ckpt: run the same command with --resume to continue",
            c.episode,
            c.global_slot,
            o.out.display()
        );
    }
    Ok(RunOutcome {
        run_dir: o.out.clone(),
        episodes: c.episode,
        slots: c.global_slot,
        learn_steps: c.learn_steps,
        wall_s: cb.wall_s(),
        best_score: cb.meta.best_score,
        best_slot: cb.meta.best_slot,
        last_eval: cb.last_eval,
    })
}

/// Set by Ctrl-C (see [`stop_on_ctrl_c`]): a run stops after its episode, checkpoints and
/// returns an error that says how to resume.
static INTERRUPTED: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Makes Ctrl-C (SIGINT) stop training runs cleanly: the episode in progress ends, a final
/// evaluation and `latest.ckpt` are written, and the run returns an error naming `--resume`.
/// A second Ctrl-C exits at once (status 130). For the CLI; library callers keep the default
/// signal behaviour unless they call it.
pub fn stop_on_ctrl_c() {
    let _ = ctrlc::set_handler(|| {
        if INTERRUPTED.swap(true, std::sync::atomic::Ordering::SeqCst) {
            std::process::exit(130);
        }
        eprintln!("\ninterrupted: finishing the episode and writing latest.ckpt (Ctrl-C again to quit now)");
    });
}

fn interrupted() -> bool {
    INTERRUPTED.load(std::sync::atomic::Ordering::SeqCst)
}

/// An exclusive lock on a run folder (its file `.lock`), released when dropped.
#[derive(Debug)]
pub struct RunLock(#[allow(dead_code)] std::fs::File);

/// Takes the run folder's lock (creating the folder): two `train` processes never share one
/// folder; the second is refused with a message.
pub fn lock_run_folder(dir: &std::path::Path) -> Result<RunLock> {
    std::fs::create_dir_all(dir)
        .with_context(|| format!("cannot create run folder {}", dir.display()))?;
    let path = dir.join(".lock");
    let f = OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&path)
        .with_context(|| format!("cannot open {}", path.display()))?;
    match f.try_lock() {
        Ok(()) => Ok(RunLock(f)),
        Err(std::fs::TryLockError::WouldBlock) => bail!(
            "{} is in use by another host-trainer run (it holds {}); wait for it to finish or choose another --out",
            dir.display(),
            path.display()
        ),
        Err(std::fs::TryLockError::Error(e)) => {
            Err(e).with_context(|| format!("cannot lock {}", path.display()))
        }
    }
}

/// Whether the run in `dir` has spent `budget` (from the last row of its `metrics.csv`):
/// `Some(false)` when it stopped short of it (it can resume), `None` when the folder holds no
/// readable run.
pub fn run_finished(dir: &std::path::Path, budget: &RunBudget) -> Option<bool> {
    let last: MetricsRow = rows::last_row(&dir.join("metrics.csv"))?;
    Some(budget.reached(last.episode + 1, last.global_slot, last.wall_s))
}

/// The options' ranges, checked before anything is loaded or written.
fn check_options(o: &TrainOptions) -> Result<()> {
    if !o.lambda.is_finite() || o.lambda < 0.0 {
        bail!("--lambda must be a finite number >= 0, got {}", o.lambda);
    }
    if o.mission_slots == Some(0) {
        bail!("--mission-slots must be at least 1");
    }
    if o.eval_every == 0 || o.eval_episodes == 0 {
        bail!("--eval-every and --heldout-episodes must be at least 1");
    }
    Ok(())
}

/// The trainer, metadata and budget of `--resume`: `latest.ckpt` of the run folder, refused
/// when it belongs to another scenario, lambda, mode or configuration.
fn resumed_state(
    o: &TrainOptions,
    latest: &std::path::Path,
    hash: &str,
) -> Result<(Trainer, CheckpointMeta, RunBudget)> {
    if !latest.is_file() {
        bail!(
            "--resume: {} does not exist (nothing to resume in {})",
            latest.display(),
            o.out.display()
        );
    }
    let (trainer, meta) = load_checkpoint_with_meta(latest)
        .with_context(|| format!("cannot resume from {}", latest.display()))?;
    let meta: CheckpointMeta =
        serde_json::from_str(&meta).context("latest.ckpt has no host-trainer metadata")?;
    if meta.scenario_hash != hash {
        bail!(
            "--resume: the run was trained on scenario {}, but {} is scenario {hash}",
            meta.scenario_hash,
            o.scenario.display()
        );
    }
    if meta.starts != o.starts.name() {
        bail!(
            "--resume: the run was trained from {} starts; pass --starts {}",
            meta.starts,
            meta.starts
        );
    }
    if meta.lambda != o.lambda || meta.mission_slots != o.mission_slots {
        bail!(
            "--resume: the run was trained with lambda {} and mission slots {:?}; pass the same --lambda / --mission-slots",
            meta.lambda,
            meta.mission_slots
        );
    }
    let stored: Option<RunConfig> = std::fs::read_to_string(o.out.join("config.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok());
    let cfg = trainer.config();
    if o.seed.is_some()
        || o.hidden.is_some()
        || o.engine.is_some()
        || o.device.is_some()
        || o.dqn_config.is_some()
    {
        let asked = build_config(&TrainOptions {
            seed: Some(o.seed.unwrap_or(cfg.seed)),
            ..o.clone()
        })?;
        if asked != *cfg {
            bail!("--resume continues the run's own configuration, and --seed / --hidden / --engine / --device / --dqn-config ask for another one; drop them (or start a new run)");
        }
    }
    if let Some(c) = &stored {
        if (c.eval_every, c.eval_episodes) != (o.eval_every, o.eval_episodes) {
            bail!(
                "--resume continues the run's held-out evaluation (every {} slots, {} episodes), which chose its best.ckpt; drop --eval-every / --heldout-episodes (or start a new run)",
                c.eval_every,
                c.eval_episodes
            );
        }
    }
    let budget = if o.budget.is_empty() {
        stored
            .map(|c| c.budget)
            .unwrap_or_else(RunBudget::default_slots)
    } else {
        o.budget
    };
    Ok((trainer, meta, budget))
}

/// The held-out evaluation of the run in `dir` (slots between evaluations, episodes), from
/// its `config.json`; `None` without a readable one.
pub fn stored_eval_settings(dir: &std::path::Path) -> Option<(u64, u32)> {
    let text = std::fs::read_to_string(dir.join("config.json")).ok()?;
    let c: RunConfig = serde_json::from_str(&text).ok()?;
    Some((c.eval_every, c.eval_episodes))
}

/// A fresh trainer of `cfg`, metadata and budget; refused when the folder already holds a
/// run.
fn fresh_state(
    o: &TrainOptions,
    cfg: DqnConfig,
    latest: &std::path::Path,
    hash: &str,
    sizes: [usize; 3],
) -> Result<(Trainer, CheckpointMeta, RunBudget)> {
    if latest.exists() {
        bail!(
            "{} already holds a run (latest.ckpt); pass --resume to continue it or choose another --out",
            o.out.display()
        );
    }
    let trainer =
        Trainer::new(cfg, sizes[0], sizes[1], sizes[2]).map_err(|e| anyhow::anyhow!("{e}"))?;
    let meta = CheckpointMeta {
        format: META_FORMAT.to_string(),
        scenario_hash: hash.to_string(),
        lambda: o.lambda,
        mission_slots: o.mission_slots,
        starts: o.starts.name().into(),
        elapsed_s: 0.0,
        best_score: None,
        best_slot: None,
    };
    let budget = if o.budget.is_empty() {
        RunBudget::default_slots()
    } else {
        o.budget
    };
    Ok((trainer, meta, budget))
}

/// What `config.json` records of a run.
fn run_config(
    o: &TrainOptions,
    cfg: &DqnConfig,
    hash: &str,
    budget: RunBudget,
    eval_seed: u64,
    sizes: [usize; 3],
    dep: &policy_core::Deployment,
) -> Result<RunConfig> {
    Ok(RunConfig {
        command_line: o.command_line.clone(),
        scenario_file: o.scenario.display().to_string(),
        scenario_hash: hash.to_string(),
        seed: cfg.seed,
        lambda: o.lambda,
        mode: if o.mission_slots.is_some() {
            "mission"
        } else {
            "paper"
        }
        .into(),
        mission_slots: o.mission_slots,
        starts: o.starts.name().into(),
        seed_streams: host_common::seeds::describe(Some(cfg.seed), None),
        budget,
        eval_every: o.eval_every,
        eval_episodes: o.eval_episodes,
        eval_seed,
        device: match (cfg.engine, cfg.device) {
            (_, ComputeDevice::Cpu) | (Engine::Native, _) => "cpu".into(),
            (Engine::Burn, ComputeDevice::Cuda(i)) => format!("cuda:{i}"),
            (Engine::Burn, ComputeDevice::Wgpu) => "wgpu".into(),
        },
        dqn: cfg.clone(),
        sizes,
        scenario_config: serde_json::to_value(dep.config)?,
        version: env!("CARGO_PKG_VERSION").into(),
    })
}

fn progress_bar(budget: &RunBudget, quiet: bool) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let (len, unit) = if let Some(s) = budget.slots {
        (s, "slots")
    } else if let Some(e) = budget.episodes {
        (e, "episodes")
    } else {
        (budget.minutes.map_or(0, |m| (m * 60.0) as u64), "s")
    };
    let bar = ProgressBar::new(len);
    bar.set_style(
        ProgressStyle::with_template(&format!(
            "[{{bar:24}}] {{pos}}/{{len}} {unit} {{elapsed_precise}} eta {{eta}} | {{msg}}"
        ))
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    bar
}

struct RunCallbacks<'a> {
    dep: &'a Deployment,
    lambda: f32,
    eval: EvalSettings,
    eval_every: u64,
    next_eval: u64,
    budget: RunBudget,
    started: Instant,
    elapsed_before: f64,
    meta: CheckpointMeta,
    out: PathBuf,
    metrics: csv::Writer<std::fs::File>,
    eval_file: csv::Writer<std::fs::File>,
    recent: VecDeque<(f64, f64, f64)>,
    bar: ProgressBar,
    checkpoint_replay: bool,
    last_eval: Option<PolicyResult>,
    last_eval_slot: Option<u64>,
    error: Option<anyhow::Error>,
}

impl RunCallbacks<'_> {
    fn wall_s(&self) -> f64 {
        self.elapsed_before + self.started.elapsed().as_secs_f64()
    }

    /// Greedy evaluation on the held-out episodes; writes `best.ckpt` on a new best score and
    /// always `latest.ckpt`.
    fn evaluate_and_checkpoint(&mut self, trainer: &Trainer) -> Result<()> {
        let c = trainer.counters();
        let mut policy = DqnPolicy::new(trainer.learner().online().clone());
        let r = eval::evaluate(self.dep, &mut policy, "dqn".into(), &self.eval, || {})?;
        let score = r.ergodic_age + f64::from(self.lambda) * r.ergodic_power_mw;
        let best = self.meta.best_score.is_none_or(|b| score < b);
        self.meta.elapsed_s = self.wall_s();
        if best {
            self.meta.best_score = Some(score);
            self.meta.best_slot = Some(c.global_slot);
            save_checkpoint_with_meta(
                trainer,
                &self.out.join("best.ckpt"),
                false,
                &serde_json::to_string(&self.meta)?,
            )
            .context("writing best.ckpt")?;
        }
        save_checkpoint_with_meta(
            trainer,
            &self.out.join("latest.ckpt"),
            self.checkpoint_replay,
            &serde_json::to_string(&self.meta)?,
        )
        .context("writing latest.ckpt")?;
        rows::append(
            &mut self.eval_file,
            &EvalRow {
                global_slot: c.global_slot,
                episode: c.episode,
                wall_s: self.meta.elapsed_s,
                age: r.ergodic_age,
                power: r.ergodic_power_mw,
                reward: r.reward_per_episode,
                length: r.episode_len,
                score,
                best: u8::from(best),
            },
        )?;
        self.last_eval = Some(r);
        self.last_eval_slot = Some(c.global_slot);
        Ok(())
    }

    fn message(&self, m: &EpisodeMetrics) -> String {
        let n = self.recent.len().max(1) as f64;
        let (r, a, p) = self.recent.iter().fold((0.0, 0.0, 0.0), |s, x| {
            (s.0 + x.0 / n, s.1 + x.1 / n, s.2 + x.2 / n)
        });
        let best = self
            .meta
            .best_score
            .map_or_else(|| "-".to_string(), |b| format!("{b:.3}"));
        format!(
            "ep {} reward {r:.1} age {a:.2} power {p:.4} | eps {:.3} loss {} | {:.0} slots/s | best {best}",
            m.episode,
            m.epsilon,
            m.loss.map_or_else(|| "-".to_string(), |l| format!("{l:.4}")),
            m.slots_per_s
        )
    }
}

impl Callbacks for RunCallbacks<'_> {
    fn on_episode(&mut self, m: &EpisodeMetrics, trainer: &Trainer) -> Control {
        let wall = self.wall_s();
        let res = (|| -> Result<()> {
            rows::append(&mut self.metrics, &MetricsRow::new(m, wall))?;
            if m.global_slot >= self.next_eval {
                self.evaluate_and_checkpoint(trainer)?;
                while self.next_eval <= m.global_slot {
                    self.next_eval += self.eval_every;
                }
            }
            Ok(())
        })();
        if let Err(e) = res {
            self.error = Some(e);
            return Control::Stop;
        }
        self.recent.push_back((m.reward, m.age, m.power_mw));
        if self.recent.len() > 50 {
            self.recent.pop_front();
        }
        let pos = if self.budget.slots.is_some() {
            m.global_slot
        } else if self.budget.episodes.is_some() {
            m.episode + 1
        } else {
            wall as u64
        };
        self.bar.set_position(pos);
        self.bar.set_message(self.message(m));
        if interrupted() || self.budget.reached(m.episode + 1, m.global_slot, wall) {
            Control::Stop
        } else {
            Control::Continue
        }
    }
}

/// A JSON summary of a finished run (printed by the CLI).
pub fn outcome_json(o: &RunOutcome) -> serde_json::Value {
    json!({
        "run_dir": o.run_dir.display().to_string(),
        "episodes": o.episodes,
        "slots": o.slots,
        "learn_steps": o.learn_steps,
        "wall_s": o.wall_s,
        "best_score": o.best_score,
        "best_slot": o.best_slot,
        "last_eval": o.last_eval,
    })
}

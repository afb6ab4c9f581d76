//! `host-trainer sweep`: one DQN per point of a grid of `lambda` (and optionally `U`, `K`),
//! each evaluated with the baselines, all points in one JSON.
//!
//! A point `(U, K, lambda)` trains in `OUT/u{U}_k{K}_l{lambda}/` on a scenario regenerated from
//! the base file's configuration with `U` and `K` replaced (same generator seed and k-means
//! starts; the base scenario itself when neither changes), written to `OUT/scenario_u{U}_k{K}.json`.
//! Then the DQN (its `best.ckpt`) and RW, GA, NN and Tour (at the point's `lambda`) are
//! evaluated with [`crate::eval`] on the same episodes (`--episodes`, 200 by default,
//! `--eval-seed`).

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use policy_core::config::Preset;
use serde::Serialize;
use serde_json::json;

use crate::eval::{self, EvalSettings, PolicySpec};
use crate::scenario::{self, ScenarioFile};
use crate::training::{self, RunBudget, TrainOptions};
use host_common::fsio::write_atomic;
use host_common::result::PolicyResult;

/// Everything `host-trainer sweep` needs.
#[derive(Clone, Debug)]
pub struct SweepOptions {
    /// Base scenario file.
    pub scenario: PathBuf,
    /// `lambda` values.
    pub lambdas: Vec<f32>,
    /// `U` values (`None`: the base scenario's).
    pub uavs: Option<Vec<u8>>,
    /// `K` values (`None`: the base scenario's).
    pub devices: Option<Vec<u16>>,
    /// Output folder.
    pub out: PathBuf,
    /// Training budget per point (empty = the trainer's default).
    pub budget: RunBudget,
    /// Master seed of every point's training.
    pub seed: u64,
    /// Evaluation episodes per policy and point.
    pub episodes: u32,
    /// Base seed of the evaluation episodes.
    pub eval_seed: u64,
    /// Mission mode for training and evaluation.
    pub mission_slots: Option<u32>,
    /// Options passed to every training run (hidden, engine, DQN settings).
    pub train_template: TrainOptions,
    /// Skip points whose run folder already holds a finished `best.ckpt`.
    pub reuse: bool,
    /// No progress bars.
    pub quiet: bool,
    /// Command line, for the JSON.
    pub command_line: Vec<String>,
}

/// One point of the sweep.
#[derive(Clone, Debug, Serialize)]
pub struct SweepPoint {
    /// UAVs.
    pub uavs: u8,
    /// Devices.
    pub devices: u16,
    /// Reward weight.
    pub lambda: f32,
    /// Scenario hash.
    pub scenario_hash: String,
    /// Run folder.
    pub run_dir: String,
    /// Round-robin age bound of the scenario.
    pub round_robin_age_bound: f64,
    /// Training summary.
    pub training: serde_json::Value,
    /// The DQN's evaluation.
    pub dqn: PolicyResult,
    /// RW, GA, NN, Tour on the same episodes.
    pub baselines: Vec<PolicyResult>,
    /// For each baseline: does the DQN have age and power both no worse, one strictly better?
    pub dqn_dominates: Vec<(String, bool)>,
}

/// `a` is no worse than `b` in age and power and strictly better in one.
pub fn dominates(a: &PolicyResult, b: &PolicyResult) -> bool {
    a.ergodic_age <= b.ergodic_age
        && a.ergodic_power_mw <= b.ergodic_power_mw
        && (a.ergodic_age < b.ergodic_age || a.ergodic_power_mw < b.ergodic_power_mw)
}

/// Parses a comma-separated list.
pub fn parse_list<T: std::str::FromStr>(s: &str, what: &str) -> Result<Vec<T>> {
    let v: Vec<T> = s
        .split(',')
        .map(str::trim)
        .filter(|p| !p.is_empty())
        .map(|p| {
            p.parse::<T>()
                .ok()
                .with_context(|| format!("bad {what} value `{p}`"))
        })
        .collect::<Result<_>>()?;
    if v.is_empty() {
        bail!("empty {what} list");
    }
    Ok(v)
}

/// The base scenario with `U` and `K` replaced (regenerated with the base generator's seed).
fn variant(base: &ScenarioFile, uavs: u8, devices: u16) -> Result<ScenarioFile> {
    let c0 = base.deployment.config;
    if c0.uavs == uavs && c0.devices == devices {
        return Ok(base.clone());
    }
    let mut cfg = c0;
    cfg.uavs = uavs;
    cfg.devices = devices;
    cfg.clusters = u8::try_from(cfg.default_clusters()).unwrap_or(u8::MAX);
    cfg.preset = Preset::Custom;
    cfg.validate()
        .with_context(|| format!("invalid scenario with U = {uavs}, K = {devices}"))?;
    scenario::generate(
        cfg,
        &base.generator.preset,
        base.generator.seed,
        base.generator.starts,
    )
}

fn lambda_tag(l: f32) -> String {
    format!("{l}").replace('.', "p")
}

/// Runs the sweep; writes `OUT/sweep.json` and returns its document.
pub fn run(o: &SweepOptions) -> Result<serde_json::Value> {
    let base = ScenarioFile::load(&o.scenario)?;
    for &l in &o.lambdas {
        if !l.is_finite() || l < 0.0 {
            bail!("--lambdas: every value must be finite and >= 0, got {l}");
        }
    }
    let uavs = o
        .uavs
        .clone()
        .unwrap_or_else(|| vec![base.deployment.config.uavs]);
    let ks = o
        .devices
        .clone()
        .unwrap_or_else(|| vec![base.deployment.config.devices]);
    let budget = if o.budget.is_empty() {
        RunBudget::default_slots()
    } else {
        o.budget
    };
    let n_points = uavs.len() * ks.len() * o.lambdas.len();
    std::fs::create_dir_all(&o.out)
        .with_context(|| format!("cannot create {}", o.out.display()))?;

    announce(o, &budget, uavs.len(), ks.len());

    let started = Instant::now();
    let mut points = Vec::new();
    let mut done = 0usize;
    for &u in &uavs {
        for &k in &ks {
            let file = variant(&base, u, k)?;
            let scen_path = o.out.join(format!("scenario_u{u}_k{k}.json"));
            file.save(&scen_path)?;
            let dep = &file.deployment;
            for &lambda in &o.lambdas {
                let run_dir = o.out.join(format!("u{u}_k{k}_l{}", lambda_tag(lambda)));
                let training = train_point(o, &scen_path, &run_dir, lambda, budget)?;
                let settings = EvalSettings {
                    episodes: o.episodes,
                    lambda,
                    mission_slots: o.mission_slots,
                    seed: o.eval_seed,
                };
                let specs = [
                    PolicySpec::Dqn(run_dir.clone()),
                    PolicySpec::Rw,
                    PolicySpec::Ga,
                    PolicySpec::Nn,
                    PolicySpec::Tour,
                ];
                let mut results = eval::evaluate_all(dep, &specs, &settings, o.quiet)?;
                let dqn = results.remove(0);
                let dqn_dominates = results
                    .iter()
                    .map(|b| (b.policy.clone(), dominates(&dqn, b)))
                    .collect();
                done += 1;
                eprintln!(
                    "sweep: point {done}/{n_points} U={u} K={k} lambda={lambda}: DQN age {:.3} power {:.4} mW | {} | {:.1} min elapsed",
                    dqn.ergodic_age,
                    dqn.ergodic_power_mw,
                    results
                        .iter()
                        .map(|b| format!(
                            "{} {:.3}/{:.4}",
                            b.policy, b.ergodic_age, b.ergodic_power_mw
                        ))
                        .collect::<Vec<_>>()
                        .join(", "),
                    started.elapsed().as_secs_f64() / 60.0
                );
                points.push(SweepPoint {
                    uavs: u,
                    devices: k,
                    lambda,
                    scenario_hash: format!("{:08x}", file.scenario_hash),
                    run_dir: run_dir.display().to_string(),
                    round_robin_age_bound: eval::rr_bound(dep),
                    training,
                    dqn,
                    baselines: results,
                    dqn_dominates,
                });
                write_doc(o, &base, &points, started)?;
            }
        }
    }
    write_doc(o, &base, &points, started)
}

/// The up-front estimate of a sweep's time.
fn announce(o: &SweepOptions, budget: &RunBudget, n_uavs: usize, n_ks: usize) {
    let n_points = n_uavs * n_ks * o.lambdas.len();
    let per_point_s = match (budget.minutes, budget.slots, budget.episodes) {
        (Some(m), _, _) => m * 60.0,
        (None, Some(s), _) => s as f64 / NOMINAL_SLOTS_PER_S,
        (None, None, Some(e)) => e as f64 * 55.0 / NOMINAL_SLOTS_PER_S,
        _ => 0.0,
    };
    eprintln!(
        "sweep: {n_points} point(s) ({} lambda x {} U x {} K), budget {} per point: expect about {:.0} min of training{} plus about {} s of evaluation per point",
        o.lambdas.len(),
        n_uavs,
        n_ks,
        budget.describe(),
        per_point_s * n_points as f64 / 60.0,
        if budget.minutes.is_some() {
            ""
        } else {
            " (estimated from a nominal rate; the first point gives the real one)"
        },
        (f64::from(o.episodes) * 5.0 * 0.004).ceil()
    );
}

/// Trains one point's DQN (or reuses a finished run folder with `--reuse`); what the sweep
/// records of its training.
fn train_point(
    o: &SweepOptions,
    scen_path: &std::path::Path,
    run_dir: &std::path::Path,
    lambda: f32,
    budget: RunBudget,
) -> Result<serde_json::Value> {
    let has_run = run_dir.join("latest.ckpt").is_file();
    if has_run && !o.reuse {
        bail!(
            "{} already holds a run; pass --reuse to keep finished points and resume unfinished ones, or choose another --out",
            run_dir.display()
        );
    }
    // A point is finished only when its budget is spent; an interrupted one resumes.
    let finished = has_run && training::run_finished(run_dir, &budget) == Some(true);
    Ok(if finished {
        eprintln!("sweep: reusing {} (budget spent)", run_dir.display());
        json!({"reused": true, "budget_spent": true})
    } else {
        if has_run {
            eprintln!("sweep: resuming {} (budget not spent)", run_dir.display());
        }
        let opts = TrainOptions {
            scenario: scen_path.to_path_buf(),
            lambda,
            out: run_dir.to_path_buf(),
            budget,
            seed: if has_run { None } else { Some(o.seed) },
            resume: has_run,
            mission_slots: o.mission_slots,
            quiet: o.quiet,
            command_line: o.command_line.clone(),
            ..o.train_template.clone()
        };
        let t0 = Instant::now();
        let r = training::run(&opts).with_context(|| format!("training {}", run_dir.display()))?;
        let mut v = training::outcome_json(&r);
        v["session_s"] = json!(t0.elapsed().as_secs_f64());
        v
    })
}

/// Slots per second assumed for the up-front estimate (paper preset and network, native
/// engine, one core of the development machine).
pub const NOMINAL_SLOTS_PER_S: f64 = 1_000.0;

fn write_doc(
    o: &SweepOptions,
    base: &ScenarioFile,
    points: &[SweepPoint],
    started: Instant,
) -> Result<serde_json::Value> {
    let doc = json!({
        "command": "sweep",
        "command_line": o.command_line,
        "base_scenario_file": o.scenario.display().to_string(),
        "base_scenario_hash": format!("{:08x}", base.scenario_hash),
        "mode": if o.mission_slots.is_some() { "mission" } else { "paper" },
        "mission_slots": o.mission_slots,
        "eval_episodes": o.episodes,
        "eval_seed": o.eval_seed,
        "train_seed": o.seed,
        "wall_s": started.elapsed().as_secs_f64(),
        "points": points,
        "version": env!("CARGO_PKG_VERSION"),
    });
    let path: &Path = &o.out.join("sweep.json");
    write_atomic(path, serde_json::to_string_pretty(&doc)?.as_bytes())?;
    Ok(doc)
}

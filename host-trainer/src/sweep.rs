//! `host-trainer sweep`: one DQN per point of a grid of deployments x `lambda` (and optionally
//! `U`, `K`), each evaluated with the baselines on the same test episodes, all points in one
//! JSON. The runner is [`crate::experiment`]'s, the one `reproduce` uses.
//!
//! Deployment `d` of variant `(U, K)` is the base file's configuration with `U` and `K`
//! replaced, regenerated with generator seed `seed + d` (the base scenario itself for `d = 0`
//! when neither changes), written to `OUT/scenarios/d{d}_u{U}_k{K}.json`; its DQN at `lambda`
//! trains in `OUT/d{d}_u{U}_k{K}_l{lambda}/`. Every point is evaluated on `--episodes` test
//! episodes (`--eval-seed`, `--starts`) for the DQN's `best.ckpt`, RW, GA, NN, Tour and the
//! rollout reference; the points of one `(U, K, lambda)` are then pooled over the deployments
//! with the paired verdict of the DQN against each baseline.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use policy_core::config::Preset;
use policy_core::Starts;
use serde_json::json;

use crate::eval::{EvalSettings, PolicySpec};
use crate::experiment::{self, Existing, PointResult, Runner, Scenario};
use crate::scenario::{self, ScenarioFile};
use crate::training::{RunBudget, TrainOptions};
use host_common::fsio::write_atomic;
use host_common::seeds::Stream;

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
    /// Reuse finished runs and resume unfinished ones.
    pub reuse: bool,
    /// Deployments per variant (generator seeds `seed..seed+N-1` of the base file).
    pub deployments: u32,
    /// Training runs (and point evaluations) at a time.
    pub jobs: usize,
    /// Where evaluation (and training) episodes start.
    pub starts: Starts,
    /// Evaluate the rollout reference too.
    pub rollout: bool,
    /// No progress bars.
    pub quiet: bool,
    /// Command line, for the JSON.
    pub command_line: Vec<String>,
    /// Where the training runs: here, or as Slurm array tasks.
    pub executor: crate::slurm::Executor,
}

/// Parses a comma-separated list.
pub fn parse_list<T: std::str::FromStr + PartialEq>(s: &str, what: &str) -> Result<Vec<T>> {
    if s.trim().is_empty() {
        bail!("empty {what} list");
    }
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if parts.iter().any(|p| p.is_empty()) {
        bail!("{what} `{s}` has an empty item: separate the values by single commas");
    }
    let v: Vec<T> = parts
        .iter()
        .map(|p| {
            p.parse::<T>()
                .ok()
                .with_context(|| format!("bad {what} value `{p}`"))
        })
        .collect::<Result<_>>()?;
    // Each value names one run folder: a repeated one (`5,5`, or `5,5.0`) would collide
    // with its own run half-way through the sweep.
    for (i, a) in v.iter().enumerate() {
        if let Some(j) = v.iter().skip(i + 1).position(|b| b == a) {
            let (x, y) = (parts[i], parts[i + 1 + j]);
            bail!("{what} lists `{x}` and `{y}`, the same value twice: give each value once");
        }
    }
    Ok(v)
}

/// The base scenario with `U` and `K` replaced, regenerated with generator seed `seed` (the
/// base itself when nothing changes).
pub fn variant(base: &ScenarioFile, uavs: u8, devices: u16, seed: u64) -> Result<ScenarioFile> {
    let c0 = base.deployment.config;
    if c0.uavs == uavs && c0.devices == devices && seed == base.generator.seed {
        return Ok(base.clone());
    }
    let mut cfg = c0;
    if c0.uavs != uavs || c0.devices != devices {
        cfg.uavs = uavs;
        cfg.devices = devices;
        cfg.clusters = u8::try_from(cfg.default_clusters()).unwrap_or(u8::MAX);
        cfg.preset = Preset::Custom;
    }
    // Another deployment of the same configuration keeps its preset: deployment `d` of the
    // paper preset is `host-trainer scenario --preset paper --seed (seed + d)`, as in
    // `reproduce`.
    cfg.validate()
        .with_context(|| format!("invalid scenario with U = {uavs}, K = {devices}"))?;
    scenario::generate(cfg, &base.generator.preset, seed, base.generator.starts)
}

/// What a sweep produced.
#[derive(Clone, Debug)]
pub struct SweepOutcome {
    /// The `sweep.json` document.
    pub doc: serde_json::Value,
    /// Every point, per deployment.
    pub points: Vec<PointResult>,
    /// The points pooled over the deployments.
    pub pooled: Vec<PointResult>,
    /// Slurm tasks were submitted and left running (no `--wait`): nothing evaluated yet.
    pub in_flight: bool,
}

/// Runs the sweep; writes `OUT/sweep.json` and `OUT/episodes.csv`.
pub fn run(o: &SweepOptions) -> Result<SweepOutcome> {
    let base = ScenarioFile::load(&o.scenario)?;
    for &l in &o.lambdas {
        if !l.is_finite() || l < 0.0 {
            bail!("--lambdas: every value must be finite and >= 0, got {l}");
        }
    }
    if o.deployments == 0 {
        bail!("--deployments must be at least 1");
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
    std::fs::create_dir_all(&o.out)
        .with_context(|| format!("cannot create {}", o.out.display()))?;
    let started = Instant::now();
    let mut scenarios = Vec::new();
    for d in 0..o.deployments {
        for &u in &uavs {
            for &k in &ks {
                let file = variant(&base, u, k, base.generator.seed + u64::from(d))?;
                let path = o.out.join("scenarios").join(format!("d{d}_u{u}_k{k}.json"));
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
    }
    let jobs = experiment::jobs_of(&scenarios, &o.lambdas, &o.out);
    announce(o, &budget, &jobs);
    let template = TrainOptions {
        budget,
        seed: Some(o.seed),
        mission_slots: o.mission_slots,
        starts: o.starts,
        command_line: o.command_line.clone(),
        ..o.train_template.clone()
    };
    let runner = Runner::new(o.jobs, o.reuse, Existing::Refuse, template, o.quiet);
    let gathered = experiment::train_with(&runner, &o.executor, &jobs, &o.out)?;
    if gathered.in_flight {
        return Ok(SweepOutcome {
            doc: json!({"command": "sweep", "in_flight": true}),
            points: Vec::new(),
            pooled: Vec::new(),
            in_flight: true,
        });
    }
    // Only finished points are evaluated; the others are listed in sweep.json and the error.
    let training: Vec<experiment::TrainRecord> =
        gathered.records.iter().flatten().cloned().collect();
    let jobs: Vec<experiment::Job> = jobs
        .iter()
        .zip(&gathered.records)
        .filter(|(_, r)| r.is_some())
        .map(|(j, _)| j.clone())
        .collect();
    let specs_of = |job: &experiment::Job| {
        let mut v = vec![PolicySpec::Dqn(job.run_dir.clone())];
        v.extend(experiment::baseline_specs(o.rollout));
        v
    };
    let points = runner.par_map(&jobs, |job| {
        let sc = &scenarios[job.scenario];
        let settings = EvalSettings {
            episodes: o.episodes,
            lambda: job.lambda,
            mission_slots: o.mission_slots,
            seed: o.eval_seed,
            starts: o.starts,
            stream: Stream::Test,
        };
        let name = job.name();
        let mut results = runner.evaluate(&sc.file.deployment, &specs_of(job), &settings, &name)?;
        let dqn = results.remove(0);
        let mut p = PointResult {
            deployment: Some(job.deployment),
            deployments: 1,
            uavs: job.uavs,
            devices: job.devices,
            lambda: job.lambda,
            scenario_hash: Some(format!("{:08x}", sc.file.scenario_hash)),
            dqn: Some(dqn),
            baselines: results,
            verdicts: Vec::new(),
        };
        p.compare()?;
        runner.log(format!("sweep: evaluated {name}: {}", point_line(&p)));
        Ok(p)
    })?;
    let pooled = PointResult::pooled(&points)?;
    let mut doc = sweep_doc(o, &base, &scenarios, &training, &points, &pooled, started);
    if !gathered.missing.is_empty() {
        doc["missing"] = serde_json::to_value(&gathered.missing)?;
    }
    let path: &Path = &o.out.join("sweep.json");
    write_atomic(path, serde_json::to_string_pretty(&doc)?.as_bytes())?;
    write_atomic(
        &o.out.join("episodes.csv"),
        experiment::episodes_csv(&points).as_bytes(),
    )?;
    if !gathered.missing.is_empty() {
        bail!(
            "wrote {} with the {} finished point(s); {}",
            path.display(),
            points.len(),
            crate::slurm::missing_message(&gathered.missing)
        );
    }
    Ok(SweepOutcome {
        doc,
        points,
        pooled,
        in_flight: false,
    })
}

/// The `sweep.json` document.
fn sweep_doc(
    o: &SweepOptions,
    base: &ScenarioFile,
    scenarios: &[Scenario],
    training: &[experiment::TrainRecord],
    points: &[PointResult],
    pooled: &[PointResult],
    started: Instant,
) -> serde_json::Value {
    json!({
        "command": "sweep",
        "command_line": o.command_line,
        "executor": match &o.executor {
            crate::slurm::Executor::Local => json!({"kind": "local", "jobs": o.jobs}),
            crate::slurm::Executor::Slurm(s) => json!({
                "kind": "slurm", "sbatch_args": s.sbatch_args, "parallel": s.parallel,
                "plan": crate::slurm::slurm_dir(&o.out).join("plan.jsonl").display().to_string(),
            }),
        },
        "base_scenario_file": o.scenario.display().to_string(),
        "base_scenario_hash": format!("{:08x}", base.scenario_hash),
        "deployments": o.deployments,
        "scenarios": scenarios.iter().map(|s| json!({
            "deployment": s.deployment, "uavs": s.uavs, "devices": s.devices,
            "generator_seed": s.file.generator.seed,
            "scenario_hash": format!("{:08x}", s.file.scenario_hash),
            "file": s.path.display().to_string(),
        })).collect::<Vec<_>>(),
        "mode": if o.mission_slots.is_some() { "mission" } else { "paper" },
        "mission_slots": o.mission_slots,
        "starts": o.starts.name(),
        "eval_episodes": o.episodes,
        "eval_seed": o.eval_seed,
        "train_seed": o.seed,
        "seed_streams": host_common::seeds::describe(Some(o.seed), Some(o.eval_seed)),
        "training_seeds_per_point": 1,
        "training": training,
        "points": points,
        "pooled": pooled,
        "wall_s": started.elapsed().as_secs_f64(),
        "version": env!("CARGO_PKG_VERSION"),
    })
}

/// `DQN age ± ci / power ± ci; vs ga: verdict, ...`.
pub fn point_line(p: &PointResult) -> String {
    let d = p.dqn.as_ref();
    format!(
        "DQN age {} power {} mW | {}",
        d.map_or("-".into(), |d| host_common::result::pm(
            d.ergodic_age,
            d.ci95.ergodic_age,
            3
        )),
        d.map_or("-".into(), |d| host_common::result::pm(
            d.ergodic_power_mw,
            d.ci95.ergodic_power_mw,
            4
        )),
        p.verdicts
            .iter()
            .map(|c| format!("vs {}: {}", c.b, c.verdict.word()))
            .collect::<Vec<_>>()
            .join(", ")
    )
}

/// The table of points: per point the DQN's and each baseline's age and power with their
/// intervals, and the DQN's verdict against each baseline.
pub fn table(points: &[PointResult]) -> String {
    let mut s = String::new();
    for p in points {
        s.push_str(&format!(
            "U = {}, K = {}, lambda = {}, {}\n",
            p.uavs,
            p.devices,
            p.lambda,
            match p.deployment {
                Some(d) => format!("deployment {d}"),
                None => format!("pooled over {} deployments", p.deployments),
            }
        ));
        s.push_str(&format!(
            "  {:<10} {:>18} {:>20} {:>12}\n",
            "policy", "age", "power (mW)", "DQN vs it"
        ));
        for r in p.dqn.iter().chain(&p.baselines) {
            let v = p.verdict(&r.policy).map_or("", |c| c.verdict.word());
            s.push_str(&format!(
                "  {:<10} {:>18} {:>20} {:>12}\n",
                r.policy,
                host_common::result::pm(r.ergodic_age, r.ci95.ergodic_age, 3),
                host_common::result::pm(r.ergodic_power_mw, r.ci95.ergodic_power_mw, 4),
                v
            ));
        }
    }
    s
}

/// The up-front estimate of a sweep's time.
fn announce(o: &SweepOptions, budget: &RunBudget, jobs: &[experiment::Job]) {
    let n_points = jobs.len();
    // Runs whose budget is already spent are reused, not trained (with --reuse).
    let to_train = jobs
        .iter()
        .filter(|j| !(o.reuse && crate::training::run_finished(&j.run_dir, budget) == Some(true)))
        .count();
    let per_point_s = match (budget.minutes, budget.slots, budget.episodes) {
        (Some(m), _, _) => m * 60.0,
        (None, Some(s), _) => s as f64 / NOMINAL_SLOTS_PER_S,
        (None, None, Some(e)) => e as f64 * 55.0 / NOMINAL_SLOTS_PER_S,
        _ => 0.0,
    };
    // Per test episode: about 0.2 ms per policy, and 80 ms for the rollout reference
    // (benches/evaluation.rs).
    let eval_s = f64::from(o.episodes) * (5.0 * 0.0002 + if o.rollout { 0.08 } else { 0.0 });
    eprintln!(
        "sweep: {n_points} point(s) ({} deployment(s) x variants x {} lambda), {to_train} to train, {} at a time, budget {} per run: expect about {:.0} min of training{} plus about {:.0} s of evaluation per point",
        o.deployments,
        o.lambdas.len(),
        o.jobs,
        budget.describe(),
        per_point_s * to_train.div_ceil(o.jobs.max(1)) as f64 / 60.0,
        if budget.minutes.is_some() {
            ""
        } else {
            " (estimated from a nominal rate; the first point gives the real one)"
        },
        eval_s.ceil()
    );
}

/// Slots per second assumed for the up-front estimate (paper preset and network, native
/// engine, one core of the development machine).
pub const NOMINAL_SLOTS_PER_S: f64 = 1_000.0;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::{configure, generate, Overrides};

    #[test]
    fn a_list_gives_each_value_once() {
        assert_eq!(
            parse_list::<f32>("0, 5,25", "--lambdas").unwrap(),
            [0.0, 5.0, 25.0]
        );
        for (list, twice) in [("5,5", "`5` and `5`"), ("0,5,5.0", "`5` and `5.0`")] {
            let e = parse_list::<f32>(list, "--lambdas")
                .unwrap_err()
                .to_string();
            assert!(e.contains(twice) && e.contains("--lambdas"), "{e}");
        }
        assert!(parse_list::<u8>("1,2,1", "--uavs").is_err());
        assert!(parse_list::<u8>("1,x", "--uavs").is_err());
    }

    #[test]
    fn another_deployment_is_the_scenario_of_its_seed() {
        let cfg = configure("paper", &Overrides::default()).unwrap();
        let base = generate(cfg, "paper", 1, 2).unwrap();
        let d1 = variant(&base, 2, 100, 2).unwrap();
        assert_eq!(
            d1.scenario_hash,
            generate(cfg, "paper", 2, 2).unwrap().scenario_hash
        );
        assert_ne!(d1.scenario_hash, base.scenario_hash);
        // A U or K change is a custom configuration.
        let u3 = variant(&base, 3, 100, 1).unwrap();
        assert_eq!(u3.deployment.config.preset, Preset::Custom);
        assert_eq!(
            variant(&base, 2, 100, 1).unwrap().scenario_hash,
            base.scenario_hash
        );
    }
}

//! Shipped pretrained policies: `host-trainer pack` turns a finished reproduction into a folder
//! of model blobs, and `host-trainer reproduce --pretrained DIR` regenerates every table and
//! figure from that folder without training.
//!
//! The folder (the repository ships one as `pretrained/`):
//!
//! | file | what |
//! |---|---|
//! | `manifest.json` | format [`FORMAT`], the reproduction's command line, version and plan, one entry per policy |
//! | `d{d}_l{λ}.bin` | the integer model blob of deployment `d` at `λ`, as `host-trainer export` writes it (the reproduction's scheme and calibration) |
//! | `d{d}_l{λ}.f32.bin` | its f32 sibling, written with `--reference trained`: the trained weights before rounding, the weights-only checkpoint `dqn:` and `export` read |
//! | `d0_l{λ}.curve.csv` | deployment 0's training curves (`episode,reward,age,power` per training episode, the columns of `metrics.csv` the learning-curve figure plots) |
//! | `results.json` | the reproduction's own `results.json`, the figures a `--pretrained` run must give again |
//!
//! Deployment `d` is the reproduction's: the `paper` preset generated with seed `seed + d`.
//! Every blob carries its deployment's fingerprint, so a policy cannot be loaded on another
//! scenario. Scenario variants other than the base one (`--full`) are named `d{d}_u{U}_k{K}_l{λ}`.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use serde_json::Value;

use super::{curve_jobs, load_scenarios, plan_differences, read_metrics, Fidelity, Plan};
use crate::experiment::{self, Job, TrainRecord};
use crate::export;
use crate::training::RunOutcome;
use host_common::fsio::write_atomic;

/// `format` of a pretrained folder's `manifest.json`.
pub const FORMAT: &str = "uav-aoi-pretrained/1";

/// The manifest's file name.
pub const MANIFEST: &str = "manifest.json";

/// A pretrained folder's `manifest.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Manifest {
    /// Always [`FORMAT`].
    pub format: String,
    /// The command line of the `pack` that wrote the folder.
    pub packed_by: Vec<String>,
    /// host-trainer version of the `pack`.
    pub version: String,
    /// The reproduction packed: its command line, version, fidelity, seed and plan, as its
    /// `results.json` records them.
    pub reproduction: Reproduction,
    /// One entry per trained policy.
    pub policies: Vec<Entry>,
}

/// What a manifest records of the reproduction it packs.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Reproduction {
    /// Its command line.
    pub command_line: Vec<String>,
    /// host-trainer version that trained the policies.
    pub version: String,
    /// `default`, `quick`, `full` or `test`.
    pub fidelity: String,
    /// Its seed.
    pub seed: u64,
    /// Its plan, as `results.json` has it.
    pub plan: Value,
}

/// One shipped policy.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Entry {
    /// File stem, e.g. `d0_l25`.
    pub name: String,
    /// Deployment index (scenario generator seed `seed + deployment`).
    pub deployment: u32,
    /// UAVs.
    pub uavs: u8,
    /// Devices.
    pub devices: u16,
    /// Reward weight it was trained for.
    pub lambda: f32,
    /// Mission length it was trained on (a flight policy); absent: paper episodes.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mission_slots: Option<u32>,
    /// Scenario hash of its deployment, 8 hex digits.
    pub scenario_hash: String,
    /// The integer blob.
    pub blob: String,
    /// The integer scheme of `blob` (`int8` or `16x8`).
    pub scheme: String,
    /// The f32 blob of the trained weights.
    pub weights: String,
    /// Training curves (deployment 0 only).
    pub curve: Option<String>,
    /// How the run went.
    pub training: Training,
}

/// A training run's outcome, as the report's training table shows it.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Training {
    /// Training episodes.
    pub episodes: u64,
    /// Training slots.
    pub slots: u64,
    /// Learn steps.
    pub learn_steps: u64,
    /// Training wall time (s) on the machine that trained it.
    pub wall_s: f64,
    /// Best validation score (`age + λ·power`) and the slot it was reached at.
    pub best_score: Option<f64>,
    /// Global slot of the best validation.
    pub best_slot: Option<u64>,
    /// Whether the wall-clock cap stopped the run (such a run is not packed).
    pub stopped_by_cap: bool,
}

/// The file stem of a job's policy: `d{d}_l{λ}` for the base variant, else
/// `d{d}_u{U}_k{K}_l{λ}`; `_m{T}` appended for a flight policy trained on missions of `T`
/// slots.
pub fn policy_name(job: &Job, base: (u8, u16)) -> String {
    let stem = if (job.uavs, job.devices) == base {
        format!(
            "d{}_l{}",
            job.deployment,
            experiment::lambda_tag(job.lambda)
        )
    } else {
        experiment::run_name(job.deployment, job.uavs, job.devices, job.lambda)
    };
    experiment::mission_suffix(stem, job.mission_slots)
}

/// What `pack` did.
#[derive(Clone, Debug, Serialize)]
pub struct PackSummary {
    /// The folder written.
    pub out: PathBuf,
    /// Policies packed.
    pub policies: usize,
    /// Bytes of every file written.
    pub bytes: u64,
}

/// Packs the finished reproduction in `report` (its `results.json`, scenarios and `runs/`)
/// into `out`: for every run, the integer blob and the trained weights exported with the
/// reproduction's settings, deployment 0's curves, the manifest and `results.json`.
pub fn pack(report: &Path, out: &Path, command_line: Vec<String>) -> Result<PackSummary> {
    let results_path = report.join("results.json");
    let text = std::fs::read_to_string(&results_path).with_context(|| {
        format!(
            "cannot read {} (pack needs a finished `host-trainer reproduce` report folder)",
            results_path.display()
        )
    })?;
    let doc: Value = serde_json::from_str(&text)
        .with_context(|| format!("{} is not JSON", results_path.display()))?;
    let bad = |what: &str| {
        format!(
            "{}: no valid `{what}` (not a reproduce results.json?)",
            results_path.display()
        )
    };
    let recorded = doc.get("plan").with_context(|| bad("plan"))?.clone();
    let seed = doc["seed"].as_u64().with_context(|| bad("seed"))?;
    let fidelity = doc["fidelity"]
        .as_str()
        .and_then(Fidelity::from_name)
        .with_context(|| bad("fidelity"))?;
    let variants: Vec<(u8, u16)> = serde_json::from_value(recorded["variants"].clone())
        .with_context(|| bad("plan.variants"))?;
    let base = *variants.first().with_context(|| bad("plan.variants"))?;
    let deployments = recorded["deployments"]
        .as_u64()
        .and_then(|d| u32::try_from(d).ok())
        .with_context(|| bad("plan.deployments"))?;
    // The plan as this host-trainer makes it for that reproduction: what `reproduce
    // --pretrained` will compare the manifest's with.
    let mut plan =
        Plan::with_deployments(fidelity, base, None, variants.len() > 1, Some(deployments));
    plan.starts = recorded["starts"]
        .as_str()
        .and_then(policy_core::Starts::from_name)
        .with_context(|| bad("plan.starts"))?;
    let diff = plan_differences(&plan, &recorded)?;
    if !diff.is_empty() {
        bail!(
            "{}: this host-trainer plans a {} reproduction otherwise (differs in: {}); pack it with the version that ran it ({})",
            results_path.display(),
            fidelity.name(),
            diff.join(", "),
            doc["version"].as_str().unwrap_or("?")
        );
    }
    let scenarios = load_scenarios(report, &plan)?;
    let (paper, flight) = plan.jobs(&scenarios, report);
    let curves: Vec<&Job> = curve_jobs(&plan, &paper);
    let jobs: Vec<&Job> = paper.iter().chain(&flight).collect();
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;

    let mut entries = Vec::new();
    let mut bytes = 0u64;
    let bar = indicatif::ProgressBar::new(jobs.len() as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "pack [{bar:24}] {pos}/{len} policies {elapsed_precise} eta {eta} | {msg}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    for &job in &jobs {
        let (d, uavs, devices, lambda) = (job.deployment, job.uavs, job.devices, job.lambda);
        let o = experiment::outcome_of_run_dir(&job.run_dir)
            .with_context(|| format!("{} holds no finished training run", job.run_dir.display()))?;
        if o.slots < plan.slots_of(job) {
            bail!(
                "{} stopped at {} of its {} slots (the wall-clock cap or an interruption): a failed run is not shipped; retrain it",
                job.run_dir.display(),
                o.slots,
                plan.slots_of(job)
            );
        }
        let dep = &scenarios[job.scenario].file.deployment;
        let name = policy_name(job, base);
        bar.set_message(name.clone());
        let outcome = export::export(
            &job.run_dir,
            dep,
            &out.join(format!("{name}.bin")),
            &plan.export_settings(seed, lambda, export::Reference::Trained),
        )
        .with_context(|| format!("exporting {}", job.run_dir.display()))?;
        bytes += std::fs::metadata(&outcome.blob_path)?.len();
        bytes += std::fs::metadata(&outcome.f32_blob_path)?.len();
        let curve = if curves.iter().any(|c| c.run_dir == job.run_dir) {
            let rows = read_metrics(&job.run_dir.join("metrics.csv"))?;
            let mut csv = String::from("episode,reward,age,power\n");
            for r in &rows {
                csv.push_str(&format!("{},{},{},{}\n", r[0], r[1], r[2], r[3]));
            }
            let f = format!("{name}.curve.csv");
            write_atomic(&out.join(&f), csv.as_bytes())?;
            bytes += csv.len() as u64;
            Some(f)
        } else {
            None
        };
        entries.push(Entry {
            name: name.clone(),
            deployment: d,
            uavs,
            devices,
            lambda,
            mission_slots: job.mission_slots,
            scenario_hash: crate::dqn_policy::hash_hex(dep.scenario_hash()),
            blob: format!("{name}.bin"),
            scheme: outcome.agreement.scheme.to_string(),
            weights: format!("{name}.f32.bin"),
            curve,
            training: Training {
                episodes: o.episodes,
                slots: o.slots,
                learn_steps: o.learn_steps,
                wall_s: o.wall_s,
                best_score: o.best_score,
                best_slot: o.best_slot,
                stopped_by_cap: false,
            },
        });
        bar.inc(1);
    }
    bar.finish_and_clear();
    let manifest = Manifest {
        format: FORMAT.into(),
        packed_by: command_line,
        version: env!("CARGO_PKG_VERSION").into(),
        reproduction: Reproduction {
            command_line: serde_json::from_value(doc["command_line"].clone()).unwrap_or_default(),
            version: doc["version"].as_str().unwrap_or("").into(),
            fidelity: fidelity.name().into(),
            seed,
            plan: recorded,
        },
        policies: entries,
    };
    let m = serde_json::to_string_pretty(&manifest)?;
    write_atomic(&out.join(MANIFEST), m.as_bytes())?;
    write_atomic(&out.join("results.json"), text.as_bytes())?;
    bytes += (m.len() + text.len()) as u64;
    Ok(PackSummary {
        out: out.to_path_buf(),
        policies: manifest.policies.len(),
        bytes,
    })
}

/// A pretrained folder, read and checked.
#[derive(Clone, Debug)]
pub struct Pretrained {
    /// The folder.
    pub dir: PathBuf,
    /// Its manifest.
    pub manifest: Manifest,
}

impl Pretrained {
    /// Reads `dir/manifest.json` and checks that every file it names is there.
    pub fn load(dir: &Path) -> Result<Pretrained> {
        let path = dir.join(MANIFEST);
        let text = std::fs::read_to_string(&path).with_context(|| {
            format!(
                "cannot read {} (a pretrained folder holds the manifest that `host-trainer pack` writes)",
                path.display()
            )
        })?;
        let manifest: Manifest = serde_json::from_str(&text)
            .with_context(|| format!("{}: not a pretrained manifest", path.display()))?;
        if manifest.format != FORMAT {
            bail!(
                "{}: format `{}`, this host-trainer reads `{FORMAT}`",
                path.display(),
                manifest.format
            );
        }
        for e in &manifest.policies {
            for f in [Some(&e.blob), Some(&e.weights), e.curve.as_ref()]
                .into_iter()
                .flatten()
            {
                if !dir.join(f).is_file() {
                    bail!("{}: lists {f}, which is missing", path.display());
                }
            }
        }
        Ok(Pretrained {
            dir: dir.to_path_buf(),
            manifest,
        })
    }

    /// Checks every policy of `jobs` before anything runs: both blobs parse (magic, version,
    /// CRC) and carry the fingerprint of the job's deployment, and the weights are f32.
    pub fn check_jobs(&self, jobs: &[Job], scenarios: &[experiment::Scenario]) -> Result<()> {
        for job in jobs {
            let e = self.entry(job)?;
            let dep = &scenarios[job.scenario].file.deployment;
            let hash = crate::dqn_policy::hash_hex(dep.scenario_hash());
            if e.scenario_hash != hash {
                bail!(
                    "{}: {} was trained on scenario {}, but deployment {} is {hash} here",
                    self.dir.display(),
                    e.name,
                    e.scenario_hash,
                    job.deployment
                );
            }
            crate::dqn_policy::load_network(&self.dir.join(&e.weights), dep)?;
            let blob = self.dir.join(&e.blob);
            let bytes = host_common::fsio::read_capped(
                &blob,
                host_common::fsio::MAX_BLOB_BYTES,
                "model blob",
            )?;
            policy_core::policy::QNetPolicy::from_blob(&bytes, dep)
                .map_err(|err| anyhow::anyhow!("{}: {err}", blob.display()))?;
        }
        Ok(())
    }

    /// The entry of `job`'s point.
    pub fn entry(&self, job: &Job) -> Result<&Entry> {
        self.manifest
            .policies
            .iter()
            .find(|e| {
                (e.deployment, e.uavs, e.devices) == (job.deployment, job.uavs, job.devices)
                    && e.lambda == job.lambda
                    && e.mission_slots == job.mission_slots
            })
            .with_context(|| {
                format!(
                    "{} has no policy for deployment {} (U = {}, K = {}) at λ = {}{}",
                    self.dir.display(),
                    job.deployment,
                    job.uavs,
                    job.devices,
                    job.lambda,
                    job.mission_slots
                        .map_or(String::new(), |t| format!(" trained on {t}-slot missions"))
                )
            })
    }

    /// The trained weights of `job`'s point.
    pub fn weights(&self, job: &Job) -> Result<PathBuf> {
        Ok(self.dir.join(&self.entry(job)?.weights))
    }

    /// The training record of `job`'s point, as the report's training table shows it.
    pub fn record(&self, job: &Job) -> Result<TrainRecord> {
        let e = self.entry(job)?;
        let t = &e.training;
        Ok(TrainRecord {
            deployment: e.deployment,
            uavs: e.uavs,
            devices: e.devices,
            lambda: e.lambda,
            run_dir: self.dir.join(&e.weights).display().to_string(),
            mission_slots: e.mission_slots,
            reused: false,
            resumed: false,
            outcome: Some(RunOutcome {
                run_dir: self.dir.join(&e.weights),
                episodes: t.episodes,
                slots: t.slots,
                learn_steps: t.learn_steps,
                wall_s: t.wall_s,
                best_score: t.best_score,
                best_slot: t.best_slot,
                last_eval: None,
            }),
            stopped_by_cap: t.stopped_by_cap,
        })
    }

    /// Deployment 0's training curve of `job`'s point: `[episode, reward, age, power]` rows.
    pub fn curve(&self, job: &Job) -> Result<Vec<[f64; 4]>> {
        let e = self.entry(job)?;
        let f = e
            .curve
            .as_ref()
            .with_context(|| format!("{}: {} has no training curve", self.dir.display(), e.name))?;
        let path = self.dir.join(f);
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("cannot read {}", path.display()))?;
        let mut rows = Vec::new();
        for (i, line) in text.lines().enumerate().skip(1) {
            let mut r = [0.0; 4];
            let mut parts = line.split(',');
            for v in &mut r {
                *v = parts
                    .next()
                    .and_then(|p| p.parse().ok())
                    .with_context(|| format!("{}:{}: bad row `{line}`", path.display(), i + 1))?;
            }
            rows.push(r);
        }
        Ok(rows)
    }

    /// Refuses a plan other than the one the policies were trained under
    /// (`plan_differences`) or another seed.
    pub fn check_plan(&self, plan: &Plan, seed: u64) -> Result<()> {
        let r = &self.manifest.reproduction;
        let diff = plan_differences(plan, &r.plan)?;
        if seed != r.seed || !diff.is_empty() {
            bail!(
                "{} holds the policies of `{}` ({} fidelity, seed {}); this run asks for another plan (differs in: {}{}); run `reproduce --pretrained` with that reproduction's flags, or train (drop --pretrained)",
                self.dir.display(),
                r.command_line.join(" "),
                r.fidelity,
                r.seed,
                if seed != r.seed { "seed " } else { "" },
                diff.join(", ")
            );
        }
        Ok(())
    }
}

/// The file of the reproduction's exported blob, for the byte-for-byte check of a
/// `--pretrained` run: the shipped integer blob of the export point.
pub fn shipped_blob(p: &Pretrained, job: &Job) -> Result<PathBuf> {
    Ok(p.dir.join(&p.entry(job)?.blob))
}

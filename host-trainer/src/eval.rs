//! Evaluation of policies on a scenario: the metrics table and its JSON.

use std::path::PathBuf;

use anyhow::{bail, Result};
use host_common::result::PolicyResult;
use indicatif::{ProgressBar, ProgressStyle};
use policy_core::metrics::round_robin_age_bound;
use policy_core::policy::{run_episode, Greedy, NearestNeighbour, Policy, RandomWalk, Tour};
use policy_core::rng::derive_seed;
use policy_core::{Deployment, EpisodeMode, Metrics, World};
use serde::Serialize;

/// A policy named on the command line.
#[derive(Clone, Debug, PartialEq)]
pub enum PolicySpec {
    /// Random walk.
    Rw,
    /// Greedy age.
    Ga,
    /// Nearest neighbour.
    Nn,
    /// The Tour baseline.
    Tour,
    /// A trained DQN from a run folder or checkpoint.
    Dqn(PathBuf),
    /// A model blob (int8 or f32) as the flight controller runs it.
    Blob(PathBuf),
}

impl PolicySpec {
    /// Display name.
    pub fn name(&self) -> String {
        match self {
            PolicySpec::Rw => "rw".into(),
            PolicySpec::Ga => "ga".into(),
            PolicySpec::Nn => "nn".into(),
            PolicySpec::Tour => "tour".into(),
            PolicySpec::Dqn(p) => format!("dqn:{}", p.display()),
            PolicySpec::Blob(p) => format!("blob:{}", p.display()),
        }
    }
}

/// Parses `rw,ga,nn,tour,dqn:PATH`.
pub fn parse_policies(s: &str) -> Result<Vec<PolicySpec>> {
    let mut out = Vec::new();
    for part in s.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let spec = match part {
            "rw" => PolicySpec::Rw,
            "ga" => PolicySpec::Ga,
            "nn" => PolicySpec::Nn,
            "tour" => PolicySpec::Tour,
            p if p.starts_with("dqn:") => PolicySpec::Dqn(PathBuf::from(&p[4..])),
            p if p.starts_with("blob:") => PolicySpec::Blob(PathBuf::from(&p[5..])),
            other => {
                bail!("unknown policy `{other}` (expected rw, ga, nn, tour, dqn:RUN or blob:FILE)")
            }
        };
        out.push(spec);
    }
    if out.is_empty() {
        bail!("no policy given (expected e.g. --policy rw,ga,nn,tour)");
    }
    Ok(out)
}

/// Builds a policy. `lambda` parametrises Tour; `seed` the random baselines.
pub fn make_policy(
    spec: &PolicySpec,
    dep: &Deployment,
    lambda: f32,
    seed: u64,
) -> Result<Box<dyn Policy>> {
    Ok(match spec {
        PolicySpec::Rw => Box::new(RandomWalk::new(seed)),
        PolicySpec::Ga => Box::new(Greedy),
        PolicySpec::Nn => Box::new(NearestNeighbour::new(seed)),
        PolicySpec::Tour => Box::new(Tour::new(lambda)),
        PolicySpec::Dqn(path) => crate::dqn_policy::load_policy(path, dep)?,
        PolicySpec::Blob(path) => load_blob_policy(path, dep)?,
    })
}

/// Loads a model blob as a policy. The bytes are kept for the life of the process (the
/// policy borrows them, zero copy, as on the MCU).
pub fn load_blob_policy(path: &std::path::Path, dep: &Deployment) -> Result<Box<dyn Policy>> {
    let bytes =
        host_common::fsio::read_capped(path, host_common::fsio::MAX_BLOB_BYTES, "model blob")?;
    let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
    let p = policy_core::policy::QNetPolicy::from_blob(bytes, dep)
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    Ok(Box::new(p))
}

/// Evaluation settings.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct EvalSettings {
    /// Episodes (or missions) per policy.
    pub episodes: u32,
    /// Reward weight of power.
    pub lambda: f32,
    /// Mission length; `None` runs paper episodes.
    pub mission_slots: Option<u32>,
    /// Base seed; episode `i` uses `derive_seed(seed, i)` for every policy (common random numbers).
    pub seed: u64,
}

/// Runs `policy` for the configured episodes; `tick` is called after each.
pub fn evaluate(
    dep: &Deployment,
    policy: &mut dyn Policy,
    name: String,
    s: &EvalSettings,
    mut tick: impl FnMut(),
) -> Result<PolicyResult> {
    let mode = match s.mission_slots {
        Some(t) => EpisodeMode::Mission { slots: t },
        None => EpisodeMode::Paper,
    };
    let mut world = World::new(dep, mode)?;
    world.set_lambda(s.lambda);
    let mut m = Metrics::new();
    for i in 0..s.episodes {
        run_episode(
            &mut world,
            policy,
            derive_seed(s.seed, u64::from(i)),
            &mut m,
        );
        tick();
    }
    Ok(PolicyResult::from_metrics(name, &m, world.n_uavs()))
}

/// Evaluates several policies with a progress bar.
pub fn evaluate_all(
    dep: &Deployment,
    specs: &[PolicySpec],
    s: &EvalSettings,
    quiet: bool,
) -> Result<Vec<PolicyResult>> {
    let total = u64::from(s.episodes) * specs.len() as u64;
    let bar = if quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(total)
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{prefix:>10} [{bar:30}] {pos}/{len} episodes {elapsed_precise} eta {eta}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    let mut out = Vec::new();
    for spec in specs {
        let mut p = make_policy(spec, dep, s.lambda, s.seed)?;
        bar.set_prefix(spec.name());
        out.push(evaluate(dep, p.as_mut(), spec.name(), s, || bar.inc(1))?);
    }
    bar.finish_and_clear();
    Ok(out)
}

/// The round-robin age bound of the deployment.
pub fn rr_bound(dep: &Deployment) -> f64 {
    round_robin_age_bound(
        usize::from(dep.config.clusters),
        usize::from(dep.config.uavs),
    )
}

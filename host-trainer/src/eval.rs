//! Evaluation of policies on a scenario: the metrics table and its JSON.

use std::path::PathBuf;

use anyhow::{bail, Result};
use host_common::result::{EpisodeSamples, PolicyResult};
use host_common::seeds::{episode_seed, Stream};
use indicatif::{ProgressBar, ProgressStyle};
use policy_core::metrics::round_robin_age_bound;
use policy_core::policy::{run_episode, Greedy, NearestNeighbour, Policy, RandomWalk, Tour};
use policy_core::{Deployment, EpisodeMode, Metrics, Starts, World};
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
    /// The rollout planning reference ([`crate::rollout`]): look-ahead in slots and base policy.
    Rollout {
        /// Look-ahead `H` (slots).
        horizon: u32,
        /// Base policy: `tour`, `ga` or `nn`.
        base: String,
    },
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
            PolicySpec::Rollout { horizon, base } => {
                if *horizon == crate::rollout::DEFAULT_HORIZON && base == "tour" {
                    "rollout".into()
                } else {
                    format!("rollout:{horizon}:{base}")
                }
            }
        }
    }

    /// Whether the policy is tied to one deployment (a trained network).
    pub fn is_trained(&self) -> bool {
        matches!(self, PolicySpec::Dqn(_) | PolicySpec::Blob(_))
    }

    /// Whether the trained policy's path names one network per deployment: it holds
    /// [`DEPLOYMENT_PLACEHOLDER`].
    pub fn is_per_deployment(&self) -> bool {
        match self {
            PolicySpec::Dqn(p) | PolicySpec::Blob(p) => {
                p.to_string_lossy().contains(DEPLOYMENT_PLACEHOLDER)
            }
            _ => false,
        }
    }

    /// The policy of the deployment at position `d` of the evaluation: the trained policy's
    /// path with [`DEPLOYMENT_PLACEHOLDER`] replaced by `d`; the others as they are.
    pub fn for_deployment(&self, d: usize) -> PolicySpec {
        let at = |p: &PathBuf| {
            PathBuf::from(
                p.to_string_lossy()
                    .replace(DEPLOYMENT_PLACEHOLDER, &d.to_string()),
            )
        };
        match self {
            PolicySpec::Dqn(p) => PolicySpec::Dqn(at(p)),
            PolicySpec::Blob(p) => PolicySpec::Blob(at(p)),
            other => other.clone(),
        }
    }
}

/// In a `dqn:` or `blob:` path, the position of the deployment in the evaluation (its
/// `--scenario` from 0, so 0 with a single scenario): `blob:pretrained/d{d}_l25_m200.bin`
/// flies each deployment's own blob, so that several deployments pool. A path that holds
/// these three characters literally cannot be named.
pub const DEPLOYMENT_PLACEHOLDER: &str = "{d}";

/// Parses `rollout`, `rollout:H` or `rollout:H:BASE`.
fn parse_rollout(p: &str) -> Result<PolicySpec> {
    let mut parts = p.split(':').skip(1);
    let horizon = match parts.next() {
        None => crate::rollout::DEFAULT_HORIZON,
        Some(h) => match h.parse::<u32>() {
            Ok(h) if (1..=1000).contains(&h) => h,
            _ => bail!("bad rollout horizon `{h}` in `{p}` (expected 1..=1000 slots)"),
        },
    };
    let base = parts.next().unwrap_or("tour").to_string();
    crate::rollout::Base::parse(&base, 0.0, 0)?;
    if parts.next().is_some() {
        bail!("bad rollout policy `{p}` (expected rollout, rollout:H or rollout:H:BASE)");
    }
    Ok(PolicySpec::Rollout { horizon, base })
}

/// Parses `rw,ga,nn,tour,rollout[:H[:BASE]],dqn:PATH,blob:PATH`.
pub fn parse_policies(s: &str) -> Result<Vec<PolicySpec>> {
    let mut out = Vec::new();
    for part in s.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let spec = match part {
            "rw" => PolicySpec::Rw,
            "ga" => PolicySpec::Ga,
            "nn" => PolicySpec::Nn,
            "tour" => PolicySpec::Tour,
            p if p == "rollout" || p.starts_with("rollout:") => parse_rollout(p)?,
            p if p.starts_with("dqn:") || p.starts_with("blob:") => {
                let (kind, path) = p.split_once(':').unwrap_or((p, ""));
                if path.trim().is_empty() {
                    bail!("`{p}` names no file: write {kind}:PATH");
                }
                if kind == "dqn" {
                    PolicySpec::Dqn(PathBuf::from(path))
                } else {
                    PolicySpec::Blob(PathBuf::from(path))
                }
            }
            other => {
                bail!("unknown policy `{other}` (expected rw, ga, nn, tour, rollout[:H[:BASE]], dqn:RUN or blob:FILE)")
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
        PolicySpec::Rollout { horizon, base } => Box::new(crate::rollout::Rollout::new(
            crate::rollout::Base::parse(base, lambda, seed)?,
            *horizon,
        )),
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
    /// Base seed of the episodes' stream.
    pub seed: u64,
    /// Where episodes start.
    pub starts: Starts,
    /// Which stream the episodes come from: episode `i` resets with
    /// `episode_seed(stream, seed, i)` for every policy (common random numbers).
    pub stream: Stream,
}

/// Runs `policy` for the configured episodes; `tick` is called after each.
pub fn evaluate(
    dep: &Deployment,
    policy: &mut dyn Policy,
    name: String,
    s: &EvalSettings,
    mut tick: impl FnMut(),
) -> Result<PolicyResult> {
    let mut world = eval_world(dep, s)?;
    let episodes: Vec<Metrics> = (0..s.episodes)
        .map(|i| {
            let m = run_one(&mut world, policy, s, i);
            tick();
            m
        })
        .collect();
    Ok(gather(name, &episodes, world.n_uavs()))
}

/// The world `s`'s episodes run in: its mode, `lambda` and starts.
fn eval_world(dep: &Deployment, s: &EvalSettings) -> Result<World> {
    let mode = match s.mission_slots {
        Some(t) => EpisodeMode::Mission { slots: t },
        None => EpisodeMode::Paper,
    };
    let mut world = World::new(dep, mode)?;
    world.set_lambda(s.lambda);
    world.set_starts(s.starts);
    Ok(world)
}

/// Episode `i` of `s` (its seed from the settings' stream).
fn run_one(world: &mut World, policy: &mut dyn Policy, s: &EvalSettings, i: u32) -> Metrics {
    let mut m = Metrics::new();
    run_episode(
        world,
        policy,
        episode_seed(s.stream, s.seed, u64::from(i)),
        &mut m,
    );
    m
}

/// The result of `episodes`, in episode order.
fn gather(name: String, episodes: &[Metrics], n_uavs: usize) -> PolicyResult {
    let mut all = Metrics::new();
    let mut samples = EpisodeSamples::default();
    for m in episodes {
        samples.push(m);
        all.merge(m);
    }
    PolicyResult::from_samples(name, samples, &all, n_uavs)
}

/// [`evaluate`] of `spec` with its episodes shared among `threads` threads, each with its own
/// copy of the policy; the result is [`evaluate`]'s to the bit (every policy is reset from the
/// episode's seed at its start, so an episode does not depend on the ones before it, and the
/// episodes are gathered in their order). For the slow ones, the rollout reference above all.
pub fn evaluate_split(
    dep: &Deployment,
    spec: &PolicySpec,
    s: &EvalSettings,
    threads: usize,
    tick: impl Fn() + Sync,
) -> Result<PolicyResult> {
    let n_uavs = eval_world(dep, s)?.n_uavs();
    let threads = threads.clamp(1, s.episodes.max(1) as usize);
    let next = std::sync::atomic::AtomicU32::new(0);
    let per_thread: Vec<Result<Vec<(u32, Metrics)>>> = std::thread::scope(|sc| {
        let handles: Vec<_> = (0..threads)
            .map(|_| {
                sc.spawn(|| -> Result<Vec<(u32, Metrics)>> {
                    let mut p = make_policy(spec, dep, s.lambda, s.seed)?;
                    let mut world = eval_world(dep, s)?;
                    let mut done = Vec::new();
                    loop {
                        let i = next.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                        if i >= s.episodes {
                            break;
                        }
                        done.push((i, run_one(&mut world, p.as_mut(), s, i)));
                        tick();
                    }
                    Ok(done)
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join()
                    .unwrap_or_else(|_| Err(anyhow::anyhow!("an evaluation thread panicked")))
            })
            .collect()
    });
    let mut episodes = Vec::new();
    for r in per_thread {
        episodes.extend(r?);
    }
    episodes.sort_by_key(|e| e.0);
    let episodes: Vec<Metrics> = episodes.into_iter().map(|(_, m)| m).collect();
    Ok(gather(spec.name(), &episodes, n_uavs))
}

/// Evaluates several policies with a progress bar.
pub fn evaluate_all(
    dep: &Deployment,
    specs: &[PolicySpec],
    s: &EvalSettings,
    quiet: bool,
) -> Result<Vec<PolicyResult>> {
    let mut r = evaluate_deployments(&[dep], specs, s, quiet)?;
    Ok(r.per_deployment.pop().unwrap_or_default())
}

/// The results of several policies over several deployments.
#[derive(Clone, Debug, Default)]
pub struct MultiEval {
    /// `per_deployment[d][p]`: policy `p` on deployment `d`.
    pub per_deployment: Vec<Vec<PolicyResult>>,
    /// Policy `p` pooled over the deployments (the mean of their means).
    pub pooled: Vec<PolicyResult>,
}

fn progress(total: u64, quiet: bool) -> ProgressBar {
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
    bar
}

/// Evaluates every policy on every deployment, each on the same test episodes, with one
/// progress bar. A trained policy (`dqn:`, `blob:`) belongs to one deployment: with several
/// deployments it is refused unless its path names one file per deployment
/// ([`DEPLOYMENT_PLACEHOLDER`]). Every policy of every deployment is loaded before the first
/// episode, so that a missing or foreign file is reported at once.
pub fn evaluate_deployments(
    deps: &[&Deployment],
    specs: &[PolicySpec],
    s: &EvalSettings,
    quiet: bool,
) -> Result<MultiEval> {
    if deps.len() > 1 {
        if let Some(t) = specs
            .iter()
            .find(|p| p.is_trained() && !p.is_per_deployment())
        {
            bail!(
                "{} was trained on one deployment; evaluate it with that deployment's scenario alone, or name one file per deployment with {DEPLOYMENT_PLACEHOLDER} (the position of its --scenario, from 0)",
                t.name()
            );
        }
    }
    let mut policies = Vec::new();
    for (d, dep) in deps.iter().enumerate() {
        let row: Vec<Box<dyn Policy>> = specs
            .iter()
            .map(|spec| make_policy(&spec.for_deployment(d), dep, s.lambda, s.seed))
            .collect::<Result<_>>()?;
        policies.push(row);
    }
    let bar = progress(
        u64::from(s.episodes) * specs.len() as u64 * deps.len() as u64,
        quiet,
    );
    let mut out = MultiEval::default();
    for (dep, row_policies) in deps.iter().zip(policies.iter_mut()) {
        let mut row = Vec::new();
        for (spec, p) in specs.iter().zip(row_policies.iter_mut()) {
            bar.set_prefix(spec.name());
            row.push(evaluate(dep, p.as_mut(), spec.name(), s, || bar.inc(1))?);
        }
        out.per_deployment.push(row);
    }
    bar.finish_and_clear();
    for p in 0..specs.len() {
        let parts: Vec<PolicyResult> = out
            .per_deployment
            .iter()
            .filter_map(|row| row.get(p).cloned())
            .collect();
        if let Some(r) = PolicyResult::pool(&parts) {
            out.pooled.push(r);
        }
    }
    Ok(out)
}

/// One row per episode: `policy,deployment,episode,age,power_mw,reward,len`, for every
/// result (each a policy on `deployment`, a label such as the scenario hash).
pub fn episodes_csv(rows: &[(String, &PolicyResult)]) -> String {
    let mut s = String::from("policy,deployment,episode,age,power_mw,reward,len\n");
    for (dep, r) in rows {
        for smp in &r.samples {
            for i in 0..smp.len() {
                let get = |v: &[f64]| v.get(i).copied().unwrap_or(f64::NAN);
                s.push_str(&format!(
                    "{},{},{},{},{},{},{}\n",
                    r.policy,
                    dep,
                    i,
                    get(&smp.age),
                    get(&smp.power_mw),
                    get(&smp.reward),
                    get(&smp.len)
                ));
            }
        }
    }
    s
}

/// The round-robin age bound of the deployment.
pub fn rr_bound(dep: &Deployment) -> f64 {
    round_robin_age_bound(
        usize::from(dep.config.clusters),
        usize::from(dep.config.uavs),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use policy_core::config::{Preset, ScenarioConfig};

    #[test]
    fn split_evaluation_is_the_sequential_one_to_the_bit() {
        let mut cfg = ScenarioConfig::paper();
        cfg.preset = Preset::Custom;
        cfg.grid_n = 7;
        cfg.devices = 24;
        cfg.clusters = 6;
        let dep = crate::scenario::generate(cfg, "custom", 5, 2)
            .unwrap()
            .deployment;
        for mission_slots in [None, Some(60)] {
            let s = EvalSettings {
                episodes: 9,
                lambda: 25.0,
                mission_slots,
                seed: 3,
                starts: Starts::Random,
                stream: Stream::Test,
            };
            for spec in [
                PolicySpec::Rw,
                PolicySpec::Nn,
                PolicySpec::Tour,
                PolicySpec::Rollout {
                    horizon: 4,
                    base: "tour".into(),
                },
            ] {
                let mut p = make_policy(&spec, &dep, s.lambda, s.seed).unwrap();
                let one = evaluate(&dep, p.as_mut(), spec.name(), &s, || {}).unwrap();
                for threads in [1, 2, 4] {
                    let split = evaluate_split(&dep, &spec, &s, threads, || {}).unwrap();
                    assert_eq!(
                        serde_json::to_value(&split).unwrap(),
                        serde_json::to_value(&one).unwrap(),
                        "{} over {threads} threads, missions {mission_slots:?}",
                        spec.name()
                    );
                }
            }
        }
    }
}

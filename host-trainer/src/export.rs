//! `host-trainer export`: post-training int8 quantisation of a trained checkpoint into a
//! flashable model blob, calibrated on rollouts of the scenario, with an agreement check.
//!
//! Seeds and starts: calibration rollouts start from the depots (perturbed by the calibration
//! epsilon; the committed fixtures were calibrated so), the agreement and perturbed rollouts
//! from random starts ([`policy_core::Starts::Random`]). Calibration rollouts use `derive_seed(seed ^ CALIBRATION_STREAM, i)`, the agreement
//! rollouts are `host-trainer eval`'s test episodes of `seed` (the test stream of
//! [`host_common::seeds`]) and the perturbed agreement rollouts
//! `derive_seed(seed ^ PERTURBED_STREAM, i)`, so no two share an episode.
//!
//! Paper episodes start every UAV at its depot, so greedy rollouts of a deterministic policy
//! repeat one trajectory. Calibration therefore follows the float policy but takes a random
//! legal action with probability `calib_epsilon` (it covers the states around the greedy
//! trajectory), and the check reports agreement twice: on the greedy trajectories (the
//! policy as it flies) and on held-out perturbed ones (states it has not calibrated on).

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use host_common::result::Figure;
use policy_core::blob::Blob;
use policy_core::nn::Network;
use policy_core::policy::{Policy, QNetPolicy};
use policy_core::rng::derive_seed;
use policy_core::{Deployment, EpisodeMode, Metrics, World, MAX_OBS};
use serde::Serialize;

use crate::dqn_policy::load_network;
use crate::quant::{self, QuantConfig, QuantReport, Scheme};
use host_common::fsio::write_atomic;

/// Stream tag separating calibration episodes from evaluation episodes.
pub const CALIBRATION_STREAM: u64 = 0xCA11_B000;

/// Stream tag of the perturbed agreement rollouts.
pub const PERTURBED_STREAM: u64 = 0x9E27_0B00;

/// Default probability of a random legal action in a calibration rollout.
pub const DEFAULT_CALIB_EPSILON: f64 = 0.1;

/// Probability of a random legal action in the perturbed agreement rollouts.
pub const PERTURBED_EPSILON: f64 = 0.1;

/// What `export` does.
#[derive(Clone, Debug)]
pub struct ExportSettings {
    /// Paper-mode episodes of float rollouts whose observations calibrate activations.
    pub calib_episodes: u32,
    /// Probability of a random legal action in a calibration rollout (0 = greedy).
    pub calib_epsilon: f64,
    /// Where the calibration rollouts start.
    pub calib_starts: policy_core::Starts,
    /// Episodes of the agreement check (integer vs float).
    pub eval_episodes: u32,
    /// Recharge missions of the agreement check.
    pub mission_episodes: u32,
    /// Slots per mission.
    pub mission_slots: u32,
    /// The integer scheme written (the other one is measured too).
    pub scheme: Scheme,
    /// What the `.f32.bin` reference holds.
    pub reference: Reference,
    /// Reward weight (only for the reward column of the check).
    pub lambda: f32,
    /// Base seed.
    pub seed: u64,
    /// Also write a `.rs` file with a `static` byte array.
    pub rust: bool,
}

/// One comparison of the integer network with the float one, on one set of episodes.
#[derive(Clone, Debug, Serialize)]
pub struct Check {
    /// Episodes compared (random starts, the test stream of the export's seed).
    pub episodes: u32,
    /// Slots per episode for recharge missions; `None` for paper-mode episodes.
    pub mission_slots: Option<u32>,
    /// Decisions compared (along the float policy's trajectories).
    pub decisions: u64,
    /// Decisions where the integer network picked the same action.
    pub agreed: u64,
    /// `agreed / decisions`.
    pub agreement: f64,
    /// The integer network's error on the float policy's top-two Q difference, 99th
    /// percentile over the decisions: `|(q_int[a1] - q_int[a2]) - (q[a1] - q[a2])|`.
    pub int_error_p99: f64,
    /// Decisions whose top-two legal float gap is below `int_error_p99`: ties that the
    /// integer network cannot resolve and that cost at most that gap.
    pub near_ties: u64,
    /// `near_ties / decisions`.
    pub near_tie_share: f64,
    /// Agreement on the other decisions.
    pub decisive_agreement: f64,
    /// Float Q lost by the integer network's action, `q[a_float] - q[a_int]`: mean over
    /// all decisions.
    pub mean_regret: f64,
    /// The same, largest.
    pub max_regret: f64,
    /// Ergodic age of the float policy (own trajectories).
    pub float_age: f64,
    /// Ergodic age of the integer policy (own trajectories).
    pub int_age: f64,
    /// Ergodic power of the float policy (mW).
    pub float_power_mw: f64,
    /// Ergodic power of the integer policy (mW).
    pub int_power_mw: f64,
    /// `(int - float) / float` of the ergodic age.
    pub rel_delta_age: f64,
    /// `(int - float) / float` of the ergodic power.
    pub rel_delta_power: f64,
    /// 95 % half-widths: float age, integer age, float power, integer power.
    pub ci95: [f64; 4],
    /// Integer minus float on the same episodes (paired): age, then power, each with its
    /// interval and whether the difference is significant at 5 %.
    pub paired: [host_common::stats::Paired; 2],
}

/// Agreement of one integer scheme's network with one float network.
#[derive(Clone, Debug, Serialize)]
pub struct AgreementSummary {
    /// The scheme checked.
    pub scheme: Scheme,
    /// Which f32 network it is compared with: `grid` (its own weights in f32, what the grid
    /// reference `.f32.bin` holds) or `trained` (the checkpoint's weights before rounding).
    pub against: &'static str,
    /// On `host-trainer eval`'s paper-mode test episodes (random starts).
    #[serde(flatten)]
    pub test: Check,
    /// On recharge missions (random starts, the same test stream), as `firmware-sim run`
    /// flies them.
    pub missions: Check,
    /// Decisions compared along held-out perturbed float trajectories (a random legal
    /// action with probability [`PERTURBED_EPSILON`]).
    pub perturbed_decisions: u64,
    /// Of those, decisions where the integer network picked the float network's action.
    pub perturbed_agreed: u64,
    /// `perturbed_agreed / perturbed_decisions`.
    pub perturbed_agreement: f64,
}

/// The outcome of an export.
#[derive(Clone, Debug, Serialize)]
pub struct ExportOutcome {
    /// The int8 blob written.
    pub blob_path: PathBuf,
    /// The f32 reference blob written beside it.
    pub f32_blob_path: PathBuf,
    /// Bytes of the int8 blob.
    pub blob_len: usize,
    /// Parameters of the network.
    pub params: usize,
    /// Quantisation details.
    pub report: QuantReport,
    /// What the `.f32.bin` reference holds.
    pub reference: Reference,
    /// The written scheme against the reference.
    pub agreement: AgreementSummary,
    /// The other comparisons, so one export compares both schemes: with the grid reference,
    /// the written scheme against the trained weights, then the other scheme (measured, not
    /// written) against its own grid and against the trained weights; with the trained
    /// reference, the other scheme against the trained weights.
    pub others: Vec<AgreementSummary>,
}

/// With probability `epsilon`, a uniformly random legal action of `m`.
fn explore(
    rng: &mut quant::SplitMix64,
    epsilon: f64,
    w: &World,
    m: &policy_core::ActionMask,
) -> Option<policy_core::Action> {
    if epsilon <= 0.0 || f64::from(rng.next_f32()) >= epsilon {
        return None;
    }
    let legal: Vec<usize> = (0..w.n_actions())
        .filter(|&a| m.is_legal_index(a))
        .collect();
    let pick = *legal.get((rng.next_u64() % legal.len().max(1) as u64) as usize)?;
    policy_core::Action::from_index(pick, w.n_clusters())
}

/// Records the observation of every decision of a rollout of `inner`, which takes a
/// random legal action instead with probability `epsilon`.
struct Recorder<'a> {
    inner: QNetPolicy<'a>,
    obs: &'a mut Vec<Vec<f32>>,
    epsilon: f64,
    rng: quant::SplitMix64,
}

impl Policy for Recorder<'_> {
    fn name(&self) -> &'static str {
        "recorder"
    }
    fn decide(&mut self, w: &World, u: usize, m: &policy_core::ActionMask) -> policy_core::Action {
        let mut o = [0.0f32; MAX_OBS];
        let n = w.observe(u, &mut o);
        self.obs.push(o[..n].to_vec());
        let a = self.inner.decide(w, u, m);
        explore(&mut self.rng, self.epsilon, w, m).unwrap_or(a)
    }
}

/// What one compared decision looked like.
#[derive(Clone, Copy, Debug)]
struct Decision {
    /// Both networks chose the same action.
    agreed: bool,
    /// Top-two legal float gap.
    gap: f64,
    /// The integer network's error on that difference.
    error: f64,
    /// Float Q lost by the integer network's action.
    regret: f64,
}

/// Compares the integer network with float on the float policy's decisions (which take a
/// random legal action instead with probability `epsilon`).
struct Comparator<'a> {
    float: QNetPolicy<'a>,
    int: QNetPolicy<'a>,
    seen: Vec<Decision>,
    epsilon: f64,
    rng: quant::SplitMix64,
}

impl<'a> Comparator<'a> {
    fn new(float: QNetPolicy<'a>, int: QNetPolicy<'a>, epsilon: f64, seed: u64) -> Self {
        Comparator {
            float,
            int,
            seen: Vec::new(),
            epsilon,
            rng: quant::SplitMix64::new(seed),
        }
    }

    fn decisions(&self) -> u64 {
        self.seen.len() as u64
    }

    fn agreed(&self) -> u64 {
        self.seen.iter().filter(|d| d.agreed).count() as u64
    }

    /// `agreed / decisions` (1.0 when nothing was compared).
    fn agreement(&self) -> f64 {
        quant::ratio(self.agreed(), self.decisions())
    }

    /// Records one decision of `w`'s UAV `u`: both choices, the float gap, the integer
    /// error on it and the regret.
    fn record(&mut self, w: &World, u: usize, m: &policy_core::ActionMask) -> policy_core::Action {
        let a = self.float.decide(w, u, m);
        let b = self.int.decide(w, u, m);
        let mut o = [0.0f32; MAX_OBS];
        let n = w.observe(u, &mut o);
        let na = w.n_actions();
        let (mut qf, mut qi) = (vec![0.0f32; na], vec![0.0f32; na]);
        let ok = self.float.network().q_values(&o[..n], &mut qf).is_ok()
            && self.int.network().q_values(&o[..n], &mut qi).is_ok();
        let mut legal: Vec<usize> = (0..na).filter(|&i| m.is_legal_index(i)).collect();
        legal.sort_by(|&x, &y| qf[y].total_cmp(&qf[x]));
        let l = w.n_clusters();
        let q_of = |q: &[f32], act: policy_core::Action| {
            q.get(act.index(l)).map_or(0.0, |&v| f64::from(v))
        };
        let (gap, error) = match (ok, legal.first(), legal.get(1)) {
            (true, Some(&a1), Some(&a2)) => {
                let df = f64::from(qf[a1]) - f64::from(qf[a2]);
                let di = f64::from(qi[a1]) - f64::from(qi[a2]);
                (df, (di - df).abs())
            }
            _ => (f64::INFINITY, 0.0),
        };
        self.seen.push(Decision {
            agreed: a == b,
            gap,
            error,
            regret: if ok {
                (q_of(&qf, a) - q_of(&qf, b)).max(0.0)
            } else {
                0.0
            },
        });
        explore(&mut self.rng, self.epsilon, w, m).unwrap_or(a)
    }
}

impl Policy for Comparator<'_> {
    fn name(&self) -> &'static str {
        "compare"
    }
    fn decide(&mut self, w: &World, u: usize, m: &policy_core::ActionMask) -> policy_core::Action {
        self.record(w, u, m)
    }
}

/// The [`Check`] of `float` against `int` on the episodes of `settings`: the agreement along
/// the float policy's trajectories, then each policy on its own trajectories (through
/// `host-trainer eval`'s code path, so its figures are `eval`'s of each blob, bit for bit).
fn check(
    dep: &Deployment,
    float: QNetPolicy<'_>,
    int: QNetPolicy<'_>,
    settings: &crate::eval::EvalSettings,
) -> Result<Check> {
    let mut cmp = Comparator::new(float, int, 0.0, settings.seed);
    let mf = crate::eval::evaluate(dep, &mut cmp, "f32".into(), settings, || {})?;
    let mut int_only = int;
    let mi = crate::eval::evaluate(dep, &mut int_only, "int".into(), settings, || {})?;
    let mut errors: Vec<f64> = cmp.seen.iter().map(|d| d.error).collect();
    errors.sort_by(f64::total_cmp);
    let p99 = errors
        .get((errors.len() * 99).div_ceil(100).saturating_sub(1))
        .copied()
        .unwrap_or(0.0);
    let near = cmp.seen.iter().filter(|d| d.gap < p99).count() as u64;
    let decisive: Vec<&Decision> = cmp.seen.iter().filter(|d| d.gap >= p99).collect();
    let decisive_agreed = decisive.iter().filter(|d| d.agreed).count() as u64;
    let regrets = cmp.seen.iter().map(|d| d.regret);
    let rel = |a: f64, b: f64| if b == 0.0 { 0.0 } else { (a - b) / b };
    Ok(Check {
        episodes: settings.episodes,
        mission_slots: settings.mission_slots,
        decisions: cmp.decisions(),
        agreed: cmp.agreed(),
        agreement: cmp.agreement(),
        int_error_p99: p99,
        near_ties: near,
        near_tie_share: quant::ratio(near, cmp.decisions()),
        decisive_agreement: quant::ratio(decisive_agreed, decisive.len() as u64),
        mean_regret: regrets.clone().sum::<f64>() / cmp.seen.len().max(1) as f64,
        max_regret: regrets.fold(0.0, f64::max),
        float_age: mf.ergodic_age,
        int_age: mi.ergodic_age,
        float_power_mw: mf.ergodic_power_mw,
        int_power_mw: mi.ergodic_power_mw,
        rel_delta_age: rel(mi.ergodic_age, mf.ergodic_age),
        rel_delta_power: rel(mi.ergodic_power_mw, mf.ergodic_power_mw),
        ci95: [
            mf.ci95.ergodic_age,
            mi.ci95.ergodic_age,
            mf.ci95.ergodic_power_mw,
            mi.ci95.ergodic_power_mw,
        ],
        paired: [
            mi.paired(&mf, Figure::Age).map_err(anyhow::Error::msg)?,
            mi.paired(&mf, Figure::Power).map_err(anyhow::Error::msg)?,
        ],
    })
}

fn rollouts(
    dep: &Deployment,
    p: &mut dyn Policy,
    episodes: u32,
    seed: impl Fn(u32) -> u64,
    lambda: f32,
    starts: policy_core::Starts,
) -> Result<Metrics> {
    let mut w = World::new(dep, EpisodeMode::Paper)?;
    w.set_lambda(lambda);
    w.set_starts(starts);
    let mut m = Metrics::new();
    for i in 0..episodes {
        policy_core::policy::run_episode(&mut w, p, seed(i), &mut m);
    }
    Ok(m)
}

/// Blobs and checks of one quantisation, before anything is written.
#[derive(Clone, Debug)]
pub struct Quantisation {
    /// The int8 blob.
    pub int_blob: Vec<u8>,
    /// The f32 reference blob.
    pub f32_blob: Vec<u8>,
    /// Scales and sizes.
    pub report: QuantReport,
    /// What the f32 blob holds.
    pub reference: Reference,
    /// The written scheme against the reference.
    pub agreement: AgreementSummary,
    /// The other comparisons ([`ExportOutcome::others`]).
    pub others: Vec<AgreementSummary>,
}

/// What the `.f32.bin` reference blob written beside the integer blob holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Reference {
    /// The integer blob's own weights and biases in f32 (each weight its int8 code times its
    /// channel's scale): the float network the integer one rounds only the activations of,
    /// so the float policy evaluated is the one that is flashed. The default.
    Grid,
    /// The checkpoint's weights as trained, before rounding.
    Trained,
}

impl Reference {
    /// `grid` or `trained`.
    pub fn name(self) -> &'static str {
        match self {
            Reference::Grid => "grid",
            Reference::Trained => "trained",
        }
    }

    /// The reference named `s`.
    pub fn parse(s: &str) -> Result<Reference, String> {
        [Reference::Grid, Reference::Trained]
            .into_iter()
            .find(|r| r.name() == s)
            .ok_or_else(|| format!("unknown reference `{s}` (expected grid or trained)"))
    }
}

/// Quantises trained f32 `layers` for `dep`: calibration on greedy float rollouts, int8
/// blob, and the agreement check over `eval_episodes` rollouts. Deterministic.
pub fn quantise_layers(
    layers: &[quant::FloatLayer],
    dep: &Deployment,
    s: &ExportSettings,
) -> Result<Quantisation> {
    if s.calib_episodes == 0 {
        bail!("--calib-episodes must be at least 1");
    }
    if !(0.0..=1.0).contains(&s.calib_epsilon) {
        bail!("--calib-epsilon must be in [0, 1], got {}", s.calib_epsilon);
    }
    if s.eval_episodes == 0 {
        bail!("--eval-episodes must be at least 1 (the agreement is measured on them)");
    }
    if s.mission_episodes == 0 || s.mission_slots == 0 {
        bail!("--missions and --mission-slots must be at least 1 (the mission agreement is measured on them)");
    }
    if !s.lambda.is_finite() || s.lambda < 0.0 {
        bail!("--lambda must be a finite number >= 0, got {}", s.lambda);
    }
    let fp = dep.fingerprint();
    let trained_blob = quant::write_f32_blob(&fp, layers)
        .map_err(|e| anyhow::anyhow!("writing the f32 blob: {e}"))?;
    let trained_parsed = Blob::parse(&trained_blob).context("re-reading the f32 blob")?;
    let trained = QNetPolicy::new(*trained_parsed.network());

    // Calibration rollouts of the trained policy.
    let mut calib = Vec::new();
    {
        let mut rec = Recorder {
            inner: trained,
            obs: &mut calib,
            epsilon: s.calib_epsilon,
            rng: quant::SplitMix64::new(s.seed ^ CALIBRATION_STREAM),
        };
        rollouts(
            dep,
            &mut rec,
            s.calib_episodes,
            |i| derive_seed(s.seed ^ CALIBRATION_STREAM, u64::from(i)),
            s.lambda,
            s.calib_starts,
        )?;
    }
    let steps = input_steps(dep)?;
    let quantise = |scheme: Scheme| -> Result<quant::Quantised> {
        let cfg = QuantConfig {
            scheme,
            ..QuantConfig::default()
        };
        quant::quantise(&fp, layers, &calib, &steps, &cfg)
            .map_err(|e| anyhow::anyhow!("{scheme} quantisation failed: {e}"))
    };
    let other = match s.scheme {
        Scheme::Int8 => Scheme::Int16x8,
        Scheme::Int16x8 => Scheme::Int8,
    };
    let (q, q_other) = (quantise(s.scheme)?, quantise(other)?);
    let f32_blob = reference_blob(&fp, &trained_blob, &q, s.reference)?;
    let f32_parsed = Blob::parse(&f32_blob).context("re-reading the f32 reference blob")?;
    let float = QNetPolicy::new(*f32_parsed.network());
    let agreement = agreement_of(dep, float, &q.blob, s.reference.name(), s)?;
    let mut others = Vec::new();
    if s.reference == Reference::Grid {
        others.push(agreement_of(dep, trained, &q.blob, "trained", s)?);
    }
    let other_blob = reference_blob(&fp, &trained_blob, &q_other, s.reference)?;
    let other_parsed = Blob::parse(&other_blob).context("re-reading the f32 reference blob")?;
    let other_float = QNetPolicy::new(*other_parsed.network());
    others.push(agreement_of(
        dep,
        other_float,
        &q_other.blob,
        s.reference.name(),
        s,
    )?);
    if s.reference == Reference::Grid {
        others.push(agreement_of(dep, trained, &q_other.blob, "trained", s)?);
    }
    Ok(Quantisation {
        int_blob: q.blob,
        f32_blob,
        report: q.report,
        reference: s.reference,
        agreement,
        others,
    })
}

/// The f32 reference blob of quantisation `q`: its own weights (grid) or the trained ones.
fn reference_blob(
    fp: &policy_core::blob::Fingerprint,
    trained: &[u8],
    q: &quant::Quantised,
    reference: Reference,
) -> Result<Vec<u8>> {
    match reference {
        Reference::Trained => Ok(trained.to_vec()),
        Reference::Grid => quant::write_f32_blob(fp, &q.dequantised)
            .map_err(|e| anyhow::anyhow!("writing the f32 reference blob: {e}")),
    }
}

/// The agreement of the integer blob `int_blob` with `float` (see [`AgreementSummary`]).
fn agreement_of(
    dep: &Deployment,
    float: QNetPolicy<'_>,
    int_blob: &[u8],
    against: &'static str,
    s: &ExportSettings,
) -> Result<AgreementSummary> {
    let parsed = Blob::parse(int_blob).context("re-reading the integer blob")?;
    let scheme = match parsed.network() {
        Network::Int8(_) => Scheme::Int8,
        Network::Int16x8(_) => Scheme::Int16x8,
        Network::F32(_) => bail!("the quantiser did not produce an integer network"),
    };
    let int = QNetPolicy::new(*parsed.network());
    // The check runs on `host-trainer eval`'s test episodes (random starts, test stream of
    // `seed`), paper mode and missions.
    let mut settings = crate::eval::EvalSettings {
        episodes: s.eval_episodes,
        lambda: s.lambda,
        mission_slots: None,
        seed: s.seed,
        starts: policy_core::Starts::Random,
        stream: host_common::seeds::Stream::Test,
    };
    let test = check(dep, float, int, &settings)?;
    settings.episodes = s.mission_episodes;
    settings.mission_slots = Some(s.mission_slots);
    let missions = check(dep, float, int, &settings)?;
    let mut perturbed = Comparator::new(float, int, PERTURBED_EPSILON, s.seed ^ PERTURBED_STREAM);
    rollouts(
        dep,
        &mut perturbed,
        s.eval_episodes,
        |i| derive_seed(s.seed ^ PERTURBED_STREAM, u64::from(i)),
        s.lambda,
        policy_core::Starts::Random,
    )?;
    Ok(AgreementSummary {
        scheme,
        against,
        test,
        missions,
        perturbed_decisions: perturbed.decisions(),
        perturbed_agreed: perturbed.agreed(),
        perturbed_agreement: perturbed.agreement(),
    })
}

/// The f32 layers stored in an f32 model blob.
pub fn layers_of_f32_blob(bytes: &[u8]) -> Result<Vec<quant::FloatLayer>> {
    let blob = Blob::parse(bytes)?;
    let Network::F32(net) = blob.network() else {
        bail!("not an f32 blob (the int8 one cannot be re-quantised)");
    };
    let floats = |b: &[u8]| -> Vec<f32> {
        b.chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect()
    };
    Ok(net
        .layers()
        .iter()
        .map(|l| (floats(l.weights()), floats(l.bias())))
        .collect())
}

/// Quantises the checkpoint at `checkpoint` (a file or run folder) for `dep` and writes the
/// int8 blob to `out` (plus `out` with extension `f32.bin`, and `.rs` with `rust`).
pub fn export(
    checkpoint: &Path,
    dep: &Deployment,
    out: &Path,
    s: &ExportSettings,
) -> Result<ExportOutcome> {
    let (mlp, _meta) = load_network(checkpoint, dep)?;
    let q = quantise_layers(&mlp.to_layers(), dep, s)?;
    write_atomic(out, &q.int_blob)?;
    let f32_path = out.with_extension("f32.bin");
    write_atomic(&f32_path, &q.f32_blob)?;
    if s.rust {
        write_atomic(
            &out.with_extension("rs"),
            rust_source(&q.int_blob, out).as_bytes(),
        )?;
    }
    Ok(ExportOutcome {
        blob_path: out.to_path_buf(),
        f32_blob_path: f32_path,
        blob_len: q.int_blob.len(),
        params: q.report.n_params,
        report: q.report,
        reference: q.reference,
        agreement: q.agreement,
        others: q.others,
    })
}

/// A Rust source file holding the blob as a `static` byte array.
pub fn rust_source(blob: &[u8], from: &Path) -> String {
    let mut s = format!(
        "// Model blob exported by `host-trainer export` ({}); {} bytes.\n// Parse with `policy_core::blob::Blob::parse(&POLICY_BLOB)`.\npub static POLICY_BLOB: [u8; {}] = [\n",
        from.display(),
        blob.len(),
        blob.len()
    );
    for chunk in blob.chunks(16) {
        s.push_str("   ");
        for b in chunk {
            s.push_str(&format!(" 0x{b:02x},"));
        }
        s.push('\n');
    }
    s.push_str("];\n");
    s
}

/// `steps` as distinct values with their counts in order of first appearance, e.g.
/// `10 x4, 200 x4, 30 x25, 1 x25` (the observation layout's groups).
pub fn steps_summary(steps: &[u8]) -> String {
    let mut groups: Vec<(u8, usize)> = Vec::new();
    for &k in steps {
        match groups.iter_mut().find(|(v, _)| *v == k) {
            Some((_, n)) => *n += 1,
            None => groups.push((k, 1)),
        }
    }
    groups
        .iter()
        .map(|(v, n)| format!("{v} x{n}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Codes per unit of each observation feature of `dep`: the largest multiple of the
/// feature's denominator (`World::observation_denominators`) up to 255, so the feature is
/// exact and every feature has nearly the same scale (about 1/255: a feature on a much
/// coarser scale than the others would make its weights, folded per row with the input
/// scales, lose their precision instead); 255 for a denominator above 255.
pub fn input_steps(dep: &Deployment) -> Result<Vec<u8>> {
    let w = World::new(dep, EpisodeMode::Paper)?;
    let mut d = [0u16; MAX_OBS];
    let n = w.observation_denominators(&mut d);
    Ok(d[..n]
        .iter()
        .map(|&v| match v {
            1..=255 => u8::try_from(255 / v * v).unwrap_or(u8::MAX),
            _ => u8::MAX,
        })
        .collect())
}

/// Human-readable summary of an export.
pub fn summary(o: &ExportOutcome) -> String {
    let mut s = format!(
        "wrote {} ({} bytes, {:.3} bytes/parameter, {} parameters) and {}\n",
        o.blob_path.display(),
        o.blob_len,
        o.blob_len as f64 / o.params.max(1) as f64,
        o.params,
        o.f32_blob_path.display()
    );
    s.push_str(&format!(
        "input steps per unit {}, output scale {:.6e}, calibrated on {} observations\n",
        steps_summary(&o.report.input_steps),
        o.report.output_scale,
        o.report.calibration_len
    ));
    s.push_str("layer   in  out   in scale    w scale (min..max)        out scale   shifts\n");
    for (i, l) in o.report.layers.iter().enumerate() {
        s.push_str(&format!(
            "{:>5} {:>4} {:>4}  {:.3e}   {:.3e}..{:.3e}   {:.3e}   {}..{}\n",
            i,
            l.in_dim,
            l.out_dim,
            l.in_scale,
            l.weight_scale_min,
            l.weight_scale_max,
            l.out_scale,
            l.shift_range.0,
            l.shift_range.1
        ));
    }
    s.push_str(&format!(
        "the f32 reference ({}) holds {}\n",
        o.f32_blob_path.display(),
        match o.reference {
            Reference::Grid => "the integer blob's weights and biases (grid), so the two differ only in activation rounding",
            Reference::Trained => "the trained weights before rounding",
        }
    ));
    s.push_str(&agreement_lines(&o.agreement, true));
    for a in &o.others {
        s.push_str(&agreement_lines(a, a.scheme == o.agreement.scheme));
    }
    s
}

/// The summary lines of one scheme's agreement.
fn agreement_lines(a: &AgreementSummary, written: bool) -> String {
    let pm = host_common::result::pm;
    let sig = |p: &host_common::stats::Paired| {
        if p.significant {
            ", significant"
        } else {
            ", not significant"
        }
    };
    let mut s = format!(
        "{} ({}) vs the {} f32 network:\n",
        a.scheme,
        if written {
            "written"
        } else {
            "measured, not written"
        },
        a.against
    );
    for (what, c) in [
        ("paper-mode test episodes", &a.test),
        ("missions", &a.missions),
    ] {
        let slots = c
            .mission_slots
            .map_or(String::new(), |t| format!(" of {t} slots"));
        s.push_str(&format!(
            "  {} {what}{slots} (random starts): {:.2}% of {} decisions agree; {:.2}% are near ties (top-two gap below the integer error {:.2e}, p99), {:.2}% of the rest agree; regret mean {:.2e}, max {:.2e}\n",
            c.episodes,
            100.0 * c.agreement,
            c.decisions,
            100.0 * c.near_tie_share,
            c.int_error_p99,
            100.0 * c.decisive_agreement,
            c.mean_regret,
            c.max_regret,
        ));
        s.push_str(&format!(
            "    ergodic age {} vs {} ({:+.2}%; paired {}{}), power {} vs {} mW ({:+.2}%; paired {}{})\n",
            pm(c.int_age, c.ci95[1], 4),
            pm(c.float_age, c.ci95[0], 4),
            100.0 * c.rel_delta_age,
            c.paired[0].diff.show(4),
            sig(&c.paired[0]),
            pm(c.int_power_mw, c.ci95[3], 5),
            pm(c.float_power_mw, c.ci95[2], 5),
            100.0 * c.rel_delta_power,
            c.paired[1].diff.show(5),
            sig(&c.paired[1]),
        ));
    }
    s.push_str(&format!(
        "  held-out perturbed trajectories (random action w.p. {PERTURBED_EPSILON}): {:.2}% of {} decisions agree\n",
        100.0 * a.perturbed_agreement,
        a.perturbed_decisions
    ));
    s
}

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
use crate::quant::{self, QuantConfig, QuantReport};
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
    /// Episodes of the agreement check (int8 vs float).
    pub eval_episodes: u32,
    /// Reward weight (only for the reward column of the check).
    pub lambda: f32,
    /// Base seed.
    pub seed: u64,
    /// Also write a `.rs` file with a `static` byte array.
    pub rust: bool,
}

/// Agreement of the int8 network with the float one.
#[derive(Clone, Debug, Serialize)]
pub struct AgreementSummary {
    /// Test episodes of the check (random starts, the test stream of the export's seed).
    pub episodes: u32,
    /// Decisions compared (along the float policy's trajectories).
    pub decisions: u64,
    /// Decisions where int8 picked the same action.
    pub agreed: u64,
    /// `agreed / decisions`.
    pub agreement: f64,
    /// Ergodic age of the float policy (own trajectories).
    pub float_age: f64,
    /// Ergodic age of the int8 policy (own trajectories).
    pub int8_age: f64,
    /// Ergodic power of the float policy (mW).
    pub float_power_mw: f64,
    /// Ergodic power of the int8 policy (mW).
    pub int8_power_mw: f64,
    /// `(int8 - float) / float` of the ergodic age.
    pub rel_delta_age: f64,
    /// `(int8 - float) / float` of the ergodic power.
    pub rel_delta_power: f64,
    /// 95 % half-widths over the agreement episodes: float age, int8 age, float power, int8
    /// power.
    pub ci95: [f64; 4],
    /// int8 minus float on the same episodes (paired): age, then power, each with its interval
    /// and whether the difference is significant at 5 %.
    pub paired: [host_common::stats::Paired; 2],
    /// Decisions compared along held-out perturbed float trajectories (a random legal
    /// action with probability [`PERTURBED_EPSILON`]).
    pub perturbed_decisions: u64,
    /// Of those, decisions where int8 picked the float network's action.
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
    /// int8 vs float.
    pub agreement: AgreementSummary,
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

/// Compares int8 with float on the float policy's decisions (which take a random legal
/// action instead with probability `epsilon`).
struct Comparator<'a> {
    float: QNetPolicy<'a>,
    int8: QNetPolicy<'a>,
    decisions: u64,
    agreed: u64,
    epsilon: f64,
    rng: quant::SplitMix64,
}

impl<'a> Comparator<'a> {
    fn new(float: QNetPolicy<'a>, int8: QNetPolicy<'a>, epsilon: f64, seed: u64) -> Self {
        Comparator {
            float,
            int8,
            decisions: 0,
            agreed: 0,
            epsilon,
            rng: quant::SplitMix64::new(seed),
        }
    }

    /// `agreed / decisions` (1.0 when nothing was compared).
    fn agreement(&self) -> f64 {
        if self.decisions == 0 {
            1.0
        } else {
            self.agreed as f64 / self.decisions as f64
        }
    }
}

impl Policy for Comparator<'_> {
    fn name(&self) -> &'static str {
        "compare"
    }
    fn decide(&mut self, w: &World, u: usize, m: &policy_core::ActionMask) -> policy_core::Action {
        let a = self.float.decide(w, u, m);
        let b = self.int8.decide(w, u, m);
        self.decisions += 1;
        self.agreed += u64::from(a == b);
        explore(&mut self.rng, self.epsilon, w, m).unwrap_or(a)
    }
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
    pub int8_blob: Vec<u8>,
    /// The f32 reference blob.
    pub f32_blob: Vec<u8>,
    /// Scales and sizes.
    pub report: QuantReport,
    /// int8 vs float on rollouts.
    pub agreement: AgreementSummary,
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
    if !s.lambda.is_finite() || s.lambda < 0.0 {
        bail!("--lambda must be a finite number >= 0, got {}", s.lambda);
    }
    let fp = dep.fingerprint();
    let f32_blob = quant::write_f32_blob(&fp, layers)
        .map_err(|e| anyhow::anyhow!("writing the f32 blob: {e}"))?;
    let f32_parsed = Blob::parse(&f32_blob).context("re-reading the f32 blob")?;
    let float = QNetPolicy::new(*f32_parsed.network());

    let mut calib = Vec::new();
    {
        let mut rec = Recorder {
            inner: float,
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
    let q = quant::quantise(&fp, layers, &calib, &steps, &QuantConfig::default())
        .map_err(|e| anyhow::anyhow!("quantisation failed: {e}"))?;
    let int8_parsed = Blob::parse(&q.blob).context("re-reading the int8 blob")?;
    let int8 = QNetPolicy::new(*int8_parsed.network());
    if !matches!(int8.network(), Network::Int8(_)) {
        bail!("the quantiser did not produce an int8 network");
    }

    // The agreement runs on `host-trainer eval`'s test episodes (random starts, test stream of
    // `seed`), through its code path: its figures are `eval`'s of each blob, bit for bit.
    let settings = crate::eval::EvalSettings {
        episodes: s.eval_episodes,
        lambda: s.lambda,
        mission_slots: None,
        seed: s.seed,
        starts: policy_core::Starts::Random,
        stream: host_common::seeds::Stream::Test,
    };
    let mut cmp = Comparator::new(float, int8, 0.0, s.seed);
    let mf = crate::eval::evaluate(dep, &mut cmp, "f32".into(), &settings, || {})?;
    let mut perturbed = Comparator::new(float, int8, PERTURBED_EPSILON, s.seed ^ PERTURBED_STREAM);
    rollouts(
        dep,
        &mut perturbed,
        s.eval_episodes,
        |i| derive_seed(s.seed ^ PERTURBED_STREAM, u64::from(i)),
        s.lambda,
        policy_core::Starts::Random,
    )?;
    let mut int8_only = int8;
    let mi = crate::eval::evaluate(dep, &mut int8_only, "int8".into(), &settings, || {})?;
    let rel = |a: f64, b: f64| if b == 0.0 { 0.0 } else { (a - b) / b };
    let agreement = AgreementSummary {
        episodes: s.eval_episodes,
        decisions: cmp.decisions,
        agreed: cmp.agreed,
        agreement: cmp.agreement(),
        float_age: mf.ergodic_age,
        int8_age: mi.ergodic_age,
        float_power_mw: mf.ergodic_power_mw,
        int8_power_mw: mi.ergodic_power_mw,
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
        perturbed_decisions: perturbed.decisions,
        perturbed_agreed: perturbed.agreed,
        perturbed_agreement: perturbed.agreement(),
    };
    Ok(Quantisation {
        int8_blob: q.blob,
        f32_blob,
        report: q.report,
        agreement,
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
    write_atomic(out, &q.int8_blob)?;
    let f32_path = out.with_extension("f32.bin");
    write_atomic(&f32_path, &q.f32_blob)?;
    if s.rust {
        write_atomic(
            &out.with_extension("rs"),
            rust_source(&q.int8_blob, out).as_bytes(),
        )?;
    }
    Ok(ExportOutcome {
        blob_path: out.to_path_buf(),
        f32_blob_path: f32_path,
        blob_len: q.int8_blob.len(),
        params: q.report.n_params,
        report: q.report,
        agreement: q.agreement,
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
    let a = &o.agreement;
    s.push_str(&format!(
        "int8 vs float on the {} random-start test episodes: {:.2}% of {} decisions agree; ergodic age {} vs {} ({:+.2}%; paired difference {}{}), power {} vs {} mW ({:+.2}%; paired difference {}{})\n",
        a.episodes,
        100.0 * a.agreement,
        a.decisions,
        host_common::result::pm(a.int8_age, a.ci95[1], 4),
        host_common::result::pm(a.float_age, a.ci95[0], 4),
        100.0 * a.rel_delta_age,
        a.paired[0].diff.show(4),
        if a.paired[0].significant { ", significant" } else { ", not significant" },
        host_common::result::pm(a.int8_power_mw, a.ci95[3], 5),
        host_common::result::pm(a.float_power_mw, a.ci95[2], 5),
        100.0 * a.rel_delta_power,
        a.paired[1].diff.show(5),
        if a.paired[1].significant { ", significant" } else { ", not significant" },
    ));
    s.push_str(&format!(
        "int8 vs float on held-out perturbed trajectories (random action w.p. {PERTURBED_EPSILON}): {:.2}% of {} decisions agree\n",
        100.0 * a.perturbed_agreement,
        a.perturbed_decisions
    ));
    s
}

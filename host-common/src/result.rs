//! The figures of one policy's evaluation, in one type for every host tool (`host-trainer
//! eval`, sweeps, the reproduction, `firmware-sim run`), and their text table.

use policy_core::Metrics;
use serde::Serialize;

use crate::stats::{self, Estimate, Paired, Verdict};

/// Per-episode (or per-mission) values of one deployment: the samples every interval rests on.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct EpisodeSamples {
    /// The episode's time-average age `sum delta_k A_k` (slots).
    pub age: Vec<f64>,
    /// The episode's time-average IoT power (mW).
    pub power_mw: Vec<f64>,
    /// The episode's accumulated reward.
    pub reward: Vec<f64>,
    /// The episode's length (slots).
    pub len: Vec<f64>,
}

impl EpisodeSamples {
    /// Adds one episode, from the metrics of that episode alone.
    pub fn push(&mut self, episode: &Metrics) {
        self.age.push(episode.ergodic_age());
        self.power_mw.push(episode.ergodic_power_mw());
        self.reward.push(episode.reward_sum);
        self.len.push(episode.slots as f64);
    }

    /// Episodes held.
    pub fn len(&self) -> usize {
        self.age.len()
    }

    /// No episode held.
    pub fn is_empty(&self) -> bool {
        self.age.is_empty()
    }
}

/// Which figure of a [`PolicyResult`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Figure {
    /// Ergodic age.
    Age,
    /// Ergodic power.
    Power,
    /// Reward per episode.
    Reward,
    /// Episode length.
    Len,
}

/// 95 % confidence half-widths of a result's figures (see [`crate::stats`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Ci95 {
    /// Of `ergodic_age`.
    pub ergodic_age: f64,
    /// Of `ergodic_power_mw`.
    pub ergodic_power_mw: f64,
    /// Of `reward_per_episode`.
    pub reward_per_episode: f64,
    /// Of `episode_len`.
    pub episode_len: f64,
    /// How the intervals were computed.
    pub method: &'static str,
}

/// Resamples of the stratified bootstrap behind a pooled interval.
pub const BOOTSTRAP_REPS: usize = 2000;

/// One policy's evaluation.
///
/// The age, power and reward are statistical averages of per-episode time averages (the
/// paper's "ergodic": time and statistical average): the mean over episodes of each
/// episode's own mean, or, over several deployments, the mean of the deployments' means.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PolicyResult {
    /// Policy name (left out of the JSON when empty: a mission summary names its policy in
    /// its settings).
    #[serde(skip_serializing_if = "String::is_empty")]
    pub policy: String,
    /// Ergodic age `sum delta_k A_k` (slots).
    pub ergodic_age: f64,
    /// Ergodic IoT power `(1/K) sum P_k` (mW).
    pub ergodic_power_mw: f64,
    /// Accumulated reward per episode.
    pub reward_per_episode: f64,
    /// Mean episode length (slots).
    pub episode_len: f64,
    /// The 95 % confidence half-widths of the four figures above.
    pub ci95: Ci95,
    /// UAV propulsion + relay energy per delivered device update (kJ; pooled over all
    /// episodes of a deployment, the mean of the deployments' figures over several).
    pub energy_per_update_kj: f64,
    /// Slots evaluated.
    pub slots: u64,
    /// Episodes evaluated (all deployments together).
    pub episodes: u64,
    /// Deployments the figures pool.
    pub deployments: u32,
    /// Landings to recharge per UAV (mission mode).
    pub recharges: Vec<u32>,
    /// Per-episode values, one entry per deployment (not in the JSON; see `--episodes-csv`).
    #[serde(skip)]
    pub samples: Vec<EpisodeSamples>,
}

impl PolicyResult {
    /// The figures of one deployment: `samples` per episode, `m` all episodes pooled, for a
    /// fleet of `uavs` UAVs.
    pub fn from_samples(policy: String, samples: EpisodeSamples, m: &Metrics, uavs: usize) -> Self {
        let mut r = Self {
            policy,
            ergodic_age: 0.0,
            ergodic_power_mw: 0.0,
            reward_per_episode: 0.0,
            episode_len: 0.0,
            ci95: Ci95::default(),
            energy_per_update_kj: m.energy_per_update_j() / 1000.0,
            slots: m.slots,
            episodes: m.episodes,
            deployments: 1,
            recharges: m.recharges.iter().take(uavs).copied().collect(),
            samples: vec![samples],
        };
        r.summarise();
        r
    }

    /// One result over several deployments' results of the same policy (named after the
    /// first): the mean of the deployments' means, with a stratified bootstrap interval.
    pub fn pool(parts: &[PolicyResult]) -> Option<Self> {
        let first = parts.first()?;
        let d = parts.len() as f64;
        let mut recharges = first.recharges.clone();
        for p in parts.iter().skip(1) {
            for (a, b) in recharges.iter_mut().zip(&p.recharges) {
                *a += b;
            }
        }
        let mut r = Self {
            policy: first.policy.clone(),
            ergodic_age: 0.0,
            ergodic_power_mw: 0.0,
            reward_per_episode: 0.0,
            episode_len: 0.0,
            ci95: Ci95::default(),
            energy_per_update_kj: parts.iter().map(|p| p.energy_per_update_kj).sum::<f64>() / d,
            slots: parts.iter().map(|p| p.slots).sum(),
            episodes: parts.iter().map(|p| p.episodes).sum(),
            deployments: parts.iter().map(|p| p.deployments).sum(),
            recharges,
            samples: parts
                .iter()
                .flat_map(|p| p.samples.iter().cloned())
                .collect(),
        };
        r.summarise();
        Some(r)
    }

    /// The strata of one figure.
    pub fn strata(&self, f: Figure) -> Vec<&[f64]> {
        self.samples
            .iter()
            .map(|s| match f {
                Figure::Age => s.age.as_slice(),
                Figure::Power => s.power_mw.as_slice(),
                Figure::Reward => s.reward.as_slice(),
                Figure::Len => s.len.as_slice(),
            })
            .collect()
    }

    /// The estimate of one figure: Student's t over episodes for one deployment, the
    /// stratified bootstrap over several.
    pub fn estimate(&self, f: Figure) -> Estimate {
        let strata = self.strata(f);
        if strata.len() > 1 {
            stats::stratified_bootstrap(&strata, BOOTSTRAP_REPS, 0x5EED_0000 + f as u64)
        } else {
            stats::stratified_ci(&strata)
        }
    }

    fn summarise(&mut self) {
        let [a, p, r, l] =
            [Figure::Age, Figure::Power, Figure::Reward, Figure::Len].map(|f| self.estimate(f));
        self.ergodic_age = a.mean;
        self.ergodic_power_mw = p.mean;
        self.reward_per_episode = r.mean;
        self.episode_len = l.mean;
        self.ci95 = Ci95 {
            ergodic_age: a.ci95,
            ergodic_power_mw: p.ci95,
            reward_per_episode: r.ci95,
            episode_len: l.ci95,
            method: if self.samples.len() > 1 {
                "stratified bootstrap (percentile, 2000 resamples) over episodes within deployments"
            } else {
                "Student t over episodes"
            },
        };
    }

    /// The paired comparison of `self - other` on figure `f` (the same episodes: common
    /// random numbers).
    pub fn paired(&self, other: &PolicyResult, f: Figure) -> Result<Paired, stats::Unpaired> {
        stats::paired(&self.strata(f), &other.strata(f))
    }

    /// The verdict of `self` against `other` on age and power.
    pub fn verdict(&self, other: &PolicyResult) -> Result<Verdict, stats::Unpaired> {
        Ok(stats::verdict(
            &self.paired(other, Figure::Age)?,
            &self.paired(other, Figure::Power)?,
        ))
    }
}

/// Renders the results as a text table, each figure with its 95 % interval.
pub fn table(results: &[PolicyResult], bound: f64) -> String {
    let w = results
        .iter()
        .map(|r| r.policy.chars().count())
        .max()
        .unwrap_or(0)
        .max(24);
    let mut s = format!(
        "{:<w$} {:>18} {:>20} {:>22} {:>15} {:>9} {:>9}\n",
        "policy",
        "ergodic age",
        "power (mW)",
        "reward/episode",
        "ep. length",
        "kJ/upd.",
        "RR bound"
    );
    for r in results {
        s.push_str(&format!(
            "{:<w$} {:>18} {:>20} {:>22} {:>15} {:>9.3} {:>9.3}\n",
            r.policy,
            pm(r.ergodic_age, r.ci95.ergodic_age, 3),
            pm(r.ergodic_power_mw, r.ci95.ergodic_power_mw, 4),
            pm(r.reward_per_episode, r.ci95.reward_per_episode, 2),
            pm(r.episode_len, r.ci95.episode_len, 1),
            r.energy_per_update_kj,
            bound
        ));
    }
    s
}

/// `mean ± half` with `digits` decimals (`± n/a` for an undefined interval).
pub fn pm(mean: f64, half: f64, digits: usize) -> String {
    Estimate {
        mean,
        ci95: half,
        n: 0,
    }
    .show(digits)
}

/// The paired comparison of two results of one evaluation (common random numbers).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Comparison {
    /// Policy `a`.
    pub a: String,
    /// Policy `b`.
    pub b: String,
    /// Age, `a - b`.
    pub age: Paired,
    /// Power, `a - b`.
    pub power_mw: Paired,
    /// `a` against `b`.
    pub verdict: Verdict,
}

impl Comparison {
    /// `a` against `b`; an error when their episodes do not pair.
    pub fn of(a: &PolicyResult, b: &PolicyResult) -> Result<Self, stats::Unpaired> {
        let age = a.paired(b, Figure::Age)?;
        let power_mw = a.paired(b, Figure::Power)?;
        Ok(Self {
            a: a.policy.clone(),
            b: b.policy.clone(),
            age,
            power_mw,
            verdict: stats::verdict(&age, &power_mw),
        })
    }

    /// Every pair `(i, j)`, `i < j`, of `results`.
    pub fn all_pairs(results: &[PolicyResult]) -> Result<Vec<Self>, stats::Unpaired> {
        let mut out = Vec::new();
        for (i, a) in results.iter().enumerate() {
            for b in results.iter().skip(i + 1) {
                out.push(Self::of(a, b)?);
            }
        }
        Ok(out)
    }
}

/// The comparisons as text lines: `a vs b: age diff ± ci (significant?), power ..., verdict`.
pub fn comparison_table(c: &[Comparison]) -> String {
    let w = c
        .iter()
        .map(|x| x.a.chars().count() + x.b.chars().count() + 4)
        .max()
        .unwrap_or(0)
        .max(34);
    let mut s = format!(
        "{:<w$} {:>22} {:>24} {:>10}\n",
        "paired (a vs b, a - b)", "age", "power (mW)", "verdict"
    );
    for x in c {
        let star = |p: &Paired| if p.significant { "*" } else { " " };
        s.push_str(&format!(
            "{:<w$} {:>21}{} {:>23}{} {:>10}\n",
            format!("{} vs {}", x.a, x.b),
            x.age.diff.show(3),
            star(&x.age),
            x.power_mw.diff.show(4),
            star(&x.power_mw),
            x.verdict.word()
        ));
    }
    s.push_str("(* significant at 5 %, paired t test on the same episodes)\n");
    s
}

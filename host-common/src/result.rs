//! The figures of one policy's evaluation, in one type for every host tool (`host-trainer
//! eval`, sweeps, the reproduction, `firmware-sim run`), and their text table.

use policy_core::Metrics;
use serde::Serialize;

/// One policy's evaluation.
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
    /// UAV propulsion + relay energy per delivered device update (kJ).
    pub energy_per_update_kj: f64,
    /// Slots evaluated.
    pub slots: u64,
    /// Episodes evaluated.
    pub episodes: u64,
    /// Landings to recharge per UAV (mission mode).
    pub recharges: Vec<u32>,
}

impl PolicyResult {
    /// The figures of `m`, for a fleet of `uavs` UAVs.
    pub fn from_metrics(policy: String, m: &Metrics, uavs: usize) -> Self {
        Self {
            policy,
            ergodic_age: m.ergodic_age(),
            ergodic_power_mw: m.ergodic_power_mw(),
            reward_per_episode: m.reward_per_episode(),
            episode_len: m.mean_episode_len(),
            energy_per_update_kj: m.energy_per_update_j() / 1000.0,
            slots: m.slots,
            episodes: m.episodes,
            recharges: m.recharges.iter().take(uavs).copied().collect(),
        }
    }
}

/// Renders the results as a text table.
pub fn table(results: &[PolicyResult], bound: f64) -> String {
    let mut s = format!(
        "{:<24} {:>12} {:>14} {:>16} {:>11} {:>16} {:>9}\n",
        "policy",
        "ergodic age",
        "power (mW)",
        "reward/episode",
        "ep. length",
        "kJ per update",
        "RR bound"
    );
    for r in results {
        s.push_str(&format!(
            "{:<24} {:>12.3} {:>14.4} {:>16.2} {:>11.1} {:>16.3} {:>9.3}\n",
            r.policy,
            r.ergodic_age,
            r.ergodic_power_mw,
            r.reward_per_episode,
            r.episode_len,
            r.energy_per_update_kj,
            bound
        ));
    }
    s
}

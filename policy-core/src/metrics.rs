//! Evaluation metrics (docs/DESIGN.md §4): time averages over all evaluated slots ("ergodic").

use crate::world::SlotReport;
use crate::MAX_UAVS;

/// Running sums over slots and episodes.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Metrics {
    /// Slots recorded.
    pub slots: u64,
    /// Episodes completed.
    pub episodes: u64,
    /// Sum over slots of `sum delta_k A_k(t+1)`.
    pub age_sum: f64,
    /// Sum over slots of `(1/K) sum P_k(t)` (mW).
    pub power_sum: f64,
    /// Sum of rewards.
    pub reward_sum: f64,
    /// UAV propulsion + relay energy (J).
    pub energy_j: f64,
    /// Device updates delivered.
    pub updates: u64,
    /// Landings to recharge, per UAV (mission mode).
    pub recharges: [u32; MAX_UAVS],
}

impl Metrics {
    /// Empty sums.
    pub const fn new() -> Self {
        Self {
            slots: 0,
            episodes: 0,
            age_sum: 0.0,
            power_sum: 0.0,
            reward_sum: 0.0,
            energy_j: 0.0,
            updates: 0,
            recharges: [0; MAX_UAVS],
        }
    }

    /// Adds one slot.
    pub fn record(&mut self, r: &SlotReport) {
        self.slots += 1;
        self.age_sum += f64::from(r.age);
        self.power_sum += f64::from(r.power_mw);
        self.reward_sum += f64::from(r.reward);
        self.energy_j += f64::from(r.energy_j);
        self.updates += u64::from(r.updates);
        for (u, n) in self.recharges.iter_mut().enumerate() {
            if (r.events.landed >> u) & 1 == 1 {
                *n += 1;
            }
        }
    }

    /// Marks the end of an episode.
    pub fn end_episode(&mut self) {
        self.episodes += 1;
    }

    /// Adds another set of sums.
    pub fn merge(&mut self, o: &Metrics) {
        self.slots += o.slots;
        self.episodes += o.episodes;
        self.age_sum += o.age_sum;
        self.power_sum += o.power_sum;
        self.reward_sum += o.reward_sum;
        self.energy_j += o.energy_j;
        self.updates += o.updates;
        for (a, b) in self.recharges.iter_mut().zip(o.recharges.iter()) {
            *a += b;
        }
    }

    fn per_slot(&self, v: f64) -> f64 {
        if self.slots == 0 {
            0.0
        } else {
            v / self.slots as f64
        }
    }

    /// Ergodic age (slots).
    pub fn ergodic_age(&self) -> f64 {
        self.per_slot(self.age_sum)
    }

    /// Ergodic IoT transmit power `(1/K) sum P_k` (mW).
    pub fn ergodic_power_mw(&self) -> f64 {
        self.per_slot(self.power_sum)
    }

    /// Accumulated reward per episode.
    pub fn reward_per_episode(&self) -> f64 {
        if self.episodes == 0 {
            self.reward_sum
        } else {
            self.reward_sum / self.episodes as f64
        }
    }

    /// Mean episode length (slots).
    pub fn mean_episode_len(&self) -> f64 {
        if self.episodes == 0 {
            self.slots as f64
        } else {
            self.slots as f64 / self.episodes as f64
        }
    }

    /// UAV energy per delivered device update (J); infinite if nothing was delivered.
    pub fn energy_per_update_j(&self) -> f64 {
        if self.updates == 0 {
            f64::INFINITY
        } else {
            self.energy_j / self.updates as f64
        }
    }
}

/// The round-robin age bound `(L/U + 1) / 2`: with equal-size clusters no schedule averages a
/// lower age, since each slot serves at most `U` clusters.
pub fn round_robin_age_bound(clusters: usize, uavs: usize) -> f64 {
    if uavs == 0 {
        return f64::INFINITY;
    }
    // With more UAVs than clusters every cluster can be served every slot: age 1.
    ((clusters as f64 / uavs as f64 + 1.0) / 2.0).max(1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_robin_bound_is_never_below_one() {
        assert_eq!(round_robin_age_bound(25, 2), 6.75);
        assert_eq!(round_robin_age_bound(2, 2), 1.0);
        assert_eq!(round_robin_age_bound(2, 5), 1.0);
    }
}

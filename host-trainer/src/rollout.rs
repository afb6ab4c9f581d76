//! Rollout: a planning reference (host only; never on the MCU).
//!
//! Bertsekas' one-agent-at-a-time rollout. Each slot, UAV `u` (in index order, after the UAVs
//! before it have acted) scores every legal action `a` by simulating, on a copy of the
//! [`World`], `a` for itself, the base policy for the UAVs after it in this slot, and the base
//! policy for every UAV after that. It takes the cheapest action, the base policy's own on ties.
//! The cost is what the evaluation measures (minus the reward, eq. 12, is `age + lambda power`
//! per slot):
//!
//! - paper episodes: the copy runs until its episode ends (at most `H` more slots) and the score
//!   is the episode's average cost, the slots already flown included
//!   (`-(R_past + R_sim) / (t_past + T_sim)`): the figure is a per-episode time average, and a
//!   paper episode's length is the policy's doing (it ends at the first low battery), so a sum
//!   over a fixed horizon would misjudge actions that shorten or lengthen the episode;
//! - missions: `H` slots of the copy, the score their summed cost (the mission's length is
//!   fixed, so its average is the sum over the `T` slots divided by `T`).
//!
//! Since the base policy's own action is among the candidates, the rollout is no worse than its
//! base on the simulated cost; over a whole episode this is Bertsekas' cost improvement property
//! (exact in paper mode when `H` covers the rest of the episode: the world is deterministic given
//! the seed, and so are Tour and GA).

use anyhow::{bail, Result};
use policy_core::policy::{step_slot, Greedy, NearestNeighbour, Policy, Tour};
use policy_core::{Action, ActionMask, EpisodeMode, World};

/// Default look-ahead in slots (a paper episode from a random start has about 19 slots).
pub const DEFAULT_HORIZON: u32 = 30;

/// The base policy simulated after each candidate action.
// Cloned by value for every candidate action; boxing Tour would allocate in that loop.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug)]
pub enum Base {
    /// [`Tour`] at the evaluation's `lambda`.
    Tour(Tour),
    /// Greedy age.
    Ga(Greedy),
    /// Nearest neighbour.
    Nn(NearestNeighbour),
}

impl Base {
    /// Parses `tour`, `ga` or `nn`.
    pub fn parse(s: &str, lambda: f32, seed: u64) -> Result<Base> {
        Ok(match s {
            "tour" => Base::Tour(Tour::new(lambda)),
            "ga" => Base::Ga(Greedy),
            "nn" => Base::Nn(NearestNeighbour::new(seed)),
            other => bail!("unknown rollout base policy `{other}` (expected tour, ga or nn)"),
        })
    }

    fn policy(&mut self) -> &mut dyn Policy {
        match self {
            Base::Tour(p) => p,
            Base::Ga(p) => p,
            Base::Nn(p) => p,
        }
    }
}

/// The rollout policy.
#[derive(Clone, Debug)]
pub struct Rollout {
    base: Base,
    horizon: u32,
}

impl Rollout {
    /// Rollout over `base` with a look-ahead of `horizon >= 1` slots.
    pub fn new(base: Base, horizon: u32) -> Self {
        Self {
            base,
            horizon: horizon.max(1),
        }
    }

    /// The cost of UAV `u` taking `a` now, then the base policy (see the module text).
    fn cost(&self, world: &World, u: usize, a: Action, mask: &ActionMask) -> f64 {
        let mut w = world.clone();
        let mut base = self.base.clone();
        let paper = w.mode() == EpisodeMode::Paper;
        if let EpisodeMode::Mission { slots } = w.mode() {
            // The horizon, or the mission's own end if that comes first.
            w.set_mode(EpisodeMode::Mission {
                slots: slots.min(w.slot().saturating_add(self.horizon)),
            });
        }
        let _ = w.act_with_mask(u, a, mask);
        for v in u + 1..w.n_uavs() {
            if w.needs_decision(v) {
                let m = w.mask(v);
                let b = base.policy().decide(&w, v, &m);
                let _ = w.act_with_mask(v, m.shield(b), &m);
            }
        }
        let past = f64::from(world.episode_reward());
        let mut r = w.end_slot();
        let mut sim = -f64::from(r.reward);
        let mut slots = 1u32;
        while !r.done && slots < self.horizon {
            r = step_slot(&mut w, base.policy());
            sim -= f64::from(r.reward);
            slots += 1;
        }
        if paper {
            (sim - past) / f64::from(world.slot() + slots)
        } else {
            sim
        }
    }
}

impl Policy for Rollout {
    fn name(&self) -> &'static str {
        "rollout"
    }

    fn reset(&mut self, world: &World, seed: u64) {
        self.base.policy().reset(world, seed);
    }

    fn decide(&mut self, world: &World, u: usize, mask: &ActionMask) -> Action {
        // The base policy's state follows the real trajectory: it decides on every real state.
        let base_action = mask.shield(self.base.policy().decide(world, u, mask));
        let mut best = (self.cost(world, u, base_action, mask), base_action);
        for k in 0..mask.count() {
            let Some(a) = mask.nth_legal(k) else {
                continue;
            };
            if a == base_action {
                continue;
            }
            let c = self.cost(world, u, a, mask);
            if c < best.0 {
                best = (c, a);
            }
        }
        best.1
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::generate;
    use policy_core::config::{Preset, ScenarioConfig};
    use policy_core::policy::run_episode;
    use policy_core::{Metrics, Starts};

    #[test]
    fn rollout_is_no_worse_than_tour_on_average() {
        // A small fixed scenario: 7x7 grid, 24 devices, 6 clusters, 2 UAVs.
        let mut cfg = ScenarioConfig::paper();
        cfg.preset = Preset::Custom;
        cfg.grid_n = 7;
        cfg.devices = 24;
        cfg.clusters = 6;
        let dep = generate(cfg, "custom", 3, 2).unwrap().deployment;
        let lambda = 25.0;
        let mut world = World::new(&dep, EpisodeMode::Paper).unwrap();
        world.set_lambda(lambda);
        world.set_starts(Starts::Random);
        let (mut tour_cost, mut roll_cost) = (0.0, 0.0);
        let mut tour = Tour::new(lambda);
        let mut roll = Rollout::new(Base::Tour(Tour::new(lambda)), 6);
        for seed in 0..30 {
            let mut m = Metrics::new();
            run_episode(&mut world, &mut tour, seed, &mut m);
            tour_cost += m.ergodic_age() + f64::from(lambda) * m.ergodic_power_mw();
            let mut m = Metrics::new();
            run_episode(&mut world, &mut roll, seed, &mut m);
            roll_cost += m.ergodic_age() + f64::from(lambda) * m.ergodic_power_mw();
        }
        assert!(
            roll_cost <= tour_cost,
            "rollout {roll_cost:.3} vs Tour {tour_cost:.3} over 30 episodes"
        );
    }

    #[test]
    fn a_bad_base_name_is_refused() {
        assert!(Base::parse("dqn", 0.0, 1).is_err());
        assert!(Base::parse("ga", 0.0, 1).is_ok());
    }
}

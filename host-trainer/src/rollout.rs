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
use policy_core::policy::{step_slot, Greedy, NearestNeighbour, Policy, Scores, Tour};
use policy_core::{Action, ActionMask, EpisodeMode, World, MAX_CLUSTERS};

/// Tour's scores with the static part tabulated: `g * w_l` per cluster and
/// `lambda * P_l(cell) / K` per cell and cluster, each computed as [`Tour`]'s own
/// [`policy_core::policy::WorldScores`] computes it, so every score is the same to the bit. The
/// rollout simulates Tour thousands of times per decision; the table makes its scoring a
/// multiply and a subtraction.
#[derive(Clone, Debug, Default)]
struct TourTable {
    /// Grid side.
    n: usize,
    /// Clusters.
    l: usize,
    /// `g * w_l`.
    gain_weight: Vec<f32>,
    /// `lambda * P_l(cell) / K` at `(y * n + x) * l + l`.
    power_term: Vec<f32>,
}

impl TourTable {
    fn of(tour: &Tour, world: &World) -> TourTable {
        let w = tour.world_scores(world);
        let n = usize::from(world.config().grid_n);
        let l = world.n_clusters();
        let gain_weight = (0..l)
            .map(|c| w.age_gain * world.cluster_weight(c))
            .collect();
        let mut power_term = Vec::with_capacity(n * n * l);
        for y in 0..n {
            for x in 0..n {
                let p = world.cell_offset_m([x as u8, y as u8]);
                for c in 0..l {
                    power_term.push(w.lambda * world.cluster_power_at_mw(c, p) * w.inv_k);
                }
            }
        }
        TourTable {
            n,
            l,
            gain_weight,
            power_term,
        }
    }

    /// Whether the table was made on `world`'s grid and clusters (false before a reset).
    fn fits(&self, world: &World) -> bool {
        self.l == world.n_clusters()
            && self.n == usize::from(world.config().grid_n)
            && self.power_term.len() == self.n * self.n * self.l
            && self.l > 0
    }
}

impl Scores for TourTable {
    type From = usize;

    fn from(&self, _world: &World, cell: [u8; 2]) -> usize {
        (usize::from(cell[1]) * self.n + usize::from(cell[0])) * self.l
    }

    fn score(&self, world: &World, l: usize, at: usize) -> f32 {
        match (self.gain_weight.get(l), self.power_term.get(at + l)) {
            (Some(gw), Some(pt)) => gw * f32::from(world.cluster_age(l)) - pt,
            _ => f32::NEG_INFINITY,
        }
    }

    const FILLS: bool = true;

    fn fill(&self, world: &World, at: usize, out: &mut [f32; MAX_CLUSTERS]) -> bool {
        let l = self.l;
        let (Some(gain), Some(power), Some(ages), Some(out)) = (
            self.gain_weight.get(..l),
            self.power_term.get(at..at + l),
            world.ages().get(..l),
            out.get_mut(..l),
        ) else {
            return false;
        };
        for (((o, &gw), &a), &pt) in out.iter_mut().zip(gain).zip(ages).zip(power) {
            *o = gw * f32::from(a) - pt;
        }
        true
    }
}

/// [`Tour`] deciding from a [`TourTable`].
struct Tabled<'a> {
    tour: &'a mut Tour,
    table: &'a TourTable,
}

impl Policy for Tabled<'_> {
    fn name(&self) -> &'static str {
        "tour"
    }

    fn reset(&mut self, world: &World, seed: u64) {
        self.tour.reset(world, seed);
    }

    fn decide(&mut self, world: &World, u: usize, mask: &ActionMask) -> Action {
        self.tour.decide_scored(world, u, mask, self.table)
    }
}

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

    /// The base policy for the simulations: Tour scores from `table` (the same decisions).
    fn simulated<'a>(&'a mut self, table: &'a TourTable, world: &World) -> Simulated<'a> {
        let fits = table.fits(world);
        match self {
            Base::Tour(tour) => {
                if fits {
                    Simulated::Tabled(Tabled { tour, table })
                } else {
                    Simulated::Plain(tour)
                }
            }
            Base::Ga(p) => Simulated::Plain(p),
            Base::Nn(p) => Simulated::Plain(p),
        }
    }
}

/// A base policy as the simulations run it.
enum Simulated<'a> {
    Tabled(Tabled<'a>),
    Plain(&'a mut dyn Policy),
}

impl Simulated<'_> {
    fn policy(&mut self) -> &mut dyn Policy {
        match self {
            Simulated::Tabled(t) => t,
            Simulated::Plain(p) => *p,
        }
    }
}

/// The rollout policy.
#[derive(Clone, Debug)]
pub struct Rollout {
    base: Base,
    horizon: u32,
    /// Tour's static scores on the world of the last reset (empty before one, or with
    /// another base).
    table: TourTable,
}

impl Rollout {
    /// Rollout over `base` with a look-ahead of `horizon >= 1` slots.
    pub fn new(base: Base, horizon: u32) -> Self {
        Self {
            base,
            horizon: horizon.max(1),
            table: TourTable::default(),
        }
    }

    /// The cost of UAV `u` taking `a` now, then the base policy (see the module text).
    fn cost(&self, world: &World, u: usize, a: Action, mask: &ActionMask) -> f64 {
        let mut w = world.clone();
        let mut base = self.base.clone();
        let mut base = base.simulated(&self.table, world);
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
        if let Base::Tour(t) = &self.base {
            self.table = TourTable::of(t, world);
        }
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

    /// The table gives Tour's decisions to the bit: along Tour's own missions on the paper
    /// preset at several lambdas, every UAV's action from the table equals `Tour::decide`'s,
    /// and a rollout whose table is dropped (the closed-form path) flies the same missions.
    #[test]
    fn the_tour_table_changes_no_decision() {
        let dep = generate(ScenarioConfig::paper(), "paper", 1, 2)
            .unwrap()
            .deployment;
        for lambda in [0.0f32, 5.0, 25.0, 100.0] {
            let mut world = World::new(&dep, EpisodeMode::Mission { slots: 300 }).unwrap();
            world.set_lambda(lambda);
            world.set_starts(Starts::Random);
            for seed in 0..3 {
                world.reset(seed);
                let mut tour = Tour::new(lambda);
                tour.reset(&world, seed);
                let table = TourTable::of(&tour, &world);
                assert!(table.fits(&world));
                let mut shadow = tour.clone();
                let mut decisions = 0;
                while !world.is_done() {
                    for u in 0..world.n_uavs() {
                        if world.needs_decision(u) {
                            let mask = world.mask(u);
                            let a = tour.decide(&world, u, &mask);
                            let b = shadow.decide_scored(&world, u, &mask, &table);
                            assert_eq!(a, b, "λ = {lambda}, seed {seed}, slot {}", world.slot());
                            let _ = world.act_with_mask(u, a, &mask);
                            decisions += 1;
                        }
                    }
                    world.end_slot();
                }
                assert!(decisions > 300, "{decisions} decisions");
            }
            // The rollout with and without the table, over short missions.
            let mut with = Rollout::new(Base::Tour(Tour::new(lambda)), 5);
            let mut without = with.clone();
            let mut m = [Metrics::new(), Metrics::new()];
            let mut w2 = World::new(&dep, EpisodeMode::Mission { slots: 40 }).unwrap();
            w2.set_lambda(lambda);
            w2.set_starts(Starts::Random);
            run_episode(&mut w2, &mut with, 7, &mut m[0]);
            w2.reset(7);
            without.reset(&w2, 7);
            without.table = TourTable::default();
            loop {
                let r = step_slot(&mut w2, &mut without);
                m[1].record(&r);
                if r.done {
                    break;
                }
            }
            m[1].end_episode();
            assert_eq!(m[0].ergodic_age().to_bits(), m[1].ergodic_age().to_bits());
            assert_eq!(
                m[0].ergodic_power_mw().to_bits(),
                m[1].ergodic_power_mw().to_bits()
            );
        }
    }

    #[test]
    fn a_bad_base_name_is_refused() {
        assert!(Base::parse("dqn", 0.0, 1).is_err());
        assert!(Base::parse("ga", 0.0, 1).is_ok());
    }
}

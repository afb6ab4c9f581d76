//! [`policy_core::World`] behind the trainer's [`MultiAgentEnv`]: the real physics, shield and
//! observation, in paper episodes or recharge missions.
//!
//! | trainer call | world call |
//! |---|---|
//! | `reset(seed)` | [`World::reset`] (the seed comes from [`super::rng::episode_seed`]) |
//! | `is_active(u)` | [`World::needs_decision`] (false while landed and recharging) |
//! | `observe(u)` | [`World::observe`] (DESIGN.md §5 layout, every feature in `[0, 1]`) |
//! | `legal(u)` | [`World::mask`] then [`ActionMask::write_flags`] (the safety shield) |
//! | `act(u, a)` | [`Action::from_index`] then [`World::act`] |
//! | `end_slot()` | [`World::end_slot`]'s [`SlotReport`] (reward eq. 12, age, power, done) |

use policy_core::{Action, ActionMask, ConfigError, Deployment, EpisodeMode, World};

use super::env::{MultiAgentEnv, SlotReport};

/// A world for training. Cloning gives an independent copy.
#[derive(Clone, Debug)]
pub struct WorldEnv {
    world: World,
    /// Decisions the world refused and the shield replaced (stays 0 when the trainer only
    /// picks legal actions, as it does).
    shielded: u64,
}

impl WorldEnv {
    /// A world for `dep` in `mode` with reward weight `lambda`.
    pub fn new(dep: &Deployment, mode: EpisodeMode, lambda: f32) -> Result<Self, ConfigError> {
        let mut world = World::new(dep, mode)?;
        world.set_lambda(lambda);
        Ok(Self { world, shielded: 0 })
    }

    /// The world.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// Actions the world refused as illegal (replaced by the shield's fallback).
    pub fn shielded(&self) -> u64 {
        self.shielded
    }

    fn mask(&self, u: usize) -> ActionMask {
        self.world.mask(u)
    }
}

impl MultiAgentEnv for WorldEnv {
    fn n_agents(&self) -> usize {
        self.world.n_uavs()
    }

    fn obs_dim(&self) -> usize {
        self.world.obs_dim()
    }

    fn n_actions(&self) -> usize {
        self.world.n_actions()
    }

    fn reset(&mut self, seed: u64) {
        self.world.reset(seed);
    }

    fn is_active(&self, u: usize) -> bool {
        self.world.needs_decision(u)
    }

    fn observe(&self, u: usize, out: &mut [f32]) {
        let n = self.world.observe(u, out);
        out[n..].fill(0.0);
    }

    fn legal(&self, u: usize, out: &mut [bool]) {
        let n = self.mask(u).write_flags(out);
        out[n..].fill(false);
    }

    fn act(&mut self, u: usize, a: usize) {
        let action = Action::from_index(a, self.world.n_clusters()).unwrap_or(Action::IDLE);
        if self.world.act(u, action).is_err() {
            // Not reachable through the trainer (it only picks legal actions of a deciding UAV);
            // the shield keeps the world valid anyway.
            self.shielded += 1;
            let _ = self.world.act_shielded(u, action);
        }
    }

    fn end_slot(&mut self) -> SlotReport {
        self.world.end_slot()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::{configure, generate, Overrides};

    fn dep(preset: &str) -> Deployment {
        let cfg = configure(preset, &Overrides::default()).unwrap();
        generate(cfg, preset, 1, 1).unwrap().deployment
    }

    #[test]
    fn sizes_and_masks_come_from_the_world() {
        let d = dep("paper");
        let mut env = WorldEnv::new(&d, EpisodeMode::Paper, 25.0).unwrap();
        assert_eq!((env.obs_dim(), env.n_actions(), env.n_agents()), (57, 130, 2));
        env.reset(7);
        let mut legal = vec![false; 130];
        env.legal(0, &mut legal);
        for (a, &l) in legal.iter().enumerate() {
            assert_eq!(l, env.world().mask(0).is_legal_index(a));
        }
        // UAV 0 starts in the corner (0, 0): West and South leave the grid.
        let per = 26;
        assert!(legal[0] && !legal[2 * per] && !legal[4 * per]);
        // UAV 0 schedules cluster 3 while hovering; UAV 1 may no longer schedule it.
        env.act(0, 4);
        env.legal(1, &mut legal);
        assert!(!legal[4] && legal[5]);
        let mut obs = vec![9.0; 57];
        env.observe(1, &mut obs);
        assert_eq!(obs[4 + 3 + 25 + 3], 1.0, "cluster 3 is claimed");
        assert!(obs.iter().all(|v| (0.0..=1.0).contains(v)));
        env.act(1, 0);
        let r = env.end_slot();
        assert!(r.reward < 0.0 && !r.done && r.power_mw > 0.0);
        assert_eq!(env.shielded(), 0);
    }

    #[test]
    fn paper_episodes_end_and_missions_recharge() {
        let d = dep("paper");
        for (mode, min_len) in [
            (EpisodeMode::Paper, 30),
            (EpisodeMode::Mission { slots: 300 }, 300),
        ] {
            let mut env = WorldEnv::new(&d, mode, 0.0).unwrap();
            env.reset(1);
            let mut legal = vec![false; 130];
            let mut len = 0;
            let mut inactive = 0;
            loop {
                for u in 0..2 {
                    if !env.is_active(u) {
                        inactive += 1;
                        continue;
                    }
                    env.legal(u, &mut legal);
                    // Always hover-or-first-legal: drains the battery.
                    let a = legal.iter().position(|&l| l).unwrap();
                    env.act(u, a);
                }
                len += 1;
                if env.end_slot().done {
                    break;
                }
                assert!(len <= 10_000);
            }
            assert!(len >= min_len, "{mode:?}: {len}");
            if let EpisodeMode::Mission { slots } = mode {
                assert_eq!(len, slots);
                assert!(inactive > 0, "a UAV landed to recharge");
            }
        }
    }

    #[test]
    fn smoke_training_of_200_slots_on_the_world() {
        use crate::dqn::train::{train, Budget};
        use crate::dqn::{Control, DqnConfig, EpisodeMetrics, TargetUpdate};
        let d = dep("paper");
        let mut env = WorldEnv::new(&d, EpisodeMode::Paper, 25.0).unwrap();
        let cfg = DqnConfig {
            seed: 5,
            hidden: vec![32, 32],
            buffer_size: 2_000,
            batch_size: 16,
            learning_starts: 50,
            exploration_slots: 150,
            target_update: TargetUpdate::Hard { period: 25 },
            ..DqnConfig::default()
        };
        let mut eps = Vec::new();
        let t = train(&mut env, cfg, Budget::slots(200), &mut |m: &EpisodeMetrics| {
            eps.push(*m);
            Control::Continue
        })
        .unwrap();
        assert_eq!(t.counters().global_slot, 200);
        assert_eq!(t.counters().learn_steps, 150);
        assert!(!eps.is_empty(), "paper episodes are shorter than 200 slots");
        for m in &eps {
            assert!(m.length > 0 && m.reward < 0.0);
            assert!(m.age >= 1.0 && m.age <= 30.0 && m.power_mw > 0.0);
            let per_slot = m.reward / f64::from(m.length);
            assert!((per_slot + m.age + 25.0 * m.power_mw).abs() < 1e-3);
        }
        assert_eq!(env.shielded(), 0, "the trainer only picks legal actions");
        assert!(t.learner().online().params().iter().all(|p| p.is_finite()));
    }
}

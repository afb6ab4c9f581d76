//! [`policy_core::World`] behind the trainer's [`MultiAgentEnv`]: the real physics, shield and
//! observation, in paper episodes or recharge missions.
//!
//! | trainer call | world call |
//! |---|---|
//! | `reset(seed)` | [`World::reset`] (the seed comes from [`super::rng::episode_seed`]) |
//! | `is_active(u)` | [`World::needs_decision`] (false while landed and recharging) |
//! | `observe(u)` | [`World::observe`] (docs/DESIGN.md §5 layout, every feature in `[0, 1]`) |
//! | `legal(u)` | [`World::mask`] then [`ActionMask::write_flags`] (the safety shield) |
//! | `act(u, a)` | [`Action::from_index`] then [`World::act`] |
//! | `end_slot()` | [`World::end_slot`]'s [`SlotReport`] (reward eq. 12, age, power, done) |
//!
//! Optional potential-based reward shaping (Ng, Harada & Russell 1999) for the learner, with
//! potential `Phi(s) = -c sum_k delta_k A_k` (the age term of the state, times `c`): the learner
//! stores `r + gamma Phi(s') - Phi(s)` per slot, with `Phi = 0` after the episode's last slot.
//! The discounted return from any state changes only by `-Phi(s)`, a function of the state, so
//! the optimal policy is the same as for eq. (12) alone; the shaped reward credits scheduling
//! an old cluster in the slot it happens (with `c = 1 / (1 - gamma)` it is exactly
//! `(A(t) - A(t+1)) / (1 - gamma) - lambda P(t)`) instead of through many bootstrapped slots.
//! Per-agent spans (a landed UAV) accumulate the per-slot terms with `gamma^i`, which
//! telescopes to the same shaping over the span.
use policy_core::policy::{Policy, Tour};
use policy_core::{Action, ActionMask, ConfigError, Deployment, EpisodeMode, World};

use super::env::{MultiAgentEnv, SlotReport};

/// A world for training. Cloning gives an independent copy.
#[derive(Clone, Debug)]
pub struct WorldEnv {
    world: World,
    /// Shaping: `(c, gamma)`; `None` trains on eq. (12) as is.
    shaping: Option<(f32, f32)>,
    shaped: f32,
    /// The end of an episode is a time limit (see [`WorldEnv::with_truncation`]).
    truncate: bool,
    /// The exploration guide (see [`WorldEnv::with_guide`]).
    guide: Option<Tour>,
    /// Decisions the world refused and the shield replaced (stays 0 when the trainer only
    /// picks legal actions, as it does).
    shielded: u64,
}

impl WorldEnv {
    /// A world for `dep` in `mode` with reward weight `lambda`.
    pub fn new(dep: &Deployment, mode: EpisodeMode, lambda: f32) -> Result<Self, ConfigError> {
        let mut world = World::new(dep, mode)?;
        world.set_lambda(lambda);
        Ok(Self {
            world,
            shaping: None,
            shaped: 0.0,
            truncate: false,
            guide: None,
            shielded: 0,
        })
    }

    /// Training episodes start from `starts` (see [`policy_core::Starts`]).
    pub fn with_starts(mut self, starts: policy_core::Starts) -> Self {
        self.world.set_starts(starts);
        self
    }

    /// Turns on the age-potential shaping of the learner's reward with coefficient `c` (see the
    /// module docs); `gamma` must be the trainer's discount. `c = 0` turns it off.
    pub fn with_age_shaping(mut self, c: f32, gamma: f32) -> Self {
        self.shaping = (c != 0.0).then_some((c, gamma));
        self
    }

    /// Treats the end of every episode as a time limit: the learner bootstraps from the state
    /// the episode ends in ([`World::mask_continuing`] for the target's max) instead of
    /// taking it as terminal. None of this world's ends is a terminal state: a paper episode
    /// stops because a UAV must recharge, a mission after `T` slots, a reference-code episode
    /// after 100; the fleet itself would go on. As terminal states, they pay a policy for
    /// ending the episode early (every reward is negative), which is what a paper-mode learner
    /// then learns: hover, drain the battery, end the episode.
    pub fn with_truncation(mut self, on: bool) -> Self {
        self.truncate = on;
        self
    }

    /// Gives the learner the Tour baseline (weighing power with `lambda`) as its exploration
    /// guide ([`MultiAgentEnv::guide_action`]); `None` removes it.
    pub fn with_guide(mut self, lambda: Option<f32>) -> Self {
        self.guide = lambda.map(Tour::new);
        self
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
        if let Some(g) = self.guide.as_mut() {
            g.reset(&self.world, seed);
        }
    }

    fn guide_action(&mut self, u: usize) -> Option<usize> {
        let g = self.guide.as_mut()?;
        if !self.world.needs_decision(u) {
            return None;
        }
        let mask = self.world.mask(u);
        let a = mask.shield(g.decide(&self.world, u, &mask));
        Some(a.index(self.world.n_clusters()))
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
        let before = self.world.weighted_age();
        let r = self.world.end_slot();
        self.shaped = match self.shaping {
            None => r.reward,
            // Phi(s) = -c A(s); Phi = 0 past the end of the episode.
            Some((c, gamma)) => {
                let after = if r.done { 0.0 } else { r.age };
                r.reward + c * (before - gamma * after)
            }
        };
        r
    }

    fn bootstrap_at_end(&self, u: usize, obs: &mut [f32], legal: &mut [bool]) -> bool {
        if !self.truncate {
            return false;
        }
        self.observe(u, obs);
        let n = self.world.mask_continuing(u).write_flags(legal);
        legal[n..].fill(false);
        true
    }

    fn train_reward(&self, report: &SlotReport) -> f32 {
        match self.shaping {
            None => report.reward,
            Some(_) => self.shaped,
        }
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
        assert_eq!(
            (env.obs_dim(), env.n_actions(), env.n_agents()),
            (57, 130, 2)
        );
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
        // Action 0 (hover, no uplink) is always legal first: both UAVs hover on their depots,
        // so the margin is the battery; each slot costs the hover quanta, and the episode ends
        // after the first slot that leaves the margin below the recharge threshold.
        let probe = WorldEnv::new(&d, EpisodeMode::Paper, 0.0).unwrap();
        let hover = probe.world().costs().slot_cost(false, false, 0.0);
        let full = i32::from(d.config.battery_quanta);
        let paper_len = ((full - probe.world().recharge_threshold()) / hover + 1) as u32;
        for (mode, want_len) in [
            (EpisodeMode::Paper, paper_len),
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
            assert_eq!(len, want_len, "{mode:?}");
            if let EpisodeMode::Mission { .. } = mode {
                assert!(inactive > 0, "a UAV landed to recharge");
            }
        }
    }

    #[test]
    fn a_paper_episode_ends_in_a_state_to_bootstrap_from_only_with_truncation() {
        let d = dep("paper");
        for truncate in [false, true] {
            let mut env = WorldEnv::new(&d, EpisodeMode::Paper, 25.0)
                .unwrap()
                .with_truncation(truncate);
            env.reset(2);
            let mut legal = vec![false; 130];
            while !{
                for u in 0..2 {
                    if env.is_active(u) {
                        env.act(u, 0);
                    }
                }
                env.end_slot().done
            } {}
            let mut obs = vec![9.0; 57];
            for u in 0..2 {
                legal.fill(false);
                let boot = env.bootstrap_at_end(u, &mut obs, &mut legal);
                assert_eq!(boot, truncate);
                if truncate {
                    // The world stopped, yet the mask is the one it would go on with: the
                    // shield's, never empty, not just idle.
                    assert!(!env.world().mask(u).is_legal_index(1));
                    assert!(legal.iter().filter(|&&l| l).count() > 1, "uav {u}");
                    for (a, &l) in legal.iter().enumerate() {
                        assert_eq!(l, env.world().mask_continuing(u).is_legal_index(a));
                    }
                    let mut now = vec![0.0; 57];
                    env.world().observe(u, &mut now);
                    assert_eq!(obs, now);
                }
            }
        }
    }

    #[test]
    fn the_guide_is_tour_and_suggests_legal_actions() {
        let d = dep("paper");
        let mut env = WorldEnv::new(&d, EpisodeMode::Paper, 25.0)
            .unwrap()
            .with_guide(Some(25.0));
        let mut plain = WorldEnv::new(&d, EpisodeMode::Paper, 25.0).unwrap();
        assert_eq!(plain.guide_action(0), None);
        env.reset(4);
        let mut tour = Tour::new(25.0);
        tour.reset(env.world(), 4);
        let mut legal = vec![false; 130];
        for _ in 0..40 {
            for u in 0..2 {
                if !env.is_active(u) {
                    assert_eq!(env.guide_action(u), None);
                    continue;
                }
                let a = env.guide_action(u).unwrap();
                env.legal(u, &mut legal);
                assert!(legal[a]);
                let mask = env.world().mask(u);
                let want = mask.shield(tour.decide(env.world(), u, &mask));
                assert_eq!(a, want.index(25));
                env.act(u, a);
            }
            if env.end_slot().done {
                break;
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
        let t = train(
            &mut env,
            cfg,
            Budget::slots(200),
            &mut |m: &EpisodeMetrics| {
                eps.push(*m);
                Control::Continue
            },
        )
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

    #[test]
    fn shaping_telescopes_to_the_return_minus_the_start_potential() {
        let d = dep("paper");
        let (c, gamma) = (100.0f32, 0.99f32);
        let mut env = WorldEnv::new(&d, EpisodeMode::Paper, 25.0)
            .unwrap()
            .with_age_shaping(c, gamma);
        env.reset(3);
        let phi0 = -c * env.world().weighted_age();
        let mut legal = vec![false; 130];
        let (mut ret, mut shaped, mut w) = (0.0f64, 0.0f64, 1.0f64);
        let mut k = 0usize;
        loop {
            for u in 0..2 {
                if env.is_active(u) {
                    env.legal(u, &mut legal);
                    // Some legal action that varies.
                    let n = legal.iter().filter(|&&l| l).count();
                    let a = legal
                        .iter()
                        .enumerate()
                        .filter(|(_, &l)| l)
                        .nth(k % n)
                        .unwrap()
                        .0;
                    env.act(u, a);
                    k += 7;
                }
            }
            let r = env.end_slot();
            let rs = env.train_reward(&r);
            ret += w * f64::from(r.reward);
            shaped += w * f64::from(rs);
            w *= f64::from(gamma);
            if r.done {
                break;
            }
        }
        // sum gamma^t r'_t = sum gamma^t r_t - Phi(s_0).
        assert!(
            (shaped - (ret - f64::from(phi0))).abs() < 1e-2,
            "{shaped} {ret} {phi0}"
        );
        let plain = WorldEnv::new(&d, EpisodeMode::Paper, 25.0).unwrap();
        let r = SlotReport {
            reward: -3.0,
            ..env.end_slot()
        };
        assert_eq!(plain.train_reward(&r), -3.0);
    }
}

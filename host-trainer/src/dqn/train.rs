//! The training loop, read top to bottom in [`Trainer::run`] (CleanRL `dqn.py` shape).
//!
//! One global step is one slot: every active agent decides in index order (epsilon-greedy over
//! its legal actions, greedy = masked argmax of the shared online net), the environment closes
//! the slot, finished per-agent transitions enter the replay buffer, and — once learning has
//! started — a learn step runs and the target network follows.
//!
//! A run is bit-reproducible for a given configuration, environment and machine: every random
//! draw comes from a seeded ChaCha stream (exploration, replay sampling, network init, episode
//! reset seeds), the native engine runs on one thread with fixed-order kernels, and nothing
//! depends on wall-clock time except a [`Budget::wall_clock`] stop.

use std::time::{Duration, Instant};

use super::config::{ConfigError, DqnConfig, TargetUpdate};
use super::env::{MultiAgentEnv, SlotReport};
use super::learn::{Learner, StepTimes};
use super::mlp::Workspace;
use super::replay::{mask_words, pack_mask, Batch, PendingTransitions, ReplayBuffer};
use super::rng::{episode_seed, stream, Rng};
use policy_core::nn::masked_argmax_f32;

/// When a [`Trainer::run`] stops; limits count from the start of that call, the first one
/// reached wins. Episode and wall-clock limits are checked between episodes (an episode is
/// never cut); the slot limit stops right after that many slots, possibly mid-episode (the
/// unfinished episode is abandoned and the next run starts a fresh one).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Budget {
    /// Episodes to play.
    pub episodes: Option<u64>,
    /// Wall-clock time.
    pub wall_clock: Option<Duration>,
    /// Slots (global steps) to play.
    pub slots: Option<u64>,
}

impl Budget {
    /// Stop after `n` episodes.
    pub fn episodes(n: u64) -> Self {
        Self {
            episodes: Some(n),
            ..Self::default()
        }
    }

    /// Stop at the first episode end after `minutes` of wall-clock time.
    pub fn minutes(minutes: f64) -> Self {
        Self {
            wall_clock: Some(Duration::from_secs_f64(minutes * 60.0)),
            ..Self::default()
        }
    }

    /// Stop after exactly `n` slots.
    pub fn slots(n: u64) -> Self {
        Self {
            slots: Some(n),
            ..Self::default()
        }
    }
}

/// Per-episode metrics; the names are fixed (they are the CSV header).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EpisodeMetrics {
    /// Episode index since the start of training (0-based).
    pub episode: u64,
    /// Slots played since the start of training, this episode included.
    pub global_slot: u64,
    /// Learn steps since the start of training.
    pub learn_steps: u64,
    /// Sum of the shared reward over the episode (unscaled).
    pub reward: f64,
    /// Slots in the episode.
    pub length: u32,
    /// Ergodic age over the episode: the mean over its slots of [`SlotReport::age`] (slots).
    pub age: f64,
    /// Ergodic power over the episode: the mean over its slots of [`SlotReport::power_mw`] (mW).
    pub power_mw: f64,
    /// Exploration rate at the episode's last slot.
    pub epsilon: f32,
    /// Mean loss of the episode's learn steps (`None` before learning starts).
    pub loss: Option<f32>,
    /// Slots per second of wall-clock time over the episode.
    pub slots_per_s: f64,
}

/// What a callback wants the loop to do next.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Control {
    /// Keep training.
    Continue,
    /// Stop after this episode.
    Stop,
}

/// Hooks of the loop: logging, progress bars, periodic checkpoints, early stopping.
pub trait Callbacks {
    /// Once per [`Trainer::run`], before the first slot (print or store the configuration).
    fn on_start(&mut self, _cfg: &DqnConfig) {}
    /// After every finished episode; `trainer` can be checkpointed from here.
    fn on_episode(&mut self, _metrics: &EpisodeMetrics, _trainer: &Trainer) -> Control {
        Control::Continue
    }
}

/// Callbacks that do nothing.
#[derive(Clone, Copy, Debug, Default)]
pub struct NoCallbacks;

impl Callbacks for NoCallbacks {}

impl<F: FnMut(&EpisodeMetrics) -> Control> Callbacks for F {
    fn on_episode(&mut self, metrics: &EpisodeMetrics, _trainer: &Trainer) -> Control {
        self(metrics)
    }
}

/// Why training could not run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TrainError {
    /// The configuration is invalid.
    Config(ConfigError),
    /// The environment's sizes differ from the trainer's (observation, actions, agents).
    EnvMismatch,
}

impl core::fmt::Display for TrainError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Config(e) => write!(f, "invalid configuration: {e}"),
            Self::EnvMismatch => f.write_str("environment sizes differ from the trainer's"),
        }
    }
}

impl std::error::Error for TrainError {}

/// What one [`Trainer::run`] did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RunSummary {
    /// Episodes finished.
    pub episodes: u64,
    /// Slots played.
    pub slots: u64,
    /// Wall-clock time.
    pub elapsed: Duration,
}

/// Time spent in each part of the loop, when profiling is on (milliseconds, accumulated).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SlotProfile {
    /// Slots measured.
    pub slots: u64,
    /// Observation, legal mask and action choice (network forward of one row), all agents.
    pub act: f64,
    /// `env.act`, `env.end_slot` and transition bookkeeping.
    pub env: f64,
    /// Replay sampling.
    pub sample: f64,
    /// Learn steps and target updates.
    pub learn: f64,
    /// Learn-step parts (native engine only).
    pub learn_parts: StepTimes,
}

/// The highest-Q legal action (policy-core's masked argmax, the one the flight controller
/// runs); a network whose legal Q-values are all NaN takes the first legal action.
fn greedy(q: &[f32], legal: &[bool]) -> usize {
    masked_argmax_f32(q, |a| legal[a])
        .or_else(|| legal.iter().position(|&l| l))
        .unwrap_or(0)
}

/// Counters of the run so far.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Counters {
    /// Finished episodes.
    pub episode: u64,
    /// Slots played.
    pub global_slot: u64,
    /// Learn steps taken.
    pub learn_steps: u64,
}

/// The whole training state: learner, replay buffer, random streams, counters.
pub struct Trainer {
    pub(crate) cfg: DqnConfig,
    pub(crate) obs_dim: usize,
    pub(crate) n_actions: usize,
    pub(crate) n_agents: usize,
    pub(crate) learner: Learner,
    pub(crate) replay: ReplayBuffer,
    pub(crate) rng_act: Rng,
    pub(crate) rng_replay: Rng,
    pub(crate) counters: Counters,
    pending: PendingTransitions,
    batch: Batch,
    obs: Vec<f32>,
    legal: Vec<bool>,
    legal_bits: Vec<u64>,
    ws: Workspace,
    profile: Option<SlotProfile>,
}

impl Trainer {
    /// A fresh trainer for an environment of the given sizes.
    pub fn new(
        cfg: DqnConfig,
        obs_dim: usize,
        n_actions: usize,
        n_agents: usize,
    ) -> Result<Self, TrainError> {
        cfg.validate().map_err(TrainError::Config)?;
        // `validate` refused a burn engine this build lacks; nothing else can fail here.
        let learner = Learner::new(&cfg, obs_dim, n_actions)
            .map_err(|_| TrainError::Config(ConfigError::BurnNotBuilt))?;
        let replay = ReplayBuffer::new(cfg.buffer_size, obs_dim, n_actions);
        let rng_act = Rng::new(cfg.seed, stream::ACT);
        let rng_replay = Rng::new(cfg.seed, stream::REPLAY);
        Ok(Self::assemble(
            cfg,
            obs_dim,
            n_actions,
            n_agents,
            learner,
            replay,
            rng_act,
            rng_replay,
            Counters::default(),
        ))
    }

    #[allow(clippy::too_many_arguments)]
    pub(crate) fn assemble(
        cfg: DqnConfig,
        obs_dim: usize,
        n_actions: usize,
        n_agents: usize,
        learner: Learner,
        replay: ReplayBuffer,
        rng_act: Rng,
        rng_replay: Rng,
        counters: Counters,
    ) -> Self {
        Self {
            batch: Batch::new(cfg.batch_size, obs_dim, n_actions),
            pending: PendingTransitions::with_n_step(n_agents, cfg.n_step as usize),
            cfg,
            obs_dim,
            n_actions,
            n_agents,
            learner,
            replay,
            rng_act,
            rng_replay,
            counters,
            obs: vec![0.0; obs_dim],
            legal: vec![false; n_actions],
            legal_bits: vec![0; mask_words(n_actions)],
            ws: Workspace::default(),
            profile: None,
        }
    }

    /// The configuration.
    pub fn config(&self) -> &DqnConfig {
        &self.cfg
    }

    /// Counters so far.
    pub fn counters(&self) -> Counters {
        self.counters
    }

    /// Current exploration rate.
    pub fn epsilon(&self) -> f32 {
        self.cfg.epsilon(self.counters.global_slot)
    }

    /// The learner (online network for acting, target weights, state).
    pub fn learner(&self) -> &Learner {
        &self.learner
    }

    /// The replay buffer.
    pub fn replay(&self) -> &ReplayBuffer {
        &self.replay
    }

    /// Starts (or restarts) accumulating a [`SlotProfile`].
    pub fn enable_profiling(&mut self) {
        self.profile = Some(SlotProfile::default());
    }

    /// The profile so far, if profiling is on.
    pub fn profile(&self) -> Option<&SlotProfile> {
        self.profile.as_ref()
    }

    /// Epsilon-greedy over the legal actions in `self.legal` for the observation in `self.obs`:
    /// with probability `eps` a uniformly random legal action, else the masked argmax of the
    /// online Q-values. One uniform draw per decision either way (reproducible streams).
    fn select_action(&mut self, eps: f32, guide: impl FnOnce() -> Option<usize>) -> usize {
        let explore = self.rng_act.unit_f32() < eps;
        if explore && self.cfg.guide_fraction > 0.0 {
            // A second draw only when a guide is configured (unguided runs keep their streams).
            if self.rng_act.unit_f32() < self.cfg.guide_fraction {
                if let Some(a) = guide().filter(|&a| self.legal.get(a) == Some(&true)) {
                    return a;
                }
            }
        }
        if explore {
            let n_legal = self.legal.iter().filter(|&&l| l).count();
            let k = self.rng_act.below(n_legal.max(1));
            return self
                .legal
                .iter()
                .enumerate()
                .filter(|(_, &l)| l)
                .nth(k)
                .map_or(0, |(a, _)| a);
        }
        let q = self.learner.online().forward(&self.obs, 1, &mut self.ws);
        greedy(q, &self.legal)
    }

    /// Greedy action of the current online network for one observation (evaluation).
    pub fn greedy_action(&mut self, obs: &[f32], legal: &[bool]) -> usize {
        let q = self.learner.online().forward(obs, 1, &mut self.ws);
        greedy(q, legal)
    }

    /// Trains on `env` until `budget` is spent or a callback stops it.
    pub fn run<E: MultiAgentEnv>(
        &mut self,
        env: &mut E,
        budget: Budget,
        callbacks: &mut impl Callbacks,
    ) -> Result<RunSummary, TrainError> {
        if (env.obs_dim(), env.n_actions(), env.n_agents())
            != (self.obs_dim, self.n_actions, self.n_agents)
        {
            return Err(TrainError::EnvMismatch);
        }
        callbacks.on_start(&self.cfg);
        let start = Instant::now();
        let (episode0, slot0) = (self.counters.episode, self.counters.global_slot);
        let out_of_slots = |c: &Counters| budget.slots.is_some_and(|n| c.global_slot - slot0 >= n);
        loop {
            if budget
                .episodes
                .is_some_and(|n| self.counters.episode - episode0 >= n)
                || budget.wall_clock.is_some_and(|w| start.elapsed() >= w)
                || out_of_slots(&self.counters)
            {
                break;
            }
            let Some(metrics) = self.episode(env, &out_of_slots) else {
                break;
            };
            self.counters.episode += 1;
            if callbacks.on_episode(&metrics, self) == Control::Stop {
                break;
            }
        }
        Ok(RunSummary {
            episodes: self.counters.episode - episode0,
            slots: self.counters.global_slot - slot0,
            elapsed: start.elapsed(),
        })
    }

    /// Plays one episode, learning as it goes; `None` if the slot budget ran out inside it
    /// (the episode is then left unfinished and reports nothing).
    fn episode<E: MultiAgentEnv>(
        &mut self,
        env: &mut E,
        out_of_slots: &impl Fn(&Counters) -> bool,
    ) -> Option<EpisodeMetrics> {
        env.reset(episode_seed(self.cfg.seed, self.counters.episode));
        self.pending.clear();
        let episode_start = Instant::now();
        let (mut reward, mut length, mut loss_sum, mut loss_n) = (0.0f64, 0u32, 0.0f64, 0u32);
        let (mut age_sum, mut power_sum) = (0.0f64, 0.0f64);
        loop {
            let mut clock = SlotClock::start(self.profile.is_some());
            let report = self.play_slot(env, &mut clock);
            age_sum += f64::from(report.age);
            power_sum += f64::from(report.power_mw);
            reward += report.reward as f64;
            length += 1;
            clock.played();
            if let Some(loss) = self.learn_phase(&mut clock) {
                loss_sum += loss.0;
                loss_n += loss.1;
            }
            if let Some(p) = self.profile.as_mut() {
                clock.add_to(p);
            }
            if report.done {
                break;
            }
            if out_of_slots(&self.counters) {
                return None;
            }
        }
        Some(EpisodeMetrics {
            episode: self.counters.episode,
            global_slot: self.counters.global_slot,
            learn_steps: self.counters.learn_steps,
            reward,
            length,
            age: age_sum / f64::from(length.max(1)),
            power_mw: power_sum / f64::from(length.max(1)),
            epsilon: self.cfg.epsilon(self.counters.global_slot - 1),
            loss: (loss_n > 0).then(|| (loss_sum / loss_n as f64) as f32),
            slots_per_s: length as f64 / episode_start.elapsed().as_secs_f64().max(1e-9),
        })
    }

    /// One slot of play: every active agent decides, in index order (its previous transition
    /// is completed with this observation); the slot closes with the shared (possibly shaped)
    /// reward to every open transition; at the episode's end a time limit bootstraps from the
    /// last state, a terminal does not.
    fn play_slot<E: MultiAgentEnv>(&mut self, env: &mut E, clock: &mut SlotClock) -> SlotReport {
        let eps = self.cfg.epsilon(self.counters.global_slot);
        for u in 0..self.n_agents {
            if !env.is_active(u) {
                continue;
            }
            let lap = clock.lap();
            env.observe(u, &mut self.obs);
            env.legal(u, &mut self.legal);
            pack_mask(&self.legal, &mut self.legal_bits);
            let action = self.select_action(eps, || env.guide_action(u));
            clock.acted(lap);
            self.pending
                .decide(u, &self.obs, &self.legal_bits, action, &mut self.replay);
            env.act(u, action);
        }
        let report = env.end_slot();
        self.pending.reward(
            (env.train_reward(&report) + self.cfg.reward_offset) * self.cfg.reward_scale,
            self.cfg.gamma,
        );
        if report.done {
            for u in 0..self.n_agents {
                if env.bootstrap_at_end(u, &mut self.obs, &mut self.legal) {
                    pack_mask(&self.legal, &mut self.legal_bits);
                    self.pending
                        .truncate(u, &self.obs, &self.legal_bits, &mut self.replay);
                }
            }
            self.pending.finish(&mut self.replay);
        }
        self.counters.global_slot += 1;
        report
    }

    /// The learn steps due after this slot (sample, Double-DQN TD target, Huber loss, clipped
    /// Adam step, target update); the sum and count of their losses, `None` if none was due.
    fn learn_phase(&mut self, clock: &mut SlotClock) -> Option<(f64, u32)> {
        let due = self.counters.global_slot > self.cfg.learning_starts
            && self
                .counters
                .global_slot
                .is_multiple_of(self.cfg.train_frequency)
            && self.replay.len() >= self.cfg.batch_size;
        if !due {
            return None;
        }
        let (mut loss_sum, mut loss_n) = (0.0f64, 0u32);
        for _ in 0..self.cfg.gradient_steps {
            let lap = clock.lap();
            self.replay
                .sample(&mut self.rng_replay, self.cfg.gamma, &mut self.batch);
            clock.sampled(lap);
            let times = self.profile.as_mut().map(|p| &mut p.learn_parts);
            loss_sum += self.learner.learn(&self.batch, times) as f64;
            loss_n += 1;
            self.counters.learn_steps += 1;
            match self.cfg.target_update {
                TargetUpdate::Hard { period } => {
                    if self.counters.learn_steps.is_multiple_of(period) {
                        self.learner.update_target(1.0);
                    }
                }
                TargetUpdate::Soft { tau } => self.learner.update_target(tau),
            }
        }
        Some((loss_sum, loss_n))
    }
}

/// The stopwatch of one slot for [`SlotProfile`]; with profiling off every call is a no-op
/// and no clock is read.
struct SlotClock {
    on: bool,
    t0: Option<Instant>,
    t1: Option<Instant>,
    act: Duration,
    sample: Duration,
}

impl SlotClock {
    fn start(on: bool) -> Self {
        Self {
            on,
            t0: on.then(Instant::now),
            t1: None,
            act: Duration::ZERO,
            sample: Duration::ZERO,
        }
    }

    fn lap(&self) -> Option<Instant> {
        self.on.then(Instant::now)
    }

    fn acted(&mut self, lap: Option<Instant>) {
        if let Some(t) = lap {
            self.act += t.elapsed();
        }
    }

    fn sampled(&mut self, lap: Option<Instant>) {
        if let Some(t) = lap {
            self.sample += t.elapsed();
        }
    }

    /// Play is over; learning starts.
    fn played(&mut self) {
        self.t1 = self.lap();
    }

    fn add_to(&self, p: &mut SlotProfile) {
        let (Some(t0), Some(t1)) = (self.t0, self.t1) else {
            return;
        };
        let ms = |d: Duration| d.as_secs_f64() * 1e3;
        p.slots += 1;
        p.act += ms(self.act);
        p.env += ms(t1 - t0) - ms(self.act);
        p.sample += ms(self.sample);
        p.learn += ms(t1.elapsed()) - ms(self.sample);
    }
}

/// Builds a trainer for `env` and runs it on `budget`.
pub fn train<E: MultiAgentEnv>(
    env: &mut E,
    cfg: DqnConfig,
    budget: Budget,
    callbacks: &mut impl Callbacks,
) -> Result<Trainer, TrainError> {
    let mut trainer = Trainer::new(cfg, env.obs_dim(), env.n_actions(), env.n_agents())?;
    trainer.run(env, budget, callbacks)?;
    Ok(trainer)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dqn::config::Engine;
    use crate::dqn::toy::{ToyEnv, ToySpec};

    pub(crate) fn small_config(seed: u64) -> DqnConfig {
        DqnConfig {
            seed,
            hidden: vec![32, 32],
            buffer_size: 2_000,
            batch_size: 16,
            learning_starts: 50,
            exploration_slots: 300,
            target_update: TargetUpdate::Hard { period: 25 },
            learning_rate: 1e-3,
            // The plain DQN these tests were written for: 1-step returns, episode ends
            // terminal, no guide, unscaled rewards.
            gamma: 0.99,
            n_step: 1,
            bootstrap_at_end: false,
            guide_fraction: 0.0,
            reward_scale: 1.0,
            ..DqnConfig::default()
        }
    }

    #[test]
    fn smoke_run_of_200_slots_learns_and_reports() {
        for &engine in Engine::BUILT {
            let mut env = ToyEnv::new(ToySpec::reference_code());
            let cfg = DqnConfig {
                engine,
                ..small_config(3)
            };
            let init = Learner::new(&cfg, 27, 55).unwrap().online().clone();
            let mut episodes = Vec::new();
            let trainer = train(
                &mut env,
                cfg,
                Budget::slots(200),
                &mut |m: &EpisodeMetrics| {
                    episodes.push(*m);
                    Control::Continue
                },
            )
            .unwrap();
            let c = trainer.counters();
            assert_eq!(c.global_slot, 200);
            assert_eq!(c.learn_steps, 150, "one learn step per slot after slot 50");
            assert_eq!(episodes.len(), 2, "two full 100-slot episodes");
            assert!(episodes[1].loss.is_some_and(|l| l.is_finite()));
            assert!(episodes[0].age >= 1.0 && episodes[0].power_mw >= 0.0);
            assert!(episodes[0].reward < 0.0 && episodes[0].length == 100);
            assert_eq!(
                trainer.replay().len(),
                400,
                "one transition per agent and slot"
            );
            assert_ne!(
                trainer.learner().online().params(),
                init.params(),
                "{engine:?}: the weights changed"
            );
            assert!(trainer
                .learner()
                .online()
                .params()
                .iter()
                .all(|p| p.is_finite()));
        }
    }

    /// The toy world with a guide that always suggests its highest legal action, recording
    /// what was suggested and what was taken.
    struct Guided {
        inner: ToyEnv,
        suggested: Vec<usize>,
        taken: Vec<usize>,
    }

    impl MultiAgentEnv for Guided {
        fn n_agents(&self) -> usize {
            self.inner.n_agents()
        }
        fn obs_dim(&self) -> usize {
            self.inner.obs_dim()
        }
        fn n_actions(&self) -> usize {
            self.inner.n_actions()
        }
        fn reset(&mut self, seed: u64) {
            self.inner.reset(seed)
        }
        fn is_active(&self, u: usize) -> bool {
            self.inner.is_active(u)
        }
        fn observe(&self, u: usize, out: &mut [f32]) {
            self.inner.observe(u, out)
        }
        fn legal(&self, u: usize, out: &mut [bool]) {
            self.inner.legal(u, out)
        }
        fn act(&mut self, u: usize, a: usize) {
            self.taken.push(a);
            self.inner.act(u, a)
        }
        fn end_slot(&mut self) -> crate::dqn::env::SlotReport {
            self.inner.end_slot()
        }
        fn guide_action(&mut self, u: usize) -> Option<usize> {
            let mut legal = vec![false; self.n_actions()];
            self.inner.legal(u, &mut legal);
            let a = legal.iter().rposition(|&l| l)?;
            self.suggested.push(a);
            Some(a)
        }
    }

    #[test]
    fn exploration_follows_the_guide_for_its_fraction_of_random_decisions() {
        for (fraction, eps) in [(1.0f32, 1.0f32), (0.0, 1.0), (1.0, 0.0), (0.5, 1.0)] {
            let mut env = Guided {
                inner: ToyEnv::new(ToySpec::reference_code()),
                suggested: Vec::new(),
                taken: Vec::new(),
            };
            let cfg = DqnConfig {
                guide_fraction: fraction,
                start_e: eps,
                end_e: eps,
                learning_starts: 10_000,
                ..small_config(2)
            };
            train(&mut env, cfg, Budget::slots(300), &mut NoCallbacks).unwrap();
            let n = env.taken.len();
            assert!(n >= 300);
            match (fraction, eps) {
                (1.0, 1.0) => assert_eq!(env.suggested, env.taken, "every decision guided"),
                (0.0, _) | (_, 0.0) => assert!(env.suggested.is_empty(), "guide never asked"),
                _ => {
                    // About half of the decisions asked the guide, and took its action.
                    let asked = env.suggested.len() as f64 / n as f64;
                    assert!((0.4..0.6).contains(&asked), "{asked}");
                }
            }
        }
    }

    #[test]
    fn two_runs_with_one_seed_give_identical_weights() {
        let run = || {
            let mut env = ToyEnv::new(ToySpec::reference_code());
            let t = train(
                &mut env,
                DqnConfig {
                    hidden: vec![64, 64],
                    ..small_config(9)
                },
                Budget::slots(2_000),
                &mut NoCallbacks,
            )
            .unwrap();
            (
                t.learner().online().clone(),
                t.learner().target_layers(),
                t.counters(),
            )
        };
        let (a, b) = (run(), run());
        assert_eq!(a.0.params(), b.0.params());
        assert_eq!(a.1, b.1);
        assert_eq!(a.2, b.2);
        let mut env = ToyEnv::new(ToySpec::reference_code());
        let other = train(
            &mut env,
            DqnConfig {
                hidden: vec![64, 64],
                ..small_config(10)
            },
            Budget::slots(2_000),
            &mut NoCallbacks,
        )
        .unwrap();
        assert_ne!(
            other.learner().online().params(),
            a.0.params(),
            "another seed, other weights"
        );
    }

    #[test]
    fn inactive_agents_store_spanning_transitions() {
        let spec = ToySpec {
            charging: Some((10, 3)),
            episode_len: (30, 30),
            ..ToySpec::reference_code()
        };
        let mut env = ToyEnv::new(spec);
        let cfg = DqnConfig {
            learning_starts: 1_000,
            ..small_config(4)
        };
        let t = train(&mut env, cfg, Budget::episodes(1), &mut NoCallbacks).unwrap();
        // Each agent is active 7 slots of 10: 21 decisions each over 30 slots.
        assert_eq!(t.replay().len(), 42);
        let spans: Vec<u32> = (0..42).map(|i| t.replay().meta(i).2).collect();
        assert!(
            spans.contains(&4),
            "a decision before a 3-slot charge spans 4 slots"
        );
        assert_eq!(
            (0..42).filter(|&i| t.replay().meta(i).3).count(),
            2,
            "one terminal per agent"
        );
    }

    #[test]
    fn the_reward_offset_enters_every_stored_reward_before_the_scale() {
        // No learn step in the episode: both runs take the same (random) actions.
        let run = |reward_offset: f32, reward_scale: f32| {
            let mut env = ToyEnv::new(ToySpec::reference_code());
            let cfg = DqnConfig {
                learning_starts: 1_000,
                reward_offset,
                reward_scale,
                ..small_config(6)
            };
            let t = train(&mut env, cfg, Budget::episodes(1), &mut NoCallbacks).unwrap();
            (0..t.replay().len())
                .map(|i| t.replay().meta(i))
                .collect::<Vec<_>>()
        };
        let plain = run(0.0, 1.0);
        let shifted = run(3.0, 0.5);
        assert_eq!(plain.len(), shifted.len());
        assert!(!plain.is_empty());
        for (p, s) in plain.iter().zip(&shifted) {
            assert_eq!((p.0, p.2, p.3), (s.0, s.2, s.3), "same actions and spans");
            assert_eq!(p.2, 1, "one slot per decision in the toy world");
            let want = (p.1 + 3.0) * 0.5;
            assert!((s.1 - want).abs() < 1e-5, "{} against {want}", s.1);
        }
    }

    #[test]
    fn callbacks_can_stop_and_sizes_are_checked() {
        let mut env = ToyEnv::new(ToySpec::reference_code());
        let mut n = 0;
        let t = train(
            &mut env,
            small_config(1),
            Budget::episodes(10),
            &mut |_: &EpisodeMetrics| {
                n += 1;
                if n == 2 {
                    Control::Stop
                } else {
                    Control::Continue
                }
            },
        )
        .unwrap();
        assert_eq!(t.counters().episode, 2);
        let mut wrong = ToyEnv::new(ToySpec::paper());
        let mut t = t;
        assert_eq!(
            t.run(&mut wrong, Budget::episodes(1), &mut NoCallbacks),
            Err(TrainError::EnvMismatch)
        );
        let bad = DqnConfig {
            gamma: 2.0,
            ..small_config(1)
        };
        assert!(matches!(
            train(&mut env, bad, Budget::episodes(1), &mut NoCallbacks),
            Err(TrainError::Config(_))
        ));
    }
}

//! The environment interface the trainer drives.
//!
//! The trainer owns no physics: it talks to the world only through [`MultiAgentEnv`]. The real
//! implementation lives with the scenario code; the unit tests' toy environment is a stand-in with the same
//! sizes for tests and benchmarks; [`super::world_env::WorldEnv`] is the real world.

pub use policy_core::SlotReport;

/// A multi-agent environment in which agents decide one after another within a slot (later agents
/// see earlier agents' claims).
pub trait MultiAgentEnv {
    /// Number of agents (UAVs); agents decide in index order within a slot.
    fn n_agents(&self) -> usize;
    /// Length of one agent's observation vector.
    fn obs_dim(&self) -> usize;
    /// Number of discrete actions per agent.
    fn n_actions(&self) -> usize;
    /// Starts a new episode; everything random in it derives from `seed`.
    fn reset(&mut self, seed: u64);
    /// Does agent `u` decide in this slot (false while landed/charging)?
    fn is_active(&self, u: usize) -> bool;
    /// Observation of agent `u` at its decision point in the current slot (features in [0,1]).
    fn observe(&self, u: usize, out: &mut [f32]);
    /// Legal actions of agent `u` now: out[a] = true if legal. At least one action is always legal.
    fn legal(&self, u: usize, out: &mut [bool]);
    /// Agent `u` commits action `a` (legal) for this slot.
    fn act(&mut self, u: usize, a: usize);
    /// Closes the slot after every active agent acted. The trainer uses the shared `reward` and
    /// `done`, and averages `age` and `power_mw` over the episode for its metrics.
    fn end_slot(&mut self) -> SlotReport;
    /// A guide's action for agent `u` now (legal), for exploration (see
    /// [`super::DqnConfig::guide_fraction`]); `None` (the default) when the environment has no
    /// guide.
    fn guide_action(&mut self, u: usize) -> Option<usize> {
        let _ = u;
        None
    }
    /// After the episode ended ([`SlotReport::done`]): if the end is a time limit rather
    /// than a terminal state, writes agent `u`'s observation and legal actions in the state the
    /// episode stopped in and returns true, and the learner bootstraps its open transitions
    /// from there; false (the default) makes the end terminal (no bootstrap).
    fn bootstrap_at_end(&self, u: usize, obs: &mut [f32], legal: &mut [bool]) -> bool {
        let _ = (u, obs, legal);
        false
    }
    /// The reward the learner stores for the slot [`end_slot`](Self::end_slot) just closed
    /// (before [`super::DqnConfig::reward_scale`]); by default the report's own reward. An
    /// environment may shape it here (e.g. potential-based shaping, which leaves the optimal
    /// policy unchanged); the metrics always use the report's reward.
    fn train_reward(&self, report: &SlotReport) -> f32 {
        report.reward
    }
}

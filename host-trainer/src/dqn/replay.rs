//! Experience replay: a preallocated ring of per-agent transitions, and the bookkeeping that
//! completes each agent's transition when its next observation is known.
//!
//! A transition of agent `u` is `(o_u(t), a_u(t), R, o_u(t'), legal_u(t'), done)`, where `t'` is
//! `u`'s next decision point. Normally `t' = t + 1` and `R = r(t)`. While `u` is inactive
//! (landed, charging) it makes no decisions; its open transition then spans the `k` slots until
//! it decides again and is stored as a semi-MDP step: `R = sum_{i<k} gamma^i r(t+i)` with
//! bootstrap factor `gamma^k` (`span = k`), so the Q-value keeps meaning "discounted return from
//! this decision on" whatever the charging time. At episode end every open transition is stored
//! with `done = true` (no bootstrap; its next observation is zeros and its mask empty).

use serde::{Deserialize, Serialize};

use super::rng::Rng;

/// Number of `u64` words of a packed mask over `n_actions` actions.
pub fn mask_words(n_actions: usize) -> usize {
    n_actions.div_ceil(64)
}

/// Packs a `bool` mask into `out` (`mask_words(mask.len())` words).
pub fn pack_mask(mask: &[bool], out: &mut [u64]) {
    out.fill(0);
    for (a, _) in mask.iter().enumerate().filter(|(_, &l)| l) {
        out[a / 64] |= 1 << (a % 64);
    }
}

/// One transition to store, borrowed from the caller.
#[derive(Clone, Copy, Debug)]
pub struct Transition<'a> {
    /// Observation at the decision.
    pub obs: &'a [f32],
    /// Action taken.
    pub action: usize,
    /// (Discounted) reward over the span, already scaled.
    pub reward: f32,
    /// Slots until the next decision (1 unless the agent was inactive in between).
    pub span: u32,
    /// Observation at the next decision (ignored when `done`).
    pub next_obs: &'a [f32],
    /// Packed legal mask at the next decision.
    pub next_legal: &'a [u64],
    /// The episode ended within the span: no bootstrap.
    pub done: bool,
}

/// A uniformly sampled minibatch, laid out for the learners.
#[derive(Clone, Debug, Default)]
pub struct Batch {
    /// Rows in the batch.
    pub size: usize,
    /// Observation width.
    pub obs_dim: usize,
    /// Number of actions.
    pub n_actions: usize,
    /// `[2 * size][obs_dim]`: rows `0..size` are the states, rows `size..2 size` the next states
    /// (one contiguous block, so the online net evaluates both in one forward pass).
    pub states: Vec<f32>,
    /// Action of each row.
    pub actions: Vec<u32>,
    /// Reward of each row.
    pub rewards: Vec<f32>,
    /// Bootstrap factor of each row: `(1 - done) * gamma^span`.
    pub discounts: Vec<f32>,
    /// `[size][mask_words]` packed legal masks of the next states.
    pub next_legal: Vec<u64>,
}

impl Batch {
    /// An empty batch of the given shape (buffers allocated once).
    pub fn new(size: usize, obs_dim: usize, n_actions: usize) -> Self {
        Self {
            size,
            obs_dim,
            n_actions,
            states: vec![0.0; 2 * size * obs_dim],
            actions: vec![0; size],
            rewards: vec![0.0; size],
            discounts: vec![0.0; size],
            next_legal: vec![0; size * mask_words(n_actions)],
        }
    }

    /// Words per packed mask.
    pub fn mask_words(&self) -> usize {
        mask_words(self.n_actions)
    }

    /// Row `i`'s next-state legal mask.
    pub fn legal(&self, i: usize) -> &[u64] {
        let w = self.mask_words();
        &self.next_legal[i * w..(i + 1) * w]
    }
}

/// A replay buffer that does not match the trainer's sizes (e.g. from a foreign checkpoint).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ReplayShapeError;

/// Fixed-capacity ring of transitions in flat arrays (struct of arrays).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReplayBuffer {
    capacity: usize,
    obs_dim: usize,
    n_actions: usize,
    len: usize,
    next: usize,
    obs: Vec<f32>,
    next_obs: Vec<f32>,
    next_legal: Vec<u64>,
    action: Vec<u32>,
    reward: Vec<f32>,
    span: Vec<u32>,
    done: Vec<bool>,
}

impl ReplayBuffer {
    /// A buffer of `capacity` transitions, all storage allocated now.
    pub fn new(capacity: usize, obs_dim: usize, n_actions: usize) -> Self {
        Self {
            capacity,
            obs_dim,
            n_actions,
            len: 0,
            next: 0,
            obs: vec![0.0; capacity * obs_dim],
            next_obs: vec![0.0; capacity * obs_dim],
            next_legal: vec![0; capacity * mask_words(n_actions)],
            action: vec![0; capacity],
            reward: vec![0.0; capacity],
            span: vec![0; capacity],
            done: vec![false; capacity],
        }
    }

    /// Stored transitions.
    pub fn len(&self) -> usize {
        self.len
    }

    /// No transition stored yet.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Maximum number of transitions.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Slot the next push writes (the oldest transition once full).
    pub fn write_index(&self) -> usize {
        self.next
    }

    /// Checks sizes against the trainer's (for a buffer read from a checkpoint).
    pub fn check(
        &self,
        capacity: usize,
        obs_dim: usize,
        n_actions: usize,
    ) -> Result<(), ReplayShapeError> {
        let w = mask_words(n_actions);
        let ok = self.capacity == capacity
            && self.obs_dim == obs_dim
            && self.n_actions == n_actions
            && self.len <= capacity
            && self.next < capacity.max(1)
            && self.obs.len() == capacity * obs_dim
            && self.next_obs.len() == capacity * obs_dim
            && self.next_legal.len() == capacity * w
            && self.action.len() == capacity
            && self.reward.len() == capacity
            && self.span.len() == capacity
            && self.done.len() == capacity
            && self.action.iter().all(|&a| (a as usize) < n_actions);
        if ok {
            Ok(())
        } else {
            Err(ReplayShapeError)
        }
    }

    /// Whether every stored observation and reward is finite.
    pub fn is_finite(&self) -> bool {
        let f = |v: &[f32]| v.iter().all(|x| x.is_finite());
        f(&self.obs) && f(&self.next_obs) && f(&self.reward)
    }

    /// Sets the first stored reward to NaN (the checkpoint tests' poisoned buffer).
    #[cfg(test)]
    pub(crate) fn poison_for_test(&mut self) {
        if let Some(r) = self.reward.first_mut() {
            *r = f32::NAN;
        }
    }

    /// Appends a transition, overwriting the oldest once full.
    pub fn push(&mut self, t: &Transition<'_>) {
        debug_assert!(t.action < self.n_actions);
        let (i, d, w) = (self.next, self.obs_dim, mask_words(self.n_actions));
        self.obs[i * d..(i + 1) * d].copy_from_slice(&t.obs[..d]);
        if t.done {
            self.next_obs[i * d..(i + 1) * d].fill(0.0);
            self.next_legal[i * w..(i + 1) * w].fill(0);
        } else {
            self.next_obs[i * d..(i + 1) * d].copy_from_slice(&t.next_obs[..d]);
            self.next_legal[i * w..(i + 1) * w].copy_from_slice(&t.next_legal[..w]);
        }
        self.action[i] = t.action as u32;
        self.reward[i] = t.reward;
        self.span[i] = t.span;
        self.done[i] = t.done;
        self.next = (i + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
    }

    /// Fills `batch` with `batch.size` transitions drawn uniformly with replacement.
    /// The buffer must not be empty.
    pub fn sample(&self, rng: &mut Rng, gamma: f32, batch: &mut Batch) {
        assert!(self.len > 0, "sample from an empty replay buffer");
        let (b, d, w) = (batch.size, self.obs_dim, mask_words(self.n_actions));
        debug_assert_eq!(
            (batch.obs_dim, batch.n_actions),
            (self.obs_dim, self.n_actions)
        );
        let (states, next_states) = batch.states.split_at_mut(b * d);
        for r in 0..b {
            let i = rng.below(self.len);
            states[r * d..(r + 1) * d].copy_from_slice(&self.obs[i * d..(i + 1) * d]);
            next_states[r * d..(r + 1) * d].copy_from_slice(&self.next_obs[i * d..(i + 1) * d]);
            batch.next_legal[r * w..(r + 1) * w]
                .copy_from_slice(&self.next_legal[i * w..(i + 1) * w]);
            batch.actions[r] = self.action[i];
            batch.rewards[r] = self.reward[i];
            batch.discounts[r] = if self.done[i] {
                0.0
            } else {
                gamma.powi(self.span[i] as i32)
            };
        }
    }

    /// Transition `i` as `(action, reward, span, done)` (for tests and inspection).
    pub fn meta(&self, i: usize) -> (usize, f32, u32, bool) {
        (
            self.action[i] as usize,
            self.reward[i],
            self.span[i],
            self.done[i],
        )
    }

    /// Observation of transition `i`.
    pub fn obs(&self, i: usize) -> &[f32] {
        &self.obs[i * self.obs_dim..(i + 1) * self.obs_dim]
    }

    /// Next observation of transition `i`.
    pub fn next_obs(&self, i: usize) -> &[f32] {
        &self.next_obs[i * self.obs_dim..(i + 1) * self.obs_dim]
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct Open {
    obs: Vec<f32>,
    action: usize,
    reward: f32,
    span: u32,
    weight: f32,
}

/// Each agent's transitions that wait for a later observation (see the module docs).
///
/// With `n_step = n`, agent `u`'s transition from decision `d` is completed at `u`'s decision
/// `d + n` (n-step return): `R = sum over the slots in between of gamma^i r`, bootstrap factor
/// `gamma^span` with `span` the slots from `d` to `d + n`. `n = 1` is one-step Q-learning.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PendingTransitions {
    n_step: usize,
    open: Vec<std::collections::VecDeque<Open>>,
    spare: Vec<Vec<f32>>,
}

impl PendingTransitions {
    /// No transition open, for `n_agents` agents, one-step returns.
    pub fn new(n_agents: usize) -> Self {
        Self::with_n_step(n_agents, 1)
    }

    /// No transition open, for `n_agents` agents, `n_step`-step returns (`n_step >= 1`).
    pub fn with_n_step(n_agents: usize, n_step: usize) -> Self {
        Self {
            n_step: n_step.max(1),
            open: vec![std::collections::VecDeque::new(); n_agents],
            spare: Vec::new(),
        }
    }

    /// Agent `u` is at a decision point with observation `obs` and packed legal mask `legal`,
    /// and takes `action`: completes `u`'s oldest open transition into `buf` once `n_step`
    /// are open (with this observation as its next one), then opens a new one.
    pub fn decide(
        &mut self,
        u: usize,
        obs: &[f32],
        legal: &[u64],
        action: usize,
        buf: &mut ReplayBuffer,
    ) {
        let queue = &mut self.open[u];
        if queue.len() >= self.n_step {
            if let Some(prev) = queue.pop_front() {
                buf.push(&Transition {
                    obs: &prev.obs,
                    action: prev.action,
                    reward: prev.reward,
                    span: prev.span,
                    next_obs: obs,
                    next_legal: legal,
                    done: false,
                });
                self.spare.push(prev.obs);
            }
        }
        let mut o = self.spare.pop().unwrap_or_default();
        o.clear();
        o.extend_from_slice(obs);
        queue.push_back(Open {
            obs: o,
            action,
            reward: 0.0,
            span: 0,
            weight: 1.0,
        });
    }

    /// The slot closed with shared reward `r` (already scaled): every open transition earns
    /// `gamma^span * r` and spans one more slot.
    pub fn reward(&mut self, r: f32, gamma: f32) {
        for o in self.open.iter_mut().flatten() {
            o.reward += o.weight * r;
            o.weight *= gamma;
            o.span += 1;
        }
    }

    /// The episode ended: stores every open transition with `done = true`.
    pub fn finish(&mut self, buf: &mut ReplayBuffer) {
        for queue in self.open.iter_mut() {
            store_all(queue, &mut self.spare, buf, &[], &[], true);
        }
    }

    /// The episode stopped at a time limit: stores agent `u`'s open transitions with the
    /// state it stopped in as their next one (`done = false`, so they bootstrap from it).
    pub fn truncate(&mut self, u: usize, obs: &[f32], legal: &[u64], buf: &mut ReplayBuffer) {
        if let Some(queue) = self.open.get_mut(u) {
            store_all(queue, &mut self.spare, buf, obs, legal, false);
        }
    }

    /// Drops every open transition (without storing it).
    pub fn clear(&mut self) {
        for queue in self.open.iter_mut() {
            self.spare.extend(queue.drain(..).map(|o| o.obs));
        }
    }
}

/// Stores every transition of `queue` with the given next state (ignored when `done`) and
/// keeps their observation buffers in `spare`.
fn store_all(
    queue: &mut std::collections::VecDeque<Open>,
    spare: &mut Vec<Vec<f32>>,
    buf: &mut ReplayBuffer,
    next_obs: &[f32],
    next_legal: &[u64],
    done: bool,
) {
    for o in queue.drain(..) {
        buf.push(&Transition {
            obs: &o.obs,
            action: o.action,
            reward: o.reward,
            span: o.span,
            next_obs,
            next_legal,
            done,
        });
        spare.push(o.obs);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn push_n(buf: &mut ReplayBuffer, from: usize, n: usize) {
        let legal = [0b1u64];
        for k in from..from + n {
            let o = [k as f32, 0.0];
            buf.push(&Transition {
                obs: &o,
                action: k % 3,
                reward: -(k as f32),
                span: 1,
                next_obs: &[k as f32 + 0.5, 1.0],
                next_legal: &legal,
                done: k % 4 == 3,
            });
        }
    }

    #[test]
    fn ring_wraps_around_and_overwrites_the_oldest() {
        let mut buf = ReplayBuffer::new(5, 2, 3);
        push_n(&mut buf, 0, 3);
        assert_eq!((buf.len(), buf.write_index()), (3, 3));
        push_n(&mut buf, 3, 4); // k = 3..7: slots 3, 4, 0, 1
        assert_eq!((buf.len(), buf.write_index()), (5, 2));
        assert_eq!(buf.obs(0), &[5.0, 0.0]);
        assert_eq!(buf.obs(1), &[6.0, 0.0]);
        assert_eq!(buf.obs(2), &[2.0, 0.0]);
        assert_eq!(buf.meta(1), (0, -6.0, 1, false));
        assert_eq!(buf.meta(3), (0, -3.0, 1, true));
        assert_eq!(
            buf.next_obs(3),
            &[0.0, 0.0],
            "done rows store no next observation"
        );
        assert_eq!(buf.check(5, 2, 3), Ok(()));
        assert_eq!(buf.check(6, 2, 3), Err(ReplayShapeError));
    }

    #[test]
    fn sampling_is_seeded_and_within_the_filled_part() {
        let mut buf = ReplayBuffer::new(100, 2, 3);
        push_n(&mut buf, 0, 10);
        let mut b1 = Batch::new(32, 2, 3);
        let mut b2 = Batch::new(32, 2, 3);
        buf.sample(&mut Rng::new(9, 3), 0.9, &mut b1);
        buf.sample(&mut Rng::new(9, 3), 0.9, &mut b2);
        assert_eq!(b1.states, b2.states);
        for r in 0..32 {
            let k = b1.states[r * 2] as usize;
            assert!(k < 10);
            assert_eq!(b1.actions[r] as usize, k % 3);
            assert_eq!(b1.discounts[r], if k % 4 == 3 { 0.0 } else { 0.9 });
            assert_eq!(
                b1.states[(32 + r) * 2],
                if k % 4 == 3 { 0.0 } else { k as f32 + 0.5 }
            );
        }
    }

    #[test]
    fn pending_transitions_span_inactive_slots() {
        let mut buf = ReplayBuffer::new(10, 1, 2);
        let mut p = PendingTransitions::new(2);
        let all = [0b11u64];
        // Slot 0: both decide.
        p.decide(0, &[0.0], &all, 1, &mut buf);
        p.decide(1, &[10.0], &all, 0, &mut buf);
        p.reward(-1.0, 0.5);
        // Slot 1: agent 1 charges.
        p.decide(0, &[1.0], &all, 0, &mut buf);
        p.reward(-2.0, 0.5);
        // Slot 2: agent 1 is back.
        p.decide(0, &[2.0], &all, 1, &mut buf);
        p.decide(1, &[12.0], &all, 1, &mut buf);
        p.reward(-4.0, 0.5);
        p.finish(&mut buf);
        assert_eq!(buf.len(), 5);
        // Agent 0, slot 0 -> 1.
        assert_eq!(
            (buf.obs(0), buf.next_obs(0), buf.meta(0)),
            (&[0.0][..], &[1.0][..], (1, -1.0, 1, false))
        );
        // Agent 0, slot 1 -> 2.
        assert_eq!(buf.meta(1), (0, -2.0, 1, false));
        // Agent 1, slot 0 -> 2: R = -1 + 0.5 * -2, bootstrap gamma^2.
        assert_eq!(
            (buf.obs(2), buf.next_obs(2), buf.meta(2)),
            (&[10.0][..], &[12.0][..], (0, -2.0, 2, false))
        );
        // Episode end: both open ones are terminal.
        assert_eq!(buf.meta(3), (1, -4.0, 1, true));
        assert_eq!(buf.meta(4), (1, -4.0, 1, true));
        let mut b = Batch::new(64, 1, 2);
        buf.sample(&mut Rng::new(1, 1), 0.5, &mut b);
        for r in 0..64 {
            if b.states[r] == 10.0 {
                assert_eq!(b.discounts[r], 0.25);
            }
        }
    }

    #[test]
    fn truncation_bootstraps_every_open_transition_from_the_last_state() {
        let mut buf = ReplayBuffer::new(10, 1, 2);
        let mut p = PendingTransitions::with_n_step(2, 2);
        let all = [0b11u64];
        p.decide(0, &[0.0], &all, 1, &mut buf);
        p.decide(1, &[10.0], &all, 0, &mut buf);
        p.reward(-1.0, 0.5);
        p.decide(0, &[1.0], &all, 0, &mut buf);
        p.reward(-2.0, 0.5);
        // The episode stops at a time limit: agent 0 truncates, agent 1 (charging) does not.
        p.truncate(0, &[7.0], &[0b10], &mut buf);
        p.finish(&mut buf);
        assert_eq!(buf.len(), 3);
        // Agent 0's two open transitions bootstrap from [7]: spans 2 and 1, not done.
        assert_eq!(
            (buf.obs(0), buf.next_obs(0), buf.meta(0)),
            (&[0.0][..], &[7.0][..], (1, -2.0, 2, false))
        );
        assert_eq!(
            (buf.obs(1), buf.next_obs(1), buf.meta(1)),
            (&[1.0][..], &[7.0][..], (0, -2.0, 1, false))
        );
        // Agent 1's is terminal.
        assert_eq!(buf.meta(2), (0, -2.0, 2, true));
        let mut b = Batch::new(64, 1, 2);
        buf.sample(&mut Rng::new(1, 1), 0.5, &mut b);
        for r in 0..64 {
            let d = b.discounts[r];
            match b.states[r] {
                0.0 => assert_eq!(d, 0.25),
                1.0 => assert_eq!(d, 0.5),
                _ => assert_eq!(d, 0.0),
            }
        }
        // Nothing stays open.
        assert!(p.open.iter().all(|q| q.is_empty()));
    }

    #[test]
    fn n_step_transitions_sum_discounted_rewards_and_bootstrap_n_decisions_later() {
        let mut buf = ReplayBuffer::new(10, 1, 2);
        let mut p = PendingTransitions::with_n_step(1, 3);
        let all = [0b11u64];
        for (t, r) in [-1.0f32, -2.0, -4.0, -8.0].iter().enumerate() {
            p.decide(0, &[t as f32], &all, t % 2, &mut buf);
            p.reward(*r, 0.5);
        }
        // Decision 3 completed decision 0: R = -1 + 0.5 * -2 + 0.25 * -4, span 3.
        assert_eq!(buf.len(), 1);
        assert_eq!(
            (buf.obs(0), buf.next_obs(0), buf.meta(0)),
            (&[0.0][..], &[3.0][..], (0, -3.0, 3, false))
        );
        p.finish(&mut buf);
        // Decisions 1, 2, 3 end with the episode: spans 3, 2, 1, no bootstrap.
        assert_eq!(buf.meta(1), (1, -2.0 + 0.5 * -4.0 + 0.25 * -8.0, 3, true));
        assert_eq!(buf.meta(2), (0, -4.0 + 0.5 * -8.0, 2, true));
        assert_eq!(buf.meta(3), (1, -8.0, 1, true));
    }

    #[test]
    fn masks_pack_into_words() {
        let mut m = vec![false; 130];
        m[0] = true;
        m[64] = true;
        m[129] = true;
        let mut w = [0u64; 3];
        pack_mask(&m, &mut w);
        assert_eq!(w, [1, 1, 1 << 1]);
        assert_eq!(mask_words(130), 3);
        assert_eq!(mask_words(64), 1);
    }
}

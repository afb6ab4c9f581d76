//! A stand-in environment with the sizes of the real scenarios, for tests and benchmarks.
//!
//! The toy keeps the shape of the real decision problem (a grid, clusters with ages, actions
//! `move * (L + 1) + schedule`, a cluster claimed by an earlier agent is illegal for later ones,
//! a shared negative reward) but none of its physics. It is not a model of the paper.

use policy_core::world::SlotEvents;

use super::env::{MultiAgentEnv, SlotReport};

/// Sizes and options of a [`ToyEnv`].
#[derive(Clone, Debug, PartialEq)]
pub struct ToySpec {
    /// Observation length (features past the natural ones are zero padding).
    pub obs_dim: usize,
    /// Number of agents.
    pub n_agents: usize,
    /// Grid side in cells.
    pub grid: usize,
    /// Number of clusters `L`; the action count is `5 (L + 1)`.
    pub n_clusters: usize,
    /// Age cap.
    pub a_max: f32,
    /// Episode length range in slots (inclusive), drawn per episode from the reset seed.
    pub episode_len: (u32, u32),
    /// `Some((period, duration))`: agent `u` is inactive (charging) for `duration` slots of every
    /// `period`, phase-shifted by `u * period / n_agents`.
    pub charging: Option<(u32, u32)>,
}

impl ToySpec {
    /// The `paper` preset's sizes: obs 57, 130 actions, 2 agents, 40-70 slot episodes.
    pub fn paper() -> Self {
        Self {
            obs_dim: 57,
            n_agents: 2,
            grid: 11,
            n_clusters: 25,
            a_max: 30.0,
            episode_len: (40, 70),
            charging: None,
        }
    }

    /// The `reference-code` preset's sizes: obs 27, 55 actions, 2 agents, 100-slot episodes.
    pub fn reference_code() -> Self {
        Self {
            obs_dim: 27,
            n_agents: 2,
            grid: 10,
            n_clusters: 10,
            a_max: 100.0,
            episode_len: (100, 100),
            charging: None,
        }
    }

    /// Number of actions `5 (L + 1)`.
    pub fn n_actions(&self) -> usize {
        5 * (self.n_clusters + 1)
    }
}

/// The toy environment; see the module docs.
#[derive(Clone, Debug)]
pub struct ToyEnv {
    spec: ToySpec,
    rng: u64,
    len: u32,
    t: u32,
    cluster_cell: Vec<(i32, i32)>,
    age: Vec<f32>,
    pos: Vec<(i32, i32)>,
    claimed: Vec<bool>,
    acted: Vec<bool>,
    power: f32,
}

fn splitmix(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl ToyEnv {
    /// A toy environment with the given sizes, reset with seed 0.
    pub fn new(spec: ToySpec) -> Self {
        let mut env = Self {
            rng: 0,
            len: 0,
            t: 0,
            cluster_cell: vec![(0, 0); spec.n_clusters],
            age: vec![1.0; spec.n_clusters],
            pos: vec![(0, 0); spec.n_agents],
            claimed: vec![false; spec.n_clusters],
            acted: vec![false; spec.n_agents],
            power: 0.0,
            spec,
        };
        env.reset(0);
        env
    }

    fn below(&mut self, n: u32) -> u32 {
        (((splitmix(&mut self.rng) >> 32) * n as u64) >> 32) as u32
    }

    fn step_of(mv: usize) -> (i32, i32) {
        match mv {
            1 => (0, 1),
            2 => (0, -1),
            3 => (1, 0),
            4 => (-1, 0),
            _ => (0, 0),
        }
    }
}

impl MultiAgentEnv for ToyEnv {
    fn n_agents(&self) -> usize {
        self.spec.n_agents
    }

    fn obs_dim(&self) -> usize {
        self.spec.obs_dim
    }

    fn n_actions(&self) -> usize {
        self.spec.n_actions()
    }

    fn reset(&mut self, seed: u64) {
        self.rng = seed ^ 0x0005_EED0_F70E;
        let (lo, hi) = self.spec.episode_len;
        self.len = lo + self.below(hi - lo + 1);
        self.t = 0;
        let g = self.spec.grid as u32;
        for l in 0..self.spec.n_clusters {
            self.cluster_cell[l] = (self.below(g) as i32, self.below(g) as i32);
        }
        for u in 0..self.spec.n_agents {
            self.pos[u] = (self.below(g) as i32, self.below(g) as i32);
        }
        self.age.iter_mut().for_each(|a| *a = 1.0);
        self.claimed.iter_mut().for_each(|c| *c = false);
        self.acted.iter_mut().for_each(|c| *c = false);
        self.power = 0.0;
    }

    fn is_active(&self, u: usize) -> bool {
        match self.spec.charging {
            None => true,
            Some((period, duration)) => {
                let phase = (u as u32 * period) / self.spec.n_agents as u32;
                (self.t + phase) % period < period - duration
            }
        }
    }

    fn observe(&self, u: usize, out: &mut [f32]) {
        out.fill(0.0);
        let scale = (self.spec.grid - 1).max(1) as f32;
        let mut k = 0;
        let mut put = |v: f32, out: &mut [f32]| {
            if k < out.len() {
                out[k] = v;
            }
            k += 1;
        };
        put(self.pos[u].0 as f32 / scale, out);
        put(self.pos[u].1 as f32 / scale, out);
        put(self.t as f32 / self.len as f32, out);
        for v in (0..self.spec.n_agents).filter(|&v| v != u) {
            put(self.pos[v].0 as f32 / scale, out);
            put(self.pos[v].1 as f32 / scale, out);
        }
        for l in 0..self.spec.n_clusters {
            put(self.age[l] / self.spec.a_max, out);
        }
        for l in 0..self.spec.n_clusters {
            put(if self.claimed[l] { 1.0 } else { 0.0 }, out);
        }
    }

    fn legal(&self, u: usize, out: &mut [bool]) {
        let g = self.spec.grid as i32;
        let l1 = self.spec.n_clusters + 1;
        for (a, o) in out.iter_mut().enumerate() {
            let (dx, dy) = Self::step_of(a / l1);
            let (x, y) = (self.pos[u].0 + dx, self.pos[u].1 + dy);
            let on_grid = (0..g).contains(&x) && (0..g).contains(&y);
            let s = a % l1;
            *o = on_grid && (s == 0 || !self.claimed[s - 1]);
        }
    }

    fn act(&mut self, u: usize, a: usize) {
        let l1 = self.spec.n_clusters + 1;
        let (dx, dy) = Self::step_of(a / l1);
        self.pos[u].0 += dx;
        self.pos[u].1 += dy;
        let s = a % l1;
        if s > 0 {
            self.claimed[s - 1] = true;
            let (cx, cy) = self.cluster_cell[s - 1];
            let d2 = ((cx - self.pos[u].0).pow(2) + (cy - self.pos[u].1).pow(2)) as f32;
            self.power += 0.05 * (1.0 + d2);
        }
        self.acted[u] = true;
    }

    fn end_slot(&mut self) -> SlotReport {
        for l in 0..self.spec.n_clusters {
            self.age[l] = if self.claimed[l] {
                1.0
            } else {
                (self.age[l] + 1.0).min(self.spec.a_max)
            };
        }
        let mean_age = self.age.iter().sum::<f32>() / self.spec.n_clusters as f32;
        let power = self.power / self.spec.n_clusters as f32;
        let reward = -mean_age - power;
        self.claimed.iter_mut().for_each(|c| *c = false);
        self.acted.iter_mut().for_each(|c| *c = false);
        self.power = 0.0;
        self.t += 1;
        SlotReport {
            slot: self.t - 1,
            reward,
            age: mean_age,
            power_mw: power,
            energy_j: 0.0,
            updates: 0,
            done: self.t >= self.len,
            events: SlotEvents::default(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_match_the_presets() {
        let p = ToyEnv::new(ToySpec::paper());
        assert_eq!((p.obs_dim(), p.n_actions(), p.n_agents()), (57, 130, 2));
        let r = ToyEnv::new(ToySpec::reference_code());
        assert_eq!((r.obs_dim(), r.n_actions(), r.n_agents()), (27, 55, 2));
    }

    #[test]
    fn a_claimed_cluster_is_illegal_for_later_agents() {
        let mut env = ToyEnv::new(ToySpec::reference_code());
        env.reset(3);
        let mut legal = vec![false; env.n_actions()];
        env.act(0, 1); // hover, schedule cluster 0
        env.legal(1, &mut legal);
        assert!(!legal[1]);
        assert!(legal[0]);
    }
}

//! The world model (paper §II–§III): UAV cells and batteries, per-cluster ages, the slot
//! transition, the reward (eq. 12, normalised as DESIGN.md §4), and both episode modes.
//!
//! Within a slot, UAVs decide in index order: each calls [`World::mask`] / [`World::observe`],
//! then [`World::act`]; a later UAV sees the earlier ones' claims and new cells. [`World::end_slot`]
//! closes the slot: ages (eq. 8), reward, battery margins, landing and take-off.

use heapless::Vec;

use crate::config::{ConfigError, ScenarioConfig, StartMode};
use crate::deployment::Deployment;
use crate::grid::{self, depot_cell, nearest_cell};
use crate::physics::{self, EnergyCosts};
use crate::rng::Pcg32;
use crate::shield::{self, ActError, Action, ActionMask, Move, ShieldInput};
use crate::{MAX_CLUSTERS, MAX_UAVS};

/// How episodes run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum EpisodeMode {
    /// The paper's episode: ends after the slot in which some UAV needs to recharge
    /// (or after `episode_slots`, if set).
    Paper,
    /// A flight-controller mission of `slots` slots: a UAV that needs to recharge is flown
    /// home by the shield, lands, recharges for `charge_slots`, and takes off again.
    Mission {
        /// Mission length `T` in slots.
        slots: u32,
    },
}

/// What a UAV is doing.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum UavStatus {
    /// Serving; the policy decides freely within the shield.
    Flying,
    /// Flying home to recharge; the shield only allows moves towards the nearest depot.
    Homing,
    /// Landed on a depot, recharging for `left` more slots.
    Charging {
        /// Slots left on the ground.
        left: u32,
    },
}

/// One UAV's state.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct UavState {
    /// Grid cell `(i, j)`.
    pub cell: [u8; 2],
    /// Battery in quanta (`e_u`).
    pub battery: i32,
    /// Flying, homing or charging.
    pub status: UavStatus,
    /// Whether it acted in the current slot.
    pub acted: bool,
}

/// Per-cluster constants, derived once from the deployment.
#[derive(Clone, Copy, Debug, PartialEq)]
struct ClusterInfo {
    /// Sum of the members' weights `delta_k`.
    weight: f32,
    /// Members.
    size: u16,
    /// Mean of the member positions (m).
    mean: [f32; 2],
    /// `sum (p_k - mean)` (rounding residue, kept so the power sum is exact algebraically).
    s1: [f32; 2],
    /// `sum |p_k - mean|^2`.
    s2: f32,
    /// The grid cell nearest to the centroid.
    centroid_cell: [u8; 2],
}

/// Bit flags of what happened to each UAV in a slot (bit `u`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct SlotEvents {
    /// UAVs that started flying home.
    pub started_homing: u8,
    /// UAVs that landed.
    pub landed: u8,
    /// UAVs that finished recharging and took off.
    pub took_off: u8,
}

/// The outcome of one slot.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct SlotReport {
    /// Index of the slot just closed (0-based, within the episode).
    pub slot: u32,
    /// Shared reward `-sum delta_k A_k(t+1) - lambda (1/K) sum P_k(t)`.
    pub reward: f32,
    /// `sum delta_k A_k(t+1)` (slots).
    pub age: f32,
    /// `(1/K) sum_k P_k(t)` (mW).
    pub power_mw: f32,
    /// UAV propulsion + relay energy spent this slot (J).
    pub energy_j: f32,
    /// Device updates delivered this slot.
    pub updates: u16,
    /// Whether the episode is over.
    pub done: bool,
    /// Homing, landing and take-off events.
    pub events: SlotEvents,
}

/// The whole simulated world. Fixed size, no allocation; `Clone` gives an independent copy.
#[derive(Clone, Debug)]
pub struct World {
    cfg: ScenarioConfig,
    mode: EpisodeMode,
    costs: EnergyCosts,
    threshold: i32,
    power_coef_mw: f32,
    height2: f32,
    /// `P(v) tau`, `P(0) tau` and `E_u / ((h_u-h_BS)^2 + |c|^2)` in J, for the energy metric.
    energy_move_j: f32,
    energy_hover_j: f32,
    relay_j_coef: f32,
    inv_k: f32,
    lambda: f32,
    clusters: Vec<ClusterInfo, MAX_CLUSTERS>,
    ages: [u16; MAX_CLUSTERS],
    uavs: Vec<UavState, MAX_UAVS>,
    claimed: u64,
    slot: u32,
    done: bool,
    slot_power_mw: f32,
    slot_energy_j: f32,
    slot_updates: u16,
    rng: Pcg32,
}

impl World {
    /// A world for a validated deployment, reset with seed 0.
    pub fn new(dep: &Deployment, mode: EpisodeMode) -> Result<World, ConfigError> {
        dep.validate()?;
        let cfg = dep.config;
        let costs = EnergyCosts::new(&cfg);
        let mut clusters: Vec<ClusterInfo, MAX_CLUSTERS> = Vec::new();
        for l in 0..cfg.clusters {
            let members = dep.devices.iter().filter(|d| d.cluster == l);
            let (mut sx, mut sy, mut w, mut n) = (0.0f32, 0.0f32, 0.0f32, 0u16);
            for d in members.clone() {
                let p = grid::cell_offset_m(&cfg, d.cell);
                sx += p[0];
                sy += p[1];
                w += d.weight;
                n += 1;
            }
            let nf = f32::from(n.max(1));
            let mean = [sx / nf, sy / nf];
            let (mut s1x, mut s1y, mut s2) = (0.0f32, 0.0f32, 0.0f32);
            for d in members {
                let p = grid::cell_offset_m(&cfg, d.cell);
                let (dx, dy) = (p[0] - mean[0], p[1] - mean[1]);
                s1x += dx;
                s1y += dy;
                s2 += dx * dx + dy * dy;
            }
            let c = dep.centroids.get(usize::from(l)).copied().unwrap_or(mean);
            let info = ClusterInfo {
                weight: w,
                size: n,
                mean,
                s1: [s1x, s1y],
                s2,
                centroid_cell: nearest_cell(&cfg, c),
            };
            // Capacity is guaranteed by validation (L <= MAX_CLUSTERS).
            let _ = clusters.push(info);
        }
        // Normalise weights so that sum delta = 1 (the age term is then in slots).
        let total: f32 = clusters.iter().map(|c| c.weight).sum();
        for c in clusters.iter_mut() {
            c.weight /= total;
        }
        let h = cfg.physics.uav_height_m;
        let mut world = World {
            cfg,
            mode,
            costs,
            threshold: costs.recharge_threshold(),
            power_coef_mw: physics::tx_power_coefficient_mw(&cfg.physics),
            height2: h * h,
            energy_move_j: physics::slot_energy_j(&cfg, true, false, 0.0),
            energy_hover_j: physics::slot_energy_j(&cfg, false, false, 0.0),
            relay_j_coef: cfg.physics.noise_w / cfg.physics.g0
                * physics::snr_threshold(&cfg.physics),
            inv_k: 1.0 / f32::from(cfg.devices),
            lambda: 0.0,
            clusters,
            ages: [1; MAX_CLUSTERS],
            uavs: Vec::new(),
            claimed: 0,
            slot: 0,
            done: false,
            slot_power_mw: 0.0,
            slot_energy_j: 0.0,
            slot_updates: 0,
            rng: Pcg32::new(0),
        };
        world.reset(0);
        Ok(world)
    }

    /// Starts a new episode: ages 1, full batteries, UAVs at their depots (or random cells,
    /// drawn from `seed`, in the `reference-code` preset).
    pub fn reset(&mut self, seed: u64) {
        self.rng = Pcg32::new(seed);
        self.ages = [1; MAX_CLUSTERS];
        self.uavs.clear();
        let n = self.cfg.grid_n;
        for u in 0..self.cfg.uavs {
            let cell = match self.cfg.start {
                StartMode::Depots => depot_cell(n, u.checked_rem(self.cfg.depots).unwrap_or(0)),
                StartMode::RandomCells => [
                    self.rng.below(u32::from(n)) as u8,
                    self.rng.below(u32::from(n)) as u8,
                ],
            };
            let _ = self.uavs.push(UavState {
                cell,
                battery: i32::from(self.cfg.battery_quanta),
                status: UavStatus::Flying,
                acted: false,
            });
        }
        self.claimed = 0;
        self.slot = 0;
        self.done = false;
        self.clear_slot_accumulators();
    }

    fn clear_slot_accumulators(&mut self) {
        self.slot_power_mw = 0.0;
        self.slot_energy_j = 0.0;
        self.slot_updates = 0;
    }

    /// Sets `lambda`, the weight of the power term in the reward.
    pub fn set_lambda(&mut self, lambda: f32) {
        self.lambda = lambda;
    }

    /// The reward's power weight.
    pub fn lambda(&self) -> f32 {
        self.lambda
    }

    /// Switches the episode mode (takes effect from the next slot).
    pub fn set_mode(&mut self, mode: EpisodeMode) {
        self.mode = mode;
    }

    /// The episode mode.
    pub fn mode(&self) -> EpisodeMode {
        self.mode
    }

    /// The configuration.
    pub fn config(&self) -> &ScenarioConfig {
        &self.cfg
    }

    /// Battery costs.
    pub fn costs(&self) -> &EnergyCosts {
        &self.costs
    }

    /// Margin below which a UAV must recharge.
    pub fn recharge_threshold(&self) -> i32 {
        self.threshold
    }

    /// `U`.
    pub fn n_uavs(&self) -> usize {
        self.uavs.len()
    }

    /// `L`.
    pub fn n_clusters(&self) -> usize {
        self.clusters.len()
    }

    /// `5 (L + 1)`.
    pub fn n_actions(&self) -> usize {
        5 * (self.clusters.len() + 1)
    }

    /// Slot index within the episode.
    pub fn slot(&self) -> u32 {
        self.slot
    }

    /// Whether the episode has ended.
    pub fn is_done(&self) -> bool {
        self.done
    }

    /// UAV `u`'s state.
    pub fn uav(&self, u: usize) -> Option<&UavState> {
        self.uavs.get(u)
    }

    /// All UAV states in index order.
    pub fn uavs(&self) -> &[UavState] {
        &self.uavs
    }

    /// Age `A_l` of cluster `l` (slots; 0 for an unknown cluster).
    pub fn cluster_age(&self, l: usize) -> u16 {
        self.ages.get(l).copied().unwrap_or(0)
    }

    /// Ages of all clusters.
    pub fn ages(&self) -> &[u16] {
        self.ages.get(..self.clusters.len()).unwrap_or(&[])
    }

    /// Sum of the member weights of cluster `l` (the weights sum to 1 over all clusters).
    pub fn cluster_weight(&self, l: usize) -> f32 {
        self.clusters.get(l).map_or(0.0, |c| c.weight)
    }

    /// Number of devices in cluster `l`.
    pub fn cluster_size(&self, l: usize) -> u16 {
        self.clusters.get(l).map_or(0, |c| c.size)
    }

    /// Cluster `l`'s centroid (mean of its devices' cell centres), metres from the BS.
    pub fn cluster_centroid_m(&self, l: usize) -> [f32; 2] {
        self.clusters.get(l).map_or([0.0, 0.0], |c| c.mean)
    }

    /// The grid cell nearest to cluster `l`'s centroid.
    pub fn centroid_cell(&self, l: usize) -> [u8; 2] {
        self.clusters.get(l).map_or([0, 0], |c| c.centroid_cell)
    }

    /// Clusters claimed so far in this slot (bit `l`).
    pub fn claimed(&self) -> u64 {
        self.claimed
    }

    /// Age term `sum delta_k A_k` of the current state.
    pub fn weighted_age(&self) -> f32 {
        self.clusters
            .iter()
            .zip(self.ages.iter())
            .map(|(c, &a)| c.weight * f32::from(a))
            .sum()
    }

    /// Eq. (2) summed over cluster `l`'s devices, for a UAV at `cell`: `sum_k P_k` in mW.
    pub fn cluster_power_mw(&self, l: usize, cell: [u8; 2]) -> f32 {
        let Some(c) = self.clusters.get(l) else {
            return 0.0;
        };
        let p = grid::cell_offset_m(&self.cfg, cell);
        let (dx, dy) = (p[0] - c.mean[0], p[1] - c.mean[1]);
        let n = f32::from(c.size);
        // sum |u - p_k|^2 = n |u - m|^2 - 2 (u - m) . sum (p_k - m) + sum |p_k - m|^2
        let d2 = n * (dx * dx + dy * dy) - 2.0 * (dx * c.s1[0] + dy * c.s1[1]) + c.s2;
        self.power_coef_mw * (d2.max(0.0) + n * self.height2)
    }

    /// Manhattan distance (cells) from `cell` to the nearest depot.
    pub fn depot_distance(&self, cell: [u8; 2]) -> u32 {
        grid::depot_distance(self.cfg.grid_n, self.cfg.depots, cell)
    }

    /// Battery margin `beta_u = e_u - h_u c_move` (paper §III-B); `i32::MAX` with the battery off.
    pub fn beta(&self, u: usize) -> i32 {
        match self.uavs.get(u) {
            Some(s) => self.margin(s.cell, s.battery),
            None => 0,
        }
    }

    fn margin(&self, cell: [u8; 2], battery: i32) -> i32 {
        if !self.cfg.battery_enabled {
            return i32::MAX;
        }
        battery - self.depot_distance(cell) as i32 * self.costs.c_move
    }

    /// Whether UAV `u` still has to decide in this slot (not landed, not yet acted).
    pub fn needs_decision(&self, u: usize) -> bool {
        !self.done && self.would_decide(u)
    }

    /// Whether UAV `u` would decide in this slot if the episode went on: not landed, not yet
    /// acted (the episode's end aside).
    fn would_decide(&self, u: usize) -> bool {
        self.uavs
            .get(u)
            .is_some_and(|s| !s.acted && !matches!(s.status, UavStatus::Charging { .. }))
    }

    /// The safety shield's mask for UAV `u` now. A UAV that does not decide gets
    /// [`ActionMask::idle`]. Never empty for a deciding UAV with `beta >= 0`.
    pub fn mask(&self, u: usize) -> ActionMask {
        if !self.needs_decision(u) {
            return ActionMask::idle(self.clusters.len() as u8);
        }
        self.mask_of(u)
    }

    /// The mask UAV `u` would have at the start of the next slot if the episode went on:
    /// [`World::mask`] without the end of the episode (a charging UAV or one that already acted
    /// this slot still gets [`ActionMask::idle`]). A learner that treats the end of an episode
    /// as a time limit bootstraps from the state it ends in, with this mask in the target's max.
    pub fn mask_continuing(&self, u: usize) -> ActionMask {
        if !self.would_decide(u) {
            return ActionMask::idle(self.clusters.len() as u8);
        }
        self.mask_of(u)
    }

    fn mask_of(&self, u: usize) -> ActionMask {
        let l = self.clusters.len() as u8;
        let Some(s) = self.uavs.get(u) else {
            return ActionMask::idle(l);
        };
        shield::mask(&ShieldInput {
            cfg: &self.cfg,
            costs: &self.costs,
            cell: s.cell,
            battery: s.battery,
            homing: s.status == UavStatus::Homing,
            claimed: self.claimed,
            n_clusters: l,
        })
    }

    fn c2(&self, cell: [u8; 2]) -> f32 {
        let p = grid::cell_offset_m(&self.cfg, cell);
        p[0] * p[0] + p[1] * p[1]
    }

    /// UAV `u` takes action `a` in this slot. The move happens at once (later UAVs see the new
    /// cell); a scheduled cluster is claimed and its devices upload to the UAV's new cell.
    pub fn act(&mut self, u: usize, a: Action) -> Result<(), ActError> {
        if u >= self.uavs.len() {
            return Err(ActError::NoSuchUav(u as u8));
        }
        if !self.needs_decision(u) {
            return Err(ActError::NotDeciding(u as u8));
        }
        if !self.mask(u).is_legal(a) {
            return Err(ActError::Illegal);
        }
        self.apply(u, a);
        Ok(())
    }

    /// [`World::act`] with the mask the caller already holds — which must be `self.mask(u)` of
    /// the current state — so that a decision computes its mask once (the flight-controller
    /// loop asks the shield, then acts).
    pub fn act_with_mask(
        &mut self,
        u: usize,
        a: Action,
        mask: &ActionMask,
    ) -> Result<(), ActError> {
        if u >= self.uavs.len() {
            return Err(ActError::NoSuchUav(u as u8));
        }
        if !self.needs_decision(u) {
            return Err(ActError::NotDeciding(u as u8));
        }
        if !mask.is_legal(a) {
            return Err(ActError::Illegal);
        }
        self.apply(u, a);
        Ok(())
    }

    /// Like [`World::act`], but an illegal action is replaced by the shield's fallback.
    /// Returns the action actually taken.
    pub fn act_shielded(&mut self, u: usize, a: Action) -> Result<Action, ActError> {
        if u >= self.uavs.len() {
            return Err(ActError::NoSuchUav(u as u8));
        }
        if !self.needs_decision(u) {
            return Err(ActError::NotDeciding(u as u8));
        }
        let taken = self.mask(u).shield(a);
        self.apply(u, taken);
        Ok(taken)
    }

    /// Shields `a` with `mask` — which must be `self.mask(u)` of the current state, as in
    /// [`crate::policy::step_slot`] — and applies it; saves recomputing the mask.
    pub(crate) fn act_masked(&mut self, u: usize, a: Action, mask: &ActionMask) -> Action {
        let taken = mask.shield(a);
        if self.needs_decision(u) {
            self.apply(u, taken);
        }
        taken
    }

    fn apply(&mut self, u: usize, a: Action) {
        let n = self.cfg.grid_n;
        let Some(s) = self.uavs.get(u).copied() else {
            return;
        };
        let next = a.mv.apply(s.cell, n).unwrap_or(s.cell);
        let moved = a.mv != Move::Hover;
        let scheduled = a.schedule.is_some();
        let c2 = self.c2(next);
        let cost = if self.cfg.battery_enabled {
            self.costs.slot_cost(moved, scheduled, c2)
        } else {
            0
        };
        if let Some(l) = a.schedule {
            self.claimed |= 1u64 << l;
            self.slot_power_mw += self.cluster_power_mw(usize::from(l), next);
            self.slot_updates += self.cluster_size(usize::from(l));
        }
        self.slot_energy_j += if moved {
            self.energy_move_j
        } else {
            self.energy_hover_j
        };
        if scheduled {
            self.slot_energy_j += self.relay_j_coef * (self.costs.dh2 + c2);
        }
        if let Some(st) = self.uavs.get_mut(u) {
            st.cell = next;
            st.battery -= cost;
            st.acted = true;
        }
    }

    /// Closes the slot: UAVs that did not act hover idle (through the shield), ages advance
    /// (eq. 8), the reward is computed, margins are checked, landings and take-offs happen.
    pub fn end_slot(&mut self) -> SlotReport {
        if self.done {
            return SlotReport {
                slot: self.slot,
                reward: 0.0,
                age: self.weighted_age(),
                power_mw: 0.0,
                energy_j: 0.0,
                updates: 0,
                done: true,
                events: SlotEvents::default(),
            };
        }
        for u in 0..self.uavs.len() {
            if self.needs_decision(u) {
                let a = self.mask(u).shield(Action::IDLE);
                self.apply(u, a);
            }
        }
        // Eq. (8): served clusters restart at age 1, the others age by one, capped at A_max.
        let a_max = self.cfg.age_max;
        let mut age = 0.0f32;
        for (l, c) in self.clusters.iter().enumerate() {
            if let Some(a) = self.ages.get_mut(l) {
                *a = if (self.claimed >> l) & 1 == 1 {
                    1
                } else {
                    (*a + 1).min(a_max)
                };
                age += c.weight * f32::from(*a);
            }
        }
        let power = self.slot_power_mw * self.inv_k;
        let reward = -age - self.lambda * power;

        let mut events = SlotEvents::default();
        let mut needs_recharge = false;
        let mission = matches!(self.mode, EpisodeMode::Mission { .. });
        for u in 0..self.uavs.len() {
            let Some(s) = self.uavs.get(u).copied() else {
                continue;
            };
            let bit = 1u8 << u;
            let mut status = s.status;
            let mut battery = s.battery;
            match s.status {
                UavStatus::Charging { left } => {
                    if left <= 1 {
                        battery = i32::from(self.cfg.battery_quanta);
                        status = UavStatus::Flying;
                        events.took_off |= bit;
                    } else {
                        status = UavStatus::Charging { left: left - 1 };
                    }
                }
                UavStatus::Flying | UavStatus::Homing if self.cfg.battery_enabled => {
                    let low = self.margin(s.cell, s.battery) < self.threshold;
                    if !mission {
                        needs_recharge |= low;
                    } else if (low || s.status == UavStatus::Homing)
                        && self.depot_distance(s.cell) == 0
                    {
                        status = UavStatus::Charging {
                            left: self.cfg.charge_slots,
                        };
                        events.landed |= bit;
                    } else if low && s.status == UavStatus::Flying {
                        status = UavStatus::Homing;
                        events.started_homing |= bit;
                    }
                }
                _ => {}
            }
            if let Some(st) = self.uavs.get_mut(u) {
                st.status = status;
                st.battery = battery;
                st.acted = false;
            }
        }
        let closed = self.slot;
        self.slot += 1;
        self.done = match self.mode {
            EpisodeMode::Paper => {
                needs_recharge
                    || (self.cfg.episode_slots > 0 && self.slot >= self.cfg.episode_slots)
            }
            EpisodeMode::Mission { slots } => self.slot >= slots,
        };
        let report = SlotReport {
            slot: closed,
            reward,
            age,
            power_mw: power,
            energy_j: self.slot_energy_j,
            updates: self.slot_updates,
            done: self.done,
            events,
        };
        self.claimed = 0;
        self.clear_slot_accumulators();
        report
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::deployment::tests::simple_deployment;
    use crate::physics::device_tx_power_mw;
    use crate::policy::{step_slot, Greedy, Policy, RandomWalk};

    fn paper_world() -> (Deployment, World) {
        let dep = simple_deployment(ScenarioConfig::paper(), 11);
        let w = World::new(&dep, EpisodeMode::Paper).unwrap();
        (dep, w)
    }

    #[test]
    fn beta_golden_values_at_depots_and_centre() {
        let (_, mut w) = paper_world();
        // Full battery (200 quanta) at every depot: h = 0, beta = 200.
        for d in 0..4 {
            let cell = depot_cell(11, d);
            assert_eq!(w.depot_distance(cell), 0);
            assert_eq!(w.margin(cell, 200), 200);
        }
        // The centre (5,5) is 10 cells from every corner: beta = 200 - 10 * 3 = 170.
        assert_eq!(w.depot_distance([5, 5]), 10);
        assert_eq!(w.margin([5, 5], 200), 170);
        w.uavs[0].cell = [5, 5];
        assert_eq!(w.beta(0), 170);
        // With only depot (0,0), the far corner is 20 cells away.
        let mut cfg = ScenarioConfig::paper();
        cfg.depots = 1;
        let w1 = World::new(&simple_deployment(cfg, 1), EpisodeMode::Paper).unwrap();
        assert_eq!(w1.margin([10, 10], 200), 200 - 60);
    }

    #[test]
    fn battery_mask_blocks_stranding_moves() {
        let mut cfg = ScenarioConfig::paper();
        cfg.depots = 1;
        let mut w = World::new(&simple_deployment(cfg, 1), EpisodeMode::Paper).unwrap();
        // At (5,5), 10 cells from depot (0,0), with 32 quanta: beta = 32 - 30 = 2.
        w.uavs[0].cell = [5, 5];
        w.uavs[0].battery = 32;
        let m = w.mask(0);
        let legal = |mv: Move| m.is_legal(Action { mv, schedule: None });
        assert!(!legal(Move::Hover), "hover costs 5 > beta");
        assert!(
            !legal(Move::North) && !legal(Move::East),
            "away from the depot"
        );
        assert!(
            legal(Move::South) && legal(Move::West),
            "towards the depot keeps beta"
        );
        assert!(m.is_legal(Action {
            mv: Move::West,
            schedule: Some(0)
        }));
        // Homing: only moves that shorten the way home, whatever the battery.
        w.uavs[0].battery = 200;
        w.uavs[0].status = UavStatus::Homing;
        let m = w.mask(0);
        assert_eq!(
            m.moves_plain,
            (1 << Move::South as u8) | (1 << Move::West as u8)
        );
    }

    #[test]
    fn cluster_power_equals_sum_of_eq2() {
        let (dep, w) = paper_world();
        for l in 0..w.n_clusters() {
            for cell in [[0u8, 0u8], [5, 5], [10, 3], [7, 9]] {
                let u = grid::cell_offset_m(&dep.config, cell);
                let direct: f32 = dep
                    .devices
                    .iter()
                    .filter(|d| usize::from(d.cluster) == l)
                    .map(|d| {
                        let p = grid::cell_offset_m(&dep.config, d.cell);
                        let (dx, dy) = (u[0] - p[0], u[1] - p[1]);
                        device_tx_power_mw(&dep.config.physics, dx * dx + dy * dy)
                    })
                    .sum();
                let ours = w.cluster_power_mw(l, cell);
                assert!((ours - direct).abs() <= 1e-5 * direct, "{ours} vs {direct}");
            }
        }
    }

    #[test]
    fn ages_follow_eq8_and_reward_matches() {
        let (_, mut w) = paper_world();
        w.set_lambda(25.0);
        let a = Action {
            mv: Move::North,
            schedule: Some(3),
        };
        w.act(0, a).unwrap();
        assert_eq!(
            w.act(
                1,
                Action {
                    mv: Move::Hover,
                    schedule: Some(3)
                }
            ),
            Err(ActError::Illegal),
            "cluster 3 was claimed by UAV 0"
        );
        w.act(1, Action::IDLE).unwrap();
        let power = w.cluster_power_mw(3, [0, 1]) / 100.0;
        let r = w.end_slot();
        assert_eq!(w.cluster_age(3), 1);
        assert_eq!(w.cluster_age(4), 2);
        assert!((r.power_mw - power).abs() < 1e-9);
        let expected_age = 2.0 - w.cluster_weight(3);
        assert!((r.age - expected_age).abs() < 1e-5, "{}", r.age);
        assert!((r.reward - (-r.age - 25.0 * r.power_mw)).abs() < 1e-6);
        assert_eq!(r.updates, w.cluster_size(3));
        // Battery: UAV 0 moved and scheduled (3 quanta), UAV 1 hovered (5 quanta).
        assert_eq!(w.uav(0).unwrap().battery, 197);
        assert_eq!(w.uav(1).unwrap().battery, 195);
        // Ages cap at A_max.
        for _ in 0..40 {
            w.end_slot();
        }
        assert!(w.ages().iter().all(|&a| (1..=30).contains(&a)));
    }

    #[test]
    fn paper_episode_ends_when_a_uav_must_recharge() {
        let (_, mut w) = paper_world();
        let mut p = Greedy;
        p.reset(&w, 0);
        let mut slots = 0;
        loop {
            let r = step_slot(&mut w, &mut p);
            slots += 1;
            if r.done {
                break;
            }
            assert!(slots < 1000);
        }
        assert!(w.uavs().iter().any(|s| w.margin(s.cell, s.battery) < 6));
        assert!(w.uavs().iter().all(|s| w.margin(s.cell, s.battery) >= 0));
        assert!(!w.needs_decision(0));
    }

    #[test]
    fn mission_mode_recharges_and_resumes() {
        let dep = simple_deployment(ScenarioConfig::paper(), 5);
        let mut w = World::new(&dep, EpisodeMode::Mission { slots: 600 }).unwrap();
        let mut p = RandomWalk::new(3);
        p.reset(&w, 3);
        let (mut landed, mut took_off, mut homing) = (0u32, 0u32, 0u32);
        loop {
            let r = step_slot(&mut w, &mut p);
            landed += r.events.landed.count_ones();
            took_off += r.events.took_off.count_ones();
            homing += r.events.started_homing.count_ones();
            for u in 0..w.n_uavs() {
                if (r.events.landed >> u) & 1 == 1 {
                    let s = w.uav(u).unwrap();
                    assert_eq!(w.depot_distance(s.cell), 0, "landed off a depot");
                }
            }
            for u in 0..w.n_uavs() {
                assert!(w.beta(u) >= 0, "UAV {u} stranded");
            }
            if r.done {
                break;
            }
        }
        assert_eq!(w.slot(), 600);
        assert!(landed >= 2, "landed {landed}");
        assert!(took_off >= 2, "took off {took_off}");
        assert!(homing >= 1, "no UAV was flown home");
    }

    #[test]
    fn reference_code_episodes_are_fixed_length_and_batteryless() {
        let dep = simple_deployment(ScenarioConfig::reference_code(), 2);
        let mut w = World::new(&dep, EpisodeMode::Paper).unwrap();
        w.reset(9);
        let cells: heapless::Vec<[u8; 2], 8> = w.uavs().iter().map(|s| s.cell).collect();
        w.reset(9);
        assert!(w.uavs().iter().map(|s| s.cell).eq(cells.iter().copied()));
        let mut p = RandomWalk::new(1);
        let mut n = 0;
        while !step_slot(&mut w, &mut p).done {
            n += 1;
        }
        assert_eq!(n + 1, 100);
        assert_eq!(w.beta(0), i32::MAX);
    }

    #[test]
    fn observation_layout_and_range() {
        let (_, mut w) = paper_world();
        let mut obs = [0.0f32; crate::MAX_OBS];
        assert_eq!(w.obs_dim(), 57);
        assert_eq!(w.observe(0, &mut obs), 57);
        // UAV 0 at depot (0,0), full battery; UAV 1 at (10,10).
        assert_eq!(&obs[..7], &[0.0, 0.0, 1.0, 1.0, 1.0, 1.0, 1.0]);
        w.act(
            0,
            Action {
                mv: Move::North,
                schedule: Some(2),
            },
        )
        .unwrap();
        let n = w.observe(1, &mut obs);
        assert_eq!(n, 57);
        assert_eq!(&obs[..4], &[1.0, 1.0, 1.0, 1.0]);
        assert_eq!(obs[4], 0.0);
        assert_eq!(obs[5], 0.1);
        assert_eq!(obs[7 + 25 + 2], 1.0, "claim of cluster 2 is visible");
        assert!(obs[..n].iter().all(|v| (0.0..=1.0).contains(v)));
        assert_eq!(w.observe(5, &mut obs), 0);
        let mut short = [0.0f32; 3];
        assert_eq!(w.observe(0, &mut short), 3);
    }

    /// Along a random-walk episode, every feature of every UAV's observation is `k / d`
    /// for an integer `k` in `[0, d]`, with `d` from `observation_denominators`.
    #[test]
    fn observation_features_are_integers_over_their_denominators() {
        let (_, mut w) = paper_world();
        let mut d = [0u16; crate::MAX_OBS];
        assert_eq!(w.observation_denominators(&mut d), 57);
        assert_eq!(&d[..8], &[10, 10, 200, 200, 10, 10, 200, 30]);
        assert_eq!(d[7 + 25], 1);
        let mut p = RandomWalk::new(3);
        let mut obs = [0.0f32; crate::MAX_OBS];
        let mut checked = 0;
        w.reset(5);
        for _ in 0..300 {
            for u in 0..w.n_uavs() {
                let n = w.observe(u, &mut obs);
                for (i, (&x, &den)) in obs[..n].iter().zip(&d).enumerate() {
                    let k = x * f32::from(den);
                    assert!(
                        (k - k.round()).abs() < 1e-3 && (0.0..=f32::from(den)).contains(&k.round()),
                        "feature {i}: {x} is not an integer over {den}"
                    );
                    checked += 1;
                }
            }
            if step_slot(&mut w, &mut p).done {
                w.reset(6);
                p.reset(&w, 6);
            }
        }
        assert!(checked > 30_000);
        let mut short = [0u16; 3];
        assert_eq!(w.observation_denominators(&mut short), 3);
    }
}

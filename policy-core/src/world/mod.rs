//! The world model (paper §II–§III): UAV cells and batteries, per-cluster ages, the slot
//! transition, the reward (eq. 12, normalised as docs/DESIGN.md §4), and both episode modes.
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

/// Where episodes start: a run-time setting of the world, not part of the scenario (and not
/// of its hash), so a policy trained on a deployment can be evaluated under any start
/// distribution of that deployment.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[serde(rename_all = "lowercase")]
pub enum Starts {
    /// The scenario's own start (the paper's §III-B): UAV `u` at depot `u mod D` (or a uniform
    /// random cell in the `reference-code` preset), full batteries, every age 1.
    #[default]
    Depots,
    /// A randomised start drawn from the episode's seed: each UAV's cell uniform among the cells
    /// from which its depot is reachable on a full battery, its battery uniform between what
    /// the shield needs there (`h_u c_move` plus the recharge threshold) and full, and each
    /// cluster's age uniform in `1..=A_max`.
    Random,
}

impl Starts {
    /// `depots` / `random`: the command line's and the JSON's name.
    pub const fn name(self) -> &'static str {
        match self {
            Starts::Depots => "depots",
            Starts::Random => "random",
        }
    }

    /// The start distribution named `name` ([`Starts::name`]).
    pub fn from_name(name: &str) -> Option<Starts> {
        match name {
            "depots" => Some(Starts::Depots),
            "random" => Some(Starts::Random),
            _ => None,
        }
    }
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
    /// UAVs whose battery fell below zero in this slot away from a depot (stranded: with
    /// the model's costs the shield never lets this happen; a true cost above the model's,
    /// [`World::set_energy_noise`], can).
    pub stranded: u8,
}

/// The battery reserve of a recharge mission by default, in percent of a full battery: in
/// the spirit of autopilot failsafes (PX4 returns home at 15 % by default). The shield plans
/// with the battery above it, so under the model's costs a UAV lands with at least this much
/// (flying home it may spend it, when the true costs ran above the model's); paper episodes
/// keep none (the paper's model).
pub const DEFAULT_MISSION_RESERVE_PERCENT: u8 = 15;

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
    /// `Deployment::scenario_hash` of the deployment the world was built from.
    scenario_hash: u32,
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
    starts: Starts,
    /// The reserve set with [`World::set_reserve_percent`] (`None`: the mode's default).
    reserve_percent: Option<u8>,
    /// Battery reserve in quanta: the shield and the margins plan with `battery - reserve`.
    reserve: i32,
    /// Half-width of the uniform relative error of the true energy cost of a slot.
    energy_noise: f32,
    /// The true costs' random stream (separate from `rng`, so noise leaves the rest alone).
    noise_rng: Pcg32,
    /// UAVs below zero battery now (a stranding is counted when a UAV enters it).
    below_zero: u8,
    clusters: Vec<ClusterInfo, MAX_CLUSTERS>,
    ages: [u16; MAX_CLUSTERS],
    uavs: Vec<UavState, MAX_UAVS>,
    claimed: u64,
    slot: u32,
    done: bool,
    slot_power_mw: f32,
    slot_energy_j: f32,
    slot_updates: u16,
    /// Sum of the rewards of the slots closed in this episode.
    episode_reward: f32,
    rng: Pcg32,
}

impl World {
    /// `Deployment::scenario_hash` of the deployment this world was built from (what model
    /// blobs and frame files are bound to).
    pub fn scenario_hash(&self) -> u32 {
        self.scenario_hash
    }

    /// A world for a validated deployment, reset with seed 0.
    pub fn new(dep: &Deployment, mode: EpisodeMode) -> Result<World, ConfigError> {
        dep.validate()?;
        let cfg = dep.config;
        let costs = EnergyCosts::new(&cfg);
        let h = cfg.physics.uav_height_m;
        let mut world = World {
            cfg,
            scenario_hash: dep.scenario_hash(),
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
            starts: Starts::Depots,
            reserve_percent: None,
            reserve: 0,
            energy_noise: 0.0,
            noise_rng: Pcg32::new(0),
            below_zero: 0,
            // Filled in place below (a firmware's stack holds one cluster table, not two).
            clusters: Vec::new(),
            ages: [1; MAX_CLUSTERS],
            uavs: Vec::new(),
            claimed: 0,
            slot: 0,
            done: false,
            slot_power_mw: 0.0,
            slot_energy_j: 0.0,
            slot_updates: 0,
            episode_reward: 0.0,
            rng: Pcg32::new(0),
        };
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
            let _ = world.clusters.push(info);
        }
        // Normalise weights so that sum delta = 1 (the age term is then in slots).
        let total: f32 = world.clusters.iter().map(|c| c.weight).sum();
        for c in world.clusters.iter_mut() {
            c.weight /= total;
        }
        world.update_reserve();
        world.reset(0);
        Ok(world)
    }

    /// Sets the battery reserve to `percent` of a full battery (rounded up to whole quanta),
    /// or back to the mode's default (`None`: [`DEFAULT_MISSION_RESERVE_PERCENT`] in missions,
    /// 0 in paper episodes, lowered where needed so that a full battery keeps room above it
    /// and the recharge threshold). An explicit reserve is refused when the reserve plus the
    /// recharge threshold reaches a full battery.
    pub fn set_reserve_percent(&mut self, percent: Option<u8>) -> Result<(), ConfigError> {
        let full = i32::from(self.cfg.battery_quanta);
        let quanta = Self::reserve_quanta(&self.cfg, self.mode, percent);
        if percent.is_some()
            && self.cfg.battery_enabled
            && quanta > 0
            && quanta + self.threshold >= full
        {
            return Err(ConfigError::BatteryTooSmall);
        }
        self.reserve_percent = percent;
        self.update_reserve();
        Ok(())
    }

    /// The battery reserve in quanta (see [`World::set_reserve_percent`]).
    pub fn reserve(&self) -> i32 {
        self.reserve
    }

    fn reserve_quanta(cfg: &ScenarioConfig, mode: EpisodeMode, percent: Option<u8>) -> i32 {
        if !cfg.battery_enabled {
            return 0;
        }
        let pct = percent.unwrap_or(match mode {
            EpisodeMode::Mission { .. } => DEFAULT_MISSION_RESERVE_PERCENT,
            EpisodeMode::Paper => 0,
        });
        // ceil(e_max pct / 100) in integers.
        (i32::from(cfg.battery_quanta) * i32::from(pct.min(100)) + 99) / 100
    }

    fn update_reserve(&mut self) {
        let q = Self::reserve_quanta(&self.cfg, self.mode, self.reserve_percent);
        // A default reserve never makes a full battery too small to fly (an explicit one is
        // checked by `set_reserve_percent`).
        let room = (i32::from(self.cfg.battery_quanta) - self.threshold - 1).max(0);
        self.reserve = if self.reserve_percent.is_none() {
            q.min(room)
        } else {
            q
        };
    }

    /// Makes each slot's true energy cost differ from the model's by a uniform relative error
    /// in `[-fraction, fraction]` (rounded to whole quanta at random, so its mean is the
    /// perturbed cost), drawn from its own stream seeded by each [`World::reset`]: the world the UAVs fly in, while the shield and the policies
    /// plan with the model. 0 (the default) is the model itself.
    pub fn set_energy_noise(&mut self, fraction: f32) {
        self.energy_noise = if fraction.is_finite() {
            fraction.clamp(0.0, 1.0)
        } else {
            0.0
        };
    }

    /// Starts a new episode from `seed` under the world's [`Starts`] (see
    /// [`World::set_starts`]): with [`Starts::Depots`], ages 1, full batteries, UAVs at their
    /// depots (or random cells, drawn from `seed`, in the `reference-code` preset).
    pub fn reset(&mut self, seed: u64) {
        self.rng = Pcg32::new(seed);
        self.noise_rng = Pcg32::new(seed ^ 0x6E6F_6973_655F_7374);
        self.below_zero = 0;
        self.ages = [1; MAX_CLUSTERS];
        self.uavs.clear();
        let n = self.cfg.grid_n;
        for u in 0..self.cfg.uavs {
            let (cell, battery) = match self.starts {
                Starts::Random => self.random_cell_and_battery(),
                Starts::Depots => {
                    let cell = match self.cfg.start {
                        StartMode::Depots => {
                            depot_cell(n, u.checked_rem(self.cfg.depots).unwrap_or(0))
                        }
                        StartMode::RandomCells => [
                            self.rng.below(u32::from(n)) as u8,
                            self.rng.below(u32::from(n)) as u8,
                        ],
                    };
                    (cell, i32::from(self.cfg.battery_quanta))
                }
            };
            let _ = self.uavs.push(UavState {
                cell,
                battery,
                status: UavStatus::Flying,
                acted: false,
            });
        }
        if self.starts == Starts::Random {
            let a_max = u32::from(self.cfg.age_max.max(1));
            for l in 0..self.clusters.len() {
                let age = 1 + self.rng.below(a_max) as u16;
                if let Some(a) = self.ages.get_mut(l) {
                    *a = age;
                }
            }
        }
        self.claimed = 0;
        self.slot = 0;
        self.done = false;
        self.episode_reward = 0.0;
        self.clear_slot_accumulators();
    }

    /// The battery the shield needs at `cell` for the UAV to be flying there (not homing):
    /// the way home plus the recharge threshold plus the reserve; 0 with the battery off.
    pub fn battery_needed(&self, cell: [u8; 2]) -> i32 {
        if !self.cfg.battery_enabled {
            return 0;
        }
        self.depot_distance(cell) as i32 * self.costs.c_move + self.threshold + self.reserve
    }

    /// One UAV of a [`Starts::Random`] start: a uniform cell among those where a full battery
    /// covers [`World::battery_needed`], then a uniform battery in `needed..=full`.
    fn random_cell_and_battery(&mut self) -> ([u8; 2], i32) {
        let n = self.cfg.grid_n;
        let full = i32::from(self.cfg.battery_quanta);
        let reachable = |w: &World, i: u8, j: u8| w.battery_needed([i, j]) <= full;
        let mut count = 0u32;
        for i in 0..n {
            for j in 0..n {
                count += u32::from(reachable(self, i, j));
            }
        }
        // Validation guarantees a depot is reachable (threshold < full), so count >= 1.
        let mut k = self.rng.below(count.max(1));
        let mut cell = depot_cell(n, 0);
        'found: for i in 0..n {
            for j in 0..n {
                if reachable(self, i, j) {
                    if k == 0 {
                        cell = [i, j];
                        break 'found;
                    }
                    k -= 1;
                }
            }
        }
        // With the battery off it plays no part: full, as at the depots.
        let needed = if self.cfg.battery_enabled {
            self.battery_needed(cell).min(full)
        } else {
            full
        };
        let span = (full - needed) as u32 + 1;
        (cell, needed + self.rng.below(span) as i32)
    }

    /// Sets where the following episodes start (from the next [`World::reset`] on).
    pub fn set_starts(&mut self, starts: Starts) {
        self.starts = starts;
    }

    /// Where episodes start.
    pub fn starts(&self) -> Starts {
        self.starts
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

    /// Switches the episode mode (takes effect from the next slot; the reserve follows the
    /// mode's default unless one was set).
    pub fn set_mode(&mut self, mode: EpisodeMode) {
        self.mode = mode;
        self.update_reserve();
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

    /// The sum of the rewards of the slots closed so far in this episode.
    pub fn episode_reward(&self) -> f32 {
        self.episode_reward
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

    /// A telemetry replica ([`crate::fleet::FleetView`]): sets UAV `u`'s cell, battery and
    /// status to what its broadcast says, as not yet acted in this slot. Returns `false`
    /// (and changes nothing) for an unknown UAV or a cell off the grid.
    pub fn sync_uav(&mut self, u: usize, cell: [u8; 2], battery: i32, status: UavStatus) -> bool {
        let n = self.cfg.grid_n;
        if cell[0] >= n || cell[1] >= n {
            return false;
        }
        match self.uavs.get_mut(u) {
            Some(s) => {
                *s = UavState {
                    cell,
                    battery,
                    status,
                    acted: false,
                };
                true
            }
            None => false,
        }
    }

    /// A telemetry replica: sets the ages of clusters `first..first + ages.len()` (those that
    /// exist), each clamped to `1..=A_max`. Returns how many were set.
    pub fn sync_ages(&mut self, first: usize, ages: &[u16]) -> usize {
        let l = self.clusters.len();
        let a_max = self.cfg.age_max.max(1);
        let Some(to) = self.ages.get_mut(first.min(l)..l) else {
            return 0;
        };
        for (slot, &a) in to.iter_mut().zip(ages) {
            *slot = a.clamp(1, a_max);
        }
        to.len().min(ages.len())
    }

    /// A telemetry replica: the slot and the clusters claimed so far in it (bits beyond the
    /// clusters dropped). The replica's episode is not over while the base station gives
    /// turns, so a slot at or past a mission's end is kept at its last slot.
    pub fn sync_slot(&mut self, slot: u32, claimed: u64) {
        self.claimed = claimed & crate::shield::cluster_set(self.clusters.len());
        self.slot = match self.mode {
            EpisodeMode::Mission { slots } => slot.min(slots.saturating_sub(1)),
            EpisodeMode::Paper => slot,
        };
        self.done = false;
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
        self.cluster_power_at_mw(l, self.cell_offset_m(cell))
    }

    /// The offset (m) of `cell`'s centre from the grid's centre, the point
    /// [`World::cluster_power_at_mw`] takes.
    pub fn cell_offset_m(&self, cell: [u8; 2]) -> [f32; 2] {
        grid::cell_offset_m(&self.cfg, cell)
    }

    /// [`World::cluster_power_mw`] from the point `p` ([`World::cell_offset_m`]), for callers
    /// that score every cluster from one cell (the same value to the bit).
    pub fn cluster_power_at_mw(&self, l: usize, p: [f32; 2]) -> f32 {
        let Some(c) = self.clusters.get(l) else {
            return 0.0;
        };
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

    /// Battery margin `beta_u = e_u - h_u c_move` (paper §III-B), of the battery above the
    /// reserve (`e_u - reserve - h_u c_move`); `i32::MAX` with the battery off.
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
        battery - self.reserve - self.depot_distance(cell) as i32 * self.costs.c_move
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
        match self.shield_input(u) {
            Some(input) => shield::mask(&input),
            None => ActionMask::idle(self.clusters.len() as u8),
        }
    }

    /// Whether [`World::mask`] allows `a` for UAV `u`, computing the whole mask only when the
    /// shield's rule for `a` alone refuses it ([`shield::allows`]).
    pub fn allows(&self, u: usize, a: Action) -> bool {
        if !self.needs_decision(u) {
            return a == Action::IDLE;
        }
        match self.shield_input(u) {
            Some(input) => shield::allows(&input, a),
            None => a == Action::IDLE,
        }
    }

    /// What the shield reads of UAV `u` now (`None`: no such UAV).
    fn shield_input(&self, u: usize) -> Option<ShieldInput<'_>> {
        let l = self.clusters.len() as u8;
        let s = self.uavs.get(u)?;
        Some(ShieldInput {
            cfg: &self.cfg,
            costs: &self.costs,
            cell: s.cell,
            // The shield plans with the battery above the reserve; flying home, the reserve
            // is what it is there for: a UAV whose true costs ran above the model's spends it
            // to reach the depot instead of hovering where it is.
            battery: if s.status == UavStatus::Homing {
                s.battery
            } else {
                s.battery - self.reserve
            },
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
    /// The action is checked as [`World::mask`] would, the whole mask computed only for an
    /// action that the shield's rule for it alone refuses ([`World::allows`]).
    pub fn act(&mut self, u: usize, a: Action) -> Result<(), ActError> {
        self.check_decider(u)?;
        if !self.allows(u, a) {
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
        self.check_decider(u)?;
        if !mask.is_legal(a) {
            return Err(ActError::Illegal);
        }
        self.apply(u, a);
        Ok(())
    }

    /// `u` is a UAV that decides now.
    fn check_decider(&self, u: usize) -> Result<(), ActError> {
        if u >= self.uavs.len() {
            return Err(ActError::NoSuchUav(u as u8));
        }
        if !self.needs_decision(u) {
            return Err(ActError::NotDeciding(u as u8));
        }
        Ok(())
    }

    /// Like [`World::act`], but an illegal action is replaced by the shield's fallback.
    /// Returns the action actually taken.
    pub fn act_shielded(&mut self, u: usize, a: Action) -> Result<Action, ActError> {
        self.check_decider(u)?;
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
            let model = self.costs.slot_cost(moved, scheduled, c2);
            if self.energy_noise > 0.0 {
                // Uniform in [-1, 1) and in [0, 1): 24 random bits each.
                let x = (self.noise_rng.next_u32() >> 8) as f32 / 8_388_608.0 - 1.0;
                let r = (self.noise_rng.next_u32() >> 8) as f32 / 16_777_216.0;
                let actual = model as f32 * (1.0 + self.energy_noise * x);
                // Rounded to whole quanta at random (up with the probability of the fraction),
                // so the true cost has the perturbed value as its mean even when the model's
                // cost is a few quanta; at least 0, and `as` saturates.
                (actual + r).max(0.0) as i32
            } else {
                model
            }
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
        self.episode_reward += reward;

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
            let below = battery < 0 && !matches!(status, UavStatus::Charging { .. });
            if below && self.below_zero & bit == 0 {
                events.stranded |= bit;
            }
            if below {
                self.below_zero |= bit;
            } else {
                self.below_zero &= !bit;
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
mod tests;

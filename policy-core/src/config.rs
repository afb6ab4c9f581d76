//! Scenario configuration: sizes, physical constants (paper Table I), presets and validation.
//!
//! Every invalid value is a named [`ConfigError`]; nothing here panics.

use core::fmt;
use serde::{Deserialize, Serialize};

use crate::{MAX_CLUSTERS, MAX_DEVICES, MAX_GRID, MAX_UAVS};

/// Observation length for `U` UAVs and `L` clusters: `4 + 3 (U - 1) + 2 L` (the layout is
/// [`crate::obs`]'s).
pub const fn obs_dim(uavs: usize, clusters: usize) -> usize {
    4 + 3 * uavs.saturating_sub(1) + 2 * clusters
}

/// Which preset a configuration started from (recorded in the scenario fingerprint).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[serde(rename_all = "kebab-case")]
pub enum Preset {
    /// The paper's Table I: N = 11, K = 100, U = 2, C = 4, A_max = 30, battery on.
    Paper,
    /// The sizes of the authors' public code: N = 10, K = 40, L = 10, A_max = 100,
    /// random start cells, fixed 100-slot episodes, battery disabled.
    ReferenceCode,
    /// A preset with user overrides.
    Custom,
}

/// Where UAVs start an episode.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[serde(rename_all = "kebab-case")]
pub enum StartMode {
    /// UAV `u` starts at depot `u mod D` (paper §III-B).
    Depots,
    /// Each UAV starts at a uniformly random cell (the authors' code).
    RandomCells,
}

/// Physical constants of paper Table I, SI units unless stated.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Physics {
    /// UAV altitude `h_u` (m).
    pub uav_height_m: f32,
    /// Base-station antenna height `h_BS` (m).
    pub bs_height_m: f32,
    /// Reference channel gain at 1 m, `g0`, linear (-30 dB = 1e-3; see docs/DESIGN.md §3).
    pub g0: f32,
    /// Bandwidth `B` (Hz).
    pub bandwidth_hz: f32,
    /// Update size `M` (bits).
    pub update_bits: f32,
    /// Noise power `sigma^2` (W).
    pub noise_w: f32,
    /// UAV speed `v` (m/s).
    pub speed_mps: f32,
    /// Rotor blade tip speed `s_tip` (m/s).
    pub tip_speed_mps: f32,
    /// Air density `rho` (kg/m^3).
    pub air_density: f32,
    /// Blade profile power `P0` (W).
    pub p0_w: f32,
    /// Induced power `P1` (W).
    pub p1_w: f32,
    /// Fuselage drag ratio `d0`.
    pub drag_ratio: f32,
    /// Rotor solidity `mu0`.
    pub rotor_solidity: f32,
    /// Rotor disc area `Z` (m^2).
    pub rotor_area_m2: f32,
    /// Mean rotor induced velocity in hover `s0` (m/s), as Table I prints it.
    pub induced_velocity_mps: f32,
    /// Battery energy `E_max` in the paper's energy unit.
    pub battery_energy: f32,
}

/// A whole scenario: sizes, constants and episode rules.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ScenarioConfig {
    /// The preset this configuration came from.
    pub preset: Preset,
    /// Grid side `N` in cells (2..=MAX_GRID).
    pub grid_n: u8,
    /// Cell side `d_g` (m).
    pub cell_m: f32,
    /// Number of IoT devices `K`.
    pub devices: u16,
    /// Number of UAVs `U`.
    pub uavs: u8,
    /// Number of charging depots `D` (1..=4), at the grid corners.
    pub depots: u8,
    /// Cluster capacity `C` (devices per cluster).
    pub cluster_capacity: u8,
    /// Number of clusters `L`; by default `ceil(K / C)`.
    pub clusters: u8,
    /// Age cap `A_max` (slots).
    pub age_max: u16,
    /// Battery capacity in quanta `e_max` (= N_u).
    pub battery_quanta: u16,
    /// Whether the battery is modelled (false in the `reference-code` preset).
    pub battery_enabled: bool,
    /// Start cells.
    pub start: StartMode,
    /// Paper-mode episodes end after this many slots at the latest (0 = no cap besides the
    /// battery; with the battery disabled a cap is required).
    pub episode_slots: u32,
    /// Slots a UAV spends landed to recharge in mission mode (`T_charge`; battery swap = 1).
    pub charge_slots: u32,
    /// Physical constants.
    pub physics: Physics,
}

/// The paper's Table I constants (g0 = -30 dB, see docs/DESIGN.md §3).
pub const TABLE_I: Physics = Physics {
    uav_height_m: 100.0,
    bs_height_m: 15.0,
    g0: 1e-3,
    bandwidth_hz: 1e6,
    update_bits: 5e6,
    noise_w: 1e-13,
    speed_mps: 25.0,
    tip_speed_mps: 120.0,
    air_density: 1.225,
    p0_w: 99.66,
    p1_w: 120.16,
    drag_ratio: 0.48,
    rotor_solidity: 0.0001,
    rotor_area_m2: 0.5,
    induced_velocity_mps: 0.002,
    battery_energy: 10_000.0,
};

impl ScenarioConfig {
    /// The `paper` preset (Table I).
    pub const fn paper() -> Self {
        Self {
            preset: Preset::Paper,
            grid_n: 11,
            cell_m: 100.0,
            devices: 100,
            uavs: 2,
            depots: 4,
            cluster_capacity: 4,
            clusters: 25,
            age_max: 30,
            battery_quanta: 200,
            battery_enabled: true,
            start: StartMode::Depots,
            episode_slots: 0,
            charge_slots: 1,
            physics: TABLE_I,
        }
    }

    /// The `reference-code` preset: the sizes of the authors' public code.
    pub const fn reference_code() -> Self {
        Self {
            preset: Preset::ReferenceCode,
            grid_n: 10,
            cell_m: 100.0,
            devices: 40,
            uavs: 2,
            depots: 4,
            cluster_capacity: 4,
            clusters: 10,
            age_max: 100,
            battery_quanta: 200,
            battery_enabled: false,
            start: StartMode::RandomCells,
            episode_slots: 100,
            charge_slots: 1,
            physics: TABLE_I,
        }
    }

    /// A preset by its command-line name (`paper`, `reference-code`).
    pub fn preset_by_name(name: &str) -> Option<Self> {
        match name {
            "paper" => Some(Self::paper()),
            "reference-code" => Some(Self::reference_code()),
            _ => None,
        }
    }

    /// `L = ceil(K / C)` for the current `K` and `C` (0 when `C = 0`).
    pub fn default_clusters(&self) -> u16 {
        if self.cluster_capacity == 0 {
            return 0;
        }
        self.devices.div_ceil(u16::from(self.cluster_capacity))
    }

    /// Number of actions per UAV, `5 (L + 1)`.
    pub fn n_actions(&self) -> usize {
        5 * (usize::from(self.clusters) + 1)
    }

    /// Observation length for one UAV (see [`crate::obs`]).
    pub fn obs_dim(&self) -> usize {
        obs_dim(usize::from(self.uavs), usize::from(self.clusters))
    }

    /// Checks every size and constant; the first problem found is returned. The costs derived
    /// from them are checked by [`ScenarioConfig::validate`] (in [`crate::physics`], which
    /// derives them).
    pub fn check_constants(&self) -> Result<(), ConfigError> {
        if self.grid_n < 2 || self.grid_n > MAX_GRID {
            return Err(ConfigError::GridSize(self.grid_n));
        }
        if self.devices == 0 {
            return Err(ConfigError::NoDevices);
        }
        if usize::from(self.devices) > MAX_DEVICES {
            return Err(ConfigError::TooManyDevices(self.devices));
        }
        if self.uavs == 0 {
            return Err(ConfigError::NoUavs);
        }
        if usize::from(self.uavs) > MAX_UAVS {
            return Err(ConfigError::TooManyUavs(self.uavs));
        }
        if self.depots == 0 || self.depots > 4 {
            return Err(ConfigError::Depots(self.depots));
        }
        if self.cluster_capacity == 0 {
            return Err(ConfigError::ZeroCapacity);
        }
        if self.clusters == 0 || usize::from(self.clusters) > MAX_CLUSTERS {
            return Err(ConfigError::ClusterCount(self.clusters));
        }
        let slots = u32::from(self.clusters) * u32::from(self.cluster_capacity);
        if u32::from(self.devices) > slots || self.clusters as u16 > self.devices {
            return Err(ConfigError::ClustersDontFit {
                devices: self.devices,
                clusters: self.clusters,
                capacity: self.cluster_capacity,
            });
        }
        if self.age_max == 0 {
            return Err(ConfigError::ZeroAgeMax);
        }
        if self.battery_enabled && self.battery_quanta == 0 {
            return Err(ConfigError::ZeroBattery);
        }
        if !self.battery_enabled && self.episode_slots == 0 {
            return Err(ConfigError::UnboundedEpisode);
        }
        if self.charge_slots == 0 {
            return Err(ConfigError::ZeroChargeSlots);
        }
        let p = &self.physics;
        let positive = [
            (Param::CellSize, self.cell_m),
            (Param::UavHeight, p.uav_height_m),
            (Param::G0, p.g0),
            (Param::Bandwidth, p.bandwidth_hz),
            (Param::UpdateBits, p.update_bits),
            (Param::Noise, p.noise_w),
            (Param::Speed, p.speed_mps),
            (Param::TipSpeed, p.tip_speed_mps),
            (Param::InducedVelocity, p.induced_velocity_mps),
            (Param::BatteryEnergy, p.battery_energy),
        ];
        for (param, value) in positive {
            if !value.is_finite() {
                return Err(ConfigError::NonFinite(param));
            }
            if value <= 0.0 {
                return Err(ConfigError::NotPositive(param));
            }
        }
        let non_negative = [
            (Param::BsHeight, p.bs_height_m),
            (Param::AirDensity, p.air_density),
            (Param::P0, p.p0_w),
            (Param::P1, p.p1_w),
            (Param::DragRatio, p.drag_ratio),
            (Param::RotorSolidity, p.rotor_solidity),
            (Param::RotorArea, p.rotor_area_m2),
        ];
        for (param, value) in non_negative {
            if !value.is_finite() {
                return Err(ConfigError::NonFinite(param));
            }
            if value < 0.0 {
                return Err(ConfigError::Negative(param));
            }
        }
        Ok(())
    }
}

/// A named physical parameter, for error messages.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Param {
    /// `d_g`
    CellSize,
    /// `h_u`
    UavHeight,
    /// `h_BS`
    BsHeight,
    /// `g0`
    G0,
    /// `B`
    Bandwidth,
    /// `M`
    UpdateBits,
    /// `sigma^2`
    Noise,
    /// `v`
    Speed,
    /// `s_tip`
    TipSpeed,
    /// `rho`
    AirDensity,
    /// `P0`
    P0,
    /// `P1`
    P1,
    /// `d0`
    DragRatio,
    /// `mu0`
    RotorSolidity,
    /// `Z`
    RotorArea,
    /// `s0`
    InducedVelocity,
    /// `E_max`
    BatteryEnergy,
    /// A quantity derived from the others (an energy cost per slot).
    DerivedEnergy,
    /// A device importance weight `delta_k`.
    DeviceWeight,
    /// A cluster centroid coordinate.
    Centroid,
}

impl fmt::Display for Param {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s = match self {
            Param::CellSize => "cell size d_g",
            Param::UavHeight => "UAV height h_u",
            Param::BsHeight => "BS height h_BS",
            Param::G0 => "reference gain g0",
            Param::Bandwidth => "bandwidth B",
            Param::UpdateBits => "update size M",
            Param::Noise => "noise power sigma^2",
            Param::Speed => "UAV speed v",
            Param::TipSpeed => "blade tip speed s_tip",
            Param::AirDensity => "air density rho",
            Param::P0 => "blade profile power P0",
            Param::P1 => "induced power P1",
            Param::DragRatio => "fuselage drag ratio d0",
            Param::RotorSolidity => "rotor solidity mu0",
            Param::RotorArea => "rotor disc area Z",
            Param::InducedVelocity => "induced velocity s0",
            Param::BatteryEnergy => "battery energy E_max",
            Param::DerivedEnergy => "derived energy cost per slot",
            Param::DeviceWeight => "device weight delta_k",
            Param::Centroid => "cluster centroid",
        };
        f.write_str(s)
    }
}

/// Why a configuration or deployment is invalid.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum ConfigError {
    /// `N` outside `2..=MAX_GRID`.
    GridSize(u8),
    /// `K = 0`.
    NoDevices,
    /// `K > MAX_DEVICES`.
    TooManyDevices(u16),
    /// `U = 0`.
    NoUavs,
    /// `U > MAX_UAVS`.
    TooManyUavs(u8),
    /// `D` outside `1..=4`.
    Depots(u8),
    /// `C = 0`.
    ZeroCapacity,
    /// `L = 0` or `L > MAX_CLUSTERS`.
    ClusterCount(u8),
    /// `K > L * C` or `L > K`: clusters of 1..=C devices cannot hold the devices.
    ClustersDontFit {
        /// `K`
        devices: u16,
        /// `L`
        clusters: u8,
        /// `C`
        capacity: u8,
    },
    /// `A_max = 0`.
    ZeroAgeMax,
    /// Battery enabled with `e_max = 0`.
    ZeroBattery,
    /// The battery can't cover the recharge threshold even when full.
    BatteryTooSmall,
    /// Battery disabled and no episode length cap: an episode would never end.
    UnboundedEpisode,
    /// `T_charge = 0`.
    ZeroChargeSlots,
    /// A constant is NaN or infinite.
    NonFinite(Param),
    /// A constant that must be > 0 is not.
    NotPositive(Param),
    /// A constant that must be >= 0 is negative.
    Negative(Param),
    /// The deployment lists a different number of devices than `K`.
    DeviceCount {
        /// `K` of the configuration
        expected: u16,
        /// devices listed
        found: u16,
    },
    /// The deployment lists a different number of centroids than `L`.
    CentroidCount {
        /// `L` of the configuration
        expected: u8,
        /// centroids listed
        found: u8,
    },
    /// Device `index` sits outside the grid.
    DeviceOffGrid(u16),
    /// A cluster centroid lies outside the grid's area.
    CentroidOffGrid(u8),
    /// Device `index` names a cluster `>= L`.
    DeviceCluster(u16),
    /// Cluster `index` holds 0 or more than `C` devices.
    ClusterSize {
        /// cluster index
        cluster: u8,
        /// its size
        size: u16,
    },
    /// The device weights sum to zero.
    ZeroWeightSum,
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            ConfigError::GridSize(n) => write!(f, "grid size N = {n} is outside 2..={MAX_GRID}"),
            ConfigError::NoDevices => f.write_str("the scenario has no IoT devices (K = 0)"),
            ConfigError::TooManyDevices(k) => {
                write!(f, "K = {k} devices exceeds the capacity of {MAX_DEVICES}")
            }
            ConfigError::NoUavs => f.write_str("the scenario has no UAVs (U = 0)"),
            ConfigError::TooManyUavs(u) => {
                write!(f, "U = {u} UAVs exceeds the capacity of {MAX_UAVS}")
            }
            ConfigError::Depots(d) => write!(f, "D = {d} depots is outside 1..=4"),
            ConfigError::ZeroCapacity => f.write_str("cluster capacity C = 0"),
            ConfigError::ClusterCount(l) => {
                write!(f, "L = {l} clusters is outside 1..={MAX_CLUSTERS}")
            }
            ConfigError::ClustersDontFit {
                devices,
                clusters,
                capacity,
            } => write!(
                f,
                "{devices} devices don't fit {clusters} clusters of 1..={capacity} devices"
            ),
            ConfigError::ZeroAgeMax => f.write_str("age cap A_max = 0"),
            ConfigError::ZeroBattery => f.write_str("battery enabled with e_max = 0 quanta"),
            ConfigError::BatteryTooSmall => {
                f.write_str("a full battery is below the recharge threshold")
            }
            ConfigError::UnboundedEpisode => {
                f.write_str("battery disabled and episode_slots = 0: episodes would never end")
            }
            ConfigError::ZeroChargeSlots => f.write_str("charge_slots = 0 (use 1 for a swap)"),
            ConfigError::NonFinite(p) => write!(f, "{p} is not a finite number"),
            ConfigError::NotPositive(p) => write!(f, "{p} must be > 0"),
            ConfigError::Negative(p) => write!(f, "{p} must be >= 0"),
            ConfigError::DeviceCount { expected, found } => {
                write!(f, "expected K = {expected} devices, found {found}")
            }
            ConfigError::CentroidCount { expected, found } => {
                write!(f, "expected L = {expected} centroids, found {found}")
            }
            ConfigError::DeviceOffGrid(i) => write!(f, "device {i} lies outside the grid"),
            ConfigError::CentroidOffGrid(l) => {
                write!(f, "the centroid of cluster {l} lies outside the grid")
            }
            ConfigError::DeviceCluster(i) => write!(f, "device {i} names a cluster >= L"),
            ConfigError::ClusterSize { cluster, size } => {
                write!(f, "cluster {cluster} holds {size} devices, outside 1..=C")
            }
            ConfigError::ZeroWeightSum => f.write_str("device weights delta_k sum to zero"),
        }
    }
}

impl core::error::Error for ConfigError {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_are_valid_and_match_design() {
        let p = ScenarioConfig::paper();
        assert_eq!(p.validate(), Ok(()));
        assert_eq!((p.grid_n, p.devices, p.uavs, p.clusters), (11, 100, 2, 25));
        assert_eq!(p.default_clusters(), 25);
        assert_eq!(p.n_actions(), 130);
        let r = ScenarioConfig::reference_code();
        assert_eq!(r.validate(), Ok(()));
        assert_eq!(
            (r.grid_n, r.devices, r.clusters, r.age_max),
            (10, 40, 10, 100)
        );
        assert!(!r.battery_enabled);
        assert_eq!(r.episode_slots, 100);
        assert_eq!(r.start, StartMode::RandomCells);
        assert_eq!(ScenarioConfig::preset_by_name("paper"), Some(p));
        assert_eq!(ScenarioConfig::preset_by_name("nope"), None);
    }

    #[test]
    fn every_invalid_value_is_a_named_error() {
        let base = ScenarioConfig::paper();
        type Case = (fn(&mut ScenarioConfig), ConfigError);
        let cases: [Case; 16] = [
            (|c| c.grid_n = 0, ConfigError::GridSize(0)),
            (|c| c.grid_n = 1, ConfigError::GridSize(1)),
            (|c| c.devices = 0, ConfigError::NoDevices),
            (|c| c.devices = 1000, ConfigError::TooManyDevices(1000)),
            (|c| c.uavs = 0, ConfigError::NoUavs),
            (|c| c.uavs = 9, ConfigError::TooManyUavs(9)),
            (|c| c.depots = 0, ConfigError::Depots(0)),
            (|c| c.depots = 5, ConfigError::Depots(5)),
            (|c| c.cluster_capacity = 0, ConfigError::ZeroCapacity),
            (|c| c.clusters = 0, ConfigError::ClusterCount(0)),
            (|c| c.clusters = 65, ConfigError::ClusterCount(65)),
            (|c| c.age_max = 0, ConfigError::ZeroAgeMax),
            (|c| c.battery_quanta = 0, ConfigError::ZeroBattery),
            (|c| c.battery_quanta = 1, ConfigError::BatteryTooSmall),
            (
                |c| c.physics.g0 = f32::NAN,
                ConfigError::NonFinite(Param::G0),
            ),
            (|c| c.physics.p0_w = -1.0, ConfigError::Negative(Param::P0)),
        ];
        for (mutate, expected) in cases {
            let mut c = base;
            mutate(&mut c);
            assert_eq!(c.validate(), Err(expected));
        }
        let mut c = base;
        c.clusters = 20;
        assert!(matches!(
            c.validate(),
            Err(ConfigError::ClustersDontFit { .. })
        ));
        let mut c = base;
        c.physics.speed_mps = 0.0;
        assert_eq!(c.validate(), Err(ConfigError::NotPositive(Param::Speed)));
        let mut c = base;
        c.physics.noise_w = f32::INFINITY;
        assert_eq!(c.validate(), Err(ConfigError::NonFinite(Param::Noise)));
        let mut c = ScenarioConfig::reference_code();
        c.episode_slots = 0;
        assert_eq!(c.validate(), Err(ConfigError::UnboundedEpisode));
    }
}

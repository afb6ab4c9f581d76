//! A deployment: the scenario configuration plus the BS's finished clustering — device cells,
//! weights, cluster membership and centroids. The host computes it; the firmware receives it.

use heapless::Vec;
use serde::{Deserialize, Serialize};

use crate::config::{ConfigError, Param, ScenarioConfig};
use crate::{MAX_CLUSTERS, MAX_DEVICES};

/// One IoT device.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Device {
    /// Grid cell `(i, j)` of the device.
    pub cell: [u8; 2],
    /// Cluster index `0..L`.
    pub cluster: u8,
    /// Importance weight `delta_k >= 0` (default `1/K`).
    pub weight: f32,
}

/// Configuration, devices and centroids of one scenario.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Deployment {
    /// Sizes, constants and episode rules.
    pub config: ScenarioConfig,
    /// The `K` devices.
    pub devices: Vec<Device, MAX_DEVICES>,
    /// Centroid of each of the `L` clusters, in metres relative to the BS (x east, y north).
    pub centroids: Vec<[f32; 2], MAX_CLUSTERS>,
}

impl Deployment {
    /// Validates the configuration and the deployment's consistency with it.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let cfg = &self.config;
        cfg.validate()?;
        let k = self.devices.len() as u16;
        if k != cfg.devices {
            return Err(ConfigError::DeviceCount {
                expected: cfg.devices,
                found: k,
            });
        }
        if self.centroids.len() != usize::from(cfg.clusters) {
            return Err(ConfigError::CentroidCount {
                expected: cfg.clusters,
                found: self.centroids.len() as u8,
            });
        }
        let mut sizes = [0u16; MAX_CLUSTERS];
        let mut weight_sum = 0.0f32;
        for (i, d) in self.devices.iter().enumerate() {
            if d.cell[0] >= cfg.grid_n || d.cell[1] >= cfg.grid_n {
                return Err(ConfigError::DeviceOffGrid(i as u16));
            }
            if d.cluster >= cfg.clusters {
                return Err(ConfigError::DeviceCluster(i as u16));
            }
            if !d.weight.is_finite() {
                return Err(ConfigError::NonFinite(Param::DeviceWeight));
            }
            if d.weight < 0.0 {
                return Err(ConfigError::Negative(Param::DeviceWeight));
            }
            weight_sum += d.weight;
            if let Some(s) = sizes.get_mut(usize::from(d.cluster)) {
                *s += 1;
            }
        }
        if !weight_sum.is_finite() {
            // Finite weights whose sum overflows f32 would make every age infinite.
            return Err(ConfigError::NonFinite(Param::DeviceWeight));
        }
        if weight_sum <= 0.0 {
            return Err(ConfigError::ZeroWeightSum);
        }
        for (l, &size) in sizes.iter().take(usize::from(cfg.clusters)).enumerate() {
            if size == 0 || size > u16::from(cfg.cluster_capacity) {
                return Err(ConfigError::ClusterSize {
                    cluster: l as u8,
                    size,
                });
            }
        }
        // Devices sit on cell centres, so their centroids lie within the grid's area, half a
        // side from the BS at its centre.
        let half = f32::from(cfg.grid_n) * cfg.cell_m / 2.0;
        for (l, c) in self.centroids.iter().enumerate() {
            if !c[0].is_finite() || !c[1].is_finite() {
                return Err(ConfigError::NonFinite(Param::Centroid));
            }
            if c[0].abs() > half || c[1].abs() > half {
                return Err(ConfigError::CentroidOffGrid(l as u8));
            }
        }
        Ok(())
    }

    /// A 32-bit FNV-1a hash of everything that defines the scenario (configuration, devices,
    /// centroids). A model blob records it so it is refused on another scenario.
    pub fn scenario_hash(&self) -> u32 {
        let mut h = Fnv1a::new();
        let c = &self.config;
        h.byte(c.preset as u8);
        h.byte(c.grid_n);
        h.f32(c.cell_m);
        h.bytes(&c.devices.to_le_bytes());
        h.byte(c.uavs);
        h.byte(c.depots);
        h.byte(c.cluster_capacity);
        h.byte(c.clusters);
        h.bytes(&c.age_max.to_le_bytes());
        h.bytes(&c.battery_quanta.to_le_bytes());
        h.byte(c.battery_enabled as u8);
        h.byte(c.start as u8);
        h.bytes(&c.episode_slots.to_le_bytes());
        h.bytes(&c.charge_slots.to_le_bytes());
        let p = &c.physics;
        for v in [
            p.uav_height_m,
            p.bs_height_m,
            p.g0,
            p.bandwidth_hz,
            p.update_bits,
            p.noise_w,
            p.speed_mps,
            p.tip_speed_mps,
            p.air_density,
            p.p0_w,
            p.p1_w,
            p.drag_ratio,
            p.rotor_solidity,
            p.rotor_area_m2,
            p.induced_velocity_mps,
            p.battery_energy,
        ] {
            h.f32(v);
        }
        for d in &self.devices {
            h.bytes(&d.cell);
            h.byte(d.cluster);
            h.f32(d.weight);
        }
        for cen in &self.centroids {
            h.f32(cen[0]);
            h.f32(cen[1]);
        }
        h.finish()
    }
}

/// FNV-1a, 32 bit.
struct Fnv1a(u32);

impl Fnv1a {
    fn new() -> Self {
        Self(0x811C_9DC5)
    }
    fn byte(&mut self, b: u8) {
        self.0 = (self.0 ^ u32::from(b)).wrapping_mul(0x0100_0193);
    }
    fn bytes(&mut self, bs: &[u8]) {
        for &b in bs {
            self.byte(b);
        }
    }
    fn f32(&mut self, v: f32) {
        self.bytes(&v.to_le_bytes());
    }
    fn finish(&self) -> u32 {
        self.0
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::rng::Pcg32;

    /// A valid deployment for tests: devices on random cells, clusters by index (not k-means).
    pub(crate) fn simple_deployment(cfg: ScenarioConfig, seed: u64) -> Deployment {
        let mut rng = Pcg32::new(seed);
        let mut devices = Vec::new();
        let k = cfg.devices;
        for i in 0..k {
            let cell = [
                rng.below(u32::from(cfg.grid_n)) as u8,
                rng.below(u32::from(cfg.grid_n)) as u8,
            ];
            let cluster = (u32::from(i) * u32::from(cfg.clusters) / u32::from(k)) as u8;
            let _ = devices.push(Device {
                cell,
                cluster,
                weight: 1.0 / f32::from(k),
            });
        }
        let mut centroids: Vec<[f32; 2], MAX_CLUSTERS> = Vec::new();
        for l in 0..cfg.clusters {
            let (mut sx, mut sy, mut n) = (0.0f32, 0.0f32, 0.0f32);
            for d in devices.iter().filter(|d| d.cluster == l) {
                let o = crate::grid::cell_offset_m(&cfg, d.cell);
                sx += o[0];
                sy += o[1];
                n += 1.0;
            }
            let _ = centroids.push([sx / n, sy / n]);
        }
        Deployment {
            config: cfg,
            devices,
            centroids,
        }
    }

    #[test]
    fn simple_deployments_validate() {
        let d = simple_deployment(ScenarioConfig::paper(), 1);
        assert_eq!(d.validate(), Ok(()));
        let d = simple_deployment(ScenarioConfig::reference_code(), 1);
        assert_eq!(d.validate(), Ok(()));
    }

    #[test]
    fn bad_deployments_are_named_errors() {
        let good = simple_deployment(ScenarioConfig::paper(), 3);
        let mut d = good.clone();
        d.devices.pop();
        assert_eq!(
            d.validate(),
            Err(ConfigError::DeviceCount {
                expected: 100,
                found: 99
            })
        );
        let mut d = good.clone();
        d.devices[5].cell = [11, 0];
        assert_eq!(d.validate(), Err(ConfigError::DeviceOffGrid(5)));
        let mut d = good.clone();
        d.devices[7].cluster = 25;
        assert_eq!(d.validate(), Err(ConfigError::DeviceCluster(7)));
        let mut d = good.clone();
        d.devices[0].cluster = 1; // cluster 1 now holds 5 > C devices
        assert_eq!(
            d.validate(),
            Err(ConfigError::ClusterSize {
                cluster: 1,
                size: 5
            })
        );
        let mut d = good.clone();
        for dev in d.devices.iter_mut() {
            dev.weight = 3e38; // each finite, their sum not
        }
        assert_eq!(
            d.validate(),
            Err(ConfigError::NonFinite(Param::DeviceWeight))
        );
        let mut d = good.clone();
        d.centroids[3] = [1e30, 0.0];
        assert_eq!(d.validate(), Err(ConfigError::CentroidOffGrid(3)));
        let mut d = good.clone();
        d.devices[0].weight = f32::NAN;
        assert_eq!(
            d.validate(),
            Err(ConfigError::NonFinite(Param::DeviceWeight))
        );
        let mut d = good.clone();
        for dev in d.devices.iter_mut() {
            dev.weight = 0.0;
        }
        assert_eq!(d.validate(), Err(ConfigError::ZeroWeightSum));
        let mut d = good.clone();
        d.centroids.pop();
        assert!(matches!(
            d.validate(),
            Err(ConfigError::CentroidCount { .. })
        ));
    }

    #[test]
    fn scenario_hash_depends_on_layout() {
        let a = simple_deployment(ScenarioConfig::paper(), 1);
        let b = simple_deployment(ScenarioConfig::paper(), 2);
        assert_eq!(a.scenario_hash(), a.clone().scenario_hash());
        assert_ne!(a.scenario_hash(), b.scenario_hash());
    }
}

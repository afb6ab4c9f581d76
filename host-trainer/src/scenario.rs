//! Scenario generation: devices, size-constrained k-means clusters, centroids. The file
//! format is [`host_common::scenario`] (re-exported here).

use anyhow::{bail, Context, Result};
use policy_core::config::Preset;
use policy_core::{Deployment, Device, ScenarioConfig};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

pub use host_common::scenario::{Generator, ScenarioFile, FORMAT, VERSION};

use crate::cluster::{size_constrained_kmeans, ClusterParams};

/// Overrides of a preset from the command line.
#[derive(Clone, Copy, Debug, Default)]
pub struct Overrides {
    /// `K`.
    pub devices: Option<u16>,
    /// `U`.
    pub uavs: Option<u8>,
    /// `N`.
    pub grid: Option<u8>,
    /// `D`.
    pub depots: Option<u8>,
    /// `C`.
    pub capacity: Option<u8>,
}

/// The configuration of a named preset with overrides; `L` follows as `ceil(K / C)`.
pub fn configure(preset: &str, o: &Overrides) -> Result<ScenarioConfig> {
    let Some(mut cfg) = ScenarioConfig::preset_by_name(preset) else {
        bail!("unknown preset `{preset}` (expected `paper` or `reference-code`)");
    };
    let base = cfg;
    if let Some(k) = o.devices {
        cfg.devices = k;
    }
    if let Some(u) = o.uavs {
        cfg.uavs = u;
    }
    if let Some(n) = o.grid {
        cfg.grid_n = n;
    }
    if let Some(d) = o.depots {
        cfg.depots = d;
    }
    if let Some(c) = o.capacity {
        cfg.cluster_capacity = c;
    }
    let l = cfg.default_clusters();
    // (Too many devices is its own error, from `validate` below.)
    if usize::from(cfg.devices) <= policy_core::MAX_DEVICES
        && usize::from(l) > policy_core::MAX_CLUSTERS
    {
        bail!(
            "K = {} devices in clusters of C = {} make L = ceil(K / C) = {l} clusters; at most {} are supported: raise --capacity or lower --k",
            cfg.devices,
            cfg.cluster_capacity,
            policy_core::MAX_CLUSTERS
        );
    }
    cfg.clusters = u8::try_from(l).unwrap_or(u8::MAX);
    if cfg != base {
        cfg.preset = Preset::Custom;
    }
    cfg.validate()
        .with_context(|| format!("invalid scenario configuration (preset `{preset}`)"))?;
    Ok(cfg)
}

/// Places `K` devices uniformly on cell centres (seeded) and clusters them.
pub fn generate(
    cfg: ScenarioConfig,
    preset: &str,
    seed: u64,
    starts: usize,
) -> Result<ScenarioFile> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n = u32::from(cfg.grid_n);
    let k = usize::from(cfg.devices);
    let cells: Vec<[u8; 2]> = (0..k)
        .map(|_| [rng.random_range(0..n) as u8, rng.random_range(0..n) as u8])
        .collect();
    let points: Vec<[f64; 2]> = cells
        .iter()
        .map(|&c| {
            let p = policy_core::grid::cell_offset_m(&cfg, c);
            [f64::from(p[0]), f64::from(p[1])]
        })
        .collect();
    let mut params = ClusterParams::new(
        usize::from(cfg.clusters),
        usize::from(cfg.cluster_capacity),
        seed,
    );
    params.starts = starts;
    let clustering = size_constrained_kmeans(&points, &params).context("clustering failed")?;
    let weight = 1.0 / cfg.devices as f32;
    let mut devices = heapless::Vec::new();
    for (cell, &cl) in cells.iter().zip(&clustering.assignment) {
        let d = Device {
            cell: *cell,
            cluster: cl as u8,
            weight,
        };
        if devices.push(d).is_err() {
            bail!(
                "more devices than the capacity of {}",
                policy_core::MAX_DEVICES
            );
        }
    }
    let mut centroids = heapless::Vec::new();
    for c in &clustering.centroids {
        if centroids.push([c[0] as f32, c[1] as f32]).is_err() {
            bail!(
                "more clusters than the capacity of {}",
                policy_core::MAX_CLUSTERS
            );
        }
    }
    let deployment = Deployment {
        config: cfg,
        devices,
        centroids,
    };
    deployment
        .validate()
        .context("generated deployment is invalid")?;
    Ok(ScenarioFile {
        format: FORMAT.to_string(),
        version: VERSION,
        generator: Generator {
            preset: preset.to_string(),
            seed,
            starts,
            clustering_cost_m2: clustering.cost,
        },
        scenario_hash: deployment.scenario_hash(),
        deployment,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_scenario_is_valid_and_deterministic() {
        let cfg = configure("paper", &Overrides::default()).unwrap();
        let a = generate(cfg, "paper", 1, 4).unwrap();
        let b = generate(cfg, "paper", 1, 4).unwrap();
        assert_eq!(a, b);
        assert_eq!(a.deployment.devices.len(), 100);
        assert_eq!(a.deployment.centroids.len(), 25);
        let c = generate(cfg, "paper", 2, 4).unwrap();
        assert_ne!(a.scenario_hash, c.scenario_hash);
    }

    #[test]
    fn overrides_recompute_clusters_and_are_validated() {
        let o = Overrides {
            devices: Some(50),
            uavs: Some(3),
            ..Default::default()
        };
        let cfg = configure("paper", &o).unwrap();
        assert_eq!((cfg.devices, cfg.uavs, cfg.clusters), (50, 3, 13));
        assert_eq!(cfg.preset, Preset::Custom);
        let bad = Overrides {
            uavs: Some(0),
            ..Default::default()
        };
        assert!(configure("paper", &bad).is_err());
        let bad = Overrides {
            depots: Some(7),
            ..Default::default()
        };
        assert!(configure("paper", &bad).is_err());
        assert!(configure("nope", &Overrides::default()).is_err());
        // The cause named is K and C, not a wrapped L.
        let many = Overrides {
            devices: Some(256),
            capacity: Some(1),
            ..Default::default()
        };
        let e = format!("{:#}", configure("paper", &many).unwrap_err());
        assert!(e.contains("L = ceil(K / C) = 256"), "{e}");
    }

    #[test]
    fn load_rejects_edited_and_broken_files() {
        let dir = std::env::temp_dir().join(format!("scn-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let cfg = configure("paper", &Overrides::default()).unwrap();
        let f = generate(cfg, "paper", 3, 2).unwrap();
        let p = dir.join("s.json");
        f.save(&p).unwrap();
        assert_eq!(ScenarioFile::load(&p).unwrap(), f);
        let mut edited = f.clone();
        edited.deployment.devices[0].cell = [0, 0];
        edited.deployment.devices[1].cell = [0, 0];
        std::fs::write(&p, serde_json::to_string(&edited).unwrap()).unwrap();
        let err = format!("{:#}", ScenarioFile::load(&p).unwrap_err());
        assert!(err.contains("hash"), "{err}");
        std::fs::write(&p, "{not json").unwrap();
        assert!(ScenarioFile::load(&p).is_err());
        let mut bad = f.clone();
        bad.deployment.devices[0].cluster = 99;
        std::fs::write(&p, serde_json::to_string(&bad).unwrap()).unwrap();
        let err = format!("{:#}", ScenarioFile::load(&p).unwrap_err());
        assert!(err.contains("cluster"), "{err}");
        assert!(ScenarioFile::load(&dir.join("missing.json")).is_err());
        std::fs::remove_dir_all(&dir).ok();
    }
}

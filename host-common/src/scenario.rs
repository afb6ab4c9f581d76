//! The scenario file: a deployment (configuration, devices, clusters, centroids) with how it
//! was generated and the hash that model blobs are bound to. Generation (device placement and
//! size-constrained k-means) is `host-trainer`'s; every host tool reads and writes the file
//! through this module.

use std::path::Path;

use anyhow::{bail, Context, Result};
use policy_core::Deployment;
use serde::{Deserialize, Serialize};

/// The largest scenario file read (the largest deployment policy-core holds is far smaller).
pub const MAX_SCENARIO_BYTES: u64 = 16 << 20;

/// The `format` string of scenario files.
pub const FORMAT: &str = "uav-aoi-scenario";
/// The scenario file version this build writes and reads.
pub const VERSION: u32 = 1;

/// How a scenario was generated (stored in the file, so it can be regenerated).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Generator {
    /// Preset name the configuration started from.
    pub preset: String,
    /// Seed of device placement and clustering.
    pub seed: u64,
    /// k-means++ starts.
    pub starts: usize,
    /// Total squared distance of devices to their centroids (m²).
    pub clustering_cost_m2: f64,
}

/// A scenario file: the deployment plus how it was made.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScenarioFile {
    /// Always [`FORMAT`].
    pub format: String,
    /// File version ([`VERSION`]).
    pub version: u32,
    /// Generation parameters.
    pub generator: Generator,
    /// FNV-1a hash of the deployment (what model blobs are bound to).
    pub scenario_hash: u32,
    /// Configuration, devices, clusters and centroids.
    pub deployment: Deployment,
}

impl ScenarioFile {
    /// Reads and validates a scenario file.
    pub fn load(path: &Path) -> Result<ScenarioFile> {
        let bytes = crate::fsio::read_capped(path, MAX_SCENARIO_BYTES, "scenario file")?;
        let text = String::from_utf8(bytes)
            .with_context(|| format!("{} is not a valid scenario file", path.display()))?;
        let file: ScenarioFile = serde_json::from_str(&text)
            .with_context(|| format!("{} is not a valid scenario file", path.display()))?;
        if file.format != FORMAT {
            bail!(
                "{}: format is `{}`, expected `{FORMAT}`",
                path.display(),
                file.format
            );
        }
        if file.version != VERSION {
            bail!(
                "{}: scenario version {} is not supported (this build reads {VERSION})",
                path.display(),
                file.version
            );
        }
        file.deployment
            .validate()
            .with_context(|| format!("{}: invalid deployment", path.display()))?;
        let hash = file.deployment.scenario_hash();
        if hash != file.scenario_hash {
            bail!(
                "{}: scenario hash {:08x} does not match its contents ({hash:08x}); the file was edited or damaged",
                path.display(),
                file.scenario_hash
            );
        }
        Ok(file)
    }

    /// Writes the file as pretty JSON, atomically (temporary file, then rename).
    pub fn save(&self, path: &Path) -> Result<()> {
        let text = serde_json::to_string_pretty(self)?;
        crate::fsio::write_atomic(path, text.as_bytes())
    }

    /// A short human-readable summary.
    pub fn summary(&self) -> String {
        let d = &self.deployment;
        let c = &d.config;
        let mut sizes = vec![0usize; usize::from(c.clusters)];
        for dev in &d.devices {
            sizes[usize::from(dev.cluster)] += 1;
        }
        let min = sizes.iter().min().copied().unwrap_or(0);
        let max = sizes.iter().max().copied().unwrap_or(0);
        let mut distinct: Vec<[u8; 2]> = d.devices.iter().map(|d| d.cell).collect();
        distinct.sort_unstable();
        distinct.dedup();
        format!(
            "scenario {:08x} (preset {}, seed {})\n  grid {}x{} cells of {} m, BS at the centre, {} depot(s)\n  {} devices on {} distinct cells, {} clusters of {}..={} devices (C = {})\n  {} UAVs, {} actions/UAV, observation {} features\n  clustering cost {:.0} m^2 ({:.1} m rms to centroid)",
            self.scenario_hash,
            self.generator.preset,
            self.generator.seed,
            c.grid_n,
            c.grid_n,
            c.cell_m,
            c.depots,
            c.devices,
            distinct.len(),
            c.clusters,
            min,
            max,
            c.cluster_capacity,
            c.uavs,
            c.n_actions(),
            c.obs_dim(),
            self.generator.clustering_cost_m2,
            (self.generator.clustering_cost_m2 / f64::from(c.devices)).sqrt(),
        )
    }
}

//! A trained DQN as a [`policy_core::policy::Policy`], and the scenario binding of checkpoints.
//!
//! The policy observes with [`World::observe`], runs the online network greedily (the plain
//! `f32` [`Mlp`], no autodiff) and takes the masked argmax over
//! [`ActionMask::is_legal_index`]; the shield's fallback covers the impossible case of no legal
//! maximum. Every checkpoint written by `host-trainer train` carries a [`CheckpointMeta`] with
//! the scenario hash it was trained on; [`load_policy`] refuses any other scenario.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use policy_core::policy::Policy;
use policy_core::{Action, ActionMask, Deployment, World};
use serde::{Deserialize, Serialize};

use crate::dqn::mlp::Workspace;
use crate::dqn::{load_checkpoint_with_meta, Mlp};
use policy_core::nn::masked_argmax_f32;

/// `format` of [`CheckpointMeta`].
pub const META_FORMAT: &str = "host-trainer-dqn";

/// What a host-trainer checkpoint stores beside the engine state (as JSON in its `meta`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CheckpointMeta {
    /// Always [`META_FORMAT`].
    pub format: String,
    /// Hash of the deployment trained on, 8 hex digits (as `host-trainer scenario` prints it).
    pub scenario_hash: String,
    /// Reward weight of power during training.
    pub lambda: f32,
    /// Mission length of the training episodes; `None` for paper episodes.
    pub mission_slots: Option<u32>,
    /// Where training episodes started (`depots` or `random`; checkpoints from before the
    /// setting existed trained from the depots).
    #[serde(default = "depots")]
    pub starts: String,
    /// Training wall-clock time up to this checkpoint, all sessions of the run (s).
    pub elapsed_s: f64,
    /// Best held-out score so far (`age + lambda * power`, lower is better).
    pub best_score: Option<f64>,
    /// Global slot of the best held-out evaluation.
    pub best_slot: Option<u64>,
}

fn depots() -> String {
    "depots".into()
}

/// Formats a scenario hash the way scenario files and checkpoints show it.
pub fn hash_hex(h: u32) -> String {
    format!("{h:08x}")
}

/// The checkpoint a `dqn:` path names: a file as is; a run folder's `best.ckpt`, else its
/// `latest.ckpt`.
pub fn resolve_checkpoint(path: &Path) -> Result<PathBuf> {
    if path.is_dir() {
        for name in ["best.ckpt", "latest.ckpt"] {
            let p = path.join(name);
            if p.is_file() {
                return Ok(p);
            }
        }
        bail!(
            "{} is a folder without best.ckpt or latest.ckpt (not a training run?)",
            path.display()
        );
    }
    if !path.exists() {
        bail!("no such checkpoint or run folder: {}", path.display());
    }
    Ok(path.to_path_buf())
}

/// Whether `file` starts with the model blob's magic (an f32 blob stands in for a weights-only
/// checkpoint: the shipped pretrained policies are such blobs).
fn is_blob_file(file: &Path) -> bool {
    use std::io::Read;
    let mut head = [0u8; 4];
    std::fs::File::open(file)
        .and_then(|mut f| f.read_exact(&mut head))
        .is_ok()
        && head == policy_core::blob::MAGIC
}

/// The network of an f32 model blob, checked against `dep`'s fingerprint; the meta says what
/// a blob knows (the scenario hash), the rest is unknown.
fn load_f32_blob_network(file: &Path, dep: &Deployment) -> Result<(Mlp, CheckpointMeta)> {
    let bytes =
        host_common::fsio::read_capped(file, host_common::fsio::MAX_BLOB_BYTES, "model blob")?;
    let blob = policy_core::blob::Blob::parse(&bytes)
        .map_err(|e| anyhow::anyhow!("{}: {e}", file.display()))?;
    blob.check_fingerprint(&dep.fingerprint())
        .map_err(|e| anyhow::anyhow!("{}: {e}", file.display()))?;
    let layers = crate::export::layers_of_f32_blob(&bytes).with_context(|| {
        format!(
            "{}: a DQN policy needs the float weights (an f32 blob or a checkpoint)",
            file.display()
        )
    })?;
    let net = Mlp::from_layers(&layers)
        .map_err(|e| anyhow::anyhow!("{}: bad layer shapes: {e:?}", file.display()))?;
    let meta = CheckpointMeta {
        format: META_FORMAT.into(),
        scenario_hash: hash_hex(dep.scenario_hash()),
        lambda: f32::NAN,
        mission_slots: None,
        starts: "unknown".into(),
        elapsed_s: 0.0,
        best_score: None,
        best_slot: None,
    };
    Ok((net, meta))
}

/// Reads the online network and the meta of a checkpoint, checking its scenario binding
/// against `dep`. An f32 model blob (as `export` writes beside the integer one, or a shipped
/// pretrained policy's weights) is read as a weights-only checkpoint, bound by its
/// fingerprint; an integer blob is refused (use `blob:` for it).
pub fn load_network(path: &Path, dep: &Deployment) -> Result<(Mlp, CheckpointMeta)> {
    let file = resolve_checkpoint(path)?;
    if is_blob_file(&file) {
        return load_f32_blob_network(&file, dep);
    }
    let (trainer, meta) = load_checkpoint_with_meta(&file)
        .with_context(|| format!("cannot load DQN checkpoint {}", file.display()))?;
    if meta.is_empty() {
        bail!(
            "{} has no scenario binding (not written by `host-trainer train`); refusing to evaluate it",
            file.display()
        );
    }
    let meta: CheckpointMeta = serde_json::from_str(&meta)
        .with_context(|| format!("{}: unreadable checkpoint metadata", file.display()))?;
    if meta.format != META_FORMAT {
        bail!("{}: metadata format `{}`", file.display(), meta.format);
    }
    let want = hash_hex(dep.scenario_hash());
    if meta.scenario_hash != want {
        bail!(
            "{} was trained on scenario {}, not on this scenario ({want}); evaluate it with the scenario file it was trained on",
            file.display(),
            meta.scenario_hash
        );
    }
    let net = trainer.learner().online().clone();
    let world = World::new(dep, policy_core::EpisodeMode::Paper)?;
    if net.n_inputs() != world.obs_dim() || net.n_outputs() != world.n_actions() {
        bail!(
            "{}: network {:?} does not fit observation {} / actions {}",
            file.display(),
            net.dims(),
            world.obs_dim(),
            world.n_actions()
        );
    }
    Ok((net, meta))
}

/// Greedy masked-argmax policy of a Q-network.
#[derive(Clone, Debug)]
pub struct DqnPolicy {
    net: Mlp,
    ws: Workspace,
    obs: Vec<f32>,
}

impl DqnPolicy {
    /// The greedy policy of `net` (its input width is the observation length).
    pub fn new(net: Mlp) -> Self {
        let obs = vec![0.0; net.n_inputs()];
        Self {
            net,
            ws: Workspace::default(),
            obs,
        }
    }

    /// The network.
    pub fn net(&self) -> &Mlp {
        &self.net
    }
}

impl Policy for DqnPolicy {
    fn name(&self) -> &'static str {
        "dqn"
    }

    fn decide(&mut self, world: &World, u: usize, mask: &ActionMask) -> Action {
        let n = world.observe(u, &mut self.obs);
        self.obs[n..].fill(0.0);
        let q = self.net.forward(&self.obs, 1, &mut self.ws);
        masked_argmax_f32(q, |a| mask.is_legal_index(a))
            .and_then(|a| Action::from_index(a, world.n_clusters()))
            .unwrap_or_else(|| mask.fallback())
    }
}

/// Loads a DQN policy from a run folder (its `best.ckpt`, else `latest.ckpt`) or a checkpoint
/// file; refuses a checkpoint trained on another scenario than `dep`.
pub fn load_policy(path: &Path, dep: &Deployment) -> Result<Box<dyn Policy>> {
    let (net, _) = load_network(path, dep)?;
    Ok(Box::new(DqnPolicy::new(net)))
}

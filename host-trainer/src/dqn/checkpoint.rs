//! Save and resume a [`Trainer`].
//!
//! One postcard file (written to a temporary file in the same folder, synced, then renamed over
//! the target, so a crash never leaves a half-written checkpoint) holding:
//! - the configuration (as JSON text) and the environment sizes;
//! - the counters (episodes, slots, learn steps) and epsilon (informational: it is recomputed
//!   from the slot counter);
//! - both random streams (exploration, replay sampling) at their exact positions;
//! - the learner: for the native engine both networks and the Adam moments and step count; for
//!   the burn engine burn's own records (burnpack bytes of the online module, which keep the
//!   parameter ids, and of the `ModuleOptimizer`, i.e. Adam's moments and step counts — burn
//!   0.22 can record optimizer state) plus the target weights;
//! - an opaque caller string (`meta`; host-trainer stores the scenario hash, lambda, mode and
//!   its own bookkeeping there as JSON);
//! - optionally the replay buffer (`include_replay`; up to ~46 MB at capacity 100 000 with the
//!   `paper` observation).
//!
//! Checkpoints are meant to be taken between episodes (from [`super::train::Callbacks`]). The
//! environment's state and the transitions still open at that moment are not saved: a resumed
//! run starts a new episode, seeded by the episode counter as an uninterrupted run would. With
//! the replay buffer included, resuming the native engine reproduces the uninterrupted run bit
//! for bit; without it, learning continues from an empty buffer (it restarts once the buffer
//! holds `batch_size` transitions).

use std::fs;
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::config::{ConfigError, DqnConfig};
use super::learn::{Learner, LearnerState};
use super::replay::ReplayBuffer;
use super::rng::{Rng, RngState};
use super::train::{Counters, Trainer};

const MAGIC: [u8; 8] = *b"UAV-DQN\0";
/// 3: a CRC-32 of the whole file in its last four bytes, checked before anything is decoded.
const VERSION: u32 = 3;

#[derive(Serialize, Deserialize)]
struct Header {
    magic: [u8; 8],
    version: u32,
}

#[derive(Serialize, Deserialize)]
struct CheckpointFile {
    header: Header,
    config_json: String,
    obs_dim: usize,
    n_actions: usize,
    n_agents: usize,
    counters: Counters,
    epsilon: f32,
    rng_act: RngState,
    rng_replay: RngState,
    learner: LearnerState,
    meta: String,
    replay: Option<ReplayBuffer>,
}

/// Why a checkpoint could not be written or read.
#[derive(Debug)]
pub enum CheckpointError {
    /// File system error.
    Io(std::io::Error),
    /// Serialisation failed (postcard or a burn record).
    Encode(String),
    /// The file is not a complete checkpoint of this format.
    Decode(String),
    /// The file does not start with the checkpoint magic.
    BadMagic,
    /// Written by another format version.
    UnsupportedVersion(u32),
    /// The stored configuration is invalid.
    Config(ConfigError),
    /// Networks, Adam state or replay buffer do not match the stored sizes.
    Mismatch,
    /// The file's CRC-32 does not match its contents (damaged or truncated).
    Corrupt,
    /// A weight, Adam moment or replay entry is NaN or infinite.
    NonFinite(&'static str),
    /// The file could not be written.
    Write(String),
}

impl core::fmt::Display for CheckpointError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Io(e) => write!(f, "checkpoint i/o: {e}"),
            Self::Encode(e) => write!(f, "checkpoint encoding: {e}"),
            Self::Decode(e) => write!(f, "checkpoint decoding: {e}"),
            Self::BadMagic => f.write_str("not a DQN checkpoint (bad magic)"),
            Self::UnsupportedVersion(v) => write!(f, "unsupported checkpoint version {v}"),
            Self::Config(e) => write!(f, "checkpoint configuration: {e}"),
            Self::Mismatch => f.write_str("checkpoint contents do not match its sizes"),
            Self::Corrupt => f.write_str(
                "checkpoint is damaged or truncated (its CRC-32 does not match its contents)",
            ),
            Self::NonFinite(what) => write!(f, "checkpoint holds non-finite values in {what}"),
            Self::Write(e) => write!(f, "checkpoint: {e}"),
        }
    }
}

impl std::error::Error for CheckpointError {}

impl From<std::io::Error> for CheckpointError {
    fn from(e: std::io::Error) -> Self {
        Self::Io(e)
    }
}

/// Writes `trainer` to `path` atomically (temporary file + rename), with an empty `meta`.
pub fn save_checkpoint(
    trainer: &Trainer,
    path: &Path,
    include_replay: bool,
) -> Result<(), CheckpointError> {
    save_checkpoint_with_meta(trainer, path, include_replay, "")
}

/// Reads a checkpoint written by [`save_checkpoint`] and rebuilds the trainer.
pub fn load_checkpoint(path: &Path) -> Result<Trainer, CheckpointError> {
    load_checkpoint_with_meta(path).map(|(t, _)| t)
}

/// Writes `trainer` and the caller's `meta` string to `path` atomically.
pub fn save_checkpoint_with_meta(
    trainer: &Trainer,
    path: &Path,
    include_replay: bool,
    meta: &str,
) -> Result<(), CheckpointError> {
    let file = CheckpointFile {
        header: Header {
            magic: MAGIC,
            version: VERSION,
        },
        config_json: serde_json::to_string(&trainer.cfg)
            .map_err(|e| CheckpointError::Encode(e.to_string()))?,
        obs_dim: trainer.obs_dim,
        n_actions: trainer.n_actions,
        n_agents: trainer.n_agents,
        counters: trainer.counters,
        epsilon: trainer.epsilon(),
        rng_act: trainer.rng_act.state(),
        rng_replay: trainer.rng_replay.state(),
        learner: trainer
            .learner
            .state()
            .map_err(|e| CheckpointError::Encode(e.to_string()))?,
        meta: meta.to_string(),
        replay: include_replay.then(|| trainer.replay.clone()),
    };
    let mut bytes =
        postcard::to_stdvec(&file).map_err(|e| CheckpointError::Encode(e.to_string()))?;
    let crc = policy_core::blob::crc32(&bytes);
    bytes.extend_from_slice(&crc.to_le_bytes());
    host_common::fsio::write_atomic(path, &bytes)
        .map_err(|e| CheckpointError::Write(format!("{e:#}")))
}

/// Reads a checkpoint and rebuilds the trainer; also returns the stored `meta` string.
pub fn load_checkpoint_with_meta(path: &Path) -> Result<(Trainer, String), CheckpointError> {
    let bytes = read_capped(path)?;
    let body = bytes.len().checked_sub(4).ok_or(CheckpointError::Corrupt)?;
    let (bytes, crc) = bytes.split_at(body);
    if policy_core::blob::crc32(bytes).to_le_bytes() != crc {
        return Err(CheckpointError::Corrupt);
    }
    let file: CheckpointFile =
        postcard::from_bytes(bytes).map_err(|e| CheckpointError::Decode(e.to_string()))?;
    check_finite(&file)?;
    let cfg: DqnConfig = serde_json::from_str(&file.config_json)
        .map_err(|e| CheckpointError::Decode(e.to_string()))?;
    cfg.validate().map_err(CheckpointError::Config)?;
    let (obs_dim, n_actions, n_agents) = (file.obs_dim, file.n_actions, file.n_agents);
    let dims = cfg.layer_dims(obs_dim, n_actions);
    let learner =
        Learner::from_state(file.learner, &cfg, &dims).map_err(|_| CheckpointError::Mismatch)?;
    let replay = match file.replay {
        Some(r) => {
            r.check(cfg.buffer_size, obs_dim, n_actions)
                .map_err(|_| CheckpointError::Mismatch)?;
            r
        }
        None => ReplayBuffer::new(cfg.buffer_size, obs_dim, n_actions),
    };
    let trainer = Trainer::assemble(
        cfg,
        obs_dim,
        n_actions,
        n_agents,
        learner,
        replay,
        Rng::from_state(&file.rng_act),
        Rng::from_state(&file.rng_replay),
        file.counters,
    );
    Ok((trainer, file.meta))
}

/// The largest checkpoint read: a replay buffer of 10^7 paper-size transitions is about 5 GB;
/// anything larger is not a checkpoint of this format (and is not read into memory).
pub const MAX_CHECKPOINT_BYTES: u64 = 8 << 30;

fn read_capped(path: &Path) -> Result<Vec<u8>, CheckpointError> {
    use std::io::Read;
    let mut f = fs::File::open(path)?;
    // The header first: a file that is not a checkpoint of this version (say `/dev/zero`) is
    // refused before anything large is read.
    let mut head = Vec::new();
    (&mut f).take(16).read_to_end(&mut head)?;
    let (header, _) =
        postcard::take_from_bytes::<Header>(&head).map_err(|_| CheckpointError::BadMagic)?;
    if header.magic != MAGIC {
        return Err(CheckpointError::BadMagic);
    }
    if header.version != VERSION {
        return Err(CheckpointError::UnsupportedVersion(header.version));
    }
    let mut bytes = head;
    f.take(MAX_CHECKPOINT_BYTES + 1).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > MAX_CHECKPOINT_BYTES {
        return Err(CheckpointError::Decode(format!(
            "larger than {MAX_CHECKPOINT_BYTES} bytes"
        )));
    }
    Ok(bytes)
}

/// Refuses NaN or infinite weights, Adam moments or replay entries (a diverged or poisoned
/// file would otherwise evaluate and resume with exit 0).
fn check_finite(file: &CheckpointFile) -> Result<(), CheckpointError> {
    let finite = |v: &[f32]| v.iter().all(|x| x.is_finite());
    match &file.learner {
        LearnerState::Native {
            online,
            target,
            adam,
        }
        | LearnerState::NativeHead {
            online,
            target,
            adam,
            ..
        } => {
            if !finite(online.params()) || !finite(target.params()) {
                return Err(CheckpointError::NonFinite("the networks"));
            }
            if !finite(&adam.m) || !finite(&adam.v) {
                return Err(CheckpointError::NonFinite("the Adam moments"));
            }
            if let LearnerState::NativeHead { head, .. } = &file.learner {
                if !head.is_finite() {
                    return Err(CheckpointError::NonFinite("the output head"));
                }
            }
        }
        LearnerState::Burn(b) => {
            if !b.target.iter().all(|(w, bias)| finite(w) && finite(bias)) {
                return Err(CheckpointError::NonFinite("the target network"));
            }
        }
    }
    if let Some(r) = &file.replay {
        if !r.is_finite() {
            return Err(CheckpointError::NonFinite("the replay buffer"));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dqn::config::{Engine, QHead, TargetUpdate};
    use crate::dqn::toy::{ToyEnv, ToySpec};
    use crate::dqn::train::{train, Budget, NoCallbacks};
    use std::path::PathBuf;

    fn cfg(engine: Engine) -> DqnConfig {
        DqnConfig {
            seed: 21,
            engine,
            hidden: vec![24, 24],
            buffer_size: 3_000,
            batch_size: 16,
            learning_starts: 40,
            exploration_slots: 500,
            target_update: TargetUpdate::Hard { period: 30 },
            ..DqnConfig::default()
        }
    }

    fn spec() -> ToySpec {
        ToySpec {
            episode_len: (20, 35),
            charging: Some((12, 2)),
            ..ToySpec::paper()
        }
    }

    fn tmp(name: &str) -> PathBuf {
        std::env::temp_dir().join(format!("dqn-ckpt-{}-{name}", std::process::id()))
    }

    #[test]
    fn resume_with_replay_reproduces_the_uninterrupted_run() {
        for head in [QHead::Plain, QHead::Dueling, QHead::Factored] {
            resume_reproduces(head);
        }
    }

    fn resume_reproduces(head: QHead) {
        let cfg = |engine| DqnConfig {
            head,
            ..cfg(engine)
        };
        let mut env = ToyEnv::new(spec());
        let straight = train(
            &mut env,
            cfg(Engine::Native),
            Budget::episodes(6),
            &mut NoCallbacks,
        )
        .unwrap();

        let mut env = ToyEnv::new(spec());
        let first = train(
            &mut env,
            cfg(Engine::Native),
            Budget::episodes(3),
            &mut NoCallbacks,
        )
        .unwrap();
        let path = tmp(&format!("native-{head:?}"));
        save_checkpoint(&first, &path, true).unwrap();
        let mut resumed = load_checkpoint(&path).unwrap();
        assert_eq!(resumed.counters(), first.counters());
        assert_eq!(resumed.epsilon(), first.epsilon());
        resumed
            .run(&mut env, Budget::episodes(3), &mut NoCallbacks)
            .unwrap();
        assert_eq!(resumed.counters(), straight.counters());
        assert_eq!(
            resumed.learner().online().params(),
            straight.learner().online().params()
        );
        assert_eq!(
            resumed.learner().target_layers(),
            straight.learner().target_layers()
        );
        fs::remove_file(&path).unwrap();
        // The state names its head; another one is refused, not silently started afresh.
        let state = first.learner().state().unwrap();
        let other = if head == QHead::Plain {
            QHead::Dueling
        } else {
            QHead::Plain
        };
        let dims = first.learner().online().dims().to_vec();
        let wrong = DqnConfig {
            head: other,
            ..cfg(Engine::Native)
        };
        let e = crate::dqn::learn::Learner::from_state(state, &wrong, &dims)
            .err()
            .expect("a different head is refused");
        assert!(e.to_string().contains("head"), "{e}");
    }

    #[test]
    #[cfg(feature = "burn")]
    fn burn_engine_restores_module_and_adam_state() {
        let mut env = ToyEnv::new(spec());
        let mut a = train(
            &mut env,
            cfg(Engine::Burn),
            Budget::episodes(3),
            &mut NoCallbacks,
        )
        .unwrap();
        let path = tmp("burn");
        save_checkpoint(&a, &path, true).unwrap();
        let mut b = load_checkpoint(&path).unwrap();
        assert_eq!(b.learner().online().params(), a.learner().online().params());
        // Continue both: identical updates need identical Adam moments and step counts.
        a.run(&mut env.clone(), Budget::episodes(1), &mut NoCallbacks)
            .unwrap();
        b.run(&mut env, Budget::episodes(1), &mut NoCallbacks)
            .unwrap();
        assert_eq!(b.learner().online().params(), a.learner().online().params());
        fs::remove_file(&path).unwrap();
    }

    #[test]
    fn without_replay_the_buffer_starts_empty() {
        let mut env = ToyEnv::new(spec());
        let t = train(
            &mut env,
            cfg(Engine::Native),
            Budget::episodes(2),
            &mut NoCallbacks,
        )
        .unwrap();
        let path = tmp("noreplay");
        save_checkpoint_with_meta(&t, &path, false, r#"{"scenario_hash":"1234abcd"}"#).unwrap();
        let (r, meta) = load_checkpoint_with_meta(&path).unwrap();
        assert_eq!(meta, r#"{"scenario_hash":"1234abcd"}"#);
        assert!(r.replay().is_empty());
        assert_eq!(r.learner().online().params(), t.learner().online().params());
        fs::remove_file(&path).unwrap();
    }

    #[test]
    fn bad_files_are_named_errors() {
        let path = tmp("bad");
        fs::write(&path, b"definitely not a checkpoint").unwrap();
        assert!(matches!(
            load_checkpoint(&path),
            Err(CheckpointError::BadMagic)
        ));
        let mut env = ToyEnv::new(spec());
        let t = train(
            &mut env,
            cfg(Engine::Native),
            Budget::slots(10),
            &mut NoCallbacks,
        )
        .unwrap();
        save_checkpoint(&t, &path, false).unwrap();
        let bytes = fs::read(&path).unwrap();
        fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
        assert!(matches!(
            load_checkpoint(&path),
            Err(CheckpointError::Corrupt)
        ));
        fs::remove_file(&path).unwrap();
        assert!(matches!(
            load_checkpoint(&path),
            Err(CheckpointError::Io(_))
        ));
    }

    /// Rewrites a saved checkpoint after `edit` (with a valid CRC), as a damaged or poisoned
    /// file that still frames correctly.
    fn rewrite(path: &Path, edit: impl FnOnce(&mut CheckpointFile)) {
        let bytes = std::fs::read(path).unwrap();
        let mut file: CheckpointFile = postcard::from_bytes(&bytes[..bytes.len() - 4]).unwrap();
        edit(&mut file);
        let mut out = postcard::to_stdvec(&file).unwrap();
        let crc = policy_core::blob::crc32(&out);
        out.extend_from_slice(&crc.to_le_bytes());
        std::fs::write(path, out).unwrap();
    }

    #[test]
    fn damaged_truncated_and_non_finite_checkpoints_are_refused_by_name() {
        let mut env = ToyEnv::new(spec());
        let t = train(
            &mut env,
            cfg(Engine::Native),
            Budget::episodes(3),
            &mut NoCallbacks,
        )
        .unwrap();
        let path = tmp("damaged");
        save_checkpoint(&t, &path, true).unwrap();
        let good = std::fs::read(&path).unwrap();
        assert!(load_checkpoint(&path).is_ok());
        // One flipped bit anywhere after the header: the CRC catches it.
        for at in [20, good.len() / 2, good.len() - 1] {
            let mut bad = good.clone();
            bad[at] ^= 0x10;
            std::fs::write(&path, &bad).unwrap();
            let e = load_checkpoint(&path).err().unwrap();
            assert!(matches!(e, CheckpointError::Corrupt), "byte {at}: {e}");
        }
        // An endless input is refused from its first bytes, not read into memory.
        #[cfg(target_os = "linux")]
        assert!(matches!(
            load_checkpoint(Path::new("/dev/zero")).err().unwrap(),
            CheckpointError::BadMagic
        ));
        // Truncated.
        std::fs::write(&path, &good[..good.len() / 3]).unwrap();
        assert!(matches!(
            load_checkpoint(&path).err().unwrap(),
            CheckpointError::Corrupt
        ));
        // NaN weights, and a poisoned replay buffer, behind a valid CRC.
        std::fs::write(&path, &good).unwrap();
        rewrite(&path, |f| {
            if let LearnerState::Native { online, .. } = &mut f.learner {
                online.params_mut()[0] = f32::NAN;
            }
        });
        let e = load_checkpoint(&path).err().unwrap();
        assert!(
            e.to_string().contains("non-finite values in the networks"),
            "{e}"
        );
        std::fs::write(&path, &good).unwrap();
        rewrite(&path, |f| {
            if let Some(r) = &mut f.replay {
                r.poison_for_test();
            }
        });
        let e = load_checkpoint(&path).err().unwrap();
        assert!(e.to_string().contains("replay buffer"), "{e}");
        std::fs::remove_file(&path).ok();
    }
}

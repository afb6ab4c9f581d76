//! DQN trainer for the multi-UAV path-planning problem (paper §III-C, Alg. 1; docs/DESIGN.md §5).
//!
//! One Q-network shared by all agents (parameter sharing, ego-centric observations), a replay
//! buffer of per-agent transitions, a target network, linear epsilon decay and masked actions:
//! the shield's legal mask applies both when acting and inside the Double-DQN target.
//!
//! Layers, top to bottom:
//! - [`train`]: the loop (CleanRL `dqn.py` shape), callbacks and per-episode metrics;
//! - [`config`]: hyperparameters; [`checkpoint`]: save and resume;
//! - [`learn`]: the learner behind one interface — shared TD targets and loss
//!   ([`learn::target`]), the native engine (hand-written `f32` backprop and Adam on `gemm`,
//!   the fast default) and the burn engine (autodiff, the reference it is tested against;
//!   cargo feature `burn`), which do not import each other;
//! - [`replay`]: ring buffer and lazy completion of per-agent transitions;
//! - [`mlp`] (plain `f32` network that acts; `learn::qnet` is the same network as a burn
//!   `Module`), [`linalg`] (checked `gemm` wrapper), [`rng`] (seeded streams);
//! - [`env`]: the environment trait; [`world_env`]: `policy_core::World` behind it (paper and
//!   mission episodes); a toy stand-in with the real sizes for the unit tests (`cfg(test)`).

pub mod checkpoint;
pub mod config;
pub mod env;
pub mod learn;
pub mod linalg;
pub mod mlp;
pub mod replay;
pub mod rng;
#[cfg(test)]
pub(crate) mod toy;
pub mod train;
pub mod world_env;

pub use checkpoint::{
    load_checkpoint, load_checkpoint_with_meta, save_checkpoint, save_checkpoint_with_meta,
    CheckpointError,
};
pub use config::{ComputeDevice, ConfigError, DqnConfig, Engine, QHead, TargetUpdate, WeightInit};
pub use env::MultiAgentEnv;
#[cfg(feature = "burn")]
pub use learn::qnet::QNet;
pub use mlp::{Mlp, PlainLayers};
pub use train::{train, Budget, Callbacks, Control, EpisodeMetrics, Trainer};
pub use world_env::WorldEnv;

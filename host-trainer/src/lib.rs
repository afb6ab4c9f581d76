//! # host-trainer
//!
//! The host side of the project (std): scenario generation with size-constrained k-means
//! ([`cluster`], [`scenario`]), evaluation of policies against the paper's baselines
//! ([`eval`]), DQN training ([`dqn`]: the engine — replay, Double-DQN learner, checkpoints —
//! and [`dqn::WorldEnv`], the world behind it; [`training`]: run folders, metrics, held-out
//! evaluation, resume), loading of trained policies ([`dqn_policy`]), λ/U/K sweeps
//! ([`sweep`]) and the one-command reproduction of the paper ([`reproduce`]). Scenario files,
//! atomic writes, the result type and the figures are `host-common`'s. The `host-trainer` binary is the command-line front end; every physical
//! quantity comes from `policy-core`.
#![deny(unsafe_code)]

pub mod cluster;
pub mod dqn;
pub mod dqn_policy;
pub mod eval;
pub mod experiment;
pub mod export;
pub mod quant;
pub mod reproduce;
pub mod rollout;
pub mod rows;
pub mod scenario;
pub mod slurm;
pub mod sweep;
pub mod training;

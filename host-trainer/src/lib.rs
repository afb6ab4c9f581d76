//! # host-trainer
//!
//! The host side of the project (std): scenario generation with size-constrained k-means
//! ([`cluster`], [`scenario`]), evaluation of policies against the paper's baselines
//! ([`eval`]), and loading of trained policies ([`dqn_policy`]). The `host-trainer` binary is
//! the command-line front end; every physical quantity comes from `policy-core`.
#![deny(unsafe_code)]

pub mod cluster;
pub mod dqn_policy;
pub mod eval;
pub mod scenario;
pub mod util;

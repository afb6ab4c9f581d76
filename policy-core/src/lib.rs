//! # policy-core
//!
//! The `no_std`, allocation-free, panic-free core of a reference implementation of Eldeeb et
//! al., "Multi-UAV Path Learning for Age and Power Optimization in IoT with UAV Battery
//! Recharge" (IEEE TVT 2023): `U` UAVs fly over a grid of IoT devices grouped in clusters,
//! choosing each slot where to fly and which cluster's uplink to relay to the base station, to
//! keep the Age of Information low at little device transmit power, without ever stranding a
//! UAV with an empty battery.
//!
//! The trainer, the evaluator, the firmware simulator and the MCU image all step this one
//! model. Layers, in the order data flows (each module imports only modules above it; `world`
//! builds on `shield`, and `obs` and the policies build on `world`):
//!
//! - [`config`]: sizes, Table I constants, presets, checks (every bad value a named error);
//! - [`grid`]: cell centres, depots, distances;
//! - [`physics`]: eqs. (1)–(8) in f32 with `libm` (host and Cortex-M compute the same bits),
//!   and the validation of a configuration's derived battery costs;
//! - [`deployment`]: devices, clusters and centroids, as the BS computed them;
//! - [`world`]: the slot transition, AoI, reward, paper and mission episodes;
//! - [`shield`]: actions and the safety rule and mask that keep every UAV able to reach a depot;
//! - [`obs`]: the ego-centric observation of one UAV;
//! - [`nn`]: f32 reference and integer-only int8 Q-network inference, masked argmax;
//! - [`blob`]: the versioned, CRC-checked, zero-copy model-blob format;
//! - [`policy`]: RW, GA, NN and Tour baselines, the Q-network policy, the slot runner;
//! - [`wire`]: MAVLink v2 frames (checked views, encoder, resynchronising decoder);
//! - [`metrics`]: ergodic age and power, reward, energy per update.
//!
//! Capacities are compile-time constants: [`MAX_UAVS`], [`MAX_CLUSTERS`], [`MAX_DEVICES`],
//! [`MAX_GRID`], [`nn::MAX_WIDTH`]; a firmware lowers `MAX_CLUSTERS`, `MAX_DEVICES` and
//! `MAX_WIDTH` (less RAM) through environment variables read by `build.rs`. MSRV: see `rust-version` in `Cargo.toml`.
#![cfg_attr(not(test), no_std)]
#![deny(unsafe_code)]
#![deny(missing_docs)]

// Only for run-time CPU feature detection (the AVX2 int8 kernel); nothing else uses std.
#[cfg(all(feature = "std", not(test)))]
extern crate std;

pub mod blob;
pub mod config;
pub mod deployment;
pub mod fleet;
pub mod grid;
pub mod metrics;
pub mod nn;
pub mod obs;
pub mod physics;
pub mod policy;
pub mod rng;
pub mod shield;
pub mod wire;
pub mod world;

/// Compile-time capacities from the build environment (see `build.rs`).
mod capacity {
    include!(concat!(env!("OUT_DIR"), "/capacity.rs"));
}

/// Most UAVs in a scenario.
pub const MAX_UAVS: usize = 8;
/// Most clusters `L`: 64 unless the build sets `POLICY_CORE_MAX_CLUSTERS` (1..=64; cluster
/// claims are a 64-bit set).
pub const MAX_CLUSTERS: usize = capacity::CLUSTERS;
/// Most IoT devices `K`: 256 unless the build sets `POLICY_CORE_MAX_DEVICES`.
pub const MAX_DEVICES: usize = capacity::DEVICES;
/// Largest grid side `N` in cells.
pub const MAX_GRID: u8 = 64;
/// Most actions per UAV, `5 (MAX_CLUSTERS + 1)`.
pub const MAX_ACTIONS: usize = 5 * (MAX_CLUSTERS + 1);
/// Longest observation, `4 + 3 (MAX_UAVS - 1) + 2 MAX_CLUSTERS`.
pub const MAX_OBS: usize = config::obs_dim(MAX_UAVS, MAX_CLUSTERS);

pub use config::{ConfigError, Preset, ScenarioConfig};
pub use deployment::{Deployment, Device};
pub use metrics::Metrics;
pub use shield::{Action, ActionMask, Move};
pub use world::{EpisodeMode, SlotReport, Starts, World};

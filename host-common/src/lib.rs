//! # host-common
//!
//! What the std host tools (`host-trainer`, `firmware-sim`) share, so that neither depends on
//! the other: the scenario file ([`scenario`]), atomic file writes and capped reads ([`fsio`]), the
//! command-line parsing with one-line usage errors ([`cli`]), the figures of
//! one policy's evaluation ([`result`]) with its confidence intervals ([`stats`]), the seed streams
//! of training, validation and test episodes ([`seeds`]) and the PNG figures ([`plot`]). Every physical quantity
//! comes from `policy-core`.
#![deny(unsafe_code)]

pub mod cli;
pub mod fsio;
pub mod plot;
pub mod result;
pub mod scenario;
pub mod seeds;
pub mod stats;

//! # firmware-sim
//!
//! The flight-controller loop of the project's UAVs, run on the host: every UAV of a
//! scenario flies a recharge mission on `policy-core`'s world model, decides with a baseline
//! policy through the safety shield, and reports and commands over real MAVLink v2 frames
//! (docs/DESIGN.md §7). The frames go to a file and, optionally, to a ground station over UDP;
//! `firmware-sim replay` reads them back, rebuilds the trajectories, checks them against the
//! scenario and draws them.
//!
//! Layers:
//!
//! - [`fc`] (`no_std`, no heap): the slot loop ([`fc::FlightController`], [`fc::run_mission`]),
//!   the frame sink ([`fc::FrameSink`], any `FnMut(&[u8])`) and the mission summary;
//! - [`baseline`] (`no_std`): the baselines RW, GA, NN and Tour behind one enum;
//! - [`remote`] (`no_std`): the flight controller of one UAV behind the wire
//!   ([`remote::UavController`]): MAVLink bytes in, its decision out as MAVLink bytes, from a
//!   fleet view built from decoded telemetry only (`policy_core::fleet`);
//! - [`plant`] (host): split missions (`run --split`): the world, the autopilots and the base
//!   station here, one [`remote::UavController`] per UAV behind an in-memory link with
//!   injectable faults, every command checked before it is applied;
//! - [`mission`] (host): a mission from a scenario file, exactly as `host-trainer eval`
//!   runs episode 0, the frame file and UDP sinks, the summary JSON;
//! - [`replay`] (host): frames back to trajectories, grants, take-offs and landings, and the
//!   consistency checks; [`plot`] (host): the PNG; [`jsonl`] (host): frames as JSON lines
//!   in pymavlink's field names (for the referee test and `replay --jsonl`).
//!
//! With `default-features = false` (no `host` feature) the crate is `#![no_std]` and holds
//! only [`fc`], [`remote`] and [`baseline`], for an MCU image. The ground-station frames
//! (`FlightController::with_ground_station`) are the feature `ground-station`, part of `host`:
//! an MCU image that wants them enables it, one that does not saves about 800 bytes of flash.
//!
//! ## The loop
//!
//! A mission is `World::new(deployment, EpisodeMode::Mission { slots })`, `set_lambda`,
//! then [`fc::start_mission`] with the mission's test-stream seed (world reset, then policy reset),
//! then [`fc::run_mission`], which calls [`fc::FlightController::slot`] until the world is
//! done. Each slot has four phases, UAVs in index order within each:
//!
//! 1. **telemetry**: `HEARTBEAT` of every UAV (state at the slot start); with a ground
//!    station ([`fc::GeoOrigin`], `run --origin`) its `HOME_POSITION` in slot 0 and every
//!    15 slots; in slot 0 also the mission-start `NAV_TAKEOFF`;
//! 2. **decision**: for each UAV that decides (not charging): the policy reads the world —
//!    own cell and battery, the BS broadcast of cluster ages and of the clusters that earlier
//!    UAVs claimed this slot — and proposes an action; the shield (`World::mask`,
//!    `ActionMask::shield`) replaces an illegal one; `World::act` commands it. A move sends
//!    `SET_POSITION_TARGET_LOCAL_NED`, a schedule the uplink grant;
//! 3. **close**: `World::end_slot` (ages, reward, homing, landing, recharge); the report is
//!    recorded into `policy_core::Metrics` exactly as `policy_core::policy::run_episode`
//!    does, so the summary equals `host-trainer eval --episodes 1` to the last bit;
//! 4. **events and battery**: `NAV_RETURN_TO_LAUNCH`, `NAV_LAND`, `COMPONENT_ARM_DISARM` and
//!    `NAV_TAKEOFF` for the UAVs that started homing, landed, or took off after recharging
//!    (armed first: it stood disarmed on the depot); then `BATTERY_STATUS` of
//!    every UAV (state after the slot), and with a ground station its
//!    `GLOBAL_POSITION_INT`.
//!
//! The loop never allocates: state lives in fixed arrays, each frame is encoded into one
//! [`fc::FRAME_BUF_LEN`]-byte buffer and handed to the sink (a test with a counting global
//! allocator checks zero allocations per slot).
//!
//! ## Message mapping
//!
//! UAV `u` is MAVLink system `u + 1`. Its autopilot, component 1 (`MAV_COMP_ID_AUTOPILOT1`),
//! sends the heartbeat and the telemetry; the companion computer that runs the policy,
//! component 191 (`MAV_COMP_ID_ONBOARD_COMPUTER`), sends the commands (`COMMAND_LONG`,
//! `SET_POSITION_TARGET_LOCAL_NED`), addressed to the autopilot. Each component numbers its
//! own frames.
//! `tau = d_g / v` (4 s with Table I).
//!
//! | when | message | fields |
//! |---|---|---|
//! | every slot, every UAV | `HEARTBEAT` | `type` QUADROTOR, `autopilot` GENERIC; flying: `system_status` ACTIVE, `base_mode` armed + guided + auto (140); flying home: CRITICAL, 140; charging: STANDBY, guided + auto (12) |
//! | each recharge's end (`took_off`), before the take-off | `COMMAND_LONG` `MAV_CMD_COMPONENT_ARM_DISARM` (400) | `param1` 1 (arm), the others 0; counted as `other_command` |
//! | slot 0, and each recharge's end (`took_off`) | `COMMAND_LONG` `MAV_CMD_NAV_TAKEOFF` (22) | `param7` = `h_u` (m), `param4..6` NaN (keep heading and position) |
//! | a UAV starts homing (`started_homing`) | `COMMAND_LONG` `MAV_CMD_NAV_RETURN_TO_LAUNCH` (20) | all params 0 |
//! | a UAV lands (`landed`) | `COMMAND_LONG` `MAV_CMD_NAV_LAND` (21) | `param4..6` NaN, `param7` 0 |
//! | each cell move (not for hovering) | `SET_POSITION_TARGET_LOCAL_NED` (84) | `MAV_FRAME_LOCAL_NED`, origin at the BS; `x` (north) = grid-y metres, `y` (east) = grid-x metres of the new cell's centre (`policy_core::grid::cell_offset_m`), `z` = `-h_u`; `type_mask` position only (3576); `time_boot_ms` = slot × tau |
//! | each uplink grant | `COMMAND_LONG` `MAV_CMD_USER_1` (31010) | `param1` = cluster id (exact in `f32`) |
//! | every slot, every UAV | `BATTERY_STATUS` (147) | see below |
//! | with `--origin`: slot 0 and every 15 slots, every UAV | `HOME_POSITION` | the depot it calls home (the nearest at the start, then the one it last landed on): `latitude`, `longitude` (degE7) and `altitude` (mm above mean sea level) of the cell centre, `x` north / `y` east (m from the BS), `z` 0, `q` identity |
//! | with `--origin`: every slot, every UAV | `GLOBAL_POSITION_INT` | after the slot: the cell centre's `lat`, `lon`; `relative_alt` `h_u` in the air, 0 on a depot; `alt` = origin altitude + `relative_alt` (mm); `vx`/`vy` the move's velocity (cm/s, north/east), `vz` 0, `hdg` unknown; `time_boot_ms` = (slot + 1) × `tau` |
//!
//! `BATTERY_STATUS` after the slot: `id` 0, `battery_function` ALL, `battery_type` UNKNOWN;
//! `battery_remaining` = `floor(100 e_u / e_max)` percent of the battery quanta;
//! `energy_consumed` = physical UAV energy (propulsion `P(v) tau`, plus relay `E_u` when
//! scheduling; `policy_core::physics::slot_energy_j`) since the last take-off, in hJ, rounded;
//! `time_remaining` = how long the battery lasts hovering (the dearest flight mode),
//! `floor(e_u / ceil(e_F(0))) tau` in s, at least 1 s while `e_u > 0` (0 is MAVLink's "not
//! provided": with the battery disabled, and for an empty battery);
//! `charge_state` CHARGING on the depot, CRITICAL while flying home, LOW while the margin
//! `beta` is below twice the recharge threshold, else OK. Voltages, currents, temperature,
//! `current_consumed` and `mode` keep their "unknown" values: the model has no electrics.
//!
//! The mission ends in the air after its last slot (no final landing is sent), so the number
//! of `NAV_LAND` frames of a UAV equals its recharges.
//!
//! MSRV: see `rust-version` in `Cargo.toml`.
#![cfg_attr(not(feature = "host"), no_std)]
#![deny(unsafe_code)]
#![deny(missing_docs)]

pub mod baseline;
pub mod fc;
pub mod remote;

#[cfg(feature = "host")]
pub mod jsonl;
#[cfg(feature = "host")]
pub mod mission;
#[cfg(feature = "host")]
pub mod plant;
#[cfg(feature = "host")]
pub mod plot;
#[cfg(feature = "host")]
pub mod replay;

pub use baseline::{Baseline, BaselineKind};
pub use fc::{
    run_mission, start_mission, FlightController, FrameCounts, FrameKind, FrameSink, MissionSummary,
};

//! # uav-fc-mcu
//!
//! The flashing-ready Cortex-M4F image of the flight-controller loop (STM32F405, run under
//! QEMU's `netduinoplus2`): a full recharge mission of the embedded deployment on
//! `policy-core`, flown by `firmware_sim::fc` — the same `no_std` loop the host simulator
//! runs, so host and MCU send the same MAVLink v2 frames byte for byte.
//!
//! Layers:
//!
//! - [`deployment`]: the postcard-encoded deployment in flash (`include_bytes!`, encoded on
//!   the host by `build.rs` from a `host-trainer scenario` JSON), decoded with
//!   `postcard::from_bytes`;
//! - [`args`]: the mission settings from the semihosting command line;
//! - [`policy`]: the policy (baselines today; the seam for the int8 Q-network), with the
//!   decision markers;
//! - [`report`]: the frame digest and the decision trace;
//! - [`stack`], [`markers`]: stack high-water mark by painting, instruction-count markers;
//! - [`fmt`], [`host`]: the logging shim (text or `defmt`, with the image's own panic-free
//!   defmt logger) and the semihosting calls;
//! - [`panic`]: panic-never in release builds (a reachable panic fails the link).
//!
//! ## The loop
//!
//! Exactly `firmware_sim::mission::simulate`: `World::new(dep, Mission { slots })`,
//! `set_lambda`, the baseline built by `Baseline::new(kind, lambda, seed)`,
//! `fc::start_mission(.., derive_seed(seed, 0))`, then `FlightController::slot_logged`
//! until the world is done. Each slot: HEARTBEAT per UAV; UAVs in index order decide through
//! the shield (`World::mask` → policy → `ActionMask::shield` → `World::act`), sending
//! SET_POSITION_TARGET_LOCAL_NED per move and the MAV_CMD_USER_1 grant (param1 = cluster)
//! per schedule; `World::end_slot`; COMMAND_LONG RTL / land / take-off on the slot's
//! events; BATTERY_STATUS per UAV. UAV `u` is MAVLink system `u + 1`.
//!
//! ## Report (semihosting stdout), then exit status 0 (1 on any error)
//!
//! ```text
//! MISSION policy=tour slots=2000 seed=1 lambda=25 scenario=29da4577 uavs=2 clusters=25
//! D <slot> <uav> <action index>          one per decision (trace=1, the default)
//! FRAMES count=<n> bytes=<n> fnv1a=<hex>  FNV-1a 32 over all frame bytes in send order
//! ...
//! END ok
//! ```
//!
//! Floats are printed as their IEEE bits in hex, so the host can compare them exactly.
//! MSRV: see `rust-version` in `Cargo.toml`.
#![no_std]
#![no_main]
#![deny(unsafe_code)]
#![deny(missing_docs)]

mod fmt;

mod args;
#[cfg(feature = "defmt")]
mod defmt_logger;
mod deployment;
mod host;
mod markers;
mod panic;
mod policy;
mod report;
mod stack;

use cortex_m_rt::entry;
use firmware_sim::fc::{self, FlightController};
use policy_core::rng::derive_seed;
use policy_core::{EpisodeMode, World};

use crate::args::Settings;
use crate::fmt::report;
use crate::policy::FleetPolicy;
use crate::report::{FrameDigest, Trace};

#[entry]
fn main() -> ! {
    let ok = run();
    host::exit(ok)
}

/// The whole mission and its report; false on any error.
fn run() -> bool {
    let mut line = [0u8; 256];
    let settings = match host::cmdline(&mut line) {
        Some(cmd) => Settings::parse(cmd),
        None => Ok(Settings::DEFAULT),
    };
    let s = match settings {
        Ok(s) => s,
        Err(e) => {
            report!("ERROR arguments: {}", e.as_str());
            return false;
        }
    };

    let dep = match deployment::decode() {
        Ok(d) => d,
        Err(e) => {
            report!("ERROR deployment: {}", e);
            return false;
        }
    };
    let mut world = match World::new(&dep, EpisodeMode::Mission { slots: s.slots }) {
        Ok(w) => w,
        Err(_) => {
            report!("ERROR deployment: invalid configuration");
            return false;
        }
    };
    let lambda = s.lambda as f32;
    world.set_lambda(lambda);
    let mut policy = FleetPolicy::baseline(s.policy, lambda, s.seed);
    report!(
        "MISSION policy={} slots={} seed={} lambda={} scenario={:x} uavs={} clusters={}",
        s.policy.name(),
        s.slots,
        s.seed,
        s.lambda,
        deployment::SCENARIO_HASH,
        world.n_uavs(),
        world.n_clusters()
    );

    fc::start_mission(&mut world, &mut policy, derive_seed(s.seed, 0));
    let mut fc = FlightController::new(&world);
    let mut sink = FrameDigest::new();
    let mut trace = Trace::new(world.n_clusters(), s.trace);
    while !world.is_done() {
        markers::slot_begin();
        fc.slot_logged(&mut world, &mut policy, &mut sink, &mut trace);
        markers::slot_end();
        trace.flush();
    }
    let summary = fc.summary();

    report::mission_report(&summary, &sink, &trace, world.n_uavs());
    let st = stack::high_water();
    report!(
        "STACK used={} size={} deepest={:x} top={:x}",
        st.used(),
        st.size(),
        st.deepest,
        st.top
    );
    report!(
        "SIZES world={} deployment={} controller={} policy={} deployment_postcard={}",
        core::mem::size_of::<World>(),
        core::mem::size_of::<policy_core::Deployment>(),
        core::mem::size_of::<FlightController>(),
        core::mem::size_of::<FleetPolicy>(),
        deployment::DEPLOYMENT_LEN
    );
    let ok = summary.faults == 0 && sink.count() == summary.frames.total();
    if ok {
        report!("END ok");
    } else {
        report!(
            "END error faults={} frames={} counted={}",
            summary.faults,
            sink.count(),
            summary.frames.total()
        );
    }
    ok
}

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
//! - [`model`]: the model blob in flash (`include_bytes!`, chosen at build time by
//!   `MCU_MODEL_BLOB`), parsed and checked against the deployment's fingerprint at start;
//! - [`policy`]: the policy (the baselines, or `policy_core::policy::QNetPolicy` over the
//!   blob with `policy=dqn`), with the decision markers;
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
//! `fc::start_mission(.., episode_seed(Stream::Test, seed, 0))` (test episode 0, from the
//! depots), then `FlightController::slot_logged`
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
//! MODEL kind=int8 bytes=.. crc=.. layers=3 macs=7008   policy=dqn only, then one
//! LAYER <i> in=<n> out=<n>               line per layer
//! D <slot> <uav> <action index>          one per decision (trace=1, the default)
//! FRAMES count=<n> bytes=<n> fnv1a=<hex>  FNV-1a 32 over all frame bytes in send order
//! ...
//! QNET failures=0                          policy=dqn only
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
#[cfg(feature = "uart-link")]
mod link;
mod markers;
mod model;
mod panic;
mod policy;
mod report;
mod stack;

use cortex_m_rt::entry;
use firmware_sim::fc::{self, FlightController};
use policy_core::blob::Fingerprint;
use policy_core::config::ConfigError;
use policy_core::rng::{episode_seed, Stream};
use policy_core::{EpisodeMode, World};

use crate::args::{PolicyChoice, Settings};
use crate::fmt::{report, Text, Wide};
use crate::model::ModelInfo;
use crate::policy::FleetPolicy;
use crate::report::{FrameDigest, Trace};

#[entry]
fn main() -> ! {
    let ok = run();
    host::exit(ok)
}

/// The world, built once at start by [`setup`], and the fingerprint a model blob must carry.
struct Setup {
    world: World,
    /// `Deployment::fingerprint()` of the embedded deployment.
    fingerprint: Fingerprint,
}

/// The whole mission and its report; false on any error.
fn run() -> bool {
    let Some(s) = settings() else {
        return false;
    };
    #[cfg(feature = "uart-link")]
    if s.link {
        return run_link(&s);
    }
    // Both borrowed in place: moving a value out of its `Option` would copy it (the world is
    // over 2 KiB). The policy is built after `setup` returned, so the blob parser's frame
    // does not sit on top of the decoded deployment.
    let mut built = setup(&s);
    let Some(st) = built.as_mut() else {
        return false;
    };
    let mut chosen = new_policy(&s, &st.fingerprint);
    let Some((policy, model)) = chosen.as_mut() else {
        return false;
    };
    report!(
        "MISSION policy={} slots={} seed={} lambda={} scenario={:x} uavs={} clusters={}",
        Text(s.policy.name()),
        s.slots,
        Wide::from(s.seed),
        s.lambda,
        deployment::SCENARIO_HASH,
        st.world.n_uavs(),
        st.world.n_clusters()
    );
    if let (Some(m), FleetPolicy::QNet(_)) = (&model, &policy) {
        report!(
            "MODEL kind={} bytes={} crc={:x} layers={} macs={}",
            Text(m.kind),
            m.bytes,
            m.crc,
            m.layers,
            m.macs
        );
        for i in 0..m.layers {
            if let Some((n_in, n_out)) = model::layer_dims(m, i) {
                report!("LAYER {} in={} out={}", i, n_in, n_out);
            }
        }
    }

    let world = &mut st.world;
    fc::start_mission(world, policy, episode_seed(Stream::Test, s.seed, 0));
    let mut fc = FlightController::new(world);
    let mut sink = FrameDigest::new();
    let mut trace = Trace::new(world.n_clusters(), s.trace);
    while !world.is_done() {
        markers::slot_begin();
        fc.slot_logged(world, policy, &mut sink, &mut trace);
        markers::slot_end();
        trace.flush();
    }
    let summary = fc.summary();

    report::mission_report(&summary, &sink, &trace, world.n_uavs());
    let failures = policy.failures();
    if model.is_some() {
        report!("QNET failures={}", failures);
    }
    let st_use = stack::high_water();
    report!(
        "STACK used={} size={} deepest={:x} top={:x}",
        st_use.used(),
        st_use.size(),
        st_use.deepest,
        st_use.top
    );
    report!(
        "SIZES world={} deployment={} controller={} policy={} deployment_postcard={} model_blob={}",
        core::mem::size_of::<World>(),
        core::mem::size_of::<policy_core::Deployment>(),
        core::mem::size_of::<FlightController>(),
        core::mem::size_of::<FleetPolicy>(),
        deployment::DEPLOYMENT_LEN,
        model::MODEL_LEN
    );
    let ok = summary.faults == 0 && sink.count() == summary.frames.total() && failures == 0;
    if ok {
        report!("END ok");
    } else {
        report!(
            "END error faults={} frames={} counted={} qnet_failures={}",
            summary.faults,
            sink.count(),
            summary.frames.total(),
            failures
        );
    }
    ok
}

/// `link=uart`: the deployment decoded and kept for the view, the policy built as for a
/// mission, then [`link::run`] until switched off.
#[cfg(feature = "uart-link")]
#[inline(never)]
fn run_link(s: &Settings) -> bool {
    let decoded = deployment::decode();
    let dep = match deployment::check(&decoded) {
        Ok(d) => d,
        Err(e) => {
            report!("ERROR deployment: {}", Text(e));
            return false;
        }
    };
    match new_policy(s, &dep.fingerprint()) {
        Some((policy, _)) => link::run(s, dep, policy),
        None => false,
    }
}

/// The settings from the semihosting command line (the defaults without one); `None` after
/// reporting a bad one. Its own frame, so the line buffer is off the mission's stack.
#[inline(never)]
fn settings() -> Option<Settings> {
    let mut line = [0u8; 256];
    let settings = match host::cmdline(&mut line) {
        Some(cmd) => Settings::parse(cmd),
        None => Ok(Settings::DEFAULT),
    };
    match settings {
        Ok(s) => Some(s),
        Err(e) => {
            report!("ERROR arguments: {}", Text(e.as_str()));
            None
        }
    }
}

/// Decodes the deployment and builds the world (mission mode, `lambda` set); `None` after
/// reporting an error.
///
/// Its own frame (`inline(never)`): the decoded deployment and `World::new`'s temporaries
/// are dead once the mission starts, and the mission's deeper calls reuse their stack.
#[inline(never)]
fn setup(s: &Settings) -> Option<Setup> {
    // The results are borrowed or moved once, never copied into further locals: a
    // `Deployment` and a `World` are each over 2 KiB (capacities MAX_DEVICES, MAX_CLUSTERS).
    let decoded = deployment::decode();
    let dep = match deployment::check(&decoded) {
        Ok(d) => d,
        Err(e) => {
            report!("ERROR deployment: {}", Text(e));
            return None;
        }
    };
    match new_world(dep, s.slots) {
        Ok(world) => {
            let mut st = Setup {
                world,
                fingerprint: dep.fingerprint(),
            };
            st.world.set_lambda(s.lambda as f32);
            Some(st)
        }
        Err(_) => {
            report!("ERROR deployment: invalid configuration");
            None
        }
    }
}

/// `World::new` in mission mode, in its own frame (not inlined into [`setup`], whose frame
/// would otherwise keep `World::new`'s working copies for the whole setup).
#[inline(never)]
fn new_world(dep: &policy_core::Deployment, slots: u32) -> Result<World, ConfigError> {
    World::new(dep, EpisodeMode::Mission { slots })
}

/// The policy `s` names, built as `firmware_sim::mission::simulate` builds it; for
/// `policy=dqn` the model blob parsed and checked against the deployment's `fingerprint`
/// (`None` after reporting a refused blob). Its own frame, like [`new_world`]: the blob
/// parser's working copies are transient.
#[inline(never)]
fn new_policy(s: &Settings, fingerprint: &Fingerprint) -> Option<(FleetPolicy, Option<ModelInfo>)> {
    match s.policy {
        #[cfg(feature = "baselines")]
        PolicyChoice::Baseline(kind) => {
            Some((FleetPolicy::baseline(kind, s.lambda as f32, s.seed), None))
        }
        PolicyChoice::Dqn => match model::load(fingerprint) {
            Ok((q, info)) => Some((FleetPolicy::QNet(q), Some(info))),
            Err(e) => {
                report!("ERROR model: {}", Text(model::error_str(e)));
                None
            }
        },
    }
}

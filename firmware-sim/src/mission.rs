//! A mission from a scenario file, run exactly as `host-trainer eval` runs episode 0; the
//! frame-file and UDP sinks; the summary and its JSON.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::net::{IpAddr, Ipv4Addr, Ipv6Addr, SocketAddr, UdpSocket};
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use policy_core::metrics::Metrics;
use policy_core::policy::Policy;
use policy_core::rng::{episode_seed, Stream};
use policy_core::wire::{consts, FrameRepr, Heartbeat, Message};
use policy_core::{Deployment, EpisodeMode, Starts, World};
use serde_json::{json, Value};

use host_common::result::PolicyResult;

use crate::baseline::{Baseline, BaselineKind};
use crate::fc::{
    self, FlightController, FrameCounts, FrameKind, FrameSink, GeoOrigin, MissionLog,
    MissionSummary,
};

/// What to fly.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MissionSpec {
    /// The baseline policy (see [`simulate_model`] for a trained network).
    pub policy: BaselineKind,
    /// Mission length `T` (slots).
    pub mission_slots: u32,
    /// Weight of the power term in the reward (and Tour's trade-off).
    pub lambda: f32,
    /// Base seed of the test stream; the mission is its episode `episode`, as episode
    /// `episode` of `host-trainer eval --seed seed --mission-slots T`.
    pub seed: u64,
    /// Which test episode the mission is.
    pub episode: u64,
    /// Where the mission starts: the depots (a real take-off, what the MCU image flies) or a
    /// random start (`host-trainer eval`'s default).
    pub starts: Starts,
}

impl MissionSpec {
    /// The seed the world and the policy are reset with.
    pub fn episode_seed(&self) -> u64 {
        episode_seed(Stream::Test, self.seed, self.episode)
    }

    /// Checks the numbers a user can get wrong.
    pub fn validate(&self) -> Result<()> {
        if self.mission_slots == 0 {
            bail!("--mission-slots must be at least 1");
        }
        if !self.lambda.is_finite() || self.lambda < 0.0 {
            bail!("--lambda must be a finite number >= 0, got {}", self.lambda);
        }
        Ok(())
    }
}

/// The world of a mission, before the reset: mission mode, `lambda` set.
pub fn mission_world(dep: &Deployment, spec: &MissionSpec) -> Result<World> {
    spec.validate()?;
    let mut world = World::new(
        dep,
        EpisodeMode::Mission {
            slots: spec.mission_slots,
        },
    )
    .context("invalid deployment")?;
    world.set_lambda(spec.lambda);
    world.set_starts(spec.starts);
    Ok(world)
}

/// Flies the mission and hands every frame to `sink`.
pub fn simulate<S: FrameSink + ?Sized>(
    dep: &Deployment,
    spec: &MissionSpec,
    sink: &mut S,
) -> Result<MissionSummary> {
    simulate_logged(dep, spec, sink, &mut ())
}

/// Flies the mission with the Q-network of a model blob (int8 or f32) instead of the baseline
/// named in `spec`; the blob must have been exported for `dep`.
pub fn simulate_model<S: FrameSink + ?Sized>(
    dep: &Deployment,
    spec: &MissionSpec,
    blob: &'static [u8],
    sink: &mut S,
) -> Result<MissionSummary> {
    simulate_with(dep, spec, Some(blob), &FlightOptions::default(), sink)
}

/// [`simulate`] with a [`MissionLog`].
pub fn simulate_logged<S: FrameSink + ?Sized, L: MissionLog + ?Sized>(
    dep: &Deployment,
    spec: &MissionSpec,
    sink: &mut S,
    log: &mut L,
) -> Result<MissionSummary> {
    // As host_trainer::eval::make_policy builds it: the base seed, re-derived at reset.
    let mut policy = Baseline::new(spec.policy, spec.lambda, spec.seed);
    fly_with(dep, spec, &mut policy, &FlightOptions::default(), sink, log)
}

/// How a mission is flown beyond its [`MissionSpec`] (all off by default).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FlightOptions {
    /// Send the frames a ground station needs to map the fleet
    /// ([`FlightController::with_ground_station`]).
    pub ground_station: Option<GeoOrigin>,
    /// The battery reserve in percent of a full battery (`None`: the mission default,
    /// [`policy_core::world::DEFAULT_MISSION_RESERVE_PERCENT`]).
    pub reserve_percent: Option<u8>,
    /// Relative error of the true energy cost per slot, uniform in `[-x, x]`
    /// (`World::set_energy_noise`); the shield and the policy plan with the model.
    pub energy_noise: f32,
}

/// The mission of `spec` with the model blob `blob` (a baseline when `None`) and `opts`:
/// what `firmware-sim run` flies.
pub fn simulate_with<S: FrameSink + ?Sized>(
    dep: &Deployment,
    spec: &MissionSpec,
    blob: Option<&'static [u8]>,
    opts: &FlightOptions,
    sink: &mut S,
) -> Result<MissionSummary> {
    let mut policy = mission_policy(dep, spec, blob)?;
    fly_with(dep, spec, &mut policy, opts, sink, &mut ())
}

/// The policy of `spec`, or the Q-network of `blob` (which must be exported for `dep`).
pub fn mission_policy(
    dep: &Deployment,
    spec: &MissionSpec,
    blob: Option<&'static [u8]>,
) -> Result<Baseline> {
    Ok(match blob {
        Some(b) => Baseline::Qnet(
            policy_core::policy::QNetPolicy::from_blob(b, dep)
                .map_err(|e| anyhow::anyhow!("model blob: {e}"))?,
        ),
        None => Baseline::new(spec.policy, spec.lambda, spec.seed),
    })
}

/// Flies `spec`'s mission with `policy` deciding for every UAV, `opts` applied to the world.
pub fn fly_with<P: Policy + ?Sized, S: FrameSink + ?Sized, L: MissionLog + ?Sized>(
    dep: &Deployment,
    spec: &MissionSpec,
    policy: &mut P,
    opts: &FlightOptions,
    sink: &mut S,
    log: &mut L,
) -> Result<MissionSummary> {
    let mut world = mission_world(dep, spec)?;
    world
        .set_reserve_percent(opts.reserve_percent)
        .map_err(|_| {
            anyhow::anyhow!(
                "a reserve of {} % leaves a full battery too small for the recharge threshold",
                opts.reserve_percent
                    .unwrap_or(policy_core::world::DEFAULT_MISSION_RESERVE_PERCENT)
            )
        })?;
    world.set_energy_noise(opts.energy_noise);
    fc::start_mission(&mut world, policy, spec.episode_seed());
    let mut controller = FlightController::new(&world);
    if let Some(g) = opts.ground_station {
        controller = controller.with_ground_station(g);
    }
    Ok(fc::run_mission_with(
        controller, &mut world, policy, sink, log,
    ))
}

/// The metrics of a mission in `host-trainer eval`'s terms: the one result type of the host
/// tools (its `policy` name is empty here and left out of the JSON).
pub fn results(m: &Metrics, uavs: usize) -> PolicyResult {
    let mut one = host_common::result::EpisodeSamples::default();
    one.push(m);
    PolicyResult::from_samples(String::new(), one, m, uavs)
}

/// Frame counts as a JSON object keyed by [`FrameKind::key`], plus `total` and `bytes`.
pub fn frames_json(c: &FrameCounts) -> Value {
    let mut m = serde_json::Map::new();
    for k in FrameKind::ALL {
        m.insert(k.key().into(), json!(c.get(k)));
    }
    m.insert("total".into(), json!(c.total()));
    m.insert("bytes".into(), json!(c.bytes));
    Value::Object(m)
}

/// Writes frames to a file (through a temporary file beside it, renamed at [`finish`]).
/// A write error stops further writes and is reported by [`finish`].
///
/// [`finish`]: FrameFile::finish
pub struct FrameFile {
    path: PathBuf,
    tmp: PathBuf,
    out: Option<BufWriter<File>>,
    error: Option<std::io::Error>,
}

impl FrameFile {
    /// Creates the temporary file for `path`.
    pub fn create(path: &Path) -> Result<FrameFile> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)
                .with_context(|| format!("cannot create {}", dir.display()))?;
        }
        remove_stale_temporaries(path);
        // The whole name in the temporary's (`.frames.bin.tmpPID`): `--out m.bin --tlog
        // m.tlog` must not share one.
        let tmp = temporary_of(path);
        let f = File::create(&tmp).with_context(|| format!("cannot create {}", tmp.display()))?;
        if let Ok(mut t) = PENDING.lock() {
            t.push(tmp.clone());
        }
        Ok(FrameFile {
            path: path.to_path_buf(),
            tmp,
            out: Some(BufWriter::new(f)),
            error: None,
        })
    }

    /// Appends one frame of a telemetry log (`.tlog`, as pymavlink and MAVProxy write them):
    /// its time, microseconds since the Unix epoch as a big-endian u64, then its bytes.
    pub fn write_timestamped(&mut self, time_us: u64, bytes: &[u8]) {
        self.write(&time_us.to_be_bytes());
        self.write(bytes);
    }

    /// Appends one frame.
    pub fn write(&mut self, bytes: &[u8]) {
        if let Some(out) = self.out.as_mut() {
            if let Err(e) = out.write_all(bytes) {
                self.error = Some(e);
                self.out = None;
            }
        }
    }

    /// Flushes, syncs and renames the file into place.
    pub fn finish(mut self) -> Result<()> {
        let result = (|| -> std::io::Result<()> {
            if let Some(e) = self.error.take() {
                return Err(e);
            }
            if let Some(out) = self.out.take() {
                let f = out.into_inner().map_err(|e| e.into_error())?;
                f.sync_all()?;
            }
            std::fs::rename(&self.tmp, &self.path)
        })();
        if result.is_err() {
            let _ = std::fs::remove_file(&self.tmp);
        }
        forget_pending(&self.tmp);
        result.with_context(|| format!("cannot write {}", self.path.display()))
    }
}

impl Drop for FrameFile {
    /// An unfinished file (an error or a panic before [`FrameFile::finish`]) leaves no
    /// temporary behind.
    fn drop(&mut self) {
        if self.out.is_some() || self.error.is_some() {
            self.out = None;
            let _ = std::fs::remove_file(&self.tmp);
            forget_pending(&self.tmp);
        }
    }
}

/// The temporaries of the frame files being written (frames, telemetry log), for the Ctrl-C
/// handler ([`remove_pending`]).
static PENDING: std::sync::Mutex<Vec<PathBuf>> = std::sync::Mutex::new(Vec::new());

fn forget_pending(tmp: &Path) {
    if let Ok(mut t) = PENDING.lock() {
        t.retain(|p| p != tmp);
    }
}

/// Removes the temporaries of the frame files being written (the Ctrl-C handler's job: the
/// process exits without unwinding).
pub fn remove_pending() {
    if let Ok(t) = PENDING.lock() {
        for p in t.iter() {
            let _ = std::fs::remove_file(p);
        }
    }
}

/// Removes `STEM.tmpPID` files beside `path` left by a `run` that was killed (its process
/// `PID` no longer exists), so a killed run costs no disk space once the next one starts.
fn remove_stale_temporaries(path: &Path) {
    if let Some(name) = path.file_name().and_then(|s| s.to_str()) {
        let dir = path
            .parent()
            .filter(|d| !d.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        host_common::fsio::remove_stale_temporaries(dir, &format!(".{name}.tmp"));
    }
}

/// The temporary a frame file is written to before it is renamed into place:
/// `DIR/.NAME.tmpPID`.
pub fn temporary_of(path: &Path) -> PathBuf {
    let mut name = std::ffi::OsString::from(".");
    name.push(path.file_name().unwrap_or_default());
    name.push(format!(".tmp{}", std::process::id()));
    path.with_file_name(name)
}

/// Sends each frame as one UDP datagram. A missing listener never stops the mission: send
/// errors are counted, not returned.
pub struct UdpLink {
    socket: UdpSocket,
    target: SocketAddr,
    /// Datagrams sent.
    pub sent: u64,
    /// Datagrams that failed to send.
    pub errors: u64,
}

impl UdpLink {
    /// A socket for `target`; only a loopback address unless `allow_any`.
    pub fn open(target: SocketAddr, allow_any: bool) -> Result<UdpLink> {
        if !target.ip().is_loopback() && !allow_any {
            bail!(
                "--udp {target} is not a loopback address; pass --udp-any to send frames off this machine"
            );
        }
        let local = match (target.ip(), target.ip().is_loopback()) {
            (IpAddr::V4(_), true) => SocketAddr::from((Ipv4Addr::LOCALHOST, 0)),
            (IpAddr::V4(_), false) => SocketAddr::from((Ipv4Addr::UNSPECIFIED, 0)),
            (IpAddr::V6(_), true) => SocketAddr::from((Ipv6Addr::LOCALHOST, 0)),
            (IpAddr::V6(_), false) => SocketAddr::from((Ipv6Addr::UNSPECIFIED, 0)),
        };
        let socket = UdpSocket::bind(local)
            .with_context(|| format!("cannot open a UDP socket on {local}"))?;
        Ok(UdpLink {
            socket,
            target,
            sent: 0,
            errors: 0,
        })
    }

    /// The destination.
    pub fn target(&self) -> SocketAddr {
        self.target
    }

    /// Sends one frame; errors are counted.
    pub fn send(&mut self, bytes: &[u8]) {
        match self.socket.send_to(bytes, self.target) {
            Ok(_) => self.sent += 1,
            Err(_) => self.errors += 1,
        }
    }
}

/// Mission time of the frames: each slot starts with UAV 0's `HEARTBEAT` (the first frame
/// of every slot), and lasts `tau`. Gives each frame its timestamp in a `.tlog` (every frame of
/// slot `t` at `t tau`, the end-of-slot telemetry included) and, when pacing, holds the frames
/// of slot `t` back until `t tau / speed` of wall time has passed.
pub struct SlotClock {
    /// `tau`, microseconds.
    pub tau_us: u64,
    /// Unix time of slot 0, microseconds.
    pub start_us: u64,
    /// Mission time runs this many times faster than real time (`None`: as fast as the
    /// simulation goes).
    pub speed: Option<f64>,
    slot: Option<u64>,
    wall_start: Option<std::time::Instant>,
}

impl SlotClock {
    /// A clock with slot 0 at `start_us` (Unix microseconds).
    pub fn new(tau_us: u64, start_us: u64, speed: Option<f64>) -> Self {
        Self {
            tau_us,
            start_us,
            speed,
            slot: None,
            wall_start: None,
        }
    }

    /// Whether `repr` starts a slot (UAV 0's `HEARTBEAT`).
    fn starts_slot(repr: &FrameRepr) -> bool {
        matches!(repr.msg, Message::Heartbeat(_)) && repr.sysid == fc::sysid(0)
    }

    /// Sees one frame; returns its mission time (Unix microseconds).
    fn tick(&mut self, repr: &FrameRepr) -> u64 {
        if Self::starts_slot(repr) {
            let slot = self.slot.map_or(0, |s| s + 1);
            self.slot = Some(slot);
            self.wait_until(slot.saturating_mul(self.tau_us));
        }
        self.start_us
            .saturating_add(self.slot.unwrap_or(0).saturating_mul(self.tau_us))
    }

    /// When pacing, sleeps until mission time `mission_us` (from slot 0) is due in wall time.
    fn wait_until(&mut self, mission_us: u64) {
        if let Some(speed) = self.speed {
            let start = *self.wall_start.get_or_insert_with(std::time::Instant::now);
            // A due time too far to represent (an absurdly slow --realtime) waits not at all
            // rather than panicking.
            let due = std::time::Duration::try_from_secs_f64(mission_us as f64 / 1e6 / speed);
            if let Some(wait) = due.ok().and_then(|d| d.checked_sub(start.elapsed())) {
                std::thread::sleep(wait);
            }
        }
    }
}

/// Interval of the repeated `HEARTBEAT`s on a live stream, microseconds of mission time:
/// MAVLink's 1 Hz (a slot of the paper preset lasts 4 s, longer than QGroundControl's 3.5 s
/// and MAVProxy's link timeouts).
pub const HEARTBEAT_EVERY_US: u64 = 1_000_000;

/// The live outputs' own framing (the `.tlog` and UDP): every UAV's last `HEARTBEAT` again
/// each [`HEARTBEAT_EVERY_US`] of mission time within a slot, and every frame numbered per
/// sender so that the repeats leave no gap or duplicate in a receiver's sequence. The frame
/// file keeps the flight controller's own frames and numbers.
#[derive(Default)]
struct LiveFraming {
    /// Next sequence number per (system, component).
    seq: std::collections::BTreeMap<(u8, u8), u8>,
    /// Each system's last `HEARTBEAT`.
    heartbeat: std::collections::BTreeMap<u8, FrameRepr>,
    buf: Vec<u8>,
}

impl LiveFraming {
    /// `repr` with the sender's next live sequence number, encoded into `self.buf`.
    fn encode(&mut self, repr: &FrameRepr) -> &[u8] {
        let next = self.seq.entry((repr.sysid, repr.compid)).or_insert(0);
        let mut r = *repr;
        r.seq = *next;
        *next = next.wrapping_add(1);
        self.buf.resize(policy_core::wire::MAX_FRAME_LEN, 0);
        match r.emit(&mut self.buf) {
            Ok(n) => self.buf.get(..n).unwrap_or(&[]),
            Err(_) => &[],
        }
    }
}

/// The host sink: the frame file, the telemetry log and the UDP link, each optional.
///
/// With a clock (a `.tlog`, or `--realtime`), the live outputs (the `.tlog` and UDP) repeat
/// every UAV's last `HEARTBEAT` each second of mission time within a slot, as an autopilot's
/// 1 Hz heartbeat, so that a ground station at real time never sees a slot's 4 s of silence
/// as a lost link; they number every frame per sender themselves ([`LiveFraming`]), and send
/// each `GLOBAL_POSITION_INT` at the time it reports, the end of its slot (after the slot's
/// repeated heartbeats; [`HostSink::end_mission`] sends the last slot's). Beside each UAV's
/// heartbeat, sent or repeated, they send its companion computer's (component 191, which sends
/// the UAV's commands). The frame file holds the flight controller's frames exactly, in their
/// order.
pub struct HostSink {
    /// Frame file.
    pub file: Option<FrameFile>,
    /// UDP link.
    pub udp: Option<UdpLink>,
    /// Telemetry log (`.tlog`: each frame after its 8-byte timestamp).
    pub tlog: Option<FrameFile>,
    /// Mission time of the frames (timestamps of the `.tlog`, pacing of the UDP stream).
    pub clock: Option<SlotClock>,
    live: LiveFraming,
    /// `HEARTBEAT`s repeated on the live outputs.
    pub repeated_heartbeats: u64,
    /// Companion computers' `HEARTBEAT`s on the live outputs (one beside each of their
    /// autopilot's, sent or repeated).
    pub companion_heartbeats: u64,
    /// With a clock, the slot's `GLOBAL_POSITION_INT`s: they tell where each UAV is at the
    /// slot's end (their `time_boot_ms`), so the live outputs send them then, not at the
    /// slot's start with its commands.
    positions: Vec<FrameRepr>,
}

impl HostSink {
    /// A sink writing to the outputs given.
    pub fn new(
        file: Option<FrameFile>,
        udp: Option<UdpLink>,
        tlog: Option<FrameFile>,
        clock: Option<SlotClock>,
    ) -> Self {
        HostSink {
            file,
            udp,
            tlog,
            clock,
            live: LiveFraming::default(),
            repeated_heartbeats: 0,
            companion_heartbeats: 0,
            positions: Vec::new(),
        }
    }

    /// After UAV `autopilot`'s `HEARTBEAT` (with a clock): its companion computer's, the
    /// component that sends the UAV's commands (191, [`Heartbeat::companion`], active, with
    /// the same scenario hash), so that a ground station knows every component it hears from.
    fn send_companion(&mut self, autopilot: &FrameRepr, time_us: u64) {
        let Message::Heartbeat(h) = autopilot.msg else {
            return;
        };
        if self.clock.is_none() || autopilot.compid != consts::MAV_COMP_ID_AUTOPILOT1 {
            return;
        }
        let companion = FrameRepr {
            seq: 0,
            sysid: autopilot.sysid,
            compid: consts::MAV_COMP_ID_ONBOARD_COMPUTER,
            msg: Message::Heartbeat(Heartbeat::companion(
                consts::MAV_STATE_ACTIVE,
                h.custom_mode,
            )),
        };
        self.send_live(&companion, &[], time_us);
        self.companion_heartbeats += 1;
    }

    /// Sends the positions held back, each at its own time (`time_boot_ms` after slot 0).
    fn send_positions(&mut self) {
        let Some(start_us) = self.clock.as_ref().map(|c| c.start_us) else {
            return;
        };
        for p in core::mem::take(&mut self.positions) {
            let Message::GlobalPositionInt(g) = p.msg else {
                continue;
            };
            let mission_us = u64::from(g.time_boot_ms).saturating_mul(1000);
            if let Some(c) = self.clock.as_mut() {
                c.wait_until(mission_us);
            }
            self.send_live(&p, &[], start_us.saturating_add(mission_us));
        }
    }

    /// Ends the live outputs: the last slot's positions, at the slot's end. Call it once the
    /// mission is over, before the `.tlog` is finished.
    pub fn end_mission(&mut self) {
        self.send_positions();
    }

    /// Sends `repr` (whose frame file bytes are `bytes`) on the live outputs at `time_us`.
    fn send_live(&mut self, repr: &FrameRepr, bytes: &[u8], time_us: u64) {
        if self.tlog.is_none() && self.udp.is_none() {
            return;
        }
        let live = if self.clock.is_some() {
            self.live.encode(repr)
        } else {
            bytes
        };
        if let Some(t) = self.tlog.as_mut() {
            t.write_timestamped(time_us, live);
        }
        if let Some(u) = self.udp.as_mut() {
            u.send(live);
        }
    }

    /// The heartbeats repeated within slot `slot` (after its first second), each at its time.
    fn repeat_heartbeats(&mut self, slot: u64) {
        let Some(c) = self.clock.as_ref() else {
            return;
        };
        let (tau_us, start_us) = (c.tau_us, c.start_us);
        let beats: Vec<FrameRepr> = self.live.heartbeat.values().copied().collect();
        let mut at = HEARTBEAT_EVERY_US;
        while at < tau_us {
            let mission_us = slot.saturating_mul(tau_us).saturating_add(at);
            if let Some(c) = self.clock.as_mut() {
                c.wait_until(mission_us);
            }
            for b in &beats {
                self.send_live(b, &[], start_us.saturating_add(mission_us));
                self.repeated_heartbeats += 1;
                self.send_companion(b, start_us.saturating_add(mission_us));
            }
            at += HEARTBEAT_EVERY_US;
        }
        self.send_positions();
    }
}

impl FrameSink for HostSink {
    fn frame(&mut self, repr: &FrameRepr, bytes: &[u8]) {
        if SlotClock::starts_slot(repr) {
            if let Some(prev) = self.clock.as_ref().and_then(|c| c.slot) {
                self.repeat_heartbeats(prev);
            }
        }
        let time_us = self.clock.as_mut().map_or(0, |c| c.tick(repr));
        if let Some(f) = self.file.as_mut() {
            f.write(bytes);
        }
        if self.clock.is_some() && matches!(repr.msg, Message::GlobalPositionInt(_)) {
            self.positions.push(*repr);
        } else {
            self.send_live(repr, bytes, time_us);
            self.send_companion(repr, time_us);
        }
        match repr.msg {
            Message::Heartbeat(_) => {
                self.live.heartbeat.insert(repr.sysid, *repr);
            }
            // The slot's events change what the next heartbeat will say; the repeats within
            // the slot say it already (as fc's heartbeat does for the state they lead to).
            Message::CommandLong(c) => {
                if let (Some(after), Some(hb)) = (
                    fc::status_after(c.command),
                    self.live.heartbeat.get_mut(&repr.sysid),
                ) {
                    if let Message::Heartbeat(h) = &mut hb.msg {
                        (h.base_mode, h.system_status) = fc::heartbeat_mode(after);
                    }
                }
            }
            _ => {}
        }
    }
}

/// The summary table printed by `firmware-sim run`.
pub fn summary_text(s: &MissionSummary, uavs: usize) -> String {
    let r = results(&s.metrics, uavs);
    let mut out = String::new();
    out.push_str(&format!("  slots                 {}\n", r.slots));
    out.push_str(&format!(
        "  ergodic age           {} slots\n",
        r.ergodic_age
    ));
    out.push_str(&format!(
        "  ergodic power         {} mW\n",
        r.ergodic_power_mw
    ));
    out.push_str(&format!(
        "  reward (mission)      {}\n",
        r.reward_per_episode
    ));
    out.push_str(&format!(
        "  energy per update     {} kJ\n",
        r.energy_per_update_kj
    ));
    out.push_str(&format!("  recharges per UAV     {:?}\n", r.recharges));
    out.push_str(&format!("  shield overrides      {}\n", s.shield_overrides));
    out.push_str(&format!(
        "  landings              lowest battery {}, empty {}; strandings {}\n",
        if s.min_landing_battery == i32::MAX {
            "-".to_string()
        } else {
            format!("{} quanta", s.min_landing_battery)
        },
        s.empty_landings,
        s.strandings
    ));
    out.push_str(&frames_text(&s.frames));
    out
}

/// Frame counts, one line per kind (the ground-station kinds only when sent).
pub fn frames_text(c: &FrameCounts) -> String {
    let mut out = String::from("  frames\n");
    for k in FrameKind::ALL {
        if matches!(
            k,
            FrameKind::GlobalPosition | FrameKind::HomePosition | FrameKind::LinkTelemetry
        ) && c.get(k) == 0
        {
            continue;
        }
        out.push_str(&format!("    {:<36} {:>8}\n", k.mavlink_name(), c.get(k)));
    }
    out.push_str(&format!(
        "    {:<36} {:>8} ({} bytes)\n",
        "total",
        c.total(),
        c.bytes
    ));
    out
}

/// The summary JSON of a mission: seed, configuration, metrics and frame counts. `extra`
/// (an object) is merged in (output paths, UDP counters).
pub fn summary_json(
    s: &MissionSummary,
    spec: &MissionSpec,
    file: &host_common::scenario::ScenarioFile,
    scenario_path: &Path,
    extra: Value,
) -> Value {
    let dep = &file.deployment;
    let uavs = usize::from(dep.config.uavs);
    let mut doc = json!({
        "command": "firmware-sim run",
        "version": env!("CARGO_PKG_VERSION"),
        "settings": {
            "policy": spec.policy.name(),
            "mission_slots": spec.mission_slots,
            "lambda": spec.lambda,
            "seed": spec.seed,
            "stream": "test",
            "episode": spec.episode,
            "starts": spec.starts.name(),
            "episode_seed": spec.episode_seed(),
        },
        "mode": "mission",
        "scenario_file": scenario_path.display().to_string(),
        "scenario_hash": format!("{:08x}", file.scenario_hash),
        "scenario_generator": file.generator,
        "config": dep.config,
        "results": results(&s.metrics, uavs),
        "shield_overrides": s.shield_overrides,
        "faults": s.faults,
        "strandings": s.strandings,
        "empty_landings": s.empty_landings,
        "min_landing_battery": (s.min_landing_battery != i32::MAX).then_some(s.min_landing_battery),
        "frames": frames_json(&s.frames),
    });
    if let (Some(d), Value::Object(e)) = (doc.as_object_mut(), extra) {
        d.extend(e);
    }
    doc
}

//! The plant of a split mission: the simulator owns the world and talks to one flight
//! controller per UAV ([`crate::remote::UavController`]) only through MAVLink bytes over an
//! in-memory link, which can lose, duplicate, reorder and corrupt frames.
//!
//! [`RemoteFleet`] is the policy the plant's flight-controller loop ([`crate::fc`]) asks: at
//! the mission start it sends every controller the announcement of slot 0; at each UAV's turn
//! it sends that UAV's controller the telemetry of the moment
//! ([`policy_core::fleet::telemetry_for`]: every UAV's state report, the UAV's
//! `LOCAL_POSITION_NED`, the base station's broadcast with the turn), delivers the bytes, and
//! reads the answer back over the return link. It checks every command before it becomes an
//! action:
//!
//! - the set-point must be of this slot, from this UAV, on the grid, and one cell away at most:
//!   else it is refused and the UAV hovers;
//! - a grant must be of this slot, from this UAV, of a cluster that exists and that nobody
//!   claimed in the slot: else it is refused;
//! - no answer (a lost frame, a controller without a turn) is a hover.
//!
//! The loop's shield then filters the action against the true state, as it does in process;
//! what it changes is counted as the plant's correction ([`SplitReport::plant_overrides`]).
//! Fault-free, a split mission's decisions, frames and summary are those of the in-process
//! mission (tests/split.rs).

use anyhow::{bail, Result};
use policy_core::fleet::{telemetry_for, Telemetry, ViewConfig, ViewCounters};
use policy_core::policy::Policy;
use policy_core::rng::Pcg32;
use policy_core::shield::{Action, ActionMask, Move};
use policy_core::wire::{consts, CommandLong, Decoder, Sequencer, SetPositionTargetLocalNed};
use policy_core::{Deployment, EpisodeMode, World};
use serde_json::{json, Value};

use crate::baseline::Baseline;
use crate::fc::{sysid, FrameSink, MissionLog, MissionSummary, FRAME_BUF_LEN};
use crate::mission::{self, FlightOptions, MissionSpec};
use crate::remote::{LinkCounters, UavController};

/// A command of a controller's answer, as the plant reads it (the answer's other messages
/// are not decoded).
#[derive(Clone, Copy, Debug)]
enum Command {
    SetPoint(SetPositionTargetLocalNed),
    Grant(CommandLong),
}

/// Faults of a link, drawn per frame from its own seeded stream.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LinkFaults {
    /// Fraction of frames that suffer a fault, one kind drawn uniformly among: lost,
    /// duplicated, delivered after the next frame (in the next exchange when it was the last
    /// of its own), one bit flipped.
    pub rate: f64,
    /// Seed of the fault streams (each link derives its own).
    pub seed: u64,
}

/// Faults of the mission beyond the links.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SplitOptions {
    /// Per-frame faults on every link, both ways.
    pub link: LinkFaults,
    /// Slots `[from, to)` in which the base station sends nothing (no ages, no turns).
    pub silent_base_station: Option<(u32, u32)>,
    /// From this slot on, UAV `.0`'s state report (its battery) is no longer sent.
    pub battery_stops: Option<(usize, u32)>,
    /// Slots without an own battery report after which a controller flies home.
    pub stale_battery_slots: Option<u32>,
}

/// What a link did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LinkStats {
    /// Frames handed to the link.
    pub frames: u64,
    /// Bytes handed to the link.
    pub bytes: u64,
    /// Frames lost.
    pub dropped: u64,
    /// Frames delivered twice.
    pub duplicated: u64,
    /// Frames delivered after the next one.
    pub reordered: u64,
    /// Frames with a bit flipped.
    pub corrupted: u64,
}

impl LinkStats {
    fn add(&mut self, o: &LinkStats) {
        self.frames += o.frames;
        self.bytes += o.bytes;
        self.dropped += o.dropped;
        self.duplicated += o.duplicated;
        self.reordered += o.reordered;
        self.corrupted += o.corrupted;
    }

    fn json(&self) -> Value {
        json!({
            "frames": self.frames, "bytes": self.bytes, "dropped": self.dropped,
            "duplicated": self.duplicated, "reordered": self.reordered, "corrupted": self.corrupted,
        })
    }
}

/// One direction of one UAV's link.
#[derive(Clone, Debug)]
struct Link {
    rate: f64,
    rng: Pcg32,
    stats: LinkStats,
    /// A frame held back (when `holding`): delivered after the next one, in the next
    /// exchange if this one has no next frame.
    held: Vec<u8>,
    holding: bool,
}

impl Link {
    fn new(faults: &LinkFaults, stream: u64) -> Link {
        Link {
            rate: faults.rate,
            rng: Pcg32::new(faults.seed ^ stream.wrapping_mul(0x9E37_79B9_7F4A_7C15)),
            stats: LinkStats::default(),
            held: Vec::new(),
            holding: false,
        }
    }

    fn uniform(&mut self) -> f64 {
        f64::from(self.rng.next_u32()) / 4_294_967_296.0
    }

    /// The bytes the far end receives for `frames`: `frames`' own bytes on a fault-free
    /// link with nothing held back (no copy), else the link's delivery, built in `out`.
    fn carry<'a>(&mut self, frames: &'a Frames, out: &'a mut Vec<u8>) -> &'a [u8] {
        if self.rate <= 0.0 && !self.holding {
            self.stats.frames += frames.ends.len() as u64;
            self.stats.bytes += frames.len as u64;
            return frames.bytes();
        }
        out.clear();
        for f in frames.iter() {
            self.stats.frames += 1;
            self.stats.bytes += f.len() as u64;
            let fault = self.rate > 0.0 && self.uniform() < self.rate;
            let kind = if fault { self.rng.below(4) } else { 4 };
            match kind {
                0 => {
                    self.stats.dropped += 1;
                    continue;
                }
                1 => {
                    self.stats.duplicated += 1;
                    out.extend_from_slice(f);
                    out.extend_from_slice(f);
                }
                2 => {
                    self.stats.reordered += 1;
                    if self.holding {
                        out.extend_from_slice(&self.held);
                    }
                    self.held.clear();
                    self.held.extend_from_slice(f);
                    self.holding = true;
                    continue;
                }
                3 => {
                    self.stats.corrupted += 1;
                    let i = self.rng.below(f.len() as u32) as usize;
                    let bit = self.rng.below(8);
                    let at = out.len() + i;
                    out.extend_from_slice(f);
                    if let Some(b) = out.get_mut(at) {
                        *b ^= 1 << bit;
                    }
                }
                _ => out.extend_from_slice(f),
            }
            if self.holding {
                out.extend_from_slice(&self.held);
                self.holding = false;
            }
        }
        out
    }
}

/// Frames one after the other in one buffer (reused from exchange to exchange: a turn
/// allocates nothing once the buffers have grown). The buffer keeps its longest length, the
/// frames are its first `len` bytes: a frame is emitted straight into it
/// ([`Frames::emit_with`]), without zeroing the room it may take.
#[derive(Clone, Debug, Default)]
struct Frames {
    buf: Vec<u8>,
    len: usize,
    ends: Vec<usize>,
}

impl Frames {
    fn clear(&mut self) {
        self.len = 0;
        self.ends.clear();
    }

    /// The frames' bytes.
    fn bytes(&self) -> &[u8] {
        self.buf.get(..self.len).unwrap_or(&[])
    }

    /// Room for `n` more bytes after the frames.
    fn room(&mut self, n: usize) -> &mut [u8] {
        let end = self.len + n;
        if self.buf.len() < end {
            self.buf.resize(end, 0);
        }
        self.buf.get_mut(self.len..end).unwrap_or(&mut [])
    }

    /// Appends the frame that `emit` writes to the front of the room it is given (a frame
    /// buffer's worth) and whose length it returns; nothing when it returns `None`.
    fn emit_with(&mut self, emit: impl FnOnce(&mut [u8]) -> Option<usize>) {
        if let Some(n) = emit(self.room(FRAME_BUF_LEN)).filter(|&n| n <= FRAME_BUF_LEN) {
            self.len += n;
            self.ends.push(self.len);
        }
    }

    fn push(&mut self, frame: &[u8]) {
        self.room(frame.len()).copy_from_slice(frame);
        self.len += frame.len();
        self.ends.push(self.len);
    }

    fn iter(&self) -> impl Iterator<Item = &[u8]> + '_ {
        let starts = core::iter::once(0).chain(self.ends.iter().copied());
        starts
            .zip(self.ends.iter().copied())
            .map(|(a, b)| self.buf.get(a..b).unwrap_or(&[]))
    }
}

/// A flight controller outside this process (the MCU image under QEMU, on its serial line):
/// it gets the bytes of each exchange and returns the bytes of its answer.
pub trait ExternalController {
    /// Delivers `bytes`; for a turn of slot `turn_slot` (`None`: an announcement, no answer
    /// expected) returns the answer's bytes, empty when none came in time.
    fn exchange(&mut self, bytes: &[u8], turn_slot: Option<u32>) -> Vec<u8>;
    /// What the controller reports of its own counts, if it can (the shield overrides of its
    /// policy; an external one reports none).
    fn shield_overrides(&self) -> Option<u32> {
        None
    }
}

/// One UAV's flight controller: here, behind the in-memory link, or outside.
enum Endpoint {
    Local(Box<UavController<Baseline>>),
    External(Box<dyn ExternalController>),
}

/// What the plant counted.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PlantCounters {
    /// Turns given.
    pub turns: u32,
    /// Turns without an answer of the slot (the UAV hovered).
    pub missing: u32,
    /// Set-points refused (off the grid, more than one cell away, not of this slot).
    pub refused_moves: u32,
    /// Grants refused (an unknown cluster, or one already claimed in the slot).
    pub refused_grants: u32,
    /// Of those, grants of a cluster already claimed in the slot.
    pub double_grants: u32,
}

/// The plant's policy: each decision asked of the UAV's controller over its link.
pub struct RemoteFleet {
    controllers: Vec<Endpoint>,
    down: Vec<Link>,
    up: Vec<Link>,
    decoders: Vec<Decoder>,
    /// The plant's senders by link, then system id (the UAVs' autopilots and the base
    /// station): each link numbers its own frames, so that a receiver sees no gap.
    seqs: Vec<Vec<Sequencer>>,
    opts: SplitOptions,
    seed: u64,
    tau_ms: u32,
    counters: PlantCounters,
    /// The telemetry frames of the exchange under way.
    frames: Frames,
    /// The frames of the controller's answer.
    answer_frames: Frames,
    /// What the link delivers.
    bytes: Vec<u8>,
    /// The answer's commands, decoded, with their senders' system ids.
    answer: Vec<(u8, Command)>,
}

impl RemoteFleet {
    /// One controller per UAV of `dep`, each with its own `policies[u]`, the view set up as
    /// the plant's world is (`reserve_percent`, `lambda`).
    pub fn new(
        dep: &Deployment,
        mode: EpisodeMode,
        policies: Vec<Baseline>,
        reserve_percent: Option<u8>,
        lambda: f32,
        opts: &SplitOptions,
    ) -> Result<RemoteFleet> {
        let mut controllers = Vec::new();
        for (u, p) in policies.into_iter().enumerate() {
            let mut cfg = ViewConfig::new(u as u8);
            cfg.reserve_percent = reserve_percent;
            cfg.lambda = lambda;
            if let Some(n) = opts.stale_battery_slots {
                cfg.stale_battery_slots = n;
            }
            controllers.push(Endpoint::Local(Box::new(
                UavController::new(dep, mode, cfg, p)
                    .map_err(|e| anyhow::anyhow!("flight controller {u}: {e:?}"))?,
            )));
        }
        let n = controllers.len() as u64;
        let tau_ms = match controllers.first() {
            Some(Endpoint::Local(c)) => c.view().tau_ms(),
            _ => 0,
        };
        Ok(RemoteFleet {
            down: (0..n).map(|u| Link::new(&opts.link, 2 * u)).collect(),
            up: (0..n).map(|u| Link::new(&opts.link, 2 * u + 1)).collect(),
            decoders: (0..n).map(|_| Decoder::new()).collect(),
            seqs: (0..n)
                .map(|_| {
                    (0..=255u8)
                        .map(|id| {
                            let comp = if id == policy_core::fleet::payload::BASE_STATION_SYSID {
                                // The base station is no autopilot: its computer sends.
                                consts::MAV_COMP_ID_ONBOARD_COMPUTER
                            } else {
                                consts::MAV_COMP_ID_AUTOPILOT1
                            };
                            Sequencer::new(id, comp)
                        })
                        .collect()
                })
                .collect(),
            controllers,
            opts: opts.clone(),
            seed: 0,
            tau_ms,
            counters: PlantCounters::default(),
            frames: Frames::default(),
            answer_frames: Frames::default(),
            bytes: Vec::new(),
            answer: Vec::new(),
        })
    }

    /// Sends UAV `u`'s controller the telemetry of `world` now (a turn, or the slot's
    /// announcement) and leaves the frames of its answer, as they arrive, in `self.answer`.
    fn exchange(&mut self, world: &World, u: usize, turn: bool) {
        self.answer.clear();
        let t = world.slot();
        let silent = self
            .opts
            .silent_base_station
            .is_some_and(|(a, b)| (a..b).contains(&t));
        let stopped = self
            .opts
            .battery_stops
            .filter(|&(v, from)| t >= from && v < world.n_uavs())
            .map(|(v, _)| sysid(v));
        self.frames.clear();
        let Some(seqs) = self.seqs.get_mut(u) else {
            return;
        };
        let frames = &mut self.frames;
        telemetry_for(world, u, self.seed, turn, self.tau_ms, |id, msg| {
            let bs = id == policy_core::fleet::payload::BASE_STATION_SYSID;
            if (bs && silent) || (Some(id) == stopped && matches!(msg, Telemetry::Report(_))) {
                return;
            }
            if let Some(seq) = seqs.get_mut(usize::from(id)) {
                frames.emit_with(|room| msg.emit(seq, room).ok());
            }
        });
        let (Some(down), Some(fc)) = (self.down.get_mut(u), self.controllers.get_mut(u)) else {
            return;
        };
        let delivered = down.carry(&self.frames, &mut self.bytes);
        let answer = &mut self.answer_frames;
        answer.clear();
        match fc {
            Endpoint::Local(fc) => {
                fc.on_bytes(delivered, &mut |b: &[u8]| answer.push(b));
            }
            Endpoint::External(x) => {
                let bytes = x.exchange(delivered, turn.then_some(t));
                if !bytes.is_empty() {
                    answer.push(&bytes);
                }
            }
        }
        let (Some(up), Some(dec)) = (self.up.get_mut(u), self.decoders.get_mut(u)) else {
            return;
        };
        let delivered = up.carry(&self.answer_frames, &mut self.bytes);
        let answer = &mut self.answer;
        dec.decode_raw(delivered, |r| {
            let Ok(f) = r else { return };
            let command = match f.msg_id {
                SetPositionTargetLocalNed::ID => {
                    Command::SetPoint(SetPositionTargetLocalNed::decode(f.payload))
                }
                CommandLong::ID => Command::Grant(CommandLong::decode(f.payload)),
                _ => return,
            };
            answer.push((f.sysid, command));
        });
    }

    /// The action UAV `u`'s answer commands in slot `t`, checked (see the module docs).
    fn action_of(&mut self, world: &World, u: usize) -> Action {
        let t = world.slot();
        let id = sysid(u);
        let cfg = world.config();
        let Some(me) = world.uav(u).copied() else {
            return Action::IDLE;
        };
        let c = &mut self.counters;
        let mut mv = None;
        let mut schedule = None;
        for (_, command) in self.answer.iter().filter(|(sysid, _)| *sysid == id) {
            match command {
                Command::SetPoint(sp)
                    if mv.is_none() && sp.time_boot_ms == t.wrapping_mul(self.tau_ms) =>
                {
                    let target = policy_core::grid::cell_at_offset_m(cfg, [sp.y, sp.x]);
                    let m = target.and_then(|to| {
                        Move::ALL
                            .into_iter()
                            .find(|m| m.apply(me.cell, cfg.grid_n) == Some(to))
                    });
                    match m {
                        Some(m) => mv = Some(m),
                        None => {
                            c.refused_moves += 1;
                            mv = Some(Move::Hover);
                        }
                    }
                }
                Command::Grant(cmd)
                    if schedule.is_none()
                        && cmd.command == consts::MAV_CMD_USER_1
                        && cmd.param2 == t as f32 =>
                {
                    let l = cmd.param1;
                    let n = world.n_clusters();
                    if !(l >= 0.0 && l < n as f32 && l.fract() == 0.0) {
                        c.refused_grants += 1;
                    } else if (world.claimed() >> (l as u32)) & 1 == 1 {
                        c.refused_grants += 1;
                        c.double_grants += 1;
                    } else {
                        schedule = Some(l as u8);
                    }
                }
                _ => {}
            }
        }
        if mv.is_none() {
            c.missing += 1;
        }
        Action {
            mv: mv.unwrap_or(Move::Hover),
            // A grant without the set-point of its decision is not applied.
            schedule: schedule.filter(|_| mv.is_some()),
        }
    }

    /// UAV `u`'s turn: its controller asked over the link, its answer checked.
    fn turn(&mut self, world: &World, u: usize) -> Action {
        self.counters.turns += 1;
        self.exchange(world, u, true);
        self.action_of(world, u)
    }

    /// Puts `controller` in place of UAV `u`'s in-process controller.
    pub fn set_external(
        &mut self,
        u: usize,
        controller: Box<dyn ExternalController>,
    ) -> Result<()> {
        match self.controllers.get_mut(u) {
            Some(c) => {
                *c = Endpoint::External(controller);
                Ok(())
            }
            None => bail!("no UAV {u} to fly from outside"),
        }
    }

    /// What the in-process controllers' views counted, summed (an external controller's
    /// shield overrides, if it reports them, are added to `shield_overrides`).
    pub fn view_counters(&self) -> ViewCounters {
        let mut s = ViewCounters::default();
        for c in &self.controllers {
            let c = match c {
                Endpoint::Local(c) => c,
                Endpoint::External(x) => {
                    s.shield_overrides += x.shield_overrides().unwrap_or(0);
                    continue;
                }
            };
            s.add(&c.view_counters());
        }
        s
    }

    /// What the controllers' decoders counted, summed.
    pub fn link_counters(&self) -> LinkCounters {
        let mut s = LinkCounters::default();
        for c in &self.controllers {
            if let Endpoint::Local(c) = c {
                s.add(&c.link_counters());
            }
        }
        s
    }

    /// What the plant counted.
    pub fn counters(&self) -> PlantCounters {
        self.counters
    }

    /// The links, both directions summed: to the controllers, and back.
    pub fn link_stats(&self) -> (LinkStats, LinkStats) {
        let (mut down, mut up) = (LinkStats::default(), LinkStats::default());
        self.down.iter().for_each(|l| down.add(&l.stats));
        self.up.iter().for_each(|l| up.add(&l.stats));
        (down, up)
    }
}

impl Policy for RemoteFleet {
    fn name(&self) -> &'static str {
        "remote"
    }

    fn reset(&mut self, world: &World, seed: u64) {
        self.seed = seed;
        for u in 0..world.n_uavs().min(self.controllers.len()) {
            // The announcement asks nothing: an answer to it is ignored.
            self.exchange(world, u, false);
        }
    }

    fn decide(&mut self, world: &World, u: usize, _mask: &ActionMask) -> Action {
        self.turn(world, u)
    }

    /// The controller's command does not depend on the plant's mask: the loop checks it
    /// alone.
    fn decide_unmasked(&mut self, world: &World, u: usize) -> Option<Action> {
        Some(self.turn(world, u))
    }
}

/// A split mission's outcome.
#[derive(Clone, Debug)]
pub struct SplitReport {
    /// The plant's summary: the world's metrics and the frames its loop sent (what a ground
    /// station sees), with `shield_overrides` the controllers' own (their shields on their
    /// views), as in process.
    pub summary: MissionSummary,
    /// Actions the plant's shield changed (commands illegal in the true state).
    pub plant_overrides: u32,
    /// What the plant counted.
    pub plant: PlantCounters,
    /// What the controllers' views counted.
    pub views: ViewCounters,
    /// What the controllers' decoders counted.
    pub decoders: LinkCounters,
    /// The links to the controllers and back.
    pub link_down: LinkStats,
    /// The links back.
    pub link_up: LinkStats,
}

impl SplitReport {
    /// The split-specific counters as JSON (the summary is written as for any mission).
    pub fn json(&self) -> Value {
        let v = &self.views;
        let p = &self.plant;
        json!({
            "plant_overrides": self.plant_overrides,
            "turns": p.turns,
            "missing_answers": p.missing,
            "refused_moves": p.refused_moves,
            "refused_grants": p.refused_grants,
            "double_grants_refused": p.double_grants,
            "view": {
                "frames_applied": v.applied, "frames_ignored": v.ignored,
                "frames_malformed": v.malformed, "decisions": v.decisions,
                "holds": v.holds, "homes": v.homes, "grants_dropped_stale_ages": v.no_grant,
            },
            "bad_frames_at_controllers": self.decoders.bad_frames,
            "link_to_controllers": self.link_down.json(),
            "link_to_plant": self.link_up.json(),
        })
    }
}

/// Flies `spec`'s mission split: the plant here, one controller per UAV behind the link,
/// each deciding with its own copy of the policy (`blob`'s network, else `spec`'s baseline).
pub fn simulate_split<S: FrameSink + ?Sized>(
    dep: &Deployment,
    spec: &MissionSpec,
    blob: Option<&'static [u8]>,
    opts: &FlightOptions,
    split: &SplitOptions,
    sink: &mut S,
) -> Result<SplitReport> {
    simulate_split_logged(dep, spec, blob, opts, split, sink, &mut ())
}

/// [`simulate_split`] with a [`MissionLog`] of the actions the plant applied.
pub fn simulate_split_logged<S: FrameSink + ?Sized, L: MissionLog + ?Sized>(
    dep: &Deployment,
    spec: &MissionSpec,
    blob: Option<&'static [u8]>,
    opts: &FlightOptions,
    split: &SplitOptions,
    sink: &mut S,
    log: &mut L,
) -> Result<SplitReport> {
    simulate_split_with(dep, spec, blob, opts, split, Vec::new(), sink, log)
}

/// [`simulate_split_logged`] with some UAVs' controllers outside this process
/// (`(UAV, controller)`).
#[allow(clippy::too_many_arguments)]
pub fn simulate_split_with<S: FrameSink + ?Sized, L: MissionLog + ?Sized>(
    dep: &Deployment,
    spec: &MissionSpec,
    blob: Option<&'static [u8]>,
    opts: &FlightOptions,
    split: &SplitOptions,
    external: Vec<(usize, Box<dyn ExternalController>)>,
    sink: &mut S,
    log: &mut L,
) -> Result<SplitReport> {
    if !(0.0..=1.0).contains(&split.link.rate) {
        bail!(
            "the link fault rate must be within [0, 1], got {}",
            split.link.rate
        );
    }
    let world = mission::mission_world(dep, spec)?;
    let policies = (0..world.n_uavs())
        .map(|_| mission::mission_policy(dep, spec, blob))
        .collect::<Result<Vec<_>>>()?;
    let mut fleet = RemoteFleet::new(
        dep,
        world.mode(),
        policies,
        opts.reserve_percent,
        spec.lambda,
        split,
    )?;
    for (u, x) in external {
        fleet.set_external(u, x)?;
    }
    let mut summary = mission::fly_with(dep, spec, &mut fleet, opts, sink, log)?;
    let views = fleet.view_counters();
    let plant_overrides = summary.shield_overrides;
    summary.shield_overrides = views.shield_overrides;
    let (link_down, link_up) = fleet.link_stats();
    Ok(SplitReport {
        summary,
        plant_overrides,
        plant: fleet.counters(),
        views,
        decoders: fleet.link_counters(),
        link_down,
        link_up,
    })
}

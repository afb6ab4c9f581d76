//! Replay: MAVLink frames back to each UAV's trajectory, grants, take-offs and landings, and
//! the consistency checks of `firmware-sim replay`.
//!
//! The slot of a frame is counted, not guessed: every UAV sends one `HEARTBEAT` at the start
//! of each slot, so a frame of system `s` belongs to slot `h - 1`, `h` the number of `s`'s
//! heartbeats so far. With the scenario, position targets are mapped back to cells and their
//! `time_boot_ms` must equal that slot times `tau`.

use std::collections::{BTreeMap, HashSet};

use policy_core::config::StartMode;
use policy_core::grid::{depot_cell, manhattan};
use policy_core::wire::{consts, Decoder, FrameRepr, Message};
use policy_core::Deployment;
use serde_json::Value;

use crate::fc::{uav_index, FrameCounts, FrameKind};

/// A position set-point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Waypoint {
    /// Slot (from the heartbeat count).
    pub slot: u32,
    /// `time_boot_ms` as sent.
    pub time_boot_ms: u32,
    /// `x`, north (m from the BS).
    pub north_m: f32,
    /// `y`, east (m from the BS).
    pub east_m: f32,
    /// `z`, down (m).
    pub down_m: f32,
}

/// An uplink grant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Grant {
    /// Slot.
    pub slot: u32,
    /// `param1` as sent (the cluster id).
    pub param1: f32,
}

/// One `BATTERY_STATUS`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BatteryPoint {
    /// Slot.
    pub slot: u32,
    /// `battery_remaining` (%).
    pub remaining: i8,
    /// `charge_state`.
    pub charge_state: u8,
    /// `energy_consumed` (hJ).
    pub energy_hj: i32,
}

/// Everything one MAVLink system (one UAV) sent.
#[derive(Clone, Debug, Default)]
pub struct UavTrack {
    /// System id.
    pub sysid: u8,
    /// Heartbeats, i.e. slots.
    pub slots: u32,
    /// `system_status` of each heartbeat.
    pub statuses: Vec<u8>,
    /// The distinct `custom_mode`s of the heartbeats: the scenario hashes the UAV said it
    /// flies (one, for a frame file of this tool).
    pub scenario_hashes: Vec<u32>,
    /// Position set-points, in order.
    pub waypoints: Vec<Waypoint>,
    /// Uplink grants, in order.
    pub grants: Vec<Grant>,
    /// Slots of `NAV_TAKEOFF`.
    pub takeoffs: Vec<u32>,
    /// Slots of `NAV_LAND`.
    pub landings: Vec<u32>,
    /// Slots of `NAV_RETURN_TO_LAUNCH`.
    pub homings: Vec<u32>,
    /// Battery reports.
    pub battery: Vec<BatteryPoint>,
    /// Frames per kind.
    pub frames: FrameCounts,
    /// Frames missing by the sequence numbers (each component numbers its own).
    pub lost_frames: u32,
    /// The last sequence number of the autopilot's frames, then the companion's.
    last_seq: [Option<u8>; 2],
    /// Frames from another component than the one that sends them: the autopilot (1) its
    /// telemetry, the companion computer (191) its commands.
    pub bad_compid: u32,
    /// Commands and set-points addressed to another system or component.
    pub foreign_target: u32,
    /// Frames before the system's first heartbeat.
    pub orphans: u32,
    /// Set-points not in `MAV_FRAME_LOCAL_NED` or not position-only.
    pub bad_setpoints: u32,
}

impl UavTrack {
    fn slot(&mut self) -> u32 {
        if self.slots == 0 {
            self.orphans += 1;
        }
        self.slots.saturating_sub(1)
    }

    /// Lowest `battery_remaining` reported.
    pub fn min_battery(&self) -> Option<i8> {
        self.battery.iter().map(|b| b.remaining).min()
    }
}

/// What a frame stream holds.
#[derive(Clone, Debug, Default)]
pub struct Replay {
    /// Per system id.
    pub uavs: BTreeMap<u8, UavTrack>,
    /// Frames per kind, all systems.
    pub frames: FrameCounts,
    /// Frames the decoder rejected.
    pub decode_errors: u32,
    /// The first few decoder errors, as text.
    pub first_errors: Vec<String>,
    /// Bytes outside any frame.
    pub skipped_bytes: u32,
    /// Bytes left at the end (an incomplete frame).
    pub trailing_bytes: usize,
}

impl Replay {
    /// Decodes a frame stream held in memory.
    pub fn decode(bytes: &[u8]) -> Replay {
        let mut r = Replay::default();
        let mut d = Decoder::new();
        r.feed(&mut d, bytes, |_| {});
        r.finish(&mut d, |_| {});
        r
    }

    /// Decodes a frame stream from `input` in chunks of 64 KiB, reading at most `max`
    /// bytes (more is an error): memory stays at the decoder's buffer and the replay's
    /// tracks, whatever the input's size. `each` sees every decoded frame (for the JSONL
    /// export).
    pub fn decode_reader(
        mut input: impl std::io::Read,
        max: u64,
        mut each: impl FnMut(&FrameRepr),
    ) -> std::io::Result<Replay> {
        let mut r = Replay::default();
        let mut d = Decoder::new();
        let mut buf = vec![0u8; 64 * 1024];
        let mut total = 0u64;
        loop {
            let n = match input.read(&mut buf) {
                Ok(0) => break,
                Ok(n) => n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(e) => return Err(e),
            };
            total += n as u64;
            if total > max {
                return Err(std::io::Error::new(
                    std::io::ErrorKind::InvalidData,
                    format!("more than {max} bytes: not a frame file of this tool"),
                ));
            }
            r.feed(&mut d, &buf[..n], &mut each);
        }
        r.finish(&mut d, &mut each);
        Ok(r)
    }

    fn feed(&mut self, d: &mut Decoder, bytes: &[u8], mut each: impl FnMut(&FrameRepr)) {
        for item in d.decode(bytes) {
            match item {
                Ok(f) => {
                    each(&f);
                    self.add(&f);
                }
                Err(e) => self.error(e.to_string()),
            }
        }
    }

    fn finish(&mut self, d: &mut Decoder, mut each: impl FnMut(&FrameRepr)) {
        while let Some(item) = d.poll() {
            match item {
                Ok(f) => {
                    each(&f);
                    self.add(&f);
                }
                Err(e) => self.error(e.to_string()),
            }
        }
        self.skipped_bytes = d.skipped();
        self.trailing_bytes = d.buffered();
    }

    fn error(&mut self, e: String) {
        self.decode_errors += 1;
        if self.first_errors.len() < 10 {
            self.first_errors.push(e);
        }
    }

    /// Adds one decoded frame.
    pub fn add(&mut self, f: &FrameRepr) {
        let kind = FrameKind::of(&f.msg);
        let len = f.buffer_len();
        self.frames.add(kind, len);
        let t = self.uavs.entry(f.sysid).or_insert_with(|| UavTrack {
            sysid: f.sysid,
            ..UavTrack::default()
        });
        t.frames.add(kind, len);
        let command = crate::fc::is_command(&f.msg);
        let sender = if command {
            consts::MAV_COMP_ID_ONBOARD_COMPUTER
        } else {
            consts::MAV_COMP_ID_AUTOPILOT1
        };
        if f.compid != sender {
            t.bad_compid += 1;
        }
        if let Some(last) = t.last_seq.get_mut(usize::from(command)) {
            if let Some(prev) = *last {
                t.lost_frames += u32::from(policy_core::wire::frames_lost(prev, f.seq));
            }
            *last = Some(f.seq);
        }
        let mine = |sys: u8, comp: u8| sys == f.sysid && comp == consts::MAV_COMP_ID_AUTOPILOT1;
        match f.msg {
            Message::Heartbeat(h) => {
                t.slots += 1;
                t.statuses.push(h.system_status);
                if !t.scenario_hashes.contains(&h.custom_mode) {
                    t.scenario_hashes.push(h.custom_mode);
                }
            }
            Message::CommandLong(c) => {
                if !mine(c.target_system, c.target_component) {
                    t.foreign_target += 1;
                }
                let slot = t.slot();
                match kind {
                    FrameKind::Takeoff => t.takeoffs.push(slot),
                    FrameKind::Land => t.landings.push(slot),
                    FrameKind::ReturnToLaunch => t.homings.push(slot),
                    FrameKind::UplinkGrant => t.grants.push(Grant {
                        slot,
                        param1: c.param1,
                    }),
                    _ => {}
                }
            }
            Message::SetPositionTargetLocalNed(p) => {
                if !mine(p.target_system, p.target_component) {
                    t.foreign_target += 1;
                }
                if p.coordinate_frame != consts::MAV_FRAME_LOCAL_NED
                    || p.type_mask != consts::TYPE_MASK_POSITION_ONLY
                {
                    t.bad_setpoints += 1;
                }
                let slot = t.slot();
                t.waypoints.push(Waypoint {
                    slot,
                    time_boot_ms: p.time_boot_ms,
                    north_m: p.x,
                    east_m: p.y,
                    down_m: p.z,
                });
            }
            Message::BatteryStatus(b) => {
                let slot = t.slot();
                t.battery.push(BatteryPoint {
                    slot,
                    remaining: b.battery_remaining,
                    charge_state: b.charge_state,
                    energy_hj: b.energy_consumed,
                });
            }
            // Ground-station telemetry (`run --origin`): counted per kind; the trajectory
            // comes from the set-points.
            Message::GlobalPositionInt(_) | Message::HomePosition(_) => {}
            // The telemetry link of a split mission: not part of a frame file's trajectory.
            Message::LocalPositionNed(_) | Message::Tunnel(_) => {}
        }
    }

    /// Problems visible without the scenario: decoder errors, stray bytes, lost frames,
    /// wrong ids or targets, frames before the first heartbeat, unequal slot counts.
    pub fn problems(&self) -> Vec<String> {
        let mut p = Vec::new();
        if self.decode_errors > 0 {
            p.push(format!(
                "{} frames rejected by the decoder (first: {})",
                self.decode_errors,
                self.first_errors.join("; ")
            ));
        }
        if self.skipped_bytes > 0 {
            p.push(format!("{} bytes outside any frame", self.skipped_bytes));
        }
        if self.trailing_bytes > 0 {
            p.push(format!(
                "{} bytes of an incomplete frame at the end",
                self.trailing_bytes
            ));
        }
        if self.uavs.is_empty() {
            p.push("no frames".into());
        }
        for (id, t) in &self.uavs {
            for (n, what) in [
                (t.lost_frames, "frames lost (sequence gaps)"),
                (t.bad_compid, "frames from another component than the autopilot (1; commands: the companion, 191)"),
                (t.foreign_target, "commands addressed to another system"),
                (t.orphans, "frames before the first heartbeat"),
                (t.bad_setpoints, "set-points not LOCAL_NED position-only"),
            ] {
                if n > 0 {
                    p.push(format!("system {id}: {n} {what}"));
                }
            }
            if t.battery.len() as u32 != t.slots {
                p.push(format!(
                    "system {id}: {} BATTERY_STATUS for {} heartbeats",
                    t.battery.len(),
                    t.slots
                ));
            }
        }
        let slots: HashSet<u32> = self.uavs.values().map(|t| t.slots).collect();
        if slots.len() > 1 {
            p.push(format!("systems report different slot counts: {slots:?}"));
        }
        p
    }
}

/// One UAV's trajectory in cells, rebuilt from its set-points.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Trajectory {
    /// Start cell (the UAV's depot; `None` when the scenario starts UAVs on random cells).
    pub start: Option<[u8; 2]>,
    /// `(slot, cell after the move)` for each move.
    pub moves: Vec<(u32, [u8; 2])>,
    /// `(slot, cluster)` for each grant.
    pub grants: Vec<(u32, u8)>,
}

/// The replay checked against the scenario.
#[derive(Clone, Debug, Default)]
pub struct Checked {
    /// Per UAV index (system id - 1).
    pub trajectories: Vec<Trajectory>,
    /// Everything inconsistent, one line each (empty when all is well).
    pub problems: Vec<String>,
}

/// The cell whose centre is at `(east, north)` m from the BS, if it is exactly one.
pub fn cell_of(dep: &Deployment, east_m: f32, north_m: f32) -> Option<[u8; 2]> {
    let cfg = &dep.config;
    let half = (f64::from(cfg.grid_n) - 1.0) * 0.5;
    let idx = |v: f32| -> Option<u8> {
        let x = f64::from(v) / f64::from(cfg.cell_m) + half;
        let r = x.round();
        ((x - r).abs() < 1e-4 && r >= 0.0 && r < f64::from(cfg.grid_n)).then_some(r as u8)
    };
    Some([idx(east_m)?, idx(north_m)?])
}

/// Checks the replay against the scenario; returns the trajectories in cells. With
/// `from_depots`, the first position of UAV `u` must be a step from its depot (the scenario's
/// start); otherwise (a random start, or unknown) the first position is taken as it is.
pub fn check(replay: &Replay, dep: &Deployment, from_depots: bool) -> Checked {
    let cfg = &dep.config;
    let mut out = Checked {
        problems: replay.problems(),
        ..Checked::default()
    };
    let p = &mut out.problems;
    let uavs = usize::from(cfg.uavs);
    let tau_ms = (f64::from(cfg.cell_m / cfg.physics.speed_mps) * 1000.0).round() as u64;
    for id in replay.uavs.keys() {
        if uav_index(*id).is_none_or(|u| u >= uavs) {
            p.push(format!(
                "system {id} is not a UAV of the scenario (1..={uavs})"
            ));
        }
    }
    // The heartbeats name the scenario the frames were flown in.
    let hash = dep.scenario_hash();
    for (id, t) in &replay.uavs {
        for &h in t.scenario_hashes.iter().filter(|&&h| h != hash) {
            p.push(format!(
                "system {id}: the frames were flown in scenario {h:08x} (HEARTBEAT custom_mode), not {hash:08x}"
            ));
        }
    }
    let mut granted: HashSet<(u32, u8)> = HashSet::new();
    for u in 0..uavs {
        let id = crate::fc::sysid(u);
        let Some(t) = replay.uavs.get(&id) else {
            p.push(format!("no frames from UAV {u} (system {id})"));
            out.trajectories.push(Trajectory::default());
            continue;
        };
        let start = match cfg.start {
            StartMode::Depots if from_depots => {
                Some(depot_cell(cfg.grid_n, (u % usize::from(cfg.depots)) as u8))
            }
            _ => None,
        };
        let mut traj = Trajectory {
            start,
            ..Trajectory::default()
        };
        check_moves(u, t, dep, tau_ms, &mut traj, p);
        check_grants(u, t, dep, &mut granted, &mut traj, p);
        check_flight(u, t, dep, &traj, p);
        out.trajectories.push(traj);
    }
    out
}

/// UAV `u`'s moves: on the grid, at `h_u`, one cell at a time, at the slot's time.
fn check_moves(
    u: usize,
    t: &UavTrack,
    dep: &Deployment,
    tau_ms: u64,
    traj: &mut Trajectory,
    p: &mut Vec<String>,
) {
    let cfg = &dep.config;
    let mut cell = traj.start;
    // Moves: on the grid, at h_u, one cell at a time, at the slot's time.
    let mut last_slot = None;
    for w in &t.waypoints {
        let Some(c) = cell_of(dep, w.east_m, w.north_m) else {
            p.push(format!(
                "UAV {u} slot {}: set-point ({}, {}) m is not a cell centre of the grid",
                w.slot, w.north_m, w.east_m
            ));
            continue;
        };
        if (f64::from(w.down_m) + f64::from(cfg.physics.uav_height_m)).abs() > 1e-3 {
            p.push(format!(
                "UAV {u} slot {}: z = {} m, expected -h_u = {}",
                w.slot, w.down_m, -cfg.physics.uav_height_m
            ));
        }
        if u64::from(w.time_boot_ms) != (u64::from(w.slot) * tau_ms) % (1u64 << 32) {
            p.push(format!(
                "UAV {u} slot {}: time_boot_ms {} is not slot * tau = {}",
                w.slot,
                w.time_boot_ms,
                u64::from(w.slot) * tau_ms
            ));
        }
        if let Some(prev) = cell {
            if manhattan(prev, c) != 1 {
                p.push(format!(
                    "UAV {u} slot {}: jump from {prev:?} to {c:?}",
                    w.slot
                ));
            }
        }
        if last_slot == Some(w.slot) {
            p.push(format!(
                "UAV {u} slot {}: two set-points in one slot",
                w.slot
            ));
        }
        last_slot = Some(w.slot);
        cell = Some(c);
        traj.moves.push((w.slot, c));
    }
}

/// UAV `u`'s grants: existing clusters, once per UAV in a slot, and no cluster to two UAVs in
/// one slot (`granted` holds the fleet's grants so far).
fn check_grants(
    u: usize,
    t: &UavTrack,
    dep: &Deployment,
    granted: &mut HashSet<(u32, u8)>,
    traj: &mut Trajectory,
    p: &mut Vec<String>,
) {
    let cfg = &dep.config;
    // Grants: existing clusters, once per UAV and per cluster in a slot.
    let mut last_grant = None;
    for g in &t.grants {
        let l = g.param1;
        if !(l >= 0.0 && l < f32::from(cfg.clusters) && l.fract() == 0.0) {
            p.push(format!(
                "UAV {u} slot {}: grant of cluster {l}, not one of 0..{}",
                g.slot, cfg.clusters
            ));
            continue;
        }
        let l = l as u8;
        if !granted.insert((g.slot, l)) {
            p.push(format!(
                "slot {}: cluster {l} granted to more than one UAV",
                g.slot
            ));
        }
        if last_grant == Some(g.slot) {
            p.push(format!("UAV {u} slot {}: two grants in one slot", g.slot));
        }
        last_grant = Some(g.slot);
        traj.grants.push((g.slot, l));
    }
}

/// UAV `u`'s flight: take-off at slot 0, then landing and take-off alternate; landings on a
/// depot; nothing is commanded on the ground.
fn check_flight(u: usize, t: &UavTrack, dep: &Deployment, traj: &Trajectory, p: &mut Vec<String>) {
    let cfg = &dep.config;
    let start = traj.start;
    // Take-off at slot 0, then landing and take-off alternate; landings on a depot;
    // nothing is commanded on the ground.
    if t.takeoffs.first() != Some(&0) {
        p.push(format!("UAV {u}: no take-off at mission start"));
    }
    let mut events: Vec<(u32, bool)> = t
        .takeoffs
        .iter()
        .map(|&s| (s, true))
        .chain(t.landings.iter().map(|&s| (s, false)))
        .collect();
    events.sort_by_key(|&(s, up)| (s, !up));
    let mut airborne = false;
    let mut ground_since = None;
    for &(s, up) in &events {
        if up == airborne {
            p.push(format!(
                "UAV {u} slot {s}: {} while {}",
                if up { "take-off" } else { "landing" },
                if airborne { "airborne" } else { "landed" }
            ));
        }
        airborne = up;
        if up {
            if let Some(a) = ground_since.take() {
                let busy = traj.moves.iter().any(|&(m, _)| m > a && m <= s)
                    || traj.grants.iter().any(|&(g, _)| g > a && g <= s);
                if busy {
                    p.push(format!(
                        "UAV {u}: commanded on the ground in slots {a}..={s}"
                    ));
                }
            }
        } else {
            ground_since = Some(s);
            let here = traj
                .moves
                .iter()
                .rev()
                .find(|&&(m, _)| m <= s)
                .map(|&(_, c)| c)
                .or(start);
            if let Some(c) = here {
                let on_depot = (0..cfg.depots).any(|d| depot_cell(cfg.grid_n, d) == c);
                if !on_depot {
                    p.push(format!("UAV {u} slot {s}: landed at {c:?}, not a depot"));
                }
            }
        }
    }
    if let Some(a) = ground_since {
        if traj.moves.iter().any(|&(m, _)| m > a) || traj.grants.iter().any(|&(g, _)| g > a) {
            p.push(format!("UAV {u}: commanded on the ground after slot {a}"));
        }
    }
}

/// Checks the replay against the summary JSON of `firmware-sim run`: frame counts, slots,
/// recharges per UAV.
pub fn check_summary(replay: &Replay, summary: &Value) -> Vec<String> {
    let mut p = Vec::new();
    let frames = &summary["frames"];
    if !frames.is_object() {
        p.push("summary has no `frames` object".into());
    }
    for k in FrameKind::ALL {
        let want = frames[k.key()].as_u64();
        let got = u64::from(replay.frames.get(k));
        if want != Some(got) {
            p.push(format!(
                "{}: {got} frames, the summary says {want:?}",
                k.mavlink_name()
            ));
        }
    }
    if frames["bytes"].as_u64() != Some(replay.frames.bytes) {
        p.push(format!(
            "{} bytes of frames, the summary says {:?}",
            replay.frames.bytes,
            frames["bytes"].as_u64()
        ));
    }
    let results = &summary["results"];
    let slots = results["slots"].as_u64();
    for (id, t) in &replay.uavs {
        if slots != Some(u64::from(t.slots)) {
            p.push(format!(
                "system {id}: {} slots, the summary says {slots:?}",
                t.slots
            ));
        }
        let want = uav_index(*id).and_then(|u| results["recharges"][u].as_u64());
        if want != Some(t.landings.len() as u64) {
            p.push(format!(
                "system {id}: {} landings, the summary says {want:?} recharges",
                t.landings.len()
            ));
        }
    }
    if let Some(n) = results["recharges"].as_array().map(Vec::len) {
        if n != replay.uavs.len() {
            p.push(format!(
                "{} systems in the frames, {n} UAVs in the summary",
                replay.uavs.len()
            ));
        }
    }
    p
}

/// The replay summary printed by `firmware-sim replay`.
pub fn summary_text(r: &Replay, checked: Option<&Checked>) -> String {
    let mut s = String::new();
    s.push_str(&format!(
        "{} frames from {} systems ({} bytes), {} decode errors\n",
        r.frames.total(),
        r.uavs.len(),
        r.frames.bytes,
        r.decode_errors
    ));
    s.push_str(&format!(
        "  {:>6} {:>6} {:>6} {:>6} {:>8} {:>8} {:>6} {:>8} {:>6}  {}\n",
        "system",
        "slots",
        "moves",
        "grants",
        "takeoffs",
        "landings",
        "RTL",
        "min batt",
        "lost",
        "last cell"
    ));
    for (id, t) in &r.uavs {
        let last = checked
            .and_then(|c| uav_index(*id).and_then(|u| c.trajectories.get(u)))
            .and_then(|tr| tr.moves.last().map(|m| m.1).or(tr.start))
            .map_or("-".to_string(), |c| format!("({}, {})", c[0], c[1]));
        s.push_str(&format!(
            "  {:>6} {:>6} {:>6} {:>6} {:>8} {:>8} {:>6} {:>7}% {:>6}  {}\n",
            id,
            t.slots,
            t.waypoints.len(),
            t.grants.len(),
            t.takeoffs.len(),
            t.landings.len(),
            t.homings.len(),
            t.min_battery().unwrap_or(-1),
            t.lost_frames,
            last
        ));
    }
    s.push_str(&crate::mission::frames_text(&r.frames));
    s
}

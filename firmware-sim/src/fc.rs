//! The flight-controller loop: telemetry in, shielded decision, command, MAVLink frames out.
//!
//! `no_std` and allocation-free: this module uses only `core` and `policy-core` (the crate
//! builds it without `std` when the `host` feature is off), keeps its state in fixed-size
//! arrays, and encodes every frame into one [`FRAME_BUF_LEN`]-byte buffer that it hands to a
//! [`FrameSink`]. The decision path cannot panic: no indexing, no unwrapping; whatever should
//! never happen is counted in [`MissionSummary::faults`].
//!
//! One [`FlightController::slot`] call is one slot of the whole fleet, UAVs in index order in
//! each phase (see the crate docs for the frames of each phase). [`run_mission`] loops it until
//! the world reports the end of the mission and returns a [`MissionSummary`].
#![deny(
    clippy::std_instead_of_core,
    clippy::alloc_instead_of_core,
    clippy::indexing_slicing,
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic
)]

use policy_core::physics;
use policy_core::policy::Policy;
use policy_core::shield::{ActError, Action, Move};
use policy_core::wire::{
    consts, BatteryStatus, CommandLong, FrameRepr, GlobalPositionInt, Heartbeat, HomePosition,
    Message, Sequencer, SetPositionTargetLocalNed, CHECKSUM_LEN, HEADER_LEN, MAX_PAYLOAD_LEN,
};
use policy_core::world::{SlotReport, UavState, UavStatus, World};
use policy_core::{Metrics, MAX_UAVS};

/// Size of the frame buffer: the longest frame the loop emits (a full `HOME_POSITION`).
pub const FRAME_BUF_LEN: usize = HEADER_LEN + MAX_PAYLOAD_LEN + CHECKSUM_LEN;

/// Heartbeat `base_mode` in the air: armed, guided (position set-points) and auto.
pub const BASE_MODE_AIRBORNE: u8 = consts::MAV_MODE_FLAG_SAFETY_ARMED
    | consts::MAV_MODE_FLAG_GUIDED_ENABLED
    | consts::MAV_MODE_FLAG_AUTO_ENABLED;
/// Heartbeat `base_mode` on the ground (charging): guided and auto, disarmed.
pub const BASE_MODE_GROUND: u8 =
    consts::MAV_MODE_FLAG_GUIDED_ENABLED | consts::MAV_MODE_FLAG_AUTO_ENABLED;

/// Where the frames go: a serial port, a UDP socket, a log file, a test recorder.
///
/// Every closure `FnMut(&[u8])` is a sink (it gets the frame's bytes); implement the trait
/// directly to see the frame before encoding as well (the tests do).
pub trait FrameSink {
    /// One frame: what was encoded, and its bytes on the wire.
    fn frame(&mut self, repr: &FrameRepr, bytes: &[u8]);
}

impl<F: FnMut(&[u8])> FrameSink for F {
    fn frame(&mut self, _repr: &FrameRepr, bytes: &[u8]) {
        self(bytes)
    }
}

/// What the loop did in one slot, for recorders (tests, mission logs). All methods have
/// empty defaults; `()` records nothing.
pub trait MissionLog {
    /// UAV `u` takes `action` in `slot` and is at `cell` after its move.
    fn action(&mut self, _slot: u32, _u: usize, _action: Action, _cell: [u8; 2]) {}
    /// The slot closed with `report`; `world` is the state after it.
    fn slot_closed(&mut self, _report: &SlotReport, _world: &World) {}
}

impl MissionLog for () {}

/// The kinds of frame the loop emits.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum FrameKind {
    /// `HEARTBEAT`.
    Heartbeat,
    /// `COMMAND_LONG` `MAV_CMD_NAV_TAKEOFF`.
    Takeoff,
    /// `COMMAND_LONG` `MAV_CMD_NAV_LAND`.
    Land,
    /// `COMMAND_LONG` `MAV_CMD_NAV_RETURN_TO_LAUNCH`.
    ReturnToLaunch,
    /// `COMMAND_LONG` `MAV_CMD_USER_1` (uplink grant).
    UplinkGrant,
    /// `COMMAND_LONG` with any other command (the loop sends none).
    OtherCommand,
    /// `SET_POSITION_TARGET_LOCAL_NED`.
    PositionTarget,
    /// `BATTERY_STATUS`.
    BatteryStatus,
    /// `GLOBAL_POSITION_INT` (ground-station telemetry, with a [`GeoOrigin`]).
    GlobalPosition,
    /// `HOME_POSITION` (ground-station telemetry, with a [`GeoOrigin`]).
    HomePosition,
    /// `LOCAL_POSITION_NED` and `TUNNEL`: the telemetry link of a split mission
    /// ([`crate::remote`]), never in the loop's own stream.
    LinkTelemetry,
}

impl FrameKind {
    /// All kinds, in the order summaries print them.
    pub const ALL: [FrameKind; 11] = [
        FrameKind::Heartbeat,
        FrameKind::Takeoff,
        FrameKind::Land,
        FrameKind::ReturnToLaunch,
        FrameKind::UplinkGrant,
        FrameKind::OtherCommand,
        FrameKind::PositionTarget,
        FrameKind::BatteryStatus,
        FrameKind::GlobalPosition,
        FrameKind::HomePosition,
        FrameKind::LinkTelemetry,
    ];

    /// The kind of a message.
    pub fn of(msg: &Message) -> FrameKind {
        match msg {
            Message::Heartbeat(_) => FrameKind::Heartbeat,
            Message::CommandLong(c) => match c.command {
                consts::MAV_CMD_NAV_TAKEOFF => FrameKind::Takeoff,
                consts::MAV_CMD_NAV_LAND => FrameKind::Land,
                consts::MAV_CMD_NAV_RETURN_TO_LAUNCH => FrameKind::ReturnToLaunch,
                consts::MAV_CMD_USER_1 => FrameKind::UplinkGrant,
                _ => FrameKind::OtherCommand,
            },
            Message::SetPositionTargetLocalNed(_) => FrameKind::PositionTarget,
            Message::BatteryStatus(_) => FrameKind::BatteryStatus,
            Message::GlobalPositionInt(_) => FrameKind::GlobalPosition,
            Message::HomePosition(_) => FrameKind::HomePosition,
            Message::LocalPositionNed(_) | Message::Tunnel(_) => FrameKind::LinkTelemetry,
        }
    }

    /// Stable key used in summaries and JSON (`heartbeat`, `takeoff`, ...).
    pub const fn key(self) -> &'static str {
        match self {
            FrameKind::Heartbeat => "heartbeat",
            FrameKind::Takeoff => "takeoff",
            FrameKind::Land => "land",
            FrameKind::ReturnToLaunch => "return_to_launch",
            FrameKind::UplinkGrant => "uplink_grant",
            FrameKind::OtherCommand => "other_command",
            FrameKind::PositionTarget => "position_target",
            FrameKind::BatteryStatus => "battery_status",
            FrameKind::GlobalPosition => "global_position",
            FrameKind::HomePosition => "home_position",
            FrameKind::LinkTelemetry => "link_telemetry",
        }
    }

    /// MAVLink name (`COMMAND_LONG/NAV_TAKEOFF` for the commands).
    pub const fn mavlink_name(self) -> &'static str {
        match self {
            FrameKind::Heartbeat => "HEARTBEAT",
            FrameKind::Takeoff => "COMMAND_LONG/NAV_TAKEOFF",
            FrameKind::Land => "COMMAND_LONG/NAV_LAND",
            FrameKind::ReturnToLaunch => "COMMAND_LONG/NAV_RETURN_TO_LAUNCH",
            FrameKind::UplinkGrant => "COMMAND_LONG/USER_1 (grant)",
            FrameKind::OtherCommand => "COMMAND_LONG/other",
            FrameKind::PositionTarget => "SET_POSITION_TARGET_LOCAL_NED",
            FrameKind::BatteryStatus => "BATTERY_STATUS",
            FrameKind::GlobalPosition => "GLOBAL_POSITION_INT",
            FrameKind::HomePosition => "HOME_POSITION",
            FrameKind::LinkTelemetry => "LOCAL_POSITION_NED/TUNNEL (telemetry link)",
        }
    }
}

/// Frames per kind, and bytes on the wire.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FrameCounts {
    counts: [u32; FrameKind::ALL.len()],
    /// Bytes of all frames.
    pub bytes: u64,
}

impl FrameCounts {
    /// No frames.
    pub const fn new() -> Self {
        Self {
            counts: [0; FrameKind::ALL.len()],
            bytes: 0,
        }
    }

    /// Counts one frame of `kind` and `len` bytes.
    pub fn add(&mut self, kind: FrameKind, len: usize) {
        if let Some(c) = self.counts.get_mut(kind as usize) {
            *c = c.saturating_add(1);
        }
        self.bytes = self.bytes.saturating_add(len as u64);
    }

    /// Frames of `kind`.
    pub fn get(&self, kind: FrameKind) -> u32 {
        self.counts.get(kind as usize).copied().unwrap_or(0)
    }

    /// All frames.
    pub fn total(&self) -> u32 {
        self.counts.iter().fold(0u32, |a, &c| a.saturating_add(c))
    }
}

/// What a mission did: the metrics `host-trainer eval` computes, and the frames sent.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MissionSummary {
    /// Ergodic age, power, reward, energy and recharges, recorded exactly as
    /// `policy_core::policy::run_episode` records them.
    pub metrics: Metrics,
    /// Frames per kind.
    pub frames: FrameCounts,
    /// Slots run.
    pub slots: u32,
    /// Decisions the shield replaced (the policy proposed an illegal action).
    pub shield_overrides: u32,
    /// Things that cannot happen: a refused shielded action, a frame that did not fit the
    /// buffer, a UAV index beyond [`MAX_UAVS`]. Always 0; counted rather than panicking.
    pub faults: u32,
    /// UAVs that ran out of battery away from a depot (only possible when the true energy
    /// costs exceed the model's, `World::set_energy_noise`).
    pub strandings: u32,
    /// Landings with no battery left (0 quanta or fewer).
    pub empty_landings: u32,
    /// The lowest battery a UAV landed with, in quanta (`i32::MAX` before the first landing).
    pub min_landing_battery: i32,
}

impl MissionSummary {
    /// Nothing yet.
    pub const fn new() -> Self {
        Self {
            metrics: Metrics::new(),
            frames: FrameCounts::new(),
            slots: 0,
            shield_overrides: 0,
            faults: 0,
            strandings: 0,
            empty_landings: 0,
            min_landing_battery: i32::MAX,
        }
    }
}

impl Default for MissionSummary {
    fn default() -> Self {
        Self::new()
    }
}

/// Where the grid is on the Earth, for a ground station's map: the BS (the local origin, grid
/// `(0, 0)` in metres) at `lat_e7`, `lon_e7` and `alt_mm` above mean sea level, and the
/// degrees (times 10^7) per metre north and east there: the WGS-84 ellipsoid's meridional and
/// prime-vertical radii of curvature at the origin (a local tangent-plane approximation,
/// within centimetres over a grid of a few kilometres).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GeoOrigin {
    /// Latitude of the BS, degE7.
    pub lat_e7: i32,
    /// Longitude of the BS, degE7.
    pub lon_e7: i32,
    /// Ground altitude at the BS above mean sea level, mm.
    pub alt_mm: i32,
    /// degE7 of latitude per metre north.
    pub lat_e7_per_m: f32,
    /// degE7 of longitude per metre east.
    pub lon_e7_per_m: f32,
}

impl GeoOrigin {
    /// Slots between two `HOME_POSITION`s of each UAV (and slot 0): a ground station that
    /// connects mid-mission learns the homes within this many slots.
    pub const HOME_EVERY: u32 = 15;

    /// The origin at `lat_deg`, `lon_deg` (WGS-84 degrees) and `alt_m` above mean sea level;
    /// `None` for a latitude outside [-85, 85], a longitude outside [-180, 180] or a
    /// non-finite value.
    #[cfg(feature = "host")]
    pub fn from_degrees(lat_deg: f64, lon_deg: f64, alt_m: f64) -> Option<GeoOrigin> {
        if !(lat_deg.is_finite() && lon_deg.is_finite() && alt_m.is_finite())
            || lat_deg.abs() > 85.0
            || lon_deg.abs() > 180.0
            || alt_m.abs() > 100_000.0
        {
            return None;
        }
        // WGS-84: semi-major axis and first eccentricity squared; the meridional radius M
        // (north) and the prime-vertical radius N (east, times cos(lat)) at the origin.
        const A_M: f64 = 6_378_137.0;
        const E2: f64 = 6.694_379_990_141_316e-3;
        let (sin, cos) = lat_deg.to_radians().sin_cos();
        let w = (1.0 - E2 * sin * sin).sqrt();
        let m = A_M * (1.0 - E2) / (w * w * w);
        let n = A_M / w;
        let deg_e7_per_rad = 1e7 * (180.0 / core::f64::consts::PI);
        Some(GeoOrigin {
            lat_e7: (lat_deg * 1e7).round() as i32,
            lon_e7: (lon_deg * 1e7).round() as i32,
            alt_mm: (alt_m * 1000.0).round() as i32,
            lat_e7_per_m: (deg_e7_per_rad / m) as f32,
            lon_e7_per_m: (deg_e7_per_rad / (n * cos)) as f32,
        })
    }

    /// Latitude and longitude (degE7) of the point `north_m`, `east_m` from the BS.
    pub fn lat_lon_e7(&self, north_m: f32, east_m: f32) -> (i32, i32) {
        // Grid offsets are a few km at most: the products are far inside i32 after rounding,
        // and `as` saturates in any case.
        let dlat = round_half_away(north_m * self.lat_e7_per_m);
        let dlon = round_half_away(east_m * self.lon_e7_per_m);
        (
            self.lat_e7.saturating_add(dlat),
            wrap_lon_e7(i64::from(self.lon_e7) + i64::from(dlon)),
        )
    }
}

/// A longitude in degE7 brought back into [-180°, 180°).
fn wrap_lon_e7(v: i64) -> i32 {
    const FULL: i64 = 3_600_000_000;
    let w = (v + FULL / 2).rem_euclid(FULL) - FULL / 2;
    w as i32
}

/// `x` rounded to the nearest whole number, halves away from zero, without `std` (`as`
/// truncates towards zero and saturates; NaN gives 0).
fn round_half_away(x: f32) -> i32 {
    let t = x as i32;
    let frac = x - t as f32;
    if frac >= 0.5 {
        t.saturating_add(1)
    } else if frac <= -0.5 {
        t.saturating_sub(1)
    } else {
        t
    }
}

/// The link of one UAV: its MAVLink sequence counters and its energy since the last charge.
#[derive(Clone, Copy, Debug)]
struct UavLink {
    /// The autopilot's (component 1): heartbeat and telemetry.
    seq: Sequencer,
    /// The companion computer's (component 191), which runs the policy: its commands to the
    /// autopilot.
    companion: Sequencer,
    /// UAV propulsion + relay energy since the last take-off (J).
    energy_j: f32,
    /// Velocity of this slot's move, north and east, cm/s (0 hovering, on the ground, or
    /// without a decision this slot).
    velocity_cm_s: [i16; 2],
    /// The depot the UAV calls home (its `HOME_POSITION`): the nearest depot at the mission
    /// start, the one it flies to while it returns, then the depot it landed on.
    home: [u8; 2],
}

/// Constants of the deployment the frames need.
#[derive(Clone, Copy, Debug)]
struct FrameConsts {
    /// `tau = d_g / v` in ms.
    tau_ms: u32,
    /// Flight height `h_u` (m).
    height_m: f32,
    /// `e_max` (quanta).
    e_max: i32,
    /// Quanta of a hover slot, `ceil(e_F(0))` (for the remaining flight time).
    hover_quanta: i32,
    /// Margin below which the battery reports LOW: twice the recharge threshold.
    low_margin: i32,
    battery_enabled: bool,
}

/// The flight-controller state of the whole fleet (all UAVs in one process). Fixed size.
#[derive(Clone, Debug)]
pub struct FlightController {
    links: [UavLink; MAX_UAVS],
    k: FrameConsts,
    buf: [u8; FRAME_BUF_LEN],
    summary: MissionSummary,
    #[cfg(feature = "ground-station")]
    geo: Option<GeoOrigin>,
}

impl FlightController {
    /// A controller for the fleet of `world`: UAV `u` is MAVLink system `u + 1`, component 1.
    pub fn new(world: &World) -> Self {
        let cfg = world.config();
        let tau_s = cfg.cell_m / cfg.physics.speed_mps;
        let links = core::array::from_fn(|u| UavLink {
            seq: Sequencer::new(sysid(u), consts::MAV_COMP_ID_AUTOPILOT1),
            companion: Sequencer::new(sysid(u), consts::MAV_COMP_ID_ONBOARD_COMPUTER),
            energy_j: 0.0,
            velocity_cm_s: [0; 2],
            home: [0; 2],
        });
        FlightController {
            links,
            k: FrameConsts {
                // Positive and bounded by validation; `as` saturates in any case.
                tau_ms: (tau_s * 1000.0 + 0.5) as u32,
                height_m: cfg.physics.uav_height_m,
                e_max: i32::from(cfg.battery_quanta),
                hover_quanta: world.costs().slot_cost(false, false, 0.0),
                low_margin: world.recharge_threshold().saturating_mul(2),
                battery_enabled: cfg.battery_enabled,
            },
            buf: [0; FRAME_BUF_LEN],
            summary: MissionSummary::new(),
            #[cfg(feature = "ground-station")]
            geo: None,
        }
    }

    /// Also sends what a ground station needs to put the fleet on a map: each UAV's
    /// `HOME_POSITION` (its depot) in slot 0, every [`GeoOrigin::HOME_EVERY`] slots and when
    /// it changes, and
    /// its `GLOBAL_POSITION_INT` after every slot, relative to `origin`. (Feature
    /// `ground-station`, part of `host`: without it the two frames' code is not in the image.)
    #[cfg(feature = "ground-station")]
    pub fn with_ground_station(mut self, origin: GeoOrigin) -> Self {
        self.geo = Some(origin);
        self
    }

    /// The ground station's origin, if its frames are sent.
    #[inline(always)]
    fn geo(&self) -> Option<GeoOrigin> {
        #[cfg(feature = "ground-station")]
        return self.geo;
        #[cfg(not(feature = "ground-station"))]
        return None;
    }

    /// The slot length `tau` in ms (`time_boot_ms` of slot `t` is `t * tau`).
    pub fn tau_ms(&self) -> u32 {
        self.k.tau_ms
    }

    /// What the loop did so far.
    pub fn summary(&self) -> MissionSummary {
        self.summary
    }

    /// One slot of the fleet, see [`FlightController::slot_logged`].
    pub fn slot<P, S>(&mut self, world: &mut World, policy: &mut P, sink: &mut S) -> SlotReport
    where
        P: Policy + ?Sized,
        S: FrameSink + ?Sized,
    {
        self.slot_logged(world, policy, sink, &mut ())
    }

    /// One slot of the fleet, in four phases, UAVs in index order in each:
    ///
    /// 1. telemetry: each UAV's `HEARTBEAT` (its state at the slot start); in slot 0, the
    ///    mission-start `NAV_TAKEOFF` of every UAV that is not on the ground;
    /// 2. decision: each UAV that decides reads the world (its cell and battery, the BS's
    ///    ages and this slot's claims), its policy proposes, the shield
    ///    ([`World::mask`], [`policy_core::ActionMask::shield`]) filters, [`World::act`]
    ///    commands (a proposal made without the mask, [`Policy::decide_unmasked`], is checked
    ///    alone, and the mask computed only to replace it if it is refused); a move sends
    ///    `SET_POSITION_TARGET_LOCAL_NED`, a schedule the uplink grant;
    /// 3. [`World::end_slot`] closes the slot (ages, reward, homing, landing, recharge);
    /// 4. events and battery: `NAV_RETURN_TO_LAUNCH` / `NAV_LAND` / `NAV_TAKEOFF` for the
    ///    UAVs that started homing / landed / took off again, then each UAV's `BATTERY_STATUS`.
    pub fn slot_logged<P, S, L>(
        &mut self,
        world: &mut World,
        policy: &mut P,
        sink: &mut S,
        log: &mut L,
    ) -> SlotReport
    where
        P: Policy + ?Sized,
        S: FrameSink + ?Sized,
        L: MissionLog + ?Sized,
    {
        let t = world.slot();
        let n = world.n_uavs();
        if n > MAX_UAVS {
            self.summary.faults = self.summary.faults.saturating_add(1);
        }
        let n = n.min(MAX_UAVS);

        // 1. Telemetry.
        for u in 0..n {
            let Some(s) = world.uav(u).copied() else {
                continue;
            };
            if let Some(link) = self.links.get_mut(u) {
                link.velocity_cm_s = [0, 0];
                if t == 0 {
                    let cfg = world.config();
                    link.home = policy_core::grid::nearest_depot(cfg.grid_n, cfg.depots, s.cell);
                }
            }
            self.send(u, heartbeat(&s, world.scenario_hash()).into(), sink);
            if let Some(geo) = self.geo() {
                if t % GeoOrigin::HOME_EVERY == 0 {
                    let home = self.home(world, u, &geo);
                    self.send(u, home.into(), sink);
                }
            }
            if t == 0 && !on_ground(&s) {
                if let Some(link) = self.links.get_mut(u) {
                    link.energy_j = 0.0;
                }
                let takeoff = CommandLong::takeoff(sysid(u), self.k.height_m);
                self.send(u, takeoff.into(), sink);
            }
        }

        // 2. Decision and command.
        for u in 0..n {
            if !world.needs_decision(u) {
                continue;
            }
            // A proposal made without the mask (a remote controller's command) is checked alone
            // by `act`. Otherwise, or when `act` refuses it, the mask is computed, the policy
            // asked with it if it has not proposed yet, and the shield filters the proposal.
            let unmasked = policy.decide_unmasked(world, u);
            let checked = unmasked.map(|p| (p, world.act(u, p)));
            let (proposed, action, acted) = match checked {
                Some((p, acted)) if acted != Err(ActError::Illegal) => (p, p, acted),
                _ => {
                    let mask = world.mask(u);
                    let proposed = match unmasked {
                        Some(p) => p,
                        None => policy.decide(world, u, &mask),
                    };
                    let action = mask.shield(proposed);
                    (proposed, action, world.act_with_mask(u, action, &mask))
                }
            };
            if action != proposed {
                self.summary.shield_overrides = self.summary.shield_overrides.saturating_add(1);
            }
            if acted.is_err() {
                self.summary.faults = self.summary.faults.saturating_add(1);
                continue;
            }
            let cell = world.uav(u).map_or([0, 0], |s| s.cell);
            log.action(t, u, action, cell);
            self.command(world, u, t, action, cell, sink);
        }

        // 3. Close the slot.
        let report = world.end_slot();
        self.summary.metrics.record(&report);
        self.summary.slots = self.summary.slots.saturating_add(1);
        log.slot_closed(&report, world);

        // 4. Events and battery.
        let ev = report.events;
        self.summary.strandings = self
            .summary
            .strandings
            .saturating_add(ev.stranded.count_ones());
        for u in 0..n {
            let bit = |set: u8| (set >> u) & 1 == 1;
            let id = sysid(u);
            if bit(ev.started_homing) {
                self.send(u, CommandLong::return_to_launch(id).into(), sink);
            }
            // Returning, home is the depot the shield flies it to (the nearest one, which the
            // first move settles where two are as near): a ground station shows where the
            // return ends. (Only a ground station reads it before the landing.)
            if let Some(s) = world.uav(u).filter(|s| s.status == UavStatus::Homing) {
                if self.geo().is_some() {
                    let cfg = world.config();
                    let depot = policy_core::grid::nearest_depot(cfg.grid_n, cfg.depots, s.cell);
                    self.set_home(world, u, depot, sink);
                }
            }
            if bit(ev.landed) {
                self.send(u, CommandLong::land(id).into(), sink);
                if let Some(s) = world.uav(u) {
                    self.set_home(world, u, s.cell, sink);
                }
                let left = world.uav(u).map_or(0, |s| s.battery);
                self.summary.min_landing_battery = self.summary.min_landing_battery.min(left);
                if left <= 0 {
                    self.summary.empty_landings = self.summary.empty_landings.saturating_add(1);
                }
            }
            if bit(ev.took_off) {
                if let Some(link) = self.links.get_mut(u) {
                    link.energy_j = 0.0;
                }
                // It stood disarmed on the depot (its heartbeat said so): an autopilot takes
                // off only armed.
                self.send(u, CommandLong::arm(id, true).into(), sink);
                self.send(u, CommandLong::takeoff(id, self.k.height_m).into(), sink);
            }
            let Some(s) = world.uav(u).copied() else {
                continue;
            };
            let battery = self.battery(u, &s, world.beta(u));
            self.send(u, battery.into(), sink);
            if let Some(geo) = self.geo() {
                let position = self.global_position(world, u, t, &s, &geo);
                self.send(u, position.into(), sink);
            }
        }
        if report.done {
            self.summary.metrics.end_episode();
        }
        report
    }

    /// The frames of UAV `u`'s command in slot `t`, and its energy bookkeeping.
    fn command<S: FrameSink + ?Sized>(
        &mut self,
        world: &World,
        u: usize,
        t: u32,
        action: Action,
        cell: [u8; 2],
        sink: &mut S,
    ) {
        let cfg = world.config();
        let [gx, gy] = policy_core::grid::cell_offset_m(cfg, cell);
        let moved = action.mv != Move::Hover;
        let scheduled = action.schedule.is_some();
        if let Some(link) = self.links.get_mut(u) {
            link.energy_j += physics::slot_energy_j(cfg, moved, scheduled, gx * gx + gy * gy);
        }
        let id = sysid(u);
        if let Some(link) = self.links.get_mut(u) {
            // cm/s along north (grid +y) and east (grid +x); `as` saturates.
            let v = (cfg.physics.speed_mps * 100.0 + 0.5) as i16;
            link.velocity_cm_s = match action.mv {
                Move::Hover => [0, 0],
                Move::North => [v, 0],
                Move::South => [v.saturating_neg(), 0],
                Move::East => [0, v],
                Move::West => [0, v.saturating_neg()],
            };
        }
        if moved {
            let time_boot_ms = t.wrapping_mul(self.k.tau_ms);
            let target =
                SetPositionTargetLocalNed::cell_move(time_boot_ms, id, gx, gy, self.k.height_m);
            self.send(u, target.into(), sink);
        }
        if let Some(l) = action.schedule {
            self.send(u, CommandLong::uplink_grant(id, u16::from(l)).into(), sink);
        }
    }

    /// Makes `cell` UAV `u`'s home; a change is announced at once (`HOME_POSITION`, with a
    /// ground station), not only at the next periodic one.
    fn set_home<S: FrameSink + ?Sized>(
        &mut self,
        world: &World,
        u: usize,
        cell: [u8; 2],
        sink: &mut S,
    ) {
        let Some(link) = self.links.get_mut(u) else {
            return;
        };
        if link.home == cell {
            return;
        }
        link.home = cell;
        if let Some(geo) = self.geo() {
            let home = self.home(world, u, &geo);
            self.send(u, home.into(), sink);
        }
    }

    /// `HOME_POSITION` of UAV `u`: the depot it calls home (the nearest one at the mission
    /// start, the one it flies to once it returns, then the one it landed on), on the ground.
    fn home(&self, world: &World, u: usize, geo: &GeoOrigin) -> HomePosition {
        let cfg = world.config();
        let depot = self.links.get(u).map_or([0, 0], |l| l.home);
        let [gx, gy] = policy_core::grid::cell_offset_m(cfg, depot);
        let (latitude, longitude) = geo.lat_lon_e7(gy, gx);
        HomePosition {
            latitude,
            longitude,
            altitude: geo.alt_mm,
            x: gy,
            y: gx,
            z: 0.0,
            q: [1.0, 0.0, 0.0, 0.0],
            approach_x: 0.0,
            approach_y: 0.0,
            approach_z: 0.0,
            time_usec: 0,
        }
    }

    /// `GLOBAL_POSITION_INT` of UAV `u` in state `s` after slot `t`: its cell's centre, at the
    /// flight height in the air and on the ground on a depot, and the velocity of the move it
    /// made in the slot.
    fn global_position(
        &self,
        world: &World,
        u: usize,
        t: u32,
        s: &UavState,
        geo: &GeoOrigin,
    ) -> GlobalPositionInt {
        let [gx, gy] = policy_core::grid::cell_offset_m(world.config(), s.cell);
        let (lat, lon) = geo.lat_lon_e7(gy, gx);
        let airborne = !on_ground(s);
        let relative_alt = if airborne {
            (self.k.height_m * 1000.0 + 0.5) as i32
        } else {
            0
        };
        let [vx, vy] = match (airborne, self.links.get(u)) {
            (true, Some(link)) => link.velocity_cm_s,
            _ => [0, 0],
        };
        GlobalPositionInt {
            time_boot_ms: t.wrapping_add(1).wrapping_mul(self.k.tau_ms),
            lat,
            lon,
            alt: geo.alt_mm.saturating_add(relative_alt),
            relative_alt,
            vx,
            vy,
            vz: 0,
            hdg: consts::HEADING_UNKNOWN,
        }
    }

    /// `BATTERY_STATUS` of UAV `u` after the slot (see the crate docs for the fields).
    fn battery(&self, u: usize, s: &UavState, beta: i32) -> BatteryStatus {
        let k = &self.k;
        let level = s.battery.max(0);
        let mut b = BatteryStatus::unknown();
        b.battery_function = consts::MAV_BATTERY_FUNCTION_ALL;
        b.battery_remaining = if k.e_max > 0 {
            (level.saturating_mul(100) / k.e_max).min(100) as i8
        } else {
            -1
        };
        let energy_j = self.links.get(u).map_or(0.0, |l| l.energy_j);
        // hJ, rounded; `as` saturates.
        b.energy_consumed = (energy_j / 100.0 + 0.5) as i32;
        b.time_remaining = if k.battery_enabled && k.hover_quanta > 0 {
            let slots = u32::try_from(level / k.hover_quanta).unwrap_or(0);
            let s = i32::try_from(slots.saturating_mul(k.tau_ms) / 1000).unwrap_or(i32::MAX);
            // 0 means "no estimate" in MAVLink: a battery with less than a hover slot left
            // reports 1 s (an empty one 0, its charge state CRITICAL or EMPTY says the rest).
            if level > 0 {
                s.max(1)
            } else {
                s
            }
        } else {
            0
        };
        b.charge_state = match s.status {
            UavStatus::Charging { .. } => consts::MAV_BATTERY_CHARGE_STATE_CHARGING,
            UavStatus::Homing => consts::MAV_BATTERY_CHARGE_STATE_CRITICAL,
            UavStatus::Flying if beta < k.low_margin => consts::MAV_BATTERY_CHARGE_STATE_LOW,
            UavStatus::Flying => consts::MAV_BATTERY_CHARGE_STATE_OK,
        };
        b
    }

    /// Stamps `msg` with UAV `u`'s next sequence number, encodes it and hands it to `sink`.
    fn send<S: FrameSink + ?Sized>(&mut self, u: usize, msg: Message, sink: &mut S) {
        let Some(link) = self.links.get_mut(u) else {
            self.summary.faults = self.summary.faults.saturating_add(1);
            return;
        };
        // Commands come from the companion computer, addressed to the autopilot; the rest is
        // the autopilot's own telemetry.
        let seq = if is_command(&msg) {
            &mut link.companion
        } else {
            &mut link.seq
        };
        let repr = seq.frame(msg);
        match repr.emit(&mut self.buf) {
            Ok(n) => {
                let bytes = self.buf.get(..n).unwrap_or(&[]);
                sink.frame(&repr, bytes);
                self.summary.frames.add(FrameKind::of(&repr.msg), n);
            }
            Err(_) => self.summary.faults = self.summary.faults.saturating_add(1),
        }
    }
}

/// Whether `msg` is a command (the companion computer's: `COMMAND_LONG`,
/// `SET_POSITION_TARGET_LOCAL_NED`).
pub const fn is_command(msg: &Message) -> bool {
    matches!(
        msg,
        Message::CommandLong(_) | Message::SetPositionTargetLocalNed(_)
    )
}

/// MAVLink system id of UAV `u` (`u + 1`; 0 is the broadcast address).
pub const fn sysid(u: usize) -> u8 {
    (u as u8).wrapping_add(1)
}

/// UAV index of MAVLink system `sysid` (`None` for 0, the broadcast address).
pub const fn uav_index(sysid: u8) -> Option<usize> {
    match sysid.checked_sub(1) {
        Some(u) => Some(u as usize),
        None => None,
    }
}

fn on_ground(s: &UavState) -> bool {
    matches!(s.status, UavStatus::Charging { .. })
}

/// The heartbeat of a UAV in state `s`: ACTIVE and armed in flight, CRITICAL while the
/// shield flies it home, STANDBY and disarmed while it charges on a depot; `custom_mode` is
/// the scenario hash (the frame file names its scenario).
fn heartbeat(s: &UavState, scenario_hash: u32) -> Heartbeat {
    let (base, state) = heartbeat_mode(s.status);
    Heartbeat::quadrotor(base, state, scenario_hash)
}

/// `base_mode` and `system_status` of a UAV's `HEARTBEAT` in `status`.
pub const fn heartbeat_mode(status: UavStatus) -> (u8, u8) {
    match status {
        UavStatus::Flying => (BASE_MODE_AIRBORNE, consts::MAV_STATE_ACTIVE),
        UavStatus::Homing => (BASE_MODE_AIRBORNE, consts::MAV_STATE_CRITICAL),
        UavStatus::Charging { .. } => (BASE_MODE_GROUND, consts::MAV_STATE_STANDBY),
    }
}

/// The status an event command of the loop leads to: `NAV_LAND` on the depot, `NAV_TAKEOFF`
/// flying, `NAV_RETURN_TO_LAUNCH` homing; other commands change none.
pub const fn status_after(command: u16) -> Option<UavStatus> {
    match command {
        consts::MAV_CMD_NAV_LAND => Some(UavStatus::Charging { left: 0 }),
        consts::MAV_CMD_NAV_TAKEOFF => Some(UavStatus::Flying),
        consts::MAV_CMD_NAV_RETURN_TO_LAUNCH => Some(UavStatus::Homing),
        _ => None,
    }
}

/// Starts a mission (or episode) the way `policy_core::policy::run_episode` does: the world,
/// then the policy, reset with `seed`.
pub fn start_mission<P: Policy + ?Sized>(world: &mut World, policy: &mut P, seed: u64) {
    world.reset(seed);
    policy.reset(world, seed);
}

/// Runs the flight-controller loop until the world reports the end of the mission (call
/// [`start_mission`] first). Allocation-free: everything lives on the stack or in `world`,
/// `policy` and `sink`.
pub fn run_mission<P, S>(world: &mut World, policy: &mut P, sink: &mut S) -> MissionSummary
where
    P: Policy + ?Sized,
    S: FrameSink + ?Sized,
{
    run_mission_logged(world, policy, sink, &mut ())
}

/// [`run_mission`] with a [`MissionLog`].
pub fn run_mission_logged<P, S, L>(
    world: &mut World,
    policy: &mut P,
    sink: &mut S,
    log: &mut L,
) -> MissionSummary
where
    P: Policy + ?Sized,
    S: FrameSink + ?Sized,
    L: MissionLog + ?Sized,
{
    run_mission_with(FlightController::new(world), world, policy, sink, log)
}

/// [`run_mission_logged`] on the controller `fc` (for one with a ground station).
pub fn run_mission_with<P, S, L>(
    mut fc: FlightController,
    world: &mut World,
    policy: &mut P,
    sink: &mut S,
    log: &mut L,
) -> MissionSummary
where
    P: Policy + ?Sized,
    S: FrameSink + ?Sized,
    L: MissionLog + ?Sized,
{
    while !world.is_done() {
        fc.slot_logged(world, policy, sink, log);
    }
    fc.summary()
}

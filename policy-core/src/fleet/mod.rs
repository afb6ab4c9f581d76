//! A flight controller's view of the fleet, built only from decoded MAVLink telemetry
//! (docs/DESIGN.md §7, "The telemetry link").
//!
//! A flight controller has no [`World`]: it has its autopilot's position and battery, the
//! other UAVs' broadcasts and what the base station announces. [`FleetView`] keeps a replica
//! world that it fills from those messages only, so that the observation, the shield's mask
//! and every policy work on it unchanged:
//!
//! | source | message | what the view takes |
//! |---|---|---|
//! | own autopilot | `LOCAL_POSITION_NED` (`time_boot_ms` = slot × tau, `x` north = grid y, `y` east = grid x, m from the BS) | own cell |
//! | every UAV (own included) | `TUNNEL`, [`payload::KIND_UAV_STATE`] | cell, battery in quanta, status |
//! | base station | `TUNNEL`, [`payload::KIND_BASE_STATION`] | mission seed, slot, cluster ages, this slot's claims, whose turn it is |
//!
//! Messages are ordered by their slot (and, within a slot, a UAV's report after it acted
//! replaces the one from before): an older one than the view holds is ignored, so duplicated
//! and reordered frames change nothing. A new mission seed resets the replica.
//!
//! # Stale or missing telemetry
//!
//! At its turn in slot `t` the view decides with the policy only when everything is of slot
//! `t`; otherwise:
//!
//! - cluster ages of an older slot (a base-station chunk lost): the policy's move, but **no
//!   uplink grant** ([`DecisionKind::NoGrant`]): the view never grants on stale ages;
//! - own position or own battery not of slot `t`: **hold** ([`DecisionKind::Hold`]): hover,
//!   no grant;
//! - own battery older than [`ViewConfig::stale_battery_slots`] slots (or never received):
//!   **return home** ([`DecisionKind::Home`]): one cell towards the nearest depot, no grant.
//!
//! Without a turn (a silent base station) the view does not decide at all; the vehicle holds
//! its last set-point, and whoever flies it (the plant) shields what it does.

pub mod payload;

use crate::deployment::Deployment;
use crate::policy::{step_toward, Policy};
use crate::shield::{Action, Move};
use crate::wire::{
    FrameRepr, LocalPositionNed, Message, RawFrame, Sequencer, Tunnel, WireError,
    TUNNEL_PAYLOAD_LEN,
};
use crate::world::{EpisodeMode, UavStatus, World};
use crate::{ConfigError, MAX_CLUSTERS, MAX_UAVS};
use payload::{BaseStation, BaseStationChunk, UavReport, BASE_STATION_SYSID, NO_TURN};

/// How a view is set up.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ViewConfig {
    /// The UAV this flight controller flies (index; MAVLink system `me + 1`).
    pub me: u8,
    /// The battery reserve, as the plant's shield has it (`None`: the mode's default).
    pub reserve_percent: Option<u8>,
    /// Weight of the power term (the replica's reward; policies carry their own).
    pub lambda: f32,
    /// Return home when the own battery report is older than this many slots.
    pub stale_battery_slots: u32,
}

impl ViewConfig {
    /// The defaults for UAV `me`: the mode's reserve, `lambda` 0, home after 3 slots
    /// without a battery report.
    pub const fn new(me: u8) -> Self {
        ViewConfig {
            me,
            reserve_percent: None,
            lambda: 0.0,
            stale_battery_slots: DEFAULT_STALE_BATTERY_SLOTS,
        }
    }
}

/// The messages a flight controller reads from the telemetry link (their `BIT`s):
/// [`FleetView::on_raw`] reads these and refuses the others, and a decoder of only these
/// ([`crate::wire::Decoder::decode_only`]) feeds [`FleetView::on_frame`]; either way the
/// other decoders stay out of the image.
pub const TELEMETRY_MESSAGES: u32 = LocalPositionNed::BIT | crate::wire::Tunnel::BIT;

/// The bits `first .. first + n` of a `u64` (those below 64).
fn bit_range(first: usize, n: usize) -> u64 {
    use crate::shield::cluster_set;
    cluster_set(first.saturating_add(n)) & !cluster_set(first)
}

/// Slots without an own battery report after which the view flies home.
pub const DEFAULT_STALE_BATTERY_SLOTS: u32 = 3;

/// Where a decision came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum DecisionKind {
    /// The policy's, through the shield.
    Policy,
    /// The policy's move without its grant: the ages were stale.
    NoGrant,
    /// Hover without a grant: own position or battery not of this slot.
    Hold,
    /// One cell towards the nearest depot: no battery report for too long.
    Home,
}

/// One decision of the view.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Decision {
    /// The slot it is for.
    pub slot: u32,
    /// The action to command.
    pub action: Action,
    /// The own cell after the action's move.
    pub target: [u8; 2],
    /// Where it came from.
    pub kind: DecisionKind,
}

/// What the view saw and did, for the mission summary.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ViewCounters {
    /// Frames applied.
    pub applied: u32,
    /// Frames older than what the view holds (duplicates, reordered), or not for it.
    pub ignored: u32,
    /// Frames of a known message whose content made no sense (bad payload, cell off the
    /// grid, unknown UAV).
    pub malformed: u32,
    /// Decisions with the policy.
    pub decisions: u32,
    /// Decisions the shield changed (the policy proposed an illegal action).
    pub shield_overrides: u32,
    /// Grants dropped because the ages were stale.
    pub no_grant: u32,
    /// Holds.
    pub holds: u32,
    /// Returns home.
    pub homes: u32,
}

impl ViewCounters {
    /// Adds another view's counts (a fleet's sum).
    pub fn add(&mut self, o: &ViewCounters) {
        self.applied = self.applied.saturating_add(o.applied);
        self.ignored = self.ignored.saturating_add(o.ignored);
        self.malformed = self.malformed.saturating_add(o.malformed);
        self.decisions = self.decisions.saturating_add(o.decisions);
        self.shield_overrides = self.shield_overrides.saturating_add(o.shield_overrides);
        self.no_grant = self.no_grant.saturating_add(o.no_grant);
        self.holds = self.holds.saturating_add(o.holds);
        self.homes = self.homes.saturating_add(o.homes);
    }
}

/// The ordering key of a UAV report: slot, then before / after acting.
fn report_key(slot: u32, acted: bool) -> u64 {
    u64::from(slot) << 1 | u64::from(acted)
}

/// A flight controller's replica of the fleet, from telemetry only (see the module docs).
#[derive(Clone, Debug)]
pub struct FleetView {
    world: World,
    cfg: ViewConfig,
    tau_ms: u32,
    /// The mission the replica holds (`None` before the first base-station broadcast).
    seed: Option<u64>,
    /// Newest base-station slot.
    bs_slot: u32,
    /// Clusters whose age is of `bs_slot` (bit `l`).
    ages_have: u64,
    /// Newest own-position slot.
    pos_slot: Option<u32>,
    /// Newest report key of each UAV.
    report: [Option<u64>; MAX_UAVS],
    /// A turn of this slot is waiting for [`FleetView::decide`].
    turn: Option<u32>,
    /// The last decision (re-sent for a duplicated turn, never decided twice).
    last: Option<Decision>,
    /// The mission started and the policy has not been reset for it.
    reset_pending: bool,
    /// The mission start's states arrived (a base-station chunk after the own report): the
    /// policy can be reset on them.
    reset_ready: bool,
    /// Missions started (new seeds seen).
    missions: u32,
    counters: ViewCounters,
}

impl FleetView {
    /// A view of `dep`'s fleet in `mode`, for `cfg.me`.
    pub fn new(dep: &Deployment, mode: EpisodeMode, cfg: ViewConfig) -> Result<Self, ConfigError> {
        let mut world = World::new(dep, mode)?;
        world.set_reserve_percent(cfg.reserve_percent)?;
        world.set_lambda(cfg.lambda);
        let c = world.config();
        let tau_s = c.cell_m / c.physics.speed_mps;
        Ok(FleetView {
            world,
            cfg,
            tau_ms: (tau_s * 1000.0 + 0.5) as u32,
            seed: None,
            bs_slot: 0,
            ages_have: 0,
            pos_slot: None,
            report: [None; MAX_UAVS],
            turn: None,
            last: None,
            reset_pending: false,
            reset_ready: false,
            missions: 0,
            counters: ViewCounters::default(),
        })
    }

    /// The replica (what the policy decides on).
    pub fn world(&self) -> &World {
        &self.world
    }

    /// The UAV this view flies.
    pub fn me(&self) -> usize {
        usize::from(self.cfg.me)
    }

    /// What the view saw and did.
    pub fn counters(&self) -> ViewCounters {
        self.counters
    }

    /// The slot length tau in ms (`LOCAL_POSITION_NED.time_boot_ms` of slot `t` is `t` tau).
    pub fn tau_ms(&self) -> u32 {
        self.tau_ms
    }

    /// Missions started so far: each new seed a base station announces starts one.
    pub fn missions(&self) -> u32 {
        self.missions
    }

    /// The mission seed, once a base station announced one.
    pub fn seed(&self) -> Option<u64> {
        self.seed
    }

    /// Applies one decoded frame.
    pub fn on_frame(&mut self, f: &FrameRepr) {
        let applied = match &f.msg {
            Message::Tunnel(t) => match t.payload.get(..usize::from(t.payload_length)) {
                Some(p) => self.on_tunnel(f.sysid, t.payload_type, p),
                None => Applied::Malformed,
            },
            Message::LocalPositionNed(p) => self.on_local_position(f.sysid, p),
            _ => Applied::Ignored,
        };
        self.count(applied);
    }

    /// Applies one checked frame not decoded yet ([`crate::wire::Decoder::decode_raw`]) as
    /// [`FleetView::on_frame`] applies it decoded, without the copies of a decoded `TUNNEL`
    /// (its payload is read where it lies). A message outside [`TELEMETRY_MESSAGES`] is
    /// [`WireError::UnknownMessage`] and not counted, as a decoder of only those reports it.
    pub fn on_raw(&mut self, f: &RawFrame<'_>) -> Result<(), WireError> {
        let applied = match f.msg_id {
            Tunnel::ID => {
                let mut buf = [0u8; TUNNEL_PAYLOAD_LEN];
                match Tunnel::payload_of(f.payload, &mut buf) {
                    Some((payload_type, p)) => self.on_tunnel(f.sysid, payload_type, p),
                    None => Applied::Malformed,
                }
            }
            LocalPositionNed::ID => {
                self.on_local_position(f.sysid, &LocalPositionNed::decode(f.payload))
            }
            id => return Err(WireError::UnknownMessage(id)),
        };
        self.count(applied);
        Ok(())
    }

    fn count(&mut self, applied: Applied) {
        let c = &mut self.counters;
        match applied {
            Applied::Yes => c.applied = c.applied.saturating_add(1),
            Applied::Ignored => c.ignored = c.ignored.saturating_add(1),
            Applied::Malformed => c.malformed = c.malformed.saturating_add(1),
        }
    }

    /// A `TUNNEL` from `sysid`: `payload_type` and its first `payload_length` bytes.
    fn on_tunnel(&mut self, sysid: u8, payload_type: u16, payload: &[u8]) -> Applied {
        if sysid == BASE_STATION_SYSID {
            return match BaseStation::from_payload(payload_type, payload) {
                Some(bs) => self.on_base_station(&bs),
                None => Applied::Malformed,
            };
        }
        match UavReport::from_payload(payload_type, payload) {
            Some(r) if usize::from(r.uav) + 1 == usize::from(sysid) => self.on_report(&r),
            _ => Applied::Malformed,
        }
    }

    /// A `LOCAL_POSITION_NED` from `sysid`: the own autopilot's is the own position.
    fn on_local_position(&mut self, sysid: u8, p: &LocalPositionNed) -> Applied {
        if usize::from(sysid) == self.me() + 1 {
            self.on_position(p.time_boot_ms, p.x, p.y)
        } else {
            Applied::Ignored
        }
    }

    fn on_base_station(&mut self, bs: &BaseStation) -> Applied {
        if usize::from(bs.clusters) != self.world.n_clusters() {
            return Applied::Malformed;
        }
        if self.seed != Some(bs.seed) {
            // A new mission: forget everything of the last one.
            self.world.reset(bs.seed);
            self.seed = Some(bs.seed);
            self.bs_slot = bs.slot;
            self.ages_have = 0;
            self.pos_slot = None;
            self.report = [None; MAX_UAVS];
            self.turn = None;
            self.last = None;
            self.reset_pending = true;
            self.reset_ready = false;
            self.missions = self.missions.saturating_add(1);
            self.world.sync_slot(bs.slot, 0);
        }
        if bs.slot < self.bs_slot {
            return Applied::Ignored;
        }
        if bs.slot > self.bs_slot {
            self.bs_slot = bs.slot;
            self.ages_have = 0;
            self.world.sync_slot(bs.slot, 0);
        }
        // Claims only grow within a slot: a late chunk cannot take one back.
        let claimed = self.world.claimed() | bs.claimed;
        self.world.sync_slot(bs.slot, claimed);
        let n = usize::from(bs.count);
        let set = self
            .world
            .sync_ages(usize::from(bs.first), bs.ages.get(..n).unwrap_or(&[]));
        self.ages_have |= bit_range(usize::from(bs.first), set);
        if bs.turn != NO_TURN && usize::from(bs.turn) == self.me() {
            self.turn = Some(bs.slot);
        }
        // The announcement ends with the base station's chunks again, after the states.
        if self.reset_pending && self.report.get(self.me()).copied().flatten().is_some() {
            self.reset_ready = true;
        }
        Applied::Yes
    }

    fn on_report(&mut self, r: &UavReport) -> Applied {
        let u = usize::from(r.uav);
        let Some(last) = self.report.get(u).copied() else {
            return Applied::Malformed;
        };
        let n = self.world.config().grid_n;
        if r.cell[0] >= n || r.cell[1] >= n {
            return Applied::Malformed;
        }
        let key = report_key(r.slot, r.acted);
        if last.is_some_and(|k| key < k) {
            return Applied::Ignored;
        }
        // The own cell of this slot comes from the autopilot's position once it arrived.
        let cell = match self.world.uav(u) {
            Some(s) if u == self.me() && self.pos_slot == Some(r.slot) && !r.acted => s.cell,
            _ => r.cell,
        };
        if !self.world.sync_uav(u, cell, r.battery, r.status) {
            return Applied::Malformed;
        }
        if let Some(k) = self.report.get_mut(u) {
            *k = Some(key);
        }
        Applied::Yes
    }

    fn on_position(&mut self, time_boot_ms: u32, north_m: f32, east_m: f32) -> Applied {
        if self.tau_ms == 0 {
            return Applied::Malformed;
        }
        let slot = time_boot_ms / self.tau_ms;
        if self.pos_slot.is_some_and(|s| slot < s) {
            return Applied::Ignored;
        }
        let Some(cell) = crate::grid::cell_at_offset_m(self.world.config(), [east_m, north_m])
        else {
            return Applied::Malformed;
        };
        let me = self.me();
        let Some(s) = self.world.uav(me).copied() else {
            return Applied::Malformed;
        };
        if !self.world.sync_uav(me, cell, s.battery, s.status) {
            return Applied::Malformed;
        }
        self.pos_slot = Some(slot);
        Applied::Yes
    }

    /// Resets `policy` for the view's mission, once per mission: when the mission start's
    /// announcement is complete (its base-station chunks came again after the states, so the
    /// policy plans on the fleet as it starts). Returns whether it did. A flight controller
    /// calls it after each frame or batch of frames, before [`FleetView::decide`]; a turn that
    /// comes without a complete announcement (it was lost) resets the policy on what the
    /// view holds then.
    pub fn reset_policy<P: Policy + ?Sized>(&mut self, policy: &mut P) -> bool {
        if self.reset_ready {
            self.force_reset(policy)
        } else {
            false
        }
    }

    fn force_reset<P: Policy + ?Sized>(&mut self, policy: &mut P) -> bool {
        match (self.reset_pending, self.seed) {
            (true, Some(seed)) => {
                self.reset_pending = false;
                self.reset_ready = false;
                policy.reset(&self.world, seed);
                true
            }
            _ => false,
        }
    }

    /// The decision of a turn the base station gave this UAV (`None` without a new turn; a
    /// repeated turn of a slot already decided gives that decision again).
    pub fn decide<P: Policy + ?Sized>(&mut self, policy: &mut P) -> Option<Decision> {
        let t = self.turn.take()?;
        if let Some(d) = self.last.filter(|d| d.slot == t) {
            return Some(d);
        }
        // A turn can come before the mission start's frames did (those were lost).
        self.force_reset(policy);
        let me = self.me();
        let s = self.world.uav(me).copied()?;
        let battery_age = self
            .report
            .get(me)
            .copied()
            .flatten()
            .map(|k| t.saturating_sub((k >> 1) as u32));
        let position_fresh = self.pos_slot == Some(t);
        let n = self.world.config().grid_n;
        let hover = Action {
            mv: Move::Hover,
            schedule: None,
        };
        let c = &mut self.counters;
        let (action, kind) = match battery_age {
            None => (self.home_action(s.cell), DecisionKind::Home),
            Some(a) if a > self.cfg.stale_battery_slots => {
                (self.home_action(s.cell), DecisionKind::Home)
            }
            Some(a) if a > 0 || !position_fresh => (hover, DecisionKind::Hold),
            Some(_) => {
                let mask = self.world.mask(me);
                let proposed = policy.decide(&self.world, me, &mask);
                let mut action = mask.shield(proposed);
                c.decisions = c.decisions.saturating_add(1);
                if action != proposed {
                    c.shield_overrides = c.shield_overrides.saturating_add(1);
                }
                let all_ages = crate::shield::cluster_set(self.world.n_clusters());
                let ages_fresh = self.bs_slot == t && self.ages_have & all_ages == all_ages;
                if action.schedule.is_some() && !ages_fresh {
                    action = mask.shield(Action {
                        mv: action.mv,
                        schedule: None,
                    });
                    (action, DecisionKind::NoGrant)
                } else {
                    (action, DecisionKind::Policy)
                }
            }
        };
        let c = &mut self.counters;
        match kind {
            DecisionKind::Policy => {}
            DecisionKind::NoGrant => c.no_grant = c.no_grant.saturating_add(1),
            DecisionKind::Hold => c.holds = c.holds.saturating_add(1),
            DecisionKind::Home => c.homes = c.homes.saturating_add(1),
        }
        let target = action.mv.apply(s.cell, n).unwrap_or(s.cell);
        let d = Decision {
            slot: t,
            action,
            target,
            kind,
        };
        self.last = Some(d);
        Some(d)
    }

    /// One cell towards the nearest depot (hover on it), no grant.
    fn home_action(&self, cell: [u8; 2]) -> Action {
        let cfg = self.world.config();
        let depot = crate::grid::nearest_depot(cfg.grid_n, cfg.depots, cell);
        let mv = step_toward(cell, depot, 0x1F, cfg.grid_n).unwrap_or(Move::Hover);
        Action { mv, schedule: None }
    }
}

/// One frame of [`telemetry_for`], not encoded yet.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Telemetry<'a> {
    /// A UAV's state broadcast, in a `TUNNEL` (target 0, component 0, payload type
    /// [`payload::TUNNEL_PAYLOAD_TYPE`]).
    Report(UavReport),
    /// A chunk of the base station's broadcast, in a `TUNNEL` as a report.
    BaseStation(BaseStationChunk<'a>),
    /// The UAV's own `LOCAL_POSITION_NED`.
    Position(LocalPositionNed),
}

impl Telemetry<'_> {
    /// The message.
    pub fn message(&self) -> Message {
        match self {
            Telemetry::Report(r) => Message::Tunnel(r.to_tunnel()),
            Telemetry::BaseStation(c) => Message::Tunnel(c.to_tunnel()),
            Telemetry::Position(p) => Message::LocalPositionNed(*p),
        }
    }

    /// Writes its frame from `seq` to the front of `buf`: [`Sequencer::emit`] of
    /// [`Telemetry::message`], a `TUNNEL`'s payload written straight into the frame
    /// ([`Sequencer::emit_tunnel_with`]; `buf` must hold the frame of a whole payload field,
    /// 145 bytes).
    pub fn emit(&self, seq: &mut Sequencer, buf: &mut [u8]) -> Result<usize, WireError> {
        const TYPE: u16 = payload::TUNNEL_PAYLOAD_TYPE;
        match self {
            Telemetry::Report(r) => seq.emit_tunnel_with(TYPE, [0, 0], |f| r.write_into(f), buf),
            Telemetry::BaseStation(c) => {
                seq.emit_tunnel_with(TYPE, [0, 0], |f| c.write_into(f), buf)
            }
            Telemetry::Position(p) => seq.emit(&Message::LocalPositionNed(*p), buf),
        }
    }
}

/// The frames a plant sends UAV `u`'s flight controller, each as `(sender system id,
/// frame)` to `emit`: every UAV's [`UavReport`] (its state now), `u`'s `LOCAL_POSITION_NED`
/// and the base station's chunks. For a turn (`turn` true) the base station's chunks come
/// last, the turn in the last one, so that the controller decides with everything of the
/// turn; an announcement (`turn` false: the mission start) sends them first, so that a new
/// mission's seed resets the view before the states of that mission arrive, and again last,
/// which tells the view that the states are complete (it resets its policy then). `seed` is
/// the mission's, `tau_ms` the slot length.
pub fn telemetry_for(
    world: &World,
    u: usize,
    seed: u64,
    turn: bool,
    tau_ms: u32,
    mut emit: impl FnMut(u8, Telemetry<'_>),
) {
    if !turn {
        base_station_chunks(world, u, seed, false, &mut emit);
    }
    let t = world.slot();
    let cfg = world.config();
    for (v, s) in world.uavs().iter().enumerate() {
        let r = UavReport {
            slot: t,
            uav: v as u8,
            cell: s.cell,
            battery: s.battery,
            status: s.status,
            acted: s.acted,
        };
        emit((v as u8).wrapping_add(1), Telemetry::Report(r));
    }
    if let Some(s) = world.uav(u) {
        let [gx, gy] = crate::grid::cell_offset_m(cfg, s.cell);
        let airborne = !matches!(s.status, UavStatus::Charging { .. });
        let p = LocalPositionNed {
            time_boot_ms: t.wrapping_mul(tau_ms),
            x: gy,
            y: gx,
            z: if airborne {
                -cfg.physics.uav_height_m
            } else {
                0.0
            },
            vx: 0.0,
            vy: 0.0,
            vz: 0.0,
        };
        emit((u as u8).wrapping_add(1), Telemetry::Position(p));
    }
    base_station_chunks(world, u, seed, turn, &mut emit);
}

/// The base station's broadcast of `world`'s slot, in chunks; the turn of `u` (with `turn`)
/// in the last one.
fn base_station_chunks(
    world: &World,
    u: usize,
    seed: u64,
    turn: bool,
    emit: &mut impl FnMut(u8, Telemetry<'_>),
) {
    let ages = world.ages();
    let l = ages.len();
    let chunks = l.div_ceil(payload::AGES_PER_CHUNK).max(1);
    for c in 0..chunks {
        let first = c * payload::AGES_PER_CHUNK;
        let part = ages
            .get(first..l.min(first + payload::AGES_PER_CHUNK))
            .unwrap_or(&[]);
        let chunk = BaseStationChunk {
            seed,
            slot: world.slot(),
            claimed: world.claimed(),
            turn: if turn && c + 1 == chunks {
                u as u8
            } else {
                NO_TURN
            },
            clusters: l as u8,
            first: first as u8,
            ages: part,
        };
        emit(BASE_STATION_SYSID, Telemetry::BaseStation(chunk));
    }
}

enum Applied {
    Yes,
    Ignored,
    Malformed,
}

const _: () = assert!(MAX_CLUSTERS <= 64);

#[cfg(test)]
mod tests;

//! The flight controller of one UAV behind the wire: MAVLink bytes in, MAVLink bytes out.
//!
//! `no_std` and allocation-free, like [`crate::fc`]. A [`UavController`] sees nothing but the
//! bytes its link delivers: it decodes them ([`policy_core::wire::Decoder`]), keeps its
//! [`FleetView`] of the fleet, and when the base station gives it a turn it decides with its
//! own policy through the shield on that view and answers with its command:
//!
//! | command | message | fields |
//! |---|---|---|
//! | a grant (first) | `COMMAND_LONG` `MAV_CMD_USER_1` | `param1` cluster, `param2` the slot |
//! | every decision (last: it ends the answer) | `SET_POSITION_TARGET_LOCAL_NED` | the cell after the move (the own cell for hovering), as [`SetPositionTargetLocalNed::cell_move`]; `time_boot_ms` = slot × tau (the plant takes only the answer of the slot it asked) |
//!
//! The controller is its UAV's companion computer: MAVLink system `u + 1`, component
//! `MAV_COMP_ID_ONBOARD_COMPUTER` (191), its commands addressed to the UAV's autopilot
//! (component 1), which the plant plays. The plant ([`crate::plant`]) applies the command
//! only after checking it.
#![deny(
    clippy::std_instead_of_core,
    clippy::alloc_instead_of_core,
    clippy::indexing_slicing,
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic
)]

use policy_core::fleet::{Decision, FleetView, ViewConfig, ViewCounters};
use policy_core::policy::Policy;
use policy_core::wire::{
    consts, CommandLong, Decoder, Message, Sequencer, SetPositionTargetLocalNed, WireError,
};
use policy_core::world::EpisodeMode;
use policy_core::{ConfigError, Deployment};

use crate::fc::{sysid, FrameSink, FRAME_BUF_LEN};

/// What a controller counted besides its view's counters.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LinkCounters {
    /// Frames decoded.
    pub frames_in: u32,
    /// Bytes or frames the decoder refused (bad CRC, bad length, unknown message).
    pub bad_frames: u32,
    /// Command frames sent.
    pub frames_out: u32,
}

impl LinkCounters {
    /// Adds another controller's counts (a fleet's sum).
    pub fn add(&mut self, o: &LinkCounters) {
        self.frames_in = self.frames_in.saturating_add(o.frames_in);
        self.bad_frames = self.bad_frames.saturating_add(o.bad_frames);
        self.frames_out = self.frames_out.saturating_add(o.frames_out);
    }
}

/// The flight controller of one UAV (see the module docs).
#[derive(Clone, Debug)]
pub struct UavController<P: Policy> {
    view: FleetView,
    policy: P,
    decoder: Decoder,
    seq: Sequencer,
    buf: [u8; FRAME_BUF_LEN],
    height_m: f32,
    counters: LinkCounters,
}

impl<P: Policy> UavController<P> {
    /// The controller of UAV `cfg.me` of `dep`'s fleet in `mode`, deciding with `policy`.
    pub fn new(
        dep: &Deployment,
        mode: EpisodeMode,
        cfg: ViewConfig,
        policy: P,
    ) -> Result<Self, ConfigError> {
        let view = FleetView::new(dep, mode, cfg)?;
        let height_m = view.world().config().physics.uav_height_m;
        Ok(UavController {
            view,
            policy,
            decoder: Decoder::new(),
            // The companion computer of the UAV, commanding its autopilot (component 1).
            seq: Sequencer::new(
                sysid(usize::from(cfg.me)),
                consts::MAV_COMP_ID_ONBOARD_COMPUTER,
            ),
            buf: [0; FRAME_BUF_LEN],
            height_m,
            counters: LinkCounters::default(),
        })
    }

    /// The view.
    pub fn view(&self) -> &FleetView {
        &self.view
    }

    /// What the view saw and did.
    pub fn view_counters(&self) -> ViewCounters {
        self.view.counters()
    }

    /// What the link delivered and what the controller sent.
    pub fn link_counters(&self) -> LinkCounters {
        self.counters
    }

    /// Takes the bytes the link delivered; when they end a turn, decides and hands the
    /// command's frames to `out`. Returns the decision, if one was made.
    pub fn on_bytes<S: FrameSink + ?Sized>(
        &mut self,
        bytes: &[u8],
        out: &mut S,
    ) -> Option<Decision> {
        // Undecoded frames, read by the view where they lie (a decoded `TUNNEL` would be
        // copied whole, several times); those of other messages are refused as a decoder of
        // the telemetry messages only refuses them.
        let (view, counters) = (&mut self.view, &mut self.counters);
        self.decoder
            .decode_raw(bytes, |r| match r.and_then(|f| view.on_raw(&f)) {
                Ok(()) => counters.frames_in = counters.frames_in.saturating_add(1),
                Err(_) => counters.bad_frames = counters.bad_frames.saturating_add(1),
            });
        self.view.reset_policy(&mut self.policy);
        let d = self.view.decide(&mut self.policy)?;
        self.command(&d, out);
        Some(d)
    }

    /// Announces the controller on its link: its `HEARTBEAT` (a companion computer's, standby,
    /// with the scenario hash of its deployment), in its own sequence.
    pub fn announce<S: FrameSink + ?Sized>(&mut self, scenario_hash: u32, out: &mut S) {
        let hb = policy_core::wire::Heartbeat::companion(consts::MAV_STATE_STANDBY, scenario_hash);
        self.send(hb.into(), out);
    }

    /// The answer to a turn: the grant, if any, then the set-point, which ends the answer (a
    /// plant reading a serial line stops at it).
    fn command<S: FrameSink + ?Sized>(&mut self, d: &Decision, out: &mut S) {
        let id = sysid(self.view.me());
        if let Some(l) = d.action.schedule {
            let grant = CommandLong::new(
                id,
                consts::MAV_COMP_ID_AUTOPILOT1,
                consts::MAV_CMD_USER_1,
                // The slot is exact in f32 below 2^24 (a 46-day mission at 4 s slots).
                [f32::from(l), d.slot as f32, 0.0, 0.0, 0.0, 0.0, 0.0],
            );
            self.send(grant.into(), out);
        }
        let [gx, gy] = policy_core::grid::cell_offset_m(self.view.world().config(), d.target);
        let time_boot_ms = d.slot.wrapping_mul(self.view.tau_ms());
        let target = SetPositionTargetLocalNed::cell_move(time_boot_ms, id, gx, gy, self.height_m);
        self.send(target.into(), out);
    }

    fn send<S: FrameSink + ?Sized>(&mut self, msg: Message, out: &mut S) {
        let repr = self.seq.frame(msg);
        let r: Result<usize, WireError> = repr.emit(&mut self.buf);
        if let Ok(n) = r {
            out.frame(&repr, self.buf.get(..n).unwrap_or(&[]));
            self.counters.frames_out = self.counters.frames_out.saturating_add(1);
        }
    }
}

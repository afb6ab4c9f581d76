//! MAVLink 2 frames for the common-dialect messages the project sends (docs/DESIGN.md §7).
//!
//! `no_std`, allocation-free and panic-free: every input is checked once and bad input is a
//! [`WireError`]. The layout follows smoltcp's wire modules: [`Frame`] is a checked view of
//! the bytes, [`FrameRepr`] the decoded form with [`FrameRepr::emit`] /
//! [`FrameRepr::buffer_len`], and [`Decoder`] turns a byte stream into frames.
//!
//! # Framing
//!
//! MAVLink 2 only: start byte `0xFD`, 10-byte header, payload, CRC-16/MCRF4XX (X.25) over
//! header bytes 1..10 and the payload followed by the message's CRC_EXTRA. Payloads are
//! zero-truncated on emit (trailing zero bytes dropped, at least one byte kept) and
//! zero-extended on parse, so stock tools (pymavlink, QGroundControl, MAVProxy) and this
//! decoder read each other's frames. Signed frames (any `incompat_flags`) are rejected as
//! [`WireError::Unsupported`]; `compat_flags` are ignored. Messages other than those below
//! (and `GLOBAL_POSITION_INT` and `HOME_POSITION` for a ground station) are
//! [`WireError::UnknownMessage`].
//!
//! # Message mapping
//!
//! Every UAV is one MAVLink system: its frames carry its own system id (UAV index + 1;
//! id 0 is MAVLink's broadcast address) and component id 1
//! ([`consts::MAV_COMP_ID_AUTOPILOT1`]), with one [`Sequencer`] per system id.
//!
//! | When | Message | Fields |
//! |---|---|---|
//! | every slot | [`Heartbeat`] (id 0) | `mav_type` QUADROTOR, `autopilot` GENERIC, `system_status` STANDBY on the ground / charging, ACTIVE in flight, CRITICAL while the shield flies it home; `mavlink_version` 3 ([`Heartbeat::quadrotor`]) |
//! | every cell move | [`SetPositionTargetLocalNed`] (id 84) | frame `MAV_FRAME_LOCAL_NED` with the BS at the origin; `x` (north) = grid y in m, `y` (east) = grid x in m, `z` = `-h_u`; `type_mask` position-only (3576); `time_boot_ms` = slot start ([`SetPositionTargetLocalNed::cell_move`]) |
//! | take-off / landing / going home | [`CommandLong`] (id 76) | `MAV_CMD_NAV_TAKEOFF` with `param7` = `h_u`, `MAV_CMD_NAV_LAND`, `MAV_CMD_NAV_RETURN_TO_LAUNCH`, addressed to the UAV's own system id, component 1 ([`CommandLong::takeoff`], [`CommandLong::land`], [`CommandLong::return_to_launch`]) |
//! | every slot | [`BatteryStatus`] (id 147) | `battery_remaining` = battery level in percent of `e_max`, `energy_consumed` = energy used since the last charge in hJ, `charge_state` from the battery margin (OK / LOW / CRITICAL, CHARGING at the depot); fields the model does not have keep their "unknown" values ([`BatteryStatus::unknown`]) |
//! | uplink grant | [`CommandLong`] (id 76) | `MAV_CMD_USER_1`, `param1` = cluster id as `f32` (exact below 2^24), `target_system` = the granted UAV ([`CommandLong::uplink_grant`]) |
//! | split missions: own position | [`LocalPositionNed`] (id 32) | as the set-point's mapping, `time_boot_ms` = slot × tau ([`crate::fleet`]) |
//! | split missions: base station, UAV states | [`Tunnel`] (id 385) | `payload_type` 0, payloads tagged `AoI` and a kind ([`crate::fleet::payload`]) |
//!
//! # Example
//!
//! (Not run as a doctest, so that it compiles unchanged inside `policy-core`; the same code
//! is the unit test `tests::test_example`.)
//!
//! ```ignore
//! use policy_core::wire::{consts, Decoder, Heartbeat, Sequencer};
//!
//! let mut uav = Sequencer::new(1, consts::MAV_COMP_ID_AUTOPILOT1);
//! let frame = uav.frame(Heartbeat::quadrotor(0, consts::MAV_STATE_ACTIVE, 0));
//! let mut buf = [0u8; 64];
//! let n = frame.emit(&mut buf).unwrap();
//!
//! let mut decoder = Decoder::new();
//! let mut frames = decoder.decode(&buf[..n]);
//! assert_eq!(frames.next(), Some(Ok(frame)));
//! ```
#![cfg_attr(
    not(test),
    deny(
        clippy::indexing_slicing,
        clippy::unwrap_used,
        clippy::expect_used,
        clippy::panic,
        clippy::unreachable,
        clippy::todo,
        clippy::unimplemented
    )
)]

mod bytes;
pub mod consts;
pub mod crc;
mod decoder;
mod error;
mod frame;
#[rustfmt::skip]
mod generated;
mod message;
mod sequencer;

#[cfg(test)]
mod referee;

pub use decoder::{Decode, Decoder, DECODER_BUF_LEN};
pub use error::WireError;
pub use frame::{
    parse_frame, Frame, FrameRepr, CHECKSUM_LEN, HEADER_LEN, INCOMPAT_FLAG_SIGNED, MAGIC,
    MAX_FRAME_LEN, SIGNATURE_LEN,
};
pub use frame::{parse_frame_only, parse_raw, RawFrame};
pub use generated::ALL_MESSAGES;
pub use message::{
    message_info, truncated_len, BatteryStatus, CommandLong, FieldValue, GlobalPositionInt,
    Heartbeat, HomePosition, LocalPositionNed, Message, MessageInfo, SetPositionTargetLocalNed,
    Tunnel, MAX_PAYLOAD_LEN, TUNNEL_PAYLOAD_LEN,
};
pub use sequencer::{frames_lost, Sequencer};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn test_example() {
        let mut uav = Sequencer::new(1, consts::MAV_COMP_ID_AUTOPILOT1);
        let frame = uav.frame(Heartbeat::quadrotor(0, consts::MAV_STATE_ACTIVE, 0));
        let mut buf = [0u8; 64];
        let n = frame.emit(&mut buf).unwrap();

        let mut decoder = Decoder::new();
        let mut frames = decoder.decode(&buf[..n]);
        assert_eq!(frames.next(), Some(Ok(frame)));
    }
}

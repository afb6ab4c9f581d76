//! The common-dialect messages of the project and their payload encoding.
//!
//! Each message is a plain struct whose fields are declared in MAVLink *wire order*: the
//! base fields sorted by type size, largest first (stable, so equal sizes keep their
//! `common.xml` order; arrays sort by their element type), then the extension fields in
//! `common.xml` order, unsorted. `decode` zero-extends a truncated payload and `encode`
//! writes the full length; [`Message::emit_payload`] applies MAVLink 2's zero-truncation.

use super::bytes::{Reader, Writer};
use super::consts;
use super::WireError;

/// Full payload length of the longest message this layer knows ([`BatteryStatus`]).
pub const MAX_PAYLOAD_LEN: usize = BatteryStatus::LEN;

/// What the framing layer needs to know about a message id.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct MessageInfo {
    /// MAVLink message id.
    pub id: u32,
    /// Upper-case name, as in `common.xml`.
    pub name: &'static str,
    /// Seed byte folded into the checksum after the payload.
    pub crc_extra: u8,
    /// Payload length without extension fields (the MAVLink 1 length).
    pub base_len: u8,
    /// Payload length with all extension fields; a received payload may not be longer.
    pub len: u8,
}

/// Looks up a message id; `None` for ids this layer does not know.
pub const fn message_info(id: u32) -> Option<&'static MessageInfo> {
    match id {
        Heartbeat::ID => Some(&Heartbeat::INFO),
        CommandLong::ID => Some(&CommandLong::INFO),
        SetPositionTargetLocalNed::ID => Some(&SetPositionTargetLocalNed::INFO),
        BatteryStatus::ID => Some(&BatteryStatus::INFO),
        _ => None,
    }
}

/// Length of `payload` after MAVLink 2 zero-truncation: trailing zero bytes removed, but at
/// least one byte kept.
pub fn truncated_len(payload: &[u8]) -> usize {
    payload
        .iter()
        .rposition(|&b| b != 0)
        .map_or(1, |i| i.saturating_add(1))
        .min(payload.len())
}

/// `HEARTBEAT` (id 0): sent by every UAV once per slot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Heartbeat {
    /// Autopilot-specific mode (unused by the project: 0).
    pub custom_mode: u32,
    /// `MAV_TYPE` (the field `type`).
    pub mav_type: u8,
    /// `MAV_AUTOPILOT`.
    pub autopilot: u8,
    /// `MAV_MODE_FLAG` bits.
    pub base_mode: u8,
    /// `MAV_STATE`.
    pub system_status: u8,
    /// MAVLink version of the dialect ([`consts::MAVLINK_VERSION`]).
    pub mavlink_version: u8,
}

impl Heartbeat {
    /// Message id.
    pub const ID: u32 = 0;
    /// CRC_EXTRA seed.
    pub const CRC_EXTRA: u8 = 50;
    /// Full payload length.
    pub const LEN: usize = 9;
    /// Framing information.
    pub const INFO: MessageInfo = MessageInfo {
        id: Self::ID,
        name: "HEARTBEAT",
        crc_extra: Self::CRC_EXTRA,
        base_len: 9,
        len: 9,
    };

    /// The heartbeat of one of the project's UAVs: a generic quadrotor whose `custom_mode`
    /// (free for `MAV_AUTOPILOT_GENERIC`) carries the scenario hash it flies, so a frame file
    /// names its scenario.
    pub const fn quadrotor(base_mode: u8, system_status: u8, scenario_hash: u32) -> Self {
        Heartbeat {
            custom_mode: scenario_hash,
            mav_type: consts::MAV_TYPE_QUADROTOR,
            autopilot: consts::MAV_AUTOPILOT_GENERIC,
            base_mode,
            system_status,
            mavlink_version: consts::MAVLINK_VERSION,
        }
    }

    /// Decodes a payload; missing trailing bytes read as zero, extra bytes are ignored.
    pub fn decode(payload: &[u8]) -> Self {
        let mut r = Reader::new(payload);
        Heartbeat {
            custom_mode: r.u32(),
            mav_type: r.u8(),
            autopilot: r.u8(),
            base_mode: r.u8(),
            system_status: r.u8(),
            mavlink_version: r.u8(),
        }
    }

    /// Encodes the full (untruncated) payload.
    pub fn encode(&self) -> [u8; Self::LEN] {
        let mut out = [0u8; Self::LEN];
        let mut w = Writer::new(&mut out);
        w.u32(self.custom_mode);
        w.u8(self.mav_type);
        w.u8(self.autopilot);
        w.u8(self.base_mode);
        w.u8(self.system_status);
        w.u8(self.mavlink_version);
        out
    }
}

/// `COMMAND_LONG` (id 76): take-off, land, return-to-launch and the uplink grant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct CommandLong {
    /// Parameter 1 (for `MAV_CMD_USER_1`: the granted cluster id).
    pub param1: f32,
    /// Parameter 2.
    pub param2: f32,
    /// Parameter 3.
    pub param3: f32,
    /// Parameter 4 (yaw for the NAV commands; NaN keeps the current heading).
    pub param4: f32,
    /// Parameter 5.
    pub param5: f32,
    /// Parameter 6.
    pub param6: f32,
    /// Parameter 7 (altitude in m for `MAV_CMD_NAV_TAKEOFF`).
    pub param7: f32,
    /// `MAV_CMD`.
    pub command: u16,
    /// System that should execute the command.
    pub target_system: u8,
    /// Component that should execute the command.
    pub target_component: u8,
    /// 0 for the first transmission, then incremented on each retransmission.
    pub confirmation: u8,
}

impl CommandLong {
    /// Message id.
    pub const ID: u32 = 76;
    /// CRC_EXTRA seed.
    pub const CRC_EXTRA: u8 = 152;
    /// Full payload length.
    pub const LEN: usize = 33;
    /// Framing information.
    pub const INFO: MessageInfo = MessageInfo {
        id: Self::ID,
        name: "COMMAND_LONG",
        crc_extra: Self::CRC_EXTRA,
        base_len: 33,
        len: 33,
    };

    /// A first transmission (`confirmation` 0) of `command` with `params` 1..=7.
    pub const fn new(
        target_system: u8,
        target_component: u8,
        command: u16,
        params: [f32; 7],
    ) -> Self {
        let [param1, param2, param3, param4, param5, param6, param7] = params;
        CommandLong {
            param1,
            param2,
            param3,
            param4,
            param5,
            param6,
            param7,
            command,
            target_system,
            target_component,
            confirmation: 0,
        }
    }

    /// `MAV_CMD_NAV_TAKEOFF` to `altitude_m` at the current position and heading
    /// (yaw, latitude and longitude NaN).
    pub const fn takeoff(target_system: u8, altitude_m: f32) -> Self {
        let nan = f32::NAN;
        Self::new(
            target_system,
            consts::MAV_COMP_ID_AUTOPILOT1,
            consts::MAV_CMD_NAV_TAKEOFF,
            [0.0, 0.0, 0.0, nan, nan, nan, altitude_m],
        )
    }

    /// `MAV_CMD_NAV_LAND` at the current position and heading (yaw, latitude and longitude
    /// NaN, ground altitude 0).
    pub const fn land(target_system: u8) -> Self {
        let nan = f32::NAN;
        Self::new(
            target_system,
            consts::MAV_COMP_ID_AUTOPILOT1,
            consts::MAV_CMD_NAV_LAND,
            [0.0, 0.0, 0.0, nan, nan, nan, 0.0],
        )
    }

    /// `MAV_CMD_NAV_RETURN_TO_LAUNCH` (all parameters 0).
    pub const fn return_to_launch(target_system: u8) -> Self {
        Self::new(
            target_system,
            consts::MAV_COMP_ID_AUTOPILOT1,
            consts::MAV_CMD_NAV_RETURN_TO_LAUNCH,
            [0.0; 7],
        )
    }

    /// The uplink grant: `MAV_CMD_USER_1` with `param1` = the cluster id.
    pub const fn uplink_grant(target_system: u8, cluster: u16) -> Self {
        Self::new(
            target_system,
            consts::MAV_COMP_ID_AUTOPILOT1,
            consts::MAV_CMD_USER_1,
            [cluster as f32, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
    }

    /// Decodes a payload; missing trailing bytes read as zero, extra bytes are ignored.
    pub fn decode(payload: &[u8]) -> Self {
        let mut r = Reader::new(payload);
        CommandLong {
            param1: r.f32(),
            param2: r.f32(),
            param3: r.f32(),
            param4: r.f32(),
            param5: r.f32(),
            param6: r.f32(),
            param7: r.f32(),
            command: r.u16(),
            target_system: r.u8(),
            target_component: r.u8(),
            confirmation: r.u8(),
        }
    }

    /// Encodes the full (untruncated) payload.
    pub fn encode(&self) -> [u8; Self::LEN] {
        let mut out = [0u8; Self::LEN];
        let mut w = Writer::new(&mut out);
        w.f32(self.param1);
        w.f32(self.param2);
        w.f32(self.param3);
        w.f32(self.param4);
        w.f32(self.param5);
        w.f32(self.param6);
        w.f32(self.param7);
        w.u16(self.command);
        w.u8(self.target_system);
        w.u8(self.target_component);
        w.u8(self.confirmation);
        out
    }
}

/// `SET_POSITION_TARGET_LOCAL_NED` (id 84): the set-point of each cell move.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct SetPositionTargetLocalNed {
    /// Time since system boot, ms.
    pub time_boot_ms: u32,
    /// X position (north), m.
    pub x: f32,
    /// Y position (east), m.
    pub y: f32,
    /// Z position (down), m.
    pub z: f32,
    /// X velocity, m/s.
    pub vx: f32,
    /// Y velocity, m/s.
    pub vy: f32,
    /// Z velocity, m/s.
    pub vz: f32,
    /// X acceleration (or force), m/s^2.
    pub afx: f32,
    /// Y acceleration (or force), m/s^2.
    pub afy: f32,
    /// Z acceleration (or force), m/s^2.
    pub afz: f32,
    /// Yaw, rad.
    pub yaw: f32,
    /// Yaw rate, rad/s.
    pub yaw_rate: f32,
    /// `POSITION_TARGET_TYPEMASK` bits: which fields to ignore.
    pub type_mask: u16,
    /// System id of the UAV.
    pub target_system: u8,
    /// Component id of the flight controller.
    pub target_component: u8,
    /// `MAV_FRAME` (the project uses `MAV_FRAME_LOCAL_NED`).
    pub coordinate_frame: u8,
}

impl SetPositionTargetLocalNed {
    /// Message id.
    pub const ID: u32 = 84;
    /// CRC_EXTRA seed.
    pub const CRC_EXTRA: u8 = 143;
    /// Full payload length.
    pub const LEN: usize = 53;
    /// Framing information.
    pub const INFO: MessageInfo = MessageInfo {
        id: Self::ID,
        name: "SET_POSITION_TARGET_LOCAL_NED",
        crc_extra: Self::CRC_EXTRA,
        base_len: 53,
        len: 53,
    };

    /// A position-only set-point in `MAV_FRAME_LOCAL_NED` (north, east, down in m).
    pub const fn position(
        time_boot_ms: u32,
        target_system: u8,
        north_m: f32,
        east_m: f32,
        down_m: f32,
    ) -> Self {
        SetPositionTargetLocalNed {
            time_boot_ms,
            x: north_m,
            y: east_m,
            z: down_m,
            vx: 0.0,
            vy: 0.0,
            vz: 0.0,
            afx: 0.0,
            afy: 0.0,
            afz: 0.0,
            yaw: 0.0,
            yaw_rate: 0.0,
            type_mask: consts::TYPE_MASK_POSITION_ONLY,
            target_system,
            target_component: consts::MAV_COMP_ID_AUTOPILOT1,
            coordinate_frame: consts::MAV_FRAME_LOCAL_NED,
        }
    }

    /// The set-point of a cell move: grid coordinates `(grid_x_m, grid_y_m)` (metres from the
    /// BS, north = +y) at flight height `h_u_m`, mapped to NED as x = grid y, y = grid x,
    /// z = -h_u.
    pub const fn cell_move(
        time_boot_ms: u32,
        target_system: u8,
        grid_x_m: f32,
        grid_y_m: f32,
        h_u_m: f32,
    ) -> Self {
        Self::position(time_boot_ms, target_system, grid_y_m, grid_x_m, -h_u_m)
    }

    /// Decodes a payload; missing trailing bytes read as zero, extra bytes are ignored.
    pub fn decode(payload: &[u8]) -> Self {
        let mut r = Reader::new(payload);
        SetPositionTargetLocalNed {
            time_boot_ms: r.u32(),
            x: r.f32(),
            y: r.f32(),
            z: r.f32(),
            vx: r.f32(),
            vy: r.f32(),
            vz: r.f32(),
            afx: r.f32(),
            afy: r.f32(),
            afz: r.f32(),
            yaw: r.f32(),
            yaw_rate: r.f32(),
            type_mask: r.u16(),
            target_system: r.u8(),
            target_component: r.u8(),
            coordinate_frame: r.u8(),
        }
    }

    /// Encodes the full (untruncated) payload.
    pub fn encode(&self) -> [u8; Self::LEN] {
        let mut out = [0u8; Self::LEN];
        let mut w = Writer::new(&mut out);
        w.u32(self.time_boot_ms);
        w.f32(self.x);
        w.f32(self.y);
        w.f32(self.z);
        w.f32(self.vx);
        w.f32(self.vy);
        w.f32(self.vz);
        w.f32(self.afx);
        w.f32(self.afy);
        w.f32(self.afz);
        w.f32(self.yaw);
        w.f32(self.yaw_rate);
        w.u16(self.type_mask);
        w.u8(self.target_system);
        w.u8(self.target_component);
        w.u8(self.coordinate_frame);
        out
    }
}

/// `BATTERY_STATUS` (id 147), with all extension fields.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct BatteryStatus {
    /// Consumed charge, mAh (-1: not provided).
    pub current_consumed: i32,
    /// Consumed energy, hJ (100 J units; -1: not provided).
    pub energy_consumed: i32,
    /// Temperature, cdegC (`INT16_MAX`: unknown).
    pub temperature: i16,
    /// Cell voltages 1..=10, mV (`UINT16_MAX`: no such cell).
    pub voltages: [u16; 10],
    /// Battery current, cA (-1: not measured).
    pub current_battery: i16,
    /// Battery id.
    pub id: u8,
    /// `MAV_BATTERY_FUNCTION`.
    pub battery_function: u8,
    /// `MAV_BATTERY_TYPE` (the field `type`).
    pub battery_type: u8,
    /// Remaining energy, percent 0..=100 (-1: not provided).
    pub battery_remaining: i8,
    /// Extension: remaining flight time, s (0: not provided).
    pub time_remaining: i32,
    /// Extension: `MAV_BATTERY_CHARGE_STATE`.
    pub charge_state: u8,
    /// Extension: cell voltages 11..=14, mV (0: no such cell).
    pub voltages_ext: [u16; 4],
    /// Extension: `MAV_BATTERY_MODE`.
    pub mode: u8,
    /// Extension: `MAV_BATTERY_FAULT` bits.
    pub fault_bitmask: u32,
}

impl BatteryStatus {
    /// Message id.
    pub const ID: u32 = 147;
    /// CRC_EXTRA seed.
    pub const CRC_EXTRA: u8 = 154;
    /// Payload length without the extensions.
    pub const BASE_LEN: usize = 36;
    /// Full payload length, extensions included.
    pub const LEN: usize = 54;
    /// Framing information.
    pub const INFO: MessageInfo = MessageInfo {
        id: Self::ID,
        name: "BATTERY_STATUS",
        crc_extra: Self::CRC_EXTRA,
        base_len: Self::BASE_LEN as u8,
        len: Self::LEN as u8,
    };

    /// A status with every field at its "not provided" value; set the ones you know.
    pub const fn unknown() -> Self {
        BatteryStatus {
            current_consumed: -1,
            energy_consumed: -1,
            temperature: consts::BATTERY_TEMPERATURE_UNKNOWN,
            voltages: [consts::BATTERY_VOLTAGE_UNUSED; 10],
            current_battery: -1,
            id: 0,
            battery_function: consts::MAV_BATTERY_FUNCTION_UNKNOWN,
            battery_type: consts::MAV_BATTERY_TYPE_UNKNOWN,
            battery_remaining: -1,
            time_remaining: 0,
            charge_state: consts::MAV_BATTERY_CHARGE_STATE_UNDEFINED,
            voltages_ext: [0; 4],
            mode: consts::MAV_BATTERY_MODE_UNKNOWN,
            fault_bitmask: 0,
        }
    }

    /// Decodes a payload; missing trailing bytes (extensions included) read as zero, extra
    /// bytes are ignored.
    pub fn decode(payload: &[u8]) -> Self {
        let mut r = Reader::new(payload);
        BatteryStatus {
            current_consumed: r.i32(),
            energy_consumed: r.i32(),
            temperature: r.i16(),
            voltages: r.u16_array(),
            current_battery: r.i16(),
            id: r.u8(),
            battery_function: r.u8(),
            battery_type: r.u8(),
            battery_remaining: r.i8(),
            time_remaining: r.i32(),
            charge_state: r.u8(),
            voltages_ext: r.u16_array(),
            mode: r.u8(),
            fault_bitmask: r.u32(),
        }
    }

    /// Encodes the full (untruncated) payload, extensions included.
    pub fn encode(&self) -> [u8; Self::LEN] {
        let mut out = [0u8; Self::LEN];
        let mut w = Writer::new(&mut out);
        w.i32(self.current_consumed);
        w.i32(self.energy_consumed);
        w.i16(self.temperature);
        w.u16_array(&self.voltages);
        w.i16(self.current_battery);
        w.u8(self.id);
        w.u8(self.battery_function);
        w.u8(self.battery_type);
        w.i8(self.battery_remaining);
        w.i32(self.time_remaining);
        w.u8(self.charge_state);
        w.u16_array(&self.voltages_ext);
        w.u8(self.mode);
        w.u32(self.fault_bitmask);
        out
    }
}

/// One message of the project's common-dialect subset.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Message {
    /// `HEARTBEAT`.
    Heartbeat(Heartbeat),
    /// `COMMAND_LONG`.
    CommandLong(CommandLong),
    /// `SET_POSITION_TARGET_LOCAL_NED`.
    SetPositionTargetLocalNed(SetPositionTargetLocalNed),
    /// `BATTERY_STATUS`.
    BatteryStatus(BatteryStatus),
}

/// A full-length payload in a fixed buffer.
pub(crate) struct Payload {
    bytes: [u8; MAX_PAYLOAD_LEN],
    len: usize,
}

impl Payload {
    fn from_array<const N: usize>(src: [u8; N]) -> Self {
        let mut bytes = [0u8; MAX_PAYLOAD_LEN];
        for (d, s) in bytes.iter_mut().zip(src.iter()) {
            *d = *s;
        }
        Payload {
            bytes,
            len: N.min(MAX_PAYLOAD_LEN),
        }
    }

    /// The payload after zero-truncation.
    pub(crate) fn truncated(&self) -> &[u8] {
        let full = self.bytes.get(..self.len).unwrap_or(&[]);
        full.get(..truncated_len(full)).unwrap_or(full)
    }
}

impl Message {
    /// MAVLink message id.
    pub const fn msg_id(&self) -> u32 {
        self.info().id
    }

    /// CRC_EXTRA seed of the message.
    pub const fn crc_extra(&self) -> u8 {
        self.info().crc_extra
    }

    /// Framing information of the message.
    pub const fn info(&self) -> &'static MessageInfo {
        match self {
            Message::Heartbeat(_) => &Heartbeat::INFO,
            Message::CommandLong(_) => &CommandLong::INFO,
            Message::SetPositionTargetLocalNed(_) => &SetPositionTargetLocalNed::INFO,
            Message::BatteryStatus(_) => &BatteryStatus::INFO,
        }
    }

    /// Decodes the payload of message `msg_id`, zero-extending a truncated payload.
    ///
    /// Errors: [`WireError::UnknownMessage`] for an id this layer does not know,
    /// [`WireError::BadLength`] for a payload longer than the message.
    pub fn parse_payload(msg_id: u32, payload: &[u8]) -> Result<Message, WireError> {
        let info = message_info(msg_id).ok_or(WireError::UnknownMessage(msg_id))?;
        if payload.len() > usize::from(info.len) {
            return Err(WireError::BadLength);
        }
        Ok(match msg_id {
            Heartbeat::ID => Message::Heartbeat(Heartbeat::decode(payload)),
            CommandLong::ID => Message::CommandLong(CommandLong::decode(payload)),
            SetPositionTargetLocalNed::ID => {
                Message::SetPositionTargetLocalNed(SetPositionTargetLocalNed::decode(payload))
            }
            BatteryStatus::ID => Message::BatteryStatus(BatteryStatus::decode(payload)),
            _ => return Err(WireError::UnknownMessage(msg_id)),
        })
    }

    pub(crate) fn encode_full(&self) -> Payload {
        match self {
            Message::Heartbeat(m) => Payload::from_array(m.encode()),
            Message::CommandLong(m) => Payload::from_array(m.encode()),
            Message::SetPositionTargetLocalNed(m) => Payload::from_array(m.encode()),
            Message::BatteryStatus(m) => Payload::from_array(m.encode()),
        }
    }

    /// Length of the payload on the wire, after zero-truncation (1..=full length).
    pub fn payload_len(&self) -> usize {
        self.encode_full().truncated().len()
    }

    /// Writes the zero-truncated payload to the front of `buf` and returns its length.
    ///
    /// Errors: [`WireError::BufferTooSmall`] when `buf` is shorter than
    /// [`payload_len`](Self::payload_len).
    pub fn emit_payload(&self, buf: &mut [u8]) -> Result<usize, WireError> {
        let payload = self.encode_full();
        let src = payload.truncated();
        let dst = buf.get_mut(..src.len()).ok_or(WireError::BufferTooSmall)?;
        for (d, s) in dst.iter_mut().zip(src) {
            *d = *s;
        }
        Ok(src.len())
    }
}

impl From<Heartbeat> for Message {
    fn from(m: Heartbeat) -> Self {
        Message::Heartbeat(m)
    }
}

impl From<CommandLong> for Message {
    fn from(m: CommandLong) -> Self {
        Message::CommandLong(m)
    }
}

impl From<SetPositionTargetLocalNed> for Message {
    fn from(m: SetPositionTargetLocalNed) -> Self {
        Message::SetPositionTargetLocalNed(m)
    }
}

impl From<BatteryStatus> for Message {
    fn from(m: BatteryStatus) -> Self {
        Message::BatteryStatus(m)
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// One instance of every message with every field non-zero and distinct.
    pub(crate) fn samples() -> [Message; 4] {
        [
            Message::Heartbeat(Heartbeat {
                custom_mode: 0x1234_5678,
                mav_type: consts::MAV_TYPE_QUADROTOR,
                autopilot: 3,
                base_mode: 0x59,
                system_status: consts::MAV_STATE_ACTIVE,
                mavlink_version: consts::MAVLINK_VERSION,
            }),
            Message::CommandLong(CommandLong {
                param1: 1.5,
                param2: -2.25,
                param3: 3.0e-3,
                param4: 4.0e6,
                param5: -5.5,
                param6: 6.0,
                param7: 100.0,
                command: consts::MAV_CMD_USER_1,
                target_system: 7,
                target_component: 1,
                confirmation: 2,
            }),
            Message::SetPositionTargetLocalNed(SetPositionTargetLocalNed {
                time_boot_ms: 0xDEAD_BEEF,
                x: 1.0,
                y: 2.0,
                z: -3.0,
                vx: 4.0,
                vy: 5.0,
                vz: 6.0,
                afx: 7.0,
                afy: 8.0,
                afz: 9.0,
                yaw: 0.5,
                yaw_rate: -0.25,
                type_mask: 0x0FFF,
                target_system: 4,
                target_component: 5,
                coordinate_frame: consts::MAV_FRAME_LOCAL_NED,
            }),
            Message::BatteryStatus(BatteryStatus {
                current_consumed: -123_456,
                energy_consumed: 654_321,
                temperature: -1_000,
                voltages: [4200, 4190, 4180, 4170, 4160, 4150, 4140, 4130, 4120, 4110],
                current_battery: -250,
                id: 1,
                battery_function: consts::MAV_BATTERY_FUNCTION_ALL,
                battery_type: consts::MAV_BATTERY_TYPE_LIPO,
                battery_remaining: 87,
                time_remaining: 1_800,
                charge_state: consts::MAV_BATTERY_CHARGE_STATE_OK,
                voltages_ext: [4100, 4090, 4080, 4070],
                mode: consts::MAV_BATTERY_MODE_AUTO_DISCHARGING,
                fault_bitmask: 0x8000_0001,
            }),
        ]
    }

    #[test]
    fn test_info_table() {
        for (id, crc, base, len) in [
            (0, 50, 9, 9),
            (76, 152, 33, 33),
            (84, 143, 53, 53),
            (147, 154, 36, 54),
        ] {
            let info = message_info(id).expect("known id");
            assert_eq!(
                (info.id, info.crc_extra, info.base_len, info.len),
                (id, crc, base, len)
            );
        }
        assert!(message_info(1).is_none());
        for m in samples() {
            assert_eq!(m.info(), message_info(m.msg_id()).expect("known id"));
            assert_eq!(m.encode_full().len, usize::from(m.info().len));
        }
    }

    #[test]
    fn test_round_trip_full_payload() {
        for m in samples() {
            let p = m.encode_full();
            let full = &p.bytes[..p.len];
            assert_eq!(Message::parse_payload(m.msg_id(), full), Ok(m));
            // Every field is non-zero, so nothing is truncated.
            assert_eq!(m.payload_len(), p.len);
        }
    }

    #[test]
    fn test_heartbeat_layout() {
        let hb = Heartbeat::quadrotor(0x59, consts::MAV_STATE_ACTIVE, 0x1234_5678);
        assert_eq!(
            hb.encode(),
            [0x78, 0x56, 0x34, 0x12, 0x02, 0x00, 0x59, 0x04, 0x03]
        );
    }

    #[test]
    fn test_command_long_layout() {
        let c = CommandLong::uplink_grant(2, 17);
        let p = c.encode();
        assert_eq!(&p[0..4], &17.0f32.to_le_bytes());
        assert_eq!(&p[4..28], &[0u8; 24]);
        assert_eq!(&p[28..30], &31010u16.to_le_bytes());
        assert_eq!(&p[30..33], &[2, 1, 0]);
    }

    #[test]
    fn test_set_position_layout() {
        let s = SetPositionTargetLocalNed::cell_move(1000, 3, 200.0, -100.0, 100.0);
        assert_eq!((s.x, s.y, s.z), (-100.0, 200.0, -100.0));
        let p = s.encode();
        assert_eq!(&p[0..4], &1000u32.to_le_bytes());
        assert_eq!(&p[4..8], &(-100.0f32).to_le_bytes());
        assert_eq!(&p[8..12], &200.0f32.to_le_bytes());
        assert_eq!(&p[12..16], &(-100.0f32).to_le_bytes());
        assert_eq!(&p[16..48], &[0u8; 32]);
        assert_eq!(&p[48..50], &3576u16.to_le_bytes());
        assert_eq!(&p[50..53], &[3, 1, consts::MAV_FRAME_LOCAL_NED]);
    }

    #[test]
    fn test_battery_layout() {
        let Message::BatteryStatus(b) = samples()[3] else {
            unreachable!()
        };
        let p = b.encode();
        assert_eq!(&p[0..4], &(-123_456i32).to_le_bytes());
        assert_eq!(&p[4..8], &654_321i32.to_le_bytes());
        assert_eq!(&p[8..10], &(-1_000i16).to_le_bytes());
        assert_eq!(&p[10..12], &4200u16.to_le_bytes());
        assert_eq!(&p[28..30], &4110u16.to_le_bytes());
        assert_eq!(&p[30..32], &(-250i16).to_le_bytes());
        assert_eq!(&p[32..36], &[1, 1, 1, 87]);
        assert_eq!(&p[36..40], &1_800i32.to_le_bytes());
        assert_eq!(p[40], consts::MAV_BATTERY_CHARGE_STATE_OK);
        assert_eq!(&p[41..43], &4100u16.to_le_bytes());
        assert_eq!(&p[47..49], &4070u16.to_le_bytes());
        assert_eq!(p[49], consts::MAV_BATTERY_MODE_AUTO_DISCHARGING);
        assert_eq!(&p[50..54], &0x8000_0001u32.to_le_bytes());
    }

    #[test]
    fn test_zero_extension() {
        // A MAVLink 1-length BATTERY_STATUS: the extensions decode as zero.
        let Message::BatteryStatus(b) = samples()[3] else {
            unreachable!()
        };
        let p = b.encode();
        let short = BatteryStatus::decode(&p[..BatteryStatus::BASE_LEN]);
        assert_eq!(short.voltages, b.voltages);
        assert_eq!(short.battery_remaining, 87);
        assert_eq!((short.time_remaining, short.charge_state), (0, 0));
        assert_eq!(
            (short.voltages_ext, short.mode, short.fault_bitmask),
            ([0; 4], 0, 0)
        );
        // Cut inside a field: the missing high bytes are zero.
        let hb = Heartbeat::decode(&[0x78, 0x56]);
        assert_eq!(
            hb,
            Heartbeat {
                custom_mode: 0x5678,
                ..Heartbeat::default()
            }
        );
        assert_eq!(Heartbeat::decode(&[]), Heartbeat::default());
    }

    #[test]
    fn test_zero_truncation() {
        assert_eq!(truncated_len(&[]), 0);
        assert_eq!(truncated_len(&[0]), 1);
        assert_eq!(truncated_len(&[0, 0, 0]), 1);
        assert_eq!(truncated_len(&[1, 0, 2, 0, 0]), 3);
        assert_eq!(Message::from(Heartbeat::default()).payload_len(), 1);
        // All parameters zero, confirmation 0: only command and targets remain.
        let rtl = Message::from(CommandLong::return_to_launch(5));
        assert_eq!(rtl.payload_len(), 32);
        let mut buf = [0xAAu8; 64];
        assert_eq!(rtl.emit_payload(&mut buf), Ok(32));
        assert_eq!(&buf[..28], &[0; 28]);
        assert_eq!(&buf[28..33], &[20, 0, 5, 1, 0xAA]);
        // Base fields only: the extensions are truncated away.
        let b = BatteryStatus {
            battery_remaining: 50,
            ..BatteryStatus::default()
        };
        assert_eq!(Message::from(b).payload_len(), BatteryStatus::BASE_LEN);
    }

    #[test]
    fn test_parse_payload_errors() {
        assert_eq!(
            Message::parse_payload(9999, &[0]),
            Err(WireError::UnknownMessage(9999))
        );
        assert_eq!(
            Message::parse_payload(Heartbeat::ID, &[0; 10]),
            Err(WireError::BadLength)
        );
        let mut small = [0u8; 4];
        assert_eq!(
            Message::from(CommandLong::return_to_launch(1)).emit_payload(&mut small),
            Err(WireError::BufferTooSmall)
        );
    }

    #[test]
    fn test_helpers() {
        let t = CommandLong::takeoff(2, 100.0);
        assert_eq!((t.command, t.param7, t.target_component), (22, 100.0, 1));
        assert!(t.param4.is_nan() && t.param5.is_nan() && t.param6.is_nan());
        assert_eq!(CommandLong::land(2).command, consts::MAV_CMD_NAV_LAND);
        let g = CommandLong::uplink_grant(9, 24);
        assert_eq!((g.command, g.param1, g.target_system), (31010, 24.0, 9));
        let u = BatteryStatus::unknown();
        assert_eq!((u.battery_remaining, u.voltages[9]), (-1, u16::MAX));
    }
}

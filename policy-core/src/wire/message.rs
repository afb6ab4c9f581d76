//! The common-dialect messages of the project and their payload encoding.
//!
//! The message structs, their ids, CRC_EXTRA seeds, lengths and codecs, the [`Message`] enum
//! and [`message_info`] are generated from the MAVLink XML definitions by `mavgen`
//! (`tools/src/bin/mavgen.rs`) into `generated.rs`. Each struct's fields are in MAVLink *wire
//! order*: the base fields sorted by type size, largest first (stable, so equal sizes keep
//! their `common.xml` order; arrays sort by their element type), then the extension fields in
//! `common.xml` order, unsorted. `decode` zero-extends a truncated payload and `encode`
//! writes the full length; [`Message::emit_payload`] applies MAVLink 2's zero-truncation.
//! This file adds the project's constructors and the framing-independent helpers.

use super::consts;
pub use super::generated::{
    message_info, BatteryStatus, CommandLong, FieldValue, GlobalPositionInt, Heartbeat,
    HomePosition, LocalPositionNed, Message, SetPositionTargetLocalNed, Tunnel, MAX_PAYLOAD_LEN,
};
use super::WireError;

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

/// Length of `payload` after MAVLink 2 zero-truncation: trailing zero bytes removed, but at
/// least one byte kept.
pub fn truncated_len(payload: &[u8]) -> usize {
    // Whole words of trailing zeros first (a short message in a long field, as a TUNNEL
    // report, ends in a hundred of them), then byte by byte.
    let mut end = payload.len();
    while end >= 8 {
        match payload.get(end - 8..end).map(<[u8; 8]>::try_from) {
            Some(Ok(w)) if u64::from_ne_bytes(w) == 0 => end -= 8,
            _ => break,
        }
    }
    payload
        .get(..end)
        .unwrap_or(&[])
        .iter()
        .rposition(|&b| b != 0)
        .map_or(1, |i| i.saturating_add(1))
        .min(payload.len())
}

/// Length of a `TUNNEL`'s `payload` field.
pub const TUNNEL_PAYLOAD_LEN: usize = 128;

impl Tunnel {
    /// `payload_type` and the first `payload_length` bytes of `payload` of the `TUNNEL` whose
    /// payload came as `wire` (as sent, possibly truncated), without decoding the whole
    /// message: borrowed from `wire` when it holds them all, else zero-extended into `out`.
    /// `None` when `payload_length` is more than the field holds.
    ///
    /// Wire order (MAVLink's, by field size): `payload_type` (u16), `target_system`,
    /// `target_component`, `payload_length`, `payload`.
    pub fn payload_of<'o>(
        wire: &'o [u8],
        out: &'o mut [u8; TUNNEL_PAYLOAD_LEN],
    ) -> Option<(u16, &'o [u8])> {
        const TYPE: usize = 0;
        const LENGTH: usize = 4;
        const PAYLOAD: usize = 5;
        let byte = |i: usize| wire.get(i).copied().unwrap_or(0);
        let payload_type = u16::from_le_bytes([byte(TYPE), byte(TYPE + 1)]);
        let len = usize::from(byte(LENGTH));
        let sent = wire.get(PAYLOAD..).unwrap_or(&[]);
        if len <= TUNNEL_PAYLOAD_LEN {
            if let Some(whole) = sent.get(..len) {
                return Some((payload_type, whole));
            }
        }
        let n = sent.len().min(len).min(TUNNEL_PAYLOAD_LEN);
        if let (Some(d), Some(s)) = (out.get_mut(..n), sent.get(..n)) {
            d.copy_from_slice(s);
        }
        if let Some(rest) = out.get_mut(n..len.min(TUNNEL_PAYLOAD_LEN)) {
            rest.fill(0);
        }
        Some((payload_type, out.get(..len)?))
    }
}

impl Heartbeat {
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

    /// The heartbeat of a UAV's companion computer (the flight controller behind the link:
    /// `MAV_COMP_ID_ONBOARD_COMPUTER`), an onboard controller, no autopilot of its own; its
    /// `custom_mode` carries the scenario hash too.
    pub const fn companion(system_status: u8, scenario_hash: u32) -> Self {
        Heartbeat {
            custom_mode: scenario_hash,
            mav_type: consts::MAV_TYPE_ONBOARD_CONTROLLER,
            autopilot: consts::MAV_AUTOPILOT_INVALID,
            base_mode: 0,
            system_status,
            mavlink_version: consts::MAVLINK_VERSION,
        }
    }
}

impl CommandLong {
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

    /// `MAV_CMD_COMPONENT_ARM_DISARM`: arm (`param1` 1) or disarm (0), not forced.
    pub const fn arm(target_system: u8, arm: bool) -> Self {
        Self::new(
            target_system,
            consts::MAV_COMP_ID_AUTOPILOT1,
            consts::MAV_CMD_COMPONENT_ARM_DISARM,
            [if arm { 1.0 } else { 0.0 }, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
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
}

impl SetPositionTargetLocalNed {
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
}

impl BatteryStatus {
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
}

/// Copies an encoded payload to the start of `out`; its length, or `None` when `out` is
/// shorter (nothing written).
#[inline]
pub(crate) fn write_payload<const N: usize>(src: [u8; N], out: &mut [u8]) -> Option<usize> {
    out.get_mut(..N)?.copy_from_slice(&src);
    Some(N)
}

/// A full-length payload in a fixed buffer.
pub(crate) struct Payload {
    bytes: [u8; MAX_PAYLOAD_LEN],
    len: usize,
}

impl Payload {
    pub(crate) fn from_array<const N: usize>(src: [u8; N]) -> Self {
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

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    proptest::proptest! {
        /// `Tunnel::payload_of` reads what the decoder decodes, for every truncation of a
        /// payload and every `payload_length`, in range or not.
        #[test]
        fn tunnel_payload_of_is_the_decoded_payload(
            payload_type in 0u16..=3,
            length in 0u8..=255,
            body in proptest::collection::vec(
                proptest::prop_oneof![2 => proptest::strategy::Just(0u8), 1 => 1u8..=255],
                0..=128,
            ),
            cut in 0usize..=140,
        ) {
            let mut t = Tunnel { payload_type, payload_length: length, ..Tunnel::default() };
            t.payload[..body.len()].copy_from_slice(&body);
            let full = t.encode();
            let wire = &full[..cut.min(full.len())];
            let decoded = Tunnel::decode(wire);
            let mut out = [0xAA; TUNNEL_PAYLOAD_LEN];
            let got = Tunnel::payload_of(wire, &mut out);
            let want = decoded
                .payload
                .get(..usize::from(decoded.payload_length))
                .map(|p| (decoded.payload_type, p));
            proptest::prop_assert_eq!(got, want);
        }
        /// The word-at-a-time scan gives MAVLink 2's truncated length: the last non-zero byte
        /// kept, at least one byte, for payloads of every length with zeros anywhere.
        #[test]
        fn truncated_len_is_the_last_non_zero_byte(
            bytes in proptest::collection::vec(
                proptest::prop_oneof![3 => proptest::strategy::Just(0u8), 1 => 1u8..=255],
                0..140,
            ),
        ) {
            let expected = bytes.iter().rposition(|&b| b != 0).map_or(1, |i| i + 1).min(bytes.len());
            proptest::prop_assert_eq!(truncated_len(&bytes), expected);
        }
    }

    /// One instance of every message with every field non-zero and distinct.
    pub(crate) fn samples() -> [Message; 6] {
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
            Message::GlobalPositionInt(GlobalPositionInt {
                time_boot_ms: 4_000,
                lat: 473_977_420,
                lon: 85_455_940,
                alt: 588_000,
                relative_alt: 100_000,
                vx: 625,
                vy: -625,
                vz: 1,
                hdg: consts::HEADING_UNKNOWN,
            }),
            Message::HomePosition(HomePosition {
                latitude: 473_977_420,
                longitude: 85_455_940,
                altitude: 488_000,
                x: 250.0,
                y: -250.0,
                z: 0.5,
                q: [1.0, 0.0, 0.25, -0.5],
                approach_x: 1.0,
                approach_y: 2.0,
                approach_z: -3.0,
                time_usec: 0x0102_0304_0506_0708,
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
            (33, 104, 28, 28),
            (242, 104, 52, 60),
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

    /// A payload encoded into a frame buffer covers every byte of it: a buffer holding an
    /// earlier frame's bytes gets what a cleared one does (the default of each message, all
    /// zeros, and the samples), and one too short gets nothing.
    #[test]
    fn test_encode_into_writes_every_payload_byte() {
        let defaults = [
            Message::Heartbeat(Heartbeat::default()),
            Message::CommandLong(CommandLong::default()),
            Message::SetPositionTargetLocalNed(SetPositionTargetLocalNed::default()),
            Message::BatteryStatus(BatteryStatus::default()),
            Message::GlobalPositionInt(GlobalPositionInt::default()),
            Message::HomePosition(HomePosition::default()),
            Message::LocalPositionNed(LocalPositionNed::default()),
            Message::Tunnel(Tunnel::default()),
        ];
        for m in defaults.into_iter().chain(samples()) {
            let p = m.encode_full();
            let mut dirty = [0xA5u8; MAX_PAYLOAD_LEN];
            assert_eq!(m.encode_into(&mut dirty), Some(p.len));
            assert_eq!(&dirty[..p.len], &p.bytes[..p.len], "{m:?}");
            let mut short = [0xA5u8; 4];
            if p.len > short.len() {
                assert_eq!(m.encode_into(&mut short), None);
                assert_eq!(short, [0xA5; 4], "nothing written");
            }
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

//! The two `TUNNEL` payloads of the telemetry link (docs/DESIGN.md §7, "The telemetry link").
//!
//! MAVLink's common dialect has no message for a base station's cluster ages nor for a
//! battery level as exact as the model's quanta (`BATTERY_STATUS.battery_remaining` is whole
//! percent), so both travel in `TUNNEL` (id 385). Its `payload_type` stays
//! `MAV_TUNNEL_PAYLOAD_TYPE_UNKNOWN` (0): the definition leaves the codes above 32767 to local
//! use, but rust-mavlink refuses a frame whose `payload_type` is not a value of its enum, so
//! the payload names itself instead with a 4-byte tag, `A`, `o`, `I` and its kind
//! ([`KIND_BASE_STATION`], [`KIND_UAV_STATE`]). Stock tools decode the frames and show the
//! payload as bytes. Every field is little-endian; offsets below are after the tag.
//!
//! Base station ([`KIND_BASE_STATION`], from system [`BASE_STATION_SYSID`]):
//!
//! | offset | type | field |
//! |---|---|---|
//! | 0 | u64 | mission seed (a new value starts a new mission) |
//! | 8 | u32 | slot |
//! | 12 | u64 | clusters claimed so far in the slot (bit `l`) |
//! | 20 | u8 | turn: the UAV index that decides now, [`NO_TURN`] for none |
//! | 21 | u8 | clusters `L` |
//! | 22 | u8 | first cluster of this chunk |
//! | 23 | u8 | ages in this chunk, `n <=` [`AGES_PER_CHUNK`] |
//! | 24 | `n` × u16 | ages `A_first .. A_first+n-1` |
//!
//! UAV state ([`KIND_UAV_STATE`], each UAV's own broadcast, its system id):
//!
//! | offset | type | field |
//! |---|---|---|
//! | 0 | u32 | slot |
//! | 4 | u8 | UAV index |
//! | 5 | u8 | status: 0 flying, 1 flying home, 2 charging; bit 7 set once it acted in the slot |
//! | 6 | u8, u8 | cell `i`, `j` |
//! | 8 | i32 | battery (quanta) |
//! | 12 | u32 | slots left on the charger (0 unless charging) |

use crate::wire::{Tunnel, TUNNEL_PAYLOAD_LEN};
use crate::world::UavStatus;

/// `TUNNEL.payload_type` of both payloads: `MAV_TUNNEL_PAYLOAD_TYPE_UNKNOWN`.
pub const TUNNEL_PAYLOAD_TYPE: u16 = 0;
/// The first three bytes of both payloads.
pub const TAG: [u8; 3] = *b"AoI";
/// The fourth byte of the base station's broadcast.
pub const KIND_BASE_STATION: u8 = 1;
/// The fourth byte of a UAV's state broadcast.
pub const KIND_UAV_STATE: u8 = 2;
const TAG_LEN: usize = 4;
/// MAVLink system id of the base station (the UAVs are 1..=8, a ground station usually 255).
pub const BASE_STATION_SYSID: u8 = 200;
/// `turn` of a broadcast that gives no UAV a turn (the mission start, an announcement).
pub const NO_TURN: u8 = 0xFF;
/// Ages per base-station chunk: `(128 - 4 - 24) / 2`.
pub const AGES_PER_CHUNK: usize = 50;

const BS_HEADER: usize = 24;
const UAV_STATE_LEN: usize = 16;

/// The payload of `t` after its tag, if `t` carries one of kind `kind`.
fn tagged(t: &Tunnel, kind: u8) -> Option<&[u8]> {
    tagged_payload(
        t.payload_type,
        t.payload.get(..usize::from(t.payload_length))?,
        kind,
    )
}

/// `payload` (a `TUNNEL`'s first `payload_length` bytes) after its tag, if it is of type
/// `payload_type` and carries a tag of kind `kind`.
fn tagged_payload(payload_type: u16, payload: &[u8], kind: u8) -> Option<&[u8]> {
    if payload_type != TUNNEL_PAYLOAD_TYPE {
        return None;
    }
    let (tag, body) = payload.split_at_checked(TAG_LEN)?;
    (tag.get(..3) == Some(&TAG[..]) && tag.get(3) == Some(&kind)).then_some(body)
}

/// The bytes a payload writer (`write_into`: writes to the front of the slice it is given
/// and returns the length) writes into `buf`.
fn written(
    buf: &mut [u8; TUNNEL_PAYLOAD_LEN],
    write_into: impl FnOnce(&mut [u8]) -> usize,
) -> &[u8] {
    let n = write_into(buf);
    buf.get(..n).unwrap_or(&[])
}

/// The `TUNNEL` broadcast (target system 0) of the tagged payload a writer writes (as
/// [`BaseStationChunk::write_into`] and [`UavReport::write_into`] do), written straight into
/// the message's payload field.
fn tunnel_of(write_into: impl FnOnce(&mut [u8]) -> usize) -> Tunnel {
    let mut t = Tunnel {
        payload_type: TUNNEL_PAYLOAD_TYPE,
        ..Tunnel::default()
    };
    t.payload_length = write_into(&mut t.payload).min(TUNNEL_PAYLOAD_LEN) as u8;
    t
}

/// A writer of a tagged payload of kind `kind` into `buf`, its cursor after the tag.
fn tagged_writer(buf: &mut [u8], kind: u8) -> Writer<'_> {
    let mut w = Writer { buf, at: 0 };
    w.put(&TAG);
    w.put(&[kind]);
    w
}

/// One chunk of the base station's broadcast.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BaseStation {
    /// Mission seed.
    pub seed: u64,
    /// Slot.
    pub slot: u32,
    /// Clusters claimed so far in the slot.
    pub claimed: u64,
    /// The UAV that decides now ([`NO_TURN`]: none).
    pub turn: u8,
    /// Clusters `L`.
    pub clusters: u8,
    /// First cluster of [`BaseStation::ages`].
    pub first: u8,
    /// Ages in this chunk.
    pub count: u8,
    /// `ages[..count]` are `A_first ..`.
    pub ages: [u16; AGES_PER_CHUNK],
}

impl BaseStation {
    /// The chunk as a `TUNNEL` broadcast (target system 0).
    pub fn to_tunnel(&self) -> Tunnel {
        self.chunk().to_tunnel()
    }

    /// Writes the chunk's tagged payload (the `TUNNEL`'s first `payload_length` bytes) into
    /// `buf` and returns it.
    pub fn write<'b>(&self, buf: &'b mut [u8; TUNNEL_PAYLOAD_LEN]) -> &'b [u8] {
        self.chunk().write(buf)
    }

    /// The chunk with its ages borrowed.
    pub fn chunk(&self) -> BaseStationChunk<'_> {
        let count = usize::from(self.count).min(AGES_PER_CHUNK);
        BaseStationChunk {
            seed: self.seed,
            slot: self.slot,
            claimed: self.claimed,
            turn: self.turn,
            clusters: self.clusters,
            first: self.first,
            ages: self.ages.get(..count).unwrap_or(&[]),
        }
    }

    /// The chunk in `t`, if it is one: the payload type, a length that holds its ages, at
    /// most [`AGES_PER_CHUNK`] of them, and none beyond cluster `L`.
    pub fn from_tunnel(t: &Tunnel) -> Option<BaseStation> {
        Self::parse(tagged(t, KIND_BASE_STATION)?)
    }

    /// [`BaseStation::from_tunnel`] of a `TUNNEL` given by its `payload_type` and the first
    /// `payload_length` bytes of its payload (as [`crate::wire::Tunnel::payload_of`] gives
    /// them).
    pub fn from_payload(payload_type: u16, payload: &[u8]) -> Option<BaseStation> {
        Self::parse(tagged_payload(payload_type, payload, KIND_BASE_STATION)?)
    }

    /// The chunk in the body `p` (after the tag).
    fn parse(p: &[u8]) -> Option<BaseStation> {
        let r = Reader { buf: p };
        let (turn, clusters, first, count) = (r.u8(20)?, r.u8(21)?, r.u8(22)?, r.u8(23)?);
        if usize::from(count) > AGES_PER_CHUNK
            || usize::from(first) + usize::from(count) > usize::from(clusters)
            || p.len() != BS_HEADER + 2 * usize::from(count)
        {
            return None;
        }
        // The length check above makes the ages exactly the bytes after the header.
        let mut ages = [0u16; AGES_PER_CHUNK];
        for (a, b) in ages.iter_mut().zip(p.get(BS_HEADER..)?.chunks_exact(2)) {
            *a = u16::from_le_bytes([b.first().copied()?, b.get(1).copied()?]);
        }
        Some(BaseStation {
            seed: r.u64(0)?,
            slot: r.u32(8)?,
            claimed: r.u64(12)?,
            turn,
            clusters,
            first,
            count,
            ages,
        })
    }
}

/// A [`BaseStation`] chunk as its sender writes it: the ages borrowed (a plant's world's),
/// written straight into the frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BaseStationChunk<'a> {
    /// Mission seed.
    pub seed: u64,
    /// Slot.
    pub slot: u32,
    /// Clusters claimed so far in the slot.
    pub claimed: u64,
    /// The UAV that decides now ([`NO_TURN`]: none).
    pub turn: u8,
    /// Clusters `L`.
    pub clusters: u8,
    /// First cluster of [`BaseStationChunk::ages`].
    pub first: u8,
    /// `A_first ..`, at most [`AGES_PER_CHUNK`] of them (the rest is not sent).
    pub ages: &'a [u16],
}

impl BaseStationChunk<'_> {
    /// The chunk as a `TUNNEL` broadcast (target system 0).
    pub fn to_tunnel(&self) -> Tunnel {
        tunnel_of(|out| self.write_into(out))
    }

    /// Writes the chunk's tagged payload into `buf` and returns it, as
    /// [`BaseStation::write`].
    pub fn write<'b>(&self, buf: &'b mut [u8; TUNNEL_PAYLOAD_LEN]) -> &'b [u8] {
        written(buf, |out| self.write_into(out))
    }

    /// Writes the chunk's tagged payload to the front of `out` (a `TUNNEL`'s payload field,
    /// 128 bytes) and returns its length; what does not fit is not written.
    pub fn write_into(&self, out: &mut [u8]) -> usize {
        let ages = self.ages.get(..AGES_PER_CHUNK).unwrap_or(self.ages);
        let mut w = tagged_writer(out, KIND_BASE_STATION);
        w.put(&self.seed.to_le_bytes());
        w.put(&self.slot.to_le_bytes());
        w.put(&self.claimed.to_le_bytes());
        w.put(&[self.turn, self.clusters, self.first, ages.len() as u8]);
        w.put_u16s(ages);
        w.at
    }
}

/// One UAV's state broadcast.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct UavReport {
    /// The slot it describes (the state at this point of the slot).
    pub slot: u32,
    /// UAV index.
    pub uav: u8,
    /// Cell.
    pub cell: [u8; 2],
    /// Battery (quanta).
    pub battery: i32,
    /// Flying, homing or charging.
    pub status: UavStatus,
    /// Whether it already acted in the slot (its state after the move and the grant).
    pub acted: bool,
}

impl UavReport {
    /// The report as a `TUNNEL` broadcast.
    pub fn to_tunnel(&self) -> Tunnel {
        tunnel_of(|out| self.write_into(out))
    }

    /// Writes the report's tagged payload (the `TUNNEL`'s first `payload_length` bytes) into
    /// `buf` and returns it.
    pub fn write<'b>(&self, buf: &'b mut [u8; TUNNEL_PAYLOAD_LEN]) -> &'b [u8] {
        written(buf, |out| self.write_into(out))
    }

    /// Writes the report's tagged payload to the front of `out` (a `TUNNEL`'s payload field)
    /// and returns its length; what does not fit is not written.
    pub fn write_into(&self, out: &mut [u8]) -> usize {
        let (status, left) = match self.status {
            UavStatus::Flying => (0u8, 0u32),
            UavStatus::Homing => (1, 0),
            UavStatus::Charging { left } => (2, left),
        };
        let mut w = tagged_writer(out, KIND_UAV_STATE);
        w.put(&self.slot.to_le_bytes());
        let flags = status | if self.acted { 0x80 } else { 0 };
        w.put(&[self.uav, flags, self.cell[0], self.cell[1]]);
        w.put(&self.battery.to_le_bytes());
        w.put(&left.to_le_bytes());
        w.at
    }

    /// The report in `t`, if it is one (payload type, exact length, a known status).
    pub fn from_tunnel(t: &Tunnel) -> Option<UavReport> {
        Self::parse(tagged(t, KIND_UAV_STATE)?)
    }

    /// [`UavReport::from_tunnel`] of a `TUNNEL` given by its `payload_type` and the first
    /// `payload_length` bytes of its payload (as [`crate::wire::Tunnel::payload_of`] gives
    /// them).
    pub fn from_payload(payload_type: u16, payload: &[u8]) -> Option<UavReport> {
        Self::parse(tagged_payload(payload_type, payload, KIND_UAV_STATE)?)
    }

    /// The report in the body `p` (after the tag).
    fn parse(p: &[u8]) -> Option<UavReport> {
        if p.len() != UAV_STATE_LEN {
            return None;
        }
        let r = Reader { buf: p };
        let flags = r.u8(5)?;
        let status = match flags & 0x7F {
            0 => UavStatus::Flying,
            1 => UavStatus::Homing,
            2 => UavStatus::Charging { left: r.u32(12)? },
            _ => return None,
        };
        Some(UavReport {
            slot: r.u32(0)?,
            uav: r.u8(4)?,
            cell: [r.u8(6)?, r.u8(7)?],
            battery: i32::from_le_bytes(r.array(8)?),
            status,
            acted: flags & 0x80 != 0,
        })
    }
}

struct Writer<'a> {
    buf: &'a mut [u8],
    at: usize,
}

impl<'a> Writer<'a> {
    /// Writes `bytes` whole at the cursor, or nothing when they do not fit (both payloads
    /// fit the `TUNNEL`'s 128 bytes, so that does not happen).
    fn put(&mut self, bytes: &[u8]) {
        let end = self.at.saturating_add(bytes.len());
        if let Some(d) = self.buf.get_mut(self.at..end) {
            d.copy_from_slice(bytes);
            self.at = end;
        }
    }

    /// Writes `values` little-endian at the cursor, all or nothing as [`Writer::put`] (one
    /// pass over the ages of a chunk, not a bounds check per age).
    fn put_u16s(&mut self, values: &[u16]) {
        let end = self.at.saturating_add(2 * values.len());
        if let Some(d) = self.buf.get_mut(self.at..end) {
            for (d, v) in d.chunks_exact_mut(2).zip(values) {
                d.copy_from_slice(&v.to_le_bytes());
            }
            self.at = end;
        }
    }
}

struct Reader<'a> {
    buf: &'a [u8],
}

impl Reader<'_> {
    fn array<const N: usize>(&self, at: usize) -> Option<[u8; N]> {
        self.buf.get(at..at.checked_add(N)?)?.try_into().ok()
    }
    fn u8(&self, at: usize) -> Option<u8> {
        self.buf.get(at).copied()
    }
    fn u32(&self, at: usize) -> Option<u32> {
        self.array(at).map(u32::from_le_bytes)
    }
    fn u64(&self, at: usize) -> Option<u64> {
        self.array(at).map(u64::from_le_bytes)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base_station_round_trip_and_rejections() {
        let mut ages = [0u16; AGES_PER_CHUNK];
        for (i, a) in ages.iter_mut().enumerate() {
            *a = 1 + i as u16 * 7;
        }
        let bs = BaseStation {
            seed: 0x0123_4567_89AB_CDEF,
            slot: 1999,
            claimed: 1 << 40 | 5,
            turn: 1,
            clusters: 60,
            first: 8,
            count: 50,
            ages,
        };
        let t = bs.to_tunnel();
        assert_eq!(usize::from(t.payload_length), 4 + 24 + 100);
        assert_eq!(BaseStation::from_tunnel(&t), Some(bs));
        // Not a UAV report; a chunk past cluster L, a wrong length, another type are refused.
        assert_eq!(UavReport::from_tunnel(&t), None);
        let mut bad = BaseStation { first: 11, ..bs }.to_tunnel();
        assert_eq!(BaseStation::from_tunnel(&bad), None);
        bad = t;
        bad.payload_length -= 1;
        assert_eq!(BaseStation::from_tunnel(&bad), None);
        bad = t;
        bad.payload_type = 0x8A51;
        assert_eq!(BaseStation::from_tunnel(&bad), None);
        bad = t;
        bad.payload[0] = b'a';
        assert_eq!(BaseStation::from_tunnel(&bad), None);
    }

    #[test]
    fn uav_report_round_trip_and_rejections() {
        for (status, acted) in [
            (UavStatus::Flying, false),
            (UavStatus::Flying, true),
            (UavStatus::Homing, true),
            (UavStatus::Charging { left: 7 }, false),
        ] {
            let r = UavReport {
                slot: 42,
                uav: 3,
                cell: [10, 0],
                battery: -2,
                status,
                acted,
            };
            let t = r.to_tunnel();
            assert_eq!(UavReport::from_tunnel(&t), Some(r));
            assert_eq!(BaseStation::from_tunnel(&t), None);
        }
        let mut t = UavReport {
            slot: 0,
            uav: 0,
            cell: [0, 0],
            battery: 0,
            status: UavStatus::Flying,
            acted: false,
        }
        .to_tunnel();
        t.payload[4 + 5] = 3;
        assert_eq!(UavReport::from_tunnel(&t), None);
    }
}

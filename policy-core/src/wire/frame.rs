//! The MAVLink 2 frame: a checked view ([`Frame`]) and its high-level form ([`FrameRepr`]).
//!
//! ```text
//! byte  0     1    2          3        4    5      6      7..10  10..10+len  +2
//!       0xFD  len  incompat   compat   seq  sysid  compid msgid  payload     checksum
//! ```
//!
//! The checksum is CRC-16/MCRF4XX over bytes `1..10+len` followed by the message's
//! CRC_EXTRA byte, sent little-endian. Signed frames (`incompat_flags` bit 0) and any other
//! incompatibility flag are rejected with [`WireError::Unsupported`].

use super::crc;
use super::generated::ALL_MESSAGES;
use super::message::{
    message_info, truncated_len, Message, MessageInfo, Tunnel, TUNNEL_PAYLOAD_LEN,
};
use super::WireError;

/// Byte positions of the header fields.
mod field {
    use core::ops::Range;

    pub const MAGIC: usize = 0;
    pub const LEN: usize = 1;
    pub const INCOMPAT_FLAGS: usize = 2;
    pub const COMPAT_FLAGS: usize = 3;
    pub const SEQ: usize = 4;
    pub const SYSID: usize = 5;
    pub const COMPID: usize = 6;
    pub const MSGID: Range<usize> = 7..10;
    pub const PAYLOAD: usize = 10;
}

/// The MAVLink 2 start marker.
pub const MAGIC: u8 = 0xFD;
/// Header length: magic to message id.
pub const HEADER_LEN: usize = field::PAYLOAD;
/// Checksum length.
pub const CHECKSUM_LEN: usize = 2;
/// Length of the longest unsigned MAVLink 2 frame (255-byte payload).
pub const MAX_FRAME_LEN: usize = HEADER_LEN + 255 + CHECKSUM_LEN;
/// Length of the signature that follows a signed frame (not supported here).
pub const SIGNATURE_LEN: usize = 13;
/// `incompat_flags` bit of a signed frame.
pub const INCOMPAT_FLAG_SIGNED: u8 = 0x01;

/// A read/write view of a MAVLink 2 frame in a byte buffer.
///
/// After [`Frame::new_checked`] the buffer holds the whole frame that the header announces,
/// so no accessor can fail. Accessors never panic in any case: on a buffer that is too
/// short (only possible through [`Frame::new_unchecked`]) they read zeros or empty slices
/// and their writes are dropped.
#[derive(Debug, Clone)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Frame<T: AsRef<[u8]>> {
    buffer: T,
}

impl<T: AsRef<[u8]>> Frame<T> {
    /// Wraps a buffer without checking its length.
    pub const fn new_unchecked(buffer: T) -> Frame<T> {
        Frame { buffer }
    }

    /// Wraps a buffer and checks that it holds the whole frame (see [`check_len`]).
    ///
    /// [`check_len`]: Self::check_len
    pub fn new_checked(buffer: T) -> Result<Frame<T>, WireError> {
        let frame = Self::new_unchecked(buffer);
        frame.check_len()?;
        Ok(frame)
    }

    /// Checks that the buffer holds the header and the payload and checksum it announces.
    ///
    /// Errors: [`WireError::Truncated`]. The magic, the flags and the checksum are checked
    /// by [`FrameRepr::parse`].
    pub fn check_len(&self) -> Result<(), WireError> {
        let len = self.buffer.as_ref().len();
        if len < HEADER_LEN + CHECKSUM_LEN || len < self.frame_len() {
            Err(WireError::Truncated)
        } else {
            Ok(())
        }
    }

    /// Consumes the view and returns the buffer.
    pub fn into_inner(self) -> T {
        self.buffer
    }

    fn byte(&self, index: usize) -> u8 {
        self.buffer.as_ref().get(index).copied().unwrap_or(0)
    }

    /// Start marker (0xFD for MAVLink 2).
    pub fn magic(&self) -> u8 {
        self.byte(field::MAGIC)
    }

    /// Payload length as sent (after zero-truncation).
    pub fn payload_len(&self) -> u8 {
        self.byte(field::LEN)
    }

    /// Incompatibility flags (must be 0 here).
    pub fn incompat_flags(&self) -> u8 {
        self.byte(field::INCOMPAT_FLAGS)
    }

    /// Compatibility flags (ignored when parsing).
    pub fn compat_flags(&self) -> u8 {
        self.byte(field::COMPAT_FLAGS)
    }

    /// Packet sequence number.
    pub fn seq(&self) -> u8 {
        self.byte(field::SEQ)
    }

    /// Sender's system id.
    pub fn sysid(&self) -> u8 {
        self.byte(field::SYSID)
    }

    /// Sender's component id.
    pub fn compid(&self) -> u8 {
        self.byte(field::COMPID)
    }

    /// Message id (24 bits, little-endian).
    pub fn msg_id(&self) -> u32 {
        let mut id = [0u8; 4];
        if let Some(src) = self.buffer.as_ref().get(field::MSGID) {
            for (d, s) in id.iter_mut().zip(src) {
                *d = *s;
            }
        }
        u32::from_le_bytes(id)
    }

    /// Length of the frame without signature: header, payload and checksum.
    pub fn frame_len(&self) -> usize {
        HEADER_LEN + usize::from(self.payload_len()) + CHECKSUM_LEN
    }

    /// The payload, as sent (possibly zero-truncated).
    pub fn payload(&self) -> &[u8] {
        let end = field::PAYLOAD + usize::from(self.payload_len());
        self.buffer.as_ref().get(field::PAYLOAD..end).unwrap_or(&[])
    }

    /// Checksum as sent.
    pub fn checksum(&self) -> u16 {
        let at = field::PAYLOAD + usize::from(self.payload_len());
        u16::from_le_bytes([self.byte(at), self.byte(at + 1)])
    }

    /// Checksum computed over the header and payload with `crc_extra`.
    pub fn compute_checksum(&self, crc_extra: u8) -> u16 {
        let end = field::PAYLOAD + usize::from(self.payload_len());
        let covered = self.buffer.as_ref().get(field::LEN..end).unwrap_or(&[]);
        crc::accumulate(crc::accumulate_slice(crc::CRC_INIT, covered), crc_extra)
    }

    /// Whether the sent checksum matches the computed one.
    pub fn verify_checksum(&self, crc_extra: u8) -> bool {
        self.check_len().is_ok() && self.checksum() == self.compute_checksum(crc_extra)
    }
}

impl<T: AsRef<[u8]> + AsMut<[u8]>> Frame<T> {
    fn set_byte(&mut self, index: usize, value: u8) {
        if let Some(b) = self.buffer.as_mut().get_mut(index) {
            *b = value;
        }
    }

    /// Sets the start marker.
    pub fn set_magic(&mut self, value: u8) {
        self.set_byte(field::MAGIC, value)
    }

    /// Sets the payload length.
    pub fn set_payload_len(&mut self, value: u8) {
        self.set_byte(field::LEN, value)
    }

    /// Sets the incompatibility flags.
    pub fn set_incompat_flags(&mut self, value: u8) {
        self.set_byte(field::INCOMPAT_FLAGS, value)
    }

    /// Sets the compatibility flags.
    pub fn set_compat_flags(&mut self, value: u8) {
        self.set_byte(field::COMPAT_FLAGS, value)
    }

    /// Sets the sequence number.
    pub fn set_seq(&mut self, value: u8) {
        self.set_byte(field::SEQ, value)
    }

    /// Sets the system id.
    pub fn set_sysid(&mut self, value: u8) {
        self.set_byte(field::SYSID, value)
    }

    /// Sets the component id.
    pub fn set_compid(&mut self, value: u8) {
        self.set_byte(field::COMPID, value)
    }

    /// Sets the message id (the low 24 bits of `value`).
    pub fn set_msg_id(&mut self, value: u32) {
        let bytes = value.to_le_bytes();
        if let Some(dst) = self.buffer.as_mut().get_mut(field::MSGID) {
            for (d, s) in dst.iter_mut().zip(bytes) {
                *d = s;
            }
        }
    }

    /// The payload, mutable; its length is taken from the header's length byte.
    pub fn payload_mut(&mut self) -> &mut [u8] {
        let end = field::PAYLOAD + usize::from(self.payload_len());
        self.buffer
            .as_mut()
            .get_mut(field::PAYLOAD..end)
            .unwrap_or(&mut [])
    }

    /// Writes the header of an unsigned frame: the start marker, `payload_len`, flags 0,
    /// `seq`, system and component ids (`[seq, sysid, compid]`) and `msg_id`.
    fn set_header(&mut self, payload_len: u8, [seq, sysid, compid]: [u8; 3], msg_id: u32) {
        self.set_magic(MAGIC);
        self.set_payload_len(payload_len);
        self.set_incompat_flags(0);
        self.set_compat_flags(0);
        self.set_seq(seq);
        self.set_sysid(sysid);
        self.set_compid(compid);
        self.set_msg_id(msg_id);
    }

    /// Computes the checksum with `crc_extra` and writes it after the payload.
    pub fn fill_checksum(&mut self, crc_extra: u8) {
        let at = field::PAYLOAD + usize::from(self.payload_len());
        let [lo, hi] = self.compute_checksum(crc_extra).to_le_bytes();
        self.set_byte(at, lo);
        self.set_byte(at + 1, hi);
    }
}

impl<T: AsRef<[u8]>> AsRef<[u8]> for Frame<T> {
    fn as_ref(&self) -> &[u8] {
        self.buffer.as_ref()
    }
}

/// A decoded MAVLink 2 frame.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct FrameRepr {
    /// Packet sequence number (per sender, wrapping).
    pub seq: u8,
    /// Sender's system id (one per UAV).
    pub sysid: u8,
    /// Sender's component id (1, the autopilot).
    pub compid: u8,
    /// The message.
    pub msg: Message,
}

/// Header facts shared by the one-shot parser and the stream decoder.
///
/// Checks, in order, as far as `buf` reaches: magic, incompat flags, message id, length.
/// Returns the frame length once the header is complete, `Ok(None)` before.
pub(crate) fn check_header(buf: &[u8]) -> Result<Option<(usize, &'static MessageInfo)>, WireError> {
    let frame = Frame::new_unchecked(buf);
    if buf.is_empty() {
        return Ok(None);
    }
    if frame.magic() != MAGIC {
        return Err(WireError::BadMagic);
    }
    if buf.len() <= field::INCOMPAT_FLAGS {
        return Ok(None);
    }
    if frame.incompat_flags() != 0 {
        return Err(WireError::Unsupported);
    }
    if buf.len() < HEADER_LEN {
        return Ok(None);
    }
    let info = message_info(frame.msg_id()).ok_or(WireError::UnknownMessage(frame.msg_id()))?;
    if frame.payload_len() > info.len {
        return Err(WireError::BadLength);
    }
    Ok(Some((frame.frame_len(), info)))
}

impl FrameRepr {
    /// Parses a checked frame view.
    ///
    /// Errors, in the order checked: [`WireError::Truncated`], [`WireError::BadMagic`],
    /// [`WireError::Unsupported`], [`WireError::UnknownMessage`], [`WireError::BadLength`],
    /// [`WireError::BadCrc`].
    pub fn parse<T: AsRef<[u8]> + ?Sized>(frame: &Frame<&T>) -> Result<FrameRepr, WireError> {
        Self::parse_only::<ALL_MESSAGES, T>(frame)
    }

    /// [`FrameRepr::parse`] decoding only the messages of `SET`
    /// ([`Message::parse_payload_only`]).
    pub fn parse_only<const SET: u32, T: AsRef<[u8]> + ?Sized>(
        frame: &Frame<&T>,
    ) -> Result<FrameRepr, WireError> {
        let (raw, _) = parse_raw(frame.buffer.as_ref())?;
        raw.repr_only::<SET>()
    }

    /// Length of the emitted frame (header, zero-truncated payload, checksum).
    pub fn buffer_len(&self) -> usize {
        HEADER_LEN + self.msg.payload_len() + CHECKSUM_LEN
    }

    /// Writes the frame to the front of `buf` and returns its length
    /// ([`buffer_len`](Self::buffer_len)). Flags are written as 0 (unsigned frame).
    ///
    /// Errors: [`WireError::BufferTooSmall`]; `buf` is then left unchanged.
    pub fn emit(&self, buf: &mut [u8]) -> Result<usize, WireError> {
        emit_message(self.seq, self.sysid, self.compid, &self.msg, buf)
    }
}

/// [`FrameRepr::emit`] of the frame of `msg` with these header fields, without the
/// [`FrameRepr`] (a copy of the message, as large as the largest one).
pub(crate) fn emit_message(
    seq: u8,
    sysid: u8,
    compid: u8,
    msg: &Message,
    buf: &mut [u8],
) -> Result<usize, WireError> {
    // Encoded in place when the buffer holds the frame of the full payload (the usual
    // frame buffer), else through a payload buffer of its own: a buffer too small for the
    // frame is left untouched.
    let room = HEADER_LEN + usize::from(msg.info().len) + CHECKSUM_LEN;
    let in_place = if buf.len() >= room {
        buf.get_mut(HEADER_LEN..)
            .and_then(|out| msg.encode_into(out))
    } else {
        None
    };
    let separate;
    let (len, copy) = match in_place {
        Some(full) => (
            buf.get(HEADER_LEN..HEADER_LEN + full)
                .map_or(full, truncated_len),
            None,
        ),
        None => {
            separate = msg.encode_full();
            let payload = separate.truncated();
            (payload.len(), Some(payload))
        }
    };
    // At most MAX_PAYLOAD_LEN (255) bytes; the error cannot happen.
    let len_byte = u8::try_from(len).map_err(|_| WireError::BadLength)?;
    let total = HEADER_LEN + len + CHECKSUM_LEN;
    let out = buf.get_mut(..total).ok_or(WireError::BufferTooSmall)?;
    let mut frame = Frame::new_unchecked(out);
    frame.set_header(len_byte, [seq, sysid, compid], msg.msg_id());
    if let Some(payload) = copy {
        for (d, s) in frame.payload_mut().iter_mut().zip(payload) {
            *d = *s;
        }
    }
    frame.fill_checksum(msg.crc_extra());
    Ok(total)
}

/// The frame of a `TUNNEL` whose payload field is `payload` followed by zeros (so
/// `payload_length` is `payload.len()`), written to the front of `buf` without building the
/// message: the bytes [`emit_message`] writes for that `TUNNEL`, with the payload copied once.
///
/// Errors: [`WireError::BadLength`] for a payload longer than the field (nothing written),
/// [`WireError::BufferTooSmall`] (`buf` left unchanged).
#[allow(clippy::too_many_arguments)]
pub(crate) fn emit_tunnel(
    seq: u8,
    sysid: u8,
    compid: u8,
    payload_type: u16,
    target: [u8; 2],
    payload: &[u8],
    buf: &mut [u8],
) -> Result<usize, WireError> {
    let length = u8::try_from(payload.len())
        .ok()
        .filter(|&n| usize::from(n) <= TUNNEL_PAYLOAD_LEN)
        .ok_or(WireError::BadLength)?;
    let fields = tunnel_fields(payload_type, target, length);
    let len = tunnel_sent_len(&fields, payload);
    let total = HEADER_LEN + len + CHECKSUM_LEN;
    let out = buf.get_mut(..total).ok_or(WireError::BufferTooSmall)?;
    // The payload's sent bytes after the fields (none when it is all zero).
    let rest = out
        .get_mut(HEADER_LEN + TUNNEL_FIELDS..HEADER_LEN + len)
        .unwrap_or(&mut []);
    if let Some(sent) = payload.get(..rest.len()) {
        rest.copy_from_slice(sent);
    }
    finish_tunnel([seq, sysid, compid], fields, len, out);
    Ok(total)
}

/// [`emit_tunnel`] of the payload that `write` writes to the front of the payload field it is
/// given (all of its 128 bytes, in place in `buf`) and whose length it returns: the payload
/// goes straight into the frame, without a buffer of its own. The bytes are those
/// [`emit_tunnel`] writes for that payload.
///
/// Errors: [`WireError::BufferTooSmall`] when `buf` cannot hold the frame of a whole payload
/// field (`write` not called, `buf` unchanged); [`WireError::BadLength`] when `write` returns
/// more than the field (the frame is not finished).
#[allow(clippy::too_many_arguments)]
pub(crate) fn emit_tunnel_with(
    seq: u8,
    sysid: u8,
    compid: u8,
    payload_type: u16,
    target: [u8; 2],
    write: impl FnOnce(&mut [u8]) -> usize,
    buf: &mut [u8],
) -> Result<usize, WireError> {
    let at = HEADER_LEN + TUNNEL_FIELDS;
    let field = buf
        .get_mut(at..at + TUNNEL_PAYLOAD_LEN + CHECKSUM_LEN)
        .and_then(|f| f.get_mut(..TUNNEL_PAYLOAD_LEN))
        .ok_or(WireError::BufferTooSmall)?;
    let n = write(field);
    let payload = field.get(..n).ok_or(WireError::BadLength)?;
    let length = u8::try_from(n).map_err(|_| WireError::BadLength)?;
    let fields = tunnel_fields(payload_type, target, length);
    let len = tunnel_sent_len(&fields, payload);
    let total = HEADER_LEN + len + CHECKSUM_LEN;
    let out = buf.get_mut(..total).ok_or(WireError::BufferTooSmall)?;
    finish_tunnel([seq, sysid, compid], fields, len, out);
    Ok(total)
}

/// A `TUNNEL`'s fields before its payload, in wire order: payload_type, target_system,
/// target_component, payload_length.
const TUNNEL_FIELDS: usize = 5;

fn tunnel_fields(payload_type: u16, target: [u8; 2], length: u8) -> [u8; TUNNEL_FIELDS] {
    let [t0, t1] = payload_type.to_le_bytes();
    [t0, t1, target[0], target[1], length]
}

/// Bytes of a `TUNNEL`'s payload sent after zero-truncation: the field's zeros after
/// `payload` are never sent, nor `payload`'s own trailing zeros, nor the fields' when the
/// payload is all zero.
fn tunnel_sent_len(fields: &[u8; TUNNEL_FIELDS], payload: &[u8]) -> usize {
    match payload.iter().rposition(|&b| b != 0) {
        Some(i) => TUNNEL_FIELDS + i + 1,
        None => truncated_len(fields),
    }
}

/// Writes the header, the fields (as far as `len` reaches) and the checksum of a `TUNNEL`
/// frame whose sent payload bytes after the fields already lie in `out` (the frame, `len`
/// payload bytes).
fn finish_tunnel(ids: [u8; 3], fields: [u8; TUNNEL_FIELDS], len: usize, out: &mut [u8]) {
    let mut frame = Frame::new_unchecked(out);
    // At most 5 + 128 bytes: the cast keeps the value.
    frame.set_header(len as u8, ids, Tunnel::ID);
    let head = frame.payload_mut();
    for (d, s) in head.iter_mut().take(len.min(TUNNEL_FIELDS)).zip(fields) {
        *d = s;
    }
    frame.fill_checksum(Tunnel::CRC_EXTRA);
}

/// Parses the frame at the start of `bytes` and returns it with the number of bytes it
/// occupies; bytes after it are not looked at.
///
/// Errors as [`FrameRepr::parse`]; [`WireError::Truncated`] when `bytes` ends inside the
/// frame (the header is checked first, so a bad header is reported even then).
pub fn parse_frame(bytes: &[u8]) -> Result<(FrameRepr, usize), WireError> {
    parse_frame_only::<ALL_MESSAGES>(bytes)
}

/// [`parse_frame`] decoding only the messages of `SET` ([`Message::parse_payload_only`]).
pub fn parse_frame_only<const SET: u32>(bytes: &[u8]) -> Result<(FrameRepr, usize), WireError> {
    let (raw, len) = parse_raw(bytes)?;
    Ok((raw.repr_only::<SET>()?, len))
}

/// A whole frame whose header and checksum are checked, its payload not decoded: borrowed
/// from the bytes it came in, as sent (zero-truncated). A reader that needs a few fields of a
/// long message (a `TUNNEL`'s payload) takes them from here without the copies of a
/// [`FrameRepr`], whose message is as large as the largest one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RawFrame<'a> {
    /// Packet sequence number.
    pub seq: u8,
    /// Sender's system id.
    pub sysid: u8,
    /// Sender's component id.
    pub compid: u8,
    /// Message id: one this layer knows ([`message_info`]).
    pub msg_id: u32,
    /// The payload as sent: at most the message's length, missing trailing bytes are zero.
    pub payload: &'a [u8],
}

impl RawFrame<'_> {
    /// The frame decoded.
    pub fn repr(&self) -> Result<FrameRepr, WireError> {
        self.repr_only::<ALL_MESSAGES>()
    }

    /// The frame decoded if its message is one of `SET` ([`Message::parse_payload_only`]),
    /// else [`WireError::UnknownMessage`].
    pub fn repr_only<const SET: u32>(&self) -> Result<FrameRepr, WireError> {
        Ok(FrameRepr {
            seq: self.seq,
            sysid: self.sysid,
            compid: self.compid,
            msg: Message::parse_payload_only::<SET>(self.msg_id, self.payload)?,
        })
    }
}

/// Checks the frame at the start of `bytes` (header, length, checksum) and returns it
/// undecoded with the number of bytes it occupies; bytes after it are not looked at.
///
/// Errors as [`FrameRepr::parse`], in the same order.
pub fn parse_raw(bytes: &[u8]) -> Result<(RawFrame<'_>, usize), WireError> {
    let (len, info) = check_header(bytes)?.ok_or(WireError::Truncated)?;
    let whole = bytes.get(..len).ok_or(WireError::Truncated)?;
    let frame = Frame::new_checked(whole)?;
    if !frame.verify_checksum(info.crc_extra) {
        return Err(WireError::BadCrc);
    }
    let end = field::PAYLOAD + usize::from(frame.payload_len());
    Ok((
        RawFrame {
            seq: frame.seq(),
            sysid: frame.sysid(),
            compid: frame.compid(),
            msg_id: info.id,
            payload: whole.get(field::PAYLOAD..end).unwrap_or(&[]),
        },
        len,
    ))
}

#[cfg(test)]
pub(crate) mod tests {
    use super::super::consts::*;
    use super::super::message::tests::samples;
    use super::super::message::*;
    use super::*;

    /// HEARTBEAT from sysid 3, compid 1, seq 7: quadrotor, generic autopilot, base_mode 0x59,
    /// custom_mode 0x12345678, ACTIVE, version 3. Bytes from pymavlink 2.4.50.
    pub(crate) static HEARTBEAT_BYTES: [u8; 21] = [
        0xFD, 0x09, 0x00, 0x00, 0x07, 0x03, 0x01, 0x00, 0x00, 0x00, 0x78, 0x56, 0x34, 0x12, 0x02,
        0x00, 0x59, 0x04, 0x03, 0x9D, 0x46,
    ];

    /// COMMAND_LONG from sysid 2, compid 1, seq 200: NAV_TAKEOFF to target 1/1, param4 NaN,
    /// param7 100 m, other params 0. Bytes from pymavlink 2.4.50 (payload truncated to 32).
    pub(crate) static TAKEOFF_BYTES: [u8; 44] = [
        0xFD, 0x20, 0x00, 0x00, 0xC8, 0x02, 0x01, 0x4C, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,
        0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xC0, 0x7F, 0x00, 0x00, 0x00, 0x00,
        0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xC8, 0x42, 0x16, 0x00, 0x01, 0x01, 0xFE, 0x88,
    ];

    /// COMMAND_LONG from sysid 2, compid 1, seq 201: MAV_CMD_USER_1, param1 17, targets 0/0
    /// (so the payload truncates to 30 bytes). Bytes from pymavlink 2.4.50.
    pub(crate) static GRANT_BYTES: [u8; 42] = [
        0xFD, 0x1E, 0x00, 0x00, 0xC9, 0x02, 0x01, 0x4C, 0x00, 0x00, 0x00, 0x00, 0x88, 0x41, 0x00,
        0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,
        0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x22, 0x79, 0x60, 0xCD,
    ];

    /// SET_POSITION_TARGET_LOCAL_NED from sysid 1, compid 1, seq 255: t = 123456 ms,
    /// target 1/1, LOCAL_NED, position-only mask, (300, -200, -100). From pymavlink 2.4.50.
    pub(crate) static SET_POSITION_BYTES: [u8; 65] = [
        0xFD, 0x35, 0x00, 0x00, 0xFF, 0x01, 0x01, 0x54, 0x00, 0x00, 0x40, 0xE2, 0x01, 0x00, 0x00,
        0x00, 0x96, 0x43, 0x00, 0x00, 0x48, 0xC3, 0x00, 0x00, 0xC8, 0xC2, 0x00, 0x00, 0x00, 0x00,
        0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,
        0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xF8, 0x0D,
        0x01, 0x01, 0x01, 0xB3, 0x62,
    ];

    /// BATTERY_STATUS from sysid 1, compid 1, seq 9: id 0, function ALL, LIPO, 25.00 degC,
    /// one cell 16.8 V, current unknown, 1234 mAh, 5678 hJ, 87 %, charge state OK, other
    /// extensions 0 (payload truncated to 41). Bytes from pymavlink 2.4.50.
    pub(crate) static BATTERY_BYTES: [u8; 53] = [
        0xFD, 0x29, 0x00, 0x00, 0x09, 0x01, 0x01, 0x93, 0x00, 0x00, 0xD2, 0x04, 0x00, 0x00, 0x2E,
        0x16, 0x00, 0x00, 0xC4, 0x09, 0xA0, 0x41, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF,
        0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0x00, 0x01, 0x01,
        0x57, 0x00, 0x00, 0x00, 0x00, 0x01, 0x91, 0x2F,
    ];

    pub(crate) fn heartbeat_repr() -> FrameRepr {
        FrameRepr {
            seq: 7,
            sysid: 3,
            compid: 1,
            msg: Message::Heartbeat(Heartbeat::quadrotor(0x59, MAV_STATE_ACTIVE, 0x1234_5678)),
        }
    }

    fn takeoff_repr() -> FrameRepr {
        FrameRepr {
            seq: 200,
            sysid: 2,
            compid: 1,
            msg: Message::CommandLong(CommandLong::new(
                1,
                1,
                MAV_CMD_NAV_TAKEOFF,
                [0.0, 0.0, 0.0, f32::NAN, 0.0, 0.0, 100.0],
            )),
        }
    }

    fn grant_repr() -> FrameRepr {
        FrameRepr {
            seq: 201,
            sysid: 2,
            compid: 1,
            msg: Message::CommandLong(CommandLong::new(
                0,
                0,
                MAV_CMD_USER_1,
                [17.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            )),
        }
    }

    fn set_position_repr() -> FrameRepr {
        FrameRepr {
            seq: 255,
            sysid: 1,
            compid: 1,
            msg: Message::SetPositionTargetLocalNed(SetPositionTargetLocalNed::position(
                123_456, 1, 300.0, -200.0, -100.0,
            )),
        }
    }

    fn battery_repr() -> FrameRepr {
        let mut voltages = [BATTERY_VOLTAGE_UNUSED; 10];
        voltages[0] = 16_800;
        FrameRepr {
            seq: 9,
            sysid: 1,
            compid: 1,
            msg: Message::BatteryStatus(BatteryStatus {
                current_consumed: 1234,
                energy_consumed: 5678,
                temperature: 2500,
                voltages,
                current_battery: -1,
                id: 0,
                battery_function: MAV_BATTERY_FUNCTION_ALL,
                battery_type: MAV_BATTERY_TYPE_LIPO,
                battery_remaining: 87,
                time_remaining: 0,
                charge_state: MAV_BATTERY_CHARGE_STATE_OK,
                voltages_ext: [0; 4],
                mode: 0,
                fault_bitmask: 0,
            }),
        }
    }

    /// Every fixture with the representation it encodes.
    pub(crate) fn fixtures() -> [(&'static [u8], FrameRepr); 5] {
        [
            (&HEARTBEAT_BYTES, heartbeat_repr()),
            (&TAKEOFF_BYTES, takeoff_repr()),
            (&GRANT_BYTES, grant_repr()),
            (&SET_POSITION_BYTES, set_position_repr()),
            (&BATTERY_BYTES, battery_repr()),
        ]
    }

    /// Bitwise equality (NaN parameters compare equal to themselves).
    pub(crate) fn same(a: &FrameRepr, b: &FrameRepr) -> bool {
        let (mut x, mut y) = ([0u8; MAX_FRAME_LEN], [0u8; MAX_FRAME_LEN]);
        let (n, m) = (a.emit(&mut x), b.emit(&mut y));
        n.is_ok() && n == m && x == y
    }

    #[test]
    fn test_deconstruct() {
        let frame = Frame::new_checked(&HEARTBEAT_BYTES[..]).expect("whole frame");
        assert_eq!(frame.magic(), 0xFD);
        assert_eq!(frame.payload_len(), 9);
        assert_eq!((frame.incompat_flags(), frame.compat_flags()), (0, 0));
        assert_eq!((frame.seq(), frame.sysid(), frame.compid()), (7, 3, 1));
        assert_eq!(frame.msg_id(), 0);
        assert_eq!(frame.payload(), &HEARTBEAT_BYTES[10..19]);
        assert_eq!(frame.checksum(), 0x469D);
        assert_eq!(frame.frame_len(), 21);
        assert!(frame.verify_checksum(Heartbeat::CRC_EXTRA));
        assert!(!frame.verify_checksum(Heartbeat::CRC_EXTRA ^ 1));
    }

    #[test]
    fn test_construct() {
        let mut buf = [0u8; 21];
        let mut frame = Frame::new_unchecked(&mut buf[..]);
        frame.set_magic(MAGIC);
        frame.set_payload_len(9);
        frame.set_incompat_flags(0);
        frame.set_compat_flags(0);
        frame.set_seq(7);
        frame.set_sysid(3);
        frame.set_compid(1);
        frame.set_msg_id(Heartbeat::ID);
        frame
            .payload_mut()
            .copy_from_slice(&HEARTBEAT_BYTES[10..19]);
        frame.fill_checksum(Heartbeat::CRC_EXTRA);
        assert_eq!(buf, HEARTBEAT_BYTES);
    }

    #[test]
    fn test_parse_fixtures() {
        for (bytes, repr) in fixtures() {
            let (parsed, n) = parse_frame(bytes).expect("fixture parses");
            assert_eq!(n, bytes.len());
            assert!(same(&parsed, &repr), "{parsed:?} != {repr:?}");
        }
        // Trailing bytes are not consumed.
        let mut two = [0u8; 42];
        two[..21].copy_from_slice(&HEARTBEAT_BYTES);
        two[21..].copy_from_slice(&HEARTBEAT_BYTES);
        assert_eq!(parse_frame(&two), Ok((heartbeat_repr(), 21)));
    }

    #[test]
    fn test_emit_fixtures() {
        for (bytes, repr) in fixtures() {
            assert_eq!(repr.buffer_len(), bytes.len());
            let mut buf = [0u8; MAX_FRAME_LEN];
            let n = repr.emit(&mut buf).expect("fits");
            assert_eq!(&buf[..n], bytes);
        }
    }

    #[test]
    fn test_round_trip_every_message() {
        for (i, msg) in samples().into_iter().enumerate() {
            let repr = FrameRepr {
                seq: i as u8,
                sysid: 10 + i as u8,
                compid: 1,
                msg,
            };
            let mut buf = [0u8; MAX_FRAME_LEN];
            let n = repr.emit(&mut buf).expect("fits");
            assert_eq!(n, repr.buffer_len());
            assert_eq!(n, 12 + usize::from(msg.info().len));
            assert_eq!(parse_frame(&buf[..n]), Ok((repr, n)));
        }
    }

    /// In place (a buffer with room for the full payload) and through the payload buffer (a
    /// buffer of the frame's own length), a frame has the same bytes, zero tails included.
    #[test]
    fn emit_in_place_equals_emit_through_a_payload_buffer() {
        let mut msgs: std::vec::Vec<Message> = samples().to_vec();
        // All zeros: truncated to one byte.
        msgs.push(Message::CommandLong(CommandLong::new(0, 0, 0, [0.0; 7])));
        for (i, msg) in msgs.into_iter().enumerate() {
            let repr = FrameRepr {
                seq: i as u8,
                sysid: 3,
                compid: 1,
                msg,
            };
            let mut big = [0xAAu8; MAX_FRAME_LEN];
            let n = repr.emit(&mut big).expect("fits");
            let mut exact = std::vec![0x55u8; n];
            assert_eq!(repr.emit(&mut exact), Ok(n));
            assert_eq!(&big[..n], &exact[..], "message {i}");
        }
    }

    #[test]
    fn test_emit_buffer_too_small() {
        let repr = heartbeat_repr();
        let mut buf = [0x55u8; 20];
        assert_eq!(repr.emit(&mut buf), Err(WireError::BufferTooSmall));
        assert_eq!(buf, [0x55; 20]);
    }

    #[test]
    fn test_truncated() {
        for (bytes, _) in fixtures() {
            for cut in 0..bytes.len() {
                assert_eq!(
                    parse_frame(&bytes[..cut]),
                    Err(WireError::Truncated),
                    "cut {cut}"
                );
                assert_eq!(
                    Frame::new_checked(&bytes[..cut]).err(),
                    Some(WireError::Truncated)
                );
            }
        }
    }

    #[test]
    fn test_impossible_len() {
        // A HEARTBEAT that claims 10 payload bytes (the message has 9).
        let mut bytes = [0u8; 22];
        bytes[..19].copy_from_slice(&HEARTBEAT_BYTES[..19]);
        bytes[1] = 10;
        let crc = Frame::new_unchecked(&bytes[..]).compute_checksum(Heartbeat::CRC_EXTRA);
        bytes[20..22].copy_from_slice(&crc.to_le_bytes());
        assert_eq!(parse_frame(&bytes), Err(WireError::BadLength));
        // The header is judged before the length: a short buffer still says BadLength.
        assert_eq!(parse_frame(&bytes[..12]), Err(WireError::BadLength));
    }

    #[test]
    fn test_bad_magic_and_flags() {
        let mut bytes = HEARTBEAT_BYTES;
        bytes[0] = 0xFE; // MAVLink 1
        assert_eq!(parse_frame(&bytes), Err(WireError::BadMagic));
        let mut bytes = HEARTBEAT_BYTES;
        bytes[2] = INCOMPAT_FLAG_SIGNED;
        assert_eq!(parse_frame(&bytes), Err(WireError::Unsupported));
        // Compat flags are ignored (but covered by the checksum).
        let mut bytes = HEARTBEAT_BYTES;
        bytes[3] = 0x80;
        let crc = Frame::new_unchecked(&bytes[..]).compute_checksum(Heartbeat::CRC_EXTRA);
        bytes[19..].copy_from_slice(&crc.to_le_bytes());
        assert_eq!(parse_frame(&bytes), Ok((heartbeat_repr(), 21)));
    }

    #[test]
    fn test_unknown_message() {
        // SYS_STATUS (id 1) is a real message, just not one of ours.
        let mut bytes = HEARTBEAT_BYTES;
        bytes[7] = 1;
        assert_eq!(parse_frame(&bytes), Err(WireError::UnknownMessage(1)));
        let mut bytes = HEARTBEAT_BYTES;
        bytes[9] = 0x01; // id 0x010000
        assert_eq!(
            parse_frame(&bytes),
            Err(WireError::UnknownMessage(0x1_0000))
        );
    }

    #[test]
    fn test_bad_crc() {
        let mut bytes = HEARTBEAT_BYTES;
        bytes[19] ^= 0xFF;
        assert_eq!(parse_frame(&bytes), Err(WireError::BadCrc));
    }

    #[test]
    fn test_every_single_bit_flip_is_caught() {
        for (bytes, repr) in fixtures() {
            for i in 0..bytes.len() {
                for bit in 0..8 {
                    let mut b = [0u8; MAX_FRAME_LEN];
                    b[..bytes.len()].copy_from_slice(bytes);
                    b[i] ^= 1 << bit;
                    let flipped = &b[..bytes.len()];
                    match parse_frame(flipped) {
                        // A flip in the length byte can make a shorter frame that is
                        // checked as such; anything that parses must differ (CRC-16 catches
                        // every single-bit error, so this never happens).
                        Ok((other, _)) => {
                            panic!("flip {i}:{bit} accepted: {other:?} (was {repr:?})")
                        }
                        Err(e) => {
                            let ok = matches!(
                                e,
                                WireError::BadCrc
                                    | WireError::BadMagic
                                    | WireError::Unsupported
                                    | WireError::UnknownMessage(_)
                                    | WireError::BadLength
                                    | WireError::Truncated
                            );
                            assert!(ok, "flip {i}:{bit}: {e:?}");
                        }
                    }
                    // Also with the whole buffer available (a longer length byte reaches
                    // into the zeros after the frame).
                    assert!(parse_frame(&b).is_err(), "flip {i}:{bit} (padded)");
                }
            }
        }
    }

    #[test]
    fn test_zero_extension_on_parse() {
        // A COMMAND_LONG whose trailing zero params are truncated: len < 33.
        let (repr, n) = parse_frame(&GRANT_BYTES).expect("fixture");
        assert_eq!(GRANT_BYTES[1], 30);
        assert_eq!(n, 42);
        let Message::CommandLong(c) = repr.msg else {
            panic!("not a COMMAND_LONG")
        };
        assert_eq!(
            (c.target_system, c.target_component, c.confirmation),
            (0, 0, 0)
        );
        // A payload truncated further than the emitter would (len 1 of 9) still parses.
        let mut buf = [0u8; 13];
        let mut f = Frame::new_unchecked(&mut buf[..]);
        f.set_magic(MAGIC);
        f.set_payload_len(1);
        f.set_sysid(1);
        f.payload_mut()[0] = 0x2A;
        f.fill_checksum(Heartbeat::CRC_EXTRA);
        let (r, _) = parse_frame(&buf).expect("valid");
        assert_eq!(
            r.msg,
            Message::Heartbeat(Heartbeat {
                custom_mode: 42,
                ..Heartbeat::default()
            })
        );
    }

    #[test]
    fn test_zero_truncation_on_emit() {
        let repr = FrameRepr {
            seq: 0,
            sysid: 1,
            compid: 1,
            msg: CommandLong::new(1, 1, MAV_CMD_NAV_LAND, [0.0; 7]).into(),
        };
        let mut buf = [0u8; MAX_FRAME_LEN];
        let n = repr.emit(&mut buf).expect("fits");
        assert_eq!(buf[1], 32); // confirmation 0 dropped
        assert_eq!(n, 44);
        let all_zero = FrameRepr {
            msg: Heartbeat::default().into(),
            ..repr
        };
        let n = all_zero.emit(&mut buf).expect("fits");
        assert_eq!((buf[1], n), (1, 13));
        assert_eq!(parse_frame(&buf[..n]), Ok((all_zero, 13)));
    }

    #[test]
    fn test_accessors_on_short_buffer_do_not_panic() {
        let f = Frame::new_unchecked(&[0xFDu8, 200][..]);
        assert_eq!((f.seq(), f.msg_id(), f.checksum()), (0, 0, 0));
        assert!(f.payload().is_empty());
        assert!(!f.verify_checksum(0));
        let mut empty = [0u8; 0];
        let mut f = Frame::new_unchecked(&mut empty[..]);
        f.set_payload_len(5);
        f.fill_checksum(0);
        assert!(f.payload_mut().is_empty());
    }
}

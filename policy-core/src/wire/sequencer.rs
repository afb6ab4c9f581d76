//! Per-sender packet sequence numbers.

use super::frame::{emit_message, emit_tunnel, emit_tunnel_with, FrameRepr};
use super::message::Message;
use super::WireError;

/// The sending side of one MAVLink system (one UAV): its ids and its wrapping sequence
/// counter. Each frame it stamps gets the next sequence number, 0 after 255.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Sequencer {
    sysid: u8,
    compid: u8,
    next: u8,
}

impl Sequencer {
    /// A sequencer for `sysid`/`compid` whose first frame gets sequence number 0.
    pub const fn new(sysid: u8, compid: u8) -> Self {
        Sequencer {
            sysid,
            compid,
            next: 0,
        }
    }

    /// System id stamped on every frame.
    pub const fn sysid(&self) -> u8 {
        self.sysid
    }

    /// Component id stamped on every frame.
    pub const fn compid(&self) -> u8 {
        self.compid
    }

    /// Sequence number the next frame will get.
    pub const fn peek(&self) -> u8 {
        self.next
    }

    /// Takes the next sequence number.
    pub fn next_seq(&mut self) -> u8 {
        let seq = self.next;
        self.next = self.next.wrapping_add(1);
        seq
    }

    /// Writes the frame of `msg` from this system with the next sequence number to the front
    /// of `buf` and returns its length, as [`Sequencer::frame`] then [`FrameRepr::emit`] do,
    /// without building the [`FrameRepr`]. The sequence number is taken only when the frame
    /// is written.
    ///
    /// Errors: [`WireError::BufferTooSmall`]; `buf` is then left unchanged.
    pub fn emit(&mut self, msg: &Message, buf: &mut [u8]) -> Result<usize, WireError> {
        self.stamped(|seq, sysid, compid| emit_message(seq, sysid, compid, msg, buf))
    }

    /// [`Sequencer::emit`] of a `TUNNEL` to `target` (system, component) whose payload field is
    /// `payload` followed by zeros (`payload_length` = `payload.len()`), without building the
    /// message (136 bytes, most of them zeros that zero-truncation never sends).
    ///
    /// Errors: [`WireError::BadLength`] for more than 128 bytes, [`WireError::BufferTooSmall`];
    /// nothing is written then and no sequence number taken.
    pub fn emit_tunnel(
        &mut self,
        payload_type: u16,
        target: [u8; 2],
        payload: &[u8],
        buf: &mut [u8],
    ) -> Result<usize, WireError> {
        self.stamped(|seq, sysid, compid| {
            emit_tunnel(seq, sysid, compid, payload_type, target, payload, buf)
        })
    }

    /// [`Sequencer::emit_tunnel`] of the payload that `write` writes straight into the frame:
    /// it gets the whole payload field (128 bytes, in place in `buf`) and returns the
    /// payload's length. The same bytes as [`Sequencer::emit_tunnel`] of that payload.
    ///
    /// Errors: [`WireError::BufferTooSmall`] when `buf` cannot hold the frame of a whole
    /// payload field (`write` is not called); [`WireError::BadLength`] when `write` returns
    /// more than 128. No sequence number is taken then.
    pub fn emit_tunnel_with(
        &mut self,
        payload_type: u16,
        target: [u8; 2],
        write: impl FnOnce(&mut [u8]) -> usize,
        buf: &mut [u8],
    ) -> Result<usize, WireError> {
        self.stamped(|seq, sysid, compid| {
            emit_tunnel_with(seq, sysid, compid, payload_type, target, write, buf)
        })
    }

    /// The frame `emit` writes from this sender's ids and next sequence number; the number
    /// is taken only when it succeeds (an error writes nothing and takes none).
    fn stamped(
        &mut self,
        emit: impl FnOnce(u8, u8, u8) -> Result<usize, WireError>,
    ) -> Result<usize, WireError> {
        let n = emit(self.next, self.sysid, self.compid)?;
        self.next = self.next.wrapping_add(1);
        Ok(n)
    }

    /// Wraps `msg` in a frame from this system with the next sequence number.
    pub fn frame(&mut self, msg: impl Into<Message>) -> FrameRepr {
        FrameRepr {
            seq: self.next_seq(),
            sysid: self.sysid,
            compid: self.compid,
            msg: msg.into(),
        }
    }
}

/// Number of frames lost between two consecutive sequence numbers of one sender
/// (0 when `current` directly follows `previous`), modulo 256.
pub const fn frames_lost(previous: u8, current: u8) -> u8 {
    current.wrapping_sub(previous).wrapping_sub(1)
}

#[cfg(test)]
mod tests {
    use super::super::message::Heartbeat;
    use super::*;

    #[test]
    fn test_wraps() {
        let mut s = Sequencer::new(3, 1);
        for expect in 0..=255u8 {
            assert_eq!(s.next_seq(), expect);
        }
        assert_eq!(s.peek(), 0);
        let f = s.frame(Heartbeat::default());
        assert_eq!((f.seq, f.sysid, f.compid), (0, 3, 1));
        assert_eq!(s.frame(Heartbeat::default()).seq, 1);
    }

    #[test]
    fn test_emit_is_frame_then_emit() {
        let (mut a, mut b) = (Sequencer::new(7, 191), Sequencer::new(7, 191));
        let msg = Message::Heartbeat(Heartbeat::default());
        let (mut x, mut y) = ([0u8; 64], [0u8; 64]);
        for _ in 0..3 {
            let n = a.emit(&msg, &mut x).unwrap();
            assert_eq!(b.frame(msg).emit(&mut y), Ok(n));
            assert_eq!(x[..n], y[..n]);
        }
        // A buffer too small takes no sequence number and writes nothing.
        let mut small = [0u8; 4];
        assert_eq!(a.emit(&msg, &mut small), Err(WireError::BufferTooSmall));
        assert_eq!((a.peek(), small), (3, [0; 4]));
    }

    proptest::proptest! {
        /// `emit_tunnel` writes the bytes of the `TUNNEL` message's frame, for payloads of
        /// every length with zeros anywhere (all zero included); too long is refused.
        #[test]
        fn emit_tunnel_is_emit_of_the_message(
            payload_type in 0u16..=2,
            target in proptest::array::uniform2(0u8..=1),
            payload in proptest::collection::vec(
                proptest::prop_oneof![3 => proptest::strategy::Just(0u8), 1 => 1u8..=255],
                0..=130,
            ),
        ) {
            let (mut a, mut b) = (Sequencer::new(9, 191), Sequencer::new(9, 191));
            let (mut x, mut y) = ([0u8; 300], [0u8; 300]);
            let got = a.emit_tunnel(payload_type, target, &payload, &mut x);
            if payload.len() > super::super::TUNNEL_PAYLOAD_LEN {
                proptest::prop_assert_eq!(got, Err(WireError::BadLength));
                proptest::prop_assert_eq!(a.peek(), 0);
                return Ok(());
            }
            let mut t = super::super::Tunnel {
                payload_type,
                target_system: target[0],
                target_component: target[1],
                payload_length: payload.len() as u8,
                ..Default::default()
            };
            t.payload[..payload.len()].copy_from_slice(&payload);
            let n = b.emit(&Message::Tunnel(t), &mut y).unwrap();
            proptest::prop_assert_eq!(got, Ok(n));
            proptest::prop_assert_eq!(&x[..n], &y[..n]);
            // Written in place: the same bytes, whatever the buffer held before.
            let mut z = [0xA5u8; 300];
            let c = Sequencer::new(9, 191).emit_tunnel_with(
                payload_type,
                target,
                |field| {
                    field[..payload.len()].copy_from_slice(&payload);
                    payload.len()
                },
                &mut z,
            );
            proptest::prop_assert_eq!(c, Ok(n));
            proptest::prop_assert_eq!(&z[..n], &y[..n]);
            // Too small a buffer: nothing written, no number taken.
            let mut small = std::vec![0u8; n - 1];
            let r = a.emit_tunnel(payload_type, target, &payload, &mut small);
            proptest::prop_assert_eq!(r, Err(WireError::BufferTooSmall));
            proptest::prop_assert_eq!(a.peek(), 1);
            proptest::prop_assert!(small.iter().all(|&b| b == 0));
        }
    }

    #[test]
    fn emit_tunnel_with_refuses_a_short_buffer_and_a_long_payload() {
        let mut a = Sequencer::new(9, 191);
        // A frame buffer that cannot hold the whole payload field: `write` is not called.
        let mut short = [0u8; 10 + 5 + 128 + 1];
        let r = a.emit_tunnel_with(0, [0, 0], |_| unreachable!(), &mut short);
        assert_eq!((r, a.peek()), (Err(WireError::BufferTooSmall), 0));
        assert!(short.iter().all(|&b| b == 0));
        let mut buf = [0u8; 10 + 5 + 128 + 2];
        let r = a.emit_tunnel_with(0, [0, 0], |field| field.len() + 1, &mut buf);
        assert_eq!((r, a.peek()), (Err(WireError::BadLength), 0));
        // The whole field, all zero: only the fields up to `payload_length` (128) are sent.
        let r = a.emit_tunnel_with(0, [0, 0], |field| field.len(), &mut buf);
        assert_eq!((r, a.peek()), (Ok(10 + 5 + 2), 1));
    }

    #[test]
    fn test_independent_per_system() {
        let mut a = Sequencer::new(1, 1);
        let mut b = Sequencer::new(2, 1);
        a.next_seq();
        a.next_seq();
        assert_eq!((a.next_seq(), b.next_seq()), (2, 0));
        assert_eq!((a.sysid(), b.sysid(), b.compid()), (1, 2, 1));
    }

    #[test]
    fn test_frames_lost() {
        assert_eq!(frames_lost(4, 5), 0);
        assert_eq!(frames_lost(255, 0), 0);
        assert_eq!(frames_lost(250, 3), 8);
        assert_eq!(frames_lost(7, 7), 255);
    }
}

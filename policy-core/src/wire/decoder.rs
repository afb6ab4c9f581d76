//! Stream decoder: frames out of an arbitrary byte stream (serial link, UDP, a log file).

use super::frame::{
    check_header, parse_raw, FrameRepr, RawFrame, HEADER_LEN, MAGIC, MAX_FRAME_LEN,
};
use super::generated::ALL_MESSAGES;
use super::WireError;

/// Size of the decoder's buffer: the longest MAVLink 2 frame, signature included.
pub const DECODER_BUF_LEN: usize = 280;

/// Splits a byte stream into MAVLink 2 frames, resynchronising after garbage and errors.
///
/// * Bytes before a `0xFD` are skipped silently (counted in [`skipped`](Self::skipped)).
/// * A candidate frame is judged as soon as its bytes allow: a bad incompat flag, an
///   unknown message id or an impossible length at the header, a bad checksum once the
///   whole frame is in. Each such frame is reported once as an `Err`, and scanning restarts
///   at the byte after its `0xFD`, so a valid frame hidden inside it is still found.
///
/// Feed it with [`decode`](Self::decode) (an iterator over everything a slice completes) or
/// byte by byte with [`push`](Self::push). The decoder holds at most one partial frame in a
/// fixed 280-byte buffer; it never allocates and never panics.
#[derive(Debug, Clone)]
pub struct Decoder {
    buf: [u8; DECODER_BUF_LEN],
    len: usize,
    skipped: u32,
}

impl Default for Decoder {
    fn default() -> Self {
        Self::new()
    }
}

impl Decoder {
    /// An empty decoder (usable in a `static`).
    pub const fn new() -> Self {
        Decoder {
            buf: [0; DECODER_BUF_LEN],
            len: 0,
            skipped: 0,
        }
    }

    /// Feeds one byte; returns what it completes, if anything.
    ///
    /// After an error the bytes already buffered are rescanned and may hold more than one
    /// result; `push` returns the first, the next call (or [`poll`](Self::poll)) the
    /// others. [`decode`](Self::decode) drains them for you.
    pub fn push(&mut self, byte: u8) -> Option<Result<FrameRepr, WireError>> {
        self.append(byte);
        self.poll()
    }

    /// Everything that the bytes of `data` complete, in stream order.
    pub fn decode<'d, 'b>(&'d mut self, data: &'b [u8]) -> Decode<'d, 'b> {
        self.decode_only::<ALL_MESSAGES>(data)
    }

    /// [`Decoder::decode`] decoding only the messages of `SET` (their `BIT`s, see
    /// [`super::Message::parse_payload_only`]): a whole, checksummed frame of another
    /// message is [`WireError::UnknownMessage`], once, and scanning goes on after it (the
    /// frame is whole and valid: no frame starts inside it).
    pub fn decode_only<'d, 'b, const SET: u32>(
        &'d mut self,
        data: &'b [u8],
    ) -> Decode<'d, 'b, SET> {
        Decode {
            decoder: self,
            input: data,
        }
    }

    /// Judges the buffered bytes without new input: returns the next result if the buffer
    /// holds one, `None` once it holds nothing or only the start of a frame.
    pub fn poll(&mut self) -> Option<Result<FrameRepr, WireError>> {
        self.poll_only::<ALL_MESSAGES>()
    }

    /// [`Decoder::poll`] decoding only the messages of `SET`.
    pub fn poll_only<const SET: u32>(&mut self) -> Option<Result<FrameRepr, WireError>> {
        self.poll_with(&mut |r: Result<RawFrame<'_>, WireError>| {
            r.and_then(|raw| raw.repr_only::<SET>())
        })
    }

    /// Everything that the bytes of `data` complete, in stream order, each handed to `f` as
    /// [`Decoder::decode`] would return it but undecoded: a [`RawFrame`] borrowed from the
    /// input or from the decoder's buffer, checked as a frame of any known message.
    pub fn decode_raw(&mut self, data: &[u8], mut f: impl FnMut(Result<RawFrame<'_>, WireError>)) {
        let mut d = self.decode(data);
        while d.next_with(&mut f).is_some() {}
    }

    /// [`Decoder::poll`], the result handed to `f` as a frame borrowed from the buffer; `f`'s
    /// answer is returned.
    fn poll_with<R>(
        &mut self,
        f: &mut impl FnMut(Result<RawFrame<'_>, WireError>) -> R,
    ) -> Option<R> {
        loop {
            let len = self.len.min(DECODER_BUF_LEN);
            let buf = self.buf.get(..len).unwrap_or(&[]);
            match check_header(buf) {
                Ok(None) => return None,
                Ok(Some((frame_len, _))) if frame_len > len => return None,
                Ok(Some(_)) => {
                    let (r, n) = match parse_raw(buf) {
                        Ok((raw, n)) => (f(Ok(raw)), n),
                        Err(e) => (f(Err(e)), 1),
                    };
                    self.consume(n);
                    return Some(r);
                }
                Err(WireError::BadMagic) => {
                    let n = buf.iter().position(|&b| b == MAGIC).unwrap_or(len);
                    self.skipped = self
                        .skipped
                        .saturating_add(u32::try_from(n).unwrap_or(u32::MAX));
                    self.consume(n);
                }
                Err(e) => {
                    self.consume(1);
                    return Some(f(Err(e)));
                }
            }
        }
    }

    /// Number of bytes skipped as garbage outside any candidate frame (saturating).
    pub const fn skipped(&self) -> u32 {
        self.skipped
    }

    /// Number of bytes buffered: the start of a frame, or bytes waiting to be rescanned.
    pub const fn buffered(&self) -> usize {
        self.len
    }

    /// Drops the buffered bytes (e.g. after a link reset).
    pub fn reset(&mut self) {
        self.len = 0;
    }

    /// How many bytes the decoder can take before its verdict may change: the rest of the
    /// header while it is incomplete (its checks run in the order of the bytes they read, so
    /// judging the whole header at once gives the verdict byte-by-byte judging gives), then the
    /// bytes still missing from a frame whose header is complete and valid (0 otherwise).
    fn pending(&self) -> usize {
        let len = self.len.min(DECODER_BUF_LEN);
        if len < HEADER_LEN {
            return HEADER_LEN - len;
        }
        match check_header(self.buf.get(..len).unwrap_or(&[])) {
            Ok(Some((frame_len, _))) => frame_len.saturating_sub(len),
            _ => 0,
        }
    }

    /// [`Decoder::append`] of each byte of `bytes`; in one copy when they fit behind the
    /// buffered start of a frame.
    fn append_slice(&mut self, bytes: &[u8]) {
        let end = self.len.saturating_add(bytes.len());
        match self.buf.get_mut(self.len..end) {
            Some(dst) if self.len > 0 => {
                for (d, s) in dst.iter_mut().zip(bytes) {
                    *d = *s;
                }
                self.len = end;
            }
            _ => {
                for &b in bytes {
                    self.append(b);
                }
            }
        }
    }

    fn append(&mut self, byte: u8) {
        // Nothing buffered and not a start marker: skip without touching the buffer.
        if self.len == 0 && byte != MAGIC {
            self.skipped = self.skipped.saturating_add(1);
            return;
        }
        // Cannot happen (a judged buffer is shorter than MAX_FRAME_LEN < DECODER_BUF_LEN),
        // but if it did, losing the oldest byte is the safe answer.
        if self.len >= DECODER_BUF_LEN {
            self.consume(1);
        }
        if let Some(slot) = self.buf.get_mut(self.len) {
            *slot = byte;
            self.len = self.len.saturating_add(1);
        }
    }

    /// Removes the first `n` buffered bytes.
    fn consume(&mut self, n: usize) {
        let Some(live) = self.buf.get_mut(..self.len) else {
            // len is never above the buffer size; if it were, start over.
            self.len = 0;
            return;
        };
        if n >= live.len() {
            self.len = 0;
        } else {
            // Element by element rather than `copy_within`: a shift is rare (garbage, or a
            // frame behind another in one read), and the loop spares a small image the
            // 1.5 KiB `memmove` of compiler-builtins.
            let rest = live.len() - n;
            for i in 0..rest {
                if let Some(v) = live.get(i + n).copied() {
                    if let Some(d) = live.get_mut(i) {
                        *d = v;
                    }
                }
            }
            self.len = rest;
        }
    }
}

const _: () = assert!(MAX_FRAME_LEN < DECODER_BUF_LEN);

/// Iterator returned by [`Decoder::decode`].
#[derive(Debug)]
pub struct Decode<'d, 'b, const SET: u32 = ALL_MESSAGES> {
    decoder: &'d mut Decoder,
    input: &'b [u8],
}

impl<const SET: u32> Decode<'_, '_, SET> {
    /// The input bytes not fed to the decoder yet.
    pub fn remaining(&self) -> &[u8] {
        self.input
    }
}

impl<const SET: u32> core::iter::FusedIterator for Decode<'_, '_, SET> {}

impl<const SET: u32> Iterator for Decode<'_, '_, SET> {
    type Item = Result<FrameRepr, WireError>;

    fn next(&mut self) -> Option<Self::Item> {
        self.next_with(&mut |r: Result<RawFrame<'_>, WireError>| {
            r.and_then(|raw| raw.repr_only::<SET>())
        })
    }
}

impl<const SET: u32> Decode<'_, '_, SET> {
    /// The next result, handed to `f` undecoded ([`Decoder::decode_raw`]); `f`'s answer is
    /// returned, `None` once the input is used up.
    fn next_with<R>(
        &mut self,
        f: &mut impl FnMut(Result<RawFrame<'_>, WireError>) -> R,
    ) -> Option<R> {
        loop {
            if let Some(result) = self.decoder.poll_with(f) {
                return Some(result);
            }
            if self.input.is_empty() {
                return None;
            }
            // Nothing buffered and a frame starting the input: judged where it lies, without
            // the copy into the buffer. A whole, valid frame is returned; one the buffered path
            // would refuse with the bytes at hand (a bad header, a bad checksum) is reported
            // here, once, and scanning goes on at the byte after its start marker, as it would
            // there (so its checksum is not computed twice). Garbage before a start marker and
            // a frame that goes on past the input take the buffered path.
            if self.decoder.len == 0 {
                let input = self.input;
                match parse_raw(input) {
                    Ok((raw, n)) => {
                        self.input = input.get(n..).unwrap_or(&[]);
                        return Some(f(Ok(raw)));
                    }
                    Err(WireError::BadMagic | WireError::Truncated) => {}
                    Err(e) => {
                        self.input = input.get(1..).unwrap_or(&[]);
                        return Some(f(Err(e)));
                    }
                }
            }
            // The header's bytes, then (once it is judged) the frame's remaining ones cannot
            // change the verdict before they are all in: take them at once instead of judging
            // after each.
            let take = self.decoder.pending().clamp(1, self.input.len());
            let (head, rest) = self
                .input
                .split_at_checked(take)
                .unwrap_or((self.input, &[]));
            self.input = rest;
            self.decoder.append_slice(head);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::frame::parse_frame;
    use super::super::frame::tests::{fixtures, heartbeat_repr, same, HEARTBEAT_BYTES};
    use super::super::message::{Heartbeat, Message};
    use super::*;
    use std::vec::Vec;

    fn decode_all(bytes: &[u8]) -> Vec<Result<FrameRepr, WireError>> {
        let mut d = Decoder::new();
        let mut out: Vec<_> = d.decode(bytes).collect();
        assert!(d.buffered() < MAX_FRAME_LEN);
        out.extend(core::iter::from_fn(|| d.poll()));
        out
    }

    fn stream_of_fixtures() -> Vec<u8> {
        fixtures()
            .iter()
            .flat_map(|(b, _)| b.iter().copied())
            .collect()
    }

    #[test]
    fn test_fixture_stream() {
        let stream = stream_of_fixtures();
        let got = decode_all(&stream);
        let want = fixtures();
        assert_eq!(got.len(), want.len());
        for (g, (_, w)) in got.iter().zip(want.iter()) {
            assert!(same(g.as_ref().expect("valid frame"), w));
        }
    }

    #[test]
    fn test_chunking_does_not_matter() {
        let stream = stream_of_fixtures();
        let whole = decode_all(&stream);
        for chunk in [1, 2, 3, 7, 20, 64] {
            let mut d = Decoder::new();
            let mut got = Vec::new();
            for c in stream.chunks(chunk) {
                got.extend(d.decode(c));
            }
            assert_eq!(got.len(), whole.len(), "chunk {chunk}");
        }
        // push(), byte by byte.
        let mut d = Decoder::new();
        let n = stream.iter().filter_map(|&b| d.push(b)).count();
        assert_eq!(n, whole.len());
        assert_eq!(d.buffered(), 0);
    }

    #[test]
    fn test_garbage_between_frames() {
        let mut stream = Vec::new();
        stream.extend_from_slice(b"\x00\x01garbage\xFE\xFF");
        stream.extend_from_slice(&HEARTBEAT_BYTES);
        stream.extend_from_slice(b"more junk \x55\xAA");
        stream.extend_from_slice(&HEARTBEAT_BYTES);
        let mut d = Decoder::new();
        let got: Vec<_> = d.decode(&stream).collect();
        assert_eq!(got, [Ok(heartbeat_repr()), Ok(heartbeat_repr())]);
        assert_eq!(d.skipped(), 11 + 12);
    }

    #[test]
    fn test_resync_after_false_start() {
        // A stray 0xFD whose "header" claims a long HEARTBEAT-sized frame that swallows a real
        // frame: reported as BadCrc once complete, then the real frame is found inside it.
        let mut stream = std::vec![0xFD, 9, 0, 0, 0, 0, 0, 0, 0, 0];
        stream.extend_from_slice(&HEARTBEAT_BYTES);
        let got = decode_all(&stream);
        assert_eq!(got, [Err(WireError::BadCrc), Ok(heartbeat_repr())]);
    }

    #[test]
    fn test_resync_after_bad_header() {
        // 0xFD followed by a signed-frame flag, then an unknown id, then a real frame.
        let mut stream = std::vec![0xFD, 9, 0x01];
        stream.extend_from_slice(&[0xFD, 1, 0, 0, 0, 1, 1, 0x39, 0x30, 0x00, 0, 0, 0]);
        stream.extend_from_slice(&HEARTBEAT_BYTES);
        let got = decode_all(&stream);
        assert_eq!(
            got,
            [
                Err(WireError::Unsupported),
                Err(WireError::UnknownMessage(12345)),
                Ok(heartbeat_repr())
            ]
        );
    }

    #[test]
    fn test_bad_length_is_reported() {
        let mut bytes = HEARTBEAT_BYTES;
        bytes[1] = 40;
        let mut stream = bytes.to_vec();
        stream.extend_from_slice(&HEARTBEAT_BYTES);
        assert_eq!(
            decode_all(&stream),
            [Err(WireError::BadLength), Ok(heartbeat_repr())]
        );
    }

    #[test]
    fn test_bad_crc_then_good() {
        let mut bad = HEARTBEAT_BYTES;
        bad[12] ^= 0x10;
        let mut stream = bad.to_vec();
        stream.extend_from_slice(&HEARTBEAT_BYTES);
        assert_eq!(
            decode_all(&stream),
            [Err(WireError::BadCrc), Ok(heartbeat_repr())]
        );
    }

    #[test]
    fn test_bit_flips_in_stream() {
        // Every single-bit flip of every fixture, followed by an intact heartbeat: the flip is
        // never accepted, nothing panics, and the heartbeat behind it is always recovered.
        for (bytes, _) in fixtures() {
            for i in 0..bytes.len() {
                for bit in 0..8 {
                    let mut stream = bytes.to_vec();
                    stream[i] ^= 1 << bit;
                    stream.extend_from_slice(&HEARTBEAT_BYTES);
                    let got = decode_all(&stream);
                    let oks: Vec<_> = got.iter().filter_map(|r| r.as_ref().ok()).collect();
                    assert!(
                        !oks.is_empty() && oks.iter().all(|r| **r == heartbeat_repr()),
                        "flip {i}:{bit}: {got:?}"
                    );
                    assert!(got.iter().any(|r| r.is_err()) || i == 0, "flip {i}:{bit}");
                }
            }
        }
    }

    /// What decoding `pieces` one after the other with `decode_only::<SET>` gives (results
    /// as text: a fixture carries a NaN field), and the decoder's counts after them.
    fn decoded<'a, const SET: u32>(
        pieces: impl IntoIterator<Item = &'a [u8]>,
    ) -> (Vec<String>, u32, usize) {
        let mut d = Decoder::new();
        let mut out = Vec::new();
        for piece in pieces {
            out.extend(d.decode_only::<SET>(piece).map(|r| std::format!("{r:?}")));
        }
        (out, d.skipped(), d.buffered())
    }

    /// The buffered path alone: one byte appended at a time, polled after each.
    fn reference<const SET: u32>(stream: &[u8]) -> (Vec<String>, u32, usize) {
        let mut d = Decoder::new();
        let mut out = Vec::new();
        for &b in stream {
            d.append(b);
            out.extend(core::iter::from_fn(|| d.poll_only::<SET>()).map(|r| std::format!("{r:?}")));
        }
        (out, d.skipped(), d.buffered())
    }

    #[test]
    fn test_bulk_decoding_equals_byte_by_byte() {
        // A whole frame at the start of the input, with nothing buffered, is parsed where it
        // lies (no copy into the buffer); any other input goes through the buffer. Both must
        // give the same results, errors included, and leave the same counts: every bit flip of
        // every fixture between intact frames and garbage, in pieces of several sizes, with
        // every message decoded, with heartbeats only, and with none.
        const HB: u32 = super::super::generated::Heartbeat::BIT;
        let mut x: u32 = 0x9E37_79B9;
        for (bytes, _) in fixtures() {
            for i in 0..bytes.len() {
                for bit in 0..8 {
                    x ^= x << 13;
                    x ^= x >> 17;
                    x ^= x << 5;
                    let mut stream = if x % 3 == 0 {
                        std::vec![0x55, MAGIC, 3]
                    } else {
                        Vec::new()
                    };
                    stream.extend_from_slice(&HEARTBEAT_BYTES);
                    let at = stream.len() + i;
                    stream.extend_from_slice(bytes);
                    stream[at] ^= 1 << bit;
                    stream.extend_from_slice(bytes);
                    stream.extend_from_slice(&HEARTBEAT_BYTES);
                    let chunk = 1 + (x as usize >> 8) % 80;
                    let what = std::format!("flip {i}:{bit}, pieces of {chunk}");
                    let all = reference::<ALL_MESSAGES>(&stream);
                    assert_eq!(decoded::<ALL_MESSAGES>([&stream[..]]), all, "{what}, whole");
                    assert_eq!(decoded::<ALL_MESSAGES>(stream.chunks(chunk)), all, "{what}");
                    assert_eq!(
                        decoded::<HB>(stream.chunks(chunk)),
                        reference::<HB>(&stream),
                        "{what}, HB"
                    );
                    assert_eq!(
                        decoded::<0>(stream.chunks(chunk)),
                        reference::<0>(&stream),
                        "{what}, none"
                    );
                    // Two pieces, split anywhere: a piece can start with a whole frame while
                    // the decoder still holds the start of another.
                    for at in 0..=stream.len() {
                        let (a, b) = stream.split_at(at);
                        assert_eq!(
                            decoded::<ALL_MESSAGES>([a, b]),
                            all,
                            "{what}, split at {at}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn test_pseudo_random_garbage_never_panics() {
        let mut x: u32 = 0x1234_5678;
        let mut noise = [0u8; 4096];
        for b in noise.iter_mut() {
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            // Plenty of start markers to exercise the rescans.
            *b = if x % 7 == 0 { MAGIC } else { x as u8 };
        }
        let mut d = Decoder::new();
        let mut count = 0;
        for chunk in noise.chunks(33) {
            for r in d.decode(chunk) {
                count += 1;
                if let Ok(repr) = r {
                    let mut buf = [0u8; MAX_FRAME_LEN];
                    let n = repr.emit(&mut buf).expect("fits");
                    assert!(same(&parse_frame(&buf[..n]).expect("re-parses").0, &repr));
                }
            }
            assert!(d.buffered() < MAX_FRAME_LEN);
        }
        assert!(count > 0);
        // A real frame after the noise is still found.
        let mut stream = HEARTBEAT_BYTES.to_vec();
        stream.extend_from_slice(&HEARTBEAT_BYTES);
        let got: Vec<_> = d.decode(&stream).filter_map(Result::ok).collect();
        assert!(got.contains(&heartbeat_repr()));
    }

    #[test]
    fn test_push_leaves_backlog_for_poll() {
        // A stray header announcing a full BATTERY_STATUS (66 bytes) swallows two complete
        // heartbeats. The push that completes it reports BadCrc; the heartbeats wait in the
        // buffer and come out of poll() without further input.
        let mut stream = std::vec![0xFD, 54, 0, 0, 0, 0, 0, 147, 0, 0];
        stream.extend_from_slice(&HEARTBEAT_BYTES);
        stream.extend_from_slice(&HEARTBEAT_BYTES);
        stream.extend_from_slice(&[0; 14]);
        assert_eq!(stream.len(), 66);
        let mut d = Decoder::new();
        let pushed: Vec<_> = stream.iter().filter_map(|&b| d.push(b)).collect();
        assert_eq!(pushed, [Err(WireError::BadCrc)]);
        let polled: Vec<_> = core::iter::from_fn(|| d.poll()).collect();
        assert_eq!(polled, [Ok(heartbeat_repr()), Ok(heartbeat_repr())]);
        assert_eq!(d.buffered(), 0);
    }

    #[test]
    fn test_static_decoder_and_reset() {
        static EMPTY: Decoder = Decoder::new();
        let mut d = EMPTY.clone();
        assert!(d.push(0xFD).is_none());
        assert_eq!(d.buffered(), 1);
        d.reset();
        assert_eq!(d.buffered(), 0);
        let hb: Message = Heartbeat::default().into();
        assert_eq!(hb.msg_id(), 0);
    }
}

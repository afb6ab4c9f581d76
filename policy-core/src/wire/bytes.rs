//! Little-endian cursors over payload bytes that cannot panic.
//!
//! A [`Reader`] past the end of its input reads zeros: that is exactly MAVLink 2's
//! zero-extension of truncated payloads. A [`Writer`] past the end of its output drops bytes;
//! every message writes into an array of its own full length, so that never happens.

/// `payload` zero-extended (or cut) to `N` bytes: MAVLink 2's zero-extension of a truncated
/// payload in one copy, so that a [`Reader`] over the result reads every field whole, at
/// offsets known when it is compiled (no run-time length, no call to `memcpy` per field).
#[inline]
pub(crate) fn zero_extended<const N: usize>(payload: &[u8]) -> [u8; N] {
    let mut out = [0u8; N];
    let n = payload.len().min(N);
    if let (Some(d), Some(s)) = (out.get_mut(..n), payload.get(..n)) {
        d.copy_from_slice(s);
    }
    out
}

/// Reads little-endian values in sequence; missing bytes read as zero.
pub(crate) struct Reader<'a> {
    buf: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    pub(crate) const fn new(buf: &'a [u8]) -> Self {
        Reader { buf, pos: 0 }
    }

    /// The next `N` bytes (a `uint8_t[N]` field in one copy).
    pub(crate) fn array<const N: usize>(&mut self) -> [u8; N] {
        let rest = self.buf.get(self.pos..).unwrap_or(&[]);
        self.pos = self.pos.saturating_add(N);
        // The whole field present: one copy of a known length (the zero-extending copy
        // below has a run-time length, a call to `memcpy` per field).
        if let Some(whole) = rest.first_chunk::<N>() {
            return *whole;
        }
        let mut out = [0u8; N];
        for (d, s) in out.iter_mut().zip(rest) {
            *d = *s;
        }
        out
    }

    pub(crate) fn u8(&mut self) -> u8 {
        u8::from_le_bytes(self.array())
    }

    pub(crate) fn i8(&mut self) -> i8 {
        i8::from_le_bytes(self.array())
    }

    pub(crate) fn u16(&mut self) -> u16 {
        u16::from_le_bytes(self.array())
    }

    pub(crate) fn i16(&mut self) -> i16 {
        i16::from_le_bytes(self.array())
    }

    pub(crate) fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.array())
    }

    pub(crate) fn i32(&mut self) -> i32 {
        i32::from_le_bytes(self.array())
    }

    pub(crate) fn f32(&mut self) -> f32 {
        f32::from_le_bytes(self.array())
    }

    pub(crate) fn u64(&mut self) -> u64 {
        u64::from_le_bytes(self.array())
    }
}

/// Writes little-endian values in sequence; bytes past the end are dropped.
pub(crate) struct Writer<'a> {
    buf: &'a mut [u8],
    pos: usize,
}

impl<'a> Writer<'a> {
    pub(crate) fn new(buf: &'a mut [u8]) -> Self {
        Writer { buf, pos: 0 }
    }

    /// Writes `src` as is (a `uint8_t[N]` field in one copy).
    pub(crate) fn bytes(&mut self, src: &[u8]) {
        // Room for all of `src`: a copy of exactly its length (known where the call is
        // inlined, so no call to `memcpy`); else the bytes that fit.
        let whole = self
            .pos
            .checked_add(src.len())
            .and_then(|end| self.buf.get_mut(self.pos..end));
        let dst = match whole {
            Some(dst) => Some(dst),
            None => self.buf.get_mut(self.pos..),
        };
        if let Some(dst) = dst {
            for (d, s) in dst.iter_mut().zip(src) {
                *d = *s;
            }
        }
        self.pos = self.pos.saturating_add(src.len());
    }

    pub(crate) fn u8(&mut self, v: u8) {
        self.bytes(&v.to_le_bytes());
    }

    pub(crate) fn i8(&mut self, v: i8) {
        self.bytes(&v.to_le_bytes());
    }

    pub(crate) fn u16(&mut self, v: u16) {
        self.bytes(&v.to_le_bytes());
    }

    pub(crate) fn i16(&mut self, v: i16) {
        self.bytes(&v.to_le_bytes());
    }

    pub(crate) fn u32(&mut self, v: u32) {
        self.bytes(&v.to_le_bytes());
    }

    pub(crate) fn i32(&mut self, v: i32) {
        self.bytes(&v.to_le_bytes());
    }

    pub(crate) fn f32(&mut self, v: f32) {
        self.bytes(&v.to_le_bytes());
    }

    pub(crate) fn u64(&mut self, v: u64) {
        self.bytes(&v.to_le_bytes());
    }

    /// Bytes written so far (including any dropped past the end).
    #[cfg(test)]
    pub(crate) const fn position(&self) -> usize {
        self.pos
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn test_reader_zero_extends() {
        let mut r = Reader::new(&[0x78, 0x56, 0x34]);
        assert_eq!(r.u32(), 0x0034_5678);
        assert_eq!(r.u16(), 0);
        assert_eq!(r.f32(), 0.0);
    }

    #[test]
    fn test_writer_drops_past_end() {
        let mut buf = [0u8; 3];
        let mut w = Writer::new(&mut buf);
        w.u16(0xBEEF);
        w.u32(0x1122_3344);
        assert_eq!(w.position(), 6);
        assert_eq!(buf, [0xEF, 0xBE, 0x44]);
    }

    #[test]
    fn test_signed_and_float() {
        let mut buf = [0u8; 11];
        let mut w = Writer::new(&mut buf);
        w.i8(-1);
        w.i16(-2);
        w.i32(-3);
        w.f32(1.5);
        let mut r = Reader::new(&buf);
        assert_eq!((r.i8(), r.i16(), r.i32(), r.f32()), (-1, -2, -3, 1.5));
    }
}

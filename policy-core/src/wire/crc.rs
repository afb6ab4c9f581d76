//! CRC-16/MCRF4XX (the "X.25" checksum of MAVLink): polynomial 0x1021 reflected (0x8408),
//! initial value 0xFFFF, no final XOR.

/// Initial value of the MAVLink checksum.
pub const CRC_INIT: u16 = 0xFFFF;

/// Folds one byte into a running checksum (MAVLink's `crc_accumulate`).
#[inline]
pub const fn accumulate(crc: u16, byte: u8) -> u16 {
    let tmp = byte ^ (crc as u8);
    let tmp = tmp ^ (tmp << 4);
    let tmp = tmp as u16;
    (crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)
}

/// Bytes per step of [`accumulate_slice`]: 16 on 64-bit hosts (8 KiB of tables), 4 on the
/// 32-bit microcontrollers (2 KiB of flash).
#[cfg(target_pointer_width = "64")]
const STEP: usize = 16;
#[cfg(not(target_pointer_width = "64"))]
const STEP: usize = 4;

/// Tables of [`accumulate_slice`] (`STEP` x 512 B): `TABLES[0][b]` is `accumulate(0, b)`, and
/// `TABLES[k][b]` the same byte followed by `k` zero bytes. Evaluated at compile time, where
/// an index out of range is a build error, never a panic.
#[allow(clippy::indexing_slicing)]
const TABLES: [[u16; 256]; STEP] = {
    let mut t = [[0u16; 256]; STEP];
    let mut i = 0;
    while i < 256 {
        t[0][i] = accumulate(0, i as u8);
        i += 1;
    }
    let mut k = 1;
    while k < STEP {
        let mut i = 0;
        while i < 256 {
            let c = t[k - 1][i];
            t[k][i] = (c >> 8) ^ t[0][(c & 0xFF) as usize];
            i += 1;
        }
        k += 1;
    }
    t
};

/// Folds a byte slice into a running checksum, `STEP` bytes per step from tables, the same
/// value as [`accumulate`] byte by byte (the CRC is linear: `accumulate(c, b)` is
/// `(c >> 8) ^ accumulate(0, b ^ c as u8)`, and a byte followed by `k` others contributes
/// its table entry of `k` zero bytes).
#[inline]
pub fn accumulate_slice(crc: u16, data: &[u8]) -> u16 {
    let at = |k: usize, i: u8| {
        TABLES
            .get(k)
            .and_then(|t| t.get(usize::from(i)))
            .copied()
            .unwrap_or(0)
    };
    let mut crc = crc;
    let mut chunks = data.chunks_exact(STEP);
    for c in &mut chunks {
        crc = step(crc, c, &at);
    }
    let rest = chunks.remainder();
    // On the hosts, 8 of the last 15 bytes in a half step.
    #[cfg(target_pointer_width = "64")]
    let rest = match rest.split_first_chunk::<8>() {
        Some((half, rest)) => {
            crc = step8(crc, half, &at);
            rest
        }
        None => rest,
    };
    tail(crc, rest, &at)
}

/// One step of [`accumulate_slice`] over `STEP` bytes, written out (a loop over the bytes
/// costs the microcontrollers a fifth more instructions per frame). Only the first two
/// bytes' lookups depend on the running checksum: the others are XORed together first and
/// those two last, so that a step's dependency chain is one lookup and two XORs. Written as
/// one XOR after another from the first byte, the compiler keeps that order, and the chain
/// runs through all of the step's lookups (1.3 to 1.4 times slower for 8-byte steps on the
/// 2-core host, docs/RESULTS.md).
///
/// On the hosts a step is 16 bytes: 1.1 to 1.4 times (median 1.2) faster than 8 on a split
/// turn's mix of frame lengths, alternating, on the 2-core host; a remainder of 8 to 15 bytes
/// takes an 8-byte step ([`step8`]) before the tail.
#[cfg(target_pointer_width = "64")]
#[inline(always)]
fn step(crc: u16, c: &[u8], at: &impl Fn(usize, u8) -> u16) -> u16 {
    match *c {
        [a, b, d, e, f, g, h, i, j, k, l, m, n, o, p, q] => {
            let [lo, hi] = crc.to_le_bytes();
            let x = ((at(13, d) ^ at(12, e)) ^ (at(11, f) ^ at(10, g)))
                ^ ((at(9, h) ^ at(8, i)) ^ (at(7, j) ^ at(6, k)));
            let y = ((at(5, l) ^ at(4, m)) ^ (at(3, n) ^ at(2, o))) ^ (at(1, p) ^ at(0, q));
            (x ^ y) ^ (at(15, a ^ lo) ^ at(14, b ^ hi))
        }
        _ => crc,
    }
}

/// [`step`] over 8 bytes (the tables of at most 7 zero bytes after).
#[cfg(target_pointer_width = "64")]
#[inline(always)]
fn step8(crc: u16, c: &[u8; 8], at: &impl Fn(usize, u8) -> u16) -> u16 {
    let [a, b, d, e, f, g, h, i] = *c;
    let [lo, hi] = crc.to_le_bytes();
    let rest = (at(5, d) ^ at(4, e)) ^ (at(3, f) ^ at(2, g)) ^ (at(1, h) ^ at(0, i));
    rest ^ (at(7, a ^ lo) ^ at(6, b ^ hi))
}

#[cfg(not(target_pointer_width = "64"))]
#[inline(always)]
fn step(crc: u16, c: &[u8], at: &impl Fn(usize, u8) -> u16) -> u16 {
    match *c {
        [a, b, d, e] => {
            let [lo, hi] = crc.to_le_bytes();
            (at(1, d) ^ at(0, e)) ^ (at(3, a ^ lo) ^ at(2, b ^ hi))
        }
        _ => crc,
    }
}

/// The last bytes of [`accumulate_slice`] (fewer than 8) in one step as well: from two
/// bytes on, the checksum is all folded into the first two, so the tables of `r - 1 - i`
/// zero bytes after byte `i` give it, as in [`step`]; one byte is [`accumulate`] from the
/// table.
#[cfg(target_pointer_width = "64")]
#[inline(always)]
fn tail(crc: u16, rest: &[u8], at: &impl Fn(usize, u8) -> u16) -> u16 {
    let [lo, hi] = crc.to_le_bytes();
    match *rest {
        [] => crc,
        [a] => (crc >> 8) ^ at(0, a ^ lo),
        [a, b] => at(1, a ^ lo) ^ at(0, b ^ hi),
        [a, b, d] => at(0, d) ^ (at(2, a ^ lo) ^ at(1, b ^ hi)),
        [a, b, d, e] => (at(1, d) ^ at(0, e)) ^ (at(3, a ^ lo) ^ at(2, b ^ hi)),
        [a, b, d, e, f] => (at(2, d) ^ at(1, e) ^ at(0, f)) ^ (at(4, a ^ lo) ^ at(3, b ^ hi)),
        [a, b, d, e, f, g] => {
            ((at(3, d) ^ at(2, e)) ^ (at(1, f) ^ at(0, g))) ^ (at(5, a ^ lo) ^ at(4, b ^ hi))
        }
        [a, b, d, e, f, g, h] => {
            let rest = (at(4, d) ^ at(3, e)) ^ (at(2, f) ^ at(1, g)) ^ at(0, h);
            rest ^ (at(6, a ^ lo) ^ at(5, b ^ hi))
        }
        _ => bytewise(crc, rest, at),
    }
}

/// On the microcontrollers the last bytes (at most 3) go one at a time: the written-out step
/// costs their flash more than it saves them instructions (+208 B for the `uart-link` image).
#[cfg(not(target_pointer_width = "64"))]
#[inline(always)]
fn tail(crc: u16, rest: &[u8], at: &impl Fn(usize, u8) -> u16) -> u16 {
    bytewise(crc, rest, at)
}

/// `rest` folded in one byte at a time from the table of no zero bytes ([`accumulate`]).
#[inline(always)]
fn bytewise(crc: u16, rest: &[u8], at: &impl Fn(usize, u8) -> u16) -> u16 {
    rest.iter()
        .fold(crc, |crc, &b| (crc >> 8) ^ at(0, b ^ crc as u8))
}

/// CRC-16/MCRF4XX of `data`, starting from [`CRC_INIT`].
#[inline]
pub fn mcrf4xx(data: &[u8]) -> u16 {
    accumulate_slice(CRC_INIT, data)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_equals_the_bitwise_update() {
        let mut c = 0x1D0Fu16;
        let mut data = [0u8; 64];
        for step in 0..20_000u32 {
            let b = (step.wrapping_mul(2_654_435_761) >> 13) as u8;
            assert_eq!(
                accumulate_slice(c, &[b]),
                accumulate(c, b),
                "crc {c:#06x} byte {b}"
            );
            c = accumulate(c, b) ^ (step as u16);
            data[step as usize % 64] = b;
            // Every length, so that the steps of STEP bytes, the half step and the tail are
            // covered.
            let n = step as usize % 65;
            let bitwise = data[..n].iter().fold(c, |c, &x| accumulate(c, x));
            assert_eq!(accumulate_slice(c, &data[..n]), bitwise, "length {n}");
        }
        for c in [0u16, 0xFFFF, 0x8408, 0x1234] {
            for b in 0..=255u8 {
                assert_eq!(accumulate_slice(c, &[b]), accumulate(c, b));
            }
        }
    }

    #[test]
    fn test_check_value() {
        // The catalogue check value of CRC-16/MCRF4XX.
        assert_eq!(mcrf4xx(b"123456789"), 0x6F91);
        assert_eq!(mcrf4xx(b""), CRC_INIT);
    }

    #[test]
    fn test_incremental() {
        let data = b"MAVLink v2 frame";
        let (a, b) = data.split_at(5);
        assert_eq!(accumulate_slice(mcrf4xx(a), b), mcrf4xx(data));
    }
}

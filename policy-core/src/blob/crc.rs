//! CRC-32/IEEE (ISO-HDLC): reflected, polynomial 0xEDB88320, init and final XOR 0xFFFFFFFF.
//! The check value of `b"123456789"` is 0xCBF43926. Tables built at compile time: on 64-bit
//! targets (the hosts, which check checkpoints of megabytes) a 1 KiB table, a byte per
//! lookup; on 32-bit targets (the microcontrollers, which check one blob once at start) a
//! 64-byte table, half a byte per lookup (the flight image of a 64 KiB part keeps the 960
//! bytes). Both give the same CRC; the choice is by pointer width only.

/// `TABLE8[i]`: the CRC register after shifting byte `i` through (bit by bit).
const TABLE8: [u32; 256] = make_table::<256>();
/// `TABLE4[i]`: the same for the nibble `i`.
const TABLE4: [u32; 16] = make_table::<16>();

/// The table of `N` entries (a power of two): entry `i` is `i` shifted through
/// `log2(N)` bits.
const fn make_table<const N: usize>() -> [u32; N] {
    let bits = N.trailing_zeros();
    let mut table = [0u32; N];
    let mut i = 0;
    while i < N {
        let mut c = i as u32;
        let mut k = 0;
        while k < bits {
            c = if c & 1 != 0 {
                0xEDB8_8320 ^ (c >> 1)
            } else {
                c >> 1
            };
            k += 1;
        }
        table[i] = c;
        i += 1;
    }
    table
}

/// CRC-32/IEEE of `data`, a byte per lookup ([`TABLE8`]).
fn crc32_bytes(data: &[u8]) -> u32 {
    !data.iter().fold(!0u32, |c, &b| {
        let i = usize::from((c as u8) ^ b);
        TABLE8.get(i).copied().unwrap_or(0) ^ (c >> 8)
    })
}

/// CRC-32/IEEE of `data`, half a byte per lookup ([`TABLE4`]).
fn crc32_nibbles(data: &[u8]) -> u32 {
    let look = |c: u32| TABLE4.get((c & 0xF) as usize).copied().unwrap_or(0) ^ (c >> 4);
    !data
        .iter()
        .fold(!0u32, |c, &b| look(look(c ^ u32::from(b))))
}

/// CRC-32/IEEE of `data` (the lookup of this target's pointer width; the other is compiled
/// out).
pub fn crc32(data: &[u8]) -> u32 {
    if cfg!(target_pointer_width = "64") {
        crc32_bytes(data)
    } else {
        crc32_nibbles(data)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Bit-at-a-time reference, straight from the definition.
    fn crc32_bitwise(data: &[u8]) -> u32 {
        let mut c = !0u32;
        for &b in data {
            c ^= u32::from(b);
            for _ in 0..8 {
                c = if c & 1 != 0 {
                    0xEDB8_8320 ^ (c >> 1)
                } else {
                    c >> 1
                };
            }
        }
        !c
    }

    #[test]
    fn test_check_value() {
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
    }

    #[test]
    fn test_fixtures() {
        assert_eq!(crc32(b""), 0);
        assert_eq!(crc32(b"a"), 0xE8B7_BE43);
        assert_eq!(
            crc32(b"The quick brown fox jumps over the lazy dog"),
            0x414F_A339
        );
        assert_eq!(TABLE8[1], 0x7707_3096);
        assert_eq!(TABLE8[255], 0x2D02_EF8D);
    }

    #[test]
    fn test_matches_bitwise() {
        let data: std::vec::Vec<u8> = (0..1000u32).map(|i| (i * 7 + i / 3) as u8).collect();
        for n in [0, 1, 2, 3, 100, 999, 1000] {
            let want = crc32_bitwise(&data[..n]);
            assert_eq!(crc32(&data[..n]), want);
            // Both lookups, whichever this target uses.
            assert_eq!(crc32_bytes(&data[..n]), want, "bytes, length {n}");
            assert_eq!(crc32_nibbles(&data[..n]), want, "nibbles, length {n}");
        }
    }
}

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

/// Folds a byte slice into a running checksum.
#[inline]
pub fn accumulate_slice(crc: u16, data: &[u8]) -> u16 {
    data.iter().fold(crc, |crc, &b| accumulate(crc, b))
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

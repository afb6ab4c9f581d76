//! The one error type of the wire layer.

use core::fmt;

/// Why a MAVLink frame could not be parsed or emitted.
///
/// Small and `Copy`, so that it can be returned from every operation and logged on target.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum WireError {
    /// The input ends before the header or before the end of the frame it announces.
    Truncated,
    /// The first byte is not the MAVLink 2 start marker `0xFD`.
    BadMagic,
    /// `incompat_flags` is not zero (signed frames included): this layer cannot read it.
    Unsupported,
    /// The CRC-16/MCRF4XX over header, payload and CRC_EXTRA does not match.
    BadCrc,
    /// The message id is not one of the messages this layer knows.
    UnknownMessage(u32),
    /// The payload is longer than the message's full length (extensions included).
    BadLength,
    /// The output buffer is shorter than [`FrameRepr::buffer_len`](super::FrameRepr::buffer_len).
    BufferTooSmall,
}

impl fmt::Display for WireError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            WireError::Truncated => f.write_str("truncated MAVLink frame"),
            WireError::BadMagic => f.write_str("not a MAVLink 2 frame (start byte is not 0xFD)"),
            WireError::Unsupported => f.write_str("unsupported incompat flags (signed frame?)"),
            WireError::BadCrc => f.write_str("MAVLink checksum mismatch"),
            WireError::UnknownMessage(id) => write!(f, "unknown MAVLink message id {id}"),
            WireError::BadLength => f.write_str("payload longer than the message"),
            WireError::BufferTooSmall => f.write_str("output buffer too small for the frame"),
        }
    }
}

impl core::error::Error for WireError {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn test_display() {
        assert_eq!(
            WireError::UnknownMessage(42).to_string(),
            "unknown MAVLink message id 42"
        );
        assert_eq!(WireError::BadCrc.to_string(), "MAVLink checksum mismatch");
        let e: &dyn core::error::Error = &WireError::Truncated;
        assert!(e.source().is_none());
    }
}

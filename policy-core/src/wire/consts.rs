//! Enum values of the MAVLink common dialect that the project uses: generated from
//! `common.xml` / `minimal.xml` by `mavgen` (`super::generated::enums`, re-exported here),
//! plus the project's own combinations and the dialect's documented sentinel values.

pub use super::generated::enums::*;
pub use super::generated::MAVLINK_VERSION;

/// `SET_POSITION_TARGET_LOCAL_NED.type_mask` of a position-only set-point: every velocity,
/// acceleration, yaw and yaw-rate field ignored.
pub const TYPE_MASK_POSITION_ONLY: u16 = POSITION_TARGET_TYPEMASK_VX_IGNORE
    | POSITION_TARGET_TYPEMASK_VY_IGNORE
    | POSITION_TARGET_TYPEMASK_VZ_IGNORE
    | POSITION_TARGET_TYPEMASK_AX_IGNORE
    | POSITION_TARGET_TYPEMASK_AY_IGNORE
    | POSITION_TARGET_TYPEMASK_AZ_IGNORE
    | POSITION_TARGET_TYPEMASK_YAW_IGNORE
    | POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE;

/// `BATTERY_STATUS.voltages` value of a cell that does not exist (`UINT16_MAX`).
pub const BATTERY_VOLTAGE_UNUSED: u16 = u16::MAX;
/// `BATTERY_STATUS.temperature` when unknown (`INT16_MAX`).
pub const BATTERY_TEMPERATURE_UNKNOWN: i16 = i16::MAX;
/// `GLOBAL_POSITION_INT.hdg` when the heading is unknown (`UINT16_MAX`).
pub const HEADING_UNKNOWN: u16 = u16::MAX;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn test_position_only_mask() {
        assert_eq!(TYPE_MASK_POSITION_ONLY, 0b0000_1101_1111_1000);
        assert_eq!(TYPE_MASK_POSITION_ONLY, 3576);
    }
}

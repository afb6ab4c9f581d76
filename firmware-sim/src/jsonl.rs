//! Frames as JSON lines in pymavlink's field names (`common.xml`), one object per frame:
//! `{"msgid", "name", "sysid", "compid", "seq", "len", "fields": {...}}`, the format
//! `tools/referee/check_frames.py` reads. Floats are written as the shortest decimal that
//! reads back as the same `f32`, NaN as the bare token `NaN` (Python's `json` accepts it).

use std::fmt::Write as _;

use policy_core::wire::{FrameRepr, Message};

fn f32_token(v: f32) -> String {
    if v.is_nan() {
        "NaN".into()
    } else if v.is_infinite() {
        if v > 0.0 { "Infinity" } else { "-Infinity" }.into()
    } else {
        // Debug prints the shortest decimal that round-trips to the same f32.
        format!("{v:?}")
    }
}

/// The `fields` object of a message (without braces), pymavlink's names.
pub fn fields(msg: &Message) -> String {
    let mut parts: Vec<String> = Vec::new();
    let mut int = |name: &str, v: i64| parts.push(format!("\"{name}\": {v}"));
    match msg {
        Message::Heartbeat(m) => {
            int("custom_mode", m.custom_mode.into());
            int("type", m.mav_type.into());
            int("autopilot", m.autopilot.into());
            int("base_mode", m.base_mode.into());
            int("system_status", m.system_status.into());
            int("mavlink_version", m.mavlink_version.into());
        }
        Message::CommandLong(m) => {
            int("command", m.command.into());
            int("target_system", m.target_system.into());
            int("target_component", m.target_component.into());
            int("confirmation", m.confirmation.into());
            for (name, v) in [
                ("param1", m.param1),
                ("param2", m.param2),
                ("param3", m.param3),
                ("param4", m.param4),
                ("param5", m.param5),
                ("param6", m.param6),
                ("param7", m.param7),
            ] {
                parts.push(format!("\"{name}\": {}", f32_token(v)));
            }
        }
        Message::SetPositionTargetLocalNed(m) => {
            int("time_boot_ms", m.time_boot_ms.into());
            int("type_mask", m.type_mask.into());
            int("target_system", m.target_system.into());
            int("target_component", m.target_component.into());
            int("coordinate_frame", m.coordinate_frame.into());
            for (name, v) in [
                ("x", m.x),
                ("y", m.y),
                ("z", m.z),
                ("vx", m.vx),
                ("vy", m.vy),
                ("vz", m.vz),
                ("afx", m.afx),
                ("afy", m.afy),
                ("afz", m.afz),
                ("yaw", m.yaw),
                ("yaw_rate", m.yaw_rate),
            ] {
                parts.push(format!("\"{name}\": {}", f32_token(v)));
            }
        }
        Message::BatteryStatus(m) => {
            int("current_consumed", m.current_consumed.into());
            int("energy_consumed", m.energy_consumed.into());
            int("temperature", m.temperature.into());
            int("current_battery", m.current_battery.into());
            int("id", m.id.into());
            int("battery_function", m.battery_function.into());
            int("type", m.battery_type.into());
            int("battery_remaining", m.battery_remaining.into());
            int("time_remaining", m.time_remaining.into());
            int("charge_state", m.charge_state.into());
            int("mode", m.mode.into());
            int("fault_bitmask", m.fault_bitmask.into());
            parts.push(format!("\"voltages\": {:?}", m.voltages));
            parts.push(format!("\"voltages_ext\": {:?}", m.voltages_ext));
        }
        Message::GlobalPositionInt(m) => {
            int("time_boot_ms", m.time_boot_ms.into());
            int("lat", m.lat.into());
            int("lon", m.lon.into());
            int("alt", m.alt.into());
            int("relative_alt", m.relative_alt.into());
            int("vx", m.vx.into());
            int("vy", m.vy.into());
            int("vz", m.vz.into());
            int("hdg", m.hdg.into());
        }
        Message::HomePosition(m) => {
            int("latitude", m.latitude.into());
            int("longitude", m.longitude.into());
            int("altitude", m.altitude.into());
            parts.push(format!("\"time_usec\": {}", m.time_usec));
            for (name, v) in [
                ("x", m.x),
                ("y", m.y),
                ("z", m.z),
                ("approach_x", m.approach_x),
                ("approach_y", m.approach_y),
                ("approach_z", m.approach_z),
            ] {
                parts.push(format!("\"{name}\": {}", f32_token(v)));
            }
            let q: Vec<String> = m.q.iter().map(|&v| f32_token(v)).collect();
            parts.push(format!("\"q\": [{}]", q.join(", ")));
        }
    }
    parts.join(", ")
}

/// One JSON line (without the newline) for a frame whose payload is `payload_len` bytes on
/// the wire.
pub fn line(repr: &FrameRepr, payload_len: usize) -> String {
    let mut s = String::new();
    let _ = write!(
        s,
        "{{\"msgid\": {}, \"name\": \"{}\", \"sysid\": {}, \"compid\": {}, \"seq\": {}, \"len\": {}, \"fields\": {{{}}}}}",
        repr.msg.msg_id(),
        repr.msg.info().name,
        repr.sysid,
        repr.compid,
        repr.seq,
        payload_len,
        fields(&repr.msg)
    );
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use policy_core::wire::{CommandLong, Sequencer};

    #[test]
    fn takeoff_line() {
        let mut s = Sequencer::new(2, 1);
        let f = s.frame(CommandLong::takeoff(2, 100.0));
        let l = line(&f, 32);
        assert!(l.starts_with("{\"msgid\": 76, \"name\": \"COMMAND_LONG\", \"sysid\": 2"));
        assert!(l.contains("\"command\": 22"));
        assert!(l.contains("\"param4\": NaN"));
        assert!(l.contains("\"param7\": 100.0"));
    }
}

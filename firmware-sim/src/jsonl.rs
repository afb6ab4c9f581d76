//! Frames as JSON lines in pymavlink's field names (`common.xml`), one object per frame:
//! `{"msgid", "name", "sysid", "compid", "seq", "len", "fields": {...}}`, the format
//! `tools/referee/check_frames.py` reads. Floats are written as the shortest decimal that
//! reads back as the same `f32`, NaN as the bare token `NaN` (Python's `json` accepts it).

use std::fmt::Write as _;

use policy_core::wire::{FieldValue, FrameRepr, Message};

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

/// The `fields` object of a message (without braces): every field under its `common.xml`
/// name (pymavlink's), from the generated visitor ([`Message::visit_fields`]).
pub fn fields(msg: &Message) -> String {
    let mut parts: Vec<String> = Vec::new();
    msg.visit_fields(&mut |name, v| {
        let value = match v {
            FieldValue::Int(i) => i.to_string(),
            FieldValue::U64(u) => u.to_string(),
            FieldValue::F32(x) => f32_token(x),
            FieldValue::F64(x) if x.is_finite() => format!("{x:?}"),
            FieldValue::F64(x) => f32_token(x as f32),
            FieldValue::F32s(xs) => {
                let items: Vec<String> = xs.iter().map(|&x| f32_token(x)).collect();
                format!("[{}]", items.join(", "))
            }
            FieldValue::U16s(xs) => format!("{xs:?}"),
            FieldValue::U8s(xs) => format!("{xs:?}"),
        };
        parts.push(format!("\"{name}\": {value}"));
    });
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

//! Our frames against pymavlink (test only).
//!
//! Writes a few hundred frames of every message to `FRAMES.bin` plus one JSON object per
//! frame to `EXPECTED.jsonl`, then runs `check_frames.py FRAMES.bin EXPECTED.jsonl`.
//!
//! Environment:
//! * `WIRE_REFEREE_PYTHON`: Python interpreter with pymavlink (default `python3`).
//! * `WIRE_REFEREE_SCRIPT`: path of `check_frames.py` (default: `tools/referee/check_frames.py`).
//! * `WIRE_REFEREE_OUT`: directory for the two files (default: a temporary directory).
//! * `WIRE_REFEREE_REQUIRED=1`: fail, instead of skipping, when Python, pymavlink or the
//!   script is missing.

use super::consts::*;
use super::*;
use std::fmt::Write as _;
use std::path::PathBuf;
use std::string::String;
use std::vec::Vec;

/// Frames per message type.
const PER_TYPE: usize = 300;
/// Message types (the kinds of `random_message`).
const KINDS: usize = 6;
const SEED: u64 = 0x005E_EDF4_A3E5_2023;

/// Field values from the crate's seeded SplitMix64.
struct Rng(crate::rng::SplitMix64);

impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0.next_u64()
    }

    fn u32(&mut self) -> u32 {
        (self.next_u64() >> 32) as u32
    }

    fn below(&mut self, n: u32) -> u32 {
        self.u32() % n
    }

    /// Zero with probability 1/3 (so that zero-truncation is exercised), else random.
    fn sparse_u32(&mut self) -> u32 {
        if self.below(3) == 0 {
            0
        } else {
            self.u32()
        }
    }

    fn u8(&mut self) -> u8 {
        self.sparse_u32() as u8
    }

    fn u16(&mut self) -> u16 {
        self.sparse_u32() as u16
    }

    /// A mix of zeros, grid-like values, arbitrary finite bit patterns and NaN.
    fn f32(&mut self) -> f32 {
        match self.below(8) {
            0..=2 => 0.0,
            3 => (self.below(11) as f32 - 5.0) * 100.0,
            4 => f32::NAN,
            5 => -0.0,
            _ => loop {
                let v = f32::from_bits(self.u32());
                if v.is_finite() {
                    break v;
                }
            },
        }
    }
}

fn random_message(rng: &mut Rng, kind: usize) -> Message {
    match kind {
        0 => Message::Heartbeat(Heartbeat {
            custom_mode: rng.sparse_u32(),
            mav_type: rng.u8(),
            autopilot: rng.u8(),
            base_mode: rng.u8(),
            system_status: rng.u8(),
            mavlink_version: rng.u8(),
        }),
        1 => {
            let command = match rng.below(6) {
                0 => MAV_CMD_NAV_TAKEOFF,
                1 => MAV_CMD_NAV_LAND,
                2 => MAV_CMD_NAV_RETURN_TO_LAUNCH,
                3 => MAV_CMD_USER_1,
                _ => rng.u16(),
            };
            let mut c = CommandLong::new(rng.u8(), rng.u8(), command, [0.0; 7]);
            for p in [
                &mut c.param1,
                &mut c.param2,
                &mut c.param3,
                &mut c.param4,
                &mut c.param5,
                &mut c.param6,
                &mut c.param7,
            ] {
                *p = rng.f32();
            }
            c.confirmation = rng.u8();
            Message::CommandLong(c)
        }
        2 => {
            if rng.below(2) == 0 {
                let gx = (rng.below(11) as f32 - 5.0) * 100.0;
                let gy = (rng.below(11) as f32 - 5.0) * 100.0;
                let m = SetPositionTargetLocalNed::cell_move(rng.u32(), rng.u8(), gx, gy, 100.0);
                Message::SetPositionTargetLocalNed(m)
            } else {
                Message::SetPositionTargetLocalNed(SetPositionTargetLocalNed {
                    time_boot_ms: rng.sparse_u32(),
                    x: rng.f32(),
                    y: rng.f32(),
                    z: rng.f32(),
                    vx: rng.f32(),
                    vy: rng.f32(),
                    vz: rng.f32(),
                    afx: rng.f32(),
                    afy: rng.f32(),
                    afz: rng.f32(),
                    yaw: rng.f32(),
                    yaw_rate: rng.f32(),
                    type_mask: rng.u16(),
                    target_system: rng.u8(),
                    target_component: rng.u8(),
                    coordinate_frame: rng.u8(),
                })
            }
        }
        4 => Message::GlobalPositionInt(GlobalPositionInt {
            time_boot_ms: rng.sparse_u32(),
            lat: rng.sparse_u32() as i32,
            lon: rng.sparse_u32() as i32,
            alt: rng.sparse_u32() as i32,
            relative_alt: rng.sparse_u32() as i32,
            vx: rng.u16() as i16,
            vy: rng.u16() as i16,
            vz: rng.u16() as i16,
            hdg: rng.u16(),
        }),
        5 => Message::HomePosition(HomePosition {
            latitude: rng.sparse_u32() as i32,
            longitude: rng.sparse_u32() as i32,
            altitude: rng.sparse_u32() as i32,
            x: rng.f32(),
            y: rng.f32(),
            z: rng.f32(),
            q: [rng.f32(), rng.f32(), rng.f32(), rng.f32()],
            approach_x: rng.f32(),
            approach_y: rng.f32(),
            approach_z: rng.f32(),
            // Half of them without the extension.
            time_usec: if rng.below(2) == 0 { 0 } else { rng.next_u64() },
        }),
        _ => {
            let mut b = if rng.below(2) == 0 {
                BatteryStatus::unknown()
            } else {
                BatteryStatus::default()
            };
            b.current_consumed = rng.sparse_u32() as i32;
            b.energy_consumed = rng.sparse_u32() as i32;
            b.temperature = rng.u16() as i16;
            for v in b.voltages.iter_mut().take(rng.below(11) as usize) {
                *v = rng.u16();
            }
            b.current_battery = rng.u16() as i16;
            b.id = rng.u8();
            b.battery_function = rng.u8();
            b.battery_type = rng.u8();
            b.battery_remaining = rng.u8() as i8;
            // Half of them without extensions, so that truncation cuts at BASE_LEN or below.
            if rng.below(2) == 0 {
                b.time_remaining = rng.sparse_u32() as i32;
                b.charge_state = rng.u8();
                for v in b.voltages_ext.iter_mut() {
                    *v = rng.u16();
                }
                b.mode = rng.u8();
                b.fault_bitmask = rng.sparse_u32();
            }
            Message::BatteryStatus(b)
        }
    }
}

fn json_f32(out: &mut String, v: f32) {
    if v.is_nan() {
        out.push_str("NaN");
    } else {
        // Debug prints the shortest decimal that round-trips to the same f32.
        let _ = write!(out, "{v:?}");
    }
}

/// The expected `fields` object: every field under its `common.xml` name, from the generated
/// visitor. The names are the definitions'; the values are what we encoded, which pymavlink
/// must decode back from the bytes.
fn json_fields(msg: &Message) -> String {
    let mut s = String::new();
    msg.visit_fields(&mut |name, v| {
        let _ = write!(s, "\"{name}\": ");
        match v {
            FieldValue::Int(i) => {
                let _ = write!(s, "{i}");
            }
            FieldValue::U64(u) => {
                let _ = write!(s, "{u}");
            }
            FieldValue::F32(x) => json_f32(&mut s, x),
            FieldValue::F64(x) => json_f32(&mut s, x as f32),
            FieldValue::F32s(xs) => {
                s.push('[');
                for (i, &x) in xs.iter().enumerate() {
                    if i > 0 {
                        s.push_str(", ");
                    }
                    json_f32(&mut s, x);
                }
                s.push(']');
            }
            FieldValue::U16s(xs) => {
                let _ = write!(s, "{xs:?}");
            }
            FieldValue::U8s(xs) => {
                let _ = write!(s, "{xs:?}");
            }
        }
        s.push_str(", ");
    });
    let trimmed = s.trim_end_matches(", ").len();
    s.truncate(trimmed);
    s
}

/// The frames (bytes) and the expected JSON lines.
fn generate() -> (Vec<u8>, String, Vec<FrameRepr>) {
    let mut rng = Rng(crate::rng::SplitMix64::new(SEED));
    // Eight UAVs, each with its own sequence counter (so sequence numbers wrap).
    let mut uavs: Vec<Sequencer> = (1..=8).map(|id| Sequencer::new(id, 1)).collect();
    let mut bytes = Vec::new();
    let mut jsonl = String::new();
    let mut reprs = Vec::new();
    for i in 0..KINDS * PER_TYPE {
        let msg = random_message(&mut rng, i % KINDS);
        let uav = rng.below(uavs.len() as u32) as usize;
        let repr = uavs[uav].frame(msg);
        let mut buf = [0u8; MAX_FRAME_LEN];
        let n = repr.emit(&mut buf).expect("fits");
        bytes.extend_from_slice(&buf[..n]);
        let _ = writeln!(
            jsonl,
            "{{\"msgid\": {}, \"name\": \"{}\", \"sysid\": {}, \"compid\": {}, \"seq\": {}, \"len\": {}, \"fields\": {{{}}}}}",
            msg.msg_id(),
            msg.info().name,
            repr.sysid,
            repr.compid,
            repr.seq,
            n - HEADER_LEN - CHECKSUM_LEN,
            json_fields(&msg)
        );
        reprs.push(repr);
    }
    (bytes, jsonl, reprs)
}

#[test]
fn test_generated_frames_decode_back() {
    let (bytes, _, reprs) = generate();
    let mut d = Decoder::new();
    let got: Vec<_> = d.decode(&bytes).collect();
    assert_eq!(got.len(), reprs.len());
    for (g, want) in got.iter().zip(&reprs) {
        let g = g.as_ref().expect("own frame decodes");
        assert!(super::frame::tests::same(g, want));
    }
    // Truncation happened, at various lengths.
    let lens: std::collections::BTreeSet<u8> = {
        let mut d = Decoder::new();
        d.decode(&bytes)
            .filter_map(Result::ok)
            .map(|r| r.msg.payload_len() as u8)
            .collect()
    };
    assert!(lens.len() > 20, "{lens:?}");
}

#[test]
fn test_pymavlink_referee() {
    let required = std::env::var("WIRE_REFEREE_REQUIRED").is_ok_and(|v| v == "1");
    let skip = |why: &str| {
        assert!(
            !required,
            "test_pymavlink_referee: WIRE_REFEREE_REQUIRED=1 but {why}"
        );
        use std::io::Write as _;
        let _ = std::writeln!(
            std::io::stderr().lock(),
            "SKIPPED: test_pymavlink_referee because {why}; set WIRE_REFEREE_REQUIRED=1 to require it"
        );
    };
    let python = std::env::var("WIRE_REFEREE_PYTHON").unwrap_or_else(|_| "python3".into());
    let script = std::env::var("WIRE_REFEREE_SCRIPT")
        .map(PathBuf::from)
        .unwrap_or_else(|_| {
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../tools/referee/check_frames.py")
        });
    if !script.exists() {
        return skip(&std::format!("{} does not exist", script.display()));
    }
    let has_pymavlink = std::process::Command::new(&python)
        .args(["-c", "import pymavlink.dialects.v20.common"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !has_pymavlink {
        return skip(&std::format!("`{python}` cannot import pymavlink"));
    }
    let dir = std::env::var("WIRE_REFEREE_OUT")
        .map(PathBuf::from)
        .unwrap_or_else(|_| {
            std::env::temp_dir().join(std::format!("wire-referee-{}", std::process::id()))
        });
    std::fs::create_dir_all(&dir).expect("output directory");
    let (bytes, jsonl, _) = generate();
    let frames = dir.join("FRAMES.bin");
    let expected = dir.join("EXPECTED.jsonl");
    std::fs::write(&frames, &bytes).expect("write frames");
    std::fs::write(&expected, &jsonl).expect("write expected");
    let out = std::process::Command::new(&python)
        .arg(&script)
        .arg(&frames)
        .arg(&expected)
        .output()
        .expect("run check_frames.py");
    let stdout = String::from_utf8_lossy(&out.stdout);
    std::eprintln!("{stdout}{}", String::from_utf8_lossy(&out.stderr));
    assert!(
        out.status.success(),
        "pymavlink disagrees (files in {})",
        dir.display()
    );
    assert!(stdout.contains(&std::format!("{} passed, 0 failed", KINDS * PER_TYPE)));
}

//! rust-mavlink (the `mavlink` crate, common dialect) as the referee of the frames: every
//! frame of real missions, with the ground-station messages, parses with its own CRC_EXTRA
//! table and length rules, in order, with the header and every field equal to what the loop
//! encoded. An independent implementation inside `cargo test`: no Python, never skipped.

use std::path::Path;

use firmware_sim::fc::{FrameSink, GeoOrigin};
use firmware_sim::mission::{self, MissionSpec};
use firmware_sim::BaselineKind;
use host_common::scenario::ScenarioFile;
use mavlink::dialects::common::MavMessage;
use policy_core::wire::{FrameRepr, Message};

#[derive(Default)]
struct Recorder {
    frames: Vec<FrameRepr>,
    bytes: Vec<u8>,
}

impl FrameSink for Recorder {
    fn frame(&mut self, repr: &FrameRepr, bytes: &[u8]) {
        self.frames.push(*repr);
        self.bytes.extend_from_slice(bytes);
    }
}

fn same_f32(a: f32, b: f32) -> bool {
    a.to_bits() == b.to_bits()
}

/// Every field of our message against rust-mavlink's decoding of its frame.
fn check(ours: &Message, theirs: &MavMessage) -> Result<(), String> {
    let ok = match (ours, theirs) {
        (Message::Heartbeat(m), MavMessage::HEARTBEAT(t)) => {
            m.custom_mode == t.custom_mode
                && u32::from(m.mav_type) == t.mavtype as u32
                && u32::from(m.autopilot) == t.autopilot as u32
                && m.base_mode == t.base_mode.bits()
                && u32::from(m.system_status) == t.system_status as u32
                && m.mavlink_version == t.mavlink_version
        }
        (Message::CommandLong(m), MavMessage::COMMAND_LONG(t)) => {
            [
                m.param1, m.param2, m.param3, m.param4, m.param5, m.param6, m.param7,
            ]
            .iter()
            .zip([
                t.param1, t.param2, t.param3, t.param4, t.param5, t.param6, t.param7,
            ])
            .all(|(&a, b)| same_f32(a, b))
                && u32::from(m.command) == t.command as u32
                && m.target_system == t.target_system
                && m.target_component == t.target_component
                && m.confirmation == t.confirmation
        }
        (Message::SetPositionTargetLocalNed(m), MavMessage::SET_POSITION_TARGET_LOCAL_NED(t)) => {
            m.time_boot_ms == t.time_boot_ms
                && [
                    m.x, m.y, m.z, m.vx, m.vy, m.vz, m.afx, m.afy, m.afz, m.yaw, m.yaw_rate,
                ]
                .iter()
                .zip([
                    t.x, t.y, t.z, t.vx, t.vy, t.vz, t.afx, t.afy, t.afz, t.yaw, t.yaw_rate,
                ])
                .all(|(&a, b)| same_f32(a, b))
                && m.type_mask == t.type_mask.bits()
                && m.target_system == t.target_system
                && m.target_component == t.target_component
                && u32::from(m.coordinate_frame) == t.coordinate_frame as u32
        }
        (Message::BatteryStatus(m), MavMessage::BATTERY_STATUS(t)) => {
            m.current_consumed == t.current_consumed
                && m.energy_consumed == t.energy_consumed
                && m.temperature == t.temperature
                && m.voltages == t.voltages
                && m.current_battery == t.current_battery
                && m.id == t.id
                && u32::from(m.battery_function) == t.battery_function as u32
                && u32::from(m.battery_type) == t.mavtype as u32
                && m.battery_remaining == t.battery_remaining
                && m.time_remaining == t.time_remaining
                && u32::from(m.charge_state) == t.charge_state as u32
                && m.voltages_ext == t.voltages_ext
                && u32::from(m.mode) == t.mode as u32
                && m.fault_bitmask == t.fault_bitmask.bits()
        }
        (Message::GlobalPositionInt(m), MavMessage::GLOBAL_POSITION_INT(t)) => {
            (m.time_boot_ms, m.lat, m.lon, m.alt, m.relative_alt)
                == (t.time_boot_ms, t.lat, t.lon, t.alt, t.relative_alt)
                && (m.vx, m.vy, m.vz, m.hdg) == (t.vx, t.vy, t.vz, t.hdg)
        }
        (Message::HomePosition(m), MavMessage::HOME_POSITION(t)) => {
            (m.latitude, m.longitude, m.altitude) == (t.latitude, t.longitude, t.altitude)
                && [m.x, m.y, m.z, m.approach_x, m.approach_y, m.approach_z]
                    .iter()
                    .zip([t.x, t.y, t.z, t.approach_x, t.approach_y, t.approach_z])
                    .all(|(&a, b)| same_f32(a, b))
                && m.q.iter().zip(t.q).all(|(&a, b)| same_f32(a, b))
                && m.time_usec == t.time_usec
        }
        (Message::LocalPositionNed(m), MavMessage::LOCAL_POSITION_NED(t)) => {
            m.time_boot_ms == t.time_boot_ms
                && [m.x, m.y, m.z, m.vx, m.vy, m.vz]
                    .iter()
                    .zip([t.x, t.y, t.z, t.vx, t.vy, t.vz])
                    .all(|(&a, b)| same_f32(a, b))
        }
        (Message::Tunnel(m), MavMessage::TUNNEL(t)) => {
            u32::from(m.payload_type) == t.payload_type as u32
                && (m.target_system, m.target_component, m.payload_length)
                    == (t.target_system, t.target_component, t.payload_length)
                && m.payload == t.payload
        }
        _ => false,
    };
    if ok {
        Ok(())
    } else {
        Err(format!("ours {ours:?}\ntheirs {theirs:?}"))
    }
}

#[test]
fn rust_mavlink_reads_every_frame_as_we_wrote_it() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../host-trainer/tests/fixtures/paper-seed1.json");
    let file = ScenarioFile::load(&path).expect("scenario");
    let origin = GeoOrigin::from_degrees(-33.8568, 151.2153, 12.0).expect("origin");
    let mut kinds = std::collections::BTreeSet::new();
    for (policy, starts) in [
        (BaselineKind::Tour, policy_core::Starts::Depots),
        (BaselineKind::Ga, policy_core::Starts::Random),
        (BaselineKind::Rw, policy_core::Starts::Random),
    ] {
        let spec = MissionSpec {
            policy,
            mission_slots: 1000,
            lambda: 25.0,
            seed: 11,
            episode: 2,
            starts,
        };
        let mut rec = Recorder::default();
        mission::simulate_with(
            &file.deployment,
            &spec,
            None,
            &mission::FlightOptions {
                ground_station: Some(origin),
                ..Default::default()
            },
            &mut rec,
        )
        .expect("mission");
        let mut reader = mavlink::MavlinkReader::new(&rec.bytes[..]);
        for (i, ours) in rec.frames.iter().enumerate() {
            let (header, theirs) = reader
                .read_message::<MavMessage>(mavlink::MavlinkVersion::V2)
                .unwrap_or_else(|e| panic!("{policy}: frame {i} ({ours:?}): {e:?}"));
            assert_eq!(
                (header.system_id, header.component_id, header.sequence),
                (u32::from(ours.sysid), ours.compid, ours.seq),
                "{policy}: frame {i}"
            );
            if let Err(e) = check(&ours.msg, &theirs) {
                panic!("{policy}: frame {i} differs:\n{e}");
            }
            kinds.insert(ours.msg.msg_id());
        }
        assert!(
            reader
                .read_message::<MavMessage>(mavlink::MavlinkVersion::V2)
                .is_err(),
            "{policy}: no frame left over"
        );
    }
    // Every message kind the loop can send was checked.
    assert_eq!(
        kinds.into_iter().collect::<Vec<_>>(),
        [0, 33, 76, 84, 147, 242]
    );
}

/// The telemetry link of a split mission (the plant's state reports, positions and base-station
/// chunks, the controllers' answers) as rust-mavlink reads it: every frame, every field.
#[test]
fn rust_mavlink_reads_the_telemetry_link() {
    use policy_core::fleet::telemetry_for;
    use policy_core::wire::Sequencer;
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../host-trainer/tests/fixtures/paper-seed1.json");
    let file = ScenarioFile::load(&path).expect("scenario");
    let spec = MissionSpec {
        policy: BaselineKind::Tour,
        mission_slots: 300,
        lambda: 25.0,
        seed: 4,
        episode: 0,
        starts: policy_core::Starts::Random,
    };
    let mut world = mission::mission_world(&file.deployment, &spec).expect("world");
    world.reset(spec.episode_seed());
    let mut seqs: Vec<Sequencer> = (0..=255u8).map(|id| Sequencer::new(id, 1)).collect();
    let mut rec = Recorder::default();
    let mut buf = [0u8; 300];
    let mut kinds = std::collections::BTreeSet::new();
    while !world.is_done() {
        for u in 0..world.n_uavs() {
            telemetry_for(&world, u, 77, u == 0, 4000, |id, msg| {
                let repr = seqs[usize::from(id)].frame(msg.message());
                let n = repr.emit(&mut buf).expect("fits");
                rec.frame(&repr, &buf[..n]);
            });
            if world.needs_decision(u) {
                let a = world.mask(u).fallback();
                world.act(u, a).expect("legal");
            }
        }
        world.end_slot();
    }
    let mut reader = mavlink::MavlinkReader::new(&rec.bytes[..]);
    for (i, ours) in rec.frames.iter().enumerate() {
        let (header, theirs) = reader
            .read_message::<MavMessage>(mavlink::MavlinkVersion::V2)
            .unwrap_or_else(|e| panic!("frame {i} ({ours:?}): {e:?}"));
        assert_eq!(
            (header.system_id, header.sequence),
            (u32::from(ours.sysid), ours.seq),
            "frame {i}"
        );
        if let Err(e) = check(&ours.msg, &theirs) {
            panic!("frame {i} differs:\n{e}");
        }
        kinds.insert(ours.msg.msg_id());
    }
    assert_eq!(kinds.into_iter().collect::<Vec<_>>(), [32, 385]);
}

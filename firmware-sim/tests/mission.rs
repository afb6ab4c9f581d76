//! Missions end to end: frames against pymavlink, decoder round trip, replay against the
//! mission log, metrics against `host-trainer eval`, and the CLI.
#![cfg(feature = "host")]

mod common;

use std::path::PathBuf;
use std::process::Command;

use common::{paper_scenario, small_scenario, Log, Recorder};
use firmware_sim::mission::{self, MissionSpec};
use firmware_sim::replay::{self, Replay};
use firmware_sim::{BaselineKind, FrameKind};
use host_trainer::eval::{evaluate, make_policy, EvalSettings, PolicySpec};
use policy_core::wire::{Decoder, CHECKSUM_LEN, HEADER_LEN};

fn spec(policy: BaselineKind, slots: u32, seed: u64) -> MissionSpec {
    MissionSpec {
        policy,
        mission_slots: slots,
        lambda: 25.0,
        seed,
        episode: 0,
        starts: policy_core::Starts::Depots,
    }
}

fn tmp_dir(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("firmware-sim-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temporary directory");
    dir
}

/// (a) Every frame of a 300-slot mission, decoded by pymavlink (`check_frames.py`): header,
/// every field, and pymavlink's re-packing must equal our bytes.
#[test]
fn pymavlink_decodes_every_frame_of_a_mission() {
    let required = std::env::var("WIRE_REFEREE_REQUIRED").is_ok_and(|v| v == "1");
    let python = std::env::var("WIRE_REFEREE_PYTHON").unwrap_or_else(|_| "python3".into());
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../tools/referee/check_frames.py");
    let skip = |why: String| {
        assert!(
            !required,
            "pymavlink_decodes_every_frame_of_a_mission: WIRE_REFEREE_REQUIRED=1 but {why}"
        );
        use std::io::Write as _;
        let _ = writeln!(
            std::io::stderr().lock(),
            "SKIPPED: pymavlink_decodes_every_frame_of_a_mission because {why} (WIRE_REFEREE_PYTHON picks the interpreter); set WIRE_REFEREE_REQUIRED=1 to require it"
        );
    };
    if !script.exists() {
        return skip(format!("{} does not exist", script.display()));
    }
    let has_pymavlink = Command::new(&python)
        .args(["-c", "import pymavlink.dialects.v20.common"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !has_pymavlink {
        return skip(format!("`{python}` cannot import pymavlink"));
    }

    let mut rec = Recorder::default();
    let mut bytes = Vec::new();
    let mut jsonl = String::new();
    for (file, s) in [
        (paper_scenario(), spec(BaselineKind::Tour, 300, 1)),
        (small_scenario(), spec(BaselineKind::Rw, 300, 2)),
    ] {
        let mut one = Recorder::default();
        // With the ground-station messages, so that every kind the loop can send is checked.
        let opts = mission::FlightOptions {
            ground_station: firmware_sim::fc::GeoOrigin::from_degrees(52.52, 13.405, 34.0),
            ..Default::default()
        };
        let summary =
            mission::simulate_with(&file.deployment, &s, None, &opts, &mut one).expect("mission");
        assert_eq!(summary.faults, 0);
        for (repr, b) in &one.frames {
            jsonl.push_str(&firmware_sim::jsonl::line(
                repr,
                b.len() - HEADER_LEN - CHECKSUM_LEN,
            ));
            jsonl.push('\n');
        }
        bytes.extend(one.bytes());
        rec.frames.extend(one.frames);
    }
    // The stream exercises every kind of frame the loop sends (the telemetry link's frames
    // belong to split missions, which rust_mavlink.rs referees).
    for k in FrameKind::ALL {
        let n = rec
            .frames
            .iter()
            .filter(|(r, _)| FrameKind::of(&r.msg) == k)
            .count();
        // (The arm commands before take-offs are the only "other" commands.)
        let sent = !matches!(k, FrameKind::LinkTelemetry);
        assert_eq!(n > 0, sent, "{k:?}: {n} frames");
    }
    let dir = tmp_dir("referee");
    let frames = dir.join("FRAMES.bin");
    let expected = dir.join("EXPECTED.jsonl");
    std::fs::write(&frames, &bytes).expect("write FRAMES.bin");
    std::fs::write(&expected, &jsonl).expect("write EXPECTED.jsonl");
    let out = Command::new(&python)
        .arg(&script)
        .arg(&frames)
        .arg(&expected)
        .output()
        .expect("run check_frames.py");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "referee failed:\n{stdout}\n{stderr}");
    let want = format!("{} passed, 0 failed", rec.frames.len());
    assert!(stdout.contains(&want), "{stdout}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// (b) Our decoder reads back every frame of a mission exactly, whole or in chunks.
#[test]
fn decoder_round_trips_every_frame() {
    for (file, kind) in [
        (paper_scenario(), BaselineKind::Tour),
        (paper_scenario(), BaselineKind::Nn),
        (small_scenario(), BaselineKind::Ga),
    ] {
        let mut rec = Recorder::default();
        let s =
            mission::simulate(&file.deployment, &spec(kind, 400, 3), &mut rec).expect("mission");
        let bytes = rec.bytes();
        assert_eq!(s.frames.total() as usize, rec.frames.len());
        assert_eq!(s.frames.bytes, bytes.len() as u64);
        for chunk in [bytes.len(), 1, 7, 64] {
            let mut d = Decoder::new();
            let mut got = Vec::new();
            for c in bytes.chunks(chunk) {
                got.extend(d.decode(c));
            }
            assert_eq!(d.buffered(), 0);
            assert_eq!(d.skipped(), 0);
            assert_eq!(got.len(), rec.frames.len(), "chunk {chunk}");
            for (g, (want, want_bytes)) in got.iter().zip(&rec.frames) {
                let g = g.as_ref().expect("own frame decodes");
                // Debug compares NaN parameters too (PartialEq does not).
                assert_eq!(format!("{g:?}"), format!("{want:?}"));
                let mut buf = [0u8; 280];
                let n = g.emit(&mut buf).expect("re-emits");
                assert_eq!(&buf[..n], want_bytes.as_slice());
            }
        }
    }
}

/// (c) Replay rebuilds exactly the moves, grants, take-offs, landings and homings of the
/// mission log, finds no problem, and matches the summary JSON.
#[test]
fn replay_rebuilds_the_mission_log() {
    for (file, kind, slots) in [
        (paper_scenario(), BaselineKind::Tour, 700),
        (paper_scenario(), BaselineKind::Rw, 500),
        (small_scenario(), BaselineKind::Ga, 500),
    ] {
        let dep = &file.deployment;
        let s = spec(kind, slots, 4);
        let mut rec = Recorder::default();
        let mut log = Log::default();
        let summary = mission::simulate_logged(dep, &s, &mut rec, &mut log).expect("mission");
        let r = Replay::decode(&rec.bytes());
        let checked = replay::check(&r, dep, true);
        assert!(
            checked.problems.is_empty(),
            "{kind}: {:?}",
            checked.problems
        );
        let uavs = usize::from(dep.config.uavs);
        assert_eq!(checked.trajectories.len(), uavs);
        assert!(
            !log.landed.is_empty(),
            "{kind}: the mission should recharge"
        );
        for (u, tr) in checked.trajectories.iter().enumerate() {
            let moves: Vec<_> = log
                .moves
                .iter()
                .filter(|m| m.1 == u)
                .map(|m| (m.0, m.2))
                .collect();
            let grants: Vec<_> = log
                .grants
                .iter()
                .filter(|g| g.1 == u)
                .map(|g| (g.0, g.2))
                .collect();
            assert_eq!(tr.moves, moves, "{kind} UAV {u} moves");
            assert_eq!(tr.grants, grants, "{kind} UAV {u} grants");
            let t = &r.uavs[&firmware_sim::fc::sysid(u)];
            let of = |v: &[(u32, usize)]| {
                v.iter()
                    .filter(|e| e.1 == u)
                    .map(|e| e.0)
                    .collect::<Vec<_>>()
            };
            let mut takeoffs = vec![0];
            takeoffs.extend(of(&log.took_off));
            assert_eq!(t.takeoffs, takeoffs, "{kind} UAV {u} take-offs");
            assert_eq!(t.landings, of(&log.landed), "{kind} UAV {u} landings");
            assert_eq!(t.homings, of(&log.homing), "{kind} UAV {u} homings");
            assert_eq!(t.slots, slots);
            assert_eq!(t.landings.len() as u32, summary.metrics.recharges[u]);
            // The replayed cell after each slot is the world's.
            let mut cell = tr.start.expect("depot start");
            let mut it = tr.moves.iter().peekable();
            for (slot, cells) in log.cells.iter().enumerate() {
                while let Some(&&(m, c)) = it.peek() {
                    if m as usize > slot {
                        break;
                    }
                    cell = c;
                    it.next();
                }
                assert_eq!(cell, cells[u], "{kind} UAV {u} slot {slot}");
            }
        }
        let doc = mission::summary_json(
            &summary,
            &s,
            file,
            "scenario.json".as_ref(),
            serde_json::json!({}),
        );
        assert_eq!(replay::check_summary(&r, &doc), Vec::<String>::new());
        assert_eq!(r.frames, summary.frames);
    }
}

/// Replay finds a dropped frame, a teleport and a grant of a cluster that does not exist.
#[test]
fn replay_reports_damaged_streams() {
    let file = paper_scenario();
    let dep = &file.deployment;
    let mut rec = Recorder::default();
    mission::simulate(dep, &spec(BaselineKind::Tour, 200, 1), &mut rec).expect("mission");
    let i = rec
        .frames
        .iter()
        .position(|(r, _)| FrameKind::of(&r.msg) == FrameKind::PositionTarget)
        .expect("a move");
    // Dropped set-point: a sequence gap, and the next move jumps.
    let mut dropped = rec.frames.clone();
    dropped.remove(i);
    let bytes: Vec<u8> = dropped.iter().flat_map(|(_, b)| b.clone()).collect();
    let p = replay::check(&Replay::decode(&bytes), dep, true).problems;
    assert!(p.iter().any(|s| s.contains("frames lost")), "{p:?}");
    assert!(p.iter().any(|s| s.contains("jump")), "{p:?}");
    // A set-point moved off the grid and a grant of cluster 99, re-encoded with valid CRCs.
    let mut edited = rec.frames.clone();
    for (r, b) in edited.iter_mut() {
        match &mut r.msg {
            policy_core::wire::Message::SetPositionTargetLocalNed(p) if p.x == 100.0 => p.x = 150.0,
            policy_core::wire::Message::CommandLong(c) if c.command == 31010 => c.param1 = 99.0,
            _ => continue,
        }
        let mut buf = [0u8; 280];
        let n = r.emit(&mut buf).expect("emit");
        *b = buf[..n].to_vec();
    }
    let bytes: Vec<u8> = edited.iter().flat_map(|(_, b)| b.clone()).collect();
    let p = replay::check(&Replay::decode(&bytes), dep, true).problems;
    assert!(p.iter().any(|s| s.contains("not a cell centre")), "{p:?}");
    assert!(p.iter().any(|s| s.contains("grant of cluster 99")), "{p:?}");
    // Garbage at the end.
    let mut bytes: Vec<u8> = rec.bytes();
    bytes.extend_from_slice(&[0xFD, 9, 0]);
    let p = Replay::decode(&bytes).problems();
    assert!(p.iter().any(|s| s.contains("incomplete frame")), "{p:?}");
}

/// (d) The mission's metrics equal `host-trainer eval --episodes 1` bit for bit.
#[test]
fn summary_equals_host_trainer_eval() {
    use policy_core::Starts;
    for (file, slots, seed, lambda, starts) in [
        (paper_scenario(), 2000, 1, 25.0, Starts::Depots),
        (paper_scenario(), 600, 9, 0.0, Starts::Random),
        (small_scenario(), 500, 2, 60.0, Starts::Random),
    ] {
        let dep = &file.deployment;
        for kind in BaselineKind::ALL {
            let s = MissionSpec {
                policy: kind,
                mission_slots: slots,
                lambda,
                seed,
                episode: 0,
                starts,
            };
            let ours = mission::simulate(dep, &s, &mut |_: &[u8]| {}).expect("mission");
            let pspec = match kind {
                BaselineKind::Rw => PolicySpec::Rw,
                BaselineKind::Ga => PolicySpec::Ga,
                BaselineKind::Nn => PolicySpec::Nn,
                BaselineKind::Tour => PolicySpec::Tour,
            };
            let mut policy = make_policy(&pspec, dep, lambda, seed).expect("policy");
            let settings = EvalSettings {
                episodes: 1,
                lambda,
                mission_slots: Some(slots),
                seed,
                starts,
                stream: host_common::seeds::Stream::Test,
            };
            let theirs =
                evaluate(dep, policy.as_mut(), pspec.name(), &settings, || {}).expect("eval");
            let r = mission::results(&ours.metrics, usize::from(dep.config.uavs));
            let what = format!("{kind}, T = {slots}, seed {seed}, lambda {lambda}");
            assert_eq!(
                r.ergodic_age.to_bits(),
                theirs.ergodic_age.to_bits(),
                "{what}"
            );
            assert_eq!(
                r.ergodic_power_mw.to_bits(),
                theirs.ergodic_power_mw.to_bits(),
                "{what}"
            );
            assert_eq!(
                r.reward_per_episode.to_bits(),
                theirs.reward_per_episode.to_bits(),
                "{what}"
            );
            assert_eq!(
                r.energy_per_update_kj.to_bits(),
                theirs.energy_per_update_kj.to_bits(),
                "{what}"
            );
            assert_eq!(r.recharges, theirs.recharges, "{what}");
            assert_eq!(
                (r.slots, r.episodes),
                (theirs.slots, theirs.episodes),
                "{what}"
            );
        }
    }
}

/// The CLI: `run` writes frames and summary, `replay` checks and plots them; UDP without a
/// listener does not stop the mission; a non-loopback UDP address needs --udp-any.
#[test]
fn cli_run_and_replay() {
    let exe = env!("CARGO_BIN_EXE_firmware-sim");
    let dir = tmp_dir("cli");
    let scenario = dir.join("scenario.json");
    paper_scenario().save(&scenario).expect("save scenario");
    let frames = dir.join("frames.bin");
    let summary = dir.join("summary.json");
    let png = dir.join("traj.png");
    // A port nobody listens on: bind one, note it, close it.
    let port = std::net::UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let out = Command::new(exe)
        .args(["run", "--scenario"])
        .arg(&scenario)
        .args([
            "--policy",
            "tour",
            "--mission-slots",
            "300",
            "--seed",
            "1",
            "--lambda",
            "25",
            "--starts",
            "depots",
        ])
        .arg("--out")
        .arg(&frames)
        .arg("--json")
        .arg(&summary)
        .args(["--udp", &format!("127.0.0.1:{port}")])
        .output()
        .expect("run firmware-sim");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("ergodic age") && stdout.contains("HEARTBEAT"),
        "{stdout}"
    );
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&summary).unwrap()).unwrap();
    assert_eq!(doc["settings"]["seed"], 1);
    assert_eq!(doc["settings"]["policy"], "tour");
    assert_eq!(doc["frames"]["heartbeat"], 600);
    assert!(doc["udp"]["sent"].as_u64().unwrap() + doc["udp"]["send_errors"].as_u64().unwrap() > 0);

    let out = Command::new(exe)
        .arg("replay")
        .arg(&frames)
        .arg("--scenario")
        .arg(&scenario)
        .arg("--summary")
        .arg(&summary)
        .arg("--plot")
        .arg(&png)
        .output()
        .expect("run replay");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("consistent: no problems found"), "{stdout}");
    let png_bytes = std::fs::read(&png).expect("plot written");
    assert!(png_bytes.starts_with(b"\x89PNG\r\n\x1a\n") && &png_bytes[12..16] == b"IHDR");
    let be = |i: usize| u32::from_be_bytes(png_bytes[i..i + 4].try_into().unwrap());
    // firmware_sim::plot::draw: the map (1000 x 1000) and the legend (400 wide).
    assert_eq!((be(16), be(20)), (1400, 1000));

    // A summary of another mission does not match.
    let other = dir.join("other.json");
    let status = Command::new(exe)
        .args(["run", "--scenario"])
        .arg(&scenario)
        .args(["--mission-slots", "299", "--json"])
        .arg(&other)
        .output()
        .unwrap();
    assert!(status.status.success());
    let out = Command::new(exe)
        .arg("replay")
        .arg(&frames)
        .arg("--summary")
        .arg(&other)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));

    let out = Command::new(exe)
        .args(["run", "--scenario"])
        .arg(&scenario)
        .args(["--mission-slots", "5", "--udp", "192.0.2.1:14550"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--udp-any"));

    // No output overwrites an input or another output; refused before the mission is flown.
    let kept = [
        (scenario.clone(), std::fs::read(&scenario).unwrap()),
        (frames.clone(), std::fs::read(&frames).unwrap()),
    ];
    let new = dir.join("new.bin");
    for (args, needle) in [
        (
            vec![
                "run".into(),
                "--scenario".into(),
                scenario.clone(),
                "--out".into(),
                scenario.clone(),
            ],
            "--out",
        ),
        (
            vec![
                "run".into(),
                "--scenario".into(),
                scenario.clone(),
                "--out".into(),
                new.clone(),
                "--tlog".into(),
                new.clone(),
            ],
            "name the same file",
        ),
        (
            vec![
                "replay".into(),
                frames.clone(),
                "--jsonl".into(),
                frames.clone(),
            ],
            "--jsonl",
        ),
        (
            vec![
                "replay".into(),
                frames.clone(),
                "--plot".into(),
                dir.join("p.png"),
            ],
            "needs --scenario",
        ),
        (
            vec![
                "run".into(),
                "--scenario".into(),
                scenario.clone(),
                "--model".into(),
                std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                    .join("../host-trainer/tests/fixtures/fixture-h32.bin"),
                "--policy".into(),
                "ga".into(),
            ],
            "cannot be used with",
        ),
    ] {
        let out = Command::new(exe).args(&args).output().unwrap();
        assert_eq!(out.status.code(), Some(1), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.starts_with("error: ") && err.contains(needle),
            "{args:?}: {err}"
        );
    }
    for (path, bytes) in &kept {
        assert_eq!(&std::fs::read(path).unwrap(), bytes, "{}", path.display());
    }
    assert!(!new.exists());

    // Two outputs of one stem (`m.bin`, `m.tlog`) are written side by side, each whole.
    let (m_bin, m_tlog, m_json) = (dir.join("m.bin"), dir.join("m.tlog"), dir.join("m.json"));
    let out = Command::new(exe)
        .args(["run", "--mission-slots", "20", "--scenario"])
        .arg(&scenario)
        .arg("--out")
        .arg(&m_bin)
        .arg("--tlog")
        .arg(&m_tlog)
        .arg("--json")
        .arg(&m_json)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&m_json).unwrap()).unwrap();
    let bytes = doc["frames"]["bytes"].as_u64().unwrap();
    assert_eq!(std::fs::metadata(&m_bin).unwrap().len(), bytes);
    assert!(std::fs::metadata(&m_tlog).unwrap().len() > bytes);

    // A summary of the same length but another scenario is named by the frames' heartbeats.
    let other_scenario = dir.join("other_scenario.json");
    small_scenario()
        .save(&other_scenario)
        .expect("save scenario");
    let other = dir.join("other_scenario_summary.json");
    let status = Command::new(exe)
        .args(["run", "--scenario"])
        .arg(&other_scenario)
        .args([
            "--mission-slots",
            "300",
            "--seed",
            "1",
            "--starts",
            "depots",
            "--json",
        ])
        .arg(&other)
        .output()
        .unwrap();
    assert!(status.status.success());
    let out = Command::new(exe)
        .arg("replay")
        .arg(&frames)
        .arg("--summary")
        .arg(&other)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(
        String::from_utf8_lossy(&out.stdout).contains("the frames were flown in scenario"),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Frames sent over UDP reach a listener as one frame per datagram.
#[test]
fn udp_datagrams_are_frames() {
    let file = paper_scenario();
    let listener = std::net::UdpSocket::bind("127.0.0.1:0").expect("bind");
    listener
        .set_read_timeout(Some(std::time::Duration::from_millis(500)))
        .unwrap();
    let addr = listener.local_addr().unwrap();
    let mut sink = mission::HostSink::new(
        None,
        Some(mission::UdpLink::open(addr, false).expect("open")),
        None,
        None,
    );
    // A short mission, so that the socket buffer holds it all.
    let s = mission::simulate(&file.deployment, &spec(BaselineKind::Ga, 8, 1), &mut sink)
        .expect("mission");
    let link = sink.udp.as_ref().unwrap();
    assert_eq!(link.sent, u64::from(s.frames.total()));
    assert_eq!(link.errors, 0);
    let mut got = 0;
    let mut buf = [0u8; 512];
    while let Ok(n) = listener.recv(&mut buf) {
        let (_, len) = policy_core::wire::parse_frame(&buf[..n]).expect("a frame");
        assert_eq!(len, n);
        got += 1;
        if got == s.frames.total() {
            break;
        }
    }
    assert_eq!(got, s.frames.total());
}

/// A random start (the default): the replay takes the first positions as they are when the
/// summary says so, and reports them as jumps when told the mission left the depots.
#[test]
fn cli_random_start_replays_from_its_summary() {
    let exe = env!("CARGO_BIN_EXE_firmware-sim");
    let dir = tmp_dir("cli-random");
    let scenario = dir.join("scenario.json");
    paper_scenario().save(&scenario).expect("save scenario");
    let rframes = dir.join("random.bin");
    let rsummary = dir.join("random.json");
    let out = Command::new(exe)
        .args(["run", "--scenario"])
        .arg(&scenario)
        .args([
            "--mission-slots",
            "120",
            "--seed",
            "4",
            "--episode",
            "3",
            "--out",
        ])
        .arg(&rframes)
        .arg("--json")
        .arg(&rsummary)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&rsummary).unwrap()).unwrap();
    assert_eq!(doc["settings"]["starts"], "random");
    assert_eq!(doc["settings"]["episode"], 3);
    let replay = |extra: &[&str]| {
        Command::new(exe)
            .arg("replay")
            .arg(&rframes)
            .arg("--scenario")
            .arg(&scenario)
            .arg("--summary")
            .arg(&rsummary)
            .args(extra)
            .output()
            .unwrap()
    };
    let ok = replay(&[]);
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stdout)
    );
    let forced = replay(&["--starts", "depots"]);
    assert_eq!(forced.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&forced.stdout).contains("jump from"));
}

/// `BATTERY_STATUS.time_remaining` is 0 only for "no estimate": a battery with less than a
/// hover slot left reports at least 1 s. Without a reserve, UAVs land with a few quanta left.
#[test]
fn time_remaining_is_never_zero_with_charge_left() {
    let file = paper_scenario();
    let opts = mission::FlightOptions {
        reserve_percent: Some(0),
        ..Default::default()
    };
    let mut rec = Recorder::default();
    mission::simulate_with(
        &file.deployment,
        &spec(BaselineKind::Tour, 2000, 1),
        None,
        &opts,
        &mut rec,
    )
    .expect("mission");
    let batteries: Vec<_> = rec
        .frames
        .iter()
        .filter_map(|(f, _)| match f.msg {
            policy_core::wire::Message::BatteryStatus(b) => Some(b),
            _ => None,
        })
        .collect();
    assert!(!batteries.is_empty());
    for b in &batteries {
        // battery_remaining is floor(100 e / e_max): 1 % or more is at least 2 quanta.
        if b.battery_remaining > 0 {
            assert!(b.time_remaining >= 1, "{b:?}");
        }
    }
    // The case is flown: a report below one hover slot (4 s) of charge.
    assert!(
        batteries.iter().any(|b| (1..4).contains(&b.time_remaining)),
        "no low battery flown"
    );
}

/// The autopilot (component 1) sends the heartbeat and the telemetry, the companion computer
/// (191) the commands, addressed to the autopilot; each numbers its own frames without gaps.
#[test]
fn commands_come_from_the_companion_and_telemetry_from_the_autopilot() {
    use policy_core::wire::{consts, Message};
    let file = paper_scenario();
    let mut rec = Recorder::default();
    mission::simulate(
        &file.deployment,
        &spec(BaselineKind::Tour, 300, 1),
        &mut rec,
    )
    .expect("mission");
    let mut last = std::collections::HashMap::new();
    let (mut commands, mut telemetry) = (0, 0);
    for (f, _) in &rec.frames {
        let target = match &f.msg {
            Message::CommandLong(c) => Some((c.target_system, c.target_component)),
            Message::SetPositionTargetLocalNed(p) => Some((p.target_system, p.target_component)),
            _ => None,
        };
        match target {
            Some(t) => {
                assert_eq!(f.compid, consts::MAV_COMP_ID_ONBOARD_COMPUTER, "{f:?}");
                assert_eq!(t, (f.sysid, consts::MAV_COMP_ID_AUTOPILOT1), "{f:?}");
                commands += 1;
            }
            None => {
                assert_eq!(f.compid, consts::MAV_COMP_ID_AUTOPILOT1, "{f:?}");
                telemetry += 1;
            }
        }
        if let Some(prev) = last.insert((f.sysid, f.compid), f.seq) {
            assert_eq!(f.seq, prev.wrapping_add(1), "{f:?}");
        }
    }
    assert!(commands > 300 && telemetry > 1000, "{commands} {telemetry}");
}

//! What a ground station sees (`firmware-sim run --origin`, `--tlog`): every UAV's
//! `HOME_POSITION` and `GLOBAL_POSITION_INT` on the map around the given origin, the mission
//! itself unchanged by them, and a `.tlog` that pymavlink's `mavlogdump.py` reads with no bad
//! frame and the timestamps asked for.
//!
//! The mavlogdump test needs a Python with pymavlink (`WIRE_REFEREE_PYTHON`, as the frame
//! referee); without one it prints `SKIPPED:` and passes, unless `WIRE_REFEREE_REQUIRED=1`.

use std::path::{Path, PathBuf};
use std::process::Command;

use firmware_sim::fc::{FrameKind, FrameSink, GeoOrigin};
use firmware_sim::mission::{self, MissionSpec};
use firmware_sim::BaselineKind;
use host_common::scenario::ScenarioFile;
use policy_core::wire::{FrameRepr, Message};

fn scenario_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../host-trainer/tests/fixtures/paper-seed1.json")
}

fn spec(policy: BaselineKind, slots: u32) -> MissionSpec {
    MissionSpec {
        policy,
        mission_slots: slots,
        lambda: 25.0,
        seed: 3,
        episode: 0,
        starts: policy_core::Starts::Random,
    }
}

/// Every frame, decoded.
#[derive(Default)]
struct Recorder(Vec<FrameRepr>);

impl FrameSink for Recorder {
    fn frame(&mut self, repr: &FrameRepr, _bytes: &[u8]) {
        self.0.push(*repr);
    }
}

fn with_origin() -> mission::FlightOptions {
    mission::FlightOptions {
        ground_station: Some(origin()),
        ..Default::default()
    }
}

/// Zurich's Polyterrasse, 488 m above sea level.
fn origin() -> GeoOrigin {
    GeoOrigin::from_degrees(47.376_888, 8.547_697, 488.0).expect("a valid origin")
}

#[test]
fn ground_station_frames_map_the_fleet_and_leave_the_mission_alone() {
    let file = ScenarioFile::load(&scenario_path()).expect("scenario");
    let dep = &file.deployment;
    let slots = 2000;
    let uavs = u32::from(dep.config.uavs);
    for policy in [BaselineKind::Tour, BaselineKind::Ga] {
        let s = spec(policy, slots);
        let mut plain = Recorder::default();
        let a = mission::simulate_with(dep, &s, None, &Default::default(), &mut plain)
            .expect("mission");
        let mut geo = Recorder::default();
        let b = mission::simulate_with(dep, &s, None, &with_origin(), &mut geo).expect("mission");
        // The mission is the same; only the two ground-station kinds are added.
        assert_eq!(a.metrics, b.metrics, "{policy}");
        for k in FrameKind::ALL {
            match k {
                FrameKind::GlobalPosition => {
                    assert_eq!(a.frames.get(k), 0);
                    assert_eq!(b.frames.get(k), slots * uavs, "{policy}");
                }
                FrameKind::HomePosition => {
                    assert_eq!(a.frames.get(k), 0);
                    // The periodic ones, and one whenever a home changes (checked below).
                    let every = GeoOrigin::HOME_EVERY;
                    assert!(b.frames.get(k) >= slots.div_ceil(every) * uavs, "{policy}");
                }
                _ => assert_eq!(a.frames.get(k), b.frames.get(k), "{policy}: {k:?}"),
            }
        }
        let strip = |r: &Recorder| -> Vec<(u8, Message)> {
            r.0.iter()
                .filter(|f| {
                    !matches!(
                        f.msg,
                        Message::GlobalPositionInt(_) | Message::HomePosition(_)
                    )
                })
                .map(|f| (f.sysid, f.msg))
                .collect()
        };
        let (pa, pb) = (strip(&plain), strip(&geo));
        assert_eq!(pa.len(), pb.len());
        for (x, y) in pa.iter().zip(&pb) {
            // NaN parameters (take-off, land) compare unequal: compare the encodings.
            assert_eq!(x.0, y.0);
            assert_eq!(x.1.msg_id(), y.1.msg_id());
            let (mut bx, mut by) = ([0u8; 64], [0u8; 64]);
            let (nx, ny) = (
                x.1.emit_payload(&mut bx).unwrap(),
                y.1.emit_payload(&mut by).unwrap(),
            );
            assert_eq!(bx[..nx], by[..ny]);
        }

        // Each GLOBAL_POSITION_INT is the UAV's cell: back to metres from the origin, it is
        // within 2 cm of the UAV's last set-point (its cell centre), at the flight height in
        // the air; each HOME_POSITION is a depot on the ground.
        let g = origin();
        let mut last_setpoint: [Option<(f32, f32)>; 8] = [None; 8];
        let mut moved = [false; 8];
        let mut landed_at: [Option<(f32, f32)>; 8] = [None; 8];
        let (mut checked, mut still, mut homes_after_landing) = (0, 0, 0);
        // From each RTL to its landing: every home shown is where the UAV lands.
        let mut shown_home: [Option<(f32, f32)>; 8] = [None; 8];
        let mut returning = [false; 8];
        let mut homes_while_returning: Vec<Vec<(f32, f32)>> = vec![Vec::new(); 8];
        let mut returns_checked = 0;
        let mut airborne = [false; 8];
        let half = (f32::from(dep.config.grid_n) - 1.0) * 0.5 * dep.config.cell_m;
        let speed_cm_s = (dep.config.physics.speed_mps * 100.0).round() as i16;
        for f in &geo.0 {
            let u = usize::from(f.sysid - 1);
            match f.msg {
                // The first frame of a slot.
                Message::Heartbeat(_) if u == 0 => moved = [false; 8],
                Message::SetPositionTargetLocalNed(p) => {
                    last_setpoint[u] = Some((p.x, p.y));
                    moved[u] = true;
                }
                Message::CommandLong(c)
                    if c.command == policy_core::wire::consts::MAV_CMD_NAV_RETURN_TO_LAUNCH =>
                {
                    returning[u] = true;
                    homes_while_returning[u].clear();
                }
                Message::GlobalPositionInt(p) => {
                    let north = (p.lat - g.lat_e7) as f32 / g.lat_e7_per_m;
                    let east = (p.lon - g.lon_e7) as f32 / g.lon_e7_per_m;
                    if p.relative_alt == 0 && airborne[u] && returning[u] {
                        // Landed from a return: the home shown now is this depot, and once the
                        // return showed it (the first move settles a tie between two depots),
                        // it showed no other.
                        let at = |(hx, hy): (f32, f32)| {
                            (hx - north).abs() < 0.05 && (hy - east).abs() < 0.05
                        };
                        assert!(at(shown_home[u].expect("a home before the landing")));
                        let shown = &homes_while_returning[u];
                        if let Some(first) = shown.iter().position(|&h| at(h)) {
                            assert!(shown[first..].iter().all(|&h| at(h)), "{shown:?}");
                        }
                        returning[u] = false;
                        returns_checked += 1;
                    }
                    airborne[u] = p.relative_alt > 0;
                    assert!(north.abs() <= half + 0.02 && east.abs() <= half + 0.02);
                    assert_eq!(p.alt, g.alt_mm + p.relative_alt);
                    assert!(p.relative_alt == 0 || p.relative_alt == 100_000, "{p:?}");
                    if p.relative_alt == 0 {
                        landed_at[u] = Some((north, east));
                    }
                    if moved[u] {
                        // It moved this slot: it is at that set-point now.
                        let (x, y) = last_setpoint[u].unwrap();
                        assert!((north - x).abs() < 0.02 && (east - y).abs() < 0.02);
                        checked += 1;
                    }
                    if moved[u] && p.relative_alt > 0 {
                        // In the air after a move: the UAV speed along the move.
                        assert_eq!(p.vx.abs() + p.vy.abs(), speed_cm_s, "{p:?}");
                    } else {
                        // No move this slot (hovering, just took off) or landed: no velocity.
                        assert_eq!((p.vx, p.vy, p.vz), (0, 0, 0), "{p:?}");
                        still += 1;
                    }
                }
                Message::HomePosition(h) => {
                    shown_home[u] = Some((h.x, h.y));
                    if returning[u] {
                        homes_while_returning[u].push((h.x, h.y));
                    }
                    assert_eq!(h.altitude, g.alt_mm);
                    assert_eq!(h.z, 0.0);
                    assert!(
                        h.x.abs() == half && h.y.abs() == half,
                        "a depot is a corner"
                    );
                    let north = (h.latitude - g.lat_e7) as f32 / g.lat_e7_per_m;
                    assert!((north - h.x).abs() < 0.02);
                    if let (Some((n, e)), false) = (landed_at[u], returning[u]) {
                        // Home is the depot it last landed on (once it returns, the one it
                        // flies to: checked at the landing).
                        assert!((h.x - n).abs() < 0.05 && (h.y - e).abs() < 0.05, "{h:?}");
                        homes_after_landing += 1;
                    }
                }
                _ => {}
            }
        }
        assert!(
            returns_checked > 10,
            "{policy}: {returns_checked} returns checked"
        );
        assert!(checked > 1000, "{policy}: {checked} moves checked");
        assert!(still > 10, "{policy}: {still} slots without a move checked");
        assert!(
            homes_after_landing > 10,
            "{policy}: {homes_after_landing} homes after landing"
        );
    }
}

#[test]
fn origins_are_validated_and_longitudes_wrap() {
    for (lat, lon, alt) in [
        (91.0, 0.0, 0.0),
        (86.0, 0.0, 0.0),
        (0.0, 181.0, 0.0),
        (f64::NAN, 0.0, 0.0),
        (0.0, 0.0, f64::INFINITY),
        (0.0, 0.0, 2e5),
    ] {
        assert!(
            GeoOrigin::from_degrees(lat, lon, alt).is_none(),
            "{lat} {lon} {alt}"
        );
    }
    let g = GeoOrigin::from_degrees(-33.0, 179.9999, 10.0).unwrap();
    let (_, lon) = g.lat_lon_e7(0.0, 1000.0);
    assert!(lon < -1_799_000_000, "east of 180 is the west: {lon}");
    // On the WGS-84 ellipsoid at 45°, a degree of latitude is 111 132.954 m and a degree of
    // longitude 78 846.806 m (the geodesy tables): 1 km is 89 982 and 126 828 degE7.
    let g = GeoOrigin::from_degrees(45.0, 7.0, 0.0).unwrap();
    let (lat, lon) = g.lat_lon_e7(1000.0, 1000.0);
    assert!((lat - g.lat_e7 - 89_982).abs() <= 2, "{}", lat - g.lat_e7);
    assert!((lon - g.lon_e7 - 126_828).abs() <= 2, "{}", lon - g.lon_e7);
    // Southern and western origins on the command line; an impossible one is refused.
    let run = |origin: &str| {
        Command::new(env!("CARGO_BIN_EXE_firmware-sim"))
            .args(["run", "--mission-slots", "5", "--origin", origin])
            .arg("--scenario")
            .arg(scenario_path())
            .output()
            .unwrap()
    };
    let out = run("-33.8568,-70.65");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = run("91,0");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("latitude must be within"));
}

/// `python` with pymavlink, or `None` after printing `SKIPPED:` (a failure with
/// `WIRE_REFEREE_REQUIRED=1`).
fn pymavlink_python(test: &str) -> Option<String> {
    let python = std::env::var("WIRE_REFEREE_PYTHON").unwrap_or_else(|_| "python3".into());
    let ok = Command::new(&python)
        .args(["-c", "import pymavlink.tools"])
        .output()
        .is_ok_and(|o| o.status.success());
    if ok {
        return Some(python);
    }
    assert!(
        !std::env::var("WIRE_REFEREE_REQUIRED").is_ok_and(|v| v == "1"),
        "{test}: WIRE_REFEREE_REQUIRED=1 but `{python}` cannot import pymavlink"
    );
    use std::io::Write as _;
    let _ = writeln!(
        std::io::stderr().lock(),
        "SKIPPED: {test} because `{python}` cannot import pymavlink; set WIRE_REFEREE_REQUIRED=1 to require it"
    );
    None
}

#[test]
fn tlog_reads_in_mavlogdump_with_no_bad_frame() {
    let Some(python) = pymavlink_python("tlog_reads_in_mavlogdump_with_no_bad_frame") else {
        return;
    };
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("tlog-mavlogdump");
    std::fs::create_dir_all(&dir).unwrap();
    let tlog = dir.join("mission.tlog");
    let json = dir.join("summary.json");
    let slots = 300;
    let out = Command::new(env!("CARGO_BIN_EXE_firmware-sim"))
        .args([
            "run",
            "--policy",
            "tour",
            "--mission-slots",
            &slots.to_string(),
        ])
        .arg("--scenario")
        .arg(scenario_path())
        .args([
            "--origin",
            "47.376888,8.547697,488",
            "--tlog-start",
            "1700000000",
        ])
        .arg("--tlog")
        .arg(&tlog)
        .arg("--json")
        .arg(&json)
        .output()
        .expect("run firmware-sim");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let total = summary["frames"]["total"].as_u64().unwrap();
    let tools = Command::new(&python)
        .args([
            "-c",
            "import os, pymavlink.tools; print(os.path.dirname(pymavlink.tools.__file__))",
        ])
        .output()
        .unwrap();
    let dump = PathBuf::from(String::from_utf8_lossy(&tools.stdout).trim()).join("mavlogdump.py");
    let out = Command::new(&python)
        .arg(&dump)
        .arg(&tlog)
        .output()
        .expect("run mavlogdump.py");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    let lines: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
    assert!(!text.contains("BAD_DATA"), "mavlogdump found bad frames");
    // Every frame of the mission, and each UAV's HEARTBEAT repeated each second of a slot
    // (tau = 4 s: three more per slot gap) so that a ground station never times the link out.
    let tau_us = summary["tlog"]["tau_us"].as_u64().unwrap();
    let repeated = summary["tlog"]["repeated_heartbeats"].as_u64().unwrap();
    let companion = summary["tlog"]["companion_heartbeats"].as_u64().unwrap();
    let uavs_n = summary["config"]["uavs"].as_u64().unwrap();
    let per_gap = tau_us.div_ceil(1_000_000) - 1;
    assert_eq!(repeated, (slots as u64 - 1) * per_gap * uavs_n);
    // Each UAV's companion computer beats beside its autopilot, sent or repeated.
    assert_eq!(companion, slots as u64 * uavs_n + repeated);
    assert_eq!(
        lines.len() as u64,
        total + repeated + companion,
        "one line per frame"
    );
    // As pymavlink reads it: no sender's sequence skips or repeats, and no UAV's heartbeats
    // are more than a second of mission time apart.
    let check = r#"
import sys
from pymavlink import mavutil
m = mavutil.mavlink_connection(sys.argv[1])
start = int(sys.argv[2]) / 1e6
last, beats, gaps, expect, wrong = {}, {}, 0, {}, 0
stamp, back, off_time, unknown, seen = None, 0, 0, 0, 0
while True:
    msg = m.recv_match()
    if msg is None:
        break
    # The log's clock never runs back, and a position is logged when it is true.
    back += int(stamp is not None and msg._timestamp < stamp)
    stamp = msg._timestamp
    if msg.get_type() == 'GLOBAL_POSITION_INT':
        off_time += int(abs(msg._timestamp - (start + msg.time_boot_ms / 1000)) > 1e-3)
    k = (msg.get_srcSystem(), msg.get_srcComponent())
    # Every component that sends has announced itself with a heartbeat first.
    unknown += int(msg.get_type() != 'HEARTBEAT' and k not in beats)
    if k in last and (msg.get_seq() - last[k] - 1) % 256 != 0:
        gaps += 1
    last[k] = msg.get_seq()
    if msg.get_type() == 'COMMAND_LONG' and msg.command in (21, 22):
        # After a landing the commanded autopilot's next heartbeat is disarmed, after a
        # take-off armed.
        expect[(msg.target_system, msg.target_component)] = msg.command == 22
    if msg.get_type() == 'HEARTBEAT':
        beats.setdefault(k, []).append(msg._timestamp)
        if k in expect:
            seen += 1
            wrong += int(bool(msg.base_mode & 128) != expect.pop(k))
worst = max(b - a for v in beats.values() for a, b in zip(v, v[1:]))
print(gaps, len(beats), round(worst, 6), wrong, back, off_time, unknown, seen)
"#;
    let start_us = summary["tlog"]["start_unix_us"].as_u64().unwrap();
    let out = Command::new(&python)
        .args(["-c", check])
        .arg(&tlog)
        .arg(start_us.to_string())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let got = String::from_utf8_lossy(&out.stdout).trim().to_string();
    // The last field: heartbeats checked against the landing or take-off before them.
    let (got, seen) = got.rsplit_once(' ').unwrap();
    assert!(
        seen.parse::<u32>().unwrap() > 10,
        "only {seen} heartbeats followed a landing or take-off"
    );
    assert_eq!(
        got,
        format!("0 {} 1.0 0 0 0 0", 2 * uavs_n),
        "sequence gaps, components (each UAV's autopilot and companion computer), longest heartbeat gap (s), heartbeats contradicting the landing or take-off before them, timestamps running back, positions logged at another time than their own, frames from a component before its first heartbeat"
    );
    // Slot 0 at the requested time (2023-11-14 22:13:20 UTC), in mavlogdump's local time:
    // check the date part only through the count of GLOBAL_POSITION_INT and the time span.
    let kinds = |name: &str| {
        lines
            .iter()
            .filter(|l| l.contains(&format!(": {name} ")))
            .count()
    };
    let uavs = summary["config"]["uavs"].as_u64().unwrap() as usize;
    assert_eq!(kinds("GLOBAL_POSITION_INT"), slots * uavs);
    // The periodic ones, and one whenever a home changes; the summary counts them all.
    assert!(
        kinds("HOME_POSITION") >= (slots as u32).div_ceil(GeoOrigin::HOME_EVERY) as usize * uavs
    );
    assert_eq!(
        kinds("HOME_POSITION") as u64,
        summary["frames"]["home_position"].as_u64().unwrap()
    );
    assert_eq!(
        kinds("HEARTBEAT") as u64,
        (slots * uavs) as u64 + repeated + companion
    );
    assert!(
        text.contains("lat : 4737") || text.contains("'lat': 4737"),
        "positions near the origin"
    );
    assert!(
        lines.first().unwrap().starts_with("2023-11-1"),
        "{}",
        lines[0]
    );
}

/// MAVProxy, the ground station (`mavproxy.py` beside the referee's Python, or `MAVPROXY`),
/// receives a live stream on 127.0.0.1 (`run --udp --realtime`), detects both vehicles and
/// logs their positions around the map origin. Skipped without MAVProxy unless
/// `MAVPROXY_REQUIRED=1` (`scripts/test.sh` installs it and sets that).
#[test]
fn mavproxy_sees_both_vehicles_around_the_origin() {
    let test = "mavproxy_sees_both_vehicles_around_the_origin";
    let python = std::env::var("WIRE_REFEREE_PYTHON").unwrap_or_else(|_| "python3".into());
    let mavproxy = std::env::var("MAVPROXY")
        .map(PathBuf::from)
        .unwrap_or_else(|_| {
            Path::new(&python)
                .parent()
                .map_or_else(|| PathBuf::from("mavproxy.py"), |d| d.join("mavproxy.py"))
        });
    let present = Command::new(&python)
        .arg(&mavproxy)
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    if !present {
        assert!(
            !std::env::var("MAVPROXY_REQUIRED").is_ok_and(|v| v == "1"),
            "{test}: MAVPROXY_REQUIRED=1 but {} does not run with {python}",
            mavproxy.display()
        );
        use std::io::Write as _;
        let _ = writeln!(
            std::io::stderr().lock(),
            "SKIPPED: {test} because {} does not run; set MAVPROXY_REQUIRED=1 to require it",
            mavproxy.display()
        );
        return;
    }
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("mavproxy-live");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let port = std::net::UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let console = dir.join("console.txt");
    let mut gcs = Command::new(&python)
        .arg(&mavproxy)
        .arg(format!("--master=udpin:127.0.0.1:{port}"))
        .args(["--daemon", "--non-interactive"])
        .arg(format!("--state-basedir={}", dir.display()))
        .arg(format!("--logfile={}", dir.join("mav.tlog").display()))
        .stdin(std::process::Stdio::null())
        .stdout(std::fs::File::create(&console).unwrap())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("start MAVProxy");
    let wait_for = |what: &[&str], secs: u64| -> String {
        let start = std::time::Instant::now();
        loop {
            let text = std::fs::read_to_string(&console).unwrap_or_default();
            if what.iter().all(|w| text.contains(w)) || start.elapsed().as_secs() >= secs {
                return text;
            }
            std::thread::sleep(std::time::Duration::from_millis(100));
        }
    };
    let ready = wait_for(&["Waiting for heartbeat"], 60);
    // 200 slots of 4 s at 100 times real time: 8 s of wall time.
    let run = Command::new(env!("CARGO_BIN_EXE_firmware-sim"))
        .args([
            "run",
            "--policy",
            "ga",
            "--mission-slots",
            "200",
            "--realtime",
            "100",
        ])
        .arg("--scenario")
        .arg(scenario_path())
        .args(["--origin", "47.376888,8.547697,488"])
        .args(["--udp", &format!("127.0.0.1:{port}")])
        .output()
        .expect("run firmware-sim");
    let seen = wait_for(&["Detected vehicle 1:1", "Detected vehicle 2:1"], 20);
    let _ = gcs.kill();
    let _ = gcs.wait();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert!(
        ready.contains("Waiting for heartbeat"),
        "MAVProxy did not start:\n{ready}"
    );
    for v in ["Detected vehicle 1:1", "Detected vehicle 2:1"] {
        assert!(seen.contains(v), "MAVProxy: no `{v}`:\n{seen}");
    }
    // What MAVProxy logged: each vehicle's GLOBAL_POSITION_INT, all within the grid around
    // the origin (a 1 km square: at most 710 m from its centre).
    let script = r#"
import json, math, sys
from pymavlink import mavutil
log = mavutil.mavlink_connection(sys.argv[1])
lat0, lon0 = 47.376888, 8.547697
count, far = {}, 0.0
while True:
    m = log.recv_match(type="GLOBAL_POSITION_INT")
    if m is None:
        break
    s = m.get_srcSystem()
    count[s] = count.get(s, 0) + 1
    dn = (m.lat / 1e7 - lat0) * 111319.49
    de = (m.lon / 1e7 - lon0) * 111319.49 * math.cos(math.radians(lat0))
    far = max(far, math.hypot(dn, de))
print(json.dumps({"count": {str(k): v for k, v in count.items()}, "far_m": far}))
"#;
    let out = Command::new(&python)
        .args(["-c", script])
        .arg(dir.join("mav.tlog"))
        .output()
        .expect("read MAVProxy's log");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let doc: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for sys in ["1", "2"] {
        let n = doc["count"][sys].as_u64().unwrap_or(0);
        assert!(
            n >= 100,
            "MAVProxy logged {n} positions of vehicle {sys}: {doc}"
        );
    }
    assert!(doc["far_m"].as_f64().unwrap() <= 710.0, "{doc}");
}

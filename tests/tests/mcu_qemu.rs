//! Host vs MCU: the Cortex-M4F image (`firmware-sim/mcu`, release, panic-never) flies the
//! same recharge mission under `qemu-system-arm -machine netduinoplus2` as the host
//! simulator (`firmware_sim::mission::simulate`, policy-core on x86-64), and both must agree
//! exactly: every decision `(slot, uav, action index)`, the FNV-1a digest, count and size of
//! all MAVLink frame bytes, the frame counts per kind, and the mission metrics to the bit.
//!
//! Needs `qemu-system-arm` and the `thumbv7em-none-eabihf` target (`scripts/test.sh`
//! installs both). Without them the tests print why and pass, unless
//! `MCU_TESTS_REQUIRED=1`, which turns a missing tool into a failure.
//!
//! The release build links only if no panic is reachable anywhere in the image; when it
//! fails for that reason, the test rebuilds with the reporting handler and lists the call
//! sites (`tools/mcu-panic-sites.py`).

use std::fmt::Write as _;
use std::io::Read as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::{Mutex, OnceLock};
use std::time::{Duration, Instant};

use firmware_sim::baseline::BaselineKind;
use firmware_sim::fc::{FrameKind, FrameSink, MissionLog, MissionSummary};
use firmware_sim::mission::{simulate_logged, MissionSpec};
use policy_core::shield::Action;
use policy_core::wire::FrameRepr;
use policy_core::Deployment;

const TARGET: &str = "thumbv7em-none-eabihf";
/// QEMU's wall-clock limit per mission (a 2000-slot Tour mission takes about half a second).
const QEMU_TIMEOUT: Duration = Duration::from_secs(60);

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("workspace root")
        .to_path_buf()
}

fn mcu_dir() -> PathBuf {
    repo().join("firmware-sim/mcu")
}

fn required() -> bool {
    std::env::var("MCU_TESTS_REQUIRED").is_ok_and(|v| v == "1")
}

/// What is missing to build and run the image, if anything.
fn missing_tools() -> Option<String> {
    let qemu = Command::new("qemu-system-arm")
        .arg("--version")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status();
    if !qemu.is_ok_and(|s| s.success()) {
        return Some("qemu-system-arm is not installed (apt-get install qemu-system-arm)".into());
    }
    let rustc = std::env::var("RUSTC").unwrap_or_else(|_| "rustc".into());
    let libdir = Command::new(rustc)
        .args(["--print", "target-libdir", "--target", TARGET])
        .output();
    let installed = libdir.is_ok_and(|o| {
        o.status.success() && Path::new(String::from_utf8_lossy(&o.stdout).trim()).is_dir()
    });
    if !installed {
        return Some(format!(
            "the {TARGET} target is not installed (rustup target add {TARGET})"
        ));
    }
    None
}

/// Skips (returns false) or, with `MCU_TESTS_REQUIRED=1`, fails when a tool is missing.
fn tools_present() -> bool {
    match missing_tools() {
        None => true,
        Some(why) if required() => panic!("MCU_TESTS_REQUIRED=1 but {why}"),
        Some(why) => {
            eprintln!("skipped: {why}");
            false
        }
    }
}

/// `cargo build --release` of the MCU crate, in its own folder (its `.cargo/config.toml`
/// sets the target) and into its own `target/`, with the environment that could change
/// the image (RUSTFLAGS, another scenario) removed.
fn cargo_mcu(features: &[&str]) -> Result<(), String> {
    let dir = mcu_dir();
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let mut cmd = Command::new(cargo);
    cmd.current_dir(&dir)
        .args(["build", "--release", "--target", TARGET])
        .env("CARGO_TARGET_DIR", dir.join("target"))
        .env_remove("RUSTFLAGS")
        .env_remove("CARGO_ENCODED_RUSTFLAGS")
        .env_remove("CARGO_BUILD_RUSTFLAGS")
        .env_remove("UAV_MCU_SCENARIO");
    if !features.is_empty() {
        cmd.args(["--features", &features.join(",")]);
    }
    let out = cmd.output().map_err(|e| format!("cannot run cargo: {e}"))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(String::from_utf8_lossy(&out.stderr).into_owned())
    }
}

fn elf() -> PathBuf {
    mcu_dir().join(format!("target/{TARGET}/release/uav-fc-mcu"))
}

/// Builds the release image with `features` and copies it to `uav-fc-mcu-<variant>` beside
/// the cargo output, so the variants' tests can run at the same time. Builds are serialised
/// (they share the crate's target folder).
fn build_variant(variant: &str, features: &[&str]) -> Result<PathBuf, String> {
    static BUILD: Mutex<()> = Mutex::new(());
    let _guard = BUILD.lock().unwrap_or_else(|e| e.into_inner());
    match cargo_mcu(features) {
        Ok(()) => {
            let copy = elf().with_file_name(format!("uav-fc-mcu-{variant}"));
            std::fs::copy(elf(), &copy).map_err(|e| format!("copy the image: {e}"))?;
            Ok(copy)
        }
        Err(log) if log.contains("mcu_panic_is_reachable") => Err(panic_diagnosis(features)),
        Err(log) => Err(format!("building the MCU image ({variant}) failed:\n{log}")),
    }
}

/// The panic-never release image with text reports, built once for all tests of this file.
fn image() -> &'static Path {
    static IMAGE: OnceLock<Result<PathBuf, String>> = OnceLock::new();
    match IMAGE.get_or_init(|| build_variant("text", &[])) {
        Ok(p) => p,
        Err(e) => panic!("{e}"),
    }
}

/// Which calls keep a panic reachable: the image rebuilt with `features` and the reporting
/// handler, and the branches to panic functions listed by `tools/mcu-panic-sites.py`.
fn panic_diagnosis(features: &[&str]) -> String {
    let mut msg = String::from(
        "the panic-never release image does not link: a panic is reachable \
         (undefined symbol mcu_panic_is_reachable)\n",
    );
    let mut with_report = features.to_vec();
    with_report.push("panic-report");
    if let Err(log) = cargo_mcu(&with_report) {
        let _ = write!(msg, "(the panic-report build failed too:\n{log})");
        return msg;
    }
    let sites = Command::new("python3")
        .arg(repo().join("tools/mcu-panic-sites.py"))
        .arg(elf())
        .current_dir(repo())
        .output();
    match sites {
        Ok(o) => msg.push_str(&String::from_utf8_lossy(&o.stdout)),
        Err(e) => {
            let _ = write!(msg, "(cannot run tools/mcu-panic-sites.py: {e})");
        }
    }
    msg
}

/// Runs the image under QEMU with `append` as its command line; exit status and stdout.
fn qemu(elf: &Path, append: &str) -> (Option<i32>, String) {
    let (status, out) = qemu_bytes(elf, append);
    (status, String::from_utf8_lossy(&out).into_owned())
}

/// [`qemu`] with stdout as bytes (the defmt variant writes binary frames).
fn qemu_bytes(elf: &Path, append: &str) -> (Option<i32>, Vec<u8>) {
    let mut child = Command::new("qemu-system-arm")
        .args(["-machine", "netduinoplus2", "-cpu", "cortex-m4"])
        .args(["-display", "none", "-monitor", "none", "-serial", "null"])
        .args(["-semihosting-config", "enable=on,target=native"])
        .arg("-kernel")
        .arg(elf)
        .args(["-append", append])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("start qemu-system-arm");
    let mut stdout = child.stdout.take().expect("piped stdout");
    let reader = std::thread::spawn(move || {
        let mut s = Vec::new();
        let _ = stdout.read_to_end(&mut s);
        s
    });
    let start = Instant::now();
    let status = loop {
        if let Some(st) = child.try_wait().expect("wait for qemu") {
            break st;
        }
        if start.elapsed() > QEMU_TIMEOUT {
            let _ = child.kill();
            let _ = child.wait();
            panic!("qemu-system-arm ran past {QEMU_TIMEOUT:?} ({append})");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    (status.code(), reader.join().expect("stdout reader"))
}

fn deployment() -> Deployment {
    let path = mcu_dir().join("scenarios/paper-seed1.json");
    let text = std::fs::read_to_string(&path).expect("scenario JSON");
    let json: serde_json::Value = serde_json::from_str(&text).expect("scenario is JSON");
    let dep: Deployment =
        serde_json::from_value(json["deployment"].clone()).expect("deployment field");
    // What build.rs embeds is postcard of exactly this value.
    let bytes = postcard::to_allocvec(&dep).expect("postcard encode");
    assert_eq!(postcard::from_bytes::<Deployment>(&bytes).unwrap(), dep);
    assert_eq!(
        json["scenario_hash"].as_u64(),
        Some(u64::from(dep.scenario_hash())),
        "scenario file's hash"
    );
    dep
}

struct Fnv(u32);

impl Fnv {
    fn new() -> Self {
        Fnv(0x811c_9dc5)
    }
    fn update(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0 ^ u32::from(b)).wrapping_mul(0x0100_0193);
        }
    }
}

/// The host side of the image's frame sink: FNV-1a, count and size of all frame bytes.
struct FrameDigest {
    hash: Fnv,
    count: u32,
    bytes: u64,
}

impl FrameSink for FrameDigest {
    fn frame(&mut self, _repr: &FrameRepr, bytes: &[u8]) {
        self.hash.update(bytes);
        self.count += 1;
        self.bytes += bytes.len() as u64;
    }
}

/// The host side of the image's decision trace: one line and a digest entry per decision.
struct Trace {
    hash: Fnv,
    count: u32,
    clusters: usize,
    lines: Vec<String>,
}

impl MissionLog for Trace {
    fn action(&mut self, slot: u32, u: usize, action: Action, _cell: [u8; 2]) {
        let index = action.index(self.clusters) as u16;
        self.hash.update(&slot.to_le_bytes());
        self.hash.update(&[u as u8]);
        self.hash.update(&index.to_le_bytes());
        self.count += 1;
        self.lines.push(format!("D {slot} {u} {index}"));
    }
}

fn fixed(v: f64, scale: f64) -> i64 {
    let x = v * scale;
    (if x < 0.0 { x - 0.5 } else { x + 0.5 }) as i64
}

/// The report lines the image must print for this mission, computed on the host.
fn host_report(
    dep: &Deployment,
    policy: BaselineKind,
    slots: u32,
    seed: u64,
    lambda: u32,
) -> Vec<String> {
    let spec = MissionSpec {
        policy,
        mission_slots: slots,
        lambda: lambda as f32,
        seed,
    };
    let mut frames = FrameDigest {
        hash: Fnv::new(),
        count: 0,
        bytes: 0,
    };
    let mut trace = Trace {
        hash: Fnv::new(),
        count: 0,
        clusters: usize::from(dep.config.clusters),
        lines: Vec::new(),
    };
    let summary: MissionSummary =
        simulate_logged(dep, &spec, &mut frames, &mut trace).expect("host mission");

    let uavs = usize::from(dep.config.uavs);
    let mut lines = vec![format!(
        "MISSION policy={} slots={slots} seed={seed} lambda={lambda} scenario={:x} uavs={uavs} clusters={}",
        policy.name(),
        dep.scenario_hash(),
        dep.config.clusters
    )];
    lines.append(&mut trace.lines);
    lines.push(format!(
        "FRAMES count={} bytes={} fnv1a={:x}",
        frames.count, frames.bytes, frames.hash.0
    ));
    let c = &summary.frames;
    lines.push(format!(
        "KINDS heartbeat={} takeoff={} land={} rtl={} grant={} other={} position={} battery={}",
        c.get(FrameKind::Heartbeat),
        c.get(FrameKind::Takeoff),
        c.get(FrameKind::Land),
        c.get(FrameKind::ReturnToLaunch),
        c.get(FrameKind::UplinkGrant),
        c.get(FrameKind::OtherCommand),
        c.get(FrameKind::PositionTarget),
        c.get(FrameKind::BatteryStatus)
    ));
    lines.push(format!(
        "DECISIONS count={} fnv1a={:x} overrides={}",
        trace.count, trace.hash.0, summary.shield_overrides
    ));
    let m = &summary.metrics;
    lines.push(format!(
        "SUMMARY slots={} episodes={} updates={} faults={}",
        m.slots, m.episodes, m.updates, summary.faults
    ));
    for (u, n) in m.recharges.iter().take(uavs).enumerate() {
        lines.push(format!("RECHARGES uav={u} landings={n}"));
    }
    lines.push(format!(
        "METRICS age_sum={:x} power_sum={:x} reward_sum={:x} energy_j={:x}",
        m.age_sum.to_bits(),
        m.power_sum.to_bits(),
        m.reward_sum.to_bits(),
        m.energy_j.to_bits()
    ));
    lines.push(format!(
        "HUMAN ergodic_age_milli={} ergodic_power_nw={} reward={} energy_per_update_j={}",
        fixed(m.ergodic_age(), 1000.0),
        fixed(m.ergodic_power_mw(), 1.0e6),
        fixed(m.reward_per_episode(), 1.0),
        fixed(m.energy_per_update_j(), 1.0)
    ));
    lines
}

/// Flies one mission on both sides and compares every line.
fn compare(policy: BaselineKind, slots: u32, seed: u64, lambda: u32) {
    if !tools_present() {
        return;
    }
    let elf = image();
    let dep = deployment();
    let append = format!(
        "policy={} slots={slots} seed={seed} lambda={lambda}",
        policy.name()
    );
    let (status, out) = qemu(elf, &append);
    let mcu: Vec<&str> = out.lines().collect();
    let tail = mcu[mcu.len().saturating_sub(4)..].join("\n");
    assert_eq!(
        status,
        Some(0),
        "image exit status ({append}); last lines:\n{tail}"
    );
    assert_eq!(mcu.last().copied(), Some("END ok"), "last lines:\n{tail}");

    let host = host_report(&dep, policy, slots, seed, lambda);
    let mcu_cmp: Vec<&str> = mcu
        .iter()
        .copied()
        .filter(|l| !l.starts_with("STACK ") && !l.starts_with("SIZES ") && !l.starts_with("END "))
        .collect();
    for (i, (h, m)) in host.iter().zip(mcu_cmp.iter()).enumerate() {
        assert_eq!(h, m, "line {i} differs ({append})");
    }
    assert_eq!(
        host.len(),
        mcu_cmp.len(),
        "number of report lines ({append})"
    );
    let decisions = host.iter().filter(|l| l.starts_with("D ")).count();
    assert!(
        decisions >= slots as usize,
        "a 2-UAV mission decides at least once a slot"
    );
    eprintln!(
        "{append}: {decisions} decisions and {} identical on host and MCU",
        host.iter()
            .find(|l| l.starts_with("FRAMES"))
            .map_or("", |l| l.as_str())
    );
}

#[test]
fn mcu_tour_mission_matches_host() {
    compare(BaselineKind::Tour, 2000, 1, 25);
}

#[test]
fn mcu_ga_mission_matches_host() {
    compare(BaselineKind::Ga, 1000, 7, 25);
}

#[test]
fn mcu_rejects_a_bad_command_line_with_status_1() {
    if !tools_present() {
        return;
    }
    let (status, out) = qemu(image(), "policy=dqn");
    assert_eq!(status, Some(1), "{out}");
    assert!(out.contains("ERROR arguments: unknown policy"), "{out}");
}

/// The `defmt` variant (feature `defmt`: binary frames over semihosting) decodes, with
/// `defmt-print`, to the same report as the text variant. Runs only where `defmt-print` is
/// installed (`cargo install defmt-print`); it is not part of `MCU_TESTS_REQUIRED`.
#[test]
fn mcu_defmt_variant_decodes_to_the_text_report() {
    if !tools_present() {
        return;
    }
    let has_decoder = Command::new("defmt-print")
        .arg("--version")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !has_decoder {
        eprintln!("skipped: defmt-print is not installed (cargo install defmt-print)");
        return;
    }
    let text_elf = image();
    let defmt_elf = match build_variant("defmt", &["defmt"]) {
        Ok(p) => p,
        Err(e) => panic!("{e}"),
    };
    let append = "policy=tour slots=300 seed=1 lambda=25";
    let (status, text) = qemu(text_elf, append);
    assert_eq!(status, Some(0), "{text}");
    let (status, frames) = qemu_bytes(&defmt_elf, append);
    assert_eq!(status, Some(0));
    let mut child = Command::new("defmt-print")
        .arg("-e")
        .arg(&defmt_elf)
        .args(["--log-format", "{s}"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start defmt-print");
    {
        use std::io::Write as _;
        let mut stdin = child.stdin.take().expect("piped stdin");
        stdin.write_all(&frames).expect("feed defmt-print");
    }
    let out = child.wait_with_output().expect("defmt-print");
    let decoded = String::from_utf8_lossy(&out.stdout);
    let strip = |s: &str| -> Vec<String> {
        s.lines()
            .map(str::trim_end)
            .filter(|l| !l.is_empty() && !l.starts_with("STACK ") && !l.starts_with("SIZES "))
            .map(String::from)
            .collect()
    };
    let (want, got) = (strip(&text), strip(&decoded));
    assert!(want.len() > 300, "text report too short");
    assert_eq!(
        want,
        got,
        "defmt report differs (defmt-print stderr: {})",
        String::from_utf8_lossy(&out.stderr)
    );
}

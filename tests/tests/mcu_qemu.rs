//! Host vs MCU: the Cortex-M4F image (`firmware-sim/mcu`, release, panic-never) flies the
//! same recharge mission under `qemu-system-arm -machine netduinoplus2` as the host
//! simulator (`firmware_sim::mission`, policy-core on x86-64), and so do the Cortex-M0
//! (`microbit`) and Cortex-M3 (`mps2-an385`) builds of the same crate with the (64,64) int8
//! fixture, each within a 128 KiB flash and 12 KiB RAM budget. All must agree exactly:
//! every decision `(slot, uav, action index)`, the FNV-1a digest, count and size of all
//! MAVLink frame bytes, the frame counts per kind, and the mission metrics to the bit.
//!
//! Policies: the baselines (`simulate_logged`), and the int8 Q-network of the model blob the
//! image embeds (`policy=dqn`; the default blob is the committed fixture
//! `host-trainer/tests/fixtures/fixture-h32.bin`, which the host reads from the same file
//! and flies with `QNetPolicy::from_blob`, as `simulate_model` does). A blob made for
//! another scenario is refused by the image with exit status 1.
//!
//! The `uart-link` image as UAV 0's flight controller on its USART1 (a Unix-socket serial line),
//! fed by `firmware_sim::plant`, flies the same mission as in process, decision for decision.
//!
//! Needs `qemu-system-arm`, `arm-none-eabi-size` and the `thumbv7em-none-eabihf`,
//! `thumbv7m-none-eabi` and `thumbv6m-none-eabi` targets (`scripts/test.sh` installs them). Without them the tests print a `SKIPPED:` line and pass, unless
//! `MCU_TESTS_REQUIRED=1`, which turns a missing tool into a failure (the defmt test also
//! needs `defmt-print`: `MCU_DEFMT_REQUIRED=1`). `scripts/test.sh` sets both and fails on any
//! `SKIPPED:` line.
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

use firmware_sim::baseline::{Baseline, BaselineKind};
use firmware_sim::fc::{self, FrameKind, FrameSink, MissionLog, MissionSummary};
use firmware_sim::mission::{mission_world, simulate_logged, simulate_model, MissionSpec};
use policy_core::blob::{Blob, BlobRepr, Fingerprint, LayerRecord, ModelKind};
use policy_core::nn::Network;
use policy_core::policy::QNetPolicy;
use policy_core::shield::Action;
use policy_core::wire::FrameRepr;
use policy_core::Deployment;

/// A core the image is built for, and the QEMU board that runs it.
#[derive(Debug)]
struct Core {
    target: &'static str,
    machine: &'static str,
    cpu: &'static str,
}

/// The flight image's core: STM32F405 (Cortex-M4F) on `netduinoplus2`.
const M4F: Core = Core {
    target: "thumbv7em-none-eabihf",
    machine: "netduinoplus2",
    cpu: "cortex-m4",
};
/// nRF51822 (Cortex-M0: no FPU, no DSP, no divide) on `microbit`.
const M0: Core = Core {
    target: "thumbv6m-none-eabi",
    machine: "microbit",
    cpu: "cortex-m0",
};
/// Cortex-M3 (no FPU, no DSP) on `mps2-an385`.
const M3: Core = Core {
    target: "thumbv7m-none-eabi",
    machine: "mps2-an385",
    cpu: "cortex-m3",
};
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

/// Lets a test that cannot run here pass with a `SKIPPED:` line, or fails it when `var=1`. The
/// line goes straight to stderr: libtest hides a passing test's `eprintln!`, and
/// `scripts/test.sh` fails on any `SKIPPED:` line it finds.
fn skip(test: &str, reason: &str, var: &str) {
    assert!(
        !std::env::var(var).is_ok_and(|v| v == "1"),
        "{test}: {var}=1 but {reason}"
    );
    use std::io::Write as _;
    let _ = writeln!(
        std::io::stderr().lock(),
        "SKIPPED: {test} because {reason}; set {var}=1 to require it"
    );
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
    for target in [M4F.target, M0.target, M3.target] {
        let libdir = Command::new(&rustc)
            .args(["--print", "target-libdir", "--target", target])
            .output();
        let installed = libdir.is_ok_and(|o| {
            o.status.success() && Path::new(String::from_utf8_lossy(&o.stdout).trim()).is_dir()
        });
        if !installed {
            return Some(format!(
                "the {target} target is not installed (rustup target add {target})"
            ));
        }
    }
    None
}

/// Whether the image can be built and run here; otherwise [`skip`]s `test` (a failure with
/// `MCU_TESTS_REQUIRED=1`).
fn tools_present(test: &str) -> bool {
    match missing_tools() {
        None => true,
        Some(why) => {
            skip(test, &why, "MCU_TESTS_REQUIRED");
            false
        }
    }
}

/// How to build an image variant: cargo features, whether the default ones (`baselines`)
/// stay on, and the model blob to embed (`None`: the committed fixture).
#[derive(Clone, Copy)]
struct Variant<'a> {
    core: &'a Core,
    features: &'a [&'a str],
    default_features: bool,
    blob: Option<&'a Path>,
}

impl Variant<'_> {
    /// The suite's image: default features, the fixture blob.
    const TEXT: Variant<'static> = Variant {
        core: &M4F,
        features: &[],
        default_features: true,
        blob: None,
    };
}

/// `cargo build --release` of the MCU crate, in its own folder (its `.cargo/config.toml`
/// sets the target) and into its own `target/`, with the environment that could change
/// the image (RUSTFLAGS, another scenario, another model blob) removed; `extra` features
/// are added to the variant's.
fn cargo_mcu(v: &Variant<'_>, extra: &[&str]) -> Result<(), String> {
    let dir = mcu_dir();
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let mut cmd = Command::new(cargo);
    cmd.current_dir(&dir)
        .args(["build", "--release", "--target", v.core.target])
        .env("CARGO_TARGET_DIR", dir.join("target"))
        .env_remove("RUSTFLAGS")
        .env_remove("CARGO_ENCODED_RUSTFLAGS")
        .env_remove("CARGO_BUILD_RUSTFLAGS")
        .env_remove("UAV_MCU_SCENARIO")
        .env_remove("MCU_MODEL_BLOB");
    if let Some(b) = v.blob {
        cmd.env("MCU_MODEL_BLOB", b);
    }
    if !v.default_features {
        cmd.arg("--no-default-features");
    }
    let features: Vec<&str> = v.features.iter().chain(extra).copied().collect();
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

fn elf(core: &Core) -> PathBuf {
    mcu_dir().join(format!("target/{}/release/uav-fc-mcu", core.target))
}

/// Builds the release image `v` and copies it to `uav-fc-mcu-<name>` beside the cargo
/// output, so the variants' tests can run at the same time. Builds are serialised (they
/// share the crate's target folder).
fn build_variant(name: &str, v: &Variant<'_>) -> Result<PathBuf, String> {
    static BUILD: Mutex<()> = Mutex::new(());
    let _guard = BUILD.lock().unwrap_or_else(|e| e.into_inner());
    match cargo_mcu(v, &[]) {
        Ok(()) => {
            let copy = elf(v.core).with_file_name(format!("uav-fc-mcu-{name}"));
            std::fs::copy(elf(v.core), &copy).map_err(|e| format!("copy the image: {e}"))?;
            Ok(copy)
        }
        Err(log) if log.contains("mcu_panic_is_reachable") => Err(panic_diagnosis(v)),
        Err(log) => Err(format!("building the MCU image ({name}) failed:\n{log}")),
    }
}

/// The panic-never release image with text reports, built once for all tests of this file.
fn image() -> &'static Path {
    static IMAGE: OnceLock<Result<PathBuf, String>> = OnceLock::new();
    match IMAGE.get_or_init(|| build_variant("text", &Variant::TEXT)) {
        Ok(p) => p,
        Err(e) => panic!("{e}"),
    }
}

/// Which calls keep a panic reachable: the image `v` rebuilt with the reporting handler,
/// and the branches to panic functions listed by `tools/mcu-panic-sites.py`.
fn panic_diagnosis(v: &Variant<'_>) -> String {
    let mut msg = String::from(
        "the panic-never release image does not link: a panic is reachable \
         (undefined symbol mcu_panic_is_reachable)\n",
    );
    if let Err(log) = cargo_mcu(v, &["panic-report"]) {
        let _ = write!(msg, "(the panic-report build failed too:\n{log})");
        return msg;
    }
    let sites = Command::new("python3")
        .arg(repo().join("tools/mcu-panic-sites.py"))
        .arg(elf(v.core))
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
fn qemu(core: &Core, elf: &Path, append: &str) -> (Option<i32>, String) {
    let (status, out) = qemu_bytes(core, elf, append);
    (status, String::from_utf8_lossy(&out).into_owned())
}

/// [`qemu`] with stdout as bytes (the defmt variant writes binary frames).
fn qemu_bytes(core: &Core, elf: &Path, append: &str) -> (Option<i32>, Vec<u8>) {
    let mut child = Command::new("qemu-system-arm")
        .args(["-machine", core.machine, "-cpu", core.cpu])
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

/// What a mission flies: a baseline, or the Q-network of a model blob (`policy=dqn`).
#[derive(Clone, Copy)]
enum Fly<'a> {
    Baseline(BaselineKind),
    Dqn(&'a [u8]),
}

impl Fly<'_> {
    fn name(&self) -> &'static str {
        match self {
            Fly::Baseline(kind) => kind.name(),
            Fly::Dqn(_) => "dqn",
        }
    }
}

/// The committed model blob the image embeds by default (int8, hidden 32,32, trained on
/// the image's scenario).
fn fixture_blob() -> Vec<u8> {
    let path = repo().join("host-trainer/tests/fixtures/fixture-h32.bin");
    std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The `MODEL` and `LAYER` lines the image prints for `bytes`.
fn model_lines(bytes: &[u8]) -> Vec<String> {
    let blob = Blob::parse(bytes).expect("model blob parses");
    let net = blob.network();
    let dims: Vec<(usize, usize)> = (0..net.n_layers())
        .filter_map(|i| net.layer_dims(i))
        .collect();
    let crc = u32::from_le_bytes(bytes[bytes.len() - 4..].try_into().unwrap());
    let kind = blob.kind().name();
    let macs: usize = dims.iter().map(|(i, o)| i * o).sum();
    let mut lines = vec![format!(
        "MODEL kind={kind} bytes={} crc={crc:x} layers={} macs={macs}",
        bytes.len(),
        dims.len()
    )];
    for (i, (n_in, n_out)) in dims.iter().enumerate() {
        lines.push(format!("LAYER {i} in={n_in} out={n_out}"));
    }
    lines
}

fn new_digest() -> FrameDigest {
    FrameDigest {
        hash: Fnv::new(),
        count: 0,
        bytes: 0,
    }
}

/// The report lines the image must print for this mission, computed on the host: a
/// baseline through `firmware_sim::mission::simulate_logged`; the Q-network as
/// `firmware_sim::mission::simulate_model` flies it (world of `mission_world`, policy
/// `Baseline::Qnet(QNetPolicy::from_blob(..))`, `fc::start_mission` with the episode seed,
/// the flight-controller loop), here with a decision log, and checked against
/// `simulate_model` itself (frames and metrics).
fn host_report(
    dep: &Deployment,
    policy: Fly<'_>,
    slots: u32,
    seed: u64,
    lambda: u32,
) -> Vec<String> {
    let spec = MissionSpec {
        policy: BaselineKind::Tour,
        mission_slots: slots,
        lambda: lambda as f32,
        seed,
        episode: 0,
        starts: policy_core::Starts::Depots,
    };
    let mut frames = new_digest();
    let mut trace = Trace {
        hash: Fnv::new(),
        count: 0,
        clusters: usize::from(dep.config.clusters),
        lines: Vec::new(),
    };

    let uavs = usize::from(dep.config.uavs);
    let mut lines = vec![format!(
        "MISSION policy={} slots={slots} seed={seed} lambda={lambda} scenario={:x} uavs={uavs} clusters={}",
        policy.name(),
        dep.scenario_hash(),
        dep.config.clusters
    )];
    let mut footer = Vec::new();
    let summary: MissionSummary = match policy {
        Fly::Baseline(kind) => {
            let spec = MissionSpec {
                policy: kind,
                ..spec
            };
            simulate_logged(dep, &spec, &mut frames, &mut trace).expect("host mission")
        }
        Fly::Dqn(bytes) => {
            lines.extend(model_lines(bytes));
            // `Baseline::Qnet` borrows its blob for 'static, as from flash.
            let blob: &'static [u8] = Box::leak(bytes.to_vec().into_boxed_slice());
            let qnet = QNetPolicy::from_blob(blob, dep).expect("the blob fits the deployment");
            let mut policy = Baseline::Qnet(qnet);
            let mut world = mission_world(dep, &spec).expect("mission world");
            fc::start_mission(&mut world, &mut policy, spec.episode_seed());
            let summary = fc::run_mission_logged(&mut world, &mut policy, &mut frames, &mut trace);
            let Baseline::Qnet(qnet) = &policy else {
                unreachable!("the policy is the Q-network")
            };
            footer.push(format!("QNET failures={}", qnet.failures));
            // The simulator's own entry point flies the same mission.
            let mut sim_frames = new_digest();
            let sim = simulate_model(dep, &spec, blob, &mut sim_frames).expect("simulate_model");
            assert_eq!(
                (sim_frames.hash.0, sim_frames.count, sim_frames.bytes),
                (frames.hash.0, frames.count, frames.bytes),
                "simulate_model's frames"
            );
            assert_eq!(sim, summary, "simulate_model's summary");
            summary
        }
    };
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
    lines.append(&mut footer);
    lines
}

/// Flies one mission on both sides and compares every line.
fn compare(test: &str, policy: Fly<'_>, slots: u32, seed: u64, lambda: u32) {
    if !tools_present(test) {
        return;
    }
    compare_on(&M4F, image(), policy, slots, seed, lambda);
}

/// [`compare`] on the image `elf`.
fn compare_on(core: &Core, elf: &Path, policy: Fly<'_>, slots: u32, seed: u64, lambda: u32) {
    let dep = deployment();
    let append = format!(
        "policy={} slots={slots} seed={seed} lambda={lambda}",
        policy.name()
    );
    let (status, out) = qemu(core, elf, &append);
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
    compare(
        "mcu_tour_mission_matches_host",
        Fly::Baseline(BaselineKind::Tour),
        2000,
        1,
        25,
    );
}

#[test]
fn mcu_ga_mission_matches_host() {
    compare(
        "mcu_ga_mission_matches_host",
        Fly::Baseline(BaselineKind::Ga),
        1000,
        7,
        25,
    );
}

/// The int8 Q-network (`QNetPolicy` over the embedded fixture blob) decides and frames
/// exactly as on the host, which reads the same file.
#[test]
fn mcu_int8_qnet_mission_matches_host() {
    let blob = fixture_blob();
    let mcu_scenario = std::fs::read(mcu_dir().join("scenarios/paper-seed1.json")).unwrap();
    let blob_scenario =
        std::fs::read(repo().join("host-trainer/tests/fixtures/paper-seed1.json")).unwrap();
    assert!(
        mcu_scenario == blob_scenario,
        "the image's scenario must be the one the fixture blob was trained on"
    );
    compare(
        "mcu_int8_qnet_mission_matches_host",
        Fly::Dqn(&blob),
        2000,
        1,
        25,
    );
    compare(
        "mcu_int8_qnet_mission_matches_host",
        Fly::Dqn(&blob),
        500,
        9,
        40,
    );
}

/// The 16x8 Q-network (int8 weights, 16-bit activations: the `SXTB16` + `PKHBT`/`PKHTB` +
/// `SMLAD` kernel) decides and frames exactly as on the host: an image embedding the committed
/// 16x8 fixture.
#[test]
fn mcu_16x8_qnet_mission_matches_host() {
    let test = "mcu_16x8_qnet_mission_matches_host";
    if !tools_present(test) {
        return;
    }
    let path = repo().join("host-trainer/tests/fixtures/fixture-h32-16x8.bin");
    let blob = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(matches!(
        Blob::parse(&blob).map(|b| b.kind()),
        Ok(ModelKind::Int16x8)
    ));
    let variant = Variant {
        blob: Some(&path),
        ..Variant::TEXT
    };
    let elf = build_variant("16x8", &variant).unwrap_or_else(|e| panic!("{e}"));
    compare_on(&M4F, &elf, Fly::Dqn(&blob), 2000, 1, 25);
    compare_on(&M4F, &elf, Fly::Dqn(&blob), 500, 9, 40);
}

/// Flash (`.text + .data`) and static RAM (`.data + .bss`) of an image, from
/// `arm-none-eabi-size` (Berkeley format).
fn image_sizes(elf: &Path) -> (u64, u64) {
    let out = Command::new("arm-none-eabi-size")
        .arg(elf)
        .output()
        .expect("run arm-none-eabi-size (apt-get install binutils-arm-none-eabi)");
    assert!(out.status.success(), "arm-none-eabi-size {}", elf.display());
    let text = String::from_utf8_lossy(&out.stdout);
    let row: Vec<u64> = text
        .lines()
        .nth(1)
        .expect("a size row")
        .split_whitespace()
        .take(3)
        .map(|v| v.parse().expect("a number"))
        .collect();
    (row[0] + row[1], row[1] + row[2])
}

/// The painted-stack high-water mark of a run's report (`STACK used=N ...`).
fn stack_used(report: &str) -> u64 {
    report
        .lines()
        .find_map(|l| l.strip_prefix("STACK used="))
        .and_then(|rest| rest.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .expect("a STACK line")
}

/// A small core's image with the (64,64) int8 fixture (`fixture-h64.bin`) flies the
/// 2000-slot mission with the Q-network and with Tour exactly as the host does, and fits the
/// part: `flash` and `ram` bytes at most (RAM = static data + the stack high-water mark).
fn small_core_flies_h64(test: &str, core: &Core, flash: u64, ram: u64) {
    if !tools_present(test) {
        return;
    }
    let path = repo().join("host-trainer/tests/fixtures/fixture-h64.bin");
    let blob = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let variant = Variant {
        core,
        blob: Some(&path),
        ..Variant::TEXT
    };
    let name = format!("h64-{}", core.target);
    let elf = build_variant(&name, &variant).unwrap_or_else(|e| panic!("{e}"));
    compare_on(core, &elf, Fly::Dqn(&blob), 2000, 1, 25);
    compare_on(core, &elf, Fly::Baseline(BaselineKind::Tour), 2000, 1, 25);
    compare_on(core, &elf, Fly::Dqn(&blob), 300, 5, 60);
    let (flash_used, static_ram) = image_sizes(&elf);
    let mut deepest = 0;
    for policy in ["dqn", "tour", "ga"] {
        let (status, out) = qemu(core, &elf, &format!("policy={policy} slots=300 trace=0"));
        assert_eq!(status, Some(0), "{policy}: {out}");
        deepest = deepest.max(stack_used(&out));
    }
    eprintln!(
        "{}: flash {flash_used} B (<= {flash}), RAM {} B = {static_ram} static + {deepest} stack (<= {ram})",
        core.machine,
        static_ram + deepest
    );
    assert!(
        flash_used <= flash,
        "{}: flash {flash_used} B over {flash}",
        core.machine
    );
    assert!(
        static_ram + deepest <= ram,
        "{}: RAM {} B over {ram}",
        core.machine,
        static_ram + deepest
    );
}

/// micro:bit (nRF51822, Cortex-M0): the part budget, 128 KiB flash and 12 KiB RAM
/// including the stack, of its 256 KiB and 16 KiB.
#[test]
fn mcu_m0_microbit_h64_int8_and_tour_match_host() {
    small_core_flies_h64(
        "mcu_m0_microbit_h64_int8_and_tour_match_host",
        &M0,
        128 * 1024,
        12 * 1024,
    );
}

/// MPS2 AN385 (Cortex-M3), with the same part budget as the micro:bit.
#[test]
fn mcu_m3_an385_h64_int8_and_tour_match_host() {
    small_core_flies_h64(
        "mcu_m3_an385_h64_int8_and_tour_match_host",
        &M3,
        128 * 1024,
        12 * 1024,
    );
}

#[test]
fn mcu_rejects_a_bad_command_line_with_status_1() {
    if !tools_present("mcu_rejects_a_bad_command_line_with_status_1") {
        return;
    }
    let (status, out) = qemu(&M4F, image(), "policy=sac");
    assert_eq!(status, Some(1), "{out}");
    assert!(out.contains("ERROR arguments: unknown policy"), "{out}");
}

/// The fixture blob re-emitted (valid layout and CRC) with the fingerprint of another
/// scenario: `Blob::parse` accepts it, the fingerprint check refuses it.
fn blob_for_another_scenario(dep: &Deployment) -> Vec<u8> {
    let bytes = fixture_blob();
    let blob = Blob::parse(&bytes).unwrap();
    let Network::Int8(net) = blob.network() else {
        panic!("the fixture is int8")
    };
    let layers: Vec<LayerRecord<'_>> = net
        .layers()
        .iter()
        .map(|l| LayerRecord {
            in_dim: l.in_dim() as u16,
            out_dim: l.out_dim() as u16,
            weights: l.weights(),
            bias: l.bias(),
            multiplier: l.multiplier(),
            shift: l.shift(),
        })
        .collect();
    let fingerprint = Fingerprint {
        preset_hash: blob.fingerprint().preset_hash ^ 1,
        ..*blob.fingerprint()
    };
    let repr = BlobRepr {
        fingerprint,
        kind: ModelKind::Int8,
        input_steps: net.input_steps(),
        output_scale: net.output_scale(),
        layers: &layers,
    };
    let mut out = vec![0u8; repr.buffer_len().unwrap()];
    let n = repr.emit(&mut out).unwrap();
    out.truncate(n);
    let parsed = Blob::parse(&out).expect("valid blob");
    assert!(parsed.check_fingerprint(&dep.fingerprint()).is_err());
    assert!(QNetPolicy::from_blob(&out, dep).is_err());
    out
}

/// An image built with a blob for another scenario refuses it at start: exit status 1 and
/// the reason. The variant is the flight image without the baselines
/// (`--no-default-features`), so that build is checked too: it links panic-never, and
/// knows no baseline.
#[test]
fn mcu_refuses_a_blob_for_another_scenario_with_status_1() {
    if !tools_present("mcu_refuses_a_blob_for_another_scenario_with_status_1") {
        return;
    }
    let dep = deployment();
    let blob = blob_for_another_scenario(&dep);
    let path = mcu_dir().join("target/blob-other-scenario.bin");
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(&path, &blob).unwrap();
    let variant = Variant {
        core: &M4F,
        features: &[],
        default_features: false,
        blob: Some(&path),
    };
    let elf = match build_variant("dqn-only-other-blob", &variant) {
        Ok(p) => p,
        Err(e) => panic!("{e}"),
    };
    for append in ["policy=dqn slots=10", "slots=10"] {
        let (status, out) = qemu(&M4F, &elf, append);
        assert_eq!(status, Some(1), "{append}: {out}");
        assert!(
            out.contains("ERROR model: blob was trained for another scenario"),
            "{append}: {out}"
        );
        assert!(!out.contains("END ok"), "{out}");
    }
    let (status, out) = qemu(&M4F, &elf, "policy=tour slots=10");
    assert_eq!(status, Some(1), "{out}");
    assert!(
        out.contains("ERROR arguments: unknown policy (this image flies dqn only)"),
        "{out}"
    );
}

/// The `defmt` variant (feature `defmt`: binary frames over semihosting) decodes, with
/// `defmt-print`, to the same report as the text variant. Needs `defmt-print`
/// (`cargo install --locked defmt-print`); `MCU_DEFMT_REQUIRED=1` turns its absence into a
/// failure.
#[test]
fn mcu_defmt_variant_decodes_to_the_text_report() {
    if !tools_present("mcu_defmt_variant_decodes_to_the_text_report") {
        return;
    }
    let has_decoder = Command::new("defmt-print")
        .arg("--version")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !has_decoder {
        skip(
            "mcu_defmt_variant_decodes_to_the_text_report",
            "defmt-print is not installed (cargo install --locked defmt-print)",
            "MCU_DEFMT_REQUIRED",
        );
        return;
    }
    let text_elf = image();
    let defmt = Variant {
        features: &["defmt"],
        ..Variant::TEXT
    };
    let defmt_elf = match build_variant("defmt", &defmt) {
        Ok(p) => p,
        Err(e) => panic!("{e}"),
    };
    let append = "policy=tour slots=300 seed=1 lambda=25";
    let (status, text) = qemu(&M4F, text_elf, append);
    assert_eq!(status, Some(0), "{text}");
    let (status, frames) = qemu_bytes(&M4F, &defmt_elf, append);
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

/// The image as UAV 0's flight controller behind its USART1, under QEMU, on a Unix socket
/// (`-serial unix:..`): the plant (`firmware_sim::plant`) sends it the telemetry of each turn
/// and applies the answer it reads back; UAV 1's controller runs in process.
struct QemuUart {
    child: std::process::Child,
    stream: std::os::unix::net::UnixStream,
    decoder: policy_core::wire::Decoder,
    tau_ms: u32,
}

impl Drop for QemuUart {
    /// The image serves turns until it is switched off: SIGTERM, so that QEMU shuts down
    /// cleanly (a TCG plugin writes its counts then), SIGKILL if it has not after 10 s.
    fn drop(&mut self) {
        let _ = Command::new("kill")
            .arg(self.child.id().to_string())
            .status();
        let start = Instant::now();
        while start.elapsed() < Duration::from_secs(10) {
            if let Ok(Some(_)) = self.child.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl QemuUart {
    /// Starts `elf` with `append`, connects to its serial line and waits for its HEARTBEAT;
    /// with the reader of its semihosting output (ends when QEMU is stopped).
    fn start(
        elf: &Path,
        append: &str,
        tau_ms: u32,
        socket: &Path,
    ) -> (QemuUart, std::thread::JoinHandle<Vec<u8>>) {
        let _ = std::fs::remove_file(socket);
        let mut child = Command::new("qemu-system-arm")
            .args(["-machine", M4F.machine, "-cpu", M4F.cpu])
            .args(["-display", "none", "-monitor", "none"])
            .arg("-serial")
            .arg(format!("unix:{},server=on,wait=on", socket.display()))
            .args(["-semihosting-config", "enable=on,target=native"])
            .arg("-kernel")
            .arg(elf)
            .args(["-append", append])
            // Extra QEMU arguments, e.g. the instruction-count plugin (docs/RESULTS.md).
            .args(
                std::env::var("MCU_UART_QEMU_ARGS")
                    .unwrap_or_default()
                    .split_whitespace(),
            )
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("start qemu-system-arm");
        let mut out = child.stdout.take().expect("piped stdout");
        let stdout = std::thread::spawn(move || {
            let mut s = Vec::new();
            let _ = out.read_to_end(&mut s);
            s
        });
        let start = Instant::now();
        let stream = loop {
            match std::os::unix::net::UnixStream::connect(socket) {
                Ok(s) => break s,
                Err(_) if start.elapsed() < QEMU_TIMEOUT => {
                    std::thread::sleep(Duration::from_millis(20))
                }
                Err(e) => panic!("cannot connect to the image's serial line: {e}"),
            }
        };
        stream
            .set_read_timeout(Some(Duration::from_secs(20)))
            .expect("read timeout");
        let mut q = QemuUart {
            child,
            stream,
            decoder: policy_core::wire::Decoder::new(),
            tau_ms,
        };
        let hello = q.read_until(|m| matches!(m, policy_core::wire::Message::Heartbeat(_)));
        assert!(
            !hello.is_empty(),
            "the image sent no HEARTBEAT on its serial line"
        );
        (q, stdout)
    }

    /// Reads the line until a frame `stop` accepts; the bytes read (empty on a timeout).
    fn read_until(&mut self, stop: impl Fn(&policy_core::wire::Message) -> bool) -> Vec<u8> {
        use std::io::Read;
        let mut got = Vec::new();
        let mut buf = [0u8; 256];
        loop {
            let n = match self.stream.read(&mut buf) {
                Ok(0) | Err(_) => return Vec::new(),
                Ok(n) => n,
            };
            got.extend_from_slice(&buf[..n]);
            let done = self
                .decoder
                .decode(&buf[..n])
                .flatten()
                .any(|f| stop(&f.msg));
            if done {
                return got;
            }
        }
    }
}

impl firmware_sim::plant::ExternalController for QemuUart {
    fn exchange(&mut self, bytes: &[u8], turn_slot: Option<u32>) -> Vec<u8> {
        use std::io::Write;
        self.stream
            .write_all(bytes)
            .expect("write to the serial line");
        let Some(t) = turn_slot else {
            return Vec::new();
        };
        let want = t.wrapping_mul(self.tau_ms);
        self.read_until(|m| {
            matches!(m, policy_core::wire::Message::SetPositionTargetLocalNed(sp) if sp.time_boot_ms == want)
        })
    }
}

/// Records every applied action.
#[derive(Default)]
struct Stream {
    actions: Vec<(u32, usize, Action, [u8; 2])>,
}

impl MissionLog for Stream {
    fn action(&mut self, slot: u32, u: usize, action: Action, cell: [u8; 2]) {
        self.actions.push((slot, u, action, cell));
    }
}

#[test]
fn mcu_as_uav0_flight_controller_over_its_uart_matches_in_process() {
    let test = "mcu_as_uav0_flight_controller_over_its_uart_matches_in_process";
    if !tools_present(test) {
        return;
    }
    let v = Variant {
        core: &M4F,
        features: &["uart-link"],
        default_features: true,
        blob: None,
    };
    let elf = build_variant("uart", &v).unwrap_or_else(|e| panic!("{e}"));
    let dep = deployment();
    let blob: &'static [u8] = Box::leak(fixture_blob().into_boxed_slice());
    let tau_ms = {
        let c = &dep.config;
        (c.cell_m / c.physics.speed_mps * 1000.0 + 0.5) as u32
    };
    for (name, policy, blob) in [("tour", "tour", None), ("int8", "dqn", Some(blob))] {
        let slots = 300;
        let spec = MissionSpec {
            policy: BaselineKind::Tour,
            mission_slots: slots,
            lambda: 25.0,
            seed: 5,
            episode: 1,
            starts: policy_core::Starts::Random,
        };
        let opts = firmware_sim::mission::FlightOptions::default();
        let mut here = Vec::new();
        let mut log_here = Stream::default();
        let mut p = firmware_sim::mission::mission_policy(&dep, &spec, blob).expect("policy");
        let a = firmware_sim::mission::fly_with(
            &dep,
            &spec,
            &mut p,
            &opts,
            &mut |b: &[u8]| here.extend_from_slice(b),
            &mut log_here,
        )
        .expect("in-process mission");
        let socket =
            std::env::temp_dir().join(format!("uav-fc-uart-{}-{name}.sock", std::process::id()));
        let append = format!("link=uart uav=0 policy={policy} slots={slots} lambda=25 seed=5");
        let (mcu, stdout) = QemuUart::start(&elf, &append, tau_ms, &socket);
        let t0 = Instant::now();
        let mut there = Stream::default();
        let mut sink = Vec::new();
        let b = firmware_sim::plant::simulate_split_with(
            &dep,
            &spec,
            blob,
            &opts,
            &firmware_sim::plant::SplitOptions::default(),
            vec![(
                0,
                Box::new(mcu) as Box<dyn firmware_sim::plant::ExternalController>,
            )],
            &mut |b: &[u8]| sink.extend_from_slice(b),
            &mut there,
        )
        .expect("split mission");
        let wall = t0.elapsed();
        let first = log_here
            .actions
            .iter()
            .zip(&there.actions)
            .position(|(a, b)| a != b);
        assert!(
            first.is_none() && log_here.actions.len() == there.actions.len(),
            "{name}: decisions differ first at {first:?} of {} and {}: {:?} against {:?}; plant {:?}",
            log_here.actions.len(),
            there.actions.len(),
            first.map(|i| log_here.actions[i]),
            first.map(|i| there.actions[i]),
            b.plant
        );
        assert!(here == sink, "{name}: frames");
        assert_eq!(
            b.plant.missing + b.plant.refused_moves + b.plant.refused_grants,
            0,
            "{name}"
        );
        assert_eq!(b.plant_overrides, 0, "{name}");
        assert_eq!(a.metrics, b.summary.metrics, "{name}: metrics");
        assert_eq!(a.frames, b.summary.frames, "{name}: frame counts");
        let out = String::from_utf8_lossy(&stdout.join().unwrap_or_default()).into_owned();
        assert!(out.contains("LINK uart uav=0"), "{name}: {out}");
        eprintln!(
            "{name}: {} decisions, {} of them by the image over its UART, identical to the in-process mission ({wall:?})",
            there.actions.len(),
            there.actions.iter().filter(|(_, u, _, _)| *u == 0).count()
        );
        let _ = std::fs::remove_file(&socket);
    }
}

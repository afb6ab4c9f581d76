//! The frame-file reader (`firmware-sim replay`) on damaged and endless input: random byte
//! flips, insertions and truncations of a real mission's frames decode to a named count of
//! errors, never a panic; reading them in chunks of any size gives what reading them whole
//! gives (the reader streams); `/dev/zero` is refused at the cap without holding it.

use std::io::Read;
use std::process::Command;
use std::sync::OnceLock;

use firmware_sim::replay::{self, Replay};
use proptest::prelude::*;

/// The frames of a 300-slot Tour mission on the fixture scenario, by `firmware-sim run`.
fn frames() -> &'static [u8] {
    static BYTES: OnceLock<Vec<u8>> = OnceLock::new();
    BYTES.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("fs-frames-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let out = dir.join("frames.bin");
        let scenario = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../host-trainer/tests/fixtures/paper-seed1.json");
        let o = Command::new(env!("CARGO_BIN_EXE_firmware-sim"))
            .args(["run", "--mission-slots", "300", "--scenario"])
            .arg(&scenario)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let b = std::fs::read(&out).unwrap();
        let _ = std::fs::remove_dir_all(&dir);
        b
    })
}

/// A reader that hands out the input in chunks of the given sizes, in turn.
struct Chunked<'a> {
    data: &'a [u8],
    sizes: Vec<usize>,
    turn: usize,
}

impl Read for Chunked<'_> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let want = self.sizes[self.turn % self.sizes.len()].max(1);
        self.turn += 1;
        let n = want.min(buf.len()).min(self.data.len());
        buf[..n].copy_from_slice(&self.data[..n]);
        self.data = &self.data[n..];
        Ok(n)
    }
}

fn same(a: &Replay, b: &Replay) -> bool {
    replay::summary_text(a, None) == replay::summary_text(b, None)
        && a.decode_errors == b.decode_errors
        && a.skipped_bytes == b.skipped_bytes
        && a.trailing_bytes == b.trailing_bytes
        && a.first_errors == b.first_errors
}

#[test]
fn whole_and_streamed_reads_agree_on_a_clean_file() {
    let b = frames();
    let whole = Replay::decode(b);
    assert_eq!(whole.decode_errors, 0);
    assert!(whole.frames.total() > 300, "{:?}", whole.frames);
    let mut seen = 0usize;
    let streamed = Replay::decode_reader(b, u64::MAX, |_| seen += 1).unwrap();
    assert!(same(&whole, &streamed));
    assert_eq!(seen as u64, u64::from(whole.frames.total()));
}

#[test]
fn endless_input_is_refused_at_the_cap() {
    let zero = std::fs::File::open("/dev/zero").unwrap();
    let err = Replay::decode_reader(zero, 8 << 20, |_| {}).unwrap_err();
    assert!(err.to_string().contains("more than"), "{err}");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn damaged_frames_decode_to_counted_errors(
        kind in 0u8..3,
        at in 0usize..1 << 20,
        noise in proptest::collection::vec(any::<u8>(), 0..256),
        sizes in proptest::collection::vec(1usize..5000, 1..8),
    ) {
        let b = frames();
        let at = at % b.len();
        let damaged: Vec<u8> = match kind {
            0 => b[..at].to_vec(),
            1 => {
                let mut v = b.to_vec();
                for (i, x) in noise.iter().enumerate() {
                    if let Some(c) = v.get_mut(at + i * 7) {
                        *c ^= x | 1;
                    }
                }
                v
            }
            _ => {
                let mut v = b[..at].to_vec();
                v.extend_from_slice(&noise);
                v.extend_from_slice(&b[at..]);
                v
            }
        };
        let whole = Replay::decode(&damaged);
        let chunked = Chunked { data: &damaged, sizes, turn: 0 };
        let streamed = Replay::decode_reader(chunked, u64::MAX, |_| {}).unwrap();
        prop_assert!(same(&whole, &streamed));
        // Every byte is accounted for at most once: in a decoded frame, skipped, or the tail.
        prop_assert!(
            whole.frames.bytes + u64::from(whole.skipped_bytes) + whole.trailing_bytes as u64
                <= damaged.len() as u64
        );
    }
}

/// `run --out F` leaves no temporary when interrupted (Ctrl-C: exit 130, no F, no .F.tmp*),
/// and removes the temporaries of runs that were killed outright (their PID is gone).
#[test]
fn interrupted_and_killed_runs_leave_no_temporary() {
    let dir = std::env::temp_dir().join(format!("fs-tmp-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("frames.bin");
    // A temporary of a dead process: above any pid_max, so never a live PID.
    let stale = dir.join(".frames.bin.tmp4194305");
    std::fs::write(&stale, b"left by a killed run").unwrap();
    let scenario = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../host-trainer/tests/fixtures/paper-seed1.json");
    let child = Command::new(env!("CARGO_BIN_EXE_firmware-sim"))
        .args(["run", "--mission-slots", "100000000", "--scenario"])
        .arg(&scenario)
        .arg("--out")
        .arg(&out)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let tmp = dir.join(format!(".frames.bin.tmp{}", child.id()));
    let t = std::time::Instant::now();
    while !tmp.is_file() {
        assert!(
            t.elapsed().as_secs() < 30,
            "the run never opened {}",
            tmp.display()
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    assert!(
        !stale.exists(),
        "the stale temporary of a dead run was not removed"
    );
    std::thread::sleep(std::time::Duration::from_millis(200));
    let k = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(k.success());
    let o = child.wait_with_output().unwrap();
    assert_eq!(
        o.status.code(),
        Some(130),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(String::from_utf8_lossy(&o.stderr).contains("no frame file written"));
    let left: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .flatten()
        .map(|e| e.file_name())
        .collect();
    assert!(left.is_empty(), "left behind: {left:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The frames name their scenario (HEARTBEAT `custom_mode`): checked against their own
/// scenario they are consistent on that count; against another one of the same sizes
/// (another device layout) replay says which scenario they were flown in.
#[test]
fn frames_of_another_scenario_are_named() {
    use host_trainer::scenario::{configure, generate, Overrides};
    let own = host_common::scenario::ScenarioFile::load(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../host-trainer/tests/fixtures/paper-seed1.json"),
    )
    .unwrap();
    let r = Replay::decode(frames());
    let hashes: Vec<u32> = r
        .uavs
        .values()
        .flat_map(|t| t.scenario_hashes.clone())
        .collect();
    assert!(
        !hashes.is_empty() && hashes.iter().all(|&h| h == own.scenario_hash),
        "{hashes:x?}"
    );
    let ok = replay::check(&r, &own.deployment, false);
    assert!(
        !ok.problems.iter().any(|p| p.contains("flown in scenario")),
        "{:?}",
        ok.problems
    );
    let cfg = configure("paper", &Overrides::default()).unwrap();
    let other = generate(cfg, "paper", 2, 2).unwrap();
    assert_ne!(other.scenario_hash, own.scenario_hash);
    let bad = replay::check(&r, &other.deployment, false);
    let want = format!(
        "flown in scenario {:08x} (HEARTBEAT custom_mode), not {:08x}",
        own.scenario_hash, other.scenario_hash
    );
    assert!(
        bad.problems.iter().any(|p| p.contains(&want)),
        "{:?}",
        bad.problems
    );
}

//! Split against in-process missions: wall time of a 2000-slot mission of 2 UAVs, the flight
//! controllers behind the MAVLink link or in the loop, for Tour and the int8 network.
//!
//! `cargo bench -p firmware-sim --bench split` (a bench binary, not a timed test). Each
//! configuration flies the same missions (test episodes 0..N of seed 1, random starts) and
//! hands the frames to a sink that keeps only their byte count, as a frame file would cost.
//! Prints the median wall time per mission and the split / in-process ratio, then per turn
//! (one UAV's decision) the in-process time and what the split adds to it (the 2x target
//! leaves the in-process time for it).
//!
//! Then the same missions as a user runs them: the `firmware-sim run` command, with and
//! without `--split`, writing its frames to a file (`--out`), start-up and scenario loading
//! included. The two runs of each mission alternate, so that both see the machine alike.

use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use firmware_sim::mission::{self, FlightOptions, MissionSpec};
use firmware_sim::plant::{self, SplitOptions};
use firmware_sim::BaselineKind;
use host_trainer::scenario::ScenarioFile;
use policy_core::Starts;

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../host-trainer/tests/fixtures")
        .join(name)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let file = ScenarioFile::load(&fixture("paper-seed1.json")).expect("fixture scenario");
    let dep = &file.deployment;
    let blob: &'static [u8] = Box::leak(
        std::fs::read(fixture("fixture-h32.bin"))
            .expect("fixture blob")
            .into_boxed_slice(),
    );
    let opts = FlightOptions::default();
    let missions = 15u64;
    println!("2000-slot missions of 2 UAVs (paper-seed1), median of {missions} missions");
    // `cargo bench --bench split -- tour` (or `int8`) runs one configuration only.
    let only: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with('-'))
        .collect();
    for (name, blob) in [("tour", None), ("int8 h32", Some(blob))] {
        if !only.is_empty() && !only.iter().any(|o| name.starts_with(o.as_str())) {
            continue;
        }
        let (mut here, mut there) = (Vec::new(), Vec::new());
        // Per turn (one UAV's decision): what the wire adds to it, against what 2x allows.
        let mut added_per_turn = Vec::new();
        let mut here_per_turn = Vec::new();
        for episode in 0..missions {
            let spec = MissionSpec {
                policy: BaselineKind::Tour,
                mission_slots: 2000,
                lambda: 25.0,
                seed: 1,
                episode,
                starts: Starts::Random,
            };
            let mut bytes = 0usize;
            let t = Instant::now();
            let a =
                mission::simulate_with(dep, &spec, blob, &opts, &mut |b: &[u8]| bytes += b.len())
                    .expect("mission");
            let h = t.elapsed().as_secs_f64();
            let t = Instant::now();
            let b = plant::simulate_split(
                dep,
                &spec,
                blob,
                &opts,
                &SplitOptions::default(),
                &mut |b: &[u8]| bytes += b.len(),
            )
            .expect("split mission");
            let s = t.elapsed().as_secs_f64();
            let turns = f64::from(b.plant.turns.max(1));
            here.push(h);
            there.push(s);
            here_per_turn.push(h / turns);
            added_per_turn.push((s - h) / turns);
            assert_eq!(
                a.metrics, b.summary.metrics,
                "the split mission is the same mission"
            );
            black_box(bytes);
        }
        let (h, s) = (median(here), median(there));
        println!(
            "  {name:<9} in process {:>7.2} ms   split {:>7.2} ms   ratio {:.2}",
            h * 1e3,
            s * 1e3,
            s / h
        );
        // At most 2x leaves the wire the in-process time of a turn.
        println!(
            "  {:<9} per turn: in process {:.2} us, the split adds {:.2} us",
            "",
            median(here_per_turn) * 1e6,
            median(added_per_turn) * 1e6,
        );
    }
    // The command as a user runs it.
    let dir = std::env::temp_dir().join(format!("split-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temporary folder");
    let blob_path = fixture("fixture-h32.bin");
    for (name, model) in [("tour", None), ("int8 h32", Some(blob_path.as_path()))] {
        if !only.is_empty() && !only.iter().any(|o| name.starts_with(o.as_str())) {
            continue;
        }
        let (mut here, mut there) = (Vec::new(), Vec::new());
        for episode in 0..missions {
            here.push(run_command(&dir, episode, model, false));
            there.push(run_command(&dir, episode, model, true));
        }
        let (h, s) = (median(here), median(there));
        println!(
            "  {name:<9} `firmware-sim run`: in process {:>6.2} ms   --split {:>6.2} ms   ratio {:.2}",
            h * 1e3,
            s * 1e3,
            s / h
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Wall time of one `firmware-sim run` of test episode `episode` (seed 1, 2000 slots), its
/// frames written to a file in `dir`.
fn run_command(dir: &Path, episode: u64, model: Option<&Path>, split: bool) -> f64 {
    let mut c = Command::new(env!("CARGO_BIN_EXE_firmware-sim"));
    c.arg("run")
        .arg("--scenario")
        .arg(fixture("paper-seed1.json"))
        .args(["--mission-slots", "2000", "--seed", "1", "--episode"])
        .arg(episode.to_string())
        .arg("--out")
        .arg(dir.join("frames.bin"));
    if let Some(m) = model {
        c.arg("--model").arg(m);
    }
    if split {
        c.arg("--split");
    }
    let t = Instant::now();
    let out = c.output().expect("firmware-sim runs");
    let s = t.elapsed().as_secs_f64();
    assert!(
        out.status.success(),
        "firmware-sim run failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    s
}

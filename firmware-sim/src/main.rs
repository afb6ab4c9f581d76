//! `firmware-sim`: fly a mission on the flight-controller loop and emit MAVLink v2 frames
//! (`run`), or read frames back, check and plot them (`replay`). See the crate docs.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand};
use serde_json::json;

use firmware_sim::mission::{self, FrameFile, HostSink, MissionSpec, UdpLink};
use firmware_sim::replay::{self, Replay};
use firmware_sim::{plot, BaselineKind};
use host_common::fsio::write_atomic;
use host_common::scenario::ScenarioFile;

/// Flight-controller simulator: UAVs fly a recharge mission on policy-core, deciding with a
/// baseline through the safety shield, and talk MAVLink v2.
#[derive(Parser, Debug)]
#[command(name = "firmware-sim", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Fly a mission and write its MAVLink frames; prints the metrics and frame counts.
    Run(RunArgs),
    /// Decode a frame file: trajectories, grants, take-offs and landings; check and plot.
    Replay(ReplayArgs),
}

/// The arguments of `firmware-sim run`.
#[derive(clap::Args, Debug)]
struct RunArgs {
    /// Scenario file from `host-trainer scenario`.
    #[arg(long)]
    scenario: PathBuf,
    /// Baseline policy: rw, ga, nn or tour.
    #[arg(long, default_value = "tour", conflicts_with = "model")]
    policy: String,
    /// Fly a model blob from `host-trainer export` (int8 or f32) instead of a baseline.
    #[arg(long)]
    model: Option<PathBuf>,
    /// Mission length T in slots.
    #[arg(long, default_value_t = 2000)]
    mission_slots: u32,
    /// Write the frames to this file (a plain concatenation of MAVLink 2 frames).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Also send every frame as a UDP datagram to this address (e.g. 127.0.0.1:14550).
    #[arg(long)]
    udp: Option<SocketAddr>,
    /// Allow a --udp address that is not a loopback address.
    #[arg(long)]
    udp_any: bool,
    /// Weight of the power term in the reward (and Tour's trade-off).
    #[arg(long, allow_negative_numbers = true, default_value_t = 25.0)]
    lambda: f32,
    /// Base seed of the test stream: the mission is its episode --episode, as that episode of
    /// `host-trainer eval --seed SEED --mission-slots T` (the same start and random stream).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Which test episode of --seed the mission is.
    #[arg(long, default_value_t = 0)]
    episode: u64,
    /// Where the mission starts: random (cell, battery and ages drawn from the episode's seed,
    /// as `host-trainer eval` by default) or depots (a real take-off: full batteries, ages 1;
    /// what the MCU image flies).
    #[arg(long, default_value = "random", value_parser = host_common::cli::parse_starts)]
    starts: policy_core::Starts,
    /// Write the summary, seed and configuration as JSON.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Put the grid on the Earth for a ground station: the BS at LAT,LON (WGS-84 degrees),
    /// optionally ,ALT metres above mean sea level (default 0). Adds each UAV's HOME_POSITION
    /// (slot 0, every 15 slots, and at once when it changes: a return towards another depot,
    /// a landing) and GLOBAL_POSITION_INT (every slot) to the frames.
    #[arg(long, value_name = "LAT,LON[,ALT]", allow_hyphen_values = true)]
    origin: Option<String>,
    /// Also write a telemetry log (.tlog: each frame after its 8-byte big-endian timestamp in
    /// Unix microseconds), which pymavlink's mavlogdump.py, MAVExplorer and MAVProxy read.
    #[arg(long)]
    tlog: Option<PathBuf>,
    /// Unix time (seconds) of slot 0 in the .tlog's timestamps; slot t is t tau later.
    /// Default: when the run starts.
    #[arg(long, value_name = "SECONDS")]
    tlog_start: Option<u64>,
    /// Pace the frames (UDP, files) at this many times real time: slot t goes out
    /// t tau / SPEED seconds after the start (1 = real time, tau = 4 s in the paper preset).
    /// Default: as fast as the simulation runs.
    #[arg(long, allow_negative_numbers = true, value_name = "SPEED")]
    realtime: Option<f64>,
    /// Battery reserve in percent of a full battery: the shield plans with the battery above
    /// it, so under the model's costs UAVs land with at least this much (flying home they may
    /// spend it). Default: the mission default, 15 (as PX4's return-home failsafe).
    #[arg(long, value_name = "PERCENT", value_parser = clap::value_parser!(u8).range(0..=100))]
    reserve: Option<u8>,
    /// Make each slot's true energy cost differ from the model's by a uniform relative error
    /// in [-X, X] (0.1: within ±10 %), while the shield and the policy plan with the model.
    #[arg(
        long,
        allow_negative_numbers = true,
        value_name = "X",
        default_value_t = 0.0
    )]
    energy_noise: f32,
    /// Fly the mission split: this process is the plant (the world, the autopilots, the base
    /// station) and each UAV's flight controller sits behind an in-memory MAVLink link,
    /// deciding from the telemetry it decodes; the plant checks every command it gets back.
    /// The frames written are the plant's, as without --split.
    #[arg(long)]
    split: bool,
    /// With --split: the fraction of frames on every link (both ways) that is lost,
    /// duplicated, delayed past the next frame or has a bit flipped (one fault per frame,
    /// the kind drawn uniformly).
    #[arg(
        long,
        allow_negative_numbers = true,
        value_name = "P",
        default_value_t = 0.0,
        requires = "split"
    )]
    link_faults: f64,
    /// With --split: seed of the link faults.
    #[arg(long, value_name = "SEED", default_value_t = 1, requires = "split")]
    fault_seed: u64,
    /// With --split: the base station sends nothing in slots FROM..TO (TO excluded).
    #[arg(long, value_name = "FROM..TO", requires = "split", value_parser = parse_slot_range)]
    silent_base_station: Option<(u32, u32)>,
    /// With --split: UAV U's state report (its battery) stops at slot FROM.
    #[arg(long, value_name = "U@FROM", requires = "split", value_parser = parse_battery_stop)]
    battery_stops: Option<(usize, u32)>,
}

/// `FROM..TO` of `--silent-base-station`.
fn parse_slot_range(text: &str) -> Result<(u32, u32), String> {
    let bad = || format!("expected FROM..TO in slots (FROM < TO), got {text:?}");
    let (a, b) = text.split_once("..").ok_or_else(bad)?;
    let (a, b): (u32, u32) = (
        a.trim().parse().map_err(|_| bad())?,
        b.trim().parse().map_err(|_| bad())?,
    );
    if a >= b {
        return Err(bad());
    }
    Ok((a, b))
}

/// `U@FROM` of `--battery-stops`.
fn parse_battery_stop(text: &str) -> Result<(usize, u32), String> {
    let bad = || format!("expected U@FROM (UAV index, slot), got {text:?}");
    let (u, t) = text.split_once('@').ok_or_else(bad)?;
    Ok((
        u.trim().parse().map_err(|_| bad())?,
        t.trim().parse().map_err(|_| bad())?,
    ))
}

/// `LAT,LON[,ALT]` of `--origin`.
fn parse_origin(text: &str) -> Result<firmware_sim::fc::GeoOrigin> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    let nums: Vec<f64> = parts
        .iter()
        .map(|p| p.parse::<f64>())
        .collect::<std::result::Result<_, _>>()
        .map_err(|_| {
            anyhow::anyhow!(
                "--origin {text:?}: expected LAT,LON or LAT,LON,ALT in degrees and metres"
            )
        })?;
    let (lat, lon, alt) = match nums[..] {
        [lat, lon] => (lat, lon, 0.0),
        [lat, lon, alt] => (lat, lon, alt),
        _ => bail!("--origin {text:?}: expected LAT,LON or LAT,LON,ALT in degrees and metres"),
    };
    firmware_sim::fc::GeoOrigin::from_degrees(lat, lon, alt).ok_or_else(|| {
        anyhow::anyhow!(
            "--origin {text:?}: latitude must be within [-85, 85], longitude within [-180, 180], altitude within ±100 km"
        )
    })
}

/// The arguments of `firmware-sim replay`.
#[derive(clap::Args, Debug)]
struct ReplayArgs {
    /// Frame file from `firmware-sim run --out`.
    frames: PathBuf,
    /// Scenario file: map set-points to cells and check them against the grid, clusters
    /// and depots.
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// Summary JSON from `firmware-sim run --json`: check the counts against it.
    #[arg(long)]
    summary: Option<PathBuf>,
    /// Draw the grid, devices, clusters and UAV paths to this PNG (needs --scenario).
    #[arg(long)]
    plot: Option<PathBuf>,
    /// Plot only the first N slots of the paths.
    #[arg(long)]
    plot_slots: Option<u32>,
    /// Write every frame as one JSON line (pymavlink field names).
    #[arg(long)]
    jsonl: Option<PathBuf>,
    /// How the mission started, for the check of the first positions: depots (each UAV's first
    /// position a step from its depot) or random (taken as it is). Default: the summary's
    /// `settings.starts`, else random.
    #[arg(long, value_parser = host_common::cli::parse_starts)]
    starts: Option<policy_core::Starts>,
}

fn main() -> ExitCode {
    let cli = match host_common::cli::parse::<Cli>() {
        Ok(cli) => cli,
        Err(code) => return code,
    };
    match run(cli) {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::from(1),
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(1)
        }
    }
}

fn run(cli: Cli) -> Result<bool> {
    match cli.command {
        Command::Run(a) => cmd_run(a),
        Command::Replay(a) => cmd_replay(a),
    }
}

fn cmd_run(a: RunArgs) -> Result<bool> {
    // Ctrl-C stops the run without leaving the frame file's temporary behind.
    let _ = ctrlc::set_handler(|| {
        firmware_sim::mission::remove_pending();
        eprintln!("\ninterrupted: no frame file written");
        std::process::exit(130);
    });
    let RunArgs {
        scenario,
        policy,
        model,
        mission_slots,
        out,
        udp,
        udp_any,
        lambda,
        seed,
        episode,
        starts,
        json,
        origin,
        tlog,
        tlog_start,
        realtime,
        reserve,
        energy_noise,
        split,
        link_faults,
        fault_seed,
        silent_base_station,
        battery_stops,
    } = a;
    if !(link_faults.is_finite() && (0.0..=1.0).contains(&link_faults)) {
        bail!("--link-faults must be within [0, 1], got {link_faults}");
    }
    if !(energy_noise.is_finite() && (0.0..=1.0).contains(&energy_noise)) {
        bail!("--energy-noise must be within [0, 1], got {energy_noise}");
    }
    let ground_station = origin.as_deref().map(parse_origin).transpose()?;
    host_common::fsio::check_outputs(
        &[
            ("--scenario", Some(&scenario)),
            ("--model", model.as_deref()),
        ],
        &[
            ("--out", out.as_deref()),
            ("--json", json.as_deref()),
            ("--tlog", tlog.as_deref()),
        ],
    )?;
    if let Some(speed) = realtime {
        if !(speed.is_finite() && speed > 0.0) {
            bail!("--realtime must be a number above 0, got {speed}");
        }
    }
    let Some(kind) = BaselineKind::from_name(policy.trim()) else {
        bail!("unknown policy `{policy}` (expected rw, ga, nn or tour)");
    };
    let blob: Option<&'static [u8]> = match &model {
        Some(p) => {
            let bytes =
                host_common::fsio::read_capped(p, host_common::fsio::MAX_BLOB_BYTES, "model blob")?;
            // Borrowed for the whole mission, as from flash on the MCU.
            Some(Box::leak(bytes.into_boxed_slice()))
        }
        None => None,
    };
    let spec = MissionSpec {
        policy: kind,
        mission_slots,
        lambda,
        seed,
        episode,
        starts,
    };
    spec.validate()?;
    let file = ScenarioFile::load(&scenario)?;
    let dep = &file.deployment;
    let tau_us = {
        let c = &dep.config;
        (f64::from(c.cell_m) / f64::from(c.physics.speed_mps) * 1e6).round() as u64
    };
    let start_us = match tlog_start {
        Some(s) => s.saturating_mul(1_000_000),
        None => std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_micros() as u64),
    };
    let mut sink = HostSink::new(
        out.as_deref().map(FrameFile::create).transpose()?,
        udp.map(|a| UdpLink::open(a, udp_any)).transpose()?,
        tlog.as_deref().map(FrameFile::create).transpose()?,
        (tlog.is_some() || realtime.is_some())
            .then(|| mission::SlotClock::new(tau_us, start_us, realtime)),
    );
    let label = match &model {
        Some(p) => format!("model {}", p.display()),
        None => kind.to_string(),
    };
    let opts = mission::FlightOptions {
        ground_station,
        reserve_percent: reserve,
        energy_noise,
    };
    if let Some((u, _)) = battery_stops {
        if u >= usize::from(dep.config.uavs) {
            bail!(
                "--battery-stops: UAV {u} does not exist (the scenario has {} UAVs)",
                dep.config.uavs
            );
        }
    }
    let what = || match &model {
        Some(p) => p.display().to_string(),
        None => format!("policy {kind}"),
    };
    let wall = std::time::Instant::now();
    let (summary, split_report) = if split {
        let split_opts = firmware_sim::plant::SplitOptions {
            link: firmware_sim::plant::LinkFaults {
                rate: link_faults,
                seed: fault_seed,
            },
            silent_base_station,
            battery_stops,
            stale_battery_slots: None,
        };
        let mut grants = GrantLog::default();
        let r = firmware_sim::plant::simulate_split_logged(
            dep,
            &spec,
            blob,
            &opts,
            &split_opts,
            &mut sink,
            &mut grants,
        )
        .with_context(what)?;
        (r.summary, Some((r, split_opts, grants.twice)))
    } else {
        (
            mission::simulate_with(dep, &spec, blob, &opts, &mut sink).with_context(what)?,
            None,
        )
    };
    let wall_s = wall.elapsed().as_secs_f64();
    println!(
        "scenario {:08x} ({} UAVs, {} clusters), mission T = {} slots, policy {}, lambda = {}, {} start, test episode {episode} of seed {} (episode seed {:#018x})",
        file.scenario_hash,
        dep.config.uavs,
        dep.config.clusters,
        mission_slots,
        label,
        lambda,
        if starts == policy_core::Starts::Random { "random" } else { "depot" },
        seed,
        spec.episode_seed()
    );
    print!(
        "{}",
        mission::summary_text(&summary, usize::from(dep.config.uavs))
    );
    let mut extra = serde_json::Map::new();
    extra.insert("wall_s".into(), json!(wall_s));
    if let Some((r, o, twice)) = &split_report {
        println!("{}", split_text(r));
        println!("  clusters granted twice in a slot (applied actions): {twice}");
        let mut j = r.json();
        if let Some(m) = j.as_object_mut() {
            m.insert("double_grants_applied".into(), json!(twice));
            m.insert(
                "faults".into(),
                json!({
                    "link_rate": o.link.rate,
                    "link_seed": o.link.seed,
                    "silent_base_station": o.silent_base_station,
                    "battery_stops": o.battery_stops,
                }),
            );
        }
        extra.insert("split".into(), j);
    }
    sink.end_mission();
    if let Some(f) = sink.file.take() {
        f.finish()?;
    }
    if let Some(path) = &out {
        println!("wrote {}", path.display());
        extra.insert("frames_file".into(), json!(path.display().to_string()));
    }
    if let Some(f) = sink.tlog.take() {
        f.finish()?;
    }
    if let Some(path) = &tlog {
        println!("wrote {}", path.display());
        extra.insert(
            "tlog".into(),
            json!({
                "file": path.display().to_string(),
                "start_unix_us": start_us,
                "tau_us": tau_us,
                "repeated_heartbeats": sink.repeated_heartbeats,
                "companion_heartbeats": sink.companion_heartbeats,
                "heartbeat_every_us": mission::HEARTBEAT_EVERY_US,
            }),
        );
    }
    if let Some(g) = &ground_station {
        extra.insert(
            "origin".into(),
            json!({"lat_e7": g.lat_e7, "lon_e7": g.lon_e7, "alt_mm": g.alt_mm}),
        );
    }
    if let Some(speed) = realtime {
        extra.insert("realtime".into(), json!(speed));
    }
    extra.insert(
        "battery".into(),
        json!({
            "reserve_percent": reserve.unwrap_or(policy_core::world::DEFAULT_MISSION_RESERVE_PERCENT),
            "energy_noise": energy_noise,
        }),
    );
    if let Some(u) = &sink.udp {
        println!(
            "udp {}: {} datagrams sent, {} send errors",
            u.target(),
            u.sent,
            u.errors
        );
        extra.insert(
            "udp".into(),
            json!({"target": u.target().to_string(), "sent": u.sent, "send_errors": u.errors}),
        );
    }
    if let Some(m) = &model {
        extra.insert("model".into(), json!(m.display().to_string()));
    }
    if let Some(path) = json {
        let doc = mission::summary_json(
            &summary,
            &spec,
            &file,
            &scenario,
            serde_json::Value::Object(extra),
        );
        write_atomic(&path, serde_json::to_string_pretty(&doc)?.as_bytes())
            .with_context(|| format!("writing {}", path.display()))?;
        println!("wrote {}", path.display());
    }
    if summary.faults > 0 {
        bail!(
            "{} internal faults in the flight-controller loop",
            summary.faults
        );
    }
    Ok(true)
}

fn cmd_replay(a: ReplayArgs) -> Result<bool> {
    let ReplayArgs {
        frames,
        scenario,
        summary,
        plot: plot_path,
        plot_slots,
        jsonl,
        starts,
    } = a;
    host_common::fsio::check_outputs(
        &[
            ("frame file", Some(&frames)),
            ("--scenario", scenario.as_deref()),
            ("--summary", summary.as_deref()),
        ],
        &[
            ("--plot", plot_path.as_deref()),
            ("--jsonl", jsonl.as_deref()),
        ],
    )?;
    if let Some(p) = &plot_path {
        if scenario.is_none() {
            bail!("--plot needs --scenario (the grid, devices and clusters)");
        }
        if !p.extension().is_some_and(|e| e.eq_ignore_ascii_case("png")) {
            bail!(
                "--plot {}: the plot is a PNG file, name it *.png",
                p.display()
            );
        }
    }
    let summary_doc = match &summary {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("cannot read {}", path.display()))?;
            Some(
                serde_json::from_str::<serde_json::Value>(&text)
                    .with_context(|| format!("{} is not JSON", path.display()))?,
            )
        }
        None => None,
    };
    let from_depots = match starts {
        Some(s) => s == policy_core::Starts::Depots,
        None => summary_doc
            .as_ref()
            .is_some_and(|d| d["settings"]["starts"] == "depots"),
    };
    // Streamed: the frames are decoded as they are read, never held whole. Frames of a
    // mission of 10^6 slots of 8 UAVs are far below the cap.
    let mut jsonl_text = jsonl.as_ref().map(|_| String::new());
    let input = std::fs::File::open(&frames)
        .with_context(|| format!("cannot read frame file {}", frames.display()))?;
    let r = Replay::decode_reader(std::io::BufReader::new(input), 4 << 30, |f| {
        if let Some(t) = jsonl_text.as_mut() {
            t.push_str(&firmware_sim::jsonl::line(f, f.msg.payload_len()));
            t.push('\n');
        }
    })
    .with_context(|| format!("reading frame file {}", frames.display()))?;
    let file = scenario.as_deref().map(ScenarioFile::load).transpose()?;
    let checked = file
        .as_ref()
        .map(|f| replay::check(&r, &f.deployment, from_depots));
    print!("{}", replay::summary_text(&r, checked.as_ref()));
    let mut problems = match &checked {
        Some(c) => c.problems.clone(),
        None => r.problems(),
    };
    if let Some(doc) = &summary_doc {
        if let (Some(f), Some(h)) = (&file, doc["scenario_hash"].as_str()) {
            if h != format!("{:08x}", f.scenario_hash) {
                problems.push(format!(
                    "the summary is of scenario {h}, not {:08x}",
                    f.scenario_hash
                ));
            }
        }
        if let Some(h) = doc["scenario_hash"].as_str() {
            // The frames name their scenario too (each HEARTBEAT's custom_mode).
            for (id, t) in &r.uavs {
                for f in t.scenario_hashes.iter().filter(|f| format!("{f:08x}") != h) {
                    problems.push(format!(
                        "system {id}: the frames were flown in scenario {f:08x}, the summary is of {h}"
                    ));
                }
            }
        }
        problems.extend(replay::check_summary(&r, doc));
    }
    if let (Some(path), Some(text)) = (&jsonl, &jsonl_text) {
        write_atomic(path, text.as_bytes())
            .with_context(|| format!("writing {}", path.display()))?;
        println!("wrote {}", path.display());
    }
    if let Some(path) = &plot_path {
        let (Some(f), Some(c)) = (&file, &checked) else {
            bail!("--plot needs --scenario (the grid, devices and clusters)");
        };
        let slots = r.uavs.values().map(|t| t.slots).max().unwrap_or(0);
        let shown = plot_slots.map_or(slots, |n| n.min(slots));
        let mut notes = vec![
            format!("frames: {}", frames.display()),
            format!(
                "{} slots of tau = {} s; paths of slots 0..{}",
                slots,
                f.deployment.config.cell_m / f.deployment.config.physics.speed_mps,
                shown
            ),
        ];
        for (id, t) in &r.uavs {
            notes.push(format!(
                "system {id}: {} grants, {} landings",
                t.grants.len(),
                t.landings.len()
            ));
        }
        let input = plot::PlotInput {
            title: format!(
                "UAV paths over {} slots, scenario {:08x} ({}x{} cells of {} m)",
                shown,
                f.scenario_hash,
                f.deployment.config.grid_n,
                f.deployment.config.grid_n,
                f.deployment.config.cell_m
            ),
            checked: c,
            max_slot: plot_slots,
            notes,
        };
        plot::draw(path, &f.deployment, &input)
            .with_context(|| format!("cannot draw the plot {}", path.display()))?;
        println!("wrote {}", path.display());
    }
    if problems.is_empty() {
        if checked.is_some() || summary.is_some() {
            println!("consistent: no problems found");
        }
        Ok(true)
    } else {
        println!("{} problems:", problems.len());
        for p in problems.iter().take(40) {
            println!("  {p}");
        }
        if problems.len() > 40 {
            println!("  ... and {} more", problems.len() - 40);
        }
        Ok(false)
    }
}

/// The split mission's own lines of the summary.
fn split_text(r: &firmware_sim::plant::SplitReport) -> String {
    let (v, p, d, u) = (&r.views, &r.plant, &r.link_down, &r.link_up);
    format!(
        "  split: {} turns, {} decided with the policy, {} holds, {} returns home, {} grants dropped on stale ages; {} turns unanswered; refused {} set-points and {} grants ({} double); plant shield corrections {}\n  link to the controllers: {} frames, {} lost, {} duplicated, {} delayed, {} corrupted; back: {} frames, {} lost, {} duplicated, {} delayed, {} corrupted; frames the controllers' decoders refused: {}",
        p.turns, v.decisions, v.holds, v.homes, v.no_grant, p.missing, p.refused_moves,
        p.refused_grants, p.double_grants, r.plant_overrides, d.frames, d.dropped,
        d.duplicated, d.reordered, d.corrupted, u.frames, u.dropped, u.duplicated, u.reordered,
        u.corrupted, r.decoders.bad_frames
    )
}

/// Counts clusters granted more than once in a slot among the actions the plant applied.
#[derive(Default)]
struct GrantLog {
    slot: u32,
    granted: u64,
    twice: u32,
}

impl firmware_sim::fc::MissionLog for GrantLog {
    fn action(
        &mut self,
        slot: u32,
        _u: usize,
        action: policy_core::shield::Action,
        _cell: [u8; 2],
    ) {
        if slot != self.slot {
            self.slot = slot;
            self.granted = 0;
        }
        if let Some(l) = action.schedule {
            let bit = 1u64.checked_shl(u32::from(l)).unwrap_or(0);
            if self.granted & bit != 0 {
                self.twice += 1;
            }
            self.granted |= bit;
        }
    }
}

//! `host-trainer`: scenario generation, evaluation against baselines, DQN training, export.
//!
//! Run `host-trainer --help` for the commands.

use host_trainer::{eval, scenario, util};

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use serde_json::json;

use host_trainer::scenario::{Overrides, ScenarioFile};

/// Multi-UAV path learning for Age-of-Information and power optimisation with battery recharge
/// (Eldeeb et al., IEEE TVT 2023): scenarios, baselines, evaluation.
#[derive(Parser, Debug)]
#[command(name = "host-trainer", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Generate a scenario: devices on random cells, size-constrained k-means clusters.
    Scenario {
        /// Preset: `paper` (Table I) or `reference-code` (the authors' public code sizes).
        #[arg(long, default_value = "paper")]
        preset: String,
        /// Seed of device placement and clustering.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Output scenario file (JSON).
        #[arg(long)]
        out: PathBuf,
        /// Number of IoT devices K (clusters follow as ceil(K / C)).
        #[arg(long)]
        k: Option<u16>,
        /// Number of UAVs U.
        #[arg(long)]
        uavs: Option<u8>,
        /// Grid side N in cells.
        #[arg(long)]
        grid: Option<u8>,
        /// Number of charging depots D (1..=4, at the grid corners).
        #[arg(long)]
        depots: Option<u8>,
        /// Cluster capacity C (devices per cluster).
        #[arg(long)]
        capacity: Option<u8>,
        /// k-means++ restarts of the clustering.
        #[arg(long, default_value_t = 8)]
        starts: usize,
    },
    /// Evaluate policies on a scenario and print the metrics table.
    Eval {
        /// Scenario file from `host-trainer scenario`.
        #[arg(long)]
        scenario: PathBuf,
        /// Comma-separated policies: rw, ga, nn, tour, dqn:RUN_DIR.
        #[arg(long, default_value = "rw,ga,nn,tour")]
        policy: String,
        /// Episodes (or missions) per policy.
        #[arg(long, default_value_t = 200)]
        episodes: u32,
        /// Weight of the power term in the reward (and Tour's trade-off).
        #[arg(long, default_value_t = 25.0)]
        lambda: f32,
        /// Run recharge missions of this many slots instead of paper episodes.
        #[arg(long)]
        mission_slots: Option<u32>,
        /// Base seed of the evaluation episodes.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Also write the results, seed and configuration as JSON.
        #[arg(long)]
        json: Option<PathBuf>,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(1)
        }
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Scenario {
            preset,
            seed,
            out,
            k,
            uavs,
            grid,
            depots,
            capacity,
            starts,
        } => {
            let o = Overrides {
                devices: k,
                uavs,
                grid,
                depots,
                capacity,
            };
            let cfg = scenario::configure(&preset, &o)?;
            let file = scenario::generate(cfg, &preset, seed, starts.max(1))?;
            file.save(&out)?;
            println!("{}", file.summary());
            println!("wrote {}", out.display());
        }
        Command::Eval {
            scenario,
            policy,
            episodes,
            lambda,
            mission_slots,
            seed,
            json,
            quiet,
        } => {
            if !lambda.is_finite() || lambda < 0.0 {
                anyhow::bail!("--lambda must be a finite number >= 0, got {lambda}");
            }
            if episodes == 0 {
                anyhow::bail!("--episodes must be at least 1");
            }
            if mission_slots == Some(0) {
                anyhow::bail!("--mission-slots must be at least 1");
            }
            let specs = eval::parse_policies(&policy)?;
            let file = ScenarioFile::load(&scenario)?;
            let dep = &file.deployment;
            let settings = eval::EvalSettings {
                episodes,
                lambda,
                mission_slots,
                seed,
            };
            let results = eval::evaluate_all(dep, &specs, &settings, quiet)?;
            let bound = eval::rr_bound(dep);
            let mode = match mission_slots {
                Some(t) => format!("mission mode, T = {t} slots"),
                None => "paper mode".to_string(),
            };
            println!(
                "scenario {:08x}, {mode}, {episodes} episodes, lambda = {lambda}, seed {seed}",
                file.scenario_hash
            );
            print!("{}", eval::table(&results, bound));
            if let Some(path) = json {
                let doc = json!({
                    "command": "eval",
                    "settings": settings,
                    "mode": if mission_slots.is_some() { "mission" } else { "paper" },
                    "scenario_file": scenario.display().to_string(),
                    "scenario_hash": format!("{:08x}", file.scenario_hash),
                    "scenario_generator": file.generator,
                    "config": dep.config,
                    "round_robin_age_bound": bound,
                    "results": results,
                    "version": env!("CARGO_PKG_VERSION"),
                });
                util::write_atomic(&path, serde_json::to_string_pretty(&doc)?.as_bytes())
                    .with_context(|| format!("writing {}", path.display()))?;
                println!("wrote {}", path.display());
            }
        }
    }
    Ok(())
}

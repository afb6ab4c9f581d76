#!/usr/bin/env bash
# The main job: generate the paper scenario (seed 1) and evaluate the baselines in paper
# mode and in mission mode (T = 2000), writing tables and JSON to out/.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release -p host-trainer
mkdir -p out
bin=target/release/host-trainer
$bin scenario --preset paper --seed 1 --out out/scenario.json
$bin eval --scenario out/scenario.json --policy rw,ga,nn,tour --episodes 200 --lambda 25 --json out/eval-paper.json
$bin eval --scenario out/scenario.json --policy rw,ga,nn,tour --episodes 200 --lambda 25 --mission-slots 2000 --json out/eval-mission.json

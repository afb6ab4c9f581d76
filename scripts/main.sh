#!/usr/bin/env bash
# The main job: reproduce the paper's results on the `paper` preset (seed 1) in one command,
# `host-trainer reproduce --quick --out report/` (about 3 minutes after the build on 2 cores:
# scenario, baselines, one DQN per lambda, int8 export, a recharge mission of the int8 policy,
# figures, report/results.md and report/results.json), then the baseline tables of docs/RESULTS.md
# (paper and mission mode, 200 episodes) in out/.
#
# REPRODUCE_FLAGS picks the reproduction: unset = --quick; empty (REPRODUCE_FLAGS=) = the
# default run (16-19 minutes); --full adds the U and K variants of Fig. 4.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release -p host-trainer
bin=target/release/host-trainer
# shellcheck disable=SC2086 # the flags are words on purpose
$bin reproduce --out report/ ${REPRODUCE_FLAGS---quick}
mkdir -p out
$bin scenario --preset paper --seed 1 --out out/scenario.json
$bin eval --scenario out/scenario.json --policy rw,ga,nn,tour --episodes 200 --lambda 25 --json out/eval-paper.json
$bin eval --scenario out/scenario.json --policy rw,ga,nn,tour --episodes 200 --lambda 25 --mission-slots 2000 --json out/eval-mission.json

#!/usr/bin/env bash
# The main job: reproduce the paper's results on the `paper` preset (seed 1) in one command,
# `host-trainer reproduce --quick --out report/` (scenarios of 2 deployments, baselines with
# the rollout planner, one DQN per deployment and lambda, int8 export, recharge missions of the
# int8 policy, figures with 95 % error bars, report/results.md and report/results.json). The
# baseline tables of docs/RESULTS.md come from tools/baselines.sh (about 10 minutes more).
#
# REPRODUCE_FLAGS picks the reproduction: unset = --quick; empty (REPRODUCE_FLAGS=) = the
# default run (3 deployments x 6 lambda); --full adds the U and K variants of Fig. 4.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release -p host-trainer
bin=target/release/host-trainer
# shellcheck disable=SC2086 # the flags are words on purpose
$bin reproduce --out report/ ${REPRODUCE_FLAGS---quick}

#!/usr/bin/env bash
# The baseline tables of docs/RESULTS.md under the evaluation protocol (docs/DESIGN.md §11):
# the paper preset's deployments 1-3 (scenario seeds 1, 2, 3), lambda = 25, RW, GA, NN, Tour and
# the rollout planner, each figure with its 95 % interval, per deployment and pooled:
#
# - paper mode: 2500 random-start test episodes per deployment (the number that brings every
#   baseline's age interval under 1 % of the age on each deployment);
# - mission mode: 20 recharge missions of 2000 slots per deployment.
#
# Usage: tools/baselines.sh OUT_DIR [HOST_TRAINER]. Writes OUT_DIR/scenario-s{1,2,3}.json,
# OUT_DIR/eval-paper.{txt,json} and OUT_DIR/eval-mission.{txt,json}; the two evaluations run at
# the same time (one core each).
set -euo pipefail
out=${1:?usage: tools/baselines.sh OUT_DIR [HOST_TRAINER]}
bin=${2:-target/release/host-trainer}
mkdir -p "$out"
scen=()
for s in 1 2 3; do
    "$bin" scenario --preset paper --seed "$s" --out "$out/scenario-s$s.json" > /dev/null
    scen+=(--scenario "$out/scenario-s$s.json")
done
policies=rw,ga,nn,tour,rollout
"$bin" eval "${scen[@]}" --policy "$policies" --episodes 2500 --lambda 25 --quiet \
    --json "$out/eval-paper.json" > "$out/eval-paper.txt" &
paper=$!
"$bin" eval "${scen[@]}" --policy "$policies" --episodes 20 --mission-slots 2000 --lambda 25 --quiet \
    --json "$out/eval-mission.json" > "$out/eval-mission.txt" &
mission=$!
wait "$paper"
wait "$mission"
echo "baselines: $out/eval-paper.txt, $out/eval-mission.txt (and .json)"

#!/usr/bin/env bash
# The main job: the paper's results on the `paper` preset (seed 1) in one command.
#
# By default it evaluates the shipped policies of pretrained/ (the default reproduction's 21
# DQNs: 3 deployments x 6 lambda for the paper's figures and one flight policy per
# deployment, trained once and packed with `host-trainer pack`) and
# regenerates every table and figure of that reproduction without training:
# `host-trainer reproduce --pretrained --out report/` (scenarios, baselines with the rollout
# planner, each DQN on 200 randomised test episodes per deployment, the integer export checked
# byte for byte against the shipped blob, recharge missions, figures with 95 % error bars,
# report/results.md and report/results.json).
#
# REPRODUCE_FLAGS picks another reproduction, which trains: REPRODUCE_FLAGS= (empty) retrains
# the default run (about 35 to 100 minutes on 2 cores, by the machine), REPRODUCE_FLAGS=--quick a first look with
# short trainings (about 4 minutes), --full adds the U and K variants of Fig. 4.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release -p host-trainer
bin=target/release/host-trainer
# shellcheck disable=SC2086 # the flags are words on purpose
$bin reproduce --out report/ ${REPRODUCE_FLAGS---pretrained}
# With the shipped policies: also fly the shipped flight folders (pretrained/flight-l5/ and
# pretrained/flight-l7.5/, which dominate Tour, and pretrained/flight-l1000/, which dominate
# NN) beside the
# reproduction's flight policy and the baselines, in the same 20 recharge missions of 2000
# slots per deployment, pooled (report/flight_policies.txt and .json); then the shipped
# paper-mode folder (pretrained/paper-l10/).
if [ "${REPRODUCE_FLAGS---pretrained}" = --pretrained ]; then
    # The reproduction's three deployments.
    deployments=(--scenario report/scenario.json
        --scenario report/scenarios/scenario_d1_u2_k100.json
        --scenario report/scenarios/scenario_d2_u2_k100.json)
    echo
    echo "The shipped flight policies, pooled over the 3 deployments (20 missions of 2000 slots each):"
    $bin eval "${deployments[@]}" \
        --lambda 25 --mission-slots 2000 --episodes 20 --quiet \
        --policy 'blob:pretrained/flight-l5/d{d}_l5_m200.bin,blob:pretrained/flight-l7.5/d{d}_l7.5_m200.bin,blob:pretrained/flight-l1000/d{d}_l1000_m200.bin,blob:pretrained/d{d}_l25_m200.bin,tour,ga,nn,rw' \
        --json report/flight_policies.json | sed -n '/^pooled/,$p' | tee report/flight_policies.txt
    # And the shipped paper-mode policies of pretrained/paper-l10/ (which dominate GA) beside
    # the reproduction's lambda = 10 DQN and the baselines, in 2500 random-start paper episodes
    # per deployment (test seed 2, which chose nothing), pooled (report/paper_policies.txt and .json).
    echo
    echo "The shipped paper-mode policies at lambda = 10, pooled over the 3 deployments (2500 episodes each):"
    $bin eval "${deployments[@]}" \
        --lambda 10 --episodes 2500 --seed 2 --quiet \
        --policy 'blob:pretrained/paper-l10/d{d}_l10.bin,dqn:pretrained/d{d}_l10.f32.bin,tour,ga,nn,rw' \
        --json report/paper_policies.json | sed -n '/^pooled/,$p' | tee report/paper_policies.txt
fi

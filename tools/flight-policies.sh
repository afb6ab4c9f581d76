#!/usr/bin/env bash
# A folder of flight policies like pretrained/flight-l7.5/ and pretrained/flight-l1000/, in one
# command: one policy per deployment of the paper preset (scenario generator seeds 1, 2, 3),
# trained on 200-slot recharge missions at LAMBDA for SLOTS slots (exploration over the first
# half), exported to a 16x8 blob with its f32 weights, then flown in 20 random-start recharge
# missions of 2000 slots per deployment beside the baselines and pooled (missions.json).
#
#   LAMBDA=7.5 SLOTS=2400000 tools/flight-policies.sh            # pretrained/flight-l7.5/
#   LAMBDA=1000 SLOTS=1200000 REWARD_SCALE=0.35 tools/flight-policies.sh   # pretrained/flight-l1000/
#
# Settings (environment):
#   LAMBDA        weight of the power term (required)
#   SLOTS         training slots per policy (required)
#   REWARD_SCALE  reward scale of training (default 1; 0.35 at lambda = 1000)
#   OUT           output folder (default runs/flight-l$LAMBDA); its runs/ keeps the run folders
#   JOBS          trainings at a time (default 2)
#   SEED          training seed (default 1)
#   MISSIONS      missions per deployment in the pooled evaluation (default 20)
#   MISSION_SLOTS their length (default 2000)
#   POLICIES      what flies beside the folder's blobs (default tour,ga,nn,rw)
#   HOST_TRAINER  a host-trainer binary to use (default: build target/release/host-trainer)
#
# The files are named as in pretrained/: d{d}_l${LAMBDA}_m200.{bin,f32.bin,export.json,
# config.json}, and missions.json, whose figures host-trainer/tests/pretrained.rs checks for
# the shipped folders. The same seeds give the same folder on any machine (budgets in slots).
set -euo pipefail
cd "$(dirname "$0")/.."
: "${LAMBDA:?set LAMBDA, the weight of the power term (e.g. LAMBDA=7.5)}"
: "${SLOTS:?set SLOTS, the training budget in slots (e.g. SLOTS=2400000)}"
scale="${REWARD_SCALE:-1}"
out="${OUT:-runs/flight-l$LAMBDA}"
jobs="${JOBS:-2}"
seed="${SEED:-1}"
missions="${MISSIONS:-20}"
mission_slots="${MISSION_SLOTS:-2000}"
policies="${POLICIES:-tour,ga,nn,rw}"
for v in "$SLOTS" "$jobs" "$seed" "$missions" "$mission_slots"; do
    [[ "$v" =~ ^[0-9]+$ && "$v" -gt 0 ]] || { echo "error: '$v' is not a positive whole number" >&2; exit 2; }
done
if [ -n "${HOST_TRAINER:-}" ]; then
    B="$(cd "$(dirname "$HOST_TRAINER")" && pwd)/$(basename "$HOST_TRAINER")"
else
    cargo build --release --quiet -p host-trainer
    B="$PWD/target/release/host-trainer"
fi
tag="l$LAMBDA"
mkdir -p "$out/runs"
cd "$out"
echo "{\"exploration_slots\": $((SLOTS / 2)), \"reward_scale\": $scale}" > runs/dqn.json
for d in 0 1 2; do
    "$B" scenario --preset paper --seed $((1 + d)) --out "runs/s$d.json" > /dev/null
done
train() {
    local d=$1
    "$B" train --scenario "runs/s$d.json" --lambda "$LAMBDA" --mission-slots 200 --slots "$SLOTS" \
        --seed "$seed" --dqn-config runs/dqn.json --no-replay-checkpoint --out "runs/d${d}_$tag" \
        > "runs/d${d}_$tag.log" 2>&1
    "$B" export --checkpoint "runs/d${d}_$tag" --scenario "runs/s$d.json" --out "d${d}_${tag}_m200.bin" \
        --lambda "$LAMBDA" --reference trained --calib-episodes 50 --eval-episodes 200 --missions 5 \
        --mission-slots "$mission_slots" --seed 1 --json "d${d}_${tag}_m200.export.json" \
        >> "runs/d${d}_$tag.log" 2>&1
    cp "runs/d${d}_$tag/config.json" "d${d}_${tag}_m200.config.json"
    echo "deployment $d: trained and exported (log: $out/runs/d${d}_$tag.log)"
}
pids=()
for d in 0 1 2; do
    train "$d" &
    pids+=($!)
    while [ "$(jobs -rp | wc -l)" -ge "$jobs" ]; do sleep 1; done
done
failed=0
for p in "${pids[@]}"; do wait "$p" || failed=1; done
if [ "$failed" -ne 0 ]; then
    echo "error: a training or export failed; see $out/runs/*.log" >&2
    exit 1
fi
"$B" eval --scenario runs/s0.json --scenario runs/s1.json --scenario runs/s2.json --lambda 25 \
    --mission-slots "$mission_slots" --episodes "$missions" --quiet \
    --policy "blob:d{d}_${tag}_m200.bin,$policies" --json missions.json
echo "wrote $out"

#!/usr/bin/env bash
# A folder of flight policies like pretrained/flight-l7.5/ and pretrained/flight-l1000/, in one
# command: one policy per deployment of the paper preset (scenario generator seeds 1, 2, 3),
# trained on 200-slot recharge missions at LAMBDA for SLOTS slots (exploration over the first
# half), exported to a 16x8 blob with its f32 weights, then flown in 20 random-start recharge
# missions of 2000 slots per deployment beside the baselines and pooled (missions.json).
#
#   LAMBDA=7.5 SLOTS=2400000 tools/flight-policies.sh            # as pretrained/flight-l7.5/
#   LAMBDA=1000 SLOTS=1200000 REWARD_SCALE=0.35 POLICIES=nn,tour,ga,rw tools/flight-policies.sh
#                                                                # as pretrained/flight-l1000/
#
# Settings (environment):
#   LAMBDA        weight of the power term (required; a decimal number, e.g. 7.5)
#   SLOTS         training slots per policy (required)
#   REWARD_SCALE  reward scale of training (default: the trainer's, 0.2)
#   HEAD          output head of training: plain, dueling or factored (default: the trainer's,
#                 plain, as the shipped folders; the reproduction's flight runs use factored,
#                 docs/TRAINING.md "Output heads")
#   OUT           output folder, new or without runs of this LAMBDA (default runs/flight-l$LAMBDA);
#                 its runs/ keeps the scenarios, the run folders and their logs
#   JOBS          trainings at a time (default 2)
#   SEED          training seed (default 1)
#   MISSIONS      missions per deployment in the pooled evaluation (default 20)
#   MISSION_SLOTS their length (default 2000)
#   POLICIES      what flies after the folder's blobs (default tour,ga,nn,rw); a blob: path in it
#                 is read from the directory the script is started in
#   HOST_TRAINER  a host-trainer binary to use (default: build target/release/host-trainer)
#
# Relative paths (OUT, HOST_TRAINER, POLICIES' blobs) are taken from the directory the script is
# started in. The files are named as in pretrained/: d{d}_l${LAMBDA}_m200.{bin,f32.bin,
# export.json,config.json}, and missions.json. Budgets are in slots, so the figures do not
# depend on the machine's speed.
set -euo pipefail
# Stopped (Ctrl-C, a kill): the trainings and exports under way stop with it.
stop() {
    trap - INT TERM
    for j in $(jobs -p); do
        pkill -TERM -P "$j" 2>/dev/null || true
        kill "$j" 2>/dev/null || true
    done
    echo "interrupted" >&2
    exit 130
}
trap stop INT TERM
here="$PWD"
repo="$(cd "$(dirname "$0")/.." && pwd)"
: "${LAMBDA:?set LAMBDA, the weight of the power term (e.g. LAMBDA=7.5)}"
: "${SLOTS:?set SLOTS, the training budget in slots (e.g. SLOTS=2400000)}"
jobs="${JOBS:-2}"
seed="${SEED:-1}"
missions="${MISSIONS:-20}"
mission_slots="${MISSION_SLOTS:-2000}"
policies="${POLICIES:-tour,ga,nn,rw}"
for v in "$SLOTS" "$jobs" "$missions" "$mission_slots"; do
    [[ "$v" =~ ^[1-9][0-9]*$ ]] || { echo "error: '$v' is not a positive whole number" >&2; exit 2; }
done
[[ "$seed" =~ ^(0|[1-9][0-9]*)$ ]] || { echo "error: SEED '$seed' is not a whole number" >&2; exit 2; }
decimal='^(0|[1-9][0-9]*)(\.[0-9]+)?$'
[[ "$LAMBDA" =~ $decimal ]] || { echo "error: LAMBDA '$LAMBDA' is not a decimal number (e.g. 7.5)" >&2; exit 2; }
case "${HEAD:-}" in
    ""|plain|dueling|factored) ;;
    *) echo "error: HEAD '$HEAD' is not plain, dueling or factored" >&2; exit 2 ;;
esac
if [ -n "${REWARD_SCALE:-}" ]; then
    [[ "$REWARD_SCALE" =~ $decimal ]] || { echo "error: REWARD_SCALE '$REWARD_SCALE' is not a decimal number (e.g. 0.35)" >&2; exit 2; }
fi
abs() { case "$1" in /*) echo "$1" ;; *) echo "$here/$1" ;; esac; }
out="$(abs "${OUT:-runs/flight-l$LAMBDA}")"
tag="l$LAMBDA"
for d in 0 1 2; do
    if [ -e "$out/runs/d${d}_$tag" ]; then
        echo "error: $out/runs/d${d}_$tag already exists; give a new OUT or remove it" >&2
        exit 2
    fi
done
if [ -n "${HOST_TRAINER:-}" ]; then
    case "$HOST_TRAINER" in
        */*) B="$(abs "$HOST_TRAINER")" ;;
        *) B="$(command -v "$HOST_TRAINER" || true)" ;;
    esac
    [ -n "$B" ] && [ -x "$B" ] || { echo "error: HOST_TRAINER '$HOST_TRAINER' is not an executable" >&2; exit 2; }
else
    (cd "$repo" && cargo build --release --quiet -p host-trainer)
    B="$repo/target/release/host-trainer"
fi
# Blob paths of POLICIES, from the starting directory (eval runs in the output folder).
list=()
IFS=',' read -ra items <<< "$policies"
for p in "${items[@]}"; do
    case "$p" in
        blob:*) list+=("blob:$(abs "${p#blob:}")") ;;
        *) list+=("$p") ;;
    esac
done
policies="$(IFS=','; echo "${list[*]}")"
mkdir -p "$out/runs"
cd "$out"
{
    printf '{"exploration_slots": %d' $((SLOTS / 2))
    [ -z "${REWARD_SCALE:-}" ] || printf ', "reward_scale": %s' "$REWARD_SCALE"
    [ -z "${HEAD:-}" ] || printf ', "head": "%s"' "$HEAD"
    printf '}\n'
} > "runs/dqn_$tag.json"
for d in 0 1 2; do
    "$B" scenario --preset paper --seed $((1 + d)) --out "runs/s$d.json" > /dev/null
done
train() {
    local d=$1
    "$B" train --scenario "runs/s$d.json" --lambda "$LAMBDA" --mission-slots 200 --slots "$SLOTS" \
        --seed "$seed" --dqn-config "runs/dqn_$tag.json" --no-replay-checkpoint --out "runs/d${d}_$tag" \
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
    echo "error: a training or export failed; see the end of $out/runs/d*_$tag.log" >&2
    exit 1
fi
"$B" eval --scenario runs/s0.json --scenario runs/s1.json --scenario runs/s2.json --lambda 25 \
    --mission-slots "$mission_slots" --episodes "$missions" --quiet \
    --policy "blob:d{d}_${tag}_m200.bin,$policies" --json missions.json
echo "wrote $out"

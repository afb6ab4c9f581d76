#!/usr/bin/env bash
# Split missions under telemetry faults: firmware-sim run --split (the flight controllers
# behind the MAVLink link) for the baselines and an int8 blob, fault-free and with FAULTS of
# the frames on every link hit by a fault (lost, duplicated, delayed, one bit flipped).
# Reports, per policy and setting, summed over the missions: strandings, clusters granted
# twice in a slot among the applied actions, turns without an answer, holds and returns home
# of the controllers, frames their decoders refused; and the mean ergodic age and power with
# their 95 % intervals over the missions, with the change against the fault-free run.
#
#   tools/split_faults.sh                    # 20 missions of 2000 slots, 1 % of the frames
#   MISSIONS=5 SLOTS=500 FAULTS=0.05 tools/split_faults.sh
#   BLOB=pretrained/d0_l25_m200.bin SCENARIO=scenario.json tools/split_faults.sh
#   NOISE=0.1 tools/split_faults.sh          # and true energy costs within ±10 % of the model's
#
# Defaults: the fixture scenario (host-trainer/tests/fixtures/paper-seed1.json) and the int8
# fixture trained on it (fixture-h64.bin). Missions are test episodes 0..MISSIONS-1 of seed 1
# from random starts; the faults of mission e are drawn with --fault-seed e. Writes
# target/split_faults.md.
set -euo pipefail
cd "$(dirname "$0")/.."
missions="${MISSIONS:-20}"
slots="${SLOTS:-2000}"
faults="${FAULTS:-0.01}"
noise="${NOISE:-0}"
scenario="${SCENARIO:-host-trainer/tests/fixtures/paper-seed1.json}"
blob="${BLOB:-host-trainer/tests/fixtures/fixture-h64.bin}"
cargo build --release --quiet -p firmware-sim
bin=target/release/firmware-sim
work=target/split_faults
rm -rf "$work"
mkdir -p "$work"
for policy in tour ga nn rw int8; do
    for f in 0 "$faults"; do
        for ((e = 0; e < missions; e++)); do
            args=(run --split --scenario "$scenario" --mission-slots "$slots" --seed 1 --episode "$e"
                --link-faults "$f" --fault-seed "$e" --energy-noise "$noise" --json "$work/$policy-$f-$e.json")
            if [ "$policy" = int8 ]; then args+=(--model "$blob"); else args+=(--policy "$policy"); fi
            "$bin" "${args[@]}" >/dev/null
        done
    done
done
python3 - "$work" "$missions" "$slots" "$faults" "$scenario" "$blob" "$noise" <<'PY' | tee target/split_faults.md
import glob, json, math, statistics, sys
work, missions, slots, faults, scenario, blob, noise = sys.argv[1:]
def ci(xs):
    m = statistics.fmean(xs)
    h = 1.96 * statistics.stdev(xs) / math.sqrt(len(xs)) if len(xs) > 1 else 0.0
    return m, h
print(f"Split missions under link faults: {missions} missions of {slots} slots per row "
      f"(test episodes 0..{int(missions) - 1} of seed 1, random starts, fault seed = episode), "
      f"scenario {scenario}, int8 = {blob}, true energy costs within ±{float(noise) * 100:g} % of the model's.\n")
print("| policy | frames hit | strandings | double grants | unanswered turns | holds | homes | refused frames | ergodic age | power (mW) | age change | power change |")
print("|---|---|---:|---:|---:|---:|---:|---:|---|---|---|---|")
for policy in ["tour", "ga", "nn", "rw", "int8"]:
    base = None
    for f in ["0", faults]:
        docs = [json.load(open(p)) for p in sorted(glob.glob(f"{work}/{policy}-{f}-*.json"))]
        sp = [d["split"] for d in docs]
        age = ci([d["results"]["ergodic_age"] for d in docs])
        pw = ci([d["results"]["ergodic_power_mw"] for d in docs])
        if base is None:
            base = (age[0], pw[0])
        da = (age[0] - base[0]) / base[0] * 100
        dp = (pw[0] - base[1]) / base[1] * 100
        print(f"| {policy} | {float(f) * 100:g} % | {sum(d['strandings'] for d in docs)} | "
              f"{sum(s['double_grants_applied'] for s in sp)} | {sum(s['missing_answers'] for s in sp)} | "
              f"{sum(s['view']['holds'] for s in sp)} | {sum(s['view']['homes'] for s in sp)} | "
              f"{sum(s['bad_frames_at_controllers'] for s in sp)} | {age[0]:.3f} ± {age[1]:.3f} | "
              f"{pw[0]:.5f} ± {pw[1]:.5f} | {da:+.2f} % | {dp:+.2f} % |")
PY

#!/usr/bin/env bash
# The battery reserve against errors in the energy model: recharge missions of firmware-sim
# (the flight-controller loop) for the baselines and an int8 blob, with and without the
# default reserve, with the model's energy costs and with true costs within ±NOISE of them.
# Reports, per policy and setting, summed over the missions: strandings (a battery below zero
# away from a depot), landings with an empty battery, the lowest landing battery, and the mean
# ergodic age and power with their 95 % intervals over the missions.
#
#   tools/reserve.sh                       # 20 missions of 2000 slots, noise 0.1
#   MISSIONS=5 SLOTS=500 NOISE=0.2 tools/reserve.sh
#   BLOB=runs/policy.bin SCENARIO=scenario.json tools/reserve.sh
#
# Defaults: the fixture scenario (host-trainer/tests/fixtures/paper-seed1.json) and the int8
# fixture trained on it (fixture-h64.bin). Missions are test episodes 0..MISSIONS-1 of seed 1
# from random starts (as `host-trainer eval --mission-slots`). Writes target/reserve.md.
set -euo pipefail
cd "$(dirname "$0")/.."
missions="${MISSIONS:-20}"
slots="${SLOTS:-2000}"
noise="${NOISE:-0.1}"
scenario="${SCENARIO:-host-trainer/tests/fixtures/paper-seed1.json}"
blob="${BLOB:-host-trainer/tests/fixtures/fixture-h64.bin}"
cargo build --release --quiet -p firmware-sim
bin=target/release/firmware-sim
work=target/reserve
rm -rf "$work"
mkdir -p "$work"
for policy in tour ga nn rw int8; do
    for reserve in default 0; do
        for n in 0 "$noise"; do
            for ((e = 0; e < missions; e++)); do
                args=(run --scenario "$scenario" --mission-slots "$slots" --seed 1 --episode "$e"
                    --energy-noise "$n" --json "$work/$policy-$reserve-$n-$e.json")
                [ "$reserve" = default ] || args+=(--reserve "$reserve")
                if [ "$policy" = int8 ]; then args+=(--model "$blob"); else args+=(--policy "$policy"); fi
                "$bin" "${args[@]}" >/dev/null
            done
        done
    done
done
python3 - "$work" "$missions" "$slots" "$noise" "$scenario" "$blob" <<'PY' | tee target/reserve.md
import glob, json, math, statistics, sys
work, missions, slots, noise, scenario, blob = sys.argv[1:]
def ci(xs):
    m = statistics.fmean(xs)
    h = 1.96 * statistics.stdev(xs) / math.sqrt(len(xs)) if len(xs) > 1 else 0.0
    return m, h
print(f"Battery reserve against energy-model errors: {missions} missions of {slots} slots per row "
      f"(test episodes 0..{int(missions) - 1} of seed 1, random starts), scenario {scenario}, int8 = {blob}.\n")
print("| policy | reserve | true cost | strandings | empty landings | lowest landing (quanta) | ergodic age | power (mW) |")
print("|---|---|---|---:|---:|---:|---|---|")
rows = {}
for policy in ["tour", "ga", "nn", "rw", "int8"]:
    for reserve in ["default", "0"]:
        for n in ["0", noise]:
            docs = [json.load(open(p)) for p in sorted(glob.glob(f"{work}/{policy}-{reserve}-{n}-*.json"))]
            strand = sum(d["strandings"] for d in docs)
            empty = sum(d["empty_landings"] for d in docs)
            low = min((d["min_landing_battery"] for d in docs if d["min_landing_battery"] is not None), default=None)
            age = ci([d["results"]["ergodic_age"] for d in docs])
            pw = ci([d["results"]["ergodic_power_mw"] for d in docs])
            pct = docs[0]["battery"]["reserve_percent"]
            rows[(policy, reserve, n)] = age
            cost = "model" if n == "0" else f"model ±{float(n) * 100:g} %"
            print(f"| {policy} | {pct} % | {cost} | {strand} | {empty} | {low} | {age[0]:.3f} ± {age[1]:.3f} | {pw[0]:.5f} ± {pw[1]:.5f} |")
print("\nAge cost of the default reserve (model costs), mean over the missions:")
for policy in ["tour", "ga", "nn", "rw", "int8"]:
    a, b = rows[(policy, "default", "0")][0], rows[(policy, "0", "0")][0]
    print(f"- {policy}: {b:.3f} -> {a:.3f} ({(a - b) / b * 100:+.2f} %)")
PY

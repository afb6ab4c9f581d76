#!/usr/bin/env bash
# policy-core's `fast-math` feature (micromath in place of libm for the physics' float
# functions) on each core: guest instructions per decision (QEMU TCG plugin, as
# tools/mcu-footprint.sh counts them) with and without it, for Tour and the (64,64) int8
# fixture, and the share of decisions that differ between the two builds over one mission
# (the `D slot uav action` lines, compared in order).
#
#   tools/mcu-fast-math.sh                 # 2000-slot mission, seed 1, lambda 25
#   SLOTS=500 SEED=3 tools/mcu-fast-math.sh
#
# Cores: Cortex-M4F (netduinoplus2), Cortex-M3 (mps2-an385), Cortex-M0 (microbit). Writes
# target/mcu-fast-math.md (also printed). Needs what tools/mcu-footprint.sh needs, and the
# thumbv6m-none-eabi and thumbv7m-none-eabi targets.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD
mcu=firmware-sim/mcu
slots="${SLOTS:-2000}"
seed="${SEED:-1}"
lambda="${LAMBDA:-25}"
blob="$root/host-trainer/tests/fixtures/fixture-h64.bin"
work="$mcu/target/fast-math"
mkdir -p "$work" target
gcc -shared -fPIC -O2 -Wall -Wextra -Werror -o "$work/libinsn_count.so" tools/qemu-insn-plugin/insn_count.c

addr() { echo "0x$(arm-none-eabi-nm "$1" | awk -v n="$2" '$3 == n { print $1 }')"; }

cores="thumbv7em-none-eabihf:netduinoplus2:cortex-m4 thumbv7m-none-eabi:mps2-an385:cortex-m3 thumbv6m-none-eabi:microbit:cortex-m0"
md=target/mcu-fast-math.md
{
    echo "fast-math (micromath) against libm: mission of $slots slots, seed $seed, lambda $lambda; (64,64) int8 fixture."
    echo
    echo "| core | policy | instructions / decision, libm | with fast-math | change | decisions | differing |"
    echo "|---|---|---:|---:|---:|---:|---:|"
} >"$md"
for c in $cores; do
    IFS=: read -r target machine cpu <<<"$c"
    for fm in off on; do
        feats=()
        [ "$fm" = on ] && feats=(--features fast-math)
        echo "==> building $target (fast-math $fm)" >&2
        (cd "$mcu" && env -u RUSTFLAGS -u UAV_MCU_SCENARIO MCU_MODEL_BLOB="$blob" \
            cargo build --release --quiet --target "$target" "${feats[@]}")
        cp "$mcu/target/$target/release/uav-fc-mcu" "$work/$target-$fm.elf"
    done
    for p in tour dqn; do
        for fm in off on; do
            elf="$work/$target-$fm.elf"
            timeout 300 qemu-system-arm -machine "$machine" -cpu "$cpu" -display none -monitor none \
                -serial null -semihosting-config enable=on,target=native -kernel "$elf" \
                -append "policy=$p slots=$slots seed=$seed lambda=$lambda" \
                -plugin "$work/libinsn_count.so,begin=$(addr "$elf" decision_begin),end=$(addr "$elf" decision_end),out=$work/$target-$p-$fm.json" \
                >"$work/$target-$p-$fm.txt"
            grep -qx "END ok" "$work/$target-$p-$fm.txt" || { cat "$work/$target-$p-$fm.txt" >&2; exit 1; }
        done
        python3 - "$work" "$target" "$p" "$machine" >>"$md" <<'PY'
import json, sys
work, target, p, machine = sys.argv[1:]
mean = {fm: json.load(open(f"{work}/{target}-{p}-{fm}.json"))["mean"] for fm in ("off", "on")}
dec = {fm: [l for l in open(f"{work}/{target}-{p}-{fm}.txt") if l.startswith("D ")] for fm in ("off", "on")}
n = max(len(dec["off"]), len(dec["on"]))
diff = sum(1 for a, b in zip(dec["off"], dec["on"]) if a != b) + abs(len(dec["off"]) - len(dec["on"]))
change = (mean["on"] - mean["off"]) / mean["off"] * 100
print(f"| {machine} | {p} | {mean['off']:.0f} | {mean['on']:.0f} | {change:+.2f} % | {n} | {diff} ({100 * diff / max(n, 1):.2f} %) |")
PY
    done
done
cat "$md"

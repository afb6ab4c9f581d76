#!/usr/bin/env bash
# Footprint of the MCU image (firmware-sim/mcu, release, panic-never) on the STM32F405 under
# QEMU netduinoplus2: flash and RAM (.text/.data/.bss from arm-none-eabi-size), the stack
# high-water mark (stack painted at reset, scanned at the end of the mission), and guest
# instructions per decision and per fleet slot for each baseline (QEMU TCG plugin
# tools/qemu-insn-plugin/insn_count.c between the image's marker functions).
#
# Writes target/mcu-footprint.json and target/mcu-footprint.md (the table, also printed).
#
#   tools/mcu-footprint.sh                      # default mission: 2000 slots, seed 1, lambda 25
#   MCU_FEATURES=panic-report tools/mcu-footprint.sh   # measure the reporting-panic build
#   SLOTS=500 SEED=3 tools/mcu-footprint.sh
#
# Needs qemu-system-arm, binutils-arm-none-eabi, gcc, python3 and the thumbv7em-none-eabihf
# target (scripts/test.sh installs them). QEMU has no cycle model: instruction counts are
# exact and repeatable, cycles are not measured.
#
# If the panic-never build does not link, a panic is reachable; find the call with
#   (cd firmware-sim/mcu && cargo build --release --features panic-report)
#   python3 tools/mcu-panic-sites.py firmware-sim/mcu/target/thumbv7em-none-eabihf/release/uav-fc-mcu
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD
mcu=firmware-sim/mcu
features="${MCU_FEATURES:-}"
slots="${SLOTS:-2000}"
seed="${SEED:-1}"
lambda="${LAMBDA:-25}"
policies="tour ga nn rw"
work="$mcu/target/footprint"
json=target/mcu-footprint.json
md=target/mcu-footprint.md

for tool in qemu-system-arm arm-none-eabi-size arm-none-eabi-nm gcc python3; do
    command -v "$tool" >/dev/null || {
        echo "error: $tool not found (apt-get install qemu-system-arm binutils-arm-none-eabi gcc python3)" >&2
        exit 1
    }
done
mkdir -p "$work" target

echo "==> building the image (release${features:+, features $features})" >&2
if ! (cd "$mcu" && env -u RUSTFLAGS -u CARGO_ENCODED_RUSTFLAGS -u UAV_MCU_SCENARIO \
    CARGO_TARGET_DIR="$root/$mcu/target" \
    cargo build --release --quiet ${features:+--features "$features"}) 2>"$work/build.log"; then
    if grep -q mcu_panic_is_reachable "$work/build.log"; then
        echo "error: the panic-never image does not link: a panic is reachable. The call sites:" >&2
        (cd "$mcu" && env -u RUSTFLAGS -u CARGO_ENCODED_RUSTFLAGS -u UAV_MCU_SCENARIO \
            CARGO_TARGET_DIR="$root/$mcu/target" cargo build --release --quiet \
            --features "${features:+$features,}panic-report") >&2
        python3 tools/mcu-panic-sites.py "$mcu/target/thumbv7em-none-eabihf/release/uav-fc-mcu" >&2 || true
    else
        cat "$work/build.log" >&2
        echo "error: the image did not build" >&2
    fi
    exit 1
fi
elf="$mcu/target/thumbv7em-none-eabihf/release/uav-fc-mcu"

echo "==> building the instruction-count plugin" >&2
gcc -shared -fPIC -O2 -Wall -Wextra -Werror -o "$work/libinsn_count.so" \
    tools/qemu-insn-plugin/insn_count.c

qemu() {
    # qemu ARGS... -- runs the image with the mission's command line and extra QEMU args.
    local append="$1"
    shift
    timeout 120 qemu-system-arm -machine netduinoplus2 -cpu cortex-m4 \
        -display none -monitor none -serial null \
        -semihosting-config enable=on,target=native \
        -kernel "$elf" -append "$append" "$@"
}

addr() {
    local a
    a=$(arm-none-eabi-nm "$elf" | awk -v n="$1" '$3 == n { print $1 }')
    [ -n "$a" ] || { echo "error: no symbol $1 in $elf" >&2; exit 1; }
    echo "0x$a"
}

echo "==> stack high-water mark (policy=tour slots=$slots)" >&2
qemu "policy=tour slots=$slots seed=$seed lambda=$lambda trace=0" >"$work/run-tour.txt"
grep -qx "END ok" "$work/run-tour.txt" || { cat "$work/run-tour.txt" >&2; exit 1; }

for p in $policies; do
    for pair in decision slot; do
        echo "==> instructions per $pair: $p" >&2
        qemu "policy=$p slots=$slots seed=$seed lambda=$lambda trace=0" \
            -plugin "$work/libinsn_count.so,begin=$(addr ${pair}_begin),end=$(addr ${pair}_end),out=$work/insn-$p-$pair.json,label=$p-$pair" \
            >"$work/run-$p-$pair.txt"
        grep -qx "END ok" "$work/run-$p-$pair.txt" || { cat "$work/run-$p-$pair.txt" >&2; exit 1; }
    done
done
# QEMU translates deterministically: a second run must count exactly the same.
qemu "policy=tour slots=$slots seed=$seed lambda=$lambda trace=0" \
    -plugin "$work/libinsn_count.so,begin=$(addr decision_begin),end=$(addr decision_end),out=$work/insn-repeat.json,label=tour-decision" \
    >/dev/null

arm-none-eabi-size "$elf" >"$work/size.txt"
arm-none-eabi-size -A "$elf" >"$work/size-A.txt"

python3 - "$work" "$elf" "$json" "$md" "$features" "$slots" "$seed" "$lambda" "$policies" <<'EOF'
import json, sys
work, elf, out_json, out_md, features, slots, seed, lam, policies = sys.argv[1:]
policies = policies.split()

text, data, bss = (int(v) for v in open(f"{work}/size.txt").read().splitlines()[1].split()[:3])
sections = {}
for line in open(f"{work}/size-A.txt").read().splitlines():
    parts = line.split()
    if len(parts) == 3 and parts[0].startswith(".") and not parts[0].startswith(".debug"):
        sections[parts[0]] = int(parts[1])

def fields(line):
    return dict(kv.split("=", 1) for kv in line.split()[1:])

run = open(f"{work}/run-tour.txt").read().splitlines()
stack = fields(next(l for l in run if l.startswith("STACK ")))
state = fields(next(l for l in run if l.startswith("SIZES ")))
decisions = fields(next(l for l in run if l.startswith("DECISIONS ")))

insn = {}
for p in policies:
    insn[p] = {}
    for pair in ("decision", "slot"):
        r = json.load(open(f"{work}/insn-{p}-{pair}.json"))
        r.pop("label")
        insn[p][pair] = r
repeat = json.load(open(f"{work}/insn-repeat.json"))
repeatable = all(repeat[k] == insn["tour"]["decision"][k] for k in ("windows", "total", "min", "max"))
if int(decisions["count"]) != insn["tour"]["decision"]["windows"]:
    sys.exit("error: the plugin counted a different number of decisions than the image made")

doc = {
    "image": elf,
    "target": "thumbv7em-none-eabihf",
    "machine": "qemu-system-arm -machine netduinoplus2 (STM32F405, Cortex-M4F)",
    "features": features,
    "mission": {"slots": int(slots), "seed": int(seed), "lambda": int(lam)},
    "size": {"text": text, "data": data, "bss": bss, "sections": sections},
    "flash_bytes": text + data,
    "static_ram_bytes": data + bss,
    "stack": {
        "high_water_bytes": int(stack["used"]),
        "region_bytes": int(stack["size"]),
        "deepest": "0x" + stack["deepest"],
        "top": "0x" + stack["top"],
    },
    "state_bytes": {k: int(v) for k, v in state.items()},
    "instructions": insn,
    "instructions_repeatable": repeatable,
}
json.dump(doc, open(out_json, "w"), indent=2)

md = []
md.append(f"MCU image footprint (release{', ' + features if features else ', panic-never'}; "
          f"QEMU netduinoplus2; mission {slots} slots, seed {seed}, lambda {lam})\n")
md.append("| section | bytes |")
md.append("|---|---:|")
md.append(f"| .text (code + rodata + vectors) | {text} |")
md.append(f"| .data | {data} |")
md.append(f"| .bss | {bss} |")
md.append(f"| flash (text + data) | {text + data} |")
md.append(f"| stack high-water mark | {stack['used']} (of {stack['size']}) |")
md.append("")
md.append("| policy | instructions / decision: mean | min | max | instructions / fleet slot: mean | min | max |")
md.append("|---|---:|---:|---:|---:|---:|---:|")
for p in policies:
    d, s = insn[p]["decision"], insn[p]["slot"]
    md.append(f"| {p} | {d['mean']:.0f} | {d['min']} | {d['max']} | {s['mean']:.0f} | {s['min']} | {s['max']} |")
md.append("")
flash_state = {"deployment_postcard"}
md.append(f"Decisions counted: {insn['tour']['decision']['windows']} (tour); "
          f"repeatable run to run: {'yes' if repeatable else 'NO'}. State on the stack "
          "(included in the high-water mark): "
          + ", ".join(f"{k} {v} B" for k, v in state.items() if k not in flash_state)
          + f"; embedded deployment (flash): {state.get('deployment_postcard', '?')} B postcard.")
open(out_md, "w").write("\n".join(md) + "\n")
print("\n".join(md))
EOF
echo "wrote $json and $md" >&2

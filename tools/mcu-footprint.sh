#!/usr/bin/env bash
# Footprint of the MCU image (firmware-sim/mcu, release, panic-never) on the STM32F405 under
# QEMU netduinoplus2: flash and RAM (.text/.data/.bss from arm-none-eabi-size), the stack
# high-water mark (stack painted at reset, scanned at the end of the mission), RAM =
# .data + .bss + stack, and guest instructions per decision and per fleet slot (QEMU TCG
# plugin tools/qemu-insn-plugin/insn_count.c between the image's marker functions), for
#
#   default        the image as the suite builds it (baselines + the committed int8 fixture,
#                  hidden 32,32): every policy;
#   paper-S        + the paper-size network (57-64-128-256-128-128-130) of scheme S, policy=dqn;
#   compact-S      + a compact network (hidden 128,128), policy=dqn;
#   small-S        + a small network (hidden 64,64), policy=dqn (against the compact
#                  targets: the network that fits a 64 KiB flash part);
#   *-dqn-only     the same without the baselines (--no-default-features): the flight image;
#
# for each integer scheme S in SCHEMES (default "int8 16x8": int8 weights with int8 or 16-bit
# activations); and on the two cores without an FPU, each with the committed (64,64) int8
# fixture (host-trainer/tests/fixtures/fixture-h64.bin) and every policy:
#
#   m3-h64-int8    Cortex-M3 (thumbv7m-none-eabi), QEMU mps2-an385;
#   m0-h64-int8    Cortex-M0 (thumbv6m-none-eabi), QEMU microbit (nRF51822);
#
# (SMALL_CORES=none leaves them out).
#
# The network blobs are `host-trainer export` files for the image's scenario
# (firmware-sim/mcu/scenarios/paper-seed1.json = host-trainer/tests/fixtures/paper-seed1.json);
# their weights' quality does not matter for size and instruction counts. A missing run is
# trained (about a minute each on 2 cores) with
#   cargo run --release -p host-trainer -- train --scenario host-trainer/tests/fixtures/paper-seed1.json \
#       --lambda 25 --out runs/mcu-paper --slots 20000 --seed 1 --no-replay-checkpoint
# (and `--hidden 128,128` into runs/mcu-compact, `--hidden 64,64` into runs/mcu-small), and
# a missing blob exported from it with
#   cargo run --release -p host-trainer -- export --checkpoint runs/mcu-paper --scheme S \
#       --out runs/mcu-paper-S.bin --calib-episodes 5 --eval-episodes 5 --missions 1
#
# Writes target/mcu-footprint.json and target/mcu-footprint.md (the tables, also printed).
#
#   tools/mcu-footprint.sh                      # default mission: 2000 slots, seed 1, lambda 25
#   SCHEMES=16x8 tools/mcu-footprint.sh        # one scheme only
#   NETWORKS=none tools/mcu-footprint.sh        # the default image only (no blobs needed)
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
networks="${NETWORKS:-paper compact small}"
small_cores="${SMALL_CORES:-m3 m0}"
[ "$small_cores" = none ] && small_cores=""
# The core of the images built next (target, QEMU machine and cpu): the Cortex-M4F unless set.
core_target=thumbv7em-none-eabihf
core_machine=netduinoplus2
core_cpu=cortex-m4
[ "$networks" = none ] && networks=""
schemes="${SCHEMES:-int8 16x8}"
baselines="tour ga nn rw"
work="$mcu/target/footprint"
json=target/mcu-footprint.json
md=target/mcu-footprint.md

for tool in qemu-system-arm arm-none-eabi-size arm-none-eabi-nm arm-none-eabi-objdump gcc python3; do
    command -v "$tool" >/dev/null || {
        echo "error: $tool not found (apt-get install qemu-system-arm binutils-arm-none-eabi gcc python3)" >&2
        exit 1
    }
done
mkdir -p "$work" target
rm -f "$work"/*.json "$work"/*.txt "$work"/images.list

# make_blob NAME HIDDEN SCHEME OUT: trains runs/mcu-NAME if it is missing and exports its
# blob of SCHEME to OUT.
make_blob() {
    local name="$1" hidden="$2" scheme="$3" out="$4"
    if [ ! -d "runs/mcu-$name" ]; then
        echo "==> runs/mcu-$name missing: training it (hidden ${hidden:-paper size})" >&2
        cargo run --release --quiet -p host-trainer -- train \
            --scenario host-trainer/tests/fixtures/paper-seed1.json --lambda 25 \
            --out "runs/mcu-$name" --slots 20000 --seed 1 --no-replay-checkpoint \
            ${hidden:+--hidden "$hidden"} >&2
    fi
    echo "==> exporting $out ($scheme)" >&2
    cargo run --release --quiet -p host-trainer -- export --checkpoint "runs/mcu-$name" \
        --scheme "$scheme" --out "$out" --calib-episodes 5 --eval-episodes 5 --missions 1 >&2
}

# build NAME BLOB FEATURES...: the release image with BLOB embedded, copied to $work/NAME.elf.
build() {
    local name="$1" blob="$2"
    shift 2
    local feats="$*"
    feats="${feats:+$feats${features:+,}}$features"
    echo "==> building image $name (blob $blob${feats:+, features $feats})" >&2
    local log="$work/build-$name.log"
    local args=(build --release --quiet --target "$core_target")
    [ -n "$feats" ] && args+=(--features "$feats")
    [ "${NO_DEFAULT:-0}" = 1 ] && args+=(--no-default-features)
    if ! (cd "$mcu" && env -u RUSTFLAGS -u CARGO_ENCODED_RUSTFLAGS -u UAV_MCU_SCENARIO \
        MCU_MODEL_BLOB="$root/$blob" CARGO_TARGET_DIR="$root/$mcu/target" \
        cargo "${args[@]}") 2>"$log"; then
        if grep -q mcu_panic_is_reachable "$log"; then
            echo "error: the panic-never image $name does not link: a panic is reachable. The call sites:" >&2
            local rep=(build --release --quiet --target "$core_target" --features "${feats:+$feats,}panic-report")
            [ "${NO_DEFAULT:-0}" = 1 ] && rep+=(--no-default-features)
            (cd "$mcu" && env -u RUSTFLAGS -u CARGO_ENCODED_RUSTFLAGS -u UAV_MCU_SCENARIO \
                MCU_MODEL_BLOB="$root/$blob" CARGO_TARGET_DIR="$root/$mcu/target" \
                cargo "${rep[@]}") >&2
            python3 tools/mcu-panic-sites.py "$mcu/target/$core_target/release/uav-fc-mcu" >&2 || true
        else
            cat "$log" >&2
            echo "error: the image $name did not build" >&2
        fi
        exit 1
    fi
    cp "$mcu/target/$core_target/release/uav-fc-mcu" "$work/$name.elf"
    echo "$core_target $core_machine" >"$work/core-$name.txt"
    arm-none-eabi-size "$work/$name.elf" >"$work/size-$name.txt"
    arm-none-eabi-size -A "$work/$name.elf" >"$work/size-A-$name.txt"
    arm-none-eabi-objdump -d --no-show-raw-insn -C "$work/$name.elf" >"$work/disasm-$name.txt"
}

qemu() {
    # qemu ELF APPEND [QEMU ARGS...]: runs the image with the mission's command line.
    local elf="$1" append="$2"
    shift 2
    timeout 300 qemu-system-arm -machine "$core_machine" -cpu "$core_cpu" \
        -display none -monitor none -serial null \
        -semihosting-config enable=on,target=native \
        -kernel "$elf" -append "$append" "$@"
}

addr() {
    local a
    a=$(arm-none-eabi-nm "$1" | awk -v n="$2" '$3 == n { print $1 }')
    [ -n "$a" ] || { echo "error: no symbol $2 in $1" >&2; exit 1; }
    echo "0x$a"
}

# measure NAME POLICIES...: per policy, one run counting instructions per decision (its
# report gives the stack high-water mark and the sizes) and one per fleet slot.
measure() {
    local name="$1"
    shift
    local elf="$work/$name.elf"
    echo "$name $*" >>"$work/images.list"
    for p in "$@"; do
        for pair in decision slot; do
            echo "==> $name: instructions per $pair, policy=$p" >&2
            qemu "$elf" "policy=$p slots=$slots seed=$seed lambda=$lambda trace=0" \
                -plugin "$work/libinsn_count.so,begin=$(addr "$elf" ${pair}_begin),end=$(addr "$elf" ${pair}_end),out=$work/insn-$name-$p-$pair.json,label=$p-$pair" \
                >"$work/run-$name-$p-$pair.txt"
            grep -qx "END ok" "$work/run-$name-$p-$pair.txt" || {
                cat "$work/run-$name-$p-$pair.txt" >&2
                exit 1
            }
        done
    done
}

echo "==> building the instruction-count plugin" >&2
gcc -shared -fPIC -O2 -Wall -Wextra -Werror -o "$work/libinsn_count.so" \
    tools/qemu-insn-plugin/insn_count.c

build default host-trainer/tests/fixtures/fixture-h32.bin
measure default $baselines dqn
# QEMU translates deterministically: a second run must count exactly the same.
qemu "$work/default.elf" "policy=tour slots=$slots seed=$seed lambda=$lambda trace=0" \
    -plugin "$work/libinsn_count.so,begin=$(addr "$work/default.elf" decision_begin),end=$(addr "$work/default.elf" decision_end),out=$work/insn-repeat.json,label=tour-decision" \
    >/dev/null

for net in $networks; do
    case "$net" in
        paper) hidden="" ;;
        compact) hidden="128,128" ;;
        small) hidden="64,64" ;;
        *) echo "error: unknown network $net (paper, compact, small)" >&2; exit 1 ;;
    esac
    for scheme in $schemes; do
        case "$scheme" in
            int8 | 16x8) ;;
            *) echo "error: unknown scheme $scheme (int8, 16x8)" >&2; exit 1 ;;
        esac
        blob="runs/mcu-$net-$scheme.bin"
        if [ -f "$blob" ] && ! cargo run --release --quiet -p tools --bin policy-inspect -- "$blob" \
            >/dev/null 2>&1; then
            # A blob of an older format (or damaged): export it again.
            echo "==> $blob is not readable by this build: exporting it again" >&2
            rm -f "$blob"
        fi
        [ -f "$blob" ] || make_blob "$net" "$hidden" "$scheme" "$blob"
        build "$net-$scheme" "$blob"
        measure "$net-$scheme" dqn
        NO_DEFAULT=1 build "$net-$scheme-dqn-only" "$blob"
        measure "$net-$scheme-dqn-only" dqn
    done
done

for c in $small_cores; do
    case "$c" in
        m3) core_target=thumbv7m-none-eabi core_machine=mps2-an385 core_cpu=cortex-m3 ;;
        m0) core_target=thumbv6m-none-eabi core_machine=microbit core_cpu=cortex-m0 ;;
        *) echo "error: unknown small core $c (m3, m0)" >&2; exit 1 ;;
    esac
    build "$c-h64-int8" host-trainer/tests/fixtures/fixture-h64.bin
    measure "$c-h64-int8" $baselines dqn
done

python3 - "$work" "$json" "$md" "$features" "$slots" "$seed" "$lambda" <<'EOF'
import json, re, sys
work, out_json, out_md, features, slots, seed, lam = sys.argv[1:]

KIB = 1024
# The issue's targets: flash and RAM (.data + .bss + stack) per network.
# "small" (hidden 64,64) is measured against the compact targets: what fits a 64 KiB part.
TARGETS = {"paper": (192 * KIB, 24 * KIB), "compact": (64 * KIB, 8 * KIB),
           "small": (64 * KIB, 8 * KIB), "m0": (128 * KIB, 12 * KIB),
           "m3": (128 * KIB, 12 * KIB)}

def fields(line):
    return dict(kv.split("=", 1) for kv in line.split()[1:] if "=" in kv)

def line(run, tag):
    return next((fields(l) for l in run if l.startswith(tag + " ")), None)

def frames(name, top=12):
    """Static stack frames from the prologues (push, vpush, sub sp), largest first."""
    size, fn = {}, None
    for l in open(f"{work}/disasm-{name}.txt"):
        m = re.match(r"^[0-9a-f]+ <(.*)>:$", l)
        if m:
            fn = m.group(1)
            continue
        if fn is None:
            continue
        m = re.search(r"\tsub(?:\.w|w)?\s+sp, (?:sp, )?#(\d+)", l)
        if m:
            size[fn] = size.get(fn, 0) + int(m.group(1))
        m = re.search(r"\t(?:push(?:\.w)?|stmdb(?:\.w)?\s+sp!,)\s*\{([^}]*)\}", l)
        if m:
            size[fn] = size.get(fn, 0) + 4 * len(m.group(1).split(","))
        m = re.search(r"\tvpush\s+\{([^}]*)\}", l)
        if m:
            n = 0
            for r in m.group(1).split(","):
                r = r.strip()
                a, _, b = r.partition("-")
                n += (int(b[1:]) - int(a[1:]) + 1) if b else 1
            size[fn] = size.get(fn, 0) + (8 if m.group(1).strip().startswith("d") else 4) * n
    big = sorted(size.items(), key=lambda kv: -kv[1])[:top]
    return [{"function": f, "bytes": b} for f, b in big]

images = {}
for entry in open(f"{work}/images.list").read().splitlines():
    name, *policies = entry.split()
    text, data, bss = (int(v) for v in open(f"{work}/size-{name}.txt").read().splitlines()[1].split()[:3])
    sections = {}
    for l in open(f"{work}/size-A-{name}.txt").read().splitlines():
        parts = l.split()
        if len(parts) == 3 and parts[0].startswith(".") and not parts[0].startswith(".debug"):
            sections[parts[0]] = int(parts[1])
    target, machine = open(f"{work}/core-{name}.txt").read().split()
    img = {
        "target": target,
        "machine": machine,
        "size": {"text": text, "data": data, "bss": bss, "sections": sections},
        "flash_bytes": text + data,
        "static_ram_bytes": data + bss,
        "policies": {},
        "largest_stack_frames": frames(name),
    }
    for p in policies:
        run = open(f"{work}/run-{name}-{p}-decision.txt").read().splitlines()
        st, sizes, dec = line(run, "STACK"), line(run, "SIZES"), line(run, "DECISIONS")
        model = line(run, "MODEL")
        layers = [fields(l) for l in run if l.startswith("LAYER ")]
        r = {"stack": {"high_water_bytes": int(st["used"]), "region_bytes": int(st["size"])},
             "ram_bytes": data + bss + int(st["used"]), "decisions": int(dec["count"])}
        for pair in ("decision", "slot"):
            j = json.load(open(f"{work}/insn-{name}-{p}-{pair}.json"))
            j.pop("label")
            r[f"instructions_per_{pair}"] = j
        if int(dec["count"]) != r["instructions_per_decision"]["windows"]:
            sys.exit(f"error: {name}/{p}: the plugin counted another number of decisions than the image made")
        if model:
            macs = int(model["macs"])
            r["model"] = {"kind": model["kind"], "blob_bytes": int(model["bytes"]),
                          "crc": model["crc"], "macs_per_decision": macs,
                          "layers": [[int(l["in"]), int(l["out"])] for l in layers]}
            d = r["instructions_per_decision"]
            r["instructions_per_mac"] = {k: d[k] / macs for k in ("mean", "min", "max")}
        img["policies"][p] = r
        img["state_bytes"] = {k: int(v) for k, v in sizes.items()}
    images[name] = img

repeat = json.load(open(f"{work}/insn-repeat.json"))
base = images["default"]["policies"]["tour"]["instructions_per_decision"]
repeatable = all(repeat[k] == base[k] for k in ("windows", "total", "min", "max"))

networks = {}
for net, (flash_t, ram_t) in TARGETS.items():
    variants = [n for n in images if n.split("-")[0] == net]
    if not variants:
        continue
    networks[net] = {}
    for variant in variants:
        img = images[variant]
        d = img["policies"]["dqn"]
        networks[net][variant] = {
            "flash_bytes": img["flash_bytes"], "ram_bytes": d["ram_bytes"],
            "flash_target_bytes": flash_t, "ram_target_bytes": ram_t,
            "flash_ok": img["flash_bytes"] <= flash_t, "ram_ok": d["ram_bytes"] <= ram_t,
        }

doc = {
    "target": "thumbv7em-none-eabihf (the m0-/m3- images: their own, see images)",
    "machine": "qemu-system-arm -machine netduinoplus2 (STM32F405, Cortex-M4F); microbit, mps2-an385",
    "features": features,
    "mission": {"slots": int(slots), "seed": int(seed), "lambda": int(lam)},
    "images": images,
    "targets": networks,
    "instructions_repeatable": repeatable,
}
json.dump(doc, open(out_json, "w"), indent=2)

md = []
md.append(f"MCU image footprint (release, {features or 'panic-never'}; QEMU netduinoplus2 unless named; "
          f"mission {slots} slots, seed {seed}, lambda {lam}). RAM = .data + .bss + stack "
          "high-water mark (painted stack).\n")
md.append("| image | machine | .text | .data | .bss | flash | blob | stack | RAM | flash target | RAM target |")
md.append("|---|---|---:|---:|---:|---:|---:|---:|---:|---|---|")
for name, img in images.items():
    s = img["size"]
    dqn = img["policies"].get("dqn")
    stack = max(p["stack"]["high_water_bytes"] for p in img["policies"].values())
    ram = s["data"] + s["bss"] + stack
    blob = dqn["model"]["blob_bytes"] if dqn else 0
    net = name.split("-")[0]
    tf = tr = ""
    if net in TARGETS:
        ft, rt = TARGETS[net]
        tf = f"{'ok' if img['flash_bytes'] <= ft else 'MISSED'} (<= {ft // KIB} KiB)"
        tr = f"{'ok' if ram <= rt else 'MISSED'} (<= {rt // KIB} KiB)"
    md.append(f"| {name} | {img['machine']} | {s['text']} | {s['data']} | {s['bss']} | {img['flash_bytes']} | "
              f"{blob} | {stack} | {ram} | {tf} | {tr} |")
md.append("")
md.append("| image | policy | instructions / decision: mean | min | max | MACs | instructions / MAC | "
          "instructions / fleet slot: mean | min | max |")
md.append("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|")
for name, img in images.items():
    for p, r in img["policies"].items():
        d, s = r["instructions_per_decision"], r["instructions_per_slot"]
        macs = r.get("model", {}).get("macs_per_decision")
        ipm = f"{r['instructions_per_mac']['mean']:.2f}" if macs else ""
        md.append(f"| {name} | {p} | {d['mean']:.0f} | {d['min']} | {d['max']} | {macs or ''} | {ipm} | "
                  f"{s['mean']:.0f} | {s['min']} | {s['max']} |")
md.append("")
st = images["default"]["state_bytes"]
md.append(f"Decisions counted: {images['default']['policies']['tour']['decisions']} (tour); repeatable "
          f"run to run: {'yes' if repeatable else 'NO'}. State (bytes): "
          + ", ".join(f"{k} {v}" for k, v in st.items()) + ".")
md.append("")
for name in images:
    if name.endswith("dqn-only"):
        continue
    fr = ", ".join(f"{f['function']} {f['bytes']}" for f in images[name]["largest_stack_frames"][:8])
    md.append(f"Largest stack frames ({name}, bytes): {fr}.")
open(out_md, "w").write("\n".join(md) + "\n")
print("\n".join(md))
EOF
echo "wrote $json and $md" >&2

#!/usr/bin/env bash
# The whole test suite, on a fresh machine: installs what it needs (bare-metal targets,
# a Python venv with pymavlink for the MAVLink referee), then runs each named step.
set -euo pipefail
cd "$(dirname "$0")/.."

step() { printf '\n==> %s\n' "$*"; }

step "toolchain: bare-metal targets, rustfmt, clippy"
rustup target add thumbv7em-none-eabihf thumbv7m-none-eabi thumbv6m-none-eabi >/dev/null
rustup component add rustfmt clippy >/dev/null 2>&1 || true

step "python referee venv (pymavlink; MAVProxy, the ground station of the live-stream test)"
if [ ! -x .venv/bin/python ] || ! .venv/bin/python -c 'import pymavlink' 2>/dev/null; then
    python3 -m venv .venv
    .venv/bin/pip install --quiet --disable-pip-version-check pymavlink==2.4.50
fi
# MAVProxy without its optional GUI/map dependencies (wxPython, OpenCV, VTK: over 1 GB);
# headless (--daemon) it needs only pymavlink, pyserial and lxml.
if [ ! -x .venv/bin/mavproxy.py ]; then
    .venv/bin/pip install --quiet --disable-pip-version-check --no-deps MAVProxy==1.8.75
    .venv/bin/pip install --quiet --disable-pip-version-check pyserial lxml
fi
export WIRE_REFEREE_PYTHON="$PWD/.venv/bin/python"
export WIRE_REFEREE_REQUIRED=1
export MAVPROXY_REQUIRED=1

step "MCU image tools: qemu-system-arm, binutils-arm-none-eabi, gcc, thumbv7em-none-eabihf"
# For tests/tests/mcu_qemu.rs (the Cortex-M4F image under QEMU) and tools/mcu-footprint.sh.
# A no-op when everything is installed already.
if ! command -v qemu-system-arm >/dev/null || ! command -v arm-none-eabi-size >/dev/null \
    || ! command -v gcc >/dev/null; then
    sudo=""
    [ "$(id -u)" -eq 0 ] || sudo="sudo"
    $sudo apt-get update -qq
    $sudo apt-get install -y -qq qemu-system-arm binutils-arm-none-eabi gcc >/dev/null
fi
rustup target list --installed | grep -qx thumbv7em-none-eabihf \
    || rustup target add thumbv7em-none-eabihf >/dev/null
# Missing MCU tools now fail the MCU tests instead of skipping them.
export MCU_TESTS_REQUIRED=1

step "Slurm: slurm-wlm and munge (host-trainer/tests/slurm.rs runs a one-node cluster on localhost)"
# A no-op when installed (about 40 s otherwise). The cluster runs as root (tools/slurm/cluster.sh).
if ! command -v sbatch >/dev/null || [ ! -x /usr/sbin/munged ]; then
    sudo=""
    [ "$(id -u)" -eq 0 ] || sudo="sudo"
    $sudo apt-get update -qq
    $sudo env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq slurm-wlm munge >/dev/null
fi
# Missing Slurm (or not running as root) now fails the Slurm test instead of skipping it.
export SLURM_TESTS_REQUIRED=1

step "defmt-print (decodes the defmt variant of the MCU image in tests/tests/mcu_qemu.rs)"
# A no-op when installed; otherwise built from crates.io (a few minutes on 2 cores). defmt-print 1.x
# reads the defmt 1 wire format of the image (firmware-sim/mcu/Cargo.lock).
command -v defmt-print >/dev/null || cargo install --locked --quiet defmt-print
export MCU_DEFMT_REQUIRED=1
# The AVX2 int8 kernel test needs an AVX2 CPU: required wherever the CPU reports one.
if [ "$(uname -m)" = x86_64 ] && grep -qw avx2 /proc/cpuinfo; then
    export POLICY_CORE_AVX2_REQUIRED=1
fi

step "MCU image (firmware-sim/mcu, its own workspace): cargo fmt --check, clippy -D warnings"
(cd firmware-sim/mcu && cargo fmt -- --check \
    && cargo clippy --release -- -D warnings \
    && cargo clippy --release --features defmt -- -D warnings \
    && cargo clippy --release --features fast-math -- -D warnings \
    && cargo clippy --release --features uart-link -- -D warnings \
    && cargo clippy --release --target thumbv7m-none-eabi -- -D warnings \
    && cargo clippy --release --target thumbv6m-none-eabi -- -D warnings)

step "cargo fmt --check"
cargo fmt --all -- --check

step "clippy -D warnings (host workspace, default features; host-trainer with the burn engine)"
cargo clippy --workspace --all-targets --release -- -D warnings
cargo clippy -p host-trainer --all-targets --release --features burn -- -D warnings

step "firmware-sim's normal dependencies hold no trainer, burn, gemm or pathfinding"
if cargo tree -p firmware-sim -e normal --prefix none | grep -E '^(host-trainer|burn|gemm|pathfinding) '; then
    echo "error: firmware-sim depends on the crates above" >&2
    exit 1
fi

step "clippy -D warnings (policy-core on thumbv7em-none-eabihf)"
cargo clippy -p policy-core --release --target thumbv7em-none-eabihf -- -D warnings
cargo clippy -p policy-core --release --target thumbv7m-none-eabi -- -D warnings
cargo clippy -p policy-core --release --target thumbv6m-none-eabi -- -D warnings

step "policy-core builds for thumbv7em-none-eabihf and thumbv6m-none-eabi (no_std)"
cargo build -p policy-core --release --target thumbv7em-none-eabihf
cargo build -p policy-core --release --target thumbv6m-none-eabi

step "tests (unit, property, integration, pymavlink referee; burn engine against the native one)"
mkdir -p target
cargo test --workspace --release --features host-trainer/burn 2>&1 | tee target/test.log
# Every skip prints `SKIPPED: ...` to the real stderr (libtest does not capture it). With the
# variables above none may remain, except the AVX2 test on a CPU without AVX2.
skipped=$(grep '^SKIPPED: ' target/test.log || true)
if [ -z "${POLICY_CORE_AVX2_REQUIRED:-}" ]; then
    skipped=$(printf '%s\n' "$skipped" | grep -v 'test_avx2_.*_equals_portable' || true)
fi
if [ -n "$skipped" ]; then
    printf 'error: tests were skipped:\n%s\n' "$skipped" >&2
    exit 1
fi

step "fuzz targets: MAVLink decoder, model blob and telemetry view (cargo-fuzz on nightly, \${FUZZ_SECONDS:-60} s each)"
# Bounded runs: any crash libFuzzer finds fails the suite (its input lands in fuzz/artifacts/).
rustup toolchain list | grep -q '^nightly' || rustup toolchain install nightly --profile minimal
command -v cargo-fuzz >/dev/null || cargo install --locked --quiet cargo-fuzz
(cd fuzz && for target in fuzz_decoder fuzz_blob fuzz_telemetry; do
    cargo +nightly fuzz run "$target" -- -max_total_time="${FUZZ_SECONDS:-60}" 2>&1 | tail -n 3
done)

step "docs build without warnings"
RUSTDOCFLAGS="-D warnings" cargo doc -p policy-core --no-deps --release >/dev/null

echo
echo "all test steps passed"

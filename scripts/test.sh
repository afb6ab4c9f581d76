#!/usr/bin/env bash
# The whole test suite, on a fresh machine: installs what it needs (bare-metal targets,
# a Python venv with pymavlink for the MAVLink referee), then runs each named step.
set -euo pipefail
cd "$(dirname "$0")/.."

step() { printf '\n==> %s\n' "$*"; }

step "toolchain: bare-metal targets, rustfmt, clippy"
rustup target add thumbv7em-none-eabihf thumbv6m-none-eabi >/dev/null
rustup component add rustfmt clippy >/dev/null 2>&1 || true

step "python referee venv (pymavlink)"
if [ ! -x .venv/bin/python ] || ! .venv/bin/python -c 'import pymavlink' 2>/dev/null; then
    python3 -m venv .venv
    .venv/bin/pip install --quiet --disable-pip-version-check pymavlink
fi
export WIRE_REFEREE_PYTHON="$PWD/.venv/bin/python"
export WIRE_REFEREE_REQUIRED=1

step "cargo fmt --check"
cargo fmt --all -- --check

step "clippy -D warnings (host workspace)"
cargo clippy --workspace --all-targets --release -- -D warnings

step "clippy -D warnings (policy-core on thumbv7em-none-eabihf)"
cargo clippy -p policy-core --release --target thumbv7em-none-eabihf -- -D warnings

step "policy-core builds for thumbv7em-none-eabihf and thumbv6m-none-eabi (no_std)"
cargo build -p policy-core --release --target thumbv7em-none-eabihf
cargo build -p policy-core --release --target thumbv6m-none-eabi

step "tests (unit, property, integration, pymavlink referee)"
cargo test --workspace --release

step "docs build without warnings"
RUSTDOCFLAGS="-D warnings" cargo doc -p policy-core --no-deps --release >/dev/null

echo
echo "all test steps passed"

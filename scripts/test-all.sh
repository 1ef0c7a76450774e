#!/usr/bin/env bash
# Runs every test of ubk, installing what it needs first (idempotent). This is the README's
# test command and what CI (.ci/run) calls. Run it from anywhere.
set -euo pipefail
cd "$(dirname "$0")/.."
step() { printf '\n==> %s\n' "$*"; }

step "set-up: system packages and the Rust target"
bash scripts/setup.sh

step "format"
cargo fmt --all --check

step "clippy (host workspace)"
cargo clippy --workspace --all-targets --locked -- -D warnings

step "docs"
RUSTDOCFLAGS="-D warnings" cargo doc --workspace --no-deps --locked

step "tests (host workspace)"
cargo test --workspace --locked

step "tracker: screenshot under Xvfb, checked to show the body"
bash host/ubk-tracker/scripts/screenshot.sh

step "no_std gate: the shared crates for the Cortex-M3"
cargo build --locked -p ubk-core --no-default-features --features libm --target thumbv7m-none-eabi
cargo build --locked -p ubk-proto -p ubk-drivers --target thumbv7m-none-eabi

step "firmware: node tests, both boards with the size budget, QEMU vs host fusion, M3 cost"
bash firmware/scripts/ci.sh

step "fuzz: the ubk-proto decoder for 60 s (cargo-fuzz on nightly)"
bash scripts/fuzz-proto.sh 60

echo
echo "all tests passed"

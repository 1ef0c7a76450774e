#!/usr/bin/env bash
# Firmware CI (issue 5): the node logic on the host, both boards built in release with a size
# check against the STM32F103C8 budget, the QEMU board checked bit for bit against the host's
# fusion with a command round trip, and the Cortex-M3 cost figures.
#
# Needs: the thumbv7m-none-eabi target, qemu-system-arm, gcc (scripts/setup.sh installs them).
# Input of the QEMU runs: the first 20 s of BROAD trial 21 from ../shared/data/broad (read at
# run time, resampled to 200 Hz, magnetometer at 50 Hz, quantised to the board's raw counts),
# or synthetic motion when that folder is absent.
set -euo pipefail
cd "$(dirname "$0")/.."
fw=$PWD
repo=$(cd .. && pwd)
host=$(rustc -vV | sed -n 's/^host: //p')
# The firmware's own target dir (firmware/target, git-ignored); the host workspace keeps
# whatever the caller uses.
host_target=${CARGO_TARGET_DIR:-$repo/target}
export CARGO_TARGET_DIR=$fw/target
step() { printf '\n==> firmware: %s\n' "$*"; }

step "format"
# The firmware packages only (`--all` would also take the path dependencies in crates/).
cargo fmt --check -p ubk-board-bluepill -p ubk-board-qemu
(cd "$repo" && cargo fmt --check -p ubk-node)

# ubk-node (crates/ubk-node) is a host-workspace crate, like ubk-core: the simulator runs it
# too. It is tested there, on the host, and built here for the boards.
step "node logic on the host ($host)"
(cd "$repo" && CARGO_TARGET_DIR=$host_target cargo test --locked -p ubk-node)

step "clippy"
(cd "$repo" && CARGO_TARGET_DIR=$host_target \
  cargo clippy --locked -p ubk-node --all-targets -- -D warnings)
# One invocation per board: built together, cargo would unify the blue pill's device
# features (its interrupt vector table) into the QEMU board.
cargo clippy --locked --release -p ubk-board-bluepill -- -D warnings
cargo clippy --locked --release -p ubk-board-qemu -- -D warnings

step "build both boards (release)"
cargo build --locked --release -p ubk-board-bluepill
cargo build --locked --release -p ubk-board-qemu
elf_dir=$fw/target/thumbv7m-none-eabi/release
size "$elf_dir/ubk-bluepill" "$elf_dir/ubk-qemu" "$elf_dir/ubk-qemu-bench"

step "QEMU board against the host's fusion, and a command round trip"
(cd "$repo" && CARGO_TARGET_DIR=$host_target UBK_FIRMWARE_QEMU_ELF=$elf_dir/ubk-qemu \
  cargo test --locked -p ubk-e2e --test firmware_qemu -- --ignored --nocapture)

step "cost on the Cortex-M3 and the STM32F103C8 budget (ubk bench firmware)"
out=$(cd "$repo" && CARGO_TARGET_DIR=$host_target cargo run --locked -q -p ubk-cli -- bench firmware --no-build)
printf '%s\n' "$out"
json=$(printf '%s\n' "$out" | tail -n 1)
field() { printf '%s' "$json" | sed -n "s/.*\"$1\":\([0-9.]*\).*/\1/p" | cut -d. -f1; }
flash=$(field flash_bytes)
ram=$(field ram_bytes)
if [ -z "$flash" ] || [ -z "$ram" ]; then
  echo "no size figures in the bench output" >&2
  exit 1
fi
if [ "$flash" -gt $((48 * 1024)) ]; then
  echo "STM32F103C8 flash $flash B exceeds the 48 KiB budget" >&2
  exit 1
fi
if [ "$ram" -gt $((12 * 1024)) ]; then
  echo "STM32F103C8 RAM $ram B (statics + measured stack) exceeds the 12 KiB budget" >&2
  exit 1
fi
echo "firmware: flash $flash B <= 49152, RAM $ram B <= 12288"

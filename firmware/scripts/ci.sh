#!/usr/bin/env bash
# Firmware CI (issue 5): the node logic on the host, both boards built in release with a size
# check against the STM32F103C8 budget, the QEMU board checked bit for bit against the host's
# fusion with a command round trip, and the Cortex-M3 cost figures.
#
# Usage: ci.sh [all|boards|qemu|bench|host]   (default: all)
#   boards  needs only the firmware's own workspace: format, clippy, both boards built in
#           release with their sizes.
#   qemu    needs the boards and the host workspace: the QEMU board against the host's fusion.
#   bench   needs the boards and the `ubk` binary: `ubk bench firmware` with the budget check
#           (UBK_BIN names a built binary; otherwise cargo builds it).
#   host    qemu, then bench.
#   all     boards, the node's tests and clippy on the host, then host. (The node is a
#           host-workspace member: scripts/test-all.sh has tested and linted it with the
#           workspace already, so it asks for the other parts alone: boards and bench in the
#           background while the host's tests run, qemu after them.)
#
# Host-side builds select the whole workspace (`--workspace`), so that cargo unifies the
# dependencies' features as `cargo test --workspace` does and reuses what that built,
# instead of compiling ubk-host and its dependencies again for one package's features.
#
# Needs: the thumbv7m-none-eabi target, qemu-system-arm, gcc (scripts/setup.sh installs them).
# Input of the QEMU runs: the first 20 s of BROAD trial 21 from ../shared/data/broad (read at
# run time, resampled to 200 Hz, magnetometer at 50 Hz, quantised to the board's raw counts),
# or synthetic motion when that folder is absent.
set -euo pipefail
cd "$(dirname "$0")/.."
part=${1:-all}
case $part in
  all | boards | qemu | bench | host) ;;
  *)
    echo "ci.sh: unknown part '$part' (all, boards, qemu, bench or host)" >&2
    exit 2
    ;;
esac
fw=$PWD
repo=$(cd .. && pwd)
host=$(rustc -vV | sed -n 's/^host: //p')
# The firmware's own target dir (firmware/target, git-ignored); the host workspace keeps
# whatever the caller uses.
host_target=${CARGO_TARGET_DIR:-$repo/target}
export CARGO_TARGET_DIR=$fw/target
elf_dir=$fw/target/thumbv7m-none-eabi/release
step() { printf '\n==> firmware: %s\n' "$*"; }

boards() {
  step "format"
  # The firmware packages only (`--all` would also take the path dependencies in crates/).
  cargo fmt --check -p ubk-board-bluepill -p ubk-board-qemu
  (cd "$repo" && cargo fmt --check -p ubk-node)

  step "clippy and the release build, both boards (warnings are errors)"
  # Clippy runs as the compiler of the boards' own packages (what `cargo clippy` does, in
  # check mode): one compilation lints them and builds them, instead of compiling every
  # crate once to lint and again to build. One invocation per board: built together, cargo
  # would unify the blue pill's device features (its interrupt vector table) into the QEMU
  # board.
  local clippy_driver
  clippy_driver="$(rustc --print sysroot)/bin/clippy-driver"
  for board in ubk-board-bluepill ubk-board-qemu; do
    RUSTC_WORKSPACE_WRAPPER=$clippy_driver \
      CLIPPY_ARGS="-D__CLIPPY_HACKERY__warnings__CLIPPY_HACKERY__" \
      cargo build --locked --release -p "$board"
  done
  size "$elf_dir/ubk-bluepill" "$elf_dir/ubk-qemu" "$elf_dir/ubk-qemu-bench"
}

# ubk-node (crates/ubk-node) is a host-workspace crate, like ubk-core: the simulator runs it
# too. It is tested there, on the host, and built here for the boards.
node_on_host() {
  step "node logic on the host ($host)"
  (cd "$repo" && CARGO_TARGET_DIR=$host_target cargo test --locked -p ubk-node)
  step "clippy (node)"
  (cd "$repo" && CARGO_TARGET_DIR=$host_target \
    cargo clippy --locked -p ubk-node --all-targets -- -D warnings)
}

need_boards() {
  for elf in ubk-qemu ubk-qemu-bench ubk-bluepill; do
    [ -f "$elf_dir/$elf" ] || {
      echo "ci.sh: no $elf_dir/$elf: build the boards first (bash firmware/scripts/ci.sh boards)" >&2
      exit 1
    }
  done
}

qemu() {
  need_boards
  step "QEMU board against the host's fusion, and a command round trip"
  (cd "$repo" && CARGO_TARGET_DIR=$host_target UBK_FIRMWARE_QEMU_ELF=$elf_dir/ubk-qemu \
    cargo test --locked --workspace --test firmware_qemu -- --ignored --nocapture)
}

bench() {
  need_boards
  step "cost on the Cortex-M3 and the STM32F103C8 budget (ubk bench firmware)"
  local ubk=${UBK_BIN:-}
  if [ -z "$ubk" ]; then
    (cd "$repo" && CARGO_TARGET_DIR=$host_target cargo build --locked -q --workspace --bin ubk)
    ubk=$host_target/debug/ubk
  fi
  [ -x "$ubk" ] || {
    echo "ci.sh: no ubk binary at $ubk" >&2
    exit 1
  }
  out=$(cd "$repo" && "$ubk" bench firmware --no-build)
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
}

case $part in
  boards) boards ;;
  qemu) qemu ;;
  bench) bench ;;
  host)
    qemu
    bench
    ;;
  all)
    boards
    node_on_host
    qemu
    bench
    ;;
esac

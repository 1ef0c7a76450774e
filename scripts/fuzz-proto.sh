#!/usr/bin/env bash
# Fuzz ubk-proto's streaming decoder for a bounded time.
#
#   scripts/fuzz-proto.sh [SECONDS]      (default 60)
#
# Needs the nightly toolchain (installed beside the pinned stable) and cargo-fuzz, which
# this script installs with `cargo install` if it is missing (about 1.5 min on 2 cores).
# Crashes land in crates/ubk-proto/fuzz/artifacts/decoder/; the script fails if one is found.
set -euo pipefail

seconds="${1:-60}"
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root/crates/ubk-proto/fuzz"

# "==> " lines mark the steps that scripts/test-all.sh times.
if ! cargo +nightly fuzz --version >/dev/null 2>&1; then
    echo "==> fuzz: install cargo-fuzz"
    cargo install cargo-fuzz --locked
fi

# Its own target dir, so fuzz builds (sanitizer flags) never invalidate the host builds.
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$root/target}/fuzz"
mkdir -p corpus/decoder
# No AddressSanitizer: ubk-proto forbids unsafe code, so its decoder cannot make the memory
# errors ASan finds (panics and overflows are caught without it). Without it the build takes
# half the CPU (33 s against 66 s, 2026-12-18) and the fuzzer tries more inputs per second.
echo "==> fuzz: build the decoder target (nightly, coverage-guided, no sanitizer)"
cargo +nightly fuzz build --sanitizer none decoder
# scripts/test-all.sh builds this in the background while the host's tests run, and holds
# the timed run back until its real-time tests are over (a run frozen half way would be cut
# short: the time limit is wall clock).
if [ -n "${UBK_FUZZ_RUN_GATE:-}" ]; then
    echo "==> fuzz: waits for the real-time tests to end"
    while [ ! -e "$UBK_FUZZ_RUN_GATE" ]; do sleep 1; done
fi
echo "==> fuzz: run for $seconds s"
cargo +nightly fuzz run --sanitizer none decoder corpus/decoder -- \
    -max_total_time="$seconds" -max_len=4096 -print_final_stats=1

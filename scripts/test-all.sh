#!/usr/bin/env bash
# Runs every test of ubk, installing what it needs first (idempotent). This is the README's
# test command and what CI (.ci/run) calls. Run it from anywhere. At the end (also when a
# step fails) it prints how long each step took, so that a slow run says where its time went.
set -euo pipefail
cd "$(dirname "$0")/.."

# Tests that read the shared folder (BROAD trials, the QEMU plugin) or need qemu-system-arm
# skip with a note in a plain `cargo test`; here they must run, so a missing input fails.
export UBK_REQUIRE_SHARED=1

target_dir=${CARGO_TARGET_DIR:-$PWD/target}
now_ms() { echo $(($(date +%s%N) / 1000000)); }
run_start_ms=$(now_ms)
names=()
took_ms=()
current=""
current_start_ms=0
# Sub-steps that the firmware and fuzz scripts announce ("==> …" lines), noted as they pass.
marks=$(mktemp)

end_step() {
  if [ -n "$current" ]; then
    names+=("$current")
    took_ms+=($(($(now_ms) - current_start_ms)))
    current=""
  fi
}
step() {
  end_step
  current="$*"
  current_start_ms=$(now_ms)
  printf '\n==> %s\n' "$*"
}
# Runs "$@" (a script with its own "==> " steps), passing its output through as it comes and
# noting when each of its steps begins. Its stderr joins its stdout, so the notes keep order.
with_substeps() {
  : >"$marks"
  substeps_owner=$current
  "$@" 2>&1 | while IFS= read -r line || [ -n "$line" ]; do
    case $line in
      "==> "*) printf '%s\t%s\n' "$(now_ms)" "${line#==> }" >>"$marks" ;;
    esac
    printf '%s\n' "$line"
  done
  collect_substeps
}
# Turns the noted sub-steps into rows "step<TAB>sub-step<TAB>ms": each lasts until the next
# one begins, the last one until now.
collect_substeps() {
  [ -n "$substeps_owner" ] || return 0
  local end prev_ms="" prev_name="" ms name
  end=$(now_ms)
  while IFS=$'\t' read -r ms name; do
    [ -n "$prev_ms" ] && substeps+=("$substeps_owner"$'\t'"$prev_name"$'\t'$((ms - prev_ms)))
    prev_ms=$ms
    prev_name=$name
  done <"$marks"
  [ -n "$prev_ms" ] && substeps+=("$substeps_owner"$'\t'"$prev_name"$'\t'$((end - prev_ms)))
  substeps_owner=""
}
substeps=()
substeps_owner=""

secs() { printf '%d.%d' $(($1 / 1000)) $((($1 % 1000) / 100)); }
# The table: every step that ran, its sub-steps indented under it, and the total.
report() {
  local rc=$1 failed="" total i name row rest
  [ -n "$current" ] && [ "$rc" -ne 0 ] && failed=$current
  [ -n "$bg_failed" ] && failed=$bg_failed
  bg_stop_all
  collect_substeps
  end_step
  rm -f "$marks"
  total=$(($(now_ms) - run_start_ms))
  echo
  echo "==> time per step (wall clock)"
  printf '  %-72s %8s %6s\n' "step" "secs" "share"
  for i in "${!names[@]}"; do
    name=${names[$i]}
    printf '  %-72s %8s %5d%%%s\n' "${name:0:72}" "$(secs "${took_ms[$i]}")" \
      $((took_ms[i] * 100 / (total > 0 ? total : 1))) "$([ "$name" = "$failed" ] && echo "  FAILED")"
    for row in "${substeps[@]}"; do
      [ "${row%%$'\t'*}" = "$name" ] || continue
      rest=${row#*$'\t'}
      printf '    %-70s %8s\n' "${rest%%$'\t'*}" "$(secs "${rest##*$'\t'}")"
    done
  done
  printf '  %-72s %8s\n' "total" "$(secs "$total")"
}

# Jobs that need none of the host's tests (the boards' release builds, the docs, ubk-host
# without the simulator, the fuzzer) run as two background jobs at low CPU priority, beside
# the host's test build and tests. Each job writes its lines, stamped, to its own log;
# bg_wait prints the log and books the job and its "==> " sub-steps in the table. A job runs
# without the clippy wrapper set below: the firmware, the fuzzer and the docs have their own
# target directories, and the wrapper would only lint (or rebuild) them a second time.
bg_end_marker="==| end of job"
bg_names=()
bg_pids=()
bg_logs=()
bg_starts=()
stamp_lines() {
  while IFS= read -r line || [ -n "$line" ]; do
    printf '%s\t%s\n' "$(now_ms)" "$line"
  done
}
bg_start() {
  local name=$1 log
  shift
  log=$(mktemp)
  bg_names+=("$name")
  bg_logs+=("$log")
  bg_starts+=("$(now_ms)")
  (
    rc=0
    $bg_sched env -u RUSTC_WORKSPACE_WRAPPER -u CLIPPY_ARGS "$@" 2>&1 | stamp_lines || rc=$?
    printf '%s\t%s\n' "$(now_ms)" "$bg_end_marker"
    exit "$rc"
  ) >"$log" &
  bg_pids+=($!)
  printf '\n==> %s: started in the background (idle priority)\n' "$name"
}
# The jobs get the CPU only when nothing else wants it (SCHED_IDLE, and the lowest nice
# level where chrt is missing): they fill the cores the test build leaves idle, and give
# way at once to everything in the foreground.
if chrt --idle 0 true 2>/dev/null; then
  bg_sched="chrt --idle 0 nice -n 19"
else
  bg_sched="nice -n 19"
fi
# Sends `signal` to a process and everything under it, the parent first (a stopped parent
# starts no new child).
signal_tree() {
  local signal=$1 pid=$2 child
  kill "-$signal" "$pid" 2>/dev/null || true
  for child in $(cat /proc/"$pid"/task/*/children 2>/dev/null); do signal_tree "$signal" "$child"; done
}
# Freezes the running jobs while the real-time tests run (even idle-priority compiles take
# the caches and memory bandwidth they share), and lets them go on after.
bg_pause() {
  local pid
  for pid in "${bg_pids[@]}"; do [ -n "$pid" ] && signal_tree STOP "$pid"; done
  return 0
}
bg_resume() {
  local pid
  for pid in "${bg_pids[@]}"; do [ -n "$pid" ] && signal_tree CONT "$pid"; done
  return 0
}
# Files the jobs wait on: the host's test build is done (the M3 cost runs the host's `ubk`),
# and the real-time tests are over (the fuzzer's timed run must not be frozen half way).
gates=$(mktemp -d)
gate_wait() {
  while [ ! -e "$1" ]; do sleep 1; done
}
# Kills a process and everything under it.
kill_tree() {
  local child
  for child in $(cat /proc/"$1"/task/*/children 2>/dev/null); do kill_tree "$child"; done
  kill "$1" 2>/dev/null || true
}
bg_wait() {
  local i=$1 rc=0 end prev_ms="" prev_name="" ms line
  wait "${bg_pids[$i]}" || rc=$?
  # The job ended with its last line (its end marker), not when it was waited for.
  end=$(tail -n 1 "${bg_logs[$i]}" | cut -f 1)
  case $end in '' | *[!0-9]*) end=$(now_ms) ;; esac
  printf '\n==> %s (ran in the background), its output:\n' "${bg_names[$i]}"
  while IFS=$'\t' read -r ms line; do
    [ "$line" = "$bg_end_marker" ] && continue
    printf '%s\n' "$line"
    case $line in
      "==> "*)
        [ -n "$prev_ms" ] && substeps+=("${bg_names[$i]}"$'\t'"$prev_name"$'\t'$((ms - prev_ms)))
        prev_ms=$ms
        prev_name=${line#==> }
        ;;
    esac
  done <"${bg_logs[$i]}"
  [ -n "$prev_ms" ] && substeps+=("${bg_names[$i]}"$'\t'"$prev_name"$'\t'$((end - prev_ms)))
  names+=("${bg_names[$i]}")
  took_ms+=($((end - bg_starts[i])))
  rm -f "${bg_logs[$i]}"
  bg_pids[$i]=""
  if [ "$rc" -ne 0 ]; then
    bg_failed=${bg_names[$i]}
    echo "test-all.sh: ${bg_names[$i]} failed (exit $rc); its output is above" >&2
    return "$rc"
  fi
}
bg_failed=""
# On the way out (a failed step), stop the jobs still running.
bg_stop_all() {
  local pid
  for pid in "${bg_pids[@]}"; do
    [ -n "$pid" ] && kill_tree "$pid" && signal_tree CONT "$pid"
  done
  rm -rf "$gates"
  return 0
}

trap 'report $?' EXIT

step "set-up: system packages and the Rust target"
bash scripts/setup.sh

step "format"
cargo fmt --all --check

# A clean build gains nothing from incremental compilation's bookkeeping.
export CARGO_INCREMENTAL=0

# Clippy runs as the compiler of the workspace's own crates during the test build (this is
# what `cargo clippy` does, in check mode): one compilation both lints them, with warnings
# as errors, and builds the tests, instead of checking every dependency a second time. The
# two variables stay set for every later host-workspace cargo call, which therefore finds
# all of it built. `--all-targets` lints the benches too (the test run runs the default
# targets and the doc tests).
clippy_driver="$(rustc --print sysroot)/bin/clippy-driver"
[ -x "$clippy_driver" ] || {
  echo "test-all.sh: no clippy-driver at $clippy_driver (rustup component add clippy)" >&2
  exit 1
}
export RUSTC_WORKSPACE_WRAPPER=$clippy_driver
export CLIPPY_ARGS="-D__CLIPPY_HACKERY__warnings__CLIPPY_HACKERY__"

export -f gate_wait
# The jobs start before the host's test build, at idle priority: they use the cores it
# leaves idle, and are frozen while the real-time tests on ptys run (run beside those, even
# niced, they made tests/faults.rs lose frames and fail now and then).
# The shared crates' no_std build is the boards' release build: firmware/Cargo.toml takes
# ubk-core with its default features off (libm only), ubk-proto and ubk-drivers with none,
# for the Cortex-M3, which is what a separate `cargo check` of them did (20 s of CPU) until
# 2026-12-18.
# `ubk bench firmware` runs QEMU under an instruction-counting plugin: its figures are
# instruction counts, which the job's low priority does not change.
# ubk-host without its simulator feature: the workspace's builds unify the feature on (the
# tracker and the CLI turn it on), so only this check builds the library, its tests and
# examples without ubk-sim. It runs in the docs' target directory, whose dependencies it
# shares (both are check builds): 40 s of CPU there, 54 s in a directory of its own.
# The jobs' CPU, measured alone (2026-12-18): boards 38 s, docs 174 s, the fuzz build 33 s
# and its run 60 s. Nearly all of it runs after the test build, which keeps both cores busy
# (beside it, the boards' 38 s of CPU took 421 s of wall clock).
bg_start "firmware: boards (format, clippy, release builds, sizes), M3 cost; docs; ubk-host without the simulator" \
  bash -c '
    set -euo pipefail
    bash firmware/scripts/ci.sh boards
    echo "==> docs: cargo doc, warnings are errors"
    RUSTDOCFLAGS="-D warnings" CARGO_TARGET_DIR="$1/ci-doc" cargo doc --workspace --no-deps --locked
    echo "==> ubk-host without the simulator feature: no ubk-sim among its dependencies, clippy"
    tree=$(cargo tree --locked -p ubk-host -e normal --no-default-features)
    if grep -q "ubk-sim" <<<"$tree"; then
      echo "test-all.sh: ubk-host depends on ubk-sim without its simulator feature:" >&2
      echo "$tree" >&2
      exit 1
    fi
    CARGO_TARGET_DIR="$1/ci-doc" cargo clippy --locked -p ubk-host \
      --no-default-features --all-targets -- -D warnings
    echo "==> firmware: waits for the host test build (the M3 cost runs its ubk)"
    gate_wait "$2/test-build-done"
    UBK_BIN="$1/debug/ubk" bash firmware/scripts/ci.sh bench
  ' _ "$target_dir" "$gates"
bg_start "fuzz (ubk-proto decoder, 60 s, nightly)" \
  bash -c '
    set -euo pipefail
    UBK_FUZZ_RUN_GATE="$2/realtime-done" bash scripts/fuzz-proto.sh 60
  ' _ "$target_dir" "$gates"

step "clippy and the test build (host workspace, warnings are errors)"
# The build's artifact list (JSON on stdout; warnings and errors still read as text) says
# where every test executable is: the run below starts them itself.
artifacts=$(mktemp)
cargo test --workspace --all-targets --locked --no-run --message-format=json-render-diagnostics \
  >"$artifacts"
touch "$gates/test-build-done"

# The test executables `cargo test --workspace` would run (the libraries', binaries' and
# integration tests'; not the examples or benches), one per line: name, package folder,
# executable. cargo runs each in its package's folder; so does this.
test_executables() {
  python3 - "$artifacts" <<'PY'
import json, os, sys
seen = set()
for line in open(sys.argv[1]):
    try:
        m = json.loads(line)
    except ValueError:
        continue
    if m.get("reason") != "compiler-artifact" or not m.get("executable"):
        continue
    if not m["profile"]["test"] or {"bench", "example"} & set(m["target"]["kind"]):
        continue
    if m["executable"] in seen:
        continue
    seen.add(m["executable"])
    print(m["target"]["name"], os.path.dirname(m["manifest_path"]), m["executable"], sep="\t")
PY
}
executables=$(test_executables)
# The tests that run in real time on pseudo-terminals (virtual boards streaming at 200 Hz,
# reboots, stalls, calibration countdowns): together 3 min of waiting for 18 s of CPU. They
# run side by side, never beside CPU-heavy work: beside a compile, even one at idle
# priority (SCHED_IDLE), three of them lost frames (2026-12-18; the two vCPUs here are
# likely one core's two threads).
realtime_tests=" faults record_calibration calibrate_boards pipeline_e2e live_calibration calibration_wizard "
# Runs one test executable in its package's folder; its time (ms) goes to the table when it
# took 5 s or more.
run_test_executable() {
  local name=$1 dir=$2 exe=$3 start rc=0
  start=$(now_ms)
  (cd "$dir" && "$exe") || rc=$?
  [ $(($(now_ms) - start)) -lt 5000 ] ||
    substeps+=("$current"$'\t'"$name ($(basename "$dir"))"$'\t'$(($(now_ms) - start)))
  return "$rc"
}

# The real-time tests first, while the machine has nothing else to do: the background jobs
# are frozen only for them, and then share the cores with the other tests.
step "tests (host workspace): the real-time tests on ptys, side by side (background jobs frozen)"
failed_tests=()
bg_pause
rt_pids=()
rt_names=()
rt_logs=()
rt_starts=()
while IFS=$'\t' read -r name dir exe; do
  case $realtime_tests in *" $name "*) ;; *) continue ;; esac
  log=$(mktemp)
  rt_names+=("$name ($(basename "$dir"))")
  rt_logs+=("$log")
  rt_starts+=("$(now_ms)")
  # Each notes when it ended: they are waited for in turn, not in the order they end.
  (
    rc=0
    (cd "$dir" && "$exe") || rc=$?
    now_ms >"$log.end"
    exit "$rc"
  ) >"$log" 2>&1 &
  rt_pids+=($!)
done <<<"$executables"
if [ ${#rt_pids[@]} -ne $(wc -w <<<"$realtime_tests") ]; then
  echo "test-all.sh: expected the real-time tests$realtime_tests, found ${rt_names[*]:-none}" >&2
  exit 1
fi
for i in "${!rt_pids[@]}"; do
  rc=0
  wait "${rt_pids[$i]}" || rc=$?
  end=$(cat "${rt_logs[$i]}.end" 2>/dev/null || now_ms)
  substeps+=("$current"$'\t'"${rt_names[$i]}"$'\t'$((end - rt_starts[i])))
  printf '\n--- %s\n' "${rt_names[$i]}"
  cat "${rt_logs[$i]}"
  rm -f "${rt_logs[$i]}" "${rt_logs[$i]}.end"
  [ "$rc" -eq 0 ] || failed_tests+=("${rt_names[$i]}")
done
bg_resume
touch "$gates/realtime-done"
if [ ${#failed_tests[@]} -gt 0 ]; then
  echo "test-all.sh: failed: ${failed_tests[*]}; their output is above" >&2
  exit 1
fi

step "tests (host workspace): unit and integration tests, one executable after another"
while IFS=$'\t' read -r name dir exe; do
  case $realtime_tests in *" $name "*) continue ;; esac
  printf '\n--- %s (%s)\n' "$name" "$(basename "$dir")"
  run_test_executable "$name" "$dir" "$exe" || failed_tests+=("$name ($(basename "$dir"))")
done <<<"$executables"
if [ ${#failed_tests[@]} -gt 0 ]; then
  echo "test-all.sh: failed: ${failed_tests[*]}; their output is above" >&2
  exit 1
fi

step "tests (host workspace): doc tests"
cargo test --workspace --locked --doc
rm -f "$artifacts"

# The test build above also built the tracker's binary (its integration tests need it):
# the screenshot uses that one. `cargo build -p ubk-tracker` would resolve the dependencies'
# features for the tracker alone and compile 83 units again (egui, eframe, winit, …).
step "tracker: screenshot under Xvfb, checked to show the body"
tracker_bin=$target_dir/debug/ubk-tracker
[ -x "$tracker_bin" ] || {
  echo "test-all.sh: no tracker binary at $tracker_bin after the test build" >&2
  exit 1
}
UBK_TRACKER_BIN=$tracker_bin bash host/ubk-tracker/scripts/screenshot.sh

end_step
bg_wait 0

step "firmware: the QEMU board against the host's fusion"
with_substeps bash firmware/scripts/ci.sh qemu

end_step
bg_wait 1

trap - EXIT
report 0
echo
echo "all tests passed"

#!/usr/bin/env bash
# Runs the tracker on the simulator under Xvfb for a few seconds, takes a screenshot, and
# checks that the 3D view shows the body (coloured pixels), not a blank or grey window.
# Then shows a fixed pose with the forearms crossed in front of the trunk
# (`--test-pose arms-crossed`), takes a second screenshot, and compares the 3D view pixel by
# pixel with what the tracker renders for the same pose and camera on the CPU with a depth
# buffer (`--view-reference`, `--compare-view`): holes or dark stripes inside the body, a
# part drawn over the one in front of it, or the trunk over the forearms fail.
#
#   host/ubk-tracker/scripts/screenshot.sh            # writes target/screenshots/tracker.png
#                                                     # and tracker-arms-crossed*.png/pgm/ppm beside it
#
# Environment: UBK_SCREENSHOT (output path), UBK_SCREENSHOT_SECS (wait, default 8),
# UBK_TRACKER_BIN (a built binary; otherwise `cargo build -p ubk-tracker`),
# UBK_MIN_BODY_FRACTION (default 0.02). Needs xvfb-run, xauth and ImageMagick.
set -euo pipefail
root="$(cd "$(dirname "$0")/../../.." && pwd)"
cd "$root"
out="${UBK_SCREENSHOT:-target/screenshots/tracker.png}"
secs="${UBK_SCREENSHOT_SECS:-8}"
min_fraction="${UBK_MIN_BODY_FRACTION:-0.02}"
convert=/usr/bin/convert   # the `convert` first on PATH may be a stand-in
for tool in xvfb-run import "$convert"; do
  command -v "$tool" >/dev/null || { echo "screenshot.sh: $tool not found (apt-get install xvfb xauth imagemagick)" >&2; exit 2; }
done
bin="${UBK_TRACKER_BIN:-}"
if [ -z "$bin" ]; then
  cargo build -p ubk-tracker
  bin="${CARGO_TARGET_DIR:-$root/target}/debug/ubk-tracker"
fi
mkdir -p "$(dirname "$out")"
out="$(cd "$(dirname "$out")" && pwd)/$(basename "$out")"
scratch="$(mktemp -d)"
trap 'rm -rf "$scratch"' EXIT
export XDG_RUNTIME_DIR="$scratch/run" XDG_DATA_HOME="$scratch/data" XDG_CONFIG_HOME="$scratch/config"
mkdir -p "$XDG_RUNTIME_DIR" && chmod 700 "$XDG_RUNTIME_DIR"
log="$scratch/tracker.log"
rm -f "$out"
xvfb-run -a -s "-screen 0 1280x800x24" bash -c '
  "$1" --fresh --print-view-rect >"$2" 2>&1 &
  pid=$!
  sleep "$3"
  import -window root "$4"
  kill "$pid" 2>/dev/null || true
  wait "$pid" 2>/dev/null || true
' _ "$bin" "$log" "$secs" "$out"
[ -s "$out" ] || { echo "screenshot.sh: no screenshot written" >&2; cat "$log" >&2; exit 1; }
rect="$(grep '^UBK_VIEW3D_RECT ' "$log" | tail -n 1 || true)"
if [ -z "$rect" ]; then
  echo "screenshot.sh: the tracker never drew the body (no UBK_VIEW3D_RECT line); its log:" >&2
  cat "$log" >&2
  exit 1
fi
read -r _ x y w h <<<"$rect"
# Fraction of the 3D view's pixels with real colour (chroma > 12%): the background and the
# floor grid are grey, the body's capsules are coloured.
fraction="$("$convert" "$out" -crop "${w%.*}x${h%.*}+${x%.*}+${y%.*}" +repage \
  -fx 'max(max(r,g),b)-min(min(r,g),b) > 0.12 ? 1 : 0' -format '%[fx:mean]' info:)"
echo "screenshot: $out"
echo "3D view ${w}x${h} at ${x},${y}: body pixel fraction $fraction (minimum $min_fraction)"
if awk -v f="$fraction" -v m="$min_fraction" 'BEGIN { exit !(f >= m) }'; then
  echo "screenshot check: ok"
else
  echo "screenshot check: FAILED (the 3D view looks blank)" >&2
  exit 1
fi

# The overlap check: one static frame, so the screenshot is taken as soon as the tracker has
# written its reference (and the view has been painted since).
pose_out="${out%.png}-arms-crossed.png"
reference="${pose_out%.png}-reference.pgm"
view_ppm="${pose_out%.png}-view.ppm"
pose_log="$scratch/tracker-pose.log"
rm -f "$pose_out" "$reference" "$view_ppm"
xvfb-run -a -s "-screen 0 1280x800x24" bash -c '
  "$1" --test-pose arms-crossed --view-reference "$2" --print-view-rect >"$3" 2>&1 &
  pid=$!
  for _ in $(seq 1 150); do
    grep -q "^UBK_VIEW3D_REFERENCE " "$3" && break
    grep -q "^UBK_VIEW3D_REFERENCE_FAILED" "$3" && break
    kill -0 "$pid" 2>/dev/null || break
    sleep 0.2
  done
  sleep 1
  import -window root "$4"
  kill "$pid" 2>/dev/null || true
  wait "$pid" 2>/dev/null || true
' _ "$bin" "$reference" "$pose_log" "$pose_out"
if ! grep -q '^UBK_VIEW3D_REFERENCE ' "$pose_log" || [ ! -s "$pose_out" ]; then
  echo "screenshot.sh: the tracker wrote no reference for --test-pose arms-crossed; its log:" >&2
  cat "$pose_log" >&2
  exit 1
fi
read -r _ x y w h <<<"$(grep '^UBK_VIEW3D_RECT ' "$pose_log" | tail -n 1)"
"$convert" "$pose_out" -crop "${w}x${h}+${x}+${y}" +repage -depth 8 "ppm:$view_ppm"
"$convert" "$reference" "${pose_out%.png}-reference.png"
echo "screenshot: $pose_out (expected parts, grey levels: ${pose_out%.png}-reference.png)"
if RUST_BACKTRACE=0 "$bin" --compare-view "$view_ppm" "$reference"; then
  echo "overlap check: ok"
else
  echo "overlap check: FAILED (the 3D view does not match its depth-buffered reference)" >&2
  exit 1
fi

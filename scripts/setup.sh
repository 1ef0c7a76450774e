#!/usr/bin/env bash
# Installs what ubk's build and tests need on a fresh Debian 12 machine. Idempotent: it only
# installs what is missing.
set -euo pipefail
cd "$(dirname "$0")/.."

need_apt=()
command -v qemu-system-arm >/dev/null || need_apt+=(qemu-system-arm)
command -v xvfb-run >/dev/null || need_apt+=(xvfb xauth)
command -v gcc >/dev/null || need_apt+=(gcc)
# The protocol's second implementation (crates/ubk-proto/tools/second_impl.py).
command -v python3 >/dev/null || need_apt+=(python3)
# The tracker's screenshot check uses ImageMagick's `import` and the real /usr/bin/convert.
{ [ -x /usr/bin/convert ] && command -v import >/dev/null; } || need_apt+=(imagemagick)
if [ ${#need_apt[@]} -gt 0 ]; then
  sudo=""
  [ "$(id -u)" -eq 0 ] || sudo="sudo"
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${need_apt[@]}"
fi

# rust-toolchain.toml pins the toolchain; make sure it has the firmware target and the lints.
toolchain=$(sed -n 's/^channel *= *"\(.*\)"/\1/p' rust-toolchain.toml)
if ! rustup toolchain list | grep -q "^$toolchain"; then
  rustup toolchain install "$toolchain" --profile minimal
fi
rustup component add --toolchain "$toolchain" rustfmt clippy >/dev/null
if ! rustup target list --installed --toolchain "$toolchain" | grep -qx thumbv7m-none-eabi; then
  rustup target add --toolchain "$toolchain" thumbv7m-none-eabi
fi

# cargo-fuzz needs a nightly toolchain beside the pinned one (only for scripts/fuzz-proto.sh).
if ! rustup toolchain list | grep -q '^nightly'; then
  rustup toolchain install nightly --profile minimal
fi

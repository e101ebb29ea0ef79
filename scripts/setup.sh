#!/usr/bin/env bash
# Installs every build/test dependency from Debian packages (idempotent), then builds.
# Usage: scripts/setup.sh [--no-build] [--vm]   (--vm also installs what scripts/vcan-vm needs)
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
build=1
vm=0
for a in "$@"; do
  case "$a" in
    --no-build) build=0 ;;
    --vm) vm=1 ;;
    *) echo "setup.sh: unknown argument '$a' (known: --no-build, --vm)" >&2; exit 2 ;;
  esac
done

pkgs=(build-essential cmake ninja-build pkg-config
      libeigen3-dev libspdlog-dev libfmt-dev nlohmann-json3-dev
      libgtest-dev libgmock-dev libbenchmark-dev libfuzzylite-dev
      can-utils iproute2 socat systemd kmod python3 python3-matplotlib
      rt-tests  # cyclictest: scripts/latency_bench.py
      clang libclang-rt-14-dev)  # clang + libFuzzer/ASan runtimes: scripts/fuzz.sh
if [ "$vm" = 1 ]; then
  pkgs+=(qemu-system-x86 busybox-static cpio xz-utils)
fi

missing=()
for p in "${pkgs[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ "${#missing[@]}" -gt 0 ]; then
  sudo_cmd=""
  [ "$(id -u)" = 0 ] || sudo_cmd="sudo"
  echo "setup.sh: installing ${missing[*]}"
  $sudo_cmd apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo_cmd apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

if [ "$build" = 1 ]; then
  cmake -S "$here" -B "$here/build" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo
  cmake --build "$here/build" -j "$(nproc)"
fi

#!/usr/bin/env bash
# Installs the project's dependencies from Debian packages (idempotent), then builds.
# Usage: scripts/setup.sh [--vm] [--tests] [--all] [--no-build]
#   (default)   what the demo needs: the toolchain and libraries, then builds the demo's three
#               programs (rigdrive-sim, rigdrived, rigdrive) in build/
#   --vm        also what scripts/vcan-vm needs (QEMU, busybox): vcan on a kernel without CAN
#   --tests     also what the tests, benchmarks and fuzzing need (clang and its libFuzzer/ASan
#               runtimes, cyclictest, matplotlib, node + the interop test's npm modules);
#               scripts/test.sh runs `setup.sh --tests --no-build` itself
#   --all       --vm --tests, and builds everything (tests, benchmarks) instead of the programs
#   --no-build  install only
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
build=1
vm=0
tests=0
all=0
for a in "$@"; do
  case "$a" in
    --no-build) build=0 ;;
    --vm) vm=1 ;;
    --tests) tests=1 ;;
    --all) all=1; vm=1; tests=1 ;;
    *) echo "setup.sh: unknown argument '$a' (known: --vm, --tests, --all, --no-build)" >&2; exit 2 ;;
  esac
done
t_start=$(date +%s)

# The demo's set. GoogleTest and Google Benchmark are here because CMake configures the test and
# benchmark trees by default (small packages: headers and static libraries).
pkgs=(build-essential cmake ninja-build pkg-config
      libeigen3-dev libspdlog-dev libfmt-dev nlohmann-json3-dev
      libgtest-dev libgmock-dev libbenchmark-dev
      iproute2 kmod python3)
if [ "$vm" = 1 ]; then
  pkgs+=(qemu-system-x86 busybox-static cpio xz-utils)
fi
if [ "$tests" = 1 ]; then
  pkgs+=(libfuzzylite-dev  # the fuzzy reference of bench_control
         can-utils socat systemd  # cansend/candump, the socket tests, systemd-analyze verify
         python3-matplotlib  # scripts/plot and the study figures
         rt-tests  # cyclictest: scripts/latency_bench.py
         clang libclang-rt-14-dev)  # clang + libFuzzer/ASan runtimes: scripts/fuzz.sh, build_matrix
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

if [ "$tests" = 1 ]; then
  # The interop test (tests/interop, docs/interop.md) plays the drive with node-canopen: node and npm
  # (Debian's nodejs/npm, installed only when `node`/`npm` are missing, so a newer node stays), the
  # node headers for the native addons (libnode-dev: /usr/include/node), then `npm ci` of the
  # committed lockfile into tests/interop/node_modules (git-ignored). node-gyp is pointed at the
  # installed headers (npm_config_nodedir): it never downloads them, nodejs.org is not needed.
  node_pkgs=()
  command -v node >/dev/null 2>&1 || node_pkgs+=(nodejs)
  command -v npm >/dev/null 2>&1 || node_pkgs+=(npm)
  if [ "${#node_pkgs[@]}" -gt 0 ]; then
    sudo_cmd=""
    [ "$(id -u)" = 0 ] || sudo_cmd="sudo"
    echo "setup.sh: installing ${node_pkgs[*]} (Debian)"
    $sudo_cmd apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo_cmd apt-get install -y -qq --no-install-recommends "${node_pkgs[@]}"
  fi
  node_prefix=$(dirname "$(dirname "$(readlink -f "$(command -v node)")")")
  if [ ! -f "$node_prefix/include/node/common.gypi" ]; then
    if [ "$node_prefix" = /usr ]; then  # Debian's node: its headers are a package of their own
      sudo_cmd=""
      [ "$(id -u)" = 0 ] || sudo_cmd="sudo"
      echo "setup.sh: installing libnode-dev (node headers for the native npm addons)"
      $sudo_cmd apt-get update -qq
      DEBIAN_FRONTEND=noninteractive $sudo_cmd apt-get install -y -qq --no-install-recommends libnode-dev
    fi
    if [ ! -f "$node_prefix/include/node/common.gypi" ]; then
      echo "setup.sh: no node headers at $node_prefix/include/node (node $(node --version)): install" \
           "the headers of this node there, or Debian's nodejs + libnode-dev" >&2
      exit 1
    fi
  fi
  interop="$here/tests/interop"
  stamp="$interop/node_modules/.rigdrive-lock"
  if ! cmp -s "$interop/package-lock.json" "$stamp" ||
     [ ! -f "$interop/node_modules/socketcan/build/Release/can.node" ]; then
    echo "setup.sh: npm ci in tests/interop (node $(node --version), headers $node_prefix/include/node)"
    (cd "$interop" && npm_config_nodedir="$node_prefix" npm ci --no-audit --no-fund)
    cp "$interop/package-lock.json" "$stamp"
  fi
fi

# The flags scripts/test.sh uses (-Werror included), so that its build reuses this one.
if [ "$build" = 1 ]; then
  cmake -S "$here" -B "$here/build" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DRIGDRIVE_WERROR=ON
  if [ "$all" = 1 ]; then
    cmake --build "$here/build" -j "$(nproc)"
  else
    cmake --build "$here/build" -j "$(nproc)" --target rigdrive-sim rigdrived rigdrive
  fi
fi
echo "setup.sh: done in $(($(date +%s) - t_start)) s"

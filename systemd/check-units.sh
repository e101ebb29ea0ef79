#!/usr/bin/env bash
# Checks the systemd integration (run by ctest, usable by hand):
#   check-units.sh security SRC_SYSTEMD_DIR MAX      exposure of rigdrived.service <= MAX
#   check-units.sh verify BUILD_DIR                  install to a temp prefix, then
#                                                    `systemd-analyze verify` every unit
# Exit 0 pass, 1 fail, 77 skipped (a binary the units start is not part of this build yet).
set -euo pipefail
mode=${1:-}
case "$mode" in
  security)
    dir=$2; max=$3; fail=0
    for unit in rigdrived.service rigdrive-sim.service; do
      out=$(systemd-analyze security --offline=yes "$dir/$unit" 2>&1) || true
      level=$(printf '%s\n' "$out" | sed -n 's/.*Overall exposure level for [^:]*: \([0-9.]*\).*/\1/p')
      if [ -z "$level" ]; then
        printf '%s\n' "$out"; echo "FAIL: no exposure level for $unit"; exit 1
      fi
      echo "exposure $unit: $level (max $max)"
      if ! awk -v l="$level" -v m="$max" 'BEGIN { exit !(l <= m) }'; then
        printf '%s\n' "$out" | grep '✗' || true
        echo "FAIL: $unit exposure $level > $max"; fail=1
      fi
    done
    exit $fail ;;
  verify)
    build=$2
    tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
    # Staged like a package build: DESTDIR catches every file, even absolute destinations, so
    # the test never writes to the host's /etc or /usr. The symlink makes the units' ExecStart
    # (which names the prefix, without DESTDIR) resolve to the staged binaries.
    prefix="$tmp/usr"
    stage="$tmp/stage"
    if ! DESTDIR="$stage" cmake --install "$build" --prefix "$prefix" >"$tmp/install.log" 2>&1; then
      cat "$tmp/install.log"
      if grep -q 'file INSTALL cannot find' "$tmp/install.log"; then
        echo "SKIP: the build is incomplete (build all targets first)"; exit 77
      fi
      echo "FAIL: cmake --install into $prefix"; exit 1
    fi
    ln -s "$stage$prefix" "$prefix"
    for bin in sbin/rigdrived bin/rigdrive-sim bin/rigdrive; do
      if [ ! -x "$prefix/$bin" ]; then
        echo "SKIP: $prefix/$bin was not installed (target not in this build yet)"; exit 77
      fi
    done
    fail=0
    for unit in "$prefix"/lib/systemd/system/*.service; do
      grep -q "^ExecStart=$prefix/" "$unit" || { echo "FAIL: $unit ExecStart not rewritten"; fail=1; }
      # verify exits 0 even for unknown keys, so any output at all counts as a failure.
      if ! out=$(systemd-analyze verify "$unit" 2>&1) || [ -n "$out" ]; then
        printf '%s\n' "$out"; echo "FAIL: systemd-analyze verify $(basename "$unit")"; fail=1
      else
        echo "ok: systemd-analyze verify $(basename "$unit")"
      fi
    done
    # networkd files have no offline verifier: check they are installed and say what we mean.
    net="$prefix/lib/systemd/network"
    grep -qx 'Kind=vcan' "$net/80-vcan0.netdev" && grep -qx 'Name=vcan0' "$net/80-vcan0.netdev" \
      && grep -qx 'Name=vcan0' "$net/80-vcan0.network" \
      || { echo "FAIL: vcan0 .netdev/.network missing or wrong"; fail=1; }
    [ -f "$prefix/lib/sysusers.d/rigdrive.conf" ] || { echo "FAIL: sysusers.d/rigdrive.conf"; fail=1; }
    if [ -f "$(dirname "$0")/../config/rigdrive.json" ]; then
      [ -f "$prefix/etc/rigdrive/rigdrive.json" ] || [ -f "$stage/etc/rigdrive/rigdrive.json" ] \
        || { echo "FAIL: example config not installed"; fail=1; }
    fi
    exit $fail ;;
  *)
    echo "usage: check-units.sh security SRC_SYSTEMD_DIR MAX | verify BUILD_DIR" >&2; exit 2 ;;
esac

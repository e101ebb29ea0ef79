#!/bin/sh
# Guest /init for scripts/vcan-vm (runs under the initramfs' static busybox; PID 1).
#  1. mounts proc/sys/dev, insmods the modules listed in /modules.list (dependency order, built
#     on the host from modules.dep): virtio + 9p transport, then can, can-raw, can-dev, vcan;
#  2. mounts the host's / read-only over 9p (tag hostroot) at /newroot, gives it its own
#     tmpfs /tmp, /run, /dev/shm (AF_UNIX bind on 9p fails with ENXIO), mounts the control share
#     (tag vmctl) and every share listed in vmctl/shares (rw or ro) at its host path;
#  3. creates vcan0 and vcan1 with the host's iproute2 (busybox ip cannot create vcan);
#  4. chroots into /newroot and runs vmctl/run.sh (written by the host) with bash, output on
#     ttyS1 (the host's stdout), writes its exit status to vmctl/rc, syncs and powers off.
# Boot messages go to ttyS0 (a log file on the host). Any failure before the command runs writes
# "E <message>" to vmctl/status and powers off, so the host can report it.
export PATH=/bin
ctl=/newroot/run/vcan-vm
status=""   # where to report a fatal error, once the control share is mounted

log() { echo "vcan-vm(init): $*" >/dev/ttyS0 2>/dev/null || echo "vcan-vm(init): $*"; }
die() {
  log "FATAL: $*"
  [ -n "$status" ] && echo "E $*" >"$status"
  sync
  poweroff -f
  sleep 5
}

mount -t proc proc /proc || die "mount proc"
mount -t sysfs sysfs /sys || die "mount sysfs"
mount -t devtmpfs devtmpfs /dev || die "mount devtmpfs"
log "kernel $(uname -r) up after $(cut -d' ' -f1 /proc/uptime) s"

while read -r m; do
  [ -n "$m" ] || continue
  insmod "/lib/modules/$m" || die "insmod $m failed"
done </modules.list

mkdir -p /newroot /vmctl
o9p="trans=virtio,version=9p2000.L,msize=512000"
mount -t 9p -o "$o9p,cache=mmap" vmctl /vmctl || die "cannot mount the control share (9p tag vmctl)"
status=/vmctl/status
mount -t 9p -o "$o9p,ro,cache=loose" hostroot /newroot || die "cannot mount the host root (9p tag hostroot)"

mount -t proc proc /newroot/proc || die "mount /proc in the new root"
mount -t sysfs sysfs /newroot/sys || die "mount /sys in the new root"
mount -t devtmpfs devtmpfs /newroot/dev || die "mount /dev in the new root"
mkdir -p /newroot/dev/pts /newroot/dev/shm
mount -t devpts devpts /newroot/dev/pts
mount -t tmpfs -o mode=1777 tmpfs /newroot/dev/shm || die "mount /dev/shm"
mount -t tmpfs -o mode=1777 tmpfs /newroot/tmp || die "mount tmpfs /tmp"
mount -t tmpfs -o mode=755 tmpfs /newroot/run || die "mount tmpfs /run"
mkdir -p "$ctl"
mount --move /vmctl "$ctl" || die "move the control share"
status=$ctl/status

# Shares: lines "<tag> <rw|ro> <path>", parents first (absolute paths, no newlines; spaces ok).
# A host directory under /tmp, /run or /dev/shm is hidden by the guest's tmpfs: create the mount
# point there (the tmpfs is writable); elsewhere it exists in the read-only host root.
if [ -f "$ctl/shares" ]; then
  while read -r tag smode path; do
    [ -n "$tag" ] || continue
    [ -d "/newroot$path" ] || mkdir -p "/newroot$path" 2>/dev/null ||
      die "no mount point for share $path in the guest"
    if [ "$smode" = ro ]; then sopt="$o9p,ro,cache=loose"; else sopt="$o9p,cache=mmap"; fi
    mount -t 9p -o "$sopt" "$tag" "/newroot$path" || die "cannot mount share $tag at $path"
  done <"$ctl/shares"
fi

ip=/sbin/ip
[ -x "/newroot$ip" ] || ip=/usr/sbin/ip
[ -x "/newroot$ip" ] || ip=/bin/ip
[ -x "/newroot$ip" ] || die "no iproute2 'ip' on the host root (install iproute2)"
chroot /newroot "$ip" link set lo up || die "ip link set lo up"
for i in vcan0 vcan1; do
  chroot /newroot "$ip" link add dev "$i" type vcan || die "ip link add dev $i type vcan"
  chroot /newroot "$ip" link set up "$i" || die "ip link set up $i"
done

[ -x /newroot/bin/bash ] || die "no /bin/bash on the host root"
stty -F /dev/ttyS1 raw -echo 2>/dev/null
log "ready after $(cut -d' ' -f1 /proc/uptime) s; running the command"
echo "R $(cut -d' ' -f1 /proc/uptime)" >"$ctl/status"
chroot /newroot /bin/bash /run/vcan-vm/run.sh </dev/null >/dev/ttyS1 2>&1
rc=$?
echo "$rc" >"$ctl/rc"
echo "D $(cut -d' ' -f1 /proc/uptime)" >>"$ctl/status"
log "command exited with $rc after $(cut -d' ' -f1 /proc/uptime) s"
sync
poweroff -f
sleep 5

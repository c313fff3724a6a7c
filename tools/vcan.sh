#!/bin/bash
# tools/vcan.sh - run a command where SocketCAN interfaces exist: the host's own (native vcan) when
# its kernel has CAN, otherwise a throwaway qemu VM booted from Debian's kernel (software
# emulation). armbus's end-to-end tests use it; so can users whose kernel lacks CAN.
#
#   tools/vcan.sh setup                 # idempotent: native vcan needs nothing; else apt packages + kernel kit
#   tools/vcan.sh run [-t secs] [-o dir] [--] CMD [ARGS...]
#                                       # interfaces up, run CMD in $PWD, exit with its status
#   tools/vcan.sh mode                  # prints "native" or "vm"
#
# Interfaces: vcan0 (classic, MTU 16) and vcanfd0 (CAN FD, MTU 72); VCAN_CLASSIC / VCAN_FD change
# the lists. ARMBUS_VCAN=vm forces the VM, ARMBUS_VCAN=native forbids it.
# Based on the measured recipe in the project's shared/vcan-vm notes (facts: docs/runtime.md).
#
# The VM's root is the host's "/" over 9p, read-only, with a tmpfs overlay on top (writes succeed
# but vanish at poweroff), so host binaries, cargo target/ dirs, python etc. run unchanged.
# The directory $VMOUT (exported to CMD; = -o dir, default a mktemp dir) is shared read-write.
# Env: VMKIT_DIR (kit cache, default ~/.cache/vmcan), VM_TIMEOUT (300), VM_MEM (1024 MiB),
#      VM_CPU (max = TCG with AVX2 etc.; qemu64 = baseline), VM_SMP (1; 2 makes cross-thread latency much worse under TCG).
# Exit status: CMD's; 124 = VM timed out or gave no status; 125 = setup inside VM failed.
set -u
KIT=${VMKIT_DIR:-$HOME/.cache/vmcan}

setup() {
  set -euo pipefail
  export DEBIAN_FRONTEND=noninteractive
  if ! command -v qemu-system-x86_64 >/dev/null || ! dpkg -s busybox-static >/dev/null 2>&1; then
    apt-get update -q >/dev/null
    apt-get install -y -q --no-install-recommends qemu-system-x86 busybox-static >/dev/null
  fi
  mkdir -p "$KIT"
  KPKG=$(apt-cache depends linux-image-amd64 2>/dev/null | awk '/Depends: linux-image-[0-9]/{print $2; exit}')
  if [ -z "$KPKG" ]; then apt-get update -q >/dev/null
    KPKG=$(apt-cache depends linux-image-amd64 | awk '/Depends: linux-image-[0-9]/{print $2; exit}'); fi
  if [ -s "$KIT/vmlinux" ] && [ -s "$KIT/initramfs.cpio.gz" ] && [ "$(cat "$KIT/kernel-pkg" 2>/dev/null)" = "$KPKG" ]; then
    return 0; fi
  local T; T=$(mktemp -d); trap 'rm -rf "$T"' RETURN
  (cd "$T" && apt-get download -q "$KPKG" >/dev/null 2>&1) || (cd "$T" && apt-get download "$KPKG")
  dpkg-deb -x "$T"/*.deb "$T/k"
  local KVER; KVER=$(ls "$T/k/lib/modules"); local MD="$T/k/lib/modules/$KVER/kernel"
  # uncompressed ELF vmlinux: qemu boots it via the PVH entry, skipping ~6 s of XZ decompression under TCG
  python3 - "$T/k/boot/vmlinuz-$KVER" "$KIT/vmlinux.new" <<'PY'
import sys, lzma
d = open(sys.argv[1], 'rb').read(); i = d.find(b'\xfd7zXZ\x00')
while i != -1:
    try:
        out = lzma.LZMADecompressor(format=lzma.FORMAT_XZ).decompress(d[i:])
        if out[:4] == b'\x7fELF': open(sys.argv[2], 'wb').write(out); sys.exit(0)
    except lzma.LZMAError: pass
    i = d.find(b'\xfd7zXZ\x00', i + 1)
sys.exit("no XZ-compressed ELF in " + sys.argv[1])
PY
  local R="$T/initrd"; mkdir -p "$R/bin" "$R/lib/modules"
  cp /bin/busybox "$R/bin/busybox"
  for p in drivers/virtio/virtio_ring drivers/virtio/virtio drivers/virtio/virtio_pci_modern_dev \
           drivers/virtio/virtio_pci_legacy_dev drivers/virtio/virtio_pci fs/netfs/netfs fs/fscache/fscache \
           net/9p/9pnet net/9p/9pnet_virtio fs/9p/9p fs/overlayfs/overlay net/can/can net/can/can-raw \
           net/can/can-bcm net/can/can-gw net/can/can-isotp drivers/net/can/dev/can-dev drivers/net/can/vcan; do
    cp "$MD/$p.ko" "$R/lib/modules/"      # Debian 6.1 ships plain .ko (uncompressed): busybox insmod is enough
  done
  cat > "$R/init" <<'INIT'
#!/bin/busybox sh
# PID 1. Kernel cmdline key=value words arrive as env: vmout=<rw share mount point> vmcmd=<script>
/bin/busybox mkdir -p /proc /sys /dev /newroot /lower /upper
/bin/busybox --install -s /bin
export PATH=/bin
mount -t proc proc /proc; mount -t sysfs sys /sys; mount -t devtmpfs dev /dev
for m in virtio_ring virtio virtio_pci_modern_dev virtio_pci_legacy_dev virtio_pci netfs fscache 9pnet \
         9pnet_virtio 9p overlay can can-raw can-bcm can-gw can-isotp can-dev vcan; do
  insmod /lib/modules/$m.ko || echo "vminit: insmod $m failed"
done
mount -t 9p -o ro,trans=virtio,version=9p2000.L,msize=512000,cache=loose hostroot /lower \
  || { echo "vminit: cannot mount host root"; poweroff -f; }
mount -t tmpfs -o size=50% tmpfs /upper; mkdir -p /upper/u /upper/w
mount -t overlay overlay -o lowerdir=/lower,upperdir=/upper/u,workdir=/upper/w /newroot \
  || { echo "vminit: overlay failed; read-only root + tmpfs /tmp"; mount --bind /lower /newroot; mount -t tmpfs tmpfs /newroot/tmp; }
mount -t proc proc /newroot/proc; mount -t sysfs sys /newroot/sys; mount -t devtmpfs dev /newroot/dev
mkdir -p /newroot/dev/pts /newroot/dev/shm; mount -t devpts devpts /newroot/dev/pts; mount -t tmpfs tmpfs /newroot/dev/shm
mount -t tmpfs tmpfs /newroot/run
mkdir -p "/newroot$vmout"
mount -t 9p -o trans=virtio,version=9p2000.L,msize=512000 vmout "/newroot$vmout" || echo "vminit: cannot mount vmout"
ip link set lo up
echo "vminit: ready after $(cut -d' ' -f1 /proc/uptime)s"
export HOME=/root PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin
{ chroot /newroot /bin/bash "$vmcmd" </dev/null; echo $? > /rc; } 2>&1 | tee "/newroot$vmout/console.log"
rc=$(cat /rc); echo "$rc" > "/newroot$vmout/rc"; echo "VM_EXIT_CODE=$rc"
sync; umount "/newroot$vmout"; poweroff -f
INIT
  chmod 755 "$R/init"
  (cd "$R" && find . | /bin/busybox cpio -o -H newc 2>/dev/null) | gzip -1 > "$KIT/initramfs.cpio.gz.new"
  mv "$KIT/vmlinux.new" "$KIT/vmlinux"; mv "$KIT/initramfs.cpio.gz.new" "$KIT/initramfs.cpio.gz"
  echo "$KPKG" > "$KIT/kernel-pkg"
  echo "vmcan: kit ready in $KIT ($KPKG)" >&2
}

run() {
  local TMO=${VM_TIMEOUT:-300} OUT="" KEEP=1 o OPTIND=1
  while getopts "t:o:" o; do case $o in t) TMO=$OPTARG;; o) OUT=$OPTARG;; *) return 2;; esac; done
  shift $((OPTIND-1)); [ "${1:-}" = "--" ] && shift
  [ $# -ge 1 ] || { echo "usage: $0 run [-t secs] [-o outdir] [--] cmd..." >&2; return 2; }
  [ -s "$KIT/vmlinux" ] || { echo "vmcan: no kit in $KIT; run '$0 setup' first" >&2; return 124; }
  [ -n "$OUT" ] || { OUT=$(mktemp -d /tmp/vmcan.XXXXXX); KEEP=0; }
  mkdir -p "$OUT"; OUT=$(cd "$OUT" && pwd); rm -f "$OUT/rc" "$OUT/console.log"
  case $OUT in *[[:space:]]*) echo "vmcan: outdir must not contain spaces" >&2; return 2;; esac
  { echo '#!/bin/bash'
    local v; for v in $(compgen -e); do case $v in PWD|OLDPWD|SHLVL|_|HOSTNAME) continue;; esac
      printf 'export %s=%q\n' "$v" "${!v}"; done
    printf 'export VMOUT=%q\n' "$OUT"
    local i; for i in ${VCAN_CLASSIC-vcan0}; do
      printf 'ip link add dev %s type vcan && ip link set %s mtu 16 && ip link set up %s || exit 125\n' "$i" "$i" "$i"; done
    for i in ${VCAN_FD-vcanfd0}; do
      printf 'ip link add dev %s type vcan && ip link set %s mtu 72 && ip link set up %s || exit 125\n' "$i" "$i" "$i"; done
    printf 'cd %q || exit 125\n' "$PWD"
    printf 'exec'; printf ' %q' "$@"; echo; } > "$OUT/cmd.sh"
  timeout --kill-after=5 "$TMO" qemu-system-x86_64 -accel tcg,thread=multi -M q35 -cpu "${VM_CPU:-max}" \
    -m "${VM_MEM:-1024}" -smp "${VM_SMP:-1}" -nodefaults -no-user-config -display none -serial stdio -no-reboot \
    -kernel "$KIT/vmlinux" -initrd "$KIT/initramfs.cpio.gz" \
    -append "console=ttyS0 quiet loglevel=3 panic=-1 cryptomgr.notests rdinit=/init vmout=$OUT vmcmd=$OUT/cmd.sh" \
    -virtfs local,path=/,mount_tag=hostroot,security_model=none,readonly=on,multidevs=remap \
    -virtfs local,path="$OUT",mount_tag=vmout,security_model=none,multidevs=remap \
    </dev/null | tr -d '\r' | grep --line-buffered -v -E '^VM_EXIT_CODE=|^vminit: ready|reboot: Power down$'
  local qrc=${PIPESTATUS[0]} rc=124
  [ -s "$OUT/rc" ] && rc=$(cat "$OUT/rc")
  [ "$rc" = 124 ] && echo "vmcan: no exit status from VM (qemu/timeout rc=$qrc); files in $OUT" >&2
  [ $KEEP = 0 ] && [ "$rc" != 124 ] && rm -rf "$OUT"
  return "$rc"
}

# Native: the host kernel can make vcan interfaces (needs CAP_NET_ADMIN).
native_ok() {
  [ "${ARMBUS_VCAN:-}" = vm ] && return 1
  command -v ip >/dev/null || return 1
  local i
  for i in ${VCAN_CLASSIC-vcan0} ${VCAN_FD-vcanfd0}; do
    ip link show "$i" >/dev/null 2>&1 && continue
    modprobe vcan 2>/dev/null || true
    ip link add dev "$i" type vcan 2>/dev/null || return 1
    ip link delete "$i" 2>/dev/null || true
  done
  return 0
}

native_run() {
  local TMO=${VM_TIMEOUT:-300} OUT="" o OPTIND=1
  while getopts "t:o:" o; do case $o in t) TMO=$OPTARG;; o) OUT=$OPTARG;; *) return 2;; esac; done
  shift $((OPTIND-1)); [ "${1:-}" = "--" ] && shift
  [ -n "$OUT" ] || OUT=$(mktemp -d /tmp/vcan.XXXXXX)
  mkdir -p "$OUT"; export VMOUT; VMOUT=$(cd "$OUT" && pwd)
  local i
  for i in ${VCAN_CLASSIC-vcan0}; do
    ip link show "$i" >/dev/null 2>&1 || ip link add dev "$i" type vcan || return 125
    ip link set "$i" down; ip link set "$i" mtu 16 && ip link set up "$i" || return 125; done
  for i in ${VCAN_FD-vcanfd0}; do
    ip link show "$i" >/dev/null 2>&1 || ip link add dev "$i" type vcan || return 125
    ip link set "$i" down; ip link set "$i" mtu 72 && ip link set up "$i" || return 125; done
  timeout --kill-after=5 "$TMO" "$@"
}

case ${1:-} in
  setup) shift; if native_ok; then echo "vcan: native SocketCAN, nothing to set up" >&2
         elif [ "${ARMBUS_VCAN:-}" = native ]; then echo "vcan: ARMBUS_VCAN=native but this kernel has no vcan" >&2; exit 1
         else setup "$@"; fi;;
  run) shift; if native_ok; then native_run "$@"
       elif [ "${ARMBUS_VCAN:-}" = native ]; then echo "vcan: ARMBUS_VCAN=native but this kernel has no vcan" >&2; exit 1
       else run "$@"; fi;;
  mode) if native_ok; then echo native; else echo vm; fi;;
  *) echo "usage: $0 setup | mode | run [-t secs] [-o outdir] [--] cmd [args...]" >&2; exit 2;;
esac

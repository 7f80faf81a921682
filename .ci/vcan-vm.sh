#!/usr/bin/env bash
# vcan-vm.sh - run a command where a real SocketCAN vcan0 is up.
#
# Usage: .ci/vcan-vm.sh [options] [--] COMMAND [ARG...]
#   --mode MODE     auto (default), direct or vm               env CAUDAL_VCAN_MODE
#                   auto:   use the interfaces if they are already up; else create them
#                           with 'ip link add NAME type vcan' on this kernel (needs root and
#                           the vcan module); else boot a User-Mode Linux guest that has them.
#                   direct: never boot a guest (fail if the host cannot have vcan0).
#                   vm:     always boot the guest.
#   --ifaces LIST   vcan interfaces (default "vcan0")           env CAUDAL_VCAN_IFACES
#   --mem SIZE      guest RAM (default 1G)                      env CAUDAL_VCAN_MEM
#   --timeout SECS  stop the guest after SECS (default 3600)    env CAUDAL_VCAN_TIMEOUT
#   --verbose       copy the guest's kernel console to stderr    env CAUDAL_VCAN_VERBOSE=1
#   --install-only  install the packages and build the shim, then exit
#
# COMMAND runs as root, in the current directory, with the current exported
# environment and stdin=/dev/null; its stdout/stderr are ours, and its exit status
# is ours. 124 = the guest timed out; 125 = no status came back (the guest's
# console log is printed). One line on stderr says how vcan0 was provided.
#
# The guest (Debian's user-mode-linux package, which ships vcan.ko as a module) uses
# the host's "/" as its root filesystem (hostfs, read-write), so the host's python,
# virtual environments and this checkout are used as they are; /proc, /sys, /dev/pts,
# /dev/shm and /run are the guest's own. The guest has no network but lo and vcan.
#
# Two traps this script works around (found on a 2-core Sapphire Rapids CI host):
#  - the host kernel accepts PTRACE_SETREGSET(NT_X86_XSTATE) only with the full xstate
#    size (11008 bytes with AMX), while UML 6.1 passes 2696 bytes and dies at its first
#    process with "ptrace set fp regs failed, errno = 14": an LD_PRELOAD shim pads it;
#  - UML's modules are in /usr/lib/uml/modules/VERSION, not /lib/modules: modprobe is
#    pointed there with -d, inside the guest only (the host's /lib/modules is untouched).
# Adapted from the team's verified recipe (run-in-vcan-vm.sh).
set -euo pipefail

MODE=${CAUDAL_VCAN_MODE:-auto}
IFACES=${CAUDAL_VCAN_IFACES:-vcan0}
MEM=${CAUDAL_VCAN_MEM:-1G}
TIMEOUT=${CAUDAL_VCAN_TIMEOUT:-3600}
VERBOSE=${CAUDAL_VCAN_VERBOSE:-0}
INSTALL_ONLY=0
CACHE=${CAUDAL_VCAN_CACHE:-/var/tmp/caudal-vcan-vm}
UML=/usr/bin/linux.uml

say() { echo "vcan-vm: $*" >&2; }
die() { say "$*"; exit 125; }
while (($#)); do
  case $1 in
    --mode) MODE=$2; shift 2 ;;
    --ifaces) IFACES=$2; shift 2 ;;
    --mem) MEM=$2; shift 2 ;;
    --timeout) TIMEOUT=$2; shift 2 ;;
    --verbose) VERBOSE=1; shift ;;
    --install-only) INSTALL_ONLY=1; shift ;;
    -h|--help) sed -n '2,/^set -euo/p' "$0" | sed '$d; s/^# \{0,1\}//'; exit 0 ;;
    --) shift; break ;;
    -*) die "unknown option $1 (see --help)" ;;
    *) break ;;
  esac
done
case $MODE in auto|direct|vm) ;; *) die "--mode must be auto, direct or vm, not '$MODE'" ;; esac
((INSTALL_ONLY)) || (($#)) || die "usage: $0 [options] [--] COMMAND [ARG...] (see --help)"

# ---- 0. direct: this kernel has vcan ----------------------------------------------
ifaces_up() { local i; for i in $IFACES; do ip link show dev "$i" 2>/dev/null | grep -q '[<,]UP[,>]' || return 1; done; }
if ((!INSTALL_ONLY)) && [[ $MODE != vm ]]; then
  if command -v ip >/dev/null && ifaces_up; then
    say "using the host's $IFACES (already up), no VM"
    exec "$@"
  fi
  created=()
  if command -v ip >/dev/null && [[ $(id -u) == 0 ]]; then
    modprobe vcan 2>/dev/null || true
    ok=1
    for i in $IFACES; do
      if ! ip link show dev "$i" >/dev/null 2>&1; then
        ip link add dev "$i" type vcan 2>/dev/null || { ok=0; break; }
        created+=("$i")
      fi
      ip link set up "$i" 2>/dev/null || { ok=0; break; }
    done
    if ((ok)); then
      say "created $IFACES on the host kernel ($(uname -r)) with 'ip link add ... type vcan', no VM"
      rc=0; "$@" || rc=$?
      for i in "${created[@]}"; do ip link del dev "$i" 2>/dev/null || true; done
      exit "$rc"
    fi
    for i in "${created[@]}"; do ip link del dev "$i" 2>/dev/null || true; done
  fi
  [[ $MODE == direct ]] && die "this kernel ($(uname -r)) cannot have $IFACES (no vcan module, or not root); use --mode vm"
fi

# ---- 1. install what the guest needs (Debian/Ubuntu; no-op when present) ----------
[[ $(uname -m) == x86_64 ]] || die "the UML guest is only tested on x86_64 (this is $(uname -m))"
pkgs=()
[[ -x $UML ]] || pkgs+=(user-mode-linux)
command -v modprobe >/dev/null || [[ -x /usr/sbin/modprobe ]] || pkgs+=(kmod)
command -v ip >/dev/null || pkgs+=(iproute2)
command -v candump >/dev/null || pkgs+=(can-utils)
command -v gcc >/dev/null || pkgs+=(gcc libc6-dev)
mkdir -p "$CACHE" 2>/dev/null || true
[[ -w $CACHE ]] || CACHE=${XDG_CACHE_HOME:-$HOME/.cache}/caudal-vcan-vm  # not root
mkdir -p "$CACHE"
if ((${#pkgs[@]})); then
  [[ $(id -u) == 0 ]] || die "need root to apt-get install ${pkgs[*]} (or install them first)"
  command -v apt-get >/dev/null || die "no apt-get: install ${pkgs[*]} with this system's package manager"
  say "installing ${pkgs[*]}"
  export DEBIAN_FRONTEND=noninteractive
  for try in 1 2 3; do
    { apt-get update -qq && apt-get install -y -qq --no-install-recommends "${pkgs[@]}"; } \
      >"$CACHE/apt.log" 2>&1 && break
    ((try < 3)) || { cat "$CACHE/apt.log" >&2; die "apt-get install ${pkgs[*]} failed"; }
    sleep 5
  done
fi
KVER=$("$UML" --version)
[[ -f /usr/lib/uml/modules/$KVER/kernel/drivers/net/can/vcan.ko ]] \
  || die "UML $KVER has no vcan.ko under /usr/lib/uml/modules/$KVER (install Debian's user-mode-linux)"

# ---- 2. the xstate shim (see the header) ------------------------------------------
SHIM=$CACHE/uml-xstate-shim.so
cat >"$CACHE/shim.$$.c" <<'EOF'
#define _GNU_SOURCE
#include <dlfcn.h>
#include <stdarg.h>
#include <stdint.h>
#include <string.h>
#include <sys/ptrace.h>
#include <sys/types.h>
#include <sys/uio.h>
#define NT_X86_XSTATE_ 0x202
#define BIG 65536
static unsigned char buf[BIG] __attribute__((aligned(64)));
static size_t host_size;
/* UML passes its own (smaller) xstate size; the host wants its full size. */
long ptrace(enum __ptrace_request req, ...)
{
	static long (*real)(int, pid_t, void *, void *);
	va_list ap;
	va_start(ap, req);
	pid_t pid = va_arg(ap, pid_t);
	void *addr = va_arg(ap, void *), *data = va_arg(ap, void *);
	va_end(ap);
	if (!real)
		real = (long (*)(int, pid_t, void *, void *))dlsym(RTLD_NEXT, "ptrace");
	if (req == PTRACE_SETREGSET && (uintptr_t)addr == NT_X86_XSTATE_) {
		struct iovec *iov = data;
		if (!host_size) {
			struct iovec t = { buf, BIG };
			if (real(PTRACE_GETREGSET, pid, addr, &t) == 0)
				host_size = t.iov_len;
		}
		if (host_size > iov->iov_len && host_size <= BIG && iov->iov_len >= 576) {
			uint64_t bv;
			memset(buf, 0, host_size);
			memcpy(buf, iov->iov_base, iov->iov_len);
			memcpy(&bv, buf + 512, 8);
			bv &= ~((1ULL << 17) | (1ULL << 18)); /* AMX TILECFG/TILEDATA: init state */
			memcpy(buf + 512, &bv, 8);
			struct iovec t = { buf, host_size };
			return real(PTRACE_SETREGSET, pid, addr, &t);
		}
	}
	return real(req, pid, addr, data);
}
EOF
if [[ ! -s $SHIM ]] || ! cmp -s "$CACHE/shim.$$.c" "$CACHE/shim.c"; then
  gcc -O2 -shared -fPIC -o "$SHIM.$$" "$CACHE/shim.$$.c" -ldl || die "building the xstate shim failed"
  mv "$SHIM.$$" "$SHIM" && mv "$CACHE/shim.$$.c" "$CACHE/shim.c"
fi
rm -f "$CACHE/shim.$$.c"
((INSTALL_ONLY)) && { say "ready (UML $KVER, shim $SHIM)"; exit 0; }

# ---- 3. the guest's files -----------------------------------------------------------
W=$(mktemp -d /tmp/caudal-vcan-vm.XXXXXX)
VM_PID=
kill_vm() { # UML makes itself a process-group leader and writes its pid to uml_dir
  local p
  [[ -n $VM_PID ]] && kill "$VM_PID" 2>/dev/null
  [[ -s $W/vm/pid ]] && p=$(<"$W/vm/pid") && kill -KILL -- "-$p" 2>/dev/null
  return 0
}
cleanup() { kill_vm; rm -rf "$W"; }
trap cleanup EXIT
trap 'exit 143' TERM; trap 'exit 130' INT

for v in $(compgen -e); do
  case $v in LD_PRELOAD|SHLVL|_|PWD|OLDPWD|SHELLOPTS|BASHOPTS|BASH_*) continue ;; esac
  printf 'export %s=%q\n' "$v" "${!v}"
done >"$W/env"
{ printf 'cd -- %q || exit 125\n' "$PWD"; printf '%q ' "$@"; echo; } >"$W/cmd"
: >"$W/stdout"; : >"$W/stderr"
mkdir -p "$W/modroot/lib" && ln -s /usr/lib/uml/modules "$W/modroot/lib/modules"
printf '#!/bin/sh\nexec /usr/sbin/modprobe -d %q "$@"\n' "$W/modroot" >"$W/modprobe"
chmod +x "$W/modprobe"

cat >"$W/init" <<EOF
#!/bin/bash
# PID 1 of the guest. These mounts are the guest's; the host is unaffected.
export PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin
W=$W
fail() { echo "guest-init: \$*" >>\$W/stderr; echo 125 >\$W/rc; echo o >/proc/sysrq-trigger; sleep 60; }
mount -t proc proc /proc && mount -t sysfs sysfs /sys || fail "mount proc/sys"
mountpoint -q /dev || mount -t devtmpfs devtmpfs /dev
mkdir -p /dev/pts /dev/shm
mount -t devpts devpts /dev/pts || fail "mount devpts"
mount -t tmpfs tmpfs /dev/shm; mount -t tmpfs tmpfs /run
echo \$W/modprobe >/proc/sys/kernel/modprobe
ip link set lo up
\$W/modprobe -a can can-raw can-bcm can-gw vcan || fail "modprobe can vcan"
for i in $IFACES; do
  ip link add dev "\$i" type vcan && ip link set up "\$i" || fail "ip link add \$i type vcan"
done
( . \$W/env; exec bash \$W/cmd ) </dev/null >>\$W/stdout 2>>\$W/stderr
echo \$? >\$W/rc.tmp && mv \$W/rc.tmp \$W/rc
sync
echo o >/proc/sysrq-trigger
sleep 60
EOF
chmod +x "$W/init"

# ---- 4. boot --------------------------------------------------------------------------
say "booting a User-Mode Linux $KVER guest ($MEM) with $IFACES up; host kernel $(uname -r) has no vcan"
timeout --kill-after=10 "$TIMEOUT" env LD_PRELOAD="$SHIM" "$UML" \
  mem="$MEM" rootfstype=hostfs rootflags=/ rw init="$W/init" quiet \
  uml_dir="$W" umid=vm con=null ssl=null con0=null,fd:1 \
  </dev/null >"$W/console.log" 2>&1 &
VM_PID=$!
tail -n +1 -q -s 0.2 -f --pid=$VM_PID "$W/stdout" &
T1=$!
tail -n +1 -q -s 0.2 -f --pid=$VM_PID "$W/stderr" >&2 &
T2=$!
T3=
((VERBOSE)) && { tail -n +1 -q -s 0.2 -f --pid=$VM_PID "$W/console.log" >&2 & T3=$!; }
vm_rc=0; wait $VM_PID || vm_rc=$?
VM_PID=
kill_vm
wait $T1 $T2 $T3 2>/dev/null || true

if [[ -s $W/rc ]]; then
  rc=$(<"$W/rc")
elif ((vm_rc == 124)); then
  say "timed out after ${TIMEOUT}s"; rc=124
else
  rc=125
fi
if ((rc == 125)) && ((!VERBOSE)); then
  say "the guest gave no status (UML exit $vm_rc); its console log:"
  tail -n 40 "$W/console.log" >&2
fi
exit "$rc"

#!/usr/bin/env bash
# Run the project (e.g. its test suite) against the OTHER Debian release's FEniCSx stack
# from one machine, in a debootstrap'ed chroot:
#   Debian 12 host (dolfinx 0.5.2)        -> builds a trixie root   (Debian 13, dolfinx 0.9)
#   Debian 13 / trixie/sid host (0.9)     -> builds a bookworm root (Debian 12, dolfinx 0.5.2)
#
# Usage (as root):
#   scripts/other_debian.sh suite          print the suite name of the other release
#   scripts/other_debian.sh build          build the root if it is not complete yet
#   scripts/other_debian.sh run CMD...     build if needed, then run CMD inside the root
#   scripts/other_debian.sh path           print the root directory
#   scripts/other_debian.sh clean          delete the root (refuses while anything is mounted in it)
#
# Examples:
#   scripts/other_debian.sh run bash -c 'scripts/setup.sh "$SKIN_VENV" && "$SKIN_VENV"/bin/python -m pytest -q'
#   scripts/other_debian.sh run bash -c 'mpirun -n 2 "$SKIN_VENV"/bin/python -m pytest -q tests/test_x.py'
#
# The root lives in $REPO/.cache/debian-SUITE (.cache/ must be git-ignored); a complete build
# is marked by $ROOT/.skin_fenicsx_ready (holds the build timings), an incomplete one is deleted
# and rebuilt. Packages come from the Debian mirror the host's apt sources use (override with
# SKIN_DEBIAN_MIRROR / SKIN_DEBIAN_SECURITY_MIRROR). Build logs: /tmp/other_debian-SUITE-*.log
# (override the directory with SKIN_OTHER_DEBIAN_LOGDIR).
#
# Inside the root, CMD runs with
#   cwd /repo               the checkout, bind-mounted read-write (the root's own directory
#                           /repo/.cache/debian-SUITE is masked by an empty read-only tmpfs)
#   HOME=/root, PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin, LANG=C.UTF-8
#   OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1  (mpirun works as root)
#   OMPI_MCA_btl=self,sm    (single node; silences Open MPI 5's "Unable to find reachable
#                           pairing" tcp warnings; an OMPI_MCA_* set by the caller wins)
#   SKIN_VENV=/repo/.cache/venv-SUITE
#                           the virtualenv to use in the root: create it with
#                           scripts/setup.sh "$SKIN_VENV". Never use the host's .venv there
#                           (it is bound to the host's python).
#   SKIN_OTHER_DEBIAN=SUITE
# The rest of the host environment is dropped, except SKIN_* (SKIN_VENV is always overridden),
# OMPI_MCA_*, CI, PYTEST_ADDOPTS, OMP_NUM_THREADS, OPENBLAS_NUM_THREADS and TERM.
#
# /proc, /sys, /dev, /dev/pts, /dev/shm and /repo are mounted in a private mount namespace
# (unshare -m) that dies with the command, so no mount is ever visible to or left behind on the
# host; they are also unmounted explicitly on exit (trap). The exit status is CMD's.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
self="$here/scripts/$(basename "${BASH_SOURCE[0]}")"

die() { echo "[other_debian] error: $*" >&2; exit 1; }
log() { echo "[other_debian] $*" >&2; }

# ---------------------------------------------------------------- which release to build
host_release() {
  local v
  v="$(cat /etc/debian_version 2>/dev/null || true)"
  case "$v" in
    12|12.*|bookworm*) echo bookworm ;;
    13|13.*|trixie*|*sid*) echo trixie ;;
    *) die "unsupported host Debian release '$v' (/etc/debian_version)" ;;
  esac
}
other_suite() {
  case "$(host_release)" in
    bookworm) echo trixie ;;
    trixie) echo bookworm ;;
  esac
}

suite="$(other_suite)"
host_suite="$(host_release)"
cache="$here/.cache"
root="$cache/debian-$suite"
stamp="$root/.skin_fenicsx_ready"
lock="$cache/debian-$suite.lock"
logdir="${SKIN_OTHER_DEBIAN_LOGDIR:-/tmp}"
venv_in_root="/repo/.cache/venv-$suite"
pkgs=(python3-dolfinx-real python3-gmsh python3-yaml python3-pytest python3-matplotlib
      python3-scipy python3-venv python3-pip libopenblas0-serial openmpi-bin make git
      ca-certificates)
std_path=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin

# ---------------------------------------------------------------- mirror of the host's apt sources
# Prints "URI SUITE" lines for every 'deb' entry of the host's sources (one-line .list files
# and deb822 .sources files; like apt, only files ending in .list/.sources are read).
host_apt_entries() {
  local f files=()
  [ -f /etc/apt/sources.list ] && files+=(/etc/apt/sources.list)
  for f in /etc/apt/sources.list.d/*.list; do [ -f "$f" ] && files+=("$f"); done
  for f in "${files[@]}"; do
    # deb [opts] URI SUITE COMPONENTS...
    sed -e 's/#.*//' -e 's/\[[^]]*\]//' "$f" | awk '$1 == "deb" && NF >= 3 { print $2, $3 }'
  done
  for f in /etc/apt/sources.list.d/*.sources; do
    [ -f "$f" ] || continue
    awk '
      function flush(   i, j, nu, ns, us, ss) {
        if (types ~ /(^| )deb( |$)/ && enabled !~ /^(no|false)$/) {
          nu = split(uris, us, " "); ns = split(suites, ss, " ")
          for (i = 1; i <= nu; i++) for (j = 1; j <= ns; j++) print us[i], ss[j]
        }
        types = ""; uris = ""; suites = ""; enabled = ""
      }
      { sub(/#.*/, "") }
      /^[ \t]*$/ { flush(); next }
      /^[A-Za-z-]+:/ {
        key = tolower($1); sub(/:$/, "", key); $1 = ""; sub(/^[ \t]+/, "")
        if (key == "types") types = $0
        else if (key == "uris") uris = $0
        else if (key == "suites") suites = $0
        else if (key == "enabled") enabled = tolower($0)
        next
      }
      { if (key == "uris") uris = uris " " $0; else if (key == "suites") suites = suites " " $0 }
      END { flush() }' "$f"
  done
}
pick_mirror() {   # $1 = "main" or "security"
  local want="$1" uri s fallback
  while read -r uri s; do
    uri="${uri%/}"
    case "$uri" in http://*|https://*) ;; *) continue ;; esac
    if [ "$want" = security ]; then
      case "$s" in *-security|*/updates) echo "$uri"; return ;; esac
    else
      [ "$s" = "$host_suite" ] && { echo "$uri"; return; }
      case "$s" in bookworm|trixie|sid|stable|testing|unstable) fallback="${fallback:-$uri}" ;; esac
    fi
  done < <(host_apt_entries)
  if [ -n "${fallback:-}" ]; then echo "$fallback"
  elif [ "$want" = security ]; then echo http://deb.debian.org/debian-security
  else echo http://deb.debian.org/debian
  fi
}

# ---------------------------------------------------------------- mounts
. "$here/scripts/mounts.sh"   # mounts_below, unmount_all
safe_delete_root() {
  [ -e "$root" ] || return 0
  unmount_all
  if [ -n "$(mounts_below "$root")" ]; then
    die "refusing to delete $root: something is still mounted below it:
$(mounts_below "$root")"
  fi
  rm -rf --one-file-system -- "$root"
}
bind() {   # bind SRC DST: non-recursive bind, made private so nothing propagates to the host
  mkdir -p "$2"
  mount --bind "$1" "$2"
  mount --make-private "$2"
}
mount_root() {   # called inside the private mount namespace
  mount --make-rprivate / 2>/dev/null || true
  mkdir -p "$root/proc" "$root/sys" "$root/dev"
  mount -t proc proc "$root/proc"
  bind /sys "$root/sys"
  bind /dev "$root/dev"
  [ -d /dev/pts ] && bind /dev/pts "$root/dev/pts"
  # a private /dev/shm for MPI shared memory (mounted on top of the bind, not on the host's /dev/shm)
  mkdir -p "$root/dev/shm" 2>/dev/null || true
  mount -t tmpfs -o mode=1777,nosuid,nodev shm "$root/dev/shm"
  if [ "${1:-}" = with-repo ]; then
    bind "$here" "$root/repo"
    # hide the root from itself (no recursion into it, no accidental deletion from inside)
    case "$root" in
      "$here"/*) mount -t tmpfs -o ro,size=4k,mode=755 masked "$root/repo/${root#"$here"/}" ;;
    esac
  fi
}

# ---------------------------------------------------------------- build
in_root() {   # run a command in the root with a clean environment (used during the build)
  chroot "$root" /usr/bin/env -i HOME=/root PATH="$std_path" LANG=C.UTF-8 \
    DEBIAN_FRONTEND=noninteractive "$@"
}
do_build() {   # called inside the private mount namespace, with the lock held
  if [ -f "$stamp" ]; then return 0; fi
  local mirror secmirror t0 t1 t2 dlog alog
  mirror="${SKIN_DEBIAN_MIRROR:-$(pick_mirror main)}"
  secmirror="${SKIN_DEBIAN_SECURITY_MIRROR:-$(pick_mirror security)}"
  dlog="$logdir/other_debian-$suite-debootstrap.log"
  alog="$logdir/other_debian-$suite-apt.log"
  mkdir -p "$logdir" "$cache"

  if [ -e "$root" ]; then
    log "removing incomplete root $root"
    safe_delete_root
  fi
  if ! command -v debootstrap >/dev/null 2>&1; then
    log "installing debootstrap on the host"
    DEBIAN_FRONTEND=noninteractive apt-get update -qq >"$logdir/other_debian-host-apt.log" 2>&1
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends debootstrap \
      >>"$logdir/other_debian-host-apt.log" 2>&1 \
      || die "apt-get install debootstrap failed, see $logdir/other_debian-host-apt.log"
  fi

  log "debootstrap --variant=minbase $suite $root $mirror   (log: $dlog)"
  t0=$(date +%s)
  if ! debootstrap --variant=minbase "$suite" "$root" "$mirror" >"$dlog" 2>&1; then
    tail -n 20 "$dlog" >&2
    unmount_all
    die "debootstrap failed, see $dlog (the incomplete root is deleted on the next build)"
  fi
  unmount_all   # debootstrap may leave /proc or /sys mounted in the target
  t1=$(date +%s)

  # apt sources (same mirror as the host), DNS, no service starts, git trusts /repo
  local comps=main
  cat >"$root/etc/apt/sources.list" <<EOF
deb $mirror $suite $comps
deb $mirror $suite-updates $comps
deb $secmirror $suite-security $comps
EOF
  cp -L /etc/resolv.conf "$root/etc/resolv.conf" 2>/dev/null || true
  [ -f /etc/hosts ] && cp -L /etc/hosts "$root/etc/hosts"
  printf '#!/bin/sh\nexit 101\n' >"$root/usr/sbin/policy-rc.d"
  chmod 755 "$root/usr/sbin/policy-rc.d"
  printf '[safe]\n\tdirectory = *\n' >"$root/root/.gitconfig"

  mount_root
  log "apt-get install in the root: ${pkgs[*]}   (log: $alog)"
  if ! { in_root apt-get update &&
         in_root apt-get install -y --no-install-recommends "${pkgs[@]}" &&
         in_root apt-get clean; } >"$alog" 2>&1; then
    tail -n 20 "$alog" >&2
    unmount_all
    die "package installation in the root failed, see $alog"
  fi
  local versions
  versions="$(in_root /usr/bin/python3 -c 'import sys, dolfinx, ufl, basix, petsc4py
print("python", sys.version.split()[0], "dolfinx", dolfinx.__version__, "ufl", ufl.__version__,
      "basix", basix.__version__, "petsc4py", petsc4py.__version__)' 2>&1)" \
    || { unmount_all; die "dolfinx does not import in the root: $versions"; }
  unmount_all
  t2=$(date +%s)
  {
    echo "suite=$suite"
    echo "mirror=$mirror"
    echo "built=$(date -u +%Y-%m-%dT%H:%M:%SZ)"
    echo "debootstrap_seconds=$((t1 - t0))"
    echo "packages_seconds=$((t2 - t1))"
    echo "total_seconds=$((t2 - t0))"
    echo "versions=$versions"
  } >"$stamp.tmp"
  mv "$stamp.tmp" "$stamp"
  log "built $root in $((t2 - t0)) s (debootstrap $((t1 - t0)) s, packages $((t2 - t1)) s): $versions"
}

do_run() {   # called inside the private mount namespace
  [ $# -gt 0 ] || die "usage: $0 run CMD [ARGS...]"
  local envs=(HOME=/root PATH="$std_path" LANG=C.UTF-8
              OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
              OMPI_MCA_btl=self,sm  # one node; Open MPI 5's tcp btl warns about the ifb* interfaces
              SKIN_OTHER_DEBIAN="$suite")
  local name
  while IFS='=' read -r name _; do
    case "$name" in
      SKIN_VENV|SKIN_OTHER_DEBIAN) ;;
      SKIN_*|OMPI_MCA_*|CI|PYTEST_ADDOPTS|OMP_NUM_THREADS|OPENBLAS_NUM_THREADS|TERM) envs+=("$name=${!name}") ;;
    esac
  done < <(env | grep -E '^[A-Za-z_][A-Za-z0-9_]*=' || true)
  envs+=(SKIN_VENV="$venv_in_root")
  mount_root with-repo
  local rc=0
  chroot "$root" /usr/bin/env -i "${envs[@]}" /bin/bash -c 'cd /repo && exec "$@"' bash "$@" || rc=$?
  unmount_all
  return $rc
}

# ---------------------------------------------------------------- entry points
# Internal: re-executed inside "unshare -m" with the lock held.
if [ "${1:-}" = __ns ]; then
  shift
  trap unmount_all EXIT
  trap 'exit 130' INT
  trap 'exit 143' TERM
  what="$1"; shift
  case "$what" in
    build) do_build ;;
    run) do_run "$@" ;;
  esac
  exit $?
fi

need_root() { [ "$(id -u)" -eq 0 ] || die "must run as root (debootstrap, chroot, mount)"; }
in_namespace() {   # in_namespace build|run ARGS...
  need_root
  mkdir -p "$cache"
  command -v unshare >/dev/null || die "unshare (util-linux) is required"
  if [ "$1" = build ] || [ ! -f "$stamp" ]; then
    if [ ! -f "$stamp" ] && [ -n "$(mounts_below "$root")" ]; then
      # left over from elsewhere on the host: never build or delete through a live mount
      log "unmounting stale mounts below $root"
      unmount_all
      [ -z "$(mounts_below "$root")" ] || die "still mounted below $root: $(mounts_below "$root")"
    fi
    # building is exclusive; running only waits for a build in progress
    flock "$lock" unshare -m --propagation private "$self" __ns build
  fi
  [ "$1" = build ] && return 0
  shift
  flock -s "$lock" unshare -m --propagation private "$self" __ns run "$@"
}

cmd="${1:-}"
[ $# -gt 0 ] && shift
case "$cmd" in
  suite) echo "$suite" ;;
  path) echo "$root" ;;
  build) in_namespace build; cat "$stamp" ;;
  run) in_namespace run "$@" ;;
  clean)
    need_root
    mkdir -p "$cache"
    exec 9>"$lock"; flock 9
    safe_delete_root
    log "removed $root" ;;
  mirror) echo "$(pick_mirror main) $(pick_mirror security)" ;;
  ""|-h|--help|help) sed -n '2,/^set -euo/p' "$self" | sed -e '$d' -e 's/^# \{0,1\}//' ;;
  *) die "unknown subcommand '$cmd' (suite | build | run CMD... | path | clean)" ;;
esac

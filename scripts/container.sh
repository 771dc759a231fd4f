#!/usr/bin/env bash
# Build the project's container image from the Dockerfile and test it (`make test-container`).
#
# Usage:
#   scripts/container.sh test       base image, image, then a build step FROM the image that runs
#                                   the demo, checks its outputs and runs quick tests (1 and 2 ranks)
#   scripts/container.sh build      base image and image only
#   scripts/container.sh base       the base image only
#   scripts/container.sh engine     print the engine that would be used (docker or podman)
#   scripts/container.sh clean      delete the cached base roots and the private podman storage
#   scripts/container.sh in-image   the checks themselves (run inside the image by `test`)
#
# Settings (environment; `make test-container DEBIAN_RELEASE=trixie` passes them through):
#   DEBIAN_RELEASE         bookworm (Debian 12) or trixie (Debian 13); default: the Dockerfile's
#                          ARG DEBIAN_RELEASE
#   SKIN_CONTAINER_ENGINE  docker or podman; default: docker if `docker info` succeeds, else podman
#   SKIN_CONTAINER_BASE    where the base image debian:RELEASE-slim comes from:
#                          debootstrap  a minbase root built here and imported (podman's default)
#                          registry     the image in the engine's store, else pulled
#                          auto         docker's default: registry, and debootstrap if the pull fails
#   SKIN_CONTAINER_TESTS   the quick tests run in the image (default: quick_tests below; a
#                          listed file missing from the image is skipped with a warning)
#   SKIN_CONTAINER_NP      ranks of the parallel part (default 2)
#   SKIN_CONTAINER_LOGDIR  where the logs go (default /tmp): container-RELEASE-{base,image,checks}.log
#   SKIN_DEBIAN_MIRROR, SKIN_DEBIAN_SECURITY_MIRROR   mirrors of the debootstrap root (default:
#                          those of the host's apt sources, as scripts/other_debian.sh picks them)
#   SKIN_PODMAN_STORAGE    podman's storage: ram (a tmpfs in a private mount namespace, gone
#                          when the command ends), disk ($REPO/.cache/podman, kept), or auto
#                          (default: ram if MemAvailable >= 12 GiB, else disk)
#
# Image tags: skin-fenicsx:RELEASE, and skin-fenicsx:latest for the Dockerfile's default release.
#
# podman (no Docker engine): runs as root with rootless-style flags, in a storage of its own
# (vfs driver), builds under chroot isolation and never pulls. The base is a debootstrap
# --variant=minbase root of RELEASE with the apt/dpkg settings and the path excludes of Debian's
# -slim images, cached in $REPO/.cache/container-base-RELEASE (complete when it holds
# .skin_fenicsx_ready, which records its timings; an incomplete one is rebuilt), and imported as
# debian:RELEASE-slim. vfs keeps a full copy of the image tree per container, and deleting such
# a tree (about 65,000 files) on this project's disks took 3 min, so by default the storage
# lives in RAM (peak 4.5-5.2 GiB) and is dropped whole at the end. `podman run` is not needed:
# the checks run in a RUN step of a build. Missing tools (podman, debootstrap) are installed
# with apt-get.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
self="$here/scripts/$(basename "${BASH_SOURCE[0]}")"
cd "$here"

die() { echo "[container] error: $*" >&2; exit 1; }
log() { echo "[container] $*" >&2; }

quick_tests="tests/test_config_errors.py tests/test_foundation.py tests/test_constitutive.py
tests/test_observers.py tests/test_parallel.py"

default_release() {
  sed -n 's/^ARG DEBIAN_RELEASE=\([a-z]*\).*/\1/p' "$here/Dockerfile" | head -n 1
}
release="${DEBIAN_RELEASE:-}"
[ -n "$release" ] || release="$(default_release)"
case "$release" in
  bookworm|trixie) ;;
  *) die "DEBIAN_RELEASE must be bookworm or trixie, not '$release'" ;;
esac
image="skin-fenicsx"
cache="$here/.cache"
root="$cache/container-base-$release"
stamp="$root/.skin_fenicsx_ready"
lock="$cache/container-base-$release.lock"
logdir="${SKIN_CONTAINER_LOGDIR:-/tmp}"
podman_dir="${SKIN_PODMAN_DIR:-$cache/podman}"   # SKIN_PODMAN_DIR: internal (the tmpfs)
std_path=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin

# ---------------------------------------------------------------- tools
as_root() { if [ "$(id -u)" -eq 0 ]; then "$@"; else sudo "$@"; fi; }
apt_updated=0
apt_install() {   # apt_install PKG...: install the packages missing on the host
  local p missing=()
  for p in "$@"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
  done
  [ ${#missing[@]} -gt 0 ] || return 0
  command -v apt-get >/dev/null || die "missing ${missing[*]} and no apt-get to install them"
  log "installing on the host: ${missing[*]}   (log: $logdir/container-host-apt.log)"
  mkdir -p "$logdir"
  if [ "$apt_updated" = 0 ]; then
    as_root env DEBIAN_FRONTEND=noninteractive apt-get update -qq >"$logdir/container-host-apt.log" 2>&1 \
      || die "apt-get update failed, see $logdir/container-host-apt.log"
    apt_updated=1
  fi
  as_root env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
    "${missing[@]}" >>"$logdir/container-host-apt.log" 2>&1 \
    || die "apt-get install ${missing[*]} failed, see $logdir/container-host-apt.log"
}

engine() {
  case "${SKIN_CONTAINER_ENGINE:-}" in
    docker|podman) echo "$SKIN_CONTAINER_ENGINE"; return ;;
    "") ;;
    *) die "SKIN_CONTAINER_ENGINE must be docker or podman" ;;
  esac
  if command -v docker >/dev/null 2>&1 && timeout 20 docker info >/dev/null 2>&1; then
    echo docker
  else
    echo podman
  fi
}
# The engine command: docker as it is; podman with its own storage, vfs and no systemd.
ctr() {
  if [ "$eng" = docker ]; then
    docker "$@"
  else
    podman --root "$podman_dir/storage" --runroot "$podman_dir/run" --storage-driver vfs \
      --cgroup-manager cgroupfs --events-backend file "$@"
  fi
}
image_ref() {   # the name a FROM line uses for the tag $1 of the project's image
  if [ "$eng" = podman ]; then echo "localhost/$image:$1"; else echo "$image:$1"; fi
}

# ---------------------------------------------------------------- base image from debootstrap
. "$here/scripts/mounts.sh"   # mounts_below, unmount_all
mirror_of() {   # main | security: the mirror of the host's apt sources (scripts/other_debian.sh)
  local m
  if [ "$1" = main ] && [ -n "${SKIN_DEBIAN_MIRROR:-}" ]; then echo "$SKIN_DEBIAN_MIRROR"; return; fi
  if [ "$1" = security ] && [ -n "${SKIN_DEBIAN_SECURITY_MIRROR:-}" ]; then
    echo "$SKIN_DEBIAN_SECURITY_MIRROR"; return
  fi
  m="$("$here/scripts/other_debian.sh" mirror 2>/dev/null)" || m=""
  [ -n "$m" ] || die "no Debian mirror found in the host's apt sources: set SKIN_DEBIAN_MIRROR"
  if [ "$1" = main ]; then echo "${m%% *}"; else echo "${m##* }"; fi
}
slim_root() {   # what Debian's -slim images set up: no docs/man/locales, apt/dpkg tuned for builds
  local d="$root/etc/dpkg/dpkg.cfg.d" a="$root/etc/apt/apt.conf.d"
  mkdir -p "$d" "$a"
  printf '%s\n' 'path-exclude /usr/share/doc/*' 'path-include /usr/share/doc/*/copyright' \
    'path-exclude /usr/share/groff/*' 'path-exclude /usr/share/info/*' \
    'path-exclude /usr/share/linda/*' 'path-exclude /usr/share/lintian/overrides/*' \
    'path-exclude /usr/share/locale/*' 'path-include /usr/share/locale/locale.alias' \
    'path-exclude /usr/share/man/*' >"$d/docker"
  echo force-unsafe-io >"$d/docker-apt-speedup"
  local clean='"rm -f /var/cache/apt/archives/*.deb /var/cache/apt/archives/partial/*.deb /var/cache/apt/*.bin || true";'
  printf 'DPkg::Post-Invoke { %s };\nAPT::Update::Post-Invoke { %s };\nDir::Cache::pkgcache "";\nDir::Cache::srcpkgcache "";\n' \
    "$clean" "$clean" >"$a/docker-clean"
  echo 'Acquire::GzipIndexes "true";' >"$a/docker-gzip-indexes"
  echo 'Acquire::Languages "none";' >"$a/docker-no-languages"
  echo 'Apt::AutoRemove::SuggestsImportant "false";' >"$a/docker-autoremove-suggests"
  printf '#!/bin/sh\nexit 101\n' >"$root/usr/sbin/policy-rc.d"
  chmod 755 "$root/usr/sbin/policy-rc.d"
  # drop what the excludes would have kept out of the packages debootstrap installed
  find "$root/usr/share/doc" -mindepth 1 -not -name copyright -not -type d -delete 2>/dev/null || true
  find "$root/usr/share/doc" -mindepth 1 -type d -empty -delete 2>/dev/null || true
  rm -rf "$root"/usr/share/{groff,info,linda,man}/* "$root"/usr/share/lintian/overrides/*
  find "$root/usr/share/locale" -mindepth 1 -maxdepth 1 -not -name locale.alias \
    -exec rm -rf {} + 2>/dev/null || true
  rm -rf "$root"/var/cache/apt/*.bin "$root"/var/cache/apt/archives/*.deb "$root"/var/lib/apt/lists/*
}
do_base_root() {   # inside a private mount namespace, with the lock held
  [ -f "$stamp" ] && return 0
  local mirror secmirror t0 t1 dlog="$logdir/container-$release-base.log"
  mirror="$(mirror_of main)"; secmirror="$(mirror_of security)"
  mkdir -p "$logdir" "$cache"
  if [ -e "$root" ]; then
    log "removing incomplete root $root"
    unmount_all
    [ -z "$(mounts_below "$root")" ] || die "refusing to delete $root: mounts below it"
    rm -rf --one-file-system -- "$root"
  fi
  log "debootstrap --variant=minbase $release $root $mirror   (log: $dlog)"
  t0=$(date +%s)
  if ! debootstrap --variant=minbase "$release" "$root" "$mirror" >"$dlog" 2>&1; then
    tail -n 20 "$dlog" >&2
    unmount_all
    die "debootstrap failed, see $dlog (the incomplete root is deleted on the next build)"
  fi
  unmount_all
  cat >"$root/etc/apt/sources.list" <<EOF
deb $mirror $release main
deb $mirror $release-updates main
deb $secmirror $release-security main
EOF
  slim_root
  t1=$(date +%s)
  {
    echo "suite=$release"
    echo "mirror=$mirror"
    echo "built=$(date -u +%Y-%m-%dT%H:%M:%SZ)"
    echo "debootstrap_seconds=$((t1 - t0))"
  } >"$stamp.tmp"
  mv "$stamp.tmp" "$stamp"
  log "built $root in $((t1 - t0)) s"
}
base_root() {
  [ -f "$stamp" ] && return 0
  [ "$(id -u)" -eq 0 ] || die "building the base root needs root (debootstrap)"
  apt_install debootstrap
  mkdir -p "$cache"
  flock "$lock" unshare -m --propagation private "$self" __base_root
}
import_base() {   # import the cached root as debian:RELEASE-slim unless this very root is in
  local built have
  built="$(sed -n 's/^built=//p' "$stamp")"
  have="$(ctr image inspect --format '{{ index .Config.Labels "org.skin-fenicsx.base" }}' \
          "debian:$release-slim" 2>/dev/null || true)"
  if [ "$have" = "debootstrap $release $built" ]; then
    log "base image debian:$release-slim: the debootstrap root of $built"
    return 0
  fi
  log "importing $root as debian:$release-slim"
  tar -C "$root" --numeric-owner --exclude=./.skin_fenicsx_ready -cf - . |
    ctr import --change "ENV PATH=$std_path" --change 'CMD ["bash"]' \
      --change "LABEL org.skin-fenicsx.base=\"debootstrap $release $built\"" \
      - "debian:$release-slim" >/dev/null
}
base_image() {
  local how="${SKIN_CONTAINER_BASE:-}"
  [ -n "$how" ] || { if [ "$eng" = podman ]; then how=debootstrap; else how=auto; fi; }
  case "$how" in
    debootstrap) ;;
    registry|auto)
      if ctr image inspect "debian:$release-slim" >/dev/null 2>&1; then
        log "base image debian:$release-slim: already in the $eng store"; return 0
      fi
      if ctr pull "debian:$release-slim"; then return 0; fi
      [ "$how" = auto ] || die "could not pull debian:$release-slim"
      log "no debian:$release-slim from a registry: building it with debootstrap" ;;
    *) die "SKIN_CONTAINER_BASE must be debootstrap, registry or auto" ;;
  esac
  base_root
  import_base
}

# ---------------------------------------------------------------- image and checks
build_image() {
  local args=(build --build-arg "DEBIAN_RELEASE=$release" -t "$image:$release")
  [ "$release" = "$(default_release)" ] && args+=(-t "$image:latest")
  if [ "$eng" = podman ]; then
    # one commit at the end instead of a full vfs copy for every instruction
    args+=(--pull=never --isolation=chroot --layers=false)
  else
    docker buildx version >/dev/null 2>&1 && args+=(--progress=plain)
  fi
  local rc=0
  ctr "${args[@]}" "$here" 2>&1 | tee "$logdir/container-$release-image.log" || rc=$?
  [ "$rc" -eq 0 ] || die "the image build failed, see $logdir/container-$release-image.log"
  [ "$eng" = podman ] && ctr image prune -f >/dev/null 2>&1 || true
}
check_image() {   # a build step FROM the image runs `in-image`; nothing of it is kept
  local ctx tests np="${SKIN_CONTAINER_NP:-2}" rc=0
  tests="$(echo ${SKIN_CONTAINER_TESTS:-$quick_tests})"
  ctx="$(mktemp -d)"
  # the checks stage is never committed: only its marker file is copied into an empty image
  cat >"$ctx/Containerfile" <<EOF
FROM $(image_ref "$release") AS checks
RUN SKIN_CONTAINER_TESTS="$tests" SKIN_CONTAINER_NP=$np scripts/container.sh in-image \\
    && echo passed >/checks-passed
FROM scratch
COPY --from=checks /checks-passed /checks-passed
EOF
  local args=(build --no-cache -f "$ctx/Containerfile" --iidfile "$ctx/iid")
  if [ "$eng" = podman ]; then
    args+=(--pull=never --isolation=chroot --layers=false)
  else
    docker buildx version >/dev/null 2>&1 && args+=(--progress=plain)
  fi
  ctr "${args[@]}" "$ctx" 2>&1 | tee "$logdir/container-$release-checks.log" || rc=$?
  if [ -s "$ctx/iid" ]; then ctr rmi "$(cat "$ctx/iid")" >/dev/null 2>&1 || true; fi
  rm -rf "$ctx"
  [ "$rc" -eq 0 ] || die "the checks in the image failed, see $logdir/container-$release-checks.log"
}

# Inside the image (cwd /app, the venv /opt/venv): the demo and its check, the quick tests.
in_image() {
  local venv=/opt/venv np="${SKIN_CONTAINER_NP:-2}" t f tests=() times=()
  for f in ${SKIN_CONTAINER_TESTS:-$quick_tests}; do
    if [ -e "$f" ]; then tests+=("$f"); else log "warning: $f is not in the image, skipped"; fi
  done
  [ ${#tests[@]} -gt 0 ] || die "none of the quick tests is in the image: ${SKIN_CONTAINER_TESTS:-$quick_tests}"
  echo "[container] in the image: $(. /etc/os-release && echo "$PRETTY_NAME"), $("$venv/bin/python" -c \
    'import sys, dolfinx; print("python", sys.version.split()[0], "dolfinx", dolfinx.__version__)')"
  t=$(date +%s)
  make demo VENV="$venv" STAMP=container
  "$venv/bin/python" scripts/check_run.py results/demo-container
  times+=("demo+check $(( $(date +%s) - t )) s")
  t=$(date +%s)
  "$venv/bin/python" -m pytest -q -p no:cacheprovider --color=no "${tests[@]}"
  times+=("tests serial $(( $(date +%s) - t )) s")
  t=$(date +%s)
  mpirun -n "$np" "$venv/bin/python" -m pytest -q -p no:cacheprovider --color=no -m "not serial" \
    "${tests[@]}"
  times+=("tests $np ranks $(( $(date +%s) - t )) s")
  echo "[container] in-image times: $(IFS=,; echo "${times[*]}" | sed 's/,/, /g')"
}

# ---------------------------------------------------------------- entry points
if [ "${1:-}" = __base_root ]; then
  trap unmount_all EXIT
  do_base_root
  exit 0
fi
storage_mode() {
  local avail
  case "${SKIN_PODMAN_STORAGE:-auto}" in
    ram|disk) echo "$SKIN_PODMAN_STORAGE" ;;
    auto)
      avail="$(awk '/^MemAvailable:/ { print int($2 / 1048576) }' /proc/meminfo)"
      if [ "${avail:-0}" -ge 12 ]; then echo ram; else echo disk; fi ;;
    *) die "SKIN_PODMAN_STORAGE must be ram, disk or auto" ;;
  esac
}
if [ "${1:-}" = __ram ]; then   # inside a private mount namespace: the storage on a new tmpfs
  shift
  export SKIN_PODMAN_DIR="$cache/podman-ram"
  mkdir -p "$SKIN_PODMAN_DIR"
  mount --make-rprivate / 2>/dev/null || true
  mount -t tmpfs -o "size=${SKIN_PODMAN_RAM_SIZE:-16g},mode=700" skin-podman "$SKIN_PODMAN_DIR"
  exec "$self" "$@"
fi

cmd="${1:-}"
[ $# -gt 0 ] && shift
case "$cmd" in
  in-image) in_image ;;
  engine) engine ;;
  base|build|test)
    eng="$(engine)"
    mkdir -p "$logdir"
    [ "$eng" = docker ] || apt_install podman
    if [ "$eng" = podman ] && [ -z "${SKIN_PODMAN_DIR:-}" ] && [ "$(storage_mode)" = ram ]; then
      [ "$(id -u)" -eq 0 ] || die "podman storage in RAM needs root (SKIN_PODMAN_STORAGE=disk)"
      exec unshare -m --propagation private "$self" __ram "$cmd" "$@"
    fi
    start=$(date +%s); t=$start
    log "engine $eng, Debian $release$([ "$eng" = docker ] || echo ", storage $podman_dir"), load $(cut -d' ' -f1-3 /proc/loadavg)"
    base_image
    times=("base $(( $(date +%s) - t )) s")
    if [ "$cmd" != base ]; then
      t=$(date +%s); build_image; times+=("image $(( $(date +%s) - t )) s")
    fi
    if [ "$cmd" = test ]; then
      t=$(date +%s); check_image; times+=("checks $(( $(date +%s) - t )) s")
      inner="$(sed -n 's/^\[container\] in-image times: //p' "$logdir/container-$release-checks.log" | tail -n 1)"
      [ -z "$inner" ] || times[-1]+=" ($inner)"
    fi
    log "$release with $eng: $(IFS=';'; echo "${times[*]}" | sed 's/;/; /g'); total $(( $(date +%s) - start )) s; load $(cut -d' ' -f1-3 /proc/loadavg)"
    ;;
  clean)
    mkdir -p "$cache"
    for r in "$cache"/container-base-*; do
      [ -d "$r" ] || continue
      [ -z "$(mounts_below "$r")" ] || die "refusing to delete $r: mounts below it"
      rm -rf --one-file-system -- "$r"
    done
    rm -f "$cache"/container-base-*.lock
    if [ -d "$podman_dir" ]; then
      eng=podman
      command -v podman >/dev/null && ctr system reset -f >/dev/null 2>&1 || true
      rm -rf -- "$podman_dir"
    fi
    log "removed the base roots and $podman_dir" ;;
  ""|-h|--help|help) sed -n '2,/^set -euo/p' "$self" | sed -e '$d' -e 's/^# \{0,1\}//' ;;
  *) die "unknown subcommand '$cmd' (test | build | base | engine | clean | in-image)" ;;
esac

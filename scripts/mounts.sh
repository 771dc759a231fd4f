# Mount helpers shared by scripts/other_debian.sh and scripts/container.sh (sourced, not run).
# They expect $root (the root whose mounts are meant) and a log function from the caller.

# Mount points below $1, deepest first, as seen in this mount namespace.
mounts_below() {
  awk -v r="$1" '{ t = $5; gsub(/\\040/, " ", t); if (t == r || index(t, r "/") == 1) print t }' \
    /proc/self/mountinfo | sort -r
}
unmount_all() {
  local t
  while read -r t; do
    [ -n "$t" ] || continue
    umount "$t" 2>/dev/null || umount -l "$t" 2>/dev/null || log "warning: could not unmount $t"
  done < <(mounts_below "$root")
}

#!/usr/bin/env bash
# Keeps a reused cargo target directory from filling the disk: every change to a test's code
# links a new test executable (hundreds of MB each) beside the old ones, which cargo never
# deletes. Removes all but the newest executable of each name under DIR/{debug,release}/deps,
# and the incremental caches when they have grown past 8 GiB. Usage: prune-target.sh DIR
set -euo pipefail
dir="${1:?usage: prune-target.sh TARGET_DIR}"
for profile in debug release; do
  deps="$dir/$profile/deps"
  [ -d "$deps" ] || continue
  # Test and bench executables are named NAME-HASH with no extension; newest first per NAME.
  find "$deps" -maxdepth 1 -type f -executable -name '*-*' ! -name '*.*' -printf '%T@ %p\n' |
    sort -rn |
    awk '{ path = $2; name = path; sub(/-[0-9a-f]+$/, "", name); if (seen[name]++) print path }' |
    xargs -r rm -f
  incremental="$dir/$profile/incremental"
  if [ -d "$incremental" ] && [ "$(du -s --block-size=1G "$incremental" | cut -f1)" -gt 8 ]; then
    rm -rf "$incremental"
  fi
done

#!/bin/sh
# Runs a command inside a private network namespace with only `lo` up (docs/METHOD.md §Network: a second guard
# that nothing a test starts can reach another host). As non-root it maps the user to root in a new user
# namespace (unshare -r), which needs unprivileged user namespaces; without them it exits 77, which ctest
# reports as Skipped, with the reason. Usage: netns_run.sh COMMAND [ARGS...]
set -eu
if [ "$(id -u)" = "0" ]; then
  exec unshare -n sh -c 'ip link set lo up && exec "$@"' netns_run "$@"
fi
if ! unshare -rn true 2>/dev/null; then
  echo "netns_run.sh: SKIPPED: cannot create a network namespace as $(id -un): needs root or unprivileged user" \
    "namespaces (sysctl kernel.unprivileged_userns_clone=1)" >&2
  exit 77
fi
exec unshare -rn sh -c 'ip link set lo up && exec "$@"' netns_run "$@"

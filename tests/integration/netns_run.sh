#!/bin/sh
# Runs a command inside a private network namespace with only `lo` up (MISSION §8: a second guard that nothing
# a test starts can reach another host). Usage: netns_run.sh COMMAND [ARGS...]
set -eu
if [ "$(id -u)" != "0" ] && ! unshare -n -r true 2>/dev/null; then
  echo "netns_run.sh: cannot create a network namespace (need root or user namespaces)" >&2
  exit 2
fi
exec unshare -n sh -c 'ip link set lo up && exec "$@"' netns_run "$@"

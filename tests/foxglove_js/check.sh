#!/bin/sh
# Runs a script of this folder (client.mjs or screenshot.mjs) with the pinned packages that `deploy/setup test`
# installs (npm ci of the committed lockfile; the tests themselves run offline, inside a network namespace).
# Usage: check.sh client.mjs ARGS... | check.sh screenshot.mjs ARGS...
# Exit 77 (the suite's "skipped", with the reason on stderr) when node or the packages are missing, e.g. after a
# setup that could not reach the npm registry; otherwise the script's own exit code.
set -eu
DIR="$(cd "$(dirname "$0")" && pwd)"
if ! command -v node >/dev/null; then
  echo "check.sh: SKIPPED: node is not installed (deploy/setup test installs nodejs)" >&2
  exit 77
fi
if [ ! -d "$DIR/node_modules/@foxglove/ws-protocol" ]; then
  echo "check.sh: SKIPPED: $DIR/node_modules is missing: run deploy/setup test where the npm registry is" \
    "reachable (npm ci of the committed lockfile)" >&2
  exit 77
fi
script="$1"
shift
exec node "$DIR/$script" "$@"

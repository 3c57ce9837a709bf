#!/bin/sh
# Runs SCRIPT of the npm folder DIR (tests/mcap_js, tests/foxglove_js) with node and the pinned packages that
# `deploy/setup test` installs there (npm ci of the committed lockfile; the tests themselves run offline, inside a
# network namespace). PACKAGE is one the folder's scripts need, to tell an installed folder from a bare one.
# Usage: npm_check.sh DIR PACKAGE SCRIPT ARGS...
# Exit 77 (the suite's "skipped", with the reason on stderr) when node or the packages are missing, e.g. after a
# setup that could not reach the npm registry; otherwise the script's own exit code.
set -eu
DIR="$(cd "$1" && pwd)"
package="$2"
script="$3"
shift 3
if ! command -v node >/dev/null; then
  echo "npm_check.sh: SKIPPED: node is not installed (deploy/setup test installs nodejs)" >&2
  exit 77
fi
if [ ! -d "$DIR/node_modules/$package" ]; then
  echo "npm_check.sh: SKIPPED: $DIR/node_modules is missing: run deploy/setup test where the npm registry is" \
    "reachable (npm ci of the committed lockfile)" >&2
  exit 77
fi
exec node "$DIR/$script" "$@"

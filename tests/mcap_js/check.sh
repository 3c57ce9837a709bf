#!/bin/sh
# Runs the independent MCAP check (check_mcap.mjs) with the pinned packages that deploy/setup installs
# (npm ci; the tests themselves run offline, inside a network namespace). Usage: check.sh FILE.mcap [EXPECTED.json]
set -eu
DIR="$(cd "$(dirname "$0")" && pwd)"
if ! command -v node >/dev/null; then
  echo "check.sh: node is not installed (deploy/setup installs nodejs)" >&2
  exit 2
fi
if [ ! -d "$DIR/node_modules/@mcap/core" ]; then
  echo "check.sh: $DIR/node_modules is missing: run deploy/setup (npm ci of the committed lockfile)" >&2
  exit 2
fi
exec node "$DIR/check_mcap.mjs" "$@"

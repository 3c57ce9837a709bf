#!/bin/sh
# Runs a script of this folder (client.mjs or screenshot.mjs) with the pinned packages that deploy/setup
# installs (npm ci of the committed lockfile; the tests themselves run offline, inside a network namespace).
# Usage: check.sh client.mjs ARGS... | check.sh screenshot.mjs ARGS...
set -eu
DIR="$(cd "$(dirname "$0")" && pwd)"
if ! command -v node >/dev/null; then
  echo "check.sh: node is not installed (deploy/setup installs nodejs)" >&2
  exit 2
fi
if [ ! -d "$DIR/node_modules/@foxglove/ws-protocol" ]; then
  echo "check.sh: $DIR/node_modules is missing: run deploy/setup (npm ci of the committed lockfile)" >&2
  exit 2
fi
script="$1"
shift
exec node "$DIR/$script" "$@"

#!/bin/sh
# Runs a script of this folder (client.mjs or screenshot.mjs) with its pinned npm packages (tests/npm_check.sh:
# exit 77, skipped, when node or the packages are missing; otherwise the script's own exit code).
# Usage: check.sh client.mjs ARGS... | check.sh screenshot.mjs ARGS...
DIR="$(cd "$(dirname "$0")" && pwd)"
exec "$DIR/../npm_check.sh" "$DIR" @foxglove/ws-protocol "$@"

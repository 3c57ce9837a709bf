#!/bin/sh
# Runs the independent MCAP check (check_mcap.mjs) with this folder's pinned npm packages (tests/npm_check.sh:
# exit 77, skipped, when node or the packages are missing; otherwise the check's own exit code).
# Usage: check.sh FILE.mcap [EXPECTED.json]
DIR="$(cd "$(dirname "$0")" && pwd)"
exec "$DIR/../npm_check.sh" "$DIR" @mcap/core check_mcap.mjs "$@"

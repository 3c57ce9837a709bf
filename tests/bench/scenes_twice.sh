#!/usr/bin/env bash
# Runs each scene twice in lockstep (deploy/demo --no-build, the default profile, image features, PnP depth) and
# checks that the two recordings are the same run (tests/mcap_js/same_run.mjs: ground truth, joint state,
# features, spot targets, target pose, joint command and directive, message by message). Numbers only; by hand,
# about 40 s a scene on this machine. Needs the npm packages of tests/mcap_js (deploy/setup test).
# Usage: tests/bench/scenes_twice.sh [--domain N] [--out DIR] [SCENE ...]
#        (default: tilted_15 tilted_30 cylinder_r60 bumps curved_line_tilted; run inside a network namespace,
#        e.g. tests/integration/netns_run.sh tests/bench/scenes_twice.sh)
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
DOMAIN=153
OUT="$ROOT/runs/scenes_twice/$(date +%Y%m%d-%H%M%S)"
SCENES=()
while [ $# -gt 0 ]; do
  case "$1" in
    --domain) DOMAIN="$2"; shift 2 ;;
    --out) OUT="$2"; shift 2 ;;
    -h|--help) sed -n 2,8p "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    -*) echo "scenes_twice.sh: unknown option $1 (see --help)" >&2; exit 2 ;;
    *) SCENES+=("$1"); shift ;;
  esac
done
[ ${#SCENES[@]} -gt 0 ] || SCENES=(tilted_15 tilted_30 cylinder_r60 bumps curved_line_tilted)
# The packages first (exit 77 from tests/npm_check.sh when they are missing), not after the runs.
rc=0
"$ROOT/tests/npm_check.sh" "$ROOT/tests/mcap_js" @mcap/core same_run.mjs > /dev/null 2>&1 || rc=$?
if [ "$rc" -eq 77 ]; then
  echo "scenes_twice.sh: tests/mcap_js/node_modules is missing: run deploy/setup test" >&2
  exit 2
fi
mkdir -p "$OUT"
status=0
for s in "${SCENES[@]}"; do
  f="$ROOT/configs/scenarios/$s.pbtxt"
  [ -f "$f" ] || { echo "scenes_twice.sh: no scenario $f" >&2; exit 2; }
  for run in a b; do
    if ! "$ROOT/deploy/demo" --no-build --scenario "$f" --out "$OUT/$s-$run" --domain "$DOMAIN" > "$OUT/$s-$run.log" 2>&1; then
      echo "$s: run $run failed (log: $OUT/$s-$run.log)"
      status=1
      continue 2
    fi
  done
  echo "== $s"
  "$ROOT/tests/npm_check.sh" "$ROOT/tests/mcap_js" @mcap/core same_run.mjs "$OUT/$s-a/run.mcap" "$OUT/$s-b/run.mcap" ||
    status=1
done
exit $status

#!/usr/bin/env bash
# Runs each scene twice in lockstep (deploy/demo --no-build, the default profile, image features, PnP depth) and
# checks that the two recordings are the same run (tests/mcap_js/same_run.mjs: ground truth, joint state,
# features, spot targets, target pose, joint command and directive, message by message). Numbers only; by hand,
# about 40 s a scene on this machine. Needs the npm packages of tests/mcap_js (deploy/setup test).
# With --against DIR each scene runs once and is compared with DIR/<scene>-a/run.mcap, an earlier --out of this
# script (e.g. made by another build, to show that a change leaves every recording as it was); --once only
# records each scene once (such a reference), comparing nothing.
# Usage: tests/bench/scenes_twice.sh [--domain N] [--out DIR] [--against DIR | --once] [--all | SCENE ...]
#        (default: tilted_15 tilted_30 cylinder_r60 bumps curved_line_tilted; --all: the default scene and every
#        file in configs/scenarios; run inside a network namespace, e.g.
#        tests/integration/netns_run.sh tests/bench/scenes_twice.sh)
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
DOMAIN=153
OUT="$ROOT/runs/scenes_twice/$(date +%Y%m%d-%H%M%S)"
SCENES=()
AGAINST=""
ONCE=0
while [ $# -gt 0 ]; do
  case "$1" in
    --domain) DOMAIN="$2"; shift 2 ;;
    --out) OUT="$2"; shift 2 ;;
    --against) AGAINST="$(realpath "$2")"; shift 2 ;;
    --once) ONCE=1; shift ;;
    --all) SCENES+=(default); for f in "$ROOT"/configs/scenarios/*.pbtxt; do SCENES+=("$(basename "$f" .pbtxt)"); done; shift ;;
    -h|--help) sed -n 2,12p "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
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
RUNS=(a b)
[ -z "$AGAINST" ] && [ "$ONCE" = 0 ] || RUNS=(a)
for s in "${SCENES[@]}"; do
  scenario=()
  if [ "$s" != default ]; then
    f="$ROOT/configs/scenarios/$s.pbtxt"
    [ -f "$f" ] || { echo "scenes_twice.sh: no scenario $f" >&2; exit 2; }
    scenario=(--scenario "$f")
  fi
  for run in "${RUNS[@]}"; do
    # A run that misses the bar (the vision-only baseline) still leaves a recording to compare.
    if ! "$ROOT/deploy/demo" --no-build "${scenario[@]}" --out "$OUT/$s-$run" --domain "$DOMAIN" > "$OUT/$s-$run.log" 2>&1 &&
        ! grep -q "^run ended:" "$OUT/$s-$run.log"; then
      echo "$s: run $run failed (log: $OUT/$s-$run.log)"
      status=1
      continue 2
    fi
  done
  if [ "$ONCE" = 1 ]; then
    echo "== $s: recorded $OUT/$s-a/run.mcap"
    continue
  fi
  other="$OUT/$s-b/run.mcap"
  [ -z "$AGAINST" ] || other="$AGAINST/$s-a/run.mcap"
  echo "== $s"
  "$ROOT/tests/npm_check.sh" "$ROOT/tests/mcap_js" @mcap/core same_run.mjs "$OUT/$s-a/run.mcap" "$other" ||
    status=1
done
exit $status

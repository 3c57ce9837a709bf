#!/usr/bin/env bash
# A/B comparison of two builds in realtime (issue 8): interleaved closed-loop runs (tests/bench/closed_loop.sh, each
# in its own network namespace and DDS domain) of the default scene, and per run the sim's achieved rates and its
# image -> command latency. Numbers only, nothing asserted.
# Usage: tests/bench/ab_realtime.sh --before BUILD_DIR --after BUILD_DIR [--runs N] [--sim-time S] [--load K]
#                                   [--out DIR] [--domain-base D]
#   --load K  K busy loops run beside it (a loaded machine, as with a build running); default 0
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
BEFORE="" AFTER="" RUNS=2 SIM=40 LOAD=0 OUT="" DOM=150
while [ $# -gt 0 ]; do
  case "$1" in
    --before) BEFORE="$2"; shift 2 ;;
    --after) AFTER="$2"; shift 2 ;;
    --runs) RUNS="$2"; shift 2 ;;
    --sim-time) SIM="$2"; shift 2 ;;
    --load) LOAD="$2"; shift 2 ;;
    --out) OUT="$2"; shift 2 ;;
    --domain-base) DOM="$2"; shift 2 ;;
    -h|--help) sed -n '2,7p' "$0"; exit 0 ;;
    *) echo "ab_realtime.sh: unknown option $1" >&2; exit 2 ;;
  esac
done
[ -n "$BEFORE" ] && [ -n "$AFTER" ] || { echo "ab_realtime.sh: --before and --after are required" >&2; exit 2; }
[ -n "$OUT" ] || OUT="$ROOT/runs/ab-realtime-$(date -u +%Y%m%d-%H%M%S)"
mkdir -p "$OUT"
loads=()
stop_loads() { for p in "${loads[@]}"; do kill "$p" 2>/dev/null || true; done; }
trap stop_loads EXIT
for ((k = 0; k < LOAD; k++)); do (while :; do :; done) & loads+=($!); done
for ((run = 1; run <= RUNS; run++)); do
  for side in before after; do
    bin="$BEFORE"; [ "$side" = after ] && bin="$AFTER"
    d="$OUT/$side-$run"
    (cd "$ROOT" && tests/integration/netns_run.sh tests/bench/closed_loop.sh --bin "$bin" --config configs/default.pbtxt \
      --clock realtime --domain "$DOM" --out "$d" --max-sim-time "$SIM") > "$d.log" 2>&1 || true
    DOM=$((DOM + 1))
    echo "== $side, run $run (load average $(cut -d' ' -f1 /proc/loadavg))"
    grep -h "realtime rates\|image->command" "$d/logs/sim.log" || echo "   (no realtime figures: see $d.log)"
  done
done
echo "== runs in $OUT"

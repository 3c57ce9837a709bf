#!/usr/bin/env bash
# hfv-inproc against the distributed loop: each scene once with `deploy/demo --engine inproc` (one process, no DDS)
# and once distributed (one process per service over DDS, security off), then the two recordings compared message
# by message (tests/mcap_js/same_run.mjs: ground truth, joint state, features, spot targets, target pose, joint
# command, directive; every tick both judges judged) and the two judges' verdict lines. Any difference fails. Run in a network namespace.
# Usage: inproc_same.sh BUILD_DIR DOMAIN [--jobs N] [--max-sim-time S] [--all | SCENE ...]
#   --all: the default scene and every file in configs/scenarios; --jobs: distributed runs at once (default 2),
#   each in a network namespace of its own (so they cannot see each other on DOMAIN; lockstep runs do not depend
#   on timing, so running them side by side changes none); --max-sim-time: both runs of a scene end there if not
#   before (deploy/demo's default otherwise), e.g. for the vision-only baseline, which never ends DONE.
set -uo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
BIN="$1"
DOMAIN="$2"
shift 2
JOBS=2
MAX_SIM=()
SCENES=()
while [ $# -gt 0 ]; do
  case "$1" in
    --jobs) JOBS="$2"; shift 2 ;;
    --max-sim-time) MAX_SIM=(--max-sim-time "$2"); shift 2 ;;
    --all) SCENES+=(default); for f in "$ROOT"/configs/scenarios/*.pbtxt; do SCENES+=("$(basename "$f" .pbtxt)"); done; shift ;;
    *) SCENES+=("$1"); shift ;;
  esac
done
[ ${#SCENES[@]} -gt 0 ] || { echo "inproc_same.sh: no scene given" >&2; exit 2; }
rc=0
"$ROOT/tests/npm_check.sh" "$ROOT/tests/mcap_js" @mcap/core same_run.mjs > /dev/null 2>&1 || rc=$?
if [ "$rc" -eq 77 ]; then
  echo "inproc_same.sh: skipped: tests/mcap_js/node_modules is missing (deploy/setup test)"
  exit 77
fi
out="$(mktemp -d /tmp/hfv_inproc_same.XXXXXX)"
pids=()
cleanup() {
  for p in "${pids[@]}"; do kill -TERM -- "-$p" 2>/dev/null; done
}
trap cleanup EXIT
export HFV_BUILD_DIR="$BIN"
run() {  # run SCENE inproc|dds
  local s="$1" engine="$2" scenario=()
  [ "$s" = default ] || scenario=(--scenario "$ROOT/configs/scenarios/$s.pbtxt")
  if [ "$engine" = inproc ]; then
    "$ROOT/deploy/demo" --no-build --report off --engine inproc "${scenario[@]}" "${MAX_SIM[@]}" --out "$out/$s-inproc" \
      > "$out/$s-inproc.log" 2>&1
  else
    "$ROOT/tests/integration/netns_run.sh" "$ROOT/deploy/demo" --no-build --report off --security off --domain "$DOMAIN" \
      "${scenario[@]}" "${MAX_SIM[@]}" --out "$out/$s-dds" > "$out/$s-dds.log" 2>&1
  fi
  echo $? > "$out/$s-$engine.rc"
}
# The distributed runs, JOBS at a time (each in its own process group, so a failure ends its services too).
for s in "${SCENES[@]}"; do
  while [ "$(jobs -rp | wc -l)" -ge "$JOBS" ]; do wait -n; done
  setsid bash -c "$(declare -f run); out='$out' ROOT='$ROOT' DOMAIN='$DOMAIN' MAX_SIM=(${MAX_SIM[*]}); run '$s' dds" &
  pids+=($!)
done
wait
pids=()
status=0
for s in "${SCENES[@]}"; do
  run "$s" inproc
  rc_i="$(cat "$out/$s-inproc.rc")"
  rc_d="$(cat "$out/$s-dds.rc")"
  # The judges' verdicts (how many ticks each judged of a run that reached --max-sim-time depends on when it
  # stopped listening, not on the run).
  verdict_i="$(grep '^sutured ' "$out/$s-inproc.log" | sed 's/; f_d .*//')"
  verdict_d="$(grep '^sutured ' "$out/$s-dds.log" | sed 's/; f_d .*//')"
  wall_i="$(grep -o 'wall [0-9.]* s, x[0-9.]*' "$out/$s-inproc.log")"
  wall_d="$(grep -o 'wall [0-9.]* s, x[0-9.]*' "$out/$s-dds.log")"
  echo "== $s: inproc exit $rc_i ($wall_i), distributed exit $rc_d ($wall_d)"
  echo "   $verdict_i"
  if [ "$rc_i" != "$rc_d" ] || [ -z "$verdict_i" ] || [ "$verdict_i" != "$verdict_d" ] ||
     { [ "$rc_i" != 0 ] && [ "$rc_i" != 3 ]; }; then
    echo "   FAIL: the two runs ended differently (distributed: '$verdict_d'; logs $out/$s-*.log)"
    status=1
    continue
  fi
  # The ticks the two judges both judged: what follows is the teardown, in an order of its own in each engine.
  until="$(python3 -c 'import json, sys
ends = [(lambda j: int(j.get("first_tick", 0)) + int(j.get("ticks_total", 0)))(json.load(open(f))) for f in sys.argv[1:]]
print(min(ends))' \
    "$out/$s-inproc/summary.json" "$out/$s-dds/summary.json")"
  if ! "$ROOT/tests/npm_check.sh" "$ROOT/tests/mcap_js" @mcap/core same_run.mjs "$out/$s-inproc/run.mcap" \
       "$out/$s-dds/run.mcap" --until "$until" | sed 's/^/   /'; then
    echo "   FAIL: the recordings differ ($out)"
    status=1
  fi
done
if [ "$status" = 0 ]; then
  echo "inproc_same: ${#SCENES[@]} scenes, hfv-inproc's recording is the distributed run's on every one"
  rm -rf "$out"
fi
exit $status

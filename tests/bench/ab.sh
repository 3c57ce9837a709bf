#!/usr/bin/env bash
# A/B comparison of two builds (docs/PERFORMANCE.md): interleaved closed-loop runs (tests/bench/closed_loop.sh, each
# in its own network namespace and DDS domain) of the default scene, before, after, before, after, ... Numbers only,
# nothing asserted. Each build uses its own source tree's DDS profiles (the config names them relative to the tree).
#   realtime: per run the sim's achieved rates and its image -> command latency (from the sim's log);
#   lockstep: per run the real-time factor, UDP datagrams per tick and CPU per tick of each service, then the
#             mean and range of the real-time factor of each side and their ratio.
# Usage: tests/bench/ab.sh --before BUILD_DIR --after BUILD_DIR [--clock realtime|lockstep] [--runs N]
#                          [--sim-time S] [--load K] [--out DIR] [--domain-base D]
#                          [--before-config FILE] [--after-config FILE]
#   --before-config, --after-config  each side's config (default configs/default.pbtxt): with the same build on
#                 both sides, an A/B of a config or of DDS profiles (dds.profiles_file)
#   --sim-time S  realtime runs stop after S s of sim time (default 40); lockstep runs the whole scenario
#   --load K      K busy loops run beside it (a loaded machine, as with a build running); default 0
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
BEFORE="" AFTER="" CLOCK=realtime RUNS=2 SIM=40 LOAD=0 OUT="" DOM=150
BEFORE_CONFIG=configs/default.pbtxt AFTER_CONFIG=configs/default.pbtxt
while [ $# -gt 0 ]; do
  case "$1" in
    --before) BEFORE="$2"; shift 2 ;;
    --after) AFTER="$2"; shift 2 ;;
    --clock) CLOCK="$2"; shift 2 ;;
    --runs) RUNS="$2"; shift 2 ;;
    --sim-time) SIM="$2"; shift 2 ;;
    --load) LOAD="$2"; shift 2 ;;
    --out) OUT="$2"; shift 2 ;;
    --domain-base) DOM="$2"; shift 2 ;;
    --before-config) BEFORE_CONFIG="$(realpath "$2")"; shift 2 ;;
    --after-config) AFTER_CONFIG="$(realpath "$2")"; shift 2 ;;
    -h|--help) sed -n '2,14p' "$0"; exit 0 ;;
    *) echo "ab.sh: unknown option $1" >&2; exit 2 ;;
  esac
done
[ -n "$BEFORE" ] && [ -n "$AFTER" ] || { echo "ab.sh: --before and --after are required" >&2; exit 2; }
case "$CLOCK" in realtime|lockstep) ;; *) echo "ab.sh: --clock must be realtime or lockstep" >&2; exit 2 ;; esac
[ -n "$OUT" ] || OUT="$ROOT/runs/ab-$CLOCK-$(date -u +%Y%m%d-%H%M%S)"
mkdir -p "$OUT"
limit=()
[ "$CLOCK" = realtime ] && limit=(--max-sim-time "$SIM")
loads=()
stop_loads() { for p in "${loads[@]}"; do kill "$p" 2>/dev/null || true; done; }
trap stop_loads EXIT
for ((k = 0; k < LOAD; k++)); do (while :; do :; done) & loads+=($!); done
for ((run = 1; run <= RUNS; run++)); do
  for side in before after; do
    bin="$BEFORE" config="$BEFORE_CONFIG"
    [ "$side" = after ] && bin="$AFTER" config="$AFTER_CONFIG"
    d="$OUT/$side-$run"
    (cd "$ROOT" && tests/integration/netns_run.sh tests/bench/closed_loop.sh --bin "$bin" --config "$config" \
      --clock "$CLOCK" --domain "$DOM" --out "$d" "${limit[@]}") > "$d.log" 2>&1 || true
    DOM=$((DOM + 1))
    echo "== $side, run $run (load average $(cut -d' ' -f1 /proc/loadavg))"
    if [ "$CLOCK" = realtime ]; then
      grep -h "realtime rates\|image->command" "$d/logs/sim.log" || echo "   (no realtime figures: see $d.log)"
    else
      python3 - "$d" <<'PY' || echo "   (no lockstep figures: see $d.log)"
import json, sys
d = sys.argv[1]
s, p = json.load(open(d + "/summary.json")), json.load(open(d + "/procs.json"))
ticks = int(s.get("ticks_total", s.get("ticks")))
cpu = ", ".join("%s %.0f" % (n, (v["utime_ticks"] + v["stime_ticks"]) / p["clk_tck"] / ticks * 1e6)
                for n, v in p["services"].items())
print("   real-time factor x%.2f (%d / %d spots met the bar), %.1f UDP datagrams per tick; CPU us per tick: %s"
      % (s["real_time_factor"], s["spots_meeting_bar"], s["spots_total"], p["udp_in_datagrams"] / ticks, cpu))
PY
    fi
  done
done
if [ "$CLOCK" = lockstep ]; then
  python3 - "$OUT" "$RUNS" <<'PY'
import json, sys
out, runs = sys.argv[1], int(sys.argv[2])
rtf = {}
for side in ("before", "after"):
    rtf[side] = []
    for r in range(1, runs + 1):
        try:
            rtf[side].append(json.load(open("%s/%s-%d/summary.json" % (out, side, r)))["real_time_factor"])
        except (OSError, KeyError, ValueError):
            pass
for side, v in rtf.items():
    if v:
        print("== %s: real-time factor mean x%.2f (x%.2f-x%.2f, %d runs)" % (side, sum(v) / len(v), min(v), max(v), len(v)))
if rtf["before"] and rtf["after"]:
    print("== after / before: x%.2f" % ((sum(rtf["after"]) / len(rtf["after"])) / (sum(rtf["before"]) / len(rtf["before"]))))
PY
fi
echo "== runs in $OUT"

#!/usr/bin/env bash
# Where each service's CPU goes in a lockstep run (docs/PERFORMANCE.md "Where the services' CPU goes"): for each
# service in turn, two closed-loop runs (tests/bench/closed_loop.sh, lockstep) with that one service under
# `valgrind --tool=callgrind` and the others native, a short one and a long one; the difference of the two
# divided by the difference of their ticks is the steady per-tick cost, start-up and shutdown cancelled.
# Instruction counts do not depend on the machine's load; the lockstep loop waits for the slow service.
# With --native, also a short and a long run of the native loop: CPU per tick, user and system, and context
# switches from /proc (callgrind counts user-space instructions only).
# Run it inside tests/integration/netns_run.sh.
# Writes into OUT: <service>.<short|long>/ (closed_loop.sh's output, callgrind.<service>.out), <service>.<len>.txt
# (callgrind_annotate --inclusive), native.<len>/, and profile.txt: per service, instructions per
# tick and the top inclusive cost centres per tick (tests/bench/callgrind_summary.py).
# Usage: callgrind_loop.sh --bin BUILD_DIR --config FILE --domain N --out DIR [--services "sim camera ..."]
#                          [--short S] [--long S] [--native]   (sim seconds; default 3 and 9)
set -euo pipefail
BIN="" CONFIG="" DOMAIN="" OUT="" SHORT="3" LONG="9" NATIVE=""
SERVICES="sim camera force controller ik supervisor"
while [ $# -gt 0 ]; do
  case "$1" in
    --bin) BIN="$2"; shift 2 ;;
    --config) CONFIG="$2"; shift 2 ;;
    --domain) DOMAIN="$2"; shift 2 ;;
    --out) OUT="$2"; shift 2 ;;
    --services) SERVICES="$2"; shift 2 ;;
    --short) SHORT="$2"; shift 2 ;;
    --long) LONG="$2"; shift 2 ;;
    --native) NATIVE=1; shift ;;
    *) echo "callgrind_loop.sh: unknown option $1" >&2; exit 2 ;;
  esac
done
[ -n "$BIN" ] && [ -n "$CONFIG" ] && [ -n "$DOMAIN" ] && [ -n "$OUT" ] || { sed -n '2,15p' "$0" >&2; exit 2; }
command -v valgrind >/dev/null || { echo "callgrind_loop.sh: valgrind is missing (apt-get install valgrind)" >&2; exit 2; }
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
mkdir -p "$OUT"

# One lockstep run of LEN (short|long) into OUT/NAME.LEN, with the environment given before it.
loop() {
  local name="$1" len="$2" sim_s="$SHORT" rc=0 start
  [ "$len" = long ] && sim_s="$LONG"
  local dir="$OUT/$name.$len"
  rm -rf "$dir"
  start=$(date +%s)
  "$HERE/closed_loop.sh" --bin "$BIN" --config "$CONFIG" --clock lockstep --domain "$DOMAIN" --out "$dir" \
    --max-sim-time "$sim_s" --security off || rc=$?
  # 0: every spot met the bar, 3: the run ended (here: at the sim-time limit) without it
  if [ "$rc" != 0 ] && [ "$rc" != 3 ]; then
    echo "callgrind_loop.sh: $name $len run failed ($rc): $dir/logs" >&2
    exit 1
  fi
  echo "$name $len: ${sim_s} s sim in $(( $(date +%s) - start )) s wall" >&2
}

if [ -n "$NATIVE" ]; then
  for len in short long; do loop native "$len"; done
fi
for s in $SERVICES; do
  for len in short long; do
    HFV_BENCH_CALLGRIND="$s" loop "$s" "$len"
    callgrind_annotate --inclusive=yes --auto=no --threshold=100 "$OUT/$s.$len/callgrind.$s.out" > "$OUT/$s.$len.txt"
  done
done
python3 "$HERE/callgrind_summary.py" --out "$OUT" --services "$SERVICES" | tee "$OUT/profile.txt"

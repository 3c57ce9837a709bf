#!/usr/bin/env bash
# One closed-loop run for deploy/bench (docs/PERFORMANCE.md): the six services and hfv-evaluate as plain processes (no
# supervisord, no recorder), plus tests/bench/loop_probe in realtime; when hfv-evaluate ends the run, samples
# /proc of every service (VmHWM, VmRSS, utime + stime) while they are still alive, then stops each by its PID.
# Run it inside tests/integration/netns_run.sh. Writes into OUT: summary.json (hfv-evaluate), procs.json,
# probe.json (realtime), logs/<service>.log, evaluate.txt.
# Usage: closed_loop.sh --bin BUILD_DIR --config FILE --clock lockstep|realtime --domain N --out DIR
#                       [--max-sim-time S] [--stages] [--security DIR|off]
#   --security  DDS Security for every process (a deploy/pki folder; default OUT/pki, made here), or off
#   --stages  also run loop_probe --stages: the median time of each stage of a tick (stages.json)
# HFV_BENCH_PERF=1 runs each service under `perf record -g` (OUT/perf.<service>.data) for profiling; procs.json
# then describes the perf processes, not the services.
# HFV_BENCH_SYSCALLS=1 attaches `perf stat -p` to each service (OUT/syscalls.<service>): its system calls (all, and
# gettid, getpid, futex, setsockopt, sendto, recvfrom), context switches and CPU, all threads, from its start until
# the judge ends the run (start-up and discovery included).
# HFV_BENCH_CALLGRIND=<service> runs that one service under `valgrind --tool=callgrind` (OUT/callgrind.<service>.out;
# tests/bench/callgrind_loop.sh); the lockstep loop waits for it.
# HFV_BENCH_SMAPS=1 copies each service's /proc/PID/smaps at the end of the run (OUT/smaps.<service>): where its
# memory is, mapping by mapping.
set -euo pipefail
BIN="" CONFIG="" CLOCK="lockstep" DOMAIN="" OUT="" MAX_SIM="600" STAGES="" SECURITY=""
while [ $# -gt 0 ]; do
  case "$1" in
    --bin) BIN="$2"; shift 2 ;;
    --config) CONFIG="$2"; shift 2 ;;
    --clock) CLOCK="$2"; shift 2 ;;
    --domain) DOMAIN="$2"; shift 2 ;;
    --out) OUT="$2"; shift 2 ;;
    --max-sim-time) MAX_SIM="$2"; shift 2 ;;
    --stages) STAGES=1; shift ;;
    --security) SECURITY="$2"; shift 2 ;;
    *) echo "closed_loop.sh: unknown option $1" >&2; exit 2 ;;
  esac
done
mkdir -p "$OUT/logs"
SERVICES="sim camera force controller ik supervisor"
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
if [ "$SECURITY" != off ]; then
  [ -n "$SECURITY" ] || SECURITY="$OUT/pki"
  HFV_BUILD_DIR="$BIN" "$ROOT/deploy/pki" --out "$SECURITY" >/dev/null
fi
common=(--config "$CONFIG" --domain "$DOMAIN" --clock "$CLOCK" --security "$SECURITY")
declare -A PID
started=()
cleanup() {
  for p in "${started[@]}"; do kill -TERM "$p" 2>/dev/null || true; done
  for p in "${started[@]}"; do wait "$p" 2>/dev/null || true; done
}
trap cleanup EXIT

if [ "$CLOCK" = "realtime" ]; then
  "$BIN/tests/loop_probe" --domain "$DOMAIN" --clock "$CLOCK" --security "$SECURITY" > "$OUT/probe.json" 2> "$OUT/logs/probe.log" &
  PROBE=$!
  started+=("$PROBE")
fi
if [ -n "$STAGES" ]; then
  "$BIN/tests/loop_probe" --domain "$DOMAIN" --clock "$CLOCK" --stages --security "$SECURITY" > "$OUT/stages.json" 2> "$OUT/logs/probe.log" &
  PROBE=$!
  started+=("$PROBE")
fi
for s in $SERVICES; do
  args=("${common[@]}")
  case "$s" in
    sim) args+=(--await camera,force,controller,ik,supervisor,evaluate) ;;
    supervisor) args+=(--journal "$OUT/journal") ;;
  esac
  wrap=()
  [ -n "${HFV_BENCH_PERF:-}" ] && wrap=(perf record -F 1999 -g -o "$OUT/perf.$s.data" --)
  [ "${HFV_BENCH_CALLGRIND:-}" = "$s" ] && wrap=(valgrind --tool=callgrind --callgrind-out-file="$OUT/callgrind.$s.out" --)
  "${wrap[@]}" "$BIN/services/$s/hfv-$s" "${args[@]}" > "$OUT/logs/$s.log" 2>&1 &
  PID[$s]=$!
  started+=("$!")
done
perf_stats=()
if [ -n "${HFV_BENCH_SYSCALLS:-}" ]; then
  for s in $SERVICES; do
    perf stat -e raw_syscalls:sys_enter,syscalls:sys_enter_gettid,syscalls:sys_enter_getpid,syscalls:sys_enter_futex \
      -e syscalls:sys_enter_setsockopt,syscalls:sys_enter_sendto,syscalls:sys_enter_recvfrom \
      -e context-switches,task-clock -p "${PID[$s]}" -o "$OUT/syscalls.$s" &
    perf_stats+=("$!")
    started+=("$!")
  done
fi
udp_in() { awk '/^Udp:/ {if (h) {print $2; exit} h=1}' /proc/net/snmp; }
udp_before=$(udp_in)
set +e
# The judge's own CPU (evaluate_rusage.json), to set the whole distributed loop beside hfv-inproc's.
python3 "$ROOT/tests/bench/rusage.py" "$OUT/evaluate_rusage.json" \
  "$BIN/services/evaluate/hfv-evaluate" "${common[@]}" --out "$OUT" --max-sim-time "$MAX_SIM" > "$OUT/evaluate.txt" 2>&1
rc=$?
set -e
# perf stat -p prints its counts on SIGINT
for p in "${perf_stats[@]}"; do kill -INT "$p" 2>/dev/null || true; done
for p in "${perf_stats[@]}"; do wait "$p" 2>/dev/null || true; done

# /proc while the services are alive: peak and current RSS (kB), CPU seconds (utime + stime, clock ticks).
hz=$(getconf CLK_TCK)
{
  # UDP datagrams received in this network namespace during the run (every DDS sample, fragment and ack)
  echo "{\"clk_tck\": $hz, \"evaluate_exit\": $rc, \"udp_in_datagrams\": $(( $(udp_in) - udp_before )), \"services\": {"
  first=1
  for s in $SERVICES; do
    p=${PID[$s]}
    if [ -r "/proc/$p/status" ]; then
      hwm=$(awk '/^VmHWM:/ {print $2}' "/proc/$p/status")
      rss=$(awk '/^VmRSS:/ {print $2}' "/proc/$p/status")
      # fields after the command name (which may hold spaces): utime is field 14, stime 15, threads 20
      read -r ut st th < <(sed 's/.*) //' "/proc/$p/stat" | awk '{print $12, $13, $18}')
      # context switches of every thread (/proc/PID/status counts the main thread only)
      vcs=0 ncs=0
      for t in /proc/$p/task/*/status; do
        read -r v n < <(awk '/^voluntary_ctxt_switches:/ {v=$2} /^nonvoluntary_ctxt_switches:/ {n=$2} END {print v, n}' "$t")
        vcs=$((vcs + v)) ncs=$((ncs + n))
      done
      alive=true
      [ -z "${HFV_BENCH_SMAPS:-}" ] || cp "/proc/$p/smaps" "$OUT/smaps.$s" 2>/dev/null || true
    else
      hwm=0 rss=0 ut=0 st=0 th=0 vcs=0 ncs=0 alive=false
    fi
    [ $first -eq 1 ] || echo ","
    first=0
    printf '  "%s": {"pid": %s, "alive": %s, "vm_hwm_kb": %s, "vm_rss_kb": %s, "utime_ticks": %s, "stime_ticks": %s, "threads": %s, "voluntary_ctxt_switches": %s, "nonvoluntary_ctxt_switches": %s}' \
      "$s" "$p" "$alive" "$hwm" "$rss" "$ut" "$st" "$th" "$vcs" "$ncs"
  done
  echo
  echo "}}"
} > "$OUT/procs.json"

# The probe first: its counts (and the services' heartbeat counts it last saw) are those of the run, not of the
# shutdown, when the streams of the services stopped first miss their deadlines at the others.
if [ -n "${PROBE:-}" ]; then
  kill -TERM "$PROBE" 2>/dev/null || true
  wait "$PROBE" 2>/dev/null || true
fi
for s in $SERVICES; do kill -TERM "${PID[$s]}" 2>/dev/null || true; done
for s in $SERVICES; do wait "${PID[$s]}" 2>/dev/null || true; done
started=()
exit "$rc"

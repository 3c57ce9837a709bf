#!/usr/bin/env bash
# deploy/campaign --engine slurm against --engine local (ctest `slurm_campaign`, label slurm). It starts a
# single-node Slurm cluster of its own (munged, slurmctld, slurmd with 2 CPUs, every file in a temporary folder,
# every address 127.0.0.1), in private network, mount and PID namespaces, and stops it afterwards:
#   1. the local engine runs a 6-episode campaign (1 spot each, 2 rigs) on DDS domain DOMAIN;
#   2. the slurm engine submits the same campaign (seed, episodes, spots) as a job array, 2 tasks at a time,
#      1 CPU each, on domains DOMAIN+1 .. DOMAIN+6 (one per task); once a task's services are up, it is
#      cancelled (scancel JOB_TASK);
#   3. when the queue is empty, the same command is submitted again, and waited for; then once more.
# Checks:
#   - the cancelled task's services were stopped (no supervisord or service of its episode left) and its
#     episode marked `cancelled`; the first table job ran and wrote that episode as not finished;
#   - the resubmission ran only that episode; once it is done, a third submission submits nothing;
#   - 6 summaries, each episode with a result exactly once: one folder in episodes/, one row in results.csv,
#     run by the job it should have been (the cancelled one by the resubmission), and only the cancelled
#     attempt in aborted/;
#   - each task ran on its own DDS domain;
#   - table.md and results.csv are byte for byte those of the local engine (lockstep figures are exact).
# Cleanup on every exit path: jobs cancelled, the episodes' services stopped, slurmd, slurmctld and munged
# stopped by their PIDs; and since this script is PID 1 of its PID namespace (unshare --kill-child), whatever
# might be left dies with it, even if the script itself is killed.
# Usage: slurm_campaign.sh BUILD_DIR DOMAIN   (as root; deploy/setup installs slurm-wlm and munge)
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
[ $# -eq 2 ] || { echo "usage: $0 BUILD_DIR DOMAIN" >&2; exit 2; }
BIN="$(realpath "$1")" DOMAIN="$2"
if [ "$(id -u)" != "0" ]; then
  echo "slurm_campaign: SKIPPED: needs root (namespaces; Slurm's daemons as root)" >&2
  exit 77
fi
for c in munged slurmctld slurmd sbatch squeue scancel sinfo; do
  command -v "$c" >/dev/null || { echo "slurm_campaign: $c missing: run deploy/setup (slurm-wlm, munge)" >&2; exit 1; }
done
if [ -z "${HFV_SLURM_INNER:-}" ]; then
  export HFV_SLURM_INNER=1
  exec unshare --net --mount --propagation private --pid --fork --kill-child --mount-proc "$0" "$@"
fi

# The network: lo, and a veth pair with a private address that never leaves this namespace (both ends are in
# it). Slurm's getaddrinfo() uses AI_ADDRCONFIG, which ignores loopback: with only lo up it cannot resolve even
# "127.0.0.1". Slurm's daemons and the jobs' DDS participants all stay on 127.0.0.1.
ip link set lo up
ip link add hfvs0 type veth peer name hfvs1
ip addr add 10.254.77.1/30 dev hfvs0
ip link set hfvs0 up
ip link set hfvs1 up

T="$(mktemp -d /tmp/hfv_slurm.XXXXXX)"
chmod 700 "$T"
export SLURM_CONF="$T/slurm.conf"
LOCAL="$T/local" SLURM="$T/slurm"
SEED=5 EPISODES=6
ok=""

log() { echo "slurm_campaign: $*"; }
fail() { echo "slurm_campaign: FAIL: $*" >&2; exit 1; }

# Waits until $1 (a command) succeeds, for at most $2 seconds; false after that.
wait_for() {
  local cmd="$1" limit="$2" t0=$SECONDS
  until eval "$cmd"; do
    [ $((SECONDS - t0)) -lt "$limit" ] || return 1
    sleep 0.5
  done
}

# Whether process $1 is gone (a zombie counts as gone: PID 1 of a namespace reaps its orphans only on wait).
gone() { [ ! -e "/proc/$1" ] || [ "$(awk '{print $3}' "/proc/$1/stat" 2>/dev/null)" = Z ]; }

# Stops process $1 (named $2) by its PID: SIGTERM, then SIGKILL after 10 s.
stop_pid() {
  local pid="$1" name="$2"
  [ -n "$pid" ] || return 0
  gone "$pid" && return 0
  kill -TERM "$pid" 2>/dev/null || return 0
  if ! wait_for "gone $pid" 10; then
    log "$name ($pid) did not stop on SIGTERM: SIGKILL"
    kill -KILL "$pid" 2>/dev/null || true
    wait_for "gone $pid" 5 || true
  fi
}

cleanup() {
  local rc=$?
  set +e
  if [ -S "$T/munge/munge.sock" ] && [ -f "$T/slurmctld.pid" ]; then
    # shellcheck disable=SC2046
    scancel $(squeue -h -o %A 2>/dev/null | sort -u) 2>/dev/null
    wait_for '[ -z "$(squeue -h -o %A 2>/dev/null)" ]' 30 || log "jobs still queued at cleanup: $(squeue -h 2>/dev/null)"
  fi
  for d in "$LOCAL"/episodes/*/ "$SLURM"/episodes/*/ "$LOCAL"/aborted/*/ "$SLURM"/aborted/*/; do
    [ -f "$d/supervisord.conf" ] && "$ROOT/deploy/down" --run "$d" > /dev/null 2>&1
  done
  stop_pid "$(cat "$T/slurmd.pid" 2>/dev/null)" slurmd
  stop_pid "$(cat "$T/slurmctld.pid" 2>/dev/null)" slurmctld
  stop_pid "$(cat "$T/munge/munged.pid" 2>/dev/null)" munged
  if [ "$rc" = 0 ] && [ -n "$ok" ]; then
    rm -rf "$T"
  else
    log "kept $T (slurmctld.log, slurmd.log, local/ and slurm/ campaign folders)"
  fi
  exit "$rc"
}
trap cleanup EXIT
trap 'exit 130' INT TERM

# --- 1. the local engine --------------------------------------------------------------------------------------
t0=$SECONDS
HFV_BUILD_DIR="$BIN" "$ROOT/deploy/campaign" --no-build --engine local --episodes $EPISODES --rigs 2 --spots 1 \
  --seed $SEED --domain "$DOMAIN" --out "$LOCAL" > "$T/local.out" 2>&1 || { cat "$T/local.out"; fail "the local campaign failed"; }
log "local engine: $EPISODES episodes in $((SECONDS - t0)) s"

# --- the cluster ----------------------------------------------------------------------------------------------
mkdir -p "$T/munge" "$T/state" "$T/spool"
chmod 700 "$T/munge"
dd if=/dev/urandom of="$T/munge/munge.key" bs=1024 count=1 status=none
chmod 400 "$T/munge/munge.key"
munged --force --key-file "$T/munge/munge.key" --socket "$T/munge/munge.sock" --pid-file "$T/munge/munged.pid" \
  --log-file "$T/munge/munged.log" --seed-file "$T/munge/munged.seed" || fail "munged did not start ($T/munge/munged.log)"
cat > "$SLURM_CONF" <<EOF
# A single-node cluster for the slurm test: every address 127.0.0.1, every file in $T.
ClusterName=hfvtest
SlurmctldHost=localhost(127.0.0.1)
SlurmctldPort=16817
SlurmdPort=16818
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$T/munge/munge.sock
StateSaveLocation=$T/state
SlurmdSpoolDir=$T/spool
SlurmctldPidFile=$T/slurmctld.pid
SlurmdPidFile=$T/slurmd.pid
SlurmctldLogFile=$T/slurmctld.log
SlurmdLogFile=$T/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SchedulerType=sched/builtin
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
JobCompType=jobcomp/none
MpiDefault=none
ReturnToService=2
JobRequeue=1
KillWait=20
MinJobAge=60
NodeName=hfvnode NodeAddr=127.0.0.1 CPUs=2 State=UNKNOWN
PartitionName=hfv Nodes=hfvnode Default=YES MaxTime=INFINITE State=UP
EOF
slurmctld -f "$SLURM_CONF" || fail "slurmctld did not start ($T/slurmctld.log)"
slurmd -f "$SLURM_CONF" -N hfvnode || fail "slurmd did not start ($T/slurmd.log)"
wait_for '[ "$(sinfo -h -n hfvnode -o %t 2>/dev/null)" = idle ]' 60 ||
  { tail -n 20 "$T/slurmctld.log" "$T/slurmd.log"; fail "the node did not come up idle: $(sinfo 2>&1)"; }
log "cluster up: $(sinfo -h -o '%P %D %c %t')"

# --- 2. the slurm engine, one task cancelled --------------------------------------------------------------------
submit() {
  HFV_BUILD_DIR="$BIN" "$ROOT/deploy/campaign" --no-build --engine slurm --episodes $EPISODES --rigs 2 --spots 1 \
    --seed $SEED --domain $((DOMAIN + 1)) --cpus-per-task 1 --out "$SLURM" "$@"
}
t0=$SECONDS
submit > "$T/submit1.out" 2>&1 || { cat "$T/submit1.out"; fail "the first submission failed"; }
cat "$T/submit1.out"
array1="$(awk 'NR == 1 {print $1}' "$SLURM/slurm/jobs.txt")"
[ -n "$array1" ] || fail "no job array recorded in $SLURM/slurm/jobs.txt"

# A running task whose episode's six services are up (taken as soon as they are: an episode's loop may last
# only seconds on an idle machine).
victim="" victim_job="" svc_pids=""
find_victim() {
  local d job pids
  for d in "$SLURM"/episodes/*/; do
    [ -f "$d/run.txt" ] && [ ! -f "$d/status" ] && [ -f "$d/supervisord.pid" ] || continue
    job="$(sed -n 's/^job=//p' "$d/run.txt")"
    [ "$(squeue -h -j "$job" -o %T 2>/dev/null)" = RUNNING ] || continue
    pids="$(supervisorctl -c "$d/supervisord.conf" pid all 2>/dev/null | grep -E '^[1-9][0-9]*$' | tr '\n' ' ')" || true
    [ "$(wc -w <<< "$pids")" -eq 6 ] || continue
    victim="$(basename "$d")" victim_job="$job" svc_pids="$pids"
    return 0
  done
  return 1
}
wait_for find_victim 120 || { squeue; fail "no running task with its six services up within 120 s"; }
vdir="$SLURM/episodes/$victim"
sup_pid="$(cat "$vdir/supervisord.pid")"
log "cancelling task $victim_job (episode $victim; supervisord $sup_pid, services $svc_pids)"
scancel "$victim_job"
wait_for "gone $sup_pid" 30 || fail "episode $victim's supervisord ($sup_pid) still runs 30 s after scancel"
for p in $svc_pids; do gone "$p" || fail "episode $victim's service $p still runs after scancel"; done
wait_for "[ -f $vdir/status ]" 10 || fail "episode $victim has no status after scancel"
[ "$(cat "$vdir/status")" = cancelled ] || fail "episode $victim's status is '$(cat "$vdir/status")', expected cancelled"
log "task $victim_job cancelled: its services stopped, episode $victim marked cancelled"

wait_for '[ -z "$(squeue -h -o %A)" ]' 400 || { squeue; fail "the first array and its table job did not end within 400 s"; }
log "first submission: ended after $((SECONDS - t0)) s"
[ -f "$SLURM/table.md" ] || fail "the table job wrote no table.md"
grep -q "^| $victim | .* | cancelled " "$SLURM/table.md" || fail "the first table does not show episode $victim as cancelled"
first_done=0
for ((i = 0; i < EPISODES; i++)); do [ -s "$SLURM/episodes/$i/summary.json" ] && [ "$i" != "$victim" ] && first_done=$((first_done + 1)); done
[ "$first_done" -eq $((EPISODES - 1)) ] || fail "the first array left $first_done summaries besides episode $victim's, expected $((EPISODES - 1))"

# --- 3. resubmission, then once more ------------------------------------------------------------------------
t0=$SECONDS
submit --wait > "$T/submit2.out" 2>&1 || { cat "$T/submit2.out"; fail "the resubmission failed"; }
cat "$T/submit2.out"
log "resubmission: ended after $((SECONDS - t0)) s"
grep -q "submitting the other 1: $victim\$" "$T/submit2.out" || fail "the resubmission did not submit episode $victim alone"
array2="$(awk 'NR == 2 {print $1}' "$SLURM/slurm/jobs.txt")"
submit > "$T/submit3.out" 2>&1 || { cat "$T/submit3.out"; fail "the third submission failed"; }
grep -q "nothing to submit" "$T/submit3.out" || { cat "$T/submit3.out"; fail "the third submission submitted something"; }
[ "$(wc -l < "$SLURM/slurm/jobs.txt")" -eq 2 ] || fail "expected 2 job arrays in all, jobs.txt: $(cat "$SLURM/slurm/jobs.txt")"

# --- checks ---------------------------------------------------------------------------------------------------
[ "$(find "$SLURM/episodes" -mindepth 1 -maxdepth 1 -type d | wc -l)" -eq $EPISODES ] || fail "episodes/ holds other than $EPISODES folders"
[ "$(ls "$SLURM/aborted")" = "$victim.1" ] || fail "aborted/ holds '$(ls "$SLURM/aborted" | tr '\n' ' ')', expected $victim.1 alone"
[ "$(sed -n 's/^job=//p' "$SLURM/aborted/$victim.1/run.txt")" = "$victim_job" ] || fail "the aborted attempt was not the cancelled task's"
domains=""
for ((i = 0; i < EPISODES; i++)); do
  d="$SLURM/episodes/$i"
  [ -s "$d/summary.json" ] || fail "episode $i has no summary.json"
  s="$(cat "$d/status")"
  [ "$s" = exit_0 ] || [ "$s" = exit_3 ] || fail "episode $i's status is $s"
  job="$(sed -n 's/^job=//p' "$d/run.txt")"
  if [ "$i" = "$victim" ]; then
    [[ "$job" == "${array2}_"* ]] || fail "episode $i (cancelled) was last run by $job, expected a task of the resubmitted array $array2"
  else
    [[ "$job" == "${array1}_"* ]] || fail "episode $i was last run by $job, expected a task of the first array $array1"
  fi
  [ "$(sed -n 's/^engine=//p' "$d/run.txt")" = slurm ] || fail "episode $i's run.txt does not say engine=slurm"
  dom="$(sed -n 's/^domain=//p' "$d/run.txt")"
  [ "$dom" = $((DOMAIN + 1 + i)) ] || fail "episode $i ran on domain $dom, expected $((DOMAIN + 1 + i))"
  grep -q -- "--domain $dom " "$d/supervisord.conf" || fail "episode $i's services were not started on domain $dom"
  domains="$domains $dom"
done
[ "$(tail -n +2 "$SLURM/results.csv" | cut -d, -f1 | sort -n | tr '\n' ' ')" = "0 1 2 3 4 5 " ] ||
  fail "results.csv does not hold episodes 0..5 once each"
diff "$LOCAL/table.md" "$SLURM/table.md" || fail "the slurm engine's table.md differs from the local engine's"
diff "$LOCAL/results.csv" "$SLURM/results.csv" || fail "the slurm engine's results.csv differs from the local engine's"
met="$(grep -c ',yes$' "$SLURM/results.csv" || true)"
log "OK: $EPISODES summaries, each episode once (episode $victim cancelled in task $victim_job, rerun once by array $array2),"
log "    domains$domains, table and results.csv equal to the local engine's ($met of $EPISODES episodes met the bar)"
cat "$SLURM/runs.csv"
ok=1

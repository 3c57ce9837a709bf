#!/usr/bin/env bash
# deploy/campaign end to end, small: 2 episodes on 2 rigs at once (one spot each), in this test's network
# namespace. Checks that both episodes ran to a summary on their own rig, that the table and the CSV hold
# them, and that runs.csv says where each ran; then the same campaign with --engine inproc (each episode one
# hfv-inproc process) gives the same table. Usage: campaign_smoke.sh BUILD_DIR DOMAIN
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
out="$(mktemp -d /tmp/hfv_campaign_smoke.XXXXXX)"
HFV_BUILD_DIR="$1" "$ROOT/deploy/campaign" --no-build --episodes 2 --rigs 2 --spots 1 --seed 3 --domain "$2" --out "$out"
fail() { echo "campaign_smoke: $1 (campaign folder $out)" >&2; exit 1; }
[ "$(wc -l < "$out/results.csv")" -eq 3 ] || fail "results.csv does not hold 2 episodes"
for i in 0 1; do
  [ -s "$out/episodes/$i/summary.json" ] || fail "episode $i has no summary.json"
  grep -q -- "--rig rig$i" "$out/episodes/$i/supervisord.conf" || fail "episode $i's services were not given --rig rig$i"
done
grep -q "episodes meeting the bar on every spot" "$out/table.md" || fail "table.md has no success rate"
grep -q "^| 1 | " "$out/table.md" || fail "table.md has no row for episode 1"
grep -q "^1,local,[^,]*,local,$2,rig1," "$out/runs.csv" || fail "runs.csv does not say episode 1 ran locally as rig1 on domain $2"
# Run again on the same folder: both episodes have a result, so nothing runs (and the table stays).
cp "$out/table.md" "$out/table.first"
HFV_BUILD_DIR="$1" "$ROOT/deploy/campaign" --no-build --episodes 2 --rigs 2 --spots 1 --seed 3 --domain "$2" --out "$out" > "$out/again.log"
grep -q "2 episodes have a result already; running the other 0" "$out/again.log" || fail "a second run did not skip the finished episodes"
cmp -s "$out/table.md" "$out/table.first" || fail "a second run changed the table"
[ ! -d "$out/aborted" ] || [ -z "$(ls "$out/aborted")" ] || fail "a second run moved finished episodes aside"
# The same seed in one process per episode: the same episodes, so the same table.
HFV_BUILD_DIR="$1" "$ROOT/deploy/campaign" --no-build --engine inproc --episodes 2 --rigs 2 --spots 1 --seed 3 \
  --out "$out/inproc" > "$out/inproc.log"
grep -q "^1,inproc," "$out/inproc/runs.csv" || fail "runs.csv of the inproc campaign does not say episode 1 ran in one process"
cmp -s "$out/table.md" "$out/inproc/table.md" || { diff "$out/table.md" "$out/inproc/table.md" >&2; fail "the inproc engine's table differs"; }
echo "campaign_smoke: 2 episodes on 2 rigs ran, and the same in one process each; table:"
cat "$out/table.md"
awk -F, 'NR > 1 {print "   episode " $1 ": engine " $2 ", " $8 " s wall, " $9 " s CPU"}' "$out/runs.csv" "$out/inproc/runs.csv"
rm -rf "$out"

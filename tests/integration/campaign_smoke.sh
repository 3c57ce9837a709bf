#!/usr/bin/env bash
# deploy/campaign end to end, small: 2 episodes on 2 rigs at once (one spot each), in this test's network
# namespace. Checks that both episodes ran to a summary on their own rig, and that the table and the CSV hold
# them. Usage: campaign_smoke.sh BUILD_DIR DOMAIN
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
grep -q "^| 1 | 1 |" "$out/table.md" || fail "table.md has no row for episode 1 on rig 1"
echo "campaign_smoke: 2 episodes on 2 rigs ran; table:"
cat "$out/table.md"
rm -rf "$out"

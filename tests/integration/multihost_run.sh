#!/usr/bin/env bash
# Runs the multi-host test (docs/DEPLOYMENT.md): the manifest's hosts become network namespaces joined by a bridge
# (deploy/hosts), the test binary runs on the observer host, and the namespaces are removed on every exit path:
# by the trap below, and, should this script itself be killed, with its private mount namespace (the
# namespaces' names live only there).
# Usage: multihost_run.sh TEST_BINARY --manifest FILE --observer HOST [test args...]
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
if [ "$(id -u)" != "0" ]; then
  # 77: ctest's Skipped for this test (tests/CMakeLists.txt), with the reason.
  echo "multihost_run.sh: SKIPPED: needs root (named network namespaces, veth pairs, a bridge: deploy/hosts)" >&2
  exit 77
fi
if [ -z "${HFV_MULTIHOST_INNER:-}" ]; then
  export HFV_MULTIHOST_INNER=1
  exec unshare -m --propagation private "$0" "$@"
fi
# A fresh /run/netns for this mount namespace only.
mkdir -p /run/netns
mount -t tmpfs -o size=1m hfv-netns /run/netns

BIN="$1"; shift
MANIFEST="" OBSERVER=""
args=("$@")
for ((i = 0; i + 1 < ${#args[@]}; i++)); do
  case "${args[$i]}" in
    --manifest) MANIFEST="${args[$((i + 1))]}" ;;
    --observer) OBSERVER="${args[$((i + 1))]}" ;;
  esac
done
[ -n "$MANIFEST" ] && [ -n "$OBSERVER" ] || { echo "usage: $0 TEST_BINARY --manifest FILE --observer HOST ..." >&2; exit 2; }
# shellcheck source=../../deploy/lib/manifest.sh
. "$ROOT/deploy/lib/manifest.sh"
manifest_load "$MANIFEST"
PREFIX="t$(($$ % 100000))"
cleanup() { "$ROOT/deploy/hosts" down --manifest "$MANIFEST" --prefix "$PREFIX" >/dev/null 2>&1 || true; }
trap cleanup EXIT
trap 'exit 130' INT TERM
"$ROOT/deploy/hosts" up --manifest "$MANIFEST" --prefix "$PREFIX"
# Counters of the UDP traffic between the hosts, at the switch (nftables, table bridge hfvc in the switch
# namespace; the test reads them): by destination port on the test's domain, an even port from PB + 10 on is a
# participant's metatraffic (discovery, liveliness) port, an odd one from PB + 11 on its user-data port
# (PB = 7400 + 250 x domain, 120 participant ids); "udp" counts every UDP packet, the Discovery Server's own
# port among them (metatraffic = meta + udp - meta - user).
domain=""
for ((i = 0; i + 1 < ${#args[@]}; i++)); do [ "${args[$i]}" = --domain ] && domain="${args[$((i + 1))]}"; done
if command -v nft >/dev/null && [ -n "$domain" ]; then
  pb=$((7400 + 250 * domain))
  ip netns exec "$PREFIX-sw" nft -f - <<NFT
table bridge hfvc {
  chain count {
    type filter hook forward priority 0; policy accept;
    udp dport $((pb + 10))-$((pb + 249)) udp dport & 1 == 0 counter comment "meta"
    udp dport $((pb + 10))-$((pb + 249)) udp dport & 1 == 1 counter comment "user"
    meta l4proto udp counter comment "udp"
  }
}
NFT
fi
read -r -a placement <<< "$(manifest_dds_flags "$OBSERVER")"
hosts="$(IFS=,; echo "${MANIFEST_HOSTS[*]}")"
set +e
ip netns exec "$PREFIX-$OBSERVER" "$BIN" "$@" --prefix "$PREFIX" --hosts "$hosts" "${placement[@]}"
rc=$?
set -e
"$ROOT/deploy/hosts" list --manifest "$MANIFEST" --prefix "$PREFIX"
# Per host, the UDP datagrams it received and those that arrived for a port nobody listened on (NoPorts: e.g.
# sent to 127.0.0.1 to a participant that listens on the host's address only).
for h in "${MANIFEST_HOSTS[@]}"; do
  ip netns exec "$PREFIX-$h" awk -v h="$h" '/^Udp:/ { if (!n++) { for (i = 2; i <= NF; i++) k[i] = $i } else {
    for (i = 2; i <= NF; i++) if (k[i] == "InDatagrams" || k[i] == "NoPorts") printf "%s%s %s", (c++ ? ", " : "udp on host " h ": "), k[i], $i; print "" } }' /proc/net/snmp
done
exit $rc

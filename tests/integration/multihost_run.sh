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
read -r -a placement <<< "$(manifest_dds_flags "$OBSERVER")"
hosts="$(IFS=,; echo "${MANIFEST_HOSTS[*]}")"
set +e
ip netns exec "$PREFIX-$OBSERVER" "$BIN" "$@" --prefix "$PREFIX" --hosts "$hosts" "${placement[@]}"
rc=$?
set -e
"$ROOT/deploy/hosts" list --manifest "$MANIFEST" --prefix "$PREFIX"
exit $rc

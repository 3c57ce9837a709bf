# Reads a deployment manifest (configs/deploy/*.manifest; its format is described in the shipped one).
# Sourced by deploy/up and deploy/hosts. manifest_load FILE sets:
#   MANIFEST_HOSTS         host names, in file order
#   MANIFEST_ADDR[host]    its IPv4 address
#   MANIFEST_SERVICES[host] its services, space separated
#   MANIFEST_PREFIX_LEN    the subnet's prefix length (e.g. 24)
#   MANIFEST_DISCOVERY     "server" or "peers"
#   MANIFEST_DS_HOST, MANIFEST_DS_PORT  the Discovery Server's host and port (server only)
# and exits 1 with FILE:LINE and the reason on a malformed line.
declare -a MANIFEST_HOSTS=()
declare -A MANIFEST_ADDR=() MANIFEST_SERVICES=()
MANIFEST_PREFIX_LEN="" MANIFEST_DISCOVERY="" MANIFEST_DS_HOST="" MANIFEST_DS_PORT=""

manifest_is_ipv4() {
  local IFS=. a b c d
  [[ "$1" =~ ^[0-9]{1,3}\.[0-9]{1,3}\.[0-9]{1,3}\.[0-9]{1,3}$ ]] || return 1
  read -r a b c d <<< "$1"
  [ "$a" -le 255 ] && [ "$b" -le 255 ] && [ "$c" -le 255 ] && [ "$d" -le 255 ]
}

manifest_load() {
  local file="$1" n=0 line kind name addr
  [ -r "$file" ] || { echo "manifest: $file: cannot be read" >&2; exit 1; }
  local known="sim camera force controller ik supervisor evaluate record monitor"
  while IFS= read -r line || [ -n "$line" ]; do
    n=$((n + 1))
    line="${line%%#*}"
    read -r -a w <<< "$line"
    [ ${#w[@]} -eq 0 ] && continue
    kind="${w[0]}"
    fail() { echo "manifest: $file:$n: $1" >&2; exit 1; }
    case "$kind" in
      subnet)
        local net="${w[1]:-}" len=""
        [[ "$net" =~ ^([0-9.]+)/([0-9]+)$ ]] && len="${BASH_REMATCH[2]}" && net="${BASH_REMATCH[1]}"
        [ -n "$len" ] && manifest_is_ipv4 "$net" && [ "$len" -ge 8 ] && [ "$len" -le 30 ] ||
          fail "subnet '${w[1]:-}': expected A.B.C.D/8..30"
        MANIFEST_PREFIX_LEN="$len" ;;
      discovery)
        case "${w[1]:-}" in
          server)
            [ ${#w[@]} -eq 4 ] && [[ "${w[3]}" =~ ^[0-9]+$ ]] && [ "${w[3]}" -ge 1 ] && [ "${w[3]}" -le 65535 ] ||
              fail "expected: discovery server HOST PORT"
            MANIFEST_DISCOVERY=server MANIFEST_DS_HOST="${w[2]}" MANIFEST_DS_PORT="${w[3]}" ;;
          peers) [ ${#w[@]} -eq 2 ] || fail "expected: discovery peers"; MANIFEST_DISCOVERY=peers ;;
          *) fail "discovery '${w[1]:-}': expected server or peers" ;;
        esac ;;
      host)
        [ ${#w[@]} -ge 4 ] || fail "expected: host NAME ADDRESS SERVICE..."
        name="${w[1]}" addr="${w[2]}"
        [[ "$name" =~ ^[a-z][a-z0-9]{0,7}$ ]] || fail "host name '$name': expected 1-8 lower-case letters and digits"
        [ -z "${MANIFEST_ADDR[$name]:-}" ] || fail "host '$name' given twice"
        manifest_is_ipv4 "$addr" || fail "host '$name': '$addr' is not an IPv4 address"
        for s in "${w[@]:3}"; do
          [[ " $known " == *" $s "* ]] || fail "host '$name': unknown service '$s' (known: $known)"
        done
        MANIFEST_HOSTS+=("$name")
        MANIFEST_ADDR[$name]="$addr"
        MANIFEST_SERVICES[$name]="${w[*]:3}" ;;
      *) fail "unknown item '$kind' (expected subnet, discovery or host)" ;;
    esac
  done < "$file"
  [ ${#MANIFEST_HOSTS[@]} -gt 0 ] || { echo "manifest: $file: no host" >&2; exit 1; }
  [ -n "$MANIFEST_PREFIX_LEN" ] || { echo "manifest: $file: no subnet" >&2; exit 1; }
  [ -n "$MANIFEST_DISCOVERY" ] || MANIFEST_DISCOVERY=peers
  if [ "$MANIFEST_DISCOVERY" = server ] && [ -z "${MANIFEST_ADDR[$MANIFEST_DS_HOST]:-}" ]; then
    echo "manifest: $file: the discovery server's host '$MANIFEST_DS_HOST' is not a host of the manifest" >&2
    exit 1
  fi
}

# The DDS flags of a participant on HOST: --host-address and the discovery.
manifest_dds_flags() {
  local host="$1" peers="" h
  if [ "$MANIFEST_DISCOVERY" = server ]; then
    echo "--host-address ${MANIFEST_ADDR[$host]} --discovery-server ${MANIFEST_ADDR[$MANIFEST_DS_HOST]}:$MANIFEST_DS_PORT"
  else
    for h in "${MANIFEST_HOSTS[@]}"; do peers="${peers:+$peers,}${MANIFEST_ADDR[$h]}"; done
    echo "--host-address ${MANIFEST_ADDR[$host]} --peers $peers"
  fi
}

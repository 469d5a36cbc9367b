#!/usr/bin/env bash
# Three network namespaces on one Linux machine, so that "two hosts and a link between them" is testable here:
#
#   <prefix>-op (operator)  veth  <prefix>-em (emulator)  veth  <prefix>-rb (robot)
#   10.199.N.1/24  <------------->  10.199.N.2/24
#                                   10.199.(N+1).2/24  <------------->  10.199.(N+1).1/24
#
# The emulator namespace does not forward IP (ip_forward stays 0): the only path between the operator and the
# robot is the emulator *process*, which listens on one address per side. Run as root.
#
#   deploy/netns.sh up   [PREFIX] [N]     build the namespaces (default PREFIX=pt, N=0)
#   deploy/netns.sh down [PREFIX]         delete them
#   deploy/netns.sh exec ROLE [PREFIX] -- COMMAND...   run COMMAND in ROLE's namespace (op, em or rb)
#   deploy/netns.sh addr ROLE [PREFIX] [N]             print ROLE's address(es)
#   deploy/netns.sh certs DIR [PREFIX] [N]  teleop certs for these namespaces (--host: every listening address)
#   deploy/netns.sh demo [PREFIX] [N]     up, then emulator + operator station + robot-side probe for 20 s, down
#
# The namespaces' addresses are not loopback: a station listening there runs with --secure (certificates from
# `certs`, tls/ endpoints), as on real hosts; a plain one is refused unless given --insecure.
# Only addresses in 10.199.0.0/16 are used, on interfaces created here. Zenoh shared memory must stay off
# between namespaces (the Prescient defaults): it would pass payloads through /dev/shm around the link.
set -euo pipefail

cmd=${1:-}
shift || true

need_root() {
  if [ "$(id -u)" != 0 ]; then echo "netns.sh: run as root (ip netns needs it)" >&2; exit 2; fi
}

addr() {  # addr ROLE N -> address(es)
  local role=$1 n=$2
  case "$role" in
    op) echo "10.199.$n.1" ;;
    em) echo "10.199.$n.2 10.199.$((n + 1)).2" ;;
    rb) echo "10.199.$((n + 1)).1" ;;
    *) echo "netns.sh: role must be op, em or rb" >&2; exit 2 ;;
  esac
}

up() {
  need_root
  local p=$1 n=$2
  if [ "$n" -lt 0 ] || [ "$n" -gt 254 ]; then echo "netns.sh: N must be in [0, 254]" >&2; exit 2; fi
  for ns in op em rb; do ip netns add "$p-$ns"; ip -n "$p-$ns" link set lo up; done
  ip link add "$p-op0" type veth peer name "$p-em0"
  ip link set "$p-op0" netns "$p-op"
  ip link set "$p-em0" netns "$p-em"
  ip link add "$p-em1" type veth peer name "$p-rb0"
  ip link set "$p-em1" netns "$p-em"
  ip link set "$p-rb0" netns "$p-rb"
  ip -n "$p-op" addr add "10.199.$n.1/24" dev "$p-op0"
  ip -n "$p-em" addr add "10.199.$n.2/24" dev "$p-em0"
  ip -n "$p-em" addr add "10.199.$((n + 1)).2/24" dev "$p-em1"
  ip -n "$p-rb" addr add "10.199.$((n + 1)).1/24" dev "$p-rb0"
  ip -n "$p-op" link set "$p-op0" up
  ip -n "$p-em" link set "$p-em0" up
  ip -n "$p-em" link set "$p-em1" up
  ip -n "$p-rb" link set "$p-rb0" up
  ip netns exec "$p-em" sysctl -q -w net.ipv4.ip_forward=0
  echo "netns.sh: $p-op ($(addr op "$n")) <-> $p-em ($(addr em "$n")) <-> $p-rb ($(addr rb "$n"))"
}

# the project's interpreter: $PYTHON, else the virtual environment deploy/setup.sh made, else python3
default_python() {
  local venv
  venv="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)/.venv/bin/python"
  if [ -n "${PYTHON:-}" ]; then echo "$PYTHON"; elif [ -x "$venv" ]; then echo "$venv"; else echo python3; fi
}

certs() {  # certs DIR N: one deployment whose certificates name the emulator's and the robot's addresses
  local dir=$1 n=$2
  local PY
  PY=$(default_python)
  "$PY" -m shared.certs --out "$dir" --host "10.199.$n.2" --host "10.199.$((n + 1)).2" --host "10.199.$((n + 1)).1"
}

down() {
  need_root
  local p=$1
  for ns in op em rb; do ip netns del "$p-$ns" 2>/dev/null || true; done
}

case "$cmd" in
  up) up "${1:-pt}" "${2:-0}" ;;
  down) down "${1:-pt}" ;;
  addr) addr "${1:?role}" "${3:-0}" ;;
  certs) certs "${1:?output directory}" "${3:-0}" ;;
  exec)
    need_root
    role=${1:?role}; shift
    prefix=pt
    if [ "${1:-}" != "--" ]; then prefix=$1; shift; fi
    [ "${1:-}" = "--" ] && shift
    exec ip netns exec "$prefix-$role" "$@"
    ;;
  demo)
    need_root
    p=${1:-pt}; n=${2:-0}
    up "$p" "$n"
    trap 'kill $(jobs -p) 2>/dev/null || true; wait || true; down "$p"' EXIT
    em_op="10.199.$n.2"; em_rb="10.199.$((n + 1)).2"
    PY=$(default_python)
    out=$(mktemp -d)
    # the emulator listens on the namespaces' addresses (beyond loopback): every hop in secure mode
    certs "$out/secure" "$n" >/dev/null
    ip netns exec "$p-em" "$PY" -m netem --secure "$out/secure/emulator" --operator-listen "tls/$em_op:7447" \
      --robot-listen "tls/$em_rb:7448" --profile paper --duration-s 25 &
    sleep 2
    ip netns exec "$p-op" "$PY" -m operator_station --secure "$out/secure/operator" --connect "tls/$em_op:7447" \
      --clock-offset-s 3.2 --clock-drift-ppm 50 --playout-latency-ms 900 --duration-s 22 &
    ip netns exec "$p-rb" "$PY" -m lab.bench_clock --probe --secure "$out/secure/robot" --connect "tls/$em_rb:7448" \
      --duration-s 20 --out "$out/probe.json"
    wait
    "$PY" -c "import json,sys; s=json.load(open(sys.argv[1]))['stats']; print('robot side:', s['commands_received'], 'commands, tau_f mean %.1f ms,' % s['tau_f_ms']['mean'], 'theta %.3f s' % (s['clock']['theta_ns'] * 1e-9))" "$out/probe.json"
    ;;
  *)
    sed -n '2,22p' "$0" | sed 's/^# \{0,1\}//'
    exit 2
    ;;
esac

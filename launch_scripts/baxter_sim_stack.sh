#!/usr/bin/env bash
# The whole robot side of a Baxter on this machine, with the simulation playing the robot: a real
# rosmaster on MASTER_PORT, the Baxter stand-in on it (lfp baxter-sim, real time), and the Baxter
# bridge (lfp bridge --backend baxter) serving robot ROBOT_ID on Zenoh port PORT. What a lab runs
# before it has the robot, with exactly the client commands it will use on it (docs/hardware.md).
# With --console (an lfp baxter-sim option) the stand-in reads faults from this script's terminal
# (estop, release_estop, ...; it stops when that input ends). When any of the three ends, the
# script says which and with what exit status, stops the other two and exits with that status.
# Ctrl-C stops all three.
#
#   launch_scripts/baxter_sim_stack.sh [ROBOT_ID] [PORT] [MASTER_PORT] [extra lfp baxter-sim options]
set -euo pipefail
cd "$(dirname "$0")/.."
ROBOT_ID=${1:-baxter}
PORT=${2:-7447}
MASTER_PORT=${3:-11311}
shift $(( $# > 3 ? 3 : $# ))
export MUJOCO_GL=${MUJOCO_GL:-egl} PYTHONUNBUFFERED=1
export ROS_MASTER_URI="http://127.0.0.1:${MASTER_PORT}/" ROS_IP=127.0.0.1 ROS_HOSTNAME=127.0.0.1
say() { echo "baxter_sim_stack: $*" >&2; }

declare -A names=()
stop_all() {  # the nodes first, then the master they are registered with
  trap - EXIT INT TERM
  local pid master=()
  for pid in "${!names[@]}"; do
    if [[ ${names[$pid]} == rosmaster ]]; then master=("$pid"); else kill "$pid" 2>/dev/null || true; fi
  done
  for pid in "${!names[@]}"; do [[ ${names[$pid]} == rosmaster ]] || wait "$pid" 2>/dev/null || true; done
  kill "${master[@]}" 2>/dev/null || true
  wait 2>/dev/null || true
}
trap 'stop_all' EXIT
trap 'say "stopping (signal)"; stop_all; exit 130' INT TERM

# A background job of a script reads /dev/null, not the terminal: the stand-in's console is given
# the script's own input through a descriptor of its own.
exec 3<&0

rosmaster --core -p "$MASTER_PORT" >/dev/null & names[$!]=rosmaster
for _ in $(seq 100); do
  .venv/bin/python -c "import xmlrpc.client; xmlrpc.client.ServerProxy('$ROS_MASTER_URI').getSystemState('/x')" \
    2>/dev/null && break
  kill -0 "${!names[@]}" 2>/dev/null || break
  sleep 0.1
done
.venv/bin/python -c "import xmlrpc.client; xmlrpc.client.ServerProxy('$ROS_MASTER_URI').getSystemState('/x')" \
  2>/dev/null || { say "rosmaster does not answer on $ROS_MASTER_URI (port $MASTER_PORT taken?)"; exit 1; }

.venv/bin/lfp baxter-sim "$@" <&3 & names[$!]="lfp baxter-sim"
exec 3<&-
.venv/bin/lfp bridge --backend baxter --robot-id "$ROBOT_ID" --port "$PORT" </dev/null & names[$!]="lfp bridge"

status=0
wait -n -p ended "${!names[@]}" || status=$?
say "${names[$ended]} (pid $ended) ended with exit status $status: stopping the others"
unset "names[$ended]"
stop_all
exit "$status"

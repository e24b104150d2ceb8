#!/usr/bin/env bash
# The whole robot side of a Baxter on this machine, with the simulation playing the robot: a real
# rosmaster on MASTER_PORT, the Baxter stand-in on it (lfp baxter-sim, real time), and the Baxter
# bridge (lfp bridge --backend baxter) serving robot ROBOT_ID on Zenoh port PORT. What a lab runs
# before it has the robot, with exactly the client commands it will use on it (docs/hardware.md).
# Ctrl-C stops all three.
#
#   launch_scripts/baxter_sim_stack.sh [ROBOT_ID] [PORT] [MASTER_PORT] [extra lfp baxter-sim options]
set -euo pipefail
cd "$(dirname "$0")/.."
ROBOT_ID=${1:-baxter}
PORT=${2:-7447}
MASTER_PORT=${3:-11311}
shift $(( $# > 3 ? 3 : $# ))
export MUJOCO_GL=${MUJOCO_GL:-egl}
export ROS_MASTER_URI="http://127.0.0.1:${MASTER_PORT}/" ROS_IP=127.0.0.1 ROS_HOSTNAME=127.0.0.1
pids=()
trap 'kill "${pids[@]}" 2>/dev/null; wait' EXIT INT TERM
rosmaster --core -p "$MASTER_PORT" >/dev/null 2>&1 & pids+=($!)
for _ in $(seq 100); do
  .venv/bin/python -c "import xmlrpc.client, sys; xmlrpc.client.ServerProxy('$ROS_MASTER_URI').getSystemState('/x')" \
    2>/dev/null && break
  sleep 0.1
done
.venv/bin/lfp baxter-sim "$@" & pids+=($!)
.venv/bin/lfp bridge --backend baxter --robot-id "$ROBOT_ID" --port "$PORT" & pids+=($!)
wait -n

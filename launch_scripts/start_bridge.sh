#!/usr/bin/env bash
# Start the simulation bridge the way an operator starts the Baxter's: on the robot-side machine,
# serving robot ROBOT_ID on loopback port PORT (docs/zenoh_protocol.md). Ctrl-C stops it.
#
#   launch_scripts/start_bridge.sh [ROBOT_ID] [PORT] [extra lfp bridge options, e.g. --zenoh-config tls.json5,
#                                                  --record bridge.rrd for a Rerun recording of what it serves]
set -euo pipefail
cd "$(dirname "$0")/.."
ROBOT_ID=${1:-baxter}
PORT=${2:-7447}
shift $(( $# > 2 ? 2 : $# ))
export MUJOCO_GL=${MUJOCO_GL:-egl}
exec .venv/bin/lfp bridge --backend sim --robot-id "$ROBOT_ID" --port "$PORT" "$@"

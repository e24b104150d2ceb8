#!/usr/bin/env bash
# Start the bridge for a Baxter over ROS 1, on a machine of the robot's ROS network: ROS_MASTER_URI
# names the robot's master (e.g. http://011502P0001.local:11311), ROS_IP this machine's address.
# Serves robot ROBOT_ID on port PORT (docs/hardware.md). Ctrl-C stops it.
#
#   ROS_MASTER_URI=http://baxter.local:11311 ROS_IP=192.168.1.20 \
#     launch_scripts/start_baxter_bridge.sh [ROBOT_ID] [PORT] [--camera-topic /usb_cam/image_raw] [--record b.rrd]
set -euo pipefail
cd "$(dirname "$0")/.."
: "${ROS_MASTER_URI:?set ROS_MASTER_URI to the robot's ROS master (http://HOST:11311)}"
ROBOT_ID=${1:-baxter}
PORT=${2:-7447}
shift $(( $# > 2 ? 2 : $# ))
exec .venv/bin/lfp bridge --backend baxter --robot-id "$ROBOT_ID" --port "$PORT" "$@"

#!/usr/bin/env bash
# Run the conformance checks against a bridge, as an operator does before anything else runs on
# it (docs/hardware.md): first without moving the arm, then, if that passed, with the motion checks
# (0.05 rad of the wrist roll, slowly; two tiny pick_places that close and open the real gripper:
# keep it clear, or pass --no-gripper). Exits non-zero on the first run that fails.
#
#   launch_scripts/bridge_check.sh [HOST] [PORT] [ROBOT_ID] [extra lfp bridge-check options, e.g. --json out.json,
#                                                           --no-gripper]
set -euo pipefail
cd "$(dirname "$0")/.."
HOST=${1:-127.0.0.1}
PORT=${2:-7447}
ROBOT_ID=${3:-baxter}
shift $(( $# > 3 ? 3 : $# ))
URL="zenoh://$HOST:$PORT/$ROBOT_ID"
.venv/bin/lfp bridge-check "$URL" --no-motion "$@"
exec .venv/bin/lfp bridge-check "$URL" "$@"

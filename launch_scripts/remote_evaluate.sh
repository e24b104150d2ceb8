#!/usr/bin/env bash
# Run the policy against a robot behind a Zenoh bridge, as an operator would on the client machine:
# wait until the bridge answers, then evaluate trained predictors through it.
#
#   launch_scripts/remote_evaluate.sh MODELS OUT [ROBOT_ID] [PORT] [extra lfp evaluate options]
# e.g. launch_scripts/start_bridge.sh baxter 7447 &   # (the robot side)
#      launch_scripts/remote_evaluate.sh results/models remote-eval baxter 7447 --task movetopos --sample 10
set -euo pipefail
cd "$(dirname "$0")/.."
MODELS=${1:?usage: remote_evaluate.sh MODELS OUT [ROBOT_ID] [PORT] [lfp evaluate options]}
OUT=${2:?usage: remote_evaluate.sh MODELS OUT [ROBOT_ID] [PORT] [lfp evaluate options]}
ROBOT_ID=${3:-baxter}
PORT=${4:-7447}
shift $(( $# > 4 ? 4 : $# ))
exec .venv/bin/lfp evaluate --models "$MODELS" --out "$OUT" --driver "zenoh://127.0.0.1:$PORT/$ROBOT_ID" "$@"

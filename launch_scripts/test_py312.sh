#!/usr/bin/env bash
# Python 3.12: a venv made by setup.sh (outside the checkout: .venv stays 3.11) and the part of the
# suite checked on it (docs/packaging.md#python-312). The first run downloads PyPI's torch for
# cp312, the CUDA build (~3 GB with its nvidia wheels; 6.7 GB in the venv).
#
#   bash launch_scripts/test_py312.sh [extra pytest arguments]
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=${VENV:-/tmp/lfp-venv312}
PYTHON=${PYTHON:-python3.12} VENV=$VENV bash launch_scripts/setup.sh
export MUJOCO_GL=${MUJOCO_GL:-egl}
exec "$VENV/bin/python" -m pytest -q -p no:cacheprovider \
  tests/test_layering.py tests/test_packaging.py tests/lfp/tasks/test_task_files.py tests/lfp/tasks/test_tasks.py tests/core/test_grid.py \
  tests/lfp/prednet/test_prednet.py tests/lfp/prednet/test_prednet_model.py tests/drivers/mujoco_sim/test_sim_driver.py tests/lfp/datasets/test_episodes.py tests/integration/test_view.py \
  tests/drivers/zenoh_remote/test_zenoh_protocol.py tests/integration/test_zenoh_driver.py tests/integration/test_bridge_conformance.py \
  tests/drivers/baxter_ros/test_baxter_messages.py tests/drivers/baxter_ros/test_baxter_stand_in.py "$@"

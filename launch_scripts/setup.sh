#!/usr/bin/env bash
# Set up a fresh machine: the Debian libraries MuJoCo needs to render offscreen (EGL/Mesa), then a
# Python 3.11 or 3.12 virtual environment with the project, every extra, and exactly the locked
# set of dependencies the tests ran with.
#
#   bash launch_scripts/setup.sh                                   # Python 3.11, in .venv
#   PYTHON=python3.12 VENV=/tmp/venv312 bash launch_scripts/setup.sh   # Python 3.12 (pyenv's too), elsewhere
#   EXTRAS=bridge,ros bash launch_scripts/setup.sh                 # a Baxter's workstation: the bridge only
#
# The lock (requirements-py3XX.lock, one per Python) is installed as constraints (-c): the venv gets
# exactly those versions, while a plain `pip install lfp-baxter` gets pyproject.toml's ranges.
# Regenerate a lock after changing dependencies, from a venv whose tests pass (docs/packaging.md):
#   .venv/bin/pip freeze --all --exclude-editable | grep -v '^pip==' > requirements-py311.lock
# Safe to rerun: it installs only what is missing.
set -euo pipefail
cd "$(dirname "$0")/.."

PYTHON=${PYTHON:-python3.11}
VENV=${VENV:-.venv}
EXTRAS=${EXTRAS:-all,dev}
if ! "$PYTHON" -c '' 2>/dev/null; then
  # Not on the path, or a pyenv shim for a version pyenv has but has not selected: that version's own binary.
  candidate=$(ls -d "${PYENV_ROOT:-$HOME/.pyenv}"/versions/*/bin/"$(basename "$PYTHON")" 2>/dev/null | sort -V | tail -1 || true)
  if [ -n "$candidate" ]; then PYTHON=$candidate; elif [ "$PYTHON" = python3.11 ]; then PYTHON=python3; fi
fi
PY_VERSION=$("$PYTHON" -c 'import sys; print("%d.%d" % sys.version_info[:2])' 2>/dev/null) \
  || { echo "setup: cannot run $PYTHON (set PYTHON to a Python 3.11 or 3.12)" >&2; exit 2; }
case "$PY_VERSION" in
  3.11|3.12) ;;
  *) echo "setup: Python 3.11 or 3.12 is required ($PYTHON is $PY_VERSION; set PYTHON=python3.12, say)" >&2; exit 2 ;;
esac
LOCK="requirements-py${PY_VERSION/./}.lock"

# Offscreen rendering (EGL/Mesa), and ROS 1 from Debian's own packages (the Baxter bridge, its
# stand-in, a real rosmaster for the tests).
DEBIAN_PACKAGES=(libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1 libopengl0
                 python3-rospy python3-rosmaster python3-actionlib python3-actionlib-msgs python3-sensor-msgs
                 python3-trajectory-msgs python3-std-msgs python3-geometry-msgs python3-genpy python3-genmsg)
missing=()
if command -v dpkg-query >/dev/null; then
  for package in "${DEBIAN_PACKAGES[@]}"; do
    dpkg-query -W -f='${Status}' "$package" 2>/dev/null | grep -q "install ok installed" || missing+=("$package")
  done
fi
if [ ${#missing[@]} -gt 0 ]; then
  echo "setup: installing ${missing[*]}"
  SUDO=""; [ "$(id -u)" -eq 0 ] || SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

[ -x "$VENV/bin/python" ] || "$PYTHON" -m venv "$VENV"
CONSTRAINTS=()
if [ -f "$LOCK" ]; then
  CONSTRAINTS=(-c "$LOCK")
else
  echo "setup: no $LOCK: installing pyproject.toml's ranges, not the tested set" >&2
fi
# torch: on Python 3.11 the lock holds the CPU build 2.13.0+cpu (a file on the development machines);
# on 3.12 PyPI has only the CUDA build (with several GB of nvidia-* wheels). See docs/packaging.md for CUDA.
"$VENV/bin/pip" install -q --disable-pip-version-check "${CONSTRAINTS[@]}" -e ".[$EXTRAS]" 2>&1 \
  | grep -v "^WARNING: Location" || true
"$VENV/bin/python" -c "import lfp_baxter.lfp.app.cli" || { echo "setup: the install failed (see above)" >&2; exit 1; }

case ",$EXTRAS," in
  *,all,*|*,ros,*) ;;
  *) echo "setup: ok, Python $PY_VERSION, extras $EXTRAS"; exit 0 ;;
esac
# The venv sees ROS's own Python packages from Debian, and only those: links in $VENV/ros-debian,
# after the venv's own site-packages on the path (drivers/baxter_ros/ros_python.py lists them).
# Debian builds them for its Python 3.11; they are pure Python and import under 3.12 too.
ROS_SITE=$(cd "$VENV" && pwd)/ros-debian
"$VENV/bin/python" -m lfp_baxter.drivers.baxter_ros.ros_python "$ROS_SITE"
SITE_PACKAGES=$("$VENV/bin/python" -c "import sysconfig; print(sysconfig.get_paths()['purelib'])")
echo "$ROS_SITE" > "$SITE_PACKAGES/ros_debian.pth"
case ",$EXTRAS," in
  *,all,*) CHECK="import mujoco, mink, ruckig, pinocchio, torch, cv2, zenoh, rerun, rospy, actionlib, scservo_sdk, serial; print('setup: ok, Python $PY_VERSION, torch', torch.__version__)" ;;
  *) CHECK="import rospy, actionlib; print('setup: ok, Python $PY_VERSION, extras $EXTRAS, with ROS 1')" ;;
esac
"$VENV/bin/python" -c "$CHECK"

#!/usr/bin/env bash
# Set up a fresh machine: the Debian libraries MuJoCo needs to render offscreen (EGL/Mesa), then a
# Python 3.11 virtual environment in .venv with the project and its pinned dependencies.
# Safe to rerun: it installs only what is missing.
set -euo pipefail
cd "$(dirname "$0")/.."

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

PYTHON=${PYTHON:-python3.11}
command -v "$PYTHON" >/dev/null || PYTHON=python3
"$PYTHON" -c 'import sys; assert sys.version_info[:2] == (3, 11), "Python 3.11 is required"'
[ -x .venv/bin/python ] || "$PYTHON" -m venv .venv
# torch is pinned to 2.13.0, the CPU build (see README for CUDA).
.venv/bin/pip install -q --disable-pip-version-check -e '.[dev]' 2>&1 | grep -v "^WARNING: Location" || true
# The venv sees ROS's own Python packages from Debian, and only those: links in .venv/ros-debian,
# after the venv's own site-packages on the path (drivers/baxter_ros/ros_python.py lists them).
ROS_SITE=.venv/ros-debian
.venv/bin/python -m drivers.baxter_ros.ros_python "$ROS_SITE"
SITE_PACKAGES=$(.venv/bin/python -c "import sysconfig; print(sysconfig.get_paths()['purelib'])")
echo "$(pwd)/$ROS_SITE" > "$SITE_PACKAGES/ros_debian.pth"
.venv/bin/python -c "import mujoco, mink, ruckig, pinocchio, torch, cv2, zenoh, rerun, rospy, actionlib; print('setup: ok, torch', torch.__version__)"

#!/usr/bin/env bash
# Set up snapnav on a fresh Debian machine: system packages, a project venv, the package with its
# test extras. Safe to run again. Usage: bash scripts/setup.sh
set -euo pipefail
cd "$(dirname "$0")/.."

APT_PACKAGES=(
  # OpenCV's sample images (graffiti pair with ground-truth homography) used by the tests.
  opencv-doc
  # Offscreen OpenGL for MuJoCo rendering: EGL (Mesa, software) with OSMesa as the fallback.
  libegl1 libegl-mesa0 libgl1 libgl1-mesa-dri libosmesa6 libglx-mesa0
  # ROS 1 (rospy) for the ROS adapters and their tests; serves the system Python.
  python3-rospy python3-rosmaster python3-rosgraph python3-roslaunch python3-rosnode
  python3-sensor-msgs python3-geometry-msgs python3-std-msgs python3-std-srvs
  # the node's /snapnav/diagnostics (diagnostic_msgs/DiagnosticArray); message_filters, whose
  # ApproximateTime policy the node's synchronizer is tested against
  python3-diagnostic-msgs python3-message-filters
  # the command-line tools the docs use: rosservice call, rostopic hz/echo, rosbag play
  python3-rosservice python3-rostopic python3-rosbag
  # The monitor page's browser tests: Debian's chromium, driven by selenium through its driver.
  chromium chromium-driver
)

missing=()
for p in "${APT_PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ "${#missing[@]}" -gt 0 ]; then
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

PY=${PYTHON:-python3}
[ -x .venv/bin/python ] || "$PY" -m venv .venv
.venv/bin/python -m pip install -q --upgrade pip
.venv/bin/python -m pip install -q -e ".[all,test]"
echo "snapnav is set up: activate with 'source .venv/bin/activate'"

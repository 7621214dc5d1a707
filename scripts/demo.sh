#!/usr/bin/env bash
# The demonstration of vibration_shaping_ros, from nothing but python3:
#   bash scripts/demo.sh [--quick] [--output-dir DIR] [--params-file FILE] [--domain-id N]
# Sets the environment up (scripts/setup_env.sh: .venv + colcon build into .ws/), sources the
# colcon install like a ROS workspace, then runs vibration_shaping_ros.tools.demo: both nodes as
# separate processes (found as `ros2 run` finds them), one move per profile, a summary table
# and demo_output/deflection.png (see the module's docstring). Under two minutes once the
# environment exists; the first run also installs it (a few minutes, needs network).
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"

bash "$root/scripts/setup_env.sh"

# shellcheck disable=SC1091
. "$root/.venv/bin/activate"
set +u
# shellcheck disable=SC1091
. "$root/.ws/install/local_setup.bash"
set -u
# The venv is itself an ament prefix (rclpy, the message packages).
export AMENT_PREFIX_PATH="${AMENT_PREFIX_PATH:+$AMENT_PREFIX_PATH:}$VIRTUAL_ENV"
# BLAS threads make the small matrix exponentials of the simulator far slower.
export OPENBLAS_NUM_THREADS="${OPENBLAS_NUM_THREADS:-1}"
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"

exec python -m vibration_shaping_ros.tools.demo "$@"

#!/usr/bin/env bash
# The one test command of vibration_shaping_ros.
#   bash scripts/test.sh [PYTEST ARGS...]
# Sets the environment up (scripts/setup_env.sh: .venv + colcon build into .ws/), sources the
# colcon install like a ROS workspace, then runs pytest over test/ (extra arguments are passed
# to pytest). Exit status: pytest's, except that "no tests collected" (5) is reported and
# mapped to 0. Under CI (CI set) the hypothesis profile 'ci' (derandomized) is used.
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"

start=$(date +%s)
bash "$root/scripts/setup_env.sh"
echo "test.sh: environment ready in $(( $(date +%s) - start )) s" >&2

# shellcheck disable=SC1091
. "$root/.venv/bin/activate"
set +u
# shellcheck disable=SC1091
. "$root/.ws/install/local_setup.bash"
set -u
# The venv is itself an ament prefix (rclpy, the message packages, ament_flake8 ...).
export AMENT_PREFIX_PATH="${AMENT_PREFIX_PATH:+$AMENT_PREFIX_PATH:}$VIRTUAL_ENV"
export PYTHONDONTWRITEBYTECODE=1
# BLAS threads make the many small matrix exponentials of the simulator far slower here.
export OPENBLAS_NUM_THREADS="${OPENBLAS_NUM_THREADS:-1}"
# Keep DDS traffic on this machine; each test picks its own ROS_DOMAIN_ID (test/conftest.py).
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"

args=(-p no:cacheprovider)
if [ -n "${CI:-}" ]; then
    args+=(--hypothesis-profile=ci)
fi

status=0
timeout -k 30 "${VSR_TEST_TIMEOUT:-2400}" python -m pytest "${args[@]}" "$@" || status=$?
if [ "$status" = 5 ]; then
    echo "test.sh: pytest collected no tests (exit 5); treated as success" >&2
    status=0
elif [ "$status" = 124 ]; then
    echo "test.sh: pytest timed out after ${VSR_TEST_TIMEOUT:-2400} s" >&2
fi
echo "test.sh: finished in $(( $(date +%s) - start )) s with status $status" >&2
exit "$status"

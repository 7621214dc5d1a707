#!/usr/bin/env bash
# Prepare the development environment of vibration_shaping_ros, from nothing but python3:
#   1. .venv/ at the repository root (python3 -m venv), with requirements.txt installed;
#   2. a colcon build of this package into .ws/ (build/, install/, log/), the way a ROS
#      workspace would hold it, so that `ros2 run`-style look-ups find the executables.
# Both folders are git-ignored and carry a COLCON_IGNORE marker so that colcon never crawls
# them. Idempotent: each step is skipped while its inputs are unchanged (a few hundred ms
# when everything is up to date).
#
# Environment: PYTHON (interpreter used to create the venv, default python3),
#              VSR_FORCE_SETUP=1 (redo both steps).
# Afterwards:  . .venv/bin/activate && . .ws/install/local_setup.bash
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$root/.venv"
ws="$root/.ws"
python="${PYTHON:-python3}"
package=vibration_shaping_ros

log() { printf 'setup_env: %s\n' "$*" >&2; }

hash_stdin() { "$venv/bin/python" -c 'import hashlib, sys; print(hashlib.sha256(sys.stdin.buffer.read()).hexdigest())'; }

mkdir -p "$ws"
: > "$ws/COLCON_IGNORE"

# One setup at a time (two test runs started together would otherwise race on the venv).
if command -v flock > /dev/null 2>&1; then
    exec 9> "$ws/.setup.lock"
    flock 9
fi

# ---- 1. virtual environment -------------------------------------------------------------
venv_ok() { [ -x "$venv/bin/python" ] && "$venv/bin/python" -c 'import sys' > /dev/null 2>&1; }

if ! venv_ok || [ "${VSR_FORCE_SETUP:-0}" = 1 ]; then
    if ! command -v "$python" > /dev/null 2>&1; then
        log "no '$python' on PATH: install Python 3.10+ (or set PYTHON)"
        exit 1
    fi
    log "creating $venv with $("$python" --version 2>&1)"
    rm -rf "$venv"
    if ! "$python" -m venv "$venv"; then
        # Debian's python3 ships venv/ensurepip separately.
        if command -v apt-get > /dev/null 2>&1 && [ "$(id -u)" = 0 ]; then
            log "python3 -m venv failed; installing python3-venv with apt-get"
            rm -rf "$venv"
            apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq python3-venv
            "$python" -m venv "$venv"
        else
            log "python3 -m venv failed: install the venv module (Debian/Ubuntu: python3-venv)"
            exit 1
        fi
    fi
fi
: > "$venv/COLCON_IGNORE"

requirements_stamp="$(cat "$root/requirements.txt" <("$venv/bin/python" -VV) | hash_stdin)"
if [ "$(cat "$venv/.requirements.sha256" 2>/dev/null || true)" != "$requirements_stamp" ] \
        || [ "${VSR_FORCE_SETUP:-0}" = 1 ]; then
    log "installing requirements.txt into .venv"
    "$venv/bin/python" -m pip install --quiet --disable-pip-version-check \
        -r "$root/requirements.txt"
    echo "$requirements_stamp" > "$venv/.requirements.sha256"
else
    log ".venv up to date"
fi

# ---- 2. colcon build of this package into .ws/ -------------------------------------------
# The build inputs: everything setup.py installs, and setup.py/setup.cfg/package.xml.
build_inputs() {
    cd "$root"
    find setup.py setup.cfg package.xml resource launch config "$package" \
        \( -name __pycache__ -prune \) -o -type f -print 2>/dev/null | LC_ALL=C sort
}
build_stamp="$( (cat "$venv/.requirements.sha256"; build_inputs | while IFS= read -r f; do
    printf '%s\n' "$f"; cat "$root/$f"; done) | hash_stdin)"
marker="$ws/install/$package/share/ament_index/resource_index/packages/$package"
if [ -f "$marker" ] && [ "$(cat "$ws/.build.sha256" 2>/dev/null || true)" = "$build_stamp" ] \
        && [ "${VSR_FORCE_SETUP:-0}" != 1 ]; then
    log "colcon install up to date ($ws/install)"
    exit 0
fi

log "colcon build of $package into .ws/"
rm -f "$ws/.build.sha256"
(
    # shellcheck disable=SC1091
    . "$venv/bin/activate"
    cd "$root"
    kind="$(colcon --log-base "$ws/log" list --base-paths "$root" --packages-select "$package")"
    case "$kind" in
        *'(ros.ament_python)'*) ;;
        *) log "colcon does not see $package as an ament_python package: '$kind'" \
               "(package.xml unreadable?)"; exit 1 ;;
    esac
    colcon --log-base "$ws/log" build \
        --base-paths "$root" --packages-select "$package" \
        --build-base "$ws/build" --install-base "$ws/install" \
        --event-handlers console_cohesion- summary+ status- console_stderr-
)
echo "$build_stamp" > "$ws/.build.sha256"
log "built: $ws/install"

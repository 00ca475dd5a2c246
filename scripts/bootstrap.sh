#!/usr/bin/env bash
# Set up everything the product needs, idempotently:
#   1. .venv with the pinned packages (skipped when the pins and the interpreter are unchanged),
#   2. a `ros2` launcher in the venv when no real ros2 is on PATH,
#   3. colcon build of ros2_ws (skipped when no package metadata or file list changed;
#      --symlink-install makes edits to existing .py files live without a rebuild),
#   4. byte-compiled sources (__pycache__), refreshed on every run.
# Two set-ups are supported:
#   * no ROS installed (e.g. Debian 12): ROS 2 Jazzy from PyPI wheels (requirements.txt);
#   * ROS 2 Jazzy installed and sourced (Ubuntu 24.04): the system rclpy is used through a venv
#     with --system-site-packages (requirements-ros-host.txt), and the real `ros2` CLI.
set -euo pipefail

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
VENV="$ROOT/.venv"
WS="$ROOT/ros2_ws"
PYTHON=${PYTHON:-python3}
say() { printf '[setup] %s\n' "$*" >&2; }

hash_files() { cat "$@" 2>/dev/null | sha256sum | cut -d' ' -f1; }

# A real ros2 is one that is not a launcher of ours: neither this venv's nor, with another
# checkout's venv activated, one that is our launcher script (its docstring says so).
real_ros2=""
while IFS= read -r candidate; do
    if [ "$(readlink -f "$candidate")" = "$(readlink -f "$VENV/bin/ros2" 2>/dev/null)" ]; then continue; fi
    if sed -n 1,5p "$candidate" 2>/dev/null | grep -q 'command for machines without ros2cli'; then continue; fi
    real_ros2="$candidate"; break
done < <(type -ap ros2 2>/dev/null || true)

if [ -n "$real_ros2" ]; then
    mode="ros-host"
    requirements="$ROOT/requirements-ros-host.txt"
    venv_flags="--system-site-packages"
    if [ "${ROS_DISTRO:-}" != "jazzy" ]; then
        say "warning: ros2 found at $real_ros2 but ROS_DISTRO='${ROS_DISTRO:-}' (expected jazzy)"
    fi
else
    mode="pypi"
    requirements="$ROOT/requirements.txt"
    venv_flags=""
fi

# ---- 1. virtual environment -------------------------------------------------------------------
py_version=$("$PYTHON" -c 'import sys; print("%d.%d" % sys.version_info[:2])')
stamp_value="$mode $py_version $(hash_files "$ROOT/requirements.txt" "$ROOT/requirements-common.txt" \
    "$ROOT/requirements-ros-host.txt" "$ROOT/constraints.txt")"
venv_stamp="$VENV/.cp-bootstrap-stamp"
if [ -f "$venv_stamp" ] && [ "$(cat "$venv_stamp")" = "$stamp_value" ] && [ -x "$VENV/bin/python" ]; then
    say "venv up to date ($mode, Python $py_version)"
else
    say "creating $VENV ($mode, Python $py_version); this takes about a minute"
    if [ -d "$VENV" ] && [ ! -f "$venv_stamp" ] && [ ! -x "$VENV/bin/python" ]; then
        say "error: $VENV exists but is not a venv made by this script; move it away" ; exit 1
    fi
    "$PYTHON" -m venv $venv_flags "$VENV"
    "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check \
        -r "$requirements" -c "$ROOT/constraints.txt"
    echo "$stamp_value" > "$venv_stamp"
fi

# ---- 2. the ros2 launcher ---------------------------------------------------------------------
if [ "$mode" = "pypi" ]; then
    install -m 0755 "$ROOT/scripts/ros2_launcher.py" "$VENV/bin/ros2"
    # Point the launcher's shebang at the venv interpreter so it runs without activation.
    sed -i "1s|.*|#!$VENV/bin/python|" "$VENV/bin/ros2"
else
    rm -f "$VENV/bin/ros2"
    say "using the installed ROS 2 CLI at $real_ros2"
fi

# ---- 3. colcon build --------------------------------------------------------------------------
# Rebuild when package metadata, configs, or the set of files changes (new modules, entry points).
build_stamp_value="$mode $py_version $(
    cd "$WS/src" && find . -type f \( -name package.xml -o -name setup.py -o -name setup.cfg \
        -o -path '*/resource/*' -o -path '*/config/*' \) -print0 | sort -z | xargs -0 cat | sha256sum | cut -d' ' -f1
) $(cd "$WS/src" && find . -type f -not -path '*/__pycache__/*' | sort | sha256sum | cut -d' ' -f1)"
build_stamp="$WS/install/.cp-build-stamp"
if [ -f "$build_stamp" ] && [ "$(cat "$build_stamp")" = "$build_stamp_value" ]; then
    say "workspace build up to date"
else
    say "colcon build of ros2_ws"
    (
        cd "$WS"
        # shellcheck disable=SC1091
        source "$VENV/bin/activate"
        colcon --log-base "$WS/log" build --symlink-install \
            --event-handlers console_cohesion- summary+ status- \
            --base-paths src --build-base build --install-base install >"$WS/log-build.txt" 2>&1 \
            || { cat "$WS/log-build.txt" >&2; say "error: colcon build failed"; exit 1; }
    )
    echo "$build_stamp_value" > "$build_stamp"
fi

# ---- 4. byte-compile the workspace's sources ------------------------------------------------
# --symlink-install leaves them uncompiled. Python writes __pycache__ at the first import unless
# it may not (PYTHONDONTWRITEBYTECODE set, a read-only checkout); then every process compiles
# the ~60 modules it imports again, ~0.15 s of each replay's start here. compileall rewrites
# only what changed since its last run, so this stays on every `make` (edits are live).
"$VENV/bin/python" -m compileall -q "$WS/src/cp_estimator/cp_estimator" "$WS/src/cp_msgs_py/cp_msgs_py" \
    "$WS/src/cp_sim/cp_sim" >/dev/null || say "warning: byte-compiling ros2_ws/src failed (the code still runs, slower to start)"
say "ready: source .venv/bin/activate && source ros2_ws/install/setup.bash"

#!/usr/bin/env bash
# Create (or reuse) .venv in the repository from the pinned requirements.
# Usage: bash scripts/bootstrap.sh [core]
#   (no argument) requirements.txt: the core, ROS 2, the tests and lint (scripts/run-tests)
#   core          requirements-core.txt alone: what scripts/main needs (half the install)
# Each set is installed once: a stamp in .venv holds the hash of the files it came from.
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$repo/.venv"
set_name="${1:-full}"
case "$set_name" in
  full) requirements="$repo/requirements.txt" ;;
  core) requirements="$repo/requirements-core.txt" ;;
  *) echo "bootstrap: unknown set '$set_name' (full or core)" >&2; exit 2 ;;
esac
core_hash="$(sha256sum "$repo/requirements-core.txt" | cut -d' ' -f1)"
full_hash="$(cat "$repo/requirements.txt" "$repo/requirements-core.txt" | sha256sum | cut -d' ' -f1)"
full_stamp="$venv/.requirements.sha256"
core_stamp="$venv/.requirements-core.sha256"
installed() {  # the requested set is there: the full one covers the core
  [ "$(cat "$full_stamp" 2>/dev/null)" = "$full_hash" ] && return 0
  [ "$set_name" = core ] && [ "$(cat "$core_stamp" 2>/dev/null)" = "$core_hash" ]
}
if [ ! -x "$venv/bin/python" ]; then
  # Without its own pip first, which the system's pip then installs (2 s): the venv module's
  # ensurepip byte-compiles its copy of pip, 8 s here. Where that fails, the plain way.
  if ! { python3 -m venv --without-pip "$venv" &&
         python3 -m pip --python "$venv/bin/python" install -q --no-compile pip; }; then
    rm -rf "$venv"
    python3 -m venv "$venv"
  fi
fi
if ! installed; then
  echo "bootstrap: installing the pinned $set_name requirements into $venv (first run takes a minute or more)"
  # --no-compile: byte-compiling every installed file took longer than the install itself
  "$venv/bin/python" -m pip install -q --no-compile --upgrade pip
  "$venv/bin/python" -m pip install -q --no-compile -r "$requirements"
  # ... but where PYTHONDONTWRITEBYTECODE is set (it is on the machines here) nothing is ever
  # cached and every process compiles torch's modules again (about 6 s a training process).
  # So compile, once, what the package's processes import: the world, the trainers (torch's
  # first optimizer pulls in its compiler front end) and, in the full set, ROS and the test
  # tools.
  imports='import hrl_agent.learn.trainers as t; t.warm_up(); import kitchen_sim, gymnasium'
  if [ "$set_name" = full ]; then
    imports="$imports; import rclpy, std_msgs.msg, geometry_msgs.msg, std_srvs.srv, pytest, colcon_core.command"
  fi
  (cd "$repo" && env -u PYTHONDONTWRITEBYTECODE PYTHONPATH="$repo" "$venv/bin/python" -c "$imports")
  if [ "$set_name" = full ]; then
    echo "$full_hash" > "$full_stamp"
  fi
  echo "$core_hash" > "$core_stamp"
fi

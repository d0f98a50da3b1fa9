#!/usr/bin/env bash
# Create (or reuse) .venv in the repository from the pinned requirements.
# Usage: source scripts/bootstrap.sh   (or run it; later scripts call it themselves)
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$repo/.venv"
stamp="$venv/.requirements.sha256"
want="$(sha256sum "$repo/requirements.txt" | cut -d' ' -f1)"
if [ ! -x "$venv/bin/python" ]; then
  # Without its own pip first, which the system's pip then installs (2 s): the venv module's
  # ensurepip byte-compiles its copy of pip, 8 s here. Where that fails, the plain way.
  if ! { python3 -m venv --without-pip "$venv" &&
         python3 -m pip --python "$venv/bin/python" install -q --no-compile pip; }; then
    rm -rf "$venv"
    python3 -m venv "$venv"
  fi
fi
if [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
  echo "bootstrap: installing pinned requirements into $venv (first run takes a few minutes)"
  # --no-compile: byte-compiling every installed file took longer than the install itself
  "$venv/bin/python" -m pip install -q --no-compile --upgrade pip
  "$venv/bin/python" -m pip install -q --no-compile -r "$repo/requirements.txt"
  # ... but where PYTHONDONTWRITEBYTECODE is set (it is on the machines here) nothing is ever
  # cached and every process compiles torch's modules again (about 6 s a training process).
  # So compile, once, what the package's processes import: the world, the trainers (torch's
  # first optimizer pulls in its compiler front end), ROS and the test tools.
  (cd "$repo" && env -u PYTHONDONTWRITEBYTECODE PYTHONPATH="$repo" "$venv/bin/python" -c \
    'import hrl_agent.learn.trainers as t; t.warm_up(); import kitchen_sim, gymnasium, rclpy, std_msgs.msg, geometry_msgs.msg, std_srvs.srv, pytest, colcon_core.command')
  echo "$want" > "$stamp"
fi

#!/usr/bin/env bash
# Create (or reuse) .venv in the repository from the pinned requirements.
# Usage: source scripts/bootstrap.sh   (or run it; later scripts call it themselves)
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$repo/.venv"
stamp="$venv/.requirements.sha256"
want="$(sha256sum "$repo/requirements.txt" | cut -d' ' -f1)"
if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv"
fi
if [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
  echo "bootstrap: installing pinned requirements into $venv (first run takes a few minutes)"
  # --no-compile: byte-compiling every installed file took longer than the install itself;
  # Python compiles the modules a run imports on first use
  "$venv/bin/python" -m pip install -q --no-compile --upgrade pip
  "$venv/bin/python" -m pip install -q --no-compile -r "$repo/requirements.txt"
  echo "$want" > "$stamp"
fi

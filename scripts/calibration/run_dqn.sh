#!/usr/bin/env bash
# Calibration of the reconstruction (shared/design/kitchen.md, "Calibration"): the thesis DQN
# (table B.2, config/hparams/thesis_dqn.yaml) on make_pancakes until 75 of the last 100
# training episodes succeed, or 2e6 steps. Resumable: run it again after a kill and it
# continues from the run folder's checkpoint (with the seed and layout saved there).
# Usage: scripts/calibration/run_dqn.sh [RUN_DIR [SEED [LAYOUT]]]
#   defaults: /work/runs/calibration/dqn_pancakes, seed 0, layout open_house (the calibrated
#   one; compact_kitchen for the default layout of the other sets)
set -euo pipefail
repo="$(cd "$(dirname "$0")/../.." && pwd)"
run_dir="${1:-/work/runs/calibration/dqn_pancakes}"
seed="${2:-0}"
layout="${3:-open_house}"
python="${PYTHON:-$repo/.venv/bin/python}"
cd "$repo"
if [ -f "$run_dir/config.yaml" ]; then
  exec "$python" -m hrl_agent.lab.train --resume --out "$run_dir" --max-steps 2e6 \
    --stop-at-threshold --eval-episodes 100 --progress off
fi
exec "$python" -m hrl_agent.lab.train --agent dqn --hparams thesis_dqn --tasks make_pancakes \
  --seed "$seed" --layout "$layout" --torch-threads 1 --out "$run_dir" --max-steps 2e6 \
  --stop-at-threshold --eval-episodes 100 --progress off

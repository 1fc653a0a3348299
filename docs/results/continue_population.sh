#!/usr/bin/env bash
# Issue 13's population study, continued from its committed exports by `continue_sweep` (as
# continue_studies.sh does for issue 12): gcg at P = 2, 4, 8, then centralized and independent at P = 4, then
# P = 16 at 90 M env steps. Training runs in the study's checkout (commit bea188b), which does not write
# roles.json: before exporting a finished run again with its roles, run
#   python -m torchrl_decimsap.training.roles <run_dir> --episodes 30
#
#   bash docs/results/continue_population.sh <study's checkout> <sweep root> [--dry-run]
set -euo pipefail
code=${1:?the study checkout (git worktree at commit bea188b)}
root=${2:?a folder for the sweep directories}
dry=${3:-}
py=${PYTHON:-python}
sweep() {  # sweep <sweep directory name> <overrides...>
  local name=$1; shift
  echo "== $name: $*"
  "$py" -m torchrl_decimsap.continue_sweep --exports docs/results/population/ --code "$code" --export $dry \
    experiment=population "$@" "hydra.sweep.dir=$root/$name" progress=false
}
sweep population
sweep population_baselines coordinator=centralized,independent population=4
sweep population_p16 population=16 total_frames=90000000

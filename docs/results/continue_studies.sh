#!/usr/bin/env bash
# Issue 12's studies in the issue's order (a, a', b, c, d, e, e'), each continued from its committed exports by
# `continue_sweep`: finished runs are skipped, archived ones resumed, the rest started, every run exported as it
# ends. Run it from the main checkout; training runs in the studies' checkout (commit 4aba32e). Stops at the
# first study that fails. Interrupted, the same command continues where it stopped. Started twice (two cores),
# the two chains share the jobs: each job is locked while it runs, and a job the other chain holds is passed over.
#
#   [GRU_CODE=<checkout of 1fd9687>] [LOCAL_CODE=<checkout of 55afce6>] \
#     bash docs/results/continue_studies.sh <studies' checkout> <sweep root> [--dry-run]
#   e.g. git worktree add ../decimsap_study 4aba32e && git worktree add ../decimsap_study_gru 1fd9687 &&
#        git worktree add ../decimsap_study_local 55afce6
#        GRU_CODE=../decimsap_study_gru LOCAL_CODE=../decimsap_study_local \
#          bash docs/results/continue_studies.sh ../decimsap_study /scratch/studies
#
# The recurrent study trains in GRU_CODE, a checkout of 1fd9687: 4aba32e with the GRU resume fix only (at 4aba32e
# a GRU run cannot be resumed); the chain stops before it when GRU_CODE is not set.
# The CTDE variant mappo_local trains in LOCAL_CODE, a checkout of 55afce6, whose mappo_local critic no longer
# reads the agent's own action (at 4aba32e it did, and learned nothing: RESULTS.md, study e'); its jobs are left
# out of both_goals_ctde (whose two finished ones stay there as the record of the old critic) and run as
# both_goals_ctde_local. Otherwise its training is that of 4aba32e (checked: IPPO seed 1 equal in every training
# value over its first 30 iterations, 491,520 env steps).
#
# Regenerate a study's report after its runs: python -m torchrl_decimsap.analysis.report docs/results/<study>/
#   --out docs/results/<study>.md   (and commit the exports at once: run directories do not survive a move).
set -euo pipefail
code=${1:?the studies checkout (git worktree at commit 4aba32e)}
root=${2:?a folder for the sweep directories}
dry=${3:-}
py=${PYTHON:-python}
study() {  # study <export folder name> <overrides...>   (trained in $code, or in $study_code when set)
  local name=$1; shift
  mkdir -p "docs/results/$name"
  echo "== $name: $*"
  "$py" -m torchrl_decimsap.continue_sweep --exports "docs/results/$name/" --code "${study_code:-$code}" --export $dry \
    ${study_opts:-} "$@" "hydra.sweep.dir=$root/$name" progress=false
}
study main_6landmarks experiment=main_6landmarks                                   # a
study main_6landmarks_b8 experiment=main_6landmarks coordinator=gcg beta=8         # a'
study cooperative_only experiment=cooperative_only                                 # b
study beta experiment=beta                                                         # c
study messages experiment=messages                                                 # d
# e: gcg left out of the sweep. Training is deterministic given seed and settings, and study e's gcg jobs (beta 2,
# 3 landmarks, 18 M, seeds 0-2) are study c's beta-2 runs; the report reads those from docs/results/beta/:
#   report docs/results/main_3landmarks/ docs/results/beta/ --where beta=2
study main_3landmarks experiment=main_3landmarks "hydra.sweeper.params.coordinator='independent,aligned,centralized'"
study_opts="--leave-out algorithm=mappo_local" study both_goals_ctde experiment=both_goals_ctde     # e'
study_code=${LOCAL_CODE:?set LOCAL_CODE to a checkout of commit 55afce6 (mappo_local without the own action)} \
  study both_goals_ctde_local experiment=both_goals_ctde "hydra.sweeper.params.algorithm=mappo_local"
study_code=${GRU_CODE:?set GRU_CODE to a checkout of commit 1fd9687 (the GRU resume fix) for the recurrent study} \
  study recurrent experiment=recurrent
study learning_progress experiment=learning_progress

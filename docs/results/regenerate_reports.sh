#!/usr/bin/env bash
# Regenerate every report of docs/results/ that is made from committed exports (issue 12's studies, their
# side-by-side reports, the population study), with the commands docs/RESULTS.md names, from the repository root:
#   bash docs/results/regenerate_reports.sh [python]     (default: .venv/bin/python)
# Each report's figures folder is removed first, so that no figure of an earlier report version stays behind.
# The archived short-budget reports (docs/RESULTS.md, "Archive") were made from run directories that are not
# committed (multirun/...) and are left as they are. One thread, low priority: safe beside running studies.
set -euo pipefail
py=${1:-.venv/bin/python}
export OMP_NUM_THREADS=1
report() {  # report <name> <report arguments...>
  local name=$1; shift
  rm -rf "docs/results/${name}_figures"
  nice "$py" -m torchrl_decimsap.analysis.report "$@" --out "docs/results/$name.md"
}
report main_6landmarks docs/results/main_6landmarks/
report main_6landmarks_b8 docs/results/main_6landmarks_b8/
report gcg_beta2_vs_beta8_6landmarks docs/results/main_6landmarks/ docs/results/main_6landmarks_b8/ \
  --where coordinator=gcg --matrix-seeds 0
report gcg_beta8_T1over30_vs_T1over120_seed0 docs/results/main_6landmarks_b8/ docs/results/beta8_T120/ \
  --where seed=0 --matrix-seeds 0
report cooperative_only docs/results/cooperative_only/
report beta docs/results/beta/
report messages docs/results/messages/
report main_3landmarks docs/results/main_3landmarks/ docs/results/beta/ --where beta=2
report both_goals_ctde docs/results/both_goals_ctde/
report both_goals_ctde_local docs/results/both_goals_ctde_local/
for study in recurrent learning_progress; do  # once their runs are exported
  if compgen -G "docs/results/$study/*.run.json.gz" > /dev/null; then report "$study" "docs/results/$study/"; fi
done
if compgen -G "docs/results/recurrent/*.run.json.gz" > /dev/null; then  # GRU beside the feedforward runs of 15 M
  report recurrent_vs_feedforward docs/results/recurrent/ docs/results/both_goals_ctde/ --where algorithm=ippo
fi
if compgen -G "docs/results/learning_progress/*.run.json.gz" > /dev/null; then  # LP beside uniform, 15 M, IPPO
  report learning_progress_vs_uniform docs/results/learning_progress/ docs/results/both_goals_ctde/ \
    --where algorithm=ippo coordinator=independent
fi
report learning_progress_share docs/results/learning_progress_share/   # the probe that logs the goals' shares
report population docs/results/population/ --where total_frames=30000000
report vmas_targets docs/results/vmas_targets/   # a second world (issue 34): the paper's goals on VMAS
nice "$py" -m torchrl_decimsap.analysis.compare_studies docs/results/main_6landmarks/ docs/results/main_3landmarks/ \
  --also-second docs/results/beta/ --where beta=2 --out docs/results/main_6_vs_3_landmarks.md

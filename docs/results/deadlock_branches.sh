#!/usr/bin/env bash
# Claim 6, the paper's deadlock at M = 21 (messages = goals), tested on a finished M = 21 run: four branches of
# its last checkpoint, +4 M env steps each, at M = 21 and at M = 30 (branch.py adds 9 messages as cells never
# played), with and without first handing every goal to both agents for 3 M (coordinator=centralized, the gcg
# matrices set aside, as handed_intervention.sh; then the run's own matrices back). The source is only read.
# RESULTS.md, "Study d", gives what it showed; exports in docs/results/branches_messages_deadlock/.
#
#   bash docs/results/deadlock_branches.sh <finished M = 21 run dir> <out dir> <the run's sweep overrides>
#   e.g. bash docs/results/deadlock_branches.sh /scratch/messages/0_gcg_s0 /scratch/deadlock experiment=messages seed=0
set -euo pipefail
src=$(realpath "$1"); out=$(realpath -m "$2"); shift 2
py=${PYTHON:-python}
[ -e "$out" ] && { echo "error: $out exists; pick another out dir" >&2; exit 1; }
end=$(grep "^total_frames:" "$src/config.yaml" | awk '{print $2}')
"$py" -m torchrl_decimsap.branch "$src" "$out/m21_s0_M21" total_frames=$((end + 4000000)) progress=false
"$py" -m torchrl_decimsap.branch "$src" "$out/m21_s0_M30" coordinator.messages=30 total_frames=$((end + 4000000)) progress=false
mkdir -p "$out/handed/phase1"
cp -r "$src"/{checkpoint.pt,config.yaml,metrics.jsonl,provenance.json,snapshots.pt} "$out/handed/phase1/"
"$py" - "$out/handed/phase1" <<'PY'
import sys, torch, yaml
d = sys.argv[1]
cfg = yaml.safe_load(open(d + "/config.yaml")); cfg["coordinator"] = {"strategy": "centralized"}
yaml.safe_dump(cfg, open(d + "/config.yaml", "w"), sort_keys=False)
state = torch.load(d + "/checkpoint.pt", weights_only=False); state["coordinator"].pop("strategy.matrices")
torch.save(state, d + "/checkpoint.pt")
PY
"$py" -m torchrl_decimsap.train "$@" coordinator=centralized total_frames=$((end + 3000000)) \
  run_dir="$out/handed/phase1" resume=true progress=false > "$out/handed/phase1.log" 2>&1
prep=$out/handed/phase2_start  # phase 1's checkpoint with the run's own config and matrices
mkdir -p "$prep"
cp -r "$out/handed/phase1"/{checkpoint.pt,metrics.jsonl,provenance.json,snapshots.pt} "$prep/"
cp "$src/config.yaml" "$prep/"
"$py" - "$prep" "$src" <<'PY'
import sys, torch
path = sys.argv[1] + "/checkpoint.pt"; state = torch.load(path, weights_only=False)
state["coordinator"]["strategy.matrices"] = torch.load(sys.argv[2] + "/checkpoint.pt", weights_only=False)["coordinator"]["strategy.matrices"]
torch.save(state, path)
PY
"$py" -m torchrl_decimsap.branch "$prep" "$out/handed/phase2_M21" total_frames=$((end + 7000000)) progress=false
"$py" -m torchrl_decimsap.branch "$prep" "$out/handed/phase2_M30" coordinator.messages=30 total_frames=$((end + 7000000)) progress=false
for d in m21_s0_M21 m21_s0_M30 handed/phase2_M21 handed/phase2_M30; do
  "$py" -m torchrl_decimsap.analysis.misreadings "$out/$d" | head -1
done

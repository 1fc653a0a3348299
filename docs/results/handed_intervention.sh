#!/usr/bin/env bash
# Issue 12 item 4, the deadlock intervention: a finished gcg run's checkpoint continued with every goal handed to
# both agents (coordinator=centralized, the gcg matrices set aside), then with the game again from the run's own
# matrices. The run directory is copied, never changed. RESULTS.md, "Issue 12, item 4", gives what it showed.
#
#   bash docs/results/handed_intervention.sh <studies' checkout> <gcg run dir> <out dir> <+phase 1> <+phase 2> \
#       <the run's own overrides, without coordinator>
#   e.g. bash docs/results/handed_intervention.sh ../decimsap_study /scratch/main_6landmarks/15_gcg_s3 \
#            /scratch/handed 3000000 4000000 experiment=main_6landmarks seed=3
set -euo pipefail
code=$1; src=$(realpath "$2"); out=$(realpath -m "$3"); more1=$4; more2=$5; shift 5
py=${PYTHON:-$(command -v python)}; py=$(cd "$(dirname "$py")" && pwd)/$(basename "$py")  # absolute, venv kept
[ -d "$out/phase1" ] || [ -d "$out/phase2" ] && { echo "error: $out/phase1 or phase2 exists; pick another out dir" >&2; exit 1; }
grep -q "^  strategy: gcg$" "$src/config.yaml" || { echo "error: $src is not a gcg run" >&2; exit 1; }
start=$(grep "^total_frames:" "$src/config.yaml" | awk '{print $2}')
swap() {  # swap <run dir> drop|<checkpoint>: set the gcg matrices aside, or put those of <checkpoint> back
  "$py" -c "
import sys, torch
path = sys.argv[1] + '/checkpoint.pt'; state = torch.load(path, weights_only=False)
if sys.argv[2] == 'drop':
    state['coordinator'].pop('strategy.matrices')
else:
    state['coordinator']['strategy.matrices'] = torch.load(sys.argv[2], weights_only=False)['coordinator']['strategy.matrices']
torch.save(state, path)" "$1" "$2"
}
mkdir -p "$out/phase1"
cp -r "$src"/{checkpoint.pt,config.yaml,metrics.jsonl,provenance.json,snapshots.pt} "$out/phase1/"
# the stored config as `coordinator=centralized` composes it (centralized has no parameters)
"$py" - "$out/phase1/config.yaml" <<'PY'
import sys, yaml
path = sys.argv[1]; cfg = yaml.safe_load(open(path)); cfg["coordinator"] = {"strategy": "centralized"}
yaml.safe_dump(cfg, open(path, "w"), sort_keys=False)
PY
swap "$out/phase1" drop
cd "$code"
"$py" -m torchrl_decimsap.train "$@" coordinator=centralized total_frames=$((start + more1)) \
  run_dir="$out/phase1" resume=true progress=false > "$out/phase1.log" 2>&1
mkdir -p "$out/phase2"
cp -r "$out/phase1"/{checkpoint.pt,metrics.jsonl,provenance.json,snapshots.pt} "$out/phase2/"
cp "$src/config.yaml" "$out/phase2/"
swap "$out/phase2" "$src/checkpoint.pt"
"$py" -m torchrl_decimsap.train "$@" coordinator=gcg total_frames=$((start + more1 + more2)) \
  run_dir="$out/phase2" resume=true progress=false > "$out/phase2.log" 2>&1
echo "phase 1: $out/phase1, phase 2: $out/phase2"
echo "python -m torchrl_decimsap.analysis.misreadings $out/phase2"

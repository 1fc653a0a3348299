#!/usr/bin/env bash
# Issue 12 item 4, the policies' learning rate: a finished run's checkpoint continued with another algorithm.lr
# (set in the copied config.yaml and in the optimizer's saved state, which a resume restores), optionally with
# every random stream replaced (k > 0) so that branches of one checkpoint are replicates. The run is copied, never
# changed. RESULTS.md, "Issue 12, item 4", gives what it showed.
#
#   bash docs/results/lr_branch.sh <studies' checkout> <run dir> <out dir> <lr> <k> <total_frames> <run's overrides>
#   e.g. bash docs/results/lr_branch.sh ../decimsap_study /scratch/main_6landmarks/15_gcg_s3 /scratch/lr_0.003_k1 \
#            0.003 1 46600000 experiment=main_6landmarks seed=3 coordinator=gcg
set -euo pipefail
code=$1; src=$(realpath "$2"); out=$(realpath -m "$3"); lr=$4; k=$5; total=$6; shift 6
py=${PYTHON:-$(command -v python)}; py=$(cd "$(dirname "$py")" && pwd)/$(basename "$py")  # absolute, venv kept
[ -e "$out" ] && { echo "error: $out exists; pick another out dir" >&2; exit 1; }
mkdir -p "$out"
cp -r "$src"/{checkpoint.pt,config.yaml,metrics.jsonl,provenance.json,snapshots.pt} "$out/"
cd "$code"
"$py" - "$out" "$lr" "$k" <<'PY'
import sys, torch, yaml
from torchrl_decimsap.training.collection import _from_bytes, _to_bytes
out, lr, k = sys.argv[1], float(sys.argv[2]), int(sys.argv[3])
cfg = yaml.safe_load(open(f"{out}/config.yaml")); cfg["algorithm"]["lr"] = lr
yaml.safe_dump(cfg, open(f"{out}/config.yaml", "w"), sort_keys=False)
state = torch.load(f"{out}/checkpoint.pt", weights_only=False)
for group in state["optimizer"]["param_groups"]:
    group["lr"] = lr
count = 0
def fresh(x):  # every generator state (trainer, env, PPO, goals, coordinator, collection workers) reseeded
    global count
    if isinstance(x, dict):
        return {key: fresh(v) for key, v in x.items()}
    if isinstance(x, list):
        return [fresh(v) for v in x]
    if isinstance(x, bytes):
        return _to_bytes(fresh(_from_bytes(x)))
    if isinstance(x, torch.Tensor) and x.dtype == torch.uint8 and x.numel() == 5056:
        count += 1
        return torch.Generator().manual_seed(1_000_003 * k + count).get_state()
    return x
if k > 0:
    state["rng"] = fresh(state["rng"])
    state["coordinator"]["_extra_state"] = fresh(state["coordinator"]["_extra_state"])
torch.save(state, f"{out}/checkpoint.pt")
print(f"{out}: lr {lr}, {count} random streams replaced")
PY
"$py" -m torchrl_decimsap.train "$@" algorithm.lr=$lr total_frames=$total run_dir="$out" resume=true progress=false \
  > "$out.log" 2>&1
echo "python -m torchrl_decimsap.analysis.misreadings $out"

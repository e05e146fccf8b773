# GPU call (multi-GPU kind): PPO update throughput on 1, 2, 4, 8 GPUs at a fixed env count per GPU
# (weak scaling), the scaling efficiency, optionally a timed training run on all GPUs
# (docs/performance.md, "Multi-device training"). Not run yet: written while only single-GPU kinds
# were lent.
# Usage on the device, from the repo root, carry [".whl", ".data"] (make gpu-wheels; a baked
# dataset in .data/paper):
#   bash docs/gpu-scripts/multigpu.sh                       # counts 1 2 4 8 (those the host has)
#   COUNTS="1 2" bash docs/gpu-scripts/multigpu.sh          # split over calls: one compile per count
#   PER=4096 UPDATES=5 PRESET=paper-explicit T=280 bash docs/gpu-scripts/multigpu.sh
#   TRAIN_MIN=8 COUNTS= bash docs/gpu-scripts/multigpu.sh   # only train on all GPUs for 8 minutes
# Writes $OUT/multigpu-<N>.json per count, $OUT/multigpu-scaling.json (all rows, with speedup and
# efficiency = steps/s(N) / (N x steps/s(1))), and with TRAIN_MIN $OUT/train-metrics.jsonl.
. docs/gpu-scripts/device-env.sh
GPUS=$(nvidia-smi --query-gpu=index --format=csv,noheader | wc -l)
PRESET=${PRESET:-paper-explicit} PER=${PER:-4096} UPDATES=${UPDATES:-5}
COUNTS=${COUNTS-1 2 4 8}
for n in $COUNTS; do
  [ "$n" -le "$GPUS" ] || { echo "skip $n devices: the host has $GPUS GPUs"; continue; }
  # one process per count: each compiles its own program and starts with the whole GPU memory
  timeout ${T:-280} python3 -m fcg.train.bench --preset $PRESET --devices $n --per-device-envs $PER \
    --updates $UPDATES --set dataset.root=$R/.data/paper --out $OUT/multigpu-$n.json 2>&1 |
    grep -v -i warp | tail -4
done
python3 - <<'EOF'
import glob, json, os
from fcg.train.bench import scaling
out = os.environ["OUT"]
rows = [r for f in sorted(glob.glob(f"{out}/multigpu-[0-9]*.json")) for r in json.load(open(f))["rows"]]
rows = scaling(sorted(rows, key=lambda r: r["devices"]))
for r in rows:
    print(f"{r['devices']} GPUs: {r['num_envs']} envs, {r['steps_per_s']:,.0f} env steps/s, "
          f"first update {r['first_update_s']} s, efficiency {r.get('efficiency', float('nan')):.2f}")
if rows:
    json.dump({"rows": rows}, open(f"{out}/multigpu-scaling.json", "w"), indent=2)
EOF
if [ -n "${TRAIN_MIN:-}" ]; then
  # time to success on all GPUs: ppo.num_envs = PER x GPUs; the metrics come back for docs/performance.md
  python3 -m fcg train --preset $PRESET --name multigpu --root /tmp/runs --time-limit $TRAIN_MIN \
    --devices $GPUS --set ppo.num_envs=$((PER * GPUS)) --set dataset.root=$R/.data/paper \
    --set logging.tensorboard=false 2>&1 | grep -v -i warp | tail -15
  cp /tmp/runs/*multigpu*/metrics.jsonl $OUT/train-metrics.jsonl
fi

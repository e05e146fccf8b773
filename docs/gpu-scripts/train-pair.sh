# GPU call: two train.sh runs at once on one GPU, so that two configs (an A/B, two seeds) share
# one call: one machine start, one carry, the same conditions for both. It does not add
# throughput: the GPU time-slices the two processes (session 21, GPU runs 8 and 9: each ran at
# 48.5 % of its speed alone, 0.97x of the two one after the other; docs/performance.md), and the
# fresh compiles run side by side (first update 101.7 s against ~80 s alone). Each process takes
# MEM_FRACTION (default 0.45) of the GPU memory.
# Usage on the device, from the repo root, carry [".whl", ".gpu-data", ".gpu-runs"]:
#   bash docs/gpu-scripts/train-pair.sh "SPEC_1" "SPEC_2"
# SPEC: train.sh's words, [VAR=value ...] PRESET NAME MINUTES [--set ...] (single quotes inside).
# Run N writes into $OUT/runN/ (train.log, NAME.tgz, stage-*.npz); its console goes to stdout with
# "[N] " before each line. The compiled cache (.gpu-runs/jax-cache.tgz) is shared by both and comes
# back once, as $OUT/jax-cache.tgz: 7 files of the device's 8.
. docs/gpu-scripts/device-env.sh
mkdir -p /tmp/fcgh && cache_unpack && data_link
export XLA_PYTHON_CLIENT_MEM_FRACTION=${MEM_FRACTION:-0.45}
i=0
for spec in "$@"; do
  i=$((i + 1))
  mkdir -p $OUT/run$i
  (
    cd $R || exit 1
    eval "set -- $spec"
    vars=()
    while [[ "${1:-}" =~ ^[A-Z_][A-Z0-9_]*= ]]; do vars+=("$1"); shift; done
    env "${vars[@]}" WORK=/tmp/pair$i OUT=$OUT/run$i CACHE=0 LOOSE=0 bash docs/gpu-scripts/train.sh "$@"
  ) 2>&1 | sed -u "s/^/[$i] /" &
done
wait
cache_pack $OUT/run*/train.log
ls -la $OUT $OUT/run*; true

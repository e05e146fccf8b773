# GPU call: train (or resume) one run for MINUTES, then evaluate it if EVAL=1 (docs/results.md).
# Usage on the device, from the repo root, carry [".whl", ".data", ".gpu-runs"]:
#   bash docs/gpu-scripts/train.sh PRESET NAME MINUTES [--set k=v ...]
# The run folder lives in .gpu-runs/<NAME> (carried in, copied to $OUT/runs on the way out, so the
# next call can carry it again); the XLA cache goes to $OUT/jax-cache (carry it back to skip compiling).
python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --target /tmp/site .whl/*.whl &&
  python3 -m pip install -q --upgrade --no-index --no-deps --no-build-isolation --target /tmp/site . || exit 1
export PYTHONPATH=/tmp/site PYTHONUNBUFFERED=1 FCG_HOME=/tmp/fcgh COLUMNS=160
PRESET=$1 NAME=$2 MINUTES=$3; shift 3
R=$PWD; mkdir -p /tmp/runs /tmp/fcgh; cp -r $R/.gpu-runs/. /tmp/runs/ 2>/dev/null
[ -d $R/.gpu-runs/jax-cache ] && mv /tmp/runs/jax-cache /tmp/fcgh/jax-cache
cd /tmp; nvidia-smi --query-gpu=name,memory.total --format=csv,noheader
if [ -d /tmp/runs/$NAME ] || ls -d /tmp/runs/*-$NAME >/dev/null 2>&1; then
  python3 -m fcg train --resume $NAME --root /tmp/runs --time-limit $MINUTES 2>&1 | grep -v -i warp | tail -40
else
  python3 -m fcg train --preset $PRESET --name $NAME --root /tmp/runs --time-limit $MINUTES \
    --set dataset.root=$R/.data/paper --set logging.checkpoint_every_min=2 --set logging.keep_checkpoints=1 "$@" \
    2>&1 | grep -v -i warp | tail -40
fi
if [ "${EVAL:-0}" = 1 ]; then python3 -m fcg eval $NAME --root /tmp/runs 2>&1 | grep -v -i warp | tail -30; fi
mkdir -p $OUT/runs && cp -r /tmp/runs/. $OUT/runs/ && du -sh /tmp/fcgh/jax-cache $OUT/runs
[ $(du -sm /tmp/fcgh/jax-cache | cut -f1) -le 20 ] && cp -r /tmp/fcgh/jax-cache $OUT/runs/jax-cache

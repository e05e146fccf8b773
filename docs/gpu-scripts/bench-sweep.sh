# GPU call: env throughput, contact caps off vs. on at 8,192 envs (same call), a cached re-run, and
# the env-count sweep with caps (docs/performance.md). Run from the repo root on the device with
# carry [".whl", ".data"] (make gpu-wheels; a baked dataset in .data/paper). Writes bench-*.json to $OUT.
python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --target /tmp/site .whl/*.whl &&
  python3 -m pip install -q --upgrade --no-index --no-deps --no-build-isolation --target /tmp/site . || exit 1
export PYTHONPATH=/tmp/site PYTHONUNBUFFERED=1 FCG_HOME=/tmp/fcgh COLUMNS=160
R=$PWD; cd /tmp; nvidia-smi --query-gpu=name,memory.total --format=csv,noheader
CAP="--set env.max_geom_pairs=12 --set env.max_contact_points=48"
b() { tag=$1; shift; echo "== $tag"; timeout ${T:-150} python3 -m fcg bench env --dataset $R/.data/paper --steps 30 \
  --out $OUT/bench-$tag.json "$@" 2>&1 | grep -v -i warp | grep -E -v "━|^\s*$" | tail -16 ; }
b cap-8k --envs 8192 $CAP
T=60 b cap-8k-cached --envs 8192 $CAP
b base-8k --envs 8192
b cap-1k --envs 1024 $CAP
b cap-16k --envs 16384 $CAP
T=100 b cap8-32-8k --envs 8192 --set env.max_geom_pairs=8 --set env.max_contact_points=32

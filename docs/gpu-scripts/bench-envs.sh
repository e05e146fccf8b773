# GPU call: env throughput with contact caps 12/48 at 16,384 and 4,096 envs (the rows bench-sweep.sh
# had no time for; docs/performance.md). Carry [".whl", ".data"]. Writes bench-*.json to $OUT.
python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --target /tmp/site .whl/*.whl 2>/dev/null &&
  python3 -m pip install -q --upgrade --no-index --no-deps --no-build-isolation --target /tmp/site . || exit 1
export PYTHONPATH=/tmp/site PYTHONUNBUFFERED=1 FCG_HOME=/tmp/fcgh COLUMNS=160
R=$PWD; cd /tmp; nvidia-smi --query-gpu=name,memory.total --format=csv,noheader
CAP="--set env.max_geom_pairs=12 --set env.max_contact_points=48"
b() { tag=$1; shift; echo "== $tag"; timeout ${T:-150} python3 -m fcg bench env --dataset $R/.data/paper --steps 30 \
  --out $OUT/bench-$tag.json "$@" 2>&1 | grep -E "compile|steps_per_s|memory|nan|device  " ; }
b cap-16k --envs 16384 $CAP ${EXTRA:-}
[ -z "${ONLY16:-}" ] && T=115 b cap-4k --envs 4096 $CAP ${EXTRA:-}

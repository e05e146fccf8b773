# GPU call: env throughput with contact caps 12/48: closed-form UR5e IK on vs. off at 8,192 envs
# (side by side, the baseline for this card), then 16,384 and 4,096 envs (docs/performance.md).
# Carry [".whl", ".data"] (make gpu-wheels; a baked dataset in .data/paper). Writes bench-*.json to $OUT.
python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --target /tmp/site .whl/*.whl 2>/dev/null &&
  python3 -m pip install -q --upgrade --no-index --no-deps --no-build-isolation --target /tmp/site . || exit 1
export PYTHONPATH=/tmp/site PYTHONUNBUFFERED=1 FCG_HOME=/tmp/fcgh COLUMNS=160
R=$PWD; cd /tmp; nvidia-smi --query-gpu=name,memory.total --format=csv,noheader
CAP="--set env.max_geom_pairs=12 --set env.max_contact_points=48"
b() { tag=$1; shift; echo "== $tag"; timeout ${T:-140} python3 -m fcg bench env --dataset $R/.data/paper --steps 30 \
  --out $OUT/bench-$tag.json "$@" 2>&1 | grep -v -i warp | grep -E -v "━|^\s*$" | tail -14 ; }
b ik-8k --envs 8192 $CAP
b genik-8k --envs 8192 $CAP --set robot.closed_form_ik=false
b ik-16k --envs 16384 $CAP
T=${T4:-120} b ik-4k --envs 4096 $CAP

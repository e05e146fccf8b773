# GPU call: the env step before and after a change, side by side on one card (docs/performance.md).
# Carry [".whl", ".data", ".ab"], where .ab/old is the older tree:
#   rm -rf .ab && mkdir -p .ab/old && git archive REV | tar -x -C .ab/old --exclude=runs --exclude=docs --exclude=tests
# Rows: the old tree at 8,192 envs, this tree at 8,192 envs (both caps 12/48), then this tree with
# the point cap at 32 and the step's parts timed (--breakdown). Writes bench-*.json to $OUT.
. docs/gpu-scripts/device-env.sh
python3 -m pip install -q --upgrade --no-index --no-deps --no-build-isolation --target /tmp/site-old "$R/.ab/old" || exit 1
CAP="--set env.max_geom_pairs=12 --set env.max_contact_points=48"
PYTHONPATH=/tmp/site-old:/tmp/site T=${T_OLD:-150} bench_env old-8k --envs 8192 $CAP
T=${T_NEW:-150} bench_env new-8k --envs 8192 $CAP
T=${T_PARTS:-250} TAIL=30 bench_env new-8k-32-parts --envs 8192 --set env.max_geom_pairs=12 \
  --set env.max_contact_points=32 --breakdown

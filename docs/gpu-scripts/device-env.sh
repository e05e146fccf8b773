# Sourced by every GPU call script here (`. docs/gpu-scripts/device-env.sh`, run from the repo root
# on the device with `.whl` carried, and `.whl-eval` for `fcg eval`; `make gpu-wheels`): installs the carried wheels and this
# checkout into /tmp/site (the device has no network), sets the environment, keeps the repo root in
# $R, moves to /tmp (nothing written into the tree) and prints the GPUs.
# `bench_env TAG ARGS...`: one `fcg bench env` row over $R/.data/paper into $OUT/bench-TAG.json,
# under `timeout ${T:-150}`, printing the last ${TAIL:-16} lines of its table.
python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --target /tmp/site .whl/*.whl \
  $(ls .whl-eval/*.whl 2>/dev/null) &&
  python3 -m pip install -q --upgrade --no-index --no-deps --no-build-isolation --target /tmp/site . || exit 1
export PYTHONPATH=/tmp/site PYTHONUNBUFFERED=1 FCG_HOME=/tmp/fcgh COLUMNS=160
R=$PWD
cd /tmp || exit 1
nvidia-smi --query-gpu=index,name,memory.total --format=csv,noheader
bench_env() {
  local tag=$1
  shift
  echo "== $tag"
  timeout "${T:-150}" python3 -m fcg bench env --dataset "$R/.data/paper" --steps 30 \
    --out "$OUT/bench-$tag.json" "$@" 2>&1 | grep -v -i warp | grep -E -v "━|^\s*$" | tail -"${TAIL:-16}"
}

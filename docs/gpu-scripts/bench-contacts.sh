# GPU call: env throughput at 8,192 envs with and without MJX contact caps (docs/performance.md).
# Run from the repo root on the device with carry [".whl", ".data"] (make gpu-wheels; a baked dataset
# in .data/paper). Writes bench-*.json to $OUT.
. docs/gpu-scripts/device-env.sh
T=${T:-170} TAIL=22
bench_env base-8k --envs 8192
bench_env cap12-48-8k --envs 8192 --set env.max_geom_pairs=12 --set env.max_contact_points=48
T=90 bench_env cap12-48-8k-cached --envs 8192 --set env.max_geom_pairs=12 --set env.max_contact_points=48
bench_env cap8-32-8k --envs 8192 --set env.max_geom_pairs=8 --set env.max_contact_points=32

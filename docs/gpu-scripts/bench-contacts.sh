# GPU call: env throughput at 8,192 envs with and without MJX contact caps (docs/performance.md).
# Run from the repo root on the device with carry [".whl", ".data"] (make gpu-wheels; a baked dataset
# in .data/paper). Writes bench-*.json to $OUT.
. docs/gpu-scripts/device-env.sh
T=${T:-170} TAIL=22
bench_env base-8k --envs 8192
bench_env cap12-48-8k --envs 8192 --set env.max_geom_pairs=12 --set env.max_contact_points=48
T=90 bench_env cap12-48-8k-cached --envs 8192 --set env.max_geom_pairs=12 --set env.max_contact_points=48
# the point cap at 24 (fidelity: docs/performance.md "What the contact caps drop"; the 8/32 row of
# earlier versions is refused now: a pair cap below the hand's 10 capsules per hull drops touching ones)
bench_env cap12-24-8k --envs 8192 --set env.max_geom_pairs=12 --set env.max_contact_points=24

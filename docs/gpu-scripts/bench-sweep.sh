# GPU call: env throughput, contact caps off vs. on at 8,192 envs (same call), a cached re-run, and
# the env-count sweep with caps (docs/performance.md). Run from the repo root on the device with
# carry [".whl", ".data"] (make gpu-wheels; a baked dataset in .data/paper). Writes bench-*.json to $OUT.
. docs/gpu-scripts/device-env.sh
CAP="--set env.max_geom_pairs=12 --set env.max_contact_points=48"
bench_env cap-8k --envs 8192 $CAP
T=60 bench_env cap-8k-cached --envs 8192 $CAP
bench_env base-8k --envs 8192
bench_env cap-1k --envs 1024 $CAP
bench_env cap-16k --envs 16384 $CAP
# the point cap at 24 (fidelity: docs/performance.md "What the contact caps drop"; the 8/32 row of
# earlier versions is refused now: a pair cap below the hand's 10 capsules per hull drops touching ones)
T=100 bench_env cap12-24-8k --envs 8192 --set env.max_geom_pairs=12 --set env.max_contact_points=24

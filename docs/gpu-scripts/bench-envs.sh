# GPU call: env throughput with contact caps 12/48: closed-form UR5e IK on vs. off at 8,192 envs
# (side by side, the baseline for this card), then 16,384 and 4,096 envs (docs/performance.md).
# Carry [".whl", ".data"] (make gpu-wheels; a baked dataset in .data/paper). Writes bench-*.json to $OUT.
. docs/gpu-scripts/device-env.sh
T=${T:-140} TAIL=14
CAP="--set env.max_geom_pairs=12 --set env.max_contact_points=48"
bench_env ik-8k --envs 8192 $CAP
bench_env genik-8k --envs 8192 $CAP --set robot.closed_form_ik=false
bench_env ik-16k --envs 16384 $CAP
T=${T4:-120} bench_env ik-4k --envs 4096 $CAP

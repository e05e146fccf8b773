# GPU call: train (or resume) one run for MINUTES, then evaluate it if EVAL=1 (EVAL_ARGS, EVAL_TIMEOUT
# seconds, default 240; docs/results.md).
# Usage on the device, from the repo root, carry [".whl", ".data/paper", ".gpu-runs"] (and ".whl-eval" with EVAL=1):
#   bash docs/gpu-scripts/train.sh PRESET NAME MINUTES [--set k=v ...]   (MINUTES 0: evaluate only)
# The run folder travels as one archive, .gpu-runs/<NAME>.tgz (the device returns at most 8 files
# and no deeply nested folders, so a plain run folder would come back without its checkpoints):
# it is unpacked into /tmp/runs, trained, and packed again into $OUT/<NAME>.tgz (copy it back into
# .gpu-runs/ for the next call). The XLA cache travels the same way, as .gpu-runs/jax-cache.tgz
# (packed when at most CACHE_MAX_MB, default 16). metrics.jsonl, meta.json and eval/results.* also come back loose.
. docs/gpu-scripts/device-env.sh
PRESET=$1 NAME=$2 MINUTES=$3; shift 3
if [ "${EVAL:-0}" = 1 ] && ! ls $R/.whl-eval/*.whl >/dev/null 2>&1; then
  echo "EVAL=1: carry .whl-eval too (fcg eval records its rollouts to MCAP)"; exit 2
fi
rm -rf /tmp/runs; mkdir -p /tmp/runs /tmp/fcgh
[ -f $R/.gpu-runs/$NAME.tgz ] && tar -xzf $R/.gpu-runs/$NAME.tgz -C /tmp/runs
# the persistent XLA cache of an earlier call (same code, config and GPU kind: a resume loads its
# compiled update instead of compiling it again)
[ -f $R/.gpu-runs/jax-cache.tgz ] && tar -xzf $R/.gpu-runs/jax-cache.tgz -C /tmp/fcgh && du -sh /tmp/fcgh/jax-cache
if [ "$MINUTES" = 0 ]; then          # evaluate only (EVAL=1): the archive's run as it is
  [ -n "$(ls /tmp/runs)" ] || { echo "no .gpu-runs/$NAME.tgz to evaluate"; exit 1; }
elif [ -n "$(ls /tmp/runs)" ]; then   # the unpacked archive holds exactly this run
  python3 -m fcg train --resume $NAME --root /tmp/runs --time-limit $MINUTES 2>&1 | grep -v -i warp | tail -20
else
  python3 -m fcg train --preset $PRESET --name $NAME --root /tmp/runs --time-limit $MINUTES \
    --set dataset.root=$R/.data/paper --set logging.checkpoint_every_min=2 --set logging.keep_checkpoints=1 "$@" \
    2>&1 | grep -v -i warp | tail -20
fi
RUN=$(ls -d /tmp/runs/*/ | head -1); RUN=${RUN%/}
pack() { tar -czf $OUT/$NAME.tgz.part -C /tmp/runs $(basename $RUN) && mv $OUT/$NAME.tgz.part $OUT/$NAME.tgz; }
pack && cp $RUN/metrics.jsonl $RUN/meta.json $OUT/   # first: a call cut short during eval keeps its training
if [ "${EVAL:-0}" = 1 ]; then
  timeout ${EVAL_TIMEOUT:-240} python3 -m fcg eval $NAME --root /tmp/runs ${EVAL_ARGS:-} 2>&1 | grep -v -i warp | tail -30
  pack; [ -d $RUN/eval ] && cp $RUN/eval/results.json $RUN/eval/results.md $OUT/ 2>/dev/null
fi
# the compiled update travels back for the next call when it is small beside the 64 MiB carry
CACHE_MB=$(du -sm /tmp/fcgh/jax-cache 2>/dev/null | cut -f1)
echo "jax cache: ${CACHE_MB:-0} MB"
[ -n "$CACHE_MB" ] && [ "$CACHE_MB" -le ${CACHE_MAX_MB:-16} ] && tar -czf $OUT/jax-cache.tgz -C /tmp/fcgh jax-cache
ls -la $OUT; true

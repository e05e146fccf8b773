# GPU call: train (or resume, or fork) one run for MINUTES, then evaluate it if EVAL=1 (EVAL_ARGS,
# EVAL_TIMEOUT seconds, default 240; docs/results.md).
# Usage on the device, from the repo root, carry [".whl", ".gpu-data", ".gpu-runs"] (and ".whl-eval" with EVAL=1):
#   bash docs/gpu-scripts/train.sh PRESET NAME MINUTES [--set k=v ...]   (MINUTES 0: evaluate only)
#   FORK=SRC bash docs/gpu-scripts/train.sh PRESET NAME MINUTES [--set k=v ...]: a new run NAME with
#   this config, started from run SRC's newest checkpoint (`fcg train --fork`; .gpu-runs/SRC.tgz)
# The run folder travels as one archive, .gpu-runs/<NAME>.tgz (the device returns at most 8 files
# and no deeply nested folders, so a plain run folder would come back without its checkpoints):
# it is unpacked into /tmp/runs, trained, and packed again into $OUT/<NAME>.tgz (copy it back into
# .gpu-runs/ for the next call). The XLA cache travels the same way, as .gpu-runs/jax-cache.tgz
# (packed when at most CACHE_MAX_MB, default 8). metrics.jsonl, meta.json, train.log (the whole
# console output), the checkpoints of stage advances (stage-ckpt-*.npz) and eval/results.* also
# come back loose.
# The dataset: `make gpu-data` (.gpu-data/paper: .data/paper without the visual meshes, which no
# training reads: 4 MB less to carry); a run that recorded .data/paper as its root finds it there.
. docs/gpu-scripts/device-env.sh
PRESET=$1 NAME=$2 MINUTES=$3; shift 3
if [ "${EVAL:-0}" = 1 ] && ! ls $R/.whl-eval/*.whl >/dev/null 2>&1; then
  echo "EVAL=1: carry .whl-eval too (fcg eval records its rollouts to MCAP)"; exit 2
fi
DATA=$R/.gpu-data/paper; [ -d $DATA ] || DATA=$R/.data/paper
[ -d $R/.data/paper ] || { mkdir -p $R/.data && ln -s $DATA $R/.data/paper; }
rm -rf /tmp/runs /tmp/fork; mkdir -p /tmp/runs /tmp/fcgh /tmp/fork
[ -f $R/.gpu-runs/$NAME.tgz ] && tar -xzf $R/.gpu-runs/$NAME.tgz -C /tmp/runs
if [ -n "${FORK:-}" ]; then
  [ -z "$(ls /tmp/runs)" ] || { echo "FORK=$FORK: .gpu-runs/$NAME.tgz exists already (resume it instead)"; exit 2; }
  tar -xzf $R/.gpu-runs/$FORK.tgz -C /tmp/fork || exit 2
fi
# The persistent XLA cache of an earlier call (same code, config and GPU kind: a resume loads its
# exported update and compiled program instead of tracing and compiling them again). Session 17's
# seed of XLA's autotune results alone was removed in session 18: a fresh call with it compiled as
# long as one without (docs/results.md "The compile, seeded").
[ -f $R/.gpu-runs/jax-cache.tgz ] && tar -xzf $R/.gpu-runs/jax-cache.tgz -C /tmp/fcgh && du -sh /tmp/fcgh/jax-cache
if [ "$MINUTES" = 0 ]; then          # evaluate only (EVAL=1): the archive's run as it is
  [ -n "$(ls /tmp/runs)" ] || { echo "no .gpu-runs/$NAME.tgz to evaluate"; exit 1; }
elif [ -n "$(ls /tmp/runs)" ]; then   # the unpacked archive holds exactly this run
  python3 -m fcg train --resume $NAME --root /tmp/runs --time-limit $MINUTES 2>&1 | grep -v -i warp > $OUT/train.log
else
  python3 -m fcg train --preset $PRESET --name $NAME --root /tmp/runs --time-limit $MINUTES \
    --set dataset.root=$DATA --set logging.checkpoint_every_min=2 --set logging.keep_checkpoints=1 \
    ${FORK:+--fork /tmp/fork/$(ls /tmp/fork | head -1)} "$@" 2>&1 | grep -v -i warp > $OUT/train.log
fi
[ -f $OUT/train.log ] && { grep -E "^update: |resumed from|forked from" $OUT/train.log; tail -15 $OUT/train.log; }
RUN=$(ls -d /tmp/runs/*/ | head -1); RUN=${RUN%/}
# the policy of each stage advance comes back loose (stage-<ckpt>.npz, 1.5 MB): in the archive it
# would travel with every later call, and the carry has no room for it beside the compiled cache
pack() { tar -czf $OUT/$NAME.tgz.part --exclude=stage-checkpoints -C /tmp/runs $(basename $RUN) && mv $OUT/$NAME.tgz.part $OUT/$NAME.tgz; }
pack && cp $RUN/metrics.jsonl $RUN/meta.json $OUT/   # first: a call cut short during eval keeps its training
for f in $RUN/stage-checkpoints/*.npz; do [ -f "$f" ] && cp "$f" $OUT/stage-$(basename "$f"); done
if [ "${EVAL:-0}" = 1 ]; then
  timeout ${EVAL_TIMEOUT:-240} python3 -m fcg eval $NAME --root /tmp/runs ${EVAL_ARGS:-} 2>&1 | grep -v -i warp | tail -30
  pack; [ -d $RUN/eval ] && cp $RUN/eval/results.json $RUN/eval/results.md $OUT/ 2>/dev/null
fi
# the compiled update travels back for the next call when its archive is small beside the 64 MiB
# carry (tracked tree ~15.5 MB + .whl 29.6 + .gpu-data 9.1 + a run 4.5 leave ~8 MB). The archive's
# size counts, not du's: the ~1,100 files of XLA's autotune cache take 4.5 MB of disk blocks and
# 45 kB packed (session 17), and the compiled entries are compressed already.
if [ -d /tmp/fcgh/jax-cache ]; then
  # only this run's exported update goes back: a fork's source left its own (1.8 MB) behind
  USED=$(grep -oE "exported/[0-9a-f]+[.]jaxexport" $OUT/train.log 2>/dev/null | tail -1)
  [ -n "$USED" ] && find /tmp/fcgh/jax-cache/exported -name '*.jaxexport' ! -path "*/$USED" -print -delete
  tar -czf /tmp/jax-cache.tgz -C /tmp/fcgh jax-cache
  BYTES=$(stat -c %s /tmp/jax-cache.tgz)
  echo "jax cache: $(du -sh /tmp/fcgh/jax-cache | cut -f1) on disk, $BYTES bytes packed"
  [ "$BYTES" -le $((${CACHE_MAX_MB:-8} * 1000000)) ] && mv /tmp/jax-cache.tgz $OUT/ || echo "jax cache not returned: over ${CACHE_MAX_MB:-8} MB"
fi
ls -la $OUT; true

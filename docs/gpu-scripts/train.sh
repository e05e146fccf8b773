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
# WORK (default /tmp) holds the unpacked runs ($WORK/runs, $WORK/fork); FORK may also name a
# checkpoint file in the tree (.gpu-runs/stage-ckpt-*.npz: a stage advance's state; or a committed
# export's runs/<id>/checkpoints/ckpt-*.npz).
# train-pair.sh runs two of these at once with CACHE=0 (it carries the cache itself) and LOOSE=0
# (metrics.jsonl and meta.json only inside the archive: the device returns 8 files).
# The dataset: `make gpu-data` (.gpu-data/paper: .data/paper without the visual meshes, which no
# training reads: 4 MB less to carry); a run that recorded .data/paper as its root finds it there.
. docs/gpu-scripts/device-env.sh
PRESET=$1 NAME=$2 MINUTES=$3; shift 3
if [ "${EVAL:-0}" = 1 ] && ! ls $R/.whl-eval/*.whl >/dev/null 2>&1; then
  echo "EVAL=1: carry .whl-eval too (fcg eval records its rollouts to MCAP)"; exit 2
fi
data_link
W=${WORK:-/tmp}
rm -rf $W/runs $W/fork; mkdir -p $W/runs /tmp/fcgh $W/fork
[ -f $R/.gpu-runs/$NAME.tgz ] && tar -xzf $R/.gpu-runs/$NAME.tgz -C $W/runs
if [ -n "${FORK:-}" ]; then
  [ -z "$(ls $W/runs)" ] || { echo "FORK=$FORK: .gpu-runs/$NAME.tgz exists already (resume it instead)"; exit 2; }
  if [ -f "$R/$FORK" ]; then FROM=$R/$FORK; else
    tar -xzf $R/.gpu-runs/$FORK.tgz -C $W/fork || exit 2
    FROM=$W/fork/$(ls $W/fork | head -1)
  fi
fi
# the persistent XLA cache of an earlier call (device-env.sh); session 17's seed of XLA's autotune
# results alone was removed in session 18 (no shorter fresh compile: docs/results.md)
[ "${CACHE:-1}" = 1 ] && cache_unpack
if [ "$MINUTES" = 0 ]; then          # evaluate only (EVAL=1): the archive's run as it is
  [ -n "$(ls $W/runs)" ] || { echo "no .gpu-runs/$NAME.tgz to evaluate"; exit 1; }
elif [ -n "$(ls $W/runs)" ]; then   # the unpacked archive holds exactly this run
  python3 -m fcg train --resume $NAME --root $W/runs --time-limit $MINUTES 2>&1 | grep -v -i warp > $OUT/train.log
else
  python3 -m fcg train --preset $PRESET --name $NAME --root $W/runs --time-limit $MINUTES \
    --set dataset.root=$DATA --set logging.checkpoint_every_min=2 --set logging.keep_checkpoints=1 \
    ${FORK:+--fork $FROM} "$@" 2>&1 | grep -v -i warp > $OUT/train.log
fi
[ -f $OUT/train.log ] && { grep -E "^update: |resumed from|forked from" $OUT/train.log; tail -15 $OUT/train.log; }
RUN=$(ls -d $W/runs/*/ | head -1); RUN=${RUN%/}
# the state of each stage advance comes back loose (stage-<ckpt>.npz, 4.7 MB with Adam's moments): in the archive it
# would travel with every later call, and the carry has no room for it beside the compiled cache
pack() { tar -czf $OUT/$NAME.tgz.part --exclude=stage-checkpoints -C $W/runs $(basename $RUN) && mv $OUT/$NAME.tgz.part $OUT/$NAME.tgz; }
pack && { [ "${LOOSE:-1}" = 0 ] || cp $RUN/metrics.jsonl $RUN/meta.json $OUT/; }   # first: a call cut short during eval keeps its training
for f in $RUN/stage-checkpoints/*.npz; do [ -f "$f" ] && cp "$f" $OUT/stage-$(basename "$f"); done
if [ "${EVAL:-0}" = 1 ]; then
  timeout ${EVAL_TIMEOUT:-240} python3 -m fcg eval $NAME --root $W/runs ${EVAL_ARGS:-} 2>&1 | grep -v -i warp | tail -30
  pack; [ -d $RUN/eval ] && cp $RUN/eval/results.json $RUN/eval/results.md $OUT/ 2>/dev/null
fi
[ "${CACHE:-1}" = 1 ] && cache_pack $OUT/train.log
ls -la $OUT; true

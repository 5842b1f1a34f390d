#!/usr/bin/env bash
# One short lease of a machine with a CUDA GPU: the CUDA checks, the GPU benchmark and the longest run of
# the bundled recipe that fits, in one command, everything the lease yields written to $OUT:
#   session.log      the GPU (nvidia-smi), the CUDA tests' output, the data and training logs
#   gpu.md, gpu.json python -m benchmarks.gpu: CUDA against CPU, GPU inference times (copy to docs/benchmarks/)
#   best.pt, last.pt, log.csv, metrics.json, config.yaml   the training run's folder (runs/gpu-bundled)
#
# Run from the repository root, where `python3` has torch with CUDA and the project's dependencies:
#   bash benchmarks/device_session.sh
# Environment: OUT (required), TRAIN_SECONDS (default 330: the training is stopped then, its last whole
# epoch kept in last.pt), RESUME=FOLDER (continue a run folder carried from an earlier lease instead of starting
# one; e.g. runs/gpu-bundled made from an earlier session's files), DEVICE (default cuda; cpu: a dry run of
# the script), SETS (extra `--set KEY=VALUE` words for the training, e.g. for a short dry run).
#
# The training is configs/bundled.yaml with its 8 scans per optimiser step in one process (batch_size 8
# instead of torchrun's 2 x 4) and 8 data workers; the epoch times in log.csv are the card's.
set -uo pipefail
: "${OUT:?set OUT to the folder that receives the results}"
TRAIN_SECONDS=${TRAIN_SECONDS:-330}
DEVICE=${DEVICE:-cuda}
RUN=${RESUME:-runs/gpu-bundled}
export PYTHONPATH="$PWD/src${PYTHONPATH:+:$PYTHONPATH}" PYTHONUNBUFFERED=1
LOG="$OUT/session.log"
mkdir -p "$OUT"
step() { echo "== $(date -u +%H:%M:%S) $*" | tee -a "$LOG"; }

step "device"
{ nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv || true
  python3 -c "import torch; print('torch', torch.__version__, 'cuda', torch.version.cuda, 'available', torch.cuda.is_available())"
} >>"$LOG" 2>&1

step "CUDA tests (the tests parametrised or skipped by the CUDA device)"
python3 -m pytest -q -rs -k cuda --continue-on-collection-errors -p no:cacheprovider \
    tests/harmonics tests/nn tests/projection tests/training tests/evaluation tests/inference >>"$LOG" 2>&1
echo "pytest exit status $?" >>"$LOG"

step "GPU benchmark"
if [ "$DEVICE" = cpu ]; then stem=gpu-dry-run; else stem=gpu; fi
python3 -m benchmarks.gpu --device "$DEVICE" --stem "$stem" >>"$LOG" 2>&1
cp "docs/benchmarks/$stem.md" "docs/benchmarks/$stem.json" "$OUT/" 2>>"$LOG"

step "data of the bundled recipe"
make -o install -j7 bundled-data SPHNET="python3 -m sphnet.cli" >>"$LOG" 2>&1 || { step "data failed"; exit 1; }

step "training for at most $TRAIN_SECONDS s"
if [ -n "${RESUME:-}" ]; then how=(--resume); else how=(); fi
# shellcheck disable=SC2086  # SETS is a list of words on purpose
# SIGTERM, not SIGINT: a background job's SIGINT may be ignored; every epoch end is written atomically,
# so a run killed at any point resumes from its last whole epoch (sphnet train --resume)
timeout -s TERM -k 30 "$TRAIN_SECONDS" python3 -m sphnet.cli train configs/bundled.yaml "${how[@]}" --out "$RUN" \
    --device "$DEVICE" --quiet --set batch_size=8 --set data.workers=8 ${SETS:-} >>"$LOG" 2>&1
echo "train exit status $? (124: stopped at the time limit, last.pt holds its last whole epoch)" >>"$LOG"
for f in best.pt last.pt log.csv metrics.json config.yaml; do
    [ -f "$RUN/$f" ] && cp "$RUN/$f" "$OUT/"
done
step "done"

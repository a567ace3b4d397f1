#!/usr/bin/env bash
# The seed paper's experiment at full scale on one GPU (issue 14): `warpsplat demo --preset paper`
# (simulate the 120 m traverse at 1024x768 with 1 cm ground truth, map it with 3DGS and the point
# cloud, score, report) in invocations of at most LIMIT_S seconds. Every stage resumes from what the
# run folder holds, so re-run the same command until it prints "finished" (the folder must survive
# between runs: same machine). Each invocation packs the report, figures and JSON into one tar in $OUT.
#
#   OUT=/tmp/out bash benchmarks/paper_demo.sh            # defaults: runs/paper, 500 s, cuda
#   PYTHON=python3 RUN_DIR=runs/paper LIMIT_S=500 DEVICE=cuda OUT=... bash benchmarks/paper_demo.sh [--depth gt]
#   NPROC=4 OUT=... bash benchmarks/paper_demo.sh   # the grid's cells spread over 4 GPUs (torchrun)
# (extra arguments go to `warpsplat demo`, e.g. --breakdown: each cell's error breakdown by range, views and
# class, and the report's section on where 3DGS loses; --active-region: each iteration on the Gaussians in reach
# of its keyframes, in a RUN_DIR of its own; a run with fewer depth sources is reused by a later full one)
set -u
PYTHON=${PYTHON:-.venv/bin/python}
RUN_DIR=${RUN_DIR:-runs/paper}
LIMIT_S=${LIMIT_S:-500}   # a 600 s job: leaves time for packing and start-up
DEVICE=${DEVICE:-cuda}
PRESET=${PRESET:-paper}   # tiny: a CPU check of this script
OUT=${OUT:-out}
NPROC=${NPROC:-1}         # > 1: one process a GPU under torchrun, rank i maps cells i, i + NPROC, ...
export NCCL_NVLS_ENABLE=0 # NVLink multicast stays off on these machines
LAUNCH=("$PYTHON")
[ "$NPROC" -gt 1 ] && LAUNCH=("$PYTHON" -m torch.distributed.run --standalone --nproc-per-node "$NPROC")
mkdir -p "$OUT" "$RUN_DIR"
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader > "$RUN_DIR/gpu.txt" 2>/dev/null || true

start=$(date +%s)
# SIGTERM at the limit: the demo turns it into an orderly exit (stage times kept, checkpoints on disk)
timeout -s TERM -k 20 "$LIMIT_S" "${LAUNCH[@]}" -m warpsplat demo --preset "$PRESET" --out "$RUN_DIR" \
  --device "$DEVICE" --no-progress "$@" 2>&1 | tee -a "$RUN_DIR/demo.log" | tail -n 40
rc=${PIPESTATUS[0]}
echo "demo exit code $rc after $(( $(date +%s) - start )) s" | tee -a "$RUN_DIR/demo.log"

# one tar (at most 8 files come back): report, stage times, scores, figures, per-run summaries
( cd "$RUN_DIR" && tar czf - --ignore-failed-read \
    report.md stages.json ablation.json demo_settings.json demo.log gpu.txt figures \
    dataset/meta.json dataset/contact_sheet.png dataset/map.png \
    $(ls -d runs/*/ 2>/dev/null | sed 's#/$##' | while read -r r; do
        for f in eval.json cell.json run.json timings.json memory.json losses.png losses.csv renders eval_parts; do
          [ -e "$r/$f" ] && echo "$r/$f"; done; done) 2>/dev/null ) > "$OUT/paper_report.tar.gz"
[ -f "$RUN_DIR/report.md" ] && cp "$RUN_DIR/report.md" "$OUT/report.md"
[ -f "$RUN_DIR/stages.json" ] && cp "$RUN_DIR/stages.json" "$OUT/stages.json"
if [ "$rc" -eq 0 ]; then
  echo "finished: $RUN_DIR/report.md (packed in $OUT/paper_report.tar.gz)"
else
  echo "cut off or failed (exit $rc): run the same command again to resume"
fi
exit "$rc"

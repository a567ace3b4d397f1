#!/usr/bin/env bash
# Data-parallel scaling on one host of several GPUs (issue 23): training throughput (images/s) of MANet
# and RAFT-Stereo at 1024x768 on 1, 2, 4, ... GPUs (the recipe's global batch split over the GPUs), and
# the demo's ablation grid (every cell a mapping run) on N GPUs against one. Writes $OUT/ddp_scaling.json
# (and one JSON per run) and prints a table. Not run yet: no machine of several GPUs was lent.
#
#   OUT=/tmp/out bash benchmarks/ddp_scaling.sh                 # GPUS: every GPU there, PRESET=demo
#   GPUS="1 2 4 8" PRESET=paper STEPS=20 OUT=... bash benchmarks/ddp_scaling.sh
# (PRESET=paper maps the 1024x768 traverse: much longer than one 10-minute job; SKIP_GRID=1 leaves the
#  grid out, SKIP_TRAIN=1 the training)
set -u
PYTHON=${PYTHON:-.venv/bin/python}
OUT=${OUT:-out}
NGPU=$(nvidia-smi -L 2>/dev/null | wc -l)
if [ -z "${GPUS:-}" ]; then GPUS=1; n=2; while [ "$n" -le "$NGPU" ]; do GPUS="$GPUS $n"; n=$((n * 2)); done; fi
PRESET=${PRESET:-demo}
STEPS=${STEPS:-10}
WARMUP=${WARMUP:-3}
RUN_DIR=${RUN_DIR:-runs/ddp_scaling}
export NCCL_NVLS_ENABLE=0   # NVLink multicast stays off on these machines (warpsplat.distributed forces it too)
export OMP_NUM_THREADS=${OMP_NUM_THREADS:-4}
mkdir -p "$OUT" "$RUN_DIR"
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader > "$OUT/gpus.txt" 2>/dev/null || true
launch() { local n=$1; shift; "$PYTHON" -m torch.distributed.run --standalone --nproc-per-node "$n" "$@"; }

if [ -z "${SKIP_TRAIN:-}" ]; then
  for model in manet raft; do
    for n in $GPUS; do
      echo "== train $model on $n GPU(s)"
      launch "$n" benchmarks/bench_ddp_throughput.py --model "$model" --size 1024x768 --steps "$STEPS" \
        --warmup "$WARMUP" --device cuda --out "$OUT/train_${model}_${n}.json" 2>&1 | tail -n 5
    done
  done
fi

if [ -z "${SKIP_GRID:-}" ]; then
  # one data set for every launch, so each timing is the grid's mapping and scoring alone
  [ -f "$RUN_DIR/dataset/meta.json" ] || "$PYTHON" -m warpsplat simulate --preset "$PRESET" \
    --out "$RUN_DIR/dataset" --seed 0 --device cuda --overwrite --no-progress 2>&1 | tail -n 2
  for n in $GPUS; do
    dir="$RUN_DIR/grid_$n"
    rm -rf "$dir"; mkdir -p "$dir"; cp -r "$RUN_DIR/dataset" "$dir/dataset"
    echo "== ablation grid ($PRESET) on $n GPU(s)"
    start=$(date +%s.%N)
    launch "$n" -m warpsplat demo --preset "$PRESET" --out "$dir" --device cuda --no-progress 2>&1 | tail -n 3
    rc=${PIPESTATUS[0]}
    end=$(date +%s.%N)
    "$PYTHON" - "$dir" "$n" "$start" "$end" "$rc" "$OUT/grid_$n.json" <<'EOF'
import json, sys
from pathlib import Path
d, n, start, end, rc, out = sys.argv[1:]
cells = json.loads((Path(d) / "ablation.json").read_text())["cells"] if (Path(d) / "ablation.json").is_file() else []
Path(out).write_text(json.dumps({"processes": int(n), "exit_code": int(rc), "wall_seconds": float(end) - float(start),
                                 "cells": [{"name": c["name"], "rank": c.get("rank"), "device": c.get("device"),
                                            "wall_seconds": c.get("wall_seconds")} for c in cells if c["available"]]},
                                indent=2))
EOF
  done
fi

"$PYTHON" - "$OUT" <<'EOF'
import glob, json, sys
from pathlib import Path
from warpsplat.benchmarking import environment
out = Path(sys.argv[1])
train = [json.loads(Path(p).read_text()) for p in sorted(glob.glob(str(out / "train_*.json")))]
grid = [json.loads(Path(p).read_text()) for p in sorted(glob.glob(str(out / "grid_*.json")))]
one = {r["model"]: r["images_per_second"] for r in train if r["processes"] == 1}
print("| model | GPUs | images/s | scaling efficiency |\n|---|---|---|---|")
for r in sorted(train, key=lambda r: (r["model"], r["processes"])):
    base = one.get(r["model"])
    eff = f"{100 * r['images_per_second'] / (r['processes'] * base):.0f} %" if base else "-"
    print(f"| {r['model']} ({r['size']}, batch {r['global_batch']}) | {r['processes']} | {r['images_per_second']:.1f} | {eff} |")
g1 = next((g["wall_seconds"] for g in grid if g["processes"] == 1), None)
print("\n| ablation grid | GPUs | wall [s] | speed-up |\n|---|---|---|---|")
for g in sorted(grid, key=lambda g: g["processes"]):
    print(f"| {len(g['cells'])} cells | {g['processes']} | {g['wall_seconds']:.0f} | "
          f"{(g1 / g['wall_seconds']) if g1 else float('nan'):.2f}x |")
(out / "ddp_scaling.json").write_text(json.dumps({"meta": environment(), "train": train, "grid": grid}, indent=2))
print(f"wrote {out / 'ddp_scaling.json'}")
EOF

#!/usr/bin/env bash
# Train and benchmark the perception models on one GPU (issues 8 and 9), resumably, stages side by side:
#   1. data: the paper-preset spirals set (scenes in parallel processes), the depth training sets
#      (random baselines and suns) and an unseen paper traverse (seed 7);
#   2. training: the shippable MANet (efficientnet-b0, 14.7 MB fp16), RAFT-Stereo 'small', the small
#      monocular model, and the twelve-architecture zoo, side by side on the GPU;
#   3. the paper's Table 4 (bench-seg) and Table 2 (bench-depth).
# Every stage logs to $J/<stage>.log and writes $J/<stage>.done (its exit code); a re-run skips the
# stages that are done (delete a .done file to redo one), and each training resumes from its state.
# Usage (repository root, on the GPU machine):  bash benchmarks/perception_gpu.sh
# Knobs (environment): J (default /tmp/job), R (runs folder, default runs), PY (python), SCENES,
# WORKERS, DD_ARGS, SEG_ARCH, SEG_ENCODER, SEG_EXTRA, SEG_MINUTES, RAFT_ARGS, RAFT_MINUTES, MONO_ARGS,
# MONO_MINUTES, ZOO_ARGS, BENCH_FRAMES, TRAVERSE_PRESET, SPIRALS_PRESET, PHASES (any of 'data train bench',
# default all three: a later call can run the rest), SKIP (stage names not to run: they count as done),
# DEPTH_METHODS (bench-depth's methods). Ran once on an H200 (2026-12-15,
# 4-minute trainings, 409 s in all: benchmarks/RESULTS.md); a tiny dry run works on the CPU too.
set -u
J=${J:-/tmp/job}; mkdir -p $J/out; W="${PY:-python3} -m warpsplat"; R=${R:-runs}
SEG_ARCH=${SEG_ARCH:-manet}; SEG_ENCODER=${SEG_ENCODER:-efficientnet-b0}
SEG_EXTRA=${SEG_EXTRA:---decoder-channels 96,48,32,16,16 --crop 512x384}
stage() { local name=$1; shift; [ -f $J/$name.done ] && return 0
  if [[ " ${SKIP:-} " == *" $name "* ]]; then echo "skipped (SKIP)" > $J/$name.log; echo 0 > $J/$name.done; return 0; fi
  ( "$@" ) > $J/$name.log 2>&1; echo $? > $J/$name.done; }
phase() { [[ " ${PHASES:-data train bench} " == *" $1 "* ]]; }
waitfor() { while [ ! -f $J/$1.done ]; do sleep 5; done; }
date +%s > $J/start
# 1. data, side by side
if phase data; then
stage sim_spirals $W simulate --dataset spirals --preset ${SPIRALS_PRESET:-paper} --out $R/spirals_paper ${SCENES:---scenes 24,4,8 --frames-per-scene 20} --workers ${WORKERS:-12} --resume --no-progress &
stage depth_data $W make-depth-data --out $R/depth_data ${DD_ARGS:---preset demo --spirals 1 --size 1024x768} --seed 100 --no-progress &
stage sim_paper $W simulate --preset ${TRAVERSE_PRESET:-paper} --out $R/paper_traverse --seed 7 --no-progress &
stage cuda_tests timeout 300 ${PY:-python3} -m pytest -q tests/test_seg_model.py tests/test_seg_source.py tests/test_raft_stereo.py tests/test_depth_mono.py tests/test_neighbours.py tests/test_metrics_surface.py tests/test_rasterizer.py tests/test_rasterizer_edges.py tests/test_render_api.py tests/test_gaussian_map.py tests/test_normals.py tests/test_losses.py -k "not cpu" -p no:cacheprovider &
fi
# 2. training, side by side on the one GPU
if phase train; then
( waitfor sim_spirals; stage train_seg $W train-seg $R/spirals_paper --arch $SEG_ARCH --encoder $SEG_ENCODER $SEG_EXTRA --out $R/seg_model --max-minutes ${SEG_MINUTES:-6} --no-progress ) &
( waitfor depth_data; waitfor sim_spirals; stage train_stereo $W train-stereo $R/depth_data $R/spirals_paper --out $R/raft_small --preset small ${RAFT_ARGS:---steps 2000 --batch-size 8 --crop 512x256} --max-minutes ${RAFT_MINUTES:-6} --workers 6 --no-progress ) &
( waitfor depth_data; stage train_mono $W train-mono $R/depth_data --out $R/mono_small ${MONO_ARGS:---steps 1500 --batch-size 16 --crop 336x252} --max-minutes ${MONO_MINUTES:-5} --workers 4 --no-progress ) &
( waitfor sim_spirals; stage train_zoo $W train-seg-zoo $R/spirals_paper --out $R/seg_zoo ${ZOO_ARGS:---crop 512x384 --epochs 2 --warmup-epochs 1 --max-minutes 7} --no-progress ) &
fi
# 3. benchmarks
if phase bench; then
( waitfor train_seg; waitfor train_zoo; stage bench_seg $W bench-seg $R/spirals_paper --archs unet unetplusplus manet linknet fpn pspnet pan deeplabv3 deeplabv3plus upernet segformer dpt --models-root $R/seg_zoo --models $R/seg_model --out $J/out/bench_seg --no-progress ) &
( waitfor sim_paper; waitfor train_stereo; waitfor train_mono; stage bench_depth $W bench-depth $R/paper_traverse --methods ${DEPTH_METHODS:-bm sgbm raft:$R/raft_small mono:$R/mono_small} --max-frames ${BENCH_FRAMES:-60} --out $J/out/bench_depth ) &
fi
wait
date +%s > $J/end

#!/usr/bin/env bash
# Issue 13 on one GPU, in one call: the rasterizer paths' CUDA tests, then warpsplat (tiled: "tile", "warp"; per-pixel)
# against gsplat and gswarp, the mapper's iteration by section, and mapping throughput on the paper
# camera. Logs and JSON go to $OUT (default out/). gsplat JIT-compiles its CUDA code on first use
# (nvcc + ninja; allow a minute); a benchmark row whose renderer is missing is skipped, not fatal.
#   OUT=/tmp/out bash benchmarks/speed_gpu.sh        (PYTHON=python3 by default; ONLY=tests or ONLY=bench runs one half;
#   TESTS=... the test files, BENCH_ARGS=... extra bench_rasterizer.py arguments, FRAMES mapping frames)
set -u
PY=${PYTHON:-python3}; OUT=${OUT:-out}; mkdir -p "$OUT"
run() { local name=$1; shift; echo "== $name"; "$@" > "$OUT/$name.log" 2>&1; echo "$name exit $?" | tee -a "$OUT/exit_codes.txt"; tail -n 30 "$OUT/$name.log"; }
if [ "${ONLY:-}" != bench ]; then
run raster_tests $PY -m pytest -q -p no:cacheprovider ${TESTS:-tests/test_rasterizer_paths.py tests/test_rasterizer.py \
  tests/test_rasterizer_edges.py tests/test_plane_depth.py tests/test_render_api.py tests/test_mapper.py} -k "not cpu"
fi
[ "${ONLY:-}" = tests ] && exit 0
run bench_rasterizer $PY benchmarks/bench_rasterizer.py --skip-cpu ${BENCH_ARGS:-} --out "$OUT/bench_rasterizer.json"
run profile_mapper $PY benchmarks/profile_mapper.py --device cuda --out "$OUT/profile_mapper.json"
run profile_mapper_tile env WARPSPLAT_RASTERIZER=tile $PY benchmarks/profile_mapper.py --device cuda --out "$OUT/profile_mapper_tile.json"
run profile_mapper_warp env WARPSPLAT_RASTERIZER=warp $PY benchmarks/profile_mapper.py --device cuda --out "$OUT/profile_mapper_warp.json"
run bench_mapping $PY benchmarks/bench_mapping.py --skip-cpu --cuda-max-frames ${FRAMES:-40} --out "$OUT/bench_mapping.json"
run bench_mapping_tile env WARPSPLAT_RASTERIZER=tile $PY benchmarks/bench_mapping.py --skip-cpu --cuda-max-frames ${FRAMES:-40} --out "$OUT/bench_mapping_tile.json"
# perception side by side with the mapper: SGBM + MANet on the paper camera (the slice's 21 frames), sequential
# against --prefetch ${AHEAD:-4} (issue 30, point 3)
run bench_prefetch $PY benchmarks/bench_prefetch.py --dataset "${PREFETCH_DATA:-/tmp/prefetch_slice}" --preset paper-slice \
  --depth sgbm --semantics manet --device cuda --ahead ${AHEAD:-4} --repeats 2 --out "$OUT/bench_prefetch.json"

"""Simulator speed: stereo frames per second of the Warp ray caster on a preset's world.

Builds the world of a traverse preset (timed), then renders its stereo frames: ``frames/s`` counts
stereo pairs (two views: primary rays, sun shadow rays, shading, camera response) including the copy
to host memory the simulator makes; ``kernel views/s`` counts single views with only the kernels and
a device synchronisation. Runs on CUDA when Warp sees a GPU, else on the CPU (``--device`` to choose).
With ``--ground-truth`` it also times the seen-surface ground truth of the timed frames.

    python benchmarks/bench_sim.py --preset demo                  # CPU: the demo size, 320x240
    python benchmarks/bench_sim.py --preset paper --out runs/bench_sim.json   # GPU: 1024x768
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import warp as wp

from warpsplat._warp import init
from warpsplat.sim import PRESET_NAMES, preset
from warpsplat.sim.groundtruth import seen_surface
from warpsplat.sim.render import Renderer, SceneMesh, default_device
from warpsplat.sim.simulate import camera_matrix, sensor_seeds
from warpsplat.sim.traverse import build_traverse


def device_name(device: str) -> str:
    if device.startswith("cuda"):
        return wp.get_device(device).name
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return f"CPU {line.split(':', 1)[1].strip()}"
    except OSError:
        pass
    return f"CPU {platform.processor() or platform.machine()}"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--preset", choices=PRESET_NAMES, default="demo")
    p.add_argument("--width", type=int, help="override the preset's image width")
    p.add_argument("--height", type=int, help="override the preset's image height")
    p.add_argument("--frames", type=int, default=20, help="stereo frames timed (default 20, at most the preset's)")
    p.add_argument("--warmup", type=int, default=2, help="untimed frames first (kernel compilation, caches)")
    p.add_argument("--supersampling", type=int, help="override the preset's supersampling")
    p.add_argument("--device", default=None, help="cpu or cuda:0 (default: cuda:0 if available)")
    p.add_argument("--ground-truth", action="store_true", help="also time the seen-surface ground truth")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, help="write the numbers as JSON here")
    args = p.parse_args(argv)

    init()
    device = args.device or default_device()
    cfg = preset(args.preset)
    if args.width:
        cfg.camera.width = args.width
    if args.height:
        cfg.camera.height = args.height
    if args.supersampling:
        cfg.render.supersampling = args.supersampling
    cam = cfg.camera

    t0 = time.perf_counter()
    world, plan, left, right = build_traverse(cfg, args.seed)
    t_world = time.perf_counter() - t0
    t0 = time.perf_counter()
    scene = SceneMesh(world.part, device)
    wp.synchronize_device(scene.device)
    t_bvh = time.perf_counter() - t0
    K = camera_matrix(cam)
    renderer = Renderer(scene, K, cam.width, cam.height, cfg.render)
    n = min(args.frames, left.shape[0] - args.warmup)
    if n < 1:
        print(f"error: the '{args.preset}' traverse has only {left.shape[0]} frames", file=sys.stderr)
        return 1
    seeds = sensor_seeds(args.seed, left.shape[0])
    pairs = [np.stack([left[i], right[i]]) for i in range(left.shape[0])]
    for i in range(args.warmup):
        renderer.render(pairs[i], seeds[i])
    host = []
    for i in range(args.warmup, args.warmup + n):
        t0 = time.perf_counter()
        renderer.render(pairs[i], seeds[i])
        host.append(time.perf_counter() - t0)
    kernel = []
    for i in range(args.warmup, args.warmup + n):
        t0 = time.perf_counter()
        renderer.launch(pairs[i], seeds[i])
        wp.synchronize_device(scene.device)
        kernel.append((time.perf_counter() - t0) / 2.0)
    t_gt = None
    if args.ground_truth:
        gt = cfg.ground_truth
        t0 = time.perf_counter()
        points, _ = seen_surface(scene, left[args.warmup:args.warmup + n], K, cam.width, cam.height,
                                 gt.point_spacing, gt.max_depth, gt.chunk_points)
        t_gt = time.perf_counter() - t0

    result = {
        "device": device_name(str(scene.device)), "preset": args.preset, "width": cam.width, "height": cam.height,
        "supersampling": cfg.render.supersampling, "triangles": world.part.num_faces, "frames_timed": n,
        "world_build_s": round(t_world, 3), "bvh_build_s": round(t_bvh, 3),
        "stereo_frames_per_s": round(1.0 / statistics.median(host), 3),
        "kernel_views_per_s": round(1.0 / statistics.median(kernel), 3),
        "ground_truth_s": None if t_gt is None else round(t_gt, 3),
    }
    print(f"simulator, preset '{args.preset}', {cam.width}x{cam.height}, {result['triangles']:,} triangles, "
          f"on {result['device']}")
    print(f"  world build {t_world:.2f} s, BVH build {t_bvh:.2f} s")
    print(f"  {result['stereo_frames_per_s']:.2f} stereo frames/s (to host), "
          f"{result['kernel_views_per_s']:.2f} views/s (kernels only), median of {n}")
    if t_gt is not None:
        print(f"  ground truth of {n} frames: {t_gt:.2f} s")
    print("\n| card | preset | resolution | triangles | stereo frames/s | views/s (kernels) |")
    print("| --- | --- | --- | --- | --- | --- |")
    print(f"| {result['device']} | {args.preset} | {cam.width}x{cam.height} | {result['triangles']:,} | "
          f"{result['stereo_frames_per_s']:.2f} | {result['kernel_views_per_s']:.2f} |")
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

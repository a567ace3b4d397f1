"""Training throughput (images/s) of one model on the shared loop, under ``torchrun --nproc-per-node N``.

Random frames at ``--size`` (throughput does not depend on their content), the model's own recipe
(MANet: the seed paper's 8 x 4 accumulation = 32 frames a step; RAFT-Stereo: batch 8, fp16 on CUDA),
``--global-batch`` frames per optimiser step over all processes (the recipe's, so N GPUs split
the same step: strong scaling). ``--warmup`` steps, then ``--steps`` timed steps; the loop's own
step times give the rate (``read_every=1``: each step ends with its loss read back, so the device has
finished; training reads them back every ``LOSS_READ_STEPS`` steps). Rank 0
prints a table and writes ``--out`` JSON. Driven by ``benchmarks/ddp_scaling.sh``.

    torchrun --standalone --nproc-per-node 2 benchmarks/bench_ddp_throughput.py --model manet --out m2.json
"""

from __future__ import annotations

import argparse
import json
import tempfile

import torch

from warpsplat import distributed as dist
from warpsplat.benchmarking import write_results
from warpsplat.cli import format_size, image_size
from warpsplat.constants import SEG_ACCUMULATION, SEG_BATCH_SIZE
from warpsplat.perception.depth_training import DepthRecipe, TrainSettings
from warpsplat.perception.training import Budget, TrainingLoop, device_name


class RandomPairs(torch.utils.data.Dataset):
    """``n`` random stereo pairs at (h, w) with a plausible depth (the RAFT-Stereo batch layout)."""

    def __init__(self, n: int, h: int, w: int):
        g = torch.Generator().manual_seed(0)
        self.left = torch.randint(0, 256, (n, 3, h, w), dtype=torch.uint8, generator=g)
        self.right = torch.randint(0, 256, (n, 3, h, w), dtype=torch.uint8, generator=g)
        self.depth = 2.0 + 18.0 * torch.rand((n, h, w), generator=g)

    def __len__(self):
        return len(self.left)

    def __getitem__(self, k):
        return {"left": self.left[k], "right": self.right[k], "depth": self.depth[k], "fx": torch.tensor(600.0),
                "baseline": torch.tensor(0.3)}


def manet_recipe(args, device, out):
    from warpsplat.perception.segmentation.data import SplitImages
    from warpsplat.perception.segmentation.train import SegmentationRecipe, TrainConfig

    class Timed(SegmentationRecipe):
        def ends_epoch(self, steps_done):  # no validation pass inside the timed steps
            return False

    W, H = args.size
    g = torch.Generator().manual_seed(0)
    n = 2 * args.global_batch
    split = SplitImages(torch.randint(0, 256, (n, H, W, 3), dtype=torch.uint8, generator=g),
                        torch.randint(0, 6, (n, H, W), dtype=torch.uint8, generator=g))
    batch = min(SEG_BATCH_SIZE, args.global_batch)
    cfg = TrainConfig(arch="manet", epochs=10_000, batch_size=batch, accumulation=max(1, args.global_batch // batch),
                      augment=True)
    torch.manual_seed(0)
    recipe = Timed(cfg, torch.device(device), split, split, out, {}, "bench")
    recipe.prepare()
    return recipe


def raft_recipe(args, device, out):
    from warpsplat.perception.raft_stereo.config import PRESETS
    from warpsplat.perception.raft_stereo.model import RAFTStereo
    from warpsplat.perception.raft_stereo.train import stereo_loss

    W, H = args.size
    torch.manual_seed(0)
    settings = TrainSettings(steps=10_000, batch_size=args.global_batch, crop=None, num_workers=args.workers)
    return DepthRecipe(RAFTStereo(PRESETS[args.preset]), RandomPairs(2 * args.global_batch, H, W), stereo_loss,
                       settings, device)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--model", choices=("manet", "raft"), required=True)
    p.add_argument("--size", type=image_size, default=(1024, 768), metavar="WxH", help="(default: 1024x768)")
    p.add_argument("--global-batch", type=int, default=None,
                   help=f"frames per optimiser step, all processes (default: the recipe's: manet "
                        f"{SEG_BATCH_SIZE * SEG_ACCUMULATION}, raft {TrainSettings().batch_size})")
    p.add_argument("--preset", default="small", help="RAFT-Stereo preset (default: small)")
    p.add_argument("--workers", type=int, default=4, help="RAFT data loader workers a process (default: 4)")
    p.add_argument("--warmup", type=int, default=3, help="untimed steps first (default: 3)")
    p.add_argument("--steps", type=int, default=10, help="timed steps (default: 10)")
    p.add_argument("--device", default="cuda")
    p.add_argument("--out", required=True, help="JSON file (rank 0 writes it)")
    args = p.parse_args()
    if args.global_batch is None:
        args.global_batch = SEG_BATCH_SIZE * SEG_ACCUMULATION if args.model == "manet" else TrainSettings().batch_size
    with dist.session(args.device) as device, tempfile.TemporaryDirectory() as tmp:
        out = dist.broadcast_object(tmp)  # rank 0's folder: the loop's state goes there, unread
        recipe = (manet_recipe if args.model == "manet" else raft_recipe)(args, device, out)
        loop = TrainingLoop(out, recipe, device, Budget(stop_after=args.warmup + args.steps), progress=False,
                            read_every=1)
        loop.run()
        seconds = sum(loop.step_seconds[args.warmup:])
        devices = dist.all_devices(device)
        if not dist.is_main():
            return 0
        row = {"model": args.model, "size": format_size(args.size), "processes": dist.world_size(),
               "devices": devices, "device_name": device_name(device), "global_batch": args.global_batch,
               "per_process_batch": -(-args.global_batch // dist.world_size()), "timed_steps": args.steps,
               "seconds": seconds, "images_per_second": args.steps * args.global_batch / seconds}
        print(json.dumps(row))
        write_results(args.out, **row)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Tile binning and depth sorting (no gradients): which Gaussians each square tile blends, in order.

The tile side is ``TILE_SIZE`` (16 px) on a CUDA device and ``CPU_TILE_SIZE`` on the CPU
(:func:`default_tile_size`); the image and its gradients are the same for any tile side.
"""

from __future__ import annotations

import torch
import warp as wp

from .._warp import device_of, on_torch_stream, to_wp
from ..constants import CPU_TILE_SIZE, TILE_SIZE
from ..kernels import binning as kb
from .checks import check_positive_int

INT32_MAX = 2**31 - 1


def default_tile_size(device) -> int:
    """Tile side (px) on ``device``: ``TILE_SIZE`` on CUDA, ``CPU_TILE_SIZE`` on the CPU."""
    return TILE_SIZE if torch.device(device).type == "cuda" else CPU_TILE_SIZE


def check_tile_size(tile_size) -> int:
    """``tile_size`` as an int >= 1; ValueError (naming it) otherwise."""
    return check_positive_int("tile_size", tile_size)


def tile_grid(width: int, height: int, tile_size: int = TILE_SIZE) -> tuple[int, int]:
    """Number of tiles along x and y."""
    return (width + tile_size - 1) // tile_size, (height + tile_size - 1) // tile_size


def bin_gaussians(tile_min, tile_max, depths, tiles_touched, width: int, height: int, tile_size: int = TILE_SIZE):
    """Sorted (tile, depth) intersections on tiles of ``tile_size`` px (the one the projection used).

    Returns ``tile_ranges`` [tiles_y * tiles_x, 2] int32 ([start, end) into the list) and
    ``gaussian_ids`` [M] int32, the Gaussians of every tile front to back.
    Raises ``OverflowError`` when the intersection count does not fit the int32 indices (it never
    wraps silently).
    """
    dev = depths.device
    tiles_x, tiles_y = tile_grid(width, height, tile_size)
    num_tiles = tiles_x * tiles_y
    if num_tiles > INT32_MAX >> 1:
        raise OverflowError(f"image of {width}x{height} has too many tiles ({num_tiles}) for 32-bit tile ids")
    total = int(tiles_touched.sum(dtype=torch.int64).item())
    # the radix sort works in arrays of 2 * total entries, indexed with int32
    if 2 * total > INT32_MAX:
        raise OverflowError(
            f"{total} Gaussian-tile intersections overflow the int32 indices of the sort; "
            "render fewer Gaussians or a smaller image"
        )
    tile_ranges = torch.zeros(num_tiles, 2, dtype=torch.int32, device=dev)
    if total == 0:
        return tile_ranges, torch.zeros(0, dtype=torch.int32, device=dev)
    offsets = torch.empty_like(tiles_touched)
    keys = torch.empty(2 * total, dtype=torch.int64, device=dev)
    ids = torch.empty(2 * total, dtype=torch.int32, device=dev)
    wdev = device_of(depths)
    with on_torch_stream(dev):
        wp.utils.array_scan(to_wp(tiles_touched), to_wp(offsets), inclusive=False)
        wp.launch(
            kb.write_tile_keys,
            dim=depths.shape[0],
            inputs=[to_wp(tile_min, wp.vec2i), to_wp(tile_max, wp.vec2i), to_wp(depths), to_wp(offsets), tiles_x],
            outputs=[to_wp(keys), to_wp(ids)],
            device=wdev,
        )
        wk, wi = to_wp(keys), to_wp(ids)
        kb.sort_keys(wk, wi, total, num_tiles)
        wp.launch(kb.find_tile_ranges, dim=total, inputs=[wk, total], outputs=[to_wp(tile_ranges)], device=wdev)
    return tile_ranges, ids[:total]

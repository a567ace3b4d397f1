"""Tile binning: one 64-bit key per (Gaussian, tile) pair, one radix sort, per-tile ranges.

The key is ``tile_id << 32 | float_bits(depth)``; depths are positive, so their IEEE bits sort like the
depths themselves, and one stable sort over the used bits orders every tile's list front to back.
"""

import warp as wp


@wp.kernel
def write_tile_keys(
    tile_min: wp.array(dtype=wp.vec2i),
    tile_max: wp.array(dtype=wp.vec2i),
    depths: wp.array(dtype=float),
    offsets: wp.array(dtype=int),  # exclusive scan of tiles touched
    tiles_x: int,
    keys: wp.array(dtype=wp.int64),
    gaussian_ids: wp.array(dtype=int),
):
    i = wp.tid()
    lo = tile_min[i]
    hi = tile_max[i]
    depth_bits = wp.int64(wp.cast(depths[i], wp.int32))
    k = offsets[i]
    for ty in range(lo[1], hi[1]):
        for tx in range(lo[0], hi[0]):
            tile = wp.int64(ty * tiles_x + tx)
            keys[k] = (tile << wp.int64(32)) | depth_bits
            gaussian_ids[k] = i
            k += 1


@wp.kernel
def find_tile_ranges(keys: wp.array(dtype=wp.int64), count: int, ranges: wp.array2d(dtype=int)):
    """ranges[tile] = [start, end) of the tile's entries in the sorted keys (untouched tiles keep 0, 0).

    Each element is written by exactly one thread (the first and last entry of a tile), so no races.
    """
    k = wp.tid()
    tile = int(keys[k] >> wp.int64(32))
    if k == 0:
        ranges[tile, 0] = 0
    else:
        prev = int(keys[k - 1] >> wp.int64(32))
        if prev != tile:
            ranges[prev, 1] = k
            ranges[tile, 0] = k
    if k == count - 1:
        ranges[tile, 1] = count


def sort_keys(keys: wp.array, gaussian_ids: wp.array, count: int, num_tiles: int) -> None:
    """Sort ``count`` (key, id) pairs in place; the arrays hold ``2 * count`` entries (radix scratch)."""
    end_bit = 32 + max(1, int(num_tiles - 1).bit_length())
    wp.utils.radix_sort_pairs(keys, gaussian_ids, count, 0, end_bit)

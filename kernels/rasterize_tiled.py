"""Tiled blending: blocks of threads that share a 16x16 image tile's depth-sorted list, the GPU paths.

The same model, skip rules and outputs as ``rasterize_forward`` / ``rasterize_backward`` (the
per-pixel kernels), organised as gsplat's rasterizer is, with Warp's tile primitives. A block covers
a ``block`` = (width, height) part of a tile, one thread per pixel: the whole 16x16 tile (256 threads,
the "tile" path), or an 8x4 part of it (32 threads, one warp: the "warp" path, where every block-wide
reduction below is a warp's shuffle reduction, and each warp starts its walk at its own deepest
contributor and skips a Gaussian none of its pixels uses, as gsplat's backward does; the batch still
goes through shared memory):

* forward: the block walks its tile's depth-sorted list in batches of as many entries as it has
  threads; each thread loads one entry of the batch (2D mean, conic, opacity, depth, slope and id)
  into shared memory, then every thread blends the whole batch at its pixel from there. A block
  reduction of the "done" flags before each batch (``__syncthreads_count``) ends the walk once every
  pixel of the block is saturated (T would fall below TRANSMITTANCE_MIN) or outside the image.
  Features are summed in registers (a vector of the channel count) and written once.
* backward: the block walks back to front, from the last entry any of its pixels used, each pixel
  from its own last contributor (``n_walked``), recovering T_i = T_{i+1} / (1 - alpha_i) from the
  final transmittance and carrying R_i = sum_{j>i} w_j (v . f_j) + T_final (v . bg), so that
  dL/dalpha_i = T_i (v . f_i) - R_i / (1 - alpha_i). Each Gaussian's gradients (2D mean, conic,
  opacity, depth, slope, features, plus a count of the pixels that used it) are reduced across the
  block, and one thread adds them to global memory where some pixel used it; a warp-sized block first
  reduces a flag and skips the Gaussians none of its pixels used.

The channel count C and the block shape are compile-time here (register vectors), so the kernels are
built per (C, block) by ``forward_kernel(C, block)`` / ``backward_kernel(C, block)``. Launch with
``wp.launch_tiled(dim=num_tiles * blocks_per_tile(block), block_dim=block_threads(block))``; on the CPU
that needs ``wp.config.enable_cpu_blocks`` (cooperative fibers).
"""

import functools

import warp as wp

from .constants import TILE_SIZE, TRANSMITTANCE_MIN
from .rasterize_common import (SplatGrads, SplatList, splat_alpha_at, splat_alpha_vjp, splat_depth,
                               splat_depth_vjp)

TILE_BLOCK = (TILE_SIZE, TILE_SIZE)  # the "tile" path: one block of 256 threads a tile
WARP_BLOCK = (8, 4)  # the "warp" path: one warp of 32 threads an 8x4 part of a tile (8 a tile)
WARP_THREADS = 32
BLOCK_SIZE = TILE_SIZE * TILE_SIZE  # threads of a TILE_BLOCK
_TILE = wp.constant(TILE_SIZE)
_T_MIN = wp.constant(TRANSMITTANCE_MIN)
# one list entry as the block keeps it in shared memory:
# mean x, y | conic a, b, c | opacity | centre depth z_c | inverse-depth slope x, y
splat_record = wp.types.vector(length=9, dtype=wp.float32)
NUM_PARAM_GRADS = 10  # the backward's reduced vector: 9 parameter gradients and a pixel count, then C features
_USED = wp.constant(9)  # the count's entry


def check_block(block) -> tuple[int, int]:
    """``block`` as (width, height) if it tiles a TILE_SIZE tile; ``ValueError`` naming it otherwise."""
    bw, bh = block
    if bw < 1 or bh < 1 or TILE_SIZE % bw or TILE_SIZE % bh:
        raise ValueError(f"block must divide the {TILE_SIZE}x{TILE_SIZE} tile, got {block!r}")
    return int(bw), int(bh)


def block_threads(block) -> int:
    """Threads of a block of shape ``block`` (one a pixel)."""
    bw, bh = check_block(block)
    return bw * bh


def blocks_per_tile(block) -> int:
    """Blocks of shape ``block`` that cover one tile."""
    bw, bh = check_block(block)
    return (TILE_SIZE // bw) * (TILE_SIZE // bh)


@functools.lru_cache(maxsize=None)
def block_pixel_func(block):
    """``block_pixel(b, lane, tiles_x) -> (px, py, tile)``: the pixel of thread ``lane`` of block ``b``
    and the tile whose list it walks (blocks row-major within a tile, threads row-major in a block)."""
    bw, bh = check_block(block)
    per_row, per_tile = TILE_SIZE // bw, blocks_per_tile(block)

    def block_pixel(b: int, lane: int, tiles_x: int):
        tile = b / per_tile
        part = b - tile * per_tile
        ty = tile / tiles_x
        px = (tile - ty * tiles_x) * _TILE + (part % per_row) * bw + lane % bw
        py = ty * _TILE + (part / per_row) * bh + lane / bw
        return px, py, tile

    return wp.func(block_pixel, module="unique")


@wp.func
def load_record(s: SplatList, k: int, end: int):
    """List entry ``k`` of ``s`` as (record, Gaussian id); (zeros, -1) past ``end``."""
    if k >= end:
        return splat_record(), -1
    g = s.gaussian_ids[k]
    m = s.means2d[g]
    cn = s.conics[g]
    sl = s.depth_slopes[g]
    return splat_record(m[0], m[1], cn[0], cn[1], cn[2], s.opacities[g], s.depths[g], sl[0], sl[1]), g


@wp.func
def record_conic(r: splat_record):
    return wp.vec3(r[2], r[3], r[4])


@wp.func
def record_slope(r: splat_record):
    return wp.vec2(r[7], r[8])


@functools.lru_cache(maxsize=None)
def forward_kernel(C: int, block=TILE_BLOCK):
    """The tiled forward for C channels and blocks of shape ``block`` (built and cached per both)."""
    vecC = wp.types.vector(length=C, dtype=wp.float32)
    NT = block_threads(block)  # threads per block = list entries per batch
    block_pixel = block_pixel_func(block)

    def rasterize_fwd_tiled(
        s: SplatList,
        features: wp.array(dtype=vecC),  # [N] the features of s as vectors
        background: wp.array(dtype=vecC),  # [1]
        height: int,
        # outputs
        out_features: wp.array(dtype=vecC),  # [H*W]
        out_depth: wp.array(dtype=float),  # [H*W]
        out_alpha: wp.array(dtype=float),  # [H*W]
        final_T: wp.array(dtype=float),  # [H*W]
        n_walked: wp.array(dtype=int),  # [H*W]
    ):
        b, lane = wp.tid()
        px, py, tile = block_pixel(b, lane, s.tiles_x)
        inside = px < s.width and py < height
        start = s.tile_ranges[tile, 0]
        count = s.tile_ranges[tile, 1] - start
        fx = float(px) + 0.5
        fy = float(py) + 0.5

        acc = vecC()
        T = float(1.0)
        depth = float(0.0)
        walked = int(0)
        done = int(0)
        if not inside:
            done = 1
        batch = wp.tile_zeros(shape=NT, dtype=splat_record, storage="shared")
        batch_ids = wp.tile_zeros(shape=NT, dtype=int, storage="shared")
        b0 = int(0)
        while b0 < count:
            # every pixel saturated: stop (also the barrier before the batch is overwritten)
            if wp.tile_sum(wp.tile(done))[0] == NT:
                break
            rec, gid = load_record(s, start + b0 + lane, start + count)
            batch[lane] = rec
            batch_ids[lane] = gid  # (each assignment ends with a block barrier)
            if done == 0:
                for j in range(wp.min(NT, count - b0)):
                    r = batch[j]
                    dx = fx - r[0]
                    dy = fy - r[1]
                    alpha = splat_alpha_at(record_conic(r), r[5], dx, dy)
                    if alpha == 0.0:  # skipped at this pixel
                        continue
                    next_T = T * (1.0 - alpha)
                    if next_T < _T_MIN:
                        done = 1
                        break
                    w = alpha * T
                    acc += w * features[batch_ids[j]]
                    depth += w * splat_depth(r[6], record_slope(r), dx, dy)
                    T = next_T
                    walked = b0 + j + 1
            b0 += NT

        if inside:
            pix = py * s.width + px
            out_features[pix] = acc + T * background[0]
            out_depth[pix] = depth
            out_alpha[pix] = 1.0 - T
            final_T[pix] = T
            n_walked[pix] = walked

    return wp.kernel(rasterize_fwd_tiled, enable_backward=False, module="unique")


@functools.lru_cache(maxsize=None)
def backward_kernel(C: int, block=TILE_BLOCK):
    """The tiled backward for C channels and blocks of shape ``block`` (built and cached per both)."""
    vecC = wp.types.vector(length=C, dtype=wp.float32)
    NT = block_threads(block)
    block_pixel = block_pixel_func(block)
    # a warp-sized block first asks (one shuffle reduction) whether any of its pixels used a Gaussian and
    # skips it if none did; a tile-sized block, where nearly every entry is used by some pixel, sums at once
    skip_unused = NT <= WARP_THREADS
    vecG = wp.types.vector(length=NUM_PARAM_GRADS + C, dtype=wp.float32)

    def rasterize_bwd_tiled(
        s: SplatList,
        features: wp.array(dtype=vecC),  # [N]
        background: wp.array(dtype=vecC),  # [1]
        height: int,
        final_T: wp.array(dtype=float),  # [H*W] forward outputs
        n_walked: wp.array(dtype=int),  # [H*W]
        v_out_features: wp.array(dtype=vecC),  # [H*W] output gradients
        v_out_depth: wp.array(dtype=float),
        v_out_alpha: wp.array(dtype=float),
        v: SplatGrads,  # output
    ):
        b, lane = wp.tid()
        px, py, tile = block_pixel(b, lane, s.tiles_x)
        start = s.tile_ranges[tile, 0]
        fx = float(px) + 0.5
        fy = float(py) + 0.5

        walked = int(0)
        T = float(1.0)
        vF = vecC()
        vd = float(0.0)
        va = float(0.0)
        if px < s.width and py < height:
            pix = py * s.width + px
            walked = n_walked[pix]
            T = final_T[pix]
            vF = v_out_features[pix]
            vd = v_out_depth[pix]
            va = v_out_alpha[pix]
        R = T * wp.dot(vF, background[0])
        last = wp.tile_max(wp.tile(walked))[0]  # list entries any pixel of the block used

        batch = wp.tile_zeros(shape=NT, dtype=splat_record, storage="shared")
        batch_ids = wp.tile_zeros(shape=NT, dtype=int, storage="shared")
        b0 = ((last + NT - 1) / NT - 1) * NT  # first entry of the last batch (< 0: none)
        while b0 >= 0:
            rec, gid = load_record(s, start + b0 + lane, start + last)
            batch[lane] = rec
            batch_ids[lane] = gid
            n = wp.min(NT, last - b0)
            for jj in range(n):
                j = n - 1 - jj
                g = batch_ids[j]  # read by every thread before the barrier below
                grad = vecG()
                if b0 + j < walked:
                    r = batch[j]
                    dx = fx - r[0]
                    dy = fy - r[1]
                    cn = record_conic(r)
                    alpha = splat_alpha_at(cn, r[5], dx, dy)
                    if alpha > 0.0:  # a contributor of this pixel
                        T = T / (1.0 - alpha)  # the transmittance before it
                        w = alpha * T
                        slope = record_slope(r)
                        vf = vd * splat_depth(r[6], slope, dx, dy) + va + wp.dot(vF, features[g])
                        v_alpha = T * vf - R / (1.0 - alpha)
                        R += w * vf
                        vz = splat_depth_vjp(r[6], slope, dx, dy, w * vd)
                        ga = splat_alpha_vjp(cn, r[5], alpha, dx, dy, v_alpha)
                        grad[0] = ga[1] - vz[3]  # d = pixel - mean
                        grad[1] = ga[2] - vz[4]
                        grad[2] = ga[3]
                        grad[3] = ga[4]
                        grad[4] = ga[5]
                        grad[5] = ga[0]
                        grad[6] = vz[0]
                        grad[7] = vz[1]
                        grad[8] = vz[2]
                        grad[_USED] = 1.0
                        for c in range(C):
                            grad[NUM_PARAM_GRADS + c] = w * vF[c]
                # the block's reduction (also the barrier before the batch is overwritten), skipped
                # after a reduction of the flag where none of a warp-sized block's pixels used it;
                # one thread's atomics where some pixel did
                any_used = float(1.0)
                if wp.static(skip_unused):
                    any_used = wp.tile_max(wp.tile(grad[_USED]))[0]
                if any_used > 0.0:
                    total = wp.tile_sum(wp.tile(grad, preserve_type=True))[0]
                    if lane == 0 and total[_USED] > 0.0:
                        wp.atomic_add(v.means2d, g, wp.vec2(total[0], total[1]))
                        wp.atomic_add(v.conics, g, wp.vec3(total[2], total[3], total[4]))
                        wp.atomic_add(v.opacities, g, total[5])
                        wp.atomic_add(v.depths, g, total[6])
                        wp.atomic_add(v.depth_slopes, g, wp.vec2(total[7], total[8]))
                        for c in range(C):
                            wp.atomic_add(v.features, g, c, total[NUM_PARAM_GRADS + c])
            b0 -= NT

    return wp.kernel(rasterize_bwd_tiled, enable_backward=False, module="unique")

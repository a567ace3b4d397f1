"""Warp kernels of warpsplat: pure functions over ``wp.array``s, no torch, no files.

Installed as ``warpsplat.kernels``. One module per stage: ``projection`` (EWA splatting, forward and
backward), ``binning`` (tile keys, radix sort, tile ranges), ``rasterize_forward``,
``rasterize_backward`` (one thread per pixel, the CPU path), ``rasterize_tiled`` (one block per image
tile, shared memory, the CUDA path), plus the mapping and simulation kernels.
"""

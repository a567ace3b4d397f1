"""Warp kernels of warpsplat: pure functions over ``wp.array``s, no torch, no files.

Installed as ``warpsplat.kernels``. One module per stage: ``projection`` (EWA splatting, forward and
backward), ``binning`` (tile keys, radix sort, tile ranges), ``rasterize_forward``,
``rasterize_backward``, plus the mapping and simulation kernels.
"""

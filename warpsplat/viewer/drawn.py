"""When is a map drawn in a screenshot? When enough pixels carry the map's own colours, in the scene
area (left of viser's control panel) and unlike the page drawn with no map."""

from __future__ import annotations

import numpy as np

from .scene import Splats

PANEL_FRACTION = 0.7  # the left part of the page is the 3-D canvas (viser's panel sits on the right)
COLOUR_TOLERANCE = 40  # per channel, 0-255: a pixel "has" a map colour this close to it
MIN_MAP_PIXELS = 0.02  # fraction of the canvas that must show map colours


def map_pixel_fraction(img: np.ndarray, colours: np.ndarray) -> float:
    """Fraction of canvas pixels within ``COLOUR_TOLERANCE`` of one of ``colours [C, 3]`` (uint8).  # img [H, W, 3]"""
    canvas = img[:, : int(img.shape[1] * PANEL_FRACTION)].reshape(-1, 3).astype(np.int16)
    canvas = canvas[:: max(1, len(canvas) // 40000)]  # a sample is enough
    near = (np.abs(canvas[:, None, :] - colours[None].astype(np.int16)).max(-1) <= COLOUR_TOLERANCE).any(1)
    return float(near.mean())


def distinct_colours(splats: Splats, count: int = 24) -> np.ndarray:
    """Up to ``count`` colours typical of the map (uint8), from its most opaque splats.  # -> [C, 3]"""
    order = np.argsort(-splats.opacity)[: max(count * 50, 1)]
    rgb = (splats.rgb[order] * 255).round().astype(np.uint8)
    q = np.unique(rgb // 16, axis=0, return_counts=True)
    top = q[0][np.argsort(-q[1])[:count]]
    return (top * 16 + 8).astype(np.uint8)


def drawn_predicate(splats: Splats, min_fraction: float = MIN_MAP_PIXELS):
    """``until(img)`` for :meth:`~.browser.Chromium.screenshot`: the map's colours cover ``min_fraction``
    of the canvas (a white page shows none of a lunar map's greys below 248)."""
    colours = distinct_colours(splats)
    colours = colours[colours.max(1) < 240]  # the page's own white is no map colour
    return lambda img: len(colours) > 0 and map_pixel_fraction(img, colours) >= min_fraction

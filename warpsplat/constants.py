"""Every constant of warpsplat, in one place.

Rasterization constants live in :mod:`warpsplat.kernels.constants` (the kernels need them without
importing the library) and are re-exported here.
"""

from warpsplat.kernels.constants import (  # noqa: F401  (re-exported)
    ALPHA_MAX,
    ALPHA_MIN,
    BLUR_2D,
    FAR_PLANE,
    FOV_CLAMP,
    NEAR_PLANE,
    TILE_SIZE,
    TRANSMITTANCE_MIN,
)

# Semantic classes of the lunar scenes, in this order (K = 6).
CLASS_NAMES = ("regolith", "rock", "sky", "rover", "human", "lander")
NUM_CLASSES = len(CLASS_NAMES)
REGOLITH, ROCK, SKY, ROVER, HUMAN, LANDER = range(NUM_CLASSES)
# One display colour per class (RGB uint8), for label images and plots.
CLASS_COLORS = (
    (150, 150, 150),  # regolith
    (200, 90, 40),  # rock
    (0, 0, 0),  # sky
    (40, 120, 220),  # rover
    (240, 220, 30),  # human
    (60, 200, 90),  # lander
)

# Tolerance of the rigid-transform check on poses (orthonormality and det = +1).
RIGID_TOLERANCE = 1.0e-4

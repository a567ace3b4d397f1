"""The synthetic lunar world: procedural terrain, rocks and objects rendered with Warp ray casting.

``simulate(preset_or_config, out_dir, seed=0)`` writes a traverse data set with ground truth,
``simulate_spirals(...)`` the spirals training set; ``warpsplat.dataset`` reads them back.
"""

from .config import (CameraConfig, GroundTruthConfig, ObjectsConfig, RenderConfig, RockConfig,  # noqa: F401
                     SimConfig, SpiralsConfig, TerrainConfig, TraverseConfig, WorldConfig)
from .presets import PRESET_NAMES, preset, spirals_preset  # noqa: F401
from .simulate import simulate  # noqa: F401
from .spirals import simulate_spirals  # noqa: F401

"""The synthetic lunar world: procedural terrain, rocks and objects rendered with Warp ray casting.

``simulate(preset_or_config, out_dir, seed=0)`` writes a traverse data set with ground truth,
``simulate_spirals(...)`` the spirals training set; ``warpsplat.dataset`` reads them back.
"""

from ..lazy import lazy_exports

lazy_exports(__name__, {  # submodule: the names it gives, imported on first use
    ".config": "CameraConfig GroundTruthConfig ObjectsConfig RenderConfig RockConfig SimConfig SpiralsConfig "
               "TerrainConfig TraverseConfig WorldConfig",
    ".presets": "PRESET_NAMES preset spirals_preset",
    ".simulate": "simulate",
    ".spirals": "simulate_spirals",
})

"""Incremental semantic 3DGS mapping: the map, the front-end, the optimiser, the baseline."""

from ..lazy import lazy_exports

lazy_exports(__name__, {  # submodule: the names it gives, imported on first use
    ".background": "BackgroundOptimizer",
    ".baseline": "PointCloudMapper",
    ".config": "LearningRates LossConfig MapperConfig PruneConfig",
    ".gaussian_map": "PARAM_NAMES GaussianMap attach_optimizer remap_optimizer_state",
    ".keyframes": "KeyframeBuffer",
    ".losses": "LossTarget dense_and_empty_masks total_loss",
    ".mapper": "Mapper render_map",
    ".neighbours": "knn_mean_distance",
    ".pointcloud": "SemanticPointCloud",
    ".voxel_hash": "VoxelHashSet",
})

"""Incremental semantic 3DGS mapping: the map, the front-end, the optimiser, the baseline."""

from .background import BackgroundOptimizer  # noqa: F401
from .baseline import PointCloudMapper  # noqa: F401
from .config import LearningRates, MapperConfig, PruneConfig  # noqa: F401
from .gaussian_map import PARAM_NAMES, GaussianMap, attach_optimizer, remap_optimizer_state  # noqa: F401
from .keyframes import KeyframeBuffer  # noqa: F401
from .losses import LossConfig, LossTarget, dense_and_empty_masks, total_loss  # noqa: F401
from .mapper import Mapper, render_map  # noqa: F401
from .neighbours import knn_mean_distance  # noqa: F401
from .pointcloud import SemanticPointCloud  # noqa: F401
from .voxel_hash import VoxelHashSet  # noqa: F401

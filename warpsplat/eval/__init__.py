"""Evaluation: depth, segmentation and surface metrics, and the Lunar Autonomy Challenge map score."""

from ..dem import Dem  # noqa: F401  (the height grids the surface metrics take)
from .depth_metrics import DepthAccumulator, DepthScores, FpsTimer, depth_scores  # noqa: F401
from .segmentation_metrics import (SegmentationAccumulator, SegmentationScores, confusion_matrix,  # noqa: F401
                                   scores_from_confusion)
from .surface_metrics import (LacMapScore, SurfaceReport, SurfaceScores, lac_map_score,  # noqa: F401
                              nearest_distances, surface_scores)

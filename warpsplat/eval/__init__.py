"""Evaluation: depth, segmentation and surface metrics, and the Lunar Autonomy Challenge map score."""

from .depth_metrics import DepthAccumulator, DepthScores, FpsTimer, depth_scores  # noqa: F401
from .segmentation_metrics import (SegmentationAccumulator, SegmentationScores, confusion_matrix,  # noqa: F401
                                   scores_from_confusion)
from .surface_metrics import (DemGrid, LacMapScore, SurfaceReport, SurfaceScores, lac_map_score,  # noqa: F401
                              nearest_distances, surface_scores)

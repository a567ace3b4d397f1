"""Evaluation: depth, segmentation and surface metrics, and the Lunar Autonomy Challenge map score."""

from ..lazy import lazy_exports

lazy_exports(__name__, {  # submodule: the names it gives, imported on first use
    "..dem": "Dem",
    ".depth_metrics": "DepthAccumulator DepthScores FpsTimer depth_scores",
    ".segmentation_metrics": "SegmentationAccumulator SegmentationScores confusion_matrix scores_from_confusion",
    ".surface_metrics": "LacMapScore SurfaceReport SurfaceScores lac_map_score nearest_distances surface_scores",
})

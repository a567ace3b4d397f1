"""Perception front-ends: depth estimators and semantic sources, behind small interfaces."""

from ..lazy import lazy_exports

lazy_exports(__name__, {  # submodule: the names it gives, imported on first use
    ".depth": "DEPTH_ESTIMATORS BMDepth DepthEstimator GroundTruthDepth SGBMDepth depth_source make_depth_estimator",
    ".semantic_base": "Semantics SemanticSource",
    ".semantics": "SEMANTIC_SOURCES GroundTruthSemantics make_semantic_source",
})

"""Perception front-ends: depth estimators and semantic sources, behind small interfaces."""

from .depth import DEPTH_ESTIMATORS, DepthEstimator, GroundTruthDepth, SGBMDepth, make_depth_estimator  # noqa: F401
from .semantics import (SEMANTIC_SOURCES, GroundTruthSemantics, Semantics, SemanticSource,  # noqa: F401
                        make_semantic_source)

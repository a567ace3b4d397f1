"""Perception front-ends: depth estimators and semantic sources, behind small interfaces."""

from .depth import (DEPTH_ESTIMATORS, BMDepth, DepthEstimator, GroundTruthDepth, SGBMDepth,  # noqa: F401
                    depth_source, make_depth_estimator)
from .semantic_base import Semantics, SemanticSource  # noqa: F401
from .semantics import SEMANTIC_SOURCES, GroundTruthSemantics, make_semantic_source  # noqa: F401

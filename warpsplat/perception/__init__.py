"""Perception front-ends: depth estimators and semantic sources, behind small interfaces."""

from .depth import (DEPTH_ESTIMATORS, BMDepth, DepthEstimator, GroundTruthDepth, SGBMDepth,  # noqa: F401
                    depth_source, make_depth_estimator)
from .semantics import (SEMANTIC_SOURCES, GroundTruthSemantics, Semantics, SemanticSource,  # noqa: F401
                        make_semantic_source)

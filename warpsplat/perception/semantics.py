"""Semantic sources of the mapping front-end: ``source(frame) -> Semantics(labels [H, W], probs [H, W, K])``.

- :class:`GroundTruthSemantics` (``"gt"``): the frame's label image, as labels and one-hot probabilities.
- segmentation models (:mod:`warpsplat.perception.segmentation.source`): ``"model:DIR"`` for any model
  directory, ``"manet"`` for the model that ships in the package (registered when its files are there).

:func:`make_semantic_source` builds one by name (the CLI's ``--semantics`` choices). A source whose
``has_probabilities`` is True gives the mapper its probabilities (not only the argmax).
"""

from __future__ import annotations

import torch

from ..frame import Frame
from .segmentation.source import ModelSemantics, ShippedSemantics
from .semantic_base import Semantics, SemanticSource
from .source_names import MODEL_PREFIX, check_semantic_source, shipped_model_available  # noqa: F401


class GroundTruthSemantics(SemanticSource):
    """The frame's ground-truth labels (``frame.labels``) with one-hot probabilities."""

    name = "gt"
    needs = ("labels",)

    def __call__(self, frame: Frame) -> Semantics:
        if not isinstance(frame, Frame):
            raise TypeError(f"frame must be a warpsplat.frame.Frame, got {type(frame).__name__}")
        labels = frame.labels
        if labels is None:
            raise ValueError(f"frame {frame.index}: labels is None (the 'gt' semantic source needs ground-truth labels)")
        if tuple(labels.shape) != (frame.height, frame.width) or labels.dtype != torch.uint8:
            raise ValueError(
                f"frame {frame.index}: labels must be uint8 of shape {(frame.height, frame.width)}, "
                f"got {labels.dtype} {tuple(labels.shape)}"
            )
        if labels.numel() and int(labels.max()) >= self.num_classes:
            raise ValueError(f"frame {frame.index}: labels holds class {int(labels.max())} >= num_classes={self.num_classes}")
        probs = torch.nn.functional.one_hot(labels.long(), self.num_classes).to(torch.float32)
        return Semantics(labels=labels, probs=probs)


SEMANTIC_SOURCES: dict[str, type[SemanticSource]] = {cls.name: cls for cls in (GroundTruthSemantics,)}

if shipped_model_available():
    SEMANTIC_SOURCES[ShippedSemantics.name] = ShippedSemantics


def make_semantic_source(name: str, **options) -> SemanticSource:
    """The semantic source called ``name`` (one of :data:`SEMANTIC_SOURCES`, or ``"model:DIR"`` for the
    segmentation model in directory DIR), built with ``options``."""
    check_semantic_source(name)
    if name in SEMANTIC_SOURCES:
        return SEMANTIC_SOURCES[name](**options)
    return ModelSemantics(name[len(MODEL_PREFIX):], **options)

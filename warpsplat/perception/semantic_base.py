"""The semantic-source interface: ``source(frame) -> Semantics(labels [H, W], probs [H, W, K])``, which
every source (:mod:`warpsplat.perception.semantics`, :mod:`warpsplat.perception.segmentation.source`)
implements."""

from __future__ import annotations

import abc
from dataclasses import dataclass

import torch

from ..constants import NUM_CLASSES
from ..frame import Frame


@dataclass(frozen=True)
class Semantics:
    """Per-pixel classes of one frame (class ids as in :data:`warpsplat.constants.CLASS_NAMES`)."""

    labels: torch.Tensor  # [H, W] uint8, the most likely class
    probs: torch.Tensor  # [H, W, K] float32, class probabilities (sum to 1 over K)


class SemanticSource(abc.ABC):
    """Per-pixel semantics of a frame's left camera: ``__call__(frame) -> Semantics``."""

    name: str = ""
    needs: tuple = ()  # the frame parts besides rgb it reads ("labels"): data sets must hold them
    has_probabilities: bool = False  # the probabilities carry a confidence (not one-hot): the mapper keeps them

    def __init__(self, num_classes: int = NUM_CLASSES):
        if not isinstance(num_classes, int) or not 1 <= num_classes <= 256:
            raise ValueError(f"num_classes must be an int in [1, 256], got {num_classes!r}")
        self.num_classes = num_classes

    @abc.abstractmethod
    def __call__(self, frame: Frame) -> Semantics: ...

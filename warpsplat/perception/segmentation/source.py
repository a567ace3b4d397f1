"""Semantic sources backed by a segmentation model directory (registered in :mod:`warpsplat.perception.semantics`).

- :class:`ModelSemantics` (``"model:DIR"``): any model directory written by ``warpsplat train-seg``
  (or :meth:`~.model.SegmentationModel.save`);
- :class:`ShippedSemantics` (``"manet"``): the model that ships inside the package
  (:data:`SHIPPED_MODEL_DIR`, registered only when its files are there).

Both return the labels (argmax) and the softmax probabilities, on the CPU; :meth:`ModelSemantics.batch`
runs a list of frames as one batch on the model's device (the GPU when there is one).
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import torch

from ..._warp import default_device
from ...constants import NUM_CLASSES, SEG_MODEL
from ...frame import Frame
from ..semantic_base import Semantics, SemanticSource
from ..source_names import MODEL_PREFIX, packaged_model, shipped_model_available  # noqa: F401  (re-exported)
from .model import SegmentationModel

SHIPPED_MODEL_NAME = SEG_MODEL
SHIPPED_MODEL_DIR = packaged_model(SEG_MODEL)  # warpsplat/perception/models/manet


class ModelSemantics(SemanticSource):
    """The segmentation model in ``model_dir``, on ``device`` (default: CUDA when available)."""

    name = "model"
    has_probabilities = True

    def __init__(self, model_dir, device: Optional[str] = None, num_classes: int = NUM_CLASSES):
        super().__init__(num_classes)
        if not isinstance(model_dir, (str, Path)) or not str(model_dir):
            raise TypeError(f"model_dir must be a path, got {model_dir!r}")
        self.model_dir = Path(model_dir)
        self.model = SegmentationModel.load(self.model_dir, device or default_device())
        if self.model.num_classes != num_classes:
            raise ValueError(f"{self.model_dir}: the model has {self.model.num_classes} classes, "
                             f"not num_classes={num_classes}")

    def __call__(self, frame: Frame) -> Semantics:
        return self.batch([frame])[0]

    def batch(self, frames: list) -> list[Semantics]:
        """The semantics of several frames of one image size, in one batch."""
        if not isinstance(frames, (list, tuple)) or not frames:
            raise ValueError("frames must be a non-empty list of Frame")
        for f in frames:
            if not isinstance(f, Frame):
                raise TypeError(f"frame must be a warpsplat.frame.Frame, got {type(f).__name__}")
        sizes = {tuple(f.rgb.shape) for f in frames}
        if len(sizes) != 1:
            raise ValueError(f"frames must share one image size, got {sorted(sizes)}")
        probs = self.model.probabilities(torch.stack([f.rgb for f in frames])).cpu()  # [B, H, W, K]
        labels = probs.argmax(-1).to(torch.uint8)
        return [Semantics(labels=labels[i], probs=probs[i]) for i in range(len(frames))]


class ShippedSemantics(ModelSemantics):
    """The package's default model (:data:`SHIPPED_MODEL_DIR`)."""

    name = SHIPPED_MODEL_NAME

    def __init__(self, device: Optional[str] = None, num_classes: int = NUM_CLASSES):
        super().__init__(SHIPPED_MODEL_DIR, device, num_classes)

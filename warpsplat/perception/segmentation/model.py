"""A segmentation model: a zoo network with its card, and the model directory it lives in.

A model directory holds ``model.safetensors`` (the network's weights, fp16 or fp32) and ``card.json``
(:mod:`..model_card`, kind ``segmentation``): architecture, encoder, classes, input size, normalisation, the weights' dtype, size and SHA-256, and
what the trainer adds (training data and seed, command, validation and test scores, device).
:meth:`SegmentationModel.load` checks the card, the checksum and every tensor's name and shape, and
raises ``ValueError`` / ``FileNotFoundError`` naming the file that is missing, corrupt, truncated or
does not match.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path
from typing import Optional

import torch
import torch.nn.functional as F

from ...constants import CLASS_NAMES, NUM_CLASSES, SEG_MEAN, SEG_STD, SEG_WEIGHTS_FILE
from .. import model_card
from ..model_card import CARD_FILE, check_weights, write_card
from .zoo import build_network, check_arch, default_encoder

WEIGHTS_FILE = SEG_WEIGHTS_FILE
KIND = "segmentation"  # the card's kind (:mod:`..model_card`)
_DTYPES = {"float16": torch.float16, "float32": torch.float32}
# Training, validation and inference compute in bf16 on CUDA: fp16's range (65504) is too small for
# MANet's attention energies (88k on a 1024x768 frame after 14 GPU minutes of training: inf, then NaN).
AUTOCAST_DTYPE = torch.bfloat16


def conv_memory_format(device) -> torch.memory_format:
    """The layout the segmentation networks run in on ``device``: channels_last on CUDA (the convolutions'
    fast layout: MANet, batch 32 at 512x384, bf16, on an H100 trained at 669 images/s against 262
    contiguous, ``benchmarks/bench_train_throughput.py``), contiguous on the CPU."""
    return torch.channels_last if torch.device(device).type == "cuda" else torch.contiguous_format


def autocast_enabled(device: torch.device, enabled: bool = True) -> bool:
    """Whether the segmentation networks compute in mixed precision on ``device`` (CUDA only)."""
    return enabled and device.type == "cuda"


def autocast(device: torch.device, enabled: bool = True):
    """The segmentation networks' mixed precision: bf16 autocast on CUDA, nothing on the CPU."""
    return torch.autocast(device.type, dtype=AUTOCAST_DTYPE, enabled=autocast_enabled(device, enabled))


def _check_size(input_size) -> Optional[tuple[int, int]]:
    if input_size is None:
        return None
    if (not isinstance(input_size, (tuple, list)) or len(input_size) != 2
            or not all(isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in input_size)):
        raise ValueError(f"input_size must be None or (width, height) in px, got {input_size!r}")
    return int(input_size[0]), int(input_size[1])


def as_image_batch(images, num_channels: int = 3) -> torch.Tensor:
    """RGB images as a float ``[B, 3, H, W]`` batch in [0, 1], checked.  # [H, W, 3] / [B, H, W, 3] uint8 or float"""
    if not isinstance(images, torch.Tensor):
        raise TypeError(f"images must be a torch.Tensor, got {type(images).__name__}")
    if images.dim() == 2 or (images.dim() in (3, 4) and images.shape[-1] == 1):
        raise ValueError(f"images must be RGB ([H, W, 3] or [B, H, W, 3]), got a grey image {tuple(images.shape)}")
    if images.dim() not in (3, 4) or images.shape[-1] != num_channels:
        raise ValueError(f"images must be [H, W, 3] or [B, H, W, 3] (3 channels, last), got {tuple(images.shape)}")
    if images.numel() == 0:
        raise ValueError(f"images is empty {tuple(images.shape)}")
    batch = images if images.dim() == 4 else images[None]
    if batch.dtype == torch.uint8:
        batch = batch.float() / 255.0
    elif batch.dtype.is_floating_point:
        if not bool(torch.isfinite(batch).all()):
            raise ValueError("images holds NaN or inf values")
        batch = batch.float()
    else:
        raise TypeError(f"images must be uint8 (0-255) or float (0-1), got {images.dtype}")
    return batch.permute(0, 3, 1, 2).contiguous()


class SegmentationModel(torch.nn.Module):
    """A zoo network (``arch``, ``encoder``, ``num_classes``, ``arch_options``) with its card.

    ``input_size`` (width, height), when given, is the size the model was trained at:
    :meth:`probabilities` resizes images to it and the probabilities back.
    """

    def __init__(self, arch: str = "manet", encoder: Optional[str] = None, num_classes: int = NUM_CLASSES,
                 encoder_weights: Optional[str] = None, arch_options: Optional[dict] = None,
                 input_size=None, card: Optional[dict] = None):
        super().__init__()
        arch = check_arch(arch)
        encoder = default_encoder(arch) if encoder is None else encoder
        self.net = build_network(arch, encoder, num_classes, encoder_weights, arch_options)
        self.config = {"arch": arch, "encoder": encoder, "num_classes": num_classes,
                       "arch_options": dict(arch_options or {}), "input_size": _check_size(input_size)}
        self.encoder_weights = encoder_weights
        self.card = dict(card or {})

    @property
    def num_classes(self) -> int:
        return self.config["num_classes"]

    @property
    def input_size(self) -> Optional[tuple[int, int]]:
        return self.config["input_size"]

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        """Logits.  # [B, 3, H, W] float in [0, 1] -> [B, K, H, W]"""
        return self.net(images)

    @torch.no_grad()
    def probabilities(self, images) -> torch.Tensor:
        """Softmax class probabilities of RGB images (uint8 or float in [0, 1], channels last), on the
        model's device, at ``input_size`` when set, in the device's layout (:func:`conv_memory_format`:
        the first call on CUDA moves the weights to channels_last) and precision (:func:`autocast`).
        # [B, H, W, 3] or [H, W, 3] -> [B, H, W, K] float32"""
        device = next(self.parameters()).device
        x = as_image_batch(images).to(device)
        H, W = x.shape[-2:]
        size = self.input_size
        if size is not None and (W, H) != size:
            x = F.interpolate(x, size=(size[1], size[0]), mode="bilinear", align_corners=False, antialias=True)
        layout = conv_memory_format(device)
        self.use_memory_format(layout)
        x = x.contiguous(memory_format=layout)
        with autocast(device):
            logits = self(x).float()
        if autocast_enabled(device) and not bool(torch.isfinite(logits).all()):
            warnings.warn(f"segmentation: non-finite logits under {AUTOCAST_DTYPE} autocast; "
                          "this batch recomputed in float32", RuntimeWarning, stacklevel=2)
            logits = self(x.float()).float()
        if logits.shape[-2:] != (H, W):
            logits = F.interpolate(logits, size=(H, W), mode="bilinear", align_corners=False)
        return logits.softmax(dim=1).permute(0, 2, 3, 1).contiguous()

    def use_memory_format(self, memory_format: torch.memory_format) -> "SegmentationModel":
        """Keep the convolution weights in ``memory_format`` (a no-op when they are already)."""
        weight = next((p for p in self.parameters() if p.dim() == 4), None)
        if weight is not None and not weight.is_contiguous(memory_format=memory_format):
            self.to(memory_format=memory_format)
        return self

    # -- model directory ---------------------------------------------------------------------

    def save(self, directory, dtype: torch.dtype = torch.float16, **card) -> Path:
        """Write the weights (``dtype``) and the card (this model's, updated with ``card``) to ``directory``."""
        from safetensors.torch import save_file

        names = {v: k for k, v in _DTYPES.items()}
        if dtype not in names:
            raise ValueError(f"dtype must be torch.float16 or torch.float32, got {dtype}")
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        state = {k: v.detach().to("cpu", dtype if v.is_floating_point() else v.dtype).contiguous()
                 for k, v in self.net.network.state_dict().items()}
        weights = directory / WEIGHTS_FILE
        tmp = weights.with_name(weights.name + ".tmp")
        save_file(state, str(tmp))
        os.replace(tmp, weights)
        self.card.update(card)
        fields = {**self.config, "encoder_weights_at_init": self.encoder_weights,
                  "classes": list(CLASS_NAMES[:self.num_classes]),
                  "normalisation": {"input": "RGB in [0, 1]", "mean": list(SEG_MEAN), "std": list(SEG_STD),
                                    "padding": f"replicate to a multiple of {self.net.pad_multiple} px "
                                               f"(at least {self.net.min_size} px)"}, **self.card}
        write_card(directory, KIND, WEIGHTS_FILE, names[dtype], sum(p.numel() for p in self.parameters()), fields)
        return directory

    @classmethod
    def load(cls, directory, device="cpu") -> "SegmentationModel":
        """The model saved in ``directory`` (float32, eval mode, on ``device``); errors name the bad file."""
        directory = Path(directory)
        if not directory.is_dir():
            raise FileNotFoundError(f"{directory}: no segmentation model directory there")
        card = read_card(directory / CARD_FILE)
        try:
            model = cls(card["arch"], card["encoder"], card["num_classes"], None, card.get("arch_options"),
                        card.get("input_size"), card=card)
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"{directory / CARD_FILE}: does not describe a buildable model ({exc})") from exc
        state = read_weights(directory, card)
        own = model.net.network.state_dict()
        missing, unexpected = sorted(set(own) - set(state)), sorted(set(state) - set(own))
        bad = [k for k in own if k in state and own[k].shape != state[k].shape]
        if missing or unexpected or bad:
            raise ValueError(f"{directory / card['weights']['file']}: weights do not match the card's "
                             f"{card['arch']}/{card['encoder']} (missing {missing[:3]}, unexpected {unexpected[:3]}, "
                             f"wrong shape {bad[:3]})")
        model.net.network.load_state_dict({k: v.float() if v.is_floating_point() else v for k, v in state.items()})
        return model.to(device).eval()


def update_card(directory, **fields) -> dict:
    """Add ``fields`` to the card of a saved model directory (weights untouched); returns the card."""
    return model_card.update_card(directory, KIND, **fields)


def read_card(path: Path) -> dict:
    """The card of a model directory (:mod:`..model_card`), checked to describe a zoo network; errors
    name the file."""
    card = model_card.read_card(path, KIND)
    for key, kind in (("arch", str), ("encoder", str), ("num_classes", int)):
        if not isinstance(card.get(key), kind):
            raise ValueError(f"{path}: {key!r} must be a {kind.__name__}, got {card.get(key)!r}")
    return card


def read_weights(directory: Path, card: dict) -> dict:
    """The tensors of the card's weights file (its SHA-256 checked); errors name the file."""
    from safetensors.torch import load_file

    path = check_weights(directory, card)
    try:
        return load_file(str(path))
    except Exception as exc:  # a file rewritten with a matching card but foreign content
        raise ValueError(f"{path}: not a readable safetensors file ({exc})") from exc

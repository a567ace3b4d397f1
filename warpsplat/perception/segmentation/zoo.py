"""The seed paper's twelve segmentation architectures through segmentation-models-pytorch (smp), by name.

``build_network(arch, encoder, num_classes, encoder_weights, arch_options)`` returns a
:class:`SegmentationNet`: the smp model plus its input normalisation (ImageNet mean / std of [0, 1]
RGB) and the padding of the image to the encoder's stride, so any ``H x W`` works and the logits have
the input's size. Encoders are built offline (``encoder_weights=None``) unless ImageNet weights are
asked for. Each architecture has a default encoder that smp or timm builds without a download.
"""

from __future__ import annotations

from typing import Optional

import torch
import torch.nn.functional as F

from ...constants import NUM_CLASSES, SEG_MEAN, SEG_PAD_MULTIPLE, SEG_STD
from ...constants import SEG_ARCHITECTURES as ARCHITECTURES  # noqa: F401  (the zoo by name)

DEFAULT_ENCODER = "resnet34"  # smp's default encoder, for every CNN decoder
DEFAULT_ENCODERS = {"segformer": "mit_b0", "dpt": "tu-vit_tiny_patch16_224"}  # the paper's pairings
# Options an architecture always needs (DPT's ViT must take any image size, not only 224 x 224).
REQUIRED_OPTIONS = {"dpt": {"dynamic_img_size": True, "decoder_readout": "ignore"}}
MIN_INPUT_SIZE = {"pan": 128}  # px; PAN's pyramid pools its stride-32 feature three times: pad up to this


def default_encoder(arch: str) -> str:
    """The encoder an architecture gets when none is named."""
    return DEFAULT_ENCODERS.get(check_arch(arch), DEFAULT_ENCODER)


def check_arch(arch) -> str:
    """The architecture's canonical (lower-case) name; ValueError naming ``arch`` if unknown."""
    if not isinstance(arch, str) or arch.lower() not in ARCHITECTURES:
        raise ValueError(f"arch must be one of {', '.join(ARCHITECTURES)}, got {arch!r}")
    return arch.lower()


class SegmentationNet(torch.nn.Module):
    """An smp network with normalisation and stride padding.  # [B, 3, H, W] float in [0, 1] -> [B, K, H, W]"""

    def __init__(self, network: torch.nn.Module, pad_multiple: int = SEG_PAD_MULTIPLE, min_size: int = 0):
        super().__init__()
        self.network = network
        self.pad_multiple = int(pad_multiple)
        self.min_size = int(min_size)
        self.register_buffer("mean", torch.tensor(SEG_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(SEG_STD).view(1, 3, 1, 1), persistent=False)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        if images.dim() != 4 or images.shape[1] != 3:
            raise ValueError(f"images must be [B, 3, H, W] RGB, got {tuple(images.shape)}")
        H, W = images.shape[-2:]
        m = self.pad_multiple
        x = (images - self.mean.to(images.dtype)) / self.std.to(images.dtype)
        Hp, Wp = max(H + (-H) % m, self.min_size), max(W + (-W) % m, self.min_size)
        x = F.pad(x, (0, Wp - W, 0, Hp - H), mode="replicate")
        logits = self.network(x)
        if logits.shape[-2:] != x.shape[-2:]:  # decoders whose last upsampling does not land exactly
            logits = F.interpolate(logits, size=x.shape[-2:], mode="bilinear", align_corners=False)
        return logits[..., :H, :W]


def build_network(arch: str, encoder: Optional[str] = None, num_classes: int = NUM_CLASSES,
                  encoder_weights: Optional[str] = None, arch_options: Optional[dict] = None) -> SegmentationNet:
    """Build architecture ``arch`` with ``encoder`` (default: :func:`default_encoder`) and
    ``num_classes`` outputs; ``arch_options`` go to the smp class (e.g. ``decoder_channels``)."""
    import segmentation_models_pytorch as smp

    arch = check_arch(arch)
    encoder = default_encoder(arch) if encoder is None else encoder
    if not isinstance(encoder, str) or not encoder:
        raise ValueError(f"encoder must be an encoder name, got {encoder!r}")
    if isinstance(num_classes, bool) or not isinstance(num_classes, int) or num_classes < 1:
        raise ValueError(f"num_classes must be a positive int, got {num_classes!r}")
    if encoder_weights not in (None, "imagenet"):
        raise ValueError(f"encoder_weights must be None or 'imagenet', got {encoder_weights!r}")
    options = {**REQUIRED_OPTIONS.get(arch, {}), **(arch_options or {})}
    cls = getattr(smp, ARCHITECTURES[arch])
    try:
        network = cls(encoder_name=encoder, encoder_weights=encoder_weights, in_channels=3, classes=num_classes,
                      **options)
    except (KeyError, ValueError, RuntimeError) as exc:
        raise ValueError(f"encoder {encoder!r} does not build for arch {arch!r} with options {options}: {exc}") from exc
    stride = int(getattr(network.encoder, "output_stride", SEG_PAD_MULTIPLE) or SEG_PAD_MULTIPLE)
    return SegmentationNet(network, max(stride, SEG_PAD_MULTIPLE), MIN_INPUT_SIZE.get(arch, 0))

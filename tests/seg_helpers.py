"""Small segmentation models for the tests: every architecture with a tiny offline encoder."""

from warpsplat.perception.segmentation.zoo import ARCHITECTURES

TINY_ENCODER = "tu-test_efficientnet.r160_in1k"  # timm's 0.1 M-parameter test network
TINY_ENCODERS = {arch: TINY_ENCODER for arch in ARCHITECTURES} | {"segformer": "mit_b0", "dpt": "tu-test_vit.r160_in1k"}
TINY_OPTIONS = {"dpt": {"decoder_intermediate_channels": [16, 16, 16, 16], "decoder_fusion_channels": 16},
                "manet": {"decoder_channels": [16, 16, 8, 8, 8]}, "unet": {"decoder_channels": [16, 16, 8, 8, 8]}}


def tiny_model_kwargs(arch: str = "manet") -> dict:
    """Keyword arguments of a small SegmentationModel / TrainConfig of ``arch``."""
    return {"arch": arch, "encoder": TINY_ENCODERS[arch], "arch_options": TINY_OPTIONS.get(arch, {})}

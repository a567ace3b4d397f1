"""The segmentation zoo: every architecture builds offline and maps odd-sized batches to logits of the
input's size; normalisation and padding are what the model says they are."""

import pytest
import torch
import torch.nn.functional as F
from seg_helpers import TINY_ENCODERS, TINY_OPTIONS

from warpsplat.constants import NUM_CLASSES, SEG_MEAN, SEG_STD
from warpsplat.perception.segmentation.zoo import ARCHITECTURES, build_network, check_arch, default_encoder

PAPER_ARCHS = ("unet", "unetplusplus", "manet", "linknet", "fpn", "pspnet", "pan", "deeplabv3", "deeplabv3plus",
               "upernet", "segformer", "dpt")


def test_the_twelve_architectures_are_there():
    assert tuple(ARCHITECTURES) == PAPER_ARCHS
    assert check_arch("MANet") == "manet"
    with pytest.raises(ValueError, match="arch"):
        check_arch("segnet")


@pytest.mark.parametrize("arch", PAPER_ARCHS)
def test_every_architecture_maps_odd_sizes_to_logits_of_the_input_size(arch):
    torch.manual_seed(0)
    net = build_network(arch, TINY_ENCODERS[arch], arch_options=TINY_OPTIONS.get(arch)).eval()
    for H, W in ((37, 45), (29, 64)):
        x = torch.rand(2, 3, H, W)
        with torch.no_grad():
            y = net(x)
        assert y.shape == (2, NUM_CLASSES, H, W)
        assert torch.isfinite(y).all()


def test_normalisation_and_padding_are_done_inside():
    torch.manual_seed(1)
    net = build_network("unet", TINY_ENCODERS["unet"], arch_options=TINY_OPTIONS["unet"]).eval()
    x = torch.rand(1, 3, 37, 45)
    mean, std = torch.tensor(SEG_MEAN).view(1, 3, 1, 1), torch.tensor(SEG_STD).view(1, 3, 1, 1)
    m = net.pad_multiple
    ref_in = F.pad((x - mean) / std, (0, (-45) % m, 0, (-37) % m), mode="replicate")
    with torch.no_grad():
        ref = net.network(ref_in)[..., :37, :45]
        out = net(x)
    torch.testing.assert_close(out, ref)
    with pytest.raises(ValueError, match="images"):
        net(torch.rand(1, 1, 32, 32))


def test_default_encoders_build_offline():
    for arch in ("manet", "segformer", "dpt"):
        net = build_network(arch).eval()
        with torch.no_grad():
            assert net(torch.rand(1, 3, 40, 56)).shape == (1, 6, 40, 56), arch
    assert default_encoder("segformer") == "mit_b0" and default_encoder("manet") == "resnet34"


def test_bad_arguments_name_themselves():
    with pytest.raises(ValueError, match="encoder"):
        build_network("manet", "no_such_encoder")
    with pytest.raises(ValueError, match="num_classes"):
        build_network("manet", TINY_ENCODERS["manet"], num_classes=0)
    with pytest.raises(ValueError, match="encoder_weights"):
        build_network("manet", TINY_ENCODERS["manet"], encoder_weights="coco")

import os

import pytest
import torch

os.environ.setdefault("WARP_CACHE_PATH", os.path.join(os.path.dirname(__file__), "..", ".cache", "warp"))

DEVICES = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])


@pytest.fixture(params=DEVICES)
def device(request):
    return torch.device(request.param)


@pytest.fixture(scope="session")
def tiny_spirals(tmp_path_factory):
    """The 'tiny' spirals set (2 + 1 + 1 scenes of 3 frames at 64x48), simulated once per session."""
    from warpsplat.sim import simulate_spirals

    return simulate_spirals("tiny", tmp_path_factory.mktemp("spirals") / "data", seed=0, progress=False)

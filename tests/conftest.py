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


@pytest.fixture(scope="session")
def tiny_traverse(tmp_path_factory):
    """The simulated ``tiny`` traverse (seed 0), shared by the tests that only read it (copy it to change it)."""
    from warpsplat.sim.simulate import simulate

    return simulate("tiny", tmp_path_factory.mktemp("tiny_traverse") / "data", seed=0, progress=False)


@pytest.fixture(scope="session")
def tiny_frames(tiny_traverse):
    """The tiny traverse's frames, poses and camera as numpy (tests/import_sources.py), for recordings
    written in other formats."""
    from import_sources import Tiny

    return Tiny.load(tiny_traverse)

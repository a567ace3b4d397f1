"""Camera conventions: world-to-camera matrices, OpenCV axes, pixel centres, rigid checks."""

import pytest
import torch

from warpsplat.camera import (Camera, backproject, check_rigid, intrinsics, intrinsics_from_fov, invert_rigid,
                              look_at, project, viewmat_from_c2w)


def test_look_at_puts_the_target_on_the_principal_point_in_front():
    c2w = look_at([1.0, -4.0, 2.0], [0.5, 3.0, 0.0])
    K = intrinsics_from_fov(64, 48, 70.0)
    uv, z = project(torch.tensor([[0.5, 3.0, 0.0]]), viewmat_from_c2w(c2w), K)
    assert torch.allclose(uv, torch.tensor([[32.0, 24.0]]), atol=1e-4) and z.item() > 0
    # OpenCV axes: world up (+z) appears towards the top of the image (smaller v)
    uv_up, _ = project(torch.tensor([[0.5, 3.0, 1.0]]), viewmat_from_c2w(c2w), K)
    assert uv_up[0, 1] < 24.0


def test_backproject_then_project_returns_the_pixel_centres():
    g = torch.Generator().manual_seed(0)
    K = intrinsics(50.0, 52.0, 15.3, 11.7)
    c2w = look_at([0.0, 0.0, 1.5], [2.0, 5.0, 0.0], dtype=torch.float64)
    depth = 1 + 5 * torch.rand(24, 32, generator=g, dtype=torch.float64)
    pts = backproject(depth, K, c2w)
    uv, z = project(pts.reshape(-1, 3), viewmat_from_c2w(c2w), K.double())
    v, u = torch.meshgrid(torch.arange(24) + 0.5, torch.arange(32) + 0.5, indexing="ij")
    assert torch.allclose(uv, torch.stack([u, v], -1).reshape(-1, 2).double(), atol=1e-8)
    assert torch.allclose(z, depth.reshape(-1), atol=1e-10)


def test_invert_rigid_is_the_inverse():
    c2w = look_at([3.0, 1.0, 2.0], [0.0, 0.0, 0.0], dtype=torch.float64)
    assert torch.allclose(invert_rigid(c2w) @ c2w, torch.eye(4, dtype=torch.float64), atol=1e-12)
    cam = Camera.from_c2w(c2w, intrinsics(10, 10, 5, 5), 10, 10)
    assert torch.allclose(cam.c2w, c2w, atol=1e-12)


@pytest.mark.parametrize("bad,match", [
    (torch.diag(torch.tensor([2.0, 1.0, 1.0, 1.0])), "not a rigid"),
    (torch.diag(torch.tensor([-1.0, 1.0, 1.0, 1.0])), "not a rigid"),  # a reflection
    (torch.eye(3), "shape"),
    (torch.full((4, 4), float("nan")), "non-finite"),
    (torch.eye(4, dtype=torch.int64), "floating"),
])
def test_check_rigid_rejects(bad, match):
    with pytest.raises((ValueError, TypeError), match=match):
        check_rigid(bad, "pose")
    with pytest.raises((ValueError, TypeError), match="pose"):
        check_rigid(bad, "pose")

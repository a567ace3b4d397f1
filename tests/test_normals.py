"""Normals of depth images (a tilted plane, a sphere, a depth edge) and the flat Gaussians the mapper
seeds along them."""

import math

import pytest
import torch

from warpsplat.camera import intrinsics, pixel_rays
from warpsplat.mapping.config import MapperConfig
from warpsplat.mapping.mapper import Mapper
from warpsplat.mapping.normals import depth_normals, flat_rotations
from warpsplat.reference import quat_to_rotmat
from planar_world import ground_frame

W, H = 40, 30
K = intrinsics(36.0, 36.0, W / 2, H / 2)
ORIGIN = torch.zeros(3, dtype=torch.float64)


def _plane_depth(normal, offset):
    """z-depth of the plane n . X = offset seen from the origin (camera frame).  # [H, W]"""
    rays = pixel_rays(K, W, H)
    return offset / (rays @ normal)


def _points(depth):
    return pixel_rays(K, W, H) * depth[..., None]


def test_normals_of_a_tilted_plane():
    n = torch.tensor([0.3, -0.8, -0.5], dtype=torch.float64)
    n = n / n.norm()
    depth = _plane_depth(n, -2.0)  # n . X = -2: the camera sees the side n points to
    assert (depth > 0).all()
    normals, ok = depth_normals(_points(depth), depth, torch.ones(H, W, dtype=torch.bool), ORIGIN, offset=2)
    assert ok.all()
    assert torch.allclose(normals, n.expand(H, W, 3), atol=1e-9)  # facing the camera: n . (0 - X) > 0


def test_normals_of_a_sphere():
    centre, radius = torch.tensor([0.1, -0.05, 3.0], dtype=torch.float64), 1.2
    rays = pixel_rays(K, W, H)  # X = t r: |t r - c|^2 = R^2
    a, b, c = (rays * rays).sum(-1), -2 * (rays @ centre), centre @ centre - radius**2
    disc = b * b - 4 * a * c
    hit = disc > 0
    t = (-b - disc.clamp_min(0).sqrt()) / (2 * a)
    depth = torch.where(hit, t, torch.zeros_like(t))
    pts = _points(depth)
    normals, ok = depth_normals(pts, depth, hit, ORIGIN, offset=1)
    truth = (pts - centre) / radius
    # away from the silhouette (where the surface turns edge-on) the estimate is within a few degrees:
    # one-sided differences err by about half the arc between neighbours (here ~0.07 rad a pixel)
    inner = ok & (truth[..., 2] < -0.5)
    assert inner.sum() > 100
    cos = (normals * truth).sum(-1)[inner]
    assert cos.min() > math.cos(math.radians(8.0)), torch.rad2deg(torch.acos(cos.min()))
    assert cos.mean() > math.cos(math.radians(3.0))
    assert not ok[~hit].any()


def test_a_depth_edge_keeps_each_side_on_its_own_plane():
    depth = torch.full((H, W), 5.0, dtype=torch.float64)
    depth[:, W // 2:] = 2.0  # two fronto-parallel walls
    normals, ok = depth_normals(_points(depth), depth, torch.ones(H, W, dtype=torch.bool), ORIGIN, offset=1)
    assert ok.all()
    assert torch.allclose(normals, torch.tensor([0.0, 0.0, -1.0], dtype=torch.float64).expand(H, W, 3), atol=1e-9)


def test_flat_rotations_turn_z_onto_the_normal():
    g = torch.Generator().manual_seed(0)
    n = torch.randn(50, 3, generator=g, dtype=torch.float64)
    n = torch.cat([n / n.norm(dim=1, keepdim=True), torch.tensor([[0.0, 0, -1], [0.0, 0, 1]], dtype=torch.float64)])
    R = quat_to_rotmat(flat_rotations(n))
    assert torch.allclose(R[:, :, 2], n, atol=1e-9)
    assert torch.allclose(R @ R.transpose(1, 2), torch.eye(3, dtype=torch.float64).expand(52, 3, 3), atol=1e-9)


def test_bad_offset_is_rejected():
    depth = torch.ones(H, W)
    with pytest.raises(ValueError, match="offset"):
        depth_normals(_points(depth), depth, torch.ones(H, W, dtype=torch.bool), ORIGIN, offset=0)


@pytest.mark.parametrize("normal_offset", [1, 0])
def test_mapper_seeds_flat_discs_on_the_ground(normal_offset):
    config = MapperConfig(voxel_size=0.1, iterations_per_frame=0, normal_offset=normal_offset, flat_ratio=0.1)
    mapper = Mapper(config)
    mapper.add_frame(ground_frame(0, 0.0))
    gm = mapper.map
    assert len(gm) > 50
    R = quat_to_rotmat(gm.quats.detach().double())
    s = gm.log_scales.detach()
    if normal_offset == 0:  # isotropic blobs
        assert torch.allclose(s[:, 2], s[:, 0]) and torch.allclose(gm.quats.detach(), torch.tensor([1.0, 0, 0, 0]))
        return
    up = R[:, :, 2] @ torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64)  # the ground's normal is +z
    flat = s[:, 2] < s[:, 0] - 1.0
    assert flat.float().mean() > 0.9  # all but pixels whose neighbours are sky
    assert up[flat].min() > 0.999
    ratio_ok = ((s[flat, 2] - s[flat, 0]) - math.log(0.1)).abs() < 1e-4
    at_floor = (s[flat, 2] - math.log(config.min_initial_scale)).abs() < 1e-5
    assert (ratio_ok | at_floor).all()


def test_density_surface_of_a_mapped_ground_plane_lies_on_it():
    from warpsplat.eval.density_surface import density_surface

    frames = [ground_frame(i, 0.3 * i) for i in range(2)]
    mapper = Mapper(MapperConfig(voxel_size=0.1, iterations_per_frame=0))
    for f in frames:
        mapper.add_frame(f)
    xyz, labels = density_surface(mapper, frames, stride=1)
    assert len(xyz) > 50 and labels.shape == (len(xyz),)
    # one point per voxel, on the ground (z = 0) to within the seeding's blur
    assert torch.unique(torch.floor(xyz / 0.1).long(), dim=0).shape[0] == len(xyz)
    assert xyz[:, 2].abs().median() < 0.02
    with pytest.raises(ValueError, match="stride"):
        density_surface(mapper, frames, stride=0)

"""The simulator's ray caster against analytic answers and a brute-force numpy ray-triangle reference."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh

from warpsplat.camera import intrinsics, look_at, pixel_rays
from warpsplat.constants import LANDER, LUNAR_LAMBERT_LIMB, REGOLITH, ROCK, ROVER, SKY
from warpsplat.sim.config import RenderConfig
from warpsplat.sim.geometry import ARTIFICIAL, NATURAL, concat, flat_part
from warpsplat.sim.render import Renderer, SceneMesh, sun_direction
from warpsplat.sim.trajectory import right_from_left

DEVICES = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])
W, H = 40, 30
K = intrinsics(30.0, 30.0, W / 2, H / 2).double().numpy()
CLEAN = dict(read_noise=0.0, shot_noise=0.0, vignetting=0.0, gamma=1.0, exposure=1.0)


def plane(half: float, z: float = 0.0, cls: int = REGOLITH, albedo=(0.2, 0.2, 0.2), limb: float = 1.0):
    v = np.array([[-half, -half, z], [half, -half, z], [half, half, z], [-half, half, z]])
    return flat_part(v, np.array([[0, 1, 2], [0, 2, 3]]), cls, albedo, limb, NATURAL)


def sphere(centre, radius: float, cls: int = ROCK, subdivisions: int = 4, group: int = NATURAL):
    m = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    return flat_part(np.asarray(m.vertices) + centre, np.asarray(m.faces), cls, (0.3, 0.3, 0.3), 1.0, group)


def world_rays(c2w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Camera centre, unit pixel-centre directions [H, W, 3] and the optical axis, in the world."""
    d = pixel_rays(torch.tensor(K), W, H).numpy() @ c2w[:3, :3].T
    return c2w[:3, 3], d / np.linalg.norm(d, axis=-1, keepdims=True), c2w[:3, 2]


def render(part, c2w, device, radiance=True, **cfg):
    r = Renderer(SceneMesh(part, device), K, W, H, RenderConfig(**{**CLEAN, **cfg}))
    return r.render(np.asarray(c2w, dtype=np.float64).reshape(-1, 4, 4), np.arange(np.size(c2w) // 16), radiance)


def brute_force(part, origin, dirs, eps: float):
    """Nearest hit of each ray among triangles grown (eps > 0) or shrunk (eps < 0) in barycentrics:
    returns (t [R], face [R]) with t = inf and face = -1 on a miss (Moller-Trumbore in float64)."""
    tri = part.vertices.astype(np.float64)[part.faces]  # [T, 3, 3]
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    pvec = np.cross(dirs[:, None], e2[None])  # [R, T, 3]
    det = np.einsum("rtc,tc->rt", pvec, e1)
    ok = np.abs(det) > 1e-12
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    s = origin[None] - tri[:, 0]  # [T, 3]
    u = np.einsum("rtc,tc->rt", pvec, s) * inv
    qvec = np.cross(s[None], e1[None])  # [1, T, 3]
    v = np.einsum("tc,rc->rt", qvec[0], dirs) * inv
    t = np.einsum("tc,tc->t", qvec[0], e2)[None] * inv
    hit = ok & (u >= -eps) & (v >= -eps) & (u + v <= 1 + eps) & (t > 1e-9)
    t = np.where(hit, t, np.inf)
    face = np.where(np.isfinite(t.min(1)), t.argmin(1), -1)
    return t.min(1), face


@pytest.mark.parametrize("device", DEVICES)
def test_plane_depth_is_exact_and_sky_is_inf(device):
    c2w = look_at([0.3, -4.0, 1.6], [0.5, 3.0, 0.0]).double().numpy()
    out = render(plane(100.0), c2w, device)
    o, d, axis = world_rays(c2w)
    t = -o[2] / d[..., 2]
    hit_pt = o + t[..., None] * d
    hits = (d[..., 2] < 0) & (np.abs(hit_pt[..., :2]).max(-1) < 100.0)
    margin = np.abs(np.abs(hit_pt[..., :2]).max(-1) - 100.0) > 0.5  # away from the plane's edge
    assert hits.any() and (~hits).any()  # the horizon crosses the image
    z_ref = t * (d @ axis)
    np.testing.assert_allclose(out.depth[0][hits & margin], z_ref[hits & margin], rtol=1e-4, atol=1e-4)
    assert np.isposinf(out.depth[0][~hits & margin]).all()
    assert (out.labels[0][hits & margin] == REGOLITH).all()
    assert (out.labels[0][~hits & margin] == SKY).all()
    assert (out.radiance[0][~hits & margin] == 0).all()  # black sky


@pytest.mark.parametrize("device", DEVICES)
def test_sphere_depth_within_tessellation_error_and_labels(device):
    centre, R = np.array([0.2, 0.0, 1.0]), 1.0
    part = sphere(centre, R)
    tri = part.vertices.astype(np.float64)[part.faces]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    sagitta = R - np.abs(np.einsum("tc,tc->t", tri[:, 0] - centre, n)).min()  # deepest face plane
    c2w = look_at([0.0, -3.0, 1.3], centre).double().numpy()
    out = render(part, c2w, device)
    o, d, axis = world_rays(c2w)
    oc = o - centre
    b = (d * oc).sum(-1)
    miss_dist = np.sqrt(np.maximum((oc * oc).sum() - b * b, 0.0))  # closest approach of the ray
    inside = miss_dist < R - sagitta  # certainly hits the mesh
    outside = miss_dist > R  # certainly misses it
    assert inside.sum() > 50 and outside.sum() > 50
    t = -b - np.sqrt(np.maximum(R * R - miss_dist ** 2, 0.0))
    cos_inc = np.sqrt(np.maximum(1.0 - (miss_dist / R) ** 2, 0.0))
    steep = inside & (cos_inc > 0.5)
    z_ref = t * (d @ axis)
    err = np.abs(out.depth[0] - z_ref)[steep]
    assert (err <= sagitta / cos_inc[steep] * (d @ axis)[steep] + 1e-4).all()
    assert (out.labels[0][inside] == ROCK).all() and (out.labels[0][outside] == SKY).all()


@pytest.mark.parametrize("device", DEVICES)
def test_random_scene_matches_brute_force_ray_triangle_reference(device):
    rng = np.random.default_rng(3)
    parts = [plane(6.0)]
    for k, cls in enumerate((ROCK, ROVER, LANDER)):
        parts.append(sphere(rng.uniform([-1.5, 0.5, 0.2], [1.5, 3.0, 0.8]), rng.uniform(0.3, 0.6), cls, 1,
                            ARTIFICIAL if cls != ROCK else NATURAL))
        box = trimesh.creation.box(extents=rng.uniform(0.2, 0.8, 3))
        box.apply_translation(rng.uniform([-2, 1, 0.1], [2, 4, 0.6]))
        parts.append(flat_part(box.vertices, box.faces, cls, (0.5, 0.5, 0.5), 0.0, ARTIFICIAL))
    part = concat(parts)
    c2w = look_at([0.1, -2.5, 1.4], [0.0, 2.0, 0.3]).double().numpy()
    out = render(part, c2w, device)
    o, d, axis = world_rays(c2w)
    t_in, f_in = brute_force(part, o, d.reshape(-1, 3), -1e-5)
    t_out, f_out = brute_force(part, o, d.reshape(-1, 3), 1e-5)
    clear = (f_in == f_out) & ((t_in == t_out) | (np.isinf(t_in) & np.isinf(t_out)))
    assert clear.mean() > 0.95  # ambiguous rays (through an edge) are few
    labels_ref = np.where(f_in >= 0, part.face_class[np.maximum(f_in, 0)], SKY)
    np.testing.assert_array_equal(out.labels[0].ravel()[clear], labels_ref[clear])
    z_ref = t_in * (d.reshape(-1, 3) @ axis)
    hit = clear & np.isfinite(z_ref)
    np.testing.assert_allclose(out.depth[0].ravel()[hit], z_ref[hit], rtol=1e-5, atol=1e-5)
    assert np.isposinf(out.depth[0].ravel()[clear & ~np.isfinite(z_ref)]).all()
    assert len(np.unique(labels_ref[clear])) == 5  # every class of the scene and the sky is tested


@pytest.mark.parametrize("device", DEVICES)
def test_stereo_right_image_is_left_shifted_by_fB_over_Z(device):
    rng = np.random.default_rng(0)
    Z, B = 3.0, 0.4  # f * B / Z = 30 * 0.4 / 3 = 4 px
    cells, size = 60, 0.1
    i, j = np.meshgrid(np.arange(cells), np.arange(cells), indexing="ij")
    x0 = -3.0 + 0.0371 + j.ravel() * size  # offset: no cell edge through a pixel-centre ray
    z0 = -3.0 + 0.0529 + i.ravel() * size
    quads = np.stack([np.stack([x0, np.full_like(x0, Z), z0], -1), np.stack([x0, np.full_like(x0, Z), z0 + size], -1),
                      np.stack([x0 + size, np.full_like(x0, Z), z0 + size], -1),
                      np.stack([x0 + size, np.full_like(x0, Z), z0], -1)], 1)  # [Q, 4, 3], wall at y = Z
    faces = (np.array([[0, 1, 2], [0, 2, 3]])[None] + 4 * np.arange(quads.shape[0])[:, None, None]).reshape(-1, 3)
    albedo = np.repeat(rng.uniform(0.1, 0.9, (quads.shape[0], 3)), 2, axis=0)
    wall = flat_part(quads.reshape(-1, 3), faces, ROCK, albedo, 0.0, NATURAL)
    left = look_at([0.0, 0.0, 0.0], [0.0, 1.0, 0.0]).double().numpy()[None]  # optical axis along +y
    right = right_from_left(left, B)
    out = render(wall, np.concatenate([left, right]), device, sun_azimuth_deg=180.0, sun_elevation_deg=20.0,
                 ambient=0.05)
    shift = 4
    np.testing.assert_allclose(out.depth[0], Z, rtol=1e-5)
    np.testing.assert_allclose(out.depth[1], Z, rtol=1e-5)
    same = (out.rgb[1][:, : W - shift] == out.rgb[0][:, shift:]).all(-1)
    assert same.mean() > 0.99
    assert (out.rgb[1][:, : W - shift] != out.rgb[0][:, : W - shift]).any(-1).mean() > 0.5  # textured


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("limb", [1.0, 0.0])
def test_plane_shading_is_lunar_lambert_or_lambert(device, limb):
    albedo = np.array([0.12, 0.15, 0.2])
    c2w = look_at([0.0, -3.0, 1.5], [0.3, 2.0, 0.0]).double().numpy()
    az, el = 70.0, 25.0
    out = render(plane(50.0, albedo=albedo, limb=limb), c2w, device, sun_azimuth_deg=az, sun_elevation_deg=el,
                 ambient=0.0)
    o, d, _ = world_rays(c2w)
    sun = np.array([np.sin(np.radians(az)) * np.cos(np.radians(el)), np.cos(np.radians(az)) * np.cos(np.radians(el)),
                    np.sin(np.radians(el))])
    mu0, mu = sun[2], -d[..., 2]
    alpha = np.degrees(np.arccos(np.clip(-(d @ sun), -1, 1)))
    c0, c1, c2 = LUNAR_LAMBERT_LIMB
    L = limb * np.clip(1 + c0 * alpha + c1 * alpha ** 2 + c2 * alpha ** 3, 0, 1)
    ref = (2 * L * mu0 / (mu0 + mu) + (1 - L) * mu0)[..., None] * albedo
    hit = out.labels[0] == REGOLITH
    assert hit.mean() > 0.5
    np.testing.assert_allclose(out.radiance[0][hit], ref[hit], rtol=2e-4, atol=1e-6)


@pytest.mark.parametrize("device", DEVICES)
def test_rover_lamp_adds_albedo_times_cos_over_r_squared(device):
    albedo = np.array([0.3, 0.3, 0.3])
    c2w = look_at([0.0, -2.0, 1.0], [0.0, 1.0, 0.0]).double().numpy()
    out = render(plane(50.0, albedo=albedo), c2w, device, sun_intensity=0.0, ambient=0.0, rover_light=2.0)
    o, d, _ = world_rays(c2w)
    t = -o[2] / d[..., 2]
    hit = out.labels[0] == REGOLITH
    ref = (2.0 * -d[..., 2] / t ** 2)[..., None] * albedo
    np.testing.assert_allclose(out.radiance[0][hit], ref[hit], rtol=2e-4)


@pytest.mark.parametrize("device", DEVICES)
def test_shadow_of_a_floating_sphere_matches_the_analytic_shadow(device):
    centre, R = np.array([0.0, 1.0, 0.8]), 0.5
    part = concat([plane(20.0, limb=0.0), sphere(centre, R, subdivisions=3)])
    az, el, ambient = 95.0, 35.0, 0.05  # sun in the east: the shadow falls west, beside the sphere
    c2w = look_at([0.0, -2.5, 2.5], [0.0, 1.8, 0.0]).double().numpy()
    out = render(part, c2w, device, sun_azimuth_deg=az, sun_elevation_deg=el, ambient=ambient)
    o, d, _ = world_rays(c2w)
    sun = sun_direction(az, el)
    p = o + (-o[2] / d[..., 2])[..., None] * d  # ground points
    pc = p - centre
    b = pc @ sun
    miss = np.sqrt(np.maximum((pc * pc).sum(-1) - b * b, 0.0))
    on_ground = out.labels[0] == REGOLITH
    shadow = on_ground & (b < 0) & (miss < R * 0.97)
    lit = on_ground & ((b > 0) | (miss > R * 1.01))
    assert shadow.sum() > 20 and lit.sum() > 20
    dark = ambient * 0.2
    np.testing.assert_allclose(out.radiance[0][shadow], dark, rtol=1e-5)
    np.testing.assert_allclose(out.radiance[0][lit], dark + 0.2 * sun[2], rtol=1e-4)


@pytest.mark.parametrize("device", DEVICES)
def test_supersampling_antialiases_colour_but_keeps_centre_depth_and_labels(device):
    part = concat([plane(30.0, limb=0.0), sphere(np.array([0.0, 1.0, 0.6]), 0.5, subdivisions=3)])
    c2w = look_at([0.0, -2.0, 1.2], [0.0, 1.0, 0.4]).double().numpy()
    one = render(part, c2w, device, supersampling=1)
    three = render(part, c2w, device, supersampling=3)
    np.testing.assert_array_equal(one.depth, three.depth)
    np.testing.assert_array_equal(one.labels, three.labels)
    flat = (one.labels[0] == REGOLITH)
    interior = flat.copy()
    for axis in (0, 1):
        for s in (-1, 1):
            interior &= np.roll(flat, s, axis=axis)
    assert not np.allclose(one.radiance, three.radiance)  # silhouettes and shadow edges are averaged
    # away from every edge the 3x3 sub-rays see the same uniformly lit or uniformly shadowed ground
    same = interior & (np.abs(one.radiance[0] - three.radiance[0]).max(-1) < 1e-6)
    assert same.sum() > 0.8 * interior.sum()


@pytest.mark.parametrize("device", DEVICES)
def test_camera_response_matches_the_formula_and_noise_has_the_configured_std(device):
    c2w = look_at([0.0, -2.0, 1.2], [0.0, 1.0, 0.0]).double().numpy()
    cfg = dict(exposure=3.0, gamma=2.2, vignetting=0.6, sun_elevation_deg=30.0)
    out = render(plane(40.0, limb=0.0), c2w, device, **cfg)
    x = (np.arange(W) + 0.5 - K[0, 2]) / K[0, 0]
    y = (np.arange(H) + 0.5 - K[1, 2]) / K[1, 1]
    cos2 = 1.0 / (1.0 + x[None] ** 2 + y[:, None] ** 2)
    falloff = 1.0 - 0.6 * (1.0 - cos2 ** 2)
    ref = np.floor(255.0 * np.clip(3.0 * out.radiance[0] * falloff[..., None], 0, 1) ** (1 / 2.2) + 0.5)
    assert np.abs(out.rgb[0].astype(float) - ref).max() <= 1.0
    # constant grey field: noise std in 8-bit units with gamma 1 is 255 * sqrt(read^2 + shot^2 * s)
    flat = dict(CLEAN, sun_elevation_deg=90.0, read_noise=0.02, shot_noise=0.05, exposure=1.0)
    noisy = Renderer(SceneMesh(plane(40.0, limb=0.0), device), K, W, H, RenderConfig(**flat))
    down = look_at([0.0, 0.0, 2.0], [0.0, 0.001, 0.0]).double().numpy()[None]
    a = noisy.render(down, [11], radiance=True)
    s = a.radiance[0][..., 0].mean()
    sigma = 255 * np.sqrt(0.02 ** 2 + 0.05 ** 2 * s)
    measured = a.rgb[0].astype(float).std()
    assert abs(measured - np.sqrt(sigma ** 2 + 1 / 12)) < 0.1 * sigma
    again = noisy.render(down, [11]).rgb
    other = noisy.render(down, [12]).rgb
    np.testing.assert_array_equal(again, a.rgb)  # same seed, same noise
    assert (other != a.rgb).mean() > 0.5


def test_renderer_rejects_bad_inputs():
    scene = SceneMesh(plane(1.0), "cpu")
    with pytest.raises(ValueError, match="K"):
        Renderer(scene, np.eye(2), W, H, RenderConfig())
    with pytest.raises(ValueError, match="width and height"):
        Renderer(scene, K, 0, H, RenderConfig())
    r = Renderer(scene, K, W, H, RenderConfig())
    with pytest.raises(ValueError, match="c2w"):
        r.render(np.eye(4), [0])
    with pytest.raises(ValueError, match="seeds"):
        r.render(np.eye(4)[None], [0, 1])
    with pytest.raises(ValueError, match="supersampling"):
        RenderConfig(supersampling=0)

"""Ray casting kernels of the lunar simulator: primary rays against a ``wp.Mesh`` BVH, Lunar-Lambert
shading with sun shadow rays, an optional lamp at the camera, then the camera's response.

Conventions: a view is a pinhole camera with rotation ``R`` (camera-to-world, OpenCV axes: x right,
y down, z forward) and centre ``o``; pixel (u, v) has its centre at (u + 0.5, v + 0.5). Depth is the
z-depth (distance along the optical axis) of the centre ray's hit, ``inf`` where it hits nothing
(sky). Mesh barycentrics follow Warp: p = u p0 + v p1 + (1 - u - v) p2.

Shading (McEwen 1991, 1996): reflectance = A [2 L(a) mu0 / (mu0 + mu) + (1 - L(a)) mu0], with mu0 and
mu the cosines of incidence and emission, a the phase angle in degrees and
L(a) = 1 + c0 a + c1 a^2 + c2 a^3 clamped to [0, 1], times a per-triangle limb weight (0: Lambert).
"""

from __future__ import annotations

import warp as wp

SKY_LABEL = wp.constant(2)  # warpsplat.constants.SKY (kernels may not import the library)
RAD_TO_DEG = wp.constant(57.29577951308232)


@wp.struct
class SceneArrays:
    mesh: wp.uint64
    indices: wp.array(dtype=wp.int32)  # [3 F]
    normals: wp.array(dtype=wp.vec3)  # [V] shading normals
    face_class: wp.array(dtype=wp.int32)  # [F]
    face_albedo: wp.array(dtype=wp.vec3)  # [F]
    face_limb: wp.array(dtype=wp.float32)  # [F]


@wp.struct
class Lighting:
    sun: wp.vec3  # unit vector towards the sun
    sun_intensity: float
    ambient: float
    lamp: float  # lamp at the camera centre: albedo * lamp * cos / r^2
    limb: wp.vec3  # (c0, c1, c2) of L(a)
    max_t: float  # ray length (m)


@wp.func
def lunar_lambert(mu0: float, mu: float, phase_deg: float, limb_weight: float, c: wp.vec3) -> float:
    """Lunar-Lambert reflectance factor (without the albedo) for mu0 > 0, mu > 0."""
    L = 1.0 + phase_deg * (c[0] + phase_deg * (c[1] + phase_deg * c[2]))
    L = wp.clamp(L, 0.0, 1.0) * limb_weight
    return 2.0 * L * mu0 / (mu0 + mu) + (1.0 - L) * mu0


@wp.func
def shade_hit(scene: SceneArrays, light: Lighting, origin: wp.vec3, d: wp.vec3, t: float, face: int,
              bu: float, bv: float, geo_normal: wp.vec3) -> wp.vec3:
    """Radiance leaving the hit point towards the camera (d: unit ray direction)."""
    i0 = scene.indices[3 * face + 0]
    i1 = scene.indices[3 * face + 1]
    i2 = scene.indices[3 * face + 2]
    n = wp.normalize(scene.normals[i0] * bu + scene.normals[i1] * bv + scene.normals[i2] * (1.0 - bu - bv))
    ng = geo_normal
    if wp.dot(ng, d) > 0.0:
        ng = -ng
    if wp.dot(n, d) > 0.0:
        n = ng
    albedo = scene.face_albedo[face]
    mu = wp.max(wp.dot(n, -d), 1.0e-4)
    value = light.ambient
    mu0 = wp.dot(n, light.sun)
    if mu0 > 0.0 and wp.dot(ng, light.sun) > 0.0 and light.sun_intensity > 0.0:
        p = origin + d * t + ng * (1.0e-3 + 1.0e-4 * t)
        if not wp.mesh_query_ray_anyhit(scene.mesh, p, light.sun, light.max_t):
            phase = wp.acos(wp.clamp(wp.dot(-d, light.sun), -1.0, 1.0)) * RAD_TO_DEG
            value += light.sun_intensity * lunar_lambert(mu0, mu, phase, scene.face_limb[face], light.limb)
    if light.lamp > 0.0:
        value += light.lamp * mu / wp.max(t * t, 1.0e-4)
    return albedo * value


@wp.func
def trace(scene: SceneArrays, light: Lighting, origin: wp.vec3, d: wp.vec3) -> wp.vec3:
    q = wp.mesh_query_ray(scene.mesh, origin, d, light.max_t)
    if q.result:
        return shade_hit(scene, light, origin, d, q.t, q.face, q.u, q.v, q.normal)
    return wp.vec3(0.0, 0.0, 0.0)


@wp.kernel
def render_views(
    scene: SceneArrays,
    light: Lighting,
    rotations: wp.array(dtype=wp.mat33),  # [N] camera-to-world rotations
    centres: wp.array(dtype=wp.vec3),  # [N] camera centres
    fx: float,
    fy: float,
    cx: float,
    cy: float,
    supersampling: int,
    radiance: wp.array3d(dtype=wp.vec3),  # [N, H, W] linear
    depth: wp.array3d(dtype=wp.float32),  # [N, H, W] z-depth, inf for sky
    labels: wp.array3d(dtype=wp.uint8),  # [N, H, W]
):
    view, py, px = wp.tid()
    R = rotations[view]
    o = centres[view]
    forward = wp.vec3(R[0, 2], R[1, 2], R[2, 2])
    d = wp.normalize(R @ wp.vec3((float(px) + 0.5 - cx) / fx, (float(py) + 0.5 - cy) / fy, 1.0))
    q = wp.mesh_query_ray(scene.mesh, o, d, light.max_t)
    colour = wp.vec3(0.0, 0.0, 0.0)
    if q.result:
        depth[view, py, px] = q.t * wp.dot(d, forward)
        labels[view, py, px] = wp.uint8(scene.face_class[q.face])
        if supersampling == 1:
            colour = shade_hit(scene, light, o, d, q.t, q.face, q.u, q.v, q.normal)
    else:
        depth[view, py, px] = wp.inf
        labels[view, py, px] = wp.uint8(SKY_LABEL)
    if supersampling > 1:
        inv = 1.0 / float(supersampling)
        for sy in range(supersampling):
            for sx in range(supersampling):
                u = float(px) + (float(sx) + 0.5) * inv
                v = float(py) + (float(sy) + 0.5) * inv
                ds = wp.normalize(R @ wp.vec3((u - cx) / fx, (v - cy) / fy, 1.0))
                colour += trace(scene, light, o, ds)
        colour = colour * (inv * inv)
    radiance[view, py, px] = colour


@wp.kernel
def develop(
    radiance: wp.array3d(dtype=wp.vec3),  # [N, H, W] linear
    seeds: wp.array(dtype=wp.int32),  # [N] noise seed per view
    fx: float,
    fy: float,
    cx: float,
    cy: float,
    exposure: float,
    inv_gamma: float,
    vignetting: float,
    read_noise: float,
    shot_noise: float,
    rgb: wp.array4d(dtype=wp.uint8),  # [N, H, W, 3]
):
    """Sensor response: exposure, cos^4 vignetting, read + shot noise, clipping, gamma, 8-bit."""
    view, py, px = wp.tid()
    x = (float(px) + 0.5 - cx) / fx
    y = (float(py) + 0.5 - cy) / fy
    c2 = 1.0 / (1.0 + x * x + y * y)
    falloff = 1.0 - vignetting * (1.0 - c2 * c2)
    state = wp.rand_init(seeds[view], py * rgb.shape[2] + px)
    value = radiance[view, py, px]
    for ch in range(3):
        s = value[ch] * exposure * falloff
        sigma = wp.sqrt(read_noise * read_noise + shot_noise * shot_noise * wp.max(s, 0.0))
        if sigma > 0.0:
            s += sigma * wp.randn(state)
        s = wp.clamp(s, 0.0, 1.0)
        rgb[view, py, px, ch] = wp.uint8(wp.floor(255.0 * wp.pow(s, inv_gamma) + 0.5))

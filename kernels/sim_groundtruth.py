"""Ground-truth kernels of the lunar simulator: which surface samples the cameras saw, and heights
seen from straight above (elevation models, top-down maps).

A sample is *seen* when some camera has it in its image, within ``(near, max_depth]`` of z-depth,
on the front side of its triangle, and the segment from the camera centre to it crosses no other
surface (an any-hit ray against the BVH, stopped just short of the sample).
"""

from __future__ import annotations

import warp as wp


@wp.kernel
def seen_by_cameras(
    mesh: wp.uint64,
    points: wp.array(dtype=wp.vec3),  # [P] surface samples
    normals: wp.array(dtype=wp.vec3),  # [P] outward normal of each sample's triangle
    rotations: wp.array(dtype=wp.mat33),  # [C] camera-to-world rotations
    centres: wp.array(dtype=wp.vec3),  # [C]
    fx: float,
    fy: float,
    cx: float,
    cy: float,
    width: int,
    height: int,
    near: float,
    max_depth: float,
    first_camera: wp.array(dtype=wp.int32),  # [P] out: index of the first camera that sees it, or -1
):
    i = wp.tid()
    p = points[i]
    n = normals[i]
    first_camera[i] = -1
    for c in range(rotations.shape[0]):
        R = rotations[c]
        o = centres[c]
        if wp.dot(n, o - p) <= 0.0:
            continue
        pc = wp.transpose(R) @ (p - o)
        z = pc[2]
        if z <= near or z > max_depth:
            continue
        u = fx * pc[0] / z + cx
        v = fy * pc[1] / z + cy
        if u < 0.0 or v < 0.0 or u >= float(width) or v >= float(height):
            continue
        dist = wp.length(p - o)
        stop = dist - (5.0e-3 + 1.0e-3 * dist)
        if stop <= 0.0 or not wp.mesh_query_ray_anyhit(mesh, o, (p - o) / dist, stop):
            first_camera[i] = c
            return


@wp.kernel
def heights_from_above(
    mesh: wp.uint64,
    group: int,  # BVH group to cast against, -1 for the whole mesh
    face_class: wp.array(dtype=wp.int32),  # [F]
    x0: float,
    y0: float,
    spacing: float,
    z_top: float,
    height: wp.array2d(dtype=wp.float32),  # [ny, nx] out: top surface height, NaN where none
    label: wp.array2d(dtype=wp.int32),  # [ny, nx] out: class of that surface, -1 where none
    normal: wp.array2d(dtype=wp.vec3),  # [ny, nx] out: its unit normal, pointing up (for hillshading)
):
    """Cast a vertical ray down at grid point (x0 + j spacing, y0 + i spacing)."""
    i, j = wp.tid()
    o = wp.vec3(x0 + float(j) * spacing, y0 + float(i) * spacing, z_top)
    root = int(-1)
    if group >= 0:
        root = wp.mesh_get_group_root(mesh, group)
    q = wp.mesh_query_ray(mesh, o, wp.vec3(0.0, 0.0, -1.0), 2.0 * z_top + 1.0e5, root)
    if q.result:
        height[i, j] = z_top - q.t
        label[i, j] = face_class[q.face]
        n = q.normal
        if n[2] < 0.0:
            n = -n
        normal[i, j] = n
    else:
        height[i, j] = wp.nan
        label[i, j] = -1
        normal[i, j] = wp.vec3(0.0, 0.0, 1.0)

"""Per-pixel surface attributes of ray hits, in one numba pass (the renderer's hot loop).

For each ray: depth, class id (layout raster on the terrain, triangle class on objects), albedo
(painted markings, world-anchored texture), the normal turned to the viewer, and whether the
surface faces the sun (those pixels get a shadow ray).
"""

from __future__ import annotations

import numpy as np

from segfly.base.jit import njit


@njit(inline="always", cache=True)
def _nearest(img, x0, y0, res, x, y):
    j = int(np.floor((x - x0) / res))
    i = int(np.floor((y - y0) / res))
    if i < 0 or j < 0 or i >= img.shape[0] or j >= img.shape[1]:
        return 0
    return img[i, j]


@njit(inline="always", cache=True)
def _bilinear(img, x0, y0, res, x, y, border):
    c = (x - x0) / res - 0.5
    r = (y - y0) / res - 0.5
    j = int(np.floor(c))
    i = int(np.floor(r))
    if i < 0 or j < 0 or i + 1 >= img.shape[0] or j + 1 >= img.shape[1]:
        return border
    fc, fr = c - j, r - i
    top = img[i, j] * (1.0 - fc) + img[i, j + 1] * fc
    bottom = img[i + 1, j] * (1.0 - fc) + img[i + 1, j + 1] * fc
    return top * (1.0 - fr) + bottom * fr


# Single-threaded: the synthetic renderer runs one process per core.
@njit(cache=True)
def surface_attributes(
    t_hit,
    geometry,
    primitive,
    normals,
    dirs,
    origin,
    terrain_id,
    layout,
    layout_geo,
    marks,
    texture,
    texture_geo,
    object_classes,
    object_albedo,
    albedo_lut,
    texture_lut,
    sky_rgb,
    paint_rgb,
    sun,
):
    """Returns depth, labels, points, normals (towards the viewer), albedo, coarse texture, sun cosine."""
    n = t_hit.shape[0]
    depth = np.zeros(n, np.float32)
    labels = np.zeros(n, np.uint8)
    points = np.zeros((n, 3), np.float32)
    normals_out = np.zeros((n, 3), np.float32)
    albedo = np.empty((n, 3), np.float32)
    coarse = np.zeros(n, np.float32)
    cos_sun = np.zeros(n, np.float32)
    lx0, ly0, lres = layout_geo
    tx0, ty0, tres = texture_geo
    for k in range(n):
        s = t_hit[k]
        if not np.isfinite(s):
            albedo[k, 0], albedo[k, 1], albedo[k, 2] = sky_rgb[0], sky_rgb[1], sky_rgb[2]
            continue
        depth[k] = s
        px = origin[0] + s * dirs[k, 0]
        py = origin[1] + s * dirs[k, 1]
        pz = origin[2] + s * dirs[k, 2]
        points[k, 0], points[k, 1], points[k, 2] = px, py, pz
        nx, ny, nz = normals[k, 0], normals[k, 1], normals[k, 2]
        if nx * dirs[k, 0] + ny * dirs[k, 1] + nz * dirs[k, 2] > 0:  # face the viewer
            nx, ny, nz = -nx, -ny, -nz
        normals_out[k, 0], normals_out[k, 1], normals_out[k, 2] = nx, ny, nz

        painted = False
        if geometry[k] == terrain_id:
            c = _nearest(layout, lx0, ly0, lres, px, py)
            painted = _nearest(marks, lx0, ly0, lres, px, py) > 0
            r, g, b = albedo_lut[c, 0], albedo_lut[c, 1], albedo_lut[c, 2]
        else:
            tri = primitive[k]
            c = object_classes[tri]
            r, g, b = object_albedo[tri, 0], object_albedo[tri, 1], object_albedo[tri, 2]
        if painted:
            r, g, b = paint_rgb[0], paint_rgb[1], paint_rgb[2]
        labels[k] = c

        # Planar texture mapping on the dominant normal axis, anchored to world coordinates.
        ax, ay, az = abs(nx), abs(ny), abs(nz)
        if az >= 0.6:
            u, v = px, py
        elif ax >= ay:
            u, v = py, pz
        else:
            u, v = px, pz
        fine = (_bilinear(texture, tx0, ty0, tres, u, v, 128.0) - 128.0) / 40.0
        coarse[k] = (_bilinear(texture, tx0, ty0, tres, 0.25 * u + 20.0, 0.25 * v + 20.0, 128.0) - 128.0) / 40.0
        gain = 1.0 + 0.5 * texture_lut[c] * fine
        albedo[k, 0], albedo[k, 1], albedo[k, 2] = r * gain, g * gain, b * gain
        cos_sun[k] = max(0.0, nx * sun[0] + ny * sun[1] + nz * sun[2])
    return depth, labels, points, normals_out, albedo, coarse, cos_sun


@njit(cache=True)
def apply_shadow_map(points, cos_sun, sun_depth, frame, res, bias):
    """Scale ``cos_sun`` by how much of the point the sun's depth map sees (0 = in shadow).

    ``frame`` rows: e1, e2 (map axes), sun direction, and (a0, b0, height) of the map's plane.
    """
    e1, e2, sun, geo = frame[0], frame[1], frame[2], frame[3]
    for k in range(points.shape[0]):
        if cos_sun[k] <= 0:
            continue
        p0, p1, p2 = points[k, 0], points[k, 1], points[k, 2]
        a = p0 * e1[0] + p1 * e1[1] + p2 * e1[2]
        b = p0 * e2[0] + p1 * e2[1] + p2 * e2[2]
        along = geo[2] - (p0 * sun[0] + p1 * sun[1] + p2 * sun[2])  # distance from the map plane
        # Bilinear percentage-closer filtering: the lit fraction of the four nearest texels gives
        # soft, world-anchored shadow edges instead of texel-sized steps.
        c = (a - geo[0]) / res - 0.5
        r = (b - geo[1]) / res - 0.5
        j, i = int(np.floor(c)), int(np.floor(r))
        if i < 0 or j < 0 or i + 1 >= sun_depth.shape[0] or j + 1 >= sun_depth.shape[1]:
            continue
        fc, fr = c - j, r - i
        # the bias grows on surfaces the sun grazes, where depth varies most within a texel
        limit = along - (bias + 2.0 * res / max(cos_sun[k], 0.2))
        lit = (
            (sun_depth[i, j] >= limit) * (1 - fc) * (1 - fr)
            + (sun_depth[i, j + 1] >= limit) * fc * (1 - fr)
            + (sun_depth[i + 1, j] >= limit) * (1 - fc) * fr
            + (sun_depth[i + 1, j + 1] >= limit) * fc * fr
        )
        cos_sun[k] *= lit

"""Registered RGB images (``RGB_aligned``): the RGB frame resampled into its thermal twin's image plane.

Both warps are built as one ``cv2.remap`` grid over the thermal pixels (one interpolation, not a chain
of resamplings), which the RGB image and, with nearest-neighbour sampling, its labels go through.

- ``box`` (paper 3.4): the cloud points the registered thermal camera sees are projected into the
  undistorted (pinhole) thermal and RGB images; their extremal coordinates give one box in each, and
  the box-to-box map (scale and offset per axis) takes the undistorted thermal plane to the
  undistorted RGB plane. A thermal pixel is undistorted through the thermal lens, mapped, and
  distorted through the RGB lens: the lens-distortion transfer. ``distortion_transfer=False`` is the
  paper's ablation: the RGB box cropped and resized to the thermal frame, the thermal lens ignored.
- ``depth`` (ours): every thermal pixel is back-projected at the depth rendered from the cloud and
  projected into the RGB camera, so parallax and the rotation between the two cameras are followed per
  pixel; a pixel whose point the RGB camera does not see (nearer RGB depth by more than tau) samples
  nothing (0), and one beyond the reconstructed scene (no depth) takes the box warp's mapping.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from segfly.base.camera import Camera, Pose, project, unproject_normalized
from segfly.geometry.tiles import PointTiles
from segfly.geometry.zbuffer import visible_points
from segfly.render.semantic import RenderSettings, render_depth

WARPS = ("box", "depth")


@dataclass(frozen=True)
class Twin:
    """One RGB-T pair in the registered world: the thermal and the RGB camera with their poses."""

    thermal_pose: Pose
    thermal_camera: Camera
    rgb_pose: Pose
    rgb_camera: Camera


def _pinhole(uv_or_xy: np.ndarray, camera: Camera) -> np.ndarray:
    """Normalised coordinates -> pixels of the undistorted (pinhole) image with the camera's K."""
    return uv_or_xy * [camera.fx, camera.fy] + [camera.cx, camera.cy]


def _normalised(points_world: np.ndarray, pose: Pose) -> np.ndarray:
    cam = pose.transform(points_world)
    return cam[:, :2] / cam[:, 2:3]


def support_boxes(points: np.ndarray, twin: Twin, tiles: PointTiles | None = None, tolerance_m: float = 0.2):
    """The boxes ``(lo, hi)`` of the thermal view's visible points in the undistorted thermal and RGB images."""
    seen = points[visible_points(points, twin.thermal_pose, twin.thermal_camera, tolerance_m, tiles=tiles)]
    if len(seen) < 3:
        raise ValueError(f"only {len(seen)} cloud points in the thermal view: no support box")
    th = _pinhole(_normalised(seen, twin.thermal_pose), twin.thermal_camera)
    rgb = _pinhole(_normalised(seen, twin.rgb_pose), twin.rgb_camera)
    return (th.min(0), th.max(0)), (rgb.min(0), rgb.max(0))


def box_maps(points: np.ndarray, twin: Twin, tiles: PointTiles | None = None, distortion_transfer: bool = True):
    """remap grids (x, y in the distorted RGB image) for every thermal pixel, the paper's box warp.

    Without the distortion transfer the RGB box is stretched over the thermal frame's pixel edges
    (the paper's crop and resize), and thermal pixels are taken as they are, lens and all."""
    (th_lo, th_hi), (rgb_lo, rgb_hi) = support_boxes(points, twin, tiles)
    camera = twin.thermal_camera
    if distortion_transfer:
        th = _pinhole(camera.normalized_grid(), camera)
    else:
        th, th_lo = camera.pixel_grid(), np.array([-0.5, -0.5])
        th_hi = np.array([camera.width - 0.5, camera.height - 0.5])
    scale = (rgb_hi - rgb_lo) / np.maximum(th_hi - th_lo, 1e-9)
    rgb_pinhole = rgb_lo + (th - th_lo) * scale
    xy = (rgb_pinhole - [twin.rgb_camera.cx, twin.rgb_camera.cy]) / [twin.rgb_camera.fx, twin.rgb_camera.fy]
    uv = twin.rgb_camera.normalized_to_pixels(xy)
    return uv[..., 0].astype(np.float32), uv[..., 1].astype(np.float32)


def depth_maps(
    points: np.ndarray,
    twin: Twin,
    tiles: PointTiles | None = None,
    thermal: RenderSettings | None = None,
    rgb: RenderSettings | None = None,
):
    """remap grids for every thermal pixel through its rendered depth, with the RGB occlusion test."""
    thermal = thermal or RenderSettings.for_modality("thermal", twin.thermal_camera.width)
    rgb = rgb or RenderSettings.for_modality("rgb", twin.rgb_camera.width)
    depth = render_depth(points, twin.thermal_pose, twin.thermal_camera, thermal, tiles)
    xy = twin.thermal_camera.normalized_grid().reshape(-1, 2)
    has_depth = np.isfinite(depth.ravel())
    uv = np.full((len(xy), 2), -10.0)  # far outside: samples the border (0)
    if not has_depth.all():
        box = box_maps(points, twin, tiles)
        uv[~has_depth] = np.stack([box[0].ravel(), box[1].ravel()], axis=1)[~has_depth]
    world = unproject_normalized(xy[has_depth], depth.ravel()[has_depth], twin.thermal_pose)
    uv_rgb, z_rgb = project(world, twin.rgb_pose, twin.rgb_camera)
    rgb_depth = render_depth(points, twin.rgb_pose, twin.rgb_camera, rgb, tiles)
    inside = twin.rgb_camera.contains(uv_rgb) & (z_rgb > 0)
    i = np.clip(np.rint(uv_rgb[:, 1]), 0, twin.rgb_camera.height - 1).astype(np.int64)
    j = np.clip(np.rint(uv_rgb[:, 0]), 0, twin.rgb_camera.width - 1).astype(np.int64)
    seen = inside & (z_rgb <= rgb_depth[i, j] + rgb.tau_m)
    uv[np.flatnonzero(has_depth)[seen]] = uv_rgb[seen]
    uv = uv.reshape(*depth.shape, 2)
    return uv[..., 0].astype(np.float32), uv[..., 1].astype(np.float32)


def warp_maps(method: str, points: np.ndarray, twin: Twin, tiles: PointTiles | None = None, **options):
    if method == "box":
        return box_maps(points, twin, tiles, **options)
    if method == "depth":
        return depth_maps(points, twin, tiles, **options)
    raise ValueError(f"registration.warp: {method!r} is not one of {WARPS}")


def apply(image: np.ndarray, maps, labels: bool = False) -> np.ndarray:
    """The RGB image (linear) or a label map (nearest) resampled through ``maps``; outside = 0."""
    interpolation = cv2.INTER_NEAREST if labels else cv2.INTER_LINEAR
    return cv2.remap(image, maps[0], maps[1], interpolation, borderMode=cv2.BORDER_CONSTANT, borderValue=0)

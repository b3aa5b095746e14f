"""Ray-cast rendering of the synthetic world through the full camera model (open3d's RaycastingScene).

Each pixel centre's ray comes from :meth:`Camera.ray_directions` (the iterative undistortion), so
images, labels and depth are exactly consistent with :func:`segfly.camera.project`. Appearance is a
function of the world point only (albedo, world-anchored texture, Lambertian sun with cast
shadows), so a surface point looks alike from every view and feature matching works.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import open3d as o3d

from ..camera import Camera, Pose
from ..taxonomy import Taxonomy
from .shading import shadow_rays, surface_attributes
from .world import MATERIALS, Raster, World

SUN = np.array([0.35, 0.25, 0.9]) / np.linalg.norm([0.35, 0.25, 0.9])
SKY_RGB = (135, 170, 210)
PAINT_RGB = (232, 232, 226)
AMBIENT = 0.42
THERMAL_RANGE_C = (0.0, 60.0)   # temperature mapped to DN 0..255


@dataclass
class SurfaceHits:
    """What each pixel's ray hit. ``depth`` is camera-frame z in metres, 0 where nothing was hit."""

    depth: np.ndarray
    labels: np.ndarray
    points: np.ndarray
    normals: np.ndarray
    albedo: np.ndarray
    sunlit: np.ndarray
    hit: np.ndarray
    coarse_texture: np.ndarray  # larger-scale texture driving thermal variation


def _geo(raster: Raster) -> np.ndarray:
    return np.array([raster.x0, raster.y0, raster.res], np.float64)


class Renderer:
    def __init__(self, world: World, taxonomy: Taxonomy, threads: int = 0):
        self.world, self.threads = world, threads
        self.scene = o3d.t.geometry.RaycastingScene()
        self.terrain_id = self.scene.add_triangles(
            o3d.core.Tensor(world.terrain_vertices.astype(np.float32)),
            o3d.core.Tensor(world.terrain_triangles.astype(np.uint32)))
        self.object_id = self.scene.add_triangles(
            o3d.core.Tensor(world.object_vertices.astype(np.float32)),
            o3d.core.Tensor(world.object_triangles.astype(np.uint32)))
        self.albedo_lut = np.zeros((256, 3), np.float32)
        self.texture_lut = np.zeros(256, np.float32)
        self.temperature_lut = np.zeros(256, np.float32)
        for name, m in MATERIALS.items():
            i = taxonomy.id_of(name)
            self.albedo_lut[i], self.texture_lut[i], self.temperature_lut[i] = m["albedo"], m["texture"], m["temperature_c"]
        self._rays: dict[Camera, np.ndarray] = {}

    def _camera_rays(self, camera: Camera) -> np.ndarray:
        if camera not in self._rays:
            self._rays[camera] = camera.ray_directions().astype(np.float32)
        return self._rays[camera]

    def cast(self, camera: Camera, pose: Pose) -> SurfaceHits:
        dirs = self._camera_rays(camera).reshape(-1, 3) @ pose.R.astype(np.float32)  # R^T d, row form
        origin = pose.center.astype(np.float32)
        rays = np.concatenate([np.broadcast_to(origin, dirs.shape), dirs], axis=1)
        ans = self.scene.cast_rays(o3d.core.Tensor(rays), nthreads=self.threads)
        w = self.world
        depth, labels, points, normals, albedo, coarse, cos_sun = surface_attributes(
            ans["t_hit"].numpy(), ans["geometry_ids"].numpy(), ans["primitive_ids"].numpy(),
            ans["primitive_normals"].numpy(), dirs, origin, self.terrain_id,
            w.layout.data, _geo(w.layout), w.markings.data, w.texture.data, _geo(w.texture),
            w.object_classes, w.object_albedo, self.albedo_lut, self.texture_lut,
            np.asarray(SKY_RGB, np.float32), np.asarray(PAINT_RGB, np.float32), SUN.astype(np.float32))

        # Cast shadows: one ray towards the sun from every surface that faces it.
        rays, lit = shadow_rays(points, normals, cos_sun, SUN.astype(np.float32))
        occluded = self.scene.test_occlusions(o3d.core.Tensor(rays), nthreads=self.threads).numpy()
        cos_sun[lit[occluded]] = 0.0

        shape = (camera.height, camera.width)
        return SurfaceHits(depth=depth.reshape(shape), labels=labels.reshape(shape), points=points.reshape(shape + (3,)),
                           normals=normals.reshape(shape + (3,)), albedo=albedo.reshape(shape + (3,)),
                           sunlit=cos_sun.reshape(shape), hit=(depth > 0).reshape(shape),
                           coarse_texture=coarse.reshape(shape))

    def rgb(self, hits: SurfaceHits, rng: np.random.Generator, noise_dn: float = 1.5) -> np.ndarray:
        shade = np.where(hits.hit, AMBIENT + (1 - AMBIENT) * hits.sunlit, 1.0)
        image = hits.albedo * shade[..., None] + noise_dn * rng.standard_normal(hits.albedo.shape, np.float32)
        return np.clip(image, 0, 255).astype(np.uint8)

    def thermal(self, hits: SurfaceHits, rng: np.random.Generator, blur_px: float = 0.8,
                noise_dn: float = 1.0, sun_heating_c: float = 6.0) -> np.ndarray:
        """Single-channel 8-bit thermal image: per-class temperature, texture, sun heating, blur, noise."""
        temperature = (self.temperature_lut[hits.labels] + 1.2 * hits.coarse_texture
                       + sun_heating_c * hits.sunlit)
        lo, hi = THERMAL_RANGE_C
        dn = np.where(hits.hit, (temperature - lo) / (hi - lo) * 255.0, 0.0).astype(np.float32)
        dn = cv2.GaussianBlur(dn, (0, 0), blur_px) + noise_dn * rng.standard_normal(dn.shape, np.float32)
        return np.clip(dn, 0, 255).astype(np.uint8)

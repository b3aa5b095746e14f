"""Ray-cast rendering of the synthetic world through the full camera model (open3d's RaycastingScene).

Each pixel centre's ray comes from :meth:`Camera.ray_directions` (the iterative undistortion), so
images, labels and depth are exactly consistent with :func:`segfly.base.camera.project`. Appearance is a
function of the world point only (albedo, world-anchored texture, Lambertian sun with cast
shadows), so a surface point looks alike from every view and feature matching works.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import open3d as o3d

from segfly.base.camera import Camera, Pose
from segfly.base.taxonomy import Taxonomy
from segfly.synth.shading import apply_shadow_map, surface_attributes
from segfly.synth.world import MATERIALS, Raster, World

SUN = np.array([0.35, 0.25, 0.9]) / np.linalg.norm([0.35, 0.25, 0.9])
SKY_RGB = (135, 170, 210)
PAINT_RGB = (232, 232, 226)
AMBIENT = 0.42
THERMAL_RANGE_C = (0.0, 60.0)  # temperature mapped to DN 0..255
SHADOW_MAP_RES_M = 0.08  # sun depth-map texel; filtered, so shadow edges stay smooth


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
            o3d.core.Tensor(world.terrain_triangles.astype(np.uint32)),
        )
        self.object_id = self.scene.add_triangles(
            o3d.core.Tensor(world.object_vertices.astype(np.float32)),
            o3d.core.Tensor(world.object_triangles.astype(np.uint32)),
        )
        self.albedo_lut = np.zeros((256, 3), np.float32)
        self.texture_lut = np.zeros(256, np.float32)
        self.temperature_lut = np.zeros(256, np.float32)
        for name, m in MATERIALS.items():
            i = taxonomy.id_of(name)
            self.albedo_lut[i], self.texture_lut[i], self.temperature_lut[i] = (
                m["albedo"],
                m["texture"],
                m["temperature_c"],
            )
        self._rays: dict[Camera, np.ndarray] = {}
        self.sun_depth, self.sun_frame = self._sun_depth_map()

    def _sun_depth_map(self):
        """Depth of the world seen from the sun (orthographic): cast shadows for every view at the
        cost of one ray per map cell, once, instead of one shadow ray per pixel and frame."""
        sun = SUN
        e1 = np.cross([0.0, 0.0, 1.0], sun)
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(sun, e1)
        lo = self.world.terrain_vertices.min(axis=0)
        hi = np.maximum(
            self.world.terrain_vertices.max(axis=0),
            self.world.object_vertices.max(axis=0) if len(self.world.object_vertices) else lo,
        )
        corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
        a, b, h = corners @ e1, corners @ e2, corners @ sun
        top = h.max() + 1.0
        n_a = int(np.ceil((a.max() - a.min()) / SHADOW_MAP_RES_M))
        n_b = int(np.ceil((b.max() - b.min()) / SHADOW_MAP_RES_M))
        ga = a.min() + (np.arange(n_a) + 0.5) * SHADOW_MAP_RES_M
        gb = b.min() + (np.arange(n_b) + 0.5) * SHADOW_MAP_RES_M
        depth = np.empty((n_b, n_a), np.float32)
        for i0 in range(0, n_b, 512):  # in bands, to bound memory
            A, B = np.meshgrid(ga, gb[i0 : i0 + 512])
            origins = A[..., None] * e1 + B[..., None] * e2 + top * sun
            rays = np.concatenate([origins, np.broadcast_to(-sun, origins.shape)], axis=-1).astype(np.float32)
            t = self.scene.cast_rays(o3d.core.Tensor(rays.reshape(-1, 6)), nthreads=self.threads)["t_hit"].numpy()
            depth[i0 : i0 + 512] = np.minimum(t, 1e6).reshape(A.shape)
        frame = np.array([e1, e2, sun, [a.min(), b.min(), top]], np.float64)
        return depth, frame

    def _camera_rays(self, camera: Camera) -> np.ndarray:
        if camera not in self._rays:
            self._rays[camera] = camera.ray_directions().astype(np.float32)
        return self._rays[camera]

    def cast(self, camera: Camera, pose: Pose) -> SurfaceHits:
        dirs = self._camera_rays(camera).reshape(-1, 3) @ pose.R.astype(np.float32)  # R^T d, row form
        origin = pose.center.astype(np.float32)
        rays = np.concatenate([np.broadcast_to(origin, dirs.shape), dirs], axis=1)
        ans = self.scene.cast_rays(o3d.core.Tensor.from_numpy(rays), nthreads=self.threads)
        w = self.world
        depth, labels, points, normals, albedo, coarse, cos_sun = surface_attributes(
            ans["t_hit"].numpy(),
            ans["geometry_ids"].numpy(),
            ans["primitive_ids"].numpy(),
            ans["primitive_normals"].numpy(),
            dirs,
            origin,
            self.terrain_id,
            w.layout.data,
            _geo(w.layout),
            w.markings.data,
            w.texture.data,
            _geo(w.texture),
            w.object_classes,
            w.object_albedo,
            self.albedo_lut,
            self.texture_lut,
            np.asarray(SKY_RGB, np.float32),
            np.asarray(PAINT_RGB, np.float32),
            SUN.astype(np.float32),
        )

        apply_shadow_map(points, cos_sun, self.sun_depth, self.sun_frame, SHADOW_MAP_RES_M, 0.05)

        shape = (camera.height, camera.width)
        return SurfaceHits(
            depth=depth.reshape(shape),
            labels=labels.reshape(shape),
            points=points.reshape(shape + (3,)),
            normals=normals.reshape(shape + (3,)),
            albedo=albedo.reshape(shape + (3,)),
            sunlit=cos_sun.reshape(shape),
            hit=(depth > 0).reshape(shape),
            coarse_texture=coarse.reshape(shape),
        )

    def rgb(self, hits: SurfaceHits, rng: np.random.Generator, noise_dn: float = 1.5) -> np.ndarray:
        shade = np.where(hits.hit, AMBIENT + (1 - AMBIENT) * hits.sunlit, 1.0)
        image = hits.albedo * shade[..., None] + noise_dn * rng.standard_normal(hits.albedo.shape, np.float32)
        return np.clip(image, 0, 255).astype(np.uint8)

    def thermal(
        self,
        hits: SurfaceHits,
        rng: np.random.Generator,
        blur_px: float = 0.8,
        noise_dn: float = 1.0,
        sun_heating_c: float = 6.0,
    ) -> np.ndarray:
        """Single-channel 8-bit thermal image: per-class temperature, texture, sun heating, blur, noise."""
        temperature = self.temperature_lut[hits.labels] + 1.2 * hits.coarse_texture + sun_heating_c * hits.sunlit
        lo, hi = THERMAL_RANGE_C
        dn = np.where(hits.hit, (temperature - lo) / (hi - lo) * 255.0, 0.0).astype(np.float32)
        dn = cv2.GaussianBlur(dn, (0, 0), blur_px) + noise_dn * rng.standard_normal(dn.shape, np.float32)
        return np.clip(dn, 0, 255).astype(np.uint8)

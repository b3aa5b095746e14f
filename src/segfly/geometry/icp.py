"""Alignment of the thermal cloud to the RGB cloud (paper 3.4): ``T_reg`` and the registered thermal poses.

``T_reg`` maps thermal-reconstruction coordinates into the RGB world, ``X_rgb = s R X_th + t``. A
thermal camera centre ``C`` moves to ``T_reg(C)`` and its world-to-camera rotation to ``R_cw R^T``
(the paper's ``T_reg o T_th,ref``, for camera-to-world poses).

ICP is open3d's point-to-plane with a Tukey kernel, coarse to fine over voxel sizes, from the
geo-referenced start (identity), on the thermal dense cloud. The finest level departs from the paper
in two measured ways (default RGB-T scene, registered thermal pose error vs truth):

- it fits a similarity (``scale: true``): a thermal SfM held by metre-level position priors carries a
  scale error of its own (0.12 %: 6 cm at 50 m) that no rigid motion removes;
- it fits the thermal SfM's tie points when given: they are triangulated with the thermal cameras,
  while the dense thermal depths sit 4-5 cm off them (low-resolution, blurred stereo), and aligning
  that bias moves the cameras by as much (median 6.9 -> 2.3 cm).

An alignment that leaves too few thermal points near the RGB surface, fits them badly, or moves
further than the recorded poses can be off is refused with the numbers named, rather than passed on
to the thermal labels.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import open3d as o3d
from scipy.spatial import cKDTree

from segfly.base.camera import Pose, Similarity, axis_angle_to_matrix, rotation_angle_deg

log = logging.getLogger(__name__)


class RegistrationError(RuntimeError):
    pass


@dataclass(frozen=True)
class IcpSettings:
    voxels_m: tuple = (1.0, 0.4, 0.15)  # coarse to fine; each level starts from the last
    distance_factor: float = 3.0  # correspondences within factor x voxel
    max_iterations: int = 60
    min_fitness: float = 0.5  # share of thermal points with an RGB partner, finest level
    max_rmse_m: float = 0.25  # inlier RMSE at the finest level (thermal clouds are noisy)
    max_translation_m: float = 10.0  # the recorded thermal poses are metres off, not tens
    max_rotation_deg: float = 5.0
    max_scale_change: float = 0.02
    scale: bool = True  # a similarity at the finest level (see module docstring)
    scale_samples: int = 200_000  # thermal points the similarity fit uses


@dataclass
class Alignment:
    transform: Similarity  # T_reg: thermal reconstruction -> RGB world
    levels: list  # per voxel level: voxel_m, fitness, inlier_rmse_m

    @property
    def fitness(self) -> float:
        return self.levels[-1]["fitness"]

    @property
    def rmse_m(self) -> float:
        return self.levels[-1]["inlier_rmse_m"]

    def problems(self, s: IcpSettings) -> list[str]:
        """Why this alignment cannot be trusted (empty when it can)."""
        shift, turn = float(np.linalg.norm(self.transform.t)), rotation_angle_deg(self.transform.R)
        checks = [
            (self.fitness < s.min_fitness, f"fitness {self.fitness:.3f} < {s.min_fitness} (too little overlap)"),
            (self.rmse_m > s.max_rmse_m, f"inlier RMSE {self.rmse_m:.3f} m > {s.max_rmse_m} m"),
            (shift > s.max_translation_m, f"translation {shift:.2f} m > {s.max_translation_m} m (diverged)"),
            (turn > s.max_rotation_deg, f"rotation {turn:.2f} deg > {s.max_rotation_deg} deg (diverged)"),
            (
                abs(self.transform.scale - 1) > s.max_scale_change,
                f"scale {self.transform.scale:.4f} off 1 by more than {s.max_scale_change} (diverged)",
            ),
        ]
        return [message for failed, message in checks if failed]


def _level_cloud(xyz: np.ndarray, voxel: float, normals: bool) -> o3d.geometry.PointCloud:
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(xyz, np.float64)))
    cloud = cloud.voxel_down_sample(voxel)
    if normals:
        cloud.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=2.5 * voxel, max_nn=30))
    return cloud


def align(
    thermal_xyz: np.ndarray,
    rgb_xyz: np.ndarray,
    settings: IcpSettings = IcpSettings(),
    tie_points: np.ndarray | None = None,
) -> Alignment:
    """``T_reg`` taking the thermal cloud onto the RGB cloud: rigid levels coarse to fine; the finest a
    similarity when ``settings.scale``, fitted to ``tie_points`` (the thermal SfM's) when given."""
    if len(thermal_xyz) == 0 or len(rgb_xyz) == 0:
        raise RegistrationError(f"nothing to align: {len(thermal_xyz)} thermal and {len(rgb_xyz)} RGB points")
    T, levels = Similarity(1.0, np.eye(3), np.zeros(3)), []
    for n, voxel in enumerate(settings.voxels_m):
        target = _level_cloud(rgb_xyz, voxel, normals=True)
        similarity = settings.scale and n == len(settings.voxels_m) - 1
        if similarity:
            source = tie_points if tie_points is not None and len(tie_points) else thermal_xyz
            source = np.asarray(_level_cloud(source, voxel, normals=False).points)
            T, level = fit_similarity(
                source,
                np.asarray(target.points),
                np.asarray(target.normals),
                T,
                settings.distance_factor * voxel,
                voxel,
                settings.scale_samples,
            )
        else:
            source = np.asarray(_level_cloud(thermal_xyz, voxel, normals=False).points)
            T, level = _rigid_icp(source, target, T, voxel, settings)
        fit = ("similarity" if similarity else "rigid") + (
            ", tie points" if similarity and tie_points is not None else ""
        )
        levels.append(dict(voxel_m=voxel, fit=fit, **level))
        log.info(
            "%s ICP at %.2f m voxels: fitness %.3f, inlier RMSE %.3f m, scale %.5f",
            fit,
            voxel,
            level["fitness"],
            level["inlier_rmse_m"],
            T.scale,
        )
    return Alignment(T, levels)


def _rigid_icp(
    source: np.ndarray, target: o3d.geometry.PointCloud, start: Similarity, voxel: float, settings: IcpSettings
) -> tuple[Similarity, dict]:
    """open3d's point-to-plane ICP with a Tukey kernel (the start's scale is applied to the source first)."""
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(start.scale * source))
    rigid = np.eye(4)
    rigid[:3, :3], rigid[:3, 3] = start.R, start.t
    result = o3d.pipelines.registration.registration_icp(
        cloud,
        target,
        settings.distance_factor * voxel,
        rigid,
        o3d.pipelines.registration.TransformationEstimationPointToPlane(o3d.pipelines.registration.TukeyLoss(k=voxel)),
        o3d.pipelines.registration.ICPConvergenceCriteria(max_iteration=settings.max_iterations),
    )
    M = np.asarray(result.transformation)
    return (
        Similarity(start.scale, M[:3, :3], M[:3, 3]),
        dict(fitness=float(result.fitness), inlier_rmse_m=float(result.inlier_rmse)),
    )


def fit_similarity(
    source: np.ndarray,
    target: np.ndarray,
    normals: np.ndarray,
    start: Similarity,
    max_distance: float,
    tukey_k: float,
    samples: int = 200_000,
    iterations: int = 30,
    seed: int = 0,
) -> tuple[Similarity, dict]:
    """Point-to-plane ICP over (scale, rotation, translation): Gauss-Newton with Tukey weights.

    Each step linearises ``n . ((1 + ds)(I + [w]x)(p - c) + c + dt - q)`` about the current points
    ``p`` (``c`` their centroid, so scale and translation do not trade off) and their nearest
    target points ``q`` with normals ``n``.
    """
    rng = np.random.default_rng(seed)
    if len(source) > samples:
        source = source[rng.choice(len(source), samples, replace=False)]
    tree, T = cKDTree(target), start
    for _ in range(iterations):
        p = T.apply(source)
        dist, idx = tree.query(p, distance_upper_bound=max_distance, workers=-1)
        near = np.isfinite(dist)
        if near.sum() < 100:  # nothing to fit to: leave the fitness to say so
            break
        p, q, n = p[near], target[idx[near]], normals[idx[near]]
        r = np.einsum("ij,ij->i", n, p - q)
        w = np.where(np.abs(r) < tukey_k, (1 - (r / tukey_k) ** 2) ** 2, 0.0)
        c = p.mean(0)
        d = p - c
        J = np.column_stack([np.cross(d, n), n, np.einsum("ij,ij->i", n, d)])
        step = np.linalg.solve((J * w[:, None]).T @ J + 1e-9 * np.eye(7), -(J * w[:, None]).T @ r)
        omega, dt, ds = step[:3], step[3:6], step[6]
        R_step = axis_angle_to_matrix(omega)
        T = Similarity((1 + ds) * T.scale, R_step @ T.R, (1 + ds) * R_step @ (T.t - c) + c + dt)
        if np.linalg.norm(omega) < 1e-8 and np.linalg.norm(dt) < 1e-6 and abs(ds) < 1e-8:
            break
    dist, _ = tree.query(T.apply(source), distance_upper_bound=max_distance, workers=-1)
    near = np.isfinite(dist)
    return T, dict(
        fitness=float(near.mean()), inlier_rmse_m=float(np.sqrt(np.mean(dist[near] ** 2))) if near.any() else np.inf
    )


def registered_poses(poses: dict[str, Pose], transform: Similarity) -> dict[str, Pose]:
    """Thermal world-to-camera poses moved into the RGB world (centres through ``T_reg``, rotations by R)."""
    return {frame_id: transform.move(pose) for frame_id, pose in poses.items()}

"""One scene's registration: ``T_reg``, the registered thermal poses, the cameras they go with, a report;
and the ``RGB_aligned`` images of a batch of thermal frames."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pandas as pd

from segfly.base.camera import Camera, Pose, rotation_angle_deg
from segfly.base.io import markdown_table, read_image, write_image, write_parquet, write_table, write_yaml
from segfly.base.logs import naming_frame
from segfly.base.parallel import map_frames
from segfly.base.progress import Progress
from segfly.geometry.icp import Alignment, IcpSettings, RegistrationError, align, registered_poses
from segfly.geometry.tiles import PointTiles
from segfly.inputs.manifest import pose_table
from segfly.inputs.survey import pose_of, write_cameras
from segfly.register.warp import Twin, apply, warp_maps

log = logging.getLogger(__name__)


def report(alignment: Alignment, frames: int) -> pd.DataFrame:
    T = alignment.transform
    summary = dict(
        thermal_frames=frames,
        translation_m=float(np.linalg.norm(T.t)),
        rotation_deg=rotation_angle_deg(T.R),
        scale=T.scale,
    )
    return pd.DataFrame([{**level, **summary} for level in alignment.levels])


def merged_cameras(frames: pd.DataFrame, rgb: dict[str, Camera], thermal: dict[str, Camera]) -> dict[str, Camera]:
    """The RGB reconstruction's cameras with the thermal reconstruction's refined thermal cameras."""
    thermal_ids = set(frames.camera_id[frames.modality == "thermal"])
    return {**rgb, **{cid: cam for cid, cam in thermal.items() if cid in thermal_ids}}


def register_scene(
    scene: str,
    thermal_xyz: np.ndarray,
    rgb_xyz: np.ndarray,
    thermal_poses: pd.DataFrame,
    cameras: dict[str, Camera],
    out_dir: str | Path,
    settings: IcpSettings = IcpSettings(),
    tie_points: np.ndarray | None = None,
) -> Alignment:
    """``transform.yaml``, ``poses.parquet`` (registered thermal), ``cameras.yaml``, ``report.{md,parquet}``.

    Raises :class:`RegistrationError` naming the scene when the alignment fails its checks; nothing
    is written then, so the thermal labels and ``RGB_aligned`` of that scene are not built on it.
    """
    out_dir = Path(out_dir)
    alignment = align(thermal_xyz, rgb_xyz, settings, tie_points)
    table = report(alignment, len(thermal_poses))
    log.info("registration of %s:\n%s", scene, markdown_table(table, "{:.4f}"))
    problems = alignment.problems(settings)
    if problems:
        raise RegistrationError(
            f"scene {scene}: the thermal cloud does not align to the RGB cloud: "
            + "; ".join(problems)
            + ". Its thermal labels and RGB_aligned images are not built; "
            "check the thermal calibration and the thermal reconstruction report"
        )
    poses = registered_poses(
        {r.frame_id: pose_of(r) for r in thermal_poses.itertuples(index=False)}, alignment.transform
    )
    T = alignment.transform
    write_yaml(
        out_dir / "transform.yaml",
        {
            "scale": T.scale,
            "R": T.R.tolist(),
            "t": T.t.tolist(),
            "matrix": T.matrix().tolist(),
            "levels": alignment.levels,
        },
    )
    write_parquet(out_dir / "poses.parquet", pose_table(poses))
    write_cameras(out_dir / "cameras.yaml", cameras)
    write_table(out_dir / "report", table.assign(scene=scene))
    return alignment


def twins(frames: pd.DataFrame, poses: dict[str, Pose], cameras: dict[str, Camera]) -> dict[str, Twin]:
    """thermal frame_id -> its RGB-T pair (frames whose twin is missing are left out)."""
    camera_of = dict(zip(frames.frame_id, frames.camera_id))
    pairs = {}
    for row in frames[frames.modality == "thermal"].itertuples(index=False):
        rgb = row.pair_id
        if isinstance(rgb, str) and rgb in camera_of and rgb in poses:
            pairs[row.frame_id] = Twin(poses[row.frame_id], cameras[row.camera_id], poses[rgb], cameras[camera_of[rgb]])
    return pairs


def _valid_fraction(image: np.ndarray) -> float:
    """The share of an RGB image's pixels that are not black (channels OR'ed, faster than a max over the channel
    axis: docs/decisions/0005-array-steps.md)."""
    return float(np.count_nonzero(image[..., 0] | image[..., 1] | image[..., 2]) / image[..., 0].size)


def write_aligned(
    points: np.ndarray,
    frames: pd.DataFrame,
    batch: pd.DataFrame,
    poses: dict[str, Pose],
    cameras: dict[str, Camera],
    method: str,
    out_dir: str | Path,
    threads: int = 1,
) -> pd.DataFrame:
    """``<thermal frame_id>.png``: the twin RGB frame in the thermal image plane, per frame of ``batch``
    (``threads`` frames at a time)."""
    out_dir = Path(out_dir)
    pairs, tiles = twins(frames, poses, cameras), PointTiles(points)
    image_of = dict(zip(frames.frame_id, frames.image_path))
    pair_of = dict(zip(frames.frame_id, frames.pair_id))
    for frame_id in batch.frame_id:
        if frame_id not in pairs:
            log.warning("%s: no RGB twin in the scene; no RGB_aligned image", frame_id)
    todo = [frame_id for frame_id in batch.frame_id if frame_id in pairs]

    def align_one(k):
        frame_id = todo[k]
        with naming_frame(frame_id, "RGB_aligned"):
            rgb = read_image(image_of[pair_of[frame_id]])
            try:
                aligned = apply(rgb, warp_maps(method, points, pairs[frame_id], tiles))
            except ValueError as err:  # no cloud in the thermal view (beyond the reconstructed scene)
                log.warning("%s: %s; its RGB_aligned image is black", frame_id, err)
                camera = pairs[frame_id].thermal_camera
                aligned = np.zeros((camera.height, camera.width, 3), np.uint8)
            write_image(out_dir / f"{frame_id}.png", aligned)
        return {
            "frame_id": frame_id,
            "rgb_frame_id": pair_of[frame_id],
            "valid_fraction": _valid_fraction(aligned),
        }

    rows, progress = [], Progress(f"RGB_aligned ({method}) of {len(batch)} frames", len(batch), log)
    for row in map_frames(align_one, range(len(todo)), threads):
        rows.append(row)
        progress.step()
    table = pd.DataFrame(rows, columns=["frame_id", "rgb_frame_id", "valid_fraction"])
    write_parquet(out_dir / "aligned.parquet", table)
    return table

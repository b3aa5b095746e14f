"""Existing reconstructions in: a dense cloud (PLY, LAS or LAZ) with a COLMAP model or a pose
table, as Metashape, Pix4D, OpenDroneMap and COLMAP users have them; a COLMAP model without a dense
cloud is densified by our CPU MVS.

The cloud must be in the survey's world frame; one that lies far from the cameras (another datum or
a local frame) is refused with the offset named. Visibility is recomputed by z-buffer per frame.
"""

from __future__ import annotations

import logging
from pathlib import Path

import laspy
import numpy as np
import pandas as pd

from segfly.base.camera import Camera
from segfly.base.io import write_parquet
from segfly.base.progress import Progress
from segfly.geometry.cloud import Visibility, read_ply, voxel_mean, write_ply
from segfly.geometry.zbuffer import visible_points
from segfly.inputs.manifest import POSE_TABLE_COLUMNS
from segfly.inputs.survey import pose_of, write_cameras
from segfly.recon.dense import cpu_mvs
from segfly.recon.mvs_cpu import MvsSettings
from segfly.recon.sfm import ReconstructionError, SparseModel

log = logging.getLogger(__name__)


def read_cloud(path: str | Path) -> np.ndarray:
    path = Path(path)
    if path.suffix.lower() == ".ply":
        return read_ply(path)["xyz"]
    if path.suffix.lower() in (".las", ".laz"):
        las = laspy.read(path)
        return np.stack([las.x, las.y, las.z], axis=1).astype(np.float64)
    raise ReconstructionError(f"{path}: unsupported cloud format {path.suffix!r} (PLY, LAS or LAZ)")


def read_poses(path: str | Path, frames: pd.DataFrame) -> tuple[pd.DataFrame, dict[str, Camera], SparseModel | None]:
    """A pose table by frame id (from a COLMAP model folder, text or binary, matched by image file name,
    or from a CSV with columns frame_id,qw,qx,qy,qz,tx,ty,tz), the model's calibration and the model."""
    path = Path(path)
    if path.is_dir():
        by_name = {Path(p).name: f for p, f in zip(frames.image_path, frames.frame_id)}
        model = SparseModel.read(path, {})
        rec = model.reconstruction
        model.frame_of_name = {img.name: by_name.get(Path(img.name).name) for img in rec.images.values()}
        unknown = sorted(n for n, f in model.frame_of_name.items() if f is None)
        if unknown:
            log.warning(
                "%s: %d model images match no frame of the survey (skipped): %s", path, len(unknown), unknown[:5]
            )
            for name in unknown:
                rec.deregister_frame(rec.find_image_with_name(name).frame_id)
        table = model.pose_table()
        camera_id = frames.set_index("frame_id").camera_id[table.frame_id.iloc[0]] if len(table) else None
        return table, ({camera_id: model.camera(camera_id)} if camera_id else {}), model
    table = pd.read_csv(path)
    missing = [c for c in POSE_TABLE_COLUMNS if c not in table]
    if missing:
        raise ReconstructionError(f"{path}: pose table lacks columns {missing} (needs {POSE_TABLE_COLUMNS})")
    unknown = sorted(set(table.frame_id) - set(frames.frame_id))
    if unknown:
        raise ReconstructionError(f"{path}: frame ids not in the survey: {unknown[:10]}")
    return table[POSE_TABLE_COLUMNS], {}, None


def check_frame(xyz: np.ndarray, centres: np.ndarray, cloud_path: Path) -> None:
    """Refuse a cloud whose centre lies away from the cameras' footprint (another coordinate frame)."""
    offset = np.median(xyz[:, :2], axis=0) - np.median(centres[:, :2], axis=0)
    extent = np.ptp(centres[:, :2], axis=0).max() + 100.0
    height = np.median(centres[:, 2]) - np.median(xyz[:, 2])
    if np.linalg.norm(offset) > extent or not 1.0 < height < 5000.0:
        raise ReconstructionError(
            f"{cloud_path}: the cloud is not in the survey's world frame: its centre is {np.linalg.norm(offset):.0f} m "
            f"from the cameras' (allowed {extent:.0f} m) and {height:.0f} m below them; export it in the "
            "survey's frame (see the survey's metadata) or transform it first"
        )


def write_import(
    frames: pd.DataFrame,
    cameras: dict[str, Camera],
    cloud_path: str | Path | None,
    poses_path: str | Path,
    out_dir: str | Path,
    voxel_m: float = 0.1,
    mvs: MvsSettings | None = None,
    work_dir: str | Path | None = None,
    threads: int = 2,
) -> dict:
    """points.ply, visibility.npz (by z-buffer), poses.parquet and cameras.yaml of an imported reconstruction.

    Without ``cloud_path`` the COLMAP model at ``poses_path`` is densified (``mvs`` settings, depth maps
    cached under ``work_dir``).
    """
    out_dir = Path(out_dir)
    rgb = frames[frames.modality == "rgb"]
    table, model_cameras, model = read_poses(poses_path, rgb)
    if table.empty:
        raise ReconstructionError(f"{poses_path}: no pose matches an RGB frame of the survey")
    poses = {row.frame_id: pose_of(row) for row in table.itertuples(index=False)}
    if cloud_path is None:
        if model is None:
            raise ReconstructionError(
                f"{poses_path}: a pose table needs a dense cloud (cloud:); only a COLMAP "
                "model, whose tie points choose the stereo pairs, can be densified here"
            )
        return _densify(
            rgb[rgb.frame_id.isin(poses)],
            table,
            model,
            model_cameras,
            cameras,
            out_dir,
            mvs or MvsSettings(),
            Path(work_dir or out_dir / "work"),
            threads,
        )
    cloud_path = Path(cloud_path)
    raw = read_cloud(cloud_path)
    check_frame(raw, np.array([p.center for p in poses.values()]), cloud_path)
    xyz, _, _ = voxel_mean(raw, np.zeros(len(raw), np.int32), voxel_m, ["cloud"])
    cameras = {**cameras, **model_cameras}
    camera_of = dict(zip(rgb.frame_id, rgb.camera_id))
    pairs_points, pairs_frames = [], []
    ids = list(table.frame_id)
    progress = Progress("import visibility", len(ids), log)
    for k, frame_id in enumerate(ids):
        seen = visible_points(xyz, poses[frame_id], cameras[camera_of[frame_id]])
        pairs_points.append(seen)
        pairs_frames.append(np.full(len(seen), k, np.int32))
        progress.step()
    visibility = Visibility.from_pairs(np.concatenate(pairs_points), np.concatenate(pairs_frames), len(xyz), ids)
    write_ply(out_dir / "points.ply", xyz)
    visibility.save(out_dir / "visibility.npz")
    write_parquet(out_dir / "poses.parquet", table)
    write_cameras(out_dir / "cameras.yaml", cameras)
    return {"points": len(xyz), "frames": len(ids), "raw_points": len(raw)}


def _densify(
    frames: pd.DataFrame,
    table: pd.DataFrame,
    model: SparseModel,
    model_cameras: dict,
    cameras: dict,
    out_dir: Path,
    settings: MvsSettings,
    work_dir: Path,
    threads: int,
) -> dict:
    camera_id = frames.camera_id.iloc[0]
    camera = model_cameras.get(camera_id, cameras[camera_id])
    poses = {row.frame_id: pose_of(row) for row in table.itertuples(index=False)}
    xyz, visibility = cpu_mvs(frames.reset_index(drop=True), camera, poses, model, work_dir, settings, threads)
    write_ply(out_dir / "points.ply", xyz)
    visibility.save(out_dir / "visibility.npz")
    write_parquet(out_dir / "poses.parquet", table)
    write_cameras(out_dir / "cameras.yaml", {**cameras, **model_cameras})
    return {"points": len(xyz), "frames": len(frames), "densified": True}

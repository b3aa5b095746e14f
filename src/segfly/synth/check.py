"""Checks of a synthetic survey against its own truth: pictures, pose errors, cross-view consistency.

Writes into one folder: ``world_layout.png`` (ground classes with the flight), ``truth_<modality>.jpg``
(image | label overlay | depth for sample frames), ``pose_errors.{parquet,md}`` (recorded vs true
poses) and ``consistency.{parquet,md}`` (true depth of one view reprojected into the next).
"""

from __future__ import annotations

import logging
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.collections import PolyCollection

from segfly.base.camera import Camera, Pose, pose_error, project, unproject
from segfly.base.io import read_image, write_image, write_table
from segfly.base.taxonomy import Taxonomy
from segfly.inputs.preview import depth_preview, overlay, panel, sample_frames, save_figure
from segfly.inputs.survey import load_cameras, pose_of
from segfly.synth import truth

log = logging.getLogger(__name__)


def reproject_depth(
    depth_a: np.ndarray, pose_a: Pose, pose_b: Pose, camera_a: Camera, camera_b: Camera, stride: int = 1
):
    """Back-project view A's depth into the world and project into view B.

    Returns (pixels of A (N, 2), world points (N, 3), pixels in B (N, 2), depth in B (N,)).
    """
    uv = camera_a.pixel_grid()[::stride, ::stride].reshape(-1, 2)
    d = depth_a[::stride, ::stride].reshape(-1)
    keep = d > 0
    uv, d = uv[keep], d[keep]
    points = unproject(uv, d, pose_a, camera_a)
    uv_b, z_b = project(points, pose_b, camera_b)
    return uv, points, uv_b, z_b


def pair_consistency(
    survey: Path, a: str, b: str, poses: dict, cameras: dict, camera_id: str, tolerance_m: float = 0.05
) -> dict:
    """How well view A's true depth and labels predict view B's at the reprojected pixels."""
    cam = cameras[camera_id]
    depth_a = truth.read_depth(survey, a)
    _, _, uv_b, z_b = reproject_depth(depth_a, poses[a], poses[b], cam, cam, stride=2)
    label_a = truth.read_label(survey, a)[::2, ::2][depth_a[::2, ::2] > 0]
    inside = cam.contains(uv_b) & (z_b > 0)
    col, row = np.round(uv_b[inside]).astype(int).T
    col, row = col.clip(0, cam.width - 1), row.clip(0, cam.height - 1)
    depth_b = truth.read_depth(survey, b)[row, col]
    residual = z_b[inside] - depth_b
    visible = np.abs(residual) < tolerance_m
    agree = truth.read_label(survey, b)[row, col][visible] == label_a[inside][visible]
    return {
        "frame_a": a,
        "frame_b": b,
        "points": int(inside.sum()),
        "visible_fraction": float(visible.mean()),
        "median_depth_residual_m": float(np.median(np.abs(residual[visible]))) if visible.any() else np.nan,
        "label_agreement": float(agree.mean()) if agree.size else np.nan,
    }


def recorded_pose_errors(recorded: pd.DataFrame, poses_true: dict) -> pd.DataFrame:
    """The recorded poses' position (m) and rotation (deg) errors against the true ones, per modality and altitude."""
    rows = []
    for r in recorded.itertuples(index=False):
        rec, tru = pose_of(r), poses_true[r.frame_id]
        metres, degrees = pose_error(rec, tru)
        rows.append(
            {
                "modality": r.modality,
                "altitude_m": r.altitude_m,
                "position_error_m": metres,
                "rotation_error_deg": degrees,
            }
        )
    errors = pd.DataFrame(rows)
    return errors.groupby(["modality", "altitude_m"], as_index=False).agg(
        frames=("position_error_m", "size"),
        median_position_m=("position_error_m", "median"),
        max_position_m=("position_error_m", "max"),
        median_rotation_deg=("rotation_error_deg", "median"),
        max_rotation_deg=("rotation_error_deg", "max"),
    )


def world_layout(survey: Path, frames: pd.DataFrame, taxonomy: Taxonomy, path: Path) -> None:
    world = np.load(Path(survey) / "truth" / "world.npz")
    layout = world["layout"][::5, ::5]
    x0, y0, res = world["layout_origin"]
    extent = (x0, x0 + layout.shape[1] * res * 5, y0, y0 + layout.shape[0] * res * 5)
    fig, ax = plt.subplots(figsize=(7, 7))
    ax.imshow(taxonomy.colorize(layout), origin="lower", extent=extent)
    # Objects seen from above: triangles drawn low to high, so roofs and crowns end on top.
    vertices, triangles = world["object_vertices"], world["object_triangles"]
    order = np.argsort(vertices[triangles, 2].mean(axis=1))
    colours = taxonomy.color_lut[world["object_classes"][order]] / 255.0
    ax.add_collection(PolyCollection(vertices[triangles[order], :2], facecolors=colours, edgecolors="none"))
    rgb = frames[frames.modality == "rgb"]
    for alt, group in rgb.groupby("altitude_m"):
        ax.plot(group.cx_w, group.cy_w, ".-", ms=3, lw=0.5, label=f"{alt} m")
    ax.set_xlabel("x east [m]"), ax.set_ylabel("y north [m]"), ax.legend(fontsize=8)
    ax.set_title("classes from above (truth) and RGB flight lines")
    save_figure(fig, path)


def synth_check(
    survey: str | Path, frames: pd.DataFrame, taxonomy: Taxonomy, out_dir: str | Path, per_altitude: int = 2
) -> pd.DataFrame:
    survey, out_dir = Path(survey), Path(out_dir)
    cameras = load_cameras(survey / "cameras.yaml")
    poses = truth.true_poses(survey)
    world_layout(survey, frames, taxonomy, out_dir / "world_layout.png")

    for modality, group in frames.groupby("modality"):
        rows = []
        for r in sample_frames(group, per_altitude).itertuples(index=False):
            image = read_image(r.image_path)
            rows.append(
                [
                    image,
                    overlay(image, truth.read_label(survey, r.frame_id), taxonomy),
                    depth_preview(truth.read_depth(survey, r.frame_id)),
                ]
            )
        write_image(out_dir / f"truth_{modality}.jpg", panel(rows))

    write_table(out_dir / "pose_errors", recorded_pose_errors(frames, poses))

    pairs = []
    for (modality, _alt), group in frames.groupby(["modality", "altitude_m"]):
        ordered = group.sort_values("timestamp_s")
        for k in np.linspace(0, len(ordered) - 2, min(3, len(ordered) - 1)).round().astype(int):
            a, b = ordered.iloc[k], ordered.iloc[k + 1]
            pairs.append(
                {
                    "modality": modality,
                    "altitude_m": int(a.altitude_m),
                    **pair_consistency(survey, a.frame_id, b.frame_id, poses, cameras, a.camera_id),
                }
            )
    consistency = pd.DataFrame(pairs)
    write_table(out_dir / "consistency", consistency)
    log.info(
        "cross-view consistency: median depth residual %.4f m, label agreement %.4f",
        consistency.median_depth_residual_m.median(),
        consistency.label_agreement.median(),
    )
    return consistency

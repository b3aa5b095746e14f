"""How good the registration is, on a synthetic RGB-T survey whose truth is known (paper 5.3).

- Thermal poses: recorded, SfM-refined and registered, against the true thermal poses.
- Warped labels: the RGB ground truth sent through each warp into the thermal view and scored against
  the thermal ground truth (the paper's registration accuracy), for the box warp, the box warp without
  the thermal distortion transfer (the paper's ablation) and the depth warp. Pixels a warp leaves
  empty count as wrong, so a warp cannot win by abstaining.
- Checkpoints within 1, 3 and 5 px: on a grid of thermal pixels, where each warp sends the pixel in the RGB image
  against where the truth sends it (its true depth, the true poses and cameras), the distance expressed in
  thermal pixels: the form cross-spectral registration results are published in. A checkpoint the warp leaves
  empty counts as missed.
- Check images: per warp, the thermal frame and its registered RGB image as a checkerboard, with the
  RGB image's strong edges drawn over it.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pandas as pd

from segfly.base.camera import Pose, pose_error, project, unproject_normalized
from segfly.base.io import read_image, write_image, write_table
from segfly.base.metrics import confusion, scores, within_shares
from segfly.base.taxonomy import Taxonomy
from segfly.geometry.tiles import PointTiles
from segfly.inputs.preview import panel, sample_frames
from segfly.inputs.survey import load_cameras
from segfly.register.scene import twins
from segfly.register.warp import Twin, apply, box_maps, depth_maps
from segfly.synth import truth

VARIANTS = {
    "box": lambda p, t, tiles: box_maps(p, t, tiles),
    "box, no distortion transfer": lambda p, t, tiles: box_maps(p, t, tiles, distortion_transfer=False),
    "depth": lambda p, t, tiles: depth_maps(p, t, tiles),
}


CHECKPOINT_STEP_PX = 8  # thermal pixels between checkpoints, both ways
OCCLUSION_TOLERANCE = 0.02  # of the depth: a true point farther than this behind the RGB truth is hidden there


def true_rgb_pixels(survey: Path, thermal_id: str, rgb_id: str, twin: Twin) -> np.ndarray:
    """(H, W, 2): where each thermal pixel of ``thermal_id`` lies in the RGB frame ``rgb_id`` (distorted pixel
    coordinates), by the thermal truth depth and ``twin``'s true poses and cameras; NaN where the thermal ray hit
    nothing, or the point falls outside the RGB frame or is hidden there (behind the RGB truth depth)."""
    camera = twin.thermal_camera
    depth = truth.read_depth(survey, thermal_id).ravel()
    hit = depth > 0
    world = unproject_normalized(camera.normalized_grid().reshape(-1, 2)[hit], depth[hit], twin.thermal_pose)
    uv, z = project(world, twin.rgb_pose, twin.rgb_camera)
    rgb_depth = truth.read_depth(survey, rgb_id)
    inside = twin.rgb_camera.contains(uv) & (z > 0)
    i = np.clip(np.rint(np.nan_to_num(uv[:, 1])), 0, twin.rgb_camera.height - 1).astype(np.int64)
    j = np.clip(np.rint(np.nan_to_num(uv[:, 0])), 0, twin.rgb_camera.width - 1).astype(np.int64)
    seen = inside & (z <= rgb_depth[i, j] * (1 + OCCLUSION_TOLERANCE))
    out = np.full((depth.size, 2), np.nan)
    out[np.flatnonzero(hit)[seen]] = uv[seen]
    return out.reshape(camera.height, camera.width, 2)


def checkpoint_errors(maps, true_px: np.ndarray, rgb_size: tuple[int, int], step: int = CHECKPOINT_STEP_PX):
    """Per checkpoint with a true correspondence: the distance between the warp's RGB pixel and the true one,
    in thermal pixels (divided by the warp's median local scale, RGB pixels per thermal pixel); inf where the
    warp sends the checkpoint outside the RGB frame (left empty)."""
    mx, my = (np.asarray(m, np.float64) for m in maps)
    rows, cols = np.arange(step // 2, mx.shape[0], step), np.arange(step // 2, mx.shape[1], step)
    warp = np.stack([mx, my], axis=-1)
    at, truth_at = warp[np.ix_(rows, cols)], true_px[np.ix_(rows, cols)]
    known = np.isfinite(truth_at).all(axis=-1)
    width, height = rgb_size
    filled = (at[..., 0] >= -0.5) & (at[..., 0] < width - 0.5) & (at[..., 1] >= -0.5) & (at[..., 1] < height - 0.5)
    (dxdy, dxdx), (dydy, dydx) = np.gradient(mx), np.gradient(my)
    scale = np.sqrt(np.abs(dxdx * dydy - dxdy * dydx))[np.ix_(rows, cols)]
    usable = known & filled & np.isfinite(scale) & (scale > 0)
    s = float(np.median(scale[usable])) if usable.any() else 1.0
    error = np.linalg.norm(at - truth_at, axis=-1) / s
    return np.where(filled, error, np.inf)[known]


def within_table(errors: dict[tuple[str, object], list[np.ndarray]]) -> pd.DataFrame:
    """Share of checkpoints within 1, 3 and 5 px per warp and altitude (and combined), their median."""
    rows = []
    for name in dict.fromkeys(k[0] for k in errors):
        keys = [k for k in errors if k[0] == name]
        for label, selected in [*[(f"{k[1]}m", [k]) for k in sorted(keys)], ("combined", keys)]:
            e = np.concatenate([v for k in selected for v in errors[k]])
            rows.append(dict(warp=name, altitude=label, **within_shares(e)))
    return pd.DataFrame(rows)


def thermal_pose_errors(thermal: pd.DataFrame, stages: dict[str, dict[str, Pose]], survey: Path) -> pd.DataFrame:
    """Median and 90th percentile position (m) / rotation (deg) error per altitude and stage."""
    true = truth.true_poses(survey)
    rows = []
    for stage, poses in stages.items():
        for altitude, group in [*thermal.groupby("altitude_m"), ("all", thermal)]:
            ids = [f for f in group.frame_id if f in poses]
            m, d = np.array([pose_error(poses[f], true[f]) for f in ids]).reshape(-1, 2).T
            rows.append(
                dict(
                    poses=stage,
                    altitude_m=str(altitude),
                    frames=len(ids),
                    median_m=np.median(m),
                    p90_m=np.percentile(m, 90),
                    median_deg=np.median(d),
                    p90_deg=np.percentile(d, 90),
                )
            )
    return pd.DataFrame(rows)


def warp_scores(
    points: np.ndarray,
    pairs: dict[str, Twin],
    sample: pd.DataFrame,
    survey: Path,
    taxonomy: Taxonomy,
    true_pairs: dict[str, Twin],
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Per warp variant and altitude: warped RGB truth vs thermal truth (accuracy, FWmIoU, filled share), and
    the checkpoints within 1, 3 and 5 px of the true correspondence (``true_pairs``: the twins at true poses)."""
    ids = taxonomy.segfly_ids
    tiles = PointTiles(points)
    totals, filled, errors = {}, {}, {}
    for row in sample.itertuples(index=False):
        thermal_truth = taxonomy.to_segfly(truth.read_label(survey, row.frame_id))
        rgb_truth = truth.read_label(survey, row.pair_id)
        true_twin = true_pairs[row.frame_id]
        true_px = true_rgb_pixels(survey, row.frame_id, row.pair_id, true_twin)
        rgb_size = (true_twin.rgb_camera.width, true_twin.rgb_camera.height)
        for name, maps_of in VARIANTS.items():
            maps = maps_of(points, pairs[row.frame_id], tiles)
            warped = taxonomy.to_segfly(apply(rgb_truth, maps, labels=True))
            key = (name, row.altitude_m)
            totals[key] = totals.get(key, 0) + confusion(thermal_truth, warped, ids)
            filled[key] = filled.get(key, []) + [float((warped != 0).mean())]
            errors.setdefault(key, []).append(checkpoint_errors(maps, true_px, rgb_size))
    rows = []
    for name in VARIANTS:
        keys = [k for k in totals if k[0] == name]
        for label, selected in [*[(f"{k[1]}m", [k]) for k in sorted(keys)], ("combined", keys)]:
            s = scores(sum(totals[k] for k in selected), ids)
            rows.append(
                dict(
                    warp=name,
                    altitude=label,
                    frames=sum(len(filled[k]) for k in selected),
                    accuracy=s.accuracy,
                    fwmiou=s.fwmiou,
                    filled_fraction=float(np.mean([v for k in selected for v in filled[k]])),
                )
            )
    return pd.DataFrame(rows), within_table(errors)


def check_image(thermal: np.ndarray, aligned: dict[str, np.ndarray], tile_px: int = 64) -> np.ndarray:
    """Per warp, a checkerboard of the thermal frame (grey) and the registered RGB image, with the RGB
    image's strong edges in magenta: misregistration shows as broken lines at the tile borders."""
    grey = thermal if thermal.ndim == 2 else cv2.cvtColor(thermal, cv2.COLOR_RGB2GRAY)
    grey = np.repeat(grey[..., None], 3, axis=2)
    i, j = np.indices(grey.shape[:2]) // tile_px
    rgb_tiles = ((i + j) % 2 == 1)[..., None]
    tiles = []
    for name, image in aligned.items():
        smooth = cv2.GaussianBlur(cv2.cvtColor(image, cv2.COLOR_RGB2GRAY), (0, 0), 2.0)
        edges = cv2.Canny(smooth, 40, 100) > 0
        out = np.where(rgb_tiles, image, grey)
        out[edges] = (255, 0, 255)
        cv2.putText(out, name, (6, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (255, 255, 0), 1, cv2.LINE_AA)
        tiles.append(out)
    return panel([tiles], height=grey.shape[0])


def write_checks(
    points: np.ndarray, pairs: dict[str, Twin], sample: pd.DataFrame, frames: pd.DataFrame, out_dir: Path
) -> None:
    image_of = dict(zip(frames.frame_id, frames.image_path))
    tiles = PointTiles(points)
    for row in sample.itertuples(index=False):
        rgb = read_image(image_of[row.pair_id])
        aligned = {name: apply(rgb, maps_of(points, pairs[row.frame_id], tiles)) for name, maps_of in VARIANTS.items()}
        write_image(out_dir / f"{row.frame_id}.png", check_image(read_image(image_of[row.frame_id]), aligned))


def evaluate_registration(
    points: np.ndarray,
    frames: pd.DataFrame,
    poses: dict[str, Pose],
    cameras: dict,
    stages: dict[str, dict[str, Pose]],
    survey: Path,
    taxonomy: Taxonomy,
    out_dir: str | Path,
    frames_per_altitude: int = 10,
    check_frames: int = 2,
) -> dict[str, pd.DataFrame]:
    """``poses``, ``warps`` and ``within_px`` tables (Parquet + Markdown) and ``checks/<frame_id>.png``."""
    out_dir, scene = Path(out_dir), frames.scene.iloc[0]
    thermal = frames[frames.modality == "thermal"]
    pairs = twins(frames, poses, cameras)
    true_pairs = twins(frames, truth.true_poses(survey), load_cameras(survey / "cameras.yaml"))
    sample = sample_frames(thermal[thermal.frame_id.isin(pairs)], frames_per_altitude)
    warps, within = warp_scores(points, pairs, sample, survey, taxonomy, true_pairs)
    tables = {"poses": thermal_pose_errors(thermal, stages, survey), "warps": warps, "within_px": within}
    for name, table in tables.items():
        write_table(out_dir / name, table.assign(scene=scene)[["scene", *table.columns]])
    write_checks(points, pairs, sample_frames(sample, check_frames), frames, out_dir / "checks")
    return tables

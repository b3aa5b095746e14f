"""How good the registration is, on a synthetic RGB-T survey whose truth is known (paper 5.3).

- Thermal poses: recorded, SfM-refined and registered, against the true thermal poses.
- Warped labels: the RGB ground truth sent through each warp into the thermal view and scored against
  the thermal ground truth (the paper's registration accuracy), for the box warp, the box warp without
  the thermal distortion transfer (the paper's ablation) and the depth warp. Pixels a warp leaves
  empty count as wrong, so a warp cannot win by abstaining.
- Check images: per warp, the thermal frame and its registered RGB image as a checkerboard, with the
  RGB image's strong edges drawn over it.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pandas as pd

from segfly.base.camera import Pose, pose_error
from segfly.base.io import read_image, write_image, write_table
from segfly.base.metrics import confusion, scores
from segfly.base.taxonomy import Taxonomy
from segfly.geometry.tiles import PointTiles
from segfly.inputs.preview import panel, sample_frames
from segfly.register.scene import twins
from segfly.register.warp import Twin, apply, box_maps, depth_maps
from segfly.synth import truth

VARIANTS = {
    "box": lambda p, t, tiles: box_maps(p, t, tiles),
    "box, no distortion transfer": lambda p, t, tiles: box_maps(p, t, tiles, distortion_transfer=False),
    "depth": lambda p, t, tiles: depth_maps(p, t, tiles),
}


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
    points: np.ndarray, pairs: dict[str, Twin], sample: pd.DataFrame, survey: Path, taxonomy: Taxonomy
) -> pd.DataFrame:
    """Warped RGB truth vs thermal truth per warp variant and altitude (accuracy, FWmIoU, filled share)."""
    ids = taxonomy.segfly_ids
    tiles = PointTiles(points)
    totals, filled = {}, {}
    for row in sample.itertuples(index=False):
        thermal_truth = taxonomy.to_segfly(truth.read_label(survey, row.frame_id))
        rgb_truth = truth.read_label(survey, row.pair_id)
        for name, maps_of in VARIANTS.items():
            warped = taxonomy.to_segfly(apply(rgb_truth, maps_of(points, pairs[row.frame_id], tiles), labels=True))
            key = (name, row.altitude_m)
            totals[key] = totals.get(key, 0) + confusion(thermal_truth, warped, ids)
            filled[key] = filled.get(key, []) + [float((warped != 0).mean())]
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
    return pd.DataFrame(rows)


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
    """``poses`` and ``warps`` tables (Parquet + Markdown) and ``checks/<frame_id>.png``."""
    out_dir, scene = Path(out_dir), frames.scene.iloc[0]
    thermal = frames[frames.modality == "thermal"]
    pairs = twins(frames, poses, cameras)
    sample = sample_frames(thermal[thermal.frame_id.isin(pairs)], frames_per_altitude)
    tables = {
        "poses": thermal_pose_errors(thermal, stages, survey),
        "warps": warp_scores(points, pairs, sample, survey, taxonomy),
    }
    for name, table in tables.items():
        write_table(out_dir / name, table.assign(scene=scene)[["scene", *table.columns]])
    write_checks(points, pairs, sample_frames(sample, check_frames), frames, out_dir / "checks")
    return tables

"""Rendering the semantic cloud into a batch of frames (one scene, modality and altitude per job)."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pandas as pd

from segfly.base.io import write_image, write_label, write_parquet
from segfly.base.logs import naming_frame
from segfly.base.parallel import map_frames
from segfly.base.progress import Progress
from segfly.base.taxonomy import Taxonomy
from segfly.geometry.tiles import PointTiles
from segfly.render.confidence.evidence import pixel_evidence
from segfly.render.confidence.model import ConfidenceModel, confidence_map
from segfly.render.confidence.strata import STRATA, strata_rows
from segfly.render.semantic import RenderSettings, render_labels

log = logging.getLogger(__name__)


def render_frames(
    points: np.ndarray,
    labels: np.ndarray,
    frames: pd.DataFrame,
    poses: dict,
    cameras: dict,
    settings: RenderSettings,
    taxonomy: Taxonomy,
    out_dir: str | Path,
    threads: int = 1,
    confidence: ConfidenceModel | None = None,
    evidence: dict | None = None,
) -> pd.DataFrame:
    """``<frame_id>.png`` (class ids), ``previews/<frame_id>.png`` (colours) and ``coverage.parquet``;
    the frames rendered ``threads`` at a time. With a ``confidence`` model also ``confidence/<frame_id>.png``
    (segfly.render.confidence.model), from the cloud's per-point lifting ``evidence`` where it has them, and
    ``strata.parquet``: each frame's labelled pixels per stratum (confidence.strata, what the self-check weighs by)."""
    out_dir = Path(out_dir)
    tiles = PointTiles(points)
    tiles.in_tile_order(labels)  # once here, so the workers inherit it
    if confidence is not None:
        terms = confidence.point_terms(evidence)
        terms, lut = (None if terms is None else tiles.in_tile_order(terms)), confidence.score_lut()

    table = list(frames.itertuples(index=False))  # the workers inherit it; only row numbers are sent

    def render_one(k):
        row = table[k]
        with naming_frame(row.frame_id, "rendering"):
            trace = {} if confidence is not None else None
            rendered, zmap = render_labels(
                points, labels, poses[row.frame_id], cameras[row.camera_id], settings, tiles, trace
            )
            write_label(out_dir / f"{row.frame_id}.png", rendered)
            strata = []
            if confidence is not None:
                evidence, counts = pixel_evidence(trace, rendered, zmap), np.zeros(STRATA, np.int64)
                write_label(
                    out_dir / "confidence" / f"{row.frame_id}.png",
                    confidence_map(confidence, evidence, terms, lut, strata=counts),
                )
                strata = strata_rows(row.frame_id, counts)
            write_image(out_dir / "previews" / f"{row.frame_id}.png", taxonomy.colorize(rendered))
        return {"frame_id": row.frame_id, "labelled_fraction": float((rendered != 0).mean())}, strata

    rows, strata = [], []
    progress = Progress(f"render {len(frames)} frames on {max(1, threads)} threads", len(frames), log)
    for row, counts in map_frames(render_one, range(len(table)), threads):
        rows.append(row)
        strata += counts
        if row["labelled_fraction"] == 0.0:
            log.warning("%s: no point of the cloud in view; its label map is all unlabeled (0)", row["frame_id"])
        progress.step()
    coverage = pd.DataFrame(rows, columns=["frame_id", "labelled_fraction"])
    write_parquet(out_dir / "coverage.parquet", coverage)
    write_parquet(out_dir / "strata.parquet", pd.DataFrame(strata, columns=["frame_id", "stratum", "pixels"]))
    return coverage

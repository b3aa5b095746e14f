"""The dataset in SegFly's published layout (``layout``), so data built here loads where SegFly's does::

    <dataset>/<RGB|thermal>/<scene>/<alt>m/images/<frame>.<ext>    the survey's image (hard link, else a copy)
    <dataset>/<RGB|thermal>/<scene>/<alt>m/labels/<frame>.png      8-bit SegFly class ids (15 classes, 0 = unlabeled)
    <dataset>/<RGB|thermal>/<scene>/<alt>m/confidence/<frame>.png  its per-pixel confidence, 8-bit v / 255 (ours)
    <dataset>/thermal/<scene>/<alt>m/RGB_aligned/<frame>.jpg       the registered RGB image
    <dataset>/<RGB|thermal>/<scene>/<alt>m/metadata.csv            SegFly's columns, paths relative to its folder
    <dataset>/pointclouds/<scene>.ply                              the semantic cloud, SegFly class per point (ours)

Frames with a manual label keep it (confidence 255 on its classes); rendered pseudo labels fill the rest,
with the confidence map rendered beside them (segfly.render.confidence), where there is one. The OccuFly ids of the
pipeline become SegFly's at this point only. The dataset card and the modality indices that
Hugging Face ``datasets`` loads are written once all scenes are exported (``layout.write_card``).
"""

from __future__ import annotations

import logging
from pathlib import Path

import cv2
import numpy as np
import pandas as pd

from segfly.base.io import link, read_image, write_image, write_label
from segfly.base.logs import naming_frame
from segfly.base.parallel import map_frames
from segfly.base.progress import Progress
from segfly.base.taxonomy import Taxonomy
from segfly.dataset.layout import write_folder_metadata
from segfly.geometry.cloud import read_ply, write_ply

log = logging.getLogger(__name__)
EXPORT_COLUMNS = [
    "file_name",
    "label",
    "RGB_aligned",
    "scene",
    "altitude",
    "modality",
    "frame_id",
    "label_source",
    "unlabeled_fraction",
    "confidence",
]
ALIGNED_JPEG_QUALITY = 95  # SegFly ships RGB_aligned as .jpg; registration writes PNG


def export_frames(
    frames: pd.DataFrame,
    modality: str,
    manual: dict[str, Path],
    rendered_dir: Path,
    aligned_dir: Path | None,
    taxonomy: Taxonomy,
    out_dir: str | Path,
    threads: int = 1,
) -> pd.DataFrame:
    """One scene and modality: images, SegFly labels (manual where given), for thermal RGB_aligned, and
    each altitude folder's metadata.csv; ``threads`` frames at a time.

    ``out_dir`` is ``<dataset>/<RGB|thermal>/<scene>``; returns the frames' rows (paths relative to
    ``<dataset>/<RGB|thermal>``, our modality names) plus frame id, label source and unlabeled share.
    """
    out_dir = Path(out_dir)
    scene = out_dir.name
    batch = list(frames[frames.modality == modality].itertuples(index=False))  # workers get row numbers

    def export_one(k):
        row = batch[k]
        with naming_frame(row.frame_id, "export"):
            alt = f"{row.altitude_m}m"
            image = Path(alt) / "images" / f"{row.frame_id}{Path(row.image_path).suffix}"  # the survey's extension
            label = Path(alt) / "labels" / f"{row.frame_id}.png"
            source = manual.get(row.frame_id, rendered_dir / alt / f"{row.frame_id}.png")
            link(Path(row.image_path), out_dir / image)
            ids = taxonomy.to_segfly(read_image(source, grayscale=True))
            write_label(out_dir / label, ids)
            confidence = _export_confidence(
                row.frame_id in manual, ids, rendered_dir / alt, row.frame_id, out_dir / alt
            )
            aligned = ""
            if aligned_dir is not None:
                aligned_source = aligned_dir / alt / f"{row.frame_id}.png"
                if aligned_source.exists():
                    aligned = Path(alt) / "RGB_aligned" / f"{row.frame_id}.jpg"
                    write_image(
                        out_dir / aligned, read_image(aligned_source), [cv2.IMWRITE_JPEG_QUALITY, ALIGNED_JPEG_QUALITY]
                    )
                    aligned = f"{scene}/{aligned.as_posix()}"
        return {
            "file_name": f"{scene}/{image.as_posix()}",
            "label": f"{scene}/{label.as_posix()}",
            "RGB_aligned": aligned,
            "scene": scene,
            "altitude": alt,
            "modality": modality,
            "frame_id": row.frame_id,
            "label_source": "manual" if row.frame_id in manual else "pseudo",
            "unlabeled_fraction": float((ids == 0).mean()),
            "confidence": f"{scene}/{confidence.as_posix()}" if confidence else "",
        }

    rows, progress = [], Progress(f"export {scene} {modality}", len(batch), log)
    for row in map_frames(export_one, range(len(batch)), threads):
        rows.append(row)
        progress.step()
    table = pd.DataFrame(rows, columns=EXPORT_COLUMNS)
    write_folder_metadata(table, out_dir.parent)
    return table


def _export_confidence(
    is_manual: bool, ids: np.ndarray, rendered_dir: Path, frame_id: str, alt_dir: Path
) -> Path | None:
    """The frame's ``confidence/<frame>.png`` (relative to the scene folder): 255 on a manual label's classes, the
    rendered map beside a pseudo label; None where a pseudo label has no map (rendered before there were any)."""
    relative = Path(alt_dir.name) / "confidence" / f"{frame_id}.png"
    if is_manual:
        write_label(alt_dir.parent / relative, np.where(ids != 0, 255, 0).astype(np.uint8))
        return relative
    source = rendered_dir / "confidence" / f"{frame_id}.png"
    if not source.exists():
        return None
    stored = read_image(source, grayscale=True)
    if stored.shape != ids.shape:
        raise ValueError(
            f"{source}: confidence map {stored.shape[1]}x{stored.shape[0]} px but its label "
            f"{ids.shape[1]}x{ids.shape[0]} px"
        )
    link(source, alt_dir.parent / relative)
    return relative


def export_cloud(cloud_path: str | Path, taxonomy: Taxonomy, out_path: str | Path) -> int:
    """The semantic cloud with SegFly class ids (normals kept where the cloud has them)."""
    cloud = read_ply(cloud_path)
    normals = np.stack([cloud[k] for k in ("nx", "ny", "nz")], axis=1) if "nx" in cloud else None
    write_ply(out_path, cloud["xyz"], taxonomy.to_segfly(cloud["label"]).astype(np.uint8), normals=normals)
    return len(cloud["xyz"])

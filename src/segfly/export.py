"""The dataset in SegFly's published layout, so data built here loads where SegFly's does::

    <dataset>/RGB/<scene>/<alt>m/images/<frame>.<ext>      the survey's image (hard link, else a copy)
    <dataset>/RGB/<scene>/<alt>m/labels/<frame>.png        8-bit SegFly class ids (15 classes, 0 = unlabeled)
    <dataset>/RGB/metadata.csv                             file_name, label, RGB_aligned, scene, altitude, modality
    <dataset>/thermal/<scene>/<alt>m/{images,RGB_aligned,labels}/ and thermal/metadata.csv
    <dataset>/pointclouds/<scene>.ply                      the semantic cloud, SegFly class per point

Paths in ``metadata.csv`` are relative to its folder. Frames with a manual label keep it; rendered
pseudo labels fill the rest. The OccuFly ids of the pipeline become SegFly's at this point only.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pandas as pd

from .cloud import read_ply, write_ply
from .io import link, read_image, write_csv, write_label, write_parquet
from .logs import naming_frame
from .progress import Progress
from .taxonomy import Taxonomy

log = logging.getLogger(__name__)

MODALITY_DIRS = {"rgb": "RGB", "thermal": "thermal"}
METADATA_COLUMNS = ["file_name", "label", "RGB_aligned", "scene", "altitude", "modality"]


def export_frames(frames: pd.DataFrame, modality: str, manual: dict[str, Path], rendered_dir: Path,
                  aligned_dir: Path | None, taxonomy: Taxonomy, out_dir: str | Path) -> pd.DataFrame:
    """One scene and modality: images, SegFly labels (manual where given) and, for thermal, RGB_aligned.

    ``out_dir`` is ``<dataset>/<RGB|thermal>/<scene>``; returns its rows of ``metadata.csv`` (paths
    relative to ``<dataset>/<RGB|thermal>``) plus the label source and the unlabeled share.
    """
    out_dir = Path(out_dir)
    scene = out_dir.name
    batch = frames[frames.modality == modality]
    rows, progress = [], Progress(f"export {scene} {modality}", len(batch), log)
    for row in batch.itertuples(index=False):
        with naming_frame(row.frame_id, "export"):
            alt = f"{row.altitude_m}m"
            image = Path(alt) / "images" / f"{row.frame_id}{Path(row.image_path).suffix.lower()}"
            label = Path(alt) / "labels" / f"{row.frame_id}.png"
            source = manual.get(row.frame_id, rendered_dir / alt / f"{row.frame_id}.png")
            link(Path(row.image_path), out_dir / image)
            ids = taxonomy.to_segfly(read_image(source, grayscale=True))
            write_label(out_dir / label, ids)
            aligned = ""
            if aligned_dir is not None:
                aligned_source = aligned_dir / alt / f"{row.frame_id}.png"
                if aligned_source.exists():
                    aligned = Path(alt) / "RGB_aligned" / f"{row.frame_id}.png"
                    link(aligned_source, out_dir / aligned)
                    aligned = f"{scene}/{aligned}"
            rows.append({"file_name": f"{scene}/{image}", "label": f"{scene}/{label}", "RGB_aligned": aligned,
                         "scene": scene, "altitude": alt, "modality": modality, "frame_id": row.frame_id,
                         "label_source": "manual" if row.frame_id in manual else "pseudo",
                         "unlabeled_fraction": float((ids == 0).mean())})
        progress.step()
    table = pd.DataFrame(rows)
    write_parquet(out_dir / "frames.parquet", table)
    return table


def export_cloud(cloud_path: str | Path, taxonomy: Taxonomy, out_path: str | Path) -> int:
    """The semantic cloud with SegFly class ids (normals kept where the cloud has them)."""
    cloud = read_ply(cloud_path)
    normals = np.stack([cloud[k] for k in ("nx", "ny", "nz")], axis=1) if "nx" in cloud else None
    write_ply(out_path, cloud["xyz"], taxonomy.to_segfly(cloud["label"]).astype(np.uint8), normals=normals)
    return len(cloud["xyz"])


def write_metadata(scene_dirs: list[str | Path], out_path: str | Path) -> pd.DataFrame:
    """``metadata.csv`` of one modality folder from its scenes' export tables."""
    tables = [pd.read_parquet(Path(d) / "frames.parquet") for d in scene_dirs]
    table = pd.concat(tables, ignore_index=True) if tables else pd.DataFrame(columns=METADATA_COLUMNS)
    write_csv(out_path, table[METADATA_COLUMNS])
    return table

"""Dataset-wide manifests and statistics of the export (the supplement's tables, as Parquet and Markdown):

- ``frames.parquet``: every exported frame with its scene's split, season and environment, its paths,
  manual or pseudo label and unlabeled share;
- ``splits/<RGB|thermal>_<split>.txt``: file names per split, by scene as the scene sheet says; the
  RGB-T data has no validation scenes in the paper, so thermal ``val`` is ``test`` when no thermal scene
  is marked val;
- ``class_frequencies``: pixel share of each SegFly class per split and modality (and a bar chart);
- ``sample_counts``: frames per scene, modality and altitude, manual and pseudo;
- ``thermal_normalisation.yaml``: mean and std of the training split's thermal pixels (all thermal
  frames when no training scene has any), for normalising thermal inputs.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pandas as pd

from segfly.base.io import (
    read_image,
    read_thermal,
    write_html_tables,
    write_parquet,
    write_table,
    write_text,
    write_yaml,
)
from segfly.base.taxonomy import Taxonomy
from segfly.dataset.layout import MODALITY_DIRS
from segfly.inputs.preview import save_figure

log = logging.getLogger(__name__)
SPLITS = ("train", "val", "test")


def dataset_frames(exported: pd.DataFrame, manifests: pd.DataFrame) -> pd.DataFrame:
    scene_info = manifests.drop_duplicates("scene").set_index("scene")[["split", "season", "environment"]]
    return exported.join(scene_info, on="scene")


def split_lists(frames: pd.DataFrame) -> dict[str, list[str]]:
    """``<RGB|thermal>_<split>`` -> file names (relative to that modality's folder)."""
    lists = {}
    for modality, group in frames.groupby("modality"):
        for split in SPLITS:
            lists[f"{MODALITY_DIRS[modality]}_{split}"] = sorted(group.file_name[group.split == split])
    if "thermal_val" in lists and not lists["thermal_val"]:
        lists["thermal_val"] = lists["thermal_test"]
    return lists


def class_frequencies(frames: pd.DataFrame, root: Path, taxonomy: Taxonomy) -> pd.DataFrame:
    ids = taxonomy.segfly_ids
    rows = []
    for (split, modality), group in frames.groupby(["split", "modality"]):
        counts = np.zeros(256, np.int64)
        for label in group.label:
            counts += np.bincount(
                read_image(root / MODALITY_DIRS[modality] / label, grayscale=True).ravel(), minlength=256
            )
        total = counts.sum()
        for class_id in [0, *ids]:
            rows.append(
                {
                    "split": split,
                    "modality": modality,
                    "class": taxonomy.name_of(class_id) if class_id else "unlabeled",
                    "pixels": int(counts[class_id]),
                    "share_pct": 100 * counts[class_id] / max(total, 1),
                }
            )
    return pd.DataFrame(rows)


def sample_counts(frames: pd.DataFrame) -> pd.DataFrame:
    return frames.groupby(["scene", "split", "modality", "altitude"], as_index=False).agg(
        frames=("frame_id", "size"),
        manual=("label_source", lambda s: int((s == "manual").sum())),
        pseudo=("label_source", lambda s: int((s == "pseudo").sum())),
        unlabeled_pct=("unlabeled_fraction", lambda s: 100 * float(s.mean())),
    )


def thermal_normalisation(frames: pd.DataFrame, root: Path) -> dict:
    thermal = frames[frames.modality == "thermal"]
    used = thermal[thermal.split == "train"]
    source = "train split"
    if used.empty:
        used, source = thermal, "all thermal frames (no training scene has thermal frames)"
    total = total2 = count = 0.0
    for name in used.file_name:
        pixels = read_thermal(root / "thermal" / name).astype(np.float64) / 255.0
        total, total2, count = total + pixels.sum(), total2 + (pixels**2).sum(), count + pixels.size
    if not count:
        return {"frames": 0, "source": "no thermal frames"}
    mean = total / count
    return {
        "mean": float(mean),
        "std": float(np.sqrt(max(total2 / count - mean**2, 0.0))),
        "scale": "pixel / 255",
        "frames": int(len(used)),
        "source": source,
    }


def frequency_chart(table: pd.DataFrame, path: Path) -> None:
    import matplotlib.pyplot as plt

    labelled = table[table["class"] != "unlabeled"]
    modalities = sorted(labelled.modality.unique())
    fig, axes = plt.subplots(1, len(modalities), figsize=(6 * len(modalities), 4), squeeze=False)
    for ax, modality in zip(axes[0], modalities):
        data = labelled[labelled.modality == modality].pivot_table(
            index="class", columns="split", values="share_pct", sort=False
        )
        data.plot.bar(ax=ax, width=0.8)
        ax.set_title(f"{modality}: class pixel share per split")
        ax.set_ylabel("% of pixels")
    fig.tight_layout()
    save_figure(fig, path)


class Statistics(NamedTuple):
    frames: pd.DataFrame  # the exported frames with their scene's split, season and environment
    frequencies: pd.DataFrame  # class_frequencies
    normalisation: dict  # thermal_normalisation


def write_statistics(
    exported: pd.DataFrame, manifests: pd.DataFrame, root: str | Path, taxonomy: Taxonomy, out_dir: str | Path
) -> Statistics:
    root, out_dir = Path(root), Path(out_dir)
    frames = dataset_frames(exported, manifests)
    write_parquet(out_dir / "frames.parquet", frames)
    for name, files in split_lists(frames).items():
        write_text(out_dir / "splits" / f"{name}.txt", "".join(f"{f}\n" for f in files))
    frequencies = class_frequencies(frames, root, taxonomy)
    write_table(out_dir / "class_frequencies", frequencies)
    frequency_chart(frequencies, out_dir / "class_frequencies.png")
    counts = sample_counts(frames)
    write_table(out_dir / "sample_counts", counts)
    write_html_tables(
        out_dir / "tables.html", "Dataset statistics", {"sample counts": counts, "class frequencies (%)": frequencies}
    )
    normalisation = thermal_normalisation(frames, root)
    write_yaml(out_dir / "thermal_normalisation.yaml", normalisation)
    log.info("dataset: %d frames; thermal normalisation %s", len(frames), normalisation)
    return Statistics(frames, frequencies, normalisation)

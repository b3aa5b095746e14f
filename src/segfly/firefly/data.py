"""Frames of a dataset in SegFly's published layout, as training samples.

Reads every ``<root>/<RGB|thermal>/<scene>/<alt>m/metadata.csv`` (``file_name, label, RGB_aligned,
scene, altitude, modality``; paths relative to its folder, ``segfly.dataset.layout.read_metadata``), the split
lists ``<root>/statistics/splits/<DIR>_<split>.txt`` (or a ``split`` column of the metadata.csv files),
and, for the manual-labels regime, ``label_source`` from ``<root>/statistics/frames.parquet``: the
metadata.csv files are SegFly's download's, the statistics our export's.
Images are resized to the training size (a multiple of the patch); labels stay at full size for
evaluation and are resized (nearest) for training. Targets are the index of the SegFly class id in
``class_ids`` (the taxonomy's SegFly classes, in order); unlabeled and unknown ids are IGNORE.
With ``confidence``, a sample also holds its label's per-pixel confidence (0..1, resized as the target) from
the ``confidence`` column of our export (segfly.render.confidence.model), for a loss that weights or drops pixels by it.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import torch
import yaml
from torch.utils.data import Dataset

from segfly.base.io import read_image, read_thermal
from segfly.dataset.layout import MODALITY_DIRS, read_metadata

IGNORE = 255
IMAGENET_MEAN, IMAGENET_STD = np.array([0.485, 0.456, 0.406]), np.array([0.229, 0.224, 0.225])


def _split_files(root: Path, modality: str, split: str, metadata: pd.DataFrame) -> set[str]:
    listing = root / "statistics" / "splits" / f"{MODALITY_DIRS[modality]}_{split}.txt"
    if listing.exists():
        return set(listing.read_text().split())
    if "split" in metadata:
        return set(metadata.file_name[metadata.split == split])
    raise FileNotFoundError(
        f"{listing}: no split list (and the metadata.csv files of {root / MODALITY_DIRS[modality]} "
        f"have no split column); the dataset_statistics rule writes these lists"
    )


def dataset_frames(root: str | Path, modality: str, split: str, labels: str = "pseudo") -> pd.DataFrame:
    """Rows of the metadata.csv files in ``split`` (paths relative to the modality folder);
    ``labels='manual'`` keeps the manually labelled frames only."""
    root = Path(root)
    metadata = read_metadata(root / MODALITY_DIRS[modality])
    frames = metadata[metadata.file_name.isin(_split_files(root, modality, split, metadata))]
    if labels == "manual":
        manifest = root / "statistics" / "frames.parquet"
        if not manifest.exists():
            raise FileNotFoundError(f"{manifest}: the manual-labels regime needs label_source per frame")
        manual = pd.read_parquet(manifest, columns=["file_name", "label_source"])
        frames = frames[frames.file_name.isin(manual.file_name[manual.label_source == "manual"])]
    elif labels != "pseudo":
        raise ValueError(f"labels must be 'manual' or 'pseudo', not {labels!r}")
    return frames.reset_index(drop=True)


def thermal_normalisation(root: str | Path) -> tuple[float, float]:
    """Mean and std (of pixel / 255) from the statistics stage."""
    path = Path(root) / "statistics" / "thermal_normalisation.yaml"
    if not path.exists():
        raise FileNotFoundError(
            f"{path}: thermal inputs are normalised by the dataset's mean/std; run dataset_statistics"
        )
    values = yaml.safe_load(path.read_text())
    return float(values["mean"]), max(float(values["std"]), 1e-6)


def resize_image(image: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """``image`` resized to ``size`` (h, w) by pixel area, as every Firefly input is."""
    return cv2.resize(image, (size[1], size[0]), interpolation=cv2.INTER_AREA)


def to_tensor(image: np.ndarray, size: tuple[int, int], mean, std) -> torch.Tensor:
    """(H, W[, 3]) uint8 -> (3, h, w) float, resized to ``size`` (h, w) and normalised."""
    resized = resize_image(image, size).astype(np.float32) / 255.0
    if resized.ndim == 2:
        resized = np.repeat(resized[..., None], 3, axis=2)
    return torch.from_numpy(((resized - mean) / std).astype(np.float32).transpose(2, 0, 1))


def class_lut(class_ids) -> np.ndarray:
    """256-entry table: SegFly class id -> its index in ``class_ids``; every other id -> IGNORE."""
    lut = np.full(256, IGNORE, np.int64)
    lut[np.asarray(class_ids)] = np.arange(len(class_ids))
    return lut


class SegFlyFrames(Dataset):
    """``{"image", "target", "full_target", "aligned"?, "name"}`` per frame of one modality and split;
    ``select(frames)`` (a boolean Series over the metadata rows) keeps some of them."""

    def __init__(
        self,
        root: str | Path,
        modality: str,
        split: str,
        size: tuple[int, int],
        class_ids,
        labels: str = "pseudo",
        with_aligned: bool = False,
        limit: int | None = None,
        confidence: bool = False,
        select=None,
    ):
        self.root, self.modality, self.size = Path(root), modality, tuple(size)
        self.lut = class_lut(class_ids)
        self.frames = dataset_frames(root, modality, split, labels)
        if select is not None:  # e.g. one altitude held out (FireflyConfig.thermal_test_altitude)
            self.frames = self.frames[select(self.frames)].reset_index(drop=True)
        if limit is not None and len(self.frames) > limit:  # evenly spread, e.g. over altitudes
            keep = np.linspace(0, len(self.frames) - 1, limit).round().astype(int)
            self.frames = self.frames.iloc[keep].reset_index(drop=True)
        self.folder = self.root / MODALITY_DIRS[modality]
        self.with_aligned = with_aligned
        if with_aligned and (self.frames.RGB_aligned == "").any():
            names = self.frames.file_name[self.frames.RGB_aligned == ""].tolist()
            raise ValueError(
                f"{self.folder}: {len(names)} thermal frames have no RGB_aligned "
                f"image (e.g. {names[:3]}); registration did not run for their scene"
            )
        self.confidence = confidence
        if confidence and ("confidence" not in self.frames or (self.frames.confidence == "").any()):
            names = self.frames.file_name[self.frames.get("confidence", pd.Series("", self.frames.index)) == ""]
            raise ValueError(
                f"{self.folder}: {len(names)} frames have no confidence map (e.g. "
                f"{names.tolist()[:3]}); label_confidence needs a dataset exported by segfly with "
                "confidence/ maps"
            )
        self.mean, self.std = thermal_normalisation(root) if modality == "thermal" else (IMAGENET_MEAN, IMAGENET_STD)

    def __len__(self) -> int:
        return len(self.frames)

    def __getitem__(self, index: int) -> dict:
        row = self.frames.iloc[index]
        image = (read_thermal if self.modality == "thermal" else read_image)(self.folder / row.file_name)
        label = read_image(self.folder / row.label, grayscale=True)
        if label.shape[:2] != image.shape[:2]:
            raise ValueError(
                f"{self.folder / row.label}: label {label.shape[1]}x{label.shape[0]} px but its image "
                f"{row.file_name} is {image.shape[1]}x{image.shape[0]} px"
            )
        small = cv2.resize(label, (self.size[1], self.size[0]), interpolation=cv2.INTER_NEAREST)
        sample = {
            "image": to_tensor(image, self.size, self.mean, self.std),
            "target": torch.from_numpy(self.lut[small]),
            "full_target": torch.from_numpy(self.lut[label]),
            "name": row.file_name,
        }
        if self.confidence:
            stored = read_image(self.folder / row.confidence, grayscale=True)
            if stored.shape != label.shape:
                raise ValueError(
                    f"{self.folder / row.confidence}: confidence map {stored.shape[1]}x{stored.shape[0]} "
                    f"px but its label is {label.shape[1]}x{label.shape[0]} px"
                )
            small = cv2.resize(stored, (self.size[1], self.size[0]), interpolation=cv2.INTER_NEAREST)
            sample["confidence"] = torch.from_numpy(small.astype(np.float32) / 255)
        if self.with_aligned:
            aligned = read_image(self.folder / row.RGB_aligned)
            sample["aligned"] = to_tensor(aligned, self.size, IMAGENET_MEAN, IMAGENET_STD)
        return sample


def label_counts(frames: SegFlyFrames) -> np.ndarray:
    """Pixels per class (index in class_ids) over the full-size labels of ``frames``; the images are not read."""
    counts = np.zeros(IGNORE + 1, np.int64)
    for name in frames.frames.label:
        label = read_image(frames.folder / name, grayscale=True)
        counts += np.bincount(frames.lut[label].ravel(), minlength=IGNORE + 1)
    return counts[:IGNORE][: int(frames.lut[frames.lut != IGNORE].max()) + 1]


class InMemory(Dataset):
    """The samples of ``frames`` (a SegFlyFrames), each read once and then kept, without their full-size
    labels (training never reads them). For small runs (FireflyConfig.cache_inputs), where decoding the
    full-size images every epoch costs more than the training itself."""

    def __init__(self, frames: SegFlyFrames):
        self.source, self.frames, self._kept = frames, frames.frames, {}

    def __len__(self) -> int:
        return len(self.source)

    def __getitem__(self, index: int) -> dict:
        if index not in self._kept:
            self._kept[index] = {k: v for k, v in self.source[index].items() if k != "full_target"}
        return self._kept[index]

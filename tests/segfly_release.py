"""SegFly's release as its users meet it, to hold an exported folder against: the folder tree of the
markus-42/SegFly README ("Directory Structure") and the samples ``datasets.load_dataset`` gives
(its "Hugging Face Dataset Object Structure" table), loaded offline as SegFly's users load theirs."""

import json
import os
import re
from pathlib import Path

import numpy as np
import pandas as pd
from PIL import Image

os.environ["HF_DATASETS_OFFLINE"] = "1"  # before datasets is imported: no hub access, ever
os.environ["HF_HUB_OFFLINE"] = "1"
import datasets  # noqa: E402

# SegFly/<RGB|thermal>/<scene>/<alt>m/ holds exactly these (README listing); thermal adds RGB_aligned/.
LEAF = {"images", "labels", "metadata.csv"}
COLUMNS = ["file_name", "label", "RGB_aligned", "scene", "altitude", "modality"]
OURS_AT_ROOT = {"README.md", "pointclouds", "statistics", "id2label.json", "palette.json"}  # ours (layout.py)
INDEX = re.compile(r"(RGB|thermal)-(train|validation|test)\.parquet")  # ours: the card's per-split indices
HUB_SPLITS = {"train": "train", "val": "validation", "test": "test"}
OURS_PER_FOLDER = {"confidence"}  # <alt>m/confidence/<frame>.png, named in metadata.csv's last column (ours)
OUR_COLUMNS = ["confidence"]
SNAKEMAKE_MARKER = ".snakemake_timestamp"  # Snakemake's hidden stamp in each directory output (<modality>/<scene>/)


def check_tree(root: Path, image_suffixes: set[str]) -> dict[str, int]:
    """Assert ``root`` is SegFly's tree folder by folder; return the frames per modality folder."""
    assert {p.name for p in root.iterdir() if not INDEX.fullmatch(p.name)} <= {"RGB", "thermal"} | OURS_AT_ROOT
    frames = {}
    for modality in sorted({"RGB", "thermal"} & {p.name for p in root.iterdir()}):
        frames[modality] = 0
        scenes = list((root / modality).iterdir())  # nothing of ours beside the scenes: ImageFolder reads it
        assert scenes and all(p.is_dir() for p in scenes), scenes
        for altitude in (a for scene in scenes for a in scene.iterdir() if a.name != SNAKEMAKE_MARKER):
            assert altitude.is_dir() and re.fullmatch(r"\d+m", altitude.name), altitude
            table = pd.read_csv(altitude / "metadata.csv", keep_default_na=False)
            aligned = modality == "thermal" and (table.RGB_aligned != "").all()
            confident = (table.confidence != "").any()
            assert {p.name for p in altitude.iterdir()} == LEAF | ({"RGB_aligned"} if aligned else set()) | (
                OURS_PER_FOLDER if confident else set()
            ), altitude
            assert list(table.columns) == COLUMNS + OUR_COLUMNS  # SegFly's as they are, ours after them
            assert set(table.scene) == {altitude.parent.name} and set(table.altitude) == {altitude.name}
            assert set(table.modality) == {modality}
            stems = [Path(f).stem for f in table.file_name]
            assert sorted(table.file_name) == sorted(f"images/{p.name}" for p in (altitude / "images").iterdir())
            assert {Path(f).suffix for f in table.file_name} <= image_suffixes  # the survey's own extension
            assert table.label.tolist() == [f"labels/{s}.png" for s in stems]
            assert sorted(table.label) == sorted(f"labels/{p.name}" for p in (altitude / "labels").iterdir())
            expected = [f"RGB_aligned/{s}.jpg" for s in stems] if aligned else [""] * len(stems)
            assert table.RGB_aligned.tolist() == expected
            assert all((altitude / f).is_file() for f in expected if f)
            assert set(table.confidence) <= {""} | {f"confidence/{s}.png" for s in stems}
            assert all((altitude / f).is_file() for f in table.confidence if f)
            frames[modality] += len(table)
    return frames


def expected_splits(frames: pd.DataFrame) -> dict[str, dict[str, int]]:
    """{config: {split: frames}} as a manifest with the scene sheet's ``split`` column says (Hub split names)."""
    out = {}
    for (modality, split), rows in frames.groupby(["modality", "split"]):
        out.setdefault({"rgb": "RGB"}.get(modality, modality), {})[HUB_SPLITS[split]] = len(rows)
    return out


def check_loads(root: Path, frames: pd.DataFrame, cache: Path) -> None:
    """SegFly's sample structure from both configs, split as the sheet says (``frames``: scene, modality and
    split of every exported frame): images (``label`` 8-bit, single channel), RGB_aligned None for RGB, string
    columns, one row per exported frame, each with its own folder's metadata and its label decoded to the PNG's
    array; the label ids all named in id2label.json."""
    image = datasets.Image()
    names = json.loads((root / "id2label.json").read_text())
    split_of = {scene: HUB_SPLITS[split] for scene, split in zip(frames.scene, frames.split)}
    for config, counts in expected_splits(frames).items():
        data = datasets.load_dataset(str(root), config, cache_dir=str(cache / config))
        assert {split: len(rows) for split, rows in data.items()} == counts
        rows = {}
        for path in (root / config).glob("*/*/metadata.csv"):
            for row in pd.read_csv(path, keep_default_na=False).itertuples():
                rows[(path.parent / row.file_name).resolve()] = (path.parent, row)
        for split, part in data.items():  # each split holds the frames of its scenes
            assert part.features == datasets.Features(
                {
                    "image": image,
                    "label": image,
                    "RGB_aligned": image,
                    "scene": datasets.Value("string"),
                    "altitude": datasets.Value("string"),
                    "modality": datasets.Value("string"),
                    "confidence": image,
                }
            )
            for sample in part:
                folder, row = rows.pop(Path(sample["image"].filename).resolve())
                assert (sample["scene"], sample["altitude"], sample["modality"]) == (row.scene, row.altitude, config)
                assert split_of[sample["scene"]] == split
                assert sample["label"].mode == "L"
                label = np.asarray(sample["label"])
                assert np.array_equal(label, np.asarray(Image.open(folder / row.label)))
                assert {str(i) for i in np.unique(label)} <= set(names), (row.label, names)
                if row.RGB_aligned:
                    assert Path(sample["RGB_aligned"].filename).resolve() == (folder / row.RGB_aligned).resolve()
                else:
                    assert sample["RGB_aligned"] is None
                if row.confidence:
                    confidence = np.asarray(Image.open(folder / row.confidence))
                    assert np.array_equal(np.asarray(sample["confidence"]), confidence)
                else:
                    assert sample["confidence"] is None
        assert not rows  # every exported frame loaded once


def check_imagefolder(root: Path, frames: dict[str, int], cache: Path) -> None:
    """Each modality folder as SegFly's download loads: ImageFolder over it reads SegFly's metadata.csv files,
    one train split of every frame, ``label`` and ``RGB_aligned`` as the paths SegFly gives."""
    for config, count in frames.items():
        data = datasets.load_dataset("imagefolder", data_dir=str(root / config), cache_dir=str(cache / config))
        assert list(data) == ["train"] and len(data["train"]) == count
        assert data["train"].features["label"].dtype in ("string", "large_string")  # a path, as SegFly's
        assert all(label.startswith("labels/") for label in data["train"]["label"])

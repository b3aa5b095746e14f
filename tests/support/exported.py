"""Fixtures of the dataset tests (their pytest_plugins): the hand-built scene they export, one RGB-T capture at
40 m, and an export of it as two scenes of two splits with its statistics, indices, class files and card."""

import numpy as np
import pandas as pd
import pytest

from segfly.base.io import write_image, write_label
from segfly.dataset.export import export_frames
from segfly.dataset.layout import write_card, write_class_files, write_indices
from segfly.dataset.stats import write_statistics

ROCK, GROUND_OBSTACLE, GRASS = 5, 9, 6  # OccuFly ids; SegFly merges rock into ground obstacle


@pytest.fixture
def scene(tmp_path):
    """One RGB-T capture at 40 m: a manually labelled RGB frame, its thermal twin, rendered labels."""
    survey = tmp_path / "survey"
    write_image(survey / "rgb.JPG", np.full((6, 8, 3), 120, np.uint8))
    write_image(survey / "th.png", np.array([[10, 20], [30, 40]], np.uint8))
    manual = np.full((6, 8), GRASS, np.uint8)
    manual[0, 0] = ROCK
    write_label(tmp_path / "annotations" / "rgb_0.png", manual)
    write_label(tmp_path / "labels" / "rgb" / "40m" / "rgb_0.png", np.zeros((6, 8), np.uint8))  # rendered: ignored
    thermal = np.full((2, 2), ROCK, np.uint8)
    thermal[1, 1] = 0
    write_label(tmp_path / "labels" / "thermal" / "40m" / "th_0.png", thermal)
    write_label(
        tmp_path / "labels" / "thermal" / "40m" / "confidence" / "th_0.png", np.array([[255, 200], [128, 0]], np.uint8)
    )
    write_image(tmp_path / "aligned" / "40m" / "th_0.png", np.full((2, 2, 3), 7, np.uint8))
    frames = pd.DataFrame(
        {
            "scene": "demo",
            "split": "test",
            "season": "summer",
            "environment": "rural",
            "modality": ["rgb", "thermal"],
            "altitude_m": 40,
            "frame_id": ["rgb_0", "th_0"],
            "image_path": [str(survey / "rgb.JPG"), str(survey / "th.png")],
        }
    )
    return tmp_path, frames


@pytest.fixture
def exported(scene, taxonomy):
    """(dataset root, the statistics) of the scene exported at 40 and 50 m as "demo" (test) and "field" (train)."""
    root, frames = scene
    frames = pd.concat([frames, frames.assign(altitude_m=50)], ignore_index=True)  # two altitude folders
    for alt in ("40m", "50m"):  # rendered labels and registered twins at 50 m as at 40 m
        for kind in ("labels/rgb", "labels/thermal", "aligned"):
            for png in (root / kind / "40m").glob("*.png"):
                (root / kind / alt).mkdir(parents=True, exist_ok=True)
                (root / kind / alt / png.name).write_bytes(png.read_bytes())
    (root / "labels/thermal/50m/confidence").mkdir()
    (root / "labels/thermal/50m/confidence/th_0.png").write_bytes(
        (root / "labels/thermal/40m/confidence/th_0.png").read_bytes()
    )
    out = root / "dataset"
    tables = []
    for scene_name, split in (("demo", "test"), ("field", "train")):  # two scenes of two splits
        scene_frames = frames.assign(scene=scene_name, split=split)
        for modality, folder, aligned in (("rgb", "RGB", None), ("thermal", "thermal", root / "aligned")):
            labels = root / "labels" / modality
            tables.append(
                export_frames(scene_frames, modality, {}, labels, aligned, taxonomy, out / folder / scene_name)
            )
    exported = pd.concat(tables, ignore_index=True)
    manifests = pd.concat([frames.assign(scene="demo", split="test"), frames.assign(scene="field", split="train")])
    stats = write_statistics(exported, manifests, out, taxonomy, root / "statistics")
    write_indices(stats.frames, out, ["train", "test"])
    write_class_files(taxonomy, out)
    write_card(stats.frames, stats.frequencies, taxonomy, out)
    return out, stats

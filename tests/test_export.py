"""The SegFly-layout export and the dataset statistics, on a hand-built two-frame scene."""

import numpy as np
import pandas as pd
import pytest
import yaml

from segfly.cloud import read_ply, write_ply
from segfly.export import METADATA_COLUMNS, export_cloud, export_frames, write_metadata
from segfly.io import read_image, write_image, write_label
from segfly.logs import FrameError, logging_to, naming_frame
from segfly.stats import split_lists, write_statistics

ROCK, GROUND_OBSTACLE, GRASS = 5, 9, 6  # OccuFly ids; SegFly merges rock into ground obstacle


@pytest.fixture
def scene(tmp_path):
    """One RGB-T capture at 40 m: a manually labelled RGB frame, its thermal twin, rendered labels."""
    survey = tmp_path / "survey"
    write_image(survey / "rgb.jpg", np.full((6, 8, 3), 120, np.uint8))
    write_image(survey / "th.png", np.array([[10, 20], [30, 40]], np.uint8))
    manual = np.full((6, 8), GRASS, np.uint8)
    manual[0, 0] = ROCK
    write_label(tmp_path / "annotations" / "rgb_0.png", manual)
    write_label(tmp_path / "labels" / "rgb" / "40m" / "rgb_0.png", np.zeros((6, 8), np.uint8))  # rendered: ignored
    thermal = np.full((2, 2), ROCK, np.uint8)
    thermal[1, 1] = 0
    write_label(tmp_path / "labels" / "thermal" / "40m" / "th_0.png", thermal)
    write_image(tmp_path / "aligned" / "40m" / "th_0.png", np.full((2, 2, 3), 7, np.uint8))
    frames = pd.DataFrame({"scene": "demo", "split": "test", "season": "summer", "environment": "rural",
                           "modality": ["rgb", "thermal"], "altitude_m": 40, "frame_id": ["rgb_0", "th_0"],
                           "image_path": [str(survey / "rgb.jpg"), str(survey / "th.png")]})
    return tmp_path, frames


def test_export_keeps_manual_labels_maps_to_segfly_and_links_images(scene, taxonomy):
    root, frames = scene
    out = root / "dataset"
    rgb = export_frames(frames, "rgb", {"rgb_0": root / "annotations" / "rgb_0.png"}, root / "labels" / "rgb",
                        None, taxonomy, out / "RGB" / "demo")
    th = export_frames(frames, "thermal", {}, root / "labels" / "thermal", root / "aligned", taxonomy,
                       out / "thermal" / "demo")
    assert rgb.file_name.tolist() == ["demo/40m/images/rgb_0.jpg"] and rgb.label_source.tolist() == ["manual"]
    label = read_image(out / "RGB" / rgb.label.iloc[0], grayscale=True)
    assert label[0, 0] == GROUND_OBSTACLE and (label.ravel()[1:] == GRASS).all()  # manual, remapped
    image = out / "RGB" / rgb.file_name.iloc[0]
    assert image.stat().st_ino == (root / "survey" / "rgb.jpg").stat().st_ino  # a hard link, not a copy
    assert th.RGB_aligned.tolist() == ["demo/40m/RGB_aligned/th_0.png"] and th.label_source.tolist() == ["pseudo"]
    assert th.unlabeled_fraction.tolist() == [0.25]
    assert read_image(out / "thermal" / th.RGB_aligned.iloc[0]).max() == 7

    metadata = write_metadata([out / "thermal" / "demo"], out / "thermal" / "metadata.csv")
    assert list(pd.read_csv(out / "thermal" / "metadata.csv").columns) == METADATA_COLUMNS

    stats = root / "statistics"
    normalisation = write_statistics(pd.concat([rgb, metadata]), frames, out, taxonomy, stats)
    assert normalisation["mean"] == pytest.approx(np.mean([10, 20, 30, 40]) / 255)
    assert normalisation["std"] == pytest.approx(np.std([10, 20, 30, 40]) / 255)
    assert "no training scene" in yaml.safe_load((stats / "thermal_normalisation.yaml").read_text())["source"]
    freq = pd.read_parquet(stats / "class_frequencies.parquet").set_index(["modality", "class"]).share_pct
    assert freq["rgb", "grass"] == pytest.approx(100 * 47 / 48) and freq["thermal", "unlabeled"] == 25.0
    counts = pd.read_parquet(stats / "sample_counts.parquet")
    assert counts[["modality", "manual", "pseudo"]].values.tolist() == [["rgb", 1, 0], ["thermal", 0, 1]]
    assert (stats / "splits" / "thermal_val.txt").read_text() == "demo/40m/images/th_0.png\n"  # val = test
    assert (stats / "class_frequencies.png").stat().st_size > 0


def test_a_frame_whose_label_is_missing_names_itself(scene, taxonomy):
    root, frames = scene
    (root / "labels" / "thermal" / "40m" / "th_0.png").unlink()
    with pytest.raises(FrameError, match=r"^frame th_0: export failed: .*th_0\.png"):
        export_frames(frames, "thermal", {}, root / "labels" / "thermal", None, taxonomy, root / "dataset" / "thermal" / "demo")


def test_a_failing_job_logs_the_frame_and_the_log_to_read(tmp_path):
    log = tmp_path / "logs" / "render.log"
    with pytest.raises(FrameError), logging_to(log), naming_frame("f7", "render"):
        raise ValueError("bad pixels")
    assert f"frame f7: render failed: ValueError: bad pixels (log: {log})" in log.read_text()


def test_split_lists_follow_the_scene_sheet():
    frames = pd.DataFrame({"modality": ["rgb", "rgb", "thermal", "thermal"], "split": ["train", "val", "train", "val"],
                           "file_name": ["a", "b", "c", "d"]})
    lists = split_lists(frames)
    assert lists["RGB_train"] == ["a"] and lists["RGB_val"] == ["b"] and lists["thermal_val"] == ["d"]
    assert lists["thermal_test"] == []


def test_point_cloud_export_carries_segfly_classes(tmp_path, taxonomy):
    write_ply(tmp_path / "semantic.ply", np.zeros((3, 3)), np.array([ROCK, GRASS, 0], np.uint8))
    assert export_cloud(tmp_path / "semantic.ply", taxonomy, tmp_path / "out.ply") == 3
    assert read_ply(tmp_path / "out.ply")["label"].tolist() == [GROUND_OBSTACLE, GRASS, 0]

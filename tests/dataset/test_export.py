"""The SegFly-layout export and the dataset statistics, on a hand-built two-frame scene."""

import json

import numpy as np
import pandas as pd
import pytest
import yaml
from segfly_release import check_imagefolder, check_loads, check_tree
from support.exported import GRASS, GROUND_OBSTACLE, ROCK

from segfly.base.io import read_image
from segfly.base.logs import FrameError, logging_to, naming_frame
from segfly.dataset.export import export_cloud, export_frames
from segfly.dataset.layout import METADATA_COLUMNS, read_metadata
from segfly.dataset.stats import split_lists, write_statistics
from segfly.geometry.cloud import read_ply, write_ply

pytest_plugins = ["support.exported"]  # the scene and its export (fixtures)


def test_export_keeps_manual_labels_maps_to_segfly_and_links_images(scene, taxonomy):
    root, frames = scene
    out = root / "dataset"
    rgb = export_frames(
        frames,
        "rgb",
        {"rgb_0": root / "annotations" / "rgb_0.png"},
        root / "labels" / "rgb",
        None,
        taxonomy,
        out / "RGB" / "demo",
    )
    th = export_frames(
        frames, "thermal", {}, root / "labels" / "thermal", root / "aligned", taxonomy, out / "thermal" / "demo"
    )
    assert rgb.file_name.tolist() == ["demo/40m/images/rgb_0.JPG"] and rgb.label_source.tolist() == ["manual"]
    label = read_image(out / "RGB" / rgb.label.iloc[0], grayscale=True)
    assert label[0, 0] == GROUND_OBSTACLE and (label.ravel()[1:] == GRASS).all()  # manual, remapped
    image = out / "RGB" / rgb.file_name.iloc[0]
    assert image.stat().st_ino == (root / "survey" / "rgb.JPG").stat().st_ino  # a hard link, not a copy
    assert th.RGB_aligned.tolist() == ["demo/40m/RGB_aligned/th_0.jpg"] and th.label_source.tolist() == ["pseudo"]
    assert th.unlabeled_fraction.tolist() == [0.25]
    assert np.abs(read_image(out / "thermal" / th.RGB_aligned.iloc[0]).astype(int) - 7).max() <= 1  # JPEG

    # SegFly's metadata.csv in the altitude folder, paths relative to it, SegFly's modality names
    folder = pd.read_csv(out / "thermal" / "demo" / "40m" / "metadata.csv", keep_default_na=False)
    assert folder.values.tolist() == [
        ["images/th_0.png", "labels/th_0.png", "RGB_aligned/th_0.jpg", "demo", "40m", "thermal", "confidence/th_0.png"]
    ]  # SegFly's six, then ours
    assert read_image(out / "thermal" / th.confidence.iloc[0], True).tolist() == [[255, 200], [128, 0]]
    manual_confidence = read_image(out / "RGB" / rgb.confidence.iloc[0], True)
    assert rgb.confidence.tolist() == ["demo/40m/confidence/rgb_0.png"] and (manual_confidence == 255).all()
    assert pd.read_csv(out / "RGB" / "demo" / "40m" / "metadata.csv").modality.tolist() == ["RGB"]
    paths = METADATA_COLUMNS[:3]  # read back relative to the modality folder, as the export table has them
    assert read_metadata(out / "RGB")[paths].values.tolist() == rgb[paths].values.tolist()

    stats = root / "statistics"
    normalisation = write_statistics(pd.concat([rgb, th]), frames, out, taxonomy, stats).normalisation
    assert normalisation["mean"] == pytest.approx(np.mean([10, 20, 30, 40]) / 255)
    assert normalisation["std"] == pytest.approx(np.std([10, 20, 30, 40]) / 255)
    assert "no training scene" in yaml.safe_load((stats / "thermal_normalisation.yaml").read_text())["source"]
    freq = pd.read_parquet(stats / "class_frequencies.parquet").set_index(["modality", "class"]).share_pct
    assert freq["rgb", "grass"] == pytest.approx(100 * 47 / 48) and freq["thermal", "unlabeled"] == 25.0
    counts = pd.read_parquet(stats / "sample_counts.parquet")
    assert counts[["modality", "manual", "pseudo"]].values.tolist() == [["rgb", 1, 0], ["thermal", 0, 1]]
    assert (stats / "splits" / "thermal_val.txt").read_text() == "demo/40m/images/th_0.png\n"  # val = test
    assert (stats / "class_frequencies.png").stat().st_size > 0


def test_the_export_is_segflys_tree_and_loads_with_hugging_face_datasets(exported, taxonomy, tmp_path):
    out, stats = exported
    assert sorted(p.name for p in out.glob("*.parquet")) == [
        "RGB-test.parquet",
        "RGB-train.parquet",
        "thermal-test.parquet",
        "thermal-train.parquet",
    ]
    assert pd.read_parquet(out / "RGB-test.parquet").file_name.tolist() == [
        "RGB/demo/40m/images/rgb_0.JPG",
        "RGB/demo/50m/images/rgb_0.JPG",
    ]  # paths from the dataset's root
    card = (out / "README.md").read_text()
    assert "- config_name: thermal" in card and "| thermal | test | demo | 40m, 50m | 2 |" in card
    assert "  - split: train\n    path:\n    - RGB-train.parquet\n    - RGB/field/*/images/*" in card
    assert "| 9 | ground_obstacle | `#ffff00` | 0.00 | 0.00 | 75.00 | 75.00 |" in card  # share per config, split
    id2label = json.loads((out / "id2label.json").read_text())
    assert id2label["0"] == "unlabeled" and id2label["9"] == "ground_obstacle" and "5" not in id2label  # rock merged
    assert json.loads((out / "palette.json").read_text())["6"] == [0, 255, 0]

    counted = check_tree(out, image_suffixes={".JPG", ".png"})
    assert counted == {"RGB": 4, "thermal": 4}
    check_loads(out, stats.frames, tmp_path / "hf_cache")
    check_imagefolder(out, counted, tmp_path / "hf_imagefolder")


def test_a_dataset_without_segflys_metadata_is_named(tmp_path):
    (tmp_path / "RGB" / "demo" / "40m").mkdir(parents=True)
    with pytest.raises(FileNotFoundError, match=r"RGB: no <scene>/<alt>m/metadata\.csv; is .* SegFly's layout"):
        read_metadata(tmp_path / "RGB")
    pd.DataFrame({"file_name": ["images/a.JPG"], "label": ["labels/a.png"]}).to_csv(
        tmp_path / "RGB" / "demo" / "40m" / "metadata.csv", index=False
    )
    missing = r"40m/metadata\.csv: columns \['RGB_aligned', 'scene', 'altitude', 'modality'\] missing \(SegFly's are "
    with pytest.raises(ValueError, match=missing + "file_name, label"):
        read_metadata(tmp_path / "RGB")


def test_a_frame_whose_label_is_missing_names_itself(scene, taxonomy):
    root, frames = scene
    (root / "labels" / "thermal" / "40m" / "th_0.png").unlink()
    with pytest.raises(FrameError, match=r"^frame th_0: export failed: .*th_0\.png"):
        export_frames(
            frames, "thermal", {}, root / "labels" / "thermal", None, taxonomy, root / "dataset" / "thermal" / "demo"
        )


def test_a_failing_job_logs_the_frame_and_the_log_to_read(tmp_path):
    log = tmp_path / "logs" / "render.log"
    with pytest.raises(FrameError), logging_to(log), naming_frame("f7", "render"):
        raise ValueError("bad pixels")
    assert f"frame f7: render failed: ValueError: bad pixels (log: {log})" in log.read_text()


def test_split_lists_follow_the_scene_sheet():
    frames = pd.DataFrame(
        {
            "modality": ["rgb", "rgb", "thermal", "thermal"],
            "split": ["train", "val", "train", "val"],
            "file_name": ["a", "b", "c", "d"],
        }
    )
    lists = split_lists(frames)
    assert lists["RGB_train"] == ["a"] and lists["RGB_val"] == ["b"] and lists["thermal_val"] == ["d"]
    assert lists["thermal_test"] == []


def test_point_cloud_export_carries_segfly_classes(tmp_path, taxonomy):
    write_ply(tmp_path / "semantic.ply", np.zeros((3, 3)), np.array([ROCK, GRASS, 0], np.uint8))
    assert export_cloud(tmp_path / "semantic.ply", taxonomy, tmp_path / "out.ply") == 3
    assert read_ply(tmp_path / "out.ply")["label"].tolist() == [GROUND_OBSTACLE, GRASS, 0]


def test_frames_exported_on_two_threads_are_those_of_one(scene, taxonomy):
    root, frames = scene
    more = [frames]
    for k in range(1, 4):  # three more thermal frames of the same capture
        (root / "labels" / "thermal" / "40m" / f"th_{k}.png").write_bytes(
            (root / "labels" / "thermal" / "40m" / "th_0.png").read_bytes()
        )
        more.append(frames[frames.modality == "thermal"].assign(frame_id=f"th_{k}"))
    frames = pd.concat(more, ignore_index=True)
    one, two = (
        export_frames(
            frames,
            "thermal",
            {},
            root / "labels" / "thermal",
            root / "aligned",
            taxonomy,
            root / f"dataset{threads}" / "thermal" / "demo",
            threads,
        )
        for threads in (1, 2)
    )
    pd.testing.assert_frame_equal(one, two)
    assert two.frame_id.tolist() == ["th_0", "th_1", "th_2", "th_3"]
    for label in two.label:
        np.testing.assert_array_equal(
            read_image(root / "dataset1" / "thermal" / label, grayscale=True),
            read_image(root / "dataset2" / "thermal" / label, grayscale=True),
        )
    (root / "labels" / "thermal" / "40m" / "th_2.png").unlink()
    with pytest.raises(FrameError, match=r"^frame th_2: export failed: .*th_2\.png"):
        export_frames(
            frames,
            "thermal",
            {},
            root / "labels" / "thermal",
            None,
            taxonomy,
            root / "dataset3" / "thermal" / "demo",
            threads=2,
        )

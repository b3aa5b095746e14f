"""The SegFly-layout export and the dataset statistics, on a hand-built two-frame scene."""

import numpy as np
import pandas as pd
import pytest
import yaml
from segfly_release import check_loads, check_tree

from segfly.base.io import read_image, write_image, write_label
from segfly.base.logs import FrameError, logging_to, naming_frame
from segfly.dataset.export import export_cloud, export_frames
from segfly.dataset.layout import METADATA_COLUMNS, read_metadata, write_card, write_index
from segfly.dataset.stats import split_lists, write_statistics
from segfly.geometry.cloud import read_ply, write_ply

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
    normalisation = write_statistics(pd.concat([rgb, th]), frames, out, taxonomy, stats)
    assert normalisation["mean"] == pytest.approx(np.mean([10, 20, 30, 40]) / 255)
    assert normalisation["std"] == pytest.approx(np.std([10, 20, 30, 40]) / 255)
    assert "no training scene" in yaml.safe_load((stats / "thermal_normalisation.yaml").read_text())["source"]
    freq = pd.read_parquet(stats / "class_frequencies.parquet").set_index(["modality", "class"]).share_pct
    assert freq["rgb", "grass"] == pytest.approx(100 * 47 / 48) and freq["thermal", "unlabeled"] == 25.0
    counts = pd.read_parquet(stats / "sample_counts.parquet")
    assert counts[["modality", "manual", "pseudo"]].values.tolist() == [["rgb", 1, 0], ["thermal", 0, 1]]
    assert (stats / "splits" / "thermal_val.txt").read_text() == "demo/40m/images/th_0.png\n"  # val = test
    assert (stats / "class_frequencies.png").stat().st_size > 0


def test_the_export_is_segflys_tree_and_loads_with_hugging_face_datasets(scene, taxonomy, tmp_path):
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
    rgb = export_frames(frames, "rgb", {}, root / "labels" / "rgb", None, taxonomy, out / "RGB" / "demo")
    th = export_frames(
        frames, "thermal", {}, root / "labels" / "thermal", root / "aligned", taxonomy, out / "thermal" / "demo"
    )
    exported = pd.concat([rgb, th], ignore_index=True)
    for modality, folder in (("rgb", "RGB"), ("thermal", "thermal")):
        write_index(exported[exported.modality == modality], out / folder)
    card = write_card(exported, out).read_text()
    assert "- config_name: thermal" in card and "| thermal | demo | 40m, 50m | 2 |" in card

    counted = check_tree(out, image_suffixes={".JPG", ".png"})
    assert counted == {"RGB": 2, "thermal": 2}
    check_loads(out, counted, tmp_path / "hf_cache")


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

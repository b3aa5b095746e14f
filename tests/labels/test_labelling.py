"""The labelling loop of a real scene: the pack, accepting the labels a person gives, the held-out score."""

import numpy as np
import pandas as pd
import pytest

from segfly.base.io import read_image, write_image, write_label
from segfly.inputs.labels_io import LabelFileError
from segfly.labels.labelling import (
    LabelsMissing,
    accept_labels,
    gather_held_out,
    manual_label_files,
    scene_summary,
    score_held_out,
    write_held_out,
    write_pack,
)

W, H = 8, 6


@pytest.fixture
def scene(tmp_path):
    """Four 8x6 RGB frames at two altitudes and one thermal frame; frames a and c are on the annotation list."""
    images = tmp_path / "images"
    rows = []
    for frame_id, modality, alt in (
        ("a", "rgb", 35),
        ("b", "rgb", 35),
        ("c", "rgb", 80),
        ("d", "rgb", 80),
        ("t", "thermal", 80),
    ):
        path = images / f"{frame_id}.JPG"
        write_image(path, np.full((H, W, 3), 100, np.uint8))
        rows.append(
            {
                "frame_id": frame_id,
                "modality": modality,
                "altitude_m": alt,
                "image_path": str(path),
                "width": W,
                "height": H,
            }
        )
    listing = pd.DataFrame({"frame_id": ["a", "c"]})
    labels = tmp_path / "labels"
    labels.mkdir()
    return pd.DataFrame(rows), listing, labels, tmp_path


def test_the_pack_links_the_listed_images_and_gives_the_legend(scene, taxonomy):
    frames, listing, labels, root = scene
    assert write_pack(frames, listing, labels, taxonomy, root / "to_label") == 2
    pack = root / "to_label"
    assert sorted(p.name for p in (pack / "images").iterdir()) == ["a.jpg", "c.jpg"]
    assert (pack / "images" / "a.jpg").stat().st_ino == (root / "images" / "a.JPG").stat().st_ino  # linked
    legend = pd.read_csv(pack / "legend.csv")
    road = legend[legend.name == "road"].iloc[0]
    assert (road.id, road.r, road.g, road.b, road.hex) == (1, 128, 0, 128, "#800080")
    assert len(legend) == len(taxonomy.classes) and (pack / "legend.png").stat().st_size > 0
    assert list(pd.read_csv(pack / "to_label.csv").label) == [str(labels / "a.png"), str(labels / "c.png")]


def test_without_labels_the_message_says_how_many_which_file_where_and_to_rerun(scene, taxonomy):
    frames, listing, labels, root = scene
    with pytest.raises(LabelsMissing) as err:
        accept_labels("field", frames, listing, labels, taxonomy, root / "manual", "sources/list.csv", "sources/pack")
    message = str(err.value)
    assert message.startswith("scene field: 2 frames need manual labels before lifting: sources/list.csv lists them")
    assert f"into {labels}/, then rerun" in message and "sources/pack/ holds their images" in message
    assert not (root / "manual").exists()


def test_partly_labelled_names_the_missing_frames(scene, taxonomy):
    frames, listing, labels, root = scene
    write_label(labels / "a.png", np.full((H, W), 6, np.uint8))
    with pytest.raises(LabelsMissing, match=r"1 of the 2 frames in list.csv still need a manual label \(c\)"):
        accept_labels("field", frames, listing, labels, taxonomy, root / "manual", "list.csv", "pack")


def test_labels_are_accepted_as_ids_or_palette_colours_and_beyond_the_list_held_out(scene, taxonomy):
    frames, listing, labels, root = scene
    write_label(labels / "a.png", np.full((H, W), 6, np.uint8))
    colours = np.zeros((H, W, 3), np.uint8)
    colours[:, :4] = taxonomy.color_lut[16]  # building, as an annotation tool exports it
    colours[:, 4:] = taxonomy.color_lut[1]  # road
    write_image(labels / "c.png", colours)
    write_label(labels / "t.png", np.full((H, W), 14, np.uint8))
    table = accept_labels("field", frames, listing, labels, taxonomy, root / "manual", "list.csv", "pack")
    assert dict(zip(table.frame_id, table.role)) == {"a": "source", "c": "source", "t": "held_out"}
    converted = read_image(root / "manual" / "c.png", grayscale=True)
    assert (converted[:, :4] == 16).all() and (converted[:, 4:] == 1).all()
    assert sorted(manual_label_files(root / "manual", listing)) == ["a", "c", "t"]  # the export keeps all
    assert sorted(manual_label_files(labels, listing)) == ["a", "c"]  # synthetic: the listed ones


def test_a_scene_labelled_by_a_classified_cloud_needs_no_label_and_holds_out_the_given_ones(scene, taxonomy):
    frames, listing, labels, root = scene
    table = accept_labels("field", frames, listing, labels, taxonomy, root / "manual", "list.csv", "pack", lifted=False)
    assert table.empty and pd.read_parquet(root / "manual" / "labels.parquet").empty  # no stop for labels
    write_label(labels / "a.png", np.full((H, W), 6, np.uint8))  # on the list, but nothing is lifted
    table = accept_labels("field", frames, listing, labels, taxonomy, root / "out", "list.csv", "pack", lifted=False)
    assert dict(zip(table.frame_id, table.role)) == {"a": "held_out"}


@pytest.mark.parametrize(
    "make, problem",
    [
        (lambda p: write_label(p, np.zeros((H + 1, W), np.uint8)), "label is 8x7 but its image is 8x6"),
        (lambda p: write_image(p, np.full((H, W, 3), (1, 2, 3), np.uint8)), "not in the taxonomy's palette"),
    ],
)
def test_a_bad_label_names_its_file_and_nothing_is_written(scene, taxonomy, make, problem):
    frames, listing, labels, root = scene
    write_label(labels / "a.png", np.full((H, W), 6, np.uint8))
    make(labels / "c.png")
    with pytest.raises(LabelFileError, match=problem) as err:
        accept_labels("field", frames, listing, labels, taxonomy, root / "manual", "list.csv", "pack")
    assert str(labels / "c.png") in str(err.value) and not (root / "manual").exists()


def test_a_label_of_an_unknown_frame_is_named(scene, taxonomy):
    frames, listing, labels, root = scene
    for name in ("a", "c", "zz"):
        write_label(labels / f"{name}.png", np.full((H, W), 6, np.uint8))
    with pytest.raises(ValueError, match="zz.png: label of frame zz, which scene field does not have"):
        accept_labels("field", frames, listing, labels, taxonomy, root / "manual", "list.csv", "pack")


def test_held_out_frames_are_scored_against_their_pseudo_labels(tmp_path, taxonomy):
    manual_dir, rendered = tmp_path / "manual", tmp_path / "labels"
    truth = np.full((H, W), 6, np.uint8)  # grass
    truth[:, :2] = 16  # two columns of building
    truth[0, :] = 0  # one row unlabelled: not scored
    pseudo = np.full((H, W), 6, np.uint8)
    pseudo[:, :1] = 16  # one building column found, the other called grass
    pseudo[5, 7] = 0  # one pixel the pseudo labels leave unlabelled
    write_label(manual_dir / "b.png", truth)
    write_label(rendered / "rgb" / "35m" / "b.png", pseudo)
    write_label(manual_dir / "a.png", np.zeros((H, W), np.uint8))  # a source frame: not scored
    manual = pd.DataFrame({"frame_id": ["a", "b"], "modality": "rgb", "altitude_m": 35, "role": ["source", "held_out"]})
    table = score_held_out(manual, manual_dir, rendered, taxonomy)
    assert list(table.altitude) == ["35m", "combined"]
    row = table.iloc[0]
    # 40 scored pixels: building 10 (5 right), grass 30 (29 right, 1 unlabelled)
    assert row.pixels == 40 and row.frames == 1
    assert row.accuracy == pytest.approx(34 / 40)
    assert row.iou_building == pytest.approx(5 / 10) and row.iou_grass == pytest.approx(29 / 35)
    assert row.fwmiou == pytest.approx(0.25 * 5 / 10 + 0.75 * 29 / 35)
    assert row.labelled_share == pytest.approx(39 / 40) and row.majority_accuracy == pytest.approx(0.75)
    assert row.pixels_building == 10 and row.pixels_grass == 30
    # the true edge (columns 1 | 2) and the pseudo one (0 | 1) lie 1 px apart: matched within 1 px both ways
    assert row.boundary_f1px == 1.0 and row.boundary_f3px == 1.0
    # within 1 px of the true edge (columns 0-3): 15 of 20 right (column 1's building called grass); none beyond 10 px
    assert row.accuracy_within_1px_of_edge == pytest.approx(15 / 20) and np.isnan(row.accuracy_beyond_10px)
    summary = scene_summary(
        "field",
        pd.DataFrame({"frame_id": ["a", "b"], "modality": "rgb", "altitude_m": 35}),
        manual,
        pd.DataFrame({"frame_id": ["a", "b"], "labelled_fraction": [1.0, 0.5]}),
        table,
    )
    assert summary[["frames", "manual_sources", "held_out"]].values.tolist() == [[2, 1, 1]]
    assert summary.pseudo_labelled_share[0] == 0.75 and summary.held_out_accuracy[0] == pytest.approx(34 / 40)
    # every real scene's table in one: a scene without held-out frames adds no row
    write_held_out("field", manual, manual_dir, rendered, taxonomy, tmp_path / "field")
    write_held_out("other", manual.assign(role="source"), manual_dir, rendered, taxonomy, tmp_path / "other")
    gathered = gather_held_out([tmp_path / "field", tmp_path / "other"])
    assert list(gathered.scene) == ["field", "field"] and gathered.accuracy.tolist() == table.accuracy.tolist()
    assert gather_held_out([tmp_path / "other"]).empty


def test_without_held_out_frames_the_table_is_empty_and_the_log_says_why(tmp_path, taxonomy, caplog):
    manual = pd.DataFrame({"frame_id": ["a"], "modality": "rgb", "altitude_m": 35, "role": ["source"]})
    with caplog.at_level("WARNING", logger="segfly.labels.labelling"):
        table = write_held_out("field", manual, tmp_path / "manual", tmp_path / "labels", taxonomy, tmp_path / "out")
    assert table.empty and list(pd.read_parquet(tmp_path / "out" / "held_out.parquet").columns)[:3] == [
        "scene",
        "modality",
        "altitude",
    ]
    assert "scene field: no labelled frame beyond the annotation list, so none is held out" in caplog.text

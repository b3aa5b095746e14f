"""Survey validation: every kind of bad input stops with the file and the problem named."""

import hashlib

import numpy as np
import pandas as pd
import pytest

from segfly.base.io import read_image, write_label
from segfly.inputs.manifest import scene_manifest
from segfly.inputs.survey import SurveyError, validate_survey


def first_rgb(survey):
    poses = pd.read_csv(survey / "poses.csv")
    return poses[poses.modality == "rgb"].iloc[0]


def assert_problem(survey, taxonomy, *fragments):
    with pytest.raises(SurveyError) as err:
        validate_survey(survey, taxonomy)
    message = str(err.value)
    for fragment in fragments:
        assert str(fragment) in message, message
    return err.value


def test_valid_survey_passes(tiny_survey, taxonomy):
    metadata, cameras, frames = validate_survey(tiny_survey, taxonomy)
    assert metadata["scene"] == "tiny" and set(cameras) == {"rgb", "thermal"}
    assert set(frames.modality) == {"rgb", "thermal"}
    assert frames.label.isna().all()
    rgb = frames[frames.modality == "rgb"]
    assert (rgb.width == 320).all() and (rgb.height == 240).all()


def test_missing_image(survey_copy, taxonomy):
    row = first_rgb(survey_copy)
    (survey_copy / row.image).unlink()
    assert_problem(survey_copy, taxonomy, survey_copy / row.image, "does not exist", row.frame_id)


def test_unreadable_image(survey_copy, taxonomy):
    row = first_rgb(survey_copy)
    (survey_copy / row.image).write_bytes(b"this is not a JPEG")
    assert_problem(survey_copy, taxonomy, survey_copy / row.image, "cannot read image")


def test_truncated_image_is_caught_when_decoding(survey_copy, taxonomy):
    row = first_rgb(survey_copy)
    path = survey_copy / row.image
    path.write_bytes(path.read_bytes()[:200])
    with pytest.raises(SurveyError, match="cannot read image"):
        validate_survey(survey_copy, taxonomy, decode_images=True)


def test_image_without_pose_row(survey_copy, taxonomy):
    row = first_rgb(survey_copy)
    extra = survey_copy / "images" / "rgb" / "40m" / "stray.jpg"
    extra.write_bytes((survey_copy / row.image).read_bytes())
    assert_problem(survey_copy, taxonomy, extra, "has no row in")


def test_pose_row_without_image(survey_copy, taxonomy):
    poses = pd.read_csv(survey_copy / "poses.csv")
    ghost = poses.iloc[[0]].assign(frame_id="ghost", image="images/rgb/40m/ghost.jpg")
    pd.concat([poses, ghost]).to_csv(survey_copy / "poses.csv", index=False)
    assert_problem(survey_copy, taxonomy, "ghost", "does not exist")


def test_pose_row_with_no_image_path(survey_copy, taxonomy):
    poses = pd.read_csv(survey_copy / "poses.csv")
    poses.loc[3, "image"] = None
    poses.to_csv(survey_copy / "poses.csv", index=False)
    assert_problem(survey_copy, taxonomy, "line 5", "no image path given")


def test_unknown_camera_and_bad_pose_values(survey_copy, taxonomy):
    poses = pd.read_csv(survey_copy / "poses.csv")
    poses.loc[0, "camera_id"] = "drone2"
    poses.loc[1, ["qw", "qx", "qy", "qz"]] = 0.0
    poses.loc[2, "modality"] = "lidar"
    poses.to_csv(survey_copy / "poses.csv", index=False)
    err = assert_problem(
        survey_copy,
        taxonomy,
        "line 2",
        "'drone2' is not in cameras.yaml",
        "line 3",
        "quaternion is zero",
        "line 4",
        "'lidar'",
    )
    assert len(err.problems) >= 3


def test_duplicated_frame_id(survey_copy, taxonomy):
    poses = pd.read_csv(survey_copy / "poses.csv")
    pd.concat([poses, poses.iloc[[0]]]).to_csv(survey_copy / "poses.csv", index=False)
    assert_problem(survey_copy, taxonomy, poses.frame_id[0], "more than once")


def test_missing_pose_columns(survey_copy, taxonomy):
    pd.read_csv(survey_copy / "poses.csv").drop(columns=["qw"]).to_csv(survey_copy / "poses.csv", index=False)
    assert_problem(survey_copy, taxonomy, "poses.csv", "missing columns ['qw']")


def test_image_size_differs_from_camera(survey_copy, taxonomy):
    text = (survey_copy / "cameras.yaml").read_text().replace("width: 320", "width: 321")
    (survey_copy / "cameras.yaml").write_text(text)
    assert_problem(survey_copy, taxonomy, "is 320x240 but camera rgb is 321x240")


def test_label_size_differs_from_image(survey_copy, taxonomy):
    row = first_rgb(survey_copy)
    path = survey_copy / "labels" / f"{row.frame_id}.png"
    write_label(path, np.ones((100, 100), np.uint8))
    assert_problem(survey_copy, taxonomy, path, "label is 100x100 but its image is 320x240")


def test_label_ids_outside_taxonomy(survey_copy, taxonomy):
    row = first_rgb(survey_copy)
    label = np.full((240, 320), 6, np.uint8)
    label[:10, :10], label[-1, -1] = 10, 99
    path = survey_copy / "labels" / f"{row.frame_id}.png"
    write_label(path, label)
    assert_problem(survey_copy, taxonomy, path, "class ids [10, 99] are not in the taxonomy")


def test_label_for_unknown_frame(survey_copy, taxonomy):
    path = survey_copy / "labels" / "nobody.png"
    write_label(path, np.zeros((240, 320), np.uint8))
    assert_problem(survey_copy, taxonomy, path, "not in poses.csv")


def test_missing_tables(survey_copy, taxonomy):
    (survey_copy / "cameras.yaml").unlink()
    assert_problem(survey_copy, taxonomy, survey_copy / "cameras.yaml", "required file is missing")


def test_manual_labels_enter_the_manifest_and_inputs_stay_untouched(survey_copy, taxonomy):
    row = first_rgb(survey_copy)
    label = np.full((240, 320), 1, np.uint8)
    write_label(survey_copy / "labels" / f"{row.frame_id}.png", label)
    before = {p: hashlib.sha256(p.read_bytes()).hexdigest() for p in survey_copy.rglob("*") if p.is_file()}
    frames = scene_manifest("tiny", survey_copy, taxonomy, split="val", season="spring", environment="urban")
    after = {p: hashlib.sha256(p.read_bytes()).hexdigest() for p in survey_copy.rglob("*") if p.is_file()}
    assert before == after
    manual = frames[frames.is_manual]
    assert list(manual.frame_id) == [row.frame_id]
    np.testing.assert_array_equal(read_image(manual.label_path.iloc[0], grayscale=True), label)
    assert (frames.split == "val").all() and (frames.season == "spring").all()


def test_stated_pose_accuracy_is_read_and_checked(tmp_path):
    from segfly.inputs.survey import SurveyError, pose_accuracy

    survey = tmp_path / "survey.yaml"
    survey.write_text("format: segfly-survey/1\n")
    assert pose_accuracy(tmp_path) is None
    survey.write_text("format: segfly-survey/1\npose_accuracy: {source: rtk, position_m: 0.02, attitude_deg: 0.1}\n")
    assert pose_accuracy(tmp_path) == {"source": "rtk", "position_m": 0.02, "attitude_deg": 0.1}
    survey.write_text("format: segfly-survey/1\npose_accuracy: {source: glonass, position_m: 2}\n")
    with pytest.raises(SurveyError, match=r"survey.yaml: pose_accuracy must be \{source: rtk \| gnss, position_m"):
        pose_accuracy(tmp_path)

"""Bad survey input through `segfly ingest`: each refused naming the file and the problem, exit status 1,
no traceback, no manifest written, and every input file unchanged (sha256 before == after)."""

import os

import numpy as np
import pandas as pd
import pytest
from conftest import REPO, folder_state
from PIL import Image
from support.surveys import edit_poses

from segfly.base.io import write_image, write_label
from segfly.cli import main
from segfly.inputs.labels_io import LabelFileError, read_label_file
from segfly.inputs.manifest import scene_manifest

TAXONOMY = str(REPO / "config" / "taxonomy.yaml")


def refused(survey, tmp_path, capsys, *fragments, decode=False):
    """Run `segfly ingest`; assert it fails cleanly with every fragment in its message; return the message."""
    out = tmp_path / "frames.parquet"
    before = folder_state(survey)
    capsys.readouterr()
    status = main(["--taxonomy", TAXONOMY, "ingest", str(survey), "-o", str(out)] + (["--decode"] if decode else []))
    message = capsys.readouterr().err
    assert status == 1, message
    assert "Traceback" not in message
    for fragment in fragments:
        assert str(fragment) in message, message
    assert not out.exists()
    assert folder_state(survey) == before
    return message


def first_rgb(survey):
    poses = pd.read_csv(survey / "poses.csv")
    return poses[poses.modality == "rgb"].iloc[0]


# --------------------------------------------------------------------------- images
@pytest.mark.parametrize("decode", [False, True])
def test_truncated_jpeg_is_refused(survey_copy, tmp_path, capsys, decode):
    path = survey_copy / first_rgb(survey_copy).image
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])  # libjpeg decodes this with a warning only
    refused(survey_copy, tmp_path, capsys, path, "JPEG is cut short (no end-of-image marker)", decode=decode)


def test_sound_survey_passes_when_decoding(tiny_survey, tmp_path):
    out = tmp_path / "frames.parquet"
    assert main(["--taxonomy", TAXONOMY, "ingest", str(tiny_survey), "--decode", "-o", str(out)]) == 0
    assert len(pd.read_parquet(out)) == len(pd.read_csv(tiny_survey / "poses.csv"))


def test_truncated_jpeg_with_its_end_marker_fails_to_decode(survey_copy, tmp_path, capsys):
    path = survey_copy / first_rgb(survey_copy).image
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2] + b"\xff\xd9")
    refused(survey_copy, tmp_path, capsys, path, "cannot read image", decode=True)


def test_truncated_png_is_refused(survey_copy, tmp_path, capsys):
    poses = pd.read_csv(survey_copy / "poses.csv")
    path = survey_copy / poses[poses.modality == "thermal"].image.iloc[0]
    path.write_bytes(path.read_bytes()[:-10])
    refused(survey_copy, tmp_path, capsys, path, "cannot read image")


@pytest.mark.parametrize(
    "image, problem",
    [
        ("../elsewhere/x.jpg", "leaves the survey folder"),
        ("images/rgb/../../../x.jpg", "leaves the survey folder"),
        ("/etc/passwd", "leaves the survey folder"),
        ("truth/labels/x.png", "is not under images/"),
    ],
)
def test_image_path_outside_the_survey_is_refused(survey_copy, tmp_path, capsys, image, problem):
    frame = edit_poses(survey_copy, image=(3, image)).frame_id[3]
    refused(survey_copy, tmp_path, capsys, f"poses.csv line 5 ({frame}): image path {image!r} {problem}")


def test_symlinked_image_inside_the_survey_is_followed(survey_copy, tmp_path):
    """ingest-dji links the drone's folder: a symlink under images/ may point outside the survey."""
    path = survey_copy / first_rgb(survey_copy).image
    outside = tmp_path / "dji" / path.name
    outside.parent.mkdir()
    path.rename(outside)
    os.symlink(outside, path)
    assert len(scene_manifest("s", survey_copy, _taxonomy(), "train")) == len(pd.read_csv(survey_copy / "poses.csv"))


# --------------------------------------------------------------------------- geometry
@pytest.mark.parametrize(
    "key, value, problem",
    [
        ("fx", "0.0", "fx 0.0 must be positive (focal length in pixels)"),
        ("fy", "-243.0", "fy -243.0 must be positive"),
        ("width", "0", "width 0 must be a positive whole number of pixels"),
        ("height", "240.5", "height 240.5 must be a positive whole number"),
        ("k1", ".nan", "k1 nan is not a finite number"),
        ("cx", "left", "cx 'left' is not a finite number"),
    ],
)
def test_impossible_intrinsics_are_refused(survey_copy, tmp_path, capsys, key, value, problem):
    path = survey_copy / "cameras.yaml"
    lines = path.read_text().splitlines()
    start = lines.index("rgb:")
    at = next(i for i in range(start, len(lines)) if lines[i].strip().startswith(f"{key}:"))
    lines[at] = f"  {key}: {value}"
    path.write_text("\n".join(lines) + "\n")
    refused(survey_copy, tmp_path, capsys, f"{path}: camera rgb: {problem}")


def test_non_unit_quaternion_is_refused(survey_copy, tmp_path, capsys):
    poses = pd.read_csv(survey_copy / "poses.csv")
    q = poses.loc[2, ["qw", "qx", "qy", "qz"]].to_numpy(float) * 2
    edit_poses(survey_copy, **{c: (2, str(float(v))) for c, v in zip(["qw", "qx", "qy", "qz"], q)})
    refused(
        survey_copy,
        tmp_path,
        capsys,
        f"line 4 ({poses.frame_id[2]}): quaternion",
        "has norm 2,",
        "check the values and the column order qw,qx,qy,qz",
    )


def test_nearly_unit_quaternion_is_stored_normalised(survey_copy, taxonomy):
    poses = pd.read_csv(survey_copy / "poses.csv")
    poses[["qw", "qx", "qy", "qz"]] *= 1.004  # within the tolerance (a CSV rounded to few decimals)
    poses.to_csv(survey_copy / "poses.csv", index=False)
    frames = scene_manifest("s", survey_copy, taxonomy, "train")
    np.testing.assert_allclose(np.linalg.norm(frames[["qw", "qx", "qy", "qz"]].to_numpy(), axis=1), 1.0, atol=1e-12)


@pytest.mark.parametrize(
    "value, problems",
    [
        ("nonsense", ["qx 'nonsense' is not a finite number"]),
        ("", ["qx is empty"]),
        ("inf", ["qx inf is not a finite number"]),
    ],
)
def test_one_bad_cell_names_its_row_and_column_only(survey_copy, tmp_path, capsys, value, problems):
    frame = edit_poses(survey_copy, qx=(4, value)).frame_id[4]
    message = refused(survey_copy, tmp_path, capsys, *[f"poses.csv line 6 ({frame}): {p}" for p in problems])
    assert "has 1 problem(s)" in message


def test_altitude_contradicting_its_folder_is_refused(survey_copy, tmp_path, capsys):
    row = first_rgb(survey_copy)
    edit_poses(survey_copy, altitude_m=(0, "60"))
    refused(survey_copy, tmp_path, capsys, f"line 2 ({row.frame_id}): altitude_m 60 contradicts its image folder 40m/")


def test_non_integer_altitude_is_refused_not_cut(survey_copy, tmp_path, capsys):
    row = first_rgb(survey_copy)
    edit_poses(survey_copy, altitude_m=(0, "40.7"))
    refused(
        survey_copy,
        tmp_path,
        capsys,
        f"line 2 ({row.frame_id}): altitude_m 40.7 must be a positive whole number of metres",
    )


def test_modality_contradicting_its_folder_is_refused(survey_copy, tmp_path, capsys):
    row = first_rgb(survey_copy)
    edit_poses(survey_copy, modality=(0, "thermal"))
    refused(
        survey_copy, tmp_path, capsys, f"({row.frame_id}): modality thermal contradicts its image folder images/rgb/"
    )


# --------------------------------------------------------------------------- tables
@pytest.mark.parametrize(
    "text, problem",
    [
        ("- rgb\n- thermal\n", "must map camera ids to calibrations"),
        ("3\n", "must map camera ids to calibrations"),
        ("rgb: 5\nthermal: 6\n", "camera rgb: must be a mapping of width, height, fx, fy, cx, cy"),
        ("", "file is empty"),
    ],
)
def test_cameras_yaml_of_the_wrong_shape_is_refused(survey_copy, tmp_path, capsys, text, problem):
    (survey_copy / "cameras.yaml").write_text(text)
    refused(survey_copy, tmp_path, capsys, f"{survey_copy / 'cameras.yaml'}: ", problem)


@pytest.mark.parametrize("name", ["survey.yaml", "cameras.yaml"])
def test_malformed_yaml_names_the_file_and_line(survey_copy, tmp_path, capsys, name):
    path = survey_copy / name
    path.write_text(path.read_text() + "broken: [unclosed\n")
    lines = len(path.read_text().splitlines())
    refused(survey_copy, tmp_path, capsys, f"{path}: not valid YAML at line {lines + 1}")


def test_empty_poses_csv_names_the_expected_columns(survey_copy, tmp_path, capsys):
    (survey_copy / "poses.csv").write_text("")
    refused(
        survey_copy,
        tmp_path,
        capsys,
        f"{survey_copy / 'poses.csv'}: file is empty; expected a header line with "
        "the columns frame_id,modality,altitude_m,image,camera_id,timestamp_s,qw,qx,qy,qz,tx,ty,tz",
    )


def test_ragged_poses_csv_names_the_line(survey_copy, tmp_path, capsys):
    path = survey_copy / "poses.csv"
    lines = path.read_text().splitlines()
    lines[3] += ",one,too,many"
    path.write_text("\n".join(lines) + "\n")
    refused(survey_copy, tmp_path, capsys, f"{path}: not a readable CSV table", "line 4")


def test_poses_csv_without_rows_is_refused(survey_copy, tmp_path, capsys):
    header = (survey_copy / "poses.csv").read_text().splitlines()[0]
    (survey_copy / "poses.csv").write_text(header + "\n")
    refused(survey_copy, tmp_path, capsys, f"{survey_copy / 'poses.csv'}: has a header but no frame rows")


# --------------------------------------------------------------------------- manual labels
def _taxonomy():
    from segfly.base.taxonomy import Taxonomy

    return Taxonomy.load(TAXONOMY)


def sample_ids(taxonomy, shape=(240, 320)):
    """A label map using every class of the taxonomy in bands."""
    ids = taxonomy.ids
    return ids[(np.arange(shape[1]) * len(ids) // shape[1])][None].repeat(shape[0], axis=0)


def palette_png(path, index, palette, transparency=None):
    image = Image.fromarray(index.astype(np.uint8), mode="P")
    image.putpalette(np.asarray(palette, np.uint8).ravel().tolist())
    image.save(path, transparency=transparency) if transparency is not None else image.save(path)


@pytest.mark.parametrize("encoding", ["rgb", "rgba", "indexed", "grey_indexed"])
def test_colour_label_reads_as_the_id_png(survey_copy, taxonomy, tmp_path, encoding):
    row = first_rgb(survey_copy)
    ids = sample_ids(taxonomy)
    id_png, given = tmp_path / "ids.png", survey_copy / "labels" / f"{row.frame_id}.png"
    write_label(id_png, ids)
    given.parent.mkdir(exist_ok=True)
    colours = taxonomy.colorize(ids)
    if encoding == "rgb":
        write_image(given, colours)
    elif encoding == "rgba":  # Label Studio-like: painted pixels opaque, the rest transparent (unlabeled)
        rgba = np.dstack([colours, np.full(ids.shape, 255, np.uint8)])
        rgba[ids == taxonomy.unlabeled_id] = (10, 20, 30, 0)
        Image.fromarray(rgba, "RGBA").save(given)
    elif encoding == "indexed":  # CVAT's SegmentationClass masks: a palette in another order
        order = taxonomy.ids[::-1]
        index = np.searchsorted(-order.astype(int), -ids.astype(int))
        palette_png(given, index, [taxonomy.color_lut[i] for i in order])
    else:  # an id PNG saved as indexed with the grey ramp
        palette_png(given, ids, [(i, i, i) for i in range(256)])
    assert Image.open(given).mode == {"rgb": "RGB", "rgba": "RGBA", "indexed": "P", "grey_indexed": "P"}[encoding]
    before = folder_state(survey_copy)
    np.testing.assert_array_equal(read_label_file(given, taxonomy, (320, 240)), read_label_file(id_png, taxonomy))
    frames = scene_manifest("s", survey_copy, taxonomy, "train")
    assert frames.set_index("frame_id").loc[row.frame_id, "is_manual"]
    assert folder_state(survey_copy) == before  # converted in memory, the user's file untouched


def test_colour_label_previews_as_its_ids(survey_copy, taxonomy, tmp_path):
    from segfly.base.io import read_image
    from segfly.inputs.preview import label_previews

    row = first_rgb(survey_copy)
    ids = sample_ids(taxonomy)
    (survey_copy / "labels").mkdir()
    write_image(survey_copy / "labels" / f"{row.frame_id}.png", taxonomy.colorize(ids))
    frames = scene_manifest("s", survey_copy, taxonomy, "train")
    assert label_previews(frames, taxonomy, tmp_path / "previews") == 1
    np.testing.assert_array_equal(
        read_image(tmp_path / "previews" / "labels" / f"{row.frame_id}.png"), taxonomy.colorize(ids)
    )


def test_unknown_colours_are_named_with_their_pixel_counts(survey_copy, tmp_path, capsys, taxonomy):
    row = first_rgb(survey_copy)
    colours = taxonomy.colorize(np.full((240, 320), 6, np.uint8))
    colours[:10, :10] = (1, 2, 3)  # 100 px
    colours[-1, :7] = (250, 251, 252)  # 7 px: an anti-aliased edge
    path = survey_copy / "labels" / f"{row.frame_id}.png"
    path.parent.mkdir()
    write_image(path, colours)
    refused(
        survey_copy,
        tmp_path,
        capsys,
        path,
        "2 colour(s) not in the taxonomy's palette",
        "(1, 2, 3) in 100 px, (250, 251, 252) in 7 px",
        "no anti-aliasing or blending",
    )


def test_unknown_palette_entries_are_named_with_their_pixel_counts(tmp_path, taxonomy):
    index = np.zeros((20, 30), np.uint8)
    index[:5] = 1
    path = tmp_path / "f.png"
    palette_png(path, index, [taxonomy.color_lut[6], (9, 9, 200), (0, 0, 0)])
    with pytest.raises(LabelFileError, match=r"f.png: 1 colour\(s\) not in .*\(9, 9, 200\) in 150 px"):
        read_label_file(path, taxonomy)


def test_ids_saved_as_a_grey_colour_image_get_a_hint(tmp_path, taxonomy):
    path = tmp_path / "f.png"
    write_image(path, np.full((20, 30, 3), 6, np.uint8))
    with pytest.raises(LabelFileError, match="look like class ids saved as a colour image"):
        read_label_file(path, taxonomy)


def test_label_of_the_wrong_size_names_both_sizes(survey_copy, tmp_path, capsys, taxonomy):
    row = first_rgb(survey_copy)
    path = survey_copy / "labels" / f"{row.frame_id}.png"
    path.parent.mkdir()
    write_image(path, taxonomy.colorize(np.full((100, 120), 6, np.uint8)))
    refused(survey_copy, tmp_path, capsys, path, "label is 120x100 but its image is 320x240")


def test_label_that_is_not_a_png_is_refused(survey_copy, tmp_path, capsys):
    row = first_rgb(survey_copy)
    path = survey_copy / "labels" / f"{row.frame_id}.jpg"
    path.parent.mkdir()
    path.write_bytes((survey_copy / row.image).read_bytes())
    refused(survey_copy, tmp_path, capsys, path, "labels must be PNG files")


def test_sixteen_bit_label_is_refused_by_name(survey_copy, tmp_path, capsys):
    row = first_rgb(survey_copy)
    path = survey_copy / "labels" / f"{row.frame_id}.png"
    path.parent.mkdir()
    Image.fromarray(np.full((240, 320), 6, np.uint16)).save(path)
    refused(survey_copy, tmp_path, capsys, path, "a label must be 8-bit class ids", "got 16-bit grey")

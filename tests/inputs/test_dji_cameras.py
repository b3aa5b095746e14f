"""DJI cameras from what their files say: the camera table's focal lengths, DJI's padded multi-picture R-JPEG,
its raw thermal frame, and the folders a user brings (an unknown model, two thermal cameras, a real M3T flight)."""

import math
import shutil
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from support.dji_shots import TABLE, plain_jpeg, table_shot
from support.real_data import M3T, needs_m3t

from segfly.base.camera import Camera
from segfly.base.jpeg import cut_short, pictures
from segfly.inputs.dji.cameras import FILM_DIAGONAL_MM, camera_from_metadata, focal, load_table
from segfly.inputs.dji.ingest import ingest_folder
from segfly.inputs.dji.metadata import ImageMetadata, read_metadata
from segfly.inputs.dji.rjpeg import raw_counts
from segfly.inputs.dji.write import r_jpeg, shot_jpeg
from segfly.inputs.survey import load_cameras, load_poses


def _meta(model, width, height, focal_mm=None, focal_35mm=None) -> ImageMetadata:
    return ImageMetadata(Path("x.JPG"), "DJI", model, width, height, 0, 0, 0, None, focal_mm, focal_35mm, {})


# ---- the focal in pixels, hand-computed


@pytest.mark.parametrize(
    "model, modality, size, focal_mm, focal_35mm, expected",
    [
        ("M3T", "thermal", (640, 512), 9.1, 40, 9.1 / 0.012),  # 12 um pixels
        ("FC300S", "rgb", (4000, 2250), 3.61, 20, 3.61 / 6.17 * 4000),  # a 16:9 crop keeps the width
        ("FC7303", "rgb", (4000, 2250), 4.49, 24, 4.49 / 6.17 * 4000),  # Mini 2 at 16:9
        ("FC6310", "rgb", (4864, 3648), 8.8, 24, 8.8 / 8.8 * 3648),  # a 4:3 crop of the 3:2 sensor keeps its height
        ("M3T", "rgb", (4000, 3000), 4.4, 24, 4.4 / 6.4 * 4000),  # the 48 MP sensor's 12 MP images: the whole sensor
        ("MAVIC2-ENTERPRISE-ADVANCED", "thermal", (640, 512), None, None, 9.0 / 0.012),  # no focal in EXIF: the lens
        ("XT2", "thermal", (336, 256), 13.0, None, 13.0 / 0.017),  # the 336 core, a 13 mm lens
    ],
)
def test_the_table_gives_the_focal_of_the_sensor_and_lens(model, modality, size, focal_mm, focal_35mm, expected):
    found = focal(_meta(model, *size, focal_mm, focal_35mm), modality, TABLE)
    assert found.px == pytest.approx(expected, rel=1e-9) and not found.refine
    assert found.source.startswith(f"camera table ({TABLE[model][modality]['name']}")


def test_an_unknown_model_takes_the_35_mm_equivalent_on_the_full_sensor_diagonal():
    # a 16:9 image of a 4:3 sensor: the 4000x3000 diagonal, 5000 px; the width alone gave 24 / 36 x 4000 = 2667
    found = focal(_meta("FC9999", 4000, 2250, focal_35mm=24), "rgb", TABLE)
    assert found.px == pytest.approx(24 / FILM_DIAGONAL_MM * 5000) and found.refine
    assert "model 'FC9999' is not in the camera table; SfM refines it" in found.source
    thermal = focal(_meta("NEWCAM", 640, 512, focal_35mm=40), "thermal", TABLE)  # the M3T's own EXIF
    assert thermal.px == pytest.approx(9.1 / 0.012, rel=0.002)  # 757.7 against the table's 758.3
    nothing = focal(_meta("NEWCAM", 640, 512), "thermal", TABLE)
    assert nothing.refine and "assumed 50 deg diagonal" in nothing.source
    assert nothing.px == pytest.approx(math.hypot(640, 512) / 2 / math.tan(math.radians(25)))


def test_the_table_extends_from_the_config():
    table = load_table({"FC9999": {"rgb": {"name": "my drone", "sensor_mm": [6.4, 4.8], "pixels": [4000, 3000]}}})
    found = focal(_meta("FC9999", 4000, 3000, focal_mm=4.5, focal_35mm=24), "rgb", table)
    assert found.px == pytest.approx(4.5 / 6.4 * 4000) and "my drone" in found.source
    assert table["M3T"] == TABLE["M3T"]


# ---- every camera of the table, written as it writes its EXIF and read back


def _cases():
    for model, cameras in TABLE.items():
        for modality, entry in cameras.items():
            if "pixels" in entry:
                w, h = entry["pixels"]
                sizes = [(w // 8, h // 8), (w // 8, round(w // 8 * 9 / 16))]  # its aspect, a 16:9 crop
            else:
                sizes = [(640, 512)]
            for size in sizes:
                yield model, modality, size


@pytest.mark.parametrize("model, modality, size", list(_cases()))
def test_every_camera_of_the_table_reads_back_within_a_percent_of_its_focal(tmp_path, model, modality, size):
    truth = Camera(*size, 0.7 * size[0], 0.7 * size[0], (size[0] - 1) / 2, (size[1] - 1) / 2, id="c")
    name = f"DJI_0001_{'T' if modality == 'thermal' else 'W'}.JPG"
    (tmp_path / name).write_bytes(shot_jpeg(plain_jpeg(*size), table_shot(model, modality, truth)))
    camera, found = camera_from_metadata(read_metadata(tmp_path / name), "c", modality, TABLE)
    assert camera.fx == pytest.approx(truth.fx, rel=0.01) and not found.refine, found.source


# ---- DJI's R-JPEG: padded, two pictures, raw counts in APP3


@needs_m3t
def test_the_real_m3t_files_are_whole_and_hold_their_raw_frame():
    images = sorted((M3T / "images").glob("*.JPG"))
    data = images[0].read_bytes()
    assert data[-2:] != b"\xff\xd9" and len(data) % 4096 == 0  # DJI's padding
    assert not any(cut_short(p) for p in images)
    assert [offset for offset, _ in pictures(data[:131072])] == [0, 847872]
    raw = raw_counts(images[0])
    visual = np.asarray(Image.open(images[0]).convert("L"), float)
    assert raw.shape == (512, 640) and np.corrcoef(visual.ravel(), raw.ravel())[0, 1] > 0.99  # WhiteHot


@needs_m3t
@pytest.mark.parametrize("keep", [1_103_320, 1_000_000, 847_000, 300_000])
def test_an_m3t_file_cut_anywhere_is_cut_short(tmp_path, keep):
    data = sorted((M3T / "images").glob("*.JPG"))[0].read_bytes()
    (tmp_path / "x.JPG").write_bytes(data[:keep])
    assert cut_short(tmp_path / "x.JPG")
    (tmp_path / "whole.JPG").write_bytes(data[:1_103_356])  # the second picture's end: only the padding gone
    assert not cut_short(tmp_path / "whole.JPG")


def test_a_padded_jpeg_without_an_index_is_walked_to_its_end(tmp_path):
    jpeg = plain_jpeg(64, 48)
    (tmp_path / "padded.jpg").write_bytes(jpeg + b"\x00" * 3000)
    (tmp_path / "cut.jpg").write_bytes(jpeg[: len(jpeg) - 40])
    assert not cut_short(tmp_path / "padded.jpg") and cut_short(tmp_path / "cut.jpg")


def test_a_written_r_jpeg_reads_as_dji_writes_them(tmp_path):
    camera = Camera(640, 512, 758.3, 758.3, 319.5, 255.5, id="t")
    visual = shot_jpeg(plain_jpeg(640, 512), table_shot("M3T", "thermal", camera))
    raw = np.random.default_rng(0).integers(19000, 21000, (512, 640)).astype(np.uint16)
    path = tmp_path / "DJI_0001_T.JPG"
    path.write_bytes(r_jpeg(visual, raw, plain_jpeg(320, 256)))
    data = path.read_bytes()
    assert len(data) % 4096 == 0 and data[-2:] != b"\xff\xd9" and not cut_short(path)
    np.testing.assert_array_equal(raw_counts(path), raw)
    with Image.open(path) as image:
        assert image.format == "MPO" and image.size == (640, 512) and image.n_frames == 2
    meta = read_metadata(path)
    assert (meta.model, meta.focal_mm) == ("M3T", pytest.approx(9.1, abs=0.005))
    path.write_bytes(data[: len(data) - 6000])
    assert cut_short(path)


# ---- folders as users bring them


def _write(folder: Path, name: str, model: str, modality: str, size, k: int, **changes):
    camera = Camera(*size, 0.9 * size[0], 0.9 * size[0], (size[0] - 1) / 2, (size[1] - 1) / 2, id="c")
    lens = model if model in TABLE else "M3T"  # an unknown model: the lens of a known one
    shot = table_shot(lens, modality, camera, written=model, latitude=50.8 + k * 2e-5, **changes)
    (folder / name).write_bytes(shot_jpeg(plain_jpeg(*size), shot))


def test_an_unknown_model_and_a_second_thermal_camera_go_through_named(tmp_path):
    folder = tmp_path / "dji"
    folder.mkdir()
    for k in range(3):
        _write(folder, f"DJI_{k:04d}_T.JPG", "M3T", "thermal", (640, 512), k)
    _write(folder, "DJI_0100_T.JPG", "ZH20T", "thermal", (640, 512), 9)  # another drone's thermal camera
    for k in range(2):
        _write(folder, f"DJI_{k:04d}_W.JPG", "FC9999", "rgb", (400, 300), k)  # a model the table lacks
    report = ingest_folder(folder, tmp_path / "survey", "s")
    assert list(report.file) == [str(folder / "DJI_0100_T.JPG")]
    assert report.problem[0].startswith("another thermal camera (ZH20T 640x512, 1 frames) than the folder's 3")
    cameras = load_cameras(tmp_path / "survey" / "cameras.yaml")
    assert sorted(cameras) == ["rgb_FC9999_400x300", "thermal_M3T_640x512"]
    assert cameras["thermal_M3T_640x512"].fx == pytest.approx(0.9 * 640, rel=0.002)
    written = (tmp_path / "survey" / "cameras.yaml").read_text()
    assert "refine_focal: true" in written and "not in the camera table" in written
    page = (tmp_path / "survey" / "ingest_report.md").read_text()
    assert "| rgb_FC9999_400x300 | 400 | 300 |" in page and "camera table (Mavic 3 Thermal infrared" in page
    assert len(load_poses(tmp_path / "survey" / "poses.csv")) == 5


def test_an_r_jpeg_without_its_raw_frame_is_a_thermal_photo_still(tmp_path):
    folder = tmp_path / "dji"
    folder.mkdir()
    for k in range(2):
        _write(folder, f"DJI_{k:04d}_T.JPG", "M3T", "thermal", (640, 512), k)  # no APP3 at all
    assert raw_counts(folder / "DJI_0000_T.JPG") is None
    report = ingest_folder(folder, tmp_path / "survey", "s")
    assert report.empty and len(load_poses(tmp_path / "survey" / "poses.csv")) == 2


@needs_m3t
def test_the_m3t_flight_ingests_whole_on_the_defaults(tmp_path):
    folder = shutil.copytree(M3T / "images", tmp_path / "m3t")
    report = ingest_folder(folder, tmp_path / "survey", "m3t")
    assert report.empty
    poses = load_poses(tmp_path / "survey" / "poses.csv")
    assert len(poses) == 32 and set(poses.modality) == {"thermal"}
    (camera,) = load_cameras(tmp_path / "survey" / "cameras.yaml").values()
    assert camera.fx == pytest.approx(9.1 / 0.012)


# ---- segfly check: the flight read before the build


def test_overlap_of_two_nadir_footprints_is_the_share_they_share():
    from segfly.base.camera import Pose
    from segfly.inputs.dji.check import overlap
    from segfly.inputs.dji.ingest import rotation_from_gimbal

    camera = Camera(640, 512, 640.0, 640.0, 319.5, 255.5, id="c")  # at 100 m: 100 x 80 m on the ground
    R = rotation_from_gimbal(0.0, -90.0, 0.0)  # nadir, image top to the north
    a = {"pose": Pose.from_center(R, np.array([0.0, 0.0, 100.0]))}
    b = {"pose": Pose.from_center(R, np.array([0.0, 20.0, 100.0]))}  # 20 m along the 80 m side
    c = {"pose": Pose.from_center(R, np.array([30.0, 20.0, 100.0]))}
    assert overlap(a, b, camera, 100.0) == pytest.approx(0.75)
    assert overlap(a, c, camera, 100.0) == pytest.approx(0.75 * 0.7)
    assert overlap(a, {"pose": Pose.from_center(R, np.array([200.0, 0.0, 100.0]))}, camera, 100.0) == 0.0


@needs_m3t
def test_segfly_check_reads_the_m3t_flight_and_writes_nothing_into_it(tmp_path, capsys, monkeypatch):
    from conftest import folder_state

    from segfly.cli import main

    folder = shutil.copytree(M3T / "images", tmp_path / "m3t")
    before = folder_state(folder)
    monkeypatch.chdir(tmp_path)
    assert main(["check", str(folder)]) == 0
    said = capsys.readouterr().out
    assert "Poses: RTK fixed." in said and "| thermal_M3T_640x512 | 32 | 758.300 | camera table" in said
    assert "| thermal | 75 | 32 | 3 | 0.80 | 0.73 |" in said  # two strips and the turn between them
    assert "Verdict: the defaults should do." in said
    assert (tmp_path / "m3t-flight-plan.png").stat().st_size > 10_000 and folder_state(folder) == before
    assert main(["check", str(folder), "--plot", str(folder / "plan.png")]) == 1  # never into the folder
    assert "lies inside the input" in capsys.readouterr().err and folder_state(folder) == before


def test_segfly_check_names_a_thin_flight(tmp_path, capsys):
    from segfly.cli import main

    folder = tmp_path / "dji"
    folder.mkdir()
    for k in range(4):  # one line north, frames 60 m apart; at 60 m the image's 640 px span 66.7 m: 10 % overlap
        camera = Camera(640, 512, 0.9 * 640, 0.9 * 640, 319.5, 255.5, id="c")
        shot = table_shot("M3T", "thermal", camera, latitude=50.8 + k * 60 / 111_320, gimbal_deg=(90.0, -90.0, 0.0))
        (folder / f"DJI_{k:04d}_T.JPG").write_bytes(shot_jpeg(plain_jpeg(640, 512), shot))
    assert main(["check", str(folder), "--plot", str(tmp_path / "plan.png")]) == 0
    said = capsys.readouterr().out
    assert "Verdict: the defaults may not do: thermal at 60 m flies 10 % forward overlap (< 60 %)" in said
    assert "is a single flight line" in said and "only 4 thermal frames" in said


def test_a_camera_given_without_a_sensor_is_named(tmp_path, capsys):
    from segfly.cli import main
    from segfly.inputs.dji.cameras import table_problems

    assert table_problems({"FC1": {"rgb": {"focal_mm": 4.5}}, "FC2": {"zoom": {}}}, "ingest.cameras") == [
        "ingest.cameras: FC1.rgb: needs sensor_mm: [width, height] and pixels: [width, height], or pixel_um",
        "ingest.cameras: FC2: give its rgb and/or thermal camera, got {'zoom': {}}",
    ]
    mine = tmp_path / "cameras.yaml"
    mine.write_text("FC1: {rgb: {focal_mm: -4}}\n")
    assert main(["ingest-dji", str(tmp_path), str(tmp_path / "out"), "--cameras", str(mine)]) == 1
    err = capsys.readouterr().err
    assert "cameras given: FC1.rgb: needs sensor_mm" in err and "focal_mm -4 is not a focal length" in err

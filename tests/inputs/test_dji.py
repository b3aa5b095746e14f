"""DJI ingest: metadata of real Brighton Beach images, poses from GPS and gimbal angles, bad files named."""

import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import folder_state
from PIL import Image
from support.real_data import BRIGHTON, needs_brighton

from segfly.base.geodesy import E2, A, EnuFrame
from segfly.inputs.dji.cameras import camera_from_metadata, load_table
from segfly.inputs.dji.ingest import altitude_levels, ingest_folder, rotation_from_gimbal
from segfly.inputs.dji.metadata import MetadataError, read_metadata
from segfly.inputs.survey import load_cameras, load_poses, pose_of, validate_survey


@pytest.fixture
def brighton_copy(tmp_path) -> Path:
    """Four real images in a temporary folder (the shared data stays read-only)."""
    folder = tmp_path / "dji"
    folder.mkdir()
    for name in sorted(p.name for p in (BRIGHTON / "images").glob("*.JPG"))[:4]:
        shutil.copy(BRIGHTON / "images" / name, folder / name)
    return folder


def test_enu_frame_matches_the_local_radii_of_curvature_and_round_trips():
    frame = EnuFrame(46.84, -91.99, 198.0)
    lat = np.radians(46.84)
    meridian = A * (1 - E2) / (1 - E2 * np.sin(lat) ** 2) ** 1.5  # M: metres per radian north
    normal = A / np.sqrt(1 - E2 * np.sin(lat) ** 2)  # N: east radius
    d = 1e-5  # degrees: about a metre (at height 198 m)
    north = frame.from_geodetic(46.84 + d, -91.99, 198.0)
    east = frame.from_geodetic(46.84, -91.99 + d, 198.0)
    assert north[1] == pytest.approx((meridian + 198.0) * np.radians(d), rel=1e-6) and abs(north[0]) < 1e-6
    assert east[0] == pytest.approx((normal + 198.0) * np.cos(lat) * np.radians(d), rel=1e-6)
    assert frame.from_geodetic(46.84, -91.99, 238.0)[2] == pytest.approx(40.0, abs=1e-6)
    points = np.array([[120.0, -80.0, 35.0], [-2000.0, 1500.0, -3.0]])
    lat2, lon2, h2 = frame.to_geodetic(points)
    assert np.allclose(frame.from_geodetic(lat2, lon2, h2), points, atol=1e-4)


def test_gimbal_angles_give_the_camera_axes():
    # Nadir, yaw 0: the camera looks down, image right is east, image top is north.
    R = rotation_from_gimbal(0.0, -90.0, 0.0)
    assert np.allclose(R[2], [0, 0, -1], atol=1e-12)  # optical axis in the world
    assert np.allclose(R[0], [1, 0, 0], atol=1e-12)  # image x
    assert np.allclose(R[1], [0, -1, 0], atol=1e-12)  # image y (down the image) points south
    # Yaw 90 (east), level: looking east, image right is south.
    R = rotation_from_gimbal(90.0, 0.0, 0.0)
    assert np.allclose(R[2], [1, 0, 0], atol=1e-12) and np.allclose(R[0], [0, -1, 0], atol=1e-12)
    # Pitch -60: the axis is 30 degrees below the horizon.
    axis = rotation_from_gimbal(0.0, -60.0, 0.0)[2]
    assert np.degrees(np.arcsin(-axis[2])) == pytest.approx(60.0)


def test_altitude_levels_cluster_relative_altitudes():
    levels = altitude_levels(np.array([29.8, 30.4, 50.2, 39.9, 40.1, 49.6, 30.0]), gap_m=5.0)
    assert list(levels) == [30, 30, 50, 40, 40, 50, 30]


@needs_brighton
def test_brighton_metadata_and_camera():
    meta = read_metadata(BRIGHTON / "images" / "DJI_0018.JPG")
    assert (meta.make, meta.model, meta.width, meta.height) == ("DJI", "FC300S", 4000, 2250)
    assert meta.latitude == pytest.approx(46 + 50 / 60 + 33.3855 / 3600)
    assert meta.longitude == pytest.approx(-(91 + 59 / 60 + 40.4156 / 3600))
    assert meta.xmp_float("RelativeAltitude") == pytest.approx(39.8)
    assert meta.xmp_float("GimbalPitchDegree") == pytest.approx(-89.9)
    camera, focal = camera_from_metadata(meta, "rgb", "rgb", load_table())
    # the table's 1/2.3" sensor (6.17 mm wide) under EXIF's 3.61 mm: 2340 px (the 35 mm equivalent on the width
    # gave 2222, 5 % short); a 16:9 crop of the 4:3 sensor keeps its width
    assert camera.fx == pytest.approx(3.61 / 6.17 * 4000) and camera.cx == pytest.approx(1999.5)
    assert focal.source.startswith("camera table (Phantom 3 Advanced/Professional: EXIF FocalLength 3.61 mm")
    assert not focal.refine


def test_dewarp_data_gives_the_calibrated_lens():
    from segfly.inputs.dji.metadata import ImageMetadata

    meta = ImageMetadata(
        Path("x_T.JPG"),
        "DJI",
        "M3T",
        640,
        512,
        0,
        0,
        0,
        None,
        None,
        None,
        {"DewarpData": "2022-06-08;720.5,719.8,2.1,-1.4,-0.24,0.14,0.001,0.0012,-0.04"},
    )
    camera, focal = camera_from_metadata(meta, "thermal", "thermal", load_table())
    assert focal.source.startswith("DJI DewarpData") and not focal.refine
    assert (camera.fx, camera.fy) == (720.5, 719.8)
    assert (camera.cx, camera.cy) == pytest.approx((319.5 + 2.1, 255.5 - 1.4))
    assert camera.dist == (-0.24, 0.14, 0.001, 0.0012, -0.04)


@needs_brighton
def test_ingest_writes_a_valid_survey_and_names_every_bad_file(brighton_copy, tmp_path, taxonomy):
    good = sorted(brighton_copy.glob("*.JPG"))
    # Missing GPS: re-saved without EXIF. Missing XMP: the XMP packet blanked out. Corrupt: cut short.
    # Non-DJI: the Make tag rewritten. Duplicate: the same file name in a subfolder.
    Image.open(good[0]).save(brighton_copy / "NOGPS.JPG", quality=80)
    data = good[1].read_bytes()
    start, end = data.find(b"<x:xmpmeta"), data.find(b"</x:xmpmeta>") + len(b"</x:xmpmeta>")
    (brighton_copy / "NOXMP.JPG").write_bytes(data[:start] + b" " * (end - start) + data[end:])
    (brighton_copy / "CUT.JPG").write_bytes(good[2].read_bytes()[: len(data) // 2])
    image = Image.open(good[3])
    exif = image.getexif()
    exif[0x010F] = "Canon"
    image.save(brighton_copy / "CANON.JPG", exif=exif, quality=80)
    (brighton_copy / "copy").mkdir()
    shutil.copy(good[0], brighton_copy / "copy" / good[0].name)
    (brighton_copy / "notes.txt").write_text("not an image")

    report = ingest_folder(brighton_copy, tmp_path / "survey", "brighton")
    problems = dict(zip(report.file.map(lambda f: Path(f).relative_to(brighton_copy).as_posix()), report.problem))
    assert set(problems) == {"NOGPS.JPG", "NOXMP.JPG", "CUT.JPG", "CANON.JPG", f"copy/{good[0].name}"}
    assert "no GPS" in problems["NOGPS.JPG"] and "no DJI XMP" in problems["NOXMP.JPG"]
    assert "cut short" in problems["CUT.JPG"] and "not a DJI camera" in problems["CANON.JPG"]
    assert "seen before" in problems[f"copy/{good[0].name}"]
    assert "NOGPS.JPG" in (tmp_path / "survey" / "ingest_report.md").read_text()

    _, _, frames = validate_survey(tmp_path / "survey", taxonomy)
    assert sorted(frames.frame_id) == [p.stem for p in good]
    assert set(frames.altitude_m) == {40}
    poses = load_poses(tmp_path / "survey" / "poses.csv")
    first = pose_of(poses.iloc[0])
    assert np.allclose(first.center, 0, atol=1e-6)  # the ENU origin is the first image
    assert first.R[2] @ [0, 0, -1] > 0.999  # nadir
    assert all(p.read_bytes() == q.read_bytes() for p, q in zip(good, sorted(brighton_copy.glob("DJI_*.JPG"))))


def test_thermal_frames_pair_with_their_rgb_twin(tmp_path):
    from segfly.inputs.dji import ingest

    rows = [
        dict(frame_id="A_W", modality="rgb", capture="A", timestamp_s=0.0, pair_id=""),
        dict(frame_id="A_T", modality="thermal", capture="A", timestamp_s=0.0, pair_id=""),
        dict(frame_id="B_W", modality="rgb", capture="B", timestamp_s=2.0, pair_id=""),
        dict(frame_id="C_T", modality="thermal", capture="C", timestamp_s=2.4, pair_id=""),
        dict(frame_id="D_T", modality="thermal", capture="D", timestamp_s=9.0, pair_id=""),
    ]
    ingest._pairs(rows, window_s=1.0)
    assert {r["frame_id"]: r["pair_id"] for r in rows} == {
        "A_W": "A_T",
        "A_T": "A_W",
        "B_W": "C_T",
        "C_T": "B_W",
        "D_T": "",
    }


def test_an_unreadable_file_is_named():
    with pytest.raises(MetadataError, match="not a readable image"):
        read_metadata(Path(__file__))


def test_empty_folder_says_so(tmp_path):
    with pytest.raises(MetadataError, match="no usable DJI image"):
        ingest_folder(tmp_path, tmp_path / "out", "empty")
    assert not (tmp_path / "out" / "poses.csv").exists()


@needs_brighton
def test_command_line_ingest(brighton_copy, tmp_path, capsys):
    from segfly.cli import main

    assert main(["ingest-dji", str(brighton_copy), str(tmp_path / "brighton")]) == 0
    assert "0 image(s) skipped" in capsys.readouterr().out
    assert len(load_poses(tmp_path / "brighton" / "poses.csv")) == 4
    assert main(["ingest-dji", str(tmp_path / "nothing"), str(tmp_path / "out")]) == 1


@needs_brighton
def test_a_second_camera_of_one_modality_is_skipped_by_name(brighton_copy, tmp_path, caplog):
    source = sorted(brighton_copy.glob("*.JPG"))[0]
    data = source.read_bytes()
    xmp = data[data.find(b"<x:xmpmeta") : data.find(b"</x:xmpmeta>") + len(b"</x:xmpmeta>")]
    image = Image.open(source)
    exif = image.getexif()
    exif[0x0110] = "FC6310"  # another drone's camera, flown into the same folder
    image.resize((2000, 1125)).save(brighton_copy / "OTHER_0001.JPG", exif=exif, xmp=xmp, quality=80)
    report = ingest_folder(brighton_copy, tmp_path / "survey", "mixed")
    assert sorted(load_cameras(tmp_path / "survey" / "cameras.yaml")) == ["rgb_FC300S_4000x2250"]
    assert list(report.file) == [str(brighton_copy / "OTHER_0001.JPG")]
    assert report.problem[0] == (
        "another rgb camera (FC6310 2000x1125, 1 frames) than the folder's 4 frames of FC300S_4000x2250: put its "
        "flight in a scene of its own"
    )
    assert "OTHER_0001.JPG: another rgb camera" in caplog.text


# The user's data is never written through (issue 19): each probe through the command line, checking the
# message (file and problem), the exit status, no traceback, and every input file's checksum before and after.


def _refused(capsys, argv: list[str], *message: str) -> str:
    from segfly.cli import main

    assert main(argv) == 1
    err = capsys.readouterr().err
    assert "Traceback" not in err and all(m in err for m in message), err
    return err


@needs_brighton
def test_ingest_in_place_is_refused_and_no_photo_changes(brighton_copy, tmp_path, capsys):
    flight = tmp_path / "flight"
    (flight / "images" / "rgb").mkdir(parents=True)
    brighton_copy.rename(flight / "images" / "rgb" / "40m")  # the photos already lie where the survey would
    photos = flight / "images" / "rgb" / "40m"
    before = folder_state(tmp_path)
    _refused(
        capsys,
        ["ingest-dji", str(photos), str(flight)],
        f"{flight}: the output folder contains the DJI folder {photos}",
        "would replace the photos",
    )
    _refused(
        capsys,
        ["ingest-dji", str(photos), str(photos), "--force"],
        f"{photos}: the output folder is the DJI folder",
        "also with --force",
    )
    assert folder_state(tmp_path) == before


@needs_brighton
def test_an_output_folder_holding_another_survey_is_refused_unless_forced(brighton_copy, tmp_path, capsys):
    from segfly.cli import main

    other = tmp_path / "other"
    (other / "images").mkdir(parents=True)
    for name in ("survey.yaml", "poses.csv", "cameras.yaml"):
        (other / name).write_text(f"{name} of a survey made by hand\n")
    (other / "images" / "IMG_1.JPG").write_bytes(b"a photo of that survey")
    notes = tmp_path / "notes"
    notes.mkdir()
    (notes / "todo.txt").write_text("not a survey")
    before = folder_state(tmp_path)
    _refused(
        capsys,
        ["ingest-dji", str(brighton_copy), str(other)],
        f"{other}: already holds a survey not written by segfly ingest-dji (cameras.yaml, images, poses.csv",
        "refusing to replace it",
        "--force",
    )
    _refused(
        capsys,
        ["ingest-dji", str(brighton_copy), str(notes)],
        f"{notes}: already holds files not written by segfly ingest-dji (todo.txt)",
    )
    assert folder_state(tmp_path) == before

    assert main(["ingest-dji", str(brighton_copy), str(other), "--force"]) == 0
    assert "replacing it (--force)" in capsys.readouterr().err
    assert sorted(p.name for p in other.iterdir()) == [
        "cameras.yaml",
        "images",
        "ingest_report.md",
        "ingest_report.parquet",
        "poses.csv",
        "survey.yaml",
    ]
    assert len(load_poses(other / "poses.csv")) == 4 and not (other / "images" / "IMG_1.JPG").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dji", "notes", "other"]  # no temporary left
    assert folder_state(brighton_copy) == {k[4:]: v for k, v in before.items() if k.startswith("dji/")}


@needs_brighton
def test_a_rerun_replaces_its_own_output_even_inside_the_dji_folder(brighton_copy, tmp_path, capsys):
    from segfly.cli import main

    before = folder_state(brighton_copy)
    out = brighton_copy / "survey"  # inside the DJI folder: the scan must not pick up its own links
    for _ in range(2):
        assert main(["ingest-dji", str(brighton_copy), str(out)]) == 0
        assert "0 image(s) skipped" in capsys.readouterr().out
    assert len(load_poses(out / "poses.csv")) == 4 and pd.read_parquet(out / "ingest_report.parquet").empty
    assert {k: v for k, v in folder_state(brighton_copy).items() if not k.startswith("survey")} == before
    (out / "labels").mkdir()
    (out / "labels" / "DJI_0018.png").write_bytes(b"a manual label")
    _refused(
        capsys,
        ["ingest-dji", str(brighton_copy), str(out)],
        f"{out}: holds files the ingest did not write (labels), which replacing the survey would delete",
    )
    assert (out / "labels" / "DJI_0018.png").read_bytes() == b"a manual label"
    _refused(
        capsys,
        ["ingest-dji", str(tmp_path), str(out)],  # the same folder, from another DJI folder
        f"{out}: already holds the survey ingested from another folder ({brighton_copy.resolve()})",
    )


@needs_brighton
def test_an_interrupted_ingest_leaves_the_old_survey_intact(brighton_copy, tmp_path, monkeypatch, capsys):
    import errno

    from segfly.cli import main
    from segfly.inputs.dji import ingest

    out = tmp_path / "survey"
    assert main(["ingest-dji", str(brighton_copy), str(out)]) == 0
    before = folder_state(tmp_path)

    def disk_full(*args):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(ingest, "write_cameras", disk_full)
    _refused(capsys, ["ingest-dji", str(brighton_copy), str(out)], "No space left on device")
    assert folder_state(tmp_path) == before  # the old survey whole, no half-built folder beside it


def test_a_missing_dji_folder_says_it_is_missing(tmp_path, capsys):
    _refused(
        capsys,
        ["ingest-dji", str(tmp_path / "nothing"), str(tmp_path / "out")],
        f"{tmp_path / 'nothing'}: no such folder: the folder of DJI images is missing",
    )
    (tmp_path / "a.JPG").write_bytes(b"")
    _refused(
        capsys, ["ingest-dji", str(tmp_path / "a.JPG"), str(tmp_path / "out")], f"{tmp_path / 'a.JPG'}: not a folder"
    )
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.JPG"]


def test_pose_accuracy_comes_from_the_rtk_flags_in_the_xmp():
    """RTK only when every image has a fixed solution (RtkFlag 50), within its largest RtkStd*; Brighton's
    Phantom 3 writes no RTK fields: consumer GNSS."""
    from segfly.inputs.dji.metadata import ImageMetadata, pose_accuracy

    def meta(**xmp):
        return ImageMetadata(
            Path("x.jpg"), "DJI", "M3E", 10, 10, 0.0, 0.0, 0.0, None, None, None, {k: str(v) for k, v in xmp.items()}
        )

    fixed = [meta(RtkFlag=50, RtkStdLon=0.011, RtkStdLat=0.012, RtkStdHgt=0.019), meta(RtkFlag=50, RtkStdLon=0.01)]
    assert pose_accuracy(fixed) == {"source": "rtk", "position_m": 0.019, "attitude_deg": 0.3}
    assert pose_accuracy(fixed + [meta(RtkFlag=34, RtkStdLon=0.4)])["source"] == "gnss"  # one float solution
    assert pose_accuracy([read_metadata(p) for p in sorted((BRIGHTON / "images").glob("*.JPG"))[:3]]) == {
        "source": "gnss",
        "position_m": 3.0,
        "attitude_deg": 2.0,
    }

"""A synthetic survey written as a DJI Mavic 3 Thermal folder reads back through the DJI reader and ingest."""

import numpy as np
import pandas as pd
import pytest

from segfly.base.camera import rotation_angle_deg
from segfly.base.geodesy import EnuFrame
from segfly.base.io import read_image, read_thermal
from segfly.inputs.dji.cameras import camera_from_metadata, load_table
from segfly.inputs.dji.ingest import ingest_folder, rotation_from_gimbal
from segfly.inputs.dji.metadata import pose_accuracy, read_metadata
from segfly.inputs.dji.write import gimbal_from_rotation, with_metadata
from segfly.inputs.survey import load_cameras, load_metadata, load_poses, pose_of
from segfly.synth import truth
from segfly.synth.dji_folder import write_dji_folder

SECOND_DEG = 1 / 3600


@pytest.fixture(scope="module")
def dji_folder(tiny_survey, tmp_path_factory):
    root = tmp_path_factory.mktemp("dji")
    write_dji_folder(tiny_survey, root / "tiny", root / "tiny_truth")
    return root


# (40, -90.5, 0): a camera tilted just past nadir keeps roll 0 and pitch below -90, not yaw + 180 and roll 180
@pytest.mark.parametrize(
    "angles",
    [(30.0, -90.0 + 0.4, 0.2), (-170.0, -89.6, -0.3), (95.0, -80.0, 1.5), (0.0, -45.0, -20.0), (40.0, -90.5, 0.0)],
)
def test_gimbal_angles_invert_the_ingest_rotation(angles):
    R = rotation_from_gimbal(*angles)
    yaw, pitch, roll = gimbal_from_rotation(R)
    assert (
        rotation_angle_deg(rotation_from_gimbal(yaw, pitch, roll) @ R.T) < 1e-5
    )  # arccos of the trace: ~1e-6 degree precision
    assert abs(roll) <= 90 and (yaw, pitch, roll) == pytest.approx(angles, abs=1e-9)


def test_written_pairs_read_back_with_their_gps_and_gimbal(tiny_survey, dji_folder):
    meta = load_metadata(tiny_survey)
    origin = meta["world_frame"]["origin_wgs84"]
    frame = EnuFrame(origin["lat"], origin["lon"], origin["height_m"])
    recorded = load_poses(tiny_survey / "poses.csv").set_index("frame_id")
    names = pd.read_csv(dji_folder / "tiny_truth" / "frames.csv").set_index("frame_id")
    cameras = load_cameras(tiny_survey / "cameras.yaml")
    images = sorted((dji_folder / "tiny").rglob("*.JPG"))
    assert len(images) == len(recorded) and {p.stem[-2:] for p in images} == {"_W", "_T"}
    for frame_id, row in recorded.iterrows():
        path = dji_folder / "tiny" / names.loc[frame_id, "folder"] / f"{names.loc[frame_id, 'dji_id']}.JPG"
        m = read_metadata(path)
        pose = pose_of(row)
        lat, lon, h = frame.to_geodetic(pose.center)
        assert (m.make, m.model) == ("DJI", "M3T")
        assert abs(m.latitude - lat) <= 0.5e-4 * SECOND_DEG and abs(m.longitude - lon) <= 0.5e-4 * SECOND_DEG
        assert abs(m.altitude_m - h) <= 0.0005 and abs(m.xmp_float("AbsoluteAltitude") - h) <= 0.0005
        gimbal = [m.xmp_float(f"Gimbal{k}Degree") for k in ("Yaw", "Pitch", "Roll")]
        assert gimbal == pytest.approx(gimbal_from_rotation(pose.R), abs=0.005)
        assert m.xmp["RtkFlag"] == "0" and m.xmp_float("FlightYawDegree") == gimbal[0]
        camera, focal = camera_from_metadata(m, row.camera_id, row.modality, load_table())
        assert camera == cameras[row.camera_id] and focal.source.startswith("DJI DewarpData")  # the lens exactly
        expected = truth.read_label(tiny_survey, frame_id)
        assert np.array_equal(read_image(dji_folder / "tiny_truth" / "labels" / f"{path.stem}.png", True), expected)
        if row.modality == "rgb":  # the survey's JPEG bytes: pixels not encoded again
            assert np.array_equal(read_image(path), read_image(tiny_survey / row.image))
        else:  # 8-bit thermal as a JPEG visual
            thermal = read_thermal(path).astype(int)
            assert (
                read_image(path).shape[2] == 3
                and np.abs(thermal - read_image(tiny_survey / row.image, True)).mean() < 2
            )
        relative = m.xmp_float("RelativeAltitude")
        assert relative == pytest.approx(row.altitude_m, abs=0.01)  # the barometer's height above take-off
    assert pose_accuracy([read_metadata(p) for p in images[:4]])["source"] == "gnss"  # no RTK


def test_the_folder_ingests_as_the_survey_it_was_written_from(tiny_survey, dji_folder, tmp_path):
    ingest_folder(dji_folder / "tiny", tmp_path / "survey", "tiny")
    ingested = load_poses(tmp_path / "survey" / "poses.csv").set_index("frame_id")
    names = pd.read_csv(dji_folder / "tiny_truth" / "frames.csv").set_index("dji_id")
    origin = load_metadata(tiny_survey)["world_frame"]["origin_wgs84"]
    generator = EnuFrame(origin["lat"], origin["lon"], origin["height_m"])
    wf = load_metadata(tmp_path / "survey")["world_frame"]
    ingest = EnuFrame(wf["origin_latitude_deg"], wf["origin_longitude_deg"], wf["origin_height_m"])
    recorded = load_poses(tiny_survey / "poses.csv").set_index("frame_id")
    assert len(ingested) == len(recorded)
    for dji_id, row in ingested.iterrows():
        source = recorded.loc[names.loc[dji_id, "frame_id"]]
        assert row.modality == source.modality and row.altitude_m == source.altitude_m
        assert names.loc[row.pair_id, "frame_id"] == source.pair_id  # W/T twins paired by name
        centre = generator.from_geodetic(*ingest.to_geodetic(pose_of(row).center))
        assert np.abs(centre - pose_of(source).center).max() < 0.005
        # ENU frames 40 m apart turn by ~1e-5 degree; the gimbal's two decimals by up to ~0.01
        assert rotation_angle_deg(pose_of(row).R @ pose_of(source).R.T) < 0.02


def test_metadata_replaces_the_jpeg_app_segments_only():
    jpeg = b"\xff\xd8" + b"\xff\xe0\x00\x04ab" + b"\xff\xe1\x00\x05xyz" + b"\xff\xdbREST\xff\xd9"
    out = with_metadata(jpeg, b"Exif\x00\x00TIFF", b"<x:xmpmeta/>")
    assert out.startswith(b"\xff\xd8\xff\xe1\x00\x0cExif\x00\x00TIFF\xff\xe1")
    assert out.endswith(b"\xff\xdbREST\xff\xd9") and b"ab" not in out and b"xyz" not in out
    with pytest.raises(ValueError, match="not a JPEG"):
        with_metadata(b"\x89PNG", b"", b"")

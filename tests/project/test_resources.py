"""The jobs' memory models (segfly.project.resources) against hand-computed cases, and a project's layout
(segfly.project.plan) from a synthetic scene's settings and from a real scene's manifest."""

import pandas as pd
import pytest

from segfly.project.plan import manifest_layout, synthetic_layout
from segfly.project.resources import manifest_columns, modality_frames, mvs_mem_mb, render_mem_mb, synth_mem_mb
from segfly.recon.mvs_settings import MvsSettings, mvs_memory_mb


@pytest.fixture
def manifest(tmp_path):
    frames = pd.DataFrame(
        {
            "modality": ["rgb", "rgb", "thermal"],
            "width": [100, 200, 640],
            "height": [50, 100, 512],
            "altitude_m": [60.0, 35.2, 60.0],
            "camera_id": ["rgb", "rgb", "thermal"],
        }
    )
    path = tmp_path / "frames.parquet"
    frames.to_parquet(path)
    return path


def test_a_manifest_still_to_be_built_reads_as_no_frames(tmp_path):
    empty = manifest_columns(str(tmp_path / "frames.parquet"), ["modality", "width"])
    assert list(empty.columns) == ["modality", "width"] and len(empty) == 0
    assert empty.width.dtype == "int64" and empty.modality.dtype == object
    assert modality_frames(str(tmp_path / "frames.parquet"), "rgb") == 0


def test_modality_frames_counts_one_modality(manifest):
    assert modality_frames(str(manifest), "rgb") == 2
    assert modality_frames(str(manifest), "thermal") == 1


def test_synth_memory_follows_the_larger_camera_and_the_threads():
    # 1500 + threads * (1000 + 150 B x pixels / 1e6): the default RGB camera is 1000 x 750
    assert synth_mem_mb({"thermal": False}, 2) == 1500 + 2 * (1000 + 150 * 0.75)
    assert synth_mem_mb({"thermal": True, "thermal_camera": {"width": 2000, "height": 1000}}, 1) == 1500 + 1300
    assert synth_mem_mb({"thermal": False, "rgb_camera": {"width": 4000, "height": 3000}}, 1) == 4300


def test_render_memory_counts_the_largest_frame_per_worker_and_three_clouds(manifest, tmp_path):
    cloud = tmp_path / "points.ply"
    cloud.write_bytes(b"\0" * 2_000_000)
    # rgb: 1000 + 60 B x 2 workers x 20,000 px / 1e6 + 3 x 2 MB = 1008.4
    assert render_mem_mb(str(manifest), "rgb", str(cloud), threads=2) == 1008
    # thermal, the cloud still to be made: 1000 + 60 x 327,680 / 1e6 = 1019.7
    assert render_mem_mb(str(manifest), "thermal", str(tmp_path / "missing.ply")) == 1019
    assert render_mem_mb(str(tmp_path / "none.parquet"), "rgb", str(cloud)) == 1006


def test_mvs_memory_is_the_larger_of_the_settings_and_their_retry(manifest, tmp_path):
    frames = pd.read_parquet(manifest)
    rgb = frames[frames.modality == "rgb"]
    half = MvsSettings(scale=0.5)
    cameras = str(tmp_path / "cameras.yaml")  # not made yet: the footprint from the samples alone
    assert mvs_mem_mb(str(manifest), cameras, "rgb", half, False, 2) == mvs_memory_mb(rgb, None, half, 2)
    full = MvsSettings(scale=1.0)  # the retry of a half-size stereo is the full-size one, which asks more
    healed = mvs_mem_mb(str(manifest), cameras, "rgb", half, True, 2)
    assert healed == mvs_memory_mb(rgb, None, full, 2) > mvs_memory_mb(rgb, None, half, 2)


def test_a_synthetic_scene_is_laid_out_from_its_settings():
    assert synthetic_layout({"thermal": True}) == (["rgb", "thermal"], [30, 40, 50])
    assert synthetic_layout({"thermal": False, "altitudes_m": [80.0, 35]}) == (["rgb"], [80, 35])


def test_a_real_scene_is_laid_out_from_its_manifest(manifest):
    frames = pd.read_parquet(manifest)
    assert manifest_layout(frames) == (["rgb", "thermal"], [35, 60])
    assert manifest_layout(frames[frames.modality == "thermal"]) == (["thermal"], [60])


def test_a_synthetic_scenes_planned_frames_are_those_its_survey_gets(tiny_survey, taxonomy):
    """The flight plan read before anything is generated gives the generated survey's frames, per modality and
    altitude, at its cameras' sizes."""
    from conftest import tiny_config

    from segfly.inputs.manifest import scene_manifest
    from segfly.project.resources import PLAN_COLUMNS, PlannedScene

    settings = dict(vars(tiny_config()))
    planned = PlannedScene.synthetic(settings)
    built = scene_manifest("tiny", tiny_survey, taxonomy, "test")
    count = lambda frames: frames.groupby(["modality", "altitude_m", "width", "height"]).size().to_dict()  # noqa: E731
    assert list(planned.frames.columns) == PLAN_COLUMNS and count(planned.frames) == count(built)
    assert set(planned.cameras) == {"rgb", "thermal"} and planned.cameras["rgb"].fx == settings["rgb_camera"]["fx"]


def test_before_its_manifest_a_synthetic_scene_is_sized_as_after(tiny_survey, taxonomy, tmp_path):
    """SfM's frames and MVS's memory planned from the flight plan equal those from the built manifest and cameras."""
    from conftest import tiny_config

    from segfly.inputs.manifest import scene_manifest
    from segfly.project.resources import PlannedScene

    planned = PlannedScene.synthetic(vars(tiny_config()))
    missing, built = str(tmp_path / "none.parquet"), tmp_path / "frames.parquet"
    scene_manifest("tiny", tiny_survey, taxonomy, "test").to_parquet(built)
    cameras = str(tiny_survey / "cameras.yaml")
    assert modality_frames(missing, "thermal", planned) == modality_frames(str(built), "thermal") > 0
    settings = MvsSettings(scale=0.5)
    before = mvs_mem_mb(missing, str(tmp_path / "no_cameras.yaml"), "rgb", settings, False, 2, planned)
    assert before == mvs_mem_mb(str(built), cameras, "rgb", settings, False, 2)
    assert before > mvs_mem_mb(missing, str(tmp_path / "no_cameras.yaml"), "rgb", settings, False, 2)  # unplanned

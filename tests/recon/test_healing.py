"""Gates that heal what they can (segfly.recon.healing): which setting a missed gate changes, the retry itself on a
lens whose EXIF focal is 8 % off, and the gate's message naming what was tried."""

import shutil

import numpy as np
import pandas as pd
import pytest
import yaml

from segfly.recon.gates import GateError, GateSettings, write_gate
from segfly.recon.healing import better, dense_remedy, sparse_remedy
from segfly.recon.mvs_settings import MvsSettings
from segfly.recon.sfm import SfmSettings

GOOD = {"mean_reprojection_error_px": 0.4, "triangulated_share": 0.4, "registered_share": 1.0, "pose_residual_m": 0.1}


def test_a_missed_sparse_gate_frees_the_focal_and_unregistered_frames_ask_for_more_features():
    gates = GateSettings()
    assert sparse_remedy(SfmSettings(refine_focal=False), GOOD, gates, 3000) is None  # nothing missed
    freed, said = sparse_remedy(
        SfmSettings(refine_focal=False), {**GOOD, "mean_reprojection_error_px": 1.1}, gates, 3000
    )
    assert freed.refine_focal and said == "the focal freed"
    assert sparse_remedy(SfmSettings(refine_focal=True), {**GOOD, "pose_residual_m": 9.0}, gates, 3000) is None
    more, said = sparse_remedy(SfmSettings(refine_focal=True), {**GOOD, "registered_share": 0.5}, gates, 3000)
    assert (more.max_features, more.peak_threshold) == (6000, SfmSettings().peak_threshold / 2)
    assert said == f"6000 features at SIFT threshold {SfmSettings().peak_threshold / 2:g}"


def test_a_thin_cloud_takes_full_size_stereo_then_more_partners():
    full, said = dense_remedy(MvsSettings(scale=0.5))
    assert full.scale == 1.0 and said == "the stereo at full size (scale 1, was 0.5)"
    more, said = dense_remedy(MvsSettings(scale=1.0, stereo_neighbours=2, min_views=2))
    assert (more.stereo_neighbours, more.min_views, more.scale) == (4, 1, 1.0)
    assert said == "4 stereo partners a frame and 1 views a voxel"


def test_the_better_attempt_misses_fewer_gates_then_fits_better():
    gates = GateSettings()
    poor = {**GOOD, "mean_reprojection_error_px": 1.3}
    assert better(poor, GOOD, gates) is GOOD and better(GOOD, poor, gates) is GOOD
    finer = {**GOOD, "mean_reprojection_error_px": 0.3}
    assert better(GOOD, finer, gates) is finer and better(GOOD, dict(GOOD), gates) is GOOD  # a tie keeps the first


def test_a_gate_that_still_fails_names_what_was_tried(tmp_path):
    summary = tmp_path / "summary.yaml"
    attempts = ["as configured", "the focal freed"]
    poor = {**GOOD, "mean_reprojection_error_px": 1.4, "modality": "rgb", "start": "recorded", "reason": "r"}
    summary.write_text(yaml.safe_dump({**poor, "attempts": attempts}))
    xy = np.random.default_rng(0).uniform(0, 40, (4000, 2))
    centres = pd.DataFrame(
        [
            {"qw": 1.0, "qx": 0.0, "qy": 0.0, "qz": 0.0, "tx": -x, "ty": -y, "tz": -40.0}
            for x in (5, 35)
            for y in (5, 35)
        ]
    )
    with pytest.raises(GateError) as failed:
        write_gate(
            summary, np.c_[xy, np.zeros(4000)], centres, tmp_path / "gate.yaml", GateSettings(), dense_tried=["x"]
        )
    assert "SfM ran again with the focal freed (sparse/report.md has both)" in str(failed.value)
    assert "MVS ran again with x (dense/report.md)" in str(failed.value) and not (tmp_path / "gate.yaml").exists()


@pytest.mark.slow
def test_a_lens_8_percent_off_its_exif_is_found_by_the_retry_and_a_thin_cloud_redone(tiny_survey, tmp_path, taxonomy):
    from segfly.inputs.manifest import scene_manifest
    from segfly.inputs.survey import load_cameras, pose_accuracy
    from segfly.recon.dense import write_dense
    from segfly.recon.sfm import write_sparse

    survey = shutil.copytree(tiny_survey, tmp_path / "survey")
    cameras = yaml.safe_load((survey / "cameras.yaml").read_text())
    truth = cameras["rgb"]["fx"]
    cameras["rgb"].update(fx=truth * 1.08, fy=cameras["rgb"]["fy"] * 1.08)  # an EXIF focal 8 % long
    (survey / "cameras.yaml").write_text(yaml.safe_dump(cameras))
    frames = scene_manifest("tiny", survey, taxonomy, "train")
    strict = GateSettings(max_reprojection_error_px=0.25)  # the distortion takes up most of a wrong focal
    write_sparse(
        frames,
        load_cameras(survey / "cameras.yaml"),
        "rgb",
        tmp_path / "sparse",
        tmp_path / "work",
        SfmSettings(),
        accuracy=pose_accuracy(survey, "rgb"),
        gates=strict,
    )
    summary = yaml.safe_load((tmp_path / "sparse" / "summary.yaml").read_text())
    assert summary["attempts"] == ["as configured", "the focal freed"]
    assert "| the focal freed | 28 |" in (tmp_path / "sparse" / "report.md").read_text()
    refined = load_cameras(tmp_path / "sparse" / "cameras.yaml")["rgb"]
    assert refined.fx == pytest.approx(truth, rel=0.01)  # the freed focal found the lens: the kept attempt

    everywhere = GateSettings(min_cloud_coverage=1.01)  # a coverage no cloud reaches: the retry runs, and stands
    last = write_dense(
        frames,
        tmp_path / "sparse",
        "rgb",
        tmp_path / "dense",
        tmp_path / "dwork",
        "cpu",
        MvsSettings(scale=0.5, min_views=2),
        gates=everywhere,
    )
    report = pd.read_parquet(tmp_path / "dense" / "report.parquet")
    assert list(report.attempt) == ["as configured", "the stereo at full size (scale 1, was 0.5)"]
    assert last["attempt"] == report.attempt.iloc[-1] and report.points.iloc[1] > report.points.iloc[0]

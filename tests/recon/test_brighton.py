"""A real survey end to end: 18 DJI images of Brighton Beach through ingest, SfM and dense MVS, compared
with OpenDroneMap's cloud of the same flight (images copied to a temporary folder; images at half size
for the dense stage)."""

import shutil

import numpy as np
import pandas as pd
import pytest
from support.real_data import BRIGHTON, needs_brighton

from segfly.inputs.dji.ingest import ingest_folder
from segfly.inputs.manifest import scene_manifest
from segfly.inputs.survey import load_cameras, pose_accuracy
from segfly.recon import dense, mvs_cpu
from segfly.recon.compare import camera_residuals, compare_clouds
from segfly.recon.gates import GateSettings, write_gate
from segfly.recon.imports import read_cloud
from segfly.recon.sfm import SfmSettings, write_sparse

# What config/brighton.yaml sets: the start (incremental) and the priors (3 m) follow the XMP, which has no RTK.
BRIGHTON_SFM = SfmSettings(neighbours=8, min_footprint_overlap=0.2)
BRIGHTON_MVS = mvs_cpu.MvsSettings(scale=0.5, stereo_neighbours=4, block_size=7, consistency_neighbours=8)


@pytest.mark.slow
@needs_brighton
def test_brighton_beach_reconstructs_like_opendronemap(tmp_path, taxonomy):
    images = tmp_path / "dji"
    shutil.copytree(BRIGHTON / "images", images)
    ingest_folder(images, tmp_path / "survey", "brighton")
    frames = scene_manifest("brighton", tmp_path / "survey", taxonomy, "test")
    out = tmp_path / "results"
    report = write_sparse(
        frames,
        load_cameras(tmp_path / "survey" / "cameras.yaml"),
        "rgb",
        out / "sparse",
        out / "work" / "sfm",
        BRIGHTON_SFM,
        threads=2,
        accuracy=pose_accuracy(tmp_path / "survey"),
    )
    assert report.registered.all() and len(report) == 18
    report_md = (out / "sparse" / "report.md").read_text()
    assert "SfM start: incremental (auto: the survey states gnss poses within 3 m" in report_md
    residuals = camera_residuals(frames, out / "sparse" / "poses.parquet")
    assert np.median(residuals) < 1.0  # camera centres vs GPS after a similarity fit
    dense.write_dense(frames, out / "sparse", "rgb", out / "dense", out / "work", "cpu", BRIGHTON_MVS, threads=2)
    from segfly.geometry.cloud import read_ply

    points = read_ply(out / "dense" / "points.ply")["xyz"]
    figures = compare_clouds(points, read_cloud(BRIGHTON / "model.laz"))
    assert figures["median_m"] <= 0.15 and figures["within_0.5m"] >= 0.90, figures
    # A geometry this close to OpenDroneMap's passes the default quality gates, so labels are made from it.
    poses = pd.read_parquet(out / "sparse" / "poses.parquet")
    gate = write_gate(out / "sparse" / "summary.yaml", points, poses, out / "gate.yaml", GateSettings())
    assert gate["passed"], gate

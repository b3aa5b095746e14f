"""Quality gates between reconstruction and labels: the figures, the coverage measure, the messages."""

import re

import numpy as np
import pandas as pd
import pytest
import yaml

from segfly.base.camera import Pose
from segfly.recon.gates import GateError, GateSettings, accepted_poor, cloud_coverage, failures, write_gate

GOOD = {
    "modality": "rgb",
    "start": "recorded",
    "reason": "auto: the survey states rtk poses",
    "mean_reprojection_error_px": 0.3,
    "triangulated_share": 0.5,
    "registered_share": 1.0,
    "pose_residual_m": 0.04,
}


def grid_poses(step=10.0, n=5) -> pd.DataFrame:
    rows = []
    for x in np.arange(n) * step:
        for y in np.arange(n) * step:
            pose = Pose.from_center(np.diag([1.0, -1.0, -1.0]), np.array([x, y, 40.0]))
            rows.append(
                dict(
                    frame_id=f"f{len(rows)}",
                    qw=pose.quaternion[0],
                    qx=pose.quaternion[1],
                    qy=pose.quaternion[2],
                    qz=pose.quaternion[3],
                    tx=pose.t[0],
                    ty=pose.t[1],
                    tz=pose.t[2],
                )
            )
    return pd.DataFrame(rows)


def test_cloud_coverage_is_the_share_of_hull_cells_holding_points():
    centres = np.array([[0, 0, 40], [40, 0, 40], [0, 40, 40], [40, 40, 40.0]])
    # A point at every 2 m cell centre of the left half (x < 20) of the 40 m square: 200 of its 400 cells.
    gx, gy = np.meshgrid(np.arange(1, 20, 2.0), np.arange(1, 40, 2.0))
    half = np.c_[gx.ravel(), gy.ravel(), np.zeros(gx.size)]
    assert cloud_coverage(half, centres, 2.0) == pytest.approx(0.5)
    assert cloud_coverage(np.zeros((0, 3)), centres, 2.0) == 0.0
    assert np.isnan(cloud_coverage(half, centres[:2], 2.0))  # one line of flight: no area to judge


def test_each_missed_threshold_is_named_with_its_setting():
    settings = GateSettings()
    assert failures({**GOOD, "cloud_coverage": 0.95}, settings) == []
    poor = {
        **GOOD,
        "mean_reprojection_error_px": 1.52,
        "triangulated_share": 0.08,
        "registered_share": 0.5,
        "pose_residual_m": 7.5,
        "cloud_coverage": 0.4,
    }
    assert failures(poor, settings) == [
        "mean reprojection error 1.52 px > 1 px (max_reprojection_error_px)",
        "8% of the features triangulated < 10% (min_triangulated_share)",
        "50% of the frames registered < 80% (min_registered_share)",
        "refined camera centres 7.50 m (median) from the recorded after a similarity > 5 m (max_pose_residual_m)",
        "dense cloud covers 40% of the flown area < 80% (min_cloud_coverage)",
    ]
    assert (
        failures({**poor, "pose_residual_m": float("nan"), "cloud_coverage": float("nan")}, settings)[-1]
        == "50% of the frames registered < 80% (min_registered_share)"
    )  # what cannot be judged is not failed


def _summary(tmp_path, **figures):
    path = tmp_path / "summary.yaml"
    path.write_text(yaml.safe_dump({**GOOD, **figures}))
    return path


def test_a_failed_gate_writes_nothing_and_names_the_figures_and_the_setting(tmp_path):
    poses = grid_poses()
    cloud = np.c_[np.random.default_rng(0).uniform(0, 40, (20000, 2)), np.zeros(20000)]
    out = tmp_path / "results" / "s" / "reconstruction" / "rgb" / "gate.yaml"
    record = write_gate(_summary(tmp_path), cloud, poses, out, GateSettings())
    assert record["passed"] and yaml.safe_load(out.read_text())["figures"]["cloud_coverage"] > 0.99
    assert not accepted_poor([out])
    out.unlink()
    summary = _summary(
        tmp_path,
        mean_reprojection_error_px=1.52,
        triangulated_share=0.08,
        reason="start: recorded is set in the config",
    )
    with pytest.raises(
        GateError,
        match=r"reconstruction/rgb: the rgb reconstruction failed its quality gates, so no "
        r"labels are made from it: mean reprojection error 1.52 px > 1 px .*8% of the "
        r"features triangulated < 10%.*try reconstruction.sfm.rgb.start: incremental.*"
        r"reconstruction.accept_poor: true",
    ):
        write_gate(summary, cloud, poses, out, GateSettings())
    assert not out.exists()
    record = write_gate(summary, cloud, poses, out, GateSettings(), accept_poor=True)
    assert record["accepted_poor"] and not record["passed"] and len(record["failed"]) == 2
    assert accepted_poor([out])


def test_an_incremental_start_that_fails_is_told_about_overlap_and_features(tmp_path):
    summary = _summary(tmp_path, start="incremental", reason="auto: the survey states gnss poses", registered_share=0.6)
    with pytest.raises(
        GateError,
        match=r"60% of the frames registered < 80%.*started from incremental mapping.*"
        r"overlap and texture.*reconstruction.sfm.rgb.max_features",
    ):
        write_gate(summary, np.zeros((1, 3)), grid_poses(), tmp_path / "gate.yaml", GateSettings(min_cloud_coverage=0))


def test_a_thin_cloud_over_a_good_sparse_model_is_told_about_the_stereo(tmp_path):
    """Half-size thermal frames (320x256) matched at the demo's half-size stereo: the cloud covered 54 %."""
    poses, cloud = grid_poses(), np.c_[np.random.default_rng(0).uniform(0, 20, (5000, 2)), np.zeros(5000)]
    summary = _summary(tmp_path, start="recorded", reason="auto: the survey states rtk poses", modality="thermal")
    with pytest.raises(GateError, match=r"covers \d+% of the flown area < 80%") as failed:
        write_gate(summary, cloud, poses, tmp_path / "gate.yaml", GateSettings(), mvs={"scale": 0.5})
    assert (
        "The sparse model passed its gates and the dense cloud is thin: try reconstruction.mvs.thermal.scale: 1 "
        "(now 0.5; small or flat frames need the stereo at full size), or a lower reconstruction.mvs.thermal.min_views"
    ) in str(failed.value)
    assert "sfm.thermal.start" not in str(failed.value)  # the SfM is not what failed
    with pytest.raises(GateError, match=r"dense cloud is thin: check the overlap and texture of the frames, or try a"):
        write_gate(summary, cloud, poses, tmp_path / "gate.yaml", GateSettings())  # at full size already
    poor = _summary(tmp_path, start="recorded", reason="r", modality="thermal", mean_reprojection_error_px=1.5)
    with pytest.raises(GateError, match=r"try reconstruction.sfm.thermal.start: incremental"):
        write_gate(poor, cloud, poses, tmp_path / "gate.yaml", GateSettings(), mvs={"scale": 0.5})  # SfM first


def test_lifting_and_registration_wait_for_the_gates(tmp_path):
    """The gate is a rule output: RGB lifting needs the RGB gate, thermal registration the thermal one; with
    the oracle as geometry there is no reconstruction to gate for lifting."""
    from support.projects import make_project, snakemake

    root = make_project(tmp_path / "project", reconstruction={"modalities": ["rgb", "thermal"]})
    lifting = snakemake(root, "-n", "results/tiny_rgb/semantic/semantic.ply")
    assert lifting.returncode == 0, lifting.stderr
    assert re.search(r"reconstruction_gate\s+1\n", lifting.stdout)
    assert "output: results/tiny_rgb/reconstruction/rgb/gate.yaml" in lifting.stdout
    registration = snakemake(root, "-n", "results/tiny_rgbt/registration/poses.parquet").stdout
    assert "output: results/tiny_rgbt/reconstruction/thermal/gate.yaml" in registration
    oracle = make_project(tmp_path / "oracle", geometry={"source": "oracle"})
    assert "reconstruction_gate" not in snakemake(oracle, "-n", "results/tiny_rgb/semantic/semantic.ply").stdout


def _set_config(root, section: str, key: str, value) -> None:
    config = yaml.safe_load((root / "config" / "config.yaml").read_text())
    config[section][key] = value
    (root / "config" / "config.yaml").write_text(yaml.safe_dump(config))


@pytest.mark.slow
def test_a_failed_gate_stops_the_labels_and_accept_poor_marks_them(tiny_build, tmp_path):
    """A bar the tiny reconstruction cannot meet stands in for a poor geometry: the scene stops before
    lifting with the figure named and nothing labelled; accept_poor: true lets it through, and the export
    marks its pseudo labels. On a copy of the suite's build (its reconstruction reused), tiny_rgb's semantic
    cloud removed: only the gate and what follows it run."""
    import shutil

    from conftest import copy_build
    from support.projects import snakemake

    root = copy_build(tiny_build, tmp_path / "project")
    shutil.rmtree(root / "results" / "tiny_rgb" / "semantic")
    _set_config(root, "reconstruction", "gates", {"max_reprojection_error_px": 0.05})
    run = snakemake(root, "-j2", "-k", "results/tiny_rgb/export/RGB.parquet")
    assert run.returncode != 0
    log = (root / "logs" / "reconstruction_gate" / "tiny_rgb" / "rgb.log").read_text()
    assert re.search(
        r"the rgb reconstruction failed its quality gates, so no labels are made from it: mean "
        r"reprojection error 0\.\d\d px > 0.05 px \(max_reprojection_error_px\)",
        log,
    )
    assert "tiny_rgb/reconstruction/rgb: the rgb reconstruction failed its quality gates" in run.stderr
    assert not (root / "results" / "tiny_rgb" / "reconstruction" / "rgb" / "gate.yaml").exists()
    assert not (root / "results" / "tiny_rgb" / "semantic").exists()

    _set_config(root, "reconstruction", "accept_poor", True)
    run = snakemake(root, "-j2", "results/tiny_rgb/export/RGB.parquet")
    assert run.returncode == 0, run.stderr[-3000:]
    gate = yaml.safe_load((root / "results" / "tiny_rgb" / "reconstruction" / "rgb" / "gate.yaml").read_text())
    assert gate["accepted_poor"] and not gate["passed"]
    table = pd.read_parquet(root / "results" / "tiny_rgb" / "export" / "RGB.parquet")
    assert set(table.geometry[table.label_source == "pseudo"]) == {"accepted_poor"}
    assert set(table.geometry[table.label_source == "manual"]) == {"passed"}

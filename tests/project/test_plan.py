"""What a scene builds from what it was flown with (segfly.project.plan), and a real thermal-only flight built by the
workflow: reconstructed, gated and stopped for want of labels, then labelled from a classified cloud."""

import re
import shutil
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
import yaml
from conftest import REPO
from support.real_data import M3T, needs_m3t

from segfly.project.plan import plan_scene

BOTH = ["rgb", "thermal"]


def test_an_rgb_t_scene_lifts_in_rgb_and_registers_its_thermal_frames():
    plan = plan_scene(["thermal", "rgb"], BOTH)
    assert (plan.modalities, plan.base, plan.labels, plan.registered) == (("rgb", "thermal"), "rgb", "lifting", True)
    assert plan.reconstructed == ("rgb", "thermal")
    assert plan_scene(BOTH, ["rgb"]).reconstructed == ("rgb",) and not plan_scene(BOTH, ["rgb"]).registered
    assert not plan_scene(BOTH, BOTH, registration=False).registered


def test_a_thermal_only_flight_reconstructs_its_thermal_frames_and_needs_a_label_source():
    plan = plan_scene(["thermal"], ["thermal"])
    assert (plan.base, plan.labels, plan.registered, plan.reconstructed) == ("thermal", None, False, ("thermal",))
    assert plan.needs("m3t").startswith("scene m3t has thermal frames and no label source")
    assert "semantic.clouds.m3t.path" in plan.needs("m3t")
    labelled = plan_scene(["thermal"], ["thermal"], classified=True)
    assert (labelled.base, labelled.labels) == ("thermal", "cloud")  # a classified cloud, whatever semantic.source
    assert plan_scene(["thermal"], ["rgb"]).base is None  # thermal not reconstructed: nothing to build on


def test_an_rgb_only_flight_and_the_geometries_no_sfm_makes():
    assert plan_scene(["rgb"], BOTH).reconstructed == ("rgb",)
    assert plan_scene(["rgb"], BOTH, classified=True).labels == "lifting"  # lifted unless semantic.source: cloud
    assert plan_scene(["rgb"], BOTH, classified=True, cloud_labelled=True).labels == "cloud"
    oracle = plan_scene(BOTH, BOTH, geometry="oracle")
    assert (oracle.base, oracle.reconstructed) == ("rgb", ("thermal",))  # only the thermal frames to register
    assert plan_scene(["rgb"], ["rgb"], geometry="import").reconstructed == ()


@pytest.mark.slow
@needs_m3t
def test_a_real_thermal_only_flight_is_gated_stops_for_labels_then_exports_from_a_classified_cloud(tmp_path):
    """The Mavic 3 Thermal flight on the defaults, reconstruction.modalities: [thermal] alone."""
    from segfly.geometry.cloud import read_ply, write_ply

    root = tmp_path / "project"
    shutil.copytree(REPO / "config", root / "config")
    photos = shutil.copytree(M3T / "images", tmp_path / "m3t")
    (root / "config" / "m3t.tsv").write_text(f"scene\tdji\tsplit\nm3t\t{photos}\ttest\n")
    mine = {"scenes": "config/m3t.tsv", "reconstruction": {"modalities": ["thermal"]}}
    (root / "config" / "m3t.yaml").write_text(yaml.safe_dump(mine))
    run = [sys.executable, "-m", "snakemake", "--snakefile", str(REPO / "Snakefile"), "--directory", str(root)]
    run += ["-j2", "all", "--configfile", str(root / "config" / "m3t.yaml")]
    first = subprocess.run(run, capture_output=True, text=True, timeout=900)
    said = first.stdout + first.stderr
    assert first.returncode == 1 and "scene m3t has thermal frames and no label source" in said, said[-3000:]
    assert not list((root / "results" / "m3t" / "reconstruction").glob("rgb*"))  # no RGB SfM of a thermal flight
    thermal = root / "results" / "m3t" / "reconstruction" / "thermal"
    summary = yaml.safe_load((thermal / "sparse" / "summary.yaml").read_text())
    assert summary["frames"] == 32 and summary["registered"] >= 30
    assert summary["mean_reprojection_error_px"] <= 1.0 and summary["pose_residual_m"] <= 0.10  # RTK: 1-2 cm
    gate = yaml.safe_load((thermal / "gate.yaml").read_text())
    assert gate["passed"] and not gate["accepted_poor"]
    attempts = pd.read_parquet(thermal / "dense" / "report.parquet")
    assert attempts.attempt.iloc[-1].startswith("the stereo at full size") or len(attempts) == 1
    assert "| thermal | True | False |" in (root / "results" / "m3t" / "reconstruction" / "gates.md").read_text()

    cloud = read_ply(thermal / "dense" / "points.ply")["xyz"]  # a classified cloud of the site, a metre off
    ground = np.where(cloud[:, 2] > np.percentile(cloud[:, 2], 80), 6, 2).astype(np.uint8)
    write_ply(tmp_path / "site.ply", cloud + [1.5, -1.0, 0.3], label=ground)
    mine["semantic"] = {"clouds": {"m3t": {"path": str(tmp_path / "site.ply"), "crs": "world"}}}
    (root / "config" / "m3t.yaml").write_text(yaml.safe_dump(mine))
    second = subprocess.run(run, capture_output=True, text=True, timeout=900)
    assert second.returncode == 0, (second.stdout + second.stderr)[-3000:]
    exported = root / "results" / "dataset" / "thermal" / "m3t" / "75m"
    assert len(list((exported / "labels").glob("*.png"))) == len(list((exported / "images").glob("*.JPG"))) == 32
    assert "| m3t | thermal | 75 | 32 |" in (root / "results" / "m3t" / "summary.md").read_text()


def _one_modality(tiny_survey, out, modality):
    """The tiny survey as a real survey of one modality's frames (no truth, no pairs)."""
    shutil.copytree(tiny_survey, out, ignore=shutil.ignore_patterns("truth"))
    poses = pd.read_csv(out / "poses.csv")
    for image in poses.image[poses.modality != modality]:
        (out / image).unlink()
    poses[poses.modality == modality].drop(columns="pair_id").to_csv(out / "poses.csv", index=False)


def test_a_thermal_flight_takes_its_labels_from_an_rgb_flight_of_the_same_site(tmp_path, tiny_survey):
    from support.projects import make_project, snakemake

    sheet = "scene\tsurvey\tsplit\nsite_rgb\trgb_survey\ttrain\nsite_t\tthermal_survey\ttrain\n"
    semantic = {"clouds": {"site_t": {"scene": "site_rgb"}}}
    root = make_project(tmp_path / "project", sheet, semantic=semantic, reconstruction={"modalities": BOTH})
    _one_modality(tiny_survey, root / "rgb_survey", "rgb")
    _one_modality(tiny_survey, root / "thermal_survey", "thermal")
    assert snakemake(root, "-j1", "results/site_rgb/frames.parquet", "results/site_t/frames.parquet").returncode == 0
    plan = snakemake(root, "-n", "all")
    assert plan.returncode == 0, plan.stdout[-3000:]
    jobs = plan.stdout.split("\nrule ")
    placed = next(j for j in jobs if j.startswith("classified_cloud:"))
    inputs = placed.split("input: ")[1].split("\n")[0]
    assert "results/site_rgb/semantic/semantic.ply" in inputs and "rgb_survey" in inputs
    assert "results/site_t/reconstruction/thermal/dense/points.ply" in inputs  # placed on its own thermal cloud
    lifted = [j for j in jobs if j.startswith("lift_labels:")]
    assert len(lifted) == 1 and "scene=site_rgb" in lifted[0]  # the thermal flight is not lifted
    renders = [j for j in jobs if j.startswith("render_labels:") and "scene=site_t" in j]
    assert renders and all("results/site_t/classified/semantic.ply" in j for j in renders)
    assert not re.search(r"results/site_t/reconstruction/rgb", plan.stdout)

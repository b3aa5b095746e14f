"""The segfly command line."""

import subprocess
import sys

import pandas as pd
from conftest import REPO

SEGFLY = [sys.executable, "-m", "segfly.cli", "--taxonomy", str(REPO / "config" / "taxonomy.yaml")]


def test_ingest_writes_a_manifest(tiny_survey, tmp_path):
    out = tmp_path / "frames.parquet"
    run = subprocess.run(
        SEGFLY + ["ingest", str(tiny_survey), "--split", "val", "-o", str(out)], capture_output=True, text=True
    )
    assert run.returncode == 0, run.stderr
    assert "thermal" in run.stdout and len(pd.read_parquet(out)) == len(pd.read_csv(tiny_survey / "poses.csv"))


def test_ingest_of_a_broken_survey_fails_naming_the_file(survey_copy):
    image = next((survey_copy / "images" / "rgb").rglob("*.jpg"))
    image.unlink()
    run = subprocess.run(SEGFLY + ["ingest", str(survey_copy)], capture_output=True, text=True)
    assert run.returncode == 1
    assert str(image) in run.stderr and "does not exist" in run.stderr


def test_synth_from_the_command_line(tmp_path):
    out = tmp_path / "cli_scene"
    run = subprocess.run(
        SEGFLY
        + [
            "synth",
            str(out),
            "--seed",
            "9",
            "--workers",
            "1",
            "--config",
            str(REPO / "config" / "config.yaml"),
            "--set",
            "size_m=20",
            "--set",
            "altitudes_m=[50]",
            "--set",
            "rgb_camera={width: 160, height: 120, fx: 122, fy: 122, cx: 79.5, cy: 59.5}",
        ],
        capture_output=True,
        text=True,
    )
    assert run.returncode == 0, run.stderr
    poses = pd.read_csv(out / "poses.csv")
    assert set(poses.modality) == {"rgb"} and set(poses.altitude_m) == {50}


def test_bench_render_prints_json_and_records_it(tmp_path):
    import json

    from segfly.bench.records import read_history

    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "segfly.cli",
            "bench",
            "render",
            "--points",
            "20000",
            "--width",
            "200",
            "--height",
            "150",
            "--repeats",
            "1",
            "--history",
            str(tmp_path),  # never the checkout's benchmarks/history
        ],
        capture_output=True,
        text=True,
    )
    assert run.returncode == 0, run.stderr
    printed, recorded = run.stdout.rsplit("recorded in ", 1)
    figures = json.loads(printed)["render"]
    assert recorded.strip() == str(tmp_path / "render.jsonl")
    assert read_history(tmp_path)["render"][0]["figures"] == figures
    assert figures["points"] == 20000 and figures["threads"] == 1
    assert figures["open3d_threads"] == 1  # open3d's side on one thread too (its TBB pool, not OpenMP's)
    for order in ("random", "coherent"):
        assert figures[order]["points_read"] > 15000
        assert {"render_four_stages_s", "project_and_zbuffer_s", "open3d_project_to_depth_image_s"} <= set(
            figures[order]
        )
        assert figures[order]["zbuffer_maps_alone_s"] >= 0 and figures[order]["open3d_over_maps_alone"] > 0

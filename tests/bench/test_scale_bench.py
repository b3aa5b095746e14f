"""The scale bench's bookkeeping: its projects, the stage costs from benchmark records, the growth exponent."""

import numpy as np
import pandas as pd
import pytest
import yaml

from segfly.base.config import check_config
from segfly.bench.scale import REPO, SCENE, growth, scale_project, scaled_camera, stage_costs, stereo_at_demo_size
from segfly.recon.mvs_settings import modality_settings
from segfly.synth import SynthConfig


def _record(path, seconds, cpu, rss):
    path.parent.mkdir(parents=True, exist_ok=True)
    pd.DataFrame({"s": [seconds], "h:m:s": ["0:00:01"], "max_rss": [rss], "cpu_time": [cpu]}).to_csv(
        path, sep="\t", index=False
    )


def test_stage_costs_sum_each_stages_jobs_and_divide_by_its_frames(tmp_path):
    bench = tmp_path / "benchmarks"
    _record(bench / "render" / SCENE / "rgb_50m.tsv", 10.0, 8.0, 500.0)
    _record(bench / "render" / SCENE / "rgb_30m.tsv", 6.0, 4.0, 700.0)
    _record(bench / "sfm" / SCENE / "rgb.tsv", 30.0, 50.0, 900.0)
    _record(bench / "render" / "other_scene" / "rgb_50m.tsv", 99.0, 99.0, 9999.0)  # not this scene's
    table = stage_costs(tmp_path, {"rgb": 40, "thermal": 40, "all": 80}).set_index("stage")
    assert list(table.index) == ["sfm_rgb", "render_rgb"]  # stages without records are left out, in STAGES order
    assert table.loc["render_rgb", ["jobs", "seconds", "cpu_s", "peak_rss_mb"]].tolist() == [2, 16.0, 12.0, 700.0]
    assert table.loc["render_rgb", "cpu_ms_per_frame"] == pytest.approx(12.0 / 40 * 1e3)
    assert table.loc["sfm_rgb", "ms_per_frame"] == pytest.approx(30.0 / 40 * 1e3)


def test_growth_recovers_the_exponent_of_a_power_law():
    frames = np.array([100, 400, 1600])
    rows = [
        {"stage": s, "factor": f, "frames": n, "seconds": c, "ms_per_frame": 1e3 * c / n, "cpu_s": 1.0}
        for f, n in zip((1, 4, 16), frames)
        for s, c in (("flat", 0.5 * n), ("grows", 0.01 * n**1.5))
    ]
    g = growth(pd.DataFrame(rows)).set_index("stage")
    assert g.loc["flat"].tolist() == [1.0, 1.0]
    assert g.loc["grows", "exponent"] == pytest.approx(1.5) and g.loc["grows", "per_frame_ratio"] == pytest.approx(4.0)


def test_a_scale_project_is_a_valid_config_of_the_scaled_area(tmp_path):
    root = scale_project(tmp_path / "x4", 4, 100.0, 50, 0.5)
    config = yaml.safe_load((root / "config" / "config.yaml").read_text())
    check_config(config, REPO / "workflow" / "schemas" / "config.schema.yaml")
    synthetic = config["synthetic"]
    assert synthetic["size_m"] == 200.0 and synthetic["altitudes_m"] == [50] and config["sources"]["altitude_m"] == 50
    assert synthetic["rgb_camera"] == scaled_camera(
        yaml.safe_load((REPO / "config" / "config.yaml").read_text())["synthetic"]["rgb_camera"], 0.5
    )
    assert (synthetic["rgb_camera"]["width"], synthetic["rgb_camera"]["fx"]) == (500, 380.0)
    keys = {k: v for k, v in synthetic.items() if k != "scenes"}
    one = SynthConfig(**{**keys, "size_m": 100.0, "thermal": True}).frame_count()
    assert SynthConfig(**{**keys, "thermal": True}).frame_count() > 3 * one  # 4x the area, about 4x the frames
    assert (root / "config" / "taxonomy.yaml").exists()
    demo_mvs = yaml.safe_load((REPO / "config" / "config.yaml").read_text())["reconstruction"]["mvs"]
    for modality in ("rgb", "thermal"):  # the stereo matches as many pixels as the demo's
        demo = modality_settings(demo_mvs, modality).get("scale", 1.0)
        assert modality_settings(config["reconstruction"]["mvs"], modality)["scale"] == min(1.0, demo / 0.5)


def test_the_scale_bench_stereo_matches_the_demos_pixels():
    mvs = {"scale": 0.25, "min_views": 3, "thermal": {"scale": 0.5}}
    scaled = stereo_at_demo_size(mvs, 0.5)
    assert modality_settings(scaled, "rgb") == {"scale": 0.5, "min_views": 3}  # the shared 0.25, on half the pixels
    assert modality_settings(scaled, "thermal") == {"scale": 1.0, "min_views": 3}  # never above full size
    assert modality_settings(stereo_at_demo_size({}, 0.25), "rgb")["scale"] == 1.0
    assert mvs == {"scale": 0.25, "min_views": 3, "thermal": {"scale": 0.5}}  # the config given is left as it was

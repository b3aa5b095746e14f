"""How the build's cost grows with the scene (issue 15 item 4): ``segfly bench scale``.

One synthetic RGB-T scene per area factor (1x, 4x, 16x the demo's 100 m square by default), each flown at one
altitude with half-size cameras and built by the workflow itself to its exported dataset, in its own project
folder. Each stage's cost comes from its jobs' Snakemake benchmark records (wall seconds, CPU seconds, peak
RSS), divided by the frames the stage works for; with the share of frames a person labels. A stage whose cost
per frame is flat has a growth exponent (cost ~ frames^b, least squares over the factors in log-log) near 1.
"""

from __future__ import annotations

import math
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

from segfly.inputs.survey import MODALITIES
from segfly.recon.mvs_settings import MvsSettings, modality_settings

REPO = Path(__file__).resolve().parents[3]
SCENE = "scale"
TARGET = "results/dataset/statistics"  # the exported dataset: every stage from synthesis to export
# stage -> (its jobs' benchmark records under benchmarks/, the frames it works for: a modality or "all")
STAGES = {
    "synthesis": ("synth/{scene}.tsv", "all"),
    "sfm_rgb": ("sfm/{scene}/rgb.tsv", "rgb"),
    "sfm_thermal": ("sfm/{scene}/thermal.tsv", "thermal"),
    "mvs_rgb": ("mvs/{scene}/rgb.tsv", "rgb"),
    "mvs_thermal": ("mvs/{scene}/thermal.tsv", "thermal"),
    "lifting": ("lift/{scene}.tsv", "rgb"),
    "render_rgb": ("render/{scene}/rgb_*m.tsv", "rgb"),
    "render_thermal": ("render/{scene}/thermal_*m.tsv", "thermal"),
    "registration": ("register/{scene}.tsv", "thermal"),
    "rgb_aligned": ("rgb_aligned/{scene}/*m.tsv", "thermal"),
    "export": ("export/{scene}_*.tsv", "all"),
}


def scaled_camera(camera: dict, scale: float) -> dict:
    """A camera of the same field of view and distortion with ``scale`` times the pixels across."""
    sized = {k: v * scale for k, v in camera.items() if k in ("width", "height", "fx", "fy", "cx", "cy")}
    sized["width"], sized["height"] = round(sized["width"]), round(sized["height"])
    return {**camera, **sized}


def stereo_at_demo_size(mvs: dict, image_scale: float) -> dict:
    """``reconstruction.mvs`` for frames ``image_scale`` times the demo's across: each modality's MVS scale divided
    by it (at most 1), so that the stereo matches as many pixels as the demo's. The demo's own half-size stereo on
    half-size frames left the 320x256 thermal cloud over 54 % of the flown area, and its gate stopped the scene."""
    out = {k: dict(v) if isinstance(v, dict) else v for k, v in mvs.items()}
    for modality in MODALITIES:
        own = out.setdefault(modality, {})
        own["scale"] = min(1.0, modality_settings(mvs, modality).get("scale", MvsSettings.scale) / image_scale)
    return out


def scale_project(root: Path, factor: float, base_m: float, altitude_m: int, image_scale: float) -> Path:
    """A project folder whose one synthetic RGB-T scene covers ``factor`` times the ``base_m`` square: the repo's
    default config with one altitude (also the sources'), cameras at ``image_scale`` and the MVS at the demo's
    stereo size (stereo_at_demo_size), and the evaluation-only extras (oracle comparison, self-check) off, as they
    are not part of a dataset build."""
    config = yaml.safe_load((REPO / "config" / "config.yaml").read_text())
    synthetic = config["synthetic"]
    synthetic.update(
        size_m=round(base_m * math.sqrt(factor), 1),
        altitudes_m=[altitude_m],
        rgb_camera=scaled_camera(synthetic["rgb_camera"], image_scale),
        thermal_camera=scaled_camera(synthetic["thermal_camera"], image_scale),
        scenes={},
    )
    config["sources"]["altitude_m"] = altitude_m
    config["reconstruction"]["mvs"] = stereo_at_demo_size(config["reconstruction"]["mvs"], image_scale)
    config["geometry"]["compare_oracle"] = False
    config["selfcheck"]["enabled"] = False
    (root / "config").mkdir(parents=True, exist_ok=True)
    shutil.copy(REPO / "config" / "taxonomy.yaml", root / "config")
    (root / "config" / "scenes.tsv").write_text(f"scene\tsynthetic\tseed\tsplit\n{SCENE}\trgbt\t1\ttrain\n")
    (root / "config" / "config.yaml").write_text(yaml.safe_dump(config, sort_keys=False))
    return root


def snakemake(project: Path, *args: str) -> tuple[subprocess.CompletedProcess, float]:
    """``snakemake <args>`` of this repository's workflow in the folder ``project``: the run and its wall seconds."""
    start = time.perf_counter()
    run = subprocess.run(
        [sys.executable, "-m", "snakemake", "--snakefile", str(REPO / "Snakefile"), "--directory", str(project), *args],
        capture_output=True,
        text=True,
    )
    return run, time.perf_counter() - start


def build(root: Path, cores: int) -> float:
    """``snakemake -j<cores>`` of the dataset in ``root``; its wall seconds. A failed build names its log."""
    run, seconds = snakemake(root, f"-j{cores}", TARGET)
    (root / "build.log").write_text(run.stdout + run.stderr)
    if run.returncode != 0:
        raise RuntimeError(f"the scale build in {root} failed (its log: {root / 'build.log'}):\n{run.stderr[-2000:]}")
    return seconds


def frame_counts(root: Path) -> dict:
    """Frames per modality, all frames, and the frames a person labels, of the built scene."""
    frames = pd.read_parquet(root / "results" / SCENE / "frames.parquet")
    counts = frames.modality.value_counts().to_dict()
    counts["all"] = len(frames)
    counts["sources"] = len(pd.read_parquet(root / "results" / SCENE / "sources" / "annotation_list.parquet"))
    return counts


def stage_costs(root: Path, counts: dict) -> pd.DataFrame:
    """Per stage: its jobs, wall and CPU seconds summed, the largest peak RSS of a job (MB), and per frame."""
    rows = []
    for stage, (pattern, per) in STAGES.items():
        records = sorted((root / "benchmarks").glob(pattern.format(scene=SCENE)))
        if not records or not counts.get(per):
            continue  # a stage this scene has not got
        jobs = pd.concat([pd.read_csv(p, sep="\t") for p in records])
        rows.append(
            {
                "stage": stage,
                "jobs": len(records),
                "frames": counts[per],
                "seconds": float(jobs.s.sum()),
                "cpu_s": float(jobs.cpu_time.sum()),
                "peak_rss_mb": float(jobs.max_rss.max()),
            }
        )
    table = pd.DataFrame(rows)
    table["ms_per_frame"] = 1e3 * table.seconds / table.frames
    table["cpu_ms_per_frame"] = 1e3 * table.cpu_s / table.frames
    return table


def growth(table: pd.DataFrame) -> pd.DataFrame:
    """Per stage over the factors of ``table`` (rows of stage_costs with a ``factor``): the exponent b of
    cost ~ frames^b (job seconds, least squares in log-log) and the per-frame cost at the largest factor over that
    at the smallest (flat: within 25 % of 1). Job seconds, not the records' CPU seconds: Snakemake samples a job's
    CPU every 0.5 s for its first 15 s and every 30 s after, so a job of tens of seconds loses up to 30 s of it
    (the 1x RGB SfM: 14.6 CPU s of a 40.8 s job on two threads), and the short jobs of the small scenes most."""
    rows = []
    for stage, runs in table.groupby("stage", sort=False):
        runs = runs.sort_values("factor")
        if len(runs) < 2:
            continue
        b = np.polyfit(np.log(runs.frames), np.log(runs.seconds), 1)[0]
        ratio = runs.ms_per_frame.iloc[-1] / runs.ms_per_frame.iloc[0]
        rows.append({"stage": stage, "exponent": round(float(b), 2), "per_frame_ratio": round(float(ratio), 2)})
    return pd.DataFrame(rows, columns=["stage", "exponent", "per_frame_ratio"])


def bench_scale(
    factors=(1, 4, 16),
    workdir: Path | None = None,
    cores: int = 2,
    base_m: float = 100.0,
    altitude_m: int = 50,
    image_scale: float = 0.5,
) -> dict:
    """Builds the scene of each factor (kept under ``workdir``, default results/scale_bench of the current folder;
    a factor already built there is read again, not rebuilt) and returns the costs, the growth and the share of
    frames to label; writes them as scale.parquet / growth.parquet / scale.md beside the projects."""
    workdir = Path(workdir or "results/scale_bench").resolve()
    tables, shares = [], {}
    for factor in factors:
        root = workdir / f"x{factor:g}"
        scale_project(root, factor, base_m, altitude_m, image_scale)
        print(f"scale x{factor:g}: building {root} ...", flush=True)
        wall = build(root, cores)
        counts = frame_counts(root)
        costs = stage_costs(root, counts).assign(factor=factor, area_ha=round(factor * (base_m / 100) ** 2, 2))
        tables.append(costs)
        shares[factor] = {"frames": counts["all"], "sources": counts["sources"], "build_s": round(wall)}
        shares[factor]["share_to_label"] = round(counts["sources"] / counts.get("rgb", counts["all"]), 4)
        print(costs.round(1).to_string(index=False), flush=True)
    table = pd.concat(tables, ignore_index=True)
    grown = growth(table)
    table.to_parquet(workdir / "scale.parquet", index=False)
    grown.to_parquet(workdir / "growth.parquet", index=False)
    (workdir / "scale.md").write_text(_markdown(table, grown, shares))
    return {"builds": shares, "growth": grown.to_dict(orient="records"), "tables": str(workdir / "scale.md")}


def _markdown(table: pd.DataFrame, grown: pd.DataFrame, shares: dict) -> str:
    wide = table.pivot(index="stage", columns="factor", values="ms_per_frame").loc[table.stage.unique()]
    peak = table.pivot(index="stage", columns="factor", values="peak_rss_mb").loc[wide.index]
    lines = ["| stage | " + " | ".join(f"x{f:g} ms/frame" for f in wide.columns)]
    lines[0] += " | " + " | ".join(f"x{f:g} peak MB" for f in wide.columns) + " | exponent | ratio |"
    lines.append("|---" * (2 * len(wide.columns) + 3) + "|")
    by_stage = grown.set_index("stage")
    for stage in wide.index:
        g = by_stage.loc[stage] if stage in by_stage.index else {"exponent": "", "per_frame_ratio": ""}
        cells = [f"{v:.0f}" for v in wide.loc[stage]] + [f"{v:.0f}" for v in peak.loc[stage]]
        lines.append(f"| {stage} | " + " | ".join(cells) + f" | {g['exponent']} | {g['per_frame_ratio']} |")
    lines += ["", "| factor | frames | frames to label | share | built in (s, this call) |", "|---|---|---|---|---|"]
    lines += [
        f"| x{f:g} | {s['frames']} | {s['sources']} | {100 * s['share_to_label']:.1f} % | {s['build_s']} |"
        for f, s in shares.items()
    ]
    return "\n".join(lines) + "\n"

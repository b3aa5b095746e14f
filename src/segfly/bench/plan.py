"""What a SegFly-sized build asks of a cluster before it starts (issue 43 item 3): ``segfly bench plan``.

A scene sheet of SegFly's size (20 synthetic RGB-T scenes of about 1,750 frames each, SegFly's 5472x3648 RGB and
the demo's 640x512 thermal camera, the demo's field of view) planned by a dry run on the SLURM workflow profile,
nothing built: the surveys exist in the plan only. Synthetic scenes are planned whole before anything exists (their
frames come from their flight plans, segfly.project.resources.PlannedScene); a sheet of real survey folders plans
its per-scene jobs once ``ingest`` has read each survey. Figures: the dry run's own seconds and peak memory, its
jobs, the largest memory each rule's jobs ask for, and the threads x time limits the jobs ask of the queue.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pandas as pd
import yaml

from segfly.synth.config import SynthConfig

REPO = Path(__file__).resolve().parents[3]
SEGFLY_RGB = (5472, 3648)  # SegFly's RGB frames (its thermal ones are 640x512, the demo's)
SPLITS = ("train",) * 14 + ("val",) * 3 + ("test",) * 3  # of every 20 scenes
SHEET_HEADER = "scene\tsurvey\tsynthetic\tseed\tsplit\tseason\tenvironment"


def segfly_synthetic(frames: int) -> dict:
    """The repo's synthetic settings with SegFly's RGB camera (the demo's field of view) and the square that gives
    a survey of at least ``frames`` frames (RGB and thermal together)."""
    config = yaml.safe_load((REPO / "config" / "config.yaml").read_text())
    settings = {k: v for k, v in config["synthetic"].items() if k != "scenes"}
    camera, (width, height) = settings["rgb_camera"], SEGFLY_RGB
    f = width / camera["width"]
    settings["rgb_camera"] = {**camera, "width": width, "height": height, **{k: camera[k] * f for k in ("fx", "fy")}}
    settings["rgb_camera"].update(cx=(width - 1) / 2, cy=(height - 1) / 2)
    size = 50.0
    while SynthConfig(**{**settings, "size_m": size, "thermal": True}).frame_count() < frames:
        size *= 1.02
    return {**settings, "size_m": round(size, 1)}


def write_project(root: Path, scenes: int, frames: int) -> int:
    """A project of ``scenes`` synthetic RGB-T scenes of about ``frames`` frames each; their frames."""
    settings = segfly_synthetic(frames)
    config = yaml.safe_load((REPO / "config" / "config.yaml").read_text())
    config["synthetic"] = {**settings, "scenes": {}}
    (root / "config").mkdir(parents=True)
    shutil.copy(REPO / "config" / "taxonomy.yaml", root / "config")
    (root / "config" / "config.yaml").write_text(yaml.safe_dump(config, sort_keys=False))
    rows = [SHEET_HEADER] + [
        f"scene{k:02d}\t\trgbt\t{k + 1}\t{SPLITS[k % len(SPLITS)]}\tsummer\trural" for k in range(scenes)
    ]
    (root / "config" / "scenes.tsv").write_text("\n".join(rows) + "\n")
    return scenes * SynthConfig(**{**settings, "thermal": True}).frame_count()


_MEASURED = """import json, resource, subprocess, sys, time
start = time.perf_counter()
run = subprocess.run(sys.argv[1:], capture_output=True, text=True)
seconds, rss_kb = time.perf_counter() - start, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
print(json.dumps(dict(seconds=seconds, peak_rss_mb=rss_kb / 1024, returncode=run.returncode, stdout=run.stdout,
                      stderr=run.stderr[-3000:])))
"""


def dry_run(root: Path) -> dict:
    """``snakemake -n all`` on the SLURM workflow profile in ``root``, in a process of its own (its peak RSS is the
    dry run's alone): its seconds, peak memory and output."""
    command = [sys.executable, "-m", "snakemake", "--snakefile", str(REPO / "Snakefile"), "--directory", str(root)]
    command += ["--workflow-profile", str(REPO / "profiles" / "slurm"), "-n", "all"]
    out = subprocess.run([sys.executable, "-c", _MEASURED, *command], capture_output=True, text=True, check=True)
    run = json.loads(out.stdout)
    if run["returncode"] != 0:
        raise RuntimeError(f"the dry run of {root} failed:\n{run['stderr']}")
    return run


def planned_jobs(stdout: str) -> pd.DataFrame:
    """A row per job a dry run printed (rules and checkpoints, not ``all``): its rule, threads, mem_mb and runtime
    (minutes)."""
    rows = []
    for block in re.split(r"\n(?=(?:local)?(?:rule|checkpoint) \w+:)", stdout):
        head = re.match(r"(?:local)?(?:rule|checkpoint) (\w+):", block)
        if head and head.group(1) != "all":
            rows.append(
                dict(
                    rule=head.group(1),
                    threads=_number(block, "threads", 1),
                    mem_mb=_number(block, "mem_mb", 0),
                    runtime_min=_number(block, "runtime", 0),
                )
            )
    return pd.DataFrame(rows, columns=["rule", "threads", "mem_mb", "runtime_min"])


def _number(block: str, key: str, default: int) -> int:
    found = re.search(rf"\b{key}[:=] ?(\d+)", block)
    return int(found.group(1)) if found else default


def summary(jobs: pd.DataFrame, run: dict, frames: int) -> dict:
    """The plan's figures: the dry run's cost, its jobs, the largest memory of each rule's jobs (largest first) and
    what the jobs ask of the queue (threads x time limits: limits, not estimates of the time they take)."""
    by_rule = jobs.groupby("rule").mem_mb.max().sort_values(ascending=False)
    return {
        "frames": frames,
        "dry_run_s": round(run["seconds"], 2),
        "dry_run_peak_rss_mb": round(run["peak_rss_mb"], 1),
        "jobs": len(jobs),
        "jobs_by_rule": jobs.rule.value_counts().sort_index().to_dict(),
        "largest_mem_mb_by_rule": {rule: int(mb) for rule, mb in by_rule.head(8).items()},
        "requested_core_hours": round(float((jobs.threads * jobs.runtime_min).sum() / 60), 1),
    }


def bench_plan(scenes: int = 20, frames: int = 1750) -> dict:
    """The SegFly-sized sheet's dry run, see the module doc."""
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "segfly_sized"
        total = write_project(root, scenes, frames)
        run = dry_run(root)
    return {"scenes": scenes, "frames_per_scene": frames, **summary(planned_jobs(run["stdout"]), run, total)}

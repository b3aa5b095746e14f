"""The warp default by measurement: the box and the depth warp over thermal lenses and tilts.

Drones differ in their thermal lenses and fly tilted; the demo has one lens and one tilt. Each case
here is a small synthetic RGB-T survey with the demo's cameras but the thermal lens' k1 and the tilt
off nadir replaced. Its cloud is the oracle cloud (true depth of the RGB frames, as MVS fusion would
give it) and its twins are at their true poses, so the scores are the warps' own errors: those of
registration are measured on the scene itself (``registration/evaluation``). The scores are those of
``alignment_scores.warp_scores``: warped RGB truth vs thermal truth, empty pixels wrong.
"""

from __future__ import annotations

import logging
import tempfile
from pathlib import Path

import pandas as pd

from segfly.base.io import markdown_table
from segfly.base.taxonomy import Taxonomy
from segfly.evaluate.alignment_scores import warp_scores
from segfly.evaluate.oracle import oracle_cloud
from segfly.evaluate.sweep_cases import SweepSettings, case_config, case_name
from segfly.inputs.preview import sample_frames
from segfly.inputs.survey import load_cameras
from segfly.register.scene import twins
from segfly.register.warp import Twin
from segfly.synth import generate_survey, truth

log = logging.getLogger(__name__)

# The paper's warp is kept unless the other is better by more than this (accuracy, percentage points).
TIE_POINTS = 0.5


def true_twins(survey: Path) -> tuple[pd.DataFrame, dict[str, Twin]]:
    """The survey's frames (true pose table) and each thermal frame's twin at the true poses."""
    table = truth.true_pose_table(survey)
    return table, twins(table, truth.true_poses(survey), load_cameras(survey / "cameras.yaml"))


def case_scores(survey: Path, taxonomy: Taxonomy, frames: int) -> pd.DataFrame:
    """Every warp variant's combined scores over ``frames`` thermal frames of one case's survey."""
    table, pairs = true_twins(survey)
    points = oracle_cloud(survey, table[table.modality == "rgb"], voxel_m=0.1, stride=3, min_views=5)[0]
    sample = sample_frames(table[table.modality == "thermal"], frames)
    scores = warp_scores(points, pairs, sample, survey, taxonomy, pairs)[0]  # at true poses: the twins are true
    return scores[scores.altitude == "combined"].drop(columns="altitude").reset_index(drop=True)


def measure_case(
    synthetic: dict, k1: float, tilt_deg: float, settings: SweepSettings, taxonomy: Taxonomy, workers: int = 1
) -> pd.DataFrame:
    """One case: its survey generated in a temporary folder, scored, and removed."""
    cfg = case_config(synthetic, k1, tilt_deg, settings)
    with tempfile.TemporaryDirectory(prefix="warp_sweep-") as tmp:
        survey = generate_survey(Path(tmp) / "survey", case_name(k1, tilt_deg), cfg, taxonomy, workers)
        scores = case_scores(survey, taxonomy, settings.frames)
    log.info(
        "k1 %+.2f, tilt %g deg: %s",
        k1,
        tilt_deg,
        ", ".join(f"{r.warp} {100 * r.accuracy:.2f} %" for r in scores.itertuples(index=False)),
    )
    return scores.assign(thermal_k1=float(k1), tilt_deg=float(tilt_deg))[["thermal_k1", "tilt_deg", *scores.columns]]


def verdict(
    cases: pd.DataFrame, paper: str = "box", other: str = "depth", tie_points: float = TIE_POINTS
) -> tuple[pd.DataFrame, str]:
    """Mean and worst accuracy / FWmIoU of each warp over the cases, and the warp the measurement
    makes the default: ``other`` where its mean accuracy beats the paper's by more than
    ``tie_points`` points, else the paper's."""
    summary = (
        cases.groupby("warp", sort=False)
        .agg(
            cases=("accuracy", "size"),
            mean_accuracy=("accuracy", "mean"),
            min_accuracy=("accuracy", "min"),
            mean_fwmiou=("fwmiou", "mean"),
            mean_filled=("filled_fraction", "mean"),
        )
        .reset_index()
    )
    mean = summary.set_index("warp").mean_accuracy
    for name in (paper, other):
        if name not in mean:
            raise ValueError(f"warp sweep: no scores of the {name!r} warp (warps scored: {list(mean.index)})")
    lead = 100 * (mean[other] - mean[paper])
    return summary, other if lead > tie_points else paper


def sweep_markdown(cases: pd.DataFrame, summary: pd.DataFrame, preferred: str) -> str:
    wide = cases.pivot_table(index=["thermal_k1", "tilt_deg"], columns="warp", values="accuracy", sort=False)
    wide = (100 * wide).round(2).reset_index()
    return (
        "# The warps over thermal lenses and tilts\n\nAccuracy (%) of the warped RGB truth against the "
        "thermal truth, per case (true poses, oracle cloud):\n\n"
        + markdown_table(wide, "{:.2f}").rstrip()
        + "\n\nOver the cases:\n\n"
        + markdown_table(summary, "{:.4f}").rstrip()
        + f"\n\nThe better warp (the paper's box unless the other leads by more than {TIE_POINTS} points "
        f"in mean accuracy): **{preferred}**.\n"
    )


def gather(case_tables: list[pd.DataFrame]) -> tuple[pd.DataFrame, pd.DataFrame, str]:
    cases = pd.concat(case_tables, ignore_index=True)
    if cases.empty:
        raise ValueError("warp sweep: no case was scored")
    summary, preferred = verdict(cases)
    return cases, summary, preferred

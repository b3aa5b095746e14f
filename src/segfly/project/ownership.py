"""What the workflow owns and what the user owns, kept apart.

The workflow owns the folders it writes: Snakemake deletes a job's outputs before it runs the job, so a user's
folder inside one (DJI photos under ``resources/surveys/<scene>/``) would be deleted. The user owns the folders
and files the scene sheet and the config name: surveys, DJI folders, clouds, the taxonomy. None of the user's may
be, lie inside or hold one of the workflow's; :func:`overlap_problems` names every one that does, checked at
start-up before any job is planned (workflow/rules/common.smk).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

import pandas as pd

OUTPUT_ROOTS = ("results", "logs", "benchmarks", ".snakemake")  # every rule writes under these


def owned_folders(sheet: pd.DataFrame, surveys_root: str, dji_root: str, outputs_only: bool = False) -> dict[str, str]:
    """The folders the workflow writes, each with what writes it: the output roots, a generated survey
    (synthetic, or ingested from a DJI folder), a synthetic DJI folder and its truth, a synthetic scene's
    annotations (its truth stands in for the annotator). ``outputs_only``: without logs, benchmarks and
    Snakemake's own folder, only where the rules' outputs lie."""
    owned = {root: "the workflow's outputs" for root in (OUTPUT_ROOTS[:1] if outputs_only else OUTPUT_ROOTS)}
    for row in sheet.itertuples():
        if row.synthetic or row.dji:
            owned[f"{surveys_root}/{row.scene}"] = f"the survey the workflow writes for scene {row.scene}"
        if row.format == "dji":
            owned[f"{dji_root}/{row.scene}"] = f"the synthetic DJI folder of scene {row.scene}"
            owned[f"{dji_root}/{row.scene}_truth"] = f"the truth of the synthetic DJI folder of scene {row.scene}"
        elif row.synthetic:
            owned[f"resources/annotations/{row.scene}"] = f"the labels the workflow writes for scene {row.scene}"
    return owned


def user_paths(sheet: pd.DataFrame, config: Mapping) -> dict[str, str]:
    """The paths a user gave, each named by where it was given: the sheet's survey and dji folders (a synthetic
    scene's are the workflow's), the config's taxonomy, classified clouds, reference clouds and imports."""
    given = {"taxonomy": config.get("taxonomy", "")}
    for row in sheet.itertuples():
        if row.survey and not (row.synthetic or row.dji):  # a generated survey is the workflow's
            given[f"scene sheet, scene {row.scene}, survey"] = row.survey
        if row.dji and row.format != "dji":
            given[f"scene sheet, scene {row.scene}, dji"] = row.dji
    for scene, entry in (config.get("semantic", {}).get("clouds") or {}).items():
        given[f"semantic.clouds.{scene}.path"] = entry.get("path", "")
    reconstruction = config.get("reconstruction", {})
    for scene, entry in (reconstruction.get("reference") or {}).items():
        given[f"reconstruction.reference.{scene}.cloud"] = entry.get("cloud", "")
    for scene, entry in (reconstruction.get("import") or {}).items():
        for key in ("cloud", "poses"):
            if entry.get(key):
                given[f"reconstruction.import.{scene}.{key}"] = entry[key]
    return {where: path for where, path in given.items() if path}


def _resolved(path: str, base: Path) -> Path:
    """``path`` (relative to ``base``) with its symlinks resolved, so that a link into an output folder counts."""
    return Path(os.path.realpath(base / path))


def relation(path: Path, other: Path) -> str | None:
    """How the resolved ``path`` stands to ``other``: "is", "lies inside", "holds", or None when apart."""
    if path == other:
        return "is"
    if other in path.parents:
        return "lies inside"
    return "holds" if path in other.parents else None


def overlap_problems(given: Mapping[str, str], owned: Mapping[str, str], base: str | Path = ".") -> list[str]:
    """One sentence per user path that is, lies inside or holds a folder the workflow writes."""
    base = Path(base)
    owned_resolved = {_resolved(folder, base): (folder, what) for folder, what in owned.items()}
    problems = []
    for where, path in given.items():
        mine = _resolved(path, base)
        for theirs, (folder, what) in owned_resolved.items():
            how = relation(mine, theirs)
            if how is None:
                continue
            consequence = (
                "the workflow would write into your folder"
                if how == "holds"
                else "Snakemake deletes that folder before it rewrites it"
            )
            problems.append(
                f"{where}: {path} {how} {folder}, {what}: {consequence}; move your files to a folder "
                f"outside {folder} and name that one (nothing was run)"
            )
            break
    return problems

"""The scene sheet (config/scenes.tsv): one row per scene, its columns in workflow/schemas/scenes.schema.yaml.

Read and checked at start-up, before any job runs: every problem names the sheet and the column or row.
"""

from __future__ import annotations

import difflib
import re
from pathlib import Path

import pandas as pd
from jsonschema import Draft202012Validator

from segfly.base.config import ConfigError, load_schema

SOURCES = ("survey", "synthetic", "dji")  # where a scene's survey comes from: exactly one per row


def _read(path: str) -> pd.DataFrame:
    if not Path(path).is_file():
        raise ConfigError(
            f"{path}: no such scene sheet (looked for {Path(path).resolve()}; the config's scenes "
            "key names it, relative to the working directory)"
        )
    try:
        return pd.read_csv(path, sep="\t", dtype=str, comment="#", keep_default_na=False)
    except pd.errors.EmptyDataError:
        raise ConfigError(
            f"{path}: the scene sheet is empty (it needs a tab-separated header line and a row per scene)"
        ) from None
    except pd.errors.ParserError as err:
        raise ConfigError(f"{path}: not a tab-separated sheet: {str(err).strip()}") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{path}: the scene sheet is not UTF-8 text") from None


def _check_columns(sheet: pd.DataFrame, schema: dict, path: str) -> None:
    columns, known = list(sheet.columns), list(schema["properties"])
    if any(re.search(r"\s", c.strip()) for c in columns):
        raise ConfigError(
            f"{path}: the scene sheet must be tab-separated; its header was read as {len(columns)} "
            f"column(s): {columns} (separate the columns with tabs, not spaces)"
        )
    problems = []
    for column in (c for c in columns if c not in known):
        close = difflib.get_close_matches(column, known, n=1)
        problems.append(f"unknown column {column!r}" + (f" (did you mean {close[0]}?)" if close else ""))
    missing = [c for c in schema.get("required", []) if c not in columns]
    if missing:
        problems.append(f"missing column(s) {', '.join(missing)}")
    if problems:
        raise ConfigError(
            f"{path}: " + "; ".join(problems) + f"; the columns are: {', '.join(known)} "
            f"(required: {', '.join(schema.get('required', []))})"
        )


def _row_problems(sheet: pd.DataFrame, schema: dict) -> list[str]:
    validator = Draft202012Validator(schema)
    problems = []
    for number, row in enumerate(sheet.to_dict("records"), start=1):
        for error in sorted(validator.iter_errors(row), key=lambda e: list(map(str, e.absolute_path))):
            column = ".".join(map(str, error.absolute_path))
            problems.append(f"row {number} (scene {row.get('scene', '')!r}): {column}: {error.message}")
    return problems


def _source_problems(sheet: pd.DataFrame, generated_root: str) -> list[str]:
    problems = []
    if sheet.scene.duplicated().any():
        problems.append(f"duplicated scene names: {sorted(set(sheet.scene[sheet.scene.duplicated()]))}")
    for row in sheet.itertuples():
        sources = [name for name in SOURCES if getattr(row, name)]
        if not sources:
            problems.append(f"scene {row.scene}: give a survey folder, a dji image folder, or synthetic: rgb|rgbt")
        if len(sources) > 1:
            problems.append(
                f"scene {row.scene}: give one of survey, dji, synthetic (got {sources}); synthetic and "
                f"dji scenes are written into {generated_root}/{row.scene}"
            )
        if row.format and not row.synthetic:
            problems.append(
                f"scene {row.scene}: format {row.format} is how a synthetic scene is written; leave it "
                "empty for a survey or dji folder"
            )
    return problems


def read_scene_sheet(
    path: str, schema_path: str | Path, generated_root: str, dji_root: str = "resources/dji"
) -> pd.DataFrame:
    """The sheet indexed by scene, missing columns at the schema's defaults; ``survey`` is where each scene's
    survey lies (``generated_root``/<scene> for synthetic and DJI scenes). A synthetic scene of format dji gets
    ``dji`` = ``dji_root``/<scene>, the folder it is written as (it keeps ``synthetic``, which says what to
    generate). Raises ConfigError naming the sheet."""
    schema = load_schema(schema_path)
    sheet = _read(str(path))
    _check_columns(sheet, schema, path)
    if sheet.empty:
        raise ConfigError(f"{path}: the scene sheet has a header but no scene rows (add a row per scene)")
    for column, spec in schema["properties"].items():
        if column not in sheet and "default" in spec:
            sheet[column] = spec["default"]
    problems = _row_problems(sheet, schema) or _source_problems(sheet, generated_root)
    if problems:
        raise ConfigError(f"{path}: " + "; ".join(problems))
    sheet["survey"] = [r.survey or f"{generated_root}/{r.scene}" for r in sheet.itertuples()]
    sheet["dji"] = [f"{dji_root}/{r.scene}" if r.format == "dji" else r.dji for r in sheet.itertuples()]
    return sheet.set_index("scene", drop=False)


def check_with_config(sheet: pd.DataFrame, config: dict, surveys_root: str, dji_root: str) -> list[str]:
    """What neither schema can see, checked at start-up: a taxonomy that does not load, a user's folder the
    workflow would write into or delete (project.ownership), a synthetic scene whose settings make no plan; raises
    ConfigError naming every problem. Returns the warnings: per-scene synthetic overrides no scene uses."""
    from segfly.base.taxonomy import Taxonomy, TaxonomyError
    from segfly.inputs.dji.cameras import table_problems
    from segfly.project.ownership import overlap_problems, owned_folders, user_paths
    from segfly.synth.config import SynthConfig

    synthetic = config.get("synthetic", {})
    generated = set(sheet.index[sheet.synthetic != ""])
    problems, warnings = [], []
    for name in (n for n in synthetic.get("scenes", {}) if n not in generated):
        # Said, not refused: a config layered over another sheet's (--configfile) holds that sheet's overrides.
        close = difflib.get_close_matches(str(name), sorted(generated), n=1)
        warnings.append(
            f"synthetic.scenes.{name}: no synthetic scene {name} in {config.get('scenes')}, so these overrides "
            "are not used" + (f" (did you mean {close[0]}?)" if close else "")
        )
    for name in sorted(generated):
        settings = {k: v for k, v in synthetic.items() if k != "scenes"}
        settings.update(synthetic.get("scenes", {}).get(name, {}))
        try:
            SynthConfig.from_dict({**settings, "seed": 0, "thermal": sheet.loc[name, "synthetic"] == "rgbt"})
        except ConfigError as err:
            problems.append(f"synthetic scene {name}: {err}")
    try:
        Taxonomy.load(config["taxonomy"])
    except TaxonomyError as err:
        problems.append(f"taxonomy: {err}")
    problems += table_problems(config.get("ingest", {}).get("cameras", {}), "ingest.cameras")
    problems += overlap_problems(user_paths(sheet, config), owned_folders(sheet, surveys_root, dji_root))
    if problems:
        raise ConfigError("\n".join(problems))
    return warnings

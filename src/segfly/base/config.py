"""The workflow configuration, checked at start-up before any job runs.

The schema (workflow/schemas/config.schema.yaml) lists every key the jobs read; a settings section has
exactly the fields of its dataclass (tests/base/test_config.py holds them equal). Every problem is named by
where it is (``reconstruction.mvs.scael``), an unknown key with the keys allowed there.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Iterable
from pathlib import Path

import yaml
from jsonschema import Draft202012Validator
from jsonschema.exceptions import ValidationError


class ConfigError(ValueError):
    """A configuration or scene sheet the workflow refuses; the message names the file and every problem."""


def load_schema(path: str | Path) -> dict:
    # libyaml where PyYAML has it: the schema is read at every Snakemake start
    return yaml.load(Path(path).read_text(), Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))


def _where(path) -> str:
    return ".".join(str(p) for p in path)


def unknown_keys(values: dict, allowed: Iterable[str], where: list) -> list[str]:
    """One line per key of ``values`` (the section at key path ``where``) that is not ``allowed``."""
    allowed = sorted(allowed)
    lines = []
    for key in sorted(set(values) - set(allowed), key=str):
        close = difflib.get_close_matches(str(key), allowed, n=1)
        hint = f" (did you mean {close[0]}?)" if close else ""
        place = f"in {_where(where)}" if where else "at the top level"
        lines.append(f"{_where([*where, key])}: unknown key{hint}; allowed {place}: {', '.join(allowed)}")
    return lines


def _describe(error: ValidationError) -> list[str]:
    where = list(error.absolute_path)
    if error.validator in ("oneOf", "anyOf") and "description" in error.schema:  # say what the choices are
        return [f"{_where(where) or 'top level'}: {error.instance!r} is none of: {error.schema['description']}"]
    if error.validator != "additionalProperties" or error.schema.get("additionalProperties") is not False:
        return [f"{_where(where) or 'top level'}: {error.message}"]
    return unknown_keys(error.instance, error.schema.get("properties", {}), where)


def non_finite(values, where: tuple = ()) -> list[str]:
    """One line per NaN or infinite number in ``values`` (nested mappings and lists), by key path: JSON Schema's
    bounds let NaN through (every comparison with it is false), and no setting means one."""
    if isinstance(values, float) and not math.isfinite(values):
        return [f"{_where(where) or 'top level'}: {values} is not a finite number"]
    if isinstance(values, dict):
        return [line for k, v in values.items() for line in non_finite(v, (*where, k))]
    if isinstance(values, list):
        return [line for i, v in enumerate(values) for line in non_finite(v, (*where, i))]
    return []


def config_problems(config: dict, schema: dict) -> list[str]:
    """Every way ``config`` breaks ``schema``, one line each, by key path."""
    errors = sorted(Draft202012Validator(schema).iter_errors(config), key=lambda e: [str(p) for p in e.absolute_path])
    return [line for error in errors for line in _describe(error)] + non_finite(config)


def check_config(config: dict, schema_path: str | Path, sources: Iterable[str] = ()) -> None:
    """Raise :class:`ConfigError` naming every problem of ``config``; ``sources``: the files it was read from."""
    problems = config_problems(config, load_schema(schema_path))
    if problems:
        origin = ", ".join(map(str, sources)) or "the configuration"
        raise ConfigError(f"{origin}: {len(problems)} problem(s) in the configuration:\n  " + "\n  ".join(problems))

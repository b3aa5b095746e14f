"""``config/README.md``, written from the schemas: every key of the configuration and every column of the scene
sheet with its type, default and description, so that the page and the checks at start-up cannot disagree
(tests/base/test_config.py holds the page equal to :func:`render`; ``make config-docs`` writes it)."""

from __future__ import annotations

import json
from pathlib import Path

from segfly.base.config import load_schema

HEADER = """# Configuration

Written from `workflow/schemas/config.schema.yaml` and `workflow/schemas/scenes.schema.yaml` by
`make config-docs`; a test holds it equal to them. `config/config.yaml` is checked against the schema at
start-up, before any job runs: an unknown key, a wrong type or a value out of bounds stops the run, named by
its key path. A key left out takes its default. `<name>` stands for a key of the user's choosing (a scene, a
class code).
"""


def _resolve(node: dict, schema: dict) -> dict:
    ref = node.get("$ref")
    if ref:
        target = schema
        for part in ref.removeprefix("#/").split("/"):
            target = target[part]
        return {**target, **{k: v for k, v in node.items() if k != "$ref"}}
    return node


def _type(node: dict) -> str:
    kind = node.get("type", "")
    kind = " or ".join(kind) if isinstance(kind, list) else kind
    if "enum" in node:
        kind = " \\| ".join(json.dumps(v) for v in node["enum"])
    if kind == "array" and isinstance(node.get("items"), dict) and node["items"].get("type"):
        kind = f"list of {node['items']['type']}"
    return kind or "any"


def _cell(text) -> str:
    return " ".join(str(text).split()).replace("|", "\\|")


def _default(node: dict) -> str:
    return json.dumps(node["default"]) if "default" in node and not isinstance(node["default"], dict) else ""


def _rows(node: dict, schema: dict, path: str, parent: dict | None = None) -> list[tuple[str, str, str, str]]:
    """(key path, type, default, description) of ``node``'s keys, depth first. A map whose values hold the
    fields of ``parent`` (synthetic.scenes.<scene>: the synthetic fields) is not spelt out again."""
    node, rows = _resolve(node, schema), []
    for key, sub in node.get("properties", {}).items():
        sub = _resolve(sub, schema)
        where = f"{path}.{key}" if path else key
        rows.append((where, _type(sub), _default(sub), _cell(sub.get("description", ""))))
        rows += _rows(sub, schema, where, node)
    values = (
        _resolve(node.get("additionalProperties") or {}, schema)
        if isinstance(node.get("additionalProperties"), dict)
        else {}
    )
    repeats = parent is not None and set(values.get("properties", {})) <= set(parent.get("properties", {}))
    if values.get("properties") and not repeats:
        rows += _rows(values, schema, f"{path}.<name>", node)
    return rows


def _table(rows) -> str:
    lines = ["| key | type | default | meaning |", "|---|---|---|---|"]
    lines += [f"| `{k}` | {t} | {f'`{d}`' if d else ''} | {m} |" for k, t, d, m in rows]
    return "\n".join(lines) + "\n"


def render(config_schema: str | Path, scenes_schema: str | Path) -> str:
    """The page: a section per top-level key of the configuration, then the scene sheet's columns."""
    schema, sheet = load_schema(config_schema), load_schema(scenes_schema)
    parts = [HEADER]
    for key, node in schema["properties"].items():
        node = _resolve(node, schema)
        parts.append(f"\n## `{key}`\n\n{_cell(node.get('description', ''))}\n")
        rows = _rows(node, schema, key)
        if rows:
            parts.append("\n" + _table(rows))
        else:  # a key of its own, no section
            parts.append(f"\n{_type(node)}" + (f", default `{_default(node)}`" if _default(node) else "") + "\n")
    columns = [
        (k, _type(v), json.dumps(v["default"]) if "default" in v else "", _cell(v.get("description", "")))
        for k, v in sheet["properties"].items()
    ]
    required = ", ".join(f"`{c}`" for c in sheet.get("required", []))
    parts.append(
        f"\n## The scene sheet (`config/scenes.tsv`)\n\nTab-separated, one row per scene; required: {required}.\n"
    )
    parts.append("\n" + _table(columns).replace("| key |", "| column |"))
    return "".join(parts)


def main() -> None:
    root = Path.cwd()
    page = render(root / "workflow/schemas/config.schema.yaml", root / "workflow/schemas/scenes.schema.yaml")
    (root / "config" / "README.md").write_text(page)


if __name__ == "__main__":
    main()

"""SegFly's published folder tree and how it loads (the markus-42/SegFly README, "Directory Structure")::

    <dataset>/<RGB|thermal>/<scene>/<alt>m/images/<frame>.<ext>     the survey's image, its own extension (.JPG)
    <dataset>/<RGB|thermal>/<scene>/<alt>m/labels/<frame>.png       8-bit SegFly class ids
    <dataset>/thermal/<scene>/<alt>m/RGB_aligned/<frame>.jpg        the RGB image registered to the thermal view
    <dataset>/<RGB|thermal>/<scene>/<alt>m/metadata.csv             file_name, label, RGB_aligned, scene, altitude,
                                                                    modality; paths relative to its folder

and ours beside it: ``<alt>m/confidence/<frame>.png``, each label's per-pixel confidence (8-bit, v / 255:
segfly.render.confidence.model; 255 on a manual label's classes), named in metadata.csv's last column ``confidence``
after SegFly's six (empty where a frame has none); ``<dataset>/README.md``, a dataset card whose YAML header
Hugging Face ``datasets`` reads (one config per modality), and ``<dataset>/<RGB|thermal>/metadata.parquet``, the
modality's index it loads. The card cannot point at SegFly's metadata.csv: the image-folder loader turns ``file_name``
and ``*_file_name`` columns into images, so ``label`` and ``RGB_aligned`` would stay strings. The index
has the same rows with ``label_file_name`` and ``RGB_aligned_file_name`` (paths relative to the
modality folder; null for RGB), and typed string columns, so an all-empty ``RGB_aligned`` still loads
as an image column (of ``None``).

Tables here use our modality names (``rgb``, ``thermal``) and paths relative to the modality folder
(``<scene>/<alt>m/images/<frame>.JPG``); the files written use SegFly's (``RGB``, ``thermal``) and theirs.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from segfly.base.io import atomic_output, write_csv, write_text

MODALITY_DIRS = {"rgb": "RGB", "thermal": "thermal"}
METADATA_COLUMNS = ["file_name", "label", "RGB_aligned", "scene", "altitude", "modality"]
OUR_COLUMNS = ["confidence"]  # after SegFly's, where the table has it
PATH_COLUMNS = ["file_name", "label", "RGB_aligned", "confidence"]
INDEX_NAME = "metadata.parquet"
INDEX_COLUMNS = {
    "file_name": "file_name",
    "label": "label_file_name",
    "RGB_aligned": "RGB_aligned_file_name",
    "confidence": "confidence_file_name",
}
CARD_FEATURES = [
    ("image", "image"),
    ("label", "image"),
    ("RGB_aligned", "image"),
    ("scene", "string"),
    ("altitude", "string"),
    ("modality", "string"),
]
OUR_CARD_FEATURES = [("confidence", "image")]


def _segfly_rows(table: pd.DataFrame) -> pd.DataFrame:
    rows = table[METADATA_COLUMNS + [c for c in OUR_COLUMNS if c in table.columns]].copy()
    rows["modality"] = rows.modality.map(lambda m: MODALITY_DIRS.get(m, m))
    return rows


def write_folder_metadata(table: pd.DataFrame, modality_dir: str | Path) -> list[Path]:
    """SegFly's ``<scene>/<alt>m/metadata.csv`` for each folder of ``table`` (paths made relative to it)."""
    written = []
    for (scene, altitude), rows in _segfly_rows(table).groupby(["scene", "altitude"], sort=True):
        prefix = f"{scene}/{altitude}/"
        rows = rows.copy()
        for column in (c for c in PATH_COLUMNS if c in rows.columns):
            rows[column] = rows[column].map(lambda p: p.removeprefix(prefix) if p else "")  # noqa: B023 (mapped here)
        path = Path(modality_dir) / scene / altitude / "metadata.csv"
        write_csv(path, rows)
        written.append(path)
    return written


def read_metadata(modality_dir: str | Path) -> pd.DataFrame:
    """Every ``<scene>/<alt>m/metadata.csv`` of a modality folder, paths made relative to that folder."""
    modality_dir = Path(modality_dir)
    paths = sorted(modality_dir.glob("*/*/metadata.csv"))
    if not paths:
        raise FileNotFoundError(
            f"{modality_dir}: no <scene>/<alt>m/metadata.csv; is {modality_dir.parent} a dataset in SegFly's layout?"
        )
    tables = []
    for path in paths:
        table = pd.read_csv(path, keep_default_na=False, dtype=str)
        missing = [c for c in METADATA_COLUMNS if c not in table.columns]
        if missing:
            raise ValueError(f"{path}: columns {missing} missing (SegFly's are {', '.join(METADATA_COLUMNS)})")
        folder = path.parent.relative_to(modality_dir).as_posix()
        for column in (c for c in PATH_COLUMNS if c in table.columns):
            table[column] = table[column].map(lambda p: f"{folder}/{p}" if p else "")  # noqa: B023 (mapped here)
        tables.append(table)
    return pd.concat(tables, ignore_index=True)


def write_index(table: pd.DataFrame, modality_dir: str | Path) -> Path:
    """``<modality>/metadata.parquet``: the modality's frames as Hugging Face's image-folder loader reads them."""
    rows = _segfly_rows(table).rename(columns=INDEX_COLUMNS)
    for column in ("RGB_aligned_file_name", "confidence_file_name"):
        if column in rows.columns:
            rows[column] = rows[column].map(lambda p: p or None)
    schema = pa.schema([(name, pa.string()) for name in rows.columns])
    path = Path(modality_dir) / INDEX_NAME
    with atomic_output(path) as tmp:
        pq.write_table(pa.Table.from_pandas(rows, schema=schema, preserve_index=False), tmp)
    return path


def dataset_card(table: pd.DataFrame) -> str:
    """README.md of the dataset folder: the YAML header ``datasets.load_dataset(folder, "RGB"|"thermal")``
    reads, then what the dataset holds."""
    configs = [(MODALITY_DIRS[m], rows) for m, rows in table.groupby("modality", sort=False) if len(rows)]
    configs.sort(key=lambda c: list(MODALITY_DIRS.values()).index(c[0]))
    yaml = ["---", "configs:"]
    for i, (name, _) in enumerate(configs):
        yaml += [
            f"- config_name: {name}",
            "  data_files:",
            "  - split: train",
            "    path:",
            f"    - {name}/{INDEX_NAME}",
            f"    - {name}/*/*/images/*",
        ] + (["  default: true"] if i == 0 else [])
    yaml.append("dataset_info:")
    for name, _ in configs:  # features only: `datasets` wants splits with num_bytes, known after loading
        yaml += [f"- config_name: {name}", "  features:"]
        features = CARD_FEATURES + (OUR_CARD_FEATURES if "confidence" in table.columns else [])
        yaml += [line for feature, dtype in features for line in (f"  - name: {feature}", f"    dtype: {dtype}")]
    yaml.append("---")
    counts = "\n".join(
        f"| {name} | {', '.join(sorted(rows.scene.unique()))} | {', '.join(_altitudes(rows))} | {len(rows)} |"
        for name, rows in configs
    )
    body = f"""
# Dataset in SegFly's layout

Built by segfly (the SegFly 2D-3D-2D paradigm) in the folder tree of SegFly's release: per modality,
scene and altitude `images/`, `labels/` (8-bit SegFly class ids), for thermal `RGB_aligned/`, and a
`metadata.csv` (`file_name, label, RGB_aligned, scene, altitude, modality`, paths relative to its folder).
Ours beside them: `confidence/` (each label's per-pixel confidence, 8-bit PNG, value v meaning v / 255, so that
pixels of confidence c were right about c of the time on the synthetic scenes; 255 on a manual label's
classes, 0 on unlabeled pixels), named in metadata.csv's last column `confidence`.

| config | scenes | altitudes | frames |
| :--- | :--- | :--- | ---: |
{counts}

```python
from datasets import load_dataset
thermal = load_dataset("path/to/this/folder", "thermal")["train"]
sample = thermal[0]  # image, label, RGB_aligned, confidence (images), scene, altitude, modality (strings)
```

`<modality>/{INDEX_NAME}` is the index this card's configs load (our addition to SegFly's tree: the same rows
as the folders' metadata.csv, with `label_file_name`, `RGB_aligned_file_name` and `confidence_file_name` so that
they load as images).
`statistics/` (splits, class frequencies, sample counts) and `pointclouds/` are ours as well.
"""
    return "\n".join(yaml) + "\n" + body


def _altitudes(rows: pd.DataFrame) -> list[str]:
    return sorted(rows.altitude.unique(), key=lambda a: float(a.removesuffix("m")))


def write_card(table: pd.DataFrame, root: str | Path) -> Path:
    """``<dataset>/README.md`` from the exported frames (atomically)."""
    path = Path(root) / "README.md"
    write_text(path, dataset_card(table))
    return path

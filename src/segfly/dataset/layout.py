"""SegFly's published folder tree and how it loads (the markus-42/SegFly README, "Directory Structure")::

    <dataset>/<RGB|thermal>/<scene>/<alt>m/images/<frame>.<ext>     the survey's image, its own extension (.JPG)
    <dataset>/<RGB|thermal>/<scene>/<alt>m/labels/<frame>.png       8-bit SegFly class ids
    <dataset>/thermal/<scene>/<alt>m/RGB_aligned/<frame>.jpg        the RGB image registered to the thermal view
    <dataset>/<RGB|thermal>/<scene>/<alt>m/metadata.csv             file_name, label, RGB_aligned, scene, altitude,
                                                                    modality; paths relative to its folder

and ours beside it: ``<alt>m/confidence/<frame>.png``, each label's per-pixel confidence (8-bit, v / 255:
segfly.render.confidence.model; 255 on a manual label's classes), named in metadata.csv's last column ``confidence``
after SegFly's six (empty where a frame has none); ``<dataset>/README.md``, a dataset card whose YAML header
Hugging Face ``datasets`` reads (one config per modality, a split per split of the scene sheet), the indices it
loads, ``<dataset>/<RGB|thermal>-<split>.parquet`` (at the root, so that an ImageFolder over ``RGB/`` sees
SegFly's metadata.csv files alone, as SegFly's download), and ``id2label.json`` / ``palette.json``. The card
cannot point at SegFly's metadata.csv: the image-folder loader turns ``file_name`` and ``*_file_name`` columns
into images, so ``label`` and ``RGB_aligned`` would stay strings. The indices have the same rows with
``label_file_name`` and ``RGB_aligned_file_name`` (paths relative to the dataset's root; null for RGB), and
typed string columns, so an all-empty ``RGB_aligned`` still loads as an image column (of ``None``).

Tables here use our modality names (``rgb``, ``thermal``) and paths relative to the modality folder
(``<scene>/<alt>m/images/<frame>.JPG``); the files written use SegFly's (``RGB``, ``thermal``) and theirs.
"""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from segfly.base.io import atomic_output, write_csv, write_text
from segfly.base.taxonomy import Taxonomy

MODALITY_DIRS = {"rgb": "RGB", "thermal": "thermal"}
METADATA_COLUMNS = ["file_name", "label", "RGB_aligned", "scene", "altitude", "modality"]
OUR_COLUMNS = ["confidence"]  # after SegFly's, where the table has it
PATH_COLUMNS = ["file_name", "label", "RGB_aligned", "confidence"]
# The scene sheet's split -> the split name Hugging Face users load (and the order the card lists them in)
HUB_SPLITS = {"train": "train", "val": "validation", "test": "test"}
CLASS_FILES = ("id2label.json", "palette.json")  # at the dataset's root: each id's class name and colour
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


def index_name(modality: str, split: str) -> str:
    """The root-level index of one modality's frames of one split (e.g. ``RGB-validation.parquet``)."""
    return f"{MODALITY_DIRS[modality]}-{HUB_SPLITS[split]}.parquet"


def index_names(splits) -> list[str]:
    """Every index a dataset of the sheet's ``splits`` has: each modality, each split (empty where no frame)."""
    return [index_name(m, s) for m in MODALITY_DIRS for s in HUB_SPLITS if s in set(splits)]


def write_indices(frames: pd.DataFrame, root: str | Path, splits) -> list[Path]:
    """``<dataset>/<RGB|thermal>-<split>.parquet`` for each modality and each of ``splits``: the frames (with
    their ``split`` column, from the scene sheet) as Hugging Face's image-folder loader reads them, paths
    relative to the dataset's root. Outside the modality folders, so that an ImageFolder over ``RGB/`` finds
    SegFly's metadata.csv files alone."""
    written = []
    for modality, folder in MODALITY_DIRS.items():
        for split in (s for s in HUB_SPLITS if s in set(splits)):
            rows = _segfly_rows(frames[(frames.modality == modality) & (frames.split == split)])
            rows = rows.rename(columns=INDEX_COLUMNS)
            for column in (c for c in INDEX_COLUMNS.values() if c in rows.columns):
                rows[column] = rows[column].map(lambda p: f"{folder}/{p}" if p else None)  # noqa: B023 (mapped here)
            schema = pa.schema([(name, pa.string()) for name in rows.columns])
            path = Path(root) / index_name(modality, split)
            with atomic_output(path) as tmp:
                pq.write_table(pa.Table.from_pandas(rows, schema=schema, preserve_index=False), tmp)
            written.append(path)
    return written


def class_files(taxonomy: Taxonomy) -> dict[str, dict]:
    """``id2label.json`` (every id a label uses: unlabeled and the SegFly classes, as the Hub's segmentation
    datasets name them) and ``palette.json`` (each id's colour, the previews' RGB)."""
    ids = [taxonomy.unlabeled_id, *taxonomy.segfly_ids]
    names = {str(i): taxonomy.name_of(i) for i in ids}
    return dict(zip(CLASS_FILES, (names, {str(i): [int(v) for v in taxonomy.color_lut[i]] for i in ids})))


def write_class_files(taxonomy: Taxonomy, root: str | Path) -> list[Path]:
    written = []
    for name, mapping in class_files(taxonomy).items():
        write_text(Path(root) / name, json.dumps(mapping, indent=2) + "\n")
        written.append(Path(root) / name)
    return written


def _configs(frames: pd.DataFrame) -> list[tuple[str, str, list[tuple[str, pd.DataFrame]]]]:
    """(modality, folder, [(split, rows)]) of each modality with frames, splits in train/val/test order."""
    out = []
    for modality, folder in MODALITY_DIRS.items():
        rows = frames[frames.modality == modality]
        splits = [(s, rows[rows.split == s]) for s in HUB_SPLITS if (rows.split == s).any()]
        if splits:
            out.append((modality, folder, splits))
    return out


def _card_yaml(frames: pd.DataFrame) -> list[str]:
    configs = _configs(frames)
    yaml = ["---", "configs:"]
    for i, (modality, folder, splits) in enumerate(configs):
        yaml += [f"- config_name: {folder}", "  data_files:"]
        for split, rows in splits:
            patterns = [f"{folder}/{scene}/*/images/*" for scene in sorted(rows.scene.unique())]
            yaml += [f"  - split: {HUB_SPLITS[split]}", "    path:", f"    - {index_name(modality, split)}"]
            yaml += [f"    - {p}" for p in patterns]
        yaml += ["  metadata_filenames:"] + [f"  - {index_name(modality, s)}" for s, _ in splits]
        yaml += ["  default: true"] if i == 0 else []
    yaml.append("dataset_info:")
    features = CARD_FEATURES + (OUR_CARD_FEATURES if "confidence" in frames.columns else [])
    for _, folder, _ in configs:  # features only: `datasets` wants splits with num_bytes, known after loading
        yaml += [f"- config_name: {folder}", "  features:"]
        yaml += [line for feature, dtype in features for line in (f"  - name: {feature}", f"    dtype: {dtype}")]
    return yaml + ["---"]


def _class_table(frequencies: pd.DataFrame, taxonomy: Taxonomy) -> str:
    """Each class's pixel share (%) per modality and split, the columns the card's configs and splits."""
    columns = [
        (m, s)
        for m in MODALITY_DIRS
        for s in HUB_SPLITS
        if ((frequencies.modality == m) & (frequencies.split == s)).any()
    ]
    share = frequencies.set_index(["modality", "split", "class"]).share_pct
    head = "| id | class | colour | " + " | ".join(f"{MODALITY_DIRS[m]} {HUB_SPLITS[s]} (%)" for m, s in columns) + " |"
    lines = [head, "| ---: | :--- | :--- |" + " ---: |" * len(columns)]
    for i in [taxonomy.unlabeled_id, *taxonomy.segfly_ids]:
        name, colour = taxonomy.name_of(i), "#" + "".join(f"{v:02x}" for v in taxonomy.color_lut[i])
        cells = [f"{share.get((m, s, name), 0.0):.2f}" for m, s in columns]
        lines.append(f"| {i} | {name} | `{colour}` | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def dataset_card(frames: pd.DataFrame, frequencies: pd.DataFrame, taxonomy: Taxonomy) -> str:
    """README.md of the dataset folder: the YAML header ``datasets.load_dataset(folder, "RGB"|"thermal")``
    reads (a config per modality, the scene sheet's splits), then what the dataset holds and its classes."""
    configs = _configs(frames)
    counts = "\n".join(
        f"| {folder} | {HUB_SPLITS[split]} | {', '.join(sorted(rows.scene.unique()))} | "
        f"{', '.join(_altitudes(rows))} | {len(rows)} |"
        for _, folder, splits in configs
        for split, rows in splits
    )
    first = configs[0][1] if configs else "RGB"
    body = f"""
# Dataset in SegFly's layout

Built by segfly (the SegFly 2D-3D-2D paradigm) in the folder tree of SegFly's release: per modality,
scene and altitude `images/`, `labels/` (8-bit SegFly class ids), for thermal `RGB_aligned/`, and a
`metadata.csv` (`file_name, label, RGB_aligned, scene, altitude, modality`, paths relative to its folder).
Ours beside them: `confidence/` (each label's per-pixel confidence, 8-bit PNG, value v meaning v / 255, so that
pixels of confidence c were right about c of the time on the synthetic scenes; 255 on a manual label's
classes, 0 on unlabeled pixels), named in metadata.csv's last column `confidence`.

| config | split | scenes | altitudes | frames |
| :--- | :--- | :--- | :--- | ---: |
{counts}

```python
from datasets import load_dataset

data = load_dataset("path/to/this/folder", "{first}")  # a DatasetDict of the splits above
sample = data[next(iter(data))][0]  # image, label, RGB_aligned, confidence (images); scene, altitude, modality
```

As SegFly's download: `load_dataset("imagefolder", data_dir="path/to/this/folder/RGB")` reads the folders'
metadata.csv files (one `train` split; `label` and `RGB_aligned` as paths).

## Classes

`label` holds these ids (`id2label.json`; colours in `palette.json`); each split's pixel share:

{{classes}}

`<RGB|thermal>-<split>.parquet` are the indices the configs load (ours: the rows of the folders' metadata.csv with
`label_file_name`, `RGB_aligned_file_name` and `confidence_file_name` so that they load as images).
`statistics/` (splits, class frequencies, sample counts) and `pointclouds/` are ours as well.
"""
    return "\n".join(_card_yaml(frames)) + "\n" + body.replace("{classes}", _class_table(frequencies, taxonomy))


def _altitudes(rows: pd.DataFrame) -> list[str]:
    return sorted(rows.altitude.unique(), key=lambda a: float(a.removesuffix("m")))


def write_card(frames: pd.DataFrame, frequencies: pd.DataFrame, taxonomy: Taxonomy, root: str | Path) -> Path:
    """``<dataset>/README.md`` from the exported frames with their splits (atomically)."""
    path = Path(root) / "README.md"
    write_text(path, dataset_card(frames, frequencies, taxonomy))
    return path

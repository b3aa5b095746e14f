"""A Hub-ready copy of an exported dataset (``segfly publish``): what ``huggingface-cli upload`` or a ``git push``
to a Hugging Face dataset repository would send, nothing uploaded.

    <out>/README.md                                     the dataset card: configs RGB / thermal, their splits
    <out>/<RGB|thermal>/<split>-NNNNN-of-MMMMM.parquet  the frames with their images embedded
    <out>/id2label.json, <out>/palette.json             each class id's name and colour
    <out>/croissant.json                                the MLCommons Croissant description of the shards

The shards are what ``datasets`` writes (``push_to_hub``): each image column a struct of the file's bytes and
its name, the features in the schema's ``huggingface`` metadata, so ``load_dataset`` decodes them as images and
the Hub's dataset viewer shows them. A shard holds at most ``SHARD_BYTES`` of files, and each row group
``ROW_GROUP_ROWS`` rows: the viewer reads a page of rows by row group, never a whole shard.
"""

from __future__ import annotations

import json
import logging
from datetime import date
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import yaml

from segfly import __version__
from segfly.base.io import atomic_folder, write_text
from segfly.base.progress import Progress
from segfly.dataset.layout import CARD_FEATURES, CLASS_FILES, MODALITY_DIRS, OUR_CARD_FEATURES

log = logging.getLogger(__name__)

SHARD_BYTES = 500 * 2**20  # push_to_hub's default max_shard_size: a shard downloads and streams in one piece
ROW_GROUP_ROWS = 100  # datasets' row group size for image datasets: a viewer page reads one group, not the shard
IMAGE_COLUMNS = {"image": "file_name", "label": "label_file_name", "RGB_aligned": "RGB_aligned_file_name"}
OUR_IMAGE_COLUMNS = {"confidence": "confidence_file_name"}
TEXT_COLUMNS = ("scene", "altitude", "modality")
CITATION = (  # the method the labels were built by; a dataset built from a user's flights cites its own source too
    "M. Gross, S. B. Matha, R. Song, V. Muthuveerappan et al., SegFly: A Dataset and 2D-3D-2D Paradigm for Aerial "
    "RGB-Thermal Semantic Segmentation at Scale"
)
_IMAGE = pa.struct([("bytes", pa.binary()), ("path", pa.string())])


class PublishError(ValueError):
    """A dataset folder that cannot be published, or an output folder that is not ours (names it and why)."""


def _is_published(out: Path) -> bool:
    """Whether ``out`` holds an earlier ``segfly publish`` copy and nothing else."""
    expected = {"README.md", "croissant.json", *CLASS_FILES, *MODALITY_DIRS.values()}
    return (out / "croissant.json").is_file() and {p.name for p in out.iterdir()} <= expected


def check_output_folder(out: str | Path, force: bool = False) -> None:
    """``out`` may be new, empty, an earlier copy of ours, or replaced with ``force``; anything else is refused,
    so that no folder of the user's is replaced by a copy of the dataset."""
    out = Path(out)
    if out.is_dir() and any(out.iterdir()) and not _is_published(out) and not force:
        raise PublishError(
            f"{out}: holds files segfly publish did not write: refusing to replace it "
            "(choose another folder, or pass --force to replace it and everything in it)"
        )


def _features(images: list[str]) -> dict:
    features = {name: {"_type": "Image"} for name in images}
    features.update({name: {"dtype": "string", "_type": "Value"} for name in TEXT_COLUMNS})
    order = [name for name, _ in CARD_FEATURES + OUR_CARD_FEATURES if name in features]
    return {name: features[name] for name in order}


def _schema(images: list[str]) -> pa.Schema:
    fields = [(name, _IMAGE if name in images else pa.string()) for name in _features(images)]
    meta = {"huggingface": json.dumps({"info": {"features": _features(images)}})}
    return pa.schema(fields, metadata=meta)


def _image_cell(root: Path, relative: str | None) -> dict | None:
    if not relative:
        return None
    path = root / relative
    return {"bytes": path.read_bytes(), "path": path.name}


def _shards(index: pd.DataFrame, root: Path, shard_bytes: int) -> list[pd.DataFrame]:
    """Consecutive rows cut where a shard's files would pass ``shard_bytes`` (at least one row a shard)."""
    columns = [c for c in (*IMAGE_COLUMNS.values(), *OUR_IMAGE_COLUMNS.values()) if c in index.columns]
    sizes = [sum((root / p).stat().st_size for p in row if p) for row in index[columns].itertuples(index=False)]
    shards, start, total = [], 0, 0
    for i, size in enumerate(sizes):
        if i > start and total + size > shard_bytes:
            shards.append(index.iloc[start:i])
            start, total = i, 0
        total += size
    if len(index):
        shards.append(index.iloc[start:])
    return shards


def _write_shard(rows: pd.DataFrame, root: Path, images: list[str], path: Path, row_group_rows: int) -> None:
    schema = _schema(images)
    columns = {**IMAGE_COLUMNS, **OUR_IMAGE_COLUMNS}
    with pq.ParquetWriter(path, schema) as writer:
        for start in range(0, len(rows), row_group_rows):
            part = rows.iloc[start : start + row_group_rows]
            arrays = [
                pa.array([_image_cell(root, p) for p in part[columns[name]]], _IMAGE)
                if name in images
                else pa.array(part[name].tolist(), pa.string())
                for name in schema.names
            ]
            writer.write_table(pa.Table.from_arrays(arrays, schema=schema), row_group_size=row_group_rows)


def _indices(root: Path) -> dict[str, dict[str, pd.DataFrame]]:
    """{config: {Hub split: index rows}} as the dataset's card lists them (the first path of each split's data
    files is its index): an index a build of another scene sheet left beside them is no part of this dataset."""
    card = root / "README.md"
    text = card.read_text() if card.exists() else ""
    if not text.startswith("---\n"):
        raise PublishError(f"{card}: no dataset card with configs; is {root} a dataset segfly exported?")
    out = {}
    for config in yaml.safe_load(text.split("\n---\n", 1)[0].removeprefix("---\n")).get("configs") or []:
        for entry in config["data_files"]:
            rows = pd.read_parquet(root / entry["path"][0])
            if len(rows):
                out.setdefault(config["config_name"], {})[entry["split"]] = rows.astype(object).where(
                    rows.notna(), None
                )
    if not out:
        raise PublishError(f"{card}: its configs list no frames; is {root} a dataset segfly exported?")
    return out


def _card(source_card: str, configs: dict[str, dict[str, list[str]]], images: dict[str, list[str]]) -> str:
    """The exported dataset's card with its YAML header pointed at the shards."""
    body = source_card.split("\n---\n", 1)[1] if source_card.startswith("---\n") else source_card
    yaml = ["---", "configs:"]
    for i, (config, splits) in enumerate(configs.items()):
        yaml += [f"- config_name: {config}", "  data_files:"]
        yaml += [line for split in splits for line in (f"  - split: {split}", f"    path: {config}/{split}-*.parquet")]
        yaml += ["  default: true"] if i == 0 else []
    yaml.append("dataset_info:")
    for config in configs:
        yaml += [f"- config_name: {config}", "  features:"]
        for name, feature in _features(images[config]).items():
            dtype = "image" if feature["_type"] == "Image" else feature["dtype"]
            yaml += [f"  - name: {name}", f"    dtype: {dtype}"]
    yaml.append("---")
    note = (
        "\nThis is the Hub copy (`segfly publish`): each config's splits are Parquet shards with the images embedded "
        "(`<config>/<split>-NNNNN-of-MMMMM.parquet`); `croissant.json` describes them for Croissant's loaders.\n"
    )
    return "\n".join(yaml) + "\n" + note + body


def croissant(
    name: str, configs: dict[str, dict[str, list[str]]], images: dict[str, list[str]], published: str
) -> dict:
    """The Croissant 1.0 description of the shards: a file set per config, a record set per config whose fields
    read the shards' columns (images from their bytes) and the split from each shard's name."""
    context = {  # Croissant 1.0's standard context (as mlcroissant writes it)
        "@language": "en",
        "@vocab": "https://schema.org/",
        "citeAs": "cr:citeAs",
        "column": "cr:column",
        "conformsTo": "dct:conformsTo",
        "cr": "http://mlcommons.org/croissant/",
        "rai": "http://mlcommons.org/croissant/RAI/",
        "data": {"@id": "cr:data", "@type": "@json"},
        "dataType": {"@id": "cr:dataType", "@type": "@vocab"},
        "dct": "http://purl.org/dc/terms/",
        "equivalentProperty": "cr:equivalentProperty",
        "examples": {"@id": "cr:examples", "@type": "@json"},
        "extract": "cr:extract",
        "field": "cr:field",
        "fileProperty": "cr:fileProperty",
        "fileObject": "cr:fileObject",
        "fileSet": "cr:fileSet",
        "format": "cr:format",
        "includes": "cr:includes",
        "isLiveDataset": "cr:isLiveDataset",
        "jsonPath": "cr:jsonPath",
        "key": "cr:key",
        "md5": "cr:md5",
        "parentField": "cr:parentField",
        "path": "cr:path",
        "recordSet": "cr:recordSet",
        "references": "cr:references",
        "regex": "cr:regex",
        "repeated": "cr:repeated",
        "replace": "cr:replace",
        "samplingRate": "cr:samplingRate",
        "sc": "https://schema.org/",
        "separator": "cr:separator",
        "source": "cr:source",
        "subField": "cr:subField",
        "transform": "cr:transform",
    }
    distribution, records = [], []
    for config in configs:
        files = f"parquet-{config}"
        distribution.append(
            {
                "@type": "cr:FileSet",
                "@id": files,
                "name": files,
                "description": f"The {config} config's Parquet shards.",
                "encodingFormat": "application/x-parquet",
                "includes": f"{config}/*.parquet",
            }
        )
        fields = []
        for column, feature in _features(images[config]).items():
            source = {"fileSet": {"@id": files}, "extract": {"column": column}}
            if feature["_type"] == "Image":
                source["transform"] = {"jsonPath": "bytes"}
            fields.append(
                {
                    "@type": "cr:Field",
                    "@id": f"{config}/{column}",
                    "name": column,
                    "dataType": "sc:ImageObject" if feature["_type"] == "Image" else "sc:Text",
                    "source": source,
                }
            )
        fields.append(
            {
                "@type": "cr:Field",
                "@id": f"{config}/split",
                "name": "split",
                "description": "The split, from the shard's name.",
                "dataType": "sc:Text",
                "source": {
                    "fileSet": {"@id": files},
                    "extract": {"fileProperty": "filename"},
                    "transform": {"regex": "^(train|validation|test)-\\d{5}-of-\\d{5}\\.parquet$"},
                },
            }
        )
        records.append({"@type": "cr:RecordSet", "@id": config, "name": config, "field": fields})
    return {
        "@context": context,
        "@type": "sc:Dataset",
        "name": name,
        "description": "Aerial RGB and RGB-thermal semantic segmentation: images with dense pseudo labels built by "
        "segfly (the SegFly 2D-3D-2D paradigm), in SegFly's classes.",
        "conformsTo": "http://mlcommons.org/croissant/1.0",
        "citeAs": CITATION,
        "datePublished": published,
        "version": __version__,
        "url": "https://huggingface.co/datasets",
        "distribution": distribution,
        "recordSet": records,
    }


def publish(
    dataset: str | Path,
    out: str | Path,
    name: str = "segfly-dataset",
    shard_bytes: int = SHARD_BYTES,
    row_group_rows: int = ROW_GROUP_ROWS,
) -> dict:
    """Writes the Hub-ready copy of the exported ``dataset`` to ``out`` (as a whole: a failed run leaves no
    half-written folder) and returns what it wrote: {config: {split: [shard names]}}."""
    root, out = Path(dataset), Path(out)
    indices = _indices(root)
    missing = [name for name in CLASS_FILES if not (root / name).exists()]
    if missing:
        raise PublishError(f"{root}: {', '.join(missing)} missing; rebuild the dataset's statistics")
    configs: dict[str, dict[str, list[str]]] = {}
    images: dict[str, list[str]] = {}
    total = sum(len(rows) for splits in indices.values() for rows in splits.values())
    progress = Progress("publish frames", total, log)
    with atomic_folder(out) as tmp:
        for config, splits in indices.items():
            frames = pd.concat(list(splits.values()))
            images[config] = list(IMAGE_COLUMNS) + [
                c for c, path in OUR_IMAGE_COLUMNS.items() if path in frames.columns and frames[path].notna().any()
            ]
            (tmp / config).mkdir(parents=True)
            for split, rows in splits.items():
                shards = _shards(rows, root, shard_bytes)
                names = [f"{split}-{i:05d}-of-{len(shards):05d}.parquet" for i in range(len(shards))]
                for shard, shard_name in zip(shards, names):
                    _write_shard(shard, root, images[config], tmp / config / shard_name, row_group_rows)
                    progress.step(len(shard))
                configs.setdefault(config, {})[split] = names
        card = (root / "README.md").read_text() if (root / "README.md").exists() else ""
        write_text(tmp / "README.md", _card(card, configs, images))
        for class_file in CLASS_FILES:
            write_text(tmp / class_file, (root / class_file).read_text())
        write_text(
            tmp / "croissant.json",
            json.dumps(croissant(name, configs, images, date.today().isoformat()), indent=2) + "\n",
        )
    log.info("published %d frames of %s to %s", total, root, out)
    return configs

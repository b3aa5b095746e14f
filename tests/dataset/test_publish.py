"""`segfly publish`: the Hub-ready copy of an export, loaded as its users load it: Hugging Face `datasets` over the
Parquet shards (splits, images decoded), and Croissant's loader over croissant.json (validated, records read)."""

import json
import os

import numpy as np
import pyarrow.parquet as pq
import pytest
from PIL import Image

os.environ["HF_DATASETS_OFFLINE"] = "1"  # before datasets is imported: no hub access, ever
import datasets  # noqa: E402
import mlcroissant as mlc  # noqa: E402

from segfly.cli import main  # noqa: E402
from segfly.dataset.publish import PublishError, check_output_folder, publish  # noqa: E402

pytest_plugins = ["support.exported"]  # the scene and its export (fixtures)


def test_the_copy_holds_the_card_the_classes_croissant_and_a_shard_per_split(exported, tmp_path):
    out, _ = exported
    configs = publish(out, tmp_path / "hub")
    assert configs == {
        "RGB": {"train": ["train-00000-of-00001.parquet"], "test": ["test-00000-of-00001.parquet"]},
        "thermal": {"train": ["train-00000-of-00001.parquet"], "test": ["test-00000-of-00001.parquet"]},
    }
    hub = tmp_path / "hub"
    assert sorted(p.name for p in hub.iterdir()) == [
        "README.md",
        "RGB",
        "croissant.json",
        "id2label.json",
        "palette.json",
        "thermal",
    ]
    assert (hub / "id2label.json").read_text() == (out / "id2label.json").read_text()
    card = (hub / "README.md").read_text()
    assert "  - split: test\n    path: thermal/test-*.parquet" in card and "## Classes" in card


def test_an_index_the_card_does_not_list_is_left_out(exported, tmp_path):
    """A build of another sheet left RGB-validation.parquet behind: the card is what the dataset holds."""
    out, _ = exported
    (out / "RGB-validation.parquet").write_bytes((out / "RGB-train.parquet").read_bytes())
    assert set(publish(out, tmp_path / "hub")["RGB"]) == {"train", "test"}
    (out / "README.md").write_text("no card\n")
    with pytest.raises(PublishError, match="README.md: no dataset card with configs"):
        publish(out, tmp_path / "hub2")


def test_shards_and_row_groups_follow_their_limits(exported, tmp_path):
    out, _ = exported
    configs = publish(out, tmp_path / "hub", shard_bytes=1, row_group_rows=1)  # a shard a frame, a group a row
    assert configs["RGB"]["train"] == ["train-00000-of-00002.parquet", "train-00001-of-00002.parquet"]
    shard = pq.ParquetFile(tmp_path / "hub" / "RGB" / "train-00000-of-00002.parquet")
    assert shard.metadata.num_rows == 1 and shard.metadata.num_row_groups == 1
    features = json.loads(shard.schema_arrow.metadata[b"huggingface"])["info"]["features"]
    assert features["label"] == {"_type": "Image"} and features["scene"] == {"dtype": "string", "_type": "Value"}
    big = publish(out, tmp_path / "hub2", row_group_rows=1)["thermal"]["test"]
    assert pq.ParquetFile(tmp_path / "hub2" / "thermal" / big[0]).metadata.num_row_groups == 2


def test_datasets_loads_the_shards_with_the_sheets_splits_and_the_images(exported, tmp_path):
    out, stats = exported
    publish(out, tmp_path / "hub")
    for config, modality in (("RGB", "rgb"), ("thermal", "thermal")):
        data = datasets.load_dataset(str(tmp_path / "hub"), config, cache_dir=str(tmp_path / "cache" / config))
        assert set(data) == {"train", "test"}
        for split, part in data.items():
            rows = stats.frames[(stats.frames.modality == modality) & (stats.frames.split == split)]
            assert len(part) == len(rows) and set(part["scene"]) == set(rows.scene)
            sample = part[0]
            assert sample["label"].mode == "L" and isinstance(sample["image"], Image.Image)
            exported_label = Image.open(out / config / rows.label.iloc[0])
            assert np.array_equal(np.asarray(sample["label"]), np.asarray(exported_label))
            assert (sample["RGB_aligned"] is None) == (modality == "rgb")


def test_croissant_validates_and_its_records_read_the_shards(exported, tmp_path):
    out, stats = exported
    publish(out, tmp_path / "hub")
    dataset = mlc.Dataset(jsonld=tmp_path / "hub" / "croissant.json")  # raises on a description that fails
    records = list(dataset.records(record_set="thermal"))
    assert len(records) == (stats.frames.modality == "thermal").sum()
    text = [{k: v.decode() for k, v in r.items() if isinstance(v, bytes)} for r in records]  # sc:Text as bytes
    assert sorted(t["thermal/split"] for t in text) == ["test", "test", "train", "train"]
    assert {(t["thermal/scene"], t["thermal/split"]) for t in text} == {("demo", "test"), ("field", "train")}
    label = records[0]["thermal/label"]
    assert isinstance(label, Image.Image) and label.size == (2, 2)


def test_an_output_folder_of_the_users_is_refused_and_an_earlier_copy_replaced(exported, tmp_path):
    out, _ = exported
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep")
    with pytest.raises(PublishError, match="mine: holds files segfly publish did not write"):
        check_output_folder(mine)
    publish(out, tmp_path / "hub")
    check_output_folder(tmp_path / "hub")  # ours: replaced without --force
    check_output_folder(mine, force=True)
    assert (mine / "notes.txt").read_text() == "keep"  # the check alone changes nothing


def test_the_command_refuses_to_write_into_the_dataset(exported, capsys):
    out, _ = exported
    assert main(["publish", str(out), str(out / "hub")]) == 1
    assert "lies inside the input" in capsys.readouterr().err
    assert not (out / "hub").exists()

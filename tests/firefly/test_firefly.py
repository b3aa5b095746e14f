"""Firefly on the CPU with a tiny ViT: stages, frozen parts, checkpoints, the real ViT-B/16's size.

The dataset is the tiny synthetic survey written in SegFly's layout (true labels; RGB_aligned is the
RGB twin resized to the thermal frame, enough for the adaptation loss to have a target).
"""

import dataclasses
import os
import re
import shutil

import numpy as np
import pandas as pd
import pytest

torch = pytest.importorskip("torch")

from conftest import REPO  # noqa: E402

from segfly.base.io import read_image, write_image, write_label, write_yaml  # noqa: E402
from segfly.dataset.layout import write_folder_metadata  # noqa: E402
from segfly.firefly.data import SegFlyFrames, class_lut  # noqa: E402
from segfly.firefly.losses import dice_loss  # noqa: E402
from segfly.firefly.model import Firefly, load_model, parameter_counts, save_model  # noqa: E402
from segfly.firefly.pipeline import (  # noqa: E402
    FireflyConfig,
    adapt_rgbt,
    evaluate_firefly,
    finetune_thermal,
    train_fusion,
    train_rgb,
)
from segfly.firefly.train import TrainSettings, load_trainable  # noqa: E402
from segfly.firefly.vit import DinoV3, VitConfig, find_checkpoint, load_encoder  # noqa: E402
from segfly.inputs.manifest import scene_manifest  # noqa: E402
from segfly.synth import truth  # noqa: E402

SIZE = (64, 80)
IDS = (1, 2, 3, 4, 6, 7, 8, 9, 13, 14, 16, 17, 33, 34, 36)  # config/taxonomy.yaml's SegFly classes


@pytest.fixture(scope="module")
def dataset(tiny_survey, taxonomy, tmp_path_factory):
    """<root>/{RGB,thermal}/tiny/40m/{images,labels,RGB_aligned,metadata.csv}, statistics/."""
    root = tmp_path_factory.mktemp("segfly_dataset")
    frames = scene_manifest("tiny", tiny_survey, taxonomy, "train")
    rows = []
    for row in frames.itertuples(index=False):
        folder = "RGB" if row.modality == "rgb" else "thermal"
        image = f"tiny/40m/images/{row.frame_id}.png"
        label = f"tiny/40m/labels/{row.frame_id}.png"
        write_image(root / folder / image, read_image(row.image_path, grayscale=row.modality == "thermal"))
        write_label(root / folder / label, taxonomy.to_segfly(truth.read_label(tiny_survey, row.frame_id)))
        aligned = ""
        if row.modality == "thermal":
            twin = read_image(frames.set_index("frame_id").image_path[row.pair_id])
            aligned = f"tiny/40m/RGB_aligned/{row.frame_id}.png"
            write_image(root / folder / aligned, np.ascontiguousarray(twin[::2, ::2][: row.height, : row.width]))
        rows.append(
            {
                "file_name": image,
                "label": label,
                "RGB_aligned": aligned,
                "scene": "tiny",
                "altitude": "40m",
                "modality": row.modality,
                "frame_id": row.frame_id,
            }
        )
    table = pd.DataFrame(rows)
    splits = root / "statistics" / "splits"
    splits.mkdir(parents=True)
    for modality, folder in (("rgb", "RGB"), ("thermal", "thermal")):
        part = table[table.modality == modality]
        write_folder_metadata(part, root / folder)  # SegFly's <scene>/<alt>m/metadata.csv
        names = part.file_name.tolist()
        cut = 2 * len(names) // 3
        (splits / f"{folder}_train.txt").write_text("\n".join(names[:cut]) + "\n")
        for split in ("val", "test"):
            (splits / f"{folder}_{split}.txt").write_text("\n".join(names[cut:]) + "\n")
    table["label_source"] = ["manual" if i % 4 == 0 else "pseudo" for i in range(len(table))]
    table.to_parquet(root / "statistics" / "frames.parquet")
    write_yaml(root / "statistics" / "thermal_normalisation.yaml", {"mean": 0.5, "std": 0.15})
    return root


def tiny_config(**train) -> FireflyConfig:
    settings = {"epochs": 1, "batch_size": 4, "lr": 3e-3, "workers": 0, "amp": False, "device": "cpu", **train}
    return FireflyConfig(IDS, encoder="tiny", image_size=SIZE, train=TrainSettings(**settings))


def snapshot(module):
    return {k: v.detach().clone() for k, v in module.state_dict().items()}


def unchanged(before, module):
    return all(torch.equal(before[k], v) for k, v in module.state_dict().items())


def test_the_dinov3_vitb16_architecture_has_the_papers_parameter_counts():
    model = Firefly(DinoV3(VitConfig.vitb16()))
    counts = parameter_counts(model)
    assert counts["encoder"] == pytest.approx(85.6e6, rel=0.01)  # 85.67 M
    assert counts["head"] == pytest.approx(2.36e6, rel=0.01)  # 2.37 M
    assert counts["rein"] == pytest.approx(2.50e6, rel=0.01)  # 2.50 M
    with torch.no_grad():
        logits = model.rgb(torch.zeros(1, 3, 32, 48))
    assert logits.shape == (1, 15, 32, 48)


def test_the_class_ids_are_the_taxonomys(taxonomy):
    assert IDS == tuple(taxonomy.segfly_ids)


def test_dice_loss_is_zero_for_a_perfect_prediction_and_ignores_unlabeled():
    target = torch.tensor([[[0, 1], [2, 255]]])
    perfect = torch.nn.functional.one_hot(target.clamp(max=2), 3).permute(0, 3, 1, 2).float() * 50
    perfect[:, :, 1, 1] = torch.tensor([0.0, 0.0, 50.0])  # wrong at the ignored pixel: must not count
    assert float(dice_loss(perfect, target)) == pytest.approx(0.0, abs=1e-6)
    assert float(dice_loss(-perfect, target)) > 0.5
    assert class_lut(IDS)[np.array([0, 1, 5, 6, 36, 37])].tolist() == [255, 0, 255, 4, 14, 255]


def test_the_dataset_reads_the_segfly_layout_and_names_a_label_of_the_wrong_size(dataset):
    frames = SegFlyFrames(dataset, "thermal", "train", SIZE, IDS, with_aligned=True)
    sample = frames[0]
    assert sample["image"].shape == (3, *SIZE) and sample["aligned"].shape == (3, *SIZE)
    assert sample["full_target"].shape == (128, 160) and sample["target"].shape == SIZE
    manual = SegFlyFrames(dataset, "rgb", "train", SIZE, IDS, labels="manual")
    assert 0 < len(manual) < len(SegFlyFrames(dataset, "rgb", "train", SIZE, IDS))
    broken = dataset.parent / "broken"
    shutil.copytree(dataset, broken)
    label = broken / "RGB" / manual.frames.label.iloc[0]
    write_label(label, np.zeros((5, 5), np.uint8))
    with pytest.raises(ValueError, match=r"labels/rgb_40m_\d+\.png: label 5x5 px but its image .* is 320x240 px"):
        SegFlyFrames(broken, "rgb", "train", SIZE, IDS, labels="manual")[0]
    with pytest.raises(FileNotFoundError, match=r"RGB: no <scene>/<alt>m/metadata\.csv"):
        SegFlyFrames(broken / "nowhere", "rgb", "train", SIZE, IDS)


def test_a_missing_dinov3_checkpoint_says_what_to_put_where(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"weights not found at .*nothing\.pth\. Download dinov3_vitb16"):
        find_checkpoint(tmp_path / "nothing.pth")


def _losses(folder):
    return pd.read_csv(folder / "metrics.csv").train_loss.tolist()


def test_three_stages_train_what_they_should_and_leave_the_rgb_model_bit_identical(dataset, tmp_path, taxonomy):
    cfg = tiny_config(epochs=4)
    best = train_rgb(dataset, tmp_path / "rgb", cfg)
    assert best["epoch"] >= 1 and (tmp_path / "rgb" / "best.pt").exists()
    rgb_loss = _losses(tmp_path / "rgb")
    assert rgb_loss[-1] < rgb_loss[0]

    model = load_model(tmp_path / "rgb" / "model.pt")
    probe = SegFlyFrames(dataset, "rgb", "test", SIZE, IDS)[0]["image"][None]
    model.eval()
    with torch.no_grad():
        rgb_before = model.rgb(probe)
    encoder, rgb_head = snapshot(model.encoder), snapshot(model.rgb_head)

    adapt_rgbt(dataset, tmp_path / "rgb", tmp_path / "adapt", cfg)
    adapt_loss = _losses(tmp_path / "adapt")
    assert adapt_loss[-1] < adapt_loss[0]
    adapted = load_model(tmp_path / "adapt" / "model.pt")
    assert unchanged(encoder, adapted.encoder) and unchanged(rgb_head, adapted.rgb_head)
    assert not unchanged(snapshot(model.rein), adapted.rein)  # only Rein trained

    finetune_thermal(dataset, tmp_path / "adapt", tmp_path / "thermal", cfg, "adapted")
    thermal_loss = _losses(tmp_path / "thermal")
    assert thermal_loss[-1] < thermal_loss[0]
    final = load_model(tmp_path / "thermal" / "model.pt")
    assert unchanged(encoder, final.encoder) and unchanged(rgb_head, final.rgb_head)
    assert not unchanged(snapshot(adapted.rein), final.rein)
    final.eval()
    with torch.no_grad():
        assert torch.equal(final.rgb(probe), rgb_before)  # bit-identical RGB outputs

    finetune_thermal(dataset, tmp_path / "rgb", tmp_path / "pretrained", tiny_config(), "pretrained")
    tables = evaluate_firefly(
        dataset,
        {"pseudo": tmp_path / "rgb"},
        {"pretrained": tmp_path / "pretrained", "adapted": tmp_path / "thermal"},
        tmp_path / "evaluation",
        cfg,
        taxonomy,
    )
    assert tables["rgb"].evaluated_on.tolist() == ["manual GT", "manual GT", "SegFly-RGB", "SegFly-RGB"]
    assert tables["rgb"].train_labels.tolist() == ["pseudo", "majority class"] * 2
    assert tables["thermal"].regime.tolist() == ["pretrained", "adapted", "majority class"]
    assert ((tables["thermal"].accuracy > 0) & (tables["thermal"].accuracy <= 1)).all()
    assert "| adapted |" in (tmp_path / "evaluation" / "thermal.md").read_text()


def test_frozen_features_computed_once_train_as_an_encoder_run_every_step(dataset, tmp_path, monkeypatch):
    """TrainSettings.frozen_features (frozen.py): each stage that passes an input through the plain encoder trains
    on encodings computed once, with the losses and validation scores of the encoder run at every step."""
    calls = []
    forward = DinoV3.forward
    monkeypatch.setattr(DinoV3, "forward", lambda self, *a, **k: calls.append(1) or forward(self, *a, **k))

    def run(folder, **train):
        cfg = dataclasses.replace(tiny_config(epochs=2, **train), fusion=True)
        counts = {}
        for stage, train_stage in (
            ("rgb", lambda: train_rgb(dataset, folder / "rgb", cfg)),
            ("adapt", lambda: adapt_rgbt(dataset, folder / "rgb", folder / "adapt", cfg)),
            ("scratch", lambda: finetune_thermal(dataset, folder / "rgb", folder / "scratch", cfg, "scratch")),
            ("fusion", lambda: train_fusion(dataset, folder / "adapt", folder / "fusion", cfg)),
        ):
            calls.clear()
            train_stage()
            counts[stage] = len(calls)
        return {stage: pd.read_csv(folder / stage / "metrics.csv") for stage in counts}, counts

    plain, plain_calls = run(tmp_path / "plain")
    frozen, frozen_calls = run(tmp_path / "frozen", frozen_features=True)
    for stage in plain:
        for column in ("train_loss", "val_accuracy"):
            np.testing.assert_allclose(frozen[stage][column], plain[stage][column], rtol=1e-4, err_msg=stage)
    train = len(SegFlyFrames(dataset, "rgb", "train", SIZE, IDS))
    val = len(SegFlyFrames(dataset, "rgb", "val", SIZE, IDS))
    batches = -(-train // 4) + -(-val // 4)
    assert plain_calls["rgb"] == 2 * batches and frozen_calls["rgb"] == batches  # once, not every epoch
    assert frozen_calls["scratch"] < plain_calls["scratch"] and frozen_calls["fusion"] < plain_calls["fusion"]
    assert frozen_calls["adapt"] < plain_calls["adapt"]


def test_the_manual_regime_picks_its_epoch_on_manual_validation_labels(dataset, tmp_path, monkeypatch):
    from segfly.firefly import pipeline
    from segfly.firefly.data import dataset_frames

    validated_on = {}

    def run_stage(model, stage, train_set, val_set, *args):
        validated_on[stage] = list(val_set.frames.file_name)
        return {"fwmiou": 0.5, "accuracy": 0.5, "epoch": 1}

    monkeypatch.setattr(pipeline, "run_stage", run_stage)
    sizes = {}
    for labels in ("manual", "pseudo"):
        train_rgb(dataset, tmp_path / labels, tiny_config(), labels)
        assert validated_on["rgb"] == list(dataset_frames(dataset, "rgb", "val", labels).file_name)
        sizes[labels] = len(validated_on["rgb"])
    assert 0 < sizes["manual"] < sizes["pseudo"]


def test_a_checkpoint_reloads_to_identical_predictions_and_training_resumes(dataset, tmp_path):
    cfg = tiny_config(epochs=1, max_steps_per_epoch=2)
    train_rgb(dataset, tmp_path / "rgb", cfg)
    model = load_model(tmp_path / "rgb" / "model.pt")
    save_model(model, tmp_path / "copy.pt", None)
    again = load_model(tmp_path / "copy.pt")
    x = torch.randn(2, 3, *SIZE)
    model.eval(), again.eval()
    with torch.no_grad():
        assert torch.equal(model.rgb(x), again.rgb(x)) and torch.equal(model.thermal(x), again.thermal(x))

    adapt_rgbt(dataset, tmp_path / "rgb", tmp_path / "adapt", cfg)
    train_fusion(dataset, tmp_path / "adapt", tmp_path / "fusion", cfg)
    fused = load_model(tmp_path / "fusion" / "model.pt")
    assert fused.fusion_head is not None and fused.thermal_rein
    with torch.no_grad():
        assert fused.eval().fused(x, x).shape == (2, 15, *SIZE)

    longer = dataclasses.replace(cfg, train=dataclasses.replace(cfg.train, epochs=2))
    train_rgb(dataset, tmp_path / "rgb", longer)  # resumes after epoch 1: one more line, not two
    assert pd.read_csv(tmp_path / "rgb" / "metrics.csv").epoch.tolist() == [1, 2]
    by_stage = dataclasses.replace(longer, train=dataclasses.replace(longer.train, stage_epochs={"rgb": 3}))
    train_rgb(dataset, tmp_path / "rgb", by_stage)  # the RGB stage's own epochs: one more again
    assert pd.read_csv(tmp_path / "rgb" / "metrics.csv").epoch.tolist() == [1, 2, 3]
    assert by_stage.train.epochs_of("adapt") == 2
    with pytest.raises(ValueError, match=r"stage_epochs: unknown stage rbg \(stages: rgb, adapt, thermal, fusion\)"):
        TrainSettings(stage_epochs={"rbg": 3})


class _Planted:
    """What a malicious checkpoint holds: an object whose unpickling runs code (here: makes a folder)."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return os.mkdir, (self.marker,)


def test_a_checkpoint_holding_other_pickled_objects_is_refused_by_name_and_never_run(tmp_path):
    model = Firefly(load_encoder(VitConfig.tiny(), pretrained=False))
    save_model(model, tmp_path / "model.pt", None)
    saved = torch.load(tmp_path / "model.pt", weights_only=True)  # ours: tensors, dicts and primitives only
    marker = tmp_path / "code_ran"
    torch.save({**saved, "extra": _Planted(marker)}, tmp_path / "planted.pt")
    torch.save({"trainable": {}, "best": {}, "extra": _Planted(marker)}, tmp_path / "best.pt")
    refused = r"{}: refused: the checkpoint holds pickled objects beyond tensors, dicts and numbers .*posix\.mkdir"
    with pytest.raises(ValueError, match=refused.format(re.escape(str(tmp_path / "planted.pt")))):
        load_model(tmp_path / "planted.pt")
    with pytest.raises(ValueError, match=refused.format(re.escape(str(tmp_path / "best.pt")))):
        load_trainable(model, tmp_path / "best.pt")
    assert not marker.exists()
    (tmp_path / "cut.pt").write_bytes((tmp_path / "model.pt").read_bytes()[:500])
    with pytest.raises(ValueError, match=r"cut\.pt: not a readable PyTorch checkpoint \(truncated"):
        load_model(tmp_path / "cut.pt")


def test_the_command_line_trains_a_smoke_rgb_model_and_names_a_missing_start(dataset, tmp_path, capsys):
    from segfly.cli import main

    config = str(REPO / "config" / "config.yaml")
    assert (
        main(
            ["firefly", "rgb", "--dataset", str(dataset), "--out", str(tmp_path / "rgb"), "--smoke", "--config", config]
        )
        == 0
    )
    assert (tmp_path / "rgb" / "model.pt").exists() and len(pd.read_csv(tmp_path / "rgb" / "metrics.csv")) == 2
    assert (
        main(["firefly", "adapt", "--dataset", str(dataset), "--out", str(tmp_path / "adapt"), "--config", config]) == 1
    )
    assert "--from the previous stage's folder is needed" in capsys.readouterr().err

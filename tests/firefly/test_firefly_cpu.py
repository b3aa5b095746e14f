"""Firefly's CPU run: the stand-in encoder (masked patch reconstruction), the held-out thermal altitude,
the majority-class baseline, the run names and the tables over seeds. Tiny sizes only."""

import re

import numpy as np
import pandas as pd
import pytest

torch = pytest.importorskip("torch")

from test_firefly import IDS, SIZE, dataset, tiny_config  # noqa: E402,F401  (dataset: the module's fixture)

from segfly.base.config import ConfigError  # noqa: E402
from segfly.base.metrics import confusion, scores  # noqa: E402
from segfly.firefly.model import load_model, save_model  # noqa: E402
from segfly.firefly.pipeline import MAJORITY, FireflyConfig, _frames, majority_matrix  # noqa: E402
from segfly.firefly.seeds import directions, over_seeds  # noqa: E402
from segfly.firefly.standin import (  # noqa: E402
    PretrainSettings,
    block_mask,
    load_standin,
    patch_targets,
    pretrain_encoder,  # noqa: E402
)

TINY_PRETRAIN = PretrainSettings(
    embed_dim=32, depth=2, num_heads=2, patch_size=8, image_size=(32, 48), epochs=2, batch_size=6, mask_block=2
)


def test_block_masks_cover_the_ratio_in_whole_blocks():
    mask = block_mask(3, (8, 12), 4, 0.5, torch.Generator().manual_seed(0))
    assert mask.shape == (3, 96) and mask.sum(1).tolist() == [48, 48, 48]  # 3 of the 6 blocks of 16 tokens
    blocks = mask.view(3, 2, 4, 3, 4)
    assert torch.equal(blocks, blocks[:, :, :1, :, :1].expand_as(blocks))  # constant inside each block


def test_patch_targets_are_each_patch_normalised_in_unfold_order():
    images = torch.rand(2, 3, 8, 12)
    targets = patch_targets(images, 4)
    patch = images[1, :, 4:8, 8:12].reshape(-1)  # second row of patches, third column: token 1 * 3 + 2
    expected = (patch - patch.mean()) / (patch.var() + 1e-6).sqrt()
    assert targets.shape == (2, 6, 48) and torch.allclose(targets[1, 5], expected, atol=1e-5)


def test_the_standin_encoder_pretrains_without_labels_and_builds_firefly(dataset, tmp_path):  # noqa: F811
    last = pretrain_encoder(dataset, tmp_path / "encoder", TINY_PRETRAIN)
    history = pd.read_csv(tmp_path / "encoder" / "metrics.csv")
    assert history.epoch.tolist() == [1, 2] and history.loss.iloc[-1] < history.loss.iloc[0]
    assert last["loss"] == pytest.approx(history.loss.iloc[-1])
    checkpoint = str(tmp_path / "encoder" / "encoder.pt")
    cfg = FireflyConfig(IDS, encoder="standin", encoder_checkpoint=checkpoint, image_size=(32, 48))
    model = cfg.new_model()
    saved = torch.load(checkpoint, weights_only=True)
    assert model.encoder.cfg.embed_dim == 32 and all(
        torch.equal(v, saved["model"][k]) for k, v in model.encoder.state_dict().items()
    )
    with torch.no_grad():
        assert model.rgb(torch.zeros(1, 3, 32, 48)).shape == (1, 15, 32, 48)
    assert cfg.saved_checkpoint == checkpoint  # model.pt names the file; its weights are not copied in
    save_model(model, tmp_path / "model.pt", "elsewhere/encoder.pt")
    with pytest.raises(
        FileNotFoundError,
        match=r"model\.pt: its encoder's weights elsewhere/encoder\.pt are not "
        r"there \(a relative path is relative to the folder the run",
    ):
        load_model(tmp_path / "model.pt")


def test_a_missing_or_foreign_standin_checkpoint_is_named(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"nothing\.pt: no stand-in encoder; `snakemake -j2 firefly_cpu`"):
        load_standin(tmp_path / "nothing.pt")
    torch.save({"state": {}}, tmp_path / "other.pt")
    with pytest.raises(ValueError, match=r"other\.pt: not a stand-in encoder \(segfly\.firefly\.standin writes"):
        load_standin(tmp_path / "other.pt")
    with pytest.raises(ValueError, match=r"firefly\.encoder standin needs firefly\.encoder_checkpoint"):
        load_standin(None)


def test_the_held_out_altitude_splits_thermal_training_from_testing(dataset):  # noqa: F811
    cfg = FireflyConfig(IDS, encoder="tiny", image_size=SIZE, thermal_test_altitude="40m", cache_inputs=True)
    everything = _frames(dataset, "thermal", "train", tiny_config())
    assert len(_frames(dataset, "thermal", "train", cfg, training=True)) == 0  # the fixture flies 40 m only
    assert len(_frames(dataset, "thermal", "test", cfg)) == len(_frames(dataset, "thermal", "test", tiny_config()))
    other = FireflyConfig(IDS, encoder="tiny", image_size=SIZE, thermal_test_altitude="30m", cache_inputs=True)
    kept = _frames(dataset, "thermal", "train", other, training=True)
    assert len(kept) == len(everything) and len(_frames(dataset, "thermal", "test", other)) == 0
    assert "full_target" not in kept[0] and kept[0] is kept[0]  # in memory, without the full-size labels


def test_the_majority_baseline_predicts_one_class_everywhere():
    truth = np.array([[1, 1, 1, 2], [2, 3, 0, 1]], np.uint8)
    matrix = confusion(truth, np.full_like(truth, 2), IDS)  # any prediction: only the truth's counts are used
    majority = scores(majority_matrix(matrix, 0), IDS)  # index 0: class id 1
    assert majority.accuracy == pytest.approx(4 / 7)  # 4 of the 7 labelled pixels are class 1
    assert majority.iou[1] == pytest.approx(4 / 7) and majority.iou[2] == 0.0


def test_cpu_runs_take_their_overrides_and_seed_and_refuse_unknown_keys(taxonomy):
    section = {
        "encoder": "dinov3_vitb16",
        "train": {"lr": 1e-4, "epochs": 40},
        "cpu": {
            "seeds": [0, 1],
            "encoder": "standin",
            "encoder_checkpoint": "e.pt",
            "train": {"epochs": 3},
            "pretrain": {"epochs": 2},
            "thermal_test_altitude": "40m",
        },
    }
    cfg = FireflyConfig.from_workflow(section, "cpu-seed1", taxonomy)
    assert (cfg.encoder, cfg.encoder_checkpoint, cfg.thermal_test_altitude) == ("standin", "e.pt", "40m")
    assert (cfg.train.epochs, cfg.train.lr, cfg.train.seed, cfg.pretrain.epochs) == (3, 1e-4, 1, 2)
    assert FireflyConfig.from_workflow(section, "full", taxonomy).encoder == "dinov3_vitb16"
    section["cpu"]["pretrain"]["depht"] = 3
    with pytest.raises(ConfigError, match=re.escape("firefly.cpu.pretrain.depht: unknown key")):
        FireflyConfig.from_workflow(section, "cpu-seed0", taxonomy)


def _seed_tables():
    rgb = pd.DataFrame(
        {
            "train_labels": ["pseudo", MAJORITY] * 2,
            "evaluated_on": "SegFly-RGB",
            "accuracy": [0.90, 0.40, 0.88, 0.40],
            "fwmiou": [0.8, 0.2, 0.78, 0.2],
            "seed": [0, 0, 1, 1],
        }
    )
    thermal = pd.DataFrame(
        {
            "regime": ["scratch", "adapted", MAJORITY] * 2,
            "seed": [0] * 3 + [1] * 3,
            "accuracy": [0.60, 0.70, 0.4, 0.64, 0.69, 0.4],
            "fwmiou": [0.5, 0.52, 0.2, 0.5, 0.56, 0.2],
        }
    )
    return over_seeds(rgb, ["train_labels", "evaluated_on"]), over_seeds(thermal, ["regime"])


def test_tables_over_seeds_give_mean_and_spread_and_check_the_papers_directions():
    rgb, thermal = _seed_tables()
    head = rgb.set_index("train_labels").loc["pseudo"]
    assert head.accuracy == pytest.approx(0.89) and head.accuracy_spread == pytest.approx(0.02) and head.seeds == 2
    checks = directions(rgb, thermal).set_index("check")
    assert checks.loc["RGB head (pseudo labels) accuracy >= 0.85", "holds"]
    # accuracy: adapted 0.695 - scratch 0.62 = 0.075 > spread 0.04; FWmIoU: 0.04 margin < 0.04 spread
    assert checks.loc["thermal adapted - scratch accuracy > run-to-run spread", "holds"]
    assert not checks.loc["thermal adapted - scratch fwmiou > run-to-run spread", "holds"]
    assert (
        "+0.0750; spread 0.0400; majority class 0.4000"
        in checks.loc["thermal adapted - scratch accuracy > run-to-run spread", "figures"]
    )

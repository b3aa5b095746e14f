"""Firefly's use of the labels' confidence (issue 16 item 4): the Dice weighted by it or pixels below a threshold
dropped, on the CPU with the tiny ViT and a hand-made two-frame dataset in our export's layout."""

import numpy as np
import pandas as pd
import pytest

torch = pytest.importorskip("torch")

from segfly.base.io import write_image, write_label  # noqa: E402
from segfly.dataset.layout import write_folder_metadata  # noqa: E402
from segfly.firefly.data import IGNORE, SegFlyFrames  # noqa: E402
from segfly.firefly.losses import dice_loss  # noqa: E402
from segfly.firefly.pipeline import FireflyConfig, train_rgb  # noqa: E402
from segfly.firefly.train import TrainSettings, _loss  # noqa: E402

IDS = (1, 2, 3, 4, 6, 7, 8, 9, 13, 14, 16, 17, 33, 34, 36)
SIZE = (32, 48)


@pytest.fixture
def dataset(tmp_path):
    """RGB/demo/40m/{images,labels,confidence,metadata.csv} of two 32x48 frames, split lists for train and val:
    the left half of each label is confident (255), the right half not (51 = 0.2)."""
    rng = np.random.default_rng(0)
    rows = []
    for k in range(2):
        stem = f"f{k}"
        write_image(tmp_path / "RGB" / f"demo/40m/images/{stem}.png", rng.integers(0, 255, (*SIZE, 3), np.uint8))
        label = np.where(np.arange(SIZE[1]) < SIZE[1] // 2, 6, 1)[None].repeat(SIZE[0], 0).astype(np.uint8)
        write_label(tmp_path / "RGB" / f"demo/40m/labels/{stem}.png", label)
        confidence = np.where(np.arange(SIZE[1]) < SIZE[1] // 2, 255, 51)[None].repeat(SIZE[0], 0).astype(np.uint8)
        write_label(tmp_path / "RGB" / f"demo/40m/confidence/{stem}.png", confidence)
        rows.append(
            {
                "file_name": f"demo/40m/images/{stem}.png",
                "label": f"demo/40m/labels/{stem}.png",
                "RGB_aligned": "",
                "scene": "demo",
                "altitude": "40m",
                "modality": "rgb",
                "confidence": f"demo/40m/confidence/{stem}.png",
            }
        )
    write_folder_metadata(pd.DataFrame(rows), tmp_path / "RGB")
    (tmp_path / "statistics" / "splits").mkdir(parents=True)
    for split in ("train", "val"):
        (tmp_path / "statistics" / "splits" / f"RGB_{split}.txt").write_text(
            "demo/40m/images/f0.png\ndemo/40m/images/f1.png\n"
        )
    return tmp_path


def test_the_dataset_gives_each_label_its_confidence_and_names_frames_without(dataset):
    frames = SegFlyFrames(dataset, "rgb", "train", SIZE, IDS, confidence=True)
    sample = frames[0]
    assert sample["confidence"].shape == SIZE
    assert torch.allclose(sample["confidence"][:, : SIZE[1] // 2], torch.tensor(1.0))
    assert torch.allclose(sample["confidence"][:, SIZE[1] // 2 :], torch.tensor(0.2))
    assert "confidence" not in SegFlyFrames(dataset, "rgb", "train", SIZE, IDS)[0]  # off: not read
    metadata = dataset / "RGB" / "demo" / "40m" / "metadata.csv"
    table = pd.read_csv(metadata, keep_default_na=False)
    table.assign(confidence="").to_csv(metadata, index=False)
    with pytest.raises(
        ValueError,
        match=r"RGB: 2 frames have no confidence map \(e\.g\. \['demo/40m/images/f0.png'"
        r".*label_confidence needs a dataset exported by segfly",
    ):
        SegFlyFrames(dataset, "rgb", "train", SIZE, IDS, confidence=True)


def test_a_confidence_weight_of_zero_is_an_ignored_pixel_and_of_one_the_plain_dice():
    logits = torch.randn(2, 5, 6, 7)
    target = torch.randint(0, 5, (2, 6, 7))
    assert torch.allclose(dice_loss(logits, target, weight=torch.ones(2, 6, 7)), dice_loss(logits, target))
    weight = torch.ones(2, 6, 7)
    weight[:, :, 4:] = 0
    assert torch.allclose(
        dice_loss(logits, target, weight=weight), dice_loss(logits, target.masked_fill(weight == 0, IGNORE))
    )
    halved = weight * 0.5  # a uniform weight changes only the smoothing term's share
    assert not torch.allclose(dice_loss(logits, target, weight=halved), dice_loss(logits, target, weight=weight))


def test_the_loss_learns_nothing_from_pixels_the_settings_leave_out(dataset):
    """Gradients at the logits of the RGB stage's loss: with the confidence (threshold 0.5 drops the right half,
    weight counts it 0.2) against the plain Dice with the same pixels ignored or weighted by hand."""
    batch = next(
        iter(
            torch.utils.data.DataLoader(SegFlyFrames(dataset, "rgb", "train", SIZE, IDS, confidence=True), batch_size=2)
        )
    )
    target, confidence = batch["target"], batch["confidence"]
    logits = torch.randn(2, len(IDS), *SIZE, generator=torch.Generator().manual_seed(0)).requires_grad_()

    class FixedHead:  # the model's forward, fixed: the loss alone is compared
        def rgb(self, image, size=None):
            return logits

    def gradient(loss):
        logits.grad = None
        loss.backward()
        return logits.grad.clone()

    def ours(**settings):
        return gradient(_loss(FixedHead(), "rgb", batch, torch.device("cpu"), TrainSettings(device="cpu", **settings)))

    plain = gradient(dice_loss(logits, target))
    dropped = ours(label_confidence="threshold", min_confidence=0.5)
    assert torch.allclose(dropped, gradient(dice_loss(logits, target.masked_fill(confidence < 0.5, IGNORE))))
    assert (dropped[..., SIZE[1] // 2 :] == 0).all() and not torch.allclose(dropped, plain)
    weighted = ours(label_confidence="weight")
    assert torch.allclose(weighted, gradient(dice_loss(logits, target, weight=confidence)))
    assert not torch.allclose(weighted, plain) and not torch.allclose(weighted, dropped)
    assert torch.allclose(ours(), plain)  # off: every pixel as it is


def test_rgb_training_with_a_confidence_threshold_runs_on_the_cpu(dataset, tmp_path):
    train = TrainSettings(
        epochs=1, batch_size=2, workers=0, amp=False, device="cpu", label_confidence="threshold", max_steps_per_epoch=1
    )
    best = train_rgb(dataset, tmp_path / "rgb", FireflyConfig(IDS, encoder="tiny", image_size=SIZE, train=train))
    assert best["epoch"] == 1 and 0 <= best["accuracy"] <= 1
    assert (tmp_path / "rgb" / "model.pt").is_file()


def test_an_unknown_confidence_mode_is_named():
    with pytest.raises(
        ValueError,
        match=r"firefly train\.label_confidence must be off, weight or threshold, "
        r"not 'soft'",
    ):
        TrainSettings(label_confidence="soft")

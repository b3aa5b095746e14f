"""The three Firefly stages (paper, supplement "Firefly Method Details") and their training loop.

(i)   rgb:      RGB images, only ``rgb_head`` trains (Dice).
(ii)  adapt:    registered pairs, no labels: thermal through encoder + Rein, RGB_aligned through the
              plain encoder; per-layer MSE + KL; only ``rein`` trains. Validation: the RGB head on
              the adapted thermal features (what the alignment is for).
(iii) thermal:  ``thermal_head`` (a copy of the RGB head, or fresh for the from-scratch regime) and,
              where the thermal branch uses them, ``rein`` train on thermal labels (Dice).
The encoder and the RGB head never change after stage (i): their parameters are frozen and the
RGB path does not pass through Rein, so the RGB model's outputs stay bit-identical.

Every epoch writes ``last.pt`` (trainable weights, optimizer, scaler, epoch) and a line of
``metrics.csv``; the epoch with the best validation FWmIoU is kept as ``best.pt``. A rerun resumes
from ``last.pt``; a finished stage returns at once.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from pathlib import Path

import numpy as np
import pandas as pd
import torch
from torch.utils.data import DataLoader

from segfly.base.io import atomic_output, write_csv
from segfly.base.metrics import confusion, scores
from segfly.base.progress import Progress
from segfly.firefly.checkpoint import read_checkpoint
from segfly.firefly.data import IGNORE
from segfly.firefly.frozen import FrozenFeatures, frozen_encodings
from segfly.firefly.losses import dice_loss, feature_alignment_loss
from segfly.firefly.model import Firefly

log = logging.getLogger(__name__)


@dataclasses.dataclass
class TrainSettings:
    epochs: int = 40
    batch_size: int = 16
    lr: float = 1e-4
    betas: tuple[float, float] = (0.9, 0.99)
    weight_decay: float = 0.01  # AdamW's default
    amp: bool = True  # fp16 mixed precision where a CUDA device is used
    max_steps_per_epoch: int | None = None  # smoke runs: stop an epoch early
    workers: int = 2
    seed: int = 0
    device: str = "auto"
    label_confidence: str = "off"  # weight: Dice counts each pixel by its confidence; threshold: drops
    min_confidence: float = 0.5  # pixels of confidence below min_confidence; off: the labels as they are
    stage_epochs: dict = dataclasses.field(default_factory=dict)  # stage (STAGES) -> its epochs, where not `epochs`
    frozen_features: bool = False  # the frozen encoder's outputs computed once per stage, kept in memory (frozen.py)

    def __post_init__(self):
        if self.label_confidence not in ("off", "weight", "threshold"):
            raise ValueError(
                f"firefly train.label_confidence must be off, weight or threshold, not {self.label_confidence!r}"
            )
        unknown = set(self.stage_epochs) - set(STAGES)
        if unknown:
            raise ValueError(
                f"firefly train.stage_epochs: unknown stage {', '.join(sorted(unknown))} (stages: {', '.join(STAGES)})"
            )

    def epochs_of(self, stage: str) -> int:
        return int(self.stage_epochs.get(stage, self.epochs))

    def torch_device(self) -> torch.device:
        if self.device == "auto":
            return torch.device("cuda" if torch.cuda.is_available() else "cpu")
        return torch.device(self.device)


STAGES = {
    # stage: (trainable module names, forward used for the labels or None)
    "rgb": (("rgb_head",), "rgb"),
    "adapt": (("rein",), None),
    "thermal": (("thermal_head", "rein"), "thermal"),
    "fusion": (("fusion_head", "rein"), "fused"),
}


def set_trainable(model: Firefly, names: tuple[str, ...]) -> list[torch.nn.Parameter]:
    """Freeze everything, then unfreeze ``names``; returns the parameters that train."""
    for p in model.parameters():
        p.requires_grad_(False)
    params = []
    for name in names:
        for p in getattr(model, name).parameters():
            p.requires_grad_(True)
            params.append(p)
    return params


def trainable_state(model: Firefly, names: tuple[str, ...]) -> dict:
    return {name: getattr(model, name).state_dict() for name in names}


def _forward(model: Firefly, how: str, batch: dict, device, size=None):
    image = batch["image"].to(device, non_blocking=True)
    given = {k: batch[k].to(device) for k in ("features", "aligned_features") if k in batch}  # FrozenFeatures
    if how == "fused":
        return model.fused(image, batch["aligned"].to(device, non_blocking=True), size, **given)
    return getattr(model, how)(image, size, **given)


@torch.no_grad()
def evaluate(model: Firefly, loader: DataLoader, how: str, device, class_ids) -> tuple[np.ndarray, int]:
    """Summed confusion matrix (over ``class_ids``) at the labels' full resolution, and the frame count."""
    model.eval()
    ids = np.asarray(class_ids, np.uint8)
    matrix, frames = 0, 0
    for batch in loader:
        full = batch["full_target"]
        with _autocast(device, True):
            logits = _forward(model, how, batch, device, size=full.shape[-2:])
        prediction = ids[logits.argmax(1).cpu().numpy()]
        index = full.numpy()
        truth = np.where(index == IGNORE, 0, ids[np.minimum(index, len(ids) - 1)])
        for t, p in zip(truth, prediction):
            matrix = matrix + confusion(t, p, class_ids)
            frames += 1
    return matrix, frames


def _autocast(device, amp: bool):
    return torch.autocast("cuda", dtype=torch.float16, enabled=amp and device.type == "cuda")


def _loader(dataset, settings: TrainSettings, shuffle: bool, seed: int = 0) -> DataLoader:
    generator = torch.Generator().manual_seed(seed)
    return DataLoader(
        dataset,
        batch_size=settings.batch_size,
        shuffle=shuffle,
        num_workers=settings.workers,
        generator=generator,
        drop_last=False,
        pin_memory=torch.cuda.is_available(),
    )


def _labels_by_confidence(batch: dict, settings: TrainSettings | None, device):
    """The target, and the per-pixel weight of the Dice (None: every pixel once) that ``settings`` ask for."""
    target = batch["target"].to(device, non_blocking=True)
    mode = settings.label_confidence if settings is not None else "off"
    if mode == "off":
        return target, None
    confidence = batch["confidence"].to(device, non_blocking=True)
    if mode == "threshold":
        return target.masked_fill(confidence < settings.min_confidence, IGNORE), None
    return target, confidence


def _loss(model: Firefly, stage: str, batch: dict, device, settings: TrainSettings | None = None) -> torch.Tensor:
    if stage == "adapt":
        thermal = batch["image"].to(device, non_blocking=True)
        if "aligned_layers" in batch:  # FrozenFeatures
            rgb_layers = [t.to(device) for t in batch["aligned_layers"]]
        else:
            with torch.no_grad():
                _, rgb_layers = model.encoder(batch["aligned"].to(device, non_blocking=True))
        _, thermal_layers = model.encoder(thermal, model.rein)
        return feature_alignment_loss(thermal_layers, rgb_layers)
    logits = _forward(model, STAGES[stage][1], batch, device)
    target, weight = _labels_by_confidence(batch, settings, device)
    return dice_loss(logits, target, weight=weight)


def run_stage(
    model: Firefly, stage: str, train_set, val_set, settings: TrainSettings, out_dir: str | Path, class_ids
) -> dict:
    """Train one stage into ``out_dir`` (resumable); returns its best validation scores."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    names = STAGES[stage][0]
    if stage in ("thermal", "fusion") and not model.thermal_rein:
        names = tuple(n for n in names if n != "rein")
    device = settings.torch_device()
    model.to(device)
    params = set_trainable(model, names)
    optimizer = torch.optim.AdamW(params, lr=settings.lr, betas=settings.betas, weight_decay=settings.weight_decay)
    scaler = torch.amp.GradScaler("cuda", enabled=settings.amp and device.type == "cuda")
    history, best, start_epoch = [], {"fwmiou": -1.0, "epoch": 0}, 0
    last = out_dir / "last.pt"
    if last.exists():
        state = _load_trainable(model, last)
        optimizer.load_state_dict(state["optimizer"])
        scaler.load_state_dict(state["scaler"])
        history, best, start_epoch = state["history"], state["best"], state["epoch"] + 1
        log.info("%s: resuming after epoch %d of %d", stage, start_epoch, settings.epochs_of(stage))
    if len(train_set) == 0:
        raise ValueError(f"{stage}: the training split has no frames")
    if settings.frozen_features and start_epoch < settings.epochs_of(stage):
        train_set, val_set = _with_frozen_features(model, stage, train_set, val_set, settings, device)
    check = "thermal_by_rgb_head" if stage == "adapt" else STAGES[stage][1]
    for epoch in range(start_epoch, settings.epochs_of(stage)):
        model.train()
        torch.manual_seed(settings.seed + epoch)
        loader = _loader(train_set, settings, shuffle=True, seed=settings.seed + epoch)
        steps = min(len(loader), settings.max_steps_per_epoch or len(loader))
        progress = Progress(f"{stage} epoch {epoch + 1}/{settings.epochs_of(stage)}", steps, log)
        losses, images, begin = [], 0, time.perf_counter()
        for step, batch in enumerate(loader):
            if step >= steps:
                break
            with _autocast(device, settings.amp):
                loss = _loss(model, stage, batch, device, settings)
            optimizer.zero_grad(set_to_none=True)
            scaler.scale(loss).backward()
            scaler.step(optimizer)
            scaler.update()
            losses.append(float(loss.detach()))
            images += len(batch["image"])
            progress.step()
        seconds = time.perf_counter() - begin
        row = {
            "epoch": epoch + 1,
            "train_loss": float(np.mean(losses)),
            "images_per_s": images / max(seconds, 1e-9),
            "seconds": seconds,
            "steps": steps,
        }
        if val_set is not None and len(val_set):
            matrix, _ = evaluate(model, _loader(val_set, settings, shuffle=False), check, device, class_ids)
            s = scores(matrix, class_ids)
            row.update(val_accuracy=s.accuracy, val_fwmiou=s.fwmiou)
        else:
            row.update(val_accuracy=float("nan"), val_fwmiou=float("nan"))
        history.append(row)
        log.info(
            "%s epoch %d: loss %.4f, val accuracy %.4f, val FWmIoU %.4f, %.1f images/s",
            stage,
            epoch + 1,
            row["train_loss"],
            row["val_accuracy"],
            row["val_fwmiou"],
            row["images_per_s"],
        )
        if not (row["val_fwmiou"] <= best["fwmiou"]):  # better, or no validation frames: the last epoch is kept
            best = {"fwmiou": row["val_fwmiou"], "accuracy": row["val_accuracy"], "epoch": epoch + 1}
            _save(out_dir / "best.pt", {"trainable": trainable_state(model, names), "best": best, "stage": stage})
        _save(
            last,
            {
                "trainable": trainable_state(model, names),
                "optimizer": optimizer.state_dict(),
                "scaler": scaler.state_dict(),
                "epoch": epoch,
                "history": history,
                "best": best,
            },
        )
        write_csv(out_dir / "metrics.csv", pd.DataFrame(history))
    load_trainable(model, out_dir / "best.pt")
    return best


def _with_frozen_features(model: Firefly, stage: str, train_set, val_set, settings: TrainSettings, device):
    """The training and validation sets with their frozen encodings precomputed (frozen.frozen_encodings)."""
    sets = []
    for dataset, validation in ((train_set, False), (val_set, True)):
        encodings = frozen_encodings(stage, model.thermal_rein, validation) if dataset is not None else ()
        what = "validation frames" if validation else "training frames"
        sets.append(
            FrozenFeatures(dataset, model.encoder, encodings, device, settings.batch_size, what)
            if encodings
            else dataset
        )
    return sets


def _save(path: Path, state: dict) -> None:
    with atomic_output(path) as tmp:
        torch.save(state, tmp)


def _load_trainable(model: Firefly, path: Path) -> dict:
    """The checkpoint at ``path``, its trained modules loaded into ``model``."""
    state = read_checkpoint(path, next(model.parameters()).device)
    for name, sub in state["trainable"].items():
        getattr(model, name).load_state_dict(sub)
    return state


def load_trainable(model: Firefly, path: str | Path) -> dict:
    """Load the weights a stage trained (its ``best.pt``) into ``model``; returns its best scores."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no checkpoint; run that stage first")
    return _load_trainable(model, path).get("best", {})

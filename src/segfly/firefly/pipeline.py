"""The Firefly stages as the workflow runs them: each reads the dataset (SegFly layout) and the
previous stage's ``model.pt``, trains, and writes ``model.pt``, ``metrics.csv``, ``report.md``.

Thermal regimes (the paper's Table 6): ``scratch`` (fresh thermal head, no Rein), ``pretrained``
(thermal head copied from the RGB head, no Rein), ``adapted`` (stage (ii)'s Rein, then the copied
head with Rein: Firefly-RGB-T). RGB regimes (Table 5): ``manual`` (the manually labelled frames
only) and ``pseudo`` (every frame of the split).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pandas as pd
import torch

from ..config import ConfigError, unknown_keys
from ..io import markdown_table, write_table, write_text
from ..metrics import scores
from ..taxonomy import Taxonomy
from .data import SegFlyFrames
from .model import Firefly, load_model, parameter_counts, save_model
from .train import TrainSettings, _loader, evaluate, run_stage
from .vit import VitConfig, find_checkpoint, load_encoder

THERMAL_REGIMES = ("scratch", "pretrained", "adapted")  # "fusion" (train_fusion) is evaluated beside them
# The workflow config's firefly section: FireflyConfig's fields, and what the workflow itself reads.
WORKFLOW_KEYS = ("enabled", "rgb_regimes", "thermal_regimes", "smoke")
SECTION_FIELDS = ("encoder", "encoder_checkpoint", "image_size", "thermal_train_split", "fusion", "evaluation_frames")


@dataclasses.dataclass
class FireflyConfig:
    class_ids: tuple[int, ...]               # the SegFly class ids, in order (taxonomy.segfly_classes)
    encoder: str = "dinov3_vitb16"          # or "tiny" (random weights; tests and the smoke target)
    encoder_checkpoint: str | None = None   # None: torch.hub's cache (see vit.find_checkpoint)
    image_size: tuple[int, int] = (448, 592)  # (h, w) of training inputs, multiples of 16
    thermal_train_split: str = "train"
    fusion: bool = False
    evaluation_frames: int | None = None    # test frames per table row (None: all; smoke runs use a few)
    train: TrainSettings = dataclasses.field(default_factory=TrainSettings)

    @classmethod
    def from_dict(cls, values: dict, taxonomy: Taxonomy) -> FireflyConfig:
        values = dict(values)
        train = TrainSettings(**values.pop("train", {}))
        if "image_size" in values:
            values["image_size"] = tuple(values["image_size"])
        return cls(class_ids=tuple(taxonomy.segfly_ids), train=train, **values)

    @classmethod
    def from_workflow(cls, section: dict, run: str, taxonomy: Taxonomy) -> FireflyConfig:
        """The config's ``firefly`` section for ``run`` (``full``, or ``smoke`` with its overrides). The workflow
        checks it at start-up; ``segfly firefly --config`` reads it alone, so unknown keys are refused here too."""
        train_fields = [f.name for f in dataclasses.fields(TrainSettings)]
        smoke = section.get("smoke", {})
        problems = (unknown_keys(section, [*SECTION_FIELDS, *WORKFLOW_KEYS, "train"], ["firefly"])
                    + unknown_keys(section.get("train", {}), train_fields, ["firefly", "train"])
                    + unknown_keys(smoke, [*SECTION_FIELDS, "train"], ["firefly", "smoke"])
                    + unknown_keys(smoke.get("train", {}), train_fields, ["firefly", "smoke", "train"]))
        if problems:
            raise ConfigError("; ".join(problems))
        values = {k: section[k] for k in SECTION_FIELDS if k in section}
        train = dict(section.get("train", {}))
        if run == "smoke":
            smoke = dict(section.get("smoke", {}))
            train.update(smoke.pop("train", {}))
            values.update(smoke)
        if "betas" in train:
            train["betas"] = tuple(train["betas"])
        return cls.from_dict({**values, "train": train}, taxonomy)

    def new_model(self) -> Firefly:
        if self.encoder == "tiny":
            torch.manual_seed(self.train.seed)
            return Firefly(load_encoder(VitConfig.tiny(), pretrained=False), fusion=self.fusion)
        if self.encoder != "dinov3_vitb16":
            raise ValueError(f"firefly.encoder must be dinov3_vitb16 or tiny, not {self.encoder!r}")
        return Firefly(load_encoder(VitConfig.vitb16(), self.encoder_checkpoint), fusion=self.fusion)

    @property
    def saved_checkpoint(self) -> str | None:
        """What save_model records for the encoder (None: its weights go into model.pt)."""
        return None if self.encoder == "tiny" else str(self.encoder_checkpoint or find_checkpoint(None))


def _frames(root, modality, split, cfg: FireflyConfig, labels="pseudo", aligned=False, limit=None,
            training=False) -> SegFlyFrames:
    """A split's frames; a ``training`` split with the labels' confidence where train.label_confidence uses it."""
    return SegFlyFrames(root, modality, split, cfg.image_size, cfg.class_ids, labels, with_aligned=aligned, limit=limit,
                        confidence=training and cfg.train.label_confidence != "off")


def _finish(model: Firefly, stage: str, best: dict, cfg: FireflyConfig, out_dir: Path) -> dict:
    save_model(model, out_dir / "model.pt", cfg.saved_checkpoint)
    counts = parameter_counts(model)
    table = pd.DataFrame([{"stage": stage, **best, **{f"params_{k}": v for k, v in counts.items()}}])
    write_text(out_dir / "report.md", f"# Firefly: {stage}\n\n" + markdown_table(table))
    return best


def train_rgb(root, out_dir, cfg: FireflyConfig, labels: str = "pseudo") -> dict:
    """Stage (i): the RGB head on RGB labels (``labels``: pseudo | manual), its best epoch chosen on the
    validation frames with the same labels (the manual regime never sees a pseudo label, as in Table 5)."""
    out_dir = Path(out_dir)
    model = cfg.new_model()
    best = run_stage(model, "rgb", _frames(root, "rgb", "train", cfg, labels, training=True),
                     _frames(root, "rgb", "val", cfg, labels), cfg.train, out_dir, cfg.class_ids)
    return _finish(model, f"rgb ({labels} labels)", best, cfg, out_dir)


def adapt_rgbt(root, rgb_dir, out_dir, cfg: FireflyConfig) -> dict:
    """Stage (ii): Rein aligns thermal features to the RGB ones on registered pairs (no labels)."""
    out_dir = Path(out_dir)
    model = load_model(Path(rgb_dir) / "model.pt", thermal_rein=True)
    pairs = _frames(root, "thermal", cfg.thermal_train_split, cfg, aligned=True)
    best = run_stage(model, "adapt", pairs, _frames(root, "thermal", "val", cfg), cfg.train, out_dir, cfg.class_ids)
    return _finish(model, "RGB-T adaptation", best, cfg, out_dir)


def finetune_thermal(root, init_dir, out_dir, cfg: FireflyConfig, regime: str = "adapted") -> dict:
    """Stage (iii) in one of THERMAL_REGIMES; ``init_dir`` is stage (ii)'s folder for ``adapted``,
    stage (i)'s otherwise."""
    if regime not in THERMAL_REGIMES:
        raise ValueError(f"thermal regime must be one of {THERMAL_REGIMES}, not {regime!r}")
    out_dir = Path(out_dir)
    model = load_model(Path(init_dir) / "model.pt", thermal_rein=regime == "adapted")
    if regime != "scratch":
        model.init_thermal_head()
    train = _frames(root, "thermal", cfg.thermal_train_split, cfg, training=True)
    best = run_stage(model, "thermal", train, _frames(root, "thermal", "val", cfg), cfg.train, out_dir, cfg.class_ids)
    return _finish(model, f"thermal ({regime})", best, cfg, out_dir)


def train_fusion(root, adapt_dir, out_dir, cfg: FireflyConfig) -> dict:
    """The fusion variant: RGB_aligned (plain encoder) and thermal (encoder + stage (ii)'s Rein)
    features concatenated before a new head; the head and Rein train on thermal labels."""
    out_dir = Path(out_dir)
    model = load_model(Path(adapt_dir) / "model.pt", thermal_rein=True, fusion=True)
    train = _frames(root, "thermal", cfg.thermal_train_split, cfg, aligned=True, training=True)
    best = run_stage(model, "fusion", train, _frames(root, "thermal", "val", cfg, aligned=True), cfg.train, out_dir,
                     cfg.class_ids)
    return _finish(model, "thermal (fusion)", best, cfg, out_dir)


def _score_rows(model, how, dataset, cfg: FireflyConfig, taxonomy: Taxonomy, **keys) -> dict:
    device = cfg.train.torch_device()
    model.to(device)
    loader = _loader(dataset, dataclasses.replace(cfg.train, batch_size=1), False)
    matrix, n = evaluate(model, loader, how, device, cfg.class_ids)
    s = scores(matrix, cfg.class_ids)
    iou = {f"iou_{taxonomy.name_of(i)}": s.iou[i] for i in cfg.class_ids}
    return {**keys, "frames": n, "accuracy": s.accuracy, "fwmiou": s.fwmiou, **iou}


def evaluate_firefly(root, rgb_dirs: dict, thermal_dirs: dict, out_dir, cfg: FireflyConfig,
                     taxonomy: Taxonomy) -> dict[str, pd.DataFrame]:
    """``rgb.{parquet,md}`` (Table 5: train regime x evaluation labels) and ``thermal.{parquet,md}``
    (Table 6: thermal regimes) on the test split."""
    out_dir = Path(out_dir)
    rows = []
    for regime, folder in rgb_dirs.items():
        model = load_model(Path(folder) / "model.pt")
        for labels, name in (("manual", "manual GT"), ("pseudo", "SegFly-RGB")):
            test = _frames(root, "rgb", "test", cfg, labels, limit=cfg.evaluation_frames)
            if len(test):
                rows.append(_score_rows(model, "rgb", test, cfg, taxonomy, train_labels=regime, evaluated_on=name))
    rgb = pd.DataFrame(rows)
    rows = []
    test = _frames(root, "thermal", "test", cfg, aligned="fusion" in thermal_dirs, limit=cfg.evaluation_frames)
    for regime, folder in thermal_dirs.items():
        model = load_model(Path(folder) / "model.pt")
        how = "fused" if regime == "fusion" else "thermal"
        rows.append(_score_rows(model, how, test, cfg, taxonomy, regime=regime))
    thermal = pd.DataFrame(rows)
    for name, table in (("rgb", rgb), ("thermal", thermal)):
        if not table.empty:
            write_table(out_dir / name, table)
    return {"rgb": rgb, "thermal": thermal}


STAGE_NAMES = ("rgb", "adapt", "thermal", "fusion", "evaluate")


def run_named(stage: str, root, out_dir, cfg: FireflyConfig, taxonomy: Taxonomy, previous=(),
              labels: str = "pseudo", regime: str = "adapted"):
    """One stage by name, as the CLI and the workflow call it. ``previous``: the folder the stage
    starts from, or for ``evaluate`` every model folder (``rgb_<labels>``, ``thermal_<regime>``)."""
    if stage == "rgb":
        return train_rgb(root, out_dir, cfg, labels)
    if stage == "evaluate":
        folders = [Path(f) for f in previous]
        rgb = {f.name.removeprefix("rgb_"): f for f in folders if f.name.startswith("rgb_")}
        thermal = {f.name.removeprefix("thermal_"): f for f in folders if f.name.startswith("thermal_")}
        return evaluate_firefly(root, rgb, thermal, out_dir, cfg, taxonomy)
    if stage not in STAGE_NAMES:
        raise ValueError(f"firefly stage must be one of {STAGE_NAMES}, not {stage!r}")
    if not previous:
        raise ValueError(f"firefly {stage}: the previous stage's folder is needed")
    start = previous[0]
    if stage == "adapt":
        return adapt_rgbt(root, start, out_dir, cfg)
    if stage == "fusion":
        return train_fusion(root, start, out_dir, cfg)
    return finetune_thermal(root, start, out_dir, cfg, regime)

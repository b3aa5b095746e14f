"""The Firefly stages as the workflow runs them: each reads the dataset (SegFly layout) and the
previous stage's ``model.pt``, trains, and writes ``model.pt``, ``metrics.csv``, ``report.md``.

Thermal regimes (the paper's Table 6): ``scratch`` (fresh thermal head, no Rein), ``pretrained``
(thermal head copied from the RGB head, no Rein), ``adapted`` (stage (ii)'s Rein, then the copied
head with Rein: Firefly-RGB-T). RGB regimes (Table 5): ``manual`` (the manually labelled frames
only) and ``pseudo`` (every frame of the split). Each table has a ``majority class`` row beside the
models: the most frequent class of the training labels predicted everywhere.

Runs (the workflow's ``{run}``): ``full`` (the section as it is), ``smoke`` and ``cpu`` (the section
with ``firefly.smoke`` / ``firefly.cpu`` over it), and ``cpu-seed<N>`` (``cpu`` with train.seed N).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pandas as pd
import torch

from segfly.base.config import ConfigError, unknown_keys
from segfly.base.io import markdown_table, write_table, write_text
from segfly.base.metrics import scores
from segfly.base.taxonomy import Taxonomy
from segfly.firefly.data import InMemory, SegFlyFrames, label_counts
from segfly.firefly.model import Firefly, load_model, parameter_counts, save_model
from segfly.firefly.standin import PretrainSettings, load_standin, pretrain_encoder
from segfly.firefly.train import TrainSettings, _loader, evaluate, run_stage
from segfly.firefly.vit import VitConfig, find_checkpoint, load_encoder

THERMAL_REGIMES = ("scratch", "pretrained", "adapted")  # "fusion" (train_fusion) is evaluated beside them
# The workflow config's firefly section: FireflyConfig's fields, and what the workflow itself reads.
WORKFLOW_KEYS = ("enabled", "rgb_regimes", "thermal_regimes", "smoke", "cpu")
SECTION_FIELDS = (
    "encoder",
    "encoder_checkpoint",
    "image_size",
    "thermal_train_split",
    "fusion",
    "evaluation_frames",
    "thermal_test_altitude",
    "cache_inputs",
)
RUN_OVERRIDES = ("smoke", "cpu")  # runs whose firefly.<run> section goes over the firefly section
ENCODERS = ("dinov3_vitb16", "standin", "tiny")
MAJORITY = "majority class"


@dataclasses.dataclass
class FireflyConfig:
    class_ids: tuple[int, ...]  # the SegFly class ids, in order (taxonomy.segfly_classes)
    encoder: str = "dinov3_vitb16"  # "standin" (segfly.firefly.standin's, CPU runs) or "tiny" (random)
    encoder_checkpoint: str | None = None  # None: torch.hub's cache (see vit.find_checkpoint)
    image_size: tuple[int, int] = (448, 592)  # (h, w) of training inputs, multiples of 16
    thermal_train_split: str = "train"
    fusion: bool = False
    evaluation_frames: int | None = None  # validation and test frames (None: all; smoke and cpu runs use a few)
    # Where the thermal training split is the test split (the demo: its one RGB-T scene is a test scene), the
    # frames at this altitude (e.g. "40m") are held out: validation and test use only them, training never.
    thermal_test_altitude: str | None = None
    cache_inputs: bool = False  # keep the training inputs in memory (small runs; data.InMemory)
    train: TrainSettings = dataclasses.field(default_factory=TrainSettings)
    pretrain: PretrainSettings = dataclasses.field(default_factory=PretrainSettings)  # the stand-in encoder's

    @classmethod
    def from_dict(cls, values: dict, taxonomy: Taxonomy) -> FireflyConfig:
        values = dict(values)
        train = TrainSettings(**values.pop("train", {}))
        pretrain = dict(values.pop("pretrain", {}))
        if "image_size" in pretrain:
            pretrain["image_size"] = tuple(pretrain["image_size"])
        if "image_size" in values:
            values["image_size"] = tuple(values["image_size"])
        return cls(class_ids=tuple(taxonomy.segfly_ids), train=train, pretrain=PretrainSettings(**pretrain), **values)

    @classmethod
    def from_workflow(cls, section: dict, run: str, taxonomy: Taxonomy) -> FireflyConfig:
        """The config's ``firefly`` section for ``run`` (``full``; ``smoke``, ``cpu`` or ``cpu-seed<N>`` with their
        overrides, see the module's docstring). The workflow checks it at start-up; ``segfly firefly --config``
        reads it alone, so unknown keys are refused here too."""
        train_fields = [f.name for f in dataclasses.fields(TrainSettings)]
        pretrain_fields = [f.name for f in dataclasses.fields(PretrainSettings)]
        problems = (
            unknown_keys(section, [*SECTION_FIELDS, *WORKFLOW_KEYS, "train", "pretrain"], ["firefly"])
            + unknown_keys(section.get("train", {}), train_fields, ["firefly", "train"])
            + unknown_keys(section.get("pretrain", {}), pretrain_fields, ["firefly", "pretrain"])
        )
        for name in RUN_OVERRIDES:
            part = section.get(name, {})
            extra = ["seeds"] if name == "cpu" else []
            problems += (
                unknown_keys(part, [*SECTION_FIELDS, "train", "pretrain", *extra], ["firefly", name])
                + unknown_keys(part.get("train", {}), train_fields, ["firefly", name, "train"])
                + unknown_keys(part.get("pretrain", {}), pretrain_fields, ["firefly", name, "pretrain"])
            )
        if problems:
            raise ConfigError("; ".join(problems))
        values = {k: section[k] for k in SECTION_FIELDS if k in section}
        train, pretrain = dict(section.get("train", {})), dict(section.get("pretrain", {}))
        base, _, seed = run.partition("-seed")
        if base in RUN_OVERRIDES:
            overrides = {k: v for k, v in section.get(base, {}).items() if k != "seeds"}
            train.update(overrides.pop("train", {}))
            pretrain.update(overrides.pop("pretrain", {}))
            values.update(overrides)
        if seed:
            train["seed"] = int(seed)
        if "betas" in train:
            train["betas"] = tuple(train["betas"])
        return cls.from_dict({**values, "train": train, "pretrain": pretrain}, taxonomy)

    def new_model(self) -> Firefly:
        if self.encoder not in ENCODERS:
            raise ValueError(f"firefly.encoder must be one of {', '.join(ENCODERS)}, not {self.encoder!r}")
        torch.manual_seed(self.train.seed)  # the heads' and Rein's initial weights
        if self.encoder == "tiny":
            return Firefly(load_encoder(VitConfig.tiny(), pretrained=False), fusion=self.fusion)
        if self.encoder == "standin":
            return Firefly(load_standin(self.encoder_checkpoint), fusion=self.fusion)
        return Firefly(load_encoder(VitConfig.vitb16(), self.encoder_checkpoint), fusion=self.fusion)

    @property
    def saved_checkpoint(self) -> str | None:
        """What save_model records for the encoder (None: its weights go into model.pt)."""
        return None if self.encoder == "tiny" else str(self.encoder_checkpoint or find_checkpoint(None))


def _frames(
    root, modality, split, cfg: FireflyConfig, labels="pseudo", aligned=False, limit=None, training=False
) -> SegFlyFrames:
    """A split's frames; a ``training`` split with the labels' confidence where train.label_confidence uses it,
    kept in memory where cfg.cache_inputs; thermal frames less (training) or only (else) cfg.thermal_test_altitude;
    validation and test frames at most cfg.evaluation_frames unless ``limit`` says."""
    if not training and limit is None:
        limit = cfg.evaluation_frames
    frames = SegFlyFrames(
        root,
        modality,
        split,
        cfg.image_size,
        cfg.class_ids,
        labels,
        with_aligned=aligned,
        limit=limit,
        confidence=training and cfg.train.label_confidence != "off",
        select=_held_out(cfg, training) if modality == "thermal" else None,
    )
    return InMemory(frames) if training and cfg.cache_inputs else frames


def _held_out(cfg: FireflyConfig, training: bool):
    altitude = cfg.thermal_test_altitude
    if altitude is None:
        return None
    return (lambda f: f.altitude != altitude) if training else (lambda f: f.altitude == altitude)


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
    best = run_stage(
        model,
        "rgb",
        _frames(root, "rgb", "train", cfg, labels, training=True),
        _frames(root, "rgb", "val", cfg, labels),
        cfg.train,
        out_dir,
        cfg.class_ids,
    )
    return _finish(model, f"rgb ({labels} labels)", best, cfg, out_dir)


def adapt_rgbt(root, rgb_dir, out_dir, cfg: FireflyConfig) -> dict:
    """Stage (ii): Rein aligns thermal features to the RGB ones on registered pairs (no labels)."""
    out_dir = Path(out_dir)
    model = load_model(Path(rgb_dir) / "model.pt", thermal_rein=True)
    pairs = _frames(root, "thermal", cfg.thermal_train_split, cfg, aligned=True, training=True)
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
    best = run_stage(
        model, "fusion", train, _frames(root, "thermal", "val", cfg, aligned=True), cfg.train, out_dir, cfg.class_ids
    )
    return _finish(model, "thermal (fusion)", best, cfg, out_dir)


def _confusion(model, how, dataset, cfg: FireflyConfig) -> tuple[np.ndarray, int]:
    device = cfg.train.torch_device()
    model.to(device)
    loader = _loader(dataset, dataclasses.replace(cfg.train, batch_size=1), False)
    return evaluate(model, loader, how, device, cfg.class_ids)


def _row(matrix, frames: int, cfg: FireflyConfig, taxonomy: Taxonomy, **keys) -> dict:
    s = scores(matrix, cfg.class_ids)
    iou = {f"iou_{taxonomy.name_of(i)}": s.iou[i] for i in cfg.class_ids}
    return {**keys, "frames": frames, "accuracy": s.accuracy, "fwmiou": s.fwmiou, **iou}


def majority_matrix(matrix: np.ndarray, index: int) -> np.ndarray:
    """The confusion matrix of predicting class ``index`` everywhere, on the pixels ``matrix`` counts."""
    majority = np.zeros_like(matrix)
    majority[index] = np.asarray(matrix).sum(axis=0)
    return majority


def _majority_index(root, modality, cfg: FireflyConfig, split: str) -> int:
    """The most frequent class (its index in class_ids) of the training labels (up to 200 frames, spread)."""
    frames = _frames(root, modality, split, cfg, limit=200)
    counts = label_counts(frames)
    if not counts.any():
        raise ValueError(f"{frames.folder}: the {split} split's labels hold no pixel of a SegFly class")
    return int(counts.argmax())


def _with_majority(rows: list[dict], matrix, frames, index, cfg, taxonomy, **keys) -> list[dict]:
    return rows + [_row(majority_matrix(matrix, index), frames, cfg, taxonomy, **keys)]


def evaluate_firefly(
    root, rgb_dirs: dict, thermal_dirs: dict, out_dir, cfg: FireflyConfig, taxonomy: Taxonomy
) -> dict[str, pd.DataFrame]:
    """``rgb.{parquet,md}`` (Table 5: train regime x evaluation labels) and ``thermal.{parquet,md}``
    (Table 6: thermal regimes) on the test split."""
    out_dir = Path(out_dir)
    rows, majority = [], {}
    for labels, name in (("manual", "manual GT"), ("pseudo", "SegFly-RGB")):
        test = _frames(root, "rgb", "test", cfg, labels, limit=cfg.evaluation_frames)
        if not len(test) or not rgb_dirs:
            continue
        for regime, folder in rgb_dirs.items():
            matrix, n = _confusion(load_model(Path(folder) / "model.pt"), "rgb", test, cfg)
            rows.append(_row(matrix, n, cfg, taxonomy, train_labels=regime, evaluated_on=name))
        index = majority.setdefault("rgb", _majority_index(root, "rgb", cfg, "train"))
        rows = _with_majority(rows, matrix, n, index, cfg, taxonomy, train_labels=MAJORITY, evaluated_on=name)
    rgb = pd.DataFrame(rows)
    rows = []
    test = _frames(root, "thermal", "test", cfg, aligned="fusion" in thermal_dirs, limit=cfg.evaluation_frames)
    for regime, folder in thermal_dirs.items():
        how = "fused" if regime == "fusion" else "thermal"
        matrix, n = _confusion(load_model(Path(folder) / "model.pt"), how, test, cfg)
        rows.append(_row(matrix, n, cfg, taxonomy, regime=regime))
    if rows:
        index = _majority_index(root, "thermal", cfg, cfg.thermal_train_split)
        rows = _with_majority(rows, matrix, n, index, cfg, taxonomy, regime=MAJORITY)
    thermal = pd.DataFrame(rows)
    for name, table in (("rgb", rgb), ("thermal", thermal)):
        if not table.empty:
            write_table(out_dir / name, table)
    return {"rgb": rgb, "thermal": thermal}


STAGE_NAMES = ("pretrain", "rgb", "adapt", "thermal", "fusion", "evaluate")


def run_named(
    stage: str,
    root,
    out_dir,
    cfg: FireflyConfig,
    taxonomy: Taxonomy,
    previous=(),
    labels: str = "pseudo",
    regime: str = "adapted",
):
    """One stage by name, as the CLI and the workflow call it. ``previous``: the folder the stage
    starts from, or for ``evaluate`` every model folder (``rgb_<labels>``, ``thermal_<regime>``)."""
    if stage == "pretrain":
        return pretrain_encoder(root, out_dir, cfg.pretrain)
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

"""Firefly: frozen encoder, point-wise MLP heads, thermal Rein adapters, and the fusion variant.

Heads run on the encoder's final patch features: three point-wise layers (1x1 convolutions) with
ReLU between them, per-class logits upsampled bilinearly to the label size. Hidden widths 1536 and
768 give 2.37 M parameters on ViT-B features (the paper: 2.36 M; its widths are not stated).
Which parts train is the stage's business (see ``train``); this module only wires them.
"""

from __future__ import annotations

import copy
import dataclasses
from pathlib import Path

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from segfly.base.io import atomic_output
from segfly.firefly.checkpoint import read_checkpoint
from segfly.firefly.rein import Rein
from segfly.firefly.vit import DinoV3, VitConfig, load_encoder

NUM_CLASSES = 15  # logits for SegFly ids 1..15 (index = id - 1); 0 = unlabeled is never a target


class MlpHead(nn.Module):
    def __init__(self, in_dim: int, hidden: tuple[int, int] = (1536, 768), classes: int = NUM_CLASSES):
        super().__init__()
        a, b = hidden
        self.layers = nn.Sequential(
            nn.Conv2d(in_dim, a, 1),
            nn.ReLU(inplace=True),
            nn.Conv2d(a, b, 1),
            nn.ReLU(inplace=True),
            nn.Conv2d(b, classes, 1),
        )

    def forward(self, features: Tensor, size: tuple[int, int]) -> Tensor:
        return F.interpolate(self.layers(features), size=size, mode="bilinear", align_corners=False)


def head_widths(cfg: VitConfig) -> tuple[int, int]:
    """(1536, 768) on ViT-B; scaled with the channel count for smaller encoders."""
    return 2 * cfg.embed_dim, cfg.embed_dim


class Firefly(nn.Module):
    """RGB branch: encoder + rgb_head. Thermal branch: encoder (+ rein where ``thermal_rein``) +
    thermal_head. Fusion: RGB_aligned through the plain encoder, thermal through encoder + Rein,
    features concatenated before ``fusion_head``. Every forward returns logits at ``size``
    (default: the input's size)."""

    def __init__(self, encoder: DinoV3, thermal_rein: bool = True, fusion: bool = False):
        super().__init__()
        cfg = encoder.cfg
        self.encoder = encoder
        self.thermal_rein, self.fusion = thermal_rein, fusion
        self.rgb_head = MlpHead(cfg.embed_dim, head_widths(cfg))
        self.rein = Rein(cfg.depth, cfg.embed_dim, cfg.patch_size)
        self.thermal_head = MlpHead(cfg.embed_dim, head_widths(cfg))
        self.fusion_head = MlpHead(2 * cfg.embed_dim, head_widths(cfg)) if fusion else None

    def rgb(self, images: Tensor, size=None, features: Tensor | None = None) -> Tensor:
        """``features``: the encoder's output of ``images`` where already at hand (frozen.FrozenFeatures)."""
        features = self.encoder(images)[0] if features is None else features
        return self.rgb_head(features, size or images.shape[-2:])

    def thermal_features(self, images: Tensor) -> Tensor:
        return self.encoder(images, self.rein if self.thermal_rein else None)[0]

    def thermal(self, images: Tensor, size=None, features: Tensor | None = None) -> Tensor:
        """``features``: the plain encoder's output of ``images`` (only without Rein, which trains)."""
        if features is not None and self.thermal_rein:
            raise ValueError("thermal features through Rein change as it trains: they cannot be given")
        features = self.thermal_features(images) if features is None else features
        return self.thermal_head(features, size or images.shape[-2:])

    def thermal_by_rgb_head(self, images: Tensor, size=None) -> Tensor:
        """Adapted thermal features read by the RGB head: how well stage (ii) aligned the domains."""
        return self.rgb_head(self.encoder(images, self.rein)[0], size or images.shape[-2:])

    def fused(self, thermal: Tensor, rgb_aligned: Tensor, size=None, aligned_features: Tensor | None = None) -> Tensor:
        if self.fusion_head is None:
            raise ValueError("this Firefly was built without the fusion head (fusion=False)")
        rgb = self.encoder(rgb_aligned)[0] if aligned_features is None else aligned_features
        features = torch.cat([rgb, self.thermal_features(thermal)], dim=1)
        return self.fusion_head(features, size or thermal.shape[-2:])

    def init_thermal_head(self) -> None:
        """Stage (iii) starts the thermal head as an exact copy of the trained RGB head."""
        self.thermal_head.load_state_dict(copy.deepcopy(self.rgb_head.state_dict()))


def save_model(model: Firefly, path: str | Path, encoder_checkpoint: str | None) -> None:
    """Everything needed to rebuild ``model``; the encoder's weights only when they are not the
    pretrained file ``encoder_checkpoint`` (random or tiny encoders: tests, smoke runs)."""
    state = {k: v for k, v in model.state_dict().items() if encoder_checkpoint is None or not k.startswith("encoder.")}
    with atomic_output(path) as tmp:
        torch.save(
            {
                "vit": dataclasses.asdict(model.encoder.cfg),
                "encoder_checkpoint": encoder_checkpoint,
                "thermal_rein": model.thermal_rein,
                "fusion": model.fusion,
                "state": state,
            },
            tmp,
        )


def load_model(path: str | Path, **changes) -> Firefly:
    """A model saved by :func:`save_model`; ``changes`` (thermal_rein, fusion) rebuild its branches."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no Firefly model; run the stage that writes it first")
    saved = read_checkpoint(path)
    cfg = VitConfig(**saved["vit"])
    weights = saved["encoder_checkpoint"]
    if weights is not None and not Path(weights).expanduser().is_file():
        raise FileNotFoundError(
            f"{path}: its encoder's weights {weights} are not there (a relative path is relative "
            "to the folder the run started in: run from there, or put the file back)"
        )
    encoder = load_encoder(cfg, weights, pretrained=weights is not None)
    options = {"thermal_rein": saved["thermal_rein"], "fusion": saved["fusion"], **changes}
    model = Firefly(encoder, **options)
    missing, unexpected = model.load_state_dict(saved["state"], strict=False)
    # a pretrained encoder comes from its own file; a fusion head added by ``changes`` starts fresh
    missing = [k for k in missing if not k.startswith(("encoder.", "fusion_head."))]
    if missing or unexpected:
        raise ValueError(f"{path}: does not match a Firefly (missing {missing[:5]}, unexpected {unexpected[:5]})")
    return model


def parameter_counts(model: Firefly) -> dict[str, int]:
    count = lambda m: sum(p.numel() for p in m.parameters())  # noqa: E731
    return {"encoder": count(model.encoder), "head": count(model.rgb_head), "rein": count(model.rein)}

"""Losses of the three stages: soft Dice on the labels, feature matching for RGB-T adaptation."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor

from segfly.firefly.data import IGNORE


def dice_loss(logits: Tensor, target: Tensor, smooth: float = 1.0, weight: Tensor | None = None) -> Tensor:
    """Multi-class soft Dice (Milletari et al. 2016), mean over classes; IGNORE pixels left out, each other
    pixel counted ``weight`` times (B, H, W) where given (0: as if IGNORE)."""
    classes = logits.shape[1]
    valid = (target != IGNORE).unsqueeze(1)
    if weight is not None:
        valid = valid * weight.unsqueeze(1).float()
    probs = torch.softmax(logits.float(), dim=1) * valid
    onehot = F.one_hot(target.clamp(max=classes - 1), classes).permute(0, 3, 1, 2).float() * valid
    dims = (0, 2, 3)
    intersection = (probs * onehot).sum(dims)
    union = probs.sum(dims) + onehot.sum(dims)
    return 1.0 - ((2 * intersection + smooth) / (union + smooth)).mean()


def feature_alignment_loss(thermal_layers: list[Tensor], rgb_layers: list[Tensor]) -> Tensor:
    """Mean over layers of MSE + KL(rgb || thermal) between the per-token channel distributions."""
    total = 0.0
    for t, r in zip(thermal_layers, rgb_layers):
        t, r = t.float(), r.float()
        kl = F.kl_div(F.log_softmax(t, dim=-1), F.log_softmax(r, dim=-1), log_target=True, reduction="batchmean")
        total = total + F.mse_loss(t, r) + kl / t.shape[1]
    return total / len(thermal_layers)

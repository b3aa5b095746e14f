"""A stand-in for the DINOv3 weights where they are not at hand (CPU runs, these machines): a small
ViT of the same class (``vit.DinoV3``: same forward, same parameter names), pretrained here on a
dataset's RGB training images, then frozen by Firefly exactly as it freezes DINOv3.

Objective: masked image modelling as in SimMIM (Xie et al., CVPR 2022), self-supervised like DINOv3's
own iBOT term and as cheap as a self-supervised objective gets on a CPU. Square blocks of patch
tokens (``mask_block`` tokens a side, ``mask_ratio`` of the tokens) are replaced by the encoder's
``mask_token``; a linear layer predicts every patch's pixels (normalised per patch, as MAE's targets)
from the final features, L1 loss on the masked patches plus ``visible_weight`` times the loss on the
visible ones, so the features of an unmasked image (what Firefly's heads read) also describe their
own patch. No labels are read. Random horizontal and vertical flips are the only augmentation.

The checkpoint (``encoder.pt``) holds ``{"model": state dict, "vit": VitConfig fields, "objective",
"images", "history"}``; ``firefly.encoder: standin`` with ``firefly.encoder_checkpoint`` naming it
builds Firefly on it.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from pathlib import Path

import numpy as np
import pandas as pd
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from segfly.base.io import atomic_output, read_image, write_csv
from segfly.dataset.layout import MODALITY_DIRS
from segfly.firefly.checkpoint import read_checkpoint
from segfly.firefly.data import IMAGENET_MEAN, IMAGENET_STD, dataset_frames, resize_image
from segfly.firefly.vit import DinoV3, VitConfig, load_encoder

log = logging.getLogger(__name__)
OBJECTIVE = "SimMIM masked patch reconstruction (L1, per-patch normalised pixels) on the RGB train split"


@dataclasses.dataclass
class PretrainSettings:
    embed_dim: int = 96
    depth: int = 4
    num_heads: int = 4
    patch_size: int = 8
    image_size: tuple[int, int] = (192, 256)  # (h, w), multiples of patch_size * mask_block
    epochs: int = 30
    batch_size: int = 16
    lr: float = 1e-3
    weight_decay: float = 0.05
    mask_ratio: float = 0.6
    mask_block: int = 4  # masked squares of mask_block x mask_block tokens
    visible_weight: float = 0.2
    seed: int = 0

    def vit(self) -> VitConfig:
        return VitConfig(
            embed_dim=self.embed_dim,
            depth=self.depth,
            num_heads=self.num_heads,
            patch_size=self.patch_size,
            storage_tokens=2,
            layerscale_init=0.1,
        )


def rgb_train_images(root: str | Path, size: tuple[int, int]) -> torch.Tensor:
    """(N, 3, h, w) uint8: the RGB train split's images, resized; the labels are not read."""
    frames = dataset_frames(root, "rgb", "train")
    if frames.empty:
        raise ValueError(f"{Path(root) / MODALITY_DIRS['rgb']}: the train split has no RGB frames to pretrain on")
    folder = Path(root) / MODALITY_DIRS["rgb"]
    images = [resize_image(read_image(folder / name), size) for name in frames.file_name]
    return torch.from_numpy(np.stack(images)).permute(0, 3, 1, 2).contiguous()


def block_mask(batch: int, grid: tuple[int, int], block: int, ratio: float, generator: torch.Generator) -> Tensor:
    """(B, h*w) bool, True = masked: ``ratio`` of the blocks of ``block`` x ``block`` tokens, chosen at random."""
    h, w = grid[0] // block, grid[1] // block
    keep = round(ratio * h * w)
    order = torch.rand(batch, h * w, generator=generator).argsort(dim=1)
    blocks = torch.zeros(batch, h * w, dtype=torch.bool)
    blocks.scatter_(1, order[:, :keep], True)
    blocks = blocks.view(batch, h, 1, w, 1).expand(batch, h, block, w, block)
    return blocks.reshape(batch, grid[0] * grid[1])


def patch_targets(images: Tensor, patch: int) -> Tensor:
    """(B, 3, H, W) -> (B, h*w, patch*patch*3), each patch normalised to zero mean, unit variance."""
    patches = F.unfold(images, kernel_size=patch, stride=patch).transpose(1, 2)
    mean, var = patches.mean(-1, keepdim=True), patches.var(-1, keepdim=True)
    return (patches - mean) / (var + 1e-6).sqrt()


def masked_features(encoder: DinoV3, images: Tensor, mask: Tensor) -> Tensor:
    """The encoder's final patch features (B, h*w, C) with the masked tokens' embeddings replaced by
    ``mask_token`` (the one change masked modelling makes to the forward)."""
    b = images.shape[0]
    p = encoder.cfg.patch_size
    h, w = images.shape[-2] // p, images.shape[-1] // p
    x = encoder.patch_embed(images).flatten(2).transpose(1, 2)
    x = torch.where(mask[..., None], encoder.mask_token.to(x.dtype).expand_as(x), x)
    x = torch.cat([encoder.cls_token.expand(b, -1, -1), encoder.storage_tokens.expand(b, -1, -1), x], dim=1)
    rope = encoder.rope_embed(h, w)
    for block in encoder.blocks:
        x = block(x, rope)
    return encoder.norm(x)[:, encoder.prefix_tokens :]


def reconstruction_loss(prediction: Tensor, target: Tensor, mask: Tensor, visible_weight: float) -> Tensor:
    error = (prediction - target).abs().mean(-1)
    masked = (error * mask).sum() / mask.sum().clamp(min=1)
    visible = (error * ~mask).sum() / (~mask).sum().clamp(min=1)
    return masked + visible_weight * visible


def _normalise(images: Tensor) -> Tensor:
    mean = torch.as_tensor(IMAGENET_MEAN, dtype=torch.float32).view(1, 3, 1, 1)
    std = torch.as_tensor(IMAGENET_STD, dtype=torch.float32).view(1, 3, 1, 1)
    return (images.float() / 255.0 - mean) / std


def pretrain_encoder(root: str | Path, out_dir: str | Path, settings: PretrainSettings | None = None) -> dict:
    """Pretrain a stand-in encoder on ``root``'s RGB train images; writes ``out_dir``/encoder.pt and
    metrics.csv. Returns the last epoch's figures."""
    out_dir, settings = Path(out_dir), settings or PretrainSettings()
    cfg = settings.vit()
    grid = (settings.image_size[0] // cfg.patch_size, settings.image_size[1] // cfg.patch_size)
    if any(n % settings.mask_block or n * cfg.patch_size != s for n, s in zip(grid, settings.image_size)):
        raise ValueError(
            f"stand-in image size {settings.image_size} must be a multiple of patch_size x mask_block "
            f"= {cfg.patch_size * settings.mask_block} px"
        )
    torch.manual_seed(settings.seed)
    generator = torch.Generator().manual_seed(settings.seed)
    images = rgb_train_images(root, settings.image_size)
    encoder = DinoV3(cfg)
    predictor = nn.Linear(cfg.embed_dim, cfg.patch_size**2 * 3)
    params = [*encoder.parameters(), *predictor.parameters()]
    optimizer = torch.optim.AdamW(params, lr=settings.lr, betas=(0.9, 0.95), weight_decay=settings.weight_decay)
    steps_per_epoch = math.ceil(len(images) / settings.batch_size)
    total = settings.epochs * steps_per_epoch
    warmup = max(1, total // 10)
    schedule = torch.optim.lr_scheduler.LambdaLR(  # linear warm-up, then cosine to zero
        optimizer, lambda s: min(1.0, (s + 1) / warmup) * 0.5 * (1 + math.cos(math.pi * min(s, total) / total))
    )
    history = []
    for epoch in range(settings.epochs):
        begin, losses = time.perf_counter(), []
        order = torch.randperm(len(images), generator=generator)
        for start in range(0, len(images), settings.batch_size):
            batch = _normalise(images[order[start : start + settings.batch_size]])
            flips = torch.rand(2, generator=generator) < 0.5
            dims = [d for d, flip in ((-1, flips[0]), (-2, flips[1])) if flip]
            batch = batch.flip(dims) if dims else batch
            mask = block_mask(len(batch), grid, settings.mask_block, settings.mask_ratio, generator)
            prediction = predictor(masked_features(encoder, batch, mask))
            loss = reconstruction_loss(prediction, patch_targets(batch, cfg.patch_size), mask, settings.visible_weight)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(params, 3.0)
            optimizer.step()
            schedule.step()
            losses.append(float(loss.detach()))
        history.append({"epoch": epoch + 1, "loss": float(np.mean(losses)), "seconds": time.perf_counter() - begin})
        log.info(
            "stand-in encoder epoch %d/%d: reconstruction loss %.4f (%.0f s)",
            epoch + 1,
            settings.epochs,
            history[-1]["loss"],
            history[-1]["seconds"],
        )
    with atomic_output(out_dir / "encoder.pt") as tmp:
        torch.save(
            {
                "model": encoder.state_dict(),
                "vit": dataclasses.asdict(cfg),
                "objective": OBJECTIVE,
                "images": len(images),
                "settings": _plain(dataclasses.asdict(settings)),
                "history": history,
            },
            tmp,
        )
    write_csv(out_dir / "metrics.csv", pd.DataFrame(history))
    return history[-1]


def _plain(values: dict) -> dict:
    return {k: list(v) if isinstance(v, tuple) else v for k, v in values.items()}


def load_standin(path: str | Path | None) -> DinoV3:
    """The stand-in encoder that :func:`pretrain_encoder` wrote to ``path``."""
    if not path:
        raise ValueError(
            "firefly.encoder standin needs firefly.encoder_checkpoint: the encoder.pt of the pretrain "
            "stage (`snakemake -j2 firefly_cpu` or `segfly firefly pretrain` writes it)"
        )
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(
            f"{path}: no stand-in encoder; `snakemake -j2 firefly_cpu` or "
            "`segfly firefly pretrain --dataset ... --out <folder>` writes <folder>/encoder.pt"
        )
    saved = read_checkpoint(path)
    if not isinstance(saved, dict) or not {"model", "vit"} <= saved.keys():
        raise ValueError(f"{path}: not a stand-in encoder (segfly.firefly.standin writes 'model' and 'vit' entries)")
    return load_encoder(VitConfig(**saved["vit"]), path)

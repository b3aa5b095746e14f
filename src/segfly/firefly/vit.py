"""The DINOv3 vision transformer (Simeoni et al. 2025), written so that the official checkpoints load.

Parameter and buffer names follow facebookresearch/dinov3 (``cls_token``, ``storage_tokens``,
``blocks.N.attn.qkv``, ``blocks.N.ls1.gamma``, ``rope_embed.periods``, ...), so
``dinov3_vitb16_pretrain_lvd1689m-*.pth`` loads with ``strict=True``. Architecture of ViT-B/16: 16 px
patches, 768 channels, 12 blocks of 12 heads, MLP ratio 4, LayerScale, one class token and 4 storage
(register) tokens, and axial rotary position embeddings (base 100, coordinates normalised per axis)
on the patch tokens only, so any image size that is a multiple of 16 works without interpolation.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from segfly.firefly.checkpoint import read_checkpoint

# The checkpoint's file name in the official release; looked up in torch.hub's cache.
DINOV3_VITB16_CHECKPOINT = "dinov3_vitb16_pretrain_lvd1689m-73cec8be.pth"


@dataclasses.dataclass(frozen=True)
class VitConfig:
    embed_dim: int = 768
    depth: int = 12
    num_heads: int = 12
    patch_size: int = 16
    ffn_ratio: float = 4.0
    storage_tokens: int = 4
    rope_base: float = 100.0
    layerscale_init: float = 1e-5

    @classmethod
    def vitb16(cls) -> VitConfig:
        return cls()

    @classmethod
    def tiny(cls) -> VitConfig:
        """A small ViT with the same structure, for CPU tests and the smoke target."""
        return cls(embed_dim=64, depth=4, num_heads=4, patch_size=16, storage_tokens=2)


class RopePositionEmbedding(nn.Module):
    """Axial RoPE: per head, a quarter of the channels rotate with the row, a quarter with the column."""

    def __init__(self, embed_dim: int, num_heads: int, base: float):
        super().__init__()
        head_dim = embed_dim // num_heads
        if head_dim % 4:
            raise ValueError(f"head dimension {head_dim} must be divisible by 4 for axial RoPE")
        periods = base ** (2 * torch.arange(head_dim // 4, dtype=torch.float32) / (head_dim // 2))
        self.register_buffer("periods", periods, persistent=True)

    def forward(self, height: int, width: int) -> tuple[Tensor, Tensor]:
        device = self.periods.device
        rows = torch.arange(0.5, height, device=device) / height
        cols = torch.arange(0.5, width, device=device) / width
        coords = torch.stack(torch.meshgrid(rows, cols, indexing="ij"), dim=-1).flatten(0, 1) * 2.0 - 1.0
        angles = (2 * math.pi * coords[:, :, None] / self.periods[None, None, :]).flatten(1, 2).tile(2)
        return torch.sin(angles), torch.cos(angles)


def _rotate_half(x: Tensor) -> Tensor:
    a, b = x.chunk(2, dim=-1)
    return torch.cat([-b, a], dim=-1)


class MaskedBiasLinear(nn.Linear):
    """DINOv3's qkv projection: the key bias is masked out (``bias_mask`` is NaN-initialised in the
    original and set to 1/0 by its checkpoints; we start it as the checkpoints have it)."""

    def __init__(self, in_features: int, out_features: int):
        super().__init__(in_features, out_features, bias=True)
        mask = torch.ones(out_features)
        mask[out_features // 3 : 2 * out_features // 3] = 0.0
        self.register_buffer("bias_mask", mask)

    def forward(self, x: Tensor) -> Tensor:
        return F.linear(x, self.weight, self.bias * self.bias_mask)


class Attention(nn.Module):
    def __init__(self, dim: int, num_heads: int):
        super().__init__()
        self.num_heads = num_heads
        self.qkv = MaskedBiasLinear(dim, dim * 3)
        self.proj = nn.Linear(dim, dim)

    def forward(self, x: Tensor, rope: tuple[Tensor, Tensor]) -> Tensor:
        b, n, c = x.shape
        q, k, v = self.qkv(x).reshape(b, n, 3, self.num_heads, c // self.num_heads).permute(2, 0, 3, 1, 4)
        sin, cos = rope
        prefix = n - sin.shape[0]  # class and storage tokens carry no position
        q = torch.cat([q[:, :, :prefix], q[:, :, prefix:] * cos + _rotate_half(q[:, :, prefix:]) * sin], dim=2)
        k = torch.cat([k[:, :, :prefix], k[:, :, prefix:] * cos + _rotate_half(k[:, :, prefix:]) * sin], dim=2)
        out = F.scaled_dot_product_attention(q, k, v)
        return self.proj(out.transpose(1, 2).reshape(b, n, c))


class LayerScale(nn.Module):
    def __init__(self, dim: int, init: float):
        super().__init__()
        self.gamma = nn.Parameter(torch.full((dim,), init))

    def forward(self, x: Tensor) -> Tensor:
        return x * self.gamma


class Mlp(nn.Module):
    def __init__(self, dim: int, hidden: int):
        super().__init__()
        self.fc1, self.fc2 = nn.Linear(dim, hidden), nn.Linear(hidden, dim)

    def forward(self, x: Tensor) -> Tensor:
        return self.fc2(F.gelu(self.fc1(x)))


class Block(nn.Module):
    def __init__(self, cfg: VitConfig):
        super().__init__()
        dim = cfg.embed_dim
        self.norm1, self.norm2 = nn.LayerNorm(dim, eps=1e-5), nn.LayerNorm(dim, eps=1e-5)
        self.attn = Attention(dim, cfg.num_heads)
        self.ls1, self.ls2 = LayerScale(dim, cfg.layerscale_init), LayerScale(dim, cfg.layerscale_init)
        self.mlp = Mlp(dim, int(dim * cfg.ffn_ratio))

    def forward(self, x: Tensor, rope) -> Tensor:
        x = x + self.ls1(self.attn(self.norm1(x), rope))
        return x + self.ls2(self.mlp(self.norm2(x)))


class PatchEmbed(nn.Module):
    def __init__(self, patch: int, dim: int):
        super().__init__()
        self.proj = nn.Conv2d(3, dim, kernel_size=patch, stride=patch)

    def forward(self, x: Tensor) -> Tensor:
        return self.proj(x)


class DinoV3(nn.Module):
    """``forward(images, adapter=None)`` -> (patch features (B, C, h, w), per-block patch tokens).

    ``adapter(tokens, layer)`` (Rein) refines the patch tokens after every block; the class and
    storage tokens pass unchanged.
    """

    def __init__(self, cfg: VitConfig = VitConfig()):
        super().__init__()
        self.cfg = cfg
        dim = cfg.embed_dim
        self.patch_embed = PatchEmbed(cfg.patch_size, dim)
        self.cls_token = nn.Parameter(torch.zeros(1, 1, dim))
        self.storage_tokens = nn.Parameter(torch.zeros(1, cfg.storage_tokens, dim))
        self.mask_token = nn.Parameter(torch.zeros(1, dim))  # used by DINOv3's masked pre-training only
        self.rope_embed = RopePositionEmbedding(dim, cfg.num_heads, cfg.rope_base)
        self.blocks = nn.ModuleList(Block(cfg) for _ in range(cfg.depth))
        self.norm = nn.LayerNorm(dim, eps=1e-5)
        self._init_weights()

    def _init_weights(self) -> None:
        nn.init.normal_(self.cls_token, std=0.02)
        nn.init.normal_(self.storage_tokens, std=0.02)
        for m in self.modules():
            if isinstance(m, nn.Linear):
                nn.init.trunc_normal_(m.weight, std=0.02)
                nn.init.zeros_(m.bias)

    @property
    def prefix_tokens(self) -> int:
        return 1 + self.cfg.storage_tokens

    def forward(self, images: Tensor, adapter=None) -> tuple[Tensor, list[Tensor]]:
        b, _, height, width = images.shape
        p = self.cfg.patch_size
        if height % p or width % p:
            raise ValueError(f"image size {height}x{width} is not a multiple of the {p} px patch")
        h, w = height // p, width // p
        x = self.patch_embed(images).flatten(2).transpose(1, 2)
        x = torch.cat([self.cls_token.expand(b, -1, -1), self.storage_tokens.expand(b, -1, -1), x], dim=1)
        rope = self.rope_embed(h, w)
        layers = []
        for i, block in enumerate(self.blocks):
            x = block(x, rope)
            if adapter is not None:
                x = torch.cat([x[:, : self.prefix_tokens], adapter(x[:, self.prefix_tokens :], i)], dim=1)
            layers.append(x[:, self.prefix_tokens :])
        patches = self.norm(x)[:, self.prefix_tokens :]
        return patches.transpose(1, 2).reshape(b, -1, h, w), layers


def find_checkpoint(path: str | Path | None) -> Path:
    """The DINOv3 weights: ``path`` if given, else torch.hub's cache (never downloaded at run time)."""
    if path:
        candidate = Path(path).expanduser()
    else:
        candidate = Path(torch.hub.get_dir()) / "checkpoints" / DINOV3_VITB16_CHECKPOINT
    if not candidate.is_file():
        raise FileNotFoundError(
            f"DINOv3 ViT-B/16 weights not found at {candidate}. Download {DINOV3_VITB16_CHECKPOINT} from Meta's "
            f"DINOv3 release (github.com/facebookresearch/dinov3, after accepting its licence) and either put it at "
            f"{Path(torch.hub.get_dir()) / 'checkpoints'}/ or set firefly.encoder_checkpoint to its path. "
            f"No download happens at run time."
        )
    return candidate


def load_encoder(cfg: VitConfig, checkpoint: str | Path | None = None, pretrained: bool = True) -> DinoV3:
    """A DINOv3 encoder; with ``pretrained`` the official weights (strict: every name must match)."""
    encoder = DinoV3(cfg)
    if pretrained:
        path = find_checkpoint(checkpoint)
        state = read_checkpoint(path)
        state = state.get("model", state) if isinstance(state, dict) else state
        missing, unexpected = encoder.load_state_dict(state, strict=False)
        missing = [k for k in missing if not k.endswith("bias_mask")]  # older releases do not store it
        if missing or unexpected:
            raise ValueError(
                f"{path}: not weights of this encoder (a ViT of {cfg.embed_dim} channels and {cfg.depth} "
                f"blocks; missing {missing[:5]}, unexpected {unexpected[:5]})"
            )
    return encoder

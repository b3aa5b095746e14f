"""Rein adapters (Wei et al., CVPR 2024, "Stronger, Fewer, & Superior"), for the thermal branch.

Per layer, ``token_length`` learnable tokens T_i; each patch feature f attends to them
(softmax(f T_i^T / sqrt(C))), and the attended, projected tokens plus f go through a shared MLP to
give a residual, scaled by a learnable scalar:  f + s * MLP_delta(A[:, 1:] MLP_t2f(T_i[1:]) + f).
The first token of each layer takes part in the softmax but contributes no value, as in the
original. ``transform`` and ``merge`` are the original's links from tokens to Mask2Former queries;
Firefly's MLP head does not use them, they are kept so that the parameter count (2.50 M on ViT-B,
the paper's figure) and checkpoints match the original design.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn


class Rein(nn.Module):
    def __init__(
        self,
        num_layers: int,
        embed_dim: int,
        patch_size: int = 16,
        token_length: int = 100,
        query_dims: int = 256,
        scale_init: float = 1e-3,
    ):
        super().__init__()
        self.embed_dim = embed_dim
        self.learnable_tokens = nn.Parameter(torch.empty(num_layers, token_length, embed_dim))
        self.scale = nn.Parameter(torch.tensor(scale_init))
        self.mlp_token2feat = nn.Linear(embed_dim, embed_dim)
        self.mlp_delta_f = nn.Linear(embed_dim, embed_dim)
        self.transform = nn.Linear(embed_dim, query_dims)
        self.merge = nn.Linear(query_dims * 3, query_dims)
        bound = math.sqrt(6.0 / float(3 * patch_size * patch_size + embed_dim))
        nn.init.uniform_(self.learnable_tokens, -bound, bound)
        nn.init.kaiming_uniform_(self.mlp_delta_f.weight, a=math.sqrt(5))
        nn.init.kaiming_uniform_(self.mlp_token2feat.weight, a=math.sqrt(5))

    def forward(self, feats: Tensor, layer: int) -> Tensor:
        """``feats`` (B, N, C) patch tokens after block ``layer`` -> refined tokens."""
        tokens = self.learnable_tokens[layer]
        attn = torch.softmax(torch.einsum("bnc,mc->bnm", feats, tokens) * self.embed_dim**-0.5, dim=-1)
        delta = torch.einsum("bnm,mc->bnc", attn[:, :, 1:], self.mlp_token2feat(tokens[1:]))
        return feats + self.scale * self.mlp_delta_f(delta + feats)

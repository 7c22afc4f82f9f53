"""Theta: the flow-matching action decoder over an H-step chunk (pi0-style, paper Eq. (1)).

Tokens are [z, e, a_0 .. a_{H-1}]: the condition c = [z; e] as two tokens and one token per
noisy action. Each block is a pre-norm transformer block; an adapter (DETE or a task expert)
runs in parallel to it on the same input, and its output is added to the block's.
"""

from __future__ import annotations

import math

import torch
from torch import nn


def time_embedding(t: torch.Tensor, dim: int) -> torch.Tensor:
    """Sinusoidal features of the flow time t in [0, 1], (B,) -> (B, dim)."""
    half = dim // 2
    # Periods from 1 down to 1/1000 of the unit interval, so both coarse and fine t resolve.
    freqs = torch.exp(torch.linspace(0.0, math.log(1000.0), half, device=t.device))
    angles = t[:, None] * freqs[None]
    return torch.cat([angles.sin(), angles.cos()], dim=-1)


class Block(nn.Module):
    """A pre-norm transformer block: self-attention, then an MLP, each with a residual."""

    def __init__(self, dim: int, heads: int) -> None:
        super().__init__()
        self.norm1 = nn.LayerNorm(dim)
        self.attn = nn.MultiheadAttention(dim, heads, batch_first=True)
        self.norm2 = nn.LayerNorm(dim)
        self.mlp = nn.Sequential(nn.Linear(dim, 4 * dim), nn.GELU(), nn.Linear(4 * dim, dim))

    def forward(self, y: torch.Tensor) -> torch.Tensor:
        """y (B, L, dim) -> (B, L, dim)."""
        x = self.norm1(y)
        y = y + self.attn(x, x, x, need_weights=False)[0]
        return y + self.mlp(self.norm2(y))


class ActionDecoder(nn.Module):
    """Predicts the flow velocity of a noisy action chunk given the condition tokens."""

    def __init__(self, dim: int, heads: int, layers: int, action_dim: int, chunk: int) -> None:
        super().__init__()
        self.dim = dim
        self.embed_action = nn.Linear(action_dim, dim)
        self.position = nn.Parameter(torch.randn(2 + chunk, dim) * 0.02)
        self.embed_time = nn.Sequential(nn.Linear(dim, dim), nn.GELU(), nn.Linear(dim, dim))
        self.blocks = nn.ModuleList(Block(dim, heads) for _ in range(layers))
        self.norm = nn.LayerNorm(dim)
        self.out = nn.Linear(dim, action_dim)

    def tokens(
        self, z: torch.Tensor, e: torch.Tensor, x_t: torch.Tensor, t: torch.Tensor
    ) -> torch.Tensor:
        """The input sequence (B, 2 + chunk, dim): the condition z, the state
        feature e, then the noisy actions x_t with the flow time t added, plus learned positions."""
        actions = self.embed_action(x_t) + self.embed_time(time_embedding(t, self.dim))[:, None]
        return torch.cat([z[:, None], e[:, None], actions], dim=1) + self.position

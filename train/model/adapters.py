"""Bottleneck adapters and layers that grow without touching what they already hold.

Every growable tensor is a list of chunks: growing appends a new chunk, so existing parameters
stay the very same tensors, bit-identical, and an optimizer built afterwards simply sees more.
"""

from __future__ import annotations

import math

import torch
from torch import nn
from torch.nn import functional as F


def _chunks(params: nn.ParameterList, dim: int) -> torch.Tensor:
    return params[0] if len(params) == 1 else torch.cat(list(params), dim=dim)


class ExpertPool(nn.Module):
    """K bottleneck adapters y -> up(gelu(down(y))), stored stacked per growth chunk.

    The up projection starts at zero, so a new expert adds nothing until it is trained.
    """

    def __init__(self, dim: int, bottleneck: int, experts: int = 0) -> None:
        super().__init__()
        self.dim, self.bottleneck = dim, bottleneck
        self.down = nn.ParameterList()
        self.down_bias = nn.ParameterList()
        self.up = nn.ParameterList()
        self.up_bias = nn.ParameterList()
        if experts:
            self.grow(experts)

    @property
    def size(self) -> int:
        return sum(p.shape[0] for p in self.down)

    def grow(self, count: int) -> list[nn.Parameter]:
        """Append `count` experts; returns their new parameters."""
        if count <= 0:
            return []
        device = self.down[0].device if len(self.down) else None
        bound = 1.0 / math.sqrt(self.dim)
        new = [
            nn.Parameter(
                torch.empty(count, self.dim, self.bottleneck, device=device).uniform_(-bound, bound)
            ),
            nn.Parameter(torch.zeros(count, self.bottleneck, device=device)),
            nn.Parameter(torch.zeros(count, self.bottleneck, self.dim, device=device)),
            nn.Parameter(torch.zeros(count, self.dim, device=device)),
        ]
        for store, param in zip(
            (self.down, self.down_bias, self.up, self.up_bias), new, strict=True
        ):
            store.append(param)
        return new

    def routed(self, y: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
        """Hard routing: sample b goes through expert index[b] only. y (B, T, d)."""
        down = _chunks(self.down, 0)[index]
        hidden = F.gelu(torch.bmm(y, down) + _chunks(self.down_bias, 0)[index].unsqueeze(1))
        up = _chunks(self.up, 0)[index]
        return torch.bmm(hidden, up) + _chunks(self.up_bias, 0)[index].unsqueeze(1)

    def mixture(self, y: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
        """Soft routing: sum_j weights[b, j] * G_j(y_b). y (B, T, d), weights (B, N)."""
        down, up = _chunks(self.down, 0), _chunks(self.up, 0)
        hidden = torch.einsum("btd,ndr->bntr", y, down) + _chunks(self.down_bias, 0)[None, :, None]
        hidden = F.gelu(hidden)
        # Mixing before the up projection is exact (it is linear) and N times cheaper.
        mixed = torch.einsum("bntr,bn->bntr", hidden, weights)
        out = torch.einsum("bntr,nrd->btd", mixed, up)
        return out + (weights @ _chunks(self.up_bias, 0)).unsqueeze(1)


class GrowingOutputs(nn.Module):
    """A linear map whose number of outputs grows (the skill head's last layer)."""

    def __init__(self, features: int, outputs: int = 0) -> None:
        super().__init__()
        self.features = features
        self.weight = nn.ParameterList()
        self.bias = nn.ParameterList()
        if outputs:
            self.grow(outputs)

    @property
    def size(self) -> int:
        return sum(p.shape[0] for p in self.weight)

    def grow(self, count: int) -> list[nn.Parameter]:
        if count <= 0:
            return []
        device = self.weight[0].device if len(self.weight) else None
        bound = 1.0 / math.sqrt(self.features)
        weight = nn.Parameter(
            torch.empty(count, self.features, device=device).uniform_(-bound, bound)
        )
        bias = nn.Parameter(torch.zeros(count, device=device))
        self.weight.append(weight)
        self.bias.append(bias)
        return [weight, bias]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.linear(x, _chunks(self.weight, 0), _chunks(self.bias, 0))


class GrowingInputs(nn.Module):
    """A linear map (no bias) whose number of inputs grows (W_p of Eq. (4))."""

    def __init__(self, outputs: int, inputs: int = 0) -> None:
        super().__init__()
        self.outputs = outputs
        self.weight = nn.ParameterList()
        if inputs:
            self.grow(inputs)

    @property
    def size(self) -> int:
        return sum(p.shape[1] for p in self.weight)

    def grow(self, count: int) -> list[nn.Parameter]:
        if count <= 0:
            return []
        device = self.weight[0].device if len(self.weight) else None
        # Zero: a new skill's probability mass does not move the routing until it is trained.
        weight = nn.Parameter(torch.zeros(self.outputs, count, device=device))
        self.weight.append(weight)
        return [weight]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.linear(x, _chunks(self.weight, 1))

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
    """K bottleneck adapters y -> up(relu(down(y))), stored stacked per growth chunk.

    The up projection starts at zero, so a new expert adds nothing until it is trained. ReLU,
    not GELU: the exact GELU was a tenth of a CPU training step across the adapters.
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
        """Experts in the pool, over every growth step."""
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

    def _locate(self, expert: int) -> tuple[int, int]:
        for chunk, param in enumerate(self.down):
            if expert < param.shape[0]:
                return chunk, expert
            expert -= param.shape[0]
        raise IndexError(f"no expert {expert}")

    def one(self, y: torch.Tensor, expert: int) -> torch.Tensor:
        """Expert `expert` on every row of y (..., d)."""
        c, i = self._locate(expert)
        hidden = F.relu(y @ self.down[c][i] + self.down_bias[c][i])
        return hidden @ self.up[c][i] + self.up_bias[c][i]

    def routed(self, y: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
        """Hard routing: sample b goes through expert index[b] only. y (B, T, d).

        One plain matmul pair per expert present in the batch: cheaper on a CPU than
        gathering a weight copy per sample, and an expert's output for its rows never depends
        on how many other experts exist.
        """
        experts = torch.unique(index).tolist()
        if len(experts) == 1:
            return self.one(y, experts[0])
        out = y.new_zeros(y.shape)
        for expert in experts:
            rows = (index == expert).nonzero(as_tuple=True)[0]
            out = out.index_copy(0, rows, self.one(y.index_select(0, rows), expert))
        return out

    def mixture(self, y: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
        """Soft routing: sum_j weights[b, j] * G_j(y_b). y (B, T, d), weights (B, N).

        The N experts run as one wide adapter (their down projections side by side), and each
        expert's hidden units are scaled by its weight before the shared up projection: the
        same sum, as two large matmuls instead of N small ones.
        """
        down, up = _chunks(self.down, 0), _chunks(self.up, 0)  # (N, d, r), (N, r, d)
        experts, _, rank = down.shape
        wide_down = down.permute(1, 0, 2).reshape(self.dim, experts * rank)
        hidden = F.relu(y @ wide_down + _chunks(self.down_bias, 0).reshape(-1))
        scale = weights.repeat_interleave(rank, dim=1).unsqueeze(1)  # (B, 1, N*r)
        out = (hidden * scale) @ up.reshape(experts * rank, self.dim)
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
        """Outputs so far, over every growth step."""
        return sum(p.shape[0] for p in self.weight)

    def grow(self, count: int) -> list[nn.Parameter]:
        """Append `count` outputs (weights uniform in +-1/sqrt(features), bias 0);
        returns their new parameters."""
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
        """x (..., features) -> (..., size): every output, as one linear map."""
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
        """Inputs so far, over every growth step."""
        return sum(p.shape[1] for p in self.weight)

    def grow(self, count: int) -> list[nn.Parameter]:
        """Append `count` inputs with zero weights; returns the new parameter."""
        if count <= 0:
            return []
        device = self.weight[0].device if len(self.weight) else None
        # Zero: a new skill's probability mass does not move the routing until it is trained.
        weight = nn.Parameter(torch.zeros(self.outputs, count, device=device))
        self.weight.append(weight)
        return [weight]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """x (..., size) -> (..., outputs): every input, as one linear map."""
        return F.linear(x, _chunks(self.weight, 1))

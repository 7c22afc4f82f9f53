"""DETE, Dual Execution-and-Transition Experts (paper Sec. 3.4), and the Task-MoE baseline.

One `DETE` sits in parallel to each decoder block; the skill head is shared by all blocks, since
Eq. (2) defines a single skill distribution p per sample from the condition token c.
"""

from __future__ import annotations

import torch
from torch import nn

from train.model.adapters import ExpertPool, GrowingInputs, GrowingOutputs


class SkillHead(nn.Module):
    """Eq. (2): p = softmax(MLP(c)); returns the logits (CE takes them; softmax gives p)."""

    def __init__(self, cond_dim: int, hidden: int, skills: int = 0) -> None:
        super().__init__()
        self.mlp = nn.Sequential(nn.Linear(cond_dim, hidden), nn.GELU())
        self.out = GrowingOutputs(hidden, skills)

    @property
    def skills(self) -> int:
        """Skills the head has an output for."""
        return self.out.size

    def grow(self, count: int) -> list[nn.Parameter]:
        """Add outputs for `count` new skills; returns their parameters."""
        return self.out.grow(count)

    def forward(self, c: torch.Tensor) -> torch.Tensor:
        """Skill logits (B, skills) of the condition c (B, cond_dim)."""
        return self.out(self.mlp(c))


class DETE(nn.Module):
    """Eqs. (3)-(6) for one decoder block: Delta y = alpha Delta y_exe + (1 - alpha) Delta y_tr.

    execution=False is the "w/o EEB" ablation (alpha = 0), transition=False "w/o TEB"
    (alpha = 1); the routing feature h is computed either way so the two stay comparable.
    """

    def __init__(
        self,
        dim: int,
        cond_dim: int,
        bottleneck: int,
        transition_experts: int,
        skills: int = 0,
        execution: bool = True,
        transition: bool = True,
    ) -> None:
        super().__init__()
        self.use_execution, self.use_transition = execution, transition
        self.execution = ExpertPool(dim, bottleneck, skills)
        self.transition = ExpertPool(dim, bottleneck, transition_experts if transition else 0)
        self.router = nn.Sequential(nn.Linear(cond_dim, dim), nn.GELU(), nn.Linear(dim, dim))
        self.w_p = GrowingInputs(dim, skills)
        self.w_u = nn.Linear(dim, transition_experts)
        self.w_alpha = nn.Linear(dim, 1)

    def grow(self, count: int) -> list[nn.Parameter]:
        """Experts for `count` new skills (one execution adapter each, a W_p column each)."""
        return self.execution.grow(count) + self.w_p.grow(count)

    def forward(
        self,
        y: torch.Tensor,
        c: torch.Tensor,
        p: torch.Tensor,
        route: torch.Tensor | None,
        measure: bool = False,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
        """y (B, T, d) block input; c (B, cond); p (B, K); route (B,) the execution expert,
        or None for the p-weighted mixture of all of them (soft routing).

        Returns Delta y (B, T, d), alpha (B,) and, with `measure`, the transition branch's
        normalised contribution (B,) of Sec. 4.5,
        (1 - alpha) |Delta y_tr| / (alpha |Delta y_exe| + (1 - alpha) |Delta y_tr|),
        with |.| the norm over the block's tokens and channels (1 without an execution branch,
        0 without a transition branch).
        """
        h = self.router(c) + self.w_p(p)  # Eq. (4)
        alpha = torch.sigmoid(self.w_alpha(h)).squeeze(-1)  # Eq. (6)
        if not self.use_transition:
            share = torch.zeros_like(alpha) if measure else None
            return self._execution(y, p, route), torch.ones_like(alpha), share
        u = torch.softmax(self.w_u(h), dim=-1)  # Eq. (5)
        delta_tr = self.transition.mixture(y, u)
        if not self.use_execution:
            share = torch.ones_like(alpha) if measure else None
            return delta_tr, torch.zeros_like(alpha), share
        delta_exe = self._execution(y, p, route)
        a = alpha[:, None, None]
        share = None
        if measure:
            tr = (1 - alpha) * delta_tr.flatten(1).norm(dim=-1)
            exe = alpha * delta_exe.flatten(1).norm(dim=-1)
            share = tr / (tr + exe).clamp(min=1e-12)
        return a * delta_exe + (1 - a) * delta_tr, alpha, share  # Eq. (6)

    def _execution(
        self, y: torch.Tensor, p: torch.Tensor, route: torch.Tensor | None
    ) -> torch.Tensor:
        if route is None:
            return self.execution.mixture(y, p)
        return self.execution.routed(y, route)  # Eq. (3)


class TaskExperts(nn.Module):
    """Task-MoE: one adapter per task, as large as a DETE expert, routed by task identity."""

    def __init__(self, dim: int, bottleneck: int, tasks: int = 0) -> None:
        super().__init__()
        self.experts = ExpertPool(dim, bottleneck, tasks)

    def grow(self, count: int) -> list[nn.Parameter]:
        """Add `count` task experts; returns their parameters."""
        return self.experts.grow(count)

    def forward(self, y: torch.Tensor, task: torch.Tensor) -> torch.Tensor:
        """Each sample's own task expert on y (B, T, d); task (B,) picks it."""
        return self.experts.routed(y, task)
